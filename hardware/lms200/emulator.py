"""A byte-exact emulated LMS 200 served on a pseudo-terminal or a loopback TCP port.

The unit's behaviour is `hardware.lms200.device.Device`; this module gives it a wall
clock (``time_scale`` device seconds per wall second, 1.0 = real baud pacing), a line
(a pty whose slave path any serial program opens, or ``socket://127.0.0.1:PORT``) and a
scan source: a callable, a simulated world (`world_source`), or a recorded CARMEN log
(`log_source`). On a pty the host's baud is read from the line settings, so a host at
the wrong rate gets garbage and is not heard, as on a real wire.
"""

from __future__ import annotations

import array
import contextlib
import errno
import fcntl
import math
import os
import select
import socket
import threading
import time
import tty
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from corridor_env.config import require_positive
from corridor_env.geometry import Pose2D
from hardware.lms200.device import Device, DeviceConfig, DeviceStats, Faults, ScanFunction

__all__ = ["Emulator", "EmulatorConfig", "Faults", "DeviceConfig", "world_source", "log_source"]

_TCGETS2 = 0x802C542A  # Linux ioctl: struct termios2, c_ospeed at int index 10
_TICK = 0.002  # longest sleep of the serving loop [s, wall]


@dataclass(frozen=True, slots=True)
class EmulatorConfig:
    """Serving options: ``time_scale`` device seconds per wall second (pacing and scan
    rate speed up by it; 1.0 is real time); ``receive_gap`` [s, wall] longest pause inside
    a host telegram before the unit drops it (6 ms on the real unit)."""

    time_scale: float = 1.0
    receive_gap: float = 0.006

    def __post_init__(self) -> None:
        require_positive(self, "time_scale", "receive_gap")


class _Link:
    """One end of the line: a file descriptor plus how to read the host's baud."""

    def __init__(self, fd: int, host_baud: Callable[[], int | None]) -> None:
        self.fd = fd
        self.host_baud = host_baud


