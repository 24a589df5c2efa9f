"""The thesis robot's wheel drives: CiA 402 (Maxon EPOS 70/10 or any CiA 402 drive)
over CANopen, with the `canopen` library on a python-can interface.

``with DrivePair(open_network("socketcan:can0")) as drives: drives.start()`` brings both
drives to Operation Enabled in profile velocity mode; `DrivePair.command` sends wheel
speeds [m/s] and `DrivePair.sync` returns both encoders' odometry. A watchdog, the
heartbeats and EMCY messages stop the drives on any trouble (`DriveFault` says which
drive and why). ``python -m hardware.drives info|spin|stop --can socketcan:can0``.
"""

from __future__ import annotations

from hardware.drives.bus import INTERFACES, open_network, parse_can
from hardware.drives.config import DrivesConfig, DriveSpec, WheelConfig
from hardware.drives.drive import Drive, DriveError, Fault, Feedback
from hardware.drives.odometry import WheelOdometry
from hardware.drives.pair import DriveFault, DrivePair, Wheels

__all__ = ["INTERFACES", "open_network", "parse_can", "DrivesConfig", "DriveSpec",
           "WheelConfig", "Drive", "DriveError", "Fault", "Feedback", "WheelOdometry",
           "DriveFault", "DrivePair", "Wheels"]
