"""Pose2D algebra and Scan conventions: known answers, invariants, round trips."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from corridor_env.geometry import (
    Pose2D,
    Scan,
    compose_arrays,
    inverse_arrays,
    relative_arrays,
    wrap_angle,
)

coord = st.floats(-100, 100, allow_nan=False)
angle = st.floats(-10, 10, allow_nan=False)
poses = st.builds(Pose2D, coord, coord, angle)


def test_wrap_angle_known_values():
    assert wrap_angle(math.pi) == pytest.approx(math.pi)
    assert wrap_angle(-math.pi) == pytest.approx(math.pi)
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    arr = wrap_angle(np.array([0.0, -math.pi, 2 * math.pi + 0.1]))
    np.testing.assert_allclose(arr, [0.0, math.pi, 0.1], atol=1e-12)


@given(angle)
def test_wrap_angle_range_and_equivalence(a):
    w = wrap_angle(a)
    assert -math.pi < w <= math.pi
    assert math.cos(w) == pytest.approx(math.cos(a), abs=1e-9)
    assert math.sin(w) == pytest.approx(math.sin(a), abs=1e-9)


def test_compose_known_answer():
    # thesis eq. 3.3-3.8: a motion of 1 m forward from a robot facing +y.
    p = Pose2D(1.0, 2.0, math.pi / 2).compose(Pose2D(1.0, 0.5, 0.1))
    assert p.is_close(Pose2D(0.5, 3.0, math.pi / 2 + 0.1))


@given(poses, poses, poses)
def test_compose_is_associative(a, b, c):
    assert a.compose(b).compose(c).is_close(a.compose(b.compose(c)), atol=1e-6)


@given(poses)
def test_inverse_gives_identity(a):
    assert a.compose(a.inverse()).is_close(Pose2D(), atol=1e-9)
    assert a.inverse().compose(a).is_close(Pose2D(), atol=1e-9)


@given(poses, poses)
def test_relative_to_round_trip(a, b):
    rel = b.relative_to(a)
    assert a.compose(rel).is_close(b, atol=1e-7)
    assert rel.is_close(a.inverse().compose(b), atol=1e-7)


@given(poses, poses)
def test_array_forms_agree_with_scalar(a, b):
    np.testing.assert_allclose(compose_arrays(a.as_array(), b.as_array()),
                               a.compose(b).as_array(), atol=1e-9)
    np.testing.assert_allclose(inverse_arrays(a.as_array()), a.inverse().as_array(), atol=1e-9)
    np.testing.assert_allclose(relative_arrays(b.as_array(), a.as_array()),
                               b.relative_to(a).as_array(), atol=1e-7)


def test_transform_points_matches_compose():
    pose = Pose2D(1.0, -2.0, 0.7)
    pts = np.array([[1.0, 0.0], [0.0, 2.0]])
    out = pose.transform_points(pts)
    for p, q in zip(pts, out, strict=True):
        assert pose.compose(Pose2D(p[0], p[1], 0)).position == pytest.approx(q)
    with pytest.raises(ValueError, match="shape"):
        pose.transform_points(np.zeros(3))


def test_pose_rejects_non_finite():
    with pytest.raises(ValueError, match="finite"):
        Pose2D(float("nan"), 0, 0)
    with pytest.raises(ValueError, match="shape"):
        Pose2D.from_array([1, 2])


def _scan(ranges, **kw):
    return Scan(ranges=ranges, angle_min=-math.pi / 2, angle_increment=math.pi / 180, **kw)


def test_scan_angles_and_points():
    r = np.full(181, 2.0)
    r[0], r[90], r[180] = 1.0, np.inf, np.nan
    s = _scan(r, range_max=80.0)
    assert s.n_beams == 181
    assert s.angle_max == pytest.approx(math.pi / 2)
    assert s.valid.sum() == 179
    pts = s.points()
    assert pts.shape == (179, 2)
    np.testing.assert_allclose(pts[0], [0.0, -1.0], atol=1e-12)  # beam 0 looks right (-y)
    full = s.points(valid_only=False)
    assert full.shape == (181, 2) and np.isnan(full[90]).all()
    np.testing.assert_allclose(full[89], [2 * math.cos(-math.pi / 180), 2 * math.sin(-math.pi / 180)])


def test_scan_is_private_and_read_only():
    r = np.ones(10)
    s = _scan(r)
    r[0] = 5.0
    assert s.ranges[0] == 1.0
    with pytest.raises(ValueError):
        s.ranges[0] = 3.0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(ranges=np.ones((2, 2))), "one-dimensional"),
        (dict(ranges=[]), "empty"),
        (dict(ranges=[1.0], range_max=-1.0), "range_min < range_max"),
        (dict(ranges=[1.0], intensities=[1.0, 2.0]), "intensities"),
    ],
)
def test_scan_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        _scan(**kwargs)
    with pytest.raises(ValueError, match="non-zero"):
        Scan(ranges=[1.0], angle_min=0.0, angle_increment=0.0)


@given(st.lists(st.one_of(st.floats(0.1, 79.0), st.just(float("inf"))), min_size=1, max_size=361))
def test_observation_round_trip(values):
    s = _scan(values, range_max=80.0)
    obs = s.to_observation()
    assert obs.dtype == np.float32 and obs.max() <= 80.0
    back = Scan.from_observation(obs, range_max=80.0)
    np.testing.assert_array_equal(np.isinf(back.ranges), np.isinf(s.ranges))
    finite = np.isfinite(s.ranges)
    np.testing.assert_allclose(back.ranges[finite], s.ranges[finite], rtol=1e-6)


def test_from_observation_accepts_dict_and_marks_too_close():
    back = Scan.from_observation({"scan": np.array([0.1, 1.0, 80.0], np.float32)},
                                 range_min=0.1, range_max=80.0)
    assert back.ranges[0] == -np.inf and back.ranges[1] == 1.0 and back.ranges[2] == np.inf
    with pytest.raises(ValueError, match="'scan'"):
        Scan.from_observation({"odometry": [0, 0, 0]})
