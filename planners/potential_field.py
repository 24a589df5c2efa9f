"""The thesis's potential field planner (section 6.1-6.3).

Every step the field is rebuilt from the current scan, so moving obstacles are avoided:
the goal attracts (conical, quadratic or combined potential), every laser return (of
every scanner the robot carries) within
the radius of influence ``q_star`` repels, and the net force ``F = -grad U`` (eq. 6.3)
is the step: its direction is the direction of motion and its magnitude the speed
(capped at ``max_speed``). A local minimum (thesis 6.4) is detected and reported as
``stuck``: the force vanishing away from the goal, the direction oscillating, or the
distance to the goal not falling over a window of steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from corridor_env.config import require_in, require_non_negative, require_positive
from corridor_env.geometry import Pose2D, Scan
from planners.base import Command, Planner, PlannerParams, require_count
from planners.potentials import (
    combined_gradient,
    conical_gradient,
    quadratic_gradient,
    repulsive_gradient,
)
from planners.progress import ProgressMonitor
from planners.scan_points import ScanProjector, world_points

__all__ = ["PotentialFieldParams", "PotentialFieldPlanner"]

ATTRACTIONS = ("combined", "conical", "quadratic")
REPULSIONS = ("sum", "nearest")


@njit(cache=True)
def net_force(q, goal, ranges, cos_a, sin_a, range_min, range_max, sensor_x, sensor_y,
              sensor_theta, attraction, zeta, d_star, eta, q_star, nearest, radius):
    """``-grad U`` at ``q``: the attraction (index into `ATTRACTIONS`) plus the repulsion
    of the scan's returns seen from the sensor pose. One compiled call per step, so the
    step stays within its 20 us budget."""
    points = world_points(ranges, cos_a, sin_a, range_min, range_max, sensor_x, sensor_y,
                          sensor_theta)
    return points_force(q, goal, points, attraction, zeta, d_star, eta, q_star, nearest, radius)


@njit(cache=True)
def points_force(q, goal, points, attraction, zeta, d_star, eta, q_star, nearest, radius):
    """``-grad U`` at ``q`` from the attraction and the repulsion of obstacle ``points``
    (M, 2) [m] (the returns of every scanner)."""
    if attraction == 0:
        grad = combined_gradient(q, goal, zeta, d_star)
    elif attraction == 1:
        grad = conical_gradient(q, goal, zeta)
    else:
        grad = quadratic_gradient(q, goal, zeta)
    grad += repulsive_gradient(q, points, eta, q_star, nearest, radius)
    return -grad


@dataclass(frozen=True)
class PotentialFieldParams(PlannerParams):
    """Potential field parameters (SI units).

    ``attraction``: ``"combined"`` (eq. 6.10), ``"conical"`` (6.4) or ``"quadratic"``
    (6.6). ``zeta`` [1/s]: attractive gain (the force is a velocity [m/s]). ``d_star``
    [m]: the combined potential's transition distance. ``eta`` [m^3/s]: repulsive gain.
    ``q_star`` [m]: radius of influence; returns farther than this from the robot's disc
    (``robot_radius``) exert nothing. ``repulsion``: ``"nearest"`` (only the closest
    return: D(q), the shortest distance to an obstacle, of eq. 6.12) or ``"sum"`` over
    every return (each a point obstacle, thesis 6.1; the force then grows with the beam
    density). ``min_force`` [m/s]: a net force below this away from the goal for
    ``vanish_steps`` plan calls in a row is a vanishing force (a local minimum; a shorter
    lull is a moving obstacle passing).
    ``progress_window`` [plan calls], ``min_progress`` [m], ``max_reversals``: the
    no-progress and oscillation tests of `ProgressMonitor`.
    """

    attraction: str = "combined"
    zeta: float = 1.0
    d_star: float = 1.0
    eta: float = 0.05
    q_star: float = 1.5
    repulsion: str = "nearest"
    min_force: float = 0.01
    vanish_steps: int = 5
    progress_window: int = 60
    min_progress: float = 0.1
    max_reversals: int = 8

    def __post_init__(self) -> None:
        super().__post_init__()
        require_in(self, "attraction", ATTRACTIONS)
        require_in(self, "repulsion", REPULSIONS)
        require_positive(self, "zeta", "d_star", "q_star", "min_progress")
        require_non_negative(self, "eta", "min_force")
        require_count(self, "progress_window", "max_reversals")
        require_count(self, "vanish_steps", minimum=1)


class PotentialFieldPlanner(Planner):
    """Step-by-step planning along the net force of the attractive and repulsive fields."""

    name = "potential_field"
    Params = PotentialFieldParams

    def __init__(self, **params: object) -> None:
        super().__init__(**params)
        p = self.params
        self._project = ScanProjector()
        self._projectors = [ScanProjector() for _ in p.laser_mounts]
        self._attraction = ATTRACTIONS.index(p.attraction)
        self._nearest = p.repulsion == "nearest"
        self._monitor = ProgressMonitor(p.progress_window, p.min_progress, p.max_reversals)
        self._weak_steps = 0

    def _reset(self) -> None:
        self._monitor.reset()
        self._weak_steps = 0

    def force(self, pose: Pose2D, scan: Scan | tuple[Scan, ...]) -> np.ndarray:
        """The net force ``-grad U`` [m/s] at ``pose`` from the goal and the returns of
        the scan (or of one scan per mount of ``laser_mounts``)."""
        p = self.params
        q = np.array((pose.x, pose.y))
        scans = (scan,) if isinstance(scan, Scan) else scan
        if len(scans) == 1:
            scan = scans[0]
            cos_a, sin_a = self._project.trig(scan)
            sx, sy, st = self.sensor_xyt(pose)
            return net_force(q, self._goal, scan.ranges, cos_a, sin_a,
                             scan.range_min, scan.range_max, sx, sy, st,
                             self._attraction, p.zeta, p.d_star, p.eta, p.q_star, self._nearest,
                             p.robot_radius)
        points = np.vstack([self._projectors[k](s, self.sensor_pose(pose, k))
                            for k, s in enumerate(scans)])
        return points_force(q, self._goal, points, self._attraction, p.zeta, p.d_star, p.eta,
                            p.q_star, self._nearest, p.robot_radius)

    def _plan(self, pose: Pose2D, scans: tuple[Scan, ...]) -> Command:
        p = self.params
        fx, fy = (float(f) for f in self.force(pose, scans))
        magnitude = math.hypot(fx, fy)
        scale = min(1.0, p.max_speed / magnitude) if magnitude > 0.0 else 0.0
        velocity = (fx * scale, fy * scale)
        direction = (fx / magnitude, fy / magnitude) if magnitude > 0.0 else (0.0, 0.0)
        distance = math.hypot(self._goal[0] - pose.x, self._goal[1] - pose.y)
        reason = self._monitor.update(distance, direction)
        self._weak_steps = self._weak_steps + 1 if magnitude < p.min_force else 0
        if self._weak_steps >= p.vanish_steps:
            reason = (f"vanishing force: |F| = {magnitude:.3g} m/s for {self._weak_steps} steps "
                      f"at {distance:.2f} m from the goal")
        return Command(velocity=velocity, stuck=bool(reason), reason=reason)
