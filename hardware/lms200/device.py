"""The emulated LMS 200's state machine (protocol doc section 10), free of I/O and clocks.

``Device.receive(data, now)`` takes host bytes at device time ``now`` [s];
``Device.transmit(now)`` returns the bytes the sensor has put on the line by then, paced
at its current baud (10 bit-times per byte). `hardware.lms200.emulator` wires it to a
pseudo-terminal or a TCP socket and a wall clock.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from corridor_env.config import require_in, require_non_negative, require_positive, require_range
from hardware.lms200 import protocol as p

__all__ = ["ScanFunction", "DeviceConfig", "Faults", "DeviceStats", "Device"]

#: ``source(angles, t)`` -> ranges [m] (REP-117) for beam ``angles`` [rad] at device time ``t`` [s]
ScanFunction = Callable[[NDArray[np.float64], float], NDArray[np.float64]]

# The captured B1h reply (protocol doc Appendix A): the template the status reply patches.
_STATUS_TEMPLATE = bytes.fromhex(
    "5630322E3139202500303532373034393700920100001A010000DF0100009B02000077011101C101"
    "4601B00152026701EE01D801D80194028B0365016501B201B2019400010001000200000001000000"
    "0000A10025010C0B2601800A9903990399039903080400030002B400320002000000011980020000"
    "0101015630322E3032200B9E0700E3C41E0054A3070035CC1E0052068E065802"
)


@dataclass(frozen=True, slots=True)
class DeviceConfig:
    """What the emulated unit is and how fast it answers (device seconds).

    ``type_string`` is the 3Ah/90h text; ``power_on_baud`` the rate after power-up and
    reset; ``ack_delay`` [s] before the 06h; ``reply_delay`` [s] before a reply telegram
    (``mode_delay`` for 20h, ``config_delay`` for 77h); ``reset_delay`` [s] from 91h to
    90h; ``abort_on_command``: a valid host telegram cuts a B0h in flight (section 4).
    """

    type_string: str = "LMS200;301063;V02.10 "
    power_on_baud: int = 9600
    ack_delay: float = 0.002
    reply_delay: float = 0.005
    mode_delay: float = 0.010
    config_delay: float = 0.050
    reset_delay: float = 0.200
    abort_on_command: bool = True
    configuration: p.Configuration = field(default_factory=p.Configuration.factory)

    def __post_init__(self) -> None:
        require_in(self, "power_on_baud", tuple(p.BAUD_CODES))
        require_non_negative(self, "ack_delay", "reply_delay", "mode_delay", "config_delay",
                             "reset_delay")
        if not self.type_string.isascii() or not 1 <= len(self.type_string) <= 40:
            raise ValueError(f"DeviceConfig.type_string must be 1..40 ASCII characters, "
                             f"got {self.type_string!r}")


@dataclass(frozen=True, slots=True)
class Faults:
    """Line and device faults, each off by default.

    ``bit_error_rate``: chance per sent byte that one bit flips; ``drop_rate``: chance per
    sent byte that it is lost; ``cut_rate``: chance per B0h that it is cut short by an
    ACK + BAh (as in the captured logs); ``power_up``: greet with 90h at the power-on baud
    after ``power_up_delay`` [s]; ``reset_after_scans``: reset by itself once, after that
    many B0h; ``streaming_baud``: start as a unit left streaming (mode 24h) at that baud;
    ``link_drop_after_scans``: the link goes away once, after that many B0h, for
    ``link_down_s`` [s, wall clock] (a TCP link is closed; a pty goes deaf and mute);
    ``nak_rate``: chance per host telegram that noise on the host's line makes the unit
    see a bad CRC and answer NAK.
    """

    bit_error_rate: float = 0.0
    drop_rate: float = 0.0
    cut_rate: float = 0.0
    power_up: bool = False
    power_up_delay: float = 0.05
    reset_after_scans: int | None = None
    streaming_baud: int | None = None
    link_drop_after_scans: int | None = None
    link_down_s: float = 0.5
    nak_rate: float = 0.0

    def __post_init__(self) -> None:
        for name in ("bit_error_rate", "drop_rate", "cut_rate", "nak_rate"):
            require_range(self, name, 0.0, 1.0)
        require_non_negative(self, "power_up_delay")
        require_positive(self, "link_down_s")
        for name in ("reset_after_scans", "link_drop_after_scans"):
            value = getattr(self, name)
            if value is not None and (int(value) != value or value < 1):
                raise ValueError(f"Faults.{name} must be None or a positive integer, got {value!r}")
        if self.streaming_baud is not None:
            require_in(self, "streaming_baud", tuple(p.BAUD_CODES))


@dataclass(slots=True)
class DeviceStats:
    """What the emulated unit did (read by tests)."""

    scans_sent: int = 0
    scans_cut: int = 0
    bytes_sent: int = 0
    bytes_dropped: int = 0
    bits_flipped: int = 0
    naks: int = 0
    eeprom_writes: int = 0
    resets: int = 0
    link_drops: int = 0
    garbled_bytes: int = 0
    commands: dict[int, int] = field(default_factory=dict)


@dataclass(slots=True)
class _Segment:
    data: bytearray
    is_scan: bool = False
    on_done: Callable[[], None] | None = None
    sent: int = 0


class Device:
    """One emulated LMS 200. ``source`` gives the ranges; ``rng`` drives the faults."""

    def __init__(self, source: ScanFunction, config: DeviceConfig | None = None,
                 faults: Faults | None = None, rng: np.random.Generator | None = None) -> None:
        if not callable(source):
            raise ValueError(f"Device source must be callable(angles, t), got {type(source).__name__}")
        self.source = source
        self.config = config or DeviceConfig()
        self.faults = faults or Faults()
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.stats = DeviceStats()
        self._rx = bytearray()
        self._queue: deque[_Segment] = deque()
        self._timers: list[tuple[float, int, Callable[[], None]]] = []
        self._seq = itertools.count()
        self._tx_clock = 0.0
        self.link_down_request = False  # set when the link-drop fault fires; the server clears it
        self._handlers: dict[int, Callable[[bytes, float], tuple | None]] = {
            0x10: self._reset_command, 0x20: self._mode, 0x30: self._request_values,
            0x31: self._status, 0x32: self._errors, 0x3A: self._type, 0x3B: self._set_variant,
            0x74: self._get_config, 0x77: self._set_config}
        self._power_on(0.0)
        if self.faults.power_up:
            self._after(0.0, self.faults.power_up_delay, self._send_power_up)
        if self.faults.streaming_baud is not None:
            self.baud = self.faults.streaming_baud
            self._start_stream(0.0)

    # -- state ---------------------------------------------------------------------------
    def _power_on(self, now: float) -> None:
        self.baud = self.config.power_on_baud
        self.mode = 0x25
        self.variant = p.Variant(180, 50)
        self.configuration = self.config.configuration
        self.installation = False
        self.scan_index = 0
        self.telegram_index = 0
        self._stream_t0: float | None = None
        self._queue.clear()
        self._timers.clear()
        self._rx.clear()
        self._tx_clock = now

    @property
    def streaming(self) -> bool:
        """True in mode 24h (continuous output of all values)."""
        return self.mode == 0x24

    @property
    def scan_period(self) -> float:
        """Time between completed scans [s]: one mirror revolution per 1 deg step."""
        return p.REVOLUTION_S * self.variant.revolutions

    @property
    def byte_time(self) -> float:
        """Seconds per byte on the line at the current baud (8N1: 10 bit-times)."""
        return 10.0 / self.baud

    def _after(self, now: float, delay: float, action: Callable[[], None]) -> None:
        heapq.heappush(self._timers, (now + delay, next(self._seq), action))

    def _send(self, frame: bytes, is_scan: bool = False,
              on_done: Callable[[], None] | None = None) -> None:
        self._queue.append(_Segment(bytearray(frame), is_scan, on_done))

    # -- receive path --------------------------------------------------------------------
    def drop_partial(self) -> None:
        """The host paused mid-telegram longer than the 6 ms allowance: drop it."""
        self._rx.clear()

    def receive(self, data: bytes, now: float, host_baud: int | None = None) -> None:
        """Host bytes arriving at device time ``now``; ``host_baud`` (None = matching)
        other than the device's means the UART sees only framing errors."""
        if host_baud is not None and host_baud != self.baud:
            self._rx.clear()
            return
        self._rx += data
        rx = self._rx
        while rx:
            start = rx.find(p.STX)
            if start < 0:
                rx.clear()
                return
            del rx[:start]
            if len(rx) < 4:
                return
            length = rx[2] | rx[3] << 8
            if not 1 <= length <= p.MAX_LENGTH:
                del rx[0]
                continue
            if len(rx) < length + 6:
                return
            frame = bytes(rx[: length + 6])
            del rx[: length + 6]
            address = frame[1]
            if address != p.HOST_ADDRESS:
                continue  # another unit's telegram: silence
            noisy = bool(self.faults.nak_rate) and self.rng.random() < self.faults.nak_rate
            if noisy or p.crc16(frame[:-2]) != (frame[-2] | frame[-1] << 8):
                self.stats.naks += 1
                self._after(now, self.config.ack_delay, lambda: self._send(bytes([p.NAK])))
                continue
            self._command(frame[4], frame[5:-2], now)

    def _command(self, code: int, data: bytes, now: float) -> None:
        self.stats.commands[code] = self.stats.commands.get(code, 0) + 1
        if self.config.abort_on_command and self._queue and self._queue[0].is_scan:
            head = self._queue[0]
            if head.sent:
                del head.data[head.sent :]  # the rest of the B0h is never sent
        self._after(now, self.config.ack_delay, lambda: self._send(bytes([p.ACK])))
        handler = self._handlers.get(code)
        result = handler(data, now) if handler else None
        if result is None:
            result = (0x92, b"", self.config.reply_delay, None)
        reply_code, reply_data, delay, on_done = result
        frame = p.reply(reply_code, reply_data)
        self._after(now, max(delay, self.config.ack_delay),
                    lambda: self._send(frame, on_done=on_done))

    def _ok(self, code: int, data: bytes, delay: float | None = None,
            on_done: Callable[[], None] | None = None) -> tuple:
        return code, data, self.config.reply_delay if delay is None else delay, on_done

    def _reset_command(self, data: bytes, now: float) -> tuple | None:
        if data:
            return None
        return 0x91, b"", 0.010, lambda: self._reset(self._tx_clock)

    def _reset(self, now: float) -> None:
        self.stats.resets += 1
        self._power_on(now)
        self._after(now, self.config.reset_delay, self._send_power_up)

    def _send_power_up(self) -> None:
        self._send(p.reply(0x90, self.config.type_string.encode("ascii")))

    def _mode(self, data: bytes, now: float) -> tuple | None:
        if not data:
            return None
        sub, params = data[0], data[1:]
        delay = self.config.mode_delay
        if sub in (0x00, 0x30):
            if len(params) != 8:
                return None
            if params != p.PASSWORD:
                return self._ok(0xA0, b"\x01", delay)
            self.installation = self.installation or sub == 0x00
            return self._ok(0xA0, b"\x00", delay)
        if params:
            return None
        if sub in p.BAUD_RATES:
            baud = p.BAUD_RATES[sub]
            return self._ok(0xA0, b"\x00", delay, lambda: setattr(self, "baud", baud))
        if sub == 0x24:
            return self._ok(0xA0, b"\x00", delay, lambda: self._start_stream(self._tx_clock))
        if sub == 0x25:
            self.mode = 0x25
            self.installation = False
            self._queue = deque(s for s in self._queue if not s.is_scan or s.sent)
            return self._ok(0xA0, b"\x00", delay)
        return None  # other monitoring modes are not emulated: "incorrect command"

    def _start_stream(self, now: float) -> None:
        self.mode = 0x24
        self.installation = False
        self._stream_t0 = now

    def _request_values(self, data: bytes, now: float) -> tuple | None:
        if data != b"\x01":
            return None
        return self._ok(0xB0, self._scan_record(now)[5:-3])

    def _status(self, data: bytes, now: float) -> tuple | None:
        if data:
            return None
        d = bytearray(_STATUS_TEMPLATE)

        def put_word(payload_offset: int, value: int) -> None:
            d[payload_offset - 1] = value & 0xFF
            d[payload_offset] = value >> 8

        d[7] = self.mode
        d[101] = self.configuration.measuring_mode
        put_word(107, self.variant.angle)
        put_word(109, self.variant.resolution)
        put_word(116, p.baud_word(self.baud))
        d[118] = 0
        d[121] = 1 if self.configuration.units == "mm" else 0
        return self._ok(0xB1, bytes(d))

    def _errors(self, data: bytes, now: float) -> tuple | None:
        return None if data else self._ok(0xB2, b"")

    def _type(self, data: bytes, now: float) -> tuple | None:
        return None if data else self._ok(0xBA, self.config.type_string.encode("ascii"))

    def _set_variant(self, data: bytes, now: float) -> tuple | None:
        if len(data) != 4:
            return None
        angle, res = data[0] | data[1] << 8, data[2] | data[3] << 8
        accepted = (angle, res) in p.VARIANTS
        if accepted:
            self.variant = p.Variant(angle, res)
            self.stats.eeprom_writes += 1
            self.mode = 0x25  # a variant change stops the data output (field report 8)
        return self._ok(0xBB, bytes([accepted]) + self.variant.encode())

    def _get_config(self, data: bytes, now: float) -> tuple | None:
        return None if data else self._ok(0xF4, self.configuration.data)

    def _set_config(self, data: bytes, now: float) -> tuple | None:
        if not self.installation or not 1 <= len(data) <= 64:
            return None
        block = bytearray(self.configuration.data)
        block[: min(len(data), p.CONFIG_SIZE)] = data[: p.CONFIG_SIZE]
        try:
            candidate = p.Configuration(bytes(block))
            _ = candidate.units
            p.distance_bits(candidate.measuring_mode)
        except ValueError:
            return self._ok(0xF7, b"\x00" + self.configuration.data, self.config.config_delay)
        self.configuration = candidate
        self.stats.eeprom_writes += 1
        return self._ok(0xF7, b"\x01" + candidate.data, self.config.config_delay)

    # -- transmit path -------------------------------------------------------------------
    def _scan_record(self, t: float) -> bytes:
        cfg = self.configuration
        ranges = np.asarray(self.source(self.variant.angles, t), dtype=np.float64)
        if ranges.shape != (self.variant.n_values,):
            raise ValueError(f"emulator source returned shape {ranges.shape} for "
                             f"{self.variant.n_values} beams")
        values = p.metres_to_values(ranges, cfg.units, cfg.measuring_mode)
        record = p.MeasuredValues(
            values=values, units=cfg.units,
            scan_index=self.scan_index if cfg.send_indices else None,
            telegram_index=self.telegram_index if cfg.send_indices else None,
        )
        self.scan_index = (self.scan_index + self.variant.revolutions) & 0xFF
        self.telegram_index = (self.telegram_index + 1) & 0xFF
        return record.encode()

    def next_event(self, now: float) -> float:
        """Device time at which ``transmit`` next has something to do."""
        t = self._timers[0][0] if self._timers else math.inf
        if self._queue:
            return min(t, max(now, self._tx_clock + self.byte_time))
        if self.streaming:
            t = min(t, self._next_completion(max(now, self._tx_clock)))
        return t

    def _next_completion(self, t: float) -> float:
        """First scan completion at or after ``t`` (scans complete every scan period)."""
        k = max(1, math.ceil((t - self._stream_t0) / self.scan_period - 1e-9))
        return self._stream_t0 + k * self.scan_period

    def transmit(self, now: float, host_baud: int | None = None) -> bytes:
        """Every byte the unit has sent up to device time ``now``; a scan starts when the
        line is idle at a completion instant (the newest scan goes out, section 8)."""
        out = bytearray()
        while True:
            while self._timers and self._timers[0][0] <= now:
                when, _, action = heapq.heappop(self._timers)
                if not self._queue:
                    self._tx_clock = max(self._tx_clock, when)
                action()
            if self._queue:
                if self._emit(now, out, host_baud):
                    continue
                break
            if self.streaming:
                due = self._next_completion(self._tx_clock)
                if due <= now:
                    self._tx_clock = due
                    self._queue_scan(due)
                    continue
            self._tx_clock = max(self._tx_clock, now)
            break
        return bytes(out)

    def _queue_scan(self, t: float) -> None:
        frame = self._scan_record(t)
        if self.faults.cut_rate and self.rng.random() < self.faults.cut_rate:
            frame = frame[: int(self.rng.integers(8, len(frame) - 2))]
            self.stats.scans_cut += 1
            frame += bytes([p.ACK]) + p.reply(0xBA, self.config.type_string.encode("ascii"))
        self._send(frame, is_scan=True, on_done=self._scan_done)

    def _scan_done(self) -> None:
        self.stats.scans_sent += 1
        n = self.stats.scans_sent
        if self.faults.reset_after_scans == n:
            self._reset(self._tx_clock)
        if self.faults.link_drop_after_scans == n:
            self.stats.link_drops += 1
            self.link_down_request = True

    def _emit(self, now: float, out: bytearray, host_baud: int | None) -> bool:
        """Send the head segment's bytes finished by ``now`` through the line at the
        current baud; True when the segment is done."""
        seg = self._queue[0]
        done = int((now - self._tx_clock) / self.byte_time) if now > self._tx_clock else 0
        n = min(done, len(seg.data) - seg.sent)
        out += self._line(bytes(seg.data[seg.sent : seg.sent + n]), host_baud)
        self._tx_clock += n * self.byte_time
        seg.sent += n
        if seg.sent < len(seg.data):
            return False
        self._queue.popleft()
        if seg.on_done is not None:
            seg.on_done()
        return True

    def _line(self, data: bytes, host_baud: int | None) -> bytes:
        """Apply line faults and a baud mismatch to bytes leaving the unit."""
        if not data:
            return data
        self.stats.bytes_sent += len(data)
        f = self.faults
        buf = np.frombuffer(data, dtype=np.uint8).copy()
        if host_baud is not None and host_baud != self.baud:
            keep = self.rng.random(buf.size) < min(1.0, host_baud / self.baud)
            buf = self.rng.integers(0, 256, int(keep.sum()), dtype=np.uint8)
            self.stats.garbled_bytes += len(data)
            return buf.tobytes()
        if f.bit_error_rate:
            hit = self.rng.random(buf.size) < f.bit_error_rate
            buf[hit] ^= (1 << self.rng.integers(0, 8, int(hit.sum()))).astype(np.uint8)
            self.stats.bits_flipped += int(hit.sum())
        if f.drop_rate:
            keep = self.rng.random(buf.size) >= f.drop_rate
            self.stats.bytes_dropped += int(buf.size - keep.sum())
            buf = buf[keep]
        return buf.tobytes()
