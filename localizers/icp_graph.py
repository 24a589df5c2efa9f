"""`ICPGraphLocalizer` ("icp_graph"): scan-to-submap ICP plus loop closing in a pose graph.

Tracking is the scan-to-submap `ICPLocalizer`. Every ``node_distance_m`` (or
``node_angle_rad``) the current scan becomes a graph node, chained to the previous node
by the tracked relative motion. Loop closing (`localizers.loop_closure`):

1. **candidates**: older nodes (at least ``loop_min_age_nodes`` back) whose estimated
   position lies inside the new node's search region, which grows with the uncertainty
   the graph accumulates between the two (``loop_search_m + loop_drift * sum sigma``:
   the chain edges' position standard deviations summed along the least uncertain graph
   path, accepted loop edges counting nothing), at most
   ``loop_candidates`` per node, closest relative to their region first;
2. **search**: a correlative branch-and-bound match of the new scan against the older
   node's submap over that whole region (no initial guess needed);
3. **verification**: no near-equal runner-up (repeated corridors), ICP refinement that
   agrees, enough matched points, a small residual, every direction observable;
4. **back end**: the loop edge joins the graph with Dynamic Covariance Scaling
   (`localizers.pose_graph`), so a false loop the rest of the graph contradicts loses its
   pull; once the optimization has converged, loop edges still inconsistent (squared
   error above ``loop_outlier_chi2``) are removed and the graph is optimized again.

Real time: an update does at most one bounded piece of background work: one Gauss-Newton
iteration of the graph, or one step of a candidate's search (building its grid, a batch
of rotations within ``loop_search_budget``, or the verification). After each iteration the
tracker moves to the corrected frame. ``refined_trajectory()`` finishes the pending work
first, then gives the poses of every scan from the optimized graph (each scan hangs off
its node), which is how SLAM methods are scored on relations (Kuemmerle et al. 2009).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, fields

import numpy as np

from corridor_env.config import require_positive, require_range
from corridor_env.geometry import Pose2D, Scan, compose_arrays, relative_arrays
from localizers.base import Estimate, Localizer, LoopClosure
from localizers.icp import ICPLocalizer, ICPParams
from localizers.icp_core import scan_normals
from localizers.loop_closure import LoopJob, LoopSettings, path_lengths, search_window
from localizers.mounting import as_mount, robot_motion
from localizers.pose_graph import LDLSolver, edge_chi2, edge_errors, gauss_newton_step

__all__ = ["ICPGraphLocalizer", "ICPGraphParams"]


@dataclass(frozen=True)
class ICPGraphParams:
    """Parameters of `ICPGraphLocalizer` (SI units), each with the physical reason for its
    default.

    Tracking: ``submap_scans``, ``keyframe_distance_m`` [m], ``keyframe_angle_rad`` [rad],
    ``normal_radius_m`` [m] and ``reference_spacing_m`` [m] as in `ICPParams` (the other
    ICP settings keep their defaults); a 20-keyframe submap averages the LMS 200's
    per-beam offsets, so the normal fits need less reach than `ICPParams`' 0.3 m. Its 20
    overlapping keyframes put 10-20 points per centimetre on a near wall (a 0.5 deg
    scanner), which the neighbour search pays for in every iteration;
    ``reference_spacing_m`` 0.02 keeps the newest point per 2 cm cell (FR079: median
    update 6.8 -> 1.7 ms, the relations within 0.5 mm on Intel, ACES and FR079) but
    averages fewer keyframes, and on the simulated 1 deg scanner the short aliased loop
    drifts more (mean ATE 0.088 -> 0.127 m over 12 seeds), so it is off by default.

    Graph: a node every ``node_distance_m`` [m] or ``node_angle_rad`` [rad]; chain edges
    with standard deviations ``chain_sigma_m`` [m] and ``chain_sigma_rad`` [rad] per node
    step (scan-to-submap drift, about 1-2 % of the distance), plus, along a robot axis
    the tracker could not observe (a corridor's length) for a share of the step's
    updates, that share of the odometry error (`ICPParams.odom_sigma_per_m`,
    ``odom_sigma_per_rad`` times the step), so a loop's correction goes where the
    drift came from; loop edges ``loop_sigma_m``,
    ``loop_sigma_rad`` (a scan-to-submap match at a few cm range noise) with the DCS
    prior ``loop_dcs_phi`` (1: Agarwal et al.'s choice); after convergence loop edges
    with a squared Mahalanobis error above ``loop_outlier_chi2`` (the chi-square(3)
    99.9 % point) are removed.

    Candidates: older by at least ``loop_min_age_nodes`` nodes (so the two submaps do not
    share scans); search region ``loop_search_m`` [m] + ``loop_drift`` (3: sigmas) x the
    summed chain position sigmas [m] (a linear sum: drift is partly systematic, e.g. an
    odometry scale error along a corridor), capped at ``loop_search_max_m`` [m] (20 m:
    wide enough that the aliases of repeated structure fall inside it and are seen by the
    ambiguity test, rather than only one of them), and ``loop_search_rad`` [rad] +
    ``loop_drift_rad_per_m`` [rad/m] x the path length [m], capped at pi; at
    most ``loop_candidates`` per node, at most ``loop_queue`` waiting (the oldest are
    dropped); the older node's submap is its scan and ``loop_window_nodes`` nodes either
    side, within ``loop_max_range_m`` [m] (indoor ranges; farther points only shrink
    the rotation step).

    Search: a grid of ``loop_resolution_m`` [m] (its likelihood sigma too), accepted from
    a score of ``loop_min_score`` (mean likelihood of the scan's points); rejected when
    the best pose at least ``loop_ambiguity_m`` [m] away scores above
    ``loop_max_ambiguity`` times the winner (repeated structure; a corridor's length);
    ``loop_search_budget`` coarsest-level point look-ups per update (bounds the work of
    one search step: a batch of rotations). Verification: ICP from the
    correlative pose with the gate starting at ``loop_gate_m`` [m] (two grid cells);
    rejected if it moves more than ``loop_max_disagreement_m`` [m] or
    ``loop_max_disagreement_rad`` [rad] from it, matches less than ``loop_min_matched``
    of the points, or leaves a mean residual over ``loop_max_residual_m`` [m] (about 2x
    the range noise plus submap blur), or if any direction's information is below
    `ICPParams.min_information`.

    Back end: a loop that moves its node by more than half ``loop_search_m`` is optimized
    at once, smaller ones once ``graph_batch_loops`` wait (each optimization is a few
    Gauss-Newton iterations, one per update); ``graph_tol`` [m or rad] (1 mm) ends it. ``laser_mount``: the
    scanner's pose on the robot (as in `ICPParams`); the graph's nodes are robot poses.
    """

    submap_scans: int = 20
    keyframe_distance_m: float = 0.1
    keyframe_angle_rad: float = 0.05
    normal_radius_m: float = 0.15
    reference_spacing_m: float = 0.0
    node_distance_m: float = 1.0
    node_angle_rad: float = 0.5
    chain_sigma_m: float = 0.02
    chain_sigma_rad: float = 0.005
    loop_sigma_m: float = 0.05
    loop_sigma_rad: float = 0.01
    loop_dcs_phi: float = 1.0
    loop_outlier_chi2: float = 16.27
    loop_min_age_nodes: int = 10
    loop_search_m: float = 0.5
    loop_drift: float = 3.0
    loop_search_max_m: float = 20.0
    loop_search_rad: float = 0.1
    loop_drift_rad_per_m: float = 0.005
    loop_candidates: int = 2
    loop_queue: int = 8
    loop_window_nodes: int = 3
    loop_max_range_m: float = 20.0
    loop_resolution_m: float = 0.1
    loop_min_score: float = 0.5
    loop_ambiguity_m: float = 1.0
    loop_max_ambiguity: float = 0.9
    loop_search_budget: int = 100_000
    loop_gate_m: float = 0.3
    loop_max_disagreement_m: float = 0.3
    loop_max_disagreement_rad: float = 0.1
    loop_min_matched: float = 0.6
    loop_max_residual_m: float = 0.04
    graph_batch_loops: int = 10
    graph_tol: float = 1e-3
    laser_mount: Pose2D = Pose2D()

    def __post_init__(self) -> None:
        as_mount(self)
        for name in ("submap_scans", "loop_min_age_nodes", "loop_window_nodes",
                     "loop_candidates", "loop_queue", "loop_search_budget",
                     "graph_batch_loops"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
                raise ValueError(f"ICPGraphParams.{name} must be an integer >= 1, got {value!r}")
        require_positive(self, "node_distance_m", "node_angle_rad", "chain_sigma_m",
                         "chain_sigma_rad", "loop_sigma_m", "loop_sigma_rad", "loop_dcs_phi",
                         "loop_outlier_chi2", "loop_search_m", "loop_drift",
                         "loop_search_max_m", "loop_search_rad", "loop_drift_rad_per_m",
                         "loop_max_range_m", "loop_resolution_m", "loop_ambiguity_m",
                         "loop_gate_m", "loop_max_disagreement_m", "loop_max_disagreement_rad",
                         "loop_max_residual_m", "graph_tol")
        for name in ("loop_min_matched", "loop_min_score", "loop_max_ambiguity"):
            require_range(self, name, 0.0, 1.0)
        if self.loop_min_age_nodes <= 2 * self.loop_window_nodes:
            raise ValueError(f"ICPGraphParams.loop_min_age_nodes ({self.loop_min_age_nodes}) "
                             f"must exceed 2 * loop_window_nodes ({self.loop_window_nodes})")
        ICPParams(submap_scans=self.submap_scans, keyframe_distance_m=self.keyframe_distance_m,
                  keyframe_angle_rad=self.keyframe_angle_rad, normal_radius_m=self.normal_radius_m,
                  reference_spacing_m=self.reference_spacing_m)


_TRACKING = {f.name for f in fields(ICPParams)}


@dataclass
class _Edge:
    a: int
    b: int
    z: np.ndarray
    sigma: np.ndarray  # standard deviations (x [m], y [m], theta [rad]) in the edge's frame
    loop: bool
    score: float = 0.0


class ICPGraphLocalizer(Localizer):
    """Scan-to-submap ICP tracking with pose-graph loop closing."""

    name = "icp_graph"
    Params = ICPGraphParams
    revises_past = True

    def _reset(self, scan: Scan, pose: Pose2D) -> None:
        p = self.params
        tracking = {f.name: getattr(p, f.name) for f in fields(p) if f.name in _TRACKING}
        self._tracker = ICPLocalizer(**tracking)
        self._tracker.reset(scan, pose)
        self._icp = self._tracker.params
        self._settings = LoopSettings(
            resolution_m=p.loop_resolution_m, min_score=p.loop_min_score,
            max_ambiguity=p.loop_max_ambiguity, ambiguity_m=p.loop_ambiguity_m,
            search_budget=p.loop_search_budget, max_range_m=p.loop_max_range_m,
            gate_m=p.loop_gate_m, min_matched=p.loop_min_matched,
            max_residual_m=p.loop_max_residual_m,
            max_disagreement_m=p.loop_max_disagreement_m,
            max_disagreement_rad=p.loop_max_disagreement_rad, gate_end_m=self._icp.gate_end_m,
            gate_decay=self._icp.gate_decay, kernel_m=self._icp.kernel_m,
            sigma_m=self._icp.sigma_m, max_iterations=self._icp.max_iterations,
            tol_m=self._icp.tol_m, tol_rad=self._icp.tol_rad,
            min_information=self._icp.min_information, min_points=self._icp.min_points)
        self._nodes = [pose.as_array()]
        self._node_scans = [self._local(scan)]
        self._node_scan_index = [0]
        self._edges: list[_Edge] = []
        self._edge_arrays: dict[str, np.ndarray] | None = None  # `_edge_table`'s cache
        self._solver = LDLSolver()  # kept while the edge set is unchanged
        self._scan_node = [0]
        self._scan_offset = [np.zeros(3)]
        self._queue: deque[tuple[int, int, float, float]] = deque(maxlen=p.loop_queue)
        self._job: LoopJob | None = None
        self._phase = ""  # "", or the optimization under way: "quadratic" then "robust"
        self._waiting_loops = 0
        self._unobservable = np.zeros(3)  # updates since the last node with each axis
        self._step_updates = 0            # unobservable, and all updates since it
        self.loops = 0
        self.rejected_loops = 0

    def _local(self, scan: Scan) -> tuple[np.ndarray, np.ndarray]:
        """Points and normals of a scan in its own frame (normals only where defined)."""
        points = self._tracker.scan_points(scan)
        icp = self._icp
        normals, ok = scan_normals(points, icp.normal_half_window, icp.normal_radius_m,
                                   icp.normal_max_gap_m, icp.normal_max_flatness)
        return points, np.where(ok[:, None], normals, np.nan)

    # -- update -------------------------------------------------------------------------
    def _update(self, scan: Scan, odom: Pose2D | None) -> Estimate:
        est = self._tracker.update(scan, odom)
        self._step_updates += 1
        if est.unobservable:
            self._unobservable += [axis in est.unobservable for axis in ("x", "y", "theta")]
        pose = est.pose
        last = Pose2D.from_array(self._nodes[-1])
        moved = pose.relative_to(last)
        p = self.params
        if est.ok and (math.hypot(moved.x, moved.y) >= p.node_distance_m
                       or abs(moved.theta) >= p.node_angle_rad):
            self._add_node(scan, pose, moved)
        else:
            self._background_step()
        pose = self._tracker.pose
        node = len(self._nodes) - 1
        self._scan_node.append(node)
        self._scan_offset.append(pose.relative_to(Pose2D.from_array(self._nodes[node])).as_array())
        info = dict(est.info, nodes=len(self._nodes), loops=self.loops,
                    rejected_loops=self.rejected_loops, loop_queue=len(self._queue))
        return Estimate(pose=pose, ok=est.ok, reason=est.reason, unobservable=est.unobservable,
                        info=info)

    def _add_node(self, scan: Scan, pose: Pose2D, moved: Pose2D) -> None:
        i = len(self._nodes)
        self._nodes.append(pose.as_array())
        self._node_scans.append(self._local(scan))
        self._node_scan_index.append(len(self._scan_node))
        p = self.params
        # directions the tracker took from odometry carry odometry's error, not ICP's
        unobservable = self._unobservable / max(self._step_updates, 1)
        odometry = np.array([self._icp.odom_sigma_per_m * math.hypot(moved.x, moved.y)] * 2
                            + [self._icp.odom_sigma_per_rad * abs(moved.theta)])
        sigma = np.array([p.chain_sigma_m, p.chain_sigma_m, p.chain_sigma_rad]) \
            + unobservable * odometry
        self._unobservable = np.zeros(3)
        self._step_updates = 0
        self._add_edge(_Edge(i - 1, i, moved.as_array(), sigma, False))
        self._queue.extend(self._candidates(i))

    def _add_edge(self, edge: _Edge) -> None:
        self._edges.append(edge)
        self._edge_arrays = None

    def _edge_table(self) -> dict[str, np.ndarray]:
        """The edges as arrays (``a``, ``b``, ``z``, ``sigma``, ``loop``), rebuilt only
        after the edge set changed."""
        if self._edge_arrays is None:
            e = self._edges
            self._edge_arrays = {
                "a": np.array([x.a for x in e]), "b": np.array([x.b for x in e]),
                "z": np.array([x.z for x in e]), "sigma": np.array([x.sigma for x in e]),
                "loop": np.array([x.loop for x in e])}
        return self._edge_arrays

    def _sensors(self) -> np.ndarray:
        return compose_arrays(np.asarray(self._nodes), self.params.laser_mount.as_array())

    def _candidates(self, i: int) -> list[tuple[int, int, float, float]]:
        """(older, newer, linear window [m], angular window [rad]) pairs for node ``i``."""
        p = self.params
        old = i - p.loop_min_age_nodes + 1
        if old <= 0:
            return []
        t = self._edge_table()
        a, b, z, loop, sigma = t["a"], t["b"], t["z"], t["loop"], t["sigma"]
        lengths = np.where(loop, 0.0, np.hypot(z[:, 0], z[:, 1]))
        path = path_lengths(i + 1, a, b, lengths, i)[:old]
        drift = path_lengths(i + 1, a, b, np.where(loop, 0.0, sigma[:, :2].max(axis=1)), i)[:old]
        linear, angular = search_window(path, drift, p.loop_search_m, p.loop_drift,
                                        p.loop_search_max_m, p.loop_search_rad,
                                        p.loop_drift_rad_per_m)
        sensors = self._sensors()
        d = np.hypot(sensors[:old, 0] - sensors[i, 0], sensors[:old, 1] - sensors[i, 1])
        inside = np.flatnonzero(d <= linear)
        chosen: list[tuple[int, int, float, float]] = []
        for j in inside[np.argsort(d[inside] / linear[inside], kind="stable")]:
            if all(abs(int(j) - c[0]) > 2 * p.loop_window_nodes for c in chosen):
                chosen.append((int(j), i, float(linear[j]), float(angular[j])))
            if len(chosen) == p.loop_candidates:
                break
        return chosen

    # -- background work ------------------------------------------------------------------
    def _background_step(self) -> None:
        """One bounded piece of loop-closing work (see the module docstring)."""
        if self._phase:
            self._optimize_step()
        elif self._job is not None:
            if self._job.step():
                self._job_done(self._job)
                self._job = None
        elif self._queue:
            self._job = self._make_job(*self._queue.popleft())
            if self._job.step():
                self._job_done(self._job)
                self._job = None

    def _make_job(self, j: int, i: int, linear: float, angular: float) -> LoopJob:
        p = self.params
        sensors = self._sensors()
        window = range(max(0, j - p.loop_window_nodes),
                       min(i - p.loop_window_nodes, j + p.loop_window_nodes + 1))
        rel = relative_arrays(sensors[list(window)], sensors[j])
        ref, nrm = [], []
        for k, r in zip(window, rel, strict=True):
            pts, normals = self._node_scans[k]
            good = ~np.isnan(normals[:, 0])
            frame = Pose2D.from_array(r)
            c, s = math.cos(frame.theta), math.sin(frame.theta)
            ref.append(frame.transform_points(pts[good]))
            nrm.append(normals[good] @ np.array([[c, s], [-s, c]]))
        center = relative_arrays(sensors[i], sensors[j])
        return LoopJob(j, i, (np.concatenate(ref), np.concatenate(nrm)), self._node_scans[i][0],
                       center, linear, angular, self._settings)

    def _job_done(self, job: LoopJob) -> None:
        """Add a verified loop. The graph is optimized at once when the loop moves the
        new node by more than half the search floor (later searches, centred on the
        graph's poses, would miss), else once ``graph_batch_loops`` loops wait."""
        if job.match is None:
            return
        p = self.params
        z = robot_motion(Pose2D.from_array(job.match.pose), p.laser_mount).as_array()
        sigma = np.array([p.loop_sigma_m, p.loop_sigma_m, p.loop_sigma_rad])
        self._add_edge(_Edge(job.older, job.newer, z, sigma, True, job.match.score))
        self.loops += 1
        self._waiting_loops += 1
        x = np.asarray(self._nodes)
        error = edge_errors(x, np.array([job.older]), np.array([job.newer]), z[None, :])[0]
        if (math.hypot(error[0], error[1]) > 0.5 * p.loop_search_m
                or self._waiting_loops >= p.graph_batch_loops):
            self._phase = "quadratic"
            self._waiting_loops = 0

    def _arrays(self) -> tuple[np.ndarray, ...]:
        t = self._edge_table()
        return (t["a"], t["b"], t["z"], 1.0 / t["sigma"] ** 2,
                np.where(t["loop"], self.params.loop_dcs_phi, 0.0))

    def _optimize_step(self) -> None:
        """One Gauss-Newton iteration. The graph is first solved with every loop edge
        quadratic (so a large correct correction is not mistaken for an outlier by its
        error against the drifted start), then with DCS on the loop edges; at
        convergence, loop edges still inconsistent are removed and the DCS solve rerun."""
        p = self.params
        a, b, z, w, phi = self._arrays()
        x = np.asarray(self._nodes)
        before = Pose2D.from_array(x[-1])
        step = gauss_newton_step(x, a, b, z, w, phi if self._phase == "robust" else None,
                                 self._solver)
        x = x + step
        x[:, 2] = np.arctan2(np.sin(x[:, 2]), np.cos(x[:, 2]))
        self._nodes = list(x)
        after = Pose2D.from_array(x[-1])
        self._tracker.move_frame(after.compose(before.inverse()))  # new world <- old world
        if np.abs(step).max() >= p.graph_tol:
            return
        if self._phase == "quadratic":
            self._phase = "robust"
            return
        self._phase = ""
        bad = (phi > 0) & (edge_chi2(x, a, b, z, w) > p.loop_outlier_chi2)
        if bad.any():
            self._edges = [e for e, drop in zip(self._edges, bad, strict=True) if not drop]
            self._edge_arrays = None
            self.rejected_loops += int(bad.sum())
            self.loops -= int(bad.sum())
            self._phase = "robust"

    # -- SLAM contract ------------------------------------------------------------------
    def _finish_work(self) -> None:
        while self._job is not None or self._queue:
            self._background_step()
        if self._waiting_loops:
            self._phase, self._waiting_loops = "quadratic", 0
        while self._phase:
            self._optimize_step()

    def refined_trajectory(self) -> np.ndarray:
        """Poses (N, 3) of the reset scan and every update so far, from the optimized graph
        after the pending loop searches and optimization are finished."""
        self._finish_work()
        nodes = np.asarray(self._nodes)
        return compose_arrays(nodes[np.asarray(self._scan_node)], np.asarray(self._scan_offset))

    def loop_closures(self) -> tuple[LoopClosure, ...]:
        """The loop edges in the graph now (nodes, their scans, measured pose, score)."""
        return tuple(LoopClosure(e.a, e.b, self._node_scan_index[e.a],
                                 self._node_scan_index[e.b],
                                 tuple(float(v) for v in e.z), e.score)
                     for e in self._edges if e.loop)
