"""Neighbour counts of scan points, for outlier and irrelevant-point elimination."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

__all__ = ["neighbour_counts"]


def neighbour_counts(points: NDArray[np.float64], radius: float | NDArray[np.float64]
                     ) -> NDArray[np.intp]:
    """For each of the (N, 2) points, how many *other* points lie within ``radius`` [m]
    (a scalar or one radius per point): the thesis's "importance value", section 5.1."""
    if len(points) == 0:
        return np.zeros(0, dtype=np.intp)
    tree = cKDTree(points)
    return np.asarray(tree.query_ball_point(points, radius, return_length=True)) - 1
