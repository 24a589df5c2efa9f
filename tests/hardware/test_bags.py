"""ROS bags: a bag written the way real drivers write one (independently of the project)
is read right; CARMEN <-> bag conversion keeps the scans, the odometry and the scores."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from benchmarks import real_data
from benchmarks.relations import score_relations
from hardware.bags import BagError, read_bag, write_bag
from hardware.logs import convert, main, read_carmen, read_relations, scan_of

DATA = Path(__file__).resolve().parents[1] / "data"
EXCERPT, RELATIONS = DATA / "intel_excerpt.clf", DATA / "intel_excerpt.relations"
T0 = 1_700_000_000  # header stamps [s]; the bag's own receive times lag them by 0.05 s


def _driver_bag(path: Path, storage: StoragePlugin) -> None:
    """A TurtleBot-style ROS 2 bag: a 360-beam LDS scan at 5 Hz on /scan in frame
    base_scan (0 = no return, values past range_max, inf, nan, intensities), odometry at
    20 Hz on /odom, TF odom -> base_footprint at 20 Hz, static base_footprint -> base_scan."""
    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Vec, Quat = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    Point, Pose = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Pose"]

    def header(t: float, frame: str):
        return Header(stamp=Time(sec=int(t), nanosec=int(round((t - int(t)) * 1e9))),
                      frame_id=frame)

    def quat(yaw: float):
        return Quat(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))

    def tf(t, parent, child, x, y, yaw):
        return T["geometry_msgs/msg/TransformStamped"](
            header=header(t, parent), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](translation=Vec(x=x, y=y, z=0.1),
                                                       rotation=quat(yaw)))

    with Writer(path, version=9, storage_plugin=storage) as w:
        scan_c = w.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=ts)
        odom_c = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
        tf_c = w.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=ts)
        static_c = w.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=ts)
        w.write(static_c, int((T0 + 0.05) * 1e9), ts.serialize_cdr(T["tf2_msgs/msg/TFMessage"](
            transforms=[tf(T0, "base_footprint", "base_scan", -0.032, 0.0, 0.0)]), "tf2_msgs/msg/TFMessage"))
        cov = np.zeros(36)
        for k in range(41):  # odometry: x = 0.2 t, yaw = 0.1 t
            t = T0 + 0.05 * k
            x, yaw = 0.2 * (t - T0), 0.1 * (t - T0)
            odom = T["nav_msgs/msg/Odometry"](
                header=header(t, "odom"), child_frame_id="base_footprint",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](
                    pose=Pose(position=Point(x=x, y=0.0, z=0.0), orientation=quat(yaw)), covariance=cov),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](linear=Vec(x=0.2, y=0.0, z=0.0),
                                                      angular=Vec(x=0.0, y=0.0, z=0.1)),
                    covariance=cov))
            w.write(odom_c, int((t + 0.05) * 1e9), ts.serialize_cdr(odom, "nav_msgs/msg/Odometry"))
            w.write(tf_c, int((t + 0.05) * 1e9), ts.serialize_cdr(T["tf2_msgs/msg/TFMessage"](
                transforms=[tf(t, "odom", "base_footprint", x, 0.0, yaw)]), "tf2_msgs/msg/TFMessage"))
        for k in range(9):  # scans at 5 Hz, offset from the odometry by 0.03 s
            t = T0 + 0.03 + 0.2 * k
            ranges = np.full(360, 1.5, dtype=np.float32)
            ranges[:4] = [0.0, 4.0, np.inf, np.nan]
            scan = T["sensor_msgs/msg/LaserScan"](
                header=header(t, "base_scan"), angle_min=0.0, angle_max=6.2657318,
                angle_increment=0.017453292, time_increment=0.0005574136, scan_time=0.2,
                range_min=0.12, range_max=3.5, ranges=ranges,
                intensities=np.arange(360, dtype=np.float32))
            w.write(scan_c, int((t + 0.05) * 1e9), ts.serialize_cdr(scan, "sensor_msgs/msg/LaserScan"))


@pytest.mark.parametrize("storage", [StoragePlugin.SQLITE3, StoragePlugin.MCAP])
@pytest.mark.parametrize("odom_topic", ["/odom", None])
def test_reads_a_bag_written_like_a_real_driver(tmp_path, storage, odom_topic):
    bag = tmp_path / "tb3"
    _driver_bag(bag, storage)
    log = read_bag(bag, odom_topic=odom_topic, base_frame="base_footprint")
    assert len(log.laser) == 9 and log.laser.n_beams == 360
    stamps = T0 + 0.03 + 0.2 * np.arange(9)
    np.testing.assert_allclose(log.laser.stamp, stamps, atol=1e-6)  # header.stamp, not bag time
    # odometry interpolated at the scan stamps
    dt = stamps - T0
    np.testing.assert_allclose(log.laser.odom_pose[:, 0], 0.2 * dt, atol=1e-9)
    np.testing.assert_allclose(log.laser.odom_pose[:, 2], 0.1 * dt, atol=1e-9)
    scan = scan_of(log.laser, 0)
    assert (scan.range_min, scan.range_max) == (pytest.approx(0.12), 3.5)
    assert scan.angle_increment == pytest.approx(0.017453292)
    r = scan.ranges
    assert r[0] == -math.inf and r[1] == math.inf and r[2] == math.inf and math.isnan(r[3])
    assert r[4] == pytest.approx(1.5)
    np.testing.assert_array_equal(scan.intensities, np.arange(360))
    assert [p.value for p in log.params] == ["-0.032", "0.0", "0.0"]  # the static TF mount
    np.testing.assert_allclose(log.laser.laser_pose[0, 0], 0.2 * dt[0] - 0.032 * math.cos(0.1 * dt[0]))


def test_bag_errors_name_the_bag_and_what_is_missing(tmp_path):
    bag = tmp_path / "tb3"
    _driver_bag(bag, StoragePlugin.SQLITE3)
    with pytest.raises(BagError, match="no topic /laser for the scans; its topics: /odom"):
        read_bag(bag, scan_topic="/laser", odom_topic="/odom")
    with pytest.raises(BagError, match="no TF odom -> base_link"):
        read_bag(bag)
    with pytest.raises(BagError, match="holds nav_msgs/msg/Odometry"):
        read_bag(bag, scan_topic="/odom")
    with pytest.raises(BagError, match="no such bag"):
        read_bag(tmp_path / "nothing")


@pytest.mark.parametrize("name", ["run.bag", "run_sqlite", "run.mcap"])
def test_carmen_to_bag_and_back(tmp_path, name):
    log = read_carmen(EXCERPT)
    bag = convert(EXCERPT, tmp_path / name)
    back_bag = read_bag(bag)
    np.testing.assert_array_equal(back_bag.laser.stamp, log.laser.stamp)
    np.testing.assert_allclose(back_bag.laser.odom_pose, log.laser.odom_pose, atol=1e-12)
    for i in (0, 50, 100):
        a, b = scan_of(log.laser, i), scan_of(back_bag.laser, i)
        np.testing.assert_allclose(b.ranges, a.ranges, rtol=1e-6)  # float32 in a LaserScan
        assert b.angle_min == pytest.approx(a.angle_min, abs=1e-7)
    clf = convert(bag, tmp_path / "back.clf")
    text = clf.read_text()
    assert "FLASER 180 " in text  # CARMEN's layout is recognised through float32 angles
    back = read_carmen(clf)
    np.testing.assert_allclose(back.laser.odom_pose, log.laser.odom_pose, atol=1e-6)
    rel = read_relations(RELATIONS)
    assert score_relations(back.laser.stamp, back.laser.odom_pose, rel).trans.mean == pytest.approx(
        score_relations(log.laser.stamp, log.laser.odom_pose, rel).trans.mean, abs=1e-6)


def test_estimates_are_written_as_pose_stamped(tmp_path):
    from rosbags.highlevel import AnyReader

    log = read_carmen(EXCERPT)
    est = log.laser.odom_pose + [1.0, 2.0, 0.0]
    bag = write_bag(log, tmp_path / "est.mcap", poses={"/estimate": (log.laser.stamp, est)})
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == "/estimate"]
        assert conns[0].msgtype == "geometry_msgs/msg/PoseStamped"
        msgs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]
    assert len(msgs) == len(log.laser)
    assert msgs[3].pose.position.x == pytest.approx(est[3, 0]) and msgs[3].header.frame_id == "map"


def test_convert_cli_bad_formats_are_one_line_exit_2(tmp_path, capsys):
    assert main(["convert", str(EXCERPT), str(tmp_path / "x.txt")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "OUT" in err and "unknown format" in err
    assert main(["convert", str(EXCERPT), str(tmp_path / "x.bag")]) == 0
    assert main(["convert", str(EXCERPT), str(tmp_path / "x.bag")]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert main(["convert", str(EXCERPT), str(tmp_path / "x.bag"), "--overwrite"]) == 0


def test_benchmark_real_scores_the_converted_bag_as_the_carmen_log(tmp_path):
    bag = convert(EXCERPT, tmp_path / "intel_ros2")
    summaries = []
    for source in (["--log", str(EXCERPT)], ["--bag", str(bag)],
                   ["--bag", str(bag), "--odom-topic", "/odom"]):
        parser = argparse.ArgumentParser()
        real_data.add_arguments(parser)
        out = tmp_path / f"out{len(summaries)}"
        args = parser.parse_args([*source, "--relations", str(RELATIONS), "--localizers",
                                  "odometry", "icp", "--out", str(out), "--jobs", "1"])
        assert real_data.run(args) == 0
        summaries.append(json.loads((out / "real_summary.json").read_text())["localizers"])
    for other in summaries[1:]:
        for name in ("raw odometry", "odometry", "icp"):
            for metric in ("trans_m", "rot_deg"):
                assert other[name][metric]["mean"] == pytest.approx(
                    summaries[0][name][metric]["mean"], rel=1e-6, abs=1e-9)


def test_bag_flags_need_a_bag(tmp_path):
    parser = argparse.ArgumentParser()
    real_data.add_arguments(parser)
    args = parser.parse_args(["--log", str(EXCERPT), "--relations", str(RELATIONS),
                              "--odom-topic", "/odom", "--out", str(tmp_path / "o")])
    with pytest.raises(ValueError, match="--odom-topic needs --bag"):
        real_data.run(args)


def test_an_episode_is_recorded_as_a_bag(tmp_path):
    from corridor_env.loop import run_episode

    result = run_episode(scenario="straight", localizer="odometry", planner="potential_field",
                         seed=0, max_steps=15)
    saved = result.save_all(tmp_path / "ep", bag="mcap")
    bag = tmp_path / "ep" / "episode_bag"
    assert bag in saved
    log = read_bag(bag)
    tr = result.trace
    assert len(log.laser) == len(tr.time) and log.laser.n_beams == tr.ranges.shape[1]
    np.testing.assert_allclose(log.laser.odom_pose, tr.odometry, atol=1e-9)
    np.testing.assert_array_equal(np.isinf(scan_of(log.laser, 3).ranges), np.isinf(tr.ranges[3]))
    assert [float(p.value) for p in log.params] == pytest.approx(list(result.laser_mount), abs=1e-9)
    with pytest.raises(ValueError, match="exists"):
        result.save_all(tmp_path / "ep", bag="mcap")


def test_loop_cli_saves_a_bag_with_out(tmp_path, capsys):
    from corridor_env.loop_cli import main as loop_main

    out = tmp_path / "run"
    argv = ["--scenario", "straight", "--localizer", "odometry", "--max-steps", "5",
            "--out", str(out), "--bag", "ros1"]
    loop_main(argv)
    log = read_bag(out / "episode.bag")
    assert len(log.laser) == 6
    assert loop_main(argv) == 2  # the bag exists
    assert "episode" in capsys.readouterr().err
    assert loop_main(["--scenario", "straight", "--bag", "mcap"]) == 2
    assert "--bag needs --out" in capsys.readouterr().err


def test_float32_readings_widen_to_their_shortest_decimal():
    from hardware.bags import widen_float32

    x = np.array([1.23, 0.0, 81.83, 12.345678, np.inf, -np.inf, np.nan], dtype=np.float32)
    w = widen_float32(x)
    assert list(w[:3]) == [1.23, 0.0, 81.83]
    assert np.all(w[:4].astype(np.float32) == x[:4])  # the float32 value is kept
    assert w[4] == np.inf and w[5] == -np.inf and np.isnan(w[6])
