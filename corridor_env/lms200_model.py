"""The simulated SICK LMS 200: beam layout, range modes and the sensor's errors.

Implements the `corridor_env.laser_source.LaserSource` protocol. From the protocol
reference (``lms200-protocol.md`` sections 5.9, 7, 8):

* variants 180 deg at 1 or 0.5 deg (181 / 361 beams) and 100 deg at 1, 0.5 or 0.25 deg
  (101 / 201 / 401 beams); beam 0 on the scanner's right, counter-clockwise;
* range modes ``"80m"`` (cm units, 1 cm steps, largest value 81.82 m) and ``"8m"`` (mm
  units, 1 mm steps, largest value 8.182 m); readings are quantized to the step;
* systematic error (typ. +/-4 cm in cm mode, +/-15 mm in mm mode): a per-beam offset drawn
  uniformly in +/- that amplitude by `SimulatedLMS200.calibrate` (the env calls it on
  every reset with its generator; zero until then); statistical error 1 sigma = 5 mm;
* special values mapped per REP-117: no echo (nothing hit) and beyond range -> ``+inf``;
  dazzle and weak echo -> ``nan`` (weak echoes are likelier at grazing incidence);
* optional mixed pixels at depth edges (a reading between the near and the far surface)
  and motion during the sweep: one mirror revolution takes 13.32 ms, 0.5/0.25 deg scans
  interlace 2/4 revolutions, and each beam is cast from where the scanner is when that
  beam fires (constant robot velocity over the sweep);
* a mount pose on the robot: several scanners are several `SimulatedLMS200` objects.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from corridor_env.geometry import Pose2D, Scan
from corridor_env.laser_source import ScanGeometry
from corridor_env.lms200_spec import RANGE_MODES, REVOLUTION_S, VARIANTS, LMS200Config

__all__ = ["LMS200Config", "SimulatedLMS200", "REVOLUTION_S", "RANGE_MODES", "VARIANTS"]


class SimulatedLMS200:
    """A simulated LMS 200 mounted on the robot (a `LaserSource`).

    ``measure(world, pose, stamp, rng)`` casts from the scanner's mount on the robot at
    true pose ``pose`` into ``world`` (a `corridor_env.world.World`: its ``cast_beams``;
    ``robot_velocity`` for motion distortion, ``segment_direction`` for weak echoes) and
    applies the sensor model. ``bias`` holds the per-beam systematic offsets [m].
    """

    def __init__(self, config: LMS200Config | None = None) -> None:
        self.config = config or LMS200Config()
        c = self.config
        self._geometry = c.geometry
        self._angles = np.ascontiguousarray(self._geometry.angles)
        self._times = c.beam_times()
        self._mount = Pose2D(*c.mount)
        self.bias = np.zeros(c.n_beams)
        self._cos_grazing = math.cos(math.radians(c.grazing_angle_deg))
        self.beam_cos = np.cos(self._angles)  # beam directions in the sensor frame
        self.beam_sin = np.sin(self._angles)
        self._mount_c, self._mount_s = math.cos(self._mount.theta), math.sin(self._mount.theta)
        self._pose_buf = np.empty((4, 1))  # sensor x, y, cos, sin
        self._sensor_heading: float | NDArray[np.float64] = 0.0  # of the latest cast [rad]
        self._noise = np.empty(c.n_beams)
        self._invalid = np.empty(c.n_beams, dtype=np.bool_)
        self._batch_noise = np.empty((0, c.n_beams))  # the same for a batch of scans
        self._batch_invalid = np.empty((0, c.n_beams), dtype=np.bool_)
        self.cast_range = c.range_max + 1.0  # [m] noise may pull a slightly farther hit in range

    @property
    def geometry(self) -> ScanGeometry:
        """Beam layout and range limits."""
        return self._geometry

    @property
    def mount(self) -> Pose2D:
        """The scanner's pose on the robot."""
        return self._mount

    def calibrate(self, rng: np.random.Generator) -> None:
        """Draw this unit's per-beam systematic offsets with ``rng`` (uniform in +/- the
        systematic amplitude)."""
        a = self.config.systematic_amplitude
        self.bias = rng.uniform(-a, a, self.config.n_beams) if a > 0 else np.zeros(self.config.n_beams)

    def close(self) -> None:
        """Nothing to release."""

    def sensor_pose(self, pose: Pose2D) -> Pose2D:
        """World pose of the scanner for robot pose ``pose``."""
        return pose.compose(self._mount)

    def true_ranges(self, world, pose: Pose2D) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """Exact distances [m] (``inf``: nothing within range) and hit segment indices from
        the scanner's mount at robot pose ``pose``, with motion over the sweep if on."""
        c = self.config
        m = self._mount
        ct, st = math.cos(pose.theta), math.sin(pose.theta)
        r = np.empty(c.n_beams)
        index = np.empty(c.n_beams, dtype=np.int64)
        if c.motion_distortion and hasattr(world, "robot_velocity"):
            vx, vy, w = world.robot_velocity()
            t = self._times
            th = pose.theta + w * t
            cth, sth = np.cos(th), np.sin(th)
            px = pose.x + vx * t + cth * m.x - sth * m.y
            py = pose.y + vy * t + sth * m.x + cth * m.y
            self._sensor_heading = th + m.theta
            world.cast_beams(px, py, np.cos(self._sensor_heading), np.sin(self._sensor_heading),
                             self.beam_cos, self.beam_sin, True, self.cast_range, r, index)
        else:
            p = self._pose_buf
            p[0, 0] = pose.x + ct * m.x - st * m.y
            p[1, 0] = pose.y + st * m.x + ct * m.y
            p[2, 0] = ct * self._mount_c - st * self._mount_s
            p[3, 0] = st * self._mount_c + ct * self._mount_s
            self._sensor_heading = pose.theta + m.theta
            world.cast_beams(p[0], p[1], p[2], p[3], self.beam_cos, self.beam_sin, False,
                             self.cast_range, r, index)
        return r, index

    def readings(self, ranges: NDArray[np.float64], index: NDArray[np.int64],
                 heading: float | NDArray[np.float64], world, rng: np.random.Generator,
                 bias: NDArray[np.float64] | None = None,
                 ) -> tuple[NDArray[np.float64], NDArray[np.float32]]:
        """Turn exact distances (..., B) into LMS readings: REP-117 ranges (float64) and
        the env's bounded observation (float32, invalid -> ``range_max``).

        ``index`` are the hit segment indices and ``heading`` the sensor heading [rad]
        (broadcastable to the beams; used for the incidence of weak echoes). ``ranges``
        may be modified (mixed pixels). ``bias``: systematic offsets (B,) or one row per
        scan (..., B); default this unit's `bias`.
        """
        c = self.config
        if c.mixed_pixel_probability > 0.0:
            _mix_edges(ranges, np.isfinite(ranges), c.mixed_pixel_edge, c.mixed_pixel_probability,
                       rng)
        single = ranges.shape == self._noise.shape
        if not single and self._batch_noise.shape != ranges.shape:
            self._batch_noise = np.empty(ranges.shape)
            self._batch_invalid = np.empty(ranges.shape, dtype=np.bool_)
        # scratch buffers of the latest shape, reused
        noise = self._noise if single else self._batch_noise
        if c.sigma > 0.0:
            _standard_normal(rng, noise)
        else:
            noise.fill(0.0)
        invalid = self._invalid if single else self._batch_invalid
        invalid.fill(False)
        if c.weak_echo_probability > 0.0 or c.grazing_weak_echo_probability > 0.0:
            d = world.segment_direction(index.reshape(-1)).reshape(*index.shape, 2)
            a = self._angles + heading  # world direction of each beam
            # |sin| of the beam-to-surface angle = cos of the incidence angle
            cos_inc = np.abs(np.cos(a) * d[..., 1] - np.sin(a) * d[..., 0])
            p = np.where(cos_inc < self._cos_grazing, c.grazing_weak_echo_probability,
                         c.weak_echo_probability)
            invalid |= (rng.random(ranges.shape) < p) & np.isfinite(ranges)  # weak echo (1FFBh)
        if c.dazzle_probability > 0.0:
            invalid |= rng.random(ranges.shape) < c.dazzle_probability  # dazzle (1FFEh)
        r = np.empty(ranges.shape)  # fresh: callers keep it
        obs = np.empty(ranges.shape, dtype=np.float32)
        offsets = self.bias if bias is None else np.ascontiguousarray(bias, dtype=np.float64)
        if single:
            _quantize(ranges, offsets, noise, c.sigma, c.range_step, c.range_max, invalid, r, obs)
        else:  # the kernel walks flat arrays (views of the batch)
            _quantize(ranges.reshape(-1), offsets.reshape(-1), noise.reshape(-1), c.sigma,
                      c.range_step, c.range_max, invalid.reshape(-1), r.reshape(-1),
                      obs.reshape(-1))
        return r, obs

    def measure_with_observation(self, world, pose: Pose2D, stamp: float,
                                 rng: np.random.Generator) -> tuple[Scan, NDArray[np.float32]]:
        """`measure` plus the scan's bounded float32 observation (what the env returns)."""
        ranges, index = self.true_ranges(world, pose)
        r, obs = self.readings(ranges, index, self._sensor_heading, world, rng)
        g = self._geometry
        c = self.config
        scan = Scan(
            ranges=r,
            angle_min=g.angle_min,
            angle_increment=g.angle_increment,
            range_min=g.range_min,
            range_max=g.range_max,
            stamp=stamp,
            time_increment=REVOLUTION_S / 360.0 * c.resolution_deg,
            scan_time=REVOLUTION_S * c.revolutions,
        )
        return scan, obs

    def measure(self, world, pose: Pose2D, stamp: float, rng: np.random.Generator) -> Scan:
        """One scan at robot pose ``pose`` [world frame], first beam at ``stamp`` [s]."""
        return self.measure_with_observation(world, pose, stamp, rng)[0]


