"""SICK LMS 200: wire protocol, pyserial driver, and a byte-exact emulator.

`protocol` is pure (no I/O); `LMS200` (driver) and `Emulator` are imported lazily so
``import hardware.lms200`` stays light.
"""

from __future__ import annotations

from typing import Any

__all__ = ["LMS200", "Emulator", "DriverConfig", "Faults", "DeviceConfig", "EmulatorConfig"]

_LAZY = {
    "LMS200": "hardware.lms200.driver",
    "DriverConfig": "hardware.lms200.driver",
    "Emulator": "hardware.lms200.emulator",
    "EmulatorConfig": "hardware.lms200.emulator",
    "Faults": "hardware.lms200.device",
    "DeviceConfig": "hardware.lms200.device",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'hardware.lms200' has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(module), name)
