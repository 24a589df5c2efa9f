"""One no-return convention: ``+inf`` in a `Scan` (REP-117), ``range_max`` in the env's
observation (the same 81.82 m for the simulated and the real LMS 200 by default), and
CARMEN's 81.83 m in a log, read back as ``+inf``: from the driver, `SerialLaser`, the
``record`` command and `CarmenWriter` alike."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import corridor_env  # noqa: F401  (registers the env)
import hardware
from corridor_env.geometry import Pose2D
from corridor_env.lms200_model import LMS200Config
from hardware.lms200.__main__ import main
from hardware.lms200.driver import LMS200
from hardware.lms200.emulator import Emulator, EmulatorConfig
from hardware.logs import NO_RETURN_M, CarmenWriter, read_carmen, scan_of

FAST = EmulatorConfig(time_scale=20.0)
QUICK = {"settle": 0.02, "probe_timeout": 0.15, "timeout": 0.5}


def half_open(angles, t):
    """Walls 3 m away on the right half, nothing (no echo) on the left half."""
    return np.where(angles < 0.0, 3.0, np.inf)


@pytest.fixture
def device_url():
    with Emulator(half_open, config=FAST) as emu:
        yield emu.serve_pty()


def test_driver_default_is_the_envs_80_m_mode(device_url):
    with LMS200(device_url, **QUICK) as lms:
        scan = lms.read_scan()
        assert (lms.units, lms.measuring_mode) == ("cm", 0x00)
    assert scan.range_max == pytest.approx(LMS200Config().range_max)  # 81.82 m, "80m" mode
    right = scan.angles < 0.0
    assert np.all(np.isposinf(scan.ranges[~right]))
    np.testing.assert_allclose(scan.ranges[right], 3.0)


def test_serial_laser_observation_reads_range_max_like_the_simulated_laser(device_url):
    laser = hardware.SerialLaser(device_url, mount=Pose2D(0.25, 0.0, 0.0), **QUICK)
    env = gymnasium.make("corridor_env/Corridor-v0", scenario="straight", laser=laser)
    try:
        obs, _ = env.reset(seed=0)
        left = np.linspace(-np.pi / 2, np.pi / 2, 181) > 0.0
        assert np.all(obs["scan"][left] == np.float32(LMS200Config().range_max))
    finally:
        env.close()


def test_record_and_carmen_writer_write_no_return_the_same_way(device_url, tmp_path):
    recorded = tmp_path / "recorded.clf"
    assert main(["record", "--port", device_url, "--out", str(recorded), "--count", "2"]) == 0
    written = tmp_path / "written.clf"
    scan = LMS200Config().geometry  # a simulated scan with the same no-returns
    ranges = np.where(np.arange(scan.n_beams) > scan.n_beams // 2, np.inf, 3.0)
    with CarmenWriter(written) as w:
        w.write_ranges(ranges, Pose2D(), 1.0)
    for path in (recorded, written):
        line = next(x for x in path.read_text().splitlines() if x.startswith("FLASER"))
        values = line.split()[2:2 + 181]
        assert values[-1] == "81.830" and values[0] == "3.000"
        log = read_carmen(path)
        assert np.all(np.isposinf(scan_of(log.laser, 0).ranges[-90:]))
        assert 81.83 >= NO_RETURN_M
