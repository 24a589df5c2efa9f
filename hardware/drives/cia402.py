"""CiA 301 / CiA 402 numbers: object indices, the drive state machine, error codes.

Pure data and small functions, no I/O, shared by the master (`hardware.drives`) and the
twin's simulated drive nodes. Indices follow CiA 301 (communication) and CiA 402
(drives and motion control), the profile of the Maxon EPOS 70/10 and any CiA 402 drive.
"""

from __future__ import annotations

import enum

__all__ = ["OD", "Mode", "State", "Command", "state_of", "COMMAND_FOR", "error_meaning",
           "NMT", "HEARTBEAT_STATES", "EMCY_BASE", "HEARTBEAT_BASE", "SDO_RX_BASE",
           "SDO_TX_BASE", "SYNC_ID", "RPDO_BASES", "TPDO_BASES"]


class OD(enum.IntEnum):
    """Object dictionary indices used here (CiA 301 and CiA 402)."""

    DEVICE_TYPE = 0x1000
    ERROR_REGISTER = 0x1001
    DEVICE_NAME = 0x1008
    CONSUMER_HEARTBEAT = 0x1016  # sub 1: (node id << 16) | time [ms]
    PRODUCER_HEARTBEAT = 0x1017  # [ms]
    IDENTITY = 0x1018  # sub 1 vendor id, 2 product code, 3 revision, 4 serial number
    RPDO1_COMM = 0x1400
    RPDO1_MAP = 0x1600
    TPDO1_COMM = 0x1800
    TPDO1_MAP = 0x1A00
    QUICK_STOP_OPTION = 0x605A
    FAULT_REACTION_OPTION = 0x605E
    ERROR_CODE = 0x603F
    CONTROLWORD = 0x6040
    STATUSWORD = 0x6041
    MODES_OF_OPERATION = 0x6060
    MODES_OF_OPERATION_DISPLAY = 0x6061
    POSITION_ACTUAL = 0x6064
    VELOCITY_ACTUAL = 0x606C
    PROFILE_ACCELERATION = 0x6083
    PROFILE_DECELERATION = 0x6084
    QUICK_STOP_DECELERATION = 0x6085
    TARGET_VELOCITY = 0x60FF


SYNC_ID = 0x080
EMCY_BASE = 0x080  # EMCY COB-ID 0x80 + node id
HEARTBEAT_BASE = 0x700  # heartbeat / boot-up COB-ID 0x700 + node id
SDO_TX_BASE = 0x580  # server -> client
SDO_RX_BASE = 0x600  # client -> server
RPDO_BASES = (0x200, 0x300, 0x400, 0x500)  # pre-defined connection set, + node id
TPDO_BASES = (0x180, 0x280, 0x380, 0x480)


class NMT(enum.IntEnum):
    """NMT command specifiers (CiA 301 7.2.8.3.1)."""

    START = 0x01
    STOP = 0x02
    PRE_OPERATIONAL = 0x80
    RESET_NODE = 0x81
    RESET_COMMUNICATION = 0x82


HEARTBEAT_STATES = {0x00: "BOOTUP", 0x04: "STOPPED", 0x05: "OPERATIONAL", 0x7F: "PRE-OPERATIONAL"}
"""Heartbeat state byte -> NMT state."""


class Mode(enum.IntEnum):
    """Modes of operation (0x6060) used here."""

    PROFILE_POSITION = 1
    PROFILE_VELOCITY = 3
    HOMING = 6


class State(enum.Enum):
    """The CiA 402 power drive state machine's states."""

    NOT_READY_TO_SWITCH_ON = "not ready to switch on"
    SWITCH_ON_DISABLED = "switch on disabled"
    READY_TO_SWITCH_ON = "ready to switch on"
    SWITCHED_ON = "switched on"
    OPERATION_ENABLED = "operation enabled"
    QUICK_STOP_ACTIVE = "quick stop active"
    FAULT_REACTION_ACTIVE = "fault reaction active"
    FAULT = "fault"


