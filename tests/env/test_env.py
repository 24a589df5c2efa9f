"""CorridorEnv: Gymnasium conformance, determinism, action checks, reward and termination."""

import math
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import corridor_env
from corridor_env.env import CorridorEnv
from corridor_env.geometry import Pose2D, Scan

OUR_IDS = sorted(i for i in gymnasium.registry if i.startswith("corridor_env/"))


def test_our_ids_are_registered():
    assert corridor_env.ENV_ID in OUR_IDS


@pytest.mark.parametrize("env_id", OUR_IDS)
@pytest.mark.parametrize("scenario", ["straight", "cluttered"])
def test_check_env_passes_without_warnings(env_id, scenario):
    env = gymnasium.make(env_id, scenario=scenario, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)  # includes the render check of both render modes
    env.close()


@pytest.mark.parametrize("env_id", OUR_IDS)
def test_same_seed_gives_identical_observations_for_500_steps(env_id):
    envs = [gymnasium.make(env_id, scenario="cluttered") for _ in range(2)]
    actions = np.random.default_rng(3).uniform(-1, 1, (500, 2)).astype(np.float32)
    obs = [e.reset(seed=11)[0] for e in envs]
    for a in actions:
        for k in obs[0]:
            np.testing.assert_array_equal(obs[0][k], obs[1][k])
        results = [e.step(a) for e in envs]
        obs = [r[0] for r in results]
        assert results[0][1] == results[1][1]
        if results[0][2] or results[0][3]:
            obs = [e.reset()[0] for e in envs]
    for e in envs:
        e.close()


@pytest.mark.parametrize("env_id", OUR_IDS)
def test_different_seeds_give_different_episodes(env_id):
    env = gymnasium.make(env_id)
    a = env.reset(seed=1)[1]["pose"]
    b = env.reset(seed=2)[1]["pose"]
    assert not a.is_close(b)


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0, np.inf], [0.1], [[0.1, 0.2]], "fast", None])
def test_bad_actions_raise_value_error(bad):
    env = CorridorEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(bad)


def test_out_of_range_action_is_clipped_to_motor_limit():
    env = CorridorEnv(robot_config={"max_wheel_speed": 0.5, "max_wheel_accel": 100.0},
                      odometry_config={"slip": 0.0})
    env.reset(seed=0, options={"start": (2.0, 0.0, 0.0), "goal": (28.0, 0.0)})
    _, _, _, _, info = env.step([5.0, 5.0])
    assert env.wheel_speeds == (0.5, 0.5)
    travelled = info["pose"].x - 2.0
    assert travelled == pytest.approx(0.5 * env.dt, rel=0.02)


def test_acceleration_limit_ramps_wheel_speed():
    env = CorridorEnv(robot_config={"max_wheel_accel": 1.0})
    env.reset(seed=0, options={"start": (2.0, 0.0, 0.0)})
    speeds = []
    for _ in range(12):
        env.step([1.0, 1.0])
        speeds.append(env.wheel_speeds[0])
    np.testing.assert_allclose(speeds[:10], 0.1 * np.arange(1, 11), atol=1e-12)
    assert speeds[-1] == 1.0


def test_observation_info_and_odometry_frame():
    env = CorridorEnv(odometry_config={"slip": 0.0, "wheel_diameter_error": 0.0,
                                       "track_width_error": 0.0})
    start = Pose2D(3.0, 0.2, 0.1)
    obs, info = env.reset(seed=0, options={"start": start, "goal": (20.0, -0.5)})
    assert set(info) >= {"pose", "odom_pose", "scan", "collision", "distance_to_goal", "sim_time"}
    assert isinstance(info["scan"], Scan) and info["scan"].n_beams == 181
    assert info["pose"].is_close(start)
    np.testing.assert_array_equal(obs["odometry"], np.zeros(3, np.float32))
    g = Pose2D(20.0, -0.5, 0.0).relative_to(start)
    np.testing.assert_allclose(obs["goal"], [g.x, g.y], atol=1e-5)
    np.testing.assert_array_equal(obs["scan"], info["scan"].to_observation())
    for _ in range(10):
        obs, _, _, _, info = env.step([0.6, 0.7])
    assert info["sim_time"] == pytest.approx(1.0)
    # without errors, odometry differs from the truth only by encoder quantization
    true_in_odom = info["pose"].relative_to(start)
    assert true_in_odom.is_close(info["odom_pose"], atol=2e-3)
    assert info["distance_to_goal"] == pytest.approx(info["pose"].distance_to(Pose2D(20.0, -0.5)))


