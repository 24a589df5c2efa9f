"""Rendering: rgb_array frames show the world; human mode runs headless (SDL dummy driver)."""

import os

import numpy as np
import pytest

from corridor_env.env import CorridorEnv


def test_rgb_array_frame_shows_walls_robot_and_scan():
    env = CorridorEnv(scenario="l_turn", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[1] == 900
    colours = {tuple(c) for c in frame.reshape(-1, 3)[::7]}
    assert (30, 30, 30) in colours  # walls
    assert (40, 110, 200) in colours  # robot
    assert (230, 60, 60) in colours  # scan hits
    env.step([0.5, 0.5])
    assert not np.array_equal(frame, env.render())  # the robot moved
    env.close()


def test_human_mode_runs_headless_with_the_dummy_driver():
    assert os.environ.get("SDL_VIDEODRIVER") == "dummy"
    env = CorridorEnv(scenario="straight", render_mode="human")
    env.reset(seed=0)  # renders
    for _ in range(3):
        env.step([0.3, 0.3])
    assert env.render() is None
    env.close()


def test_render_without_mode_returns_none():
    env = CorridorEnv()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None
