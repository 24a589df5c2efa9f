"""The simulated SICK LMS 200: beam layout, range modes and the sensor's errors.

Implements the `corridor_env.laser_source.LaserSource` protocol. From the protocol
reference (``lms200-protocol.md`` sections 5.9, 7, 8; constants in
`corridor_env.lms200_spec`):

* variants 180 deg at 1 or 0.5 deg (181 / 361 beams) and 100 deg at 1, 0.5 or 0.25 deg
  (101 / 201 / 401 beams); beam 0 on the scanner's right, counter-clockwise;
* range modes ``"80m"`` (cm units, 1 cm steps, largest value 81.82 m) and ``"8m"`` (mm
  units, 1 mm steps, largest value 8.182 m); readings are quantized to the step;
* systematic error (typ. +/-4 cm in cm mode, +/-15 mm in mm mode): a per-beam offset drawn
  uniformly in +/- that amplitude (`SimulatedLMS200.draw_bias`; the core draws one per
  robot and episode); statistical error 1 sigma = 5 mm;
* special values mapped per REP-117: no echo (nothing hit) and beyond range -> ``+inf``;
  dazzle and weak echo -> ``nan`` (weak echoes are likelier at grazing incidence);
* optional mixed pixels at depth edges (a reading between the near and the far surface)
  and motion during the sweep: one mirror revolution takes 13.32 ms, 0.5/0.25 deg scans
  interlace 2/4 revolutions, and each beam is cast from where the scanner is when that
  beam fires (constant robot velocity over the sweep);
* a mount pose on the robot: several scanners are several `SimulatedLMS200` objects.

The model works on a batch of scans (one per robot; the simulation core's N robots, or
one scan for `measure`): `sensor_poses` gives where each beam is cast from, `readings`
turns exact ranges into readings with random numbers drawn beforehand, robot by robot,
in the layout `n_normals` / `n_uniforms` describe.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from corridor_env.geometry import Pose2D, Scan
from corridor_env.laser_source import ScanGeometry
from corridor_env.lms200_spec import RANGE_MODES, REVOLUTION_S, VARIANTS, LMS200Config
from corridor_env.raycast import uniform_beams

__all__ = ["LMS200Config", "SimulatedLMS200", "REVOLUTION_S", "RANGE_MODES", "VARIANTS"]


_NO_TIMES = np.zeros(1)
_NO_TIMES.flags.writeable = False


class SimulatedLMS200:
    """A simulated LMS 200 mounted on the robot (a `LaserSource`).

    ``measure(world, pose, stamp, rng)`` casts from the scanner's mount on the robot at
    true pose ``pose`` into ``world`` (a `corridor_env.world.World`) and applies the sensor
    model with this unit's ``bias`` (per-beam systematic offsets [m], set by `calibrate`).
    """

    def __init__(self, config: LMS200Config | None = None) -> None:
        self.config = config or LMS200Config()
        c = self.config
        self._geometry = c.geometry
        self._angles = np.ascontiguousarray(self._geometry.angles)
        self._times = c.beam_times()
        self._mount = c.mount_pose
        self.bias = np.zeros(c.n_beams)
        self._cos_grazing = math.cos(math.radians(c.grazing_angle_deg))
        self.beam_cos = np.cos(self._angles)  # beam directions in the sensor frame
        self.beam_sin = np.sin(self._angles)
        self.sweep = uniform_beams(self.beam_cos, self.beam_sin)
        self.cast_range = c.range_max + 1.0  # [m] noise may pull a slightly farther hit in range
        self.scan_time = REVOLUTION_S * c.revolutions
        self.time_increment = REVOLUTION_S / 360.0 * c.resolution_deg
        self.model = np.zeros(9)  # `model_scan`'s numbers (SIGMA, STEP, ...)
        self.model[[SIGMA, STEP, RANGE_MAX, MIXED_P, MIXED_EDGE, WEAK_P, GRAZING_P, COS_GRAZING,
                    DAZZLE_P]] = (c.sigma, c.range_step, c.range_max, c.mixed_pixel_probability,
                                  c.mixed_pixel_edge, c.weak_echo_probability,
                                  c.grazing_weak_echo_probability, self._cos_grazing,
                                  c.dazzle_probability)
        self.model.flags.writeable = False
        # per beam: direction cos, sin in the sensor frame, angle [rad], firing time [s]
        self.table = np.column_stack([self.beam_cos, self.beam_sin, self._angles, self._times])
        self.table.flags.writeable = False

    @property
    def geometry(self) -> ScanGeometry:
        """Beam layout and range limits."""
        return self._geometry

    @property
    def mount(self) -> Pose2D:
        """The scanner's pose on the robot."""
        return self._mount

    @property
    def n_beams(self) -> int:
        """Readings per scan."""
        return self._angles.shape[0]

    @property
    def n_normals(self) -> int:
        """Standard normals one scan consumes (the statistical error of each beam)."""
        return self.n_beams if self.config.sigma > 0.0 else 0

    @property
    def n_uniforms(self) -> int:
        """Uniforms in [0, 1) one scan consumes: mixed pixels (a chance and a mix per
        pair of neighbours), weak echoes and dazzle (one per beam each), in this order."""
        c, b = self.config, self.n_beams
        return ((2 * (b - 1) if c.mixed_pixel_probability > 0.0 else 0)
                + (b if c.weak_echo_probability > 0.0 or c.grazing_weak_echo_probability > 0.0
                   else 0)
                + (b if c.dazzle_probability > 0.0 else 0))

    def draw_bias(self, rng: np.random.Generator) -> NDArray[np.float64]:
        """One unit's per-beam systematic offsets [m], uniform in +/- the amplitude."""
        a = self.config.systematic_amplitude
        return rng.uniform(-a, a, self.n_beams) if a > 0 else np.zeros(self.n_beams)

    def calibrate(self, rng: np.random.Generator) -> None:
        """Draw this unit's ``bias`` (for `measure`) with ``rng``."""
        self.bias = self.draw_bias(rng)

    def close(self) -> None:
        """Nothing to release."""

    def sensor_pose(self, pose: Pose2D) -> Pose2D:
        """World pose of the scanner for robot pose ``pose``."""
        return pose.compose(self._mount)

    def sensor_poses(self, pose: NDArray[np.float64], velocity: NDArray[np.float64],
                     out: tuple[NDArray[np.float64], ...] | None = None
                     ) -> tuple[NDArray[np.float64], ...]:
        """Where the beams of n scans are cast from, for robot poses (n, 3) and world
        velocities (vx, vy, omega) (n, 3): (px, py, cos, sin, heading). Without motion
        distortion one sensor pose per scan, shape (n,); with it one per beam, shape
        (n * B,) (the robot moving on at its velocity while the mirror turns). ``heading``
        [rad] has shape (n, 1) or (n, B). ``out``: these five arrays to fill."""
        m = self._mount
        times = self._times if self.config.motion_distortion else _NO_TIMES
        if out is None:
            size = pose.shape[0] * times.shape[0]
            out = (*(np.empty(size) for _ in range(4)), np.empty((pose.shape[0], times.shape[0])))
        _sensor_poses(pose, velocity, m.x, m.y, m.theta, times, *out)
        return out

    def true_ranges(self, world, pose: Pose2D, velocity: tuple[float, float, float] | None = None
                    ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """Exact distances [m] (``inf``: nothing within range) and hit segment indices from
        the scanner's mount at robot pose ``pose`` in ``world``, with motion over the sweep
        if on (``velocity``: the robot's (vx, vy, omega); default the world's)."""
        vel = np.array([world.robot_velocity() if velocity is None else velocity])
        px, py, pc, ps, heading = self.sensor_poses(pose.as_array()[None, :], vel)
        r = np.empty(self.n_beams)
        index = np.empty(self.n_beams, dtype=np.int64)
        world.cast_beams(px, py, pc, ps, self.beam_cos, self.beam_sin,
                         self.config.motion_distortion, self.cast_range, r, index, self.sweep)
        self._sensor_heading = heading
        return r, index

    def readings(self, ranges: NDArray[np.float64], index: NDArray[np.int64],
                 heading: NDArray[np.float64], directions: Any, normals: NDArray[np.float64],
                 uniforms: NDArray[np.float64], bias: NDArray[np.float64], at: int = 0,
                 ) -> tuple[NDArray[np.float64], NDArray[np.float32]]:
        """Turn exact distances (n, B) into LMS readings: REP-117 ranges (float64) and the
        env's bounded observation (float32, invalid -> ``range_max``), by `model_scan`.

        ``index`` are the hit segment indices, ``heading`` the sensor headings [rad] (n, 1)
        or (n, B), ``directions(index)`` the unit directions (n, B, 2) of the hit segments
        (for the incidence of weak echoes); ``normals[:, at:at + n_normals]`` and
        ``uniforms`` (n, `n_uniforms`) the scans' random numbers; ``bias`` (n, B) the
        systematic offsets [m]. ``ranges`` may be modified (mixed pixels).
        """
        c = self.config
        weak = c.weak_echo_probability > 0.0 or c.grazing_weak_echo_probability > 0.0
        d = directions(index) if weak else np.zeros(ranges.shape + (2,))
        r = np.empty(ranges.shape)
        obs = np.empty(ranges.shape, dtype=np.float32)
        _model(ranges, np.ascontiguousarray(d, dtype=np.float64), heading, self._angles,
               normals, at, uniforms, bias, self.model, r, obs)
        return r, obs

    def scan(self, ranges: NDArray[np.float64], stamp: float) -> Scan:
        """A REP-117 `Scan` of this unit's geometry with readings ``ranges`` [m] (a fresh
        float64 array of its own, which the scan keeps read-only)."""
        g = self._geometry
        return Scan.checked(ranges, g.angle_min, g.angle_increment, g.range_min, g.range_max,
                            stamp, self.time_increment, self.scan_time)

    def measure_with_observation(self, world, pose: Pose2D, stamp: float,
                                 rng: np.random.Generator,
                                 velocity: tuple[float, float, float] | None = None,
                                 ) -> tuple[Scan, NDArray[np.float32]]:
        """`measure` plus the scan's bounded float32 observation."""
        ranges, index = self.true_ranges(world, pose, velocity)
        normals = rng.standard_normal((1, self.n_normals))
        uniforms = rng.random((1, self.n_uniforms))  # as the core draws them, in this order
        r, obs = self.readings(ranges[None, :], index[None, :], self._sensor_heading,
                               lambda i: world.segment_direction(i.reshape(-1)).reshape(1, -1, 2),
                               normals, uniforms, self.bias[None, :])
        return self.scan(r[0], stamp), obs[0]

    def measure(self, world, pose: Pose2D, stamp: float, rng: np.random.Generator) -> Scan:
        """One scan at robot pose ``pose`` [world frame], first beam at ``stamp`` [s]."""
        return self.measure_with_observation(world, pose, stamp, rng)[0]


@njit(cache=True, error_model="numpy", inline="always")
def sensor_pose(x, y, theta, vx, vy, omega, t, moving, mx, my, mt):
    """Where a beam fired ``t`` [s] into the sweep is cast from: the robot's pose (x, y,
    theta), moved on at its velocity (vx, vy, omega) when ``moving``, composed with the mount
    (mx, my, mt): (px, py, cos, sin of the beam frame's heading, the heading [rad])."""
    th = theta + omega * t if moving else theta
    c, s = math.cos(th), math.sin(th)
    px = (x + vx * t if moving else x) + c * mx - s * my
    py = (y + vy * t if moving else y) + s * mx + c * my
    h = th + mt
    return px, py, math.cos(h), math.sin(h), h


@njit(cache=True, error_model="numpy")
def _sensor_poses(pose, velocity, mx, my, mt, times, px, py, pc, ps, heading):
    """`sensor_pose` of scan g at firing times ``times`` (one: no motion over the sweep)."""
    n_t = times.shape[0]
    for g in range(pose.shape[0]):
        for b in range(n_t):
            i = g * n_t + b
            px[i], py[i], pc[i], ps[i], heading[g, b] = sensor_pose(
                pose[g, 0], pose[g, 1], pose[g, 2], velocity[g, 0], velocity[g, 1],
                velocity[g, 2], times[b], n_t > 1, mx, my, mt)


# `SimulatedLMS200.model`: the sensor model's numbers, in this order
SIGMA, STEP, RANGE_MAX, MIXED_P, MIXED_EDGE, WEAK_P, GRAZING_P, COS_GRAZING, DAZZLE_P = range(9)


@njit(cache=True, error_model="numpy", inline="always")
def model_scan(ranges, directions, heading, angles, normals, uniforms, bias, p, out_r, out_obs,
               scratch, invalid):
    """One scan's readings from its exact distances ``ranges`` (B,) (modified: mixed pixels):
    REP-117 ranges into ``out_r`` and the bounded observation into ``out_obs``.

    ``directions`` (B, 2) the unit directions of the hit segments (read for weak echoes
    only), ``heading`` (1,) or (B,) the sensor heading(s) [rad], ``angles`` the beam angles,
    ``normals`` (B,) (read when sigma > 0) and ``uniforms`` (`n_uniforms`,) the scan's
    random numbers, ``bias`` (B,) the systematic offsets [m], ``p`` the model's numbers
    (`SimulatedLMS200.model`), ``scratch`` (B,) and ``invalid`` (B,) bool work space. Mixed pixels: where neighbours
    straddle a depth jump of more than the edge, the far beam, when its draw is below the
    probability, reads ``near + w (far - near)`` (pairs judged on the exact distances;
    a beam that is the far one of both its pairs takes the mix of the pair on its right)."""
    n = ranges.shape[0]
    u = 0
    if p[MIXED_P] > 0.0:
        scratch[:] = ranges
        for side in range(2):  # the far beam on the right first, then on the left
            for b in range(n - 1):
                a, c = scratch[b], scratch[b + 1]
                if math.isfinite(a) and math.isfinite(c):
                    near, far = min(a, c), max(a, c)
                    if (far - near > p[MIXED_EDGE] and uniforms[b] < p[MIXED_P]
                            and (c >= a) == (side == 0)):
                        ranges[b + 1 - side] = near + uniforms[n - 1 + b] * (far - near)
        u = 2 * (n - 1)
    sigma, step, range_max, dazzle = p[SIGMA], p[STEP], p[RANGE_MAX], p[DAZZLE_P]
    weak_p, grazing_p = p[WEAK_P], p[GRAZING_P]
    weak = weak_p > 0.0 or grazing_p > 0.0
    dazzle_at = u + n if weak else u
    invalid[:n] = False
    if weak:  # |sin| of the beam-to-surface angle = cos of the incidence angle
        for b in range(n):
            a = angles[b] + heading[b if heading.shape[0] > 1 else 0]
            cos_inc = abs(math.cos(a) * directions[b, 1] - math.sin(a) * directions[b, 0])
            chance = grazing_p if cos_inc < p[COS_GRAZING] else weak_p
            invalid[b] = uniforms[u + b] < chance and math.isfinite(ranges[b])  # 1FFBh
    if dazzle > 0.0:
        for b in range(n):
            invalid[b] = invalid[b] or uniforms[dazzle_at + b] < dazzle  # dazzle (1FFEh)
    # the quantizer alone in its loop, without branches: it vectorizes (profiled: 4.5x)
    for b in range(n):
        t = ranges[b]
        e = sigma * normals[b] if sigma > 0.0 else 0.0
        v = math.floor((t + bias[b] + e) / step + 0.5) * step
        v = 0.0 if v < 0.0 else v
        bad = invalid[b]
        ok = math.isfinite(t) and v <= range_max and not bad
        out_r[b] = math.nan if bad else (v if ok else math.inf)
        out_obs[b] = v if ok else range_max


@njit(cache=True, error_model="numpy")
def _model(ranges, directions, heading, angles, normals, at, uniforms, bias, p, out_r, out_obs):
    """`model_scan` for each scan g (rows of the arrays; ``normals[g, at:]``)."""
    scratch = np.empty(ranges.shape[1])
    invalid = np.empty(ranges.shape[1], dtype=np.bool_)
    for g in range(ranges.shape[0]):
        model_scan(ranges[g], directions[g], heading[g], angles, normals[g, at:], uniforms[g],
                   bias[g], p, out_r[g], out_obs[g], scratch, invalid)
