"""The relations metric (Kuemmerle et al. 2009) on trajectories with known errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from benchmarks.relations import ErrorStats, relation_errors, score_relations
from corridor_env.geometry import compose_arrays, relative_arrays
from hardware.logs import Relations


def _relations(truth: np.ndarray, stamps: np.ndarray, pairs: list[tuple[int, int]]) -> Relations:
    i1 = np.array([a for a, _ in pairs])
    i2 = np.array([b for _, b in pairs])
    return Relations(stamps[i1], stamps[i2], relative_arrays(truth[i2], truth[i1]),
                     np.arange(1, len(pairs) + 1), "synthetic")


def test_heading_drift_gives_the_known_error():
    # truth: 1 m steps along x; estimate: same positions, heading drifting by b per step
    n, b = 30, 0.01
    stamps = 100.0 + np.arange(n) * 1.0
    truth = np.column_stack([np.arange(n), np.zeros(n), np.zeros(n)]).astype(float)
    est = truth.copy()
    est[:, 2] = b * np.arange(n)
    pairs = [(i, j) for i in range(0, n, 3) for j in range(i + 1, n, 4)]
    trans, rot = relation_errors(stamps, est, _relations(truth, stamps, pairs))
    for (i, j), t, r in zip(pairs, trans, rot, strict=True):
        assert t == pytest.approx((j - i) * 2 * abs(math.sin(i * b / 2)), abs=1e-12)
        assert r == pytest.approx((j - i) * b, abs=1e-12)


@given(st.floats(-5, 5), st.floats(-5, 5), st.floats(-3.1, 3.1), st.integers(0, 2**32 - 1))
def test_relations_ignore_a_global_rigid_transform(x, y, th, seed):
    rng = np.random.default_rng(seed)
    truth = np.cumsum(rng.normal(size=(20, 3)) * [0.3, 0.3, 0.2], axis=0)
    stamps = np.arange(20) * 0.1
    rel = _relations(truth, stamps, [(0, 19), (3, 4), (10, 2), (5, 15)])
    moved = compose_arrays(np.array([x, y, th]), truth)
    trans, rot = relation_errors(stamps, moved, rel)
    np.testing.assert_allclose(trans, 0.0, atol=1e-9)
    np.testing.assert_allclose(rot, 0.0, atol=1e-9)


def test_rotation_error_wraps_and_statistics_are_exact():
    stamps = np.array([0.0, 1.0, 20.0])
    truth = np.array([[0.0, 0.0, 3.1], [1.0, 0.0, 3.1], [1.0, 1.0, -3.1]])
    est = truth.copy()
    est[1] = [1.3, 0.4, 3.1]  # 0.5 m off
    est[2, 2] = 3.1  # 6.2 rad off, i.e. 0.0832 rad across +-pi
    rel = _relations(truth, stamps, [(0, 1), (1, 2), (0, 2)])
    trans, rot = relation_errors(stamps, est, rel)
    wrapped = 2 * math.pi - 6.2
    np.testing.assert_allclose(trans, [0.5, 0.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(rot, [0.0, wrapped, wrapped], atol=1e-12)
    score = score_relations(stamps, est, rel)
    assert score.trans.mean == pytest.approx(1 / 3)
    assert score.trans.std == pytest.approx(math.sqrt(2) / 6)
    assert score.trans.max == pytest.approx(0.5)
    assert score.trans.sq_mean == pytest.approx(1 / 6)
    assert score.trans.sq_std == pytest.approx(math.sqrt(2) / 12)
    assert score.trans.sq_max == pytest.approx(0.25)
    assert score.trans.count == 3
    assert score.rot_deg.mean == pytest.approx(math.degrees(wrapped) * 2 / 3)
    assert score.rot_deg.sq_max == pytest.approx(math.degrees(wrapped) ** 2)
    assert score.trans_short.count == 1 and score.trans_short.mean == pytest.approx(0.5)
    assert score.rot_deg_short.max == 0.0
    assert score.as_dict()["trans_m_short"]["count"] == 1


def test_unmatched_stamps_and_bad_shapes_are_named():
    stamps = np.array([0.0, 1.0, 2.0])
    poses = np.zeros((3, 3))
    rel = Relations(np.array([0.0, 1.5]), np.array([1.0, 2.0]), np.zeros((2, 3)),
                    np.array([7, 9]), "gt.relations")
    with pytest.raises(ValueError, match=r"gt\.relations line 9: no estimated pose .* 1\.5"):
        relation_errors(stamps, poses, rel)
    with pytest.raises(ValueError, match="must agree"):
        relation_errors(stamps, poses[:2], rel)
    with pytest.raises(ValueError, match="strictly increasing"):
        relation_errors(np.array([0.0, 0.0, 1.0]), poses, rel)
    assert math.isnan(ErrorStats.of([]).mean)