# numba draws a Generator's normals with numpy's own ziggurat (the same stream, tested), about
# 3x faster than numpy's loop, but unboxing the Generator costs some 7 us per call: from this
# many draws on (a batch of scans) the kernel pays off.
_KERNEL_NORMALS = 2048


@njit(cache=True)
def _normals_kernel(rng, out):
    for i in range(out.shape[0]):
        out[i] = rng.standard_normal()


def _standard_normal(rng: np.random.Generator, out: NDArray[np.float64]) -> None:
    """Fill ``out`` with ``rng.standard_normal(out=out)``'s values (same draws, same order)."""
    if out.size >= _KERNEL_NORMALS:
        _normals_kernel(rng, out.reshape(-1))
    else:
        rng.standard_normal(out=out)


@njit(cache=True, error_model="numpy")
def _quantize(true_r, bias, noise, sigma, step, range_max, invalid, out_r, out_obs):
    """Readings from exact ranges: add the systematic offset (``bias`` repeats when it is
    shorter than the readings) and the noise, round to the range step, clamp at 0; no hit or beyond
    ``range_max`` -> +inf, ``invalid`` -> nan; the observation reads ``range_max`` for
    both. Written with selects over rows of ``len(bias)`` readings so that it vectorizes."""
    n_bias = bias.shape[0]
    for g in range(true_r.shape[0] // n_bias):
        o = g * n_bias
        for b in range(n_bias):
            i = o + b
            t = true_r[i]
            v = math.floor((t + bias[b] + sigma * noise[i]) / step + 0.5) * step
            v = 0.0 if v < 0.0 else v
            ok = math.isfinite(t) and v <= range_max and not invalid[i]
            r = v if ok else math.inf
            out_r[i] = math.nan if invalid[i] else r
            out_obs[i] = v if ok else range_max


def _mix_edges(ranges: NDArray[np.float64], hit: NDArray[np.bool_], edge: float, p: float,
               rng: np.random.Generator) -> None:
    """Where neighbouring beams straddle a depth jump of more than ``edge`` [m], replace
    the far beam, with probability ``p``, by a random mix of the near and far range."""
    both = hit[..., :-1] & hit[..., 1:]
    near = np.where(both, np.minimum(ranges[..., :-1], ranges[..., 1:]), 0.0)
    far = np.where(both, np.maximum(ranges[..., :-1], ranges[..., 1:]), 0.0)
    jump = far - near > edge
    draw = rng.random(jump.shape)
    w = rng.random(jump.shape)
    chosen = jump & (draw < p)
    if not chosen.any():
        return
    mixed = near + w * (far - near)
    far_is_right = ranges[..., 1:] >= ranges[..., :-1]
    right = ranges[..., 1:]
    left = ranges[..., :-1]
    right[chosen & far_is_right] = mixed[chosen & far_is_right]
    left[chosen & ~far_is_right] = mixed[chosen & ~far_is_right]
