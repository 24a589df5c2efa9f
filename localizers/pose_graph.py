"""A 2D pose graph: nodes (x, y, theta), relative-pose edges, robust Gauss-Newton.

Edge ``(a, b, z, w)`` says pose ``b`` seen from pose ``a`` is ``z`` (``x_a^-1 ⊕ x_b``),
with information ``diag(w)``. `optimize` minimizes the sum of Cauchy-robustified squared
Mahalanobis errors with the first node held fixed, solving the sparse normal equations
with ``scipy.sparse.linalg.spsolve``. Vectorized over the edges with numpy.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.linalg import spsolve

from corridor_env.geometry import wrap_angle

__all__ = ["edge_errors", "optimize"]


def edge_errors(x: np.ndarray, a: np.ndarray, b: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Errors (E, 3) of the edges: ``z^-1 ⊕ (x_a^-1 ⊕ x_b)``."""
    ca, sa = np.cos(x[a, 2]), np.sin(x[a, 2])
    cz, sz = np.cos(z[:, 2]), np.sin(z[:, 2])
    dx, dy = x[b, 0] - x[a, 0], x[b, 1] - x[a, 1]
    lx, ly = ca * dx + sa * dy - z[:, 0], -sa * dx + ca * dy - z[:, 1]
    return np.column_stack([cz * lx + sz * ly, -sz * lx + cz * ly,
                            wrap_angle(x[b, 2] - x[a, 2] - z[:, 2])])


def optimize(x0: np.ndarray, a: np.ndarray, b: np.ndarray, z: np.ndarray, w: np.ndarray,
             robust_scale: np.ndarray | None = None, iterations: int = 10,
             tol: float = 1e-5) -> np.ndarray:
    """Optimized node poses (N, 3) from ``x0`` for edges ``a``, ``b`` (E,) with
    measurements ``z`` (E, 3) and information diagonals ``w`` (E, 3). Edges with a
    ``robust_scale`` (E,) > 0 get Cauchy weights on their Mahalanobis error of that scale
    (loop closures); 0 leaves an edge quadratic (odometry chain). Stops after
    ``iterations`` or once no coordinate moves more than ``tol`` [m or rad]."""
    x = np.array(x0, dtype=np.float64)
    n = x.shape[0]
    if n < 2 or a.size == 0:
        return x
    for _ in range(iterations):
        e = edge_errors(x, a, b, z)
        weight = np.ones(a.size)
        if robust_scale is not None:
            m2 = np.einsum("ij,ij->i", e * w, e)
            s = np.where(robust_scale > 0, robust_scale, 1.0)
            weight = np.where(robust_scale > 0, 1.0 / (1.0 + m2 / s**2), 1.0)
        ca, sa = np.cos(x[a, 2]), np.sin(x[a, 2])
        cz, sz = np.cos(z[:, 2]), np.sin(z[:, 2])
        dx, dy = x[b, 0] - x[a, 0], x[b, 1] - x[a, 1]
        # rows of M = Rz^T Ra^T, and d(Ra^T d)/dtheta_a
        m = np.empty((a.size, 2, 2))
        m[:, 0, 0] = cz * ca - sz * sa
        m[:, 0, 1] = cz * sa + sz * ca
        m[:, 1, 0] = -sz * ca - cz * sa
        m[:, 1, 1] = -sz * sa + cz * ca
        dra = np.column_stack([-sa * dx + ca * dy, -ca * dx - sa * dy])
        jth = np.column_stack([cz * dra[:, 0] + sz * dra[:, 1], -sz * dra[:, 0] + cz * dra[:, 1]])
        ja = np.zeros((a.size, 3, 3))
        jb = np.zeros((a.size, 3, 3))
        ja[:, :2, :2] = -m
        ja[:, :2, 2] = jth
        ja[:, 2, 2] = -1.0
        jb[:, :2, :2] = m
        jb[:, 2, 2] = 1.0
        rows = np.repeat(np.arange(a.size * 3).reshape(-1, 3, 1), 3, axis=2)
        cols_a = np.repeat((3 * a[:, None] + np.arange(3))[:, None, :], 3, axis=1)
        cols_b = np.repeat((3 * b[:, None] + np.arange(3))[:, None, :], 3, axis=1)
        jac = coo_matrix((np.concatenate([ja.ravel(), jb.ravel()]),
                          (np.concatenate([rows.ravel(), rows.ravel()]),
                           np.concatenate([cols_a.ravel(), cols_b.ravel()]))),
                         shape=(a.size * 3, n * 3)).tocsr()
        wv = (w * weight[:, None]).ravel()
        jt_w = jac.T.multiply(wv).tocsr()
        h = (jt_w @ jac).tolil()
        g = jt_w @ e.ravel()
        for k in range(3):  # hold the first node fixed
            h[k, k] += 1e12
        step = spsolve(h.tocsc(), -g).reshape(n, 3)
        x += step
        x[:, 2] = wrap_angle(x[:, 2])
        if np.abs(step).max() < tol:
            break
    return x
