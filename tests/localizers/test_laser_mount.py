"""Every localizer takes ``laser_mount``, so code can loop over ``localizers.available()``."""

from __future__ import annotations

import pytest

import localizers
from corridor_env.geometry import Pose2D, Scan


@pytest.mark.parametrize("name", localizers.available())
def test_every_localizer_accepts_and_checks_laser_mount(name):
    loc = localizers.make(name, laser_mount=(0.25, 0.0, 0.0))
    assert loc.params.laser_mount == Pose2D(0.25, 0.0, 0.0)
    with pytest.raises(ValueError, match="laser_mount"):
        localizers.make(name, laser_mount="front")


def test_odometry_estimate_does_not_depend_on_the_mount():
    """Dead reckoning composes robot increments onto robot poses: the mount changes nothing."""
    scan = Scan.from_observation([2.0] * 181)
    step = Pose2D(0.1, 0.02, 0.05)
    poses = []
    for mount in ((0.0, 0.0, 0.0), (0.25, 0.1, 0.3)):
        loc = localizers.make("odometry", laser_mount=mount)
        loc.reset(scan, pose=Pose2D(1.0, 2.0, 0.5))
        for _ in range(5):
            est = loc.update(scan, odom=step)
        poses.append(est.pose)
    assert poses[0] == poses[1]
    assert poses[0].x != 1.0