class Emulator:
    """An emulated LMS 200 fed by ``source(angles, t)`` -> ranges [m].

    ``with Emulator(src) as emu: url = emu.serve_pty()`` (or ``serve_tcp()``); the
    device then answers until ``close()``. ``stats`` counts what it sent and what the
    faults did. One line at a time, like the real unit's one serial port.
    """

    def __init__(self, source: ScanFunction, *, device: DeviceConfig | None = None,
                 faults: Faults | None = None, config: EmulatorConfig | None = None,
                 rng: np.random.Generator | None = None) -> None:
        self.config = config or EmulatorConfig()
        self.device = Device(source, device, faults, rng)
        self._lock = threading.Lock()
        self._stop_r, self._stop_w = os.pipe()
        self._thread: threading.Thread | None = None
        self._fds: list[int] = []
        self._sockets: list[socket.socket] = []
        self._t0 = time.monotonic()
        self.url: str | None = None

    @property
    def stats(self) -> DeviceStats:
        """Counters of the emulated unit."""
        return self.device.stats

    def now(self) -> float:
        """Device time [s]."""
        return (time.monotonic() - self._t0) * self.config.time_scale

    # -- serving -------------------------------------------------------------------------
    def serve_pty(self) -> str:
        """Serve on a new pseudo-terminal; returns the slave's device path."""
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo or line editing: the line carries raw bytes
        os.set_blocking(master, False)
        self._fds += [master, slave]  # holding the slave keeps the master readable

        def host_baud() -> int | None:
            buf = array.array("i", [0] * 11)
            try:
                fcntl.ioctl(master, _TCGETS2, buf)
            except OSError:
                return None
            return buf[10]

        self.url = os.ttyname(slave)
        self._start(lambda: _Link(master, host_baud), reconnect=None)
        return self.url

    def serve_tcp(self, port: int = 0) -> str:
        """Serve raw TCP on 127.0.0.1:``port`` (0 = any free port); returns
        ``socket://...``. A raw socket carries no baud, so the unit assumes the host
        matches (use `serve_rfc2217` or `serve_pty` to emulate baud mismatches); after the
        link-drop fault, or when a client leaves, the next connection is accepted."""
        server = socket.create_server(("127.0.0.1", port))
        self._sockets.append(server)
        self.url = f"socket://127.0.0.1:{server.getsockname()[1]}"

        def accept() -> _Link | None:
            ready, _, _ = select.select([server, self._stop_r], [], [], None)
            if self._stop_r in ready:
                return None
            conn, _ = server.accept()
            conn.setblocking(False)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            return _Link(conn.detach(), lambda: None)

        self._start(accept, reconnect=accept)
        return self.url

    def serve_rfc2217(self, port: int = 0) -> str:
        """Serve as an RFC 2217 serial server on 127.0.0.1:``port`` (0 = any free port);
        returns ``rfc2217://...``. pyserial's PortManager applies the client's baud to
        the emulator's pty, so baud mismatches are emulated as on a pty."""
        import serial
        import serial.rfc2217

        tty_path = self.serve_pty()
        server = socket.create_server(("127.0.0.1", port))
        self._sockets.append(server)
        url = f"rfc2217://127.0.0.1:{server.getsockname()[1]}"

        class PtyLine(serial.Serial):
            """A pty has no modem lines: they read low, and RTS/DTR writes are ignored."""

            cts = dsr = ri = cd = property(lambda self: False)

            def _update_rts_state(self) -> None:
                pass

            def _update_dtr_state(self) -> None:
                pass

        def bridge() -> None:
            line = PtyLine(tty_path, timeout=0.02)
            try:
                while True:
                    ready, _, _ = select.select([server, self._stop_r], [], [])
                    if self._stop_r in ready:
                        return
                    conn, _ = server.accept()
                    with conn:
                        self._bridge_one(line, conn, serial.rfc2217.PortManager)
            finally:
                line.close()

        threading.Thread(target=bridge, name="lms200-rfc2217", daemon=True).start()
        self.url = url
        return url

    def _bridge_one(self, line: Any, conn: socket.socket, manager_cls: Any) -> None:
        """Carry one RFC 2217 client's bytes to the pty and back until it disconnects."""
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

        class _Writer:
            def write(self, data: bytes) -> None:
                with contextlib.suppress(OSError):
                    conn.sendall(data)

        manager = manager_cls(line, _Writer())
        done = threading.Event()

        def to_client() -> None:
            while not done.is_set():
                try:
                    data = line.read(line.in_waiting or 1)
                except OSError:  # a purge raced the read: the pty itself is still there
                    continue
                try:
                    if data:
                        conn.sendall(b"".join(manager.escape(data)))
                except OSError:
                    return

        reader = threading.Thread(target=to_client, daemon=True)
        reader.start()
        try:
            while True:
                ready, _, _ = select.select([conn, self._stop_r], [], [])
                if self._stop_r in ready:
                    return
                data = conn.recv(4096)
                if not data:
                    return
                line.write(b"".join(manager.filter(data)))
        except OSError:
            return
        finally:
            done.set()
            reader.join(timeout=1.0)

    def _start(self, first: Callable[[], _Link | None],
               reconnect: Callable[[], _Link | None] | None) -> None:
        if self._thread is not None:
            raise RuntimeError("this emulator already serves a line; make another Emulator")
        self._thread = threading.Thread(target=self._serve, args=(first, reconnect),
                                        name="lms200-emulator", daemon=True)
        self._thread.start()

    def _serve(self, first: Callable[[], _Link | None],
               reconnect: Callable[[], _Link | None] | None) -> None:
        link = first()
        while link is not None:
            dropped = self._run_link(link)
            if reconnect is None:
                if not dropped:
                    return
                self._deaf_and_mute(link)
                continue
            os.close(link.fd)
            if dropped and self._sleep(self.device.faults.link_down_s):
                return
            link = reconnect()

    def _sleep(self, seconds: float) -> bool:
        """Wait, or return True at once when the emulator is being closed."""
        ready, _, _ = select.select([self._stop_r], [], [], seconds)
        return bool(ready)

    def _deaf_and_mute(self, link: _Link) -> None:
        """A pulled cable on a pty: swallow host bytes, send nothing, for a while."""
        end = time.monotonic() + self.device.faults.link_down_s
        while (left := end - time.monotonic()) > 0:
            ready, _, _ = select.select([link.fd, self._stop_r], [], [], left)
            if self._stop_r in ready:
                return
            with contextlib.suppress(OSError):
                os.read(link.fd, 4096)
        with self._lock:
            self.device.transmit(self.now())  # what it sent meanwhile is lost

    def _run_link(self, link: _Link) -> bool:
        """Serve one connection; True when the link-drop fault ended it."""
        device = self.device
        last_rx = 0.0
        while True:
            with self._lock:
                now = self.now()
                out = device.transmit(now, link.host_baud())
                if device.link_down_request:
                    device.link_down_request = False
                    return True
                wait = (device.next_event(now) - now) / self.config.time_scale
            if out and not self._write(link.fd, out):
                return False
            timeout = min(max(wait, 0.0), _TICK)
            ready, _, _ = select.select([link.fd, self._stop_r], [], [], timeout)
            if self._stop_r in ready:
                return False
            if link.fd in ready:
                try:
                    data = os.read(link.fd, 4096)
                except BlockingIOError:
                    continue
                except OSError:
                    return False
                if not data:
                    return False  # the TCP client went away
                wall = time.monotonic()
                with self._lock:
                    if wall - last_rx > self.config.receive_gap:
                        device.drop_partial()
                    last_rx = wall
                    now = self.now()
                    baud = link.host_baud()
                    out = device.transmit(now, baud)  # the line up to the moment of arrival
                    device.receive(data, now, baud)
                if out and not self._write(link.fd, out):
                    return False

    @staticmethod
    def _write(fd: int, data: bytes) -> bool:
        """Write what the line takes; bytes a full buffer refuses are lost (an overrun)."""
        try:
            os.write(fd, data)
        except BlockingIOError:
            pass
        except OSError as err:
            return err.errno not in (errno.EPIPE, errno.ECONNRESET, errno.EIO)
        return True

    def close(self) -> None:
        """Stop serving and release the line."""
        os.write(self._stop_w, b"x")
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        for fd in self._fds + [self._stop_r, self._stop_w]:
            with contextlib.suppress(OSError):
                os.close(fd)
        for sock in self._sockets:
            sock.close()
        self._fds, self._sockets = [], []

    def __enter__(self) -> Emulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# -- scan sources ------------------------------------------------------------------------


