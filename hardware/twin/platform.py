"""`TwinPlatform`: the simulated world behind the robot's real wire protocols.

The robot stack talks to the twin exactly as to the robot (`hardware.platforms.
RobotPlatform`): the laser is the LMS 200 driver (`hardware.lms200.driver.LMS200`, polled
at 500 kBd) on a pseudo-terminal served by the byte-exact emulator, which ray-casts the
world at the laser's true pose; the wheels are `hardware.drives.DrivePair` on python-can's
virtual bus, where two `SimDriveNode` CiA 402 nodes drive the simulated body.

Time: the plant (the Gymnasium env, stepped ``plant_substeps`` times per control period)
advances on each SYNC the host sends, after the RPDOs before it, so an episode is as
deterministic as the simulation; while the host waits (a stalled loop, a dead laser) the
plant stands still. After a fault the plant is run on until both wheels stand, and
`stop_time_s` says how long that took in plant time from the fault.

Faults to inject (``TwinConfig.fault`` at control step ``fault_step``): ``"drive"``
(error ``fault_code`` on the ``fault_drive``), ``"heartbeat"`` (that drive's heartbeat
stops), ``"laser"`` (the serial link goes deaf and mute), ``"bus_off"`` (the host's CAN
controller goes bus-off).
"""

from __future__ import annotations

import dataclasses
import itertools
import os
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import canopen
import numpy as np

from corridor_env.config import build, require_positive
from corridor_env.geometry import Pose2D, Scan
from corridor_env.platform import Body, PlatformFault, Reading, SimPlatform, Task, Truth
from hardware.drives import DriveFault, DrivePair, DrivesConfig, WheelConfig
from hardware.drives.cia402 import SYNC_ID, State
from hardware.lms200.driver import LMS200, LMS200Error
from hardware.lms200.emulator import Emulator, EmulatorConfig, world_source
from hardware.twin.bus import SwitchableBus
from hardware.twin.drive_node import SimDriveNode

__all__ = ["TwinConfig", "TwinPlatform", "FAULTS", "WALL_CLOCK_LIMITS"]

FAULTS = ("drive", "heartbeat", "laser", "bus_off")
_CHANNELS = itertools.count()
_LMS_OPTIONS = {"settle": 0.02, "probe_timeout": 0.5, "inter_byte_timeout": 0.05,
                "mode_timeout": 1.0,
                "retries": 2, "recoveries": 1, "reconnect_delay": 0.05}


WALL_CLOCK_LIMITS = {"watchdog_s": 1.0, "heartbeat_timeout_s": 1.0, "master_timeout_s": 1.0,
                     "pdo_timeout_s": 2.0}
"""The twin's defaults for the drives' wall-clock limits, wider than the robot's: the
plant stands still while the host stalls, so a stall is harmless here, and a shared
machine (CI) can stall a process for longer than 0.2 s. Pass ``drives={"watchdog_s":
0.2}`` to run the twin with the robot's limits."""


@dataclass(frozen=True)
class TwinConfig:
    """How the twin runs.

    ``lms_baud`` the serial rate; ``time_scale`` the emulated LMS's device seconds per
    wall second; ``lms_timeout_s`` [s] per serial request before the driver retries;
    ``plant_substeps`` plant steps per control period; ``drives``: overrides of the
    `DrivesConfig` the twin derives from the simulated robot (its wheels, limits and
    control period) and of `WALL_CLOCK_LIMITS`; ``fault`` one of `FAULTS` or None, injected at control step
    ``fault_step`` on ``fault_drive`` (``"left"``/``"right"``) with error ``fault_code``.
    """

    lms_baud: int = 500000
    time_scale: float = 4.0
    lms_timeout_s: float = 0.2
    plant_substeps: int = 5
    drives: Mapping[str, Any] = field(default_factory=dict)
    fault: str | None = None
    fault_step: int = 30
    fault_drive: str = "right"
    fault_code: int = 0x3210

    def __post_init__(self) -> None:
        require_positive(self, "time_scale", "lms_timeout_s", "plant_substeps", "fault_step")
        if self.fault is not None and self.fault not in FAULTS:
            raise ValueError(f"TwinConfig.fault must be None or one of {FAULTS}, got {self.fault!r}")
        if self.fault_drive not in ("left", "right"):
            raise ValueError(f"TwinConfig.fault_drive must be 'left' or 'right', "
                             f"got {self.fault_drive!r}")
        if not isinstance(self.drives, Mapping):
            raise ValueError(f"TwinConfig.drives must be a mapping of DrivesConfig fields, "
                             f"got {self.drives!r}")


