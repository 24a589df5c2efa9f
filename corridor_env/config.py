"""Typed configuration: frozen dataclasses built from keyword overrides, with clear errors.

Every configurable piece (laser, robot, odometry, reward, localizer and planner
parameters) is a frozen dataclass whose docstring gives the units. ``build`` turns user
keywords into one, naming any unknown field; the ``require_*`` checks are called from
``__post_init__`` so a bad value is rejected where it is made, with the field named.
The robot's, the odometry's and the reward's configs live here (stdlib only), beside the helpers.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, TypeVar

C = TypeVar("C")

__all__ = ["build", "require_positive", "require_non_negative", "require_in", "require_range",
           "RobotConfig", "OdometryConfig", "RewardConfig"]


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


@dataclasses.dataclass(frozen=True)
class RobotConfig:
    """Robot geometry and motor limits.

    ``length``, ``width`` [m]: the box (x forward); ``mass`` [kg]; ``wheel_radius`` [m]
    and ``track_width`` [m] (distance between the side wheels' contact points), nominal
    values; ``max_wheel_speed`` [m/s]: wheel surface speed limit (also the action
    bound); ``max_wheel_accel`` [m/s^2]: how fast a wheel's speed may change;
    ``substeps``: pymunk steps per control step.
    """

    length: float = 0.6
    width: float = 0.5
    mass: float = 40.0
    wheel_radius: float = 0.1
    track_width: float = 0.45
    max_wheel_speed: float = 1.0
    max_wheel_accel: float = 2.0
    substeps: int = 2

    def __post_init__(self) -> None:
        require_positive(self, "length", "width", "mass", "wheel_radius", "track_width",
                         "max_wheel_speed", "max_wheel_accel")
        if not isinstance(self.substeps, int) or self.substeps < 1:
            raise ValueError(f"RobotConfig.substeps must be a positive integer, got {self.substeps!r}")


@dataclasses.dataclass(frozen=True)
class OdometryConfig:
    """Encoder resolution and error magnitudes (`corridor_env.odometry`).

    ``encoder_ticks``: ticks per wheel revolution; ``wheel_diameter_error``: 1-sigma
    relative error of each wheel's true diameter (drawn per episode);
    ``track_width_error``: 1-sigma relative error of the true track width (per episode);
    ``slip``: 1-sigma of the fraction of ground speed lost per wheel per control step
    (a wheel only loses motion: the loss is ``|N(0, slip)|``, capped at 1).
    """

    encoder_ticks: int = 4096
    wheel_diameter_error: float = 0.002
    track_width_error: float = 0.005
    slip: float = 0.01

    def __post_init__(self) -> None:
        if not isinstance(self.encoder_ticks, int) or self.encoder_ticks < 1:
            raise ValueError(
                f"OdometryConfig.encoder_ticks must be a positive integer, got {self.encoder_ticks!r}"
            )
        require_non_negative(self, "wheel_diameter_error", "track_width_error", "slip")


@dataclasses.dataclass(frozen=True)
class RewardConfig:
    """Reward terms and the goal test.

    ``progress_weight`` [1/m] times the decrease of the distance to the goal [m];
    ``collision_penalty`` subtracted on the step the robot touches anything;
    ``time_cost`` subtracted every step; ``goal_tolerance`` [m]: the goal counts as
    reached when the robot's centre is this close.
    """

    progress_weight: float = 1.0
    collision_penalty: float = 10.0
    time_cost: float = 0.01
    goal_tolerance: float = 0.3

    def __post_init__(self) -> None:
        require_non_negative(self, "progress_weight", "collision_penalty", "time_cost")
        require_positive(self, "goal_tolerance")
