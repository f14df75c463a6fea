"""The numpy certificate thumbopt used before it was compiled, kept as a reference for the tests only
(tests/test_certificate_compiled.py): the compiled loop in thumbopt.solvers.certificate must give the
same numbers.

thumbopt's own optimality certificate, relative to the magnitudes of the data involved.

One construction serves LPs and QPs (an LP is a QP with P = 0): for

    minimize 1/2 x'Px + q.x   s.t.   G x <= h,   A x == b,   lb <= x <= ub

and a candidate ``x`` with row multipliers ``y`` (G rows) and ``nu`` (A rows), thumbopt uses
``y+ = max(y, 0)`` (any nonnegative y is a valid dual; a negative entry is dropped, and what it
was needed for shows up below), takes the best bound multipliers for those row multipliers
(``zu - zl = -(P x + q + G'y+ + A'nu)``, each part on its own side) and measures three things,
each divided by the magnitude of the terms it is made of, so that the numbers do not change when
the objective, a row or the whole data set is multiplied by a positive constant (new units).
The floors below only matter for optima of a few 1e-4 of the box or less:

- **primal residual**: the worst of ``max(G_i x - h_i, 0) / (|G_i| u + |h_i|)`` over rows,
  ``|A_i x - b_i| / (|A_i| u + |b_i|)`` over equality rows and the bound violations divided by
  ``max_j max(|x_j|, box_j)``;
- **dual residual**: the bound multipliers needed on an infinite bound (dual infeasibility),
  divided by ``max_j (|P_j| u + |q_j| + |G_j|'y+ + |A_j|'|nu|)``;
- **gap**: ``|f(x) - D|`` between the objective and the Lagrangian (Wolfe) dual value
  ``D = -1/2 x'Px - h.y+ - b.nu - ub.zu + lb.zl`` (finite bounds), divided by
  ``max(|f(x)|, |D|)``, but at least ``MAGNITUDE_FLOOR`` times the magnitude the terms of f and
  D can have over the box (``ub'|P|ub + |q|.ub + |h|.y+ + |b|.|nu| + |ub|.zu + |lb|.zl`` with
  ``ub_j = max(|x_j|, box_j)``): a gap of eps is a relative error of at most eps in the objective.

Here ``box_j`` is the largest finite bound of x_j in absolute value (1 for an activation in
[0, 1]); for a variable without one (an epigraph variable) it is the magnitude its rows give it
from the bounded variables (``(|h_i| + |G_i| box) / |G_ij|``, largest over its rows: 1 for
``t >= a_i``). ``u_j = max(|x_j|, MAGNITUDE_FLOOR * box_j)`` is the magnitude of x_j: its value,
but at least 1e-4 of its box, so that a point that is zero up to round-off (a task whose optimum
is zero: a direction in which the thumb pushes no force) is not judged against its own round-off.
The floors are themselves relative (to the box); there is no absolute ``1 +`` anywhere (only
entries below float64's underflow scale, about 1e-154, count as 0). Each ratio is at most about
1 (a numerator never exceeds its denominator by more than a factor 2), and is 0 where numerator
and denominator are both 0.

Weak duality makes the gap a proof: with y+, zu, zl >= 0 and the Lagrangian stationary on every
variable (dual residual 0), ``D`` is a lower bound on the optimum, so ``f(x) - D`` bounds how far
``f(x)`` is from it. Non-finite inputs give ``inf`` (never a false certificate).
"""

from __future__ import annotations

import numpy as np

#: Fraction of a variable's box below which its value counts as that fraction (see above).
MAGNITUDE_FLOOR = 1e-4
#: float64's unit roundoff: the gap leaves out the rounding error bound of computing f and D.
UNIT_ROUNDOFF = float(np.finfo(float).eps) / 2
#: Entries of x, y, nu smaller than this in absolute value are taken as 0: below it the product of
#: two numbers underflows in float64, so no relative statement can be made about them (about
#: 1.5e-154; data in any physical units are far above it).
UNDERFLOW = float(np.sqrt(np.finfo(float).tiny))


def _flush(a) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    return np.where(np.abs(a) < UNDERFLOW, 0.0, a)


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """num / den, with 0 where both are 0 (and inf where only den is 0)."""
    out = np.zeros(np.broadcast(num, den).shape)
    pos = den > 0
    np.divide(num, den, out=out, where=pos)
    out[~pos & (num > 0)] = np.inf
    return out


def _implied_scale(box, absG, h, absA, b) -> np.ndarray:
    """``box`` (N, n) with the zero entries (variables without a finite nonzero bound, such as
    epigraph variables) replaced by the magnitude their rows give them: the largest
    ``(|h_i| + |G_i| box) / |G_ij|`` over the rows i that involve x_j (one step of bound
    propagation from the bounded variables)."""
    free = box == 0.0
    if not free.any():
        return box
    rows = [(absG, np.abs(h))] + ([(absA, np.abs(b))] if absA is not None else [])
    implied = np.zeros_like(box)
    for M, rhs in rows:
        R = np.einsum("kmn,kn->km", M, box) + rhs  # (N, m): the row's magnitude from bounded variables
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(M > 0, R[:, :, None] / M, 0.0)
        implied = np.maximum(implied, ratio.max(axis=1, initial=0.0))
    return np.where(free, implied, box)


