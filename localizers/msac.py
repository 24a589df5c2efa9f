"""MSAC estimation of a 2-D similarity or rigid transform from matched points, the
estimator of Matlab's ``estimateGeometricTransform`` that the thesis used (3.8).

As that function (2015 behaviour): samples of two point pairs are drawn at random; each
sample's transform scores every pair by its squared distance ``||T(p) - q||^2`` capped at
``max_distance^2`` (M-estimator SAmple Consensus, Torr and Zisserman 2000), the lowest total
wins; the number of trials needed for ``confidence`` is re-estimated from the best inlier
ratio after every improvement, up to ``max_trials``; the result is the least squares fit
over the winner's inliers (pairs closer than ``max_distance``). Matlab's defaults are
``max_trials=1000``, ``confidence=99 %``, ``max_distance=1.5`` (in the points' unit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["MsacResult", "fit_transform", "msac_transform", "TRANSFORMS"]

TRANSFORMS = ("similarity", "rigid")


@dataclass(frozen=True)
class MsacResult:
    """``theta`` [rad], ``t`` [m] and ``scale`` of ``q ~ scale R(theta) p + t``; the inlier
    mask; trials run; False ``ok`` when fewer than two inliers were found (Matlab's
    status 2)."""

    theta: float
    t: tuple[float, float]
    scale: float
    inliers: NDArray[np.bool_]
    trials: int
    ok: bool


def fit_transform(p: NDArray[np.float64], q: NDArray[np.float64], kind: str
                  ) -> tuple[float, float, NDArray[np.float64]]:
    """Least squares ``q ~ s R(theta) p + t`` over (N >= 2, 2) pairs; ``kind`` "rigid"
    fixes ``s = 1``. Returns ``(theta, s, t)``."""
    cp, cq = p.mean(axis=0), q.mean(axis=0)
    a, b = p - cp, q - cq
    dot = float((a * b).sum())
    cross = float((a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum())
    theta = math.atan2(cross, dot)
    spread = float((a * a).sum())
    scale = math.hypot(dot, cross) / spread if kind == "similarity" and spread > 0.0 else 1.0
    c, s = scale * math.cos(theta), scale * math.sin(theta)
    t = cq - np.array([c * cp[0] - s * cp[1], s * cp[0] + c * cp[1]])
    return theta, scale, t


def _apply(theta: float, scale: float, t: NDArray[np.float64], p: NDArray[np.float64]
           ) -> NDArray[np.float64]:
    c, s = scale * math.cos(theta), scale * math.sin(theta)
    return np.column_stack((c * p[:, 0] - s * p[:, 1] + t[0], s * p[:, 0] + c * p[:, 1] + t[1]))


def msac_transform(p: NDArray[np.float64], q: NDArray[np.float64], rng: np.random.Generator,
                   kind: str = "similarity", max_distance: float = 1.5,
                   max_trials: int = 1000, confidence: float = 0.99) -> MsacResult:
    """MSAC fit of ``q ~ T(p)`` (``p`` Matlab's ``matchedPoints1``), drawing from ``rng``."""
    p, q = np.asarray(p, dtype=np.float64), np.asarray(q, dtype=np.float64)
    if p.shape != q.shape or p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"p and q must both have shape (N, 2), got {p.shape}, {q.shape}")
    if kind not in TRANSFORMS:
        raise ValueError(f"transform kind must be one of {TRANSFORMS}, got {kind!r}")
    n = len(p)
    if n < 2:
        return MsacResult(0.0, (0.0, 0.0), 1.0, np.zeros(n, dtype=bool), 0, False)
    cap = max_distance * max_distance
    best_score, best = math.inf, None
    needed, trials = max_trials, 0
    while trials < min(needed, max_trials):
        trials += 1
        i = int(rng.integers(0, n))
        j = (i + int(rng.integers(1, n))) % n
        sample = np.array([i, j])
        if np.allclose(p[i], p[j]):
            continue
        theta, scale, t = fit_transform(p[sample], q[sample], kind)
        dist = np.sum((_apply(theta, scale, t, p) - q) ** 2, axis=1)
        score = float(np.minimum(dist, cap).sum())
        if score < best_score:
            best_score, best = score, dist < cap
            ratio = best.mean()
            if ratio >= 1.0:
                needed = trials
            elif ratio > 0.0:
                needed = math.ceil(math.log(1.0 - confidence) / math.log(1.0 - ratio ** 2))
    if best is None or best.sum() < 2:
        return MsacResult(0.0, (0.0, 0.0), 1.0, np.zeros(n, dtype=bool), trials, False)
    theta, scale, t = fit_transform(p[best], q[best], kind)
    return MsacResult(theta, (float(t[0]), float(t[1])), scale, best, trials, True)
