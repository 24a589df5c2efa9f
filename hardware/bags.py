"""ROS bags: read and write ROS 1 ``.bag`` files and ROS 2 bags (sqlite3 or mcap storage)
with `rosbags` (pure Python, no ROS install).

A bag is read into a `CarmenLog`, the project's in-memory log, so that everything that
replays a CARMEN log replays a bag too:

- ``sensor_msgs/LaserScan`` on the scan topic -> the laser block (float32 readings widened
  to their shortest decimal, `widen_float32`). Each scan keeps its
  beam layout, ``range_min``/``range_max``, REP-117 values (``+inf`` no return, ``-inf``
  too close, ``nan`` error are kept; a reading above ``range_max`` becomes ``+inf``, one
  below ``range_min`` ``-inf``) and its intensities (when every scan has one per beam).
  Time is ``header.stamp``; any beam count; one layout per bag.
- odometry: ``nav_msgs/Odometry`` on an odometry topic, or the TF transforms
  ``odom_frame -> base_frame`` on ``/tf`` (``tf2_msgs/TFMessage``), each at its
  ``header.stamp``; interpolated linearly (heading unwrapped) at the scan stamps, held
  at the ends. Frame names match with or without a leading ``/``.
- the laser's mount: the TF ``base_frame -> <scan frame_id>`` (``/tf_static`` or
  ``/tf``), stored as the ``robot_frontlaser_*`` PARAMs (`hardware.platforms.log_mount`);
  none found: the mount is zero.

`write_bag` writes a `CarmenLog` the other way: ``/scan`` (frame ``laser``), ``/odom``
(``odom`` -> ``base_link``, one message per scan with the odometry the scan carries),
``/tf`` with the same transform, ``/tf_static`` with ``base_link -> laser`` (the log's
mount), and optional ``geometry_msgs/PoseStamped`` topics (estimates, ground truth).
The format comes from the path: ``*.bag`` ROS 1; anything else a ROS 2 bag folder, mcap
storage for ``*.mcap``, else sqlite3 (``storage=`` overrides).
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from corridor_env.geometry import Pose2D, compose_arrays
from corridor_env.laser_source import ScanGeometry
from hardware.logs import (
    CarmenLog,
    LaserMessages,
    OdomMessages,
    Param,
    block_geometry,
    read_carmen,
    rep117_ranges,
)

__all__ = ["add_bag_arguments", "bag_options", "read_log", "read_bag", "write_bag", "write_episode_bag", "widen_float32", "bag_kind", "BagError", "MOUNT_PARAMS_FRONT",
           "stamp_to_time", "yaw_of", "LASERSCAN", "ODOMETRY", "TFMESSAGE", "POSESTAMPED"]

LASERSCAN = "sensor_msgs/msg/LaserScan"
ODOMETRY = "nav_msgs/msg/Odometry"
TFMESSAGE = "tf2_msgs/msg/TFMessage"
POSESTAMPED = "geometry_msgs/msg/PoseStamped"
MOUNT_PARAMS_FRONT = ("robot_frontlaser_offset", "robot_frontlaser_side_offset",
                      "robot_frontlaser_angular_offset")


class BagError(ValueError):
    """A bag that cannot be read as asked (the message names the bag and what is missing)."""


def bag_kind(path: str | os.PathLike[str]) -> str:
    """``"ros1"`` for a ``*.bag`` path, else ``"ros2"`` (a bag folder, or a file in one)."""
    return "ros1" if Path(path).suffix == ".bag" else "ros2"


def _frame(name: str) -> str:
    return name.lstrip("/")


def stamp_to_time(t: float) -> tuple[int, int]:
    """A stamp [s] as ROS ``(sec, nanosec)``; ValueError when negative or not finite."""
    if not math.isfinite(t) or t < 0.0:
        raise ValueError(f"a ROS time stamp must be finite and >= 0, got {t}")
    sec = math.floor(t)
    nsec = int(round((t - sec) * 1e9))
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return int(sec), nsec


def _seconds(stamp: Any) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def yaw_of(q: Any) -> float:
    """Heading [rad] of a quaternion message (rotation about z)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


# -- reading ------------------------------------------------------------------------------


