"""Information-form fusion of the laser and the odometry (localizers.fusion)."""

import math

import numpy as np
import pytest
from localizer_scenes import cast, corridor

import localizers
from corridor_env.geometry import Pose2D
from localizers.fusion import FusionParams, NoiseScale, fuse, odometry_covariance, propagate


def test_equal_uncertainties_meet_halfway_and_shrink_the_covariance():
    cov = np.diag([1e-4, 1e-4, 1e-4])
    result = fuse(np.zeros(3), cov, np.array([0.01, 0.0, 0.004]), np.linalg.inv(cov), 0.99)
    assert result.accepted and result.dof == 3
    np.testing.assert_allclose(result.x, [0.005, 0.0, 0.002])
    np.testing.assert_allclose(result.covariance, cov / 2)


def test_a_direction_the_laser_does_not_fix_keeps_the_odometry():
    cov = np.diag([4e-4, 4e-4, 1e-4])
    info = np.diag([0.0, 1e6, 1e6])  # parallel walls along x: y and theta measured
    result = fuse(np.array([0.10, 0.0, 0.0]), cov, np.array([0.30, 0.01, 0.002]), info, 0.99)
    assert result.accepted and result.dof == 2
    assert result.x[0] == pytest.approx(0.10)  # the laser's x is not evidence
    assert result.x[1] == pytest.approx(0.01, abs=1e-4)
    assert result.covariance[0, 0] == pytest.approx(4e-4)


def test_an_inconsistent_laser_estimate_falls_back_to_odometry():
    cov = np.diag([1e-6, 1e-6, 1e-6])
    x_odom = np.array([0.1, 0.0, 0.0])
    result = fuse(x_odom, cov, np.array([0.5, 0.0, 0.0]), np.eye(3) * 1e6, 0.99)
    assert not result.accepted and result.chi2 > 100
    np.testing.assert_array_equal(result.x, x_odom)


def test_the_odometry_covariance_grows_with_the_motion():
    params = FusionParams()
    small = odometry_covariance(Pose2D(0.05, 0.0, 0.01), params)
    large = odometry_covariance(Pose2D(0.5, 0.0, 0.3), params)
    assert np.all(np.diag(large) > np.diag(small))
    still = odometry_covariance(Pose2D(), params)
    np.testing.assert_allclose(np.diag(still), [1e-6, 1e-6, 1e-6])


def test_propagation_moves_heading_uncertainty_into_position():
    cov = propagate(Pose2D(0.0, 0.0, 0.0), np.diag([0.0, 0.0, 1e-2]), Pose2D(1.0, 0.0, 0.0),
                    np.zeros((3, 3)))
    assert cov[1, 1] == pytest.approx(1e-2) and cov[0, 0] == pytest.approx(0.0)


def test_bad_fusion_settings_are_named():
    with pytest.raises(ValueError, match="odom_noise"):
        FusionParams(odom_noise=(0.1, -1.0, 0.1, 0.1))
    with pytest.raises(ValueError, match="line_sigma"):
        FusionParams(line_sigma=0.0)


def test_a_laser_noisier_than_it_claims_gets_its_measured_factor():
    rng = np.random.default_rng(3)
    scale = NoiseScale(200)
    cov = np.diag([1e-6, 1e-6, 1e-8])  # odometry much better than the laser here
    info = np.diag([1e4, 1e4, 1e6])   # stated: 1 cm, 1 cm, 1 mrad
    for _ in range(300):
        err = rng.normal(0.0, [0.03, 0.03, 0.001])  # translation 3x worse than stated
        scale.add(fuse(np.zeros(3), cov, err, info, 0.99, scale.factors).samples)
    assert 6.0 < scale.factors[0] < 13.0  # variance ratio 9
    assert scale.factors[1] < 1.5


def test_noise_factors_never_fall_below_one_and_shrug_off_a_few_wrong_matches():
    rng = np.random.default_rng(4)
    scale = NoiseScale(100)
    cov = np.diag([1e-4, 1e-4, 1e-4])
    info = np.linalg.inv(cov)
    for k in range(200):
        err = rng.normal(0.0, 0.005, 3) if k % 25 else np.array([0.5, -0.5, 0.3])
        scale.add(fuse(np.zeros(3), cov, err, info, 0.99, scale.factors).samples)
    np.testing.assert_array_equal(scale.factors, [1.0, 1.0])
    off = NoiseScale(0)
    off.add([(0, 1e9)] * 50)
    np.testing.assert_array_equal(off.factors, [1.0, 1.0])


def test_a_larger_noise_factor_gives_the_laser_less_weight():
    cov = np.diag([1e-4, 1e-4, 1e-4])
    laser = np.array([0.01, 0.0, 0.0])
    plain = fuse(np.zeros(3), cov, laser, np.linalg.inv(cov), 0.99)
    wary = fuse(np.zeros(3), cov, laser, np.linalg.inv(cov), 0.99, (4.0, 1.0))
    assert plain.x[0] == pytest.approx(0.005) and wary.x[0] == pytest.approx(0.002)


def test_a_fast_turn_the_laser_sees_much_shorter_is_rejected():
    """A two-wall match during a fast turn that reports 11 of the odometry's 19 degrees."""
    odom = Pose2D(0.18, 0.02, math.radians(18.75))
    info = np.diag([1e4, 1e4, 1e5])
    result = fuse(odom.as_array(), odometry_covariance(odom, FusionParams()),
                  np.array([0.18, 0.02, math.radians(11.3)]), info, 0.99)
    assert not result.accepted


@pytest.mark.parametrize("name", ["split_merge", "ransac_ga", "wall_distance"])
def test_against_a_keyframe_the_laser_noise_does_not_add_up(name):
    """A robot standing still, 3 cm range noise, an odometry model wide enough that the
    laser leads: matched scan to scan the laser's errors add up over 200 updates; against
    a keyframe (the robot never moves 0.3 m from it) they do not."""
    walls = corridor(length=8.0, width=3.0, doors=((3.0, "left"), (5.0, "right")))
    here = Pose2D(2.0, 0.0, 0.0)
    final = {}
    for keyframe in (0.0, 0.3):
        rng = np.random.default_rng(0)
        loc = localizers.make(name, keyframe_distance=keyframe, odom_floor=(0.05, 0.05))
        loc.reset(cast(walls, here, noise=0.03, rng=rng), here)
        for _ in range(200):
            est = loc.update(cast(walls, here, noise=0.03, rng=rng), Pose2D())
        final[keyframe] = est.pose.distance_to(here) + abs(est.pose.theta)
    assert final[0.3] < 0.5 * final[0.0]
