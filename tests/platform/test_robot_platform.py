"""`RobotPlatform` wired to devices on the real protocols: CiA 402 nodes written apart
from the project on the virtual CAN bus, and an emulated LMS 200 on a pty. The run has no
ground truth; its recording is the drives' odometry and the scans, and replays."""

from __future__ import annotations

import itertools
import os

import numpy as np
import pytest

from corridor_env.geometry import Pose2D
from corridor_env.loop import run_episode, run_on
from hardware.lms200.emulator import Emulator, EmulatorConfig, world_source
from hardware.logs import read_carmen
from hardware.platforms import RobotPlatform, RobotSettings
from tests.hardware.cia402_node import Node

_CHANNELS = itertools.count()
QUICK_LMS = {"settle": 0.02, "probe_timeout": 0.5, "timeout": 0.5}


@pytest.fixture
def robot():
    channel = f"robot-{os.getpid()}-{next(_CHANNELS)}"
    nodes = [Node(channel, 1), Node(channel, 2)]
    # the robot stands in the straight corridor; the scans do not change as the wheels turn
    source = world_source("straight", Pose2D(2.25, 0.0, 0.0))
    with Emulator(source, config=EmulatorConfig(time_scale=4.0)) as emu:
        settings = RobotSettings(can=f"virtual:{channel}", lasers=(emu.serve_pty(),),
                                 lms_baud=500000, lms_options=QUICK_LMS,
                                 drives={"watchdog_s": 1.0, "heartbeat_timeout_s": 1.0})
        yield RobotPlatform(settings), nodes
    for node in nodes:
        node.close()


def test_a_robot_run_has_no_truth_and_records_the_drive_odometry(robot, tmp_path):
    platform, (left, right) = robot
    path = tmp_path / "real.clf"
    try:
        result = run_on(platform, localizer="odometry", planner="wavefront", goal=(3.0, 0.0),
                        max_steps=12, record=str(path), platform="robot")
    finally:
        platform.close()
    assert result.outcome == "time limit" and result.steps == 12
    assert not result.has_truth and result.loc_error_rmse_m is None
    tr = result.trace
    assert tr.ranges.shape == (13, 181) and np.isfinite(tr.ranges).any()
    assert tr.odometry[-1, 0] > 0.05  # the encoders turned the wheels forward
    assert set(result.stage_time_s) >= {"serial", "can"}
    for node in (left, right):  # stopped and disabled when the platform closed
        assert node.state == "switch on disabled"
    log = read_carmen(path)
    np.testing.assert_allclose(log.laser.odom_pose, tr.odometry, atol=1e-6)
    replay = run_episode(platform="log", platform_params={"log": str(path)}, planner=None,
                         localizer="odometry")
    np.testing.assert_allclose(replay.trace.estimate, tr.estimate, atol=1e-5)


def test_robot_settings_are_checked():
    with pytest.raises(ValueError, match="must be INTERFACE:CHANNEL"):
        RobotSettings(can="can0")
    with pytest.raises(ValueError, match="one mount per laser"):
        RobotSettings(can="virtual:x", lasers=("a", "b"))


def test_an_absent_bus_is_named():
    from corridor_env.platform import PlatformFault

    platform = RobotPlatform(RobotSettings(can="socketcan:nonexistent0"))
    with pytest.raises(PlatformFault, match="cannot open CAN bus socketcan:nonexistent0"):
        platform.reset(0)
    platform.close()
