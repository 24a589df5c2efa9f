"""A python-can bus that can be switched off: CAN bus-off, injected for the twin."""

from __future__ import annotations

from typing import Any

import can

__all__ = ["SwitchableBus"]


class SwitchableBus(can.BusABC):
    """The virtual bus ``channel``, until `bus_off`: then every send raises
    `can.CanOperationError` (as SocketCAN does on a controller in bus-off) and nothing
    is received."""

    def __init__(self, channel: str, **kwargs: Any) -> None:
        self._inner = can.Bus(interface="virtual", channel=channel)
        self._off = False
        self.channel_info = f"switchable virtual {channel}"
        super().__init__(channel=channel, **kwargs)

    def bus_off(self) -> None:
        """Take the controller off the bus."""
        self._off = True

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self._off:
            raise can.CanOperationError("controller is bus-off")
        self._inner.send(msg, timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        msg = self._inner.recv(timeout)
        return (None if self._off else msg), False

    def shutdown(self) -> None:
        super().shutdown()
        self._inner.shutdown()