# statusword bits 0-3, 5, 6 (mask, value) per state (CiA 402 table 30)
_STATES = (
    (0x4F, 0x00, State.NOT_READY_TO_SWITCH_ON),
    (0x4F, 0x40, State.SWITCH_ON_DISABLED),
    (0x6F, 0x21, State.READY_TO_SWITCH_ON),
    (0x6F, 0x23, State.SWITCHED_ON),
    (0x6F, 0x27, State.OPERATION_ENABLED),
    (0x6F, 0x07, State.QUICK_STOP_ACTIVE),
    (0x4F, 0x0F, State.FAULT_REACTION_ACTIVE),
    (0x4F, 0x08, State.FAULT),
)

STATUS_VALUE = {state: value for _, value, state in _STATES}
"""The statusword bits a state shows (bits 0-3, 5, 6; the rest zero)."""


def state_of(statusword: int) -> State:
    """The drive state a statusword (0x6041) shows; ValueError if it shows none."""
    for mask, value, state in _STATES:
        if statusword & mask == value:
            return state
    raise ValueError(f"statusword 0x{statusword:04X} shows no CiA 402 state")


class Command(enum.IntEnum):
    """Controlword (0x6040) values of the state machine's commands."""

    SHUTDOWN = 0x0006
    SWITCH_ON = 0x0007
    DISABLE_VOLTAGE = 0x0000
    QUICK_STOP = 0x0002
    DISABLE_OPERATION = 0x0007
    ENABLE_OPERATION = 0x000F
    FAULT_RESET = 0x0080


COMMAND_FOR = {
    State.SWITCH_ON_DISABLED: Command.SHUTDOWN,
    State.READY_TO_SWITCH_ON: Command.SWITCH_ON,
    State.SWITCHED_ON: Command.ENABLE_OPERATION,
    State.QUICK_STOP_ACTIVE: Command.DISABLE_VOLTAGE,
    State.FAULT: Command.FAULT_RESET,
}
"""The next command on the way from each state to Operation Enabled."""

STATUS_TARGET_REACHED = 1 << 10
STATUS_WARNING = 1 << 7

_ERRORS = {
    0x0000: "no error",
    0x1000: "generic error",
    0x2310: "overcurrent",
    0x3210: "DC link overvoltage",
    0x3220: "DC link undervoltage",
    0x4210: "excess temperature (power stage)",
    0x5113: "logic supply voltage too low",
    0x6100: "internal software error",
    0x6320: "software parameter error",
    0x7121: "motor blocked",
    0x7320: "position sensor error",
    0x8110: "CAN overrun (objects lost)",
    0x8120: "CAN in error passive mode",
    0x8130: "life guard or heartbeat error",
    0x8140: "CAN recovered from bus off",
    0x81FD: "CAN bus off",
    0x8210: "PDO not processed due to length error",
    0x8611: "following error",
    0xFF01: "hall sensor error",
    0xFF06: "negative limit switch",
    0xFF07: "positive limit switch",
}

_CLASSES = (
    (0xFF00, 0x1000, "generic error"), (0xF000, 0x2000, "current"),
    (0xF000, 0x3000, "voltage"), (0xF000, 0x4000, "temperature"),
    (0xFF00, 0x5000, "device hardware"), (0xF000, 0x6000, "device software"),
    (0xFF00, 0x7000, "additional modules"), (0xF000, 0x8000, "monitoring"),
    (0xFF00, 0x9000, "external error"), (0xFF00, 0xF000, "additional functions"),
    (0xFF00, 0xFF00, "device specific"),
)


def error_meaning(code: int) -> str:
    """What a CiA 301/402 error code (EMCY, 0x603F) means: the code's own meaning where
    known (including the EPOS's), else its class."""
    if code in _ERRORS:
        return _ERRORS[code]
    for mask, value, name in _CLASSES:
        if code & mask == value:
            return f"{name} error"
    return "unknown error"
