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


def _room_bag(path: Path) -> None:
    """A ROS 2 bag of a robot driving through the square room of `_box_scan`: 360-beam
    scans on /laser (frame laser_link, 0.1 m ahead of base_footprint on /tf_static),
    odometry on /wheel_odom and as TF odom -> base_footprint, written with rosbags."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    Vec, Quat = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]

    def header(t: float, frame: str):
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
            sec=int(t), nanosec=int(round((t - int(t)) * 1e9))), frame_id=frame)

    def quat(yaw: float):
        return Quat(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))

    def tf(t: float, parent: str, child: str, x: float, y: float, yaw: float):
        return T["tf2_msgs/msg/TFMessage"](transforms=[T["geometry_msgs/msg/TransformStamped"](
            header=header(t, parent), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](translation=Vec(x=x, y=y, z=0.2),
                                                       rotation=quat(yaw)))])

    t0, cov = 1_700_000_000.0, np.zeros(36)
    with Writer(path, version=9) as w:
        scan_c = w.add_connection("/laser", "sensor_msgs/msg/LaserScan", typestore=ts)
        odom_c = w.add_connection("/wheel_odom", "nav_msgs/msg/Odometry", typestore=ts)
        tf_c = w.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=ts)
        static_c = w.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=ts)
        w.write(static_c, int(t0 * 1e9), ts.serialize_cdr(
            tf(t0, "base_footprint", "laser_link", 0.1, 0.0, 0.0), "tf2_msgs/msg/TFMessage"))
        for k in range(30):  # 0.05 m and 0.03 rad per scan at 10 Hz
            t = t0 + 0.1 * k
            robot = Pose2D(-0.8 + 0.05 * k, 0.2, 0.03 * k)
            nanos = int(t * 1e9)
            odom = T["nav_msgs/msg/Odometry"](
                header=header(t, "odom"), child_frame_id="base_footprint",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=robot.x, y=robot.y, z=0.0),
                    orientation=quat(robot.theta)), covariance=cov),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](linear=Vec(x=0.5, y=0.0, z=0.0),
                                                      angular=Vec(x=0.0, y=0.0, z=0.3)),
                    covariance=cov))
            w.write(odom_c, nanos, ts.serialize_cdr(odom, "nav_msgs/msg/Odometry"))
            w.write(tf_c, nanos, ts.serialize_cdr(
                tf(t, "odom", "base_footprint", robot.x, robot.y, robot.theta),
                "tf2_msgs/msg/TFMessage"))
            truth = _box_scan(robot.compose(Pose2D(0.1, 0.0, 0.0)))
            w.write(scan_c, nanos + 1000, ts.serialize_cdr(T["sensor_msgs/msg/LaserScan"](
                header=header(t, "laser_link"), angle_min=truth.angle_min,
                angle_max=truth.angle_min + 359 * truth.angle_increment,
                angle_increment=truth.angle_increment, time_increment=0.0, scan_time=0.1,
                range_min=0.05, range_max=30.0, ranges=truth.ranges.astype(np.float32),
                intensities=np.zeros(0, dtype=np.float32)), "sensor_msgs/msg/LaserScan"))


@pytest.mark.parametrize("odometry", [["--odom-topic", "/wheel_odom"],
                                      ["--odom-frame", "odom", "--base-frame", "base_footprint",
                                       "--localizer", "odometry"]])
def test_map_command_line_on_a_bag(tmp_path, capsys, odometry):
    bag = tmp_path / "room"
    _room_bag(bag)
    out = tmp_path / "map"
    args = ["--bag", str(bag), "--scan-topic", "/laser", *odometry, "--out", str(out)]
    if "--base-frame" not in odometry:
        args += ["--base-frame", "base_footprint"]  # where the laser's mount hangs
    assert map_cli.main(args) == 0
    assert "map.yaml" in capsys.readouterr().out
    meta, pixels = _read_map_server(out / "map.yaml")
    ox, oy, _ = meta["origin"]
    res = meta["resolution"]

    def occupancy(x: float, y: float) -> float:
        col = int((x - ox) / res)
        row = pixels.shape[0] - 1 - int((y - oy) / res)
        return (255 - pixels[row, col]) / 255.0

    # the walls (the returns lie on the cell border: either cell there may hold them)
    for x, y in ((2.0, 0.7), (-2.0, -1.1), (0.4, 2.0), (-1.3, -2.0)):
        nx, ny = 0.02 * (abs(x) == 2.0), 0.02 * (abs(y) == 2.0)
        assert max(occupancy(x - nx, y - ny), occupancy(x + nx, y + ny)) > 0.65, (x, y)
    for x, y in ((0.0, 0.0), (1.2, -1.0), (-1.5, 1.5)):
        assert occupancy(x, y) < 0.25, (x, y)


def test_map_command_line_bag_flags_need_a_bag(tmp_path, capsys):
    args = ["--log", str(DATA / "intel_excerpt.clf"), "--scan-topic", "/laser", "--out",
            str(tmp_path / "m")]
    assert map_cli.main(args) == 2
    assert "--scan-topic needs --bag" in capsys.readouterr().err
    with pytest.raises(SystemExit) as stop:  # the parser's one line, before any work
        map_cli.main(["--bag", str(tmp_path / "missing"), "--out", str(tmp_path)])
    assert stop.value.code == 2 and "no such bag" in capsys.readouterr().err