def test_driving_into_a_wall_is_a_collision_with_penalty():
    env = CorridorEnv()
    env.reset(seed=0, options={"start": (3.0, 0.0, math.pi / 2)})
    for _ in range(30):
        _, reward, terminated, _, info = env.step([1.0, 1.0])
        if terminated:
            break
    assert terminated and info["collision"] and not info["goal_reached"]
    assert reward < -env.reward_config.collision_penalty + 1.0
    assert info["pose"].y < 1.0  # the wall held the robot


def test_reaching_the_goal_terminates_with_progress_reward():
    env = CorridorEnv(robot_config={"max_wheel_accel": 100.0})
    env.reset(seed=0, options={"start": (2.0, 0.0, 0.0), "goal": (3.0, 0.0)})
    total = 0.0
    for _ in range(20):
        _, reward, terminated, _, info = env.step([1.0, 1.0])
        total += reward
        if terminated:
            break
    assert terminated and info["goal_reached"] and not info["collision"]
    assert info["distance_to_goal"] <= env.reward_config.goal_tolerance
    assert total > 0.5


def test_reset_options_validate():
    env = CorridorEnv()
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(seed=0, options={"speed": 1})
    with pytest.raises(ValueError, match="wall"):
        env.reset(seed=0, options={"start": (3.0, 0.9, 0.0)})
    with pytest.raises(ValueError, match="free space"):
        env.reset(seed=0, options={"goal": (50.0, 0.0)})
    obs, info = env.reset(seed=0, options={"scenario": "l_turn"})
    assert env.scenario.name == "l_turn"


def test_step_before_reset_raises():
    with pytest.raises(RuntimeError, match="reset"):
        CorridorEnv().step([0.0, 0.0])


def test_constructor_validates():
    with pytest.raises(ValueError, match="unknown scenario"):
        CorridorEnv(scenario="nowhere")
    with pytest.raises(ValueError, match="max_wheel_speed"):
        CorridorEnv(robot_config={"max_wheel_speed": -1.0})
    with pytest.raises(ValueError, match="no field"):
        CorridorEnv(laser_config={"beams": 3})
    with pytest.raises(ValueError, match="unknown laser source 'sick'; available: .*lms200"):
        CorridorEnv(laser="sick:/dev/ttyUSB0")
    with pytest.raises(ValueError, match="laser string"):
        CorridorEnv(laser="/dev/ttyUSB0")
    with pytest.raises(ValueError, match="render_mode"):
        CorridorEnv(render_mode="ascii")


def test_two_lasers_give_two_scans():
    from corridor_env.lms200_model import LMS200Config, SimulatedLMS200

    back = SimulatedLMS200(LMS200Config(mount=(-0.25, 0.0, math.pi)))
    env = CorridorEnv(laser=[None, back])
    obs, info = env.reset(seed=0, options={"start": (10.0, 0.0, 0.0)})
    assert set(obs) == {"scan", "scan_1", "odometry", "goal"}
    assert env.observation_space.contains(obs)
    # the front scanner sees the far end wall 20 m ahead, the back one the near end 10 m behind
    assert obs["scan"][90] == pytest.approx(30.0 - 10.25, abs=0.1)
    assert obs["scan_1"][90] == pytest.approx(10.0 - 0.25, abs=0.1)


def test_unwrapped_exposes_map_start_goal_and_geometry():
    env = gymnasium.make(corridor_env.ENV_ID, scenario="t_junction")
    env.reset(seed=0)
    u = env.unwrapped
    assert u.scenario.name == "t_junction"
    assert u.world.walls.length > 0
    assert u.scan_geometry.n_beams == 181
    assert u.scenario.free_space.contains(
        __import__("shapely").Point(u.world.start.x, u.world.start.y))
