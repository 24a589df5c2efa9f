"""The thesis profile (laser only, every departure off) and the fused profile (issue 9)."""

import math

import numpy as np
import pytest
from localizer_scenes import cast, office_corridor

import localizers
from corridor_env.geometry import Pose2D
from localizers.genetic import PairObjective, objective_value
from localizers.matlab_ga import MatlabGAParams, minimize_matlab_ga
from localizers.msac import msac_transform
from localizers.transform import rigid_fit

THESIS = ("split_merge", "ransac_ga", "wall_distance")


def corridor_run(steps=4, seed=0):
    """Scans of the office corridor along a short, slightly turning path, with odometry
    increments that are 3 cm and 1 deg off per step."""
    rng = np.random.default_rng(seed)
    pose, poses = Pose2D(12.0, 0.1, 0.03), []
    for _ in range(steps + 1):
        poses.append(pose)
        pose = pose.compose(Pose2D(0.1, 0.0, 0.02))
    scans = [cast(office_corridor(), p, noise=0.003, rng=rng) for p in poses]
    odom = [b.relative_to(a).compose(Pose2D(0.03, 0.01, 0.017))
            for a, b in zip(poses[:-1], poses[1:], strict=True)]
    return scans, odom, poses


@pytest.mark.parametrize("name", THESIS)
def test_the_thesis_profile_is_laser_only(name):
    scans, odom, poses = corridor_run()
    with_odom = localizers.make(name, profile="thesis")
    without = localizers.make(name, profile="thesis")
    for loc in (with_odom, without):
        loc.reset(scans[0], poses[0])
    for scan, increment in zip(scans[1:], odom, strict=True):
        a, b = with_odom.update(scan, increment), without.update(scan, None)
        assert a.pose == b.pose and a.ok == b.ok and a.reason == b.reason
        np.testing.assert_array_equal(a.covariance, b.covariance)


@pytest.mark.parametrize("name", THESIS)
def test_a_profile_only_changes_defaults_and_a_keyword_flips_one_departure(name):
    thesis = localizers.make(name, profile="thesis")
    assert thesis.params.use_odometry is False and thesis.params.fuse is False
    one_back = localizers.make(name, profile="thesis", use_odometry=True)
    assert one_back.params.use_odometry is True and one_back.params.fuse is False
    fused = localizers.make(name)
    assert fused.profile == "fused" and fused.params.use_odometry and fused.params.fuse
    with pytest.raises(ValueError, match="unknown profile 'matlab'"):
        localizers.make(name, profile="matlab")


def test_the_thesis_settings_are_the_thesis_s():
    sm = localizers.make("split_merge", profile="thesis").params
    assert (sm.threshold, sm.break_distance, sm.refit, sm.min_points) == (0.10, math.inf, False, 2)
    assert (sm.length_tolerance, sm.length_ratio, sm.reference) == (0.01, 0.0, "random")
    assert (sm.pairs, sm.solver, sm.max_jump) == ("end_points", "msac", math.inf)
    rg = localizers.make("ransac_ga", profile="thesis").params
    assert (rg.threshold, rg.min_remaining, rg.pick, rg.refit, rg.max_gap) == (
        0.05, 20, "first", False, math.inf)
    assert (rg.solver, rg.ga_population, rg.ga_elite_count, rg.ga_crossover_fraction,
            rg.ga_max_generations, rg.ga_max_stall_generations, rg.ga_function_tolerance) == (
        "matlab_ga", 50, 3, 0.8, 300, 50, 1e-6)
    wd = localizers.make("wall_distance", profile="thesis").params
    assert (wd.search, wd.max_wall_jump, wd.opposite_wall) == ("nested", math.inf, "longest")


def test_the_random_reference_follows_the_seed():
    scans, _, poses = corridor_run(steps=3)

    def run(seed):
        loc = localizers.make("split_merge", profile="thesis", seed=seed)
        loc.reset(scans[0], poses[0])
        return [loc.update(s).pose for s in scans[1:]]

    assert run(3) == run(3)


@pytest.mark.parametrize("trial", range(4))
def test_the_thesis_ga_minimizes_eq_4_2(trial):
    # noise-free matched pairs: the closed-form optimum is the true motion (E ~ 0); the
    # GA, from a random population over its search box with no prior, must come within
    # 1 % of the optimum's objective plus 1e-6 m^2
    rng = np.random.default_rng(100 + trial)
    p = rng.uniform(-6.0, 6.0, (100, 2))
    motion = Pose2D(rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-0.2, 0.2))
    q = motion.transform_points(p)
    best = objective_value(p, q, rigid_fit(p, q))
    result = minimize_matlab_ga(PairObjective(p, q), np.random.default_rng(trial),
                                MatlabGAParams())
    assert result.objective <= 1.01 * best + 1e-6
    assert result.generations > MatlabGAParams().ga_max_stall_generations  # the stall rule's window
    assert objective_value(p, q, result.motion) == pytest.approx(result.objective, abs=1e-12)


@pytest.mark.parametrize("kind", ["similarity", "rigid"])
def test_msac_recovers_the_transform_despite_outliers(kind):
    rng = np.random.default_rng(5)
    p = rng.uniform(-3.0, 3.0, (40, 2))
    motion = Pose2D(0.2, -0.1, 0.15)
    q = motion.transform_points(p) + rng.normal(0.0, 0.002, p.shape)
    q[:8] += rng.uniform(0.5, 1.0, (8, 2))  # 20 % wrong matches
    fit = msac_transform(p, q, rng, kind, max_distance=0.015)
    assert fit.ok and not fit.inliers[:8].any() and fit.inliers[8:].mean() > 0.9
    assert fit.theta == pytest.approx(0.15, abs=2e-3)
    assert fit.t == pytest.approx((0.2, -0.1), abs=5e-3)
    if kind == "rigid":
        assert fit.scale == 1.0


@pytest.mark.parametrize("name", THESIS)
def test_the_estimate_carries_a_covariance(name):
    scans, odom, poses = corridor_run(steps=2)
    loc = localizers.make(name)
    loc.reset(scans[0], poses[0])
    for scan, increment in zip(scans[1:], odom, strict=True):
        est = loc.update(scan, increment)
        assert est.covariance.shape == (3, 3)
        np.testing.assert_allclose(est.covariance, est.covariance.T, atol=1e-12)
        assert np.linalg.eigvalsh(est.covariance).min() > -1e-12
