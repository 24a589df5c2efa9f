"""One CiA 402 drive on a CANopen network, through the `canopen` library.

`Drive` configures a node (heartbeats, profile velocity mode, ramps, PDO mapping), walks
the CiA 402 state machine to Operation Enabled, sends target velocities by RPDO and keeps
what the node reports: TPDO feedback (statusword, error register, velocity, position),
heartbeats and EMCY messages. It holds no thread; `hardware.drives.pair.DrivePair`
watches it.

PDO mapping (all in the pre-defined connection set's COB-IDs):

* RPDO1 (0x200 + id, asynchronous): controlword 0x6040, target velocity 0x60FF;
* TPDO1 (0x180 + id, every SYNC): statusword 0x6041, error register 0x1001,
  velocity actual 0x606C;
* TPDO2 (0x280 + id, every SYNC): position actual 0x6064.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import can
import canopen
from canopen.sdo.exceptions import SdoAbortedError, SdoCommunicationError

from hardware.drives.cia402 import (
    COMMAND_FOR,
    OD,
    Command,
    Mode,
    State,
    error_meaning,
    state_of,
)
from hardware.drives.config import DrivesConfig, DriveSpec
from hardware.drives.dictionary import cia402_dictionary

__all__ = ["Drive", "DriveError", "Feedback", "Fault"]

_LINK_ERRORS = (SdoAbortedError, SdoCommunicationError, can.CanError, OSError)


class DriveError(RuntimeError):
    """A drive could not be reached, configured or enabled; the message names it."""


@dataclass(frozen=True)
class Fault:
    """Why a drive stopped: ``drive`` (its name and node), ``code`` (EMCY / 0x603F error
    code, None for a lost heartbeat), what it means."""

    drive: str
    code: int | None
    meaning: str

    def __str__(self) -> str:
        code = "" if self.code is None else f" error 0x{self.code:04X}"
        return f"{self.drive}{code}: {self.meaning}"


@dataclass(frozen=True)
class Feedback:
    """One TPDO sample: ``statusword``, ``error_register``, ``velocity`` (velocity units)
    and ``position`` (encoder counts), host ``stamp`` [s, monotonic]."""

    statusword: int
    error_register: int
    velocity: int
    position: int
    stamp: float

    @property
    def state(self) -> State:
        """The drive state the statusword shows."""
        return state_of(self.statusword)


class Drive:
    """The drive ``spec`` on ``network`` (a connected `canopen.Network`)."""

    def __init__(self, network: canopen.Network, spec: DriveSpec, config: DrivesConfig) -> None:
        self.spec = spec
        self.config = config
        self.label = f"{spec.name} drive (node {spec.node_id})"
        self.node = canopen.RemoteNode(spec.node_id, cia402_dictionary(spec.node_id))
        network.add_node(self.node)
        self.node.sdo.RESPONSE_TIMEOUT = config.sdo_timeout_s
        self._lock = threading.Lock()
        self._tpdo: dict[int, tuple[bytes, float]] = {}
        self._counts: dict[int, int] = {}
        self.fault: Fault | None = None
        self.heartbeat_at: float | None = None
        self.heartbeat_state: int | None = None
        self.started_at: float | None = None  # when NMT start was sent [s, monotonic]
        self.mapped = False  # the PDOs are configured
        self.node.emcy.add_callback(self._on_emcy)
        self.node.nmt.add_heartbeat_callback(self._on_heartbeat)

    # -- what the node sends ---------------------------------------------------------------
    def _on_emcy(self, entry: canopen.emcy.EmcyError) -> None:
        if entry.code & 0xFF00 == 0:  # error reset / no error
            return
        with self._lock:
            if self.fault is None:
                self.fault = Fault(self.label, entry.code, error_meaning(entry.code))

    def _on_heartbeat(self, state: int) -> None:
        with self._lock:
            self.heartbeat_at = time.monotonic()
            self.heartbeat_state = state

    def _on_tpdo(self, pdo: canopen.pdo.PdoMap) -> None:
        with self._lock:
            self._tpdo[pdo.cob_id] = (bytes(pdo.data), time.monotonic())
            self._counts[pdo.cob_id] = self._counts.get(pdo.cob_id, 0) + 1

    @property
    def samples(self) -> int:
        """Complete TPDO samples received so far (the fewer of TPDO1 and TPDO2)."""
        with self._lock:
            return min(self._counts.values()) if len(self._counts) == 2 else 0

    def feedback(self) -> Feedback:
        """The newest TPDO values; DriveError before any arrived."""
        with self._lock:
            if len(self._tpdo) < 2:
                raise DriveError(f"{self.label}: no TPDO received yet")
            t1 = self.node.tpdo[1]
            t2 = self.node.tpdo[2]
            (d1, s1), (d2, s2) = self._tpdo[t1.cob_id], self._tpdo[t2.cob_id]
        status = int.from_bytes(d1[0:2], "little")
        register = d1[2]
        velocity = int.from_bytes(d1[3:7], "little", signed=True)
        position = int.from_bytes(d2[0:4], "little", signed=True)
        return Feedback(status, register, velocity, position, max(s1, s2))

    # -- set-up ----------------------------------------------------------------------------
    def _sdo(self, index: int, sub: int | None = None) -> canopen.sdo.Variable:
        obj = self.node.sdo[index]
        return obj if sub is None else obj[sub]

    def write(self, index: int, value: int, sub: int | None = None) -> None:
        """SDO download; DriveError naming the drive and object on failure."""
        try:
            self._sdo(index, sub).raw = value
        except _LINK_ERRORS as err:
            where = f"0x{index:04X}" + ("" if sub is None else f":{sub}")
            raise DriveError(f"{self.label}: writing {where} failed: {err}") from None

    def read(self, index: int, sub: int | None = None) -> int | str:
        """SDO upload; DriveError naming the drive and object on failure."""
        try:
            return self._sdo(index, sub).raw
        except _LINK_ERRORS as err:
            where = f"0x{index:04X}" + ("" if sub is None else f":{sub}")
            raise DriveError(f"{self.label}: reading {where} failed: {err}") from None

    def configure(self) -> None:
        """Pre-operational, then heartbeats, profile velocity mode, ramps, PDO mapping;
        then NMT start."""
        cfg, wheel = self.config, self.config.wheel
        self.node.nmt.state = "PRE-OPERATIONAL"
        self.write(OD.PRODUCER_HEARTBEAT, round(cfg.heartbeat_period_s * 1000))
        self.write(OD.CONSUMER_HEARTBEAT, (cfg.master_node_id << 16)
                   | round(cfg.master_timeout_s * 1000), 1)
        self.write(OD.MODES_OF_OPERATION, int(Mode.PROFILE_VELOCITY))
        self.write(OD.PROFILE_ACCELERATION, wheel.accel_to_units(cfg.max_wheel_accel))
        self.write(OD.PROFILE_DECELERATION, wheel.accel_to_units(cfg.max_wheel_accel))
        self.write(OD.QUICK_STOP_DECELERATION, wheel.accel_to_units(cfg.quick_stop_decel))
        self._map_pdos()
        self.node.nmt.state = "OPERATIONAL"
        self.started_at = time.monotonic()

    def _map_pdos(self) -> None:
        node_id = self.spec.node_id
        layout = (
            (self.node.rpdo[1], 0x200, 255, (OD.CONTROLWORD, OD.TARGET_VELOCITY)),
            (self.node.rpdo[2], 0x300, 255, ()),
            (self.node.tpdo[1], 0x180, 1, (OD.STATUSWORD, OD.ERROR_REGISTER, OD.VELOCITY_ACTUAL)),
            (self.node.tpdo[2], 0x280, 1, (OD.POSITION_ACTUAL,)),
        )
        try:
            for pdo, base, trans_type, objects in layout:
                pdo.clear()
                for index in objects:
                    pdo.add_variable(index)
                pdo.cob_id = base + node_id
                pdo.trans_type = trans_type
                pdo.enabled = bool(objects)
                pdo.save()
        except _LINK_ERRORS as err:
            raise DriveError(f"{self.label}: PDO mapping refused: {err}") from None
        for pdo in (self.node.tpdo[1], self.node.tpdo[2]):
            pdo.add_callback(self._on_tpdo)
        self.mapped = True

    def state(self) -> State:
        """The drive state, read by SDO."""
        return state_of(int(self.read(OD.STATUSWORD)))

    def enable(self) -> None:
        """Walk the state machine to Operation Enabled (a fault is reset on the way)."""
        deadline = time.monotonic() + self.config.state_timeout_s
        self.write(OD.TARGET_VELOCITY, 0)
        previous = None
        while (state := self.state()) is not State.OPERATION_ENABLED:
            if time.monotonic() > deadline:
                raise DriveError(f"{self.label}: stuck in state '{state.value}' on the way to "
                                 "operation enabled")
            if state is State.FAULT and previous is State.FAULT:
                code = int(self.read(OD.ERROR_CODE))
                raise DriveError(f"{self.label}: fault reset failed, error 0x{code:04X}: "
                                 f"{error_meaning(code)}")
            command = COMMAND_FOR.get(state)
            if command is not None and state is not previous:
                if state is State.FAULT:
                    self.write(OD.CONTROLWORD, 0)  # a fault reset needs a rising bit 7
                self.write(OD.CONTROLWORD, int(command))
            previous = state
            time.sleep(0.002)
        with self._lock:
            self.fault = None

    # -- commands --------------------------------------------------------------------------
    def send(self, controlword: int, velocity_units: int) -> None:
        """One RPDO1: ``controlword`` and target velocity [velocity units]. Raises the
        python-can error when the frame cannot be sent; DriveError before the PDOs are
        mapped."""
        if not self.mapped:
            raise DriveError(f"{self.label}: not configured, no RPDO to send")
        pdo = self.node.rpdo[1]
        pdo[OD.CONTROLWORD].raw = controlword
        pdo[OD.TARGET_VELOCITY].raw = velocity_units
        pdo.transmit()

    def error_code(self) -> int:
        """The drive's error code (0x603F), by SDO."""
        return int(self.read(OD.ERROR_CODE))

    def disable(self) -> None:
        """Disable voltage (controlword 0), by SDO; best effort, errors ignored."""
        try:
            self._sdo(OD.CONTROLWORD).raw = int(Command.DISABLE_VOLTAGE)
        except _LINK_ERRORS:
            pass
