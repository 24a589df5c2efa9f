"""`ICPGraphLocalizer` ("icp_graph"): scan-to-submap ICP plus loop closing in a pose graph.

Tracking is the scan-to-submap `ICPLocalizer`. Every ``node_distance_m`` (or
``node_angle_rad``) the current scan becomes a graph node, chained to the previous node
by the tracked relative motion. A new node is also matched (point-to-line ICP) against the
scans of an older node nearby (at least ``loop_min_age_nodes`` nodes older, within
``loop_radius_m``) and its neighbours; a match that lines up well (``loop_min_matched``
share matched, mean residual under ``loop_max_residual_m``, every direction observable)
adds a loop-closing edge, and the graph is optimized (`localizers.pose_graph`, Cauchy
weights on loop edges). The tracker then moves to the corrected frame.

`Estimate.pose` is the online estimate at each scan. ``refined_trajectory()`` gives the
poses of every scan so far from the optimized graph (each scan hangs off its node), which
is how SLAM methods are scored on relations (Kuemmerle et al. 2009).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from corridor_env.config import require_positive, require_range
from corridor_env.geometry import Pose2D, Scan, compose_arrays, relative_arrays
from localizers.base import Estimate, Localizer
from localizers.icp import ICPLocalizer, ICPParams
from localizers.icp_core import build_grid, icp_solve, scan_normals
from localizers.mounting import as_mount, robot_motion
from localizers.pose_graph import optimize

__all__ = ["ICPGraphLocalizer", "ICPGraphParams"]


@dataclass(frozen=True)
class ICPGraphParams:
    """Parameters of `ICPGraphLocalizer` (SI units).

    Tracking: ``submap_scans``, ``keyframe_distance_m`` [m], ``keyframe_angle_rad`` [rad]
    and ``normal_radius_m`` [m] as in `ICPParams` (the other ICP settings keep their
    defaults). The 20-keyframe submap already averages the simulated LMS 200's per-beam
    offsets, so the normal fits need less reach than `ICPParams`' 0.3 m; 0.15 m keeps the
    Intel log at 0.015 m over all relations (0.3 m: 0.016, max 0.12 m instead of 0.10). Graph: a node every
    ``node_distance_m`` [m] or ``node_angle_rad`` [rad]; chain edges with standard
    deviations ``chain_sigma_m`` [m] and ``chain_sigma_rad`` [rad] per node step, loop edges
    ``loop_sigma_m``, ``loop_sigma_rad``, Cauchy scale ``loop_robust`` (Mahalanobis).
    Loops: candidates at least ``loop_min_age_nodes`` nodes older within ``loop_radius_m``
    [m], matched against ``loop_window_nodes`` nodes either side of the candidate with the
    gate starting at ``loop_gate_m`` [m]; accepted with a matched share of at least
    ``loop_min_matched`` and a mean residual of at most ``loop_max_residual_m`` [m].
    ``laser_mount``: the scanner's pose on the robot (as in `ICPParams`); the graph's
    nodes are robot poses.
    """

    submap_scans: int = 20
    keyframe_distance_m: float = 0.1
    keyframe_angle_rad: float = 0.05
    normal_radius_m: float = 0.15
    node_distance_m: float = 1.0
    node_angle_rad: float = 0.5
    chain_sigma_m: float = 0.02
    chain_sigma_rad: float = 0.005
    loop_sigma_m: float = 0.05
    loop_sigma_rad: float = 0.01
    loop_robust: float = 3.0
    loop_min_age_nodes: int = 30
    loop_radius_m: float = 3.0
    loop_window_nodes: int = 3
    loop_gate_m: float = 1.0
    loop_min_matched: float = 0.7
    loop_max_residual_m: float = 0.03
    laser_mount: Pose2D = Pose2D()

    def __post_init__(self) -> None:
        as_mount(self)
        for name in ("submap_scans", "loop_min_age_nodes", "loop_window_nodes"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
                raise ValueError(f"ICPGraphParams.{name} must be an integer >= 1, got {value!r}")
        require_positive(self, "node_distance_m", "node_angle_rad", "chain_sigma_m",
                         "chain_sigma_rad", "loop_sigma_m", "loop_sigma_rad", "loop_robust",
                         "loop_radius_m", "loop_gate_m", "loop_max_residual_m")
        require_range(self, "loop_min_matched", 0.0, 1.0)
        ICPParams(submap_scans=self.submap_scans, keyframe_distance_m=self.keyframe_distance_m,
                  keyframe_angle_rad=self.keyframe_angle_rad, normal_radius_m=self.normal_radius_m)


_TRACKING = {f.name for f in fields(ICPParams)}


class ICPGraphLocalizer(Localizer):
    """Scan-to-submap ICP tracking with pose-graph loop closing."""

    name = "icp_graph"
    Params = ICPGraphParams

    def _reset(self, scan: Scan, pose: Pose2D) -> None:
        p = self.params
        tracking = {f.name: getattr(p, f.name) for f in fields(p) if f.name in _TRACKING}
        self._tracker = ICPLocalizer(**tracking)
        self._tracker.reset(scan, pose)
        self._icp = self._tracker.params
        self._nodes = [pose.as_array()]
        self._node_scans = [self._local(scan)]
        self._edges: list[tuple[int, int, np.ndarray, bool]] = []
        self._scan_node = [0]
        self._scan_offset = [np.zeros(3)]
        self.loops = 0

    def _local(self, scan: Scan) -> tuple[np.ndarray, np.ndarray]:
        """Points and normals of a scan in its own frame (normals only where defined)."""
        points = self._tracker.scan_points(scan)
        icp = self._icp
        normals, ok = scan_normals(points, icp.normal_half_window, icp.normal_radius_m,
                                   icp.normal_max_gap_m, icp.normal_max_flatness)
        return points, np.where(ok[:, None], normals, np.nan)

    def _update(self, scan: Scan, odom: Pose2D | None) -> Estimate:
        est = self._tracker.update(scan, odom)
        pose = est.pose
        last = Pose2D.from_array(self._nodes[-1])
        moved = pose.relative_to(last)
        p = self.params
        if est.ok and (math.hypot(moved.x, moved.y) >= p.node_distance_m
                       or abs(moved.theta) >= p.node_angle_rad):
            pose = self._add_node(scan, pose, moved)
        node = len(self._nodes) - 1
        self._scan_node.append(node)
        self._scan_offset.append(pose.relative_to(Pose2D.from_array(self._nodes[node])).as_array())
        info = dict(est.info, nodes=len(self._nodes), loops=self.loops)
        return Estimate(pose=pose, ok=est.ok, reason=est.reason, unobservable=est.unobservable,
                        info=info)

    def _add_node(self, scan: Scan, pose: Pose2D, moved: Pose2D) -> Pose2D:
        i = len(self._nodes)
        self._nodes.append(pose.as_array())
        self._node_scans.append(self._local(scan))
        self._edges.append((i - 1, i, moved.as_array(), False))
        loop = self._close_loop(i)
        if loop is None:
            return pose
        self._edges.append(loop)
        self.loops += 1
        before = Pose2D.from_array(self._nodes[i])
        self._optimize()
        after = Pose2D.from_array(self._nodes[i])
        correction = after.compose(before.inverse())  # new world <- old world
        self._tracker.move_frame(correction)
        return after

    def _close_loop(self, i: int) -> tuple[int, int, np.ndarray, bool] | None:
        p = self.params
        nodes = compose_arrays(np.asarray(self._nodes), p.laser_mount.as_array())  # sensors
        old = i - p.loop_min_age_nodes
        if old <= 0:
            return None
        d = np.hypot(nodes[:old, 0] - nodes[i, 0], nodes[:old, 1] - nodes[i, 1])
        j = int(np.argmin(d))
        if d[j] > p.loop_radius_m:
            return None
        window = range(max(0, j - p.loop_window_nodes), min(old, j + p.loop_window_nodes + 1))
        rel = relative_arrays(nodes[list(window)], nodes[j])
        ref, nrm = [], []
        for k, r in zip(window, rel, strict=True):
            pts, normals = self._node_scans[k]
            good = ~np.isnan(normals[:, 0])
            frame = Pose2D.from_array(r)
            c, s = math.cos(frame.theta), math.sin(frame.theta)
            ref.append(frame.transform_points(pts[good]))
            nrm.append(normals[good] @ np.array([[c, s], [-s, c]]))
        ref_a, nrm_a = np.concatenate(ref), np.concatenate(nrm)
        src = self._node_scans[i][0]
        if ref_a.shape[0] < self._icp.min_points or src.shape[0] < self._icp.min_points:
            return None
        guess = relative_arrays(nodes[i], nodes[j])
        icp = self._icp
        x, h, matched, _, residual = icp_solve(
            src, ref_a, nrm_a, *build_grid(ref_a, p.loop_gate_m), guess, guess, np.zeros((3, 3)),
            p.loop_gate_m, icp.gate_end_m, icp.gate_decay, icp.kernel_m, icp.sigma_m,
            icp.max_iterations, icp.tol_m, icp.tol_rad, 0.0)
        if (not np.all(np.isfinite(x)) or matched < p.loop_min_matched * src.shape[0]
                or residual > p.loop_max_residual_m
                or np.linalg.eigvalsh(h)[0] < icp.min_information):
            return None
        return (j, i, robot_motion(Pose2D.from_array(x), p.laser_mount).as_array(), True)

    def _optimize(self) -> None:
        p = self.params
        a = np.array([e[0] for e in self._edges])
        b = np.array([e[1] for e in self._edges])
        z = np.array([e[2] for e in self._edges])
        loop = np.array([e[3] for e in self._edges])
        chain_w = [1 / p.chain_sigma_m**2, 1 / p.chain_sigma_m**2, 1 / p.chain_sigma_rad**2]
        loop_w = [1 / p.loop_sigma_m**2, 1 / p.loop_sigma_m**2, 1 / p.loop_sigma_rad**2]
        w = np.where(loop[:, None], loop_w, chain_w)
        x = optimize(np.asarray(self._nodes), a, b, z, w, np.where(loop, p.loop_robust, 0.0))
        self._nodes = list(x)

    def refined_trajectory(self) -> np.ndarray:
        """Poses (N, 3) of the reset scan and every update so far, from the optimized graph."""
        nodes = np.asarray(self._nodes)
        return compose_arrays(nodes[np.asarray(self._scan_node)], np.asarray(self._scan_offset))
