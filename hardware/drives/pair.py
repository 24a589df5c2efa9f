"""The robot's two wheel drives, kept safe: `DrivePair`.

Start-up walks both drives to Operation Enabled in profile velocity mode. Then
`command` sends left/right wheel speeds [m/s] (clipped, ramped by the acceleration limit)
and `sync` sends a SYNC, collects both drives' TPDOs and advances the wheel odometry.

A watchdog thread sends the host's heartbeat and trips when

* no command came for ``watchdog_s`` (the loop stalled, or a laser stopped delivering
  and so the loop sent nothing),
* a drive reported a fault (EMCY, or a fault in its statusword),
* a drive's heartbeat stopped for ``heartbeat_timeout_s`` or left NMT operational,
* a frame could not be sent (bus off).

A trip commands zero velocity and then quick stop on every drive, and every later call
raises `DriveFault` naming the drive, its error code and what it means. `close` (also on
Ctrl-C or any exception, as a context manager) does the same and disables the drives.
When the bus itself is gone the host cannot stop anything: each drive watches the host's
heartbeat (0x1016) and stops by itself.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import can
import canopen

from corridor_env.geometry import Pose2D
from corridor_env.platform import PlatformFault
from hardware.drives.cia402 import SYNC_ID, Command, State, error_meaning
from hardware.drives.config import DrivesConfig
from hardware.drives.drive import Drive, DriveError, Feedback
from hardware.drives.odometry import WheelOdometry

__all__ = ["DrivePair", "DriveFault", "Wheels"]

_TICK = 0.005  # watchdog period [s]


class DriveFault(PlatformFault):
    """The drives were stopped: the message names the drive and why, in one line."""


@dataclass(frozen=True)
class Wheels:
    """One synchronised sample of both drives: wheel surface ``speeds`` (left, right)
    [m/s], the ``odometry`` pose, the ``feedback`` of each drive, and ``can_s`` [s] the
    wall time from the SYNC until both drives had answered."""

    speeds: tuple[float, float]
    odometry: Pose2D
    feedback: tuple[Feedback, Feedback]
    can_s: float


class DrivePair:
    """The left and right drive of ``config`` on ``network`` (a connected
    `canopen.Network`); ``bus`` names the bus in messages (e.g. ``socketcan:can0``)."""

    def __init__(self, network: canopen.Network, config: DrivesConfig | None = None, *,
                 bus: str = "CAN") -> None:
        self.config = config or DrivesConfig()
        self.network = network
        self.bus = bus
        self.drives = tuple(Drive(network, spec, self.config) for spec in self.config.drives)
        self.odometry = WheelOdometry(self.config)
        self._lock = threading.Lock()
        self._fault: str | None = None
        self.tripped_at: float | None = None  # monotonic time of the trip
        self._last_command: float | None = None
        self._speeds = (0.0, 0.0)
        self._running = threading.Event()
        self._thread: threading.Thread | None = None
        self._next_heartbeat = 0.0

    # -- start-up ----------------------------------------------------------------------------
    def start(self) -> None:
        """Configure both drives, start the watchdog, enable both; on any failure the
        drives are stopped and disabled and `DriveFault` names the problem."""
        try:
            for drive in self.drives:
                drive.configure()
            self._running.set()
            self._thread = threading.Thread(target=self._watch, name="drives-watchdog",
                                            daemon=True)
            self._thread.start()
            self._wait_heartbeats()
            for drive in self.drives:
                drive.enable()
        except (DriveError, can.CanError, canopen.nmt.NmtError) as err:
            self.close()
            raise DriveFault(f"drives on {self.bus} did not start: {err}") from None

    def _wait_heartbeats(self) -> None:
        deadline = time.monotonic() + self.config.heartbeat_timeout_s + self.config.state_timeout_s
        for drive in self.drives:
            while drive.heartbeat_at is None:
                if time.monotonic() > deadline:
                    raise DriveError(f"{drive.label}: no heartbeat (is it powered and on "
                                     f"{self.bus}?)")
                time.sleep(_TICK)

    # -- the loop's side ---------------------------------------------------------------------
    @property
    def fault(self) -> str | None:
        """Why the drives were stopped, or None."""
        return self._fault

    def _check(self) -> None:
        if self._fault is not None:
            raise DriveFault(self._fault)

    def command(self, left: float, right: float) -> tuple[float, float]:
        """Send wheel surface speeds [m/s], clipped to the speed limit and ramped by the
        acceleration limit over one control period; returns what was sent."""
        self._check()
        cfg = self.config
        step = cfg.max_wheel_accel * cfg.control_period_s
        sent = []
        for target, previous in zip((left, right), self._speeds, strict=True):
            target = min(max(float(target), -cfg.max_wheel_speed), cfg.max_wheel_speed)
            sent.append(min(max(target, previous - step), previous + step))
        with self._lock:
            self._last_command = time.monotonic()
        try:
            for drive, speed in zip(self.drives, sent, strict=True):
                sign = -1 if drive.spec.invert else 1
                drive.send(int(Command.ENABLE_OPERATION), sign * cfg.wheel.speed_to_units(speed))
        except can.CanError as err:
            self.trip(self._bus_down(err))
            self._check()
        self._speeds = (sent[0], sent[1])
        return self._speeds

    def sync(self) -> Wheels:
        """SYNC, then both drives' TPDOs; advances and returns the odometry."""
        self._check()
        before = [d.samples for d in self.drives]
        t0 = time.monotonic()
        try:
            self.network.send_message(SYNC_ID, b"")
        except can.CanError as err:
            self.trip(self._bus_down(err))
            self._check()
        deadline = t0 + self.config.pdo_timeout_s
        for drive, count in zip(self.drives, before, strict=True):
            while drive.samples <= count:
                if self._fault is not None:
                    self._check()
                if time.monotonic() > deadline:
                    self.trip(f"{drive.label}: no TPDO within {self.config.pdo_timeout_s:.2f} s "
                              "of the SYNC")
                    self._check()
                time.sleep(0.0002)
        can_s = time.monotonic() - t0
        feedback = tuple(d.feedback() for d in self.drives)
        for drive, fb in zip(self.drives, feedback, strict=True):
            if fb.state in (State.FAULT, State.FAULT_REACTION_ACTIVE):
                self.trip(str(drive.fault) if drive.fault else self._fault_of(drive))
        self._check()
        wheel = self.config.wheel
        speeds = tuple((-1 if d.spec.invert else 1) * wheel.units_to_speed(fb.velocity)
                       for d, fb in zip(self.drives, feedback, strict=True))
        pose = self.odometry.update(feedback[0].position, feedback[1].position)
        return Wheels((speeds[0], speeds[1]), pose, (feedback[0], feedback[1]), can_s)

    def _fault_of(self, drive: Drive) -> str:
        try:
            code = drive.error_code()
        except DriveError as err:
            return f"{drive.label}: fault (error code unreadable: {err})"
        return f"{drive.label} error 0x{code:04X}: {error_meaning(code)}"

    def _bus_down(self, err: Exception) -> str:
        return (f"CAN bus {self.bus}: cannot send ({err}); bus off or unplugged: the drives "
                f"stop by themselves {self.config.master_timeout_s:.2f} s after the host's "
                "last heartbeat")

    # -- safety ------------------------------------------------------------------------------
    def trip(self, reason: str) -> None:
        """Stop: zero velocity, then quick stop, on every drive; later calls raise
        `DriveFault` with ``reason``. The first reason is kept."""
        with self._lock:
            if self._fault is not None:
                return
            self._fault = reason
            self.tripped_at = time.monotonic()
        for command in (Command.ENABLE_OPERATION, Command.QUICK_STOP):
            for drive in self.drives:
                try:
                    drive.send(int(command), 0)
                except (can.CanError, DriveError):
                    pass  # the bus is gone (the drives' own heartbeat watch stops them),
                    # or the drive was never configured (it is not enabled either)
        self._speeds = (0.0, 0.0)

    def _watch(self) -> None:
        cfg = self.config
        while self._running.is_set():
            now = time.monotonic()
            if now >= self._next_heartbeat:
                self._next_heartbeat = now + cfg.master_heartbeat_s
                try:
                    self.network.send_message(0x700 + cfg.master_node_id, bytes([0x05]))
                except can.CanError as err:
                    self.trip(self._bus_down(err))
            if self._fault is None:
                reason = self._problem(now)
                if reason is not None:
                    self.trip(reason)
            time.sleep(_TICK)

    def _problem(self, now: float) -> str | None:
        cfg = self.config
        with self._lock:
            last = self._last_command
        if last is not None and now - last > cfg.watchdog_s:
            return (f"watchdog: no wheel command for {now - last:.2f} s (limit "
                    f"{cfg.watchdog_s:.2f} s)")
        for drive in self.drives:
            if drive.fault is not None:
                return str(drive.fault)
            beat = drive.heartbeat_at
            if beat is not None and now - beat > cfg.heartbeat_timeout_s:
                return (f"{drive.label}: heartbeat lost (none for {now - beat:.2f} s, limit "
                        f"{cfg.heartbeat_timeout_s:.2f} s)")
            settled = drive.started_at is not None and beat is not None and \
                beat > drive.started_at + 2 * cfg.heartbeat_period_s  # not one sent before
            if settled and drive.heartbeat_state != 0x05:
                state = canopen.nmt.NMT_STATES.get(drive.heartbeat_state, drive.heartbeat_state)
                return f"{drive.label}: left NMT operational (heartbeat says {state})"
        return None

    def close(self) -> None:
        """Stop (if not stopped already), disable both drives, stop the watchdog."""
        self.trip("drives closed")
        self._running.clear()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        for drive in self.drives:
            drive.disable()

    def __enter__(self) -> DrivePair:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
