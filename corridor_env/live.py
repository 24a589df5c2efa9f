"""A live view of the closed loop in Foxglove, and an MCAP recording of it (foxglove-sdk).

`LiveView` is an observer of `corridor_env.loop.run_episode`: after every reading it
publishes what the loop saw and did, on a Foxglove WebSocket server (open Foxglove,
"Open connection", Foxglove WebSocket, ``ws://HOST:PORT``) and/or into an MCAP file
(open it in Foxglove, or read it with any MCAP reader). From the terminal::

    python -m corridor_env.loop --scenario u_trap --planner wavefront --foxglove [--mcap run.mcap]

Frames: ``world`` is the map frame (the scenario's walls, start and goal);
``base_link`` is the robot where the localizer believes it is, ``base_link_true`` where
it is (on platforms with ground truth); ``laser`` (``laser_1``, ...) is each scanner on
``base_link`` at its mount, so the scan drawn over the map shows the localization error.

Topics (Foxglove schemas, protobuf-encoded):

========================  ===============  ==============================================
``/tf``                   FrameTransforms  world -> base_link, world -> base_link_true,
                                           base_link -> laser
``/scan`` (``/scan_1``)   LaserScan        the scan in its laser frame (REP-117 values)
``/pose/estimate``        PoseInFrame      the localizer's estimate, in world
``/pose/true``            PoseInFrame      the true pose, in world (with ground truth)
``/path/estimate``        PosesInFrame     the estimated path so far
``/path/true``            PosesInFrame     the true path so far
``/planner/path``         PosesInFrame     the planner's planned path (wavefront)
``/planner/target``       SceneUpdate      the point the planner steers toward
``/map``                  SceneUpdate      walls as lines, the start and the goal
========================  ===============  ==============================================

Message times are the platform's clock (sim time from 0 s), so an MCAP of a simulated
episode is the same for the same seed. ``speed`` paces publishing to the platform clock
(1: real time, so the view can be watched; 0: as fast as the loop runs). ``foxglove`` is
imported only when a `LiveView` is made.
"""

from __future__ import annotations

import math
import os
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from corridor_env.geometry import Pose2D

if TYPE_CHECKING:
    from corridor_env.loop import Step

__all__ = ["LiveView", "TOPICS"]

TOPICS = ("/tf", "/scan", "/pose/estimate", "/pose/true", "/path/estimate", "/path/true",
          "/planner/path", "/planner/target", "/map")
"""The topics a `LiveView` advertises from the start (more lasers add ``/scan_1``, ...)."""

PATH_EVERY = 5
"""Publish the paths every this many readings (each message holds the whole path)."""
MAP_EVERY = 50
"""Re-publish the map this often, so a Foxglove that connects late still gets it."""
LINGER_S = 0.5
"""How long `LiveView.close` lets a subscribed client's queue drain before stopping [s]."""
PATH_SPACING_M = 0.02
"""Keep a path pose when the robot moved this far [m] (or turned 0.05 rad) since the last."""


