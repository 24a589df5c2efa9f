"""The pipeline shared by the line-feature localizers (thesis methods 1 and 2).

Each update extracts line segments from the scan, associates them with the previous
scan's segments by distance & angle (thesis 3.6), turns the association into matched
point pairs, solves for the motion between the scans (closed form for method 1, the
genetic algorithm for method 2), fuses it with the odometry increment by their
covariances (the ``"fused"`` profile, `localizers.fusion`) and composes it onto the pose
(eq. 3.3-3.8). The current scan's segments always become the reference for the next
update.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from corridor_env.config import require_in, require_positive, require_range
from corridor_env.geometry import Pose2D, Scan
from localizers.association import Association, AssociationParams, distance_angle
from localizers.base import Estimate
from localizers.features.segment import LineSegment, scan_points
from localizers.fusion import (
    FusionParams,
    NoiseScale,
    fuse,
    laser_covariance,
    line_information,
    odometry_covariance,
    propagate,
    segment_rms,
)
from localizers.mounting import as_mount, robot_motion, sensor_motion
from localizers.profiles import ProfiledLocalizer
from localizers.transform import matched_point_pairs, unobservable_axis

__all__ = ["LineMatchingParams", "LineMatchingLocalizer", "PAIRS", "end_point_pairs",
           "subset_params"]

PAIRS = ("end_points", "along_lines")


@dataclass(frozen=True)
class LineMatchingParams(FusionParams):
    """Settings shared by the line-feature localizers (the odometry and fusion fields are
    those of `localizers.fusion.FusionParams`).

    D&A (thesis 3.6): ``length_tolerance`` [m] (eq. 3.9), ``length_ratio``,
    ``angle_tolerance`` [rad], ``max_rotation`` [rad] per update, ``max_offset`` [m],
    ``min_crossing`` [rad], ``min_crossing_length`` [m], ``prefer_crossing``,
    ``reference`` (see `localizers.association.AssociationParams`).
    ``pairs``: the matched point pairs the motion is solved from: ``"end_points"``, the
    matched segments' end points (the thesis), or ``"along_lines"``, points every
    ``point_spacing`` [m] along the matched lines from an anchor that is the same physical
    point in both maps (`localizers.transform.matched_point_pairs`).
    ``max_jump`` [m]: an estimate farther than this from the odometry increment (or from
    no motion, without odometry) is rejected as a wrong association (inf: no test).
    ``laser_mount``: the sensor's pose in the robot frame (Pose2D or (x [m], y [m],
    theta [rad])). ``seed``: the seed of the localizer's own Generator (the random D&A
    reference, RANSAC, the GA, MSAC), renewed at every reset.
    """

    length_tolerance: float = 0.5
    length_ratio: float = 0.1
    angle_tolerance: float = math.radians(3.0)
    max_rotation: float = math.radians(30.0)
    max_offset: float = 0.5
    min_crossing: float = math.radians(20.0)
    min_crossing_length: float = 1.0
    prefer_crossing: bool = True
    reference: str = "longest"
    pairs: str = "along_lines"
    point_spacing: float = 0.1
    max_jump: float = 0.5
    laser_mount: Pose2D = Pose2D()
    seed: int = 0

    def __post_init__(self) -> None:
        FusionParams.__post_init__(self)
        as_mount(self)
        require_positive(self, "point_spacing")
        require_in(self, "pairs", PAIRS)
        require_range(self, "seed", 0, 2**63 - 1)
        if not self.max_jump > 0.0:  # inf allowed: no test
            raise ValueError(f"{type(self).__name__}.max_jump must be > 0 m (inf: no test), "
                             f"got {self.max_jump!r}")
        # the D&A part of these settings, validated here (an attribute, not a field)
        object.__setattr__(self, "association", subset_params(AssociationParams, self))


def subset_params(cls: type, params: object) -> Any:
    """``cls`` built from the fields of ``params`` that ``cls`` has (same names)."""
    return cls(**{f.name: getattr(params, f.name) for f in fields(cls)})


def end_point_pairs(previous: Sequence[LineSegment], current: Sequence[LineSegment],
                    association: Association
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The matched segments' end points as pairs ``(q, p)``: ``q`` in the previous frame,
    ``p`` in the current one (start with start, end with end: the segments are directed)."""
    q = [[s.x0, s.y0] for i, _ in association.pairs for s in (previous[i],)]
    q += [[s.x1, s.y1] for i, _ in association.pairs for s in (previous[i],)]
    p = [[s.x0, s.y0] for _, j in association.pairs for s in (current[j],)]
    p += [[s.x1, s.y1] for _, j in association.pairs for s in (current[j],)]
    return np.array(q, dtype=np.float64), np.array(p, dtype=np.float64)


