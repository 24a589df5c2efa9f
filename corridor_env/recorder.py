"""Record a platform's run to a CARMEN log as it happens (any platform: sim, twin, robot).

Every reading becomes an ``ODOM`` line (the wheel-odometry pose) and a ``FLASER`` line
(the first laser's scan, with that odometry and the loop's estimate as the laser pose,
as `corridor_env.episode.EpisodeResult.save_carmen` writes); a second laser is written as
``RLASER``. The lasers' mounts are written as CARMEN's ``robot_frontlaser_offset`` /
``_side_offset`` / ``_angular_offset`` (``rearlaser`` for the second) PARAMs, so a replay
(``hardware.platforms.LogPlatform``, ``python -m benchmarks real --log``) knows them.
Lines are flushed as they are written: a run stopped by Ctrl-C or a fault keeps every
step it finished. ``hardware.logs`` is imported only when a recorder is made.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

from corridor_env.geometry import Pose2D

__all__ = ["Recorder", "MOUNT_PARAMS"]

MOUNT_PARAMS = (("frontlaser", "robot_frontlaser_offset", "robot_frontlaser_side_offset",
                 "robot_frontlaser_angular_offset"),
                ("rearlaser", "robot_rearlaser_offset", "robot_rearlaser_side_offset",
                 "robot_rearlaser_angular_offset"))
"""CARMEN's PARAM names of a laser's mount: x [m], y [m], theta [rad] on the robot."""


class Recorder:
    """A CARMEN log at ``path`` (refused if it exists, unless ``overwrite``) for a
    platform with lasers at ``mounts``; ``config`` (the loop's config) is written as a
    comment."""

    def __init__(self, path: str | os.PathLike[str], mounts: Sequence[Pose2D],
                 config: Any = None, overwrite: bool = False) -> None:
        from hardware.logs import CarmenWriter  # lazy: corridor_env never imports hardware

        try:
            self._writer = CarmenWriter(path, host="corridor_env", overwrite=overwrite)
        except FileExistsError:
            raise ValueError(f"{path} exists; refusing to overwrite it (allow it with "
                             "record_overwrite / --overwrite)") from None
        self.path = path
        self._lasers = min(len(mounts), len(MOUNT_PARAMS))
        if config is not None:
            self._writer.write_comment(
                f"corridor_env.loop platform={config.platform} scenario={config.scenario} "
                f"localizer={config.localizer} planner={config.planner} seed={config.seed}")
        for mount, (_, x, y, theta) in zip(mounts, MOUNT_PARAMS, strict=False):
            self._writer.write_param(x, f"{mount.x:.6f}")
            self._writer.write_param(y, f"{mount.y:.6f}")
            self._writer.write_param(theta, f"{mount.theta:.6f}")

    def write(self, reading: Any, estimate: Pose2D) -> None:
        """One reading (a `corridor_env.platform.Reading`) and the estimate at it."""
        w = self._writer
        w.write_odom(reading.odom, reading.time)
        for k in range(self._lasers):
            w.write_laser(reading.scans[k], reading.odom, stamp=reading.time,
                          laser_pose=estimate, rear=k == 1)

    def close(self) -> None:
        """Flush and close the log."""
        self._writer.close()
