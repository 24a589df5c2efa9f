"""Typed configuration: frozen dataclasses built from keyword overrides, with clear errors.

Every configurable piece (laser, robot, odometry, localizer and planner parameters)
is a frozen dataclass whose docstring gives the units. ``build`` turns user keywords into
one, naming any unknown field; the ``require_*`` checks are called from
``__post_init__`` so a bad value is rejected where it is made, with the field named.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, TypeVar

C = TypeVar("C")

__all__ = ["build", "require_positive", "require_non_negative", "require_in", "require_range"]


def build(cls: type[C], overrides: Mapping[str, Any] | C | None = None, **kwargs: Any) -> C:
    """Make ``cls`` from a mapping/instance of overrides plus keywords.

    Unknown keys raise ``ValueError`` that lists the valid fields.
    """
    if isinstance(overrides, cls):
        base = overrides
        values: dict[str, Any] = {}
    else:
        base = None
        values = dict(overrides or {})
    values.update(kwargs)
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(values) - names)
    if unknown:
        raise ValueError(
            f"{cls.__name__} has no field(s) {', '.join(unknown)}; valid: {', '.join(sorted(names))}"
        )
    if base is not None:
        return dataclasses.replace(base, **values)  # type: ignore[type-var]
    return cls(**values)


def _number(owner: object, name: str) -> float:
    value = getattr(owner, name)
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{type(owner).__name__}.{name} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{type(owner).__name__}.{name} must be finite, got {value!r}")
    return x


def require_positive(owner: object, *names: str) -> None:
    """Each named field must be a finite number > 0."""
    for n in names:
        if _number(owner, n) <= 0.0:
            raise ValueError(f"{type(owner).__name__}.{n} must be > 0, got {getattr(owner, n)!r}")


def require_non_negative(owner: object, *names: str) -> None:
    """Each named field must be a finite number >= 0."""
    for n in names:
        if _number(owner, n) < 0.0:
            raise ValueError(f"{type(owner).__name__}.{n} must be >= 0, got {getattr(owner, n)!r}")


def require_range(owner: object, name: str, low: float, high: float) -> None:
    """The named field must be a finite number in [low, high]."""
    x = _number(owner, name)
    if not low <= x <= high:
        raise ValueError(
            f"{type(owner).__name__}.{name} must be in [{low}, {high}], got {getattr(owner, name)!r}"
        )


def require_in(owner: object, name: str, choices: tuple[Any, ...]) -> None:
    """The named field must be one of ``choices``."""
    value = getattr(owner, name)
    if value not in choices:
        raise ValueError(
            f"{type(owner).__name__}.{name} must be one of {choices}, got {value!r}"
        )
