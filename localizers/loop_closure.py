"""Loop-closure candidates from the pose graph's uncertainty, and their search and
geometric verification in bounded steps.

**Where to look.** The position of a new node relative to an older one is uncertain by
the drift accumulated along the graph between them: summed over the least uncertain
path through the graph (`path_lengths` with the chain edges' standard deviations as
lengths; accepted loop edges count nothing, since a closure resets the drift between the
places it joins). The search region of a candidate pair is a multiple of that plus a
floor (`search_window`), so it grows from a few decimetres just after a closure to metres
after a long loop without one, and faster where the tracker could not see a direction
(a corridor's length, where odometry's error takes over).

**How to match.** `LoopJob` matches the new node's scan against the older node's submap
(its scans and those of its chain neighbours) with the global correlative search of
`localizers.correlative`, which needs no initial guess inside the window, then refines
the winner with point-to-line ICP (`localizers.icp_core.icp_solve`) and accepts it only
when every check passes (`LoopJob.verify`): correlative score, no runner-up peak nearly
as good elsewhere in the window (repeated structure), ICP agreeing with the correlative
pose, matched share, mean residual and an observable solution in every direction.
Its work is split into steps (the grid, its pyramid, batches of rotations, verify), one per
localizer update, so an update's time stays bounded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from localizers.correlative import (
    LikelihoodPyramid,
    Search,
    likelihood_grid,
    max_pyramid,
    thin_points,
)
from localizers.icp_core import GRID_CELL_OF_GATE, build_grid, icp_solve

__all__ = ["LoopJob", "LoopMatch", "LoopSettings", "path_lengths", "search_window"]

_MAX_DEPTH = 6
"""Coarsest pyramid level: blocks of 64 cells (6.4 m at 10 cm), about the widest window."""

_LOOP_EDGE_LENGTH = 1e-9
"""Length [m] a loop edge counts in `path_lengths` (zero would drop the edge)."""


@dataclass(frozen=True)
class LoopSettings:
    """What `LoopJob` needs (SI units); `localizers.icp_graph.ICPGraphParams` documents
    each field."""

    resolution_m: float
    min_score: float
    max_ambiguity: float
    ambiguity_m: float
    search_budget: int
    max_range_m: float
    gate_m: float
    min_matched: float
    max_residual_m: float
    max_disagreement_m: float
    max_disagreement_rad: float
    gate_end_m: float
    gate_decay: float
    kernel_m: float
    sigma_m: float
    max_iterations: int
    tol_m: float
    tol_rad: float
    min_information: float
    min_points: int


@dataclass(frozen=True)
class LoopMatch:
    """A verified match: the new node's sensor pose ``pose`` (x, y, theta) in the older
    node's sensor frame and its correlative ``score``."""

    pose: np.ndarray
    score: float


def path_lengths(n: int, a: np.ndarray, b: np.ndarray, lengths: np.ndarray,
                 source: int) -> np.ndarray:
    """Shortest path [m] from node ``source`` to each of the ``n`` nodes over the
    undirected edges ``a``-``b`` (E,) of ``lengths`` (E,) [m]; inf where unconnected."""
    weights = np.maximum(lengths, _LOOP_EDGE_LENGTH)
    both = (np.concatenate([weights, weights]), (np.concatenate([a, b]), np.concatenate([b, a])))
    return dijkstra(csr_matrix(both, shape=(n, n)), directed=True, indices=source)


