"""A CiA 402 drive node written for the tests from CiA 301 / CiA 402 alone, on raw
python-can frames: it shares no code with `hardware.drives` or the twin (no canopen, no
project imports), so `hardware.drives` is checked against the standard, not against
itself.

Implemented: expedited SDO upload/download (aborts for unknown objects and read-only
writes), NMT (start, stop, pre-operational, resets with a boot-up message), the
heartbeat producer (0x1017), RPDO1 and synchronous TPDO1/TPDO2 by their mapping
(0x1400/0x1600, 0x1800/0x1A00), EMCY, and the CiA 402 state machine with profile
velocity mode; the motor follows the target at once and the encoder integrates it per
SYNC over a fixed 0.1 s.
"""

from __future__ import annotations

import struct
import threading
import time

import can

U8, U16, U32, I8, I16, I32 = ("B", 1), ("H", 2), ("I", 4), ("b", 1), ("h", 2), ("i", 4)
RO, RW = False, True


class Node:
    """One drive at ``node_id`` on the virtual bus ``channel``."""

    def __init__(self, channel: str, node_id: int, counts_per_rev: int = 2000) -> None:
        self.id = node_id
        self.counts_per_unit_s = counts_per_rev / 60.0  # velocity unit: 1 rpm
        n = node_id
        self.od: dict[tuple[int, int], list] = {  # (index, sub): [value, type, writable]
            (0x1000, 0): [0x00020192, U32, RO], (0x1001, 0): [0, U8, RO],
            (0x1016, 1): [0, U32, RW], (0x1017, 0): [0, U16, RW],
            (0x1018, 1): [0xFB, U32, RO], (0x1018, 2): [0x1234, U32, RO],
            (0x1018, 3): [0x2100, U32, RO], (0x1018, 4): [4711, U32, RO],
            (0x603F, 0): [0, U16, RO], (0x6040, 0): [0, U16, RW], (0x6041, 0): [0x0040, U16, RO],
            (0x6060, 0): [0, I8, RW], (0x6061, 0): [0, I8, RO], (0x6064, 0): [0, I32, RO],
            (0x606C, 0): [0, I32, RO], (0x6083, 0): [0, U32, RW], (0x6084, 0): [0, U32, RW],
            (0x6085, 0): [0, U32, RW], (0x60FF, 0): [0, I32, RW],
        }
        for k, (comm, mapping, cob) in enumerate(((0x1400, 0x1600, 0x200), (0x1401, 0x1601, 0x300),
                                                  (0x1800, 0x1A00, 0x180), (0x1801, 0x1A01, 0x280))):
            self.od[(comm, 1)] = [cob + n, U32, RW]
            self.od[(comm, 2)] = [255, U8, RW]
            self.od[(comm, 3)] = [0, U16, RW]
            self.od[(comm, 5)] = [0, U16, RW]
            self.od[(mapping, 0)] = [0, U8, RW]
            for sub in range(1, 9):
                self.od[(mapping, sub)] = [0, U32, RW]
            del k
        self.nmt = "pre-operational"
        self.state = "switch on disabled"
        self.position = 0.0
        self.controlwords: list[int] = []
        self.lock = threading.Lock()
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.running = True
        self.silent = False  # stop heartbeats when True
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.beat = threading.Thread(target=self._heartbeat, daemon=True)
        self.thread.start()
        self.beat.start()
        self._send(0x700 + n, b"\x00")  # boot-up

    # -- frames ----------------------------------------------------------------------------
    def _send(self, cob: int, data: bytes) -> None:
        self.bus.send(can.Message(arbitration_id=cob, data=data, is_extended_id=False))

    def _serve(self) -> None:
        while self.running:
            msg = self.bus.recv(0.01)
            if msg is None:
                continue
            with self.lock:
                self._on(msg.arbitration_id, bytes(msg.data))

    def _heartbeat(self) -> None:
        codes = {"pre-operational": 0x7F, "operational": 0x05, "stopped": 0x04}
        while self.running:
            period = self.od[(0x1017, 0)][0] / 1000.0
            if period > 0 and not self.silent:
                self._send(0x700 + self.id, bytes([codes[self.nmt]]))
                time.sleep(period)
            else:
                time.sleep(0.01)

    def _on(self, cob: int, data: bytes) -> None:
        if cob == 0x000 and data[1] in (0, self.id):
            self._nmt(data[0])
        elif cob == 0x600 + self.id:
            self._sdo(data)
        elif cob == 0x080 and self.nmt == "operational":
            self._sync()
        elif self.nmt == "operational" and cob == self.od[(0x1400, 1)][0] & 0x7FF:
            self._rpdo(data)

    def _nmt(self, cs: int) -> None:
        if cs == 0x01:
            self.nmt = "operational"
        elif cs == 0x02:
            self.nmt = "stopped"
        elif cs == 0x80:
            self.nmt = "pre-operational"
        elif cs in (0x81, 0x82):
            self.nmt = "pre-operational"
            self._send(0x700 + self.id, b"\x00")

    # -- SDO (expedited only) --------------------------------------------------------------
    def _sdo(self, data: bytes) -> None:
        ccs = data[0] >> 5
        index, sub = struct.unpack_from("<HB", data, 1)
        head = data[1:4]
        entry = self.od.get((index, sub))
        if entry is None:
            return self._abort(head, 0x06020000 if not any(i == index for i, _ in self.od)
                               else 0x06090011)
        value, (fmt, size), writable = entry
        if ccs == 2:  # initiate upload
            raw = struct.pack("<" + fmt, self._read(index, sub))
            cmd = 0x43 | ((4 - size) << 2)
            self._send(0x580 + self.id, bytes([cmd]) + head + raw.ljust(4, b"\x00"))
        elif ccs == 1:  # initiate download
            if not data[0] & 0x02:
                return self._abort(head, 0x05040001)  # only expedited here
            n = 4 - ((data[0] >> 2) & 3) if data[0] & 0x01 else 4
            if not writable:
                return self._abort(head, 0x06010002)
            if n != size:
                return self._abort(head, 0x06070010)
            self._write(index, sub, struct.unpack("<" + fmt, data[4:4 + size])[0])
            self._send(0x580 + self.id, bytes([0x60]) + head + b"\x00" * 4)
        else:
            self._abort(head, 0x05040001)

    def _abort(self, head: bytes, code: int) -> None:
        self._send(0x580 + self.id, bytes([0x80]) + head + struct.pack("<I", code))

    def _read(self, index: int, sub: int) -> int:
        if index == 0x6041:
            return self.statusword()
        if index == 0x6061:
            return self.od[(0x6060, 0)][0]
        if index == 0x6064:
            return int(self.position)
        if index == 0x606C:
            return self.velocity()
        return self.od[(index, sub)][0]

    def _write(self, index: int, sub: int, value: int) -> None:
        self.od[(index, sub)][0] = value
        if index == 0x6040:
            self._controlword(value)

    # -- CiA 402 ---------------------------------------------------------------------------
    def statusword(self) -> int:
        return {"switch on disabled": 0x40, "ready to switch on": 0x21, "switched on": 0x23,
                "operation enabled": 0x27, "quick stop active": 0x07, "fault": 0x08}[self.state]

    def velocity(self) -> int:
        on = self.state == "operation enabled" and self.od[(0x6060, 0)][0] == 3
        return self.od[(0x60FF, 0)][0] if on else 0

    def _controlword(self, cw: int) -> None:
        self.controlwords.append(cw)
        s = self.state
        if s == "fault":
            if cw & 0x80:
                self.state = "switch on disabled"
                self.od[(0x603F, 0)][0] = self.od[(0x1001, 0)][0] = 0
        elif cw & 0x82 == 0x00:  # disable voltage
            self.state = "switch on disabled"
        elif cw & 0x86 == 0x02:  # quick stop
            self.state = "quick stop active" if s == "operation enabled" else "switch on disabled"
        elif cw & 0x87 == 0x06:  # shutdown
            self.state = "ready to switch on"
        elif cw & 0x8F == 0x07 and s in ("ready to switch on", "operation enabled"):
            self.state = "switched on"
        elif cw & 0x8F == 0x0F and s in ("switched on", "quick stop active"):
            self.state = "operation enabled"

    def fault(self, code: int) -> None:
        """A drive fault: state Fault, 0x603F and 0x1001 set, EMCY sent."""
        with self.lock:
            self.state = "fault"
            self.od[(0x603F, 0)][0] = code
            self.od[(0x1001, 0)][0] = 0x01
            self._send(0x080 + self.id, struct.pack("<HB5x", code, 0x01))

    # -- PDOs ------------------------------------------------------------------------------
    def _mapped(self, mapping: int) -> list[tuple[int, int, int]]:
        entries = [self.od[(mapping, k)][0] for k in range(1, self.od[(mapping, 0)][0] + 1)]
        return [(e >> 16, (e >> 8) & 0xFF, e & 0xFF) for e in entries]

    def _rpdo(self, data: bytes) -> None:
        offset = 0
        for index, sub, bits in self._mapped(0x1600):
            fmt, size = self.od[(index, sub)][1]
            self._write(index, sub, struct.unpack_from("<" + fmt, data, offset)[0])
            offset += bits // 8

    def _sync(self) -> None:
        self.position += self.velocity() * self.counts_per_unit_s * 0.1
        for comm, mapping in ((0x1800, 0x1A00), (0x1801, 0x1A01)):
            cob = self.od[(comm, 1)][0]
            if cob & 0x80000000 or self.od[(comm, 2)][0] > 240:
                continue
            payload = b"".join(struct.pack("<" + self.od[(i, s)][1][0], self._read(i, s))
                               for i, s, _ in self._mapped(mapping))
            self._send(cob & 0x7FF, payload)

    def close(self) -> None:
        self.running = False
        self.thread.join(timeout=1.0)
        self.beat.join(timeout=1.0)
        self.bus.shutdown()
