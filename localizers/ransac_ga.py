"""Thesis method 2 (section 4): RANSAC lines, D&A association, genetic algorithm."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from corridor_env.config import require_range
from corridor_env.geometry import Pose2D, Scan
from localizers.features.ransac import RansacParams, ransac_lines
from localizers.features.segment import LineSegment, scan_points
from localizers.genetic import GAParams, PairObjective, minimize_ga
from localizers.line_matching import LineMatchingLocalizer, LineMatchingParams, subset_params

__all__ = ["RansacGALocalizer", "RansacGAParams"]


@dataclass(frozen=True)
class RansacGAParams(LineMatchingParams):
    """Method 2 settings: the D&A and gating fields of `LineMatchingParams` (here with
    ``length_tolerance`` 1.0 m, the thesis's value in its D&A experiment: a RANSAC line's
    extent varies more between scans than a split & merge segment's), the RANSAC
    fields of `localizers.features.ransac.RansacParams` (``threshold`` [m] 0.05 and
    ``min_points`` 20 as in the thesis, ``min_density`` [points/m], ``max_tries``,
    ``min_remaining``, ``outlier_radius`` [m], ``outlier_neighbours``, ``max_gap`` [m],
    ``refit``), the GA
    fields of `localizers.genetic.GAParams` (``population``, ``max_generations``, ``elite``,
    ``crossover_rate``, ``mutation_rate``, ``init_spread``, ``mutation_scale``, ``shrink``,
    ``tolerance``, ``stall_generations``) and ``seed``: the seed of the localizer's own
    Generator, renewed at every reset, so the same seed gives the same estimates."""

    length_tolerance: float = 1.0
    threshold: float = 0.05
    min_points: int = 20
    min_density: float = 2.0
    max_tries: int = 100
    min_remaining: int = 0
    outlier_radius: float = 0.3
    outlier_neighbours: int = 1
    max_gap: float = 2.0
    refit: bool = True
    population: int = 32
    max_generations: int = 80
    elite: int = 2
    crossover_rate: float = 0.8
    mutation_rate: float = 0.5
    init_spread: tuple[float, float] = (0.05, 0.10)
    mutation_scale: float = 0.3
    shrink: float = 0.85
    tolerance: float = 1e-13
    stall_generations: int = 10
    seed: int = 0

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "ransac", subset_params(RansacParams, self))
        object.__setattr__(self, "ga", subset_params(GAParams, self))
        require_range(self, "seed", 0, 2**63 - 1)


class RansacGALocalizer(LineMatchingLocalizer):
    """RANSAC features (4.1), D&A association (3.6, 4.4), and the genetic algorithm
    minimizing eq. 4.2 over the matched points (4.5), composed onto the pose (3.3-3.8).

    Parallel matched walls leave the along-wall translation unobservable: the matched
    points then carry the odometry's along-wall motion (zero without odometry), and the
    direction is named in ``Estimate.unobservable``.
    """

    name: ClassVar[str] = "ransac_ga"
    Params: ClassVar[type] = RansacGAParams

    def _reset(self, scan: Scan, pose: Pose2D) -> None:
        self._rng = np.random.default_rng(self.params.seed)
        super()._reset(scan, pose)

    def _extract(self, scan: Scan) -> tuple[LineSegment, ...]:
        points, beams = scan_points(scan)
        return ransac_lines(points, self._rng, self.params.ransac, beams=beams)

    def _solve(self, q: NDArray[np.float64], p: NDArray[np.float64], prior: Pose2D
               ) -> tuple[Pose2D, dict[str, Any]]:
        result = minimize_ga(PairObjective(p, q), prior, self._rng, self.params.ga)
        return result.motion, {"objective": result.objective, "generations": result.generations}