class _World:
    """The plant's current world, for the emulator's ray cast (the env makes a new one
    at every reset)."""

    def __init__(self, sim: SimPlatform, lock: threading.Lock) -> None:
        self._sim = sim
        self._lock = lock

    def cast_pose(self, pose: Pose2D, angles: np.ndarray, max_range: float) -> np.ndarray:
        with self._lock:  # not while the plant steps
            return self._sim.env.unwrapped.world.cast_pose(pose, angles, max_range)


class TwinPlatform:
    """The twin of ``scenario`` (``env_kwargs`` as for the env; ``dt`` is the control
    period)."""

    has_truth = True
    stages = ("serial", "can")

    def __init__(self, scenario: str = "straight", *, config: TwinConfig | None = None,
                 max_steps: int | None = None, **env_kwargs: Any) -> None:
        self.config = config or TwinConfig()
        k = int(self.config.plant_substeps)
        dt = float(env_kwargs.pop("dt", 0.1))
        env_kwargs.setdefault("max_episode_steps", (max_steps or 1000) * k)
        self._sim = SimPlatform(scenario, dt=dt / k, **env_kwargs)
        u = self._sim.env.unwrapped
        rc = u.robot_config
        self.body = Body(track_width=rc.track_width, max_wheel_speed=rc.max_wheel_speed,
                         max_wheel_accel=rc.max_wheel_accel, length=rc.length, width=rc.width,
                         dt=dt)
        self.mounts = (u.lasers[0].mount,)
        derived = DrivesConfig(track_width=rc.track_width, max_wheel_speed=rc.max_wheel_speed,
                               max_wheel_accel=rc.max_wheel_accel, control_period_s=dt,
                               wheel=WheelConfig(wheel_diameter=2 * rc.wheel_radius))
        self.drives_config = dataclasses.replace(derived, **{**WALL_CLOCK_LIMITS,
                                                                 **dict(self.config.drives)})
        self._h = dt / k
        self._plant_lock = threading.Lock()
        self._parts: list[Any] = []
        self.drives: DrivePair | None = None
        self.stop_time_s: float | None = None
        self.fault_time: float | None = None

    @classmethod
    def from_config(cls, cfg: Any) -> TwinPlatform:
        """``platform_params``: `TwinConfig` fields."""
        return cls(cfg.scenario, config=build(TwinConfig, dict(cfg.platform_params)),
                   max_steps=cfg.max_steps, render_mode=cfg.render_mode, **dict(cfg.env_kwargs))

    # -- wiring ----------------------------------------------------------------------------
    def _connect(self, seed: int) -> None:
        """A fresh bus with two drive nodes, the drives' master, the LMS on a pty."""
        channel = f"twin-{os.getpid()}-{next(_CHANNELS)}"
        cfg = self.drives_config
        nodes_net = canopen.Network()
        nodes_net.connect(interface="virtual", channel=channel)
        self._parts.append(nodes_net.disconnect)
        self._nodes = tuple(
            SimDriveNode(nodes_net, spec.node_id, counts_per_rev=cfg.wheel.counts_per_rev,
                         velocity_unit_rpm=cfg.wheel.velocity_unit_rpm,
                         accel_unit_rpm_s=cfg.wheel.accel_unit_rpm_s)
            for spec in cfg.drives)
        for node in self._nodes:
            self._parts.append(node.close)
        nodes_net.subscribe(SYNC_ID, self._on_sync)
        self._bus = SwitchableBus(channel)
        master = canopen.Network(self._bus)
        master.connect()
        self._parts.append(master.disconnect)
        mount = self.mounts[0]
        source = world_source(_World(self._sim, self._plant_lock), lambda t: self._pose.compose(mount))
        self._emulator = Emulator(source, config=EmulatorConfig(time_scale=self.config.time_scale),
                                  rng=np.random.default_rng(seed))
        self._parts.append(self._emulator.close)
        self.url = self._emulator.serve_pty()
        self._laser = LMS200(self.url, baud=self.config.lms_baud, streaming=False, units="cm",
                             timeout=self.config.lms_timeout_s, **_LMS_OPTIONS)
        self._parts.append(self._laser.close)
        self.drives = DrivePair(master, cfg, bus=f"virtual:{channel}")
        self._parts.append(self.drives.close)
        self.drives.start()

    def _disconnect(self) -> None:
        while self._parts:
            self._parts.pop()()  # last made, first closed: the drives before their bus

    # -- the plant -------------------------------------------------------------------------
    def _wheel_speeds(self) -> tuple[float, float]:
        wheel = self.drives_config.wheel
        speeds = [(-1 if spec.invert else 1) * wheel.units_to_speed(node.velocity)
                  for spec, node in zip(self.drives_config.drives, self._nodes, strict=True)]
        return speeds[0], speeds[1]

    def _tick(self) -> None:
        """One plant step of ``dt / plant_substeps``: motors, then the body."""
        with self._plant_lock:
            for node in self._nodes:
                node.advance(self._h)
            reading = self._sim.step(*self._wheel_speeds())
        self._pose, self._time = reading.truth.pose, reading.time
        self._collided |= reading.truth.collision
        self._last = reading

    def _on_sync(self, can_id: int, data: bytes, timestamp: float) -> None:
        for _ in range(int(self.config.plant_substeps)):
            self._tick()
        for node in self._nodes:
            node.transmit_tpdos()

    def _truth(self) -> Truth:
        t = self._last.truth
        return dataclasses.replace(t, collision=self._collided)

    # -- the Platform interface ------------------------------------------------------------
    def reset(self, seed: int, start: tuple[float, float, float] | None = None,
              goal: tuple[float, float] | None = None) -> tuple[Task, Reading]:
        self._disconnect()
        task, first = self._sim.reset(seed, start, goal)
        self._pose, self._time, self._last, self._collided = first.truth.pose, first.time, first, False
        self._steps, self.stop_time_s, self.fault_time = 0, None, None
        self._connect(seed)
        wheels = self.drives.sync()  # the encoders' origin
        return task, Reading(time=self._time, scans=(self._scan(),), odom=wheels.odometry,
                             truth=self._truth())

    def step(self, left: float, right: float) -> Reading:
        self._steps += 1
        self._collided = False
        if self._steps == self.config.fault_step and self.config.fault is not None:
            self._inject(self.config.fault)
        t0 = time.perf_counter()
        try:
            self.drives.command(left, right)
            wheels = self.drives.sync()
        except DriveFault:
            self._stop_robot()
            raise
        t1 = time.perf_counter()
        scan = self._scan()
        t2 = time.perf_counter()
        ended = self._last.ended
        return Reading(time=self._time, scans=(scan,), odom=wheels.odometry, truth=self._truth(),
                       ended=ended, timing={"serial": t2 - t1, "can": t1 - t0})

    def _scan(self) -> Scan:
        try:
            scan = self._laser.read_scan()
        except LMS200Error as err:
            self.drives.trip(f"laser on {self.url} stopped delivering")
            self._stop_robot()
            raise PlatformFault(f"laser on {self.url} stopped delivering ({err}); drives "
                                f"stopped: {self.drives.fault}") from None
        return scan.replace(stamp=self._time)

    # -- faults ----------------------------------------------------------------------------
    def _inject(self, fault: str) -> None:
        self.fault_time = self._time
        node = self._nodes[0 if self.config.fault_drive == "left" else 1]
        if fault == "drive":
            node.inject_fault(self.config.fault_code)
            deadline = time.monotonic() + 10.0
            while self.drives.fault is None and time.monotonic() < deadline:
                time.sleep(0.001)  # the host hears the EMCY (well under a control period)
        elif fault == "heartbeat":
            node.lose_heartbeat()
        elif fault == "laser":
            dev = self._emulator.device  # the emulator's pulled-cable fault, now
            with self._emulator._lock:
                dev.faults = dataclasses.replace(dev.faults, link_down_s=30.0)
                dev.stats.link_drops += 1
                dev.link_down_request = True
        else:
            self._bus.bus_off()

    def _stop_robot(self) -> None:
        """Let every drive react (the host's quick stop, or their own fault reaction when
        the bus is gone), then run the plant until both wheels stand."""
        if self.fault_time is None:
            self.fault_time = self._time
        deadline = time.monotonic() + self.drives_config.master_timeout_s + 2.0
        while any(n.state is State.OPERATION_ENABLED for n in self._nodes) and \
                time.monotonic() < deadline:
            time.sleep(0.001)
        for _ in range(int(round(5.0 / self._h))):
            if all(n.velocity == 0.0 for n in self._nodes):
                break
            self._tick()
        self.stop_time_s = self._time - self.fault_time

    def close(self) -> None:
        self._disconnect()
        self._sim.close()

