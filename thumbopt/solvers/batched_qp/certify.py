"""Certificates of the engine's answers, recomputed from the original data (float64).

- optimal: :func:`thumbopt.solvers.qp.qp_certificate` (primal residual, dual residual and gap
  of x, y, nu, each at most ``tol``);
- infeasible: row weights ``w`` on ``[G; A]`` (``w_G >= 0``, ``w_A`` free) checked by
  :func:`thumbopt.solvers.batched_simplex.farkas_margin` on the rows ``[G; A; -A]`` with the
  box ``lb <= x <= ub`` (margin above ``tol``, residual at most ``tol``): :func:`farkas_rows`.

Both functions only call the project's certificates (the engine certifies each chunk of QPs
right after the kernel solved it; :func:`qp_certificate` is a compiled loop over the QPs, so a
chunk needs one call, without the cache-sized blocks the numpy certificate wanted).
"""

from __future__ import annotations

import numpy as np

from thumbopt.solvers.base import StandardLP
from thumbopt.solvers.batched_simplex import farkas_margin
from thumbopt.solvers.qp import StandardQP


def take(qp: StandardQP, index) -> StandardQP:
    """The sub-batch ``index`` (index array, boolean mask or slice) of ``qp``."""
    return StandardQP(
        qp.P[index], qp.q[index], qp.G[index], qp.h[index], qp.A[index], qp.b[index], qp.lb[index], qp.ub[index]
    )


def farkas_rows(qp: StandardQP, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Farkas margin and residual, each (N,), of row weights ``w`` (N, m + p) on ``[G; A]``.

    Infeasibility of ``G x <= h, A x == b, lb <= x <= ub`` is proven to relative tolerance tol
    where ``margin > tol`` and ``residual <= tol`` (see :func:`farkas_margin`); P and q play no
    part. Non-finite weights give margin ``-inf``.
    """
    m, p = qp.m, qp.p
    w = np.asarray(w, dtype=float)
    wa = w[:, m : m + p]
    lp = StandardLP(
        c=np.zeros_like(qp.q),
        G=np.concatenate([qp.G, qp.A, -qp.A], axis=1),
        h=np.concatenate([qp.h, qp.b, -qp.b], axis=1),
        lb=qp.lb,
        ub=qp.ub,
    )
    return farkas_margin(lp, np.concatenate([w[:, :m], np.maximum(wa, 0.0), np.maximum(-wa, 0.0)], axis=1))
