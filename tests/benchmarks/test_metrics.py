"""Known answers and invariants of benchmarks.metrics."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from benchmarks import metrics
from corridor_env.geometry import compose_arrays


def straight(n=101, step=0.05):
    x = np.arange(n) * step
    return np.column_stack([x, np.zeros(n), np.zeros(n)])


def test_perfect_estimate_scores_zero():
    true = straight()
    m = metrics.trajectory_metrics(true, true, np.ones(len(true), dtype=bool))
    assert m["distance_m"] == pytest.approx(5.0)
    for key in ("ate_rmse_m", "ate_max_m", "ate_theta_rmse_rad", "rpe_m_per_m",
                "rpe_rad_per_m", "drift_percent", "ok_false_share"):
        assert m[key] == pytest.approx(0.0, abs=1e-12), key


def test_constant_offset_is_absolute_error_only():
    true = straight()
    est = true + [0.3, 0.4, 0.0]
    a = metrics.ate(est, true)
    assert a["ate_rmse_m"] == pytest.approx(0.5)
    assert a["ate_max_m"] == pytest.approx(0.5)
    assert metrics.drift_percent(est, true) == pytest.approx(100 * 0.5 / 5.0)
    assert metrics.rpe_per_metre(est, true)["rpe_m_per_m"] == pytest.approx(0.0, abs=1e-12)


def test_scale_error_gives_known_drift_and_rpe():
    true = straight(n=201, step=0.05)  # 10 m
    est = true * [1.1, 1.0, 1.0]
    assert metrics.drift_percent(est, true) == pytest.approx(10.0)
    rpe = metrics.rpe_per_metre(est, true, segment_m=1.0)
    assert rpe["rpe_m_per_m"] == pytest.approx(0.1)
    assert rpe["rpe_segments"] == 201 - 20
    err = 0.1 * true[:, 0]
    assert metrics.ate(est, true)["ate_rmse_m"] == pytest.approx(np.sqrt(np.mean(err**2)))
    assert metrics.ate(est, true)["ate_max_m"] == pytest.approx(1.0)


def test_rotated_copy_has_no_relative_error():
    true = straight()
    alpha = 0.2
    est = compose_arrays(np.array([0.0, 0.0, alpha]), true)
    ate = metrics.ate(est, true)
    assert ate["ate_max_m"] == pytest.approx(5.0 * 2 * math.sin(alpha / 2))
    assert ate["ate_theta_rmse_rad"] == pytest.approx(alpha)
    rpe = metrics.rpe_per_metre(est, true)
    assert rpe["rpe_m_per_m"] == pytest.approx(0.0, abs=1e-12)
    assert rpe["rpe_rad_per_m"] == pytest.approx(0.0, abs=1e-12)


def test_aligned_ate_ignores_a_rigid_motion_but_not_a_change_of_shape():
    t = np.linspace(0.0, 1.0, 50)
    true = np.column_stack([np.r_[5 * t, 5 + 0 * t], np.r_[0 * t, 3 * t], np.zeros(100)])
    moved = compose_arrays(np.array([1.0, -2.0, 0.3]), true)
    assert metrics.ate(moved, true)["ate_rmse_m"] > 1.0
    assert metrics.aligned_ate_rmse(moved, true) == pytest.approx(0.0, abs=1e-9)
    mirrored = true * np.array([1.0, -1.0, 1.0])  # a reflection is not a rigid motion
    assert metrics.aligned_ate_rmse(mirrored, true) > 0.5
    bent = true.copy()
    bent[50:, 0] += 0.1  # the second leg 10 cm off: shape error, which alignment keeps
    aligned = metrics.aligned_ate_rmse(bent, true)
    assert 0.02 < aligned < metrics.ate(bent, true)["ate_rmse_m"]


def test_heading_error_wraps():
    true = np.array([[0, 0, math.pi - 0.01], [1, 0, math.pi - 0.01]])
    est = np.array([[0, 0, -math.pi + 0.01], [1, 0, -math.pi + 0.01]])
    assert metrics.ate(est, true)["ate_theta_rmse_rad"] == pytest.approx(0.02)


def test_distance_of_a_square():
    sq = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 0]], dtype=float)
    np.testing.assert_allclose(metrics.distance_travelled(sq), [0, 1, 2, 3, 4])
    assert math.isnan(metrics.drift_percent(sq[:1], sq[:1]))


def test_short_path_has_no_rpe_segment():
    true = straight(n=5, step=0.1)
    assert math.isnan(metrics.rpe_per_metre(true, true)["rpe_m_per_m"])


def test_ok_share_and_timing():
    assert metrics.ok_false_share(np.array([True, False, False, True])) == 0.5
    t = metrics.timing_stats(np.arange(101, dtype=float))
    assert t == {"update_median_s": 50.0, "update_p99_s": 99.0}
    assert math.isnan(metrics.ok_false_share(np.array([], dtype=bool)))  # no updates
    assert all(math.isnan(v) for v in metrics.timing_stats([]).values())


@pytest.mark.parametrize("est,true", [
    (np.zeros((3, 3)), np.zeros((4, 3))),
    (np.zeros((3, 2)), np.zeros((3, 2))),
    (np.full((3, 3), np.nan), np.zeros((3, 3))),
])
def test_bad_shapes_raise(est, true):
    with pytest.raises(ValueError):
        metrics.ate(est, true)


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match="ok"):
        metrics.ok_false_share(np.array([1, 0]))
    with pytest.raises(ValueError, match="update times"):
        metrics.timing_stats(np.array([-1.0]))
    with pytest.raises(ValueError, match="segment_m"):
        metrics.rpe_per_metre(straight(), straight(), segment_m=0.0)


poses = st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-3.1, 3.1))


@given(frame=poses, seed=st.integers(0, 2**16))
def test_metrics_invariant_to_the_common_frame(frame, seed):
    rng = np.random.default_rng(seed)
    steps = np.column_stack([rng.uniform(0.05, 0.2, 60), rng.normal(0, 0.01, 60),
                             rng.normal(0, 0.05, 60)])
    true = np.zeros((61, 3))
    est = np.zeros((61, 3))
    for k, s in enumerate(steps):
        true[k + 1] = compose_arrays(true[k], s)
        est[k + 1] = compose_arrays(est[k], s * [1.05, 1.0, 1.0] + [0, 0.002, 0.003])
    moved_true = compose_arrays(np.array(frame), true)
    moved_est = compose_arrays(np.array(frame), est)
    a = metrics.trajectory_metrics(est, true, np.ones(61, dtype=bool))
    b = metrics.trajectory_metrics(moved_est, moved_true, np.ones(61, dtype=bool))
    for key in a:
        assert b[key] == pytest.approx(a[key], rel=1e-7, abs=1e-9), key
