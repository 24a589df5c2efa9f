"""The digital twin: the simulated world behind the real wire protocols (the LMS 200
emulator on a pty, simulated CiA 402 drive nodes on python-can's virtual bus).

``python -m corridor_env.loop --platform twin ...`` runs the closed loop on it.
"""

from __future__ import annotations

from hardware.twin.drive_node import SimDriveNode
from hardware.twin.platform import FAULTS, TwinConfig, TwinPlatform

__all__ = ["SimDriveNode", "TwinConfig", "TwinPlatform", "FAULTS"]
