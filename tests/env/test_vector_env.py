"""CorridorVectorEnv: make_vec, batched spaces, autoreset, determinism, agreement with the env."""

import math

import gymnasium
import numpy as np
import pytest

import corridor_env
from corridor_env.env import CorridorEnv
from corridor_env.geometry import Pose2D
from corridor_env.vector_env import CorridorVectorEnv

EXACT = {"laser_config": {"sigma": 0.0, "systematic_error": 0.0},
         "odometry_config": {"slip": 0.0, "wheel_diameter_error": 0.0, "track_width_error": 0.0}}
FIXED = """
name = "fixed"
[[corridor]]
path = [[0.0, 0.0], [30.0, 0.0]]
width = 3.0
[start]
pose = [2.0, 0.3, 0.05]
[goal]
position = [28.0, 0.0]
"""


def test_make_vec_gives_the_batched_env_with_the_time_limit():
    venv = gymnasium.make_vec(corridor_env.ENV_ID, num_envs=3, scenario="l_turn")
    assert isinstance(venv, CorridorVectorEnv) and venv.num_envs == 3
    assert venv.max_episode_steps == 1000
    obs, info = venv.reset(seed=0)
    assert venv.observation_space.contains(obs)
    assert obs["scan"].shape == (3, 181) and info["pose"].shape == (3, 3)
    obs, reward, term, trunc, info = venv.step(venv.action_space.sample())
    assert venv.observation_space.contains(obs)
    assert reward.shape == term.shape == trunc.shape == (3,)
    assert info["_pose"].all()


def test_same_seed_same_batches():
    actions = np.random.default_rng(0).uniform(-1, 1, (100, 4, 2))
    runs = []
    for _ in range(2):
        venv = CorridorVectorEnv(4, scenario="cluttered", max_episode_steps=30)
        obs, _ = venv.reset(seed=5)
        trace = [obs["scan"].copy()]
        for a in actions:
            trace.append(venv.step(a)[0]["scan"].copy())
        runs.append(np.array(trace))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_batched_scans_equal_the_world_ray_cast_at_each_pose():
    # default 80 m cm mode without errors: readings are the exact ranges rounded to 1 cm
    venv = CorridorVectorEnv(5, scenario="open_doors", **EXACT)
    obs, info = venv.reset(seed=2)
    for _ in range(5):
        obs, *_, info = venv.step(np.full((5, 2), 0.3))
    laser = venv.laser
    for k in range(5):
        exact, _ = laser.true_ranges(venv.worlds[k], Pose2D(*info["pose"][k]))
        ok = np.isfinite(exact)
        assert np.all(np.abs(obs["scan"][k][ok] - exact[ok]) <= 0.005 + 1e-5)


def test_robot_motion_matches_the_single_env(tmp_path):
    path = tmp_path / "fixed.toml"
    path.write_text(FIXED)
    venv = CorridorVectorEnv(3, scenario=path, **EXACT)
    env = CorridorEnv(scenario=path, **EXACT)
    venv.reset(seed=0)
    env.reset(seed=0)
    actions = np.random.default_rng(1).uniform(0.0, 0.8, (30, 2))
    for a in actions:
        _, _, vterm, _, vinfo = venv.step(np.tile(a, (3, 1)))
        _, _, term, _, info = env.step(a)
        assert not term and not vterm.any()
        for k in range(3):
            assert Pose2D(*vinfo["pose"][k]).is_close(info["pose"], atol=1e-9)
            assert Pose2D(*vinfo["odom_pose"][k]).is_close(info["odom_pose"], atol=1e-9)


def test_autoreset_next_step_restarts_a_finished_sub_env():
    venv = CorridorVectorEnv(2, scenario="straight")
    venv.reset(seed=3)
    into_wall = np.array([[1.0, 0.5], [0.2, 0.2]])  # sub-env 0 curves into a wall
    for _ in range(60):
        obs, reward, term, trunc, info = venv.step(into_wall)
        if term[0]:
            break
    assert term[0] and info["collision"][0]
    obs, reward, term, trunc, info = venv.step(np.array([[1.0, 1.0], [0.2, 0.2]]))
    assert reward[0] == 0.0 and not term[0] and not trunc[0]
    np.testing.assert_array_equal(obs["odometry"][0], np.zeros(3, np.float32))
    assert info["sim_time"][0] == 0.0 and info["sim_time"][1] > 1.0


def test_truncation_at_max_episode_steps():
    venv = CorridorVectorEnv(2, scenario="straight", max_episode_steps=3)
    venv.reset(seed=0)
    flags = [venv.step(np.zeros((2, 2)))[3].tolist() for _ in range(4)]
    assert flags == [[False, False], [False, False], [True, True], [False, False]]


@pytest.mark.parametrize("bad", [np.zeros((3, 2)), np.zeros(2), [[np.nan, 0.0], [0.0, 0.0]]])
def test_bad_batched_actions_raise(bad):
    venv = CorridorVectorEnv(2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="actions"):
        venv.step(bad)