def add_bag_arguments(parser: argparse.ArgumentParser) -> None:
    """The command-line flags of `read_bag`'s options (for a ``--bag`` source)."""
    bag = parser.add_argument_group("bag options (with --bag)")
    bag.add_argument("--scan-topic", default=None, metavar="TOPIC",
                     help="sensor_msgs/LaserScan topic (default: /scan)")
    bag.add_argument("--odom-topic", default=None, metavar="TOPIC",
                     help="nav_msgs/Odometry topic; without it the odometry is taken from TF "
                          "(/tf: --odom-frame -> --base-frame)")
    bag.add_argument("--odom-frame", default=None, metavar="FRAME",
                     help="TF parent frame of the odometry (default: odom)")
    bag.add_argument("--base-frame", default=None, metavar="FRAME",
                     help="the robot's TF frame (default: base_link); the laser's mount is "
                          "the TF from it to the scans' frame_id")


def bag_options(args: argparse.Namespace) -> dict[str, Any] | None:
    """`read_bag`'s options from ``args.bag`` and the `add_bag_arguments` flags (None
    without ``--bag``; a flag without it is a ValueError naming the flag)."""
    given = {k: getattr(args, k) for k in ("scan_topic", "odom_topic", "odom_frame", "base_frame")
             if getattr(args, k) is not None}
    if args.bag is None:
        if given:
            flag = "--" + next(iter(given)).replace("_", "-")
            raise ValueError(f"{flag} needs --bag")
        return None
    return {"scan_topic": given.get("scan_topic", "/scan"), "odom_topic": given.get("odom_topic"),
            "odom_frame": given.get("odom_frame", "odom"),
            "base_frame": given.get("base_frame", "base_link")}


def read_log(path: str | os.PathLike[str], bag: Mapping[str, Any] | None = None) -> CarmenLog:
    """A CARMEN log (``bag`` None), or a bag read with `read_bag`'s options ``bag``."""
    if bag is None:
        return read_carmen(path)
    return read_bag(path, **bag)


def _reader_path(path: Path) -> Path:
    if path.is_file() and path.suffix in (".db3", ".mcap") and (path.parent / "metadata.yaml").is_file():
        return path.parent
    return path


