"""LMS200: a pyserial driver for the SICK LMS 200 (start-up of protocol doc section 9.1).

The port is opened with ``serial.serial_for_url``, so a device path (``/dev/ttyUSB0``),
a serial server (``socket://host:port``) and ``rfc2217://host:port`` all work. Scans come
out as `corridor_env.geometry.Scan` in metres, REP-117 special values, stamped with the
host clock at the telegram's first byte. The driver recovers by itself from line noise,
a reset unit and a lost link (re-running the start-up); what it dropped is counted in
``stats``.
"""

from __future__ import annotations

import errno
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import serial

from corridor_env.config import build, require_in, require_positive
from corridor_env.geometry import Scan
from hardware.lms200 import protocol as p

__all__ = ["LMS200", "DriverConfig", "DriverStats", "LMS200Error", "NoAnswerError",
           "NakError", "WrongDeviceError", "PortBusyError", "CommandRejectedError",
           "LinkLostError"]


class LMS200Error(RuntimeError):
    """Anything that went wrong talking to the LMS 200."""


class NoAnswerError(LMS200Error):
    """The unit did not answer (at any baud, or to a command after every retry)."""


class NakError(LMS200Error):
    """The unit answered NAK (15h: it saw a bad CRC) to every try of a command."""


class WrongDeviceError(LMS200Error):
    """Something answered, but its type string is not an LMS 2xx."""


class PortBusyError(LMS200Error):
    """The serial port is held by another program."""


class CommandRejectedError(LMS200Error):
    """The unit refused a command (92h, or a reply saying 'not accepted')."""


class LinkLostError(LMS200Error):
    """The port went away (cable pulled, adapter unplugged, server closed)."""


_PROBE_ORDER = (9600, 38400, 500000, 19200)  # power-up rate first, then as MRPT/sicktoolbox


@dataclass(frozen=True, slots=True)
class DriverConfig:
    """How to run the unit.

    ``baud`` target rate; ``angle`` [deg] / ``resolution`` [1/100 deg] the variant;
    ``units`` 'cm' or 'mm' and ``measuring_mode`` (77h byte 5, None: keep the unit's):
    the default, cm with mode 00h (13 distance bits), is the env's ``"80m"`` range mode
    (1 cm steps up to 81.82 m, `corridor_env.lms200_model.RANGE_MODES`); ``units="mm"``
    with mode 00h is its ``"8m"`` mode (8.182 m);
    ``streaming`` True for mode 24h, False to poll with 30h 01h; ``timeout`` [s] for a
    normal reply, ``mode_timeout`` [s] for 20h, ``config_timeout`` [s] for 77h,
    ``probe_timeout`` [s] per probe during baud search; ``retries`` tries per command;
    ``inter_byte_timeout`` [s] quiet time after which a partial frame is given up
    (must exceed the unit's 14 ms); ``settle`` [s] wait after a baud change;
    ``scan_timeout`` [s] without a scan before the driver restarts the unit (None: 3
    scan transmission times plus 0.5 s); ``recoveries`` restarts in a row before giving
    up; ``reconnect_delay`` [s] between tries to reopen a lost port.
    """

    baud: int = 38400
    angle: int = 180
    resolution: int = 100
    units: str = "cm"
    measuring_mode: int | None = 0x00
    streaming: bool = True
    timeout: float = 1.0
    mode_timeout: float = 3.0
    config_timeout: float = 15.0
    probe_timeout: float = 0.3
    retries: int = 3
    inter_byte_timeout: float = 0.1
    settle: float = 0.25
    scan_timeout: float | None = None
    recoveries: int = 5
    reconnect_delay: float = 0.2

    def __post_init__(self) -> None:
        require_in(self, "baud", tuple(p.BAUD_CODES))
        require_in(self, "units", ("mm", "cm"))
        p.Variant(self.angle, self.resolution)
        if self.measuring_mode is not None:
            p.distance_bits(self.measuring_mode)
        require_positive(self, "timeout", "mode_timeout", "config_timeout", "probe_timeout",
                         "inter_byte_timeout", "settle", "reconnect_delay")
        if self.inter_byte_timeout <= 0.014:
            raise ValueError(f"DriverConfig.inter_byte_timeout must exceed the LMS's 14 ms "
                             f"inter-byte pause, got {self.inter_byte_timeout!r}")
        if self.scan_timeout is not None:
            require_positive(self, "scan_timeout")
        for name in ("retries", "recoveries"):
            if int(getattr(self, name)) != getattr(self, name) or getattr(self, name) < 1:
                raise ValueError(f"DriverConfig.{name} must be a positive integer, "
                                 f"got {getattr(self, name)!r}")

    @property
    def variant(self) -> p.Variant:
        """The requested variant."""
        return p.Variant(self.angle, self.resolution)


