"""The planner interface: `Planner`, its `Command`, and the parameters every planner shares.

A planner works on `Pose2D` and `Scan` only (no pymunk), so it runs unchanged on the
simulated laser, the serial device and recorded logs. ``reset(goal)`` sets the goal (a
world-frame point); ``plan(pose, scan)`` returns the desired motion at ``pose`` given
the scan taken there. Subclasses implement `_reset` and `_plan`; this base class owns the
contract around them:

* `plan` before `reset` raises `RuntimeError`; a pose that is not a `Pose2D` or a scan
  that is not a `Scan` raises `ValueError`;
* within ``goal_tolerance`` of the goal `plan` returns a stopped command with
  ``reached=True`` without calling `_plan`;
* a planner that believes it cannot reach the goal (a local minimum, no path) returns a
  command with ``stuck=True`` and a reason instead of raising or looping.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from corridor_env.config import build, require_non_negative, require_positive
from corridor_env.geometry import Pose2D, Scan

__all__ = ["Command", "Planner", "PlannerParams", "parse_point", "require_count"]


@dataclass(frozen=True, slots=True)
class Command:
    """Desired motion in the world frame, as a planner returns it.

    ``velocity`` [m/s]: the desired world-frame velocity (direction times speed).
    ``target``: a world-frame point [m] to steer toward, or None (then steer along
    ``velocity``). ``path``: the planned world-frame path [m] from the robot to the goal,
    empty for a purely local planner. ``reached``: the goal is within tolerance (the
    velocity is then zero). ``stuck``: the planner believes it cannot reach the goal from
    here (a local minimum, no path); ``reason`` says why.
    """

    velocity: tuple[float, float] = (0.0, 0.0)
    target: tuple[float, float] | None = None
    path: tuple[tuple[float, float], ...] = ()
    reached: bool = False
    stuck: bool = False
    reason: str = ""

    def __post_init__(self) -> None:
        vx, vy = self.velocity
        if not (math.isfinite(vx) and math.isfinite(vy)):
            raise ValueError(f"Command.velocity must be finite, got {self.velocity!r}")
        if self.target is not None and not all(math.isfinite(c) for c in self.target):
            raise ValueError(f"Command.target must be finite or None, got {self.target!r}")

    @property
    def speed(self) -> float:
        """Desired speed [m/s]."""
        return math.hypot(*self.velocity)

    @property
    def direction(self) -> tuple[float, float]:
        """Unit vector of the desired motion (``(0, 0)`` when standing still)."""
        s = self.speed
        return (0.0, 0.0) if s == 0.0 else (self.velocity[0] / s, self.velocity[1] / s)

    def as_dict(self) -> dict[str, Any]:
        """A JSON-ready form (lists instead of tuples)."""
        return {
            "velocity": list(self.velocity),
            "target": None if self.target is None else list(self.target),
            "path_length": len(self.path),
            "reached": self.reached,
            "stuck": self.stuck,
            "reason": self.reason,
        }


@dataclass(frozen=True)
class PlannerParams:
    """Parameters every planner has.

    ``goal_tolerance`` [m]: distance at which the goal counts as reached.
    ``max_speed`` [m/s]: the fastest speed a command asks for.
    ``laser_mount``: the scanner's pose in the robot frame [m, m, rad].
    ``robot_radius`` [m]: the robot is planned for as a disc of this radius.
    """

    goal_tolerance: float = 0.25
    max_speed: float = 0.5
    laser_mount: Pose2D = Pose2D()
    robot_radius: float = 0.3

    def __post_init__(self) -> None:
        require_positive(self, "goal_tolerance", "max_speed")
        require_non_negative(self, "robot_radius")
        if not isinstance(self.laser_mount, Pose2D):
            if isinstance(self.laser_mount, Sequence) and len(self.laser_mount) == 3:
                object.__setattr__(self, "laser_mount", Pose2D(*self.laser_mount))
            else:
                raise ValueError(
                    f"{type(self).__name__}.laser_mount must be a Pose2D or (x, y, theta), "
                    f"got {self.laser_mount!r}"
                )


def require_count(owner: object, *names: str, minimum: int = 2) -> None:
    """Each named field must be an integer >= ``minimum`` (a count of plan calls)."""
    for n in names:
        value = getattr(owner, n)
        if isinstance(value, bool) or not isinstance(value, int | float) or int(value) != value \
                or value < minimum:
            raise ValueError(
                f"{type(owner).__name__}.{n} must be an integer >= {minimum}, got {value!r}"
            )


def parse_point(value: Any, name: str) -> NDArray[np.float64]:
    """A finite world point [m] from a ``Pose2D`` or any ``(x, y)`` sequence."""
    if isinstance(value, Pose2D):
        return value.position
    try:
        p = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a Pose2D or (x, y), got {value!r}") from None
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        raise ValueError(f"{name} must be a finite (x, y) point, got {value!r}")
    return p


class Planner(ABC):
    """Base class of every planner; see the module docstring for the contract.

    ``Params`` is the frozen dataclass of the method's parameters (SI units, a subclass
    of `PlannerParams`); ``Planner(**params)`` builds it, and unknown or invalid values
    raise ``ValueError``.
    """

    name: ClassVar[str] = ""
    Params: ClassVar[type[PlannerParams]] = PlannerParams

    def __init__(self, **params: Any) -> None:
        self.params = build(self.Params, params)
        self._goal: NDArray[np.float64] | None = None

    @property
    def goal(self) -> NDArray[np.float64] | None:
        """The goal point [m] in the world frame (a copy), or None before `reset`."""
        return None if self._goal is None else self._goal.copy()

    def reset(self, goal: Any) -> None:
        """Set a new goal (``Pose2D`` or ``(x, y)`` in the world frame) and forget the past."""
        self._goal = parse_point(goal, "goal")
        self._reset()

    def plan(self, pose: Pose2D, scan: Scan) -> Command:
        """The desired motion at ``pose`` given ``scan`` (taken at ``pose``)."""
        if self._goal is None:
            raise RuntimeError(f"{type(self).__name__}.plan called before reset(goal)")
        if not isinstance(pose, Pose2D):
            raise ValueError(f"plan needs a Pose2D pose, got {type(pose).__name__}")
        if not isinstance(scan, Scan):
            raise ValueError(f"plan needs a Scan, got {type(scan).__name__}")
        if math.hypot(self._goal[0] - pose.x, self._goal[1] - pose.y) <= self.params.goal_tolerance:
            return Command(reached=True, target=(float(self._goal[0]), float(self._goal[1])))
        return self._plan(pose, scan)

    def sensor_xyt(self, pose: Pose2D) -> tuple[float, float, float]:
        """The scanner's world pose (x, y [m], theta [rad], theta unwrapped) when the robot
        is at ``pose``; plain floats, because the potential field step is timed in us."""
        m = self.params.laser_mount
        c, s = math.cos(pose.theta), math.sin(pose.theta)
        return pose.x + c * m.x - s * m.y, pose.y + s * m.x + c * m.y, pose.theta + m.theta

    def sensor_pose(self, pose: Pose2D) -> Pose2D:
        """The scanner's world pose when the robot is at ``pose``."""
        return Pose2D(*self.sensor_xyt(pose))

    @abstractmethod
    def _reset(self) -> None:
        """Method-specific reset (clear maps, progress history)."""

    @abstractmethod
    def _plan(self, pose: Pose2D, scan: Scan) -> Command:
        """Method-specific planning step; must not raise for an uninformative scan."""
