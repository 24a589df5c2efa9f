"""The driver against the emulator over a real pseudo-terminal (and TCP) with pyserial."""

from __future__ import annotations

import os
import time
import tty

import numpy as np
import pytest

from corridor_env.geometry import Pose2D
from hardware.lms200 import protocol as p
from hardware.lms200.device import DeviceConfig, Faults
from hardware.lms200.driver import (
    LMS200,
    NakError,
    NoAnswerError,
    PortBusyError,
    WrongDeviceError,
)
from hardware.lms200.emulator import Emulator, EmulatorConfig, world_source

FAST = EmulatorConfig(time_scale=20.0)
QUICK = {"settle": 0.02, "probe_timeout": 0.15, "timeout": 0.5, "inter_byte_timeout": 0.2}
STEP_CM = 7


def counting_source():
    """Each scan k: beam i reads (100 + k mod 300 + 7 i) cm (whole cm: the driver's default
    cm units keep them exactly); a corrupted scan breaks the pattern."""
    state = {"k": 0}

    def source(angles, t):
        k = state["k"]
        state["k"] += 1
        return (100 + (k % 300) + STEP_CM * np.arange(angles.size)) / 100.0

    return source


def assert_intact(scan, n_beams=181):
    assert scan.n_beams == n_beams
    cm = np.rint(scan.ranges * 100).astype(int)
    np.testing.assert_array_equal(np.diff(cm), STEP_CM)
    assert 100 <= cm[0] < 400


@pytest.mark.parametrize("baud", sorted(p.BAUD_CODES))
@pytest.mark.parametrize("streaming", [True, False])
def test_every_baud_streaming_and_polling(baud, streaming):
    with Emulator(counting_source(), config=FAST) as emu:
        url = emu.serve_pty()
        with LMS200(url, baud=baud, streaming=streaming, **QUICK) as lms:
            assert lms.baud == baud and emu.device.baud == baud
            assert lms.type_string == "LMS200;301063;V02.10"
            before = time.time()
            scans = [lms.read_scan() for _ in range(4)]
            assert before - 1.0 < scans[0].stamp and scans[-1].stamp <= time.time()
            for s in scans:
                assert_intact(s)
                assert s.range_max == pytest.approx(81.82)  # the env's "80m" mode
                assert s.angle_min == pytest.approx(-np.pi / 2)
            assert all(a.stamp < b.stamp for a, b in zip(scans, scans[1:], strict=False))
            assert emu.device.streaming is streaming
            assert lms.status().baud == baud
        # shutdown: back at 9600 and silent
        assert emu.device.baud == 9600 and not emu.device.streaming


def test_real_pacing_at_38400():
    """No time_scale: bytes leave at 38 400 Bd; scans arrive one per transmission."""
    with Emulator(counting_source()) as emu:
        url = emu.serve_pty()
        with LMS200(url, baud=38400, settle=0.05) as lms:
            scans = [lms.read_scan() for _ in range(3)]
        for s in scans:
            assert_intact(s)
        cm0 = [round(s.ranges[0] * 100) for s in scans]
        assert cm0 == sorted(cm0) and len(set(cm0)) == 3  # newest scans, in order


def test_tcp_link_and_variants_units():
    with Emulator(counting_source(), config=FAST) as emu:
        url = emu.serve_tcp()
        assert url.startswith("socket://127.0.0.1:")
        with LMS200(url, baud=38400, angle=100, resolution=50, units="cm", **QUICK) as lms:
            s = lms.read_scan()
            assert s.n_beams == 201 and s.angle_min == pytest.approx(-np.radians(50))
            assert s.range_max == pytest.approx(81.82)
            cm = np.rint(s.ranges * 100).astype(int)
            np.testing.assert_array_equal(np.diff(cm), STEP_CM)
            assert emu.device.configuration.units == "cm"


