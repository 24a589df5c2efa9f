"""SerialLaser: a real (or emulated) LMS 200 behind the env's laser interface.

``gymnasium.make("corridor_env/Corridor-v0", laser=SerialLaser("/dev/ttyUSB0", mount=m))``
or ``laser="lms200:/dev/ttyUSB0"`` (registered as the ``lms200`` laser source in the
``corridor_env.lasers`` entry-point group; the env mounts it where its simulated laser
would be) feeds the env from the device: ``measure`` ignores the simulated world and pose
and returns the newest scan the unit has sent.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from corridor_env.geometry import Pose2D, Scan
from corridor_env.laser_source import ScanGeometry, require_mount

__all__ = ["SerialLaser"]


class SerialLaser:
    """The LaserSource for an LMS 200 at a pyserial ``url``, mounted at ``mount`` (its
    `Pose2D` on the robot; required); other keywords go to `hardware.lms200.driver.LMS200`
    (baud, angle, resolution, units, streaming, ...)."""

    def __init__(self, url: str, *, mount: Pose2D, **driver_options: Any) -> None:
        from hardware.lms200.driver import LMS200  # pyserial only when a device is used

        self.mount = require_mount(mount, "SerialLaser")
        self.driver = LMS200(url, **driver_options)
        self._geometry: ScanGeometry | None = None

    @property
    def geometry(self) -> ScanGeometry:
        """Beam layout and range limits of the unit's scans."""
        if self._geometry is None:
            from hardware.lms200 import protocol as p

            d = self.driver
            self._geometry = ScanGeometry(
                n_beams=d.variant.n_values, angle_min=d.variant.angle_min,
                angle_increment=d.variant.angle_increment, range_min=0.0,
                range_max=p.max_range(d.units, d.measuring_mode))
        return self._geometry

    def measure(self, world: Any, pose: Pose2D, stamp: float, rng: np.random.Generator) -> Scan:
        """The newest scan from the device (host-stamped); ``world``/``pose``/``rng`` unused."""
        return self.driver.read_scan(newest=True)

    def close(self) -> None:
        """Stop the unit's stream and release the port."""
        self.driver.close()

    def __repr__(self) -> str:
        return f"SerialLaser({self.driver!r}, mount={self.mount})"
