"""A 2D pose graph: nodes (x, y, theta), relative-pose edges, robust Gauss-Newton.

Edge ``(a, b, z, w)`` says pose ``b`` seen from pose ``a`` is ``z`` (``x_a^-1 ⊕ x_b``),
with information ``diag(w)``. `optimize` minimizes the sum of squared Mahalanobis errors
with the first node held fixed, solving the sparse normal equations with a sparse LDL^T
factorization (``qdldl``, fill-reducing AMD ordering: a few ms for a thousand nodes,
where SuperLU's general LU takes tens); `gauss_newton_step` is one iteration of it, for callers
that spread the work over time, and `LDLSolver` keeps the ordering and symbolic
factorization from one iteration to the next while the edge set is the same (then only
the numeric factorization is redone: about 0.8 ms instead of 2 ms for 840 nodes). Loop-closure edges can be made robust with Dynamic
Covariance Scaling (Agarwal et al. 2013, "Robust Map Optimization using Dynamic Covariance
Scaling"): an edge with squared error ``chi2`` has its information scaled by ``s^2``,
``s = min(1, 2 phi / (phi + chi2))``, so a loop the rest of the graph contradicts
loses its pull, while agreeing loops keep their full weight (the closed form of
switchable constraints with switch prior ``phi``). Vectorized over the edges with numpy.
"""

from __future__ import annotations

import math

import numpy as np
import qdldl
from numba import njit
from scipy.sparse import csc_matrix

from corridor_env.geometry import wrap_angle

__all__ = ["LDLSolver", "dcs_scale", "edge_chi2", "edge_errors", "gauss_newton_step",
           "optimize"]