def certificate(P, q, G, h, A, b, lb, ub, x, y, nu) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(primal, dual, gap)``, each (N,), of the QP (``P`` None: an LP) at x, y, nu.

    Shapes: P (N, n, n) or None, q (N, n), G (N, m, n), h (N, m), A (N, p, n) or None, b (N, p),
    lb/ub (N, n), x (N, n), y (N, m), nu (N, p).
    """
    x, y = _flush(x), _flush(y)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        fin_lb, fin_ub = np.isfinite(lb), np.isfinite(ub)
        lbf, ubf = np.where(fin_lb, lb, 0.0), np.where(fin_ub, ub, 0.0)
        box = np.maximum(np.abs(lbf), np.abs(ubf))
        absG = np.abs(G)
        absA = np.abs(A) if A is not None and A.shape[1] else None
        box = _implied_scale(box, absG, h, absA, b)
        ax = np.abs(x)
        u = np.maximum(ax, MAGNITUDE_FLOOR * box)

        # primal: rows, equality rows, bounds
        Gx = np.einsum("kmn,kn->km", G, x)
        primal = _ratio(np.maximum(Gx - h, 0.0), np.einsum("kmn,kn->km", absG, u) + np.abs(h)).max(axis=1, initial=0.0)
        bound_viol = np.maximum(np.maximum(lb - x, 0.0), np.maximum(x - ub, 0.0)).max(axis=1, initial=0.0)
        x_scale = np.maximum(ax.max(axis=1, initial=0.0), box.max(axis=1, initial=0.0))
        primal = np.maximum(primal, _ratio(bound_viol, x_scale))

        # dual: stationarity with y+ and the best bound multipliers
        yp = np.maximum(y, 0.0)
        grad = q.copy() if P is None else q + np.einsum("kvw,kw->kv", P, x)
        grad_scale = np.abs(q) if P is None else np.abs(q) + np.einsum("kvw,kw->kv", np.abs(P), u)
        r = -(grad + np.einsum("kmn,km->kn", G, yp))
        mult_scale = np.einsum("kmn,km->kn", absG, yp)
        if A is not None and A.shape[1]:
            nu = _flush(nu)
            Ax = np.einsum("kpn,kn->kp", A, x)
            eq = _ratio(np.abs(Ax - b), np.einsum("kpn,kn->kp", absA, u) + np.abs(b)).max(axis=1, initial=0.0)
            primal = np.maximum(primal, eq)
            r = r - np.einsum("kpn,kp->kn", A, nu)
            mult_scale = mult_scale + np.einsum("kpn,kp->kn", absA, np.abs(nu))
            b_nu, b_nu_mag = np.einsum("kp,kp->k", b, nu), np.einsum("kp,kp->k", np.abs(b), np.abs(nu))
            nu_ok = np.isfinite(nu).all(axis=1)
        else:
            b_nu = b_nu_mag = 0.0
            nu_ok = True
        zu, zl = np.maximum(r, 0.0), np.maximum(-r, 0.0)
        dual_inf = np.maximum(np.where(fin_ub, 0.0, zu), np.where(fin_lb, 0.0, zl)).max(axis=1, initial=0.0)
        dual = _ratio(dual_inf, (grad_scale + mult_scale).max(axis=1, initial=0.0))

        # gap: objective against the Lagrangian dual value, relative to the larger of the two, at
        # least a fraction of the magnitude the objective's terms can have over the box
        zu, zl = np.where(fin_ub, zu, 0.0), np.where(fin_lb, zl, 0.0)
        ubox = np.maximum(ax, box)
        f = np.einsum("kn,kn->k", q, x)
        T = np.einsum("kn,kn->k", np.abs(q), ubox)
        if P is not None:
            quad = np.einsum("kv,kvw,kw->k", x, P, x)
            f = f + 0.5 * quad
            T = T + np.einsum("kv,kvw,kw->k", ubox, np.abs(P), ubox)
        else:
            quad = 0.0
        D = (
            -0.5 * quad
            - np.einsum("km,km->k", h, yp)
            - b_nu
            - np.einsum("kn,kn->k", ubf, zu)
            + np.einsum("kn,kn->k", lbf, zl)
        )
        T = (
            T
            + np.einsum("km,km->k", np.abs(h), yp)
            + b_nu_mag
            + np.einsum("kn,kn->k", np.abs(ubf), zu)
            + np.einsum("kn,kn->k", np.abs(lbf), zl)
        )
        Rb = np.einsum("kn,kn->k", np.abs(ubf) + np.abs(lbf), grad_scale + mult_scale)
        n_terms = q.shape[1] + G.shape[1] + (A.shape[1] if A is not None else 0) + 4
        err = 2.0 * n_terms * UNIT_ROUNDOFF * (T + Rb)
        gap = _ratio(
            np.maximum(np.abs(f - D) - err, 0.0), np.maximum(np.maximum(np.abs(f), np.abs(D)), MAGNITUDE_FLOOR * T)
        )
    bad = ~(np.isfinite(x).all(axis=1) & np.isfinite(y).all(axis=1) & nu_ok)
    for arr in (primal, dual, gap):
        arr[bad | ~np.isfinite(arr)] = np.inf
    return primal, dual, gap
