"""The per-step noise streams: exact N(0, 1) and U[0, 1) numbers, one stream per robot."""

import numpy as np
from scipy import stats

from corridor_env import noise


def _draw(seed, n_normals, n_uniforms, rows=(0,), n=1):
    states = np.full(n, np.uint64(seed), dtype=np.uint64) + np.arange(n, dtype=np.uint64)
    normals, uniforms = np.zeros((n, n_normals)), np.zeros((n, n_uniforms))
    noise.fill(states, np.array(rows, dtype=np.int64), np.ones(len(rows), dtype=bool), 0,
               normals, 2, uniforms)
    return normals, uniforms, states


def test_normals_are_standard_normal_tails_included():
    x = _draw(12345, 400_000, 0)[0][0]
    assert stats.kstest(x, "norm").pvalue > 1e-3
    assert abs(x.mean()) < 5 / np.sqrt(x.size) and abs(x.std() - 1.0) < 0.005
    # beyond the ziggurat's base strip (3.654): the tail algorithm, P = 2.58e-4
    tail = np.mean(np.abs(x) > 3.6541528853610088)
    assert 1.8e-4 < tail < 3.4e-4
    assert 0.4 < np.mean(x > 0) < 0.6 and np.abs(x).max() < 7.0


def test_uniforms_are_uniform_on_the_unit_interval():
    u = _draw(99, 0, 200_000)[1][0]
    assert u.min() >= 0.0 and u.max() < 1.0
    assert stats.kstest(u, "uniform").pvalue > 1e-3


def test_a_robot_in_a_batch_draws_what_it_draws_alone():
    batch, ubatch, states = _draw(7, 183, 50, rows=(0, 1, 2), n=3)
    for k in range(3):
        alone, ualone, state = _draw(7 + k, 183, 50)
        np.testing.assert_array_equal(batch[k], alone[0])
        np.testing.assert_array_equal(ubatch[k], ualone[0])
        assert states[k] == state[0]
    again = _draw(7, 183, 50, rows=(0, 1, 2), n=3)[0]
    np.testing.assert_array_equal(again, batch)  # same seed, same numbers
    assert not np.array_equal(batch[0], batch[1])


def test_rows_not_drawn_keep_their_stream_and_columns_before_n_skip_stay():
    states = np.array([5, 6], dtype=np.uint64)
    normals = np.full((2, 4), -9.0)
    noise.fill(states, np.array([1], dtype=np.int64), np.zeros(1, dtype=bool), 0, normals, 2,
               np.zeros((2, 0)))
    assert states[0] == 5 and states[1] != 6
    assert (normals[0] == -9.0).all() and (normals[1, :2] == -9.0).all()
    assert np.isfinite(normals[1, 2:]).all() and (normals[1, 2:] != -9.0).all()


def test_stream_seeds_come_from_the_robots_generator():
    a = noise.stream_seed(np.random.default_rng(3))
    assert a == noise.stream_seed(np.random.default_rng(3)) != noise.stream_seed(
        np.random.default_rng(4))
    assert a.dtype == np.uint64
