"""The digital twin: the loop reaches the goal over the real wire protocols (LMS 200 on a
pty, CiA 402 drives on the virtual CAN bus), and each injected fault stops the robot and
names what failed."""

from __future__ import annotations

import re

import pytest

from corridor_env.loop import main, run_on
from hardware.drives.cia402 import State
from hardware.twin import TwinConfig, TwinPlatform

SHORT = dict(start=(1.5, 0.0, 0.0), goal=(7.0, 0.0))
# Wall-clock limits wide enough that a loaded CI machine never trips them, except the one
# a test is about (the plant stands still while the host stalls, so they are harmless).
PATIENT = {"watchdog_s": 10.0, "heartbeat_timeout_s": 10.0, "master_timeout_s": 10.0,
           "pdo_timeout_s": 10.0}


def _run(goal=SHORT["goal"], drives=None, **twin):
    config = TwinConfig(drives={**PATIENT, **(drives or {})}, **twin)
    platform = TwinPlatform("straight", config=config)
    try:
        result = run_on(platform, localizer="split_merge", planner="wavefront", seed=0,
                        platform="twin", start=SHORT["start"], goal=goal)
        return platform, result
    finally:
        platform.close()


def test_the_twin_reaches_the_goal_with_latencies_per_stage():
    platform, result = _run()
    assert result.outcome == "reached" and result.success and result.collisions == 0
    assert result.loc_error_max_m < 0.3
    assert {"serial", "can", "localize", "plan"} <= set(result.stage_time_s)
    assert result.trace.platform_stages == ("serial", "can")
    assert (result.trace.platform_time[1:] > 0).all()
    # the odometry is the drives' encoders: it follows the true path closely
    tr = result.trace
    moved = tr.odometry[-1, 0]
    assert abs(moved - (tr.true_pose[-1, 0] - tr.true_pose[0, 0])) < 0.1


def test_a_drive_fault_stops_the_robot_within_0_2_s_and_is_named():
    platform, result = _run(fault="drive", fault_step=15, fault_drive="right", fault_code=0x3210)
    assert result.outcome == "fault" and result.steps == 14
    assert "right drive (node 2) error 0x3210: DC link overvoltage" in result.fault
    assert platform.stop_time_s is not None and platform.stop_time_s <= 0.2
    left, right = platform._nodes
    assert right.state is State.FAULT and right.error_code == 0x3210
    assert left.state is State.SWITCH_ON_DISABLED  # quick-stopped, then disabled
    assert left.velocity == right.velocity == 0.0


def test_a_lost_heartbeat_stops_the_robot():
    # the host notices after heartbeat_timeout_s of wall time: a goal far enough away
    platform, result = _run(fault="heartbeat", fault_step=10, fault_drive="left", goal=(27.0, 0.0),
                            drives={"heartbeat_timeout_s": 1.0})
    assert result.outcome == "fault"
    assert re.search(r"left drive \(node 1\): heartbeat lost \(none for \d+\.\d+ s", result.fault)
    assert all(n.velocity == 0.0 and n.state is not State.OPERATION_ENABLED
               for n in platform._nodes)


def test_a_cut_laser_link_stops_the_robot():
    platform, result = _run(fault="laser", fault_step=10, drives={"watchdog_s": 1.0})
    assert result.outcome == "fault"
    assert f"laser on {platform.url} stopped delivering" in result.fault
    assert "watchdog: no wheel command" in result.fault
    assert all(n.velocity == 0.0 and n.state is not State.OPERATION_ENABLED
               for n in platform._nodes)


def test_can_bus_off_stops_the_drives_by_their_own_heartbeat_watch():
    platform, result = _run(fault="bus_off", fault_step=10, drives={"master_timeout_s": 1.0})
    assert result.outcome == "fault"
    assert re.search(r"CAN bus virtual:twin-\S+: cannot send \(controller is bus-off\)",
                     result.fault)
    for node in platform._nodes:  # each drive saw the host's heartbeat stop
        assert node.state is State.FAULT and node.error_code == 0x8130
        assert node.velocity == 0.0


def test_twin_settings_are_checked():
    with pytest.raises(ValueError, match="fault must be None or one of"):
        TwinConfig(fault="fire")
    with pytest.raises(ValueError, match="fault_drive must be"):
        TwinConfig(fault_drive="middle")


def test_command_line_runs_the_twin(capsys):
    status = main(["--platform", "twin", "--localizer", "split_merge", "--planner", "wavefront",
                   "--goal", "5", "0"])
    printed = capsys.readouterr().out
    assert status == 0 and "outcome: reached" in printed
    assert re.search(r"median latency \[ms\]: localize [\d.]+, plan [\d.]+, .*serial [\d.]+, "
                     r"can [\d.]+", printed)
