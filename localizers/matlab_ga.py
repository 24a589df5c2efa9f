"""The genetic algorithm with Matlab ``ga``'s default settings (thesis 4.5: "Genetic Algorithm
is implemented using the Matlab's Optimization Toolbox and 'ga' function is used").

For a problem of ``nvars = 3`` variables (``dtheta, tx, ty``) without constraints, the
defaults of ``ga`` (Global Optimization Toolbox, as documented for R2015) are: population
50 (for ``nvars <= 5``), ``EliteCount`` ``ceil(0.05 * 50) = 3``, ``CrossoverFraction``
0.8, ``MaxGenerations`` ``100 * nvars = 300``, ``MaxStallGenerations`` 50,
``FunctionTolerance`` 1e-6; creation ``gacreationuniform`` over ``InitialPopulationRange``,
fitness scaling ``fitscalingrank``, selection ``selectionstochunif`` (stochastic uniform;
tournament of size 4 is only the default of integer and multi-objective problems),
crossover ``crossoverscattered``. The search box of `MatlabGAParams` (the thesis gives no
range) is passed as bounds, so the population is created uniformly inside it and there is
no prior: the population does not know the odometry. For a bounded problem Matlab's
default mutation is ``mutationadaptfeasible``: mutants step from their parent in a random
direction, by a random share of an adaptive step size (relative to the box) that starts
at 1, grows (x2, at most 1) after a generation that improved the best value and shrinks
(x0.5) after one that did not, a step leaving the box being halved until it stays in
(Matlab's adapts on the population's spread and draws from the bounds' generating set;
this is that idea, not its code). ``ga_mutation="gaussian"`` gives the unbounded default,
``mutationgaussian`` (scale 1, shrink 1: the spread falls linearly to zero), which on eq.
4.2 stalls three orders of magnitude above the optimum. Stopping: after more than ``MaxStallGenerations`` generations, when
the weighted average change of the best value over the last ``MaxStallGenerations``
(weights ``0.5^k``, the newest change weighing most, each change relative to
``1 + |best|``) is at most ``FunctionTolerance``; or after ``MaxGenerations``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from corridor_env.config import require_in, require_positive, require_range
from corridor_env.geometry import Pose2D
from localizers.genetic import GAResult, PairObjective, _objective

__all__ = ["MatlabGAParams", "minimize_matlab_ga"]


@dataclass(frozen=True)
class MatlabGAParams:
    """Matlab ``ga`` settings (defaults: Matlab's for 3 variables, see the module
    docstring). ``search_box`` ``(theta [rad], translation [m])``: the half-widths of the
    initial range around zero motion: ``dtheta`` in [-0.5, 0.5] rad (29 deg) and ``tx, ty``
    in [-1, 1] m, more than a robot moves between two scans of the LMS 200 at walking
    speed. ``ga_unit`` [m]: the length unit the objective is read in for the stopping rule
    (``FunctionTolerance`` is relative to ``1 + |E|``): the thesis worked in centimetres,
    so E is in cm^2 there."""

    ga_population: int = 50
    ga_elite_count: int = 3
    ga_crossover_fraction: float = 0.8
    ga_max_generations: int = 300
    ga_max_stall_generations: int = 50
    ga_function_tolerance: float = 1e-6
    search_box: tuple[float, float] = (0.5, 1.0)
    ga_unit: float = 0.01
    ga_mutation: str = "adaptfeasible"

    def __post_init__(self) -> None:
        require_range(self, "ga_population", 4, 100_000)
        require_range(self, "ga_elite_count", 0, self.ga_population - 1)
        require_range(self, "ga_crossover_fraction", 0.0, 1.0)
        require_range(self, "ga_max_generations", 1, 100_000)
        require_range(self, "ga_max_stall_generations", 1, 100_000)
        require_positive(self, "ga_function_tolerance", "ga_unit")
        require_in(self, "ga_mutation", ("adaptfeasible", "gaussian"))
        box = tuple(self.search_box)
        if len(box) != 2 or not all(isinstance(v, int | float) and v > 0 for v in box):
            raise ValueError(f"MatlabGAParams.search_box must be (theta [rad] > 0, "
                             f"translation [m] > 0), got {self.search_box!r}")
        object.__setattr__(self, "search_box", (float(box[0]), float(box[1])))


# Hand-written kernel: a Python loop over 300 generations of 50 individuals costs ~20 ms;
# here the whole run is one compiled call fed with pre-drawn random numbers.
@numba.njit(cache=True)
def _run(stats: NDArray[np.float64], genes: NDArray[np.float64], width: NDArray[np.float64],
         uniform: NDArray[np.float64], normal: NDArray[np.float64], n_elite: int,
         n_xover: int, best: NDArray[np.float64], done: int, max_generations: int,
         stall: int, tolerance: float, unit_scale: float, adaptive: bool,
         step_size: NDArray[np.float64]) -> tuple[int, bool]:
    """Run ``len(uniform)`` generations (or until the stall rule stops) in place; ``best``
    holds the best value of each generation (``done`` filled). Returns (done, stopped)."""
    n, nvars = genes.shape
    n_mutate = n - n_elite - n_xover
    n_parents = 2 * n_xover + n_mutate
    fitness = np.empty(n)
    for i in range(n):
        fitness[i] = _objective(stats, genes[i, 0], genes[i, 1], genes[i, 2])
    children = np.empty_like(genes)
    expectation = np.empty(n)
    parents = np.empty(n_parents, dtype=np.int64)
    for g in range(uniform.shape[0]):
        generation = done  # generations completed before this one
        order = np.argsort(fitness)
        # fitscalingrank: expectation proportional to 1/sqrt(rank), summing to n_parents
        total = 0.0
        for r in range(n):
            expectation[order[r]] = 1.0 / math.sqrt(r + 1.0)
            total += 1.0 / math.sqrt(r + 1.0)
        # selectionstochunif: equal steps along the line of cumulative expectations
        step = 1.0 / n_parents
        position = uniform[g, 0] * step
        k, cumulative = 0, expectation[0] / total
        for i in range(n_parents):
            while cumulative < position and k < n - 1:
                k += 1
                cumulative += expectation[k] / total
            parents[i] = k
            position += step
        shuffle = np.argsort(uniform[g, 1:1 + n_parents])  # parents in random order
        parents = parents[shuffle]
        for e in range(n_elite):
            children[e] = genes[order[e]]
        offset = 1 + n_parents
        for c in range(n_xover):  # crossoverscattered
            a, b = parents[2 * c], parents[2 * c + 1]
            for v in range(nvars):
                pick = uniform[g, offset + c * nvars + v] < 0.5
                children[n_elite + c, v] = genes[a, v] if pick else genes[b, v]
        if adaptive:  # mutationadaptfeasible for a box: see minimize_matlab_ga
            if generation >= 2:
                improved = best[done - 1] < best[done - 2]
                step_size[0] = min(1.0, 2.0 * step_size[0]) if improved else max(
                    1.5e-8, 0.5 * step_size[0])
            for m in range(n_mutate):
                a = parents[2 * n_xover + m]
                for v in range(nvars):
                    children[n_elite + n_xover + m, v] = genes[a, v]
                norm = 0.0
                for v in range(nvars):
                    norm += normal[g, m, v] ** 2
                norm = math.sqrt(norm) + 1e-300
                length = step_size[0] * uniform[g, offset + n_xover * nvars + 2 * m]
                for _ in range(60):  # halve a step that leaves the box
                    inside = True
                    for v in range(nvars):
                        x = genes[a, v] + length * width[v] * normal[g, m, v] / norm
                        inside &= abs(x) <= 0.5 * width[v]
                    if inside:
                        break
                    length *= 0.5
                for v in range(nvars):
                    children[n_elite + n_xover + m, v] = (genes[a, v]
                                                          + length * width[v] * normal[g, m, v] / norm)
        else:  # mutationgaussian, scale 1 and shrink 1: the spread falls linearly to zero
            scale = 1.0 - generation / max_generations
            for m in range(n_mutate):
                a = parents[2 * n_xover + m]
                for v in range(nvars):
                    children[n_elite + n_xover + m, v] = (genes[a, v]
                                                          + scale * width[v] * normal[g, m, v])
        genes[:, :] = children
        low = math.inf
        for i in range(n):
            fitness[i] = _objective(stats, genes[i, 0], genes[i, 1], genes[i, 2])
            low = min(low, fitness[i])
        best[done] = low
        done += 1
        if done - 1 > stall:  # more than MaxStallGenerations generations run
            change, weights, w = 0.0, 0.0, 1.0
            for back in range(stall):  # the newest change first, weight 0.5^1, 0.5^2, ...
                w *= 0.5
                newer = best[done - 1 - back] * unit_scale
                older = best[done - 2 - back] * unit_scale
                change += w * abs(older - newer) / (1.0 + abs(older))
                weights += w
            if change / weights <= tolerance:
                return done, True
    return done, False


def minimize_matlab_ga(objective: PairObjective, rng: np.random.Generator,
                       params: MatlabGAParams = MatlabGAParams()) -> GAResult:
    """Minimize eq. 4.2 from a uniform random population over the search box (no prior)."""
    n = params.ga_population
    n_elite = params.ga_elite_count
    n_xover = int(round(params.ga_crossover_fraction * (n - n_elite)))
    n_mutate = n - n_elite - n_xover
    n_parents = 2 * n_xover + n_mutate
    half = np.array([params.search_box[0], params.search_box[1], params.search_box[1]])
    genes = rng.uniform(-1.0, 1.0, (n, 3)) * half
    best = np.empty(params.ga_max_generations + 1)
    best[0] = float(objective(genes).min())
    done = 1
    width = 2.0 * half
    stall = params.ga_max_stall_generations
    step_size = np.ones(1)
    while done <= params.ga_max_generations:
        block = min(stall + 1, params.ga_max_generations + 1 - done)
        uniform = rng.random((block, 1 + n_parents + 3 * n_xover + 2 * n_mutate))
        normal = rng.standard_normal((block, max(n_mutate, 1), 3))
        done, stopped = _run(objective.stats, genes, width, uniform, normal, n_elite, n_xover,
                             best, done, params.ga_max_generations, stall,
                             params.ga_function_tolerance, 1.0 / params.ga_unit ** 2,
                             params.ga_mutation == "adaptfeasible", step_size)
        if stopped:
            break
    fitness = objective(genes)
    i = int(np.argmin(fitness))
    return GAResult(Pose2D(genes[i, 1], genes[i, 2], genes[i, 0]), float(fitness[i]), done - 1)
