"""The genetic algorithm of thesis 4.5, minimizing eq. 4.2 over matched point pairs.

``E(dtheta, tx, ty) = (1/N) sum_i || q_i - (R(dtheta) p_i + T) ||^2``. The sum expands into
six means of the points, so one evaluation costs O(1) whatever N is; a population is
evaluated at once, vectorized. The steps (4.5.1): a random initial population around the
prior; tournament selection of parents; blend crossover; Gaussian mutation whose scale
shrinks each generation; the best ``elite`` individuals pass unchanged; it stops when the
best objective improved by less than ``tolerance`` over ``stall_generations`` generations,
or after ``max_generations``. Every draw comes from the caller's Generator.
"""

from __future__ import annotations

from dataclasses import dataclass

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
    max_generations: int = 60
    elite: int = 2
    crossover_rate: float = 0.8
    mutation_rate: float = 0.5
    init_spread: tuple[float, float] = (0.05, 0.10)
    mutation_scale: float = 0.3
    shrink: float = 0.88
    tolerance: float = 1e-9
    stall_generations: int = 6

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
        self.pp = float(np.mean(np.sum(p * p, axis=1)))
        self.qq = float(np.mean(np.sum(q * q, axis=1)))
        self.p_mean, self.q_mean = p.mean(axis=0), q.mean(axis=0)
        self.dot = float(np.mean(p[:, 0] * q[:, 0] + p[:, 1] * q[:, 1]))
        self.cross = float(np.mean(p[:, 0] * q[:, 1] - p[:, 1] * q[:, 0]))

    def __call__(self, genes: NDArray[np.float64]) -> NDArray[np.float64]:
        """E for (P, 3) rows of ``dtheta, tx, ty``."""
        c, s = np.cos(genes[:, 0]), np.sin(genes[:, 0])
        tx, ty = genes[:, 1], genes[:, 2]
        px, py = self.p_mean
        qx, qy = self.q_mean
        rpx, rpy = c * px - s * py, s * px + c * py  # R mean(p)
        return (self.qq + self.pp + tx * tx + ty * ty
                - 2.0 * (c * self.dot + s * self.cross)
                - 2.0 * (qx * tx + qy * ty) + 2.0 * (rpx * tx + rpy * ty))


def minimize_ga(objective: PairObjective, prior: Pose2D, rng: np.random.Generator,
                params: GAParams = GAParams()) -> GAResult:
    """Run the GA from a population around ``prior``."""
    n = params.population
    spread = np.array([params.init_spread[0], params.init_spread[1], params.init_spread[1]])
    centre = np.array([prior.theta, prior.x, prior.y])
    genes = centre + rng.uniform(-1.0, 1.0, (n, 3)) * spread
    genes[0] = centre
    fitness = objective(genes)
    scale = params.mutation_scale * spread
    best_history = [float(fitness.min())]
    generation = 0
    rows = np.arange(n)
    for generation in range(1, params.max_generations + 1):  # noqa: B007
        order = np.argsort(fitness, kind="stable")
        elite = genes[order[: params.elite]]
        # selection: binary tournaments, two parents per child
        contenders = rng.integers(0, n, size=(n, 2, 2))
        winners = np.where(fitness[contenders[..., 0]] <= fitness[contenders[..., 1]],
                           contenders[..., 0], contenders[..., 1])
        mother, father = genes[winners[:, 0]], genes[winners[:, 1]]
        # crossover: per-gene blend of the parents
        alpha = rng.random((n, 3))
        crossed = rng.random(n) < params.crossover_rate
        children = np.where(crossed[:, None], alpha * mother + (1.0 - alpha) * father, mother)
        # mutation: Gaussian, shrinking with the generations
        mutated = rng.random(n) < params.mutation_rate
        children = children + mutated[:, None] * rng.normal(0.0, 1.0, (n, 3)) * scale
        scale = scale * params.shrink
        children[rows[: params.elite]] = elite
        genes, fitness = children, objective(children)
        best_history.append(float(fitness.min()))
        if (generation >= params.stall_generations
                and best_history[-params.stall_generations - 1] - best_history[-1]
                < params.tolerance):
            break
    best = genes[int(np.argmin(fitness))]
    return GAResult(Pose2D(best[1], best[2], best[0]), float(fitness.min()), generation)


def objective_value(p: NDArray[np.float64], q: NDArray[np.float64], motion: Pose2D) -> float:
    """Eq. 4.2 computed directly, for checks."""
    return float(np.mean(np.sum((q - motion.transform_points(p)) ** 2, axis=1)))

