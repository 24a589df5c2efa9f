"""The wavefront planner among moving obstacles: the scan layer frees what people left,
flags what moved in, the robot yields to a person crossing, and it steers only along
segments clear of the inflated obstacles."""

from __future__ import annotations

import math

import numpy as np

import planners
from corridor_env.geometry import Pose2D
from planners.occupancy import OccupancyGrid
from planners.scan_points import ScanProjector

CORRIDOR = np.array([
    [[-1.0, -2.0], [9.0, -2.0]],
    [[-1.0, 2.0], [9.0, 2.0]],
    [[-1.0, -2.0], [-1.0, 2.0]],
    [[9.0, -2.0], [9.0, 2.0]],
])


def box(cx: float, cy: float, half: float = 0.2) -> np.ndarray:
    """The four edges (4, 2, 2) of a square of side ``2 * half`` [m] centred at (cx, cy)."""
    c = np.array([[cx - half, cy - half], [cx + half, cy - half],
                  [cx + half, cy + half], [cx - half, cy + half]])
    return np.stack([c, np.roll(c, -1, axis=0)], axis=1)


def insert(grid: OccupancyGrid, world, segments, pose: Pose2D) -> None:
    scan = world.cast(segments, pose)
    grid.insert_scan(scan, pose, *ScanProjector().trig(scan), max_range=8.0)


def test_a_box_that_appears_in_seen_free_space_is_moving_and_freed_when_it_leaves(world):
    grid = OccupancyGrid((-2.0, -3.0, 10.0, 3.0), 0.1)
    for _ in range(3):
        insert(grid, world, CORRIDOR, Pose2D())
    assert grid.occupied().any() and not grid.moving().any()  # walls are not moving
    insert(grid, world, np.vstack([CORRIDOR, box(4.0, 0.0)]), Pose2D())
    near = grid.moving()[grid.cell(3.75, -0.2)[0]:grid.cell(3.85, 0.2)[0] + 1,
                         grid.cell(3.75, 0.0)[1]:grid.cell(3.85, 0.0)[1] + 1]
    assert near.any()
    insert(grid, world, np.vstack([CORRIDOR, box(4.0, 1.2)]), Pose2D())  # it walked on
    assert not grid.occupied()[grid.cell(3.8, 0.0)]  # the cell it left is free at once
    assert not grid.moving()[grid.cell(3.8, 0.0)]


def test_the_robot_yields_to_a_person_crossing_its_way(world):
    """A person walks across the corridor just as the robot gets there: no contact (the
    robot keeps more than its radius from the person) and the goal is still reached."""
    planner = planners.make("wavefront", robot_radius=0.3, max_range=8.0)
    planner.reset((7.5, 0.0))

    def person_y(t: float) -> float:
        return -1.9 + 0.4 * t

    def scene(t: float) -> np.ndarray:
        return np.vstack([CORRIDOR, box(3.5, person_y(t))])

    commands, poses = world.drive(planner, scene, steps=400)
    assert commands[-1].reached
    for k, pose in enumerate(poses):
        gap = world.clearance(box(3.5, person_y(k * 0.1)), pose.x, pose.y)
        assert gap > 0.3, f"step {k}: {gap:.2f} m from the person at {pose}"
    assert min(c.speed for c in commands[:-1]) < 0.6 * planner.params.max_speed  # it slowed


def test_the_steering_segment_stays_clear_of_the_inflated_walls(world):
    """Around the dead end's corners the target is chosen so the straight segment to it
    keeps (up to the grid's cell size) the robot radius from every wall, or at least no
    less than both its ends (no corner cutting)."""
    planner = planners.make("wavefront", walls=world.U_TRAP, robot_radius=0.3, lookahead=1.5)
    planner.reset(world.U_GOAL)
    commands, poses = world.drive(planner, world.U_TRAP, steps=600)
    assert commands[-1].reached
    tolerance = 1.5 * planner.params.resolution
    for cmd, pose in zip(commands[:-1], poses, strict=False):
        t = np.linspace(0.0, 1.0, 40)
        xs = pose.x + t * (cmd.target[0] - pose.x)
        ys = pose.y + t * (cmd.target[1] - pose.y)
        gaps = [world.clearance(world.U_TRAP, x, y) for x, y in zip(xs, ys, strict=True)]
        assert min(gaps) > min(0.3, gaps[0], gaps[-1]) - tolerance


def test_same_inputs_give_the_same_commands(world):
    def scene(t: float) -> np.ndarray:
        return np.vstack([CORRIDOR, box(3.5, -1.9 + 0.4 * t)])

    runs = []
    for _ in range(2):
        planner = planners.make("wavefront", robot_radius=0.3)
        planner.reset((7.5, 0.0))
        commands, _ = world.drive(planner, scene, steps=120)
        runs.append([c.velocity for c in commands])
    assert runs[0] == runs[1]
    assert math.isfinite(sum(v[0] for v in runs[0]))



def test_a_wall_seen_at_a_grazing_angle_keeps_its_cells(world):
    """Driving along a wall 0.75 m away, the beams that hit it far ahead run through the
    free part of its cells: a sticky grid clears none of them and keeps the wall the
    robot passed by, while a box that walks off is freed at once."""
    wall = np.array([[[-1.0, 0.75], [12.0, 0.75]]])
    grid = OccupancyGrid((-2.0, -3.0, 14.0, 3.0), 0.2, sticky=True)
    for k in range(40):
        insert(grid, world, wall, Pose2D(0.1 * k, 0.0, 0.0))
    cols = [grid.cell(x, 0.75)[1] for x in np.arange(0.2, 10.0, 0.2)]
    row = grid.cell(0.0, 0.75)[0]
    assert grid.occupied()[row, cols].mean() > 0.9  # no holes along the wall
    grid = OccupancyGrid((-2.0, -3.0, 14.0, 3.0), 0.2, sticky=True)
    for _ in range(5):
        insert(grid, world, wall, Pose2D())
    cell = grid.cell(0.0, 0.75)
    assert grid.occupied()[cell]
    person = box(3.0, 0.0)
    for _ in range(2):
        insert(grid, world, np.vstack([wall, person]), Pose2D())
    assert grid.moving()[grid.cell(2.7, 0.0)]
    insert(grid, world, wall, Pose2D())  # the person walked off
    assert not grid.occupied()[grid.cell(2.7, 0.0)]  # freed at once
    assert grid.occupied()[cell]  # the wall stays


def test_released_cells_are_no_wall_and_start_counting_again(world):
    """A person's returns, once the planner knows them as a person's, leave the grid: a
    cell hit long enough to be settled (a wall to the sticky grid) is free after
    `release` and must be hit for as long again."""
    grid = OccupancyGrid((-2.0, -3.0, 14.0, 3.0), 0.2, sticky=True)
    person = box(3.0, 0.0)
    for _ in range(6):
        insert(grid, world, person, Pose2D())
    face = np.array([[2.8, 0.0]])
    assert grid.occupied_at(face)[0] and grid.settled_at(face, 5)[0]
    grid.release(face)
    assert not grid.occupied_at(face)[0] and not grid.settled_at(face, 1)[0]
    assert grid.occupied_at(np.array([[2.8, -0.15]]))[0]  # the cells of other returns stay
    insert(grid, world, person, Pose2D())
    assert grid.occupied_at(face)[0] and not grid.settled_at(face, 2)[0]
