"""The laser interface the env reads scans through, and resolution of laser specs.

Anything with a ``geometry`` (beam layout and range limits) and a
``measure(world, pose, stamp, rng)`` method is a laser: the simulated LMS 200
(`corridor_env.lms200_model`), the real serial device (`hardware.SerialLaser`), or a
recorded log. The env passes the robot's true pose; a real sensor ignores the world and
the pose and returns what it saw. A laser given as the string ``"lms200:<pyserial url>"``
is resolved lazily here, so ``corridor_env`` never imports ``hardware`` at import time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from corridor_env.config import require_positive
from corridor_env.geometry import Pose2D, Scan

__all__ = ["ScanGeometry", "LaserSource", "resolve_laser"]


@dataclass(frozen=True, slots=True)
class ScanGeometry:
    """Beam layout of a scanner: ``n_beams`` beams from ``angle_min`` [rad] every
    ``angle_increment`` [rad], readings valid in [``range_min``, ``range_max``] [m]."""

    n_beams: int = 181
    angle_min: float = -math.pi / 2
    angle_increment: float = math.pi / 180
    range_min: float = 0.0
    range_max: float = 80.0

    def __post_init__(self) -> None:
        if int(self.n_beams) != self.n_beams or self.n_beams < 1:
            raise ValueError(f"ScanGeometry.n_beams must be a positive integer, got {self.n_beams!r}")
        require_positive(self, "angle_increment", "range_max")
        if not 0.0 <= self.range_min < self.range_max:
            raise ValueError(
                f"ScanGeometry needs 0 <= range_min < range_max, got {self.range_min}, {self.range_max}"
            )

    @property
    def angles(self) -> np.ndarray:
        """Beam angles [rad] in the sensor frame."""
        return self.angle_min + self.angle_increment * np.arange(self.n_beams)

    def matches(self, scan: Scan) -> bool:
        """True when ``scan`` has this beam count and these angles."""
        return (
            scan.n_beams == self.n_beams
            and math.isclose(scan.angle_min, self.angle_min, abs_tol=1e-9)
            and math.isclose(scan.angle_increment, self.angle_increment, abs_tol=1e-12)
        )


@runtime_checkable
class LaserSource(Protocol):
    """What the env needs from a laser."""

    @property
    def geometry(self) -> ScanGeometry:
        """Beam layout and range limits of the scans this laser returns."""
        ...

    def measure(self, world: Any, pose: Pose2D, stamp: float, rng: np.random.Generator) -> Scan:
        """One scan taken at robot pose ``pose`` (world frame) at sim time ``stamp`` [s].

        ``world`` is the env's world (anything a simulated laser can ray-cast against);
        all randomness comes from ``rng``, owned by the env.
        """
        ...

    def close(self) -> None:
        """Release any device or thread the laser holds."""
        ...


def resolve_laser(spec: Any) -> Any:
    """Turn a laser spec into a laser object.

    ``None`` is left to the caller (the env builds its simulated default); an object
    with ``measure`` and ``geometry`` is used as is; ``"lms200:<url>"`` opens the real
    device through ``hardware.SerialLaser`` (imported only then).
    """
    if spec is None or isinstance(spec, LaserSource):
        return spec
    if isinstance(spec, str):
        scheme, sep, url = spec.partition(":")
        if scheme == "lms200" and sep and url:
            from hardware import SerialLaser  # lazy: corridor_env must not need hardware

            return SerialLaser(url)
        raise ValueError(
            f"laser string must be 'lms200:<pyserial url>' (e.g. 'lms200:/dev/ttyUSB0'), got {spec!r}"
        )
    raise ValueError(
        f"laser must be None, 'lms200:<url>' or an object with geometry and measure(); got {type(spec).__name__}"
    )
