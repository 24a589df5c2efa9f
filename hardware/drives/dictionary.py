"""The object dictionary of a CiA 402 velocity drive, as `canopen` needs it.

Only the objects the master reads, writes or maps (CiA 301 communication objects, two
RPDOs, two TPDOs, the CiA 402 objects of profile velocity mode), with their standard
types and access, so the same dictionary serves the master's `canopen.RemoteNode` and
the twin's simulated nodes (`canopen.LocalNode`). No EDS file is needed for a drive
that follows the profile; give an EDS path to `hardware.drives.DrivePair` otherwise.
"""

from __future__ import annotations

from canopen import objectdictionary as od
from canopen.objectdictionary import ObjectDictionary, ODArray, ODRecord, ODVariable

from hardware.drives.cia402 import OD

__all__ = ["cia402_dictionary"]

_VARIABLES = (
    # index, name, type, access, default, pdo mappable
    (OD.DEVICE_TYPE, "Device type", od.UNSIGNED32, "ro", 0x00020192, False),
    (OD.ERROR_REGISTER, "Error register", od.UNSIGNED8, "ro", 0, True),
    (OD.DEVICE_NAME, "Manufacturer device name", od.VISIBLE_STRING, "const", None, False),
    (OD.PRODUCER_HEARTBEAT, "Producer heartbeat time", od.UNSIGNED16, "rw", 0, False),
    (OD.QUICK_STOP_OPTION, "Quick stop option code", od.INTEGER16, "rw", 2, False),
    (OD.FAULT_REACTION_OPTION, "Fault reaction option code", od.INTEGER16, "rw", 2, False),
    (OD.ERROR_CODE, "Error code", od.UNSIGNED16, "ro", 0, True),
    (OD.CONTROLWORD, "Controlword", od.UNSIGNED16, "rw", 0, True),
    (OD.STATUSWORD, "Statusword", od.UNSIGNED16, "ro", 0, True),
    (OD.MODES_OF_OPERATION, "Modes of operation", od.INTEGER8, "rw", 0, True),
    (OD.MODES_OF_OPERATION_DISPLAY, "Modes of operation display", od.INTEGER8, "ro", 0, True),
    (OD.POSITION_ACTUAL, "Position actual value", od.INTEGER32, "ro", 0, True),
    (OD.VELOCITY_ACTUAL, "Velocity actual value", od.INTEGER32, "ro", 0, True),
    (OD.PROFILE_ACCELERATION, "Profile acceleration", od.UNSIGNED32, "rw", 10000, True),
    (OD.PROFILE_DECELERATION, "Profile deceleration", od.UNSIGNED32, "rw", 10000, True),
    (OD.QUICK_STOP_DECELERATION, "Quick stop deceleration", od.UNSIGNED32, "rw", 10000, True),
    (OD.TARGET_VELOCITY, "Target velocity", od.INTEGER32, "rw", 0, True),
)


def _variable(index: int, name: str, kind: int, access: str, default: int | str | None,
              subindex: int = 0, mappable: bool = False) -> ODVariable:
    var = ODVariable(name, index, subindex)
    var.data_type, var.access_type, var.default, var.pdo_mappable = kind, access, default, mappable
    return var


def _record(index: int, name: str, entries: tuple[tuple[int, str, int, str, int], ...]
            ) -> ODRecord:
    rec = ODRecord(name, index)
    for sub, sub_name, kind, access, default in entries:
        rec.add_member(_variable(index, sub_name, kind, access, default, sub))
    return rec


def _pdo_comm(index: int, name: str, cob_id: int) -> ODRecord:
    return _record(index, name, (
        (0, "Highest sub-index supported", od.UNSIGNED8, "const", 5),
        (1, "COB-ID", od.UNSIGNED32, "rw", cob_id),
        (2, "Transmission type", od.UNSIGNED8, "rw", 255),
        (3, "Inhibit time", od.UNSIGNED16, "rw", 0),
        (5, "Event timer", od.UNSIGNED16, "rw", 0),
    ))


def _pdo_map(index: int, name: str) -> ODRecord:
    return _record(index, name, (
        (0, "Number of mapped objects", od.UNSIGNED8, "rw", 0),
        *((k, f"Mapped object {k}", od.UNSIGNED32, "rw", 0) for k in range(1, 9)),
    ))


def cia402_dictionary(node_id: int, device_name: str = "CiA 402 drive") -> ObjectDictionary:
    """The dictionary of a CiA 402 drive at ``node_id`` (PDO COB-IDs of the pre-defined
    connection set: RPDO n at 0x100 + 0x100 n + id, TPDO n at 0x80 + 0x100 n + id)."""
    d = ObjectDictionary()
    d.node_id = node_id
    for index, name, kind, access, default, mappable in _VARIABLES:
        value = device_name if index == OD.DEVICE_NAME else default
        d.add_object(_variable(index, name, kind, access, value, mappable=mappable))
    consumer = ODArray("Consumer heartbeat time", OD.CONSUMER_HEARTBEAT)
    consumer.add_member(_variable(OD.CONSUMER_HEARTBEAT, "Number of entries", od.UNSIGNED8,
                                  "const", 1, 0))
    consumer.add_member(_variable(OD.CONSUMER_HEARTBEAT, "Consumer heartbeat time 1",
                                  od.UNSIGNED32, "rw", 0, 1))
    d.add_object(consumer)
    d.add_object(_record(OD.IDENTITY, "Identity object", (
        (0, "Highest sub-index supported", od.UNSIGNED8, "const", 4),
        (1, "Vendor-ID", od.UNSIGNED32, "ro", 0),
        (2, "Product code", od.UNSIGNED32, "ro", 0),
        (3, "Revision number", od.UNSIGNED32, "ro", 0),
        (4, "Serial number", od.UNSIGNED32, "ro", 0),
    )))
    for n in range(2):
        d.add_object(_pdo_comm(OD.RPDO1_COMM + n, f"RPDO{n + 1} communication parameter",
                               0x200 + 0x100 * n + node_id))
        d.add_object(_pdo_map(OD.RPDO1_MAP + n, f"RPDO{n + 1} mapping parameter"))
        d.add_object(_pdo_comm(OD.TPDO1_COMM + n, f"TPDO{n + 1} communication parameter",
                               0x180 + 0x100 * n + node_id))
        d.add_object(_pdo_map(OD.TPDO1_MAP + n, f"TPDO{n + 1} mapping parameter"))
    return d
