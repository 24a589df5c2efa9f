"""The localizer interface: `Localizer`, its `Estimate`, and the shared update contract.

A localizer works on `Scan` and `Pose2D` only (no pymunk), so it runs unchanged on
simulated scans, the serial sensor and recorded logs of any beam count. Subclasses
implement `_reset` and `_update`; this base class owns the contract around them:

* `update` before `reset` raises `RuntimeError`;
* a scan whose beam count or angles differ from the reset scan, or an odometry
  increment that is not a `Pose2D`, raises `ValueError` (malformed input);
* `_update` returns an `Estimate` for an uninformative scan with ``ok=False`` and a
  reason instead of raising; `carry_forward` gives the pose moved by the odometry
  increment for that case;
* the wall time of each update is measured here and stored in `Estimate.elapsed_s`;
* a SLAM method that revises its past sets ``revises_past = True`` and provides
  ``refined_trajectory()`` (its best poses (N, 3) of the reset scan and every update so
  far, which is what it is scored on) and ``loop_closures()`` (the `LoopClosure` tuple
  of the loops it accepted).
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from corridor_env.config import build
from corridor_env.geometry import Pose2D, Scan

__all__ = ["Estimate", "Localizer", "LoopClosure"]


@dataclass(frozen=True)
class Estimate:
    """The result of one localizer update.

    ``pose``: the estimated robot pose in the map/start frame. ``ok``: False when the scan
    gave no usable information and the pose was carried forward; ``reason`` then says
    why. ``features``: what the method used (line segments, matched pairs, walls...).
    ``unobservable``: robot-frame directions (``"x"``, ``"y"``, ``"theta"``) the scan
    could not determine, which were taken from odometry (or left unchanged).
    ``elapsed_s`` [s]: wall time of the update. ``info``: method-specific figures.
    ``covariance``: the 3x3 covariance of ``pose`` as ``(x [m], y [m], theta [rad])`` in
    the map frame, or None when the method does not estimate one; a direction the scan
    could not fix carries the odometry's variance (or a very large one without odometry).
    """

    pose: Pose2D
    ok: bool = True
    reason: str = ""
    features: tuple[Any, ...] = ()
    unobservable: tuple[str, ...] = ()
    elapsed_s: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)
    covariance: NDArray[np.float64] | None = None


@dataclass(frozen=True)
class LoopClosure:
    """An accepted loop closure: the older node ``a`` and the newer node ``b`` of the
    method's graph (the robot poses at the scans ``scan_a``, ``scan_b`` of the run, 0 =
    the reset scan), the measured ``pose`` of ``b`` seen from ``a`` (x [m], y [m],
    theta [rad]) and the match ``score`` in [0, 1]."""

    a: int
    b: int
    scan_a: int
    scan_b: int
    pose: tuple[float, float, float]
    score: float


class Localizer(ABC):
    """Base class of every localizer; see the module docstring for the contract.

    ``Params`` is the frozen dataclass of the method's parameters (SI units);
    ``Localizer(**params)`` builds it, and unknown or invalid values raise ``ValueError``.
    """

    name: ClassVar[str] = ""
    Params: ClassVar[type] = type(None)
    revises_past: ClassVar[bool] = False

    def __init__(self, **params: Any) -> None:
        self.params = build(self.Params, params) if self.Params is not type(None) else None
        self._reference: Scan | None = None
        self._pose = Pose2D()

    @property
    def pose(self) -> Pose2D:
        """The latest estimate."""
        return self._pose

    def reset(self, scan: Scan, pose: Pose2D = Pose2D()) -> None:
        """Start tracking from ``pose`` with ``scan`` as the first observation."""
        if not isinstance(scan, Scan):
            raise ValueError(f"reset needs a Scan, got {type(scan).__name__}")
        if not isinstance(pose, Pose2D):
            raise ValueError(f"reset needs a Pose2D pose, got {type(pose).__name__}")
        self._reference = scan
        self._pose = pose
        self._reset(scan, pose)

    def update(self, scan: Scan, odom: Pose2D | None = None) -> Estimate:
        """Estimate the pose at ``scan``; ``odom`` is the odometry increment since the
        previous scan, in the previous robot frame (``odom_now.relative_to(odom_prev)``)."""
        if self._reference is None:
            raise RuntimeError(f"{type(self).__name__}.update called before reset")
        if not isinstance(scan, Scan):
            raise ValueError(f"update needs a Scan, got {type(scan).__name__}")
        if not scan.same_geometry(self._reference):
            raise ValueError(
                f"scan geometry changed mid-run: {scan.n_beams} beams from {scan.angle_min:.6f} rad "
                f"step {scan.angle_increment:.6f}, reset had {self._reference.n_beams} from "
                f"{self._reference.angle_min:.6f} step {self._reference.angle_increment:.6f}"
            )
        if odom is not None and not isinstance(odom, Pose2D):
            raise ValueError(f"odom must be a Pose2D increment or None, got {type(odom).__name__}")
        start = time.perf_counter()
        est = self._update(scan, odom)
        est = replace(est, elapsed_s=time.perf_counter() - start)
        self._pose = est.pose
        return est

    def carry_forward(self, odom: Pose2D | None, reason: str, **extra: Any) -> Estimate:
        """The ``ok=False`` estimate: the last pose moved by ``odom`` when given."""
        pose = self._pose if odom is None else self._pose.compose(odom)
        return Estimate(pose=pose, ok=False, reason=reason, **extra)

    @abstractmethod
    def _reset(self, scan: Scan, pose: Pose2D) -> None:
        """Method-specific reset (extract reference features, clear maps)."""

    @abstractmethod
    def _update(self, scan: Scan, odom: Pose2D | None) -> Estimate:
        """Method-specific update; must not raise for an uninformative scan."""
