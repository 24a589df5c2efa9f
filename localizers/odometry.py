"""Wheel odometry as a localizer: the baseline every method must beat.

`OdometryLocalizer` ("odometry") ignores the scan and composes each odometry increment
onto the pose, exactly (the thesis's eq. 3.3-3.8). Without an increment it has nothing to
go on: the estimate keeps the last pose and says ``ok=False``.
"""

from __future__ import annotations

from dataclasses import dataclass

from corridor_env.geometry import Pose2D, Scan
from localizers.base import Estimate, Localizer
from localizers.mounting import as_mount

__all__ = ["OdometryLocalizer", "OdometryParams"]


@dataclass(frozen=True)
class OdometryParams:
    """``laser_mount``: the scanner's pose on the robot (Pose2D or (x [m], y [m], theta
    [rad])), accepted like every localizer's and checked, but unused: dead reckoning
    composes robot-frame increments onto robot poses and never looks at the scan. Any
    other parameter is an error."""

    laser_mount: Pose2D = Pose2D()

    def __post_init__(self) -> None:
        as_mount(self)


class OdometryLocalizer(Localizer):
    """Dead reckoning: ``pose <- pose ⊕ odom`` at every update."""

    name = "odometry"
    Params = OdometryParams

    def _reset(self, scan: Scan, pose: Pose2D) -> None:
        """Nothing to prepare: the scan is not used."""

    def _update(self, scan: Scan, odom: Pose2D | None) -> Estimate:
        if odom is None:
            return self.carry_forward(None, "no odometry increment given")
        return Estimate(pose=self._pose.compose(odom))
