"""Open a CANopen network on a python-can interface named ``interface:channel``."""

from __future__ import annotations

import can
import canopen

__all__ = ["INTERFACES", "parse_can", "open_network"]

INTERFACES = ("socketcan", "pcan", "ixxat", "slcan", "virtual")
"""The python-can interfaces offered: Linux SocketCAN, PEAK PCAN, IXXAT, serial-line CAN
adapters (slcan), and python-can's in-process virtual bus (tests, the twin)."""


def parse_can(spec: str) -> tuple[str, str]:
    """``"socketcan:can0"`` -> (interface, channel); ValueError naming what is wrong."""
    interface, sep, channel = str(spec).partition(":")
    if not sep or not channel:
        raise ValueError(f"--can must be INTERFACE:CHANNEL (e.g. socketcan:can0), got {spec!r}")
    if interface not in INTERFACES:
        raise ValueError(f"--can interface {interface!r} is not one of {', '.join(INTERFACES)}")
    return interface, channel


def open_network(spec: str, bitrate: int = 1_000_000) -> canopen.Network:
    """A connected `canopen.Network` on ``spec`` (``interface:channel``) at ``bitrate``
    [bit/s] (ignored by the virtual bus); ConnectionError in one line when it cannot open."""
    interface, channel = parse_can(spec)
    network = canopen.Network()
    kwargs = {} if interface == "virtual" else {"bitrate": int(bitrate)}
    try:
        network.connect(interface=interface, channel=channel, **kwargs)
    except (can.CanError, OSError, ImportError, ValueError) as err:
        raise ConnectionError(f"cannot open CAN bus {spec}: {err}") from None
    return network
