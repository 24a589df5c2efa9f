"""The distance & angle (D&A) association of two local maps, thesis section 3.6.

1. Pairs of segments, one from each map, whose lengths agree (eq. 3.9:
   ``|L_ref - L_candidate| < length_tolerance``, widened by ``length_ratio`` times the
   longer length: a far wall's visible end moves with the sparse grazing beams) are
   candidates; the longest candidate pair
   becomes the reference ``dR-dR``.
2. A second ``d-d`` pair is searched among the other candidates;
3. it is valid when the angle between ``d`` and ``dR`` in the first map is close (within
   ``angle_tolerance``) to the angle between them in the second map.
4. When no second pair is valid the reference is taken as wrong, the next longest
   candidate becomes the reference, and the search starts again.

The segments are directed (scan sweep order), so angles are compared in (-pi, pi] and a
wall is never matched to the opposite wall. Two optional gates, beyond the thesis, drop
candidate pairs that cannot be the same wall: ``max_rotation`` bounds the change of
direction, and with a motion prior ``max_offset`` bounds how far the current segment,
moved by the prior, may lie from the previous one. Among valid second pairs the longest
one that crosses the reference (angle at least ``min_crossing`` apart, both segments at
least ``min_crossing_length`` long, since a short crossing segment's direction error moves
the lines' intersection along the reference) is preferred, so the matched lines fix both
translation components whenever the maps allow it; the thesis leaves this choice open
(``prefer_crossing=False``: the longest valid second pair).

``reference="random"`` is the thesis's reference choice (3.8: "the end points of this
reference line are selected randomly"): the candidate reference pairs are tried in an order
drawn from the caller's Generator instead of longest first.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from corridor_env.config import require_in, require_non_negative, require_positive, require_range
from corridor_env.geometry import Pose2D
from localizers.features.segment import LineSegment, segments_array

__all__ = ["AssociationParams", "Association", "distance_angle", "REFERENCES"]

REFERENCES = ("longest", "random")


@dataclass(frozen=True)
class AssociationParams:
    """D&A settings. ``length_tolerance`` [m]: eq. 3.9's threshold; ``length_ratio``: its
    widening per metre of length (0: the thesis's fixed threshold). ``angle_tolerance``
    [rad]: agreement of the angles to the reference. ``max_rotation`` [rad]: largest change
    of a segment's direction between the maps (pi: no gate). ``max_offset`` [m]: largest
    distance between a previous segment and the prior-moved current one (inf: no gate).
    ``min_crossing`` [rad]: angle from which a second pair counts as crossing the
    reference. ``min_crossing_length`` [m]: the length a crossing pair needs to be preferred.
    ``prefer_crossing``: prefer a second pair that crosses the reference (False: the
    longest valid one). ``reference``: ``"longest"`` (candidate references tried longest
    first) or ``"random"`` (in random order, the thesis)."""

    length_tolerance: float = 0.5
    length_ratio: float = 0.0
    angle_tolerance: float = math.radians(3.0)
    max_rotation: float = math.radians(30.0)
    max_offset: float = 0.5
    min_crossing: float = math.radians(20.0)
    min_crossing_length: float = 1.0
    prefer_crossing: bool = True
    reference: str = "longest"

    def __post_init__(self) -> None:
        require_positive(self, "length_tolerance", "angle_tolerance")
        require_in(self, "reference", REFERENCES)
        require_in(self, "prefer_crossing", (True, False))
        require_non_negative(self, "min_crossing_length", "length_ratio")
        require_range(self, "max_rotation", 0.0, math.pi)
        require_range(self, "min_crossing", 0.0, math.pi / 2)
        if not self.max_offset > 0.0:  # inf allowed: no gate
            raise ValueError(f"AssociationParams.max_offset must be > 0, got {self.max_offset!r}")


@dataclass(frozen=True)
class Association:
    """Matched segments: ``pairs[0]`` is the reference ``(previous index, current index)``,
    ``pairs[1]`` the second pair. ``crossing``: the two pairs' lines are not parallel, so
    they fix both translation components."""

    pairs: tuple[tuple[int, int], tuple[int, int]]
    crossing: bool


def _wrap(a: NDArray[np.float64]) -> NDArray[np.float64]:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _offsets(prev: NDArray[np.float64], cur: NDArray[np.float64], prior: Pose2D
             ) -> NDArray[np.float64]:
    """(na, nb) distance [m] from each prior-moved current segment's midpoint to each
    previous segment (the nearest point of the segment, not its line)."""
    mid = prior.transform_points(0.5 * (cur[:, :2] + cur[:, 2:]))  # (nb, 2)
    a, e = prev[:, None, :2], (prev[:, 2:] - prev[:, :2])[:, None, :]
    rel = mid[None, :, :] - a
    s = np.clip((rel * e).sum(-1) / np.maximum((e * e).sum(-1), 1e-18), 0.0, 1.0)
    return np.hypot(*(rel - s[..., None] * e).transpose(2, 0, 1))


def distance_angle(
    previous: Sequence[LineSegment],
    current: Sequence[LineSegment],
    params: AssociationParams = AssociationParams(),
    prior: Pose2D | None = None,
    rng: np.random.Generator | None = None,
) -> Association | None:
    """Associate two local maps by D&A; None when no valid reference and second pair
    exist. ``prior``: the expected motion (current robot pose in the previous frame), for
    the ``max_offset`` gate; None skips that gate. ``rng``: the Generator the random
    reference order is drawn from (needed with ``reference="random"``)."""
    if len(previous) < 2 or len(current) < 2:
        return None
    pa, pb = segments_array(previous), segments_array(current)
    la = np.hypot(pa[:, 2] - pa[:, 0], pa[:, 3] - pa[:, 1])
    lb = np.hypot(pb[:, 2] - pb[:, 0], pb[:, 3] - pb[:, 1])
    aa = np.arctan2(pa[:, 3] - pa[:, 1], pa[:, 2] - pa[:, 0])
    ab = np.arctan2(pb[:, 3] - pb[:, 1], pb[:, 2] - pb[:, 0])
    turn = _wrap(aa[:, None] - ab[None, :])  # direction change previous <- current
    tolerance = params.length_tolerance + params.length_ratio * np.maximum(la[:, None], lb[None, :])
    ok = (np.abs(la[:, None] - lb[None, :]) < tolerance) & (
        np.abs(turn) <= params.max_rotation
    )
    if prior is not None and math.isfinite(params.max_offset):
        ok &= _offsets(pa, pb, prior) <= params.max_offset
    cand_i, cand_j = np.nonzero(ok)
    if cand_i.size < 2:
        return None
    size = la[cand_i] + lb[cand_j]
    order = np.lexsort((cand_j, cand_i, -size))  # longest first, ties by index
    cand_i, cand_j, size = cand_i[order], cand_j[order], size[order]
    references = np.arange(cand_i.size)
    if params.reference == "random":
        if rng is None:
            raise ValueError("distance_angle with reference='random' needs rng")
        references = rng.permutation(cand_i.size)
    sin_min = math.sin(params.min_crossing)
    for r in references:
        i, j = cand_i[r], cand_j[r]
        valid = (cand_i != i) & (cand_j != j)
        valid &= np.abs(_wrap(turn[cand_i, cand_j] - turn[i, j])) < params.angle_tolerance
        if not valid.any():
            continue  # step 4: the reference is wrong; try the next one
        crossing = valid & (np.abs(np.sin(aa[cand_i] - aa[i])) >= sin_min)
        crossing &= np.minimum(la[cand_i], lb[cand_j]) >= params.min_crossing_length
        pick = crossing if crossing.any() and params.prefer_crossing else valid
        k = int(np.argmax(pick))  # candidates are sorted longest first
        return Association(
            pairs=((int(i), int(j)), (int(cand_i[k]), int(cand_j[k]))),
            crossing=bool(crossing[k]),
        )
    return None