def world_source(world: Any, pose: Pose2D | Callable[[float], Pose2D],
                 max_range: float = 81.82) -> ScanFunction:
    """Exact ranges [m] ray-cast in a simulated world from sensor ``pose`` (a Pose2D or
    ``pose(t)``, world frame); nothing within ``max_range`` -> +inf. ``world`` is a
    `corridor_env.world.World` (anything with ``cast_pose``), a Scenario, or a scenario
    name / TOML path (its nominal layout)."""
    if not hasattr(world, "cast_pose"):
        from corridor_env import scenarios
        from corridor_env.world import World

        world = World(scenarios.load(world))
    pose_at = pose if callable(pose) else (lambda t: pose)

    def source(angles: NDArray[np.float64], t: float) -> NDArray[np.float64]:
        return world.cast_pose(pose_at(t), angles, max_range)

    return source


def log_source(log: Any, loop: bool = True) -> ScanFunction:
    """Replay a CARMEN log's scans (a path or `hardware.logs.CarmenLog`) one per
    completed scan, mapped by beam angle; a beam the log did not record is nan."""
    from hardware.logs import CarmenLog, read_carmen

    if not isinstance(log, CarmenLog):
        log = read_carmen(log)
    scans = [item.scan for item in log.replay()]
    if not scans:
        raise ValueError("log_source: the log holds no laser scans")
    state = {"i": 0}

    def source(angles: NDArray[np.float64], t: float) -> NDArray[np.float64]:
        i = state["i"]
        if i >= len(scans):
            if not loop:
                return np.full(angles.shape, np.inf)
            i = 0
        state["i"] = i + 1
        s = scans[i]
        idx = np.rint((angles - s.angle_min) / s.angle_increment).astype(np.int64)
        near = (idx >= 0) & (idx < s.n_beams)
        near &= np.abs(s.angle_min + idx * s.angle_increment - angles) < s.angle_increment / 2 + 1e-9
        out = np.full(angles.shape, math.nan)
        out[near] = s.ranges[idx[near]]
        return out

    return source
