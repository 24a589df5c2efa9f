"""hardware.logs: CARMEN reading/writing, ordering, errors, relations and replay."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from corridor_env.geometry import Pose2D, Scan
from corridor_env.laser_source import LaserSource
from hardware.logs import (
    CarmenWriter,
    LogLaser,
    parse_carmen,
    parse_relations,
    read_carmen,
    read_relations,
    write_carmen,
)


def test_excerpt_reads_with_counts_order_and_rep117(excerpt_log):
    log = read_carmen(excerpt_log)
    assert (len(log.laser), len(log.odom), len(log.rear_laser)) == (101, 199, 0)
    assert [p.name for p in log.params] == ["robot_frontlaser_offset", "robot_rearlaser_offset"]
    assert log.param_values["robot_frontlaser_offset"] == "0.0"
    assert len(log.comments) == 9 and log.comments[0].startswith("message_name")
    assert np.all(np.diff(log.laser.stamp) > 0) and np.all(np.diff(log.odom.stamp) >= 0)
    # the file itself is out of order: sorting moved some lines
    assert np.any(np.diff(log.laser.line) < 0) and np.any(np.diff(log.odom.line) < 0)
    assert log.laser.ranges.shape == (101, 180)
    np.testing.assert_array_equal(log.laser.laser_pose, log.laser.odom_pose)
    item = next(log.replay())
    assert item.scan.n_beams == 180
    assert item.scan.angle_min == pytest.approx(-math.pi / 2)
    assert item.scan.angle_increment == pytest.approx(math.pi / 180)
    assert item.stamp == log.laser.stamp[0] and item.scan.stamp == item.stamp
    assert item.odom == Pose2D.from_array(log.laser.odom_pose[0])
    raw = log.laser.ranges[0]
    np.testing.assert_array_equal(np.isinf(item.scan.ranges), raw >= 80.0)
    np.testing.assert_array_equal(item.scan.ranges[raw < 80], raw[raw < 80])


def test_excerpt_round_trips_exactly(excerpt_log, tmp_path):
    log = read_carmen(excerpt_log)
    write_carmen(tmp_path / "copy.clf", log)
    back = read_carmen(tmp_path / "copy.clf")
    for name in ("ranges", "laser_pose", "odom_pose", "stamp", "logger_stamp"):
        np.testing.assert_array_equal(getattr(back.laser, name), getattr(log.laser, name))
    for name in ("pose", "tv", "rv", "accel", "stamp", "logger_stamp"):
        np.testing.assert_array_equal(getattr(back.odom, name), getattr(log.odom, name))
    assert back.params == log.params and back.comments == log.comments
    assert back.laser.host == log.laser.host
    assert np.all(np.diff(back.laser.line) > 0)  # written in time order
    with pytest.raises(FileExistsError, match="overwrite"):
        write_carmen(tmp_path / "copy.clf", log)


@st.composite
def recordings(draw):
    n_beams = draw(st.sampled_from([2, 5, 180, 360]))
    n_scans = draw(st.integers(1, 6))
    finite = st.floats(0.02, 60.0, allow_nan=False)
    special = st.sampled_from([math.inf, math.nan, -math.inf])
    ranges = [draw(st.lists(st.one_of(finite, special), min_size=n_beams, max_size=n_beams))
              for _ in range(n_scans)]
    coords = st.floats(-1e3, 1e3, allow_nan=False)
    poses = [Pose2D(draw(coords), draw(coords), draw(st.floats(-3.1, 3.1)))
             for _ in range(n_scans)]
    stamps = sorted(draw(st.lists(st.integers(0, 10**9), min_size=n_scans, max_size=n_scans,
                                  unique=True)))
    return ranges, poses, [1e9 + s * 1e-6 for s in stamps]


@given(recordings())
def test_writer_reader_round_trip(rec):
    ranges, poses, stamps = rec
    buffer = io.StringIO()
    w = CarmenWriter(buffer, host="robot1")
    w.write_param("robot_frontlaser_offset", 0.0)
    for r, pose, t in zip(ranges, poses, stamps, strict=True):
        w.write_odom(pose, t)
        w.write_ranges(np.array(r), pose, t + 1e-4)
    log = parse_carmen(buffer.getvalue())
    assert len(log.laser) == len(log.odom) == len(ranges)
    scans = [item.scan for item in log.replay()]
    for i, (r, pose, t) in enumerate(zip(ranges, poses, stamps, strict=True)):
        r = np.array(r)
        scan = scans[i]
        finite = np.isfinite(r)
        np.testing.assert_allclose(scan.ranges[finite], r[finite], atol=5.1e-4)
        assert np.all(np.isposinf(scan.ranges[np.isnan(r) | np.isposinf(r)]))
        assert np.all(np.isneginf(scan.ranges[np.isneginf(r)]))
        np.testing.assert_allclose(log.odom.pose[i], pose.as_array(), atol=6e-7)
        assert log.laser.stamp[i] == pytest.approx(t + 1e-4, abs=1e-6)
        assert log.laser.host[i] == "robot1"
    assert log.laser.logger_stamp[0] == pytest.approx(1e-4, abs=1e-6)


def test_out_of_order_lines_are_sorted_by_ipc_stamp():
    lines = [f"ODOM {i}.0 0.0 0.0 0 0 0 {100 + t:.6f} nohost {t:.6f}"
             for i, t in enumerate([0.3, 0.1, 0.2, 0.0])]
    log = parse_carmen("\n".join(lines))
    np.testing.assert_array_equal(log.odom.stamp, [100.0, 100.1, 100.2, 100.3])
    np.testing.assert_array_equal(log.odom.pose[:, 0], [3.0, 1.0, 2.0, 0.0])
    np.testing.assert_array_equal(log.odom.line, [4, 2, 3, 1])


GOOD_LASER = "FLASER 3 1.0 2.0 3.0 0 0 0 0 0 0 5.000000 nohost 0.0"


@pytest.mark.parametrize(("bad", "message"), [
    ("FLASER 3 1.0 2.0 0 0 0 0 0 0 5.5 nohost 0.5", "needs 11 values"),
    ("FLASER 3 1.0 x 3.0 0 0 0 0 0 0 5.5 nohost 0.5", "'x' is not a number"),
    ("FLASER 2.5 1.0 2.0 0 0 0 0 0 0 5.5 nohost 0.5", "positive integer"),
    ("FLASER 4 1.0 2.0 3.0 4.0 0 0 0 0 0 0 5.5 nohost 0.5", "beam count"),
    ("FLASER nohost", "too short"),
    ("ODOM 0 0 0 0 0 5.5 nohost 0.5", "ODOM needs 7 values"),
    ("ODOM 0 0 0 0 0 0 5.5 nohost later", "'later' is not a number"),
    ("PARAM lonely", "PARAM needs"),
])
def test_malformed_lines_name_the_line(bad, message):
    text = "# header\n" + GOOD_LASER + "\n\n" + bad + "\n" + GOOD_LASER
    with pytest.raises(ValueError, match=rf"demo\.clf line 4: .*{message}"):
        parse_carmen(text, source="demo.clf")


def test_unknown_messages_are_counted_and_missing_file_named(tmp_path):
    log = parse_carmen("SYNC a 1.0 nohost 0\nTRUEPOS 1 2 3 4 5 6 1.0 nohost 0\n" + GOOD_LASER)
    assert log.skipped == {"SYNC": 1, "TRUEPOS": 1} and len(log.laser) == 1
    with pytest.raises(ValueError, match="cannot read log file .*nope.clf"):
        read_carmen(tmp_path / "nope.clf")


def test_writer_flushes_every_record_and_refuses_bad_values(tmp_path):
    path = tmp_path / "live.clf"
    scan = Scan(ranges=[1.0, math.inf, 2.0], angle_min=-math.pi / 2,
                angle_increment=math.pi / 2, stamp=7.0)
    with CarmenWriter(path, header=False) as w:
        w.write_laser(scan, Pose2D(1, 2, 0.5))
        assert "FLASER 3 1.000 81.830 2.000 1.000000 2.000000 0.500000" in path.read_text()
        w.write_odom(Pose2D(1, 2, 0.5), 7.5)
        assert len(read_carmen(path).odom) == 1  # readable while still open
        with pytest.raises(ValueError, match="stamp must be finite"):
            w.write_odom(Pose2D(), math.nan)
        with pytest.raises(ValueError, match="PARAM name"):
            w.write_param("two words", 1)
    with pytest.raises(ValueError, match="closed"):
        w.write_comment("late")
    with pytest.raises(FileExistsError):
        CarmenWriter(path)
    with pytest.raises(ValueError, match="host"):
        CarmenWriter(io.StringIO(), host="has space")


def test_relations_parse_and_errors(excerpt_relations):
    rel = read_relations(excerpt_relations)
    assert len(rel) == 16
    assert rel.t1[0] == 976052914.896912 and rel.t2[0] == 976052916.119113
    np.testing.assert_array_equal(rel.delta[0], [0.338780, -0.008220, -0.011460])
    np.testing.assert_array_equal(rel.line, np.arange(1, 17))
    assert rel.gap.max() < 3.0
    np.testing.assert_array_equal(rel.between(976052914.0, 976052920.0).line, [1, 3, 8, 9])
    with pytest.raises(ValueError, match=r"r\.rel line 2: a relation needs 8 values"):
        parse_relations("1 2 0 0 0 0 0 0\n1 2 0 0 0 0 0\n", source="r.rel")
    with pytest.raises(ValueError, match="line 1: z, roll and pitch"):
        parse_relations("1 2 0 0 0.5 0 0 0\n")
    with pytest.raises(ValueError, match="line 1: relation value: 'a' is not a number"):
        parse_relations("1 a 0 0 0 0 0 0\n")


def test_log_laser_is_a_laser_source(excerpt_log):
    log = read_carmen(excerpt_log)
    laser = LogLaser(log, mount=Pose2D(0.1, 0.0, 0.0))
    assert isinstance(laser, LaserSource) and laser.mount == Pose2D(0.1, 0.0, 0.0)
    g = laser.geometry
    assert (g.n_beams, g.range_max) == (180, 80.0)
    rng = np.random.default_rng(0)
    first = laser.measure(None, Pose2D(), 3.0, rng)
    second = laser.measure(None, Pose2D(), 3.1, rng)
    assert g.matches(first) and first.stamp == 3.0 and second.stamp == 3.1
    assert laser.last_log_stamp == log.laser.stamp[1]
    np.testing.assert_array_equal(second.ranges, next(
        item.scan.ranges for i, item in enumerate(log.replay()) if i == 1))
    for _ in range(99):
        laser.measure(None, Pose2D(), 0.0, rng)
    with pytest.raises(EOFError, match="101 scans"):
        laser.measure(None, Pose2D(), 0.0, rng)
    looping = LogLaser(excerpt_log, mount=Pose2D(), loop=True)
    scans = [looping.measure(None, Pose2D(), 0.0, rng) for _ in range(102)]
    np.testing.assert_array_equal(scans[101].ranges, scans[0].ranges)
    with pytest.raises(ValueError, match="no FLASER scans"):
        LogLaser(parse_carmen("ODOM 0 0 0 0 0 0 1.0 nohost 0"), mount=Pose2D())
    with pytest.raises(ValueError, match="LogLaser needs mount"):
        LogLaser(log, mount=None)


def test_interpolated_odometry_matches_odom_messages(excerpt_log):
    log = read_carmen(excerpt_log)
    at = log.odom.pose_at(log.odom.stamp[5:8])
    np.testing.assert_allclose(at, log.odom.pose[5:8], atol=1e-12)
    items = list(log.replay(odometry="interpolated"))
    assert len(items) == 101
    with pytest.raises(ValueError, match="odometry must be"):
        next(log.replay(odometry="wheel"))


def test_params_of_both_carmen_layouts_read_the_same_value():
    """Older loggers write ``PARAM name value host logger``; newer ones (FR079, MIT) put
    the ipc stamp before the host: both give the value alone."""
    old = parse_carmen("PARAM robot_frontlaser_offset -0.04 nohost 0\n")
    new = parse_carmen("PARAM robot_frontlaser_offset -0.04 1071078718.462495 merci "
                       "1071078718.462494\n")
    for log in (old, new):
        assert log.param_values["robot_frontlaser_offset"] == "-0.04"
    assert new.params[0].host == "merci"
    words = parse_carmen("PARAM robot_name my robot 12.5 host 3.0\n")
    assert words.param_values["robot_name"] == "my robot"
