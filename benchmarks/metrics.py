"""Trajectory metrics of design section 7, on arrays of poses ``(N, 3)`` = ``[x, y, theta]``.

The estimated and true trajectories are sampled at the same instants and expressed in
the same frame (every localizer is reset at the true start pose), so no alignment is
applied: the absolute error includes everything the localizer got wrong, as it would
on a robot. Units: metres, radians, seconds.

* ATE: position error ``|p_est - p_true|`` per sample; RMSE and max [m]; heading RMSE [rad].
  `aligned_ate_rmse` is the usual SLAM form beside it (Sturm et al. 2012; Horn 1987): the
  RMSE after the rigid motion (rotation and translation, no scale) that best aligns the
  estimated positions with the true ones, so that a map rotated as a whole about the
  start does not count, only its shape.
* RPE per metre: for every start sample ``i``, the first later sample ``j`` at least
  ``segment_m`` further along the true path; the error of the relative motion
  ``(true_i^-1 true_j)^-1 (est_i^-1 est_j)``, translation [m] and rotation [rad], divided
  by the distance travelled from ``i`` to ``j``; mean over the segments [m/m], [rad/m].
* Drift: final position error over the distance travelled, in percent.
* Share of updates with ``ok=False``; update time median and 99th percentile [s].
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from corridor_env.geometry import relative_arrays, wrap_angle

__all__ = [
    "aligned_ate_rmse",
    "ate",
    "distance_travelled",
    "drift_percent",
    "ok_false_share",
    "rpe_per_metre",
    "timing_stats",
    "trajectory_metrics",
]


def _poses(values: ArrayLike, name: str) -> NDArray[np.float64]:
    a = np.asarray(values, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3) [x, y, theta], got {a.shape}")
    if a.shape[0] < 1:
        raise ValueError(f"{name} is empty")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} holds non-finite values")
    return a


def _pair(estimate: ArrayLike, truth: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    est, true = _poses(estimate, "estimate"), _poses(truth, "truth")
    if est.shape != true.shape:
        raise ValueError(f"estimate has shape {est.shape}, truth {true.shape}: sample both alike")
    return est, true


def distance_travelled(truth: ArrayLike) -> NDArray[np.float64]:
    """Cumulative path length [m] at every sample (0 at the first)."""
    true = _poses(truth, "truth")
    steps = np.hypot(*np.diff(true[:, :2], axis=0).T)
    return np.concatenate(([0.0], np.cumsum(steps)))


def ate(estimate: ArrayLike, truth: ArrayLike) -> dict[str, float]:
    """Absolute trajectory error: position RMSE and max [m], heading RMSE [rad]."""
    est, true = _pair(estimate, truth)
    err = np.hypot(est[:, 0] - true[:, 0], est[:, 1] - true[:, 1])
    dtheta = wrap_angle(est[:, 2] - true[:, 2])
    return {
        "ate_rmse_m": float(np.sqrt(np.mean(err**2))),
        "ate_max_m": float(np.max(err)),
        "ate_theta_rmse_rad": float(np.sqrt(np.mean(dtheta**2))),
    }


def aligned_ate_rmse(estimate: ArrayLike, truth: ArrayLike) -> float:
    """Position RMSE [m] after the least-squares rigid alignment of the estimated positions
    onto the true ones (closed form: the SVD of their cross-covariance, reflection
    excluded)."""
    est, true = _pair(estimate, truth)
    p, q = est[:, :2] - est[:, :2].mean(axis=0), true[:, :2] - true[:, :2].mean(axis=0)
    u, _, vt = np.linalg.svd(p.T @ q)
    flip = np.diag([1.0, np.sign(np.linalg.det(vt.T @ u.T)) or 1.0])
    rotation = vt.T @ flip @ u.T
    return float(np.sqrt(np.mean(np.sum((p @ rotation.T - q) ** 2, axis=1))))


def rpe_per_metre(estimate: ArrayLike, truth: ArrayLike, segment_m: float = 1.0) -> dict[str, float]:
    """Relative pose error per metre over segments of at least ``segment_m`` [m].

    ``nan`` when the true path is shorter than one segment.
    """
    if not segment_m > 0.0:
        raise ValueError(f"segment_m must be > 0, got {segment_m}")
    est, true = _pair(estimate, truth)
    dist = distance_travelled(true)
    start = np.arange(len(dist))
    end = np.searchsorted(dist, dist + segment_m, side="left")
    keep = end < len(dist)
    if not np.any(keep):
        return {"rpe_m_per_m": float("nan"), "rpe_rad_per_m": float("nan"), "rpe_segments": 0}
    i, j = start[keep], end[keep]
    rel_true = relative_arrays(true[j], true[i])
    rel_est = relative_arrays(est[j], est[i])
    err = relative_arrays(rel_est, rel_true)
    length = dist[j] - dist[i]
    return {
        "rpe_m_per_m": float(np.mean(np.hypot(err[:, 0], err[:, 1]) / length)),
        "rpe_rad_per_m": float(np.mean(np.abs(err[:, 2]) / length)),
        "rpe_segments": int(i.size),
    }


def drift_percent(estimate: ArrayLike, truth: ArrayLike) -> float:
    """Final position error over the distance travelled [%]; ``nan`` for no motion."""
    est, true = _pair(estimate, truth)
    travelled = distance_travelled(true)[-1]
    if travelled <= 0.0:
        return float("nan")
    final = np.hypot(est[-1, 0] - true[-1, 0], est[-1, 1] - true[-1, 1])
    return float(100.0 * final / travelled)


def ok_false_share(ok: ArrayLike) -> float:
    """Share of updates whose estimate said ``ok=False`` (0 ... 1); ``nan`` for no updates."""
    flags = np.asarray(ok)
    if flags.ndim != 1 or (flags.size and flags.dtype != np.bool_):
        raise ValueError(f"ok must be a 1-D bool array, got {flags.dtype} {flags.shape}")
    return float(np.mean(~flags)) if flags.size else float("nan")


def timing_stats(update_s: ArrayLike) -> dict[str, float]:
    """Median and 99th percentile of the update times [s]; ``nan`` for no updates."""
    t = np.asarray(update_s, dtype=np.float64)
    if t.ndim != 1 or not np.all(np.isfinite(t)) or np.any(t < 0):
        raise ValueError("update times must be a 1-D array of finite values >= 0")
    if not t.size:
        return {"update_median_s": float("nan"), "update_p99_s": float("nan")}
    return {"update_median_s": float(np.median(t)), "update_p99_s": float(np.percentile(t, 99))}


def trajectory_metrics(
    estimate: ArrayLike, truth: ArrayLike, ok: ArrayLike, segment_m: float = 1.0
) -> dict[str, float]:
    """Every deterministic metric of one run (ATE, RPE, drift, ok=False share, distance)."""
    est, true = _pair(estimate, truth)
    return {
        "distance_m": float(distance_travelled(true)[-1]),
        **ate(est, true),
        **rpe_per_metre(est, true, segment_m),
        "drift_percent": drift_percent(est, true),
        "ok_false_share": ok_false_share(ok),
    }
