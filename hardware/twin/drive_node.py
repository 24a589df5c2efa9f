"""A simulated CiA 402 drive node on a CAN bus, for the digital twin.

`SimDriveNode` is a `canopen.LocalNode` (its SDO server and NMT slave come from the
library) with the object dictionary of `hardware.drives.dictionary`, and on top:

* the CiA 402 state machine driven by the controlword (0x6040), shown in the statusword
  (0x6041), profile velocity mode (0x6060 = 3) and its ramps (0x6083-0x6085);
* PDOs as the master maps them: RPDOs decoded by their mapping (0x1600...) when NMT
  operational, synchronous TPDOs (0x1800... transmission type 1-240) encoded by theirs;
* heartbeats (0x1017, from the library), a boot-up message on a reset, EMCY on a fault,
  and a consumer of the host's heartbeat (0x1016: fault 0x8130 when it stops);
* a motor model: the velocity follows the target within the ramp, the encoder count
  (0x6064) integrates it; `advance` moves the model by one time step (the twin calls it
  on SYNC, before the TPDOs go out), so the twin's plant time is the bus's SYNC clock;
* injectable faults: `inject_fault(code)`, `lose_heartbeat()`.
"""

from __future__ import annotations

import math
import struct
import threading
import time
from typing import Any

import canopen

from hardware.drives.cia402 import (
    OD,
    STATUS_TARGET_REACHED,
    STATUS_VALUE,
    Mode,
    State,
)
from hardware.drives.dictionary import cia402_dictionary

__all__ = ["SimDriveNode"]

_REMOTE = 1 << 9
_VOLTAGE = 1 << 4
_POWERED = (State.READY_TO_SWITCH_ON, State.SWITCHED_ON, State.OPERATION_ENABLED,
            State.QUICK_STOP_ACTIVE)


