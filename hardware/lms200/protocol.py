"""The SICK LMS 200 telegram protocol: CRC, framing, an incremental parser, decoders.

Pure: no I/O, no clocks. Byte layouts follow ``../shared/docs/lms200-protocol.md``
(section numbers below refer to it). Distances leave this module in metres with
REP-117 special values; device units (mm, cm) stay here.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from corridor_env import lms200_spec
from corridor_env.lms200_spec import REVOLUTION_S  # one mirror revolution [s], section 8

__all__ = [
    "STX", "ACK", "NAK", "HOST_ADDRESS", "DEVICE_ADDRESS", "MAX_LENGTH", "STATUS_OK",
    "BAUD_CODES", "BAUD_RATES", "VARIANTS", "PASSWORD", "ProtocolError",
    "crc16", "Telegram", "encode", "command", "reply", "decode", "Ack", "Nak",
    "TelegramParser", "Variant", "MeasuredValues", "Status", "Configuration",
    "decode_mode_reply", "decode_measured_values", "decode_status", "decode_type",
    "decode_variant_reply", "decode_configuration", "decode_configuration_reply",
    "decode_error_list", "distance_bits", "values_to_metres", "metres_to_values",
    "baud_word", "baud_from_word", "max_range", "REVOLUTION_S", "CONFIG_SIZE",
]

STX, ACK, NAK = 0x02, 0x06, 0x15
HOST_ADDRESS, DEVICE_ADDRESS = 0x00, 0x80
MAX_LENGTH = 806  # largest L of a standard-type telegram (812 bytes in all), section 2
STATUS_OK = 0x10  # "LMS type 6, no error", section 6
PASSWORD = b"SICK_LMS"
#: command 20h sub-codes for each baud rate (section 3.4: the order is not the obvious one)
BAUD_CODES = {9600: 0x42, 19200: 0x41, 38400: 0x40, 500000: 0x48}
BAUD_RATES = {code: baud for baud, code in BAUD_CODES.items()}


class ProtocolError(ValueError):
    """A telegram that is well framed but does not say what its code promises."""


def crc16(data: bytes | bytearray | memoryview) -> int:
    """SICK's CRC-16 over ``data`` (section 3.1): not a catalogued CRC, so hand-written."""
    crc, prev = 0, 0
    for b in bytes(data):
        crc = (((crc & 0x7FFF) << 1) ^ 0x8005) if crc & 0x8000 else ((crc << 1) & 0xFFFF)
        crc ^= b | (prev << 8)
        prev = b
    return crc


@dataclass(frozen=True, slots=True)
class Telegram:
    """One frame: ``address``, ``code`` (command or reply), ``data``; ``status`` is the
    trailing status byte of device telegrams and ``None`` for host telegrams."""

    address: int
    code: int
    data: bytes = b""
    status: int | None = None

    def encode(self) -> bytes:
        """The full frame, STX through CRC."""
        return encode(self.address, self.code, self.data, self.status)


@dataclass(frozen=True, slots=True)
class Ack:
    """A bare ACK byte (06h) seen outside a frame."""


@dataclass(frozen=True, slots=True)
class Nak:
    """A bare NAK byte (15h) seen outside a frame."""


def encode(address: int, code: int, data: bytes = b"", status: int | None = None) -> bytes:
    """Frame ``code + data [+ status]`` for ``address`` with length and CRC (section 2)."""
    payload = bytes([code]) + bytes(data) + (b"" if status is None else bytes([status]))
    if not 1 <= len(payload) <= MAX_LENGTH:
        raise ValueError(f"telegram payload must be 1..{MAX_LENGTH} bytes, got {len(payload)}")
    head = bytes([STX, address, len(payload) & 0xFF, len(payload) >> 8]) + payload
    c = crc16(head)
    return head + bytes([c & 0xFF, c >> 8])


def command(code: int, data: bytes = b"", address: int = HOST_ADDRESS) -> bytes:
    """A host telegram (no status byte)."""
    return encode(address, code, data)


def reply(code: int, data: bytes = b"", status: int = STATUS_OK,
          address: int = DEVICE_ADDRESS) -> bytes:
    """A device telegram (status byte appended)."""
    return encode(address, code, data, status)


