"""Real-sensor adapter: the SICK LMS 200 (`hardware.lms200`), the env-facing
`SerialLaser`, and recorded CARMEN logs (`hardware.logs`).

``import hardware`` stays light: pyserial and the emulator load only when used.
"""

from __future__ import annotations

from typing import Any

from hardware.serial_laser import SerialLaser

__all__ = ["SerialLaser", "LMS200", "Emulator"]


def __getattr__(name: str) -> Any:
    if name in ("LMS200", "Emulator"):
        import hardware.lms200

        return getattr(hardware.lms200, name)
    raise AttributeError(f"module 'hardware' has no attribute {name!r}")
