"""Method 3 (thesis section 5): wall categories, eq. 5.2 and the axis assumption."""

import math

import numpy as np
import pytest
from localizer_scenes import cast, corridor, l_turn

import localizers
from corridor_env.geometry import Pose2D
from localizers.wall_distance import point_line_distance


def test_eq_5_2_point_to_line_distance():
    assert point_line_distance(0.0, 1.5) == pytest.approx(1.5)
    assert point_line_distance(1.0, 2.0) == pytest.approx(math.sqrt(2.0))
    assert point_line_distance(-2.0, 3.0, 1.0, 1.0) == pytest.approx(0.0)


@pytest.mark.parametrize("theta", [0.02, -0.03, 0.2, -0.25], ids=["parallel+", "parallel-",
                                                                   "turned-left", "turned-right"])
def test_walls_are_categorized_in_rep103_frames(theta):
    # left = +y (the thesis's left walls at negative y are at positive y here)
    pose = Pose2D(6.0, 0.3, theta)
    loc = localizers.make("wall_distance")
    scan = cast(corridor(length=20.0, width=2.4), pose, noise=0.002,
                rng=np.random.default_rng(1))
    loc.reset(scan, pose)
    walls = loc.find_walls(scan, theta)
    assert set(walls) == {"opposite", "left", "right"}
    assert walls["left"].distance == pytest.approx(1.2 - 0.3, abs=0.01)
    assert walls["right"].distance == pytest.approx(1.2 + 0.3, abs=0.01)
    assert walls["opposite"].distance == pytest.approx(20.0 - 6.0, abs=0.05)
    assert -walls["left"].angle == pytest.approx(theta, abs=0.005)  # theta from side slopes


def test_after_the_l_turn_the_axes_swap():
    pose = Pose2D(12.0, 4.0, math.pi / 2 + 0.01)  # in the north branch, heading north
    loc = localizers.make("wall_distance", fuse=False)  # the odometry is 30 % off
    scan = cast(l_turn(), pose)
    loc.reset(scan, pose)
    motion = Pose2D(0.1, 0.02, 0.0)
    est = loc.update(cast(l_turn(), pose.compose(motion)), motion.compose(Pose2D(0.03, 0.0, 0.0)))
    assert est.ok and est.unobservable == ()
    assert est.pose.distance_to(pose.compose(motion)) < 0.005
    # the robot's left is the map's -x: 0.02 m to the left brings it to 1.18 m of x = 10.8
    assert est.info["axis_distances"][2] == pytest.approx(12.0 - 10.8 - 0.02, abs=0.005)


def test_walls_off_the_map_axes_are_reported_not_used():
    # the thesis's axis assumption (the fused profile finds the axes, below): the pose says
    # the robot is aligned with the map, but the walls it sees run at 45 deg to its
    # heading: no wall fits the axis-aligned categories
    walls = corridor(length=20.0, width=2.4)
    actual = Pose2D(10.0, 0.0, math.radians(45.0))
    believed = Pose2D(10.0, 0.0, 0.0)
    loc = localizers.make("wall_distance", fuse=False)
    loc.reset(cast(walls, actual), believed)
    odom = Pose2D(0.1, 0.0, 0.0)
    est = loc.update(cast(walls, actual.compose(odom)), odom)
    assert not est.ok and "wall" in est.reason
    assert est.pose.is_close(believed.compose(odom))


def test_the_fused_profile_finds_a_building_turned_from_the_start_frame():
    # a log's map frame is its start frame: here the corridor runs at 30 deg to it. The
    # odometry misses a 1 cm sideways slip per step; the side walls see it
    turn = math.radians(30.0)
    c, s = math.cos(turn), math.sin(turn)
    w = corridor(length=20.0, width=2.4)
    walls = np.column_stack([c * w[:, 0] - s * w[:, 1], s * w[:, 0] + c * w[:, 1],
                             c * w[:, 2] - s * w[:, 3], s * w[:, 2] + c * w[:, 3]])
    start = Pose2D(0.0, 0.0, turn).compose(Pose2D(5.0, 0.0, 0.0))
    step, odom = Pose2D(0.1, 0.01, 0.0), Pose2D(0.1, 0.0, 0.0)
    rng = np.random.default_rng(3)
    loc = localizers.make("wall_distance")
    pose = start
    loc.reset(cast(walls, pose, noise=0.002, rng=rng), pose)
    for _ in range(10):
        pose = pose.compose(step)
        est = loc.update(cast(walls, pose, noise=0.002, rng=rng), odom)
        assert est.ok, est.reason
    odometry_error = start.compose(Pose2D(1.0, 0.0, 0.0)).distance_to(pose)  # 0.1 m
    assert est.pose.distance_to(pose) < 0.75 * odometry_error


def test_a_wall_direction_is_known_to_its_ends_line_sigma():
    # the change of a wall's direction between two scans: each scan's direction error is
    # a fit's 12 rms^2 / (n L^2) plus line_sigma at each end, 2 line_sigma^2 / L^2
    from localizers.wall_distance import Wall, WallDistanceParams, _wall_increment

    params = WallDistanceParams()
    wall = Wall("left", (0.0, 1.0), 1.0, 0.0, (-1.0, 1.0), (1.0, 1.0), 41, rms=0.01)
    _, info = _wall_increment([(wall, wall)], np.zeros(3), params)
    one = (2.0 * params.line_sigma ** 2 + 12.0 * 0.01 ** 2 / 41) / 2.0 ** 2
    assert info[2, 2] == pytest.approx(1.0 / (2.0 * one), rel=1e-12)