def edge_errors(x: np.ndarray, a: np.ndarray, b: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Errors (E, 3) of the edges: ``z^-1 ⊕ (x_a^-1 ⊕ x_b)``."""
    ca, sa = np.cos(x[a, 2]), np.sin(x[a, 2])
    cz, sz = np.cos(z[:, 2]), np.sin(z[:, 2])
    dx, dy = x[b, 0] - x[a, 0], x[b, 1] - x[a, 1]
    lx, ly = ca * dx + sa * dy - z[:, 0], -sa * dx + ca * dy - z[:, 1]
    return np.column_stack([cz * lx + sz * ly, -sz * lx + cz * ly,
                            wrap_angle(x[b, 2] - x[a, 2] - z[:, 2])])


def edge_chi2(x: np.ndarray, a: np.ndarray, b: np.ndarray, z: np.ndarray,
              w: np.ndarray) -> np.ndarray:
    """Squared Mahalanobis errors (E,) of the edges."""
    e = edge_errors(x, a, b, z)
    return np.einsum("ij,ij->i", e * w, e)


def dcs_scale(chi2: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """DCS factors ``s`` (E,) in (0, 1] for squared errors ``chi2``; edges with ``phi``
    <= 0 are not robustified (s = 1)."""
    safe = np.where(phi > 0, phi, 1.0)
    return np.where(phi > 0, np.minimum(1.0, 2.0 * safe / (safe + chi2)), 1.0)


@njit(cache=True)
def _normal_equations(x: np.ndarray, a: np.ndarray, b: np.ndarray, z: np.ndarray,
                      w: np.ndarray, weight: np.ndarray,
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Upper-triangle triplets (rows, cols, values) of ``J^T W J`` and the gradient
    ``J^T W e`` over the free coordinates (node 0 held fixed: coordinate k of node i is
    unknown ``3 (i - 1) + k``)."""
    n_e = a.size
    rows = np.empty(n_e * 27, dtype=np.int64)
    cols = np.empty(n_e * 27, dtype=np.int64)
    vals = np.zeros(n_e * 27)
    g = np.zeros(3 * (x.shape[0] - 1))
    ja = np.zeros((3, 3))
    jb = np.zeros((3, 3))
    e = np.zeros(3)
    m = 0
    for k in range(n_e):
        i, j = a[k], b[k]
        ca, sa = math.cos(x[i, 2]), math.sin(x[i, 2])
        cz, sz = math.cos(z[k, 2]), math.sin(z[k, 2])
        dx, dy = x[j, 0] - x[i, 0], x[j, 1] - x[i, 1]
        lx = ca * dx + sa * dy - z[k, 0]
        ly = -sa * dx + ca * dy - z[k, 1]
        e[0] = cz * lx + sz * ly
        e[1] = -sz * lx + cz * ly
        th = x[j, 2] - x[i, 2] - z[k, 2]
        e[2] = math.atan2(math.sin(th), math.cos(th))
        m00, m01 = cz * ca - sz * sa, cz * sa + sz * ca
        m10, m11 = -sz * ca - cz * sa, -sz * sa + cz * ca
        d0, d1 = -sa * dx + ca * dy, -ca * dx - sa * dy
        ja[0, 0], ja[0, 1], ja[0, 2] = -m00, -m01, cz * d0 + sz * d1
        ja[1, 0], ja[1, 1], ja[1, 2] = -m10, -m11, -sz * d0 + cz * d1
        ja[2, 2] = -1.0
        jb[0, 0], jb[0, 1] = m00, m01
        jb[1, 0], jb[1, 1] = m10, m11
        jb[2, 2] = 1.0
        for side in range(2):
            node = i if side == 0 else j
            jac = ja if side == 0 else jb
            if node == 0:
                continue
            for c in range(3):
                acc = 0.0
                for r in range(3):
                    acc += jac[r, c] * w[k, r] * weight[k] * e[r]
                g[3 * (node - 1) + c] += acc
        for p_side in range(2):
            for q_side in range(2):
                pn = i if p_side == 0 else j
                qn = i if q_side == 0 else j
                if pn == 0 or qn == 0 or pn > qn:
                    continue
                jp = ja if p_side == 0 else jb
                jq = ja if q_side == 0 else jb
                for r0 in range(3):
                    for c0 in range(3):
                        if pn == qn and c0 < r0:
                            continue
                        acc = 0.0
                        for t in range(3):
                            acc += jp[t, r0] * w[k, t] * weight[k] * jq[t, c0]
                        rows[m] = 3 * (pn - 1) + r0
                        cols[m] = 3 * (qn - 1) + c0
                        vals[m] = acc
                        m += 1
    return rows[:m], cols[:m], vals[:m], g


class LDLSolver:
    """Solves successive sparse symmetric systems (upper triangles in CSC form), reusing
    the qdldl factorization's ordering and symbolic analysis while the sparsity pattern
    is unchanged; the solution is the same as a fresh factorization's."""

    def __init__(self) -> None:
        self._solver: qdldl.Solver | None = None
        self._pattern: tuple[np.ndarray, np.ndarray] | None = None

    def solve(self, h: csc_matrix, rhs: np.ndarray) -> np.ndarray:
        """The solution of ``h x = rhs`` for the upper triangle ``h`` (n, n) of a symmetric
        positive definite matrix."""
        pattern = self._pattern
        if (self._solver is not None and pattern is not None
                and np.array_equal(pattern[0], h.indptr) and np.array_equal(pattern[1], h.indices)):
            self._solver.update(h, upper=True)
        else:
            self._solver = qdldl.Solver(h, upper=True)
            self._pattern = (h.indptr.copy(), h.indices.copy())
        return self._solver.solve(rhs)


def gauss_newton_step(x: np.ndarray, a: np.ndarray, b: np.ndarray, z: np.ndarray,
                      w: np.ndarray, dcs_phi: np.ndarray | None = None,
                      solver: LDLSolver | None = None) -> np.ndarray:
    """The Gauss-Newton step (N, 3) from poses ``x`` (N, 3) for edges ``a``, ``b`` (E,)
    with measurements ``z`` (E, 3), information diagonals ``w`` (E, 3) and DCS priors
    ``dcs_phi`` (E,) (0: a plain quadratic edge); the first node is held fixed.
    ``solver``: an `LDLSolver` kept between iterations (None: a fresh factorization)."""
    n = x.shape[0]
    weight = np.ones(a.size)
    if dcs_phi is not None:
        weight = dcs_scale(edge_chi2(x, a, b, z, w), dcs_phi) ** 2
    rows, cols, vals, g = _normal_equations(
        np.ascontiguousarray(x, dtype=np.float64), np.ascontiguousarray(a, dtype=np.int64),
        np.ascontiguousarray(b, dtype=np.int64), np.ascontiguousarray(z, dtype=np.float64),
        np.ascontiguousarray(w, dtype=np.float64), weight)
    h = csc_matrix((vals, (rows, cols)), shape=(3 * (n - 1), 3 * (n - 1)))
    h.sort_indices()
    step = np.zeros(n * 3)
    step[3:] = (solver or LDLSolver()).solve(h, -g)
    return step.reshape(n, 3)


def optimize(x0: np.ndarray, a: np.ndarray, b: np.ndarray, z: np.ndarray, w: np.ndarray,
             dcs_phi: np.ndarray | None = None, iterations: int = 10,
             tol: float = 1e-5) -> np.ndarray:
    """Optimized node poses (N, 3) from ``x0`` (see `gauss_newton_step`); stops after
    ``iterations`` or once no coordinate moves more than ``tol`` [m or rad]."""
    x = np.array(x0, dtype=np.float64)
    if x.shape[0] < 2 or a.size == 0:
        return x
    solver = LDLSolver()
    for _ in range(iterations):
        step = gauss_newton_step(x, a, b, z, w, dcs_phi, solver)
        x += step
        x[:, 2] = wrap_angle(x[:, 2])
        if np.abs(step).max() < tol:
            break
    return x
