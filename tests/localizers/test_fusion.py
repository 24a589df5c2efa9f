"""Information-form fusion of the laser and the odometry (localizers.fusion)."""

import numpy as np
import pytest

from corridor_env.geometry import Pose2D
from localizers.fusion import FusionParams, fuse, odometry_covariance, propagate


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
