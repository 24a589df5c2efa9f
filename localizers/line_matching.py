"""The pipeline shared by the line-feature localizers (thesis methods 1 and 2).

Each update extracts line segments from the scan, associates them with the previous
scan's segments by distance & angle (thesis 3.6), turns the association into matched
point pairs, solves for the motion between the scans (closed form for method 1, the
genetic algorithm for method 2) and composes it onto the pose (eq. 3.3-3.8). The current
scan's segments always become the reference for the next update.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from corridor_env.config import require_positive
from corridor_env.geometry import Pose2D, Scan
from localizers.association import AssociationParams, distance_angle
from localizers.base import Estimate, Localizer
from localizers.features.segment import LineSegment
from localizers.mounting import as_mount, robot_motion, sensor_motion
from localizers.transform import matched_point_pairs, unobservable_axis

__all__ = ["LineMatchingParams", "LineMatchingLocalizer", "subset_params"]


@dataclass(frozen=True)
class LineMatchingParams:
    """Settings shared by the line-feature localizers.

    D&A (thesis 3.6): ``length_tolerance`` [m] (eq. 3.9), ``length_ratio``,
    ``angle_tolerance`` [rad], ``max_rotation`` [rad] per update, ``max_offset`` [m],
    ``min_crossing`` [rad], ``min_crossing_length`` [m] (see
    `localizers.association.AssociationParams`).
    ``point_spacing`` [m]: the spacing of the matched point pairs laid along each matched
    segment (at least two per segment).
    ``max_jump`` [m]: an estimate farther than this from the odometry increment (or from
    no motion, without odometry) is rejected as a wrong association.
    ``laser_mount``: the sensor's pose in the robot frame (Pose2D or (x [m], y [m],
    theta [rad])).
    """

    length_tolerance: float = 0.5
    length_ratio: float = 0.1
    angle_tolerance: float = math.radians(3.0)
    max_rotation: float = math.radians(30.0)
    max_offset: float = 0.5
    min_crossing: float = math.radians(20.0)
    min_crossing_length: float = 1.0
    point_spacing: float = 0.1
    max_jump: float = 0.5
    laser_mount: Pose2D = Pose2D()

    def __post_init__(self) -> None:
        as_mount(self)
        require_positive(self, "max_jump", "point_spacing")
        # the D&A part of these settings, validated here (an attribute, not a field)
        object.__setattr__(self, "association", subset_params(AssociationParams, self))


def subset_params(cls: type, params: object) -> Any:
    """``cls`` built from the fields of ``params`` that ``cls`` has (same names)."""
    return cls(**{f.name: getattr(params, f.name) for f in fields(cls)})


class LineMatchingLocalizer(Localizer):
    """Line segments -> D&A association -> motion between scans -> composed pose."""

    def _reset(self, scan: Scan, pose: Pose2D) -> None:
        self._segments = self._extract(scan)

    @abstractmethod
    def _extract(self, scan: Scan) -> tuple[LineSegment, ...]:
        """The line features of ``scan``."""

    @abstractmethod
    def _solve(self, q: NDArray[np.float64], p: NDArray[np.float64], prior: Pose2D
               ) -> tuple[Pose2D, dict[str, Any]]:
        """The motion with ``q ~ R p + T`` and method-specific figures for ``info``."""

    def _update(self, scan: Scan, odom: Pose2D | None) -> Estimate:
        params: LineMatchingParams = self.params
        previous, segments = self._segments, self._extract(scan)
        info: dict[str, Any] = {"n_features": len(segments)}
        mount = params.laser_mount
        prior = sensor_motion(odom if odom is not None else Pose2D(), mount)
        reason = ""
        if len(segments) < 2 or len(previous) < 2:
            reason = f"too few line features ({len(previous)} before, {len(segments)} now)"
        elif (assoc := distance_angle(previous, segments, params.association, prior)) is None:
            reason = "no distance & angle association"
        else:
            q, p = matched_point_pairs(previous, segments, assoc, prior, params.point_spacing)
            delta, solve_info = self._solve(q, p, prior)
            info.update(solve_info, pairs=assoc.pairs, delta=delta)  # delta: sensor motion
            if math.hypot(delta.x - prior.x, delta.y - prior.y) > params.max_jump:
                reason = (f"estimated motion {delta} is more than max_jump={params.max_jump} m "
                          f"from the prior {prior}")
        self._segments = segments  # the reference of the next update
        if reason:
            return self.carry_forward(odom, reason, features=segments, info=info)
        pose = self._pose.compose(robot_motion(delta, mount))
        unobservable = () if assoc.crossing else (
            unobservable_axis(segments[assoc.pairs[0][1]].transformed(Pose2D(0, 0, mount.theta))),)
        return Estimate(pose=pose, features=segments, unobservable=unobservable, info=info)
