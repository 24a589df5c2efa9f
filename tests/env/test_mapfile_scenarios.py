"""map_server maps as scenarios (a map written the way SLAM packages write one), and
scenarios exported as maps."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import corridor_env  # noqa: F401  (registers the env)
from corridor_env import scenarios
from corridor_env.geometry import Pose2D
from corridor_env.map_scenario import export_map
from corridor_env.mapfile import read_map
from corridor_env.world import World

RES = 0.05
ORIGIN = (-2.0, -1.5)


def _slam_map(tmp_path):
    """A 6 m x 8 m room (2-cell walls) with a pillar, an unknown blob inside and unknown
    space outside, written as gmapping/slam_toolbox write maps (trinary 0/205/254 PGM,
    negate 0, negative origin, yaw 0). Returns the YAML path and the cells (row 0 = top)."""
    img = np.full((140, 180), 205, dtype=np.uint8)  # unknown
    img[10:130, 10:170] = 0  # walls ...
    img[12:128, 12:168] = 254  # ... around free space
    img[60:80, 100:110] = 0  # a pillar
    img[30:36, 40:46] = 205  # an unexplored blob inside the room
    h, w = img.shape
    (tmp_path / "lab.pgm").write_bytes(b"P5\n# CREATOR: map_saver.cpp 0.050 m/pix\n"
                                       + f"{w} {h}\n255\n".encode() + img.tobytes())
    (tmp_path / "lab.yaml").write_text(
        "image: lab.pgm\nmode: trinary\nresolution: 0.050000\n"
        f"origin: [{ORIGIN[0]}, {ORIGIN[1]}, 0.000000]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n\n")
    return tmp_path / "lab.yaml", img


def _grid_range(img, x, y, angle, max_range=12.0):
    """Distance [m] along a ray to the first occupied cell, marching in 1/20 cells."""
    h = img.shape[0]
    t = np.arange(0.0, max_range, RES / 20)
    col = np.floor((x + t * math.cos(angle) - ORIGIN[0]) / RES).astype(int)
    row = h - 1 - np.floor((y + t * math.sin(angle) - ORIGIN[1]) / RES).astype(int)
    inside = (row >= 0) & (row < h) & (col >= 0) & (col < img.shape[1])
    occ = np.zeros_like(inside)
    occ[inside] = img[row[inside], col[inside]] == 0
    hit = np.flatnonzero(occ)
    return t[hit[0]] if hit.size else math.inf


def test_a_ray_cast_in_a_map_world_agrees_with_the_cells(tmp_path):
    path, img = _slam_map(tmp_path)
    sc = scenarios.load(str(path))
    world = World(sc.sample(None, check=False))
    angles = np.linspace(-math.pi, math.pi, 181, endpoint=False)
    for x, y in ((0.5, 0.5), (2.0, 2.5), (4.5, 1.2), (-1.0, 3.8)):
        cast = world.cast_pose(Pose2D(x, y, 0.0), angles, 20.0)
        truth = np.array([_grid_range(img, x, y, a) for a in angles])
        assert np.all(np.isfinite(cast)) and np.all(np.isfinite(truth))  # a closed room
        assert np.max(np.abs(cast - truth)) <= RES


def test_free_space_is_the_free_cells_and_unknown_is_not_free(tmp_path):
    path, _ = _slam_map(tmp_path)
    sc = scenarios.load(path)
    room = 116 * 156 * RES**2
    assert sc.free_space.area == pytest.approx(room - 20 * 10 * RES**2 - 36 * RES**2)
    blob = (ORIGIN[0] + 43 * RES, ORIGIN[1] + (140 - 33) * RES)  # centre of the blob
    from shapely.geometry import Point

    assert not sc.free_space.contains(Point(*blob))
    assert sc.free_space.contains(Point(sc.start.x, sc.start.y))
    assert sc.free_space.contains(Point(*sc.goal))


def test_gym_make_takes_a_map_with_start_and_goal(tmp_path):
    path, _ = _slam_map(tmp_path)
    env = gym.make("corridor_env/Corridor-v0", scenario=str(path), start=(0.0, 0.0, 0.5),
                   goal=(5.0, 3.0))
    obs, info = env.reset(seed=1)
    assert info["pose"].is_close(Pose2D(0.0, 0.0, 0.5), atol=1e-9)
    assert info["distance_to_goal"] == pytest.approx(math.hypot(5.0, 3.0))
    assert np.isfinite(info["scan"].ranges).sum() > 150  # walls all around
    obs, info = env.reset(options={"start": (4.0, 2.0, 0.0), "goal": (-1.0, 3.5)})
    assert info["pose"].is_close(Pose2D(4.0, 2.0, 0.0), atol=1e-9)
    env.close()


def test_bad_maps_and_starts_name_the_file_and_field(tmp_path):
    path, _ = _slam_map(tmp_path)
    with pytest.raises(ValueError, match="lab.yaml.*start .*not in free space"):
        gym.make("corridor_env/Corridor-v0", scenario=str(path), start=(3.1, 2.0, 0.0))  # pillar
    path.write_text(path.read_text().replace("resolution: 0.050000", "resolution: zero"))
    with pytest.raises(ValueError, match="lab.yaml: resolution must be a number"):
        scenarios.load(path)


def test_scenarios_export_as_maps_that_load_back(tmp_path):
    sc = scenarios.load("u_trap")
    yaml_path = export_map(sc, tmp_path)
    assert yaml_path == tmp_path / "u_trap.yaml" and (tmp_path / "u_trap.pgm").is_file()
    grid = read_map(yaml_path)
    assert grid.resolution == 0.05 and set(np.unique(grid.data)) == {-1, 0, 100}
    back = scenarios.load(yaml_path)
    assert back.free_space.symmetric_difference(sc.free_space).area < sc.free_space.length * 0.05
    start = sc.sample(None, check=False).start
    angles = np.linspace(-math.pi / 2, math.pi / 2, 181)
    a = World(sc.sample(None, check=False)).cast_pose(start, angles, 30.0)
    b = World(back.sample(None, start=start, goal=sc.goal, check=False)).cast_pose(start, angles, 30.0)
    close = np.isfinite(a) & (a < 10.0)
    assert np.max(np.abs(a[close] - b[close])) <= 2 * 0.05 * 1.5  # a cell each side, diagonals


def test_export_cli(tmp_path, capsys):
    assert scenarios.main(["export", "straight", "--out", str(tmp_path), "--format", "png"]) == 0
    assert (tmp_path / "straight.png").is_file()
    assert scenarios.main(["export", "straight", "--out", str(tmp_path), "--format", "png"]) == 2
    assert "overwrite" in capsys.readouterr().err
    assert scenarios.main(["export", "stright", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown scenario 'stright'" in err
