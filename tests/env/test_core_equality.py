"""One core: sub-env k of the vector env is the single env seeded s + k, bit for bit, with
every error source on (noise, quantization, systematic error, dazzle and weak echoes, mixed
pixels, motion during the sweep, odometry errors, random obstacles, people), two lasers,
collisions, truncations and autoresets."""

import gymnasium
import numpy as np
import pytest

import corridor_env

BUSY = """
name = "busy"
[[corridor]]
path = [[0.0, 0.0], [14.0, 0.0], [14.0, 8.0]]
width = 3.0
[start]
pose = [1.5, 0.0, 0.0]
jitter = [0.4, 0.4, 0.3]
[goal]
position = [14.0, 6.5]
jitter = [0.3, 0.3]
[random_obstacles]
count = [1, 3]
size = [0.2, 0.5]
region = [4.0, -1.2, 12.0, 1.2]
clearance = 1.0
[[mover]]
path = [[10.0, 0.6], [3.0, -0.6]]
speed = 0.8
size = 0.4
[[mover]]
path = [[14.0, 7.0], [14.0, 1.0]]
speed = 0.5
size = 0.5
[[laser]]
mount = [0.25, 0.0, 0.0]
[[laser]]
mount = [-0.25, 0.0, 3.141592653589793]
"""
EVERYTHING = {
    "laser_config": {"sigma": 0.01, "weak_echo_probability": 0.02,
                     "grazing_weak_echo_probability": 0.3, "dazzle_probability": 0.01,
                     "mixed_pixel_probability": 0.5, "motion_distortion": True},
    "odometry_config": {"slip": 0.05, "wheel_diameter_error": 0.01, "track_width_error": 0.02,
                        "encoder_ticks": 512},
}
INFO_ARRAYS = ("pose", "odom_pose", "start_pose")
INFO_SCALARS = ("collision", "goal_reached", "distance_to_goal", "sim_time", "certified",
                "redraws")


def _assert_same(k, single, batch):
    obs, reward, terminated, truncated, info = single
    vobs, vreward, vterminated, vtruncated, vinfo = batch
    assert set(obs) == set(vobs) == {"scan", "scan_1", "odometry", "goal"}
    for key in obs:
        np.testing.assert_array_equal(obs[key], vobs[key][k], err_msg=key)
        assert obs[key].dtype == vobs[key].dtype
    assert (reward, terminated, truncated) == (vreward[k], vterminated[k], vtruncated[k])
    for key in INFO_ARRAYS:
        np.testing.assert_array_equal(info[key].as_array(), vinfo[key][k], err_msg=key)
    for key in INFO_SCALARS:
        assert info[key] == vinfo[key][k], key
    for j, scan in enumerate(info["scans"]):
        np.testing.assert_array_equal(scan.ranges, vinfo["scan" if j == 0 else f"scan_{j}"][k])


@pytest.mark.parametrize("seed", [3, 20])
def test_each_sub_env_is_the_single_env_with_its_seed(tmp_path, seed):
    path = tmp_path / "busy.toml"
    path.write_text(BUSY)
    n, steps, limit = 3, 300, 45
    kwargs = dict(scenario=str(path), max_episode_steps=limit, **EVERYTHING)
    venv = gymnasium.make_vec(corridor_env.ENV_ID, num_envs=n, **kwargs)
    envs = [gymnasium.make(corridor_env.ENV_ID, **kwargs) for _ in range(n)]
    actions = np.random.default_rng(seed).uniform(-0.3, 1.0, (steps, n, 2)).astype(np.float32)
    vobs, vinfo = venv.reset(seed=seed)
    singles = [env.reset(seed=seed + k) for k, env in enumerate(envs)]
    done = [False] * n
    for k in range(n):
        _assert_same(k, (*singles[k][:1], 0.0, False, False, singles[k][1]),
                     (vobs, np.zeros(n), np.zeros(n, bool), np.zeros(n, bool), vinfo))
    events = {"collision": 0, "truncated": 0}
    for a in actions:
        batch = venv.step(a)
        for k, env in enumerate(envs):
            if done[k]:  # NEXT_STEP autoreset: the single env resets without a seed
                obs, info = env.reset()
                single = (obs, 0.0, False, False, info)
            else:
                single = env.step(a[k])
            _assert_same(k, single, batch)
            done[k] = single[2] or single[3]
            events["collision"] += single[4]["collision"]
            events["truncated"] += single[3]
    assert events["collision"] > 0 and events["truncated"] > 0, events
    assert all(w.n_movers == 2 for w in venv.unwrapped.worlds)


def test_sub_envs_are_independent_worlds(tmp_path):
    path = tmp_path / "busy.toml"
    path.write_text(BUSY)
    venv = gymnasium.make_vec(corridor_env.ENV_ID, num_envs=3, scenario=str(path))
    venv.reset(seed=0)
    worlds = venv.unwrapped.worlds
    assert len({id(w) for w in worlds}) == 3
    centers = [w.mover_centers.copy() for w in worlds]
    assert not np.array_equal(centers[0], centers[1])  # each its own people
    assert len({tuple(map(tuple, w.segments)) for w in worlds}) > 1  # own random obstacles
    plain = gymnasium.make_vec(corridor_env.ENV_ID, num_envs=3, scenario="straight")
    plain.reset(seed=0)
    grids = {id(w.grid) for w in plain.unwrapped.worlds}
    assert len(grids) == 1  # same walls: one shared static grid


def test_reseeding_restarts_every_stream(tmp_path):
    # nothing of the earlier episode's streams leaks into one reseeded meanwhile
    path = tmp_path / "busy.toml"
    path.write_text(BUSY)
    used = gymnasium.make(corridor_env.ENV_ID, scenario=str(path), **EVERYTHING)
    fresh = gymnasium.make(corridor_env.ENV_ID, scenario=str(path), **EVERYTHING)
    used.reset(seed=1)
    for _ in range(3):
        used.step(np.array([0.3, 0.3], np.float32))
    runs = [(env.reset(seed=5), env) for env in (used, fresh)]
    np.testing.assert_array_equal(runs[0][0][0]["scan"], runs[1][0][0]["scan"])
    for a in np.random.default_rng(0).uniform(0.0, 0.6, (20, 2)).astype(np.float32):
        (o1, r1, *_), (o2, r2, *_) = used.step(a), fresh.step(a)
        np.testing.assert_array_equal(o1["scan_1"], o2["scan_1"])
        assert r1 == r2
