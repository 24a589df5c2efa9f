"""Neighbour counts of scan points, for outlier and irrelevant-point elimination."""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = ["neighbour_counts"]


# Hand-written kernel: scipy's cKDTree took ~0.28 ms per 181-point scan in profiling (tree
# build and per-point radii); the all-pairs loop over a few hundred points takes ~20 us.
@numba.njit(cache=True)
def _counts(x: NDArray[np.float64], y: NDArray[np.float64], r2: NDArray[np.float64]
            ) -> NDArray[np.intp]:
    n = x.size
    out = np.zeros(n, dtype=np.intp)
    for i in range(n):
        for j in range(i + 1, n):
            d2 = (x[i] - x[j]) ** 2 + (y[i] - y[j]) ** 2
            if d2 <= r2[i]:
                out[i] += 1
            if d2 <= r2[j]:
                out[j] += 1
    return out


def neighbour_counts(points: NDArray[np.float64], radius: float | NDArray[np.float64]
                     ) -> NDArray[np.intp]:
    """For each of the (N, 2) points, how many *other* points lie within ``radius`` [m]
    (a scalar or one radius per point): the thesis's "importance value", section 5.1."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"points must have shape (N, 2), got {p.shape}")
    r = np.broadcast_to(np.asarray(radius, dtype=np.float64), (len(p),))
    return _counts(np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1]), r * r)
