"""`ICPLocalizer` ("icp"): robust point-to-line ICP with an odometry prior.

The baseline a practitioner would pick instead of the thesis's feature matchers. Each
update matches the scan's points against a reference in the world frame:

* ``reference="keyframes"`` (default): the last ``submap_scans`` keyframe scans placed at
  their estimated poses; with 1 and keyframes at every scan this is plain scan-to-scan
  ICP, with more it is scan-to-submap matching, which drifts far less;
* ``reference="map"``: a persistent point map. After each match the scan's points farther
  than ``map_spacing_m`` from the map are added to it, so the first visit of a place
  stays its map and a revisit is matched against it (drift is undone on return, with no
  pose graph). Without loop closing this is fragile: a revisit with more drift than the
  gate leaves a doubled map. On the Intel log it scored 0.06 m over all relations with
  ``map_spacing_m=0.15`` but 0.4-1.9 m with 0.12, 0.2 or other keyframe spacings; the
  loop-closing ``icp_graph`` (`localizers.icp_graph`) is the robust choice.

Correspondences are the nearest reference points within a gate that shrinks over the
iterations, facing the sensor; residuals are point-to-line distances along the reference
normals, weighted by a Cauchy kernel (outlier rejection for doors, people, clutter). The
odometry increment is both the initial guess and a Gaussian prior; directions the scan
cannot see (a featureless corridor's length, one wall) are taken from the odometry
prediction alone (solution remapping in `localizers.icp_core.icp_solve`) and listed in
``Estimate.unobservable`` (robot frame); the other directions still come from the scan,
so such an estimate is ``ok`` (as for the line-matching localizers).

Kernels: `localizers.icp_core` (numba).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from corridor_env.config import require_in, require_non_negative, require_positive, require_range
from corridor_env.geometry import Pose2D, Scan
from localizers.base import Estimate, Localizer
from localizers.icp_core import (
    GRID_CELL_OF_GATE,
    build_grid,
    first_in_cell,
    icp_solve,
    nearest_distances,
    scan_normals,
)
from localizers.mounting import as_mount, sensor_motion

__all__ = ["ICPLocalizer", "ICPParams"]

_AXES = ("x", "y", "theta")


@dataclass(frozen=True)
class ICPParams:
    """Parameters of `ICPLocalizer` (SI units).

    Reference: ``reference`` is ``"keyframes"`` or ``"map"`` (see the module docstring).
    A scan becomes a keyframe when the pose moved ``keyframe_distance_m`` [m] or turned
    ``keyframe_angle_rad`` [rad] since the last one (0 and 0: every scan); the keyframe
    reference holds the last ``submap_scans`` of them; the map adds a keyframe's points
    farther than ``map_spacing_m`` [m] from every map point. After ``max_failures``
    failed updates in a row the scan is put into the reference at the carried-forward pose,
    so tracking restarts. Points: beams beyond ``max_range_m`` [m] are dropped; reference
    normals come from ``normal_half_window`` neighbours either side, not across gaps over
    ``normal_max_gap_m`` [m], on locally straight surfaces (eigenvalue ratio at most
    ``normal_max_flatness``), each fit reaching at least ``normal_radius_m`` [m] either
    side where the gaps allow. Solve: gate from ``gate_start_m`` down to ``gate_end_m``
    [m] by ``gate_decay`` per iteration, at most ``max_iterations``; Cauchy kernel scale
    ``kernel_m`` [m]; range noise ``sigma_m`` [m]; stop below ``tol_m`` [m] and
    ``tol_rad`` [rad]. Prior: odometry increment noise ``odom_sigma_m`` [m] +
    ``odom_sigma_per_m`` per metre moved, ``odom_sigma_rad`` [rad] + ``odom_sigma_per_rad``
    per radian turned. Acceptance: at least ``min_points`` valid points, a share of at
    least ``min_matched_fraction`` matched; a direction whose scan information
    (eigenvalue) is below ``min_information`` [1/m^2] is unobservable and taken from the
    odometry prediction. ``reference_spacing_m`` [m] (0: off) keeps one reference point
    per cell of that size, the newest keyframe's, so that the neighbour search does not
    pay for many overlapping keyframes' points on the same wall. ``laser_mount``: the
    scanner's pose on the robot (Pose2D or (x [m], y [m], theta [rad])); scans are in its
    frame, estimates are robot poses.

    The defaults (a submap of the last 5 keyframes, one every 0.2 m or 0.1 rad) are
    scan-to-submap matching. Plain scan-to-scan (``submap_scans=1``,
    ``keyframe_distance_m=0``, ``keyframe_angle_rad=0``) drifts more than odometry on the
    simulated LMS 200: its per-beam systematic range offsets (up to 4 cm, the same in
    every scan) give every increment between two nearby scans the same small bias
    (~1 mrad per 5 cm step in a corridor), which adds up over hundreds of updates; a
    keyframe 0.2 m back decorrelates the offsets and is matched 4x less often.
    """

    reference: str = "keyframes"
    submap_scans: int = 5
    keyframe_distance_m: float = 0.2
    keyframe_angle_rad: float = 0.1
    map_spacing_m: float = 0.15
    max_failures: int = 3
    max_range_m: float = 40.0
    normal_half_window: int = 3
    normal_radius_m: float = 0.3
    normal_max_gap_m: float = 0.25
    normal_max_flatness: float = 0.1
    gate_start_m: float = 0.5
    gate_end_m: float = 0.15
    gate_decay: float = 0.7
    max_iterations: int = 30
    kernel_m: float = 0.05
    sigma_m: float = 0.02
    tol_m: float = 1e-5
    tol_rad: float = 1e-5
    odom_sigma_m: float = 0.02
    odom_sigma_per_m: float = 0.1
    odom_sigma_rad: float = 0.02
    odom_sigma_per_rad: float = 0.1
    min_points: int = 20
    min_matched_fraction: float = 0.3
    min_information: float = 1e3
    reference_spacing_m: float = 0.0
    laser_mount: Pose2D = Pose2D()

    def __post_init__(self) -> None:
        as_mount(self)
        require_in(self, "reference", ("keyframes", "map"))
        for name in ("submap_scans", "max_failures", "normal_half_window", "max_iterations",
                     "min_points"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
                raise ValueError(f"ICPParams.{name} must be an integer >= 1, got {value!r}")
        require_positive(self, "map_spacing_m", "max_range_m", "normal_max_gap_m",
                         "gate_start_m", "gate_end_m", "kernel_m", "sigma_m", "tol_m",
                         "tol_rad", "odom_sigma_m", "odom_sigma_rad")
        require_non_negative(self, "normal_radius_m", "keyframe_distance_m", "reference_spacing_m",
                             "keyframe_angle_rad",
                             "odom_sigma_per_m", "odom_sigma_per_rad", "min_information")
        require_range(self, "normal_max_flatness", 0.0, 1.0)
        require_range(self, "gate_decay", 0.0, 1.0)
        require_range(self, "min_matched_fraction", 0.0, 1.0)
        if self.gate_end_m > self.gate_start_m:
            raise ValueError(f"ICPParams.gate_end_m ({self.gate_end_m}) must be <= gate_start_m "
                             f"({self.gate_start_m})")


class ICPLocalizer(Localizer):
    """Point-to-line ICP against a submap of keyframes or a persistent point map."""

    name = "icp"
    Params = ICPParams

    # -- reference ----------------------------------------------------------------------
    def scan_points(self, scan: Scan) -> np.ndarray:
        """The scan's valid points within ``max_range_m``, sensor frame, beam order."""
        with np.errstate(invalid="ignore"):
            keep = scan.valid & (np.asarray(scan.ranges) <= self.params.max_range_m)
        r = np.asarray(scan.ranges)[keep]
        a = scan.angles[keep]
        return np.column_stack((r * np.cos(a), r * np.sin(a)))

    def _insert(self, points: np.ndarray, pose: Pose2D) -> None:
        """Make the scan ``points`` at sensor pose ``pose`` a keyframe and rebuild the
        reference."""
        p = self.params
        normals, ok = scan_normals(points, p.normal_half_window, p.normal_radius_m,
                                   p.normal_max_gap_m, p.normal_max_flatness)
        c, s = math.cos(pose.theta), math.sin(pose.theta)
        world = pose.transform_points(points[ok])
        world_normals = normals[ok] @ np.array([[c, s], [-s, c]])
        self._keyframe_pose = pose
        self._failures = 0
        if p.reference == "keyframes":
            self._pieces.append((world, world_normals))
        elif self._ref.shape[0] > 0 and world.shape[0] > 0:
            far = (nearest_distances(world, self._ref, *self._grid, p.map_spacing_m)
                   > p.map_spacing_m)
            self._pieces.append((world[far], world_normals[far]))
        else:
            self._pieces.append((world, world_normals))
        self._rebuild()

    def _rebuild(self) -> None:
        self._ref = np.concatenate([w for w, _ in self._pieces])
        self._nrm = np.concatenate([n for _, n in self._pieces])
        if self.params.reference_spacing_m > 0.0 and self._ref.shape[0] > 0:
            # newest first: the keyframe taken nearest to the pose being matched wins
            keep = first_in_cell(self._ref[::-1], self.params.reference_spacing_m)[::-1]
            self._ref, self._nrm = self._ref[keep], self._nrm[keep]
        if self._ref.shape[0] > 0:
            self._grid = build_grid(self._ref, GRID_CELL_OF_GATE * self.params.gate_end_m)

    def move_frame(self, transform: Pose2D) -> None:
        """Re-express everything in a corrected world frame: the pose, the keyframes and
        the reference are mapped by ``transform`` (new world <- old world), e.g. after a
        pose-graph optimization moved the map."""
        if self._reference is None:
            raise RuntimeError("move_frame called before reset")
        c, s = math.cos(transform.theta), math.sin(transform.theta)
        rot_t = np.array([[c, s], [-s, c]])
        pieces = [(transform.transform_points(w) if w.size else w, n @ rot_t)
                  for w, n in self._pieces]
        self._pieces.clear()
        self._pieces.extend(pieces)
        self._pose = transform.compose(self._pose)
        self._keyframe_pose = transform.compose(self._keyframe_pose)
        self._rebuild()

    def _reset(self, scan: Scan, pose: Pose2D) -> None:
        p = self.params
        self._pieces: deque[tuple[np.ndarray, np.ndarray]] | list[tuple[np.ndarray, np.ndarray]]
        self._pieces = deque(maxlen=p.submap_scans) if p.reference == "keyframes" else []
        self._ref = np.zeros((0, 2))
        self._mount_inverse = p.laser_mount.inverse()
        self._insert(self.scan_points(scan), pose.compose(p.laser_mount))

    # -- update -------------------------------------------------------------------------
    def _prior(self, odom: Pose2D | None) -> np.ndarray:
        """Information (3 x 3) of the predicted sensor pose from its increment ``odom``;
        the position part is isotropic, so it is the same in the sensor and the world
        frame."""
        if odom is None:
            return np.zeros((3, 3))
        p = self.params
        s_xy = p.odom_sigma_m + p.odom_sigma_per_m * math.hypot(odom.x, odom.y)
        s_th = p.odom_sigma_rad + p.odom_sigma_per_rad * abs(odom.theta)
        return np.diag([1.0 / s_xy**2, 1.0 / s_xy**2, 1.0 / s_th**2])

    def _fail(self, points: np.ndarray, odom: Pose2D | None, reason: str,
              **extra: object) -> Estimate:
        """Carry the pose forward; after too many failures restart the reference here."""
        est = self.carry_forward(odom, reason, **extra)
        self._failures += 1
        if self._failures >= self.params.max_failures and points.shape[0] >= self.params.min_points:
            if self.params.reference == "keyframes":
                self._pieces.clear()
            self._insert(points, est.pose.compose(self.params.laser_mount))
        return est

    def _update(self, scan: Scan, odom: Pose2D | None) -> Estimate:
        p = self.params
        points = self.scan_points(scan)
        if points.shape[0] < p.min_points:
            return self._fail(points, odom, f"only {points.shape[0]} valid beams (need "
                                            f"{p.min_points})")
        if self._ref.shape[0] < p.min_points:
            return self._fail(points, odom, f"the reference has only {self._ref.shape[0]} "
                                            f"usable points")
        robot = self._pose if odom is None else self._pose.compose(odom)
        guess = robot.compose(p.laser_mount).as_array()  # the sensor's predicted pose
        prior = self._prior(None if odom is None else sensor_motion(odom, p.laser_mount))
        x, _, matched, iterations, residual, values, vectors = icp_solve(
            points, self._ref, self._nrm, *self._grid, guess, guess, prior, p.gate_start_m,
            p.gate_end_m, p.gate_decay, p.kernel_m, p.sigma_m, p.max_iterations, p.tol_m,
            p.tol_rad, p.min_information)
        info = {"matched": int(matched), "points": int(points.shape[0]),
                "iterations": int(iterations), "mean_residual_m": float(residual)}
        if not (math.isfinite(x[0]) and math.isfinite(x[1]) and math.isfinite(x[2])):
            return self._fail(points, odom, "ICP diverged (non-finite pose)", info=info)
        share = matched / points.shape[0]
        if share < p.min_matched_fraction:
            return self._fail(points, odom, f"ICP matched only {share:.0%} of the points "
                                            f"(need {p.min_matched_fraction:.0%})", info=info)
        sensor = Pose2D(x[0], x[1], x[2])
        pose = sensor.compose(self._mount_inverse)
        unobservable = self._unobservable(values, vectors, pose.theta)
        self._failures = 0
        moved = sensor.relative_to(self._keyframe_pose)
        if (math.hypot(moved.x, moved.y) >= p.keyframe_distance_m
                or abs(moved.theta) >= p.keyframe_angle_rad):
            self._insert(points, sensor)
        return Estimate(pose=pose, unobservable=unobservable, info=info)

    def _unobservable(self, values: np.ndarray, vectors: np.ndarray,
                      theta: float) -> tuple[str, ...]:
        """Robot-frame axes (robot heading ``theta`` [rad]) dominating the eigenvectors
        ``vectors`` (columns, world frame) of the scan information whose eigenvalues
        ``values`` are below ``min_information``: the directions `icp_solve` took from the
        odometry prediction."""
        if values[0] >= self.params.min_information:  # ascending: none is weak
            return ()
        weak = vectors[:, values < self.params.min_information]
        c, s = math.cos(theta), math.sin(theta)
        robot = np.vstack([c * weak[0] + s * weak[1], -s * weak[0] + c * weak[1], weak[2]])
        axes = {_AXES[int(np.argmax(np.abs(robot[:, k])))] for k in range(weak.shape[1])}
        return tuple(a for a in _AXES if a in axes)