def test_configuration_eeprom_written_only_when_needed():
    with Emulator(counting_source(), config=FAST) as emu:
        url = emu.serve_pty()
        with LMS200(url, units="cm", measuring_mode=0x00, **QUICK) as lms:
            assert lms.stats.eeprom_writes == 2  # variant 180/0.5 -> 180/1, then units
        writes = emu.stats.eeprom_writes
        assert writes == 2
        with LMS200(url, units="cm", measuring_mode=0x00, **QUICK) as lms:
            lms.read_scan()
            assert lms.stats.eeprom_writes == 0
        assert emu.stats.eeprom_writes == writes
        assert emu.stats.commands.get(0x77) == 1


def test_simulated_world_ranges_come_back_quantized():
    world = world_source("straight", Pose2D(1.5, 0.2, 0.0))
    for units in ("mm", "cm"):
        with Emulator(world, config=FAST) as emu:
            url = emu.serve_pty()
            with LMS200(url, units=units, measuring_mode=0x00, **QUICK) as lms:
                scan = lms.read_scan()
        true = world(p.Variant(180, 100).angles, 0.0)
        want = p.values_to_metres(p.metres_to_values(true, units), units)
        np.testing.assert_array_equal(scan.ranges, want)
        unit = 0.001 if units == "mm" else 0.01
        hit = np.isfinite(want)
        assert np.all(np.abs(scan.ranges[hit] - true[hit]) <= unit / 2 + 1e-12)
        if units == "mm":
            assert np.isposinf(scan.ranges[90])  # 28 m down the corridor: beyond 8.18 m


FAULTS = {
    "bit_errors": Faults(bit_error_rate=2e-4),
    "dropped_bytes": Faults(drop_rate=2e-4),
    "cut_telegrams": Faults(cut_rate=0.3),
    "power_up_message": Faults(power_up=True, power_up_delay=0.02),
    "reset_mid_stream": Faults(reset_after_scans=3),
    "streaming_at_other_baud": Faults(streaming_baud=500000),
    "link_goes_away": Faults(link_drop_after_scans=3, link_down_s=0.6),
}


@pytest.mark.parametrize("name", sorted(FAULTS))
@pytest.mark.parametrize("line", ["pty", "tcp"])
def test_faults_never_give_a_corrupted_scan_and_recover(name, line):
    faults = FAULTS[name]
    with Emulator(counting_source(), faults=faults, config=FAST,
                  rng=np.random.default_rng(1)) as emu:
        url = emu.serve_pty() if line == "pty" else emu.serve_tcp()
        with LMS200(url, baud=38400, scan_timeout=0.25, **QUICK) as lms:
            scans = [lms.read_scan() for _ in range(12)]
            for s in scans:
                assert_intact(s)
            st, es = lms.stats, emu.stats
            if name == "bit_errors":
                assert es.bits_flipped > 0
            elif name == "dropped_bytes":
                assert es.bytes_dropped > 0
            elif name == "cut_telegrams":
                assert es.scans_cut > 0 and st.crc_errors > 0
            elif name == "reset_mid_stream":
                assert es.resets == 1 and st.restarts >= 1
            elif name == "streaming_at_other_baud":
                if line == "pty":
                    assert es.garbled_bytes > 0  # probes at 9600 heard a 500 kBd stream
            elif name == "link_goes_away":
                assert es.link_drops == 1 and st.restarts >= 1
                if line == "tcp":
                    assert st.reconnects >= 1
            assert st.scans == 12 and st.scans + st.skipped_scans <= es.scans_sent


def test_wrong_device_type():
    cfg = DeviceConfig(type_string="PLS101;000000;V01.00 ")
    with Emulator(counting_source(), device=cfg, config=FAST) as emu:
        with pytest.raises(WrongDeviceError, match="PLS101"):
            LMS200(emu.serve_pty(), **QUICK)


def test_no_answer_at_any_baud():
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        with pytest.raises(NoAnswerError, match="at any baud"):
            LMS200(os.ttyname(slave), **QUICK)
    finally:
        os.close(master)
        os.close(slave)


