"""The robots' physics: the contact test agrees with pymunk's shape query, a blocked move
is not made, and people walking into a robot are contacts."""

import math

import numpy as np
import pymunk
import pytest
from hypothesis import given
from hypothesis import strategies as st

from corridor_env import scenarios
from corridor_env.physics import box_touches, drive
from corridor_env.world import World

HL, HW = 0.3, 0.25


def pymunk_touches(world, x, y, theta):
    """Whether pymunk finds the box touching a wall, and the deepest penetration [m]."""
    space = world.space
    body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
    body.position, body.angle = (x, y), theta
    shape = pymunk.Poly.create_box(body, (2 * HL, 2 * HW))
    space.add(body, shape)
    try:
        hits = [q for q in space.shape_query(shape) if q.shape.body is space.static_body]
        depth = max((-p.distance for q in hits for p in q.contact_point_set.points), default=0.0)
    finally:
        space.remove(body, shape)
    return bool(hits), depth


@given(st.floats(0.0, 30.0), st.floats(-1.5, 1.5), st.floats(-math.pi, math.pi))
def test_contact_test_agrees_with_pymunk(x, y, theta):
    world = World(scenarios.load("cluttered"))
    ours = box_touches(world.grid, x, y, theta, HL, HW)
    theirs, depth = pymunk_touches(world, x, y, theta)
    if depth > 1e-6:  # a clear overlap: both see it; grazing touches may differ by round-off
        assert ours
    if not theirs:
        assert not ours or _min_gap(world, x, y, theta) < 1e-6


def _min_gap(world, x, y, theta):
    """Distance [m] from the box to the nearest wall (shapely)."""
    import shapely

    from corridor_env.geometry import Pose2D
    from corridor_env.robot import RobotConfig, footprint

    box = footprint(RobotConfig(length=2 * HL, width=2 * HW), Pose2D(x, y, theta))
    return float(shapely.distance(world.walls, box))


def _drive_one(world, pose, v, w, steps, dt=0.1):
    x, y, a = (np.array([p]) for p in pose)
    velocity, touched = np.zeros((1, 3)), np.zeros(1, dtype=bool)
    hits = []
    for _ in range(steps):
        before = world.mover_centers.copy()
        world.advance_movers(dt)
        n = world.n_movers
        drive(np.zeros(1, np.int64), x, y, a, np.array([v]), np.array([w]), dt, 2, HL, HW,
              world.grid, before, world.mover_centers.copy(), 0.5 * world.mover_sizes,
              np.zeros(1, np.int64), np.full(1, n, np.int64), velocity, touched)
        hits.append(bool(touched[0]))
    return (x[0], y[0], a[0]), hits, velocity[0]


def test_a_blocked_move_is_not_made_and_the_robot_stays_clear_of_the_wall():
    world = World(scenarios.load("straight"))
    wall = world.walls.bounds[3]  # the left wall's y
    (x, y, a), hits, velocity = _drive_one(world, (5.0, 0.0, math.pi / 2), 1.0, 0.0, 20)
    assert any(hits) and hits[-1]
    assert wall - HL - 0.05 < y < wall - HL  # stopped within one substep (5 cm) of the wall
    assert x == 5.0 and np.all(velocity == 0.0)
    assert not box_touches(world.grid, x, y, a, HL, HW)


def test_free_motion_follows_the_arc():
    world = World(scenarios.load("straight"))
    (x, y, a), hits, velocity = _drive_one(world, (5.0, 0.0, 0.0), 0.5, 0.2, 10)
    assert not any(hits)
    assert a == pytest.approx(0.2)  # 1 s at 0.2 rad/s
    r = 0.5 / 0.2  # exact arc of radius v / w
    assert x == pytest.approx(5.0 + r * math.sin(0.2), abs=1e-4)
    assert y == pytest.approx(r * (1 - math.cos(0.2)), abs=1e-4)
    assert velocity[2] == 0.2


def test_a_person_walking_into_a_standing_robot_is_a_contact():
    person = {"corridor": [{"path": [[0, 0], [20, 0]], "width": 2.0}],
              "mover": [{"path": [[10.0, 0.0], [2.0, 0.0]], "speed": 1.0, "size": 0.4,
                         "phase": 0.0}],
              "start": {"pose": [3.0, 0.0, 0.0]}, "goal": {"position": [18.0, 0.0]}}
    world = World(scenarios.from_mapping(person))
    _, hits, _ = _drive_one(world, (6.0, 0.0, 0.0), 0.0, 0.0, 40)
    first = hits.index(True)
    # the square's near side (x - 0.2) meets the box's front (x = 6.3) after 3.5 m
    assert first + 1 == pytest.approx((10.0 - 6.3 - 0.2) / 0.1, abs=1)
