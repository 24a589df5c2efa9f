"""The scripted SLAM routes and the suite's scoring of a method that revises its past."""

from __future__ import annotations

import numpy as np

from benchmarks import localizer_suite
from benchmarks.routes import ROUTES, Route, record_route
from corridor_env import scenarios

# one short loop of the aliased ladder: round the first cross corridor and on through the
# junction where it began
SHORT = Route(waypoints=((10.0, 0.0), (10.0, 16.0), (0.0, 16.0), (0.0, 0.0)), laps=1,
              overlap_m=12.0)


def test_named_slam_scenarios_exist_and_stay_out_of_the_default_suite():
    for name in localizer_suite.SLAM_SCENARIOS:
        assert name in scenarios.available() and name in ROUTES
    suite = localizer_suite.default_suite(quick=False)
    assert not set(suite.scenarios) & set(localizer_suite.SLAM_SCENARIOS)
    named = localizer_suite.default_suite(quick=False, scenarios=("aliased_corridors",))
    assert named.scenarios == ("aliased_corridors",)


def test_a_route_is_driven_on_the_true_pose_and_comes_back(tmp_path):
    traj, outcome = record_route("aliased_corridors", 0, SHORT)
    assert outcome == "route done"
    truth = traj.truth
    route = 8 + 16 + 10 + 16 + 12  # from the start (2, 0), round, and 12 m on
    step = np.hypot(*np.diff(truth[:, :2], axis=0).T)
    assert route - 3 < step.sum() < route  # the corners are cut a little
    # through the first junction again and 2 m up its cross corridor
    assert np.hypot(*(truth[-1, :2] - [10.0, 2.0])) < 0.5
    # the wheel odometry drifted meanwhile (the env's error sources)
    odom_end = traj.odom[-1] - traj.odom[0]
    true_end = truth[-1] - truth[0]
    assert np.hypot(*(odom_end[:2] - true_end[:2])) > 0.2
    again, _ = record_route("aliased_corridors", 0, SHORT)
    assert again.content_hash() == traj.content_hash()  # deterministic


def test_a_slam_replay_is_scored_on_its_final_trajectory_with_its_loops(tmp_path):
    # seed 0: final ATE 0.085 m (0.084 with the earlier numpy noise); over seeds 0-21 it
    # is below 0.1 m in 14 of 22 with corridor_env.noise's streams, 17 of 22 before
    traj, _ = record_route("aliased_corridors", 0, SHORT)
    path = traj.save(tmp_path / "trajectories" / "short.npz")
    config = {"mode": "replay", "scenario": "aliased_corridors", "seed": 0,
              "localizer": "icp_graph", "params": {},
              "trajectory": str(path.relative_to(tmp_path)),
              "trajectory_sha256": traj.content_hash()}
    out = localizer_suite.replay_task(config, str(tmp_path))
    assert out["loop_closures"] > 0 and out["false_loops"] == 0
    assert out["ate_rmse_m"] < out["online_ate_rmse_m"] and out["ate_rmse_m"] < 0.1
    assert 0.0 < out["aligned_ate_rmse_m"] <= out["ate_rmse_m"]
    plain = localizer_suite.replay_task({**config, "localizer": "icp"}, str(tmp_path))
    assert "false_loops" not in plain and plain["ate_rmse_m"] > out["ate_rmse_m"]
