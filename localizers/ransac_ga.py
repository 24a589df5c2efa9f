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
class RansacGAParams(GAParams, RansacParams, LineMatchingParams):
    """Method 2 settings, one flat set of keywords: the D&A and gating fields of
    `LineMatchingParams`, the RANSAC fields of `localizers.features.ransac.RansacParams`
    (``threshold`` 0.05 m and ``min_points`` 20 as in the thesis), the GA fields of
    `localizers.genetic.GAParams` (the fields keep that order: dataclass fields are
    collected from the last base first), and ``seed``: the seed of the localizer's own
    Generator, renewed at every reset, so the same seed gives the same estimates.

    Defaults that differ from the bases': ``length_tolerance`` [m] 1.0, the thesis's value
    in its D&A experiment (a RANSAC line's extent varies more between scans than a split &
    merge segment's), and ``max_gap`` [m] 2.0. The RANSAC and GA parts are validated, with
    their own messages, as the ``ransac`` and ``ga`` attributes."""

    length_tolerance: float = 1.0
    max_gap: float = 2.0
    seed: int = 0

    def __post_init__(self) -> None:
        LineMatchingParams.__post_init__(self)  # not super() (GAParams'): ga/ransac check below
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
