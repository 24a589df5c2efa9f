"""Each robot's per-step noise stream: standard normals and uniforms drawn inside numba.

Hand-written for speed: profiling showed numpy ``Generator`` calls, one per robot and
step (a Python loop over the robots' generators), at 2.5-4 us per robot-step for the
183 normals of the default robot, about a third of a 64-robot vector-env step. Here
one kernel call fills the numbers of a whole block of robots, about 5 ns per normal.

A robot's stream is SplitMix64 (a Weyl sequence through a 64-bit finalizer; Steele,
Lea & Flood 2014, the generator of Java's ``SplittableRandom``), its state one uint64
seeded once per episode from the robot's own ``np_random`` (`stream_seed`), so the same
seed gives the same episode and robot k of a batch the same numbers as a robot alone.
Uniforms are the top 53 bits times 2**-53, as numpy's ``random()``: uniform on
[0, 1). Normals come from the ziggurat method of Marsaglia & Tsang (2000) with 256
layers and 52-bit mantissas (the layout numpy's ``standard_normal`` uses), tables
built here at import; it is exact: the distribution is N(0, 1) (tested).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, uint64
from numpy.typing import NDArray

__all__ = ["stream_seed", "fill"]

_R = 3.6541528853610088  # right edge of the 255th layer (the tail starts here)
_V = 0.00492867323399  # area of each layer
_MANTISSA = 2.0 ** 52
_TO_UNIT = 1.0 / 9007199254740992.0  # 2**-53


def _tables() -> tuple[NDArray[np.uint64], NDArray[np.float64], NDArray[np.float64]]:
    """The ziggurat's acceptance bounds ``k`` (52-bit), widths ``w`` and heights ``f``."""
    k = np.zeros(256, dtype=np.uint64)
    w = np.zeros(256)
    f = np.zeros(256)
    x = _R
    q = _V / math.exp(-0.5 * x * x)
    k[0] = int(x / q * _MANTISSA)
    w[0] = q / _MANTISSA
    w[255] = x / _MANTISSA
    f[0] = 1.0
    f[255] = math.exp(-0.5 * x * x)
    outer = x
    for i in range(254, 0, -1):
        x = math.sqrt(-2.0 * math.log(_V / x + math.exp(-0.5 * x * x)))
        k[i + 1] = int(x / outer * _MANTISSA)
        outer = x
        f[i] = math.exp(-0.5 * x * x)
        w[i] = x / _MANTISSA
    return k, w, f


_K, _W, _F = _tables()
_GAMMA = uint64(0x9E3779B97F4A7C15)


def stream_seed(rng: np.random.Generator) -> np.uint64:
    """A new stream's state, one 64-bit draw from ``rng`` (a robot's generator)."""
    # the bit generator's raw word: the number ``rng.integers(0, 2 ** 64, dtype=np.uint64)``
    # gives (a full-range draw is one raw word), for a quarter of the time (measured: a
    # reset's seed 1.4 -> 0.3 us)
    return np.uint64(rng.bit_generator.random_raw())


@njit(cache=True, inline="always")
def _mix(z):
    """SplitMix64's finalizer: 64 well-mixed bits from the Weyl state ``z``."""
    z = (z ^ (z >> uint64(30))) * uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> uint64(27))) * uint64(0x94D049BB133111EB)
    return z ^ (z >> uint64(31))


@njit(cache=True, inline="always")
def _uniform(s):
    """(new state, uniform in [0, 1))."""
    s += _GAMMA
    return s, float(_mix(s) >> uint64(11)) * _TO_UNIT


@njit(cache=True, inline="always")
def _normal(s, k, w, f):
    """(new state, standard normal): the ziggurat, layer from the low 8 bits, the sign
    from the next, a 52-bit magnitude from the rest."""
    while True:
        s += _GAMMA
        r = _mix(s)
        i = r & uint64(0xFF)
        r >>= uint64(8)
        negative = (r & uint64(1)) != 0
        m = (r >> uint64(1)) & uint64(0x000FFFFFFFFFFFFF)
        x = float(m) * w[i]
        if m < k[i]:  # inside the layer's rectangle: 99 % of draws
            return s, -x if negative else x
        if i == 0:  # the tail beyond _R (Marsaglia 1964)
            while True:
                s, u1 = _uniform(s)
                s, u2 = _uniform(s)
                xx = -math.log1p(-u1) / _R
                if -2.0 * math.log1p(-u2) > xx * xx:
                    return s, -(_R + xx) if negative else _R + xx
        s, u = _uniform(s)
        if (f[i - 1] - f[i]) * u + f[i] < math.exp(-0.5 * x * x):  # the wedge
            return s, -x if negative else x


@njit(cache=True)
def _fill(states, rows, full, lo, normals, n_skip, uniforms, k, w, f):
    for j in range(rows.shape[0]):
        r = rows[j]
        s = states[r]
        for b in range(0 if full[j] else n_skip, normals.shape[1]):
            s, normals[r - lo, b] = _normal(s, k, w, f)
        for b in range(uniforms.shape[1]):
            s, uniforms[r - lo, b] = _uniform(s)
        states[r] = s


def fill(states: NDArray[np.uint64], rows: NDArray[np.int64], full: NDArray[np.bool_], lo: int,
         normals: NDArray[np.float64], n_skip: int, uniforms: NDArray[np.float64]) -> None:
    """Robot r = ``rows[j]`` (each robot's stream state ``states[r]``, advanced in place)
    draws row ``r - lo`` of ``normals`` (from column 0 when ``full[j]``, else from column
    ``n_skip`` on), then that row of ``uniforms``."""
    _fill(states, rows, full, lo, normals, n_skip, uniforms, _K, _W, _F)

