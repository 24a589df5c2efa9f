"""The SICK LMS 200's constants and the simulated unit's configuration (numpy only).

Defined once here for the simulation (`corridor_env.lms200_model`) and the device driver
and emulator (`hardware.lms200`). From the protocol reference (``lms200-protocol.md``
sections 5.9, 7, 8): the variants are 180 deg at 1 or 0.5 deg and 100 deg at 1, 0.5 or
0.25 deg; one mirror revolution takes 13.32 ms (75 Hz) and 0.5/0.25 deg scans interlace
2/4 revolutions; the ``"80m"`` range mode reads in cm, the ``"8m"`` mode in mm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from corridor_env.config import require_in, require_non_negative, require_range
from corridor_env.geometry import Pose2D
from corridor_env.laser_source import ScanGeometry

__all__ = ["REVOLUTION_S", "VARIANTS", "RANGE_MODES", "LMS200Config"]

REVOLUTION_S = 0.01332
"""One mirror revolution [s] (75 Hz)."""

VARIANTS = frozenset({(180, 1.0), (180, 0.5), (100, 1.0), (100, 0.5), (100, 0.25)})
"""The LMS 200's (field of view [deg], angular resolution [deg]) pairs."""

RANGE_MODES = {
    # mode: (step [m], largest valid reading [m], datasheet systematic amplitude [m])
    "80m": (0.01, 81.82, 0.04),
    "8m": (0.001, 8.182, 0.015),
}


@dataclass(frozen=True)
class LMS200Config:
    """Configuration of one simulated LMS 200.

    ``fov_deg``: 180 or 100; ``resolution_deg``: 1, 0.5 or 0.25 (0.25 only with 100);
    ``range_mode``: ``"80m"`` (cm) or ``"8m"`` (mm); ``mount``: (x [m], y [m], theta
    [rad]) of the scanner on the robot (default: front centre of the 0.6 m box);
    ``systematic_error`` [m]: amplitude of the per-beam offsets (None: the datasheet's
    4 cm / 15 mm for the mode); ``sigma`` [m]: 1-sigma statistical error;
    ``weak_echo_probability``: chance per beam of a weak-echo NaN at normal incidence,
    ``grazing_weak_echo_probability``: the chance at incidence beyond
    ``grazing_angle_deg``; ``dazzle_probability``: chance per beam of a dazzle NaN;
    ``mixed_pixel_probability``: chance that a beam at a depth edge (neighbour range
    differs by more than ``mixed_pixel_edge`` [m]) reads a mix of both surfaces;
    ``motion_distortion``: cast each beam from the scanner's pose at its firing time.
    """

    fov_deg: int = 180
    resolution_deg: float = 1.0
    range_mode: str = "80m"
    mount: tuple[float, float, float] = (0.25, 0.0, 0.0)
    systematic_error: float | None = None
    sigma: float = 0.005
    weak_echo_probability: float = 0.0
    grazing_weak_echo_probability: float = 0.0
    grazing_angle_deg: float = 80.0
    dazzle_probability: float = 0.0
    mixed_pixel_probability: float = 0.0
    mixed_pixel_edge: float = 0.3
    motion_distortion: bool = False

    def __post_init__(self) -> None:
        require_in(self, "fov_deg", (180, 100))
        require_in(self, "resolution_deg", (1.0, 0.5, 0.25))
        if (self.fov_deg, float(self.resolution_deg)) not in VARIANTS:
            raise ValueError(
                f"LMS200Config: {self.fov_deg} deg / {self.resolution_deg} deg is not an LMS 200 "
                f"variant; valid: {sorted(VARIANTS)}"
            )
        require_in(self, "range_mode", tuple(RANGE_MODES))
        try:
            mx, my, mt = (float(v) for v in self.mount)
        except (TypeError, ValueError):
            raise ValueError(f"LMS200Config.mount must be (x, y, theta), got {self.mount!r}") from None
        Pose2D(mx, my, mt)  # finite check
        if self.systematic_error is not None:
            require_non_negative(self, "systematic_error")
        require_non_negative(self, "sigma", "mixed_pixel_edge")
        for name in ("weak_echo_probability", "grazing_weak_echo_probability",
                     "dazzle_probability", "mixed_pixel_probability"):
            require_range(self, name, 0.0, 1.0)
        require_range(self, "grazing_angle_deg", 0.0, 90.0)

    @property
    def mount_pose(self) -> Pose2D:
        """``mount`` as a `Pose2D`."""
        return Pose2D(*self.mount)

    @property
    def n_beams(self) -> int:
        """Readings per scan."""
        return int(round(self.fov_deg / self.resolution_deg)) + 1

    @property
    def revolutions(self) -> int:
        """Mirror revolutions per scan (1, 2 or 4)."""
        return int(round(1.0 / self.resolution_deg))

    @property
    def range_step(self) -> float:
        """Quantization step [m] of the range mode."""
        return RANGE_MODES[self.range_mode][0]

    @property
    def range_max(self) -> float:
        """Largest valid reading [m] of the range mode."""
        return RANGE_MODES[self.range_mode][1]

    @property
    def systematic_amplitude(self) -> float:
        """Amplitude [m] of the per-beam systematic offsets."""
        if self.systematic_error is not None:
            return float(self.systematic_error)
        return RANGE_MODES[self.range_mode][2]

    @property
    def geometry(self) -> ScanGeometry:
        """Beam layout and range limits of this variant and mode."""
        return ScanGeometry(
            n_beams=self.n_beams,
            angle_min=-math.radians(self.fov_deg) / 2.0,
            angle_increment=math.radians(self.resolution_deg),
            range_min=0.0,
            range_max=self.range_max,
        )

    def beam_times(self) -> NDArray[np.float64]:
        """Firing time [s] of each beam after the scan's first beam: the mirror turns
        1 deg per REVOLUTION_S / 360; interlaced variants fire the x.00 deg beams in the
        first revolution, the next offset in the second, and so on."""
        i = np.arange(self.n_beams)
        k = self.revolutions
        revolution = i % k
        whole_degrees = (i // k).astype(np.float64)
        return revolution * REVOLUTION_S + whole_degrees * REVOLUTION_S / 360.0