@dataclass(slots=True)
class DriverStats:
    """What the driver saw: scans delivered and everything it dropped or redid."""

    scans: int = 0
    skipped_scans: int = 0  # partial or wrong-size B0h, or scans nobody asked for
    crc_errors: int = 0
    discarded_bytes: int = 0
    naks: int = 0
    timeouts: int = 0
    restarts: int = 0
    reconnects: int = 0
    power_up_messages: int = 0
    eeprom_writes: int = 0
    status_bytes: dict[int, int] = field(default_factory=dict)


class LMS200:
    """A running LMS 200 at ``url``. ``with LMS200("/dev/ttyUSB0") as lms: lms.read_scan()``.

    Opening runs the start-up: find the unit's baud (stopping any stream first), switch
    to ``baud``, set the variant, units and measuring mode (writing the configuration
    EEPROM only when a value differs), then stream or poll. ``close()`` stops the
    stream and leaves the unit at 9600 Bd. Keywords are `DriverConfig` fields;
    ``clock`` gives host timestamps [s] (default ``time.time``).
    """

    def __init__(self, url: str, *, clock: Callable[[], float] = time.time,
                 **options: object) -> None:
        self.url = url
        self.config = build(DriverConfig, options)
        self.clock = clock
        self.stats = DriverStats()
        self._parser = p.TelegramParser()
        self._events: deque[tuple[p.Telegram | p.Ack | p.Nak, float]] = deque()
        self._scans: deque[Scan] = deque()
        self._last_stamp = -float("inf")
        self._reply_stamp = 0.0  # host stamp of the last reply's first byte
        self._port: serial.SerialBase | None = None
        self.baud = 9600
        self.type_string = ""
        self.units = self.config.units
        self.measuring_mode = 0
        self.variant = self.config.variant
        self._open()
        try:
            self._start()
        except BaseException:
            self._close_port()
            raise

    # -- port ------------------------------------------------------------------------------
    def _open(self) -> None:
        try:
            self._port = serial.serial_for_url(
                self.url, baudrate=9600, bytesize=8, parity="N", stopbits=1, timeout=self.config.inter_byte_timeout, xonxoff=False, rtscts=False, exclusive=True)
        except serial.SerialException as err:
            text = str(err)
            if getattr(err, "errno", None) in (errno.EBUSY, errno.EAGAIN) or "lock" in text \
                    or "busy" in text.lower():
                raise PortBusyError(f"serial port {self.url} is busy: another program holds "
                                    f"it ({text})") from err
            raise LinkLostError(f"cannot open serial port {self.url}: {text}") from err
        self.baud = 9600

    def _close_port(self) -> None:
        if self._port is not None:
            try:
                self._port.close()
            except (OSError, serial.SerialException):
                pass
            self._port = None

    def _set_host_baud(self, baud: int) -> None:
        self._port.baudrate = baud
        self.baud = baud
        self._flush()

    def _flush(self) -> None:
        try:
            self._port.reset_input_buffer()
        except (OSError, serial.SerialException) as err:
            raise LinkLostError(f"{self.url}: port failed while flushing ({err})") from err
        self._parser.reset()
        self._events.clear()

    def _write(self, frame: bytes) -> None:
        if self._port is None:
            raise LinkLostError(f"{self.url}: the port is closed")
        try:
            self._port.write(frame)  # one write: the unit drops telegrams with gaps > 6 ms
        except (OSError, serial.SerialException) as err:
            raise LinkLostError(f"{self.url}: write failed ({err})") from err

    def _events_until(self, deadline: float) -> Iterator[tuple[p.Telegram | p.Ack | p.Nak, float]]:
        """Events from the line, with host receive stamps, until ``deadline`` (monotonic)."""
        port = self._port
        if port is None:
            raise LinkLostError(f"{self.url}: the port is closed")
        first = True
        while True:
            while self._events:
                yield self._events.popleft()
            try:
                waiting = port.in_waiting
                if time.monotonic() >= deadline and (waiting == 0 or not first):
                    return  # past the deadline only one read, of what is already here
                first = False
                data = port.read(max(1, waiting))  # waits at most inter_byte_timeout
            except (OSError, serial.SerialException) as err:
                raise LinkLostError(f"{self.url}: read failed ({err})") from err
            stamp = self.clock()
            events = self._parser.feed(data) if data else self._parser.timeout()
            self.stats.crc_errors = self._parser.crc_errors
            self.stats.discarded_bytes = self._parser.discarded
            self._events.extend(zip(events, self._first_byte_stamps(events, stamp), strict=True))

    def _first_byte_stamps(self, events: list, stamp: float) -> list[float]:
        """Host time of each event's first byte: the read ended at ``stamp``; the bytes
        after an event (later frames, the parser's pending tail) went by at the baud."""
        byte_s = 10.0 / self.baud
        after = self._parser.pending
        stamps = []
        for ev in reversed(events):
            size = len(ev.data) + 8 if isinstance(ev, p.Telegram) else 1
            after += size
            stamps.append(stamp - after * byte_s)
        return stamps[::-1]

    # -- commands --------------------------------------------------------------------------
    def _transact(self, code: int, data: bytes = b"", *, timeout: float | None = None,
                  tries: int | None = None) -> p.Telegram:
        """Send a command and return its reply telegram, retrying on NAK and silence."""
        want = 0x91 if code == 0x10 else code | 0x80
        timeout = self.config.timeout if timeout is None else timeout
        tries = self.config.retries if tries is None else tries
        frame = p.command(code, data)
        naks = 0
        for _ in range(tries):
            self._write(frame)
            for ev, stamp in self._events_until(time.monotonic() + timeout):
                if isinstance(ev, p.Nak):
                    naks += 1
                    self.stats.naks += 1
                    time.sleep(0.03)  # the unit wants >= 30 ms before a retransmission
                    break
                if not isinstance(ev, p.Telegram):
                    continue
                if ev.code == want:
                    self._count_status(ev)
                    self._reply_stamp = stamp
                    return ev
                if ev.code == 0x92:
                    raise CommandRejectedError(
                        f"LMS 200 on {self.url} answered 92h (incorrect command) to "
                        f"{frame.hex(' ')}")
                self._other(ev, stamp)
            else:
                self.stats.timeouts += 1
        if naks == tries:
            raise NakError(f"LMS 200 on {self.url} answered NAK to all {tries} tries of "
                           f"command {code:02X}h at {self.baud} Bd (line noise or wrong CRC)")
        raise NoAnswerError(f"no {want:02X}h reply to command {code:02X}h from {self.url} at "
                            f"{self.baud} Bd after {tries} tries of {timeout:g} s")

    def _other(self, ev: p.Telegram, stamp: float) -> None:
        """A telegram nobody waits for: keep scans while streaming, note a power-up."""
        if ev.code == 0x90:
            self.stats.power_up_messages += 1
        elif ev.code == 0xB0 and self.config.streaming:
            self._keep_scan(ev, stamp)

    def _count_status(self, ev: p.Telegram) -> None:
        if ev.status is not None:
            self.stats.status_bytes[ev.status] = self.stats.status_bytes.get(ev.status, 0) + 1

    def _mode(self, sub: int, params: bytes = b"") -> None:
        reply = self._transact(0x20, bytes([sub]) + params, timeout=self.config.mode_timeout)
        result = p.decode_mode_reply(reply)
        if result != 0:
            what = "wrong password" if sub == 0x00 else "refused or device fault"
            raise CommandRejectedError(f"LMS 200 on {self.url} refused mode {sub:02X}h "
                                       f"(A0h {result:02X}h: {what})")

    # -- start-up --------------------------------------------------------------------------
    def _find_baud(self) -> int:
        """Probe every rate, stopping any stream first (protocol doc 9.1 step 2)."""
        order = [self.config.baud] if self.stats.restarts else []
        order += [b for b in _PROBE_ORDER if b not in order]
        for baud in order:
            self._set_host_baud(baud)
            self._write(p.command(0x20, b"\x25"))  # the unit may still be streaming
            for _ in self._events_until(time.monotonic() + 0.1):
                pass
            self._flush()
            try:
                self._transact(0x31, timeout=self.config.probe_timeout, tries=2)
            except (NoAnswerError, NakError, CommandRejectedError):
                continue
            return baud
        raise NoAnswerError(
            f"no answer from an LMS 200 on {self.url} at any baud "
            f"({', '.join(map(str, order))}): check power (allow 60 s after power-up), "
            f"the cable and the RS-232/RS-422 jumper")

    def _switch_baud(self, baud: int) -> None:
        self._mode(p.BAUD_CODES[baud])
        self._set_host_baud(baud)
        time.sleep(self.config.settle)
        self._flush()
        self._transact(0x31)

    def _start(self) -> None:
        cfg = self.config
        found = self._find_baud()
        if found != cfg.baud:
            self._switch_baud(cfg.baud)
        self.type_string = p.decode_type(self._transact(0x3A))
        if not self.type_string.startswith("LMS2"):
            raise WrongDeviceError(f"{self.url} answered with type {self.type_string!r}, "
                                   f"not an LMS 2xx")
        status = p.decode_status(self._transact(0x31))
        if status.variant != cfg.variant:
            ok, now = p.decode_variant_reply(self._transact(0x3B, cfg.variant.encode()))
            if not ok or now != cfg.variant:
                raise CommandRejectedError(f"LMS 200 on {self.url} refused variant "
                                           f"{cfg.angle} deg / {cfg.resolution / 100} deg")
            self.stats.eeprom_writes += 1
        self.variant = cfg.variant
        current = p.decode_configuration(self._transact(0x74))
        wanted = current.with_values(units=cfg.units, measuring_mode=cfg.measuring_mode)
        if wanted != current:  # every accepted 77h wears the EEPROM: write only changes
            self._mode(0x00, p.PASSWORD)
            ok, stored = p.decode_configuration_reply(
                self._transact(0x77, wanted.data, timeout=cfg.config_timeout))
            if not ok or stored != wanted:
                raise CommandRejectedError(f"LMS 200 on {self.url} refused the configuration "
                                           f"(units {cfg.units}, mode {wanted.measuring_mode:02X}h)")
            self.stats.eeprom_writes += 1
            self._mode(0x25)
            current = stored
        self.units, self.measuring_mode = current.units, current.measuring_mode
        if cfg.streaming:
            self._mode(0x24)

    # -- scans -----------------------------------------------------------------------------
    def _keep_scan(self, ev: p.Telegram, stamp: float) -> Scan | None:
        try:
            record = p.decode_measured_values(ev)
        except p.ProtocolError:
            record = None
        if record is None or record.partial or len(record.values) != self.variant.n_values:
            self.stats.skipped_scans += 1
            return None
        self._count_status(ev)
        stamp = max(stamp, self._last_stamp + 1e-6)  # a burst read must not reorder scans
        self._last_stamp = stamp
        v = self.variant
        scan = Scan(
            ranges=record.metres(self.measuring_mode), angle_min=v.angle_min,
            angle_increment=v.angle_increment, range_min=0.0,
            range_max=p.max_range(record.units, self.measuring_mode), stamp=stamp,
            time_increment=p.REVOLUTION_S * v.resolution / 100 / 360,
            scan_time=p.REVOLUTION_S * v.revolutions,
        )
        self._scans.append(scan)
        return scan

    @property
    def scan_timeout(self) -> float:
        """Seconds without a scan before the driver restarts the unit."""
        if self.config.scan_timeout is not None:
            return self.config.scan_timeout
        return 3 * (self.variant.n_values * 2 + 8) * 10.0 / self.baud + 0.5

    def read_scan(self, newest: bool = False) -> Scan:
        """The next scan (``newest``: the latest already received, dropping older ones,
        or the next to arrive). Restarts the unit after silence or a lost link; raises
        NoAnswerError after ``recoveries`` failed restarts in a row."""
        failures = 0
        while True:
            try:
                scan = self._next_scan(newest)
            except (LinkLostError, NoAnswerError, NakError) as err:
                failures += 1
                if failures > self.config.recoveries:
                    raise NoAnswerError(f"LMS 200 on {self.url} gave no scan after "
                                        f"{self.config.recoveries} restarts: {err}") from err
                self._recover(err)
                continue
            self.stats.scans += 1
            return scan

    def _next_scan(self, newest: bool) -> Scan:
        if not self.config.streaming:
            reply = self._transact(0x30, b"\x01")
            scan = self._keep_scan(reply, self._reply_stamp)
            self._scans.clear()
            if scan is None:
                raise NoAnswerError(f"{self.url}: polled scan was partial or of the wrong size")
            return scan
        if newest:
            for ev, stamp in self._events_until(time.monotonic()):  # drain what is here
                if isinstance(ev, p.Telegram):
                    self._other(ev, stamp)
                    if ev.code == 0xB0 and len(self._scans) > 1:
                        self.stats.skipped_scans += len(self._scans) - 1
                        self._scans = deque([self._scans[-1]])
        if self._scans:
            return self._scans.popleft()
        deadline = time.monotonic() + self.scan_timeout
        for ev, stamp in self._events_until(deadline):
            if isinstance(ev, p.Telegram):
                self._other(ev, stamp)
                if self._scans:
                    return self._scans.popleft()
        self.stats.timeouts += 1
        raise NoAnswerError(f"no scan from {self.url} for {self.scan_timeout:.2f} s")


    def _recover(self, err: Exception) -> None:
        """Restart after silence (reset unit, wrong baud) or reopen a lost port."""
        self.stats.restarts += 1
        self._scans.clear()
        if isinstance(err, LinkLostError) or self._port is None:
            self._close_port()
            time.sleep(self.config.reconnect_delay)
            self.stats.reconnects += 1
            try:
                self._open()
            except LinkLostError:
                return
        try:
            self._start()
        except (LinkLostError, NoAnswerError, NakError):
            if isinstance(err, LinkLostError):
                self._close_port()

    def scans(self) -> Iterator[Scan]:
        """Scans for as long as the unit delivers them."""
        while True:
            yield self.read_scan()

    def status(self) -> p.Status:
        """The unit's status (31h); works while streaming."""
        return p.decode_status(self._transact(0x31))

    # -- shutdown --------------------------------------------------------------------------
    def close(self) -> None:
        """Stop the stream, leave the unit at 9600 Bd and silent, close the port. Best
        effort: a unit that no longer answers does not keep the port open."""
        if self._port is None:
            return
        try:
            self._mode(0x25)
            if self.baud != 9600:
                self._mode(p.BAUD_CODES[9600])
        except LMS200Error:
            pass
        finally:
            self._close_port()

    def __enter__(self) -> LMS200:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"LMS200({self.url!r}, type={self.type_string!r}, baud={self.baud}, "
                f"variant={self.variant.angle}/{self.variant.resolution / 100})")
