"""Recorded laser logs in the CARMEN format: read, write, replay; ground-truth relations.

A CARMEN log holds one message per line, fields separated by whitespace; ``#`` starts a
comment. Supported messages (layout as in ``../shared/data/real/intel/README.md``)::

    PARAM  name value host logger_stamp
    ODOM   x y theta tv rv accel ipc_stamp host logger_stamp
    FLASER n r_1 .. r_n x y theta odom_x odom_y odom_theta ipc_stamp host logger_stamp
    RLASER (same as FLASER, the rear laser)
    ROBOTLASER1 type start_angle fov resolution max_range accuracy remission_mode
                n r_1 .. r_n m i_1 .. i_m laser_x laser_y laser_theta robot_x robot_y
                robot_theta tv rv forward_safety side_safety turn_axis ipc_stamp host logger_stamp
    ROBOTLASER2 (same as ROBOTLASER1, the rear laser)

FLASER lines have no beam layout: CARMEN's SICK convention is assumed (`carmen_geometry`).
ROBOTLASER lines carry theirs (start angle, resolution, maximum range) and their
remissions (kept as intensities when there is one per reading). A log's front laser is
its FLASER messages, or its ROBOTLASER1 messages when it has no FLASER (with both, the
ROBOTLASER1 copies are counted as skipped); the rear laser likewise. Any beam count is
read; one log keeps one beam count per laser.

Other message types (SYNC, TRUEPOS, NMEA...) are counted in `CarmenLog.skipped` and
otherwise ignored. Logs need not be in time order (the Intel log is not): every message
block is sorted by ``ipc_stamp`` (stable). Malformed lines raise `ValueError` naming the
file and line. Parsing works on whole blocks of lines with numpy (``np.fromstring``) rather
than per token, so the 16 MB Intel log reads in a fraction of a second.

Scans come out as `corridor_env.geometry.Scan` with REP-117 values: a reading at or
above the laser's maximum range (FLASER: `NO_RETURN_M`, 80 m) means no return (``+inf``),
a reading <= 0 is ``-inf``. FLASER beam ``i`` is at ``-90 deg + i * 1 deg`` (CARMEN's
convention for SICK scans; 180 beams span -90 .. +89 deg). ``.relations`` files (``t1 t2 x y z roll pitch yaw``) hold the
ground-truth relative motions of Kuemmerle et al. 2009; see `read_relations`.

``python -m hardware.logs convert IN OUT`` converts between CARMEN logs and ROS bags
(`convert`; the formats from the paths, see `hardware.bags`).
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Iterator
from dataclasses import MISSING, dataclass, field, fields
from pathlib import Path
from typing import IO, Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from corridor_env.geometry import Pose2D, Scan
from corridor_env.laser_source import ScanGeometry, require_mount

__all__ = [
    "NO_RETURN_M",
    "LaserMessages",
    "OdomMessages",
    "Param",
    "CarmenLog",
    "parse_carmen",
    "read_carmen",
    "write_carmen",
    "CarmenWriter",
    "carmen_geometry",
    "block_geometry",
    "Relations",
    "parse_relations",
    "read_relations",
    "ReplayItem",
    "LogLaser",
]

NO_RETURN_M = 80.0
"""A CARMEN range reading at or above this [m] means the beam saw no return."""

_NO_RETURN_WRITTEN = 81.83  # what CARMEN's SICK driver writes for "no return" (seen in Intel)
_LASER_NAMES = ("FLASER", "RLASER")
_ROBOT_LASER_NAMES = ("ROBOTLASER1", "ROBOTLASER2")
_ROBOT_LASER_TAIL = 12  # laser pose 3, robot pose 3, tv, rv, 2 safety distances, turn axis, stamp


def _text_of(source: str | os.PathLike[str] | bytes) -> tuple[bytes, str]:
    path = Path(os.fsdecode(source))
    try:
        return path.read_bytes(), str(path)
    except OSError as exc:
        raise ValueError(f"cannot read log file {path}: {exc.strerror or exc}") from exc


# -- message blocks -------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Block:
    """Shared behaviour of columnar message blocks: length, subsets, time order, and the
    columns every message ends with: ``stamp`` ipc time [s], ``host`` ipc host names,
    ``logger_stamp`` [s] and ``line`` the 1-based file line."""

    stamp: NDArray[np.float64]
    host: tuple[str, ...]
    logger_stamp: NDArray[np.float64]
    line: NDArray[np.int64]

    def __len__(self) -> int:
        return int(self.stamp.size)

    @classmethod
    def _empty(cls, **widths: int) -> Any:
        """A block with no messages; ``widths``: the column count of each 2-D field."""
        values: dict[str, Any] = {f.name: np.zeros((0, widths[f.name]) if f.name in widths else 0)
                                  for f in fields(cls) if f.default is MISSING}
        values.update(host=(), line=np.zeros(0, dtype=np.int64))
        return cls(**values)

    def take(self, index: Any) -> Any:
        """A block of the messages at ``index`` (an index array, slice or boolean mask)."""
        values: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                values[f.name] = v[index]
            elif not isinstance(v, tuple):  # block-wide values (a beam layout, None)
                values[f.name] = v
            else:  # host names: a tuple, indexed like the arrays
                values[f.name] = tuple(np.asarray(v, dtype=object)[index].tolist())
        return type(self)(**values)

    def sorted(self) -> Any:
        """The block in ``ipc_stamp`` order (stable: equal stamps keep file order)."""
        order = np.argsort(self.stamp, kind="stable")
        if np.all(order == np.arange(order.size)):
            return self
        return self.take(order)


@dataclass(frozen=True, eq=False)
class LaserMessages(_Block):
    """Laser messages as columns: the `_Block` columns and
    ``ranges`` (N, n_beams) [m] as written in the log (no-return codes kept),
    ``laser_pose`` and ``odom_pose`` (N, 3) [m, m, rad]; ``geometry`` the beam layout
    (None: CARMEN's FLASER convention for the beam count, `carmen_geometry`) and
    ``intensities`` (N, n_beams) or None.
    """

    ranges: NDArray[np.float64]
    laser_pose: NDArray[np.float64]
    odom_pose: NDArray[np.float64]
    geometry: ScanGeometry | None = None
    intensities: NDArray[np.float64] | None = None

    @property
    def n_beams(self) -> int:
        """Readings per scan."""
        return int(self.ranges.shape[1])

    @classmethod
    def empty(cls, n_beams: int = 180) -> LaserMessages:
        """A block with no messages."""
        return cls._empty(ranges=n_beams, laser_pose=3, odom_pose=3)


@dataclass(frozen=True, eq=False)
class OdomMessages(_Block):
    """ODOM messages as columns: the `_Block` columns and ``pose`` (N, 3) [m, m, rad] in
    the odometry frame, ``tv`` [m/s], ``rv`` [rad/s], ``accel`` [m/s^2]."""

    pose: NDArray[np.float64]
    tv: NDArray[np.float64]
    rv: NDArray[np.float64]
    accel: NDArray[np.float64]

    @classmethod
    def empty(cls) -> OdomMessages:
        """A block with no messages."""
        return cls._empty(pose=3)

    def pose_at(self, stamps: NDArray[np.float64]) -> NDArray[np.float64]:
        """Odometry poses (M, 3) linearly interpolated at ``stamps`` [s] (heading
        interpolated on the unwrapped angle; held constant outside the recorded span)."""
        if len(self) == 0:
            raise ValueError("the log has no ODOM messages to interpolate")
        t = np.asarray(stamps, dtype=np.float64)
        theta = np.unwrap(self.pose[:, 2])
        out = np.column_stack([
            np.interp(t, self.stamp, self.pose[:, 0]),
            np.interp(t, self.stamp, self.pose[:, 1]),
            np.interp(t, self.stamp, theta),
        ])
        out[:, 2] = np.mod(out[:, 2] + math.pi, 2 * math.pi) - math.pi
        return out


@dataclass(frozen=True)
class Param:
    """One PARAM message: ``name``, ``value`` (text), ``host``, ``logger_stamp`` [s]."""

    name: str
    value: str
    host: str = "nohost"
    logger_stamp: float = 0.0


@dataclass(frozen=True, eq=False)
class CarmenLog:
    """A whole CARMEN log: every block sorted by ipc time.

    ``laser`` the FLASER scans, ``rear_laser`` the RLASER scans, ``odom`` the ODOM
    messages, ``params`` the PARAM messages in file order, ``comments`` the comment lines
    (without the leading ``#``), ``skipped`` message types read but not supported, with
    their counts, ``source`` the file it came from.
    """

    laser: LaserMessages
    odom: OdomMessages
    rear_laser: LaserMessages = field(default_factory=LaserMessages.empty)
    params: tuple[Param, ...] = ()
    comments: tuple[str, ...] = ()
    skipped: dict[str, int] = field(default_factory=dict)
    source: str = "<memory>"

    @property
    def param_values(self) -> dict[str, str]:
        """PARAM name -> value (the last one wins)."""
        return {p.name: p.value for p in self.params}

    def between(self, start: float, stop: float) -> CarmenLog:
        """The messages with ``start <= ipc_stamp <= stop`` [s] (params and comments kept)."""

        def cut(block: Any) -> Any:
            return block.take((block.stamp >= start) & (block.stamp <= stop))

        return CarmenLog(cut(self.laser), cut(self.odom), cut(self.rear_laser), self.params,
                         self.comments, dict(self.skipped), self.source)

    def replay(self, *, odometry: str = "laser", rear: bool = False) -> Iterator[ReplayItem]:
        """Iterate the scans in time order as ``(scan, odom_pose, stamp)``.

        ``odometry="laser"`` takes the odometry pose stored in each laser message;
        ``"interpolated"`` interpolates the ODOM messages at the scan's ipc time.
        """
        block = self.rear_laser if rear else self.laser
        if odometry == "laser":
            odom = block.odom_pose
        elif odometry == "interpolated":
            odom = self.odom.pose_at(block.stamp)
        else:
            raise ValueError(f"odometry must be 'laser' or 'interpolated', got {odometry!r}")
        for i in range(len(block)):
            yield ReplayItem(scan_of(block, i), Pose2D.from_array(odom[i]), float(block.stamp[i]))


# -- scans --------------------------------------------------------------------------------


def carmen_geometry(n_beams: int) -> ScanGeometry:
    """CARMEN's beam layout for ``n_beams`` SICK readings over 180 deg: 180 beams at
    1 deg from -90 deg; 360 at 0.5 deg; 181/361 include the +90 deg beam."""
    if n_beams in (180, 360):
        step = math.pi / n_beams
    elif n_beams > 1:
        step = math.pi / (n_beams - 1)
    else:
        raise ValueError(f"a CARMEN scan needs at least 2 readings, got {n_beams}")
    return ScanGeometry(n_beams=n_beams, angle_min=-math.pi / 2, angle_increment=step,
                        range_min=0.0, range_max=NO_RETURN_M)


def block_geometry(block: LaserMessages) -> ScanGeometry:
    """The beam layout of a laser block: its own, or CARMEN's FLASER convention."""
    return block.geometry if block.geometry is not None else carmen_geometry(block.n_beams)


def _is_flaser_layout(g: ScanGeometry) -> bool:
    """True when ``g`` has CARMEN's FLASER beam angles, to float32 precision (a ROS
    LaserScan stores its angles as float32)."""
    c = carmen_geometry(g.n_beams)
    return (abs(g.angle_min - c.angle_min) <= 1e-6
            and abs(g.angle_increment - c.angle_increment) <= 1e-7)


def rep117_ranges(raw: NDArray[np.float64], no_return: float = NO_RETURN_M) -> NDArray[np.float64]:
    """CARMEN readings -> REP-117: >= ``no_return`` [m] is ``+inf``, <= 0 is ``-inf``
    (``nan`` stays)."""
    r = np.array(raw, dtype=np.float64)
    r[r >= no_return] = np.inf
    r[r <= 0.0] = -np.inf
    return r


def scan_of(block: LaserMessages, i: int) -> Scan:
    """Message ``i`` of a laser block as a REP-117 `Scan` stamped with its ipc time."""
    g = block_geometry(block)
    inten = None if block.intensities is None else block.intensities[i]
    return Scan(ranges=rep117_ranges(block.ranges[i], g.range_max), angle_min=g.angle_min,
                angle_increment=g.angle_increment, range_min=g.range_min,
                range_max=g.range_max, stamp=float(block.stamp[i]), intensities=inten)


class ReplayItem(NamedTuple):
    """One replayed scan: the scan, the odometry pose at it, its ipc time [s]."""

    scan: Scan
    odom: Pose2D
    stamp: float


# -- parsing ------------------------------------------------------------------------------


def _bad(source: str, line: int, what: str) -> ValueError:
    return ValueError(f"{source} line {line}: {what}")


def _floats(tokens: list[bytes], source: str, line: int, what: str) -> list[float]:
    try:
        return [float(t) for t in tokens]
    except ValueError:
        bad = next(t for t in tokens if not _is_float(t))
        raise _bad(source, line, f"{what}: {bad.decode(errors='replace')!r} is not a number") from None


def _is_float(token: bytes) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def _split_trailer(raw: bytes, name: str, source: str, line: int) -> tuple[bytes, str, float]:
    """``NAME body... host logger_stamp`` -> (body, host, logger_stamp)."""
    parts = raw.rsplit(None, 2)
    if len(parts) < 3 or not parts[0].split(None, 1)[1:]:
        raise _bad(source, line, f"{name} message is too short (needs its values, host and logger time)")
    head = parts[0].split(None, 1)
    logger = _floats([parts[2]], source, line, f"{name} logger timestamp")[0]
    return head[1], parts[1].decode(errors="replace"), logger


def _split_trailers(rows: list[tuple[int, bytes]], name: str, source: str
                    ) -> tuple[list[bytes], dict[str, Any]]:
    """Each ``(line, raw)`` row's body, and the block's ``host``, ``logger_stamp`` and
    ``line`` columns (see `_Block`)."""
    bodies, hosts, loggers = [], [], []
    for line, raw in rows:
        body, host, logger = _split_trailer(raw, name, source, line)
        bodies.append(body)
        hosts.append(host)
        loggers.append(logger)
    return bodies, {"host": tuple(hosts), "logger_stamp": np.array(loggers),
                    "line": np.array([line for line, _ in rows], dtype=np.int64)}


def _check_laser_line(raw: bytes, name: str, source: str, line: int) -> None:
    """Find what is wrong with one laser line (the slow path, only after a block failed)."""
    body, _, _ = _split_trailer(raw, name, source, line)
    values = _floats(body.split(), source, line, f"{name} value")
    n = values[0]
    if n != int(n) or n < 1:
        raise _bad(source, line, f"{name} reading count must be a positive integer, got {n!r}")
    if len(values) != int(n) + 8:
        raise _bad(source, line, f"{name} with {int(n)} readings needs {int(n) + 8} values before "
                                 f"the host, got {len(values)}")


def _parse_laser(rows: list[tuple[int, bytes]], name: str, source: str) -> LaserMessages:
    if not rows:
        return LaserMessages.empty()
    bodies, trailer = _split_trailers(rows, name, source)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", DeprecationWarning)  # older numpy: partial reads warn
            values = np.fromstring(b" ".join(bodies), sep=" ")
    except (ValueError, DeprecationWarning):
        values = np.zeros(0)  # a token is not a number: the line check below names it
    n = values[0] if values.size else 0.0
    width = int(n) + 8 if n == int(n) and n >= 1 else 0
    ok = width > 0 and values.size == width * len(rows)
    if ok:
        table = values.reshape(len(rows), width)
        ok = bool(np.all(table[:, 0] == n))
    if not ok:
        for line, raw in rows:  # locate the first bad line
            _check_laser_line(raw, name, source, line)
        first = next(line for (line, raw) in rows
                     if int(raw.split(None, 2)[1]) != int(n))
        raise _bad(source, first, f"{name} reading count changes within the log "
                                  f"(first scan has {int(n)}); one log keeps one beam count")
    k = int(n)
    return LaserMessages(
        ranges=table[:, 1 : k + 1].copy(),
        laser_pose=table[:, k + 1 : k + 4].copy(),
        odom_pose=table[:, k + 4 : k + 7].copy(),
        stamp=table[:, k + 7].copy(),
        **trailer,
    ).sorted()


def _parse_robot_laser(rows: list[tuple[int, bytes]], name: str, source: str) -> LaserMessages:
    """ROBOTLASER1/2 lines (see the module docstring), one numpy parse per line."""
    if not rows:
        return LaserMessages.empty()
    bodies, trailer = _split_trailers(rows, name, source)
    tables, header = [], None
    n_ranges, remissions = -1, True
    for (line, _), body in zip(rows, bodies, strict=True):
        tokens = body.split()
        values = np.array(_floats(tokens, source, line, f"{name} value"), dtype=np.float64)
        if values.size < 9 or values[7] != int(values[7]) or values[7] < 1:
            raise _bad(source, line, f"{name} needs type, start_angle, fov, resolution, max_range, "
                                     "accuracy, remission_mode and a positive reading count")
        n = int(values[7])
        m_at = 8 + n
        m = int(values[m_at]) if values.size > m_at and values[m_at] == int(values[m_at]) else -1
        if m < 0 or values.size != m_at + 1 + m + _ROBOT_LASER_TAIL:
            raise _bad(source, line, f"{name} with {n} readings needs {n} ranges, a remission count, "
                                     f"the remissions and {_ROBOT_LASER_TAIL} values (poses, "
                                     "velocities, safety distances, turn axis, ipc time) before "
                                     f"the host, got {values.size} values")
        if n_ranges < 0:
            n_ranges, header = n, values[1:5]
        elif n != n_ranges:
            raise _bad(source, line, f"{name} reading count changes within the log (first scan "
                                     f"has {n_ranges}); one log keeps one beam count")
        remissions &= m == n
        tables.append(values)
    start, fov, resolution, max_range = (float(v) for v in header)
    step = resolution if resolution > 0 else fov / max(n_ranges - 1, 1)
    geometry = ScanGeometry(n_beams=n_ranges, angle_min=start, angle_increment=step,
                            range_min=0.0, range_max=max_range if max_range > 0 else NO_RETURN_M)
    k = n_ranges
    ranges = np.array([t[8:8 + k] for t in tables])
    tail = np.array([t[-_ROBOT_LASER_TAIL:] for t in tables])
    intensities = np.array([t[9 + k:9 + 2 * k] for t in tables]) if remissions else None
    return LaserMessages(
        ranges=ranges, laser_pose=tail[:, 0:3].copy(), odom_pose=tail[:, 3:6].copy(),
        stamp=tail[:, 11].copy(), geometry=geometry, intensities=intensities, **trailer,
    ).sorted()


def _parse_odom(rows: list[tuple[int, bytes]], source: str) -> OdomMessages:
    if not rows:
        return OdomMessages.empty()
    bodies, trailer = _split_trailers(rows, "ODOM", source)
    table = np.empty((len(rows), 7))
    for j, ((line, _), body) in enumerate(zip(rows, bodies, strict=True)):
        tokens = body.split()
        if len(tokens) != 7:
            raise _bad(source, line, f"ODOM needs 7 values (x y theta tv rv accel ipc_timestamp) "
                                     f"before the host, got {len(tokens)}")
        table[j] = _floats(tokens, source, line, "ODOM value")
    return OdomMessages(
        pose=table[:, 0:3].copy(), tv=table[:, 3].copy(), rv=table[:, 4].copy(),
        accel=table[:, 5].copy(), stamp=table[:, 6].copy(), **trailer,
    ).sorted()


def _parse_param(raw: bytes, source: str, line: int) -> Param:
    tokens = raw.split()
    if len(tokens) < 5:
        raise _bad(source, line, "PARAM needs a name, a value, a host and a logger time")
    logger = _floats([tokens[-1]], source, line, "PARAM logger timestamp")[0]
    value = tokens[2:-2]
    # Newer CARMEN loggers write ``PARAM name value ipc_stamp host logger_stamp`` (FR079,
    # MIT), older ones ``PARAM name value host logger_stamp`` (Intel, ACES): a numeric
    # token before the host after a value is the ipc stamp, not part of the value.
    if len(value) >= 2 and _is_float(value[-1]):
        value = value[:-1]
    return Param(tokens[1].decode(errors="replace"), b" ".join(value).decode(errors="replace"),
                 tokens[-2].decode(errors="replace"), logger)


def parse_carmen(data: bytes | str, source: str = "<string>") -> CarmenLog:
    """Parse the text of a CARMEN log (see the module docstring); ``source`` names it in errors."""
    if isinstance(data, str):
        data = data.encode()
    rows: dict[str, list[tuple[int, bytes]]] = {
        name: [] for name in ("ODOM", *_LASER_NAMES, *_ROBOT_LASER_NAMES)}
    params: list[Param] = []
    comments: list[str] = []
    skipped: dict[str, int] = {}
    for number, raw in enumerate(data.split(b"\n"), start=1):
        stripped = raw.strip()
        if not stripped:
            continue
        if stripped.startswith(b"#"):
            comments.append(stripped[1:].strip().decode(errors="replace"))
            continue
        name = stripped.split(None, 1)[0].decode(errors="replace")
        if name in rows:
            rows[name].append((number, stripped))
        elif name == "PARAM":
            params.append(_parse_param(stripped, source, number))
        else:
            skipped[name] = skipped.get(name, 0) + 1
    lasers = []
    for flaser, robot in zip(_LASER_NAMES, _ROBOT_LASER_NAMES, strict=True):
        if rows[flaser] and rows[robot]:
            skipped[robot] = len(rows[robot])
        lasers.append(_parse_laser(rows[flaser], flaser, source) if rows[flaser] or not rows[robot]
                      else _parse_robot_laser(rows[robot], robot, source))
    return CarmenLog(
        laser=lasers[0],
        odom=_parse_odom(rows["ODOM"], source),
        rear_laser=lasers[1],
        params=tuple(params),
        comments=tuple(comments),
        skipped=skipped,
        source=source,
    )


def read_carmen(path: str | os.PathLike[str]) -> CarmenLog:
    """Read a CARMEN log file (the Intel log's 16 MB in well under 2 s); ValueError naming
    the file (and the line) for a corrupt one or one with no ODOM or laser line."""
    data, name = _text_of(path)
    log = parse_carmen(data, source=name)
    if not (len(log.odom) or len(log.laser) or len(log.rear_laser)):
        raise ValueError(f"{name}: no ODOM or laser line: an empty or non-CARMEN file")
    return log


# -- writing ------------------------------------------------------------------------------


class CarmenWriter:
    """Write a CARMEN log one message at a time, flushing after every line, so an
    interrupted recording loses at most the message in flight.

    ``target`` is a path (refused if it exists unless ``overwrite``) or an open text
    stream. ``host`` is the ipc host name written on every line; ``start_stamp`` [s] is
    the logger's zero (the first message's stamp when None). Ranges are written with
    ``range_decimals`` decimals (3: mm); ``+inf`` and ``nan`` as CARMEN's no-return
    value (81.83 m, read back as ``+inf``), ``-inf`` as 0 (read back as ``-inf``).
    """

    def __init__(self, target: str | os.PathLike[str] | IO[str], *, host: str = "nohost",
                 start_stamp: float | None = None, range_decimals: int = 3,
                 overwrite: bool = False, header: bool = True) -> None:
        if not host or any(c.isspace() for c in host):
            raise ValueError(f"CarmenWriter host must be one word, got {host!r}")
        if not 0 <= int(range_decimals) <= 9:
            raise ValueError(f"CarmenWriter range_decimals must be in [0, 9], got {range_decimals!r}")
        if isinstance(target, (str, os.PathLike)):
            path = Path(target)
            try:
                self._stream: IO[str] = open(path, "w" if overwrite else "x", encoding="ascii")
            except FileExistsError:
                raise FileExistsError(f"{path} exists; pass overwrite=True to replace it") from None
            self._owned = True
            self.path: Path | None = path
        else:
            self._stream, self._owned, self.path = target, False, None
        self.host = host
        self.start_stamp = start_stamp
        self._range_format = f"{{:.{int(range_decimals)}f}}"
        self.count = 0
        if header:
            self.write_comment("message_name [message contents] ipc_timestamp ipc_hostname "
                               "logger_timestamp")
            self.write_comment("ODOM x y theta tv rv accel")
            self.write_comment("FLASER num_readings [range_readings] x y theta odom_x odom_y "
                               "odom_theta")

    # -- context manager --
    def __enter__(self) -> CarmenWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Flush and close the file (a stream passed in is flushed, not closed)."""
        if self._stream.closed:
            return
        self._stream.flush()
        if self._owned:
            self._stream.close()

    # -- records --
    def _line(self, text: str) -> None:
        if self._stream.closed:
            raise ValueError("CarmenWriter is closed")
        self._stream.write(text + "\n")
        self._stream.flush()
        self.count += 1

    def _trailer(self, stamp: float, host: str | None = None) -> str:
        stamp = float(stamp)
        if not math.isfinite(stamp):
            raise ValueError(f"CARMEN message stamp must be finite, got {stamp}")
        if self.start_stamp is None:
            self.start_stamp = stamp
        return f"{stamp:.6f} {host or self.host} {stamp - self.start_stamp:.6f}"

    def write_comment(self, text: str) -> None:
        """A ``#`` comment line (newlines in ``text`` start new comment lines)."""
        for part in str(text).splitlines() or [""]:
            self._line(f"# {part}")

    def write_param(self, name: str, value: object, logger_stamp: float = 0.0) -> None:
        """A ``PARAM name value`` line (``name`` one word, ``value`` one line)."""
        if not name or any(c.isspace() for c in name):
            raise ValueError(f"PARAM name must be one word, got {name!r}")
        text = str(value)
        if not text.strip() or "\n" in text:
            raise ValueError(f"PARAM {name} value must be non-empty and one line, got {text!r}")
        self._line(f"PARAM {name} {text} {self.host} {float(logger_stamp):.6f}")

    def write_odom(self, pose: Pose2D, stamp: float, tv: float = 0.0, rv: float = 0.0,
                   accel: float = 0.0, host: str | None = None) -> None:
        """An ODOM line: odometry ``pose`` [m, rad] at ipc time ``stamp`` [s]."""
        self._line(f"ODOM {pose.x:.6f} {pose.y:.6f} {pose.theta:.6f} {tv:.6f} {rv:.6f} "
                   f"{accel:.6f} {self._trailer(stamp, host)}")

    def write_laser(self, scan: Scan, odom: Pose2D, stamp: float | None = None,
                    laser_pose: Pose2D | None = None, *, rear: bool = False,
                    host: str | None = None) -> None:
        """A FLASER (or, with ``rear``, RLASER) line for ``scan`` with the odometry pose
        ``odom``; ``laser_pose`` defaults to ``odom``, ``stamp`` to ``scan.stamp``."""
        geometry = ScanGeometry(scan.n_beams, scan.angle_min, scan.angle_increment,
                                scan.range_min, scan.range_max)
        self.write_ranges(np.asarray(scan.ranges), odom,
                          scan.stamp if stamp is None else stamp, laser_pose, rear=rear, host=host,
                          geometry=geometry, intensities=scan.intensities)

    def write_ranges(self, ranges: NDArray[np.float64], odom: Pose2D, stamp: float,
                     laser_pose: Pose2D | None = None, *, rear: bool = False,
                     host: str | None = None, geometry: ScanGeometry | None = None,
                     intensities: NDArray[np.float64] | None = None) -> None:
        """A laser line from raw REP-117 ``ranges`` [m]; see `write_laser`.

        A FLASER (RLASER) line when ``geometry`` is None or has CARMEN's FLASER beam
        angles for its beam count; otherwise a ROBOTLASER1 (ROBOTLASER2) line, which
        keeps the beam layout, the maximum range (also its no-return value) and the
        ``intensities`` as remissions.
        """
        r = np.array(ranges, dtype=np.float64)
        if r.ndim != 1 or r.size < 1:
            raise ValueError(f"laser ranges must be a non-empty 1-D array, got shape {r.shape}")
        flaser = geometry is None or (r.size > 1 and _is_flaser_layout(geometry))
        no_return = NO_RETURN_M if flaser else geometry.range_max
        r[np.isnan(r) | (r >= no_return)] = _NO_RETURN_WRITTEN if flaser else no_return
        r[r <= 0.0] = 0.0
        fmt = self._range_format
        readings = " ".join(fmt.format(v) for v in r.tolist())
        lp = odom if laser_pose is None else laser_pose
        poses = (f"{lp.x:.6f} {lp.y:.6f} {lp.theta:.6f} "
                 f"{odom.x:.6f} {odom.y:.6f} {odom.theta:.6f}")
        if flaser:
            name = _LASER_NAMES[1] if rear else _LASER_NAMES[0]
            self._line(f"{name} {r.size} {readings} {poses} {self._trailer(stamp, host)}")
            return
        g = geometry
        rem = np.zeros(0) if intensities is None else np.asarray(intensities, dtype=np.float64)
        if rem.shape not in ((0,), r.shape):
            raise ValueError(f"intensities must match the ranges' shape {r.shape}, got {rem.shape}")
        remissions = "".join(f" {v:.6g}" for v in np.nan_to_num(rem).tolist())
        name = _ROBOT_LASER_NAMES[1] if rear else _ROBOT_LASER_NAMES[0]
        self._line(f"{name} 0 {g.angle_min!r} {(r.size - 1) * g.angle_increment!r} "
                   f"{g.angle_increment!r} {g.range_max!r} 0.01 0 {r.size} {readings} "
                   f"{rem.size}{remissions} {poses} 0 0 0 0 0 {self._trailer(stamp, host)}")


def write_carmen(path: str | os.PathLike[str], log: CarmenLog, *, overwrite: bool = False,
                 range_decimals: int = 3) -> None:
    """Write a whole log: comments, params, then every message merged in ipc-time order."""
    with CarmenWriter(path, overwrite=overwrite, range_decimals=range_decimals,
                      header=False) as w:
        for text in log.comments:
            w.write_comment(text)
        for p in log.params:
            w.write_param(p.name, p.value, p.logger_stamp)
        stamps = np.concatenate([log.odom.stamp, log.laser.stamp, log.rear_laser.stamp])
        kinds = np.concatenate([np.zeros(len(log.odom), int), np.ones(len(log.laser), int),
                                np.full(len(log.rear_laser), 2)])
        index = np.concatenate([np.arange(len(log.odom)), np.arange(len(log.laser)),
                                np.arange(len(log.rear_laser))])
        starts = [b.logger_stamp[0] - b.stamp[0] for b in (log.odom, log.laser, log.rear_laser)
                  if len(b)]
        w.start_stamp = -starts[0] if starts else None
        for j in np.lexsort((kinds, stamps)):
            k, i = int(kinds[j]), int(index[j])
            if k == 0:
                o = log.odom
                w.write_odom(Pose2D.from_array(o.pose[i]), o.stamp[i], o.tv[i], o.rv[i],
                             o.accel[i], host=o.host[i])
            else:
                b = log.laser if k == 1 else log.rear_laser
                g = block_geometry(b)
                w.write_ranges(rep117_ranges(b.ranges[i], g.range_max),
                               Pose2D.from_array(b.odom_pose[i]), b.stamp[i],
                               Pose2D.from_array(b.laser_pose[i]), rear=k == 2, host=b.host[i],
                               geometry=b.geometry,
                               intensities=None if b.intensities is None else b.intensities[i])


# -- relations ----------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Relations:
    """Ground-truth relative motions (Kuemmerle et al. 2009), one per relation.

    ``t1``, ``t2`` [s]: the ipc stamps of the two scans; ``delta`` (M, 3): the motion
    from the pose at ``t1`` to the pose at ``t2`` in the frame at ``t1`` [m, m, rad];
    ``line``: the 1-based file line. Relations keep file order.
    """

    t1: NDArray[np.float64]
    t2: NDArray[np.float64]
    delta: NDArray[np.float64]
    line: NDArray[np.int64]
    source: str = "<memory>"

    def __len__(self) -> int:
        return int(self.t1.size)

    def take(self, index: Any) -> Relations:
        """The relations at ``index`` (index array, slice or mask)."""
        return Relations(self.t1[index], self.t2[index], self.delta[index], self.line[index],
                         self.source)

    @property
    def gap(self) -> NDArray[np.float64]:
        """|t2 - t1| [s] per relation."""
        return np.abs(self.t2 - self.t1)

    def between(self, start: float, stop: float) -> Relations:
        """The relations whose both stamps lie in [start, stop] [s]."""
        lo, hi = np.minimum(self.t1, self.t2), np.maximum(self.t1, self.t2)
        return self.take((lo >= start) & (hi <= stop))


def parse_relations(data: bytes | str, source: str = "<string>") -> Relations:
    """Parse ``t1 t2 x y z roll pitch yaw`` lines (``#`` comments and blank lines are
    skipped). The 3D components ``z roll pitch`` must be 0: the metric is planar."""
    if isinstance(data, str):
        data = data.encode()
    numbers, lines = [], []
    for number, raw in enumerate(data.split(b"\n"), start=1):
        tokens = raw.split()
        if not tokens or tokens[0].startswith(b"#"):
            continue
        if len(tokens) != 8:
            raise _bad(source, number, f"a relation needs 8 values (t1 t2 x y z roll pitch yaw), "
                                       f"got {len(tokens)}")
        values = _floats(tokens, source, number, "relation value")
        if not all(math.isfinite(v) for v in values):
            raise _bad(source, number, "relation values must be finite")
        if any(abs(v) > 1e-9 for v in values[4:7]):
            raise _bad(source, number, "z, roll and pitch must be 0 in a planar relation")
        numbers.append(values)
        lines.append(number)
    table = np.array(numbers, dtype=np.float64).reshape(-1, 8)
    return Relations(table[:, 0].copy(), table[:, 1].copy(), table[:, [2, 3, 7]].copy(),
                     np.array(lines, dtype=np.int64), source)


def read_relations(path: str | os.PathLike[str]) -> Relations:
    """Read a ``.relations`` file; see `parse_relations`."""
    data, name = _text_of(path)
    return parse_relations(data, source=name)


# -- a log as a laser ---------------------------------------------------------------------


class LogLaser:
    """A recorded log as the env's laser (`corridor_env.laser_source.LaserSource`).

    Each `measure` returns the next scan of the log in time order, re-stamped with the
    env's ``stamp`` (the log's own ipc time is in `last_log_stamp`); the world and the
    pose are ignored, as with a real sensor. When the log runs out, `measure` raises
    `EOFError`, or starts again with ``loop=True``. ``source`` is a `CarmenLog` or a path;
    ``mount`` (required) is the recorded laser's `Pose2D` on the robot.
    """

    def __init__(self, source: CarmenLog | str | os.PathLike[str], *, mount: Pose2D,
                 rear: bool = False, loop: bool = False) -> None:
        self.mount = require_mount(mount, "LogLaser")
        log = source if isinstance(source, CarmenLog) else read_carmen(source)
        self._block = log.rear_laser if rear else log.laser
        if len(self._block) == 0:
            raise ValueError(f"{log.source} has no {'RLASER' if rear else 'FLASER'} scans")
        self._geometry = block_geometry(self._block)
        self._loop = loop
        self._next = 0
        self.last_log_stamp: float | None = None
        self.source = log.source

    @property
    def geometry(self) -> ScanGeometry:
        """Beam layout of the log's scans."""
        return self._geometry

    def __len__(self) -> int:
        return len(self._block)

    def measure(self, world: Any, pose: Pose2D, stamp: float, rng: np.random.Generator) -> Scan:
        """The next recorded scan, stamped ``stamp`` [s]."""
        if self._next >= len(self._block):
            if not self._loop:
                raise EOFError(f"{self.source}: all {len(self._block)} scans replayed")
            self._next = 0
        i = self._next
        self._next += 1
        self.last_log_stamp = float(self._block.stamp[i])
        return scan_of(self._block, i).replace(stamp=float(stamp))

    def close(self) -> None:
        """Nothing to release (kept for the LaserSource protocol)."""


# -- command line: convert between CARMEN logs and ROS bags ------------------------------

_CARMEN_SUFFIXES = (".clf", ".log")


def _log_kind(path: Path, what: str, must_exist: bool) -> str:
    """``"carmen"`` or ``"bag"`` from a path's suffix (a folder is a ROS 2 bag)."""
    if path.suffix in _CARMEN_SUFFIXES:
        return "carmen"
    if path.suffix in (".bag", ".mcap", ".db3") or (path.is_dir() if must_exist else path.suffix == ""):
        return "bag"
    raise ValueError(f"{what} {path}: unknown format (CARMEN: *.clf or *.log; ROS 1: *.bag; "
                     "ROS 2: a bag folder, or *.mcap for mcap storage)")


def convert(source: str | os.PathLike[str], target: str | os.PathLike[str], *,
            scan_topic: str = "/scan", odom_topic: str | None = None, odom_frame: str = "odom",
            base_frame: str = "base_link", storage: str | None = None,
            overwrite: bool = False) -> Path:
    """Convert a CARMEN log or a ROS bag into the other (or the same) format, each format
    taken from the path (see `hardware.bags`); returns the written path."""
    src, dst = Path(source), Path(target)
    kinds = _log_kind(src, "IN", True), _log_kind(dst, "OUT", False)
    if not src.exists():
        raise ValueError(f"IN {src}: no such file or folder")
    if kinds[0] == "carmen":
        log = read_carmen(src)
    else:
        from hardware.bags import read_bag

        log = read_bag(src, scan_topic=scan_topic, odom_topic=odom_topic, odom_frame=odom_frame,
                       base_frame=base_frame)
    if len(log.laser) == 0:
        raise ValueError(f"IN {src}: no front laser scans to convert")
    if kinds[1] == "carmen":
        write_carmen(dst, log, overwrite=overwrite)
        return dst
    from hardware.bags import write_bag

    return write_bag(log, dst, storage=storage, overwrite=overwrite)


def build_parser() -> Any:
    """The ``python -m hardware.logs`` command line."""
    from corridor_env.cli import ArgumentParser, add_version

    parser = ArgumentParser(prog="python -m hardware.logs",
                            description="Recorded laser logs: convert between CARMEN logs and "
                                        "ROS bags.")
    add_version(parser)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = sub.add_parser("convert", help="convert IN to OUT, formats from the paths",
                       description="Convert a CARMEN log (*.clf, *.log) or a ROS bag (ROS 1 "
                                   "*.bag; ROS 2 bag folder, sqlite3 or mcap) into another "
                                   "format. OUT: *.clf/*.log CARMEN, *.bag ROS 1, *.mcap a ROS 2 "
                                   "bag folder with mcap storage, a name without suffix a ROS "
                                   "2 bag folder with sqlite3 storage.")
    p.add_argument("source", metavar="IN", type=Path)
    p.add_argument("target", metavar="OUT", type=Path)
    p.add_argument("--scan-topic", default="/scan", help="reading a bag: the LaserScan topic "
                   "(default: %(default)s)")
    p.add_argument("--odom-topic", default=None, help="reading a bag: a nav_msgs/Odometry "
                   "topic; without it the odometry is the TF --odom-frame -> --base-frame")
    p.add_argument("--odom-frame", default="odom", help="TF odometry parent frame "
                   "(default: %(default)s)")
    p.add_argument("--base-frame", default="base_link", help="the robot's frame "
                   "(default: %(default)s)")
    p.add_argument("--storage", choices=("sqlite3", "mcap"), default=None,
                   help="ROS 2 storage (default: mcap for *.mcap, else sqlite3)")
    p.add_argument("--overwrite", action="store_true", help="replace OUT if it exists")
    return parser


def main(argv: list[str] | None = None) -> int:
    """``python -m hardware.logs convert IN OUT``: see `convert`."""
    from corridor_env.cli import run_cli

    args = build_parser().parse_args(argv)

    def work() -> int:
        kinds = (_log_kind(args.source, "IN", True), _log_kind(args.target, "OUT", False))
        if args.target.exists() and not args.overwrite:
            raise ValueError(f"OUT {args.target} exists; pass --overwrite to replace it")
        out = convert(args.source, args.target, scan_topic=args.scan_topic,
                      odom_topic=args.odom_topic, odom_frame=args.odom_frame,
                      base_frame=args.base_frame, storage=args.storage, overwrite=args.overwrite)
        print(f"{args.source} ({kinds[0]}) -> {out} ({kinds[1]})")
        return 0

    return run_cli("python -m hardware.logs", work)


if __name__ == "__main__":
    import sys

    sys.exit(main())
