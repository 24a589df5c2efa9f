"""The relations metric of Kuemmerle et al. 2009 ("On Measuring the Accuracy of SLAM
Algorithms", Autonomous Robots 27(4)).

For every ground-truth relation between the poses at ``t1`` and ``t2``: the estimated
relative motion ``d_est = x(t2) relative_to x(t1)`` (in the frame at ``t1``), the error
``e = d_est relative_to d_gt`` (``d_est ⊖ d_gt``), the translational error ``||e_xy||``
[m] and the rotational error ``|e_yaw|`` [rad], wrapped to (-pi, pi]. Reported over the
relations: mean, standard deviation and maximum of the absolute and of the squared errors,
once over all relations and once over those at most ``short_gap_s`` (10 s) apart, which
measure local accuracy without the drift of long (loop-closing) relations.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from corridor_env.geometry import relative_arrays
from hardware.logs import Relations

__all__ = ["ErrorStats", "RelationScore", "relation_errors", "score_relations", "SHORT_GAP_S"]

SHORT_GAP_S = 10.0
"""Relations at most this far apart [s] measure local accuracy."""


def _pose_index(stamps: NDArray[np.float64], query: NDArray[np.float64], tol: float,
                relations: Relations) -> NDArray[np.int64]:
    j = np.clip(np.searchsorted(stamps, query), 1, stamps.size - 1)
    left_closer = np.abs(query - stamps[j - 1]) <= np.abs(stamps[j] - query)
    j = np.where(left_closer, j - 1, j)
    miss = np.abs(stamps[j] - query) > tol
    if np.any(miss):
        k = int(np.flatnonzero(miss)[0])
        line = int(relations.line[k % len(relations)])
        raise ValueError(
            f"{relations.source} line {line}: no estimated pose within {tol} s of relation stamp "
            f"{query[k]:.6f} ({int(miss.sum())} stamps unmatched)"
        )
    return j


def relation_errors(stamps: ArrayLike, poses: ArrayLike, relations: Relations, *,
                    tol: float = 1e-5) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-relation translational [m] and rotational [rad, absolute, wrapped] errors.

    ``stamps`` (N,) [s] strictly increasing, ``poses`` (N, 3) the estimated poses at them;
    each relation stamp must match a pose stamp within ``tol`` [s].
    """
    t = np.asarray(stamps, dtype=np.float64)
    p = np.asarray(poses, dtype=np.float64)
    if t.ndim != 1 or p.shape != (t.size, 3):
        raise ValueError(f"stamps (N,) and poses (N, 3) must agree, got {t.shape} and {p.shape}")
    if t.size < 2 or np.any(np.diff(t) <= 0):
        raise ValueError("stamps must hold at least 2 strictly increasing values")
    if len(relations) == 0:
        return np.zeros(0), np.zeros(0)
    both = np.concatenate([relations.t1, relations.t2])
    idx = _pose_index(t, both, tol, relations)
    i1, i2 = idx[: len(relations)], idx[len(relations):]
    d_est = relative_arrays(p[i2], p[i1])
    e = relative_arrays(d_est, relations.delta)
    return np.hypot(e[:, 0], e[:, 1]), np.abs(e[:, 2])


@dataclass(frozen=True)
class ErrorStats:
    """Mean, std and max of the absolute errors and of the squared errors, and the count."""

    mean: float
    std: float
    max: float
    sq_mean: float
    sq_std: float
    sq_max: float
    count: int

    @classmethod
    def of(cls, errors: ArrayLike) -> ErrorStats:
        e = np.asarray(errors, dtype=np.float64)
        if e.size == 0:
            nan = math.nan
            return cls(nan, nan, nan, nan, nan, nan, 0)
        sq = e * e
        return cls(float(e.mean()), float(e.std()), float(e.max()), float(sq.mean()),
                   float(sq.std()), float(sq.max()), int(e.size))

    def scaled(self, factor: float) -> ErrorStats:
        """The same statistics for errors multiplied by ``factor`` (e.g. rad -> deg)."""
        f2 = factor * factor
        return ErrorStats(self.mean * factor, self.std * factor, self.max * factor,
                          self.sq_mean * f2, self.sq_std * f2, self.sq_max * f2, self.count)


@dataclass(frozen=True)
class RelationScore:
    """The paper's figures: translation [m] and rotation [deg], over all relations and
    over those at most `SHORT_GAP_S` apart."""

    trans: ErrorStats
    rot_deg: ErrorStats
    trans_short: ErrorStats
    rot_deg_short: ErrorStats

    def as_dict(self) -> dict[str, dict[str, float]]:
        """Plain nested dict (for JSON)."""
        return {
            "trans_m": asdict(self.trans), "rot_deg": asdict(self.rot_deg),
            "trans_m_short": asdict(self.trans_short), "rot_deg_short": asdict(self.rot_deg_short),
        }


def score_relations(stamps: ArrayLike, poses: ArrayLike, relations: Relations, *,
                    short_gap_s: float = SHORT_GAP_S, tol: float = 1e-5) -> RelationScore:
    """Score an estimated trajectory (poses at ``stamps``) on ``relations``."""
    trans, rot = relation_errors(stamps, poses, relations, tol=tol)
    short = relations.gap <= short_gap_s
    deg = 180.0 / math.pi
    return RelationScore(ErrorStats.of(trans), ErrorStats.of(rot).scaled(deg),
                         ErrorStats.of(trans[short]), ErrorStats.of(rot[short]).scaled(deg))
