"""CARMEN logs beyond the Intel layout: ROBOTLASER1/2 lines, FLASER at any beam count."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest

from corridor_env.geometry import Pose2D, Scan
from hardware.logs import CarmenWriter, parse_carmen, read_carmen, scan_of, write_carmen


def _robotlaser(n: int, remissions: bool, stamp: float, name: str = "ROBOTLASER1") -> str:
    ranges = " ".join(f"{1.0 + 0.5 * i:.2f}" for i in range(n - 1)) + " 30.00"
    rem = f"{n} " + " ".join(str(10 * i) for i in range(n)) if remissions else "0"
    return (f"{name} 0 -2.356194 4.712389 {4.712389 / (n - 1):.6f} 30.0 0.01 0 {n} {ranges} "
            f"{rem} 1.1 2.2 0.3 1.0 2.0 0.3 0.5 0.1 0.2 0.3 0.0 {stamp} robby {stamp - 100:.3f}")


def test_reads_robotlaser1_with_its_beam_layout_range_limit_and_remissions():
    text = "\n".join([
        "# a log with ROBOTLASER1 only",
        _robotlaser(5, True, 102.0),
        _robotlaser(5, True, 101.0),
        "ODOM 1.0 2.0 0.3 0.5 0.1 0.0 101.0 robby 1.0",
    ])
    log = parse_carmen(text, "robot.clf")
    assert len(log.laser) == 2 and log.laser.n_beams == 5
    np.testing.assert_array_equal(log.laser.stamp, [101.0, 102.0])  # sorted by ipc time
    np.testing.assert_array_equal(log.laser.odom_pose[0], [1.0, 2.0, 0.3])
    np.testing.assert_array_equal(log.laser.laser_pose[0], [1.1, 2.2, 0.3])
    scan = scan_of(log.laser, 0)
    assert scan.angle_min == pytest.approx(-3 * math.pi / 4, abs=1e-6)
    assert scan.angle_max == pytest.approx(3 * math.pi / 4, abs=1e-5)
    assert scan.range_max == 30.0
    assert list(scan.ranges[:4]) == [1.0, 1.5, 2.0, 2.5]
    assert scan.ranges[4] == math.inf  # at the maximum range: no return
    assert list(scan.intensities) == [0, 10, 20, 30, 40]
    assert log.laser.host[0] == "robby"


def test_robotlaser_without_remissions_and_the_rear_laser():
    log = parse_carmen("\n".join([_robotlaser(4, False, 5.0),
                                  _robotlaser(4, False, 5.5, name="ROBOTLASER2")]))
    assert scan_of(log.laser, 0).intensities is None
    assert len(log.rear_laser) == 1 and log.rear_laser.n_beams == 4


def test_flaser_wins_over_robotlaser_copies():
    flaser = "FLASER 3 1.0 2.0 3.0 0 0 0 0 0 0 7.0 host 0.0"
    log = parse_carmen("\n".join([flaser, _robotlaser(5, False, 7.0)]))
    assert log.laser.n_beams == 3 and log.laser.geometry is None
    assert log.skipped == {"ROBOTLASER1": 1}


@pytest.mark.parametrize(("line", "match"), [
    ("ROBOTLASER1 0 -1.5 3.0 1.5 30 0.01 0 3 1 2 3 0 1 2 3 host 0", "needs 3 ranges"),
    ("ROBOTLASER1 0 -1.5 3.0 1.5 30 0.01 0 x 1 2 3 host 0", "not a number"),
    ("ROBOTLASER1 0 -1.5 host 0", "reading count"),
])
def test_malformed_robotlaser_lines_name_the_line(line, match):
    with pytest.raises(ValueError, match=f"bad.clf line 2: .*{match}"):
        parse_carmen("# header\n" + line, "bad.clf")


def test_flaser_at_361_beams_spans_the_half_circle():
    ranges = " ".join(["2.0"] * 361)
    log = parse_carmen(f"FLASER 361 {ranges} 0 0 0 0 0 0 3.0 h 0.0")
    scan = scan_of(log.laser, 0)
    assert scan.angle_min == pytest.approx(-math.pi / 2)
    assert scan.angle_max == pytest.approx(math.pi / 2)


def test_a_scan_off_carmens_layout_is_written_as_robotlaser1_and_reads_back(tmp_path):
    r = np.array([0.5, np.inf, -np.inf, np.nan, 12.25, 29.0])
    scan = Scan(ranges=r, angle_min=-2.0, angle_increment=0.8, range_max=30.0, stamp=12.5,
                intensities=np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]))
    buf = io.StringIO()
    with CarmenWriter(buf, header=False) as w:
        w.write_laser(scan, Pose2D(1.0, 2.0, 0.5))
    assert buf.getvalue().startswith("ROBOTLASER1 ")
    back = scan_of(parse_carmen(buf.getvalue()).laser, 0)
    assert (back.angle_min, back.angle_increment, back.range_max) == (-2.0, 0.8, 30.0)
    # no return, too close and errors become +inf, -inf, +inf (CARMEN has no nan)
    np.testing.assert_array_equal(back.ranges, [0.5, np.inf, -np.inf, np.inf, 12.25, 29.0])
    np.testing.assert_array_equal(back.intensities, scan.intensities)
    assert back.stamp == 12.5


def test_write_carmen_keeps_a_robotlaser_log(tmp_path):
    log = parse_carmen("\n".join([_robotlaser(5, True, 101.0), _robotlaser(5, True, 102.0)]))
    write_carmen(tmp_path / "out.clf", log)
    back = read_carmen(tmp_path / "out.clf")
    for i in range(2):
        assert scan_of(back.laser, i) == scan_of(log.laser, i)
    np.testing.assert_array_equal(back.laser.odom_pose, log.laser.odom_pose)
