"""The planner interface: `Planner`, its `Command`, and the parameters every planner shares.

A planner works on `Pose2D` and `Scan` only (no pymunk), so it runs unchanged on the
simulated laser, the serial device and recorded logs. ``reset(goal)`` sets the goal (a
world-frame point); ``plan(pose, scan)`` returns the desired motion at ``pose`` given
the scan taken there, or given several scans, one per scanner of ``laser_mounts`` (a
robot with a front and a rear LMS 200). Subclasses implement `_reset` and `_plan` (which
gets the scans as a tuple, in the order of the mounts); this base class owns the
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
    here (a local minimum, no path); ``reason`` says why. ``wheels``: (left, right) wheel
    speeds [m/s] chosen by the planner itself (a dynamic-window planner), or None; the
    `Controller` then applies them, within the same limits, instead of tracking.
    """

    velocity: tuple[float, float] = (0.0, 0.0)
    target: tuple[float, float] | None = None
    path: tuple[tuple[float, float], ...] = ()
    reached: bool = False
    stuck: bool = False
    reason: str = ""
    wheels: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        vx, vy = self.velocity
        if not (math.isfinite(vx) and math.isfinite(vy)):
            raise ValueError(f"Command.velocity must be finite, got {self.velocity!r}")
        if self.wheels is not None and not (len(self.wheels) == 2
                                            and all(math.isfinite(w) for w in self.wheels)):
            raise ValueError(f"Command.wheels must be two finite speeds or None, got {self.wheels!r}")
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
            "wheels": None if self.wheels is None else list(self.wheels),
        }


@dataclass(frozen=True)
class PlannerParams:
    """Parameters every planner has.

    ``goal_tolerance`` [m]: distance at which the goal counts as reached.
    ``max_speed`` [m/s]: the fastest speed a command asks for.
    ``laser_mount``: the scanner's pose in the robot frame [m, m, rad].
    ``laser_mounts``: the poses of every scanner, in the order `Planner.plan` gets their
    scans (empty: the one ``laser_mount``; else its first entry is ``laser_mount``).
    ``robot_radius`` [m]: the robot is planned for as a disc of this radius.
    """

    goal_tolerance: float = 0.25
    max_speed: float = 0.5
    laser_mount: Pose2D = Pose2D()
    robot_radius: float = 0.3
    laser_mounts: tuple[Pose2D, ...] = ()

    def __post_init__(self) -> None:
        require_positive(self, "goal_tolerance", "max_speed")
        require_non_negative(self, "robot_radius")
        object.__setattr__(self, "laser_mount", self._mount(self.laser_mount, "laser_mount"))
        if isinstance(self.laser_mounts, Pose2D) or not isinstance(self.laser_mounts, Sequence):
            raise ValueError(f"{type(self).__name__}.laser_mounts must be a sequence of mounts, "
                             f"got {self.laser_mounts!r}")
        mounts = tuple(self._mount(m, f"laser_mounts[{k}]") for k, m in enumerate(self.laser_mounts))
        if mounts:
            object.__setattr__(self, "laser_mount", mounts[0])
        object.__setattr__(self, "laser_mounts", mounts or (self.laser_mount,))

    def _mount(self, value: Any, field: str) -> Pose2D:
        if isinstance(value, Pose2D):
            return value
        if isinstance(value, Sequence) and len(value) == 3:
            return Pose2D(*value)
        raise ValueError(f"{type(self).__name__}.{field} must be a Pose2D or (x, y, theta), "
                         f"got {value!r}")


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

    def plan(self, pose: Pose2D, scan: Scan | Sequence[Scan]) -> Command:
        """The desired motion at ``pose`` given ``scan`` (taken at ``pose``), or given one
        scan per mount of ``laser_mounts``, in that order."""
        if self._goal is None:
            raise RuntimeError(f"{type(self).__name__}.plan called before reset(goal)")
        if not isinstance(pose, Pose2D):
            raise ValueError(f"plan needs a Pose2D pose, got {type(pose).__name__}")
        scans = (scan,) if isinstance(scan, Scan) else tuple(scan) if isinstance(scan, Sequence) \
            else None
        if scans is None or not scans or not all(isinstance(s, Scan) for s in scans):
            raise ValueError(f"plan needs a Scan or a sequence of Scans, got {scan!r:.80}")
        if len(scans) != len(self.params.laser_mounts):
            raise ValueError(f"plan got {len(scans)} scan(s) for {len(self.params.laser_mounts)} "
                             "laser mount(s); give laser_mounts one mount per scanner")
        if math.hypot(self._goal[0] - pose.x, self._goal[1] - pose.y) <= self.params.goal_tolerance:
            return Command(reached=True, target=(float(self._goal[0]), float(self._goal[1])))
        return self._plan(pose, scans)

    def sensor_xyt(self, pose: Pose2D, k: int = 0) -> tuple[float, float, float]:
        """Scanner ``k``'s world pose (x, y [m], theta [rad], theta unwrapped) when the
        robot is at ``pose``; plain floats, because the potential field step is timed in us."""
        m = self.params.laser_mounts[k]
        c, s = math.cos(pose.theta), math.sin(pose.theta)
        return pose.x + c * m.x - s * m.y, pose.y + s * m.x + c * m.y, pose.theta + m.theta

    def sensor_pose(self, pose: Pose2D, k: int = 0) -> Pose2D:
        """Scanner ``k``'s world pose when the robot is at ``pose``."""
        return Pose2D(*self.sensor_xyt(pose, k))

    @abstractmethod
    def _reset(self) -> None:
        """Method-specific reset (clear maps, progress history)."""

    @abstractmethod
    def _plan(self, pose: Pose2D, scans: tuple[Scan, ...]) -> Command:
        """Method-specific planning step on the scans of every mount (in the order of
        ``laser_mounts``); must not raise for an uninformative scan."""