def search_window(path_m: np.ndarray, sigma_m: np.ndarray, floor_m: float, sigmas: float,
                  cap_m: float, floor_rad: float, drift_rad_per_m: float,
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Linear [m] and angular [rad] half-widths of the search region for nodes whose
    graph paths are ``path_m`` [m] long and accumulate the position uncertainty
    ``sigma_m`` [m]: ``floor_m + sigmas * sigma_m`` capped at ``cap_m``, and
    ``floor_rad + drift_rad_per_m * path_m`` capped at pi."""
    linear = np.minimum(cap_m, floor_m + sigmas * sigma_m)
    angular = np.minimum(math.pi, floor_rad + drift_rad_per_m * path_m)
    return linear, angular


class LoopJob:
    """The search and verification of one candidate pair, in steps.

    ``submap`` are the older node's submap points and normals (M, 2) in its sensor frame,
    ``scan`` the new node's points (N, 2) in its own sensor frame, ``center`` the new
    node's sensor pose in the older one's frame as the graph has it now, and the window
    its half-widths [m, rad]. `step` does one bounded piece of work and returns True when
    the job is finished; then ``match`` is the verified `LoopMatch` or None, ``reason``
    says why not, and ``score`` and ``correlative_pose`` are the search's winner (0 and
    None when nothing scored above ``min_score``)."""

    def __init__(self, older: int, newer: int, submap: tuple[np.ndarray, np.ndarray],
                 scan: np.ndarray, center: np.ndarray, linear_window_m: float,
                 angular_window_rad: float, settings: LoopSettings) -> None:
        self.older, self.newer = older, newer
        self._settings = settings
        self._submap = submap
        self._scan = scan
        self._center = center
        self._window = (linear_window_m, angular_window_rad)
        self._search: Search | None = None
        self._grid: tuple[np.ndarray, np.ndarray, int] | None = None  # scan, grid, depth
        self.match: LoopMatch | None = None
        self.reason = ""
        self.score = 0.0
        self.correlative_pose: np.ndarray | None = None
        self.finished = False

    def step(self) -> bool:
        """Do the next piece of work; True when the job is finished."""
        if self.finished:
            return True
        s = self._settings
        if self._grid is None and self._search is None:
            return self._rasterize()
        if self._search is None:
            return self._start_search()
        if not self._search.step():
            return False
        result = self._search.result()
        if result is None:
            return self._finish(f"no pose scored above {s.min_score}")
        self.score = result.score
        self.correlative_pose = result.pose
        if result.runner_up > s.max_ambiguity * result.score:
            return self._finish(f"ambiguous: runner-up {result.runner_up:.2f} vs "
                                f"{result.score:.2f}")
        return self._finish(*self.verify(result.pose))

    def _rasterize(self) -> bool:
        s = self._settings
        ref = self._submap[0]
        near = np.hypot(self._scan[:, 0], self._scan[:, 1]) <= s.max_range_m
        scan = thin_points(np.ascontiguousarray(self._scan[near]), s.resolution_m)
        if ref.shape[0] < s.min_points or scan.shape[0] < s.min_points:
            return self._finish(f"too few points ({ref.shape[0]} submap, {scan.shape[0]} scan)")
        linear = self._window[0]
        span = s.max_range_m + linear + 2 * s.resolution_m
        cx, cy = self._center[:2]
        grid, origin = likelihood_grid(ref, s.resolution_m, s.resolution_m,
                                       (cx - span, cy - span, cx + span, cy + span))
        self._grid = (scan, grid, origin)
        return False

    def _start_search(self) -> bool:
        s = self._settings
        scan, grid, origin = self._grid
        self._grid = None
        linear, angular = self._window
        reach = max(1, int(math.ceil(linear / s.resolution_m)))
        depth = min(_MAX_DEPTH, max(1, math.ceil(math.log2(reach))))
        pyramid = LikelihoodPyramid(max_pyramid(grid, depth), origin, s.resolution_m)
        blocks = (2 * reach // (1 << depth) + 1) ** 2
        per_step = max(1, s.search_budget // (blocks * scan.shape[0]))
        self._search = Search(pyramid, scan, self._center, linear, angular, s.min_score,
                              s.ambiguity_m, per_step, runner_up_floor=s.max_ambiguity)
        return False

    def verify(self, guess: np.ndarray) -> tuple[str, LoopMatch | None]:
        """Refine the correlative pose ``guess`` with ICP and check it; (reason, match)."""
        s = self._settings
        ref, nrm = self._submap
        src = self._scan
        x, h, matched, _, residual, _, _ = icp_solve(
            src, ref, nrm, *build_grid(ref, GRID_CELL_OF_GATE * s.gate_end_m), guess, guess,
            np.zeros((3, 3)),
            s.gate_m, s.gate_end_m, s.gate_decay, s.kernel_m, s.sigma_m, s.max_iterations,
            s.tol_m, s.tol_rad, 0.0)
        if not np.all(np.isfinite(x)):
            return "ICP diverged", None
        moved = math.hypot(x[0] - guess[0], x[1] - guess[1])
        turned = abs(math.remainder(x[2] - guess[2], math.tau))
        if moved > s.max_disagreement_m or turned > s.max_disagreement_rad:
            return f"ICP moved {moved:.2f} m / {turned:.3f} rad from the correlative pose", None
        share = matched / src.shape[0]
        if share < s.min_matched:
            return f"matched only {share:.0%}", None
        if residual > s.max_residual_m:
            return f"mean residual {residual:.3f} m", None
        weakest = float(np.linalg.eigvalsh(h)[0])
        if weakest < s.min_information:
            return f"a direction is unobservable (information {weakest:.0f})", None
        return "", LoopMatch(pose=x, score=self.score)

    def _finish(self, reason: str, match: LoopMatch | None = None) -> bool:
        self.reason, self.match, self.finished = reason, match, True
        self._search = None
        self._grid = None
        self._submap = (np.zeros((0, 2)), np.zeros((0, 2)))
        return True