class LineMatchingLocalizer(ProfiledLocalizer):
    """Line segments -> D&A association -> motion between scans -> fused with odometry ->
    composed pose."""

    def _reset(self, scan: Scan, pose: Pose2D) -> None:
        self._rng = np.random.default_rng(self.params.seed)
        self._points, self._beams = scan_points(scan)
        self._segments = self._extract(self._points, self._beams)
        self._covariance = np.zeros((3, 3))
        self._noise = NoiseScale(self.params.noise_window)

    @abstractmethod
    def _extract(self, points: NDArray[np.float64], beams: NDArray[np.intp]
                 ) -> tuple[LineSegment, ...]:
        """The line features of a scan's valid points (in beam order) and beam indices."""

    @abstractmethod
    def _solve(self, q: NDArray[np.float64], p: NDArray[np.float64], prior: Pose2D
               ) -> tuple[Pose2D | None, dict[str, Any]]:
        """The motion with ``q ~ R p + T`` (None: the solver found none) and
        method-specific figures for ``info``."""

    def _carry(self, odom: Pose2D | None, reason: str, **extra: Any) -> Estimate:
        cov = self._covariance
        if odom is not None:
            cov = propagate(self._pose, cov, odom, odometry_covariance(odom, self.params))
        self._covariance = cov
        return self.carry_forward(odom, reason, covariance=cov, **extra)

    def _update(self, scan: Scan, odom: Pose2D | None) -> Estimate:
        params: LineMatchingParams = self.params
        odom = odom if params.use_odometry else None
        previous, prev_points, prev_beams = self._segments, self._points, self._beams
        points, beams = scan_points(scan)
        segments = self._extract(points, beams)
        self._segments, self._points, self._beams = segments, points, beams  # the next reference
        info: dict[str, Any] = {"n_features": len(segments)}
        mount = params.laser_mount
        prior = sensor_motion(odom if odom is not None else Pose2D(), mount)
        if len(segments) < 2 or len(previous) < 2:
            return self._carry(odom, f"too few line features ({len(previous)} before, "
                               f"{len(segments)} now)", features=segments, info=info)
        assoc = distance_angle(previous, segments, params.association, prior, self._rng)
        if assoc is None:
            return self._carry(odom, "no distance & angle association", features=segments,
                               info=info)
        if params.pairs == "end_points":
            q, p = end_point_pairs(previous, segments, assoc)
        else:
            q, p = matched_point_pairs(previous, segments, assoc, prior, params.point_spacing)
        delta, solve_info = self._solve(q, p, prior)
        info.update(solve_info, pairs=assoc.pairs, laser_delta=delta)  # sensor motion
        if delta is None:
            return self._carry(odom, "the transform fit found too few inliers",
                               features=segments, info=info)
        if math.hypot(delta.x - prior.x, delta.y - prior.y) > params.max_jump:
            return self._carry(odom, f"estimated motion {delta} is more than max_jump="
                               f"{params.max_jump} m from the prior {prior}",
                               features=segments, info=info)
        rms = [(segment_rms(prev_points, prev_beams, previous[i]),
                segment_rms(points, beams, segments[j])) for i, j in assoc.pairs]
        laser_info = line_information(previous, segments, assoc.pairs, delta, rms, params)
        unobservable = () if assoc.crossing else (
            unobservable_axis(segments[assoc.pairs[0][1]].transformed(Pose2D(0, 0, mount.theta))),)
        if odom is not None and params.fuse:
            fused = fuse(prior.as_array(), odometry_covariance(prior, params), delta.as_array(),
                         laser_info, params.gate_probability, self._noise.factors)
            self._noise.add(fused.samples)
            info.update(chi2=fused.chi2, dof=fused.dof, noise_factors=tuple(self._noise.factors))
            if not fused.accepted:
                return self._carry(odom, f"laser estimate inconsistent with odometry (chi2 "
                                   f"{fused.chi2:.1f} on {fused.dof} dof)", features=segments,
                                   info=info)
            delta, delta_cov = Pose2D.from_array(fused.x), fused.covariance
        elif odom is not None:  # the odometry fills the directions the laser does not fix
            delta_cov = np.linalg.inv(laser_info
                                      + np.linalg.inv(odometry_covariance(prior, params)))
        else:
            delta_cov = laser_covariance(laser_info)
        info["delta"] = delta
        motion = robot_motion(delta, mount)
        self._covariance = propagate(self._pose, self._covariance, motion, delta_cov)
        pose = self._pose.compose(motion)
        return Estimate(pose=pose, features=segments, unobservable=unobservable, info=info,
                        covariance=self._covariance)