def read_bag(path: str | os.PathLike[str], *, scan_topic: str = "/scan",
             odom_topic: str | None = None, odom_frame: str = "odom",
             base_frame: str = "base_link") -> CarmenLog:
    """Read a ROS 1 or ROS 2 bag into a `CarmenLog` (see the module docstring).

    ``odom_topic`` None takes the odometry from TF (``odom_frame -> base_frame``).
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    bag = _reader_path(Path(path))
    if not bag.exists():
        raise BagError(f"{bag}: no such bag")
    try:
        reader = AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as exc:  # rosbags raises its own error types per format
        raise BagError(f"{bag}: cannot open as a ROS bag ({type(exc).__name__}: {exc})") from None
    try:
        topics = {c.topic: c.msgtype for c in reader.connections}
        scans = _read_scans(reader, bag, scan_topic, topics)
        if odom_topic is not None:
            odom = _read_odometry_topic(reader, bag, odom_topic, topics)
        else:
            odom = _read_tf_odometry(reader, bag, odom_frame, base_frame, topics)
        mount = _read_mount(reader, base_frame, scans["frame"], topics)
    finally:
        reader.close()
    return _as_log(bag, scans, odom, mount)


def _connections(reader: Any, topic: str) -> list:
    return [c for c in reader.connections if c.topic == topic]


def _need_topic(bag: Path, topic: str, msgtype: str, topics: dict[str, str], what: str) -> None:
    if topic not in topics:
        listed = ", ".join(f"{t} ({m})" for t, m in sorted(topics.items())) or "none"
        raise BagError(f"{bag}: no topic {topic} for the {what}; its topics: {listed}")
    if topics[topic] != msgtype:
        raise BagError(f"{bag}: topic {topic} holds {topics[topic]}, not {msgtype}")


def widen_float32(values: NDArray[np.float32]) -> NDArray[np.float64]:
    """float32 readings as float64, each the shortest decimal (at most 8 places) that
    rounds to the same float32: a float32 1.23 reads as 1.23, not 1.2300000190734863.
    The float32 value is unchanged; non-finite values pass through."""
    x32 = np.asarray(values, dtype=np.float32)
    x64 = x32.astype(np.float64)
    out = x64.copy()
    todo = np.isfinite(x64)
    with np.errstate(over="ignore", invalid="ignore"):
        for places in range(9):
            if not todo.any():
                break
            cand = np.round(x64[todo], places)
            ok = cand.astype(np.float32) == x32[todo]
            idx = np.flatnonzero(todo)[ok]
            out[idx] = cand[ok]
            todo[idx] = False
    return out


def _read_scans(reader: Any, bag: Path, topic: str, topics: dict[str, str]) -> dict[str, Any]:
    _need_topic(bag, topic, LASERSCAN, topics, "scans")
    stamps, ranges, inten = [], [], []
    layout = frame = None
    for conn, _, raw in reader.messages(connections=_connections(reader, topic)):
        msg = reader.deserialize(raw, conn.msgtype)
        r = widen_float32(msg.ranges)
        this = (r.size, float(msg.angle_min), float(msg.angle_increment),
                float(msg.range_min), float(msg.range_max))
        if layout is None:
            layout, frame = this, _frame(msg.header.frame_id)
            if r.size < 1 or not this[4] > this[3] >= 0.0 or this[2] == 0.0:
                raise BagError(f"{bag}: {topic}: the first scan has {r.size} beams, angle_increment "
                               f"{this[2]}, range_min {this[3]}, range_max {this[4]}")
        elif this[0] != layout[0] or not np.allclose(this[1:], layout[1:], rtol=0, atol=1e-6):
            raise BagError(f"{bag}: {topic}: scan {len(stamps)} has layout {this}, the first "
                           f"{layout} (beams, angle_min, increment, range_min, range_max); "
                           "one bag keeps one layout")
        with np.errstate(invalid="ignore"):
            r = np.where(r > layout[4], np.inf, np.where(r < layout[3], -np.inf, r))
        stamps.append(_seconds(msg.header.stamp))
        ranges.append(r)
        i = np.asarray(msg.intensities, dtype=np.float64)
        inten.append(i if i.size == r.size else None)
    if not stamps:
        raise BagError(f"{bag}: topic {topic} has no messages")
    n, amin, inc, rmin, rmax = layout
    return {"stamp": np.array(stamps), "ranges": np.array(ranges), "frame": frame,
            "geometry": ScanGeometry(n_beams=n, angle_min=amin, angle_increment=inc,
                                     range_min=rmin, range_max=rmax),
            "intensities": None if any(i is None for i in inten) else np.array(inten)}


def _read_odometry_topic(reader: Any, bag: Path, topic: str, topics: dict[str, str]
                         ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    _need_topic(bag, topic, ODOMETRY, topics, "odometry")
    rows = []
    for conn, _, raw in reader.messages(connections=_connections(reader, topic)):
        msg = reader.deserialize(raw, conn.msgtype)
        p = msg.pose.pose
        rows.append((_seconds(msg.header.stamp), p.position.x, p.position.y, yaw_of(p.orientation),
                     msg.twist.twist.linear.x, msg.twist.twist.angular.z))
    if not rows:
        raise BagError(f"{bag}: topic {topic} has no messages")
    table = np.array(rows)
    return table[:, 0], table[:, 1:4], table[:, 4:6]


def _transforms(reader: Any, names: tuple[str, ...]) -> Any:
    conns = [c for c in reader.connections if c.topic in names and c.msgtype == TFMESSAGE]
    for conn, _, raw in reader.messages(connections=conns):
        yield from reader.deserialize(raw, conn.msgtype).transforms


def _read_tf_odometry(reader: Any, bag: Path, parent: str, child: str, topics: dict[str, str]
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    rows = []
    for tf in _transforms(reader, ("/tf",)):
        if _frame(tf.header.frame_id) == _frame(parent) and _frame(tf.child_frame_id) == _frame(child):
            t = tf.transform
            rows.append((_seconds(tf.header.stamp), t.translation.x, t.translation.y,
                         yaw_of(t.rotation)))
    if not rows:
        raise BagError(f"{bag}: no TF {parent} -> {child} on /tf for the odometry (name the "
                       "frames, or an odometry topic)")
    table = np.array(rows)
    return table[:, 0], table[:, 1:4], np.zeros((len(rows), 2))


def _read_mount(reader: Any, base: str, laser: str, topics: dict[str, str]) -> Pose2D:
    if _frame(base) == laser:
        return Pose2D()
    for tf in _transforms(reader, ("/tf_static", "/tf")):
        if _frame(tf.header.frame_id) == _frame(base) and _frame(tf.child_frame_id) == laser:
            t = tf.transform
            return Pose2D(t.translation.x, t.translation.y, yaw_of(t.rotation))
    return Pose2D()


def _as_log(bag: Path, scans: dict[str, Any], odom: tuple, mount: Pose2D) -> CarmenLog:
    stamp, pose, vel = odom
    order = np.argsort(stamp, kind="stable")
    n_odom = len(stamp)
    odom_block = OdomMessages(
        pose=pose[order], tv=vel[order, 0], rv=vel[order, 1], accel=np.zeros(n_odom),
        stamp=stamp[order], host=("bag",) * n_odom, logger_stamp=stamp[order] - stamp.min(),
        line=np.zeros(n_odom, dtype=np.int64))
    n = len(scans["stamp"])
    odom_at = odom_block.pose_at(scans["stamp"])
    laser = LaserMessages(
        ranges=scans["ranges"], laser_pose=compose_arrays(odom_at, mount.as_array()),
        odom_pose=odom_at, stamp=scans["stamp"], host=("bag",) * n,
        logger_stamp=scans["stamp"] - scans["stamp"].min(), line=np.zeros(n, dtype=np.int64),
        geometry=scans["geometry"], intensities=scans["intensities"]).sorted()
    params = tuple(Param(name, repr(v), "bag") for name, v in
                   zip(MOUNT_PARAMS_FRONT, (mount.x, mount.y, mount.theta), strict=True))
    return CarmenLog(laser=laser, odom=odom_block, params=params, source=str(bag))


# -- writing ------------------------------------------------------------------------------


class _Out:
    """A ROS 1 or ROS 2 bag writer with one typestore and one connection per topic."""

    def __init__(self, path: Path, storage: str | None, overwrite: bool) -> None:
        from rosbags.typesys import Stores, get_typestore

        self.kind = bag_kind(path)
        storage = storage or ("mcap" if path.suffix == ".mcap" else "sqlite3")
        if storage not in ("sqlite3", "mcap"):
            raise ValueError(f"storage must be 'sqlite3' or 'mcap', got {storage!r}")
        if path.exists():
            if not overwrite:
                raise FileExistsError(f"{path} exists; pass overwrite=True (--overwrite) to replace it")
            _remove(path)
        if self.kind == "ros1":
            from rosbags.rosbag1 import Writer
            from rosbags.typesys import get_types_from_msg

            self.store = get_typestore(Stores.ROS1_NOETIC)
            if TFMESSAGE not in self.store.types:  # Noetic's store lacks tf2_msgs
                self.store.register(get_types_from_msg(
                    "geometry_msgs/TransformStamped[] transforms", TFMESSAGE))
            self.writer = Writer(path)
        else:
            from rosbags.rosbag2 import StoragePlugin, Writer

            self.store = get_typestore(Stores.ROS2_HUMBLE)
            plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
            self.writer = Writer(path, version=9, storage_plugin=plugin)
        self.writer.open()
        self.conns: dict[str, Any] = {}
        self.types = self.store.types

    def header(self, t: float, frame: str) -> Any:
        sec, nsec = stamp_to_time(t)
        stamp = self.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
        if self.kind == "ros1":
            return self.types["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=frame)
        return self.types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    def write(self, topic: str, msgtype: str, t: float, msg: Any) -> None:
        if topic not in self.conns:
            self.conns[topic] = self.writer.add_connection(topic, msgtype, typestore=self.store)
        sec, nsec = stamp_to_time(t)
        data = (self.store.serialize_ros1(msg, msgtype) if self.kind == "ros1"
                else self.store.serialize_cdr(msg, msgtype))
        self.writer.write(self.conns[topic], sec * 1_000_000_000 + nsec, data)

    def pose(self, x: float, y: float, theta: float) -> tuple[Any, Any]:
        t = self.types
        position = t["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0)
        q = t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(theta / 2),
                                              w=math.cos(theta / 2))
        return position, q

    def transform(self, t: float, parent: str, child: str, p: NDArray[np.float64]) -> Any:
        position, q = self.pose(*p)
        v = self.types["geometry_msgs/msg/Vector3"](x=position.x, y=position.y, z=0.0)
        tf = self.types["geometry_msgs/msg/Transform"](translation=v, rotation=q)
        return self.types["geometry_msgs/msg/TransformStamped"](
            header=self.header(t, parent), child_frame_id=child, transform=tf)

    def close(self) -> None:
        self.writer.close()


def _remove(path: Path) -> None:
    if path.is_dir():
        for child in path.iterdir():
            child.unlink()
        path.rmdir()
    else:
        path.unlink()


def write_bag(log: CarmenLog, path: str | os.PathLike[str], *, storage: str | None = None,
              poses: Mapping[str, tuple[NDArray[np.float64], NDArray[np.float64]]] | None = None,
              pose_frame: str = "map", overwrite: bool = False) -> Path:
    """Write ``log``'s front laser and its odometry as a bag (see the module docstring).

    ``poses`` maps a topic to ``(stamps (M,), poses (M, 3))`` written as
    ``geometry_msgs/PoseStamped`` in ``pose_frame`` (estimates, ground truth). Returns
    the bag's path.
    """
    from hardware.platforms import log_mount

    path = Path(path)
    block = log.laser
    if len(block) == 0:
        raise ValueError(f"{log.source}: no laser scans to write")
    g = block_geometry(block)
    out = _Out(path, storage, overwrite)
    try:
        t = out.types
        mount = log_mount(log)
        out.write("/tf_static", TFMESSAGE, float(block.stamp[0]), t["tf2_msgs/msg/TFMessage"](
            transforms=[out.transform(float(block.stamp[0]), "base_link", "laser",
                                      mount.as_array())]))
        empty = np.zeros(0, dtype=np.float32)
        cov = np.zeros(36, dtype=np.float64)
        for i in range(len(block)):
            stamp = float(block.stamp[i])
            ranges = rep117_ranges(block.ranges[i], g.range_max).astype(np.float32)
            inten = empty if block.intensities is None else block.intensities[i].astype(np.float32)
            out.write("/scan", LASERSCAN, stamp, t[LASERSCAN](
                header=out.header(stamp, "laser"), angle_min=g.angle_min,
                angle_max=g.angle_min + (g.n_beams - 1) * g.angle_increment,
                angle_increment=g.angle_increment, time_increment=0.0, scan_time=0.0,
                range_min=g.range_min, range_max=g.range_max, ranges=ranges, intensities=inten))
            position, q = out.pose(*block.odom_pose[i])
            pose = t["geometry_msgs/msg/PoseWithCovariance"](
                pose=t["geometry_msgs/msg/Pose"](position=position, orientation=q), covariance=cov)
            zero = t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
            twist = t["geometry_msgs/msg/TwistWithCovariance"](
                twist=t["geometry_msgs/msg/Twist"](linear=zero, angular=zero), covariance=cov)
            out.write("/odom", ODOMETRY, stamp, t[ODOMETRY](
                header=out.header(stamp, "odom"), child_frame_id="base_link", pose=pose,
                twist=twist))
            out.write("/tf", TFMESSAGE, stamp, t[TFMESSAGE](
                transforms=[out.transform(stamp, "odom", "base_link", block.odom_pose[i])]))
        for topic, (stamps, values) in (poses or {}).items():
            for s, p in zip(np.asarray(stamps, dtype=float), np.asarray(values, dtype=float),
                            strict=True):
                if not np.all(np.isfinite(p)):
                    continue
                position, q = out.pose(*p)
                out.write(topic, POSESTAMPED, float(s), t[POSESTAMPED](
                    header=out.header(float(s), pose_frame),
                    pose=t["geometry_msgs/msg/Pose"](position=position, orientation=q)))
    finally:
        out.close()
    return path



def write_episode_bag(result: Any, path: str | os.PathLike[str], *, storage: str | None = None,
                      overwrite: bool = False) -> Path:
    """A closed-loop episode (`corridor_env.episode.EpisodeResult`) as a bag: its scans,
    odometry and TF as in `write_bag` (stamped with the episode's time, from 0 s), the
    laser mount as ``/tf_static``, the localizer's estimate on ``/estimate`` and, with
    ground truth, the true pose on ``/ground_truth`` (PoseStamped in ``map``)."""
    tr = result.trace
    n = len(tr.time)
    amin, inc, rmin, rmax = tr.scan_geometry
    geometry = ScanGeometry(n_beams=tr.ranges.shape[1], angle_min=amin, angle_increment=inc,
                            range_min=rmin, range_max=rmax)
    odom = OdomMessages(pose=tr.odometry, tv=np.zeros(n), rv=np.zeros(n), accel=np.zeros(n),
                        stamp=tr.time, host=("sim",) * n, logger_stamp=tr.time - tr.time[0],
                        line=np.zeros(n, dtype=np.int64))
    laser = LaserMessages(ranges=tr.ranges, laser_pose=tr.estimate, odom_pose=tr.odometry,
                          stamp=tr.time, host=("sim",) * n, logger_stamp=tr.time - tr.time[0],
                          line=np.zeros(n, dtype=np.int64), geometry=geometry)
    params = tuple(Param(name, repr(float(v)), "sim") for name, v in
                   zip(MOUNT_PARAMS_FRONT, result.laser_mount, strict=True))
    log = CarmenLog(laser=laser, odom=odom, params=params, source="episode")
    poses = {"/estimate": (tr.time, tr.estimate)}
    if result.has_truth:
        poses["/ground_truth"] = (tr.time, tr.true_pose)
    return write_bag(log, path, storage=storage, poses=poses, overwrite=overwrite)