def decode(frame: bytes) -> Telegram:
    """Parse one complete frame; a device frame (address bit 7 set) carries a status byte.

    Raises ProtocolError naming what is wrong (STX, length, CRC).
    """
    frame = bytes(frame)
    if len(frame) < 7 or frame[0] != STX:
        raise ProtocolError(f"a telegram starts with 02h and is at least 7 bytes; got {frame[:8].hex(' ')}")
    length = frame[2] | frame[3] << 8
    if len(frame) != length + 6:
        raise ProtocolError(f"length field says {length} (frame {length + 6} bytes), got {len(frame)} bytes")
    got, want = frame[-2] | frame[-1] << 8, crc16(frame[:-2])
    if got != want:
        raise ProtocolError(f"CRC mismatch: frame has {got:04X}h, bytes give {want:04X}h")
    from_device = bool(frame[1] & 0x80)
    if from_device and length < 2:
        raise ProtocolError("a device telegram needs a code and a status byte (L >= 2)")
    body = frame[5:-2]
    if from_device:
        return Telegram(frame[1], frame[4], body[:-1], body[-1])
    return Telegram(frame[1], frame[4], body)


class TelegramParser:
    """Incremental framer for the LMS -> host direction (section 9.3, gearbox's recipe).

    ``feed(chunk)`` takes any bytes and returns the events completed so far: whole,
    CRC-checked ``Telegram``s and bare ``Ack``/``Nak`` bytes seen between frames. A
    candidate frame starts at ``02 <address>`` with ``2 <= L <= max_length``; on a CRC
    mismatch the parser moves one byte past that STX, so a reply hidden inside a broken
    telegram's length window is still found. A hostile length costs at most
    ``max_length + 6`` buffered bytes; ``timeout()`` (call it when the line has been
    quiet longer than the inter-byte allowance) gives up on a candidate still waiting for
    bytes. A 06h/15h byte that lay inside a rejected candidate's window is data, not an
    ACK/NAK, and yields no event. Counters: ``discarded`` bytes, ``crc_errors``,
    ``timeouts``. Raises only TypeError for a non-bytes chunk.
    """

    def __init__(self, address: int = DEVICE_ADDRESS, max_length: int = MAX_LENGTH) -> None:
        if not 2 <= max_length <= 0xFFFF:
            raise ValueError(f"max_length must be in [2, 65535], got {max_length}")
        self.address = address
        self.max_length = max_length
        self._buf = bytearray()
        self._stale = 0  # bytes ahead that lay in a rejected candidate's window
        self.discarded = 0
        self.crc_errors = 0
        self.timeouts = 0

    @property
    def pending(self) -> int:
        """Bytes buffered and not yet resolved into events."""
        return len(self._buf)

    def feed(self, chunk: bytes | bytearray | memoryview) -> list[Telegram | Ack | Nak]:
        """Add bytes; return the events they complete."""
        if not isinstance(chunk, bytes | bytearray | memoryview):
            raise TypeError(f"feed() takes bytes, got {type(chunk).__name__}")
        self._buf += chunk
        return list(self._drain())

    def timeout(self) -> list[Telegram | Ack | Nak]:
        """The line went quiet: drop every candidate that still waits for bytes."""
        events: list[Telegram | Ack | Nak] = []
        while self._buf:
            events += self._drain()
            if not self._buf:
                break
            self.timeouts += 1
            self._reject(len(self._buf) - 1)
        return events

    def reset(self) -> None:
        """Forget buffered bytes (after a flush or a baud change)."""
        self.discarded += len(self._buf)
        self._buf.clear()
        self._stale = 0

    def _skip(self, n: int) -> None:
        del self._buf[:n]
        self.discarded += n
        self._stale = max(0, self._stale - n)

    def _reject(self, window: int) -> None:
        """Drop a candidate's STX; the ``window`` bytes after it are stale data."""
        self._skip(1)
        self._stale = max(self._stale, window)

    def _drain(self) -> Iterator[Telegram | Ack | Nak]:
        buf = self._buf
        while buf:
            b = buf[0]
            if b != STX:
                if self._stale:
                    self._skip(1)
                elif b == ACK:
                    del buf[0]
                    yield Ack()
                elif b == NAK:
                    del buf[0]
                    yield Nak()
                else:  # skip up to the next byte of interest in one step
                    nxt = min((i for i in (buf.find(STX), buf.find(ACK), buf.find(NAK)) if i >= 0),
                              default=len(buf))
                    self._skip(nxt)
                continue
            if len(buf) < 4:
                return
            length = buf[2] | buf[3] << 8
            if buf[1] != self.address or not 2 <= length <= self.max_length:
                self._skip(1)
                continue
            if len(buf) < length + 6:
                return
            frame = bytes(buf[: length + 6])
            if crc16(frame[:-2]) != (frame[-2] | frame[-1] << 8):
                self.crc_errors += 1
                self._reject(length + 5)
                continue
            del buf[: length + 6]
            self._stale = max(0, self._stale - (length + 6))
            yield Telegram(frame[1], frame[4], frame[5:-3], frame[-3])


