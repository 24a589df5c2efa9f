"""map_server maps: reading maps written the way SLAM packages write them, and round trips."""

from __future__ import annotations

import math

import numpy as np
import pytest

from corridor_env.geometry import Pose2D
from corridor_env.mapfile import MapFileError, OccupancyGrid, read_map, write_map

SLAM_YAML = """image: {image}
mode: trinary
resolution: 0.05
origin: [-1.25, -0.75, 0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
"""


def _write_pgm(path, pixels: np.ndarray, comment: bool = True) -> None:
    """A P5 PGM written the way map_saver writes it (independently of the module)."""
    h, w = pixels.shape
    head = b"P5\n" + (b"# CREATOR: map_saver.cpp 0.050 m/pix\n" if comment else b"")
    path.write_bytes(head + f"{w} {h}\n255\n".encode() + pixels.astype(np.uint8).tobytes())


def _slam_pixels() -> np.ndarray:
    """4 rows x 5 columns: top row occupied, a free band, an unknown row, bottom mixed."""
    return np.array([
        [0, 0, 0, 0, 0],
        [254, 254, 254, 254, 254],
        [205, 205, 205, 205, 205],
        [0, 254, 205, 254, 0],
    ])


def test_reads_a_slam_toolbox_style_map_with_image_row_0_at_the_top(tmp_path):
    _write_pgm(tmp_path / "office.pgm", _slam_pixels())
    (tmp_path / "office.yaml").write_text(SLAM_YAML.format(image="office.pgm"))
    grid = read_map(tmp_path / "office.yaml")
    assert grid.resolution == 0.05
    assert grid.origin == Pose2D(-1.25, -0.75, 0.0)
    assert (grid.width, grid.height) == (5, 4)
    # data row 0 is the bottom image row (smallest y)
    np.testing.assert_array_equal(grid.data[0], [100, 0, -1, 0, 100])
    np.testing.assert_array_equal(grid.data[1], [-1] * 5)
    np.testing.assert_array_equal(grid.data[2], [0] * 5)
    np.testing.assert_array_equal(grid.data[3], [100] * 5)
    assert grid.data.dtype == np.int8
    # the bottom-left cell's centre sits half a cell from the origin
    np.testing.assert_allclose(grid.cell_to_world(0, 0), [-1.225, -0.725])
    assert tuple(int(v) for v in grid.world_to_cell(-1.25 + 0.051, -0.75 + 0.149)) == (2, 1)


def test_negate_swaps_black_and_white(tmp_path):
    _write_pgm(tmp_path / "m.pgm", 255 - _slam_pixels(), comment=False)
    (tmp_path / "m.yaml").write_text(SLAM_YAML.format(image="m.pgm").replace("negate: 0", "negate: 1"))
    grid = read_map(tmp_path / "m.yaml")
    np.testing.assert_array_equal(grid.data[0], [100, 0, -1, 0, 100])
    np.testing.assert_array_equal(grid.data[3], [100] * 5)


def test_205_is_free_under_free_thresh_025_by_map_servers_rule(tmp_path):
    # p(205) = 50/255 = 0.196: unknown for free_thresh 0.196, free for nav2's 0.25
    _write_pgm(tmp_path / "m.pgm", _slam_pixels())
    (tmp_path / "m.yaml").write_text(SLAM_YAML.format(image="m.pgm").replace("0.196", "0.25"))
    np.testing.assert_array_equal(read_map(tmp_path / "m.yaml").data[1], [0] * 5)


def test_scale_and_raw_modes(tmp_path):
    # p = (255 - v) / 255: v = 128 -> p = 0.498, between the thresholds
    _write_pgm(tmp_path / "s.pgm", np.array([[128, 0, 255]]))
    (tmp_path / "s.yaml").write_text(SLAM_YAML.format(image="s.pgm").replace("trinary", "scale"))
    grid = read_map(tmp_path / "s.yaml")
    p = (255 - 128) / 255
    assert grid.data[0, 0] == int(1 + 98 * (p - 0.196) / (0.65 - 0.196))
    assert list(grid.data[0, 1:]) == [100, 0]
    _write_pgm(tmp_path / "r.pgm", np.array([[0, 42, 100, 255]]))
    (tmp_path / "r.yaml").write_text(SLAM_YAML.format(image="r.pgm").replace("trinary", "raw"))
    assert list(read_map(tmp_path / "r.yaml").data[0]) == [0, 42, 100, -1]


