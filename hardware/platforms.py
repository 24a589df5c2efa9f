"""Hardware platforms for the closed loop: a recorded log (`LogPlatform`) and the real
robot (`RobotPlatform`: LMS 200 lasers on serial lines plus CiA 402 drives on CAN).

``python -m corridor_env.loop --platform log --platform-param log=run.clf`` and
``--platform robot --platform-param can=socketcan:can0 --platform-param
lasers='["/dev/ttyUSB0"]'`` find these through `corridor_env.platform.PLATFORMS`.
The digital twin is `hardware.twin.TwinPlatform`.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

from corridor_env.geometry import Pose2D
from corridor_env.platform import Body, ReplayPlatform
from corridor_env.recorder import MOUNT_PARAMS
from hardware.logs import CarmenLog, read_carmen, scan_of

__all__ = ["LogPlatform", "log_mount"]


def log_mount(log: CarmenLog, rear: bool = False) -> Pose2D:
    """The laser's mount on the robot from a CARMEN log's ``robot_frontlaser_offset`` /
    ``_side_offset`` / ``_angular_offset`` PARAMs (``rearlaser`` with ``rear``); a
    missing value is 0. ValueError naming the PARAM when one is not a number."""
    values = log.param_values
    out = []
    for name in MOUNT_PARAMS[1 if rear else 0][1:]:
        text = values.get(name, "0")
        try:
            out.append(float(text))
        except ValueError:
            raise ValueError(f"{log.source}: PARAM {name} must be a number, got {text!r}") from None
    return Pose2D(*out)


class LogPlatform(ReplayPlatform):
    """A CARMEN log replayed open loop: its scans (front laser, or ``rear``), the
    odometry stored in each laser message and its clock; no ground truth, no goal (run
    the loop with ``planner=None``); wheel commands are ignored. ``scans``: replay only
    the first N. The mount comes from the log's PARAMs (`log_mount`)."""

    def __init__(self, log: CarmenLog | str | os.PathLike[str], *, rear: bool = False,
                 scans: int | None = None, body: Body | None = None) -> None:
        if not isinstance(log, CarmenLog):
            log = read_carmen(log)
        block = log.rear_laser if rear else log.laser
        n = len(block) if scans is None else min(int(scans), len(block))
        if n < 2:
            raise ValueError(f"{log.source}: the log holds {n} {'rear' if rear else 'front'} "
                             "laser scan(s); a replay needs at least 2")
        self.log = log
        super().__init__([scan_of(block, i) for i in range(n)], block.odom_pose[:n],
                         block.stamp[:n], mount=log_mount(log, rear), body=body)

    @classmethod
    def from_config(cls, cfg: Any) -> LogPlatform:
        """``platform_params``: ``log`` (path, required), ``rear``, ``scans``."""
        params: Mapping[str, Any] = dict(cfg.platform_params)
        unknown = sorted(set(params) - {"log", "rear", "scans"})
        if unknown or "log" not in params:
            raise ValueError("the log platform takes platform_params log=PATH (required), "
                             f"rear, scans; got {sorted(params)}")
        return cls(params["log"], rear=bool(params.get("rear", False)), scans=params.get("scans"))

