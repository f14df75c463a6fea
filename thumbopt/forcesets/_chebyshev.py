"""Chebyshev balls of many H-polytopes as one batch of LPs on thumbopt's batched engine.

For a set ``{x : n_f . x <= h_f}`` with unit normals, the largest inscribed ball solves
``max r  s.t.  n_f . x + r <= h_f,  r >= 0`` (x free). Samples have different facet counts; the
batch is padded with rows ``0 <= 1``, which no solution can make active. Each answer is
certified by :func:`thumbopt.solvers.batched_simplex.solve_standard_lp` (HiGHS re-solves what
does not certify).
"""

from __future__ import annotations

import numpy as np


def chebyshev_balls(
    normals: np.ndarray,
    offsets: np.ndarray,
    fstart: np.ndarray,
    samples: np.ndarray,
    reach: np.ndarray,
    tol: float = 1e-9,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(centres (S, 3), radii (S,), certified (S,))`` for the listed samples.

    normals (F, 3) and offsets (F,) packed with fstart (N + 1,); samples (S,) indices; reach (N,)
    the largest vertex norm of each set (N): a ball inside the set lies inside the ball of that
    radius about the origin, so it bounds the radius (finite, so the engine starts dual feasible,
    and of the set's own size, so the certificate is relative to it).
    """
    from thumbopt.solvers.base import StandardLP
    from thumbopt.solvers.batched_simplex import solve_standard_lp

    samples = np.asarray(samples, dtype=np.int64)
    S = samples.size
    counts = fstart[samples + 1] - fstart[samples]
    m = int(counts.max())
    G = np.zeros((S, m, 4))
    h = np.ones((S, m))
    rows = np.arange(m)[None, :] < counts[:, None]
    src = (fstart[samples][:, None] + np.arange(m)[None, :])[rows]
    G[rows, :3] = normals[src]
    G[rows, 3] = 1.0
    h[rows] = np.maximum(offsets[src], 0.0)
    c = np.zeros((S, 4))
    c[:, 3] = 1.0
    lb = np.array([-np.inf, -np.inf, -np.inf, 0.0])
    ub = np.concatenate([np.full((S, 3), np.inf), np.maximum(reach[samples], 1e-300)[:, None]], axis=1)
    res = solve_standard_lp(StandardLP(c, G, h, np.broadcast_to(lb, (S, 4)), ub), tol=tol)
    ok = res.certified & (res.status == "optimal")
    centre = np.where(ok[:, None], res.x[:, :3], np.nan)
    radius = np.where(ok, res.x[:, 3], np.nan)
    return centre, radius, ok
