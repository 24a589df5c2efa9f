"""The command line, SerialLaser, and the env fed by an emulated device."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import tty

import gymnasium
import numpy as np
import pytest

import corridor_env  # noqa: F401  (registers the env)
import hardware
from corridor_env.geometry import Pose2D
from corridor_env.laser_source import LaserSource
from hardware.lms200 import protocol as p
from hardware.lms200.__main__ import main
from hardware.lms200.emulator import Emulator, EmulatorConfig, world_source
from hardware.logs import read_carmen

FAST = EmulatorConfig(time_scale=20.0)
POSE = Pose2D(2.0, -0.1, 0.05)


@pytest.fixture(scope="module")
def world():
    return world_source("straight", POSE)


@pytest.fixture(scope="module")
def want(world):
    """What the device should send: the simulated ranges after cm quantization (the
    driver's default units, the env's "80m" mode)."""
    return p.values_to_metres(p.metres_to_values(world(p.Variant().angles, 0.0), "cm"), "cm")


@pytest.fixture
def device_url(world):
    with Emulator(world, config=FAST) as emu:
        yield emu.serve_pty()


def test_info_prints_type_status_variant_baud(device_url, capsys):
    assert main(["info", "--port", device_url, "--baud", "19200"]) == 0
    out = capsys.readouterr().out
    assert "LMS200;301063;V02.10" in out and "19200" in out
    assert "180 deg / 1 deg (181 values), units cm" in out and "device OK" in out


def test_scan_prints_and_plots(device_url, want, capsys, tmp_path):
    assert main(["scan", "--port", device_url]) == 0
    lines = capsys.readouterr().out.splitlines()[1:]
    assert len(lines) == 181
    values = np.array([float(line.split()[1]) for line in lines])
    np.testing.assert_allclose(values, want, atol=5e-4)
    png = tmp_path / "scan.png"
    assert main(["scan", "--port", device_url, "--plot", str(png)]) == 0
    assert png.stat().st_size > 1000


def test_record_writes_a_readable_log(device_url, want, tmp_path):
    out = tmp_path / "run.clf"
    assert main(["record", "--port", device_url, "--out", str(out), "--count", "4"]) == 0
    log = read_carmen(out)
    assert len(log.laser) == 4 and log.laser.n_beams == 181
    finite = np.isfinite(want)
    np.testing.assert_allclose(log.laser.ranges[:, finite], np.tile(want[finite], (4, 1)), atol=5e-4)
    assert main(["record", "--port", device_url, "--out", str(out), "--count", "1"]) == 2  # no overwrite


def test_interrupted_record_keeps_every_finished_scan(device_url, tmp_path):
    """SIGINT (Ctrl-C) mid-recording: the log holds every scan written, none cut."""
    out = tmp_path / "live.clf"
    proc = subprocess.Popen([sys.executable, "-m", "hardware.lms200", "record", "--port",
                             device_url, "--out", str(out)], stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if out.exists() and sum(line.startswith("FLASER ")
                                    for line in out.read_text().splitlines()) >= 3:
                break
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        err = proc.communicate(timeout=30)[1]
    finally:
        proc.kill()
    assert proc.returncode == 0
    log = read_carmen(out)
    assert f"recorded {len(log.laser)} scans" in err and len(log.laser) >= 3
    assert out.read_text().endswith("\n")


def test_cli_reports_no_device(capsys):
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        assert main(["info", "--port", os.ttyname(slave)]) == 1
    finally:
        os.close(master)
        os.close(slave)
    assert "error: no answer from an LMS 200" in capsys.readouterr().err


@pytest.mark.parametrize("source", ["scenario", "log"])
def test_emulate_command_serves_tcp(source, tmp_path):
    from hardware.lms200.driver import LMS200
    from hardware.logs import CarmenWriter

    if source == "log":
        with CarmenWriter(tmp_path / "one.clf") as w:
            w.write_ranges(np.full(180, 2.5), Pose2D(), 1.0)
        args = ["--log", str(tmp_path / "one.clf")]
    else:
        args = ["--scenario", "straight"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "hardware.lms200", "emulate", *args, "--tcp", "0",
         "--time-scale", "20", "--duration", "30"], stdout=subprocess.PIPE, text=True)
    try:
        url = proc.stdout.readline().strip()
        assert url.startswith("socket://127.0.0.1:")
        with LMS200(url, settle=0.02) as lms:
            scan = lms.read_scan()
        assert scan.n_beams == 181
        # straight corridor from its start: the right wall is 1 m away; the log: 2.5 m
        assert scan.ranges[0] == pytest.approx(1.0 if source == "scenario" else 2.5, abs=1e-3)
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_serial_laser_is_a_laser_source(device_url, want):
    laser = hardware.SerialLaser(device_url, mount=Pose2D(0.2, 0.0, 0.0), settle=0.02)
    try:
        assert isinstance(laser, LaserSource) and laser.mount == Pose2D(0.2, 0.0, 0.0)
        g = laser.geometry
        assert (g.n_beams, g.range_max) == (181, pytest.approx(81.82))  # the env's 80 m mode
        scan = laser.measure(None, Pose2D(), 0.0, np.random.default_rng(0))
        np.testing.assert_array_equal(scan.ranges, want)
    finally:
        laser.close()


@pytest.mark.parametrize("as_string", [False, True])
def test_env_observations_are_the_emulated_ranges(device_url, want, as_string):
    laser = "lms200:" + device_url if as_string else hardware.SerialLaser(device_url, mount=Pose2D(0.25, 0, 0))
    env = gymnasium.make("corridor_env/Corridor-v0", scenario="straight", laser=laser)
    try:
        obs, info = env.reset(seed=0)
        want = np.where(np.isfinite(want), want, 81.82).astype(np.float32)
        np.testing.assert_array_equal(obs["scan"], want)
        for _ in range(3):
            obs, *_ = env.step(np.array([0.3, 0.3], np.float32))
            np.testing.assert_array_equal(obs["scan"], want)  # the device ignores the sim pose
    finally:
        env.close()