def test_round_trip_pgm_and_png_keeps_cells_origin_and_resolution(tmp_path):
    rng = np.random.default_rng(3)
    data = rng.choice(np.array([-1, 0, 100], dtype=np.int8), size=(7, 11))
    grid = OccupancyGrid(data=data, resolution=0.1, origin=Pose2D(-3.5, 2.0, 0.25))
    for fmt in ("pgm", "png"):
        out = write_map(grid, tmp_path / fmt, image_format=fmt)
        assert out == tmp_path / fmt / "map.yaml"
        assert (tmp_path / fmt / f"map.{fmt}").is_file()
        back = read_map(out)
        np.testing.assert_array_equal(back.data, data)
        assert back.resolution == 0.1
        assert back.origin.x == -3.5 and back.origin.y == 2.0
        assert math.isclose(back.origin.theta, 0.25)


def test_writes_trinary_pixels_as_map_saver_does(tmp_path):
    data = np.array([[0, 10, 30, 64, 65, 100, -1]], dtype=np.int8)
    write_map(OccupancyGrid(data, 0.05), tmp_path / "x.yaml")
    raw = (tmp_path / "x.pgm").read_bytes()
    assert raw.startswith(b"P5\n")
    assert list(raw[-7:]) == [254, 254, 205, 205, 0, 0, 205]
    text = (tmp_path / "x.yaml").read_text()
    assert "image: x.pgm" in text and "negate: 0" in text and "free_thresh: 0.196" in text


def test_existing_files_need_overwrite(tmp_path):
    grid = OccupancyGrid(np.zeros((2, 2), dtype=np.int8), 0.05)
    write_map(grid, tmp_path)
    with pytest.raises(FileExistsError, match="overwrite"):
        write_map(grid, tmp_path)
    write_map(grid, tmp_path, overwrite=True)


def test_grid_validation():
    with pytest.raises(ValueError, match="resolution"):
        OccupancyGrid(np.zeros((2, 2), dtype=np.int8), 0.0)
    with pytest.raises(ValueError, match="-1"):
        OccupancyGrid(np.full((2, 2), 101), 0.05)
    with pytest.raises(ValueError, match="2-D"):
        OccupancyGrid(np.zeros(4, dtype=np.int8), 0.05)
    grid = OccupancyGrid(np.zeros((2, 2), dtype=np.int64), 0.05, origin=(1.0, 2.0, 0.0))
    assert grid.origin == Pose2D(1.0, 2.0, 0.0) and grid.data.dtype == np.int8
    with pytest.raises(ValueError):
        grid.data[0, 0] = 5


@pytest.mark.parametrize(("edit", "field"), [
    (lambda t: t.replace("resolution: 0.05", "resolution: -1"), "resolution"),
    (lambda t: t.replace("resolution: 0.05\n", ""), "resolution"),
    (lambda t: t.replace("origin: [-1.25, -0.75, 0]", "origin: [1, 2]"), "origin"),
    (lambda t: t.replace("negate: 0", "negate: 3"), "negate"),
    (lambda t: t.replace("free_thresh: 0.196", "free_thresh: 0.9"), "free_thresh"),
    (lambda t: t.replace("occupied_thresh: 0.65", "occupied_thresh: x"), "occupied_thresh"),
    (lambda t: t.replace("mode: trinary", "mode: fuzzy"), "mode"),
    (lambda t: t.replace("image: m.pgm", "image: nothere.pgm"), "nothere.pgm"),
    (lambda t: "[: bad", "YAML"),
])
def test_bad_map_files_name_the_file_and_field(tmp_path, edit, field):
    _write_pgm(tmp_path / "m.pgm", _slam_pixels())
    (tmp_path / "m.yaml").write_text(edit(SLAM_YAML.format(image="m.pgm")))
    with pytest.raises(MapFileError, match=field) as err:
        read_map(tmp_path / "m.yaml")
    assert "m.yaml" in str(err.value)


def test_truncated_pgm_is_an_error_naming_the_image(tmp_path):
    (tmp_path / "m.pgm").write_bytes(b"P5\n5 4\n255\n" + bytes(3))
    (tmp_path / "m.yaml").write_text(SLAM_YAML.format(image="m.pgm"))
    with pytest.raises(MapFileError, match="m.pgm.*truncated"):
        read_map(tmp_path / "m.yaml")