def test_port_busy():
    with Emulator(counting_source(), config=FAST) as emu:
        url = emu.serve_pty()
        with LMS200(url, **QUICK):
            with pytest.raises(PortBusyError, match="busy"):
                LMS200(url, **QUICK)


def test_bad_options_are_named():
    with pytest.raises(ValueError, match="baud"):
        LMS200("/dev/null", baud=115200)
    with pytest.raises(ValueError, match="not an LMS 200 variant"):
        LMS200("/dev/null", angle=180, resolution=25)
    with pytest.raises(ValueError, match="no field"):
        LMS200("/dev/null", speed=3)
    with pytest.raises(ValueError, match="inter_byte_timeout"):
        LMS200("/dev/null", inter_byte_timeout=0.005)


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # inside pyserial's rfc2217 client
def test_rfc2217_server_with_baud_tracking():
    """rfc2217:// carries the host's baud to the emulator's pty: a unit left streaming at
    38 400 is found, stopped and moved to 19 200 as on a real line."""
    with Emulator(counting_source(), faults=Faults(streaming_baud=38400),
                  config=EmulatorConfig(time_scale=5.0)) as emu:
        url = emu.serve_rfc2217()
        assert url.startswith("rfc2217://127.0.0.1:")
        with LMS200(url, baud=19200, **QUICK) as lms:
            for _ in range(3):
                assert_intact(lms.read_scan())
            assert emu.device.baud == 19200
        assert emu.stats.garbled_bytes > 0  # the 9600 probe heard the 38 400 stream as noise
        assert emu.device.baud == 9600


def test_naks_are_retried_and_reported():
    with Emulator(counting_source(), faults=Faults(nak_rate=0.3), config=FAST,
                  rng=np.random.default_rng(3)) as emu:
        url = emu.serve_pty()
        with LMS200(url, streaming=False, **QUICK) as lms:
            for _ in range(10):
                assert_intact(lms.read_scan())
            assert 0 < lms.stats.naks <= emu.stats.naks
            emu.device.faults = Faults(nak_rate=1.0)  # now every command meets noise
            with pytest.raises(NakError, match="NAK to all 3 tries of command 31h"):
                lms.status()
            emu.device.faults = Faults()
    with Emulator(counting_source(), faults=Faults(nak_rate=1.0), config=FAST) as emu:
        with pytest.raises(NoAnswerError, match="at any baud"):
            LMS200(emu.serve_pty(), **QUICK)  # NAK at every rate: nobody to talk to


def test_power_up_message_is_skipped_while_running():
    with Emulator(counting_source(), faults=Faults(power_up=True, power_up_delay=40.0),
                  config=FAST) as emu:
        with LMS200(emu.serve_pty(), baud=9600, streaming=False, **QUICK) as lms:
            for _ in range(1000):
                assert_intact(lms.read_scan())
                if lms.stats.power_up_messages:
                    break
            assert lms.stats.power_up_messages == 1


def test_log_replay_through_the_device(tmp_path):
    from hardware.lms200.emulator import log_source
    from hardware.logs import CarmenWriter

    rng = np.random.default_rng(5)
    rows = np.round(rng.uniform(0.5, 7.5, (4, 180)), 2)  # whole cm: the default units keep them
    path = tmp_path / "in.clf"
    with CarmenWriter(path) as w:
        for k, r in enumerate(rows):
            w.write_ranges(r, Pose2D(), 100.0 + k)
    with Emulator(log_source(path, loop=False), config=FAST) as emu:
        with LMS200(emu.serve_pty(), streaming=False, **QUICK) as lms:
            scans = [lms.read_scan() for _ in range(4)]
    got = np.array([s.ranges[:180] for s in scans])
    assert np.all(np.isnan([s.ranges[180] for s in scans]))  # +90 deg: not in the log
    # the poll order is the log order; the start-up's probes took no scans
    np.testing.assert_allclose(got, rows, atol=1e-9)