# -- variants and distance coding --------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Variant:
    """Scanning angle [deg] (100 or 180) and angular resolution [1/100 deg] (25/50/100)."""

    angle: int = 180
    resolution: int = 100

    def __post_init__(self) -> None:
        if (self.angle, self.resolution) not in VARIANTS:
            raise ValueError(
                f"Variant(angle={self.angle}, resolution={self.resolution}) is not an LMS 200 "
                f"variant; valid (angle, resolution): {sorted(VARIANTS)}"
            )

    @property
    def n_values(self) -> int:
        """Values per complete scan."""
        return self.angle * 100 // self.resolution + 1

    @property
    def revolutions(self) -> int:
        """Mirror revolutions one scan takes (1 for 1 deg, 2 for 0.5, 4 for 0.25)."""
        return 100 // self.resolution

    @property
    def angle_min(self) -> float:
        """Angle of value 0 [rad], x forward (value 0 is on the right; section 5.9)."""
        return -math.radians(self.angle) / 2

    @property
    def angle_increment(self) -> float:
        """Angle between values [rad]."""
        return math.radians(self.resolution / 100)

    @property
    def angles(self) -> NDArray[np.float64]:
        """Beam angles [rad] in the sensor frame."""
        return self.angle_min + self.angle_increment * np.arange(self.n_values)

    def encode(self) -> bytes:
        """The 3Bh parameters: WORD angle, WORD resolution."""
        return _words([self.angle, self.resolution])


VARIANTS = frozenset((fov, round(res * 100)) for fov, res in lms200_spec.VARIANTS)  # 0.01 deg

_DISTANCE_BITS = {0x00: 13, 0x01: 13, 0x02: 13, 0x03: 14, 0x04: 14, 0x05: 15, 0x06: 15}
_UNIT_M = {"mm": 0.001, "cm": 0.01}
#: special codes counted down from the mode's all-ones value (section 7) -> REP-117 value
_SPECIAL = {0: math.inf, 1: math.nan, 2: math.nan, 4: math.nan, 5: math.nan, 8: math.inf}
NO_ECHO, DAZZLE, OVERFLOW, WEAK_ECHO, READ_ERROR, ABOVE_MAX = 0, 1, 2, 4, 5, 8


def distance_bits(measuring_mode: int) -> int:
    """Number of distance bits in a value word for ``measuring_mode`` (77h byte 5)."""
    try:
        return _DISTANCE_BITS[measuring_mode]
    except KeyError:
        raise ValueError(
            f"measuring mode {measuring_mode:#04x} carries no distances this driver decodes; "
            f"supported: {', '.join(f'{m:02X}h' for m in _DISTANCE_BITS)}"
        ) from None


def _unit_m(units: str) -> float:
    try:
        return _UNIT_M[units]
    except KeyError:
        raise ValueError(f"units must be 'mm' or 'cm', got {units!r}") from None


def max_range(units: str, measuring_mode: int) -> float:
    """Largest valid distance [m]: one LSB below the 'above maximum' code."""
    return ((1 << distance_bits(measuring_mode)) - 1 - ABOVE_MAX - 1) * _unit_m(units)


def values_to_metres(values: ArrayLike, units: str, measuring_mode: int = 0) -> NDArray[np.float64]:
    """Value words -> ranges [m]: flags masked off, no echo and above-maximum -> +inf,
    dazzle / overflow / weak echo / read error and undocumented codes -> nan."""
    bits = distance_bits(measuring_mode)
    raw = np.asarray(values, dtype=np.int64) & ((1 << bits) - 1)
    ones = (1 << bits) - 1
    out = raw * _unit_m(units)
    special = raw >= ones - ABOVE_MAX
    if special.any():
        codes = ones - raw[special]
        out[special] = [_SPECIAL.get(int(c), math.nan) for c in codes]
    return out


