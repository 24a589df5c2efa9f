"""Thesis method 1 (section 3): split & merge lines, D&A association, the transform of the
matched lines."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from corridor_env.config import require_in, require_positive, require_range
from corridor_env.geometry import Pose2D
from localizers.features.segment import LineSegment
from localizers.features.split_merge import split_and_merge
from localizers.line_matching import LineMatchingLocalizer, LineMatchingParams
from localizers.msac import TRANSFORMS, msac_transform
from localizers.transform import rigid_fit

__all__ = ["SplitMergeLocalizer", "SplitMergeParams", "THESIS_SPLIT_MERGE"]


@dataclass(frozen=True)
class SplitMergeParams(LineMatchingParams):
    """Method 1 settings (the D&A, gating and fusion fields are those of `LineMatchingParams`).

    ``threshold`` [m]: split & merge distance threshold (thesis: 0.20 m; 0.10 m variant,
    the one of its D&A experiment). ``break_distance`` [m]: cut the ordered points at range
    discontinuities larger than this (inf: the thesis's connected polyline). ``refit``: end
    points from the total least squares line of each segment's points instead of the
    vertices. ``min_points``: segments representing fewer scan points are not features.
    ``solver``: ``"closed_form"`` least squares rigid fit, or ``"msac"``, the thesis's
    ``estimateGeometricTransform`` (`localizers.msac`) with ``msac_transform``
    (``"similarity"``, the rigid-like type Matlab offered in 2015, or ``"rigid"``),
    ``msac_max_distance`` [m], ``msac_max_trials`` and ``msac_confidence``.
    """

    threshold: float = 0.10
    break_distance: float = 0.5
    refit: bool = True
    min_points: int = 5
    solver: str = "closed_form"
    msac_transform: str = "similarity"
    msac_max_distance: float = 0.015
    msac_max_trials: int = 1000
    msac_confidence: float = 0.99

    def __post_init__(self) -> None:
        super().__post_init__()
        require_positive(self, "threshold", "msac_max_distance")
        if not self.break_distance > 0.0:
            raise ValueError(
                f"SplitMergeParams.break_distance must be > 0 (inf: no breaks), "
                f"got {self.break_distance!r}")
        require_range(self, "min_points", 2, 100_000)
        require_in(self, "solver", ("closed_form", "msac"))
        require_in(self, "msac_transform", TRANSFORMS)
        require_range(self, "msac_max_trials", 1, 10_000_000)
        require_range(self, "msac_confidence", 0.01, 0.999999)


THESIS_SPLIT_MERGE: dict[str, Any] = {
    "use_odometry": False, "fuse": False,                   # 2.1: laser only
    "threshold": 0.10, "break_distance": math.inf, "refit": False, "min_points": 2,  # 3.1, 3.3
    "length_tolerance": 0.01, "length_ratio": 0.0,          # eq. 3.9, delta_L = 1 cm
    "max_rotation": math.pi, "max_offset": math.inf, "prefer_crossing": False,
    "reference": "random",                                  # 3.8
    "pairs": "end_points", "solver": "msac", "max_jump": math.inf,  # 3.8
}
"""The thesis profile: the thesis's thresholds are in centimetres (20, 10; delta_L = 1),
read here in metres (0.20, 0.10; 0.01); MSAC's 1.5 is Matlab's default, in the same unit."""


class SplitMergeLocalizer(LineMatchingLocalizer):
    """Split & merge features (3.1), D&A association (3.6), the motion of the matched
    segments (3.1, 3.2, 3.8) fused with odometry and composed onto the pose (3.3-3.8).

    Parallel matched walls leave the along-wall translation unobservable: it is taken
    from the odometry increment (zero without one) and named in ``Estimate.unobservable``.
    ``profile="thesis"`` gives `THESIS_SPLIT_MERGE`.
    """

    name: ClassVar[str] = "split_merge"
    Params: ClassVar[type] = SplitMergeParams
    THESIS: ClassVar[dict[str, Any]] = THESIS_SPLIT_MERGE

    def _extract(self, points: NDArray[np.float64], beams: NDArray[np.intp]
                 ) -> tuple[LineSegment, ...]:
        p: SplitMergeParams = self.params
        return split_and_merge(points, p.threshold, beams=beams, break_distance=p.break_distance,
                               refit=p.refit, min_points=int(p.min_points))

    def _solve(self, q: NDArray[np.float64], p: NDArray[np.float64], prior: Pose2D
               ) -> tuple[Pose2D | None, dict[str, Any]]:
        params: SplitMergeParams = self.params
        info: dict[str, Any] = {}
        if params.solver == "msac":
            fit = msac_transform(p, q, self._rng, params.msac_transform,
                                 params.msac_max_distance, int(params.msac_max_trials),
                                 params.msac_confidence)
            info = {"msac_inliers": int(fit.inliers.sum()), "msac_scale": fit.scale}
            if not fit.ok:  # Matlab's status 2: not enough inliers
                return None, info
            delta = Pose2D(fit.t[0], fit.t[1], fit.theta)
        else:
            delta = rigid_fit(p, q)
        rms = math.sqrt(float(np.mean(np.sum((q - delta.transform_points(p)) ** 2, axis=1))))
        return delta, {**info, "residual_rms": rms}