class LiveView:
    """Publish each closed-loop `Step` to Foxglove.

    ``port``: serve a Foxglove WebSocket on ``host:port`` (0: any free port; None: no
    server, an MCAP only); ``host``: the address to bind (127.0.0.1: this machine only;
    0.0.0.0: every interface). ``mcap``: also write every message to this MCAP file (an
    existing one is refused unless ``overwrite``). ``speed``: publishing is paced to the
    platform clock times ``speed`` (1: real time; 0: no pacing). ``wait_s``: before the
    first message, wait up to this long [s] for a client to subscribe to every topic.
    Use it as a context manager, or call `close`.
    """

    def __init__(self, *, port: int | None = 8765, host: str = "127.0.0.1",
                 mcap: str | os.PathLike[str] | None = None, overwrite: bool = False,
                 speed: float = 1.0, wait_s: float = 0.0, name: str = "corridor-env") -> None:
        if port is None and mcap is None:
            raise ValueError("LiveView needs a port to serve, an mcap file to write, or both")
        if port is not None and not 0 <= int(port) <= 65535:
            raise ValueError(f"LiveView port must be in [0, 65535], got {port!r}")
        if not (math.isfinite(speed) and speed >= 0.0):
            raise ValueError(f"LiveView speed must be a finite number >= 0, got {speed!r}")
        if not (math.isfinite(wait_s) and wait_s >= 0.0):
            raise ValueError(f"LiveView wait_s must be a finite number >= 0, got {wait_s!r}")
        if mcap is not None and Path(mcap).exists() and not overwrite:
            raise ValueError(f"{mcap} exists; refusing to overwrite it (allow it with "
                             f"overwrite / --overwrite)")
        import foxglove
        from foxglove import channels as ch
        from foxglove.websocket import Capability

        self.speed, self.wait_s = float(speed), float(wait_s)
        self._context = foxglove.Context()
        self._listener = _Subscriptions()
        self._server = None
        if port is not None:
            self._server = foxglove.start_server(
                name=name, host=host, port=int(port), context=self._context,
                capabilities=[Capability.Time], server_listener=self._listener)
        self._mcap = None
        if mcap is not None:
            self._mcap = foxglove.open_mcap(Path(mcap), allow_overwrite=overwrite,
                                            context=self._context)
        c = self._context
        self._tf = ch.FrameTransformsChannel("/tf", context=c)
        self._scans = [ch.LaserScanChannel("/scan", context=c)]
        self._pose_est = ch.PoseInFrameChannel("/pose/estimate", context=c)
        self._pose_true = ch.PoseInFrameChannel("/pose/true", context=c)
        self._path_est = ch.PosesInFrameChannel("/path/estimate", context=c)
        self._path_true = ch.PosesInFrameChannel("/path/true", context=c)
        self._planned = ch.PosesInFrameChannel("/planner/path", context=c)
        self._target = ch.SceneUpdateChannel("/planner/target", context=c)
        self._map = ch.SceneUpdateChannel("/map", context=c)
        self._host = host
        self._count = 0
        self._paths: dict[str, list[Pose2D]] = {"estimate": [], "true": []}
        self._clock: tuple[float, float] | None = None  # (first platform time, its wall time)

    @property
    def url(self) -> str | None:
        """The WebSocket address Foxglove opens (None without a server)."""
        return None if self._server is None else f"ws://{self._host}:{self._server.port}"

    @property
    def port(self) -> int | None:
        """The port the server listens on (the free one chosen for ``port=0``)."""
        return None if self._server is None else int(self._server.port)

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Finish the MCAP file and stop the server (after `LINGER_S` when a client is
        subscribed, so the last messages leave the server's queue)."""
        if self._mcap is not None:
            self._mcap.close()
            self._mcap = None
        if self._server is not None:
            if self._listener.any():
                time.sleep(LINGER_S)
            self._server.stop()
            self._server = None

    def __call__(self, step: Step) -> None:
        """Publish one `Step` (the `run_episode` observer interface)."""
        from foxglove.messages import FrameTransforms, PoseInFrame, Timestamp

        reading, t = step.reading, float(step.reading.time)
        if self._count == 0:
            self._wait_for_client()
        self._pace(t)
        ns = max(int(round(t * 1e9)), 0)
        stamp = Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)
        truth = None if reading.truth is None else reading.truth.pose
        transforms = [_transform(stamp, "world", "base_link", step.estimate)]
        if truth is not None:
            transforms.append(_transform(stamp, "world", "base_link_true", truth))
        for i, mount in enumerate(step.mounts):
            transforms.append(_transform(stamp, "base_link", _laser_frame(i), mount))
        self._tf.log(FrameTransforms(transforms=transforms), log_time=ns)
        for i, scan in enumerate(reading.scans):
            self._scan_channel(i).log(_laser_scan(stamp, _laser_frame(i), scan), log_time=ns)
        self._pose_est.log(PoseInFrame(timestamp=stamp, frame_id="world",
                                       pose=_pose(step.estimate)), log_time=ns)
        self._extend("estimate", step.estimate)
        if truth is not None:
            self._pose_true.log(PoseInFrame(timestamp=stamp, frame_id="world", pose=_pose(truth)),
                                log_time=ns)
            self._extend("true", truth)
        if self._count % PATH_EVERY == 0:
            self._path_est.log(_poses(stamp, self._paths["estimate"]), log_time=ns)
            if truth is not None:
                self._path_true.log(_poses(stamp, self._paths["true"]), log_time=ns)
        command = step.command
        if command is not None:
            if getattr(command, "path", ()):
                self._planned.log(_poses(stamp, [Pose2D(x, y, 0.0) for x, y in command.path]),
                                  log_time=ns)
            if getattr(command, "target", None) is not None:
                self._target.log(_markers(stamp, "target", [command.target], (0.1, 0.4, 1.0)),
                                 log_time=ns)
        if self._count % MAP_EVERY == 0:
            self._map.log(_map_update(stamp, step.task), log_time=ns)
        if self._server is not None:
            self._server.broadcast_time(ns)
        self._count += 1

    def _scan_channel(self, index: int) -> Any:
        from foxglove.channels import LaserScanChannel

        while len(self._scans) <= index:
            self._scans.append(LaserScanChannel(f"/scan_{len(self._scans)}",
                                                context=self._context))
        return self._scans[index]

    def _extend(self, which: str, pose: Pose2D) -> None:
        path = self._paths[which]
        if path:
            last = path[-1]
            turned = abs(math.remainder(pose.theta - last.theta, math.tau))
            if math.hypot(pose.x - last.x, pose.y - last.y) < PATH_SPACING_M and turned < 0.05:
                return
        path.append(pose)

    def _pace(self, t: float) -> None:
        now = time.monotonic()
        if self._clock is None:
            self._clock = (t, now)
            return
        if self.speed > 0.0:
            due = self._clock[1] + (t - self._clock[0]) / self.speed
            if due > now:
                time.sleep(due - now)

    def _wait_for_client(self) -> None:
        if self._server is None or self.wait_s <= 0.0:
            return
        self._listener.wait_for(set(TOPICS), self.wait_s)


