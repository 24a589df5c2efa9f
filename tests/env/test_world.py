"""The world: walls from shapely into pymunk, people walking as kinematic boxes."""

import math

import numpy as np
import pytest

from corridor_env import scenarios
from corridor_env.env import CorridorEnv
from corridor_env.world import World

PERSON = {
    "corridor": [{"path": [[0, 0], [20, 0]], "width": 2.0}],
    "mover": [{"path": [[10.0, 0.0], [2.0, 0.0]], "speed": 1.0, "size": 0.4, "phase": 0.0}],
    "start": {"pose": [3.0, 0.0, 0.0]}, "goal": {"position": [18.0, 0.0]},
}


def test_walls_become_static_pymunk_segments():
    world = World(scenarios.load("t_junction"))
    statics = [s for s in world.space.shapes if s.body is world.space.static_body]
    assert len(statics) == len(world.segments) == 8
    total = sum(math.dist(s.a, s.b) for s in statics)
    assert total == pytest.approx(world.walls.length)


def test_a_person_walks_along_the_path_and_is_seen_by_the_laser():
    world = World(scenarios.from_mapping(PERSON))
    corners0 = world.moving_segments()[:, :2].copy()
    for _ in range(10):
        world.advance_movers(0.1)
    moved = world.moving_segments()[:, :2] - corners0
    np.testing.assert_allclose(moved, np.tile([-1.0, 0.0], (4, 1)), atol=1e-9)
    r, index = world.cast(0.5, 0.0, [0.0], 30.0)  # looking down the corridor
    assert r[0] == pytest.approx(9.0 - 0.2 - 0.5) and index[0] >= len(world.segments)
    for _ in range(90):  # 9 s more, 10 m walked: 8 m to x = 2, then 2 m back
        world.advance_movers(0.1)
    x = world.moving_segments()[:, 0].mean()
    assert x == pytest.approx(4.0, abs=1e-6)


def test_a_person_walking_into_the_robot_is_a_collision():
    env = CorridorEnv(scenario=scenarios.from_mapping(PERSON))
    env.reset(seed=0, options={"start": (6.0, 0.0, 0.0)})
    for _ in range(40):
        _, reward, terminated, _, info = env.step([0.0, 0.0])
        if terminated:
            break
    assert terminated and info["collision"]
    assert info["sim_time"] == pytest.approx(0.1 * round((10.0 - 6.0 - 0.3 - 0.2) / 0.1), abs=0.11)


def test_the_core_walks_people_as_a_world_alone_does():
    # the step kernel walks each sub-env's people in the core's arrays (World.adopt); a
    # world alone walks them with advance_movers: the same numbers, bit for bit
    from corridor_env.vector_env import CorridorVectorEnv

    venv = CorridorVectorEnv(3, scenario="university")
    venv.reset(seed=4)
    worlds = list(venv.worlds)
    alone = [World(w.layout) for w in worlds]
    still = np.zeros((3, 2))
    for _ in range(6):
        _, _, terminated, truncated, _ = venv.step(still)
        assert not (terminated | truncated).any()
        for w in alone:
            w.advance_movers(venv.dt)
    assert venv.worlds == worlds and all(w.n_movers for w in worlds)
    for w, a in zip(worlds, alone, strict=True):
        np.testing.assert_array_equal(w.people, a.people)
        np.testing.assert_array_equal(w.moving_pd, a.moving_pd)
        np.testing.assert_array_equal(w.moving_segments(), a.moving_segments())
    # a new episode takes the old one's place in the core's arrays; the old world keeps
    # its people where they were
    before = worlds[0].people.copy()
    venv.reset(options={"reset_mask": [True, False, False]})
    venv.step(still)
    assert venv.worlds[0] is not worlds[0]
    np.testing.assert_array_equal(worlds[0].people, before)
    alone[1].advance_movers(venv.dt)
    np.testing.assert_array_equal(venv.worlds[1].people, alone[1].people)
