"""Wheel odometry as a localizer: the baseline every method must beat.

`OdometryLocalizer` ("odometry") ignores the scan and composes each odometry increment
onto the pose, exactly (the thesis's eq. 3.3-3.8). Without an increment it has nothing to
go on: the estimate keeps the last pose and says ``ok=False``.
"""

from __future__ import annotations

from dataclasses import dataclass

from corridor_env.geometry import Pose2D, Scan
from localizers.base import Estimate, Localizer

__all__ = ["OdometryLocalizer", "OdometryParams"]


@dataclass(frozen=True)
class OdometryParams:
    """Dead reckoning has no parameters; the dataclass makes unknown ones an error."""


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
