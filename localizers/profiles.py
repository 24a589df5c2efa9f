"""The two profiles of the thesis methods: ``"fused"`` (default) and ``"thesis"``.

``localizers.make(name, profile="thesis")`` is the method exactly as the thesis describes
it: laser only (section 2.1: "we have not used odometry") and every departure off. Each
departure is a named parameter, so ``make(name, profile="thesis", fuse=True,
use_odometry=True)`` turns exactly those back on: the profile only changes the defaults,
explicit keywords win. ``"fused"`` is the class's own defaults: the project's improvements
and the laser estimate fused with odometry by their covariances.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

from localizers.base import Localizer

__all__ = ["PROFILES", "ProfiledLocalizer"]

PROFILES = ("fused", "thesis")


class ProfiledLocalizer(Localizer):
    """A localizer with the two profiles; ``THESIS`` holds the thesis profile's defaults."""

    THESIS: ClassVar[Mapping[str, Any]] = {}

    def __init__(self, profile: str = "fused", **params: Any) -> None:
        if profile not in PROFILES:
            raise ValueError(f"{type(self).__name__}: unknown profile {profile!r}; "
                             f"choose one of {', '.join(PROFILES)}")
        defaults = dict(self.THESIS) if profile == "thesis" else {}
        super().__init__(**{**defaults, **params})
        self.profile = profile
