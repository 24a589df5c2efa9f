"""Laser and odometry weighed by their uncertainties (the ``"fused"`` profile).

Vectors are ``(x [m], y [m], theta [rad])``. The odometry increment's covariance comes from
a motion model whose standard deviations grow with the motion (`odometry_covariance`): the
error sources the thesis lists in 2.1 (encoder resolution, unequal wheel diameters, the
wheels' contact points, slip) all act per metre travelled and per radian turned. The laser
estimate comes with an information matrix (`line_information`), which may be singular:
parallel walls fix neither the along-wall translation nor anything else along it.

`fuse` is a Kalman update of the odometry increment by the laser's, made only in the
directions the laser observes: the eigenvectors of its information with a non-zero
eigenvalue. Along a bare corridor the laser's along-wall value is whatever its solver
started from, not a measurement, so it is neither fused nor counted in the test. The
innovation (laser minus odometry in those directions) is tested against its own
covariance ``H P_odom H^T + R`` (chi-square with as many degrees of freedom as directions);
a laser estimate that fails is a wrong association and the odometry is used alone.

``R`` is the laser's stated covariance times a factor per kind of direction (translation,
rotation) that `NoiseScale` estimates from the log's own innovations: the stated
information assumes independent, unbiased range errors and is optimistic when the scans
are not (a wall's beams move between scans, the scan is taken while the robot moves). The
factor is the median of the recent innovations' implied variance ratio against the
chi-square(1) median, and never below 1, so a laser that is noisier than it claims is
weighed, and gated, by what it shows; a wrong match does not move a median.

The localizers fuse the laser's motion since a keyframe with the odometry's since it
(`FusionParams.keyframe_distance`), so the laser's per-scan noise is paid once per keyframe,
not once per scan. There are no odometry-calibration states (wheel scale, heading-rate
bias), though the odometry's errors are mostly such biases: on the Intel and ACES logs all
three laser methods see 4-7 % less rotation than the odometry in turns, and a distance-scale
state fitted online to the laser learned -4 % (Intel) to -22 % (ACES, through the corridors'
along-wall degeneracy) where the logs' relations put the odometry's own scale within 2 %;
calibrating the odometry to the laser imports the laser's bias (the short relations got
worse for every method, Intel split_merge 2.34 -> 2.48 cm).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray
from scipy.special import chdtri

from corridor_env.config import require_non_negative, require_range
from corridor_env.geometry import Pose2D, wrap_angle
from localizers.features.segment import LineSegment

__all__ = ["FusionParams", "FusionResult", "NoiseScale", "fuse", "keyframe_reached",
           "laser_covariance",
           "line_information", "odometry_covariance", "propagate", "segment_rms",
           "UNSEEN_VARIANCE"]

UNSEEN_VARIANCE = 1e6
"""Variance [m^2, rad^2] given to a direction nothing has measured (no odometry, no wall)."""


@dataclass(frozen=True)
class FusionParams:
    """What the thesis methods do with odometry.

    ``use_odometry``: read the odometry increment at all (the thesis did not, 2.1; False
    makes ``update(scan, odom)`` ignore ``odom``). ``fuse``: combine the laser estimate with
    the odometry increment by their covariances (False: the laser estimate alone, the
    odometry only where the laser fixes nothing). ``odom_noise``: the motion model's
    standard deviations ``(m per m travelled, m per rad turned, rad per rad turned, rad per
    m travelled)``; ``odom_floor``: ``(m, rad)`` added in quadrature (a stationary robot's
    encoders are not exact either). The defaults, 5 % of the distance, 2 cm per radian,
    5 % of the turn and 0.05 rad (2.9 deg) per metre, are a generic indoor differential
    drive, not a fit to any log. The odometry's covariance is what the laser is tested
    against, so a wide one lets wrong matches through (0.1 rad/rad and 0.14 rad/m passed a
    laser turn of 11 deg against the odometry's 19 deg, a two-line match during a fast
    turn); one that is too tight is safe, since `NoiseScale` then widens the laser's share
    of the test and lowers its weight. ``range_sigma`` [m]: the smallest scatter of a line's points taken
    from its fit, the LMS 200's statistical range error (datasheet: 5 mm, 1 sigma).
    ``line_sigma`` [m]: added to a line's position between two scans, which no number of
    points averages away: the two scans' beams hit the wall at different places, and a
    wall is flat to a few millimetres (the same 5 mm).
    ``gate_probability``: the chi-square test's confidence (0.99: a consistent laser
    estimate is rejected once in a hundred updates). ``noise_window``: the innovations
    `NoiseScale` takes the laser's noise factors from (0: the stated covariance as it is).
    ``keyframe_distance`` [m], ``keyframe_angle`` [rad]: when fusing, the scan each update
    is matched against stays the reference (a keyframe) until the fused motion since it
    reaches either; the laser's motion since the keyframe is fused with the odometry's
    since the keyframe and composed onto the keyframe's pose. A scan-to-scan increment's
    laser error is new at every scan and adds up along the path; against a keyframe it is
    one error per keyframe, so the laser's per-scan noise no longer accumulates between
    keyframes. 0 (either): every scan is the next one's reference (the thesis: consecutive
    scans), as it always is without fusion (the odometry's prior is what lets a match span
    a keyframe's motion). A failed match makes the current scan the keyframe."""

    use_odometry: bool = True
    fuse: bool = True
    odom_noise: tuple[float, float, float, float] = (0.05, 0.02, 0.05, 0.05)
    odom_floor: tuple[float, float] = (0.001, 0.001)
    range_sigma: float = 0.005
    line_sigma: float = 0.01
    gate_probability: float = 0.99
    noise_window: int = 200
    keyframe_distance: float = 0.3
    keyframe_angle: float = 0.2

    def __post_init__(self) -> None:
        for name, size in (("odom_noise", 4), ("odom_floor", 2)):
            value = tuple(getattr(self, name))
            if len(value) != size or not all(isinstance(v, int | float) and math.isfinite(v)
                                             and v >= 0 for v in value):
                raise ValueError(f"{type(self).__name__}.{name} must be {size} numbers >= 0, "
                                 f"got {getattr(self, name)!r}")
            object.__setattr__(self, name, tuple(float(v) for v in value))
        for name in ("use_odometry", "fuse"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{type(self).__name__}.{name} must be True or False, "
                                 f"got {getattr(self, name)!r}")
        for name in ("range_sigma", "line_sigma"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not 0.0 < value < math.inf:
                raise ValueError(f"{type(self).__name__}.{name} must be > 0 m, got {value!r}")
        require_range(self, "gate_probability", 0.5, 1.0 - 1e-12)
        require_range(self, "noise_window", 0, 1_000_000)
        require_non_negative(self, "keyframe_distance", "keyframe_angle")


@dataclass(frozen=True)
class FusionResult:
    """The combined increment, its covariance, the test statistic and its degrees of
    freedom (the directions the laser observes), and whether the laser passed the test
    (False: ``x`` and ``covariance`` are the odometry's). ``samples``: per observed
    direction, its kind (0 translation, 1 rotation) and the variance ratio its innovation
    implies (`NoiseScale.add`)."""

    x: NDArray[np.float64]
    covariance: NDArray[np.float64]
    chi2: float
    dof: int
    accepted: bool
    samples: tuple[tuple[int, float], ...] = ()


@dataclass
class NoiseScale:
    """The factors ``(translation, rotation)`` >= 1 by which the laser's stated covariance
    is too small, from the last ``window`` innovations of each kind: the median of
    ``lambda (y^2 - h^T P_odom h)`` (an unbiased estimate of ``R_true / R_stated`` per
    direction, ``lambda`` the stated information, ``y`` the innovation) over the median
    of chi-square(1), 0.455. At least ``MIN_SAMPLES`` innovations before a factor moves
    off 1; ``window`` 0 keeps both at 1."""

    window: int
    factors: NDArray[np.float64] = field(default_factory=lambda: np.ones(2))
    _recent: NDArray[np.float64] = field(init=False)  # ring buffers, one row per kind
    _count: list[int] = field(init=False)

    MIN_SAMPLES = 20
    CHI2_1_MEDIAN = 0.454936

    def __post_init__(self) -> None:
        self._recent = np.zeros((2, max(self.window, 1)))
        self._count = [0, 0]

    def add(self, samples: Sequence[tuple[int, float]]) -> None:
        """Take a fusion's ``samples`` into the factors."""
        if self.window == 0 or not samples:
            return
        touched = set()
        for kind, ratio in samples:
            self._recent[kind, self._count[kind] % self.window] = ratio
            self._count[kind] += 1
            touched.add(kind)
        for kind in touched:
            n = min(self._count[kind], self.window)
            if n >= self.MIN_SAMPLES:
                half = n // 2  # the median, by partial sort (np.median's full sort costs more)
                part = np.partition(self._recent[kind, :n], (half - 1, half) if n % 2 == 0 else half)
                median = float(part[half]) if n % 2 else 0.5 * float(part[half - 1] + part[half])
                self.factors[kind] = max(1.0, median / self.CHI2_1_MEDIAN)


def odometry_covariance(increment: Pose2D, params: FusionParams) -> NDArray[np.float64]:
    """The 3x3 covariance of an odometry increment by the motion model of ``params``."""
    a_t, a_tr, a_r, a_rt = params.odom_noise
    d, turn = math.hypot(increment.x, increment.y), abs(increment.theta)
    var_t = (a_t * d) ** 2 + (a_tr * turn) ** 2 + params.odom_floor[0] ** 2
    var_r = (a_r * turn) ** 2 + (a_rt * d) ** 2 + params.odom_floor[1] ** 2
    return np.diag([var_t, var_t, var_r])


def segment_rms(points: NDArray[np.float64], beams: NDArray[np.intp], segment: LineSegment
                ) -> float:
    """Root mean square distance [m] of the scan points ``segment`` represents (beams
    ``first..last``) to its line."""
    lo, hi = np.searchsorted(beams, segment.first), np.searchsorted(beams, segment.last, "right")
    if hi - lo < 3:
        return 0.0
    d = segment.distances(points[lo:hi])
    return float(math.sqrt(np.mean(d * d)))


def line_information(previous: Sequence[LineSegment], current: Sequence[LineSegment],
                     pairs: Sequence[tuple[int, int]], delta: Pose2D,
                     rms: Sequence[tuple[float, float]], params: FusionParams
                     ) -> NDArray[np.float64]:
    """The information matrix of the motion ``delta`` (current sensor pose in the previous
    frame) that matched lines give. Per pair: the position of the current segment's middle
    along the previous line's normal (``J = [n_x, n_y, n . dR/dtheta m]``, variance
    ``line_sigma^2 + rms_a^2 / n_a + rms_b^2 / n_b``) and the change of direction
    (``J = [0, 0, 1]``, variance ``12 (rms_a^2 / (n_a L_a^2) + rms_b^2 / (n_b L_b^2))``, a
    total least squares line's direction error). ``rms``: each pair's (previous, current)
    fit residuals [m], at least ``range_sigma``."""
    info = np.zeros((3, 3))
    c, s = math.cos(delta.theta), math.sin(delta.theta)
    for (i, j), fit_rms in zip(pairs, rms, strict=True):
        a, b = previous[i], current[j]
        rms_a, rms_b = (max(r, params.range_sigma) for r in fit_rms)
        u = np.array([a.x1 - a.x0, a.y1 - a.y0]) / max(a.length, 1e-9)
        normal = np.array([-u[1], u[0]])
        mx, my = 0.5 * (b.x0 + b.x1), 0.5 * (b.y0 + b.y1)
        lever = np.array([-s * mx - c * my, c * mx - s * my])
        va, vb = rms_a ** 2 / max(a.n_points, 2), rms_b ** 2 / max(b.n_points, 2)
        j_offset = np.array([normal[0], normal[1], float(normal @ lever)])
        info += np.outer(j_offset, j_offset) / (params.line_sigma ** 2 + va + vb)
        var_angle = 12.0 * (va / max(a.length, 1e-3) ** 2 + vb / max(b.length, 1e-3) ** 2)
        info[2, 2] += 1.0 / var_angle
    return info


@lru_cache(maxsize=64)
def _threshold(dof: int, probability: float) -> float:
    return float(chdtri(dof, 1.0 - probability))


def fuse(x_odom: NDArray[np.float64], cov_odom: NDArray[np.float64], x_laser: NDArray[np.float64],
         info_laser: NDArray[np.float64], probability: float,
         factors: Sequence[float] = (1.0, 1.0)) -> FusionResult:
    """Kalman update of the odometry increment (covariance ``cov_odom``) by the laser's
    (information ``info_laser``, possibly singular) in the directions the laser observes,
    the laser's covariance there multiplied by ``factors`` (translation, rotation; a
    direction is a rotation when its theta component dominates); chi-square test of the
    innovation at ``probability`` (see the module docstring)."""
    x_odom = np.asarray(x_odom, dtype=np.float64)
    lam, vec = np.linalg.eigh(info_laser)
    keep = lam > 1e-9 * max(float(lam[-1]), 1e-300)
    dof = int(keep.sum())
    if dof == 0:
        return FusionResult(x_odom, cov_odom, 0.0, 0, False)
    lam, h = lam[keep], vec[:, keep].T  # rows: the observed directions
    kind = (np.abs(h[:, 2]) > math.sqrt(0.5)).astype(int)
    diff = np.asarray(x_laser, dtype=np.float64) - x_odom
    diff[2] = float(wrap_angle(diff[2]))
    y = h @ diff
    hp = h @ cov_odom
    prior = np.einsum("ij,ij->i", hp, h)  # h^T P h per direction
    s = hp @ h.T + np.diag(np.asarray(factors, dtype=np.float64)[kind] / lam)
    s_inv = np.linalg.inv(s)
    chi2 = float(y @ s_inv @ y)
    samples = tuple(zip(kind.tolist(), (lam * (y * y - prior)).tolist(), strict=True))
    if chi2 > _threshold(dof, probability):
        return FusionResult(x_odom, cov_odom, chi2, dof, False, samples)
    gain = hp.T @ s_inv
    x = x_odom + gain @ y
    x[2] = float(wrap_angle(x[2]))
    cov = cov_odom - gain @ hp
    return FusionResult(x, 0.5 * (cov + cov.T), chi2, dof, True, samples)


def keyframe_reached(motion: Pose2D, params: FusionParams) -> bool:
    """Whether the fused ``motion`` since the keyframe makes the scan the next keyframe."""
    return (math.hypot(motion.x, motion.y) >= params.keyframe_distance
            or abs(motion.theta) >= params.keyframe_angle)


def laser_covariance(info_laser: NDArray[np.float64]) -> NDArray[np.float64]:
    """The covariance of a laser-only increment: the inverse of its information, with
    ``UNSEEN_VARIANCE`` in the directions it does not fix."""
    return np.linalg.inv(info_laser + np.eye(3) / UNSEEN_VARIANCE)


def propagate(pose: Pose2D, cov: NDArray[np.float64], delta: Pose2D,
              delta_cov: NDArray[np.float64]) -> NDArray[np.float64]:
    """The covariance of ``pose.compose(delta)`` (first order) from the pose's and the
    increment's covariances, assumed independent."""
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    jx = np.array([[1.0, 0.0, -s * delta.x - c * delta.y],
                   [0.0, 1.0, c * delta.x - s * delta.y],
                   [0.0, 0.0, 1.0]])
    ju = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    out = jx @ cov @ jx.T + ju @ delta_cov @ ju.T
    return 0.5 * (out + out.T)
