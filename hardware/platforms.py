"""Hardware platforms for the closed loop: a recorded log or ROS bag (`LogPlatform`) and the real
robot (`RobotPlatform`: LMS 200 lasers on serial lines plus CiA 402 drives on CAN).

``python -m corridor_env.loop --platform log --platform-param log=run.clf`` (or
``bag=run.bag``) and
``--platform robot --platform-param can=socketcan:can0 --platform-param
lasers='["/dev/ttyUSB0"]'`` find these through `corridor_env.platform.PLATFORMS`.
The digital twin is `hardware.twin.TwinPlatform`.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from corridor_env.config import build, require_positive
from corridor_env.geometry import Pose2D, Scan
from corridor_env.platform import Body, PlatformFault, Reading, ReplayPlatform, Task
from corridor_env.recorder import MOUNT_PARAMS
from hardware.drives import DrivePair, DrivesConfig, open_network, parse_can
from hardware.logs import CarmenLog, read_carmen, scan_of

__all__ = ["LogPlatform", "log_mount", "RobotSettings", "RobotPlatform"]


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
        """``platform_params``: ``log`` (a CARMEN log) or ``bag`` (a ROS 1 or ROS 2 bag,
        read by `hardware.bags.read_bag` with its ``scan_topic``, ``odom_topic``,
        ``odom_frame``, ``base_frame``), and ``rear``, ``scans``."""
        params = dict(cfg.platform_params)
        bag_options = {"scan_topic", "odom_topic", "odom_frame", "base_frame"}
        unknown = sorted(set(params) - {"log", "bag", "rear", "scans"} - bag_options)
        if unknown or ("log" in params) == ("bag" in params) or (
                "log" in params and bag_options & set(params)):
            raise ValueError("the log platform takes platform_params log=PATH or bag=PATH "
                             f"(with {', '.join(sorted(bag_options))}), rear, scans; got "
                             f"{sorted(params)}")
        if "bag" in params:
            from hardware.bags import read_bag  # rosbags only when a bag is replayed

            log = read_bag(params["bag"], **{k: params[k] for k in bag_options & set(params)})
        else:
            log = params["log"]
        return cls(log, rear=bool(params.get("rear", False)), scans=params.get("scans"))



@dataclass(frozen=True)
class RobotSettings:
    """The real robot: ``can`` (``interface:channel``) at ``bitrate`` [bit/s] for the
    drives (``drives``: `DrivesConfig` fields); ``lasers`` the LMS 200s' pyserial URLs at
    ``mounts`` (x [m], y [m], theta [rad]) on the robot, read at ``lms_baud`` in ``units``
    (``lms_options``: more `hardware.lms200.driver.DriverConfig` fields); the footprint
    ``length`` x ``width`` [m]; ``goal_tolerance`` [m]."""

    can: str
    bitrate: int = 1_000_000
    drives: Mapping[str, Any] = field(default_factory=dict)
    lasers: tuple[str, ...] = ("/dev/ttyUSB0",)
    mounts: tuple[tuple[float, float, float], ...] = ((0.25, 0.0, 0.0),)
    lms_baud: int = 38400
    units: str = "cm"
    lms_options: Mapping[str, Any] = field(default_factory=dict)
    length: float = 0.6
    width: float = 0.5
    goal_tolerance: float = 0.3

    def __post_init__(self) -> None:
        parse_can(self.can)
        object.__setattr__(self, "lasers", tuple(self.lasers))
        object.__setattr__(self, "mounts", tuple(tuple(float(v) for v in m) for m in self.mounts))
        if not self.lasers or len(self.mounts) != len(self.lasers):
            raise ValueError(f"RobotSettings: one mount per laser, got {len(self.lasers)} "
                             f"laser(s) and {len(self.mounts)} mount(s)")
        if any(len(m) != 3 for m in self.mounts):
            raise ValueError(f"RobotSettings.mounts must be (x, y, theta) each, got {self.mounts}")
        require_positive(self, "length", "width", "goal_tolerance")


class RobotPlatform:
    """Real LMS 200 lasers and real CiA 402 drives: no ground truth, no map. The goal is
    the loop's ``goal`` (world frame = the frame of ``start``, default the origin); without
    one it runs open loop. Each step sends the wheel command, waits for each laser's next
    scan (the lasers pace the loop), then SYNCs the drives for the odometry at that scan.
    A laser that stops delivering, a drive fault, a lost heartbeat or a dead bus stop the
    drives (`hardware.drives.DrivePair`) and end the run with the reason; so does closing
    it (Ctrl-C, any exception)."""

    has_truth = False
    stages = ("serial", "can")

    def __init__(self, settings: RobotSettings) -> None:
        self.settings = settings
        self.drives_config = build(DrivesConfig, dict(settings.drives))
        d = self.drives_config
        self.body = Body(track_width=d.track_width, max_wheel_speed=d.max_wheel_speed,
                         max_wheel_accel=d.max_wheel_accel, length=settings.length,
                         width=settings.width, dt=d.control_period_s)
        self.mounts = tuple(Pose2D(*m) for m in settings.mounts)
        self._parts: list[Any] = []
        self.drives: DrivePair | None = None
        self._lasers: list[Any] = []

    @classmethod
    def from_config(cls, cfg: Any) -> RobotPlatform:
        """``platform_params``: `RobotSettings` fields (``can`` required)."""
        return cls(build(RobotSettings, dict(cfg.platform_params)))

    def reset(self, seed: int, start: tuple[float, float, float] | None = None,
              goal: tuple[float, float] | None = None) -> tuple[Task, Reading]:
        from hardware.lms200.driver import LMS200, LMS200Error

        self.close()
        s = self.settings
        try:
            network = open_network(s.can, s.bitrate)
        except ConnectionError as err:
            raise PlatformFault(str(err)) from None
        self._parts.append(network.disconnect)
        self.drives = DrivePair(network, self.drives_config, bus=s.can)
        self._parts.append(self.drives.close)
        self.drives.start()
        try:
            for url in s.lasers:
                self._lasers.append(LMS200(url, baud=s.lms_baud, units=s.units,
                                           **dict(s.lms_options)))
                self._parts.append(self._lasers[-1].close)
        except (LMS200Error, ValueError) as err:
            self.close()
            raise PlatformFault(f"laser {url} did not start: {err}") from None
        scans = self._scans()
        wheels = self.drives.sync()
        task = Task(start=Pose2D(*start) if start is not None else Pose2D(), goal=goal,
                    goal_tolerance=s.goal_tolerance)
        return task, Reading(time=time.time(), scans=scans, odom=wheels.odometry)

    def _scans(self) -> tuple[Scan, ...]:
        from hardware.lms200.driver import LMS200Error

        out = []
        for laser in self._lasers:
            try:
                out.append(laser.read_scan(newest=True))
            except LMS200Error as err:
                self.drives.trip(f"laser on {laser.url} stopped delivering")
                raise PlatformFault(f"laser on {laser.url} stopped delivering ({err}); "
                                    f"drives stopped: {self.drives.fault}") from None
        return tuple(out)

    def step(self, left: float, right: float) -> Reading:
        t0 = time.perf_counter()
        self.drives.command(left, right)
        t1 = time.perf_counter()
        scans = self._scans()
        t2 = time.perf_counter()
        wheels = self.drives.sync()
        t3 = time.perf_counter()
        return Reading(time=time.time(), scans=scans, odom=wheels.odometry,
                       timing={"serial": t2 - t1, "can": (t1 - t0) + (t3 - t2)})

    def close(self) -> None:
        """Stop and disable the drives, stop the lasers, release the bus and the ports."""
        while self._parts:
            self._parts.pop()()
        self._lasers = []
