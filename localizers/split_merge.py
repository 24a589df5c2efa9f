"""Thesis method 1 (section 3): split & merge lines, D&A association, rigid transform."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from corridor_env.config import require_positive, require_range
from corridor_env.geometry import Pose2D, Scan
from localizers.features.segment import LineSegment, scan_points
from localizers.features.split_merge import split_and_merge
from localizers.line_matching import LineMatchingLocalizer, LineMatchingParams
from localizers.transform import rigid_fit

__all__ = ["SplitMergeLocalizer"]


@dataclass(frozen=True)
class SplitMergeParams(LineMatchingParams):
    """Method 1 settings (the D&A and gating fields are those of `LineMatchingParams`).

    ``threshold`` [m]: split & merge distance threshold (thesis: 0.20 m; 0.10 m variant).
    ``break_distance`` [m]: cut the ordered points at range discontinuities larger than
    this (inf: the thesis's connected polyline). ``refit``: end points from the total
    least squares line of each segment's points instead of the vertices.
    ``min_points``: segments representing fewer scan points are not features.
    """

    threshold: float = 0.10
    break_distance: float = 0.5
    refit: bool = True
    min_points: int = 5

    def __post_init__(self) -> None:
        super().__post_init__()
        require_positive(self, "threshold")
        if not self.break_distance > 0.0:
            raise ValueError(
                f"SplitMergeParams.break_distance must be > 0 (inf: no breaks), "
                f"got {self.break_distance!r}")
        require_range(self, "min_points", 2, 100_000)


class SplitMergeLocalizer(LineMatchingLocalizer):
    """Split & merge features (3.1), D&A association (3.6), the closed-form rigid
    transform of the matched segments (3.1, 3.2) composed onto the pose (3.3-3.8).

    Parallel matched walls leave the along-wall translation unobservable: it is taken
    from the odometry increment (zero without one) and named in ``Estimate.unobservable``.
    """

    name: ClassVar[str] = "split_merge"
    Params: ClassVar[type] = SplitMergeParams

    def _extract(self, scan: Scan) -> tuple[LineSegment, ...]:
        p: SplitMergeParams = self.params
        points, beams = scan_points(scan)
        return split_and_merge(points, p.threshold, beams=beams, break_distance=p.break_distance,
                               refit=p.refit, min_points=int(p.min_points))

    def _solve(self, q: NDArray[np.float64], p: NDArray[np.float64], prior: Pose2D
               ) -> tuple[Pose2D, dict[str, Any]]:
        delta = rigid_fit(p, q)
        rms = math.sqrt(float(np.mean(np.sum((q - delta.transform_points(p)) ** 2, axis=1))))
        return delta, {"residual_rms": rms}
