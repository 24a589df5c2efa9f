"""Log-odds occupancy mapping and the map command line, checked with an independent
map_server reader (YAML + binary PGM parsed here, not by corridor_env.mapfile)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from corridor_env.geometry import Pose2D, Scan
from corridor_env.mapfile import write_map
from localizers import map as map_cli
from localizers.mapping import MappingParams, build_map

DATA = Path(__file__).resolve().parents[1] / "data"


def _box_scan(pose: Pose2D, half: float = 2.0, n: int = 360) -> Scan:
    """A 360-degree scan from ``pose`` inside the square room |x|, |y| <= ``half``."""
    angles = -math.pi + np.arange(n) * (2 * math.pi / n)
    world = angles + pose.theta
    c, s = np.cos(world), np.sin(world)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (half - pose.x) / c, np.where(c < 0, (-half - pose.x) / c, np.inf))
        ty = np.where(s > 0, (half - pose.y) / s, np.where(s < 0, (-half - pose.y) / s, np.inf))
    return Scan(ranges=np.minimum(tx, ty), angle_min=-math.pi,
                angle_increment=2 * math.pi / n, range_max=30.0)


def _read_map_server(yaml_path: Path) -> tuple[dict, np.ndarray]:
    """An independent map_server reader: the YAML and the P5 PGM, image row 0 at the top."""
    meta = yaml.safe_load(yaml_path.read_text())
    raw = (yaml_path.parent / meta["image"]).read_bytes()
    fields, pos = [], 0
    while len(fields) < 4:
        while raw[pos:pos + 1].isspace():
            pos += 1
        if raw[pos:pos + 1] == b"#":
            pos = raw.index(b"\n", pos) + 1
            continue
        end = pos
        while not raw[end:end + 1].isspace():
            end += 1
        fields.append(raw[pos:end])
        pos = end
    assert fields[0] == b"P5" and int(fields[3]) == 255
    width, height = int(fields[1]), int(fields[2])
    pixels = np.frombuffer(raw[pos + 1:pos + 1 + width * height], dtype=np.uint8)
    return meta, pixels.reshape(height, width)


def test_a_room_mapped_from_known_poses(tmp_path):
    poses = np.array([[0.0, 0.0, 0.0], [0.5, -0.3, 1.0], [-0.6, 0.4, 2.5]])
    scans = [_box_scan(Pose2D.from_array(p)) for p in poses]
    grid = build_map(poses, scans, params=MappingParams(resolution_m=0.05, margin_m=0.5))
    assert grid.resolution == 0.05
    for x, y in ((2.0, 0.3), (-2.0, -1.0), (0.7, 2.0), (-1.3, -2.0)):  # on the walls
        # the return lies on the cell border: one of the two cells there holds it
        nx, ny = 0.02 * (abs(x) == 2.0), 0.02 * (abs(y) == 2.0)
        r, c = grid.world_to_cell([x - nx, x + nx], [y - ny, y + ny])
        assert grid.data[r, c].max() >= 65, (x, y, grid.data[r, c])
    for x, y in ((0.0, 0.0), (1.0, 1.0), (-1.5, 0.5)):  # inside: free
        r, c = grid.world_to_cell(x, y)
        assert 0 <= grid.data[r, c] <= 25
    r, c = grid.world_to_cell(2.4, 2.4)  # beyond the walls: never seen
    assert grid.data[r, c] == -1
    yaml_path = write_map(grid, tmp_path / "room")
    meta, pixels = _read_map_server(yaml_path)
    assert set(meta) >= {"image", "resolution", "origin", "negate", "occupied_thresh",
                         "free_thresh"}
    assert meta["resolution"] == 0.05 and meta["negate"] == 0
    assert pixels.shape == (grid.height, grid.width)
    # pixel (row from the top) of the world point, the map_server way
    ox, oy, _ = meta["origin"]
    col = int((0.0 - ox) / 0.05)
    row = grid.height - 1 - int((0.0 - oy) / 0.05)
    occ = (255 - pixels[row, col]) / 255.0
    assert occ < meta["free_thresh"]
    col, row = int((2.005 - ox) / 0.05), grid.height - 1 - int((0.3 - oy) / 0.05)
    assert (255 - pixels[row, col]) / 255.0 > meta["occupied_thresh"]


def test_a_wrong_pose_count_is_an_error():
    scan = _box_scan(Pose2D())
    with pytest.raises(ValueError, match="one pose"):
        build_map(np.zeros((2, 3)), [scan])
    with pytest.raises(ValueError, match="log_odds_miss"):
        MappingParams(log_odds_miss=0.2)


def test_map_command_line_on_the_intel_excerpt(tmp_path, capsys):
    out = tmp_path / "maps"
    assert map_cli.main(["--log", str(DATA / "intel_excerpt.clf"), "--out", str(out)]) == 0
    assert "map.yaml" in capsys.readouterr().out
    meta, pixels = _read_map_server(out / "map.yaml")
    assert meta["image"] == "map.pgm" and meta["resolution"] == 0.05
    assert (pixels == 0).sum() > 500 and (pixels == 254).sum() > 10 * (pixels == 0).sum()
    assert (out / "map_picture.png").stat().st_size > 0
    assert map_cli.main(["--log", str(DATA / "intel_excerpt.clf"), "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err
