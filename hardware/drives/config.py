"""Typed configuration of the drive pair: the wheels, the two nodes, the safety limits."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from corridor_env.config import build, require_positive

__all__ = ["WheelConfig", "DriveSpec", "DrivesConfig"]


@dataclass(frozen=True)
class WheelConfig:
    """One driven wheel behind a CiA 402 drive.

    ``counts_per_rev``: encoder counts per motor revolution as the drive reports them
    in 0x6064 (a quadrature encoder: 4 x its lines; the EPOS's "quadcounts");
    ``gear_ratio``: motor revolutions per wheel revolution; ``wheel_diameter`` [m];
    ``velocity_unit_rpm``: motor rpm per unit of 0x60FF / 0x606C (EPOS: 1 rpm);
    ``accel_unit_rpm_s``: motor rpm/s per unit of 0x6083-0x6085 (EPOS: 1 rpm/s).
    """

    counts_per_rev: int = 2000
    gear_ratio: float = 26.0
    wheel_diameter: float = 0.2
    velocity_unit_rpm: float = 1.0
    accel_unit_rpm_s: float = 1.0

    def __post_init__(self) -> None:
        require_positive(self, "counts_per_rev", "gear_ratio", "wheel_diameter",
                         "velocity_unit_rpm", "accel_unit_rpm_s")
        if int(self.counts_per_rev) != self.counts_per_rev:
            raise ValueError(f"WheelConfig.counts_per_rev must be an integer, "
                             f"got {self.counts_per_rev!r}")

    @property
    def metres_per_count(self) -> float:
        """Wheel travel [m] per encoder count."""
        return math.pi * self.wheel_diameter / (self.counts_per_rev * self.gear_ratio)

    @property
    def _metres_per_rpm_s(self) -> float:
        """Wheel surface speed [m/s] of one motor rpm."""
        return math.pi * self.wheel_diameter / (60.0 * self.gear_ratio)

    def speed_to_units(self, speed: float) -> int:
        """Wheel surface speed [m/s] -> target velocity units (rounded)."""
        return round(speed / (self._metres_per_rpm_s * self.velocity_unit_rpm))

    def units_to_speed(self, units: float) -> float:
        """Velocity units -> wheel surface speed [m/s]."""
        return units * self._metres_per_rpm_s * self.velocity_unit_rpm

    def accel_to_units(self, accel: float) -> int:
        """Wheel acceleration [m/s^2] -> acceleration units (at least 1)."""
        return max(1, round(accel / (self._metres_per_rpm_s * self.accel_unit_rpm_s)))

    def units_to_accel(self, units: float) -> float:
        """Acceleration units -> wheel acceleration [m/s^2]."""
        return units * self._metres_per_rpm_s * self.accel_unit_rpm_s


@dataclass(frozen=True)
class DriveSpec:
    """One drive on the bus: its ``node_id`` (1-127), a ``name`` for messages, and
    ``invert`` for a motor mounted mirrored (positive motor turns drive the wheel
    backwards)."""

    node_id: int
    name: str
    invert: bool = False

    def __post_init__(self) -> None:
        if int(self.node_id) != self.node_id or not 1 <= self.node_id <= 127:
            raise ValueError(f"DriveSpec.node_id must be 1..127, got {self.node_id!r}")
        if not self.name:
            raise ValueError("DriveSpec.name must not be empty")


@dataclass(frozen=True)
class DrivesConfig:
    """The robot's two drives and what keeps them safe.

    ``left`` / ``right``: the drives (the right motor mirrored by default); ``wheel``: the
    wheels' `WheelConfig`; ``track_width`` [m]; ``max_wheel_speed`` [m/s];
    ``max_wheel_accel`` [m/s^2] (host ramp and the drives' 0x6083/0x6084);
    ``quick_stop_decel`` [m/s^2] (0x6085); ``control_period_s`` [s] between commands (the
    host ramp's step); ``watchdog_s`` [s] without a command before zero velocity and
    quick stop; ``heartbeat_period_s`` [s] the drives' heartbeat (0x1017);
    ``heartbeat_timeout_s`` [s] without one before the drive counts as lost;
    ``master_node_id`` the host's heartbeat id (0x700 + id) every ``master_heartbeat_s``
    [s], which each drive watches (0x1016) with ``master_timeout_s`` [s] so it stops by
    itself when the host or the bus is gone; ``sdo_timeout_s`` [s] per SDO reply;
    ``state_timeout_s`` [s] for each state machine transition; ``pdo_timeout_s`` [s] for
    the TPDOs after a SYNC.
    """

    left: DriveSpec = field(default_factory=lambda: DriveSpec(1, "left"))
    right: DriveSpec = field(default_factory=lambda: DriveSpec(2, "right", invert=True))
    wheel: WheelConfig = field(default_factory=WheelConfig)
    track_width: float = 0.45
    max_wheel_speed: float = 1.0
    max_wheel_accel: float = 2.0
    quick_stop_decel: float = 5.0
    control_period_s: float = 0.1
    watchdog_s: float = 0.2
    heartbeat_period_s: float = 0.05
    heartbeat_timeout_s: float = 0.3
    master_node_id: int = 127
    master_heartbeat_s: float = 0.05
    master_timeout_s: float = 0.3
    sdo_timeout_s: float = 1.0
    state_timeout_s: float = 2.0
    pdo_timeout_s: float = 1.0

    def __post_init__(self) -> None:
        for name, kind in (("left", DriveSpec), ("right", DriveSpec), ("wheel", WheelConfig)):
            value = getattr(self, name)
            if isinstance(value, Mapping):  # from a command line or a JSON file
                object.__setattr__(self, name, build(kind, value))
            elif not isinstance(value, kind):
                raise ValueError(f"DrivesConfig.{name} must be a {kind.__name__} or a mapping, "
                                 f"got {value!r}")
        require_positive(self, "track_width", "max_wheel_speed", "max_wheel_accel",
                         "quick_stop_decel", "control_period_s", "watchdog_s",
                         "heartbeat_period_s", "heartbeat_timeout_s", "master_heartbeat_s",
                         "master_timeout_s", "sdo_timeout_s", "state_timeout_s",
                         "pdo_timeout_s")
        if self.left.node_id == self.right.node_id:
            raise ValueError(f"DrivesConfig: left and right share node id {self.left.node_id}")
        if self.master_node_id in (self.left.node_id, self.right.node_id) or not (
                1 <= self.master_node_id <= 127):
            raise ValueError(f"DrivesConfig.master_node_id must be 1..127 and not a drive's, "
                             f"got {self.master_node_id!r}")
        if self.heartbeat_timeout_s <= self.heartbeat_period_s:
            raise ValueError("DrivesConfig.heartbeat_timeout_s must exceed heartbeat_period_s")
        if self.master_timeout_s <= self.master_heartbeat_s:
            raise ValueError("DrivesConfig.master_timeout_s must exceed master_heartbeat_s")

    @property
    def drives(self) -> tuple[DriveSpec, DriveSpec]:
        """(left, right)."""
        return self.left, self.right
