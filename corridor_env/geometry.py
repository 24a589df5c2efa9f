"""Plain geometric types shared by every package: `Pose2D` and `Scan`.

Numpy only (no pymunk), so localizers, planners and the hardware adapter can use them
on real data. Frames follow ROS REP-103 (x forward, y left, theta counter-clockwise);
units are SI (metres, radians, seconds). `Scan` carries the fields of ROS
``sensor_msgs/LaserScan`` and marks invalid readings as REP-117 does: ``+inf`` no return
or beyond range, ``-inf`` too close, ``nan`` measurement error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "Pose2D",
    "Scan",
    "wrap_angle",
    "compose_arrays",
    "inverse_arrays",
    "relative_arrays",
]

_TWO_PI = 2.0 * math.pi


def wrap_angle(angle: ArrayLike) -> NDArray[np.float64] | float:
    """Wrap angles [rad] to (-pi, pi]; scalars stay Python floats, arrays stay arrays.

    Angles already in (-pi, pi] come back unchanged, bit for bit (wrapping is idempotent);
    the others are shifted by whole turns, the same arithmetic for scalars and arrays."""
    if isinstance(angle, float | int) or np.ndim(angle) == 0:  # floats first: the hot path
        a = float(angle)
        if -math.pi < a <= math.pi:
            return a
        a = math.fmod(a + math.pi, _TWO_PI)
        if a <= 0.0:
            a += _TWO_PI
        return a - math.pi
    arr = np.asarray(angle, dtype=np.float64)
    out = np.mod(arr + math.pi, _TWO_PI)
    out[out <= 0.0] += _TWO_PI  # maps -pi (and its aliases) to +pi
    out -= math.pi
    inside = (arr > -math.pi) & (arr <= math.pi)
    out[inside] = arr[inside]
    return out


@dataclass(frozen=True, slots=True)
class Pose2D:
    """A rigid 2D pose: position ``x``, ``y`` [m] and heading ``theta`` [rad].

    ``theta`` is wrapped to (-pi, pi] on construction. ``a.compose(b)`` applies ``b``
    (given in ``a``'s frame) after ``a``; this is the thesis's eq. 3.3-3.8.
    """

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0

    def __post_init__(self) -> None:
        x, y, t = float(self.x), float(self.y), float(self.theta)
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(t)):
            raise ValueError(f"Pose2D needs finite x, y, theta; got ({x}, {y}, {t})")
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "y", y)
        object.__setattr__(self, "theta", wrap_angle(t))

    # -- algebra -----------------------------------------------------------------------
    def compose(self, other: Pose2D) -> Pose2D:
        """``self ⊕ other``: ``other`` expressed in this pose's frame, mapped to the world."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Pose2D(
            self.x + c * other.x - s * other.y,
            self.y + s * other.x + c * other.y,
            self.theta + other.theta,
        )

    def inverse(self) -> Pose2D:
        """The pose ``q`` with ``self.compose(q) == Pose2D()``."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Pose2D(-c * self.x - s * self.y, s * self.x - c * self.y, -self.theta)

    def relative_to(self, base: Pose2D) -> Pose2D:
        """This pose expressed in the frame of ``base`` (``base.inverse() ⊕ self``)."""
        c, s = math.cos(base.theta), math.sin(base.theta)
        dx, dy = self.x - base.x, self.y - base.y
        return Pose2D(c * dx + s * dy, -s * dx + c * dy, self.theta - base.theta)

    def transform_points(self, points: ArrayLike) -> NDArray[np.float64]:
        """Map (N, 2) points from this pose's frame into the parent frame."""
        p = np.asarray(points, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 2:
            raise ValueError(f"points must have shape (N, 2), got {p.shape}")
        c, s = math.cos(self.theta), math.sin(self.theta)
        out = np.empty_like(p)
        out[:, 0] = self.x + c * p[:, 0] - s * p[:, 1]
        out[:, 1] = self.y + s * p[:, 0] + c * p[:, 1]
        return out

    # -- conversions -------------------------------------------------------------------
    @property
    def position(self) -> NDArray[np.float64]:
        """``[x, y]`` [m] as a new array."""
        return np.array([self.x, self.y])

    def distance_to(self, other: Pose2D) -> float:
        """Euclidean distance between the two positions [m]."""
        return math.hypot(other.x - self.x, other.y - self.y)

    def as_array(self) -> NDArray[np.float64]:
        """``[x, y, theta]`` as a new float64 array."""
        return np.array([self.x, self.y, self.theta])

    @classmethod
    def checked(cls, x: float, y: float, theta: float) -> Pose2D:
        """A pose from values already known finite, with ``theta`` in (-pi, pi] (the
        simulation core's): the same pose as ``Pose2D(x, y, theta)``, without the checks."""
        pose = object.__new__(cls)
        _SET_X(pose, x)  # the slots' own setters (profiled: half the cost of __setattr__)
        _SET_Y(pose, y)
        _SET_THETA(pose, theta)
        return pose

    @classmethod
    def from_array(cls, values: ArrayLike) -> Pose2D:
        """Build from any length-3 sequence ``[x, y, theta]``."""
        a = np.asarray(values, dtype=np.float64)
        if a.shape != (3,):
            raise ValueError(f"a pose array must have shape (3,), got {a.shape}")
        return cls(a[0], a[1], a[2])

    def is_close(self, other: Pose2D, atol: float = 1e-9) -> bool:
        """True when positions and (wrapped) headings agree within ``atol``."""
        return (
            abs(self.x - other.x) <= atol
            and abs(self.y - other.y) <= atol
            and abs(wrap_angle(self.theta - other.theta)) <= atol
        )


def _as_pose_array(poses: ArrayLike, name: str) -> NDArray[np.float64]:
    a = np.asarray(poses, dtype=np.float64)
    if a.shape[-1:] != (3,):
        raise ValueError(f"{name} must have shape (..., 3), got {a.shape}")
    return a


def compose_arrays(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Vectorized ``a ⊕ b`` over broadcastable (..., 3) pose arrays."""
    a, b = _as_pose_array(a, "a"), _as_pose_array(b, "b")
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack(
        [
            a[..., 0] + c * b[..., 0] - s * b[..., 1],
            a[..., 1] + s * b[..., 0] + c * b[..., 1],
            wrap_angle(a[..., 2] + b[..., 2]),
        ],
        axis=-1,
    )


def inverse_arrays(a: ArrayLike) -> NDArray[np.float64]:
    """Vectorized pose inverse over a (..., 3) array."""
    a = _as_pose_array(a, "a")
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack(
        [-c * a[..., 0] - s * a[..., 1], s * a[..., 0] - c * a[..., 1], wrap_angle(-a[..., 2])],
        axis=-1,
    )


def relative_arrays(poses: ArrayLike, base: ArrayLike) -> NDArray[np.float64]:
    """Vectorized ``poses.relative_to(base)`` over broadcastable (..., 3) arrays."""
    return compose_arrays(inverse_arrays(base), poses)


def _readonly_float_array(values: ArrayLike, name: str) -> NDArray[np.float64]:
    arr = np.array(values, dtype=np.float64)  # always a private copy
    if arr.ndim != 1:
        raise ValueError(f"Scan.{name} must be one-dimensional, got shape {arr.shape}")
    arr.flags.writeable = False
    return arr


_SET_X, _SET_Y, _SET_THETA = Pose2D.x.__set__, Pose2D.y.__set__, Pose2D.theta.__set__

_SCAN_SCALARS = ("angle_min", "angle_increment", "range_min", "range_max", "stamp",
                 "time_increment", "scan_time")


@dataclass(frozen=True, eq=False)
class Scan:
    """One planar laser scan with the fields of ROS ``sensor_msgs/LaserScan``.

    Beam ``i`` points at ``angle_min + i * angle_increment`` [rad] in the sensor frame,
    counter-clockwise (the LMS 200's 180 deg / 1 deg variant: -pi/2 ... +pi/2, 181 beams).
    ``ranges`` [m] hold REP-117 values: ``+inf`` no return or beyond ``range_max``,
    ``-inf`` closer than ``range_min``, ``nan`` a measurement error. ``stamp`` [s] is the
    time of the first beam; ``time_increment`` [s] the time between beams; ``scan_time``
    [s] the time between scans. The arrays are private, read-only copies.
    """

    ranges: NDArray[np.float64]
    angle_min: float
    angle_increment: float
    range_min: float = 0.0
    range_max: float = 80.0
    stamp: float = 0.0
    time_increment: float = 0.0
    scan_time: float = 0.0
    intensities: NDArray[np.float64] | None = field(default=None)

    def __post_init__(self) -> None:
        # On every env.step: kept to one pass over the scalars (profiled: half the old cost).
        setattr_ = object.__setattr__
        setattr_(self, "ranges", _readonly_float_array(self.ranges, "ranges"))
        if self.ranges.size == 0:
            raise ValueError("Scan.ranges is empty: a scan needs at least one beam")
        values = [float(getattr(self, name)) for name in _SCAN_SCALARS]
        if not math.isfinite(sum(values)):
            for name, value in zip(_SCAN_SCALARS, values, strict=True):
                if not math.isfinite(value):
                    raise ValueError(f"Scan.{name} must be finite, got {value}")
        for name, value in zip(_SCAN_SCALARS, values, strict=True):
            setattr_(self, name, value)
        if self.angle_increment == 0.0:
            raise ValueError("Scan.angle_increment must be non-zero")
        if self.range_min < 0.0 or self.range_max <= self.range_min:
            raise ValueError(
                f"Scan needs 0 <= range_min < range_max, got {self.range_min}, {self.range_max}"
            )
        if self.intensities is not None:
            inten = _readonly_float_array(self.intensities, "intensities")
            if inten.shape != self.ranges.shape:
                raise ValueError(
                    f"Scan.intensities has shape {inten.shape}, ranges {self.ranges.shape}"
                )
            object.__setattr__(self, "intensities", inten)

    def __eq__(self, other: object) -> bool:
        """Field-wise equality; NaN readings at the same beams compare equal."""
        if not isinstance(other, Scan):
            return NotImplemented
        return all(
            getattr(self, n) == getattr(other, n)
            for n in ("angle_min", "angle_increment", "range_min", "range_max", "stamp",
                      "time_increment", "scan_time")
        ) and np.array_equal(self.ranges, other.ranges, equal_nan=True) and (
            (self.intensities is None and other.intensities is None)
            or (self.intensities is not None and other.intensities is not None
                and np.array_equal(self.intensities, other.intensities, equal_nan=True))
        )

    __hash__ = None  # type: ignore[assignment]  # mutable-looking arrays: not hashable

    # -- geometry ----------------------------------------------------------------------
    @property
    def n_beams(self) -> int:
        """Number of beams."""
        return int(self.ranges.size)

    def __len__(self) -> int:
        return self.n_beams

    @property
    def angle_max(self) -> float:
        """Angle of the last beam [rad]."""
        return self.angle_min + (self.n_beams - 1) * self.angle_increment

    @property
    def angles(self) -> NDArray[np.float64]:
        """Beam angles [rad] in the sensor frame, as a new array."""
        return self.angle_min + self.angle_increment * np.arange(self.n_beams)

    @property
    def valid(self) -> NDArray[np.bool_]:
        """Mask of real returns: finite and within [range_min, range_max]."""
        r = self.ranges
        with np.errstate(invalid="ignore"):
            return np.isfinite(r) & (r >= self.range_min) & (r <= self.range_max)

    def points(self, valid_only: bool = True) -> NDArray[np.float64]:
        """Beam end points (N, 2) [m] in the sensor frame, in beam order.

        With ``valid_only`` (default) only real returns are kept; otherwise invalid beams
        give ``nan`` rows, so row ``i`` is always beam ``i``.
        """
        a = self.angles
        mask = self.valid
        if valid_only:
            r, a = self.ranges[mask], a[mask]
        else:
            r = np.where(mask, self.ranges, np.nan)
        return np.column_stack((r * np.cos(a), r * np.sin(a)))

    def same_geometry(self, other: Scan, atol: float = 1e-12) -> bool:
        """True when both scans have the same beam count and beam angles."""
        return (
            self.n_beams == other.n_beams
            and abs(self.angle_min - other.angle_min) <= atol
            and abs(self.angle_increment - other.angle_increment) <= atol
        )

    @classmethod
    def checked(cls, ranges: NDArray[np.float64], angle_min: float, angle_increment: float,
                range_min: float, range_max: float, stamp: float, time_increment: float,
                scan_time: float) -> Scan:
        """A scan from a fresh, private float64 ``ranges`` array (made read-only here) and
        scalars already validated (a laser's own geometry): the same scan as the
        constructor gives, without the copy and the checks."""
        # on every env.step: the instance's fields set in one go (profiled: 3.4 -> 0.6 us)
        ranges.setflags(write=False)
        scan = object.__new__(cls)
        object.__setattr__(scan, "__dict__", {
            "ranges": ranges, "angle_min": angle_min, "angle_increment": angle_increment,
            "range_min": range_min, "range_max": range_max, "stamp": stamp,
            "time_increment": time_increment, "scan_time": scan_time, "intensities": None})
        return scan

    def replace(self, **changes: object) -> Scan:
        """A copy with the given fields changed (validated again)."""
        fields = {
            name: getattr(self, name)
            for name in ("ranges", "angle_min", "angle_increment", "range_min", "range_max",
                         "stamp", "time_increment", "scan_time", "intensities")
        }
        fields.update(changes)
        return Scan(**fields)  # type: ignore[arg-type]

    # -- observation round trip --------------------------------------------------------
    def to_observation(self) -> NDArray[np.float32]:
        """The env's bounded form: no return and beyond range -> ``range_max``, too close
        -> ``range_min``, measurement errors -> ``range_max`` (float32)."""
        r = np.array(self.ranges, dtype=np.float64)
        r[np.isnan(r) | (r > self.range_max)] = self.range_max
        r[r < self.range_min] = self.range_min
        return r.astype(np.float32)

    @classmethod
    def from_observation(
        cls,
        observation: ArrayLike,
        *,
        angle_min: float = -math.pi / 2,
        angle_increment: float = math.pi / 180,
        range_min: float = 0.0,
        range_max: float = 80.0,
        stamp: float = 0.0,
        time_increment: float = 0.0,
        scan_time: float = 0.0,
    ) -> Scan:
        """Turn the env's bounded scan observation back into a REP-117 scan.

        A value at or above ``range_max`` becomes ``+inf`` (no return); one at or below
        ``range_min`` (when ``range_min > 0``) becomes ``-inf``. Accepts a ``dict``
        observation too and takes its ``"scan"`` entry.
        """
        if isinstance(observation, dict):
            if "scan" not in observation:
                raise ValueError("observation dict has no 'scan' entry")
            observation = observation["scan"]
        r = np.array(observation, dtype=np.float64)
        if r.ndim != 1:
            raise ValueError(f"a scan observation must be one-dimensional, got {r.shape}")
        r[r >= np.float32(range_max)] = np.inf
        if range_min > 0.0:
            r[r <= np.float32(range_min)] = -np.inf
        return cls(
            ranges=r,
            angle_min=angle_min,
            angle_increment=angle_increment,
            range_min=range_min,
            range_max=range_max,
            stamp=stamp,
            time_increment=time_increment,
            scan_time=scan_time,
        )
