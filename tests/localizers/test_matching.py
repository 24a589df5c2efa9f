"""D&A association (thesis 3.6), the rigid transform (3.1, 3.2) and the GA (4.5, eq. 4.2)."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from localizer_scenes import cast, office_corridor

from corridor_env.geometry import Pose2D
from localizers.association import Association, AssociationParams, distance_angle
from localizers.features import LineSegment, scan_points, split_and_merge
from localizers.genetic import GAParams, PairObjective, minimize_ga, objective_value
from localizers.transform import matched_point_pairs, rigid_fit

poses = st.builds(Pose2D, st.floats(-3, 3), st.floats(-3, 3), st.floats(-math.pi, math.pi))
small_motions = st.builds(Pose2D, st.floats(-0.3, 0.3), st.floats(-0.3, 0.3),
                          st.floats(-0.3, 0.3))


def seg(x0, y0, x1, y1):
    return LineSegment(x0, y0, x1, y1, 10)


def test_da_takes_the_longest_length_matched_pair_as_reference():
    previous = [seg(0, 1, 1, 1), seg(0, -1, 5, -1), seg(3, -1, 3, 2)]
    current = [seg(3, -1, 3, 2), seg(0, -1, 5.2, -1), seg(0, 1, 1.1, 1)]
    assoc = distance_angle(previous, current, AssociationParams(length_tolerance=0.3))
    assert assoc.pairs[0] == (1, 1)  # the 5 m wall, |5 - 5.2| < 0.3 (eq. 3.9)
    assert assoc.pairs[1] == (2, 0)  # the crossing 3 m wall, angle to the reference kept
    assert assoc.crossing


def test_da_changes_a_reference_that_has_no_valid_second_pair():
    # the longest pair (0, 0) is a wrong match: no other segment keeps its angle to it;
    # the next reference (1, 1) with (2, 2) is consistent
    previous = [seg(0, 0, 6, 0), seg(0, 2, 4, 2), seg(5, 2, 5, 5)]
    current = [seg(0, 0, 0, 6), seg(0, 2, 4, 2), seg(5, 2, 5, 5)]
    params = AssociationParams(max_rotation=math.pi)
    assert distance_angle(previous, current, params).pairs == ((1, 1), (2, 2))


def test_da_length_and_angle_thresholds():
    previous = [seg(0, 0, 4, 0), seg(0, 0, 0, 3)]
    assert distance_angle(previous, [seg(0, 0, 4.6, 0), seg(0, 0, 0, 3)],
                          AssociationParams(length_tolerance=0.5)) is None  # |4 - 4.6| > 0.5
    turned = [seg(0, 0, 4, 0), seg(0, 0, -0.2, 3)]  # the angle between them changed by 4 deg
    assert distance_angle(previous, turned, AssociationParams(angle_tolerance=0.05)) is None
    assert distance_angle(previous, turned, AssociationParams(angle_tolerance=0.1)) is not None
    assert distance_angle(previous[:1], turned) is None  # fewer than two segments


def test_association_params_validate():
    with pytest.raises(ValueError, match="length_tolerance"):
        AssociationParams(length_tolerance=0.0)
    with pytest.raises(ValueError, match="max_rotation"):
        AssociationParams(max_rotation=4.0)


@given(poses, small_motions)
def test_rigid_fit_recovers_a_known_transform(pose, motion):
    rng = np.random.default_rng(0)
    p = rng.uniform(-5, 5, (12, 2))
    q = motion.transform_points(p)  # eq. 3.1: q = R p + T
    assert rigid_fit(p, q).is_close(motion, atol=1e-9)
    # and it is frame-free: moving both sets by a pose moves the answer by conjugation
    moved = rigid_fit(pose.transform_points(p), pose.transform_points(q))
    assert moved.is_close(pose.compose(motion).compose(pose.inverse()), atol=1e-9)


scan_steps = st.builds(Pose2D, st.floats(-0.15, 0.15), st.floats(-0.15, 0.15),
                       st.floats(-0.1, 0.1))


@given(scan_steps)
def test_matched_lines_give_the_motion_between_two_scans(motion):
    walls = office_corridor()
    start = Pose2D(14.5, 0.1, 0.02)
    segments = []
    for pose in (start, start.compose(motion)):
        pts, beams = scan_points(cast(walls, pose))
        segments.append(split_and_merge(pts, 0.1, beams=beams, break_distance=0.5, refit=True,
                                        min_points=5))
    assoc = distance_angle(*segments, AssociationParams(max_offset=math.inf,
                                                        max_rotation=math.pi))
    assert assoc is not None and assoc.crossing
    q, p = matched_point_pairs(*segments, assoc)
    assert rigid_fit(p, q).is_close(motion, atol=1e-6)


def test_parallel_matches_take_the_along_wall_motion_from_the_prior():
    previous = [seg(0, -1, 5, -1), seg(5, 1, 0, 1)]
    motion = Pose2D(0.2, 0.1, 0.0)
    current = [s.transformed(motion.inverse()) for s in previous]
    assoc = Association(pairs=((0, 0), (1, 1)), crossing=False)
    prior = Pose2D(0.35, 0.0, 0.0)
    q, p = matched_point_pairs(previous, current, assoc, prior)
    found = rigid_fit(p, q)
    assert found.x == pytest.approx(prior.x) and found.y == pytest.approx(motion.y)


@given(small_motions, st.integers(0, 2**32 - 1))
def test_pair_objective_is_eq_4_2(motion, seed):
    rng = np.random.default_rng(seed)
    p, q = rng.normal(0, 3, (20, 2)), rng.normal(0, 3, (20, 2))
    value = PairObjective(p, q)(np.array([[motion.theta, motion.x, motion.y]]))[0]
    assert value == pytest.approx(objective_value(p, q, motion), rel=1e-9, abs=1e-9)


@given(small_motions, st.integers(0, 2**32 - 1))
def test_ga_reaches_the_least_squares_optimum(motion, seed):
    rng = np.random.default_rng(seed)
    p = rng.uniform(-4, 4, (20, 2))
    q = motion.transform_points(p) + rng.normal(0, 0.003, p.shape)
    prior = motion.compose(Pose2D(0.03, -0.02, 0.01))  # odometry a few cm off
    result = minimize_ga(PairObjective(p, q), prior, rng)
    best = rigid_fit(p, q)
    # within 1e-5 m^2 of the optimum (1500 random cases: at most 2e-6) and 3 mm of it
    assert result.objective <= objective_value(p, q, best) + 1e-5
    assert result.motion.distance_to(best) < 3e-3
    assert abs(result.motion.theta - best.theta) < 1e-3


def test_ga_is_deterministic_and_stops_on_the_generation_count():
    rng = np.random.default_rng(0)
    p = rng.uniform(-4, 4, (20, 2))
    q = Pose2D(0.1, 0.0, 0.02).transform_points(p)
    a = minimize_ga(PairObjective(p, q), Pose2D(), np.random.default_rng(5))
    b = minimize_ga(PairObjective(p, q), Pose2D(), np.random.default_rng(5))
    assert a == b
    short = minimize_ga(PairObjective(p, q), Pose2D(), np.random.default_rng(5),
                        GAParams(max_generations=3))
    assert short.generations == 3 and short.objective >= a.objective
    with pytest.raises(ValueError, match="elite"):
        GAParams(population=8, elite=8)
