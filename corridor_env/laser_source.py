"""The laser interface the env reads scans through, and the registry of laser sources.

Anything with a ``geometry`` (beam layout and range limits), a ``mount`` (its `Pose2D`
on the robot; required, never assumed zero) and a ``measure(world, pose, stamp, rng)``
method is a laser: the simulated LMS 200 (`corridor_env.lms200_model`), the real serial
device (`hardware.SerialLaser`), a recorded log (`hardware.logs.LogLaser`) or a plugin.
The env passes the robot's true pose; a real sensor ignores the world and the pose and
returns what it saw.

A laser given as a string ``"<name>:<target>"`` is made by the class registered as
``name`` in `LASERS`, called as ``cls(target, mount=mount)``. Third-party classes plug in
through the entry-point group ``corridor_env.lasers``; ``lms200`` is registered there by
the ``hardware`` package (pyproject entry points), so ``corridor_env`` imports nothing of
``hardware``. Numpy only: no gymnasium, no pymunk.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from corridor_env.config import require_positive
from corridor_env.geometry import Pose2D, Scan
from corridor_env.registry import Registry

__all__ = ["ScanGeometry", "LaserSource", "LASERS", "resolve_laser", "require_mount"]


@dataclass(frozen=True, slots=True)
class ScanGeometry:
    """Beam layout of a scanner: ``n_beams`` beams from ``angle_min`` [rad] every
    ``angle_increment`` [rad], readings valid in [``range_min``, ``range_max``] [m]."""

    n_beams: int = 181
    angle_min: float = -math.pi / 2
    angle_increment: float = math.pi / 180
    range_min: float = 0.0
    range_max: float = 80.0

    def __post_init__(self) -> None:
        if int(self.n_beams) != self.n_beams or self.n_beams < 1:
            raise ValueError(f"ScanGeometry.n_beams must be a positive integer, got {self.n_beams!r}")
        require_positive(self, "angle_increment", "range_max")
        if not 0.0 <= self.range_min < self.range_max:
            raise ValueError(
                f"ScanGeometry needs 0 <= range_min < range_max, got {self.range_min}, {self.range_max}"
            )

    @property
    def angles(self) -> np.ndarray:
        """Beam angles [rad] in the sensor frame."""
        return self.angle_min + self.angle_increment * np.arange(self.n_beams)

    def matches(self, scan: Scan) -> bool:
        """True when ``scan`` has this beam count and these angles."""
        return (
            scan.n_beams == self.n_beams
            and math.isclose(scan.angle_min, self.angle_min, abs_tol=1e-9)
            and math.isclose(scan.angle_increment, self.angle_increment, abs_tol=1e-12)
        )


@runtime_checkable
class LaserSource(Protocol):
    """What the env needs from a laser."""

    @property
    def geometry(self) -> ScanGeometry:
        """Beam layout and range limits of the scans this laser returns."""
        ...

    @property
    def mount(self) -> Pose2D:
        """The scanner's pose on the robot (robot frame)."""
        ...

    def measure(self, world: Any, pose: Pose2D, stamp: float, rng: np.random.Generator) -> Scan:
        """One scan taken at robot pose ``pose`` (world frame) at sim time ``stamp`` [s].

        ``world`` is the env's world (anything a simulated laser can ray-cast against);
        all randomness comes from ``rng``, owned by the env.
        """
        ...

    def close(self) -> None:
        """Release any device or thread the laser holds."""
        ...


LASERS: Registry[Any] = Registry("laser source", "corridor_env.lasers", {})
"""Laser sources by name, for ``"<name>:<target>"`` specs (``lms200`` from ``hardware``)."""


def require_mount(mount: Any, owner: str) -> Pose2D:
    """``mount`` as a `Pose2D` (a `Pose2D` or (x, y, theta)); ``ValueError`` naming
    ``owner`` otherwise. Laser sources call it so that no mount is ever left out."""
    if isinstance(mount, Pose2D):
        return mount
    try:
        return Pose2D.from_array(mount)
    except (TypeError, ValueError):
        raise ValueError(f"{owner} needs mount: its Pose2D (x, y, theta) on the robot, "
                         f"got {mount!r}") from None


def resolve_laser(spec: Any, mount: Pose2D) -> LaserSource:
    """Turn a laser spec into a laser object.

    An object with ``geometry``, ``mount`` and ``measure`` is used as is (its own mount);
    ``"<name>:<target>"`` is made by `LASERS` at ``mount`` (e.g. ``"lms200:/dev/ttyUSB0"``
    opens the real device through ``hardware.SerialLaser``, imported only then).
    """
    if isinstance(spec, str):
        name, sep, target = spec.partition(":")
        if not (sep and target and name.isidentifier()):
            raise ValueError(f"laser string must be '<name>:<target>' (e.g. 'lms200:/dev/ttyUSB0'; "
                             f"names: {', '.join(LASERS.available()) or 'none installed'}), "
                             f"got {spec!r}")
        if name not in LASERS.available():
            raise ValueError(f"unknown laser source {name!r}; available: "
                             f"{', '.join(LASERS.available()) or 'none'} (entry-point group "
                             f"{LASERS.group!r}; reinstall the package if 'lms200' is missing)")
        spec = LASERS.get(name)(target, mount=mount)
    if not isinstance(spec, LaserSource):
        missing = [a for a in ("geometry", "mount", "measure", "close") if not hasattr(spec, a)]
        raise ValueError(f"laser must be '<name>:<target>' or an object with geometry, mount, "
                         f"measure() and close(); {type(spec).__name__} lacks {', '.join(missing)}")
    if not isinstance(spec.mount, Pose2D):
        raise ValueError(f"{type(spec).__name__}.mount must be a Pose2D, got {spec.mount!r}")
    return spec
