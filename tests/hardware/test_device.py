"""The emulated unit's state machine, byte for byte, without a line or a clock."""

from __future__ import annotations

import numpy as np
import pytest

from hardware.lms200 import protocol as p
from hardware.lms200.device import Device, DeviceConfig, Faults


def flat(angles, t):
    return np.full(angles.shape, 1.0)


def exchange(device, frame, now, until=None):
    """Send ``frame`` at ``now``; return the events the unit sent by ``until``."""
    device.receive(frame, now)
    parser = p.TelegramParser()
    return parser.feed(device.transmit(now + 0.5 if until is None else until))


def test_ack_then_reply_byte_exact():
    d = Device(flat)
    d.receive(p.command(0x32), 0.0)
    assert d.transmit(1.0) == bytes([p.ACK]) + bytes.fromhex("02 80 02 00 B2 10 3F 13")
    d.receive(p.command(0x3B, p.Variant(180, 100).encode()), 1.0)
    assert d.transmit(2.0) == b"\x06" + bytes.fromhex("02 80 07 00 BB 01 B4 00 64 00 10 5B 30")
    d.receive(p.command(0x3B, bytes.fromhex("B4 00 19 00")), 2.0)
    assert d.transmit(3.0) == b"\x06" + p.reply(0xBB, b"\x00" + p.Variant(180, 100).encode())


def test_bad_crc_gets_nak_only_and_wrong_address_silence():
    d = Device(flat)
    bad = bytearray(p.command(0x31))
    bad[-1] ^= 0xFF
    d.receive(bytes(bad), 0.0)
    assert d.transmit(1.0) == bytes([p.NAK]) and d.stats.naks == 1
    d.receive(p.command(0x31, address=0x05), 1.0)
    assert d.transmit(2.0) == b""


def test_unknown_forbidden_and_password():
    d = Device(flat)
    assert exchange(d, p.command(0x66, b"\x01"), 0.0)[1].code == 0x92  # never emulated: 92h
    cfg = p.Configuration.factory().with_values(units="cm").data
    assert exchange(d, p.command(0x77, cfg), 1.0)[1].encode() == bytes.fromhex("02 80 02 00 92 10 7F 33")
    wrong = exchange(d, p.command(0x20, b"\x00SICK_LMX"), 2.0)[1]
    assert wrong.encode() == bytes.fromhex("02 80 03 00 A0 01 10 14 0B")
    assert exchange(d, p.command(0x20, b"\x00" + p.PASSWORD), 3.0)[1].data == b"\x00"
    ok, stored = p.decode_configuration_reply(exchange(d, p.command(0x77, cfg), 4.0)[1])
    assert ok and stored.units == "cm" and d.stats.eeprom_writes == 1
    rejected = bytearray(cfg)
    rejected[6] = 0x02  # reserved units
    ok, kept = p.decode_configuration_reply(exchange(d, p.command(0x77, bytes(rejected)), 5.0)[1])
    assert not ok and kept.units == "cm"


def test_baud_change_after_the_reply_at_the_old_rate():
    d = Device(flat)
    d.receive(p.command(0x20, b"\x40"), 0.0)
    out = d.transmit(0.1)
    assert out == b"\x06" + bytes.fromhex("02 80 03 00 A0 00 10 16 0A") and d.baud == 38400
    d.receive(p.command(0x31), 0.2, host_baud=9600)  # host still at 9600: not heard
    assert d.transmit(0.5, host_baud=9600) == b""
    d.receive(p.command(0x31), 0.6, host_baud=38400)
    assert p.decode_status(p.TelegramParser().feed(d.transmit(1.0))[1]).baud == 38400


def test_streaming_pacing_at_each_baud():
    """Mode 24h: one 372-byte B0h per transmission, started at scan completions."""
    for baud in p.BAUD_CODES:
        d = Device(flat)
        d.baud = baud
        d.variant = p.Variant(180, 100)
        d.receive(p.command(0x20, b"\x24"), 0.0)
        out = d.transmit(2.0)
        events = [e for e in p.TelegramParser().feed(out) if isinstance(e, p.Telegram)]
        scans = [e for e in events if e.code == 0xB0]
        per_scan = 372 * 10 / baud
        period = p.REVOLUTION_S
        expected = int(2.0 / (np.ceil(per_scan / period) * period))
        assert abs(len(scans) - expected) <= 1, (baud, len(scans), expected)
        assert all(len(e.encode()) == 372 for e in scans)


def test_command_cuts_the_scan_in_flight_and_stop_stream():
    d = Device(flat)
    d.variant = p.Variant(180, 100)
    d.receive(p.command(0x20, b"\x24"), 0.0)
    first = d.transmit(0.1)  # ACK, A0 and part of the first B0h
    d.receive(p.command(0x20, b"\x25"), 0.1)
    rest = d.transmit(2.0)
    parser = p.TelegramParser()
    events = parser.feed(first + rest) + parser.timeout()  # the cut B0h's window hid the A0h
    codes = [e.code for e in events if isinstance(e, p.Telegram)]
    assert codes == [0xA0, 0xA0] and parser.timeouts >= 1
    assert not d.streaming and d.transmit(4.0) == b""


def test_reset_sends_91_then_90_and_restores_power_on_state():
    d = Device(flat, DeviceConfig(reset_delay=0.3))
    d.baud = 38400
    d.receive(p.command(0x10), 0.0)
    out = d.transmit(0.1)
    assert out == b"\x06" + bytes.fromhex("02 80 02 00 91 10 79 30") and d.baud == 9600
    later = p.TelegramParser().feed(d.transmit(1.0))
    assert later[0].code == 0x90 and later[0].data == b"LMS200;301063;V02.10 "
    assert d.variant == p.Variant(180, 50) and d.mode == 0x25


def test_indices_units_and_fault_validation():
    cfg = p.Configuration.factory()
    d = Device(flat, DeviceConfig(configuration=p.Configuration(
        cfg.data[:4] + b"\x02" + cfg.data[5:])))
    rec = p.decode_measured_values(exchange(d, p.command(0x30, b"\x01"), 0.0, 2.0)[1])
    assert rec.scan_index is not None and len(rec.values) == 361
    with pytest.raises(ValueError, match="bit_error_rate"):
        Faults(bit_error_rate=2.0)
    with pytest.raises(ValueError, match="streaming_baud"):
        Faults(streaming_baud=1234)
    with pytest.raises(ValueError, match="callable"):
        Device("not a source")
