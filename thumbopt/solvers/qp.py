"""QP standard form and thumbopt's own KKT certificate for QPs (and LPs solved without duals).

- :class:`StandardQP`: N quadratic programs of one shape,
  ``minimize 1/2 x'Px + q.x  s.t.  G x <= h,  A x == b,  lb <= x <= ub`` (P positive semidefinite).
- :func:`qp_certificate`: primal residual, dual residual and gap of a primal point x with row
  multipliers (y >= 0 for G, free nu for A), recomputed from the original data. It is the
  Lagrangian (Wolfe) bound: the bound multipliers are the ones that make the Lagrangian
  stationary at x, ``zu - zl = -(P x + q + G'y + A'nu)``, so ``L(x; y, nu, zu, zl) = min_x' L``
  is a lower bound on the optimum whenever y, zu, zl >= 0, and the gap is ``f(x) - L``. Every
  measure is relative to the magnitudes of the data it involves. With P = 0 this is exactly
  :func:`thumbopt.solvers.base.lp_certificate` on the maximize form.
- :func:`reconstruct_multipliers`: multipliers for a primal point from a backend that returns
  none in thumbopt's row order (the CVXPY path): per sample, a bounded least-squares fit of the
  stationarity equation with a complementarity penalty (``|slack_i| * y_i``), so rows and bounds
  that are not active get no weight. Any y >= 0 it returns is a valid certificate: if x is not
  optimal, no y gives a small gap, and the certificate says so.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from thumbopt.solvers.certificate import certificate


@dataclass(frozen=True)
class StandardQP:
    """N QPs of one shape: minimize ``1/2 x'Px + q.x`` s.t. ``G x <= h``, ``A x == b``, ``lb <= x <= ub``.

    Attributes
    ----------
    P : (N, n, n) symmetric positive semidefinite (zeros for an LP).
    q : (N, n).
    G : (N, m, n), h : (N, m) inequality rows.
    A : (N, p, n), b : (N, p) equality rows.
    lb, ub : (N, n) bounds, ``-inf`` / ``+inf`` where unbounded (the pattern of finite bounds is
        the same for every sample).
    """

    P: np.ndarray
    q: np.ndarray
    G: np.ndarray
    h: np.ndarray
    A: np.ndarray
    b: np.ndarray
    lb: np.ndarray
    ub: np.ndarray

    @property
    def N(self) -> int:
        return self.q.shape[0]

    @property
    def n(self) -> int:
        return self.q.shape[1]

    @property
    def m(self) -> int:
        return self.G.shape[1]

    @property
    def p(self) -> int:
        return self.A.shape[1]

    def objective(self, x: np.ndarray) -> np.ndarray:
        """(N,) value of 1/2 x'Px + q.x."""
        return 0.5 * np.einsum("nv,nvw,nw->n", x, self.P, x) + np.einsum("nv,nv->n", self.q, x)


def qp_certificate(
    qp: StandardQP, x: np.ndarray, y: np.ndarray, nu: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Relative primal residual, dual residual and gap, each (N,), in float64.

    - primal: row violations ``max(G x - h, 0)`` and ``|A x - b|`` each over the magnitude of its
      row's terms (``|G_i| u + |h_i|``), bound violations over the magnitude of x;
    - dual: the stationarity residual left on variables without the bound it would need, over
      ``max_j (|P_j| u + |q_j| + |G_j|'y + |A_j|'|nu|)``;
    - gap: ``|f(x) - L(x; multipliers)|`` (the Wolfe dual value, see the module docstring) over
      the larger of ``|f(x)|`` and ``|L|`` (at least a fraction of what their terms reach over
      the box).

    The definitions are in :mod:`thumbopt.solvers.certificate` (shared with :func:`lp_certificate`,
    which is this with P = 0). Non-finite inputs give ``inf`` (never a false certificate).
    """
    return certificate(qp.P, qp.q, qp.G, qp.h, qp.A, qp.b, qp.lb, qp.ub, x, y, nu)


def reconstruct_multipliers(qp: StandardQP, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row multipliers ``(y, nu)``, shapes (N, m) and (N, p), that certify x as well as possible.

    Per sample, with ``g = P x + q`` and slacks ``s = h - G x`` (rows), ``ub - x``, ``x - lb``
    (finite bounds), solve the bounded least squares

        min || g + G'y + A'nu + zu - zl ||^2 + ||s * y||^2 + ||(ub - x) zu||^2 + ||(x - lb) zl||^2
        s.t. y, zu, zl >= 0

    Samples with a non-finite x get NaN multipliers.
    """
    from scipy.optimize import lsq_linear  # (only here: the study path needs no scipy.optimize)

    N, n, m, p = qp.N, qp.n, qp.m, qp.p
    Y = np.full((N, m), np.nan)
    NU = np.full((N, p), np.nan)
    for k in range(N):
        xk = x[k]
        if not np.all(np.isfinite(xk)):
            continue
        g = qp.P[k] @ xk + qp.q[k]
        fin_u = np.flatnonzero(np.isfinite(qp.ub[k]))
        fin_l = np.flatnonzero(np.isfinite(qp.lb[k]))
        Eu = np.zeros((n, fin_u.size))
        Eu[fin_u, np.arange(fin_u.size)] = 1.0
        El = np.zeros((n, fin_l.size))
        El[fin_l, np.arange(fin_l.size)] = -1.0
        stat = np.hstack([qp.G[k].T, qp.A[k].T, Eu, El])
        w = np.concatenate(
            [
                np.abs(qp.h[k] - qp.G[k] @ xk),
                np.zeros(p),
                np.abs(qp.ub[k][fin_u] - xk[fin_u]),
                np.abs(xk[fin_l] - qp.lb[k][fin_l]),
            ]
        )
        M = np.vstack([stat, np.diag(w)])
        rhs = np.concatenate([-g, np.zeros(w.size)])
        lo = np.concatenate([np.zeros(m), np.full(p, -np.inf), np.zeros(fin_u.size + fin_l.size)])
        hi = np.full(lo.size, np.inf)
        if lo.size == 0:
            Y[k], NU[k] = np.zeros(m), np.zeros(p)
            continue
        # the same fit in any units: unit columns, right-hand side of unit size (scaled back below)
        col = np.linalg.norm(M, axis=0)
        col[col == 0.0] = 1.0
        g_scale = float(np.abs(g).max()) or 1.0
        sol = lsq_linear(M / col, rhs / g_scale, bounds=(lo, hi), method="bvls", tol=1e-12, lsmr_tol=None)
        z = sol.x / col * g_scale
        Y[k] = z[:m]
        NU[k] = z[m : m + p]
    return Y, NU