class _Subscriptions:
    """A `foxglove.websocket.ServerListener` that tracks the subscribed topics."""

    def __init__(self) -> None:
        self._topics: set[str] = set()
        self._changed = threading.Condition()

    def wait_for(self, topics: set[str], timeout_s: float) -> bool:
        """Wait until every topic in ``topics`` has a subscriber, at most ``timeout_s``."""
        with self._changed:
            return self._changed.wait_for(lambda: topics <= self._topics, timeout=timeout_s)

    def any(self) -> bool:
        """Whether any topic has (had) a subscriber."""
        with self._changed:
            return bool(self._topics)

    def on_subscribe(self, client: Any, channel: Any) -> None:
        with self._changed:
            self._topics.add(channel.topic)
            self._changed.notify_all()

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        """Kept: another client may still hold the topic; only the first wait needs it."""

    def on_client_advertise(self, client: Any, channel: Any) -> None:
        """Clients do not publish to this server."""

    def on_client_unadvertise(self, client: Any, client_channel_id: int) -> None:
        """Clients do not publish to this server."""

    def on_message_data(self, client: Any, client_channel_id: int, data: bytes) -> None:
        """Clients do not publish to this server."""


def _laser_frame(index: int) -> str:
    return "laser" if index == 0 else f"laser_{index}"


def _pose(pose: Pose2D) -> Any:
    from foxglove.messages import Pose, Quaternion, Vector3

    half = 0.5 * pose.theta
    return Pose(position=Vector3(x=pose.x, y=pose.y, z=0.0),
                orientation=Quaternion(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half)))


def _transform(stamp: Any, parent: str, child: str, pose: Pose2D) -> Any:
    from foxglove.messages import FrameTransform, Quaternion, Vector3

    half = 0.5 * pose.theta
    return FrameTransform(timestamp=stamp, parent_frame_id=parent, child_frame_id=child,
                          translation=Vector3(x=pose.x, y=pose.y, z=0.0),
                          rotation=Quaternion(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half)))


def _laser_scan(stamp: Any, frame: str, scan: Any) -> Any:
    from foxglove.messages import LaserScan

    ranges = np.asarray(scan.ranges, dtype=np.float64)
    end = scan.angle_min + (ranges.size - 1) * scan.angle_increment
    return LaserScan(timestamp=stamp, frame_id=frame, pose=_pose(Pose2D()),
                     start_angle=float(scan.angle_min), end_angle=float(end),
                     ranges=ranges.tolist())


def _poses(stamp: Any, poses: list[Pose2D]) -> Any:
    from foxglove.messages import PosesInFrame

    return PosesInFrame(timestamp=stamp, frame_id="world", poses=[_pose(p) for p in poses])


def _color(rgb: tuple[float, float, float], alpha: float = 1.0) -> Any:
    from foxglove.messages import Color

    return Color(r=rgb[0], g=rgb[1], b=rgb[2], a=alpha)


def _spheres(stamp: Any, entity: str, points: list[tuple[float, float]],
             rgb: tuple[float, float, float], size: float = 0.25) -> Any:
    """A SceneEntity of spheres of diameter ``size`` [m] at ``points`` (x, y) [m] in world."""
    from foxglove.messages import SceneEntity, SpherePrimitive, Vector3

    spheres = [SpherePrimitive(pose=_pose(Pose2D(float(x), float(y), 0.0)),
                               size=Vector3(x=size, y=size, z=size), color=_color(rgb))
               for x, y in points]
    return SceneEntity(timestamp=stamp, frame_id="world", id=entity, spheres=spheres)


def _markers(stamp: Any, entity: str, points: list[tuple[float, float]],
             rgb: tuple[float, float, float], size: float = 0.25) -> Any:
    """A SceneUpdate of one `_spheres` entity."""
    from foxglove.messages import SceneUpdate

    return SceneUpdate(entities=[_spheres(stamp, entity, points, rgb, size)])


def _map_update(stamp: Any, task: Any) -> Any:
    """The walls as a line list, the start (green) and the goal (red), in world."""
    from foxglove.messages import (
        LinePrimitive,
        LinePrimitiveLineType,
        Point3,
        SceneEntity,
        SceneUpdate,
    )

    entities = []
    if task.walls is not None and len(task.walls):
        segments = np.asarray(task.walls, dtype=np.float64).reshape(-1, 2)
        points = [Point3(x=float(x), y=float(y), z=0.0) for x, y in segments]
        lines = LinePrimitive(type=LinePrimitiveLineType.LineList, thickness=0.05,
                              points=points, color=_color((0.1, 0.1, 0.1)))
        entities.append(SceneEntity(timestamp=stamp, frame_id="world", id="walls",
                                    lines=[lines]))
    entities.append(_spheres(stamp, "start", [(task.start.x, task.start.y)], (0.1, 0.7, 0.2),
                             0.35))
    if task.goal is not None:
        entities.append(_spheres(stamp, "goal", [task.goal], (0.9, 0.1, 0.1), 0.45))
    return SceneUpdate(entities=entities)
