"""The pipeline shared by the line-feature localizers (thesis methods 1 and 2).

Each update extracts line segments from the scan, associates them with the reference
scan's segments by distance & angle (thesis 3.6), turns the association into matched
point pairs, solves for the motion between the scans (closed form for method 1, the
genetic algorithm for method 2), fuses it with the odometry's motion over the same span
by their covariances (the ``"fused"`` profile, `localizers.fusion`) and composes it onto
the reference's pose (eq. 3.3-3.8). The reference is the previous scan (the thesis), or,
when fusing, a keyframe kept until the robot has moved ``keyframe_distance`` or turned
``keyframe_angle`` from it (`localizers.fusion.FusionParams`).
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
    keyframe_reached,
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
        self._noise = NoiseScale(self.params.noise_window)
        points, beams = scan_points(scan)
        self._covariance = np.zeros((3, 3))  # the last estimate's
        self._keyframe(points, beams, self._extract(points, beams), pose, self._covariance)

    def _keyframe(self, points: NDArray[np.float64], beams: NDArray[np.intp],
                  segments: tuple[LineSegment, ...], pose: Pose2D, cov: NDArray[np.float64]
                  ) -> None:
        """Make a scan (its points, beams, segments; the robot's pose and covariance at
        it) the reference of the next updates."""
        self._points, self._beams, self._segments = points, beams, segments
        self._kf_pose, self._kf_cov = pose, cov
        self._since, self._since_cov = Pose2D(), np.zeros((3, 3))  # odometry since it

    @abstractmethod
    def _extract(self, points: NDArray[np.float64], beams: NDArray[np.intp]
                 ) -> tuple[LineSegment, ...]:
        """The line features of a scan's valid points (in beam order) and beam indices."""

    @abstractmethod
    def _solve(self, q: NDArray[np.float64], p: NDArray[np.float64], prior: Pose2D
               ) -> tuple[Pose2D | None, dict[str, Any]]:
        """The motion with ``q ~ R p + T`` (None: the solver found none) and
        method-specific figures for ``info``."""

    def _carry(self, odom: Pose2D | None, points: NDArray[np.float64],
               beams: NDArray[np.intp], segments: tuple[LineSegment, ...], reason: str,
               **extra: Any) -> Estimate:
        """The ``ok=False`` estimate: the last pose moved by ``odom``; the scan becomes the
        keyframe."""
        cov = self._covariance
        if odom is not None:
            cov = propagate(self._pose, cov, odom, odometry_covariance(odom, self.params))
        est = self.carry_forward(odom, reason, covariance=cov, features=segments, **extra)
        self._keyframe(points, beams, segments, est.pose, cov)
        self._covariance = cov
        return est

    def _update(self, scan: Scan, odom: Pose2D | None) -> Estimate:
        params: LineMatchingParams = self.params
        odom = odom if params.use_odometry else None
        previous, prev_points, prev_beams = self._segments, self._points, self._beams
        if odom is not None:  # the odometry since the keyframe, in the keyframe's robot frame
            self._since_cov = propagate(self._since, self._since_cov, odom,
                                        odometry_covariance(odom, params))
            self._since = self._since.compose(odom)
        points, beams = scan_points(scan)
        segments = self._extract(points, beams)
        info: dict[str, Any] = {"n_features": len(segments)}
        mount = params.laser_mount
        prior = sensor_motion(self._since, mount)

        def carry(reason: str) -> Estimate:
            return self._carry(odom, points, beams, segments, reason, info=info)

        if len(segments) < 2 or len(previous) < 2:
            return carry(f"too few line features ({len(previous)} before, {len(segments)} now)")
        assoc = distance_angle(previous, segments, params.association, prior, self._rng)
        if assoc is None:
            return carry("no distance & angle association")
        if params.pairs == "end_points":
            q, p = end_point_pairs(previous, segments, assoc)
        else:
            q, p = matched_point_pairs(previous, segments, assoc, prior, params.point_spacing)
        delta, solve_info = self._solve(q, p, prior)
        info.update(solve_info, pairs=assoc.pairs, laser_delta=delta)  # sensor motion
        if delta is None:
            return carry("the transform fit found too few inliers")
        if math.hypot(delta.x - prior.x, delta.y - prior.y) > params.max_jump:
            return carry(f"estimated motion {delta} is more than max_jump={params.max_jump} m "
                         f"from the prior {prior}")
        rms = [(segment_rms(prev_points, prev_beams, previous[i]),
                segment_rms(points, beams, segments[j])) for i, j in assoc.pairs]
        laser_info = line_information(previous, segments, assoc.pairs, delta, rms, params)
        unobservable = () if assoc.crossing else (
            unobservable_axis(segments[assoc.pairs[0][1]].transformed(Pose2D(0, 0, mount.theta))),)
        fusing = odom is not None and params.fuse
        if fusing:
            fused = fuse(prior.as_array(), self._since_cov, delta.as_array(), laser_info,
                         params.gate_probability, self._noise.factors)
            self._noise.add(fused.samples)
            info.update(chi2=fused.chi2, dof=fused.dof, noise_factors=tuple(self._noise.factors))
            if not fused.accepted:
                return carry(f"laser estimate inconsistent with odometry (chi2 {fused.chi2:.1f} "
                             f"on {fused.dof} dof)")
            delta, delta_cov = Pose2D.from_array(fused.x), fused.covariance
        elif odom is not None:  # the odometry fills the directions the laser does not fix
            delta_cov = np.linalg.inv(laser_info + np.linalg.inv(self._since_cov))
        else:
            delta_cov = laser_covariance(laser_info)
        info["delta"] = delta  # the sensor's motion since the keyframe
        motion = robot_motion(delta, mount)
        cov = propagate(self._kf_pose, self._kf_cov, motion, delta_cov)
        pose = self._kf_pose.compose(motion)
        self._covariance = cov
        if not fusing or keyframe_reached(motion, params):
            self._keyframe(points, beams, segments, pose, cov)
        return Estimate(pose=pose, features=segments, unobservable=unobservable, info=info,
                        covariance=cov)
