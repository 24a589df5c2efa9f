"""Protocol tests: every vector of lms200-protocol.md 3.3 and both Appendix A frames,
the decoders, and the incremental parser (including a hypothesis fuzz)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hardware.lms200 import protocol as p

DATA = Path(__file__).parent / "data"


def hexbytes(text: str) -> bytes:
    return bytes.fromhex(text)


def frame_file(name: str) -> bytes:
    lines = (DATA / name).read_text().splitlines()
    return bytes.fromhex(" ".join(line for line in lines if not line.startswith("#")))


# Host -> LMS vectors of section 3.3: (command code, data, full telegram)
HOST_VECTORS = [
    (0x31, "", "02 00 01 00 31 15 12"),
    (0x20, "40", "02 00 02 00 20 40 50 08"),
    (0x20, "41", "02 00 02 00 20 41 51 08"),
    (0x20, "42", "02 00 02 00 20 42 52 08"),
    (0x20, "48", "02 00 02 00 20 48 58 08"),
    (0x20, "24", "02 00 02 00 20 24 34 08"),
    (0x20, "25", "02 00 02 00 20 25 35 08"),
    (0x20, "00 53 49 43 4B 5F 4C 4D 53", "02 00 0A 00 20 00 53 49 43 4B 5F 4C 4D 53 BE C5"),
    (0x30, "01", "02 00 02 00 30 01 31 18"),
    (0x3A, "", "02 00 01 00 3A 1E 12"),
    (0x32, "", "02 00 01 00 32 16 12"),
    (0x74, "", "02 00 01 00 74 50 12"),
    (0x10, "", "02 00 01 00 10 34 12"),
    (0x3B, "B4 00 64 00", "02 00 05 00 3B B4 00 64 00 97 49"),
    (0x3B, "B4 00 32 00", "02 00 05 00 3B B4 00 32 00 3B 1F"),
    (0x3B, "64 00 64 00", "02 00 05 00 3B 64 00 64 00 1D 0F"),
    (0x3B, "64 00 32 00", "02 00 05 00 3B 64 00 32 00 B1 59"),
    (0x3B, "64 00 19 00", "02 00 05 00 3B 64 00 19 00 E7 72"),
    (0x36, "02", "02 00 02 00 36 02 3E 1E"),
    (0x77, "00 00 70 00 00 00 01 00 00 02 02" + " 00" * 21 + " 02 00",
     "02 00 23 00 77 00 00 70 00 00 00 01 00 00 02 02 00 00 00 00 00 00 00 00 00 00 00 00 00 00 "
     "00 00 00 00 00 00 00 02 00 11 88"),
    (0x77, "00 00 00 00 00 00 01 00 00 02 02" + " 00" * 21,
     "02 00 21 00 77 00 00 00 00 00 00 01 00 00 02 02 00 00 00 00 00 00 00 00 00 00 00 00 00 00 "
     "00 00 00 00 00 00 00 FC 7E"),
]

# LMS -> host telegrams of section 3.3 (captured and derived)
DEVICE_VECTORS = {
    "A0 ok": "02 80 03 00 A0 00 10 16 0A",
    "BA real": "02 80 17 00 BA 4C 4D 53 32 30 30 3B 53 31 38 30 36 33 3B 56 30 32 2E 31 39 20 10 85 6A",
    "BA sick": "02 80 17 00 BA 4C 4D 53 32 30 30 3B 33 30 31 30 36 33 3B 56 30 32 2E 31 30 20 10 22 61",
    "BB 180/0.5": "02 80 07 00 BB 01 B4 00 32 00 10 03 9D",
    "F4": "02 80 24 00 F4 00 00 70 00 00 04 01 00 00 02 02 00 00 00 00 00 00 00 00 00 00 00 00 00 "
          "00 00 00 00 00 00 00 00 02 00 10 36 FE",
    "F7": "02 80 25 00 F7 01 00 00 70 00 00 04 01 00 00 02 02 00 00 00 00 00 00 00 00 00 00 00 00 "
          "00 00 00 00 00 00 00 00 00 02 00 10 CF 7F",
    "B2 errors": "02 80 18 00 B2 84 16 84 31 84 31 84 31 84 31 84 31 84 31 84 31 84 31 84 16 01 31 11 "
                 "62 1F",
    "91": "02 80 02 00 91 10 79 30",
    "92": "02 80 02 00 92 10 7F 33",
    "B2 none": "02 80 02 00 B2 10 3F 13",
    "BB 180/1": "02 80 07 00 BB 01 B4 00 64 00 10 5B 30",
    "BB rejected": "02 80 07 00 BB 00 B4 00 32 00 10 23 8D",
    "A0 bad password": "02 80 03 00 A0 01 10 14 0B",
    "B0 1000mm": "02 80 6E 01 B0 B5 40" + " E8 03" * 181 + " 10 95 6D",
    "B0 10i mm": "02 80 6E 01 B0 B5 40" + "".join(f" {v & 0xFF:02X} {v >> 8:02X}" for v in range(0, 1810, 10))
                 + " 10 83 05",
    "B0 1FFF cm": "02 80 6E 01 B0 B5 00" + " FF 1F" * 181 + " 10 8C 7E",
}


def test_crc_known_value_and_not_a_catalogued_crc():
    assert p.crc16(hexbytes("02 00 01 00 31")) == 0x1215
    assert p.crc16(b"") == 0


@pytest.mark.parametrize(("code", "data", "telegram"), HOST_VECTORS)
def test_host_vectors_encode_and_decode(code, data, telegram):
    frame = hexbytes(telegram)
    assert p.command(code, hexbytes(data)) == frame
    t = p.decode(frame)
    assert (t.address, t.code, t.data, t.status) == (0x00, code, hexbytes(data), None)


@pytest.mark.parametrize("name", sorted(DEVICE_VECTORS))
def test_device_vectors_round_trip(name):
    frame = hexbytes(DEVICE_VECTORS[name])
    t = p.decode(frame)
    assert t.address == 0x80 and t.status in (0x10, 0x11)
    assert t.encode() == frame
    assert p.TelegramParser().feed(frame) == [t]


def test_device_vector_contents():
    d = {k: p.decode(hexbytes(v)) for k, v in DEVICE_VECTORS.items()}
    assert p.decode_mode_reply(d["A0 ok"]) == 0
    assert p.decode_mode_reply(d["A0 bad password"]) == 1
    assert p.decode_type(d["BA real"]) == "LMS200;S18063;V02.19"
    assert p.decode_type(d["BA sick"]) == "LMS200;301063;V02.10"
    assert p.decode_variant_reply(d["BB 180/0.5"]) == (True, p.Variant(180, 50))
    assert p.decode_variant_reply(d["BB 180/1"]) == (True, p.Variant(180, 100))
    assert p.decode_variant_reply(d["BB rejected"]) == (False, p.Variant(180, 50))
    cfg = p.decode_configuration(d["F4"])
    assert (cfg.units, cfg.measuring_mode, cfg.send_indices) == ("mm", 0x04, False)
    ok, stored = p.decode_configuration_reply(d["F7"])
    assert ok and stored == cfg
    assert p.decode_error_list(d["B2 none"]) == []
    errors = p.decode_error_list(d["B2 errors"])
    assert errors[0] == (0x84, 0x16) and errors[-1] == (0x01, 0x31) and len(errors) == 11
    assert (d["91"].code, d["92"].code, d["91"].data) == (0x91, 0x92, b"")
    assert d["B2 errors"].status == 0x11


def test_b0_vectors_decode_to_values_and_metres():
    d = {k: p.decode(hexbytes(v)) for k, v in DEVICE_VECTORS.items() if k.startswith("B0")}
    flat = p.decode_measured_values(d["B0 1000mm"])
    assert flat.units == "mm" and not flat.partial and flat.scan_index is None
    np.testing.assert_array_equal(flat.metres(), np.full(181, 1.0))
    ramp = p.decode_measured_values(d["B0 10i mm"])
    np.testing.assert_allclose(ramp.metres(), 0.01 * np.arange(181))
    none = p.decode_measured_values(d["B0 1FFF cm"])
    assert none.units == "cm" and none.count_word == 0x00B5
    assert np.all(np.isposinf(none.metres()))
    for t in d.values():
        assert p.decode_measured_values(t).encode() == t.encode()


def test_metres_to_values_reproduces_the_vectors():
    assert p.MeasuredValues(p.metres_to_values(np.full(181, 1.0), "mm"), "mm").encode() == \
        hexbytes(DEVICE_VECTORS["B0 1000mm"])
    assert p.MeasuredValues(p.metres_to_values(np.full(181, np.inf), "cm"), "cm").encode() == \
        hexbytes(DEVICE_VECTORS["B0 1FFF cm"])


def test_appendix_status_frame():
    frame = frame_file("appendix_b1_status.hex")
    assert len(frame) == 160
    s = p.decode_status(p.decode(frame))
    assert s.software_version == "V02.19" and s.boot_version == "V02.02"
    assert (s.operating_mode, s.device_status, s.measuring_mode) == (0x25, 0, 0x04)
    assert s.variant == p.Variant(180, 50)
    assert (s.baud, s.permanent_baud, s.address, s.units, s.laser_on) == (38400, False, 0, "mm", True)
    assert s.ident == "05270497" and s.status_byte == 0x10


def test_appendix_scan_frame():
    frame = frame_file("appendix_b0_scan.hex")
    assert len(frame) == 732
    record = p.decode_measured_values(p.decode(frame))
    assert record.count_word == 0x4169 and record.units == "mm" and len(record.values) == 361
    r = record.metres(measuring_mode=0x04)
    assert r[0] == pytest.approx(0.211)  # D3 00
    weak = np.flatnonzero(record.values & 0x3FFF == 0x3FFB)
    assert weak.size >= 1 and np.all(np.isnan(r[weak]))
    assert r[-1] == pytest.approx(0x06F8 / 1000)
    ok = ~np.isnan(r)
    assert np.all((r[ok] > 0) & (r[ok] < 16.4))
    # read with 13 bits (mode 00h) the same words would be wrong: 16 m mode matters
    assert not np.array_equal(np.nan_to_num(record.metres(0x00)), np.nan_to_num(r))


def test_special_values_by_mode():
    for mode, bits in ((0x00, 13), (0x03, 14), (0x06, 15)):
        ones = (1 << bits) - 1
        words = [ones, ones - 1, ones - 2, ones - 4, ones - 5, ones - 8, ones - 9, 1234]
        r = p.values_to_metres(words, "mm", mode)
        assert np.isposinf(r[0]) and np.isposinf(r[5])
        assert np.all(np.isnan(r[1:5]))
        assert r[6] == pytest.approx((ones - 9) / 1000) and r[7] == pytest.approx(1.234)
        flagged = p.values_to_metres([1234 | (1 << bits)], "mm", mode)  # a flag bit above
        assert flagged[0] == pytest.approx(1.234)
    beyond = p.metres_to_values([100.0, np.nan, -1.0, 8.182], "mm", 0)
    assert list(beyond) == [0x1FF7, 0x1FFB, 0, 8182]
    with pytest.raises(ValueError, match="measuring mode 3fh|measuring mode 0x3f"):
        p.values_to_metres([1], "mm", 0x3F)


def test_partial_scan_bits_and_indices():
    rec = p.MeasuredValues(np.arange(180, dtype=np.uint16), "cm", partial=True, partial_offset=3,
                           scan_index=7, telegram_index=9)
    assert rec.count_word == 0x3800 | 180
    back = p.decode_measured_values(p.decode(rec.encode()))
    assert (back.partial, back.partial_offset, back.scan_index, back.telegram_index) == (True, 3, 7, 9)
    np.testing.assert_array_equal(back.values, rec.values)


def test_decoders_reject_wrong_replies():
    a0 = p.decode(hexbytes(DEVICE_VECTORS["A0 ok"]))
    with pytest.raises(p.ProtocolError, match="expected reply B1h"):
        p.decode_status(a0)
    bad_count = p.Telegram(0x80, 0xB0, bytes([0xB5, 0x40]) + bytes(10), 0x10)
    with pytest.raises(p.ProtocolError, match="181 values"):
        p.decode_measured_values(bad_count)
    with pytest.raises(p.ProtocolError, match="CRC mismatch"):
        p.decode(hexbytes("02 80 03 00 A0 00 10 16 0B"))
    with pytest.raises(ValueError, match="not an LMS 200 variant"):
        p.Variant(180, 25)
    with pytest.raises(ValueError, match="baud must be one of"):
        p.baud_word(115200)


def test_baud_words():
    assert {b: p.baud_word(b) for b in p.BAUD_CODES} == {
        9600: 0x8067, 19200: 0x8033, 38400: 0x8019, 500000: 0x8001}
    assert all(p.baud_from_word(p.baud_word(b)) == b for b in p.BAUD_CODES)


# -- parser ------------------------------------------------------------------------------


def test_parser_finds_reply_hidden_in_a_cut_scan():
    """The captured failure of section 9.3: a B0h cut short by ACK + BAh."""
    scan = hexbytes(DEVICE_VECTORS["B0 10i mm"])
    ba = hexbytes(DEVICE_VECTORS["BA real"])
    stream = scan[:9] + bytes([p.ACK]) + ba + scan
    parser = p.TelegramParser()
    events = []
    for i in range(0, len(stream), 5):
        events += parser.feed(stream[i : i + 5])
    telegrams = [e for e in events if isinstance(e, p.Telegram)]
    assert [t.code for t in telegrams] == [0xBA, 0xB0]
    assert telegrams[0].encode() == ba and telegrams[1].encode() == scan
    assert parser.crc_errors >= 1


def test_parser_ignores_ack_nak_bytes_inside_a_rejected_window():
    """Value bytes 06h/15h of a cut scan are data: they must not read as ACK/NAK."""
    scan = p.MeasuredValues(np.full(181, 0x1515, dtype=np.uint16), "mm").encode()
    reply = hexbytes(DEVICE_VECTORS["A0 ok"])
    parser = p.TelegramParser()
    events = parser.feed(scan[:200] + bytes([p.ACK]) + reply) + parser.timeout()
    assert events == [p.decode(reply)]
    fresh = parser.feed(b"\x15")
    assert fresh == [p.Nak()]  # a NAK on a clean line still counts


def test_parser_hostile_length_is_bounded_and_times_out():
    parser = p.TelegramParser()
    reply = hexbytes(DEVICE_VECTORS["A0 ok"])
    assert parser.feed(b"\x02\x80\xff\xff" + reply) == [p.decode(reply)]  # L > 806: not a frame
    assert parser.feed(b"\x02\x80\x20\x03") == [] and parser.pending == 4  # L = 800: waits
    assert parser.feed(reply) == []
    assert parser.timeout() == [p.decode(reply)] and parser.pending == 0
    assert parser.timeouts == 1


def test_parser_acks_naks_and_foreign_addresses():
    reply = hexbytes(DEVICE_VECTORS["91"])
    events = p.TelegramParser().feed(b"\x06\x15\x55" + hexbytes("02 00 01 00 31 15 12") + reply)
    assert events[:2] == [p.Ack(), p.Nak()]
    assert events[-1] == p.decode(reply)
    with pytest.raises(TypeError):
        p.TelegramParser().feed("text")


telegram_st = st.builds(
    lambda code, data, status: p.reply(code, data, status),
    st.integers(0x80, 0xFF), st.binary(max_size=60), st.integers(0, 255))


@given(st.lists(st.tuples(st.binary(max_size=40), telegram_st), max_size=6),
       st.binary(max_size=40), st.integers(1, 50))
def test_fuzz_intact_telegrams_survive_garbage(parts, tail, chunk):
    """Random garbage (02 80 headers included) between intact telegrams, fed in chunks:
    every intact telegram comes out, in order, and nothing raises or hangs."""
    stream = b"".join(g + t for g, t in parts) + tail
    parser = p.TelegramParser()
    events = []
    for i in range(0, len(stream), chunk):
        events += parser.feed(stream[i : i + chunk])
    events += parser.timeout()
    got = iter(e.encode() for e in events if isinstance(e, p.Telegram))
    assert all(any(g == t for g in got) for _, t in parts)  # a subsequence, in order
    assert parser.pending == 0


@given(st.lists(telegram_st, min_size=1, max_size=5), st.data())
def test_fuzz_mutated_streams(telegrams, data):
    """Flip, drop or insert bytes in a stream of telegrams: whatever comes out is
    CRC-valid, and every telegram the mutations did not touch is recovered."""
    frames = list(telegrams)
    touched = data.draw(st.sets(st.integers(0, len(frames) - 1)))
    mutated = []
    for i, f in enumerate(frames):
        b = bytearray(f)
        if i in touched:
            pos = data.draw(st.integers(0, len(b) - 1))
            kind = data.draw(st.sampled_from(["flip", "drop", "insert", "cut"]))
            if kind == "flip":
                b[pos] ^= 1 << data.draw(st.integers(0, 7))
            elif kind == "drop":
                del b[pos]
            elif kind == "insert":
                b.insert(pos, data.draw(st.integers(0, 255)))
            else:
                del b[pos:]
        mutated.append(bytes(b))
    parser = p.TelegramParser()
    events = parser.feed(b"".join(mutated)) + parser.timeout()
    out = [e.encode() for e in events if isinstance(e, p.Telegram)]
    for frame in out:
        assert p.crc16(frame[:-2]) == frame[-2] | frame[-1] << 8
    it = iter(out)
    assert all(any(o == f for o in it) for i, f in enumerate(frames) if i not in touched)


def test_configuration_edit_keeps_unknown_bytes():
    cfg = p.decode_configuration(p.decode(hexbytes(DEVICE_VECTORS["F4"])))
    edited = cfg.with_values(units="cm", measuring_mode=0x00)
    assert edited.units == "cm" and edited.measuring_mode == 0
    changed = [i for i in range(p.CONFIG_SIZE) if edited.data[i] != cfg.data[i]]
    assert changed == [5, 6]
    assert cfg.with_values(units="mm") == cfg
    with pytest.raises(ValueError, match="34 bytes"):
        p.Configuration(b"\x00" * 32)
    assert math.isclose(p.max_range("cm", 0), 81.82)
