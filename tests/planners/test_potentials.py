"""The thesis's potentials (eq. 6.4-6.13): gradients against finite differences, the
combined potential's continuity at d*, and the radius of influence."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from planners import potentials as pot

coord = st.floats(-5.0, 5.0)
gain = st.floats(0.1, 5.0)


def numeric_gradient(f, q, h=1e-6):
    out = np.empty(2)
    for i in range(2):
        e = np.zeros(2)
        e[i] = h
        out[i] = (f(q + e) - f(q - e)) / (2 * h)
    return out


@given(coord, coord, coord, coord, gain, st.floats(0.2, 4.0))
def test_attractive_gradients_match_finite_differences(x, y, gx, gy, zeta, d_star):
    q, goal = np.array([x, y]), np.array([gx, gy])
    d = math.hypot(x - gx, y - gy)
    assume(d > 1e-3 and abs(d - d_star) > 1e-3)  # the conical kink and the d* seam
    cases = [
        (pot.conical_potential, pot.conical_gradient, (zeta,)),
        (pot.quadratic_potential, pot.quadratic_gradient, (zeta,)),
        (pot.combined_potential, pot.combined_gradient, (zeta, d_star)),
    ]
    for potential, gradient, args in cases:
        expected = numeric_gradient(lambda p, f=potential, a=args: f(p, goal, *a), q)
        np.testing.assert_allclose(gradient(q, goal, *args), expected, rtol=1e-5, atol=1e-6)


@given(st.lists(st.tuples(coord, coord), min_size=1, max_size=12), coord, coord,
       st.floats(0.01, 1.0), st.floats(0.5, 3.0), st.booleans(), st.sampled_from([0.0, 0.3]))
def test_repulsive_gradient_matches_finite_differences(pts, x, y, eta, q_star, nearest, radius):
    points, q = np.array(pts), np.array([x, y])
    norm = np.hypot(points[:, 0] - x, points[:, 1] - y)
    d = norm - radius
    assume(d.min() > 0.05)
    assume(np.all(np.abs(d - q_star) > 1e-3))  # the gradient is continuous there, not smooth
    if nearest:
        others = np.sort(norm)
        assume(len(others) == 1 or others[1] - others[0] > 1e-3)  # a unique nearest point
    expected = numeric_gradient(
        lambda p: pot.repulsive_potential(p, points, eta, q_star, nearest, radius), q)
    got = pot.repulsive_gradient(q, points, eta, q_star, nearest, radius)
    np.testing.assert_allclose(got, expected, rtol=1e-4, atol=1e-7 * max(1.0, np.abs(expected).max()))


def test_known_values():
    q, goal = np.array([3.0, 4.0]), np.zeros(2)
    assert pot.conical_potential(q, goal, 2.0) == 10.0
    np.testing.assert_allclose(pot.conical_gradient(q, goal, 2.0), [1.2, 1.6])
    assert pot.quadratic_potential(q, goal, 2.0) == 25.0
    np.testing.assert_allclose(pot.quadratic_gradient(q, goal, 2.0), [6.0, 8.0])
    # beyond d* = 1: d* zeta d - 0.5 zeta d*^2 = 10 - 1 = 9, gradient d* zeta (q - goal)/d
    assert pot.combined_potential(q, goal, 2.0, 1.0) == 9.0
    np.testing.assert_allclose(pot.combined_gradient(q, goal, 2.0, 1.0), [1.2, 1.6])
    # a single point at distance 0.5 with Q* = 1: 0.5 eta (2 - 1)^2 and eta (1 - 2) / 0.25
    pts = np.array([[0.5, 0.0]])
    assert pot.repulsive_potential(np.zeros(2), pts, 1.0, 1.0, False) == 0.5
    np.testing.assert_allclose(pot.repulsive_gradient(np.zeros(2), pts, 1.0, 1.0, False), [4.0, 0.0])


@given(gain, st.floats(0.2, 4.0))
def test_combined_is_continuous_at_d_star(zeta, d_star):
    goal = np.zeros(2)
    inside, outside = np.array([d_star * (1 - 1e-9), 0.0]), np.array([d_star * (1 + 1e-9), 0.0])
    assert math.isclose(pot.combined_potential(inside, goal, zeta, d_star),
                        pot.combined_potential(outside, goal, zeta, d_star), rel_tol=1e-6)
    np.testing.assert_allclose(pot.combined_gradient(inside, goal, zeta, d_star),
                               pot.combined_gradient(outside, goal, zeta, d_star), rtol=1e-6)


def test_conical_gradient_is_zero_at_the_goal_and_unit_elsewhere():
    goal = np.array([1.0, 2.0])
    assert np.all(pot.conical_gradient(goal.copy(), goal, 3.0) == 0.0)
    assert math.isclose(np.linalg.norm(pot.conical_gradient(np.array([7.0, -1.0]), goal, 3.0)), 3.0)


@given(st.lists(st.tuples(coord, coord), min_size=1, max_size=12), coord, coord,
       st.floats(0.1, 3.0), st.booleans())
def test_repulsion_is_zero_beyond_the_radius_of_influence(pts, x, y, q_star, nearest):
    points, q = np.array(pts), np.array([x, y])
    far = np.hypot(points[:, 0] - x, points[:, 1] - y) > q_star
    assume(far.all())
    assert pot.repulsive_potential(q, points, 1.0, q_star, nearest) == 0.0
    assert np.all(pot.repulsive_gradient(q, points, 1.0, q_star, nearest) == 0.0)


def test_far_points_add_nothing_to_near_ones():
    q, near = np.zeros(2), np.array([[0.4, 0.3]])
    both = np.vstack([near, [[5.0, 5.0], [-3.0, 0.0]]])
    assert pot.repulsive_potential(q, both, 0.7, 1.0, False) == pot.repulsive_potential(q, near, 0.7, 1.0, False)
    np.testing.assert_array_equal(pot.repulsive_gradient(q, both, 0.7, 1.0, False),
                                  pot.repulsive_gradient(q, near, 0.7, 1.0, False))


def test_robot_radius_moves_the_contact_to_the_disc():
    point = np.array([[1.0, 0.0]])
    # D = 1.0 - 0.4 = 0.6: the same as a point robot 0.6 m away
    assert pot.repulsive_potential(np.zeros(2), point, 1.0, 1.0, True, 0.4) == pytest.approx(
        pot.repulsive_potential(np.array([0.4, 0.0]), point, 1.0, 1.0, True, 0.0))
    assert pot.repulsive_potential(np.array([0.65, 0.0]), point, 1.0, 1.0, True, 0.4) == np.inf
    inside = pot.repulsive_gradient(np.array([0.65, 0.0]), point, 1.0, 1.0, True, 0.4)
    assert inside[0] > 1e5 and inside[1] == 0.0  # a very hard push out (-grad points to -x)


def test_repulsion_pushes_away_and_grows_toward_the_obstacle():
    point = np.array([[1.0, 0.0]])
    forces = [-pot.repulsive_gradient(np.array([x, 0.0]), point, 1.0, 1.0, True)[0]
              for x in (0.2, 0.5, 0.8)]
    assert forces[2] < forces[1] < forces[0] < 0.0  # pushed toward -x, hardest when closest