class SimDriveNode:
    """A simulated drive at ``node_id`` on ``network`` (a connected `canopen.Network`);
    ``counts_per_rev`` encoder counts per motor revolution, ``velocity_unit_rpm`` motor
    rpm per velocity unit, ``accel_unit_rpm_s`` rpm/s per acceleration unit."""

    def __init__(self, network: canopen.Network, node_id: int, *, counts_per_rev: int = 2000,
                 velocity_unit_rpm: float = 1.0, accel_unit_rpm_s: float = 1.0,
                 name: str = "EPOS 70/10 (simulated)") -> None:
        self.network = network
        self.node_id = node_id
        self.node = canopen.LocalNode(node_id, cia402_dictionary(node_id, name))
        network.add_node(self.node)
        self._counts_per_unit_s = counts_per_rev * velocity_unit_rpm / 60.0
        self._accel_scale = accel_unit_rpm_s / velocity_unit_rpm  # velocity units/s per unit
        self._lock = threading.RLock()
        self.state = State.SWITCH_ON_DISABLED
        self.velocity = 0.0  # velocity units
        self.position = 0.0  # encoder counts
        self.target = 0
        self.error_code = 0
        self.error_register = 0
        self._controlword = 0
        self._rpdo_ids: dict[int, int] = {}  # COB-ID -> RPDO number (0-based)
        self._master: tuple[int, float] | None = None  # (node id, timeout [s])
        self._master_seen: float | None = None
        self.node.add_write_callback(self._on_write)
        self.node.add_read_callback(self._on_read)
        network.subscribe(0, self._on_nmt)
        self._running = True
        self._thread = threading.Thread(target=self._watch_master, daemon=True,
                                        name=f"sim-drive-{node_id}")
        self._thread.start()
        self._boot()

    # -- NMT -------------------------------------------------------------------------------
    def _boot(self) -> None:
        """Boot-up message, then pre-operational (the library's NMT slave)."""
        self.network.send_message(0x700 + self.node_id, bytes([0]))
        self.node.nmt.state = "PRE-OPERATIONAL"

    def _on_nmt(self, can_id: int, data: bytes, timestamp: float) -> None:
        command, target = data[0], data[1]
        if target in (0, self.node_id) and command in (0x81, 0x82):
            self._boot()

    @property
    def operational(self) -> bool:
        """NMT operational (PDOs are exchanged)."""
        return self.node.nmt.state == "OPERATIONAL"

    # -- object dictionary -----------------------------------------------------------------
    def _on_read(self, index: int, subindex: int, od: Any) -> int | None:
        with self._lock:
            if index == OD.STATUSWORD:
                return self.statusword
            if index == OD.POSITION_ACTUAL:
                return int(math.floor(self.position))
            if index == OD.VELOCITY_ACTUAL:
                return round(self.velocity)
            if index == OD.ERROR_CODE:
                return self.error_code
            if index == OD.ERROR_REGISTER:
                return self.error_register
            if index == OD.MODES_OF_OPERATION_DISPLAY:
                return self._value(OD.MODES_OF_OPERATION, 0)
        return None

    def _on_write(self, index: int, subindex: int, od: Any, data: bytes) -> None:
        with self._lock:
            if index == OD.CONTROLWORD:
                self._command(struct.unpack("<H", data)[0])
            elif index == OD.TARGET_VELOCITY:
                self.target = struct.unpack("<i", data)[0]
            elif OD.RPDO1_COMM <= index < OD.RPDO1_COMM + 2 and subindex == 1:
                number = index - OD.RPDO1_COMM
                self._rpdo_ids = {c: n for c, n in self._rpdo_ids.items() if n != number}
                cob_id = struct.unpack("<I", data)[0]
                if not cob_id & 0x80000000:
                    self._rpdo_ids[cob_id & 0x7FF] = number
                    self.network.subscribe(cob_id & 0x7FF, self._on_rpdo)
            elif index == OD.CONSUMER_HEARTBEAT and subindex == 1:
                value = struct.unpack("<I", data)[0]
                master, ms = (value >> 16) & 0x7F, value & 0xFFFF
                self._master = (master, ms / 1000.0) if master and ms else None
                if self._master is not None:
                    self.network.subscribe(0x700 + master, self._on_master_heartbeat)

    def _value(self, index: int, subindex: int) -> int:
        """An object's current value (read callbacks first, then what was written)."""
        obj = self.node.object_dictionary[index]
        if not isinstance(obj, canopen.objectdictionary.ODVariable):
            obj = obj[subindex]
        return obj.decode_raw(self.node.get_data(index, subindex))

    # -- state machine ---------------------------------------------------------------------
    @property
    def statusword(self) -> int:
        """The statusword of the current state (bits 0-6), remote, target reached."""
        word = STATUS_VALUE[self.state] | _REMOTE
        if self.state in _POWERED:
            word |= _VOLTAGE
        if self.state is State.OPERATION_ENABLED and abs(self.velocity - self.target) < 1:
            word |= STATUS_TARGET_REACHED
        return word

    def _command(self, cw: int) -> None:
        s, previous = self.state, self._controlword
        self._controlword = cw
        if s is State.FAULT:
            if cw & 0x80 and not previous & 0x80:
                self.state, self.error_code, self.error_register = State.SWITCH_ON_DISABLED, 0, 0
                self.node.emcy.send(0x0000, 0)  # error reset
            return
        if s is State.FAULT_REACTION_ACTIVE:
            return
        voltage, quick, switch_on, enable = cw & 2, cw & 4, cw & 1, cw & 8
        if not voltage:
            if s is not State.NOT_READY_TO_SWITCH_ON:
                self.state = State.SWITCH_ON_DISABLED
        elif not quick:
            if s is State.OPERATION_ENABLED:
                self.state = State.QUICK_STOP_ACTIVE
            elif s in (State.READY_TO_SWITCH_ON, State.SWITCHED_ON):
                self.state = State.SWITCH_ON_DISABLED
        elif not switch_on:  # shutdown
            if s in (State.SWITCH_ON_DISABLED, State.SWITCHED_ON, State.OPERATION_ENABLED):
                self.state = State.READY_TO_SWITCH_ON
        elif enable:
            if s in (State.READY_TO_SWITCH_ON, State.SWITCHED_ON):
                self.state = State.OPERATION_ENABLED
        elif s in (State.READY_TO_SWITCH_ON, State.OPERATION_ENABLED):  # switch on
            self.state = State.SWITCHED_ON

    # -- PDOs ------------------------------------------------------------------------------
    def _mapping(self, map_index: int) -> list[tuple[int, int, int]]:
        count = self._value(map_index, 0)
        out = []
        for k in range(1, count + 1):
            entry = self._value(map_index, k)
            out.append((entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF))
        return out

    def _on_rpdo(self, can_id: int, data: bytes, timestamp: float) -> None:
        number = self._rpdo_ids.get(can_id)
        if number is None or not self.operational:
            return
        offset = 0
        for index, subindex, bits in self._mapping(OD.RPDO1_MAP + number):
            size = bits // 8
            chunk = bytes(data[offset:offset + size])
            offset += size
            if len(chunk) == size:
                self.node.set_data(index, subindex, chunk)

    def transmit_tpdos(self) -> None:
        """Send the synchronous TPDOs (the twin calls this on SYNC, after `advance`)."""
        if not self.operational:
            return
        for n in range(2):
            cob_id = self._value(OD.TPDO1_COMM + n, 1)
            if cob_id & 0x80000000 or self._value(OD.TPDO1_COMM + n, 2) > 240:
                continue
            payload = bytearray()
            for index, subindex, _ in self._mapping(OD.TPDO1_MAP + n):
                payload += self.node.get_data(index, subindex)
            self.network.send_message(cob_id & 0x7FF, bytes(payload))

    # -- motor -----------------------------------------------------------------------------
    def advance(self, dt: float) -> None:
        """Move the motor model by ``dt`` [s]: the velocity ramps toward the target (zero
        unless operation is enabled in profile velocity mode), the encoder integrates."""
        with self._lock:
            s = self.state
            profile = self._value(OD.MODES_OF_OPERATION, 0) == Mode.PROFILE_VELOCITY
            if s is State.OPERATION_ENABLED and profile:
                target = float(self.target)
                ramp = OD.PROFILE_ACCELERATION if abs(target) > abs(self.velocity) \
                    else OD.PROFILE_DECELERATION
            else:
                target, ramp = 0.0, OD.QUICK_STOP_DECELERATION
            accel = self._value(ramp, 0) * self._accel_scale
            v0, change = self.velocity, target - self.velocity
            t_ramp = abs(change) / accel if accel > 0 else math.inf
            if t_ramp >= dt:
                v1 = v0 + math.copysign(accel * dt, change)
                travelled = 0.5 * (v0 + v1) * dt
            else:
                v1 = target
                travelled = 0.5 * (v0 + v1) * t_ramp + v1 * (dt - t_ramp)
            self.velocity = v1
            self.position += travelled * self._counts_per_unit_s
            if v1 == 0.0 and s is State.QUICK_STOP_ACTIVE:
                self.state = State.SWITCH_ON_DISABLED  # quick stop option code 2
            elif v1 == 0.0 and s is State.FAULT_REACTION_ACTIVE:
                self.state = State.FAULT

    # -- faults ----------------------------------------------------------------------------
    def inject_fault(self, code: int) -> None:
        """A drive fault with error ``code``: fault reaction (quick stop ramp, then
        Fault), EMCY with the code and the error register, 0x603F set."""
        with self._lock:
            if self.state in (State.FAULT, State.FAULT_REACTION_ACTIVE):
                return
            self.error_code = code
            self.error_register = 0x01 | {0x2: 0x02, 0x3: 0x04, 0x4: 0x08, 0x8: 0x10}.get(
                code >> 12, 0)
            self.state = State.FAULT_REACTION_ACTIVE if self.velocity else State.FAULT
        self.node.emcy.send(code, self.error_register)

    def lose_heartbeat(self) -> None:
        """Stop sending heartbeats (a hung node or a broken transceiver)."""
        self.node.nmt.stop_heartbeat()

    def _on_master_heartbeat(self, can_id: int, data: bytes, timestamp: float) -> None:
        self._master_seen = time.monotonic()

    def _watch_master(self) -> None:
        while self._running:
            master, seen = self._master, self._master_seen
            if master is not None and seen is not None and \
                    time.monotonic() - seen > master[1]:
                self._master_seen = None
                self.inject_fault(0x8130)  # life guard / heartbeat error
            time.sleep(0.005)

    def close(self) -> None:
        """Stop the node's threads (its heartbeat and the host-heartbeat watch)."""
        self._running = False
        self.node.nmt.stop_heartbeat()
        self._thread.join(timeout=1.0)
