"""Thesis method 2 (section 4): RANSAC lines, D&A association, genetic algorithm."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from corridor_env.config import require_in
from corridor_env.geometry import Pose2D
from localizers.features.ransac import RansacParams, ransac_lines
from localizers.features.segment import LineSegment
from localizers.genetic import GAParams, PairObjective, minimize_ga
from localizers.line_matching import LineMatchingLocalizer, LineMatchingParams, subset_params
from localizers.matlab_ga import MatlabGAParams, minimize_matlab_ga

__all__ = ["RansacGALocalizer", "RansacGAParams", "THESIS_RANSAC_GA"]


@dataclass(frozen=True)
class RansacGAParams(MatlabGAParams, GAParams, RansacParams, LineMatchingParams):
    """Method 2 settings, one flat set of keywords: the D&A, gating, fusion and ``seed``
    fields of `LineMatchingParams`, the RANSAC fields of
    `localizers.features.ransac.RansacParams` (``threshold`` 0.05 m and ``min_points`` 20 as
    in the thesis), the GA fields of `localizers.genetic.GAParams` and those of
    `localizers.matlab_ga.MatlabGAParams` (the fields keep that order: dataclass fields
    are collected from the last base first). ``solver``: ``"ga"``, the project's GA started
    around the odometry prior, or ``"matlab_ga"``, Matlab ``ga``'s defaults over the search
    box (the thesis).

    Defaults that differ from the bases': ``length_tolerance`` [m] 1.0 (a RANSAC line's
    extent varies more between scans than a split & merge segment's), and ``max_gap`` [m]
    2.0. The RANSAC and GA parts are validated, with their own messages, as the
    ``ransac``, ``ga`` and ``matlab_ga`` attributes."""

    length_tolerance: float = 1.0
    max_gap: float = 2.0
    solver: str = "ga"

    def __post_init__(self) -> None:
        LineMatchingParams.__post_init__(self)  # not super() (GAParams'): ga/ransac check below
        object.__setattr__(self, "ransac", subset_params(RansacParams, self))
        object.__setattr__(self, "ga", subset_params(GAParams, self))
        object.__setattr__(self, "matlab_ga", subset_params(MatlabGAParams, self))
        require_in(self, "solver", ("ga", "matlab_ga"))


THESIS_RANSAC_GA: dict[str, Any] = {
    "use_odometry": False, "fuse": False,                   # 2.1: laser only
    "threshold": 0.05, "min_remaining": 20, "min_points": 3,  # 4.2: epsilon 5 cm, N 20
    "refit": False, "max_gap": math.inf, "pick": "first",   # 4.1 steps 2 and 6
    "length_tolerance": 0.01, "length_ratio": 0.0,          # eq. 3.9, delta_L = 1 cm
    "max_rotation": math.pi, "max_offset": math.inf, "prefer_crossing": False,
    "reference": "random",                                  # 3.8
    "pairs": "end_points", "solver": "matlab_ga", "max_jump": math.inf,  # 4.4, 4.5
}
"""The thesis profile (thresholds in the thesis's centimetres read in metres). Section 4.2
sets the two numbers the steps name: epsilon (step 4) = 5 and the element number of step
7 = 20, below which the extraction stops; step 6's count threshold is not given, so a line
needs 3 points, one more than the two that drew it (with its density test, eq. 4.1)."""


class RansacGALocalizer(LineMatchingLocalizer):
    """RANSAC features (4.1), D&A association (3.6, 4.4), and the genetic algorithm
    minimizing eq. 4.2 over the matched points (4.5), fused with odometry and composed
    onto the pose (3.3-3.8).

    Parallel matched walls leave the along-wall translation unobservable: the matched
    points then carry the odometry's along-wall motion (zero without odometry), and the
    direction is named in ``Estimate.unobservable``. ``profile="thesis"`` gives
    `THESIS_RANSAC_GA`.
    """

    name: ClassVar[str] = "ransac_ga"
    Params: ClassVar[type] = RansacGAParams
    THESIS: ClassVar[dict[str, Any]] = THESIS_RANSAC_GA

    def _extract(self, points: NDArray[np.float64], beams: NDArray[np.intp]
                 ) -> tuple[LineSegment, ...]:
        return ransac_lines(points, self._rng, self.params.ransac, beams=beams)

    def _solve(self, q: NDArray[np.float64], p: NDArray[np.float64], prior: Pose2D
               ) -> tuple[Pose2D, dict[str, Any]]:
        objective = PairObjective(p, q)
        if self.params.solver == "matlab_ga":
            result = minimize_matlab_ga(objective, self._rng, self.params.matlab_ga)
        else:
            result = minimize_ga(objective, prior, self._rng, self.params.ga)
        return result.motion, {"objective": result.objective, "generations": result.generations}
