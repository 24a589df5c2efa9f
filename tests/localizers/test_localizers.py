"""The three thesis localizers on scans of known geometry displaced by known motions."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from localizer_scenes import cast, corridor, l_turn, office_corridor, person

import localizers
from corridor_env.geometry import Pose2D, Scan

THESIS = ("split_merge", "ransac_ga", "wall_distance")


def step_once(name, walls, start, motion, odom_error=Pose2D(), noise=0.0, seed=0,
              range_max=80.0, **params):
    """Reset at ``start``, update once at ``start ⊕ motion`` with a perturbed odometry
    increment; returns (estimate, true pose)."""
    rng = np.random.default_rng(seed)
    loc = localizers.make(name, **params)
    loc.reset(cast(walls, start, noise=noise, rng=rng, range_max=range_max), start)
    truth = start.compose(motion)
    est = loc.update(cast(walls, truth, noise=noise, rng=rng, range_max=range_max),
                     motion.compose(odom_error))
    return est, truth


@pytest.mark.parametrize("name", THESIS)
@pytest.mark.parametrize("motion", [Pose2D(0.05, 0.0, 0.0), Pose2D(0.1, 0.02, 0.03),
                                    Pose2D(0.08, -0.03, -0.04)])
def test_known_motion_in_the_thesis_corridor(name, motion):
    # the thesis's case: a corridor with doors, the robot a little turned, a short motion;
    # 5.5 m from the end wall, which then has the 20 points RANSAC needs (thesis 4.1)
    start = Pose2D(14.5, 0.15, 0.02)
    odom_error = Pose2D(0.02, -0.01, 0.01)  # odometry 2 cm, 1 cm and 0.6 deg off
    # far outside the fused profile's motion model (5 % of the motion): the laser estimate
    # alone is what is checked here (fuse=False)
    est, truth = step_once(name, office_corridor(), start, motion, odom_error, fuse=False)
    assert est.ok, est.reason
    assert est.unobservable == ()  # the end wall fixes the along-corridor motion
    assert est.pose.distance_to(truth) < 0.01
    assert abs(est.pose.theta - truth.theta) < 0.005


@pytest.mark.parametrize("name", THESIS)
def test_known_motion_at_an_l_turn(name):
    start = Pose2D(8.0, -0.2, 0.3)  # heading 17 deg off the corridor: the turned procedure
    motion = Pose2D(0.1, 0.01, 0.05)
    est, truth = step_once(name, l_turn(), start, motion, Pose2D(0.03, 0.0, -0.01), noise=0.003,
                           fuse=False)
    assert est.ok, est.reason
    assert est.pose.distance_to(truth) < 0.02
    assert abs(est.pose.theta - truth.theta) < 0.01


@pytest.mark.parametrize("name", THESIS)
def test_parallel_walls_leave_the_along_corridor_motion_to_odometry(name):
    # the LMS's 8 m mode, as in the thesis: the corridor's ends are out of range
    walls = corridor(length=40.0, width=2.4)
    start = Pose2D(20.0, 0.1, 0.0)
    motion = Pose2D(0.1, 0.02, 0.01)
    odom_error = Pose2D(0.03, 0.0, 0.0)  # only the odometry's along-wall error is wrong
    est, truth = step_once(name, walls, start, motion, odom_error, range_max=8.0)
    assert est.ok, est.reason
    assert est.unobservable == ("x",)
    measured = est.pose.relative_to(start)
    assert measured.x == pytest.approx(motion.compose(odom_error).x, abs=0.005)
    assert measured.y == pytest.approx(motion.y, abs=0.005)
    assert measured.theta == pytest.approx(motion.theta, abs=0.003)


def scan_like(ranges, n_beams=181):
    return Scan(ranges=np.broadcast_to(np.asarray(ranges, dtype=float), (n_beams,)),
                angle_min=-math.pi / 2, angle_increment=math.pi / (n_beams - 1), range_max=80.0)


@pytest.mark.parametrize("name", THESIS)
@pytest.mark.parametrize("ranges", [np.inf, np.nan, -np.inf], ids=["no-return", "nan", "too-close"])
def test_a_scan_without_valid_beams_carries_the_pose_forward(name, ranges):
    start = Pose2D(4.0, 0.15, 0.02)
    loc = localizers.make(name)
    loc.reset(cast(office_corridor(), start), start)
    odom = Pose2D(0.1, 0.0, 0.02)
    est = loc.update(scan_like(ranges), odom)
    assert not est.ok and est.reason
    assert est.pose.is_close(start.compose(odom))
    est = loc.update(scan_like(ranges), None)  # without odometry: the pose stays
    assert not est.ok and est.pose.is_close(start.compose(odom))


@pytest.mark.parametrize("name", THESIS)
def test_one_wall_only_never_raises(name):
    wall = np.array([[-50.0, -1.0, 50.0, -1.0]])
    start = Pose2D(0.0, 0.0, 0.0)
    odom = Pose2D(0.1, 0.0, 0.0)
    est, truth = step_once(name, wall, start, odom)
    if est.ok:  # a single wall fixes at most its normal and the heading
        assert "x" in est.unobservable
        assert est.pose.distance_to(truth) < 0.01
    else:
        assert est.reason and est.pose.is_close(start.compose(odom))


@pytest.mark.parametrize("name", THESIS)
@pytest.mark.parametrize("beams", [180, 181, 361, 721])
def test_any_beam_count_with_invalid_readings_and_people_in_view(name, beams):
    rng = np.random.default_rng(beams)
    walls = office_corridor()
    start = Pose2D(5.0, -0.1, 0.04)
    motion = Pose2D(0.06, 0.0, 0.01)
    fov = math.pi * (beams - 1) / 180 if beams == 180 else math.pi  # CARMEN: +90 deg missing
    people_before = np.vstack([person(7.0, 0.4), person(9.5, -0.5)])
    people_after = np.vstack([person(7.1, 0.3), person(9.3, -0.4)])  # they walk

    def scan(pose, people):
        s = cast(np.vstack([walls, people]), pose, n_beams=beams, fov=fov, noise=0.003, rng=rng)
        r = np.array(s.ranges)
        r[rng.choice(beams, beams // 20, replace=False)] = np.nan  # dazzle
        r[rng.choice(beams, beams // 20, replace=False)] = np.inf  # weak echo
        return s.replace(ranges=r)

    loc = localizers.make(name)
    loc.reset(scan(start, people_before), start)
    truth = start.compose(motion)
    est = loc.update(scan(truth, people_after), motion.compose(Pose2D(0.02, 0.0, 0.0)))
    if est.ok:
        assert est.pose.distance_to(truth) < 0.03
        assert abs(est.pose.theta - truth.theta) < 0.01
    else:
        assert est.reason


@pytest.mark.parametrize("name", THESIS)
def test_a_large_jump_between_scans_is_rejected_or_right(name):
    start = Pose2D(4.0, 0.15, 0.02)
    jump = Pose2D(3.0, 0.5, 0.6)
    loc = localizers.make(name)
    loc.reset(cast(office_corridor(), start), start)
    truth = start.compose(jump)
    est = loc.update(cast(office_corridor(), truth), None)  # no odometry: unexplained jump
    assert est.ok is False or est.pose.distance_to(truth) < 0.05
    if not est.ok:
        assert est.reason and est.pose.is_close(start)


@pytest.mark.parametrize("name", THESIS)
def test_malformed_input_raises(name):
    loc = localizers.make(name)
    with pytest.raises(RuntimeError, match="before reset"):
        loc.update(scan_like(1.0))
    loc.reset(cast(office_corridor(), Pose2D(4.0, 0.0, 0.0)), Pose2D(4.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="geometry changed"):
        loc.update(scan_like(1.0, n_beams=361))
    with pytest.raises(ValueError, match="odom"):
        loc.update(scan_like(1.0), (0.1, 0.0, 0.0))


@pytest.mark.parametrize(("name", "field", "value"), [
    ("split_merge", "threshold", 0.0),
    ("split_merge", "break_distance", -1.0),
    ("split_merge", "length_tolerance", -0.1),
    ("split_merge", "laser_mount", (0.1, 0.0)),
    ("ransac_ga", "min_points", 1),
    ("ransac_ga", "population", 2),
    ("ransac_ga", "init_spread", (0.1,)),
    ("wall_distance", "heading_tolerance", 1.0),
    ("wall_distance", "search_step", (0.0, 0.05)),
    ("wall_distance", "min_wall_points", 1),
])
def test_invalid_params_name_the_field(name, field, value):
    with pytest.raises(ValueError, match=field):
        localizers.make(name, **{field: value})
    with pytest.raises(ValueError, match="no field"):
        localizers.make(name, no_such_setting=1)


def test_ransac_ga_same_seed_same_estimates():
    def run(seed):
        rng = np.random.default_rng(1)
        loc = localizers.make("ransac_ga", seed=seed)
        pose = Pose2D(4.0, 0.1, 0.0)
        loc.reset(cast(office_corridor(), pose, noise=0.005, rng=rng), pose)
        out = []
        for _ in range(5):
            pose = pose.compose(Pose2D(0.05, 0.0, 0.01))
            out.append(loc.update(cast(office_corridor(), pose, noise=0.005, rng=rng),
                                  Pose2D(0.05, 0.0, 0.01)).pose)
        return out

    assert run(3) == run(3)


@pytest.mark.parametrize("name", THESIS)
def test_laser_mount_turns_sensor_motion_into_robot_motion(name):
    mount = Pose2D(0.25, 0.05, 0.0)
    start = Pose2D(4.0, 0.15, 0.02)
    motion = Pose2D(0.1, 0.01, 0.05)
    loc = localizers.make(name, laser_mount=mount)
    loc.reset(cast(office_corridor(), start.compose(mount)), start)
    truth = start.compose(motion)
    est = loc.update(cast(office_corridor(), truth.compose(mount)), motion)
    assert est.ok, est.reason
    assert est.pose.distance_to(truth) < 0.01
    assert abs(est.pose.theta - truth.theta) < 0.005


ranges = st.lists(st.one_of(st.floats(0.0, 30.0), st.just(math.inf), st.just(-math.inf),
                            st.just(math.nan)), min_size=181, max_size=181)


@pytest.mark.parametrize("name", THESIS)
@given(first=ranges, second=ranges, odom=st.one_of(st.none(), st.builds(
    Pose2D, st.floats(-1, 1), st.floats(-1, 1), st.floats(-math.pi, math.pi))))
def test_arbitrary_readings_never_raise(name, first, second, odom):
    loc = localizers.make(name)
    loc.reset(scan_like(first), Pose2D(1.0, 2.0, 0.3))
    est = loc.update(scan_like(second), odom)
    assert isinstance(est.pose, Pose2D)
    assert est.ok or est.reason