def metres_to_values(ranges: ArrayLike, units: str, measuring_mode: int = 0) -> NDArray[np.uint16]:
    """Ranges [m] -> value words (the emulator's side): rounded to the unit, +inf -> no
    echo, beyond the mode's maximum -> above maximum, nan -> weak echo, negative -> 0."""
    bits = distance_bits(measuring_mode)
    ones = (1 << bits) - 1
    r = np.asarray(ranges, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        counts = np.rint(np.where(np.isfinite(r), np.maximum(r, 0.0), 0.0) / _unit_m(units))
        out = np.where(counts > ones - ABOVE_MAX - 1, ones - ABOVE_MAX, counts)
    out = np.where(np.isnan(r), ones - WEAK_ECHO, out)
    out = np.where(np.isposinf(r), ones - NO_ECHO, out)
    return out.astype(np.uint16)


# -- reply decoders ----------------------------------------------------------------------


def _expect(t: Telegram, code: int, min_data: int, exact: int | None = None) -> None:
    if t.code != code:
        raise ProtocolError(f"expected reply {code:02X}h, got {t.code:02X}h")
    n = len(t.data)
    if n < min_data or (exact is not None and n != exact):
        want = exact if exact is not None else f">= {min_data}"
        raise ProtocolError(f"reply {code:02X}h needs {want} data bytes, got {n}")


def _words(values: ArrayLike) -> bytes:
    return np.asarray(values, dtype="<u2").tobytes()


def decode_mode_reply(t: Telegram) -> int:
    """A0h (reply to 20h): 0 success, 1 refused (wrong password or fault), 2 LMS fault."""
    _expect(t, 0xA0, 1, 1)
    return t.data[0]


@dataclass(frozen=True, slots=True)
class MeasuredValues:
    """A B0h record: raw value words, units from the count word, partial-scan bits,
    optional real-time indices, and the status byte."""

    values: NDArray[np.uint16]
    units: str
    partial: bool = False
    partial_offset: int = 0  # quarter degrees: 0 = x.00, 1 = x.25, 2 = x.50, 3 = x.75
    scan_index: int | None = None
    telegram_index: int | None = None
    status: int = STATUS_OK

    @property
    def count_word(self) -> int:
        """The W word as sent."""
        units = 0x4000 if self.units == "mm" else 0
        return len(self.values) | units | (0x2000 if self.partial else 0) | (self.partial_offset << 11)

    def encode(self) -> bytes:
        """The B0h telegram carrying these values."""
        idx = b"" if self.scan_index is None else bytes([self.scan_index, self.telegram_index or 0])
        return reply(0xB0, _words([self.count_word]) + _words(self.values) + idx, self.status)

    def metres(self, measuring_mode: int = 0) -> NDArray[np.float64]:
        """Ranges [m] with REP-117 special values."""
        return values_to_metres(self.values, self.units, measuring_mode)


def decode_measured_values(t: Telegram) -> MeasuredValues:
    """B0h: count word W (bits 0-9 N, 11-12 partial offset, 13 partial, 14-15 units),
    N value words, then two index bytes if the length says so (section 5.5)."""
    _expect(t, 0xB0, 2)
    w = t.data[0] | t.data[1] << 8
    n = w & 0x3FF
    unit_bits = w >> 14
    if unit_bits > 1:
        raise ProtocolError(f"B0h count word {w:04X}h has reserved units bits {unit_bits:02b}")
    extra = len(t.data) - 2 - 2 * n
    if extra not in (0, 2):
        raise ProtocolError(
            f"B0h count word says {n} values ({2 + 2 * n} data bytes), telegram has {len(t.data)}"
        )
    values = np.frombuffer(t.data, dtype="<u2", count=n, offset=2).astype(np.uint16)
    partial = bool(w & 0x2000)
    return MeasuredValues(
        values=values,
        units="mm" if unit_bits else "cm",
        partial=partial,
        partial_offset=(w >> 11) & 0x3 if partial else 0,
        scan_index=t.data[-2] if extra else None,
        telegram_index=t.data[-1] if extra else None,
        status=STATUS_OK if t.status is None else t.status,
    )


def baud_word(baud: int) -> int:
    """The B1h baud word: 8000h | (10^6 / baud - 1), e.g. 8019h for 38 400 (section 5.3)."""
    if baud not in BAUD_CODES:
        raise ValueError(f"baud must be one of {sorted(BAUD_CODES)}, got {baud!r}")
    return 0x8000 | (round(1_000_000 / baud) - 1)


def baud_from_word(word: int) -> int:
    """Inverse of ``baud_word``."""
    for baud in BAUD_CODES:
        if baud_word(baud) == word:
            return baud
    raise ProtocolError(f"status reports unknown baud word {word:04X}h")


@dataclass(frozen=True, slots=True)
class Status:
    """The fields of a B1h reply the driver uses (payload offsets of section 5.6)."""

    software_version: str
    operating_mode: int
    device_status: int
    ident: str
    measuring_mode: int
    variant: Variant
    baud: int
    permanent_baud: bool
    address: int
    units: str
    laser_on: bool
    boot_version: str
    status_byte: int
    raw: bytes = field(repr=False, default=b"")


_STATUS_DATA = 152  # data bytes between the B1h code and the status byte


def decode_status(t: Telegram) -> Status:
    """B1h: 152 data bytes; offsets below are payload offsets minus one (code byte)."""
    _expect(t, 0xB1, _STATUS_DATA, _STATUS_DATA)
    d = t.data

    def word(payload_offset: int) -> int:
        i = payload_offset - 1
        return d[i] | d[i + 1] << 8

    def text(a: int, b: int) -> str:
        return d[a - 1 : b].decode("ascii", "replace")

    try:
        variant = Variant(word(107), word(109))
    except ValueError as err:
        raise ProtocolError(f"B1h reports an invalid variant: {err}") from None
    return Status(
        software_version=text(1, 7).strip(),
        operating_mode=d[7],
        device_status=d[8],
        ident=text(10, 17),
        measuring_mode=d[101],
        variant=variant,
        baud=baud_from_word(word(116)),
        permanent_baud=bool(d[118]),
        address=d[119],
        units="mm" if d[121] else "cm",
        laser_on=bool(d[122]),
        boot_version=text(124, 130).strip(),
        status_byte=STATUS_OK if t.status is None else t.status,
        raw=bytes(d),
    )


def decode_type(t: Telegram) -> str:
    """BAh: the ASCII type string, e.g. ``'LMS200;S18063;V02.19'`` (trailing blank cut)."""
    _expect(t, 0xBA, 1)
    return t.data.decode("ascii", "replace").rstrip()


def decode_variant_reply(t: Telegram) -> tuple[bool, Variant]:
    """BBh: (accepted, variant now active)."""
    _expect(t, 0xBB, 5, 5)
    angle, res = np.frombuffer(t.data, dtype="<u2", count=2, offset=1)
    try:
        return bool(t.data[0]), Variant(int(angle), int(res))
    except ValueError as err:
        raise ProtocolError(f"BBh reports an invalid variant: {err}") from None


CONFIG_SIZE = 34
_UNITS_BYTE = {"cm": 0, "mm": 1}


@dataclass(frozen=True, slots=True)
class Configuration:
    """The 34-byte 74h/77h configuration block (section 5.10); ``data`` is kept whole so
    an edit writes back every field the driver does not know."""

    data: bytes

    def __post_init__(self) -> None:
        if len(self.data) != CONFIG_SIZE:
            raise ValueError(f"Configuration.data must be {CONFIG_SIZE} bytes, got {len(self.data)}")
        object.__setattr__(self, "data", bytes(self.data))

    @classmethod
    def factory(cls) -> Configuration:
        """The LMS 200 factory block: mm units, mode 00h, multiple evaluation 2."""
        d = bytearray(CONFIG_SIZE)
        d[2], d[6], d[9], d[10], d[11], d[32] = 0x46, 0x01, 0x02, 0x02, 0x02, 0x02
        return cls(bytes(d))

    @property
    def units(self) -> str:
        """'mm' or 'cm' (byte 6)."""
        if self.data[6] not in (0, 1):
            raise ProtocolError(f"configuration units byte is {self.data[6]:02X}h (reserved)")
        return "mm" if self.data[6] else "cm"

    @property
    def measuring_mode(self) -> int:
        """Byte 5, section 5.5."""
        return self.data[5]

    @property
    def send_indices(self) -> bool:
        """Availability bit 1: B0h carries scan and telegram indices."""
        return bool(self.data[4] & 0x02)

    def with_values(self, *, units: str | None = None, measuring_mode: int | None = None) -> Configuration:
        """A copy with units and/or measuring mode changed."""
        d = bytearray(self.data)
        if units is not None:
            _unit_m(units)
            d[6] = _UNITS_BYTE[units]
        if measuring_mode is not None:
            distance_bits(measuring_mode)
            d[5] = measuring_mode
        return replace(self, data=bytes(d))


def decode_configuration(t: Telegram) -> Configuration:
    """F4h: the 34 configuration bytes."""
    _expect(t, 0xF4, CONFIG_SIZE, CONFIG_SIZE)
    return Configuration(t.data)


def decode_configuration_reply(t: Telegram) -> tuple[bool, Configuration]:
    """F7h: (accepted, configuration now stored)."""
    _expect(t, 0xF7, 1 + CONFIG_SIZE, 1 + CONFIG_SIZE)
    return bool(t.data[0]), Configuration(t.data[1:])


def decode_error_list(t: Telegram) -> list[tuple[int, int]]:
    """B2h: (error type, error number) pairs; type bit 7 set = no longer current."""
    _expect(t, 0xB2, 0)
    if len(t.data) % 2:
        raise ProtocolError(f"B2h data must be pairs of bytes, got {len(t.data)} bytes")
    return list(zip(t.data[::2], t.data[1::2], strict=True))
