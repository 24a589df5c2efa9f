"""`hardware.drives` against CiA 402 nodes written independently of it (cia402_node.py)
on python-can's virtual bus: start-up, PDO mapping, commands, odometry, the watchdog,
EMCY faults and clear errors."""

from __future__ import annotations

import itertools
import math
import os
import time

import pytest

from hardware.drives import DriveFault, DrivePair, DrivesConfig, open_network, parse_can
from tests.hardware.cia402_node import Node

_CHANNELS = itertools.count()


@pytest.fixture
def bus():
    """A fresh virtual channel with nodes 1 and 2, and the host's network on it."""
    channel = f"drives-{os.getpid()}-{next(_CHANNELS)}"
    nodes = [Node(channel, 1), Node(channel, 2)]
    network = open_network(f"virtual:{channel}")
    yield channel, nodes, network
    network.disconnect()
    for node in nodes:
        node.close()


def _wait(predicate, timeout=3.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "condition not met in time"
        time.sleep(0.005)


def test_start_up_maps_the_pdos_and_enables_profile_velocity(bus):
    channel, (left, right), network = bus
    config = DrivesConfig()
    with DrivePair(network, config, bus=f"virtual:{channel}") as pair:
        pair.start()
        for node in (left, right):
            od = {k: v[0] for k, v in node.od.items()}
            assert node.nmt == "operational" and node.state == "operation enabled"
            assert od[(0x6060, 0)] == 3  # profile velocity mode
            assert od[(0x1017, 0)] == 50  # heartbeat every 50 ms
            assert od[(0x1016, 1)] == (127 << 16) | 300  # the drive watches the host
            assert [od[(0x1600, k)] for k in range(od[(0x1600, 0)] + 1)] == [
                2, 0x60400010, 0x60FF0020]
            assert [od[(0x1A00, k)] for k in range(od[(0x1A00, 0)] + 1)] == [
                3, 0x60410010, 0x10010008, 0x606C0020]
            assert [od[(0x1A01, k)] for k in range(od[(0x1A01, 0)] + 1)] == [1, 0x60640020]
            assert od[(0x1800, 2)] == od[(0x1801, 2)] == 1  # every SYNC
            assert od[(0x1400, 1)] == 0x200 + node.id and od[(0x1801, 1)] == 0x280 + node.id
            # 2 m/s^2 at the wheel: 2 / (pi 0.2 / (60 * 26)) rpm/s
            assert od[(0x6083, 0)] == round(2.0 / (math.pi * 0.2 / (60 * 26)))
            assert od[(0x6085, 0)] == round(5.0 / (math.pi * 0.2 / (60 * 26)))
            assert node.controlwords[-3:] == [0x06, 0x07, 0x0F]


def test_commands_odometry_and_the_acceleration_limit(bus):
    channel, (left, right), network = bus
    with DrivePair(network, DrivesConfig(), bus=f"virtual:{channel}") as pair:
        pair.start()
        assert pair.command(1.0, 1.0) == pytest.approx((0.2, 0.2))  # 2 m/s^2 x 0.1 s
        units = round(0.2 / (math.pi * 0.2 / (60 * 26)))
        _wait(lambda: left.od[(0x60FF, 0)][0] == units and right.od[(0x60FF, 0)][0] == -units)
        pair.sync()  # the encoders' origin
        for _ in range(5):
            pair.command(0.2, 0.2)
            wheels = pair.sync()
        assert wheels.speeds == pytest.approx((0.2, 0.2), abs=1e-3)
        # five SYNCs of 0.1 s at 0.2 m/s (the node's fixed step), straight ahead
        assert wheels.odometry.x == pytest.approx(0.1, abs=1e-3)
        assert abs(wheels.odometry.y) < 1e-9 and abs(wheels.odometry.theta) < 1e-9
        for _ in range(3):
            pair.command(-0.2, 0.2)  # spin in place: left back, right forward
            wheels = pair.sync()
        assert wheels.odometry.theta > 0.1 and wheels.feedback[0].velocity == -units


def test_the_watchdog_stops_the_drives_when_commands_stop(bus):
    channel, nodes, network = bus
    with DrivePair(network, DrivesConfig(watchdog_s=0.2), bus=f"virtual:{channel}") as pair:
        pair.start()
        pair.command(0.2, 0.2)
        _wait(lambda: pair.fault is not None)
        assert pair.fault.startswith("watchdog: no wheel command for 0.2")
        for node in nodes:  # zero velocity, then quick stop
            _wait(lambda n=node: n.state == "quick stop active")
            assert node.od[(0x60FF, 0)][0] == 0 and node.controlwords[-2:] == [0x0F, 0x02]
        with pytest.raises(DriveFault, match="watchdog"):
            pair.command(0.1, 0.1)
    for node in nodes:  # closing leaves them disabled
        assert node.state == "switch on disabled"


def test_a_drive_fault_names_the_drive_its_code_and_meaning(bus):
    channel, (left, right), network = bus
    with DrivePair(network, DrivesConfig(), bus=f"virtual:{channel}") as pair:
        pair.start()
        pair.command(0.1, 0.1)
        right.fault(0x2310)
        _wait(lambda: pair.fault is not None)
        assert pair.fault == "right drive (node 2) error 0x2310: overcurrent"
        with pytest.raises(DriveFault, match=r"right drive \(node 2\) error 0x2310"):
            pair.sync()
        _wait(lambda: left.state == "quick stop active")


def test_a_lost_heartbeat_is_detected(bus):
    channel, (left, right), network = bus
    config = DrivesConfig(heartbeat_timeout_s=0.5, watchdog_s=5.0)
    with DrivePair(network, config, bus=f"virtual:{channel}") as pair:
        pair.start()
        pair.command(0.0, 0.0)
        left.silent = True
        _wait(lambda: pair.fault is not None)
        assert pair.fault.startswith("left drive (node 1): heartbeat lost (none for 0.5")


def test_a_missing_drive_fails_the_start_in_one_line():
    channel = f"drives-{os.getpid()}-{next(_CHANNELS)}"
    node = Node(channel, 1)
    network = open_network(f"virtual:{channel}")
    try:
        pair = DrivePair(network, DrivesConfig(sdo_timeout_s=0.2), bus=f"virtual:{channel}")
        with pytest.raises(DriveFault) as err:
            pair.start()
        text = str(err.value)
        assert text.startswith(f"drives on virtual:{channel} did not start: right drive "
                               "(node 2)") and "\n" not in text
    finally:
        network.disconnect()
        node.close()


@pytest.mark.parametrize("spec, message", [
    ("can0", "must be INTERFACE:CHANNEL"),
    ("kvaser:0", "not one of socketcan, pcan, ixxat, slcan, virtual"),
])
def test_bad_can_specs_are_named(spec, message):
    with pytest.raises(ValueError, match=message):
        parse_can(spec)


def test_an_unopenable_bus_is_one_line():
    with pytest.raises(ConnectionError, match=r"cannot open CAN bus socketcan:nonexistent0"):
        open_network("socketcan:nonexistent0")


def test_command_line_info_spin_and_stop(bus, capsys):
    from hardware.drives.__main__ import main

    channel, (left, right), _ = bus
    can = ["--can", f"virtual:{channel}"]
    assert main(["info", *can]) == 0
    out = capsys.readouterr().out
    assert "left drive (node 1)" in out and "right drive (node 2)" in out
    assert "vendor 0x000000FB product 0x00001234 revision 0x00002100 serial 4711" in out
    assert "state 'switch on disabled'" in out and "error 0x0000: no error" in out
    assert main(["spin", *can, "--speed", "0.1", "--seconds", "0.5"]) == 0
    out = capsys.readouterr().out
    assert "wheels +0.1" in out and "odometry x +0.0" in out
    assert left.position > 0 and right.position < 0  # the right motor is mirrored
    assert left.state == right.state == "switch on disabled"  # stopped and disabled after
    left.state = "operation enabled"
    assert main(["stop", *can]) == 0
    assert left.controlwords[-2:] == [0x02, 0x00] and left.state == "switch on disabled"
    assert "left drive (node 1): switch on disabled" in capsys.readouterr().out


def test_command_line_errors_are_one_line(bus, capsys):
    from hardware.drives.__main__ import main

    channel, nodes, _ = bus
    assert main(["info", "--can", "can0"]) == 2
    assert capsys.readouterr().err.strip() == ("error: --can must be INTERFACE:CHANNEL "
                                               "(e.g. socketcan:can0), got 'can0'")
    assert main(["spin", "--can", f"virtual:{channel}", "--speed", "9"]) == 2
    assert main(["info", "--can", f"virtual:{channel}", "--right-node", "9"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error: right drive (node 9): reading 0x1018:1 failed")