def test_constructor_validates():
    with pytest.raises(ValueError, match="num_envs"):
        CorridorVectorEnv(0)
    with pytest.raises(ValueError, match="render_mode"):
        CorridorVectorEnv(2, render_mode="ascii")
    with pytest.raises(ValueError, match="max_episode_steps"):
        CorridorVectorEnv(2, max_episode_steps=0)
    assert math.isclose(CorridorVectorEnv(2).dt, 0.1)


def test_every_sensor_effect_works_batched():
    cfg = {"motion_distortion": True, "weak_echo_probability": 0.05, "dazzle_probability": 0.05,
           "grazing_weak_echo_probability": 0.5, "mixed_pixel_probability": 0.5}
    venv = CorridorVectorEnv(4, scenario="university", laser_config=cfg)
    obs, _ = venv.reset(seed=1)
    for _ in range(5):
        obs, *_ = venv.step(np.full((4, 2), 0.4))
    assert venv.observation_space.contains(obs)
    # dazzle/weak echoes read range_max in the observation
    assert (obs["scan"] == np.float32(venv.scan_geometry.range_max)).sum() > 10


def test_per_sub_env_reset_options():
    venv = CorridorVectorEnv(3, scenario="straight")
    starts = [(3.0, 0.0, 0.0), None, Pose2D(6.0, 0.2, 0.1)]
    obs, info = venv.reset(seed=0, options={"start": starts, "goal": [(20.0, 0.0), None, None],
                                            "scenario": ["straight", "straight", "u_trap"]})
    assert Pose2D(*info["pose"][0]).is_close(Pose2D(3.0, 0.0, 0.0))
    assert Pose2D(*info["pose"][2]).is_close(Pose2D(6.0, 0.2, 0.1))
    assert tuple(venv.worlds[0].goal) == (20.0, 0.0)
    assert [w.layout for w in venv.worlds][2] is venv.core.layouts[2]
    assert venv.core.scenarios[2].name == "u_trap" and venv.core.scenarios[1].name == "straight"
    # the same option for all sub-envs, and a partial reset that keeps the others
    obs, info = venv.reset(options={"start": (4.0, 0.0, 0.0)})
    assert np.allclose(info["pose"][:, 0], 4.0)
    before = obs["scan"].copy()
    for _ in range(3):
        obs, *_ = venv.step(np.full((3, 2), 0.5))
    moved = obs["scan"].copy()
    obs, info = venv.reset(options={"reset_mask": [True, False, False], "start": (4.0, 0.0, 0.0)})
    np.testing.assert_array_equal(obs["scan"][1:], moved[1:])
    assert info["pose"][0, 0] == 4.0 and not np.array_equal(obs["scan"][0], before[0])
    with pytest.raises(ValueError, match="one value or a sequence of 3"):
        venv.reset(options={"start": [(1.0, 0.0, 0.0)] * 2})
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": [True]})


def test_seed_lists_and_none_seed_the_sub_envs():
    a = CorridorVectorEnv(2, scenario="cluttered")
    b = CorridorVectorEnv(2, scenario="cluttered")
    _, ia = a.reset(seed=[7, 9])
    _, ib = b.reset(seed=7)
    np.testing.assert_array_equal(ia["pose"][0], ib["pose"][0])
    assert not np.array_equal(ia["pose"][1], ib["pose"][1])  # seed 9, not 8
    with pytest.raises(ValueError, match="2 entries"):
        a.reset(seed=[1, 2, 3])


def test_several_lasers_and_only_simulated_ones():
    from corridor_env.lms200_model import LMS200Config, SimulatedLMS200

    back = SimulatedLMS200(LMS200Config(mount=(-0.25, 0.0, math.pi)))
    venv = CorridorVectorEnv(2, laser=[None, back])
    obs, info = venv.reset(seed=0, options={"start": (10.0, 0.0, 0.0)})
    assert obs["scan_1"].shape == (2, 181) and info["scan_1"].shape == (2, 181)
    assert obs["scan_1"][0, 90] == pytest.approx(10.0 - 0.25, abs=0.1)
    with pytest.raises(ValueError, match="simulates its lasers"):
        CorridorVectorEnv(2, laser="lms200:/dev/nothing")


def test_render_one_sub_env_or_a_grid():
    venv = CorridorVectorEnv(4, scenario="l_turn", render_mode="rgb_array")
    venv.reset(seed=0)
    one = venv.render(envs=2)
    assert one.dtype == np.uint8 and one.shape[1] == 900
    grid = venv.render()
    assert grid.shape[1] == 2 * 302 and grid.shape[0] > one.shape[0] / 3
    colours = {tuple(c) for c in grid.reshape(-1, 3)[::5]}
    assert (40, 110, 200) in colours and (30, 30, 30) in colours
    with pytest.raises(ValueError, match="indices"):
        venv.render(envs=[5])
    venv.close()
