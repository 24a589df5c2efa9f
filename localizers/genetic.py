"""The genetic algorithm of thesis 4.5, minimizing eq. 4.2 over matched point pairs.

``E(dtheta, tx, ty) = (1/N) sum_i || q_i - (R(dtheta) p_i + T) ||^2``. The sum expands into
six means of the points, so one evaluation costs O(1) whatever N is, and a whole
population is evaluated in one compiled call. The steps (4.5.1): a random initial
population around the prior; tournament selection of parents; blend crossover; Gaussian
mutation whose scale shrinks each generation; the best ``elite`` individuals pass
unchanged; it stops when the best objective improved by less than ``tolerance`` over
``stall_generations`` generations, or after ``max_generations``. Every draw comes from
the caller's Generator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from corridor_env.config import require_positive, require_range
from corridor_env.geometry import Pose2D

__all__ = ["GAParams", "GAResult", "PairObjective", "minimize_ga", "objective_value"]


@dataclass(frozen=True)
class GAParams:
    """GA settings. ``population``, ``max_generations``, ``elite`` (individuals kept
    unchanged), ``crossover_rate`` and ``mutation_rate`` (shares of children),
    ``init_spread`` ([rad], [m]): half-width of the initial population around the prior,
    ``mutation_scale``: mutation std as a share of ``init_spread``, ``shrink``: its factor
    per generation, ``tolerance`` [m^2] and ``stall_generations``: the stopping rule."""

    population: int = 32
    max_generations: int = 80
    elite: int = 2
    crossover_rate: float = 0.8
    mutation_rate: float = 0.5
    init_spread: tuple[float, float] = (0.05, 0.10)
    mutation_scale: float = 0.3
    shrink: float = 0.85
    tolerance: float = 1e-13
    stall_generations: int = 10

    def __post_init__(self) -> None:
        require_range(self, "population", 4, 100_000)
        require_range(self, "max_generations", 1, 100_000)
        require_range(self, "elite", 0, self.population - 1)
        require_range(self, "crossover_rate", 0.0, 1.0)
        require_range(self, "mutation_rate", 0.0, 1.0)
        require_positive(self, "mutation_scale", "tolerance")
        require_range(self, "shrink", 1e-6, 1.0)
        require_range(self, "stall_generations", 1, 100_000)
        spread = tuple(self.init_spread)
        if len(spread) != 2 or not all(isinstance(v, int | float) and v > 0 for v in spread):
            raise ValueError(f"GAParams.init_spread must be (theta [rad] > 0, xy [m] > 0), "
                             f"got {self.init_spread!r}")
        object.__setattr__(self, "init_spread", (float(spread[0]), float(spread[1])))


@dataclass(frozen=True)
class GAResult:
    """The best individual as a motion, its objective [m^2], generations run."""

    motion: Pose2D
    objective: float
    generations: int


class PairObjective:
    """Eq. 4.2 for fixed point pairs, evaluated from their means in O(1) per candidate."""

    def __init__(self, p: NDArray[np.float64], q: NDArray[np.float64]) -> None:
        p, q = np.asarray(p, dtype=np.float64), np.asarray(q, dtype=np.float64)
        if p.shape != q.shape or p.ndim != 2 or p.shape[1] != 2 or len(p) == 0:
            raise ValueError(f"p and q must both have shape (N>=1, 2), got {p.shape}, {q.shape}")
        # mean |p|^2, mean |q|^2, mean p, mean q, mean p.q, mean p x q
        self.stats = np.array([
            np.mean(np.sum(p * p, axis=1)), np.mean(np.sum(q * q, axis=1)),
            *p.mean(axis=0), *q.mean(axis=0),
            np.mean(p[:, 0] * q[:, 0] + p[:, 1] * q[:, 1]),
            np.mean(p[:, 0] * q[:, 1] - p[:, 1] * q[:, 0]),
        ])

    def __call__(self, genes: NDArray[np.float64]) -> NDArray[np.float64]:
        """E for (P, 3) rows of ``dtheta, tx, ty``."""
        return _population_objective(self.stats, np.ascontiguousarray(genes, dtype=np.float64))


@numba.njit(cache=True)
def _objective(stats: NDArray[np.float64], theta: float, tx: float, ty: float) -> float:
    """Eq. 4.2 from the means in ``stats``: |q|^2 + |p|^2 + |T|^2 - 2 q.Rp - 2 q.T + 2 Rp.T."""
    pp, qq, px, py, qx, qy, dot, cross = stats
    c, s = math.cos(theta), math.sin(theta)
    return (qq + pp + tx * tx + ty * ty - 2.0 * (c * dot + s * cross)
            - 2.0 * (qx * tx + qy * ty) + 2.0 * ((c * px - s * py) * tx + (s * px + c * py) * ty))


@numba.njit(cache=True)
def _population_objective(stats: NDArray[np.float64], genes: NDArray[np.float64]
                          ) -> NDArray[np.float64]:
    out = np.empty(genes.shape[0])
    for i in range(genes.shape[0]):
        out[i] = _objective(stats, genes[i, 0], genes[i, 1], genes[i, 2])
    return out


# Hand-written kernel: the numpy version of one generation is ~15 array operations on
# (population, 3) arrays, ~100 us per generation in profiling (3 ms per update); here a
# generation costs ~1 us. The random numbers come in from the caller's Generator.
@numba.njit(cache=True)
def _evolve(stats: NDArray[np.float64], genes: NDArray[np.float64], fitness: NDArray[np.float64],
            uniform: NDArray[np.float64], normal: NDArray[np.float64], elite: int,
            crossover_rate: float, mutation_rate: float, scale: NDArray[np.float64],
            shrink: float, best: NDArray[np.float64], done: int, tolerance: float,
            stall: int) -> tuple[int, bool]:
    """Run up to ``len(uniform)`` generations in place; ``best`` holds the best objective of
    each generation so far (``done`` of them filled). Returns the generations filled and
    whether the stall rule stopped the run."""
    n = genes.shape[0]
    children = np.empty_like(genes)
    for g in range(uniform.shape[0]):
        order = np.argsort(fitness)
        for e in range(elite):
            children[e] = genes[order[e]]
        for i in range(elite, n):
            u = uniform[g, i]
            a = int(u[0] * n)
            b = int(u[1] * n)
            mother = a if fitness[a] <= fitness[b] else b  # binary tournaments
            a = int(u[2] * n)
            b = int(u[3] * n)
            father = a if fitness[a] <= fitness[b] else b
            for k in range(3):
                if u[4] < crossover_rate:  # blend crossover, one weight per gene
                    w = u[5 + k]
                    children[i, k] = w * genes[mother, k] + (1.0 - w) * genes[father, k]
                else:
                    children[i, k] = genes[mother, k]
                if u[8] < mutation_rate:  # Gaussian mutation
                    children[i, k] += normal[g, i, k] * scale[k]
        for k in range(3):
            scale[k] *= shrink
        genes[:, :] = children
        low = math.inf
        for i in range(n):
            fitness[i] = _objective(stats, genes[i, 0], genes[i, 1], genes[i, 2])
            low = min(low, fitness[i])
        best[done] = low
        done += 1
        if done > stall and best[done - 1 - stall] - best[done - 1] < tolerance:
            return done, True
    return done, False


def minimize_ga(objective: PairObjective, prior: Pose2D, rng: np.random.Generator,
                params: GAParams = GAParams()) -> GAResult:
    """Run the GA from a population around ``prior``; the random numbers are drawn from
    ``rng`` one block of ``stall_generations`` generations at a time."""
    n = params.population
    spread = np.array([params.init_spread[0], params.init_spread[1], params.init_spread[1]])
    centre = np.array([prior.theta, prior.x, prior.y])
    genes = centre + rng.uniform(-1.0, 1.0, (n, 3)) * spread
    genes[0] = centre
    fitness = objective(genes)
    scale = params.mutation_scale * spread
    best = np.empty(params.max_generations + 1)
    best[0] = fitness.min()
    done = 1
    while done <= params.max_generations:
        block = min(params.stall_generations, params.max_generations + 1 - done)
        uniform = rng.random((block, n, 9))
        normal = rng.standard_normal((block, n, 3))
        done, stopped = _evolve(objective.stats, genes, fitness, uniform, normal, params.elite,
                                params.crossover_rate, params.mutation_rate, scale,
                                params.shrink, best, done, params.tolerance,
                                params.stall_generations)
        if stopped:
            break
    i = int(np.argmin(fitness))
    return GAResult(Pose2D(genes[i, 1], genes[i, 2], genes[i, 0]), float(fitness[i]), done - 1)


def objective_value(p: NDArray[np.float64], q: NDArray[np.float64], motion: Pose2D) -> float:
    """Eq. 4.2 computed directly, for checks."""
    return float(np.mean(np.sum((q - motion.transform_points(p)) ** 2, axis=1)))

