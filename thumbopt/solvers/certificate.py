"""thumbopt's own optimality certificate, relative to the magnitudes of the data involved.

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
  What float64 cannot resolve is left out of the numerator: the rounding error bound of computing
  f and D, ``2 (n + m + p + 4) u`` (u = 2**-53) times the magnitudes of their terms, the bound
  multipliers' terms included (``sum_j (|ub_j| + |lb_j|) (|P_j| u + |q_j| + |G_j|'y+ +
  |A_j|'|nu|)``). It matters only where the row multipliers are large against the objective:
  a zero optimum at a vertex whose rows are nearly dependent (y of 1e5 for forces of 1e2 N, the
  reduced costs then exact only to 1e-10), which no solver's answer could otherwise certify.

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

The formulas are computed once, in :func:`_certify`, a loop over the problems compiled by numba
(each problem's sums in a fixed order, so a problem's numbers do not depend on the batch it is
in); :func:`certificate` checks and broadcasts the arrays and calls it. Every certificate of
thumbopt (:func:`thumbopt.solvers.base.lp_certificate`, :func:`thumbopt.solvers.qp.qp_certificate`)
is this function.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from thumbopt._jit import njit

#: Fraction of a variable's box below which its value counts as that fraction (see above).
MAGNITUDE_FLOOR = 1e-4
#: Entries of x, y, nu smaller than this in absolute value are taken as 0: below it the product of
#: two numbers underflows in float64, so no relative statement can be made about them (about
#: 1.5e-154; data in any physical units are far above it).
#: float64's unit roundoff (2**-53): the gap leaves out the rounding error bound of computing f and
#: D, ``2 (n + m + p + 4) u`` times the sum of the magnitudes of their terms (a standard bound for
#: sums and dot products of that length, with room to spare).
UNIT_ROUNDOFF = float(np.finfo(float).eps) / 2
UNDERFLOW = float(np.sqrt(np.finfo(float).tiny))

_OPTIONS: dict[str, Any] = dict(nogil=True, error_model="numpy")


@njit(nrt=False, inline="always", **_OPTIONS)
def _max(a, b):
    """The larger of a and b; NaN if either is NaN (as ``np.maximum``). Two selects, no branch:
    ``a > b`` is false where b is NaN, which then comes out; a NaN a is passed on by the second."""
    r = a if a > b else b
    return r if a == a else a


@njit(nrt=False, inline="always", **_OPTIONS)
def _ratio(num, den):
    """num / den where den > 0; else inf where num > 0, 0 otherwise (0 / 0 is 0)."""
    if den > 0.0:
        return num / den
    if num > 0.0:
        return math.inf
    return 0.0


@njit(nrt=False, inline="always", **_OPTIONS)
def _flushed(v):
    return 0.0 if abs(v) < UNDERFLOW else v


@njit(**_OPTIONS)
def _certify(has_P, P, q, G, h, A, b, lb, ub, x, y, nu, primal, dual, gap):
    """The certificate of each problem k of the batch into ``primal[k]``, ``dual[k]``, ``gap[k]``.

    Shapes as :func:`certificate` (C-contiguous float64), A (N, p, n) with p = 0 for no equality
    rows, P unused unless ``has_P``.
    """
    N, n = q.shape
    m = G.shape[1]
    p = A.shape[1]
    floor = MAGNITUDE_FLOOR
    xf = np.empty(n)
    ax = np.empty(n)
    u = np.empty(n)
    box = np.empty(n)
    lbf = np.empty(n)
    ubf = np.empty(n)
    finl = np.empty(n, dtype=np.bool_)
    finu = np.empty(n, dtype=np.bool_)
    grad = np.empty(n)
    gscale = np.empty(n)
    mscale = np.empty(n)
    rowmag = np.empty(max(m, p))
    yp = np.empty(m)
    colv = np.empty(n)
    colm = np.empty(n)
    nuf = np.empty(p)
    for k in range(N):
        ok = True
        any_free = False
        for j in range(n):
            v = _flushed(x[k, j])
            xf[j] = v
            ax[j] = abs(v)
            ok = ok and math.isfinite(v)
            lo, hi = lb[k, j], ub[k, j]
            finl[j] = math.isfinite(lo)
            finu[j] = math.isfinite(hi)
            lbf[j] = lo if finl[j] else 0.0
            ubf[j] = hi if finu[j] else 0.0
            box[j] = _max(abs(lbf[j]), abs(ubf[j]))
            any_free = any_free or box[j] == 0.0
        for i in range(m):
            v = _flushed(y[k, i])
            ok = ok and math.isfinite(v)
            yp[i] = _max(v, 0.0)
        for i in range(p):
            v = _flushed(nu[k, i])
            ok = ok and math.isfinite(v)
            nuf[i] = v

        # a variable without a finite nonzero bound: the magnitude its rows give it
        if any_free:
            for i in range(m):
                s = 0.0
                for j in range(n):
                    s += abs(G[k, i, j]) * box[j]
                rowmag[i] = s + abs(h[k, i])
            for j in range(n):
                if box[j] != 0.0:
                    continue
                imp = 0.0
                for i in range(m):
                    g = abs(G[k, i, j])
                    if g > 0.0:
                        imp = _max(imp, rowmag[i] / g)
                u[j] = imp  # (u holds the implied magnitudes until the A rows are seen)
            if p:
                for i in range(p):
                    s = 0.0
                    for j in range(n):
                        s += abs(A[k, i, j]) * box[j]
                    rowmag[i] = s + abs(b[k, i])
                for j in range(n):
                    if box[j] != 0.0:
                        continue
                    imp = u[j]
                    for i in range(p):
                        a = abs(A[k, i, j])
                        if a > 0.0:
                            imp = _max(imp, rowmag[i] / a)
                    u[j] = imp
            for j in range(n):
                if box[j] == 0.0:
                    box[j] = u[j]
        xmax = 0.0
        bmax = 0.0
        for j in range(n):
            u[j] = _max(ax[j], floor * box[j])
            xmax = _max(xmax, ax[j])
            bmax = _max(bmax, box[j])

        # primal: rows, equality rows, bounds
        # One pass over G for the row sums (G x, |G| u: over j in order, one accumulator per row)
        # and the column sums the dual needs below (G'y+, |G|'y+: over i in order, one per
        # column): the same additions in the same order as row by row and column by column.
        for j in range(n):
            colv[j] = 0.0
            colm[j] = 0.0
        pr = 0.0
        for i in range(m):
            yi = yp[i]
            gx = 0.0
            mag = 0.0
            for j in range(n):
                gij = G[k, i, j]
                gx += gij * xf[j]
                mag += abs(gij) * u[j]
                colv[j] += gij * yi
                colm[j] += abs(gij) * yi
            pr = _max(pr, _ratio(_max(gx - h[k, i], 0.0), mag + abs(h[k, i])))
        bv = 0.0
        for j in range(n):
            bv = _max(bv, _max(_max(lb[k, j] - xf[j], 0.0), _max(xf[j] - ub[k, j], 0.0)))
        pr = _max(pr, _ratio(bv, _max(xmax, bmax)))
        for i in range(p):
            axv = 0.0
            mag = 0.0
            for j in range(n):
                aij = A[k, i, j]
                axv += aij * xf[j]
                mag += abs(aij) * u[j]
            pr = _max(pr, _ratio(abs(axv - b[k, i]), mag + abs(b[k, i])))

        # dual: stationarity with y+ and the best bound multipliers
        for j in range(n):
            gj = q[k, j]
            sj = abs(q[k, j])
            if has_P:
                t = 0.0
                ts = 0.0
                for w in range(n):
                    t += P[k, j, w] * xf[w]
                    ts += abs(P[k, j, w]) * u[w]
                gj = gj + t
                sj = sj + ts
            gy = colv[j]
            ms = colm[j]
            rj = -(gj + gy)
            if p:
                an = 0.0
                am = 0.0
                for i in range(p):
                    aij = A[k, i, j]
                    an += aij * nuf[i]
                    am += abs(aij) * abs(nuf[i])
                rj = rj - an
                ms = ms + am
            grad[j] = rj  # the residual r_j from here on
            gscale[j] = sj
            mscale[j] = ms
        dinf = 0.0
        dscale = 0.0
        f = 0.0
        T = 0.0
        hy = 0.0
        hym = 0.0
        uz = 0.0
        uzm = 0.0
        lz = 0.0
        lzm = 0.0
        Rb = 0.0
        for j in range(n):
            rj = grad[j]
            zu = _max(rj, 0.0)
            zl = _max(-rj, 0.0)
            dinf = _max(dinf, _max(0.0 if finu[j] else zu, 0.0 if finl[j] else zl))
            dscale = _max(dscale, gscale[j] + mscale[j])
            if not finu[j]:
                zu = 0.0
            if not finl[j]:
                zl = 0.0
            ubox = _max(ax[j], box[j])
            f += q[k, j] * xf[j]
            T += abs(q[k, j]) * ubox
            uz += ubf[j] * zu
            uzm += abs(ubf[j]) * zu
            lz += lbf[j] * zl
            lzm += abs(lbf[j]) * zl
            # the terms zu, zl are made of (their rounding: D's rounding bound below)
            zmag = gscale[j] + mscale[j]
            if finu[j]:
                Rb += abs(ubf[j]) * zmag
            if finl[j]:
                Rb += abs(lbf[j]) * zmag
            u[j] = ubox  # (u is not needed any more: the box magnitudes for the quadratic term)
        du = _ratio(dinf, dscale)

        # gap: objective against the Lagrangian dual value
        quad = 0.0
        if has_P:
            qt = 0.0
            for v in range(n):
                s = 0.0
                st = 0.0
                for w in range(n):
                    s += P[k, v, w] * xf[w]
                    st += abs(P[k, v, w]) * u[w]
                quad += xf[v] * s
                qt += u[v] * st
            f = f + 0.5 * quad
            T = T + qt
        for i in range(m):
            hy += h[k, i] * yp[i]
            hym += abs(h[k, i]) * yp[i]
        bn = 0.0
        bnm = 0.0
        for i in range(p):
            bn += b[k, i] * nuf[i]
            bnm += abs(b[k, i]) * abs(nuf[i])
        D = -0.5 * quad - hy - bn - uz + lz
        T = T + hym + bnm + uzm + lzm
        err = (2.0 * (n + m + p + 4) * UNIT_ROUNDOFF) * (T + Rb)
        gp = _ratio(_max(abs(f - D) - err, 0.0), _max(_max(abs(f), abs(D)), floor * T))

        primal[k] = pr if ok and math.isfinite(pr) else math.inf
        dual[k] = du if ok and math.isfinite(du) else math.inf
        gap[k] = gp if ok and math.isfinite(gp) else math.inf


def read_only(a, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """A read-only, C-contiguous float64 view of ``a`` (broadcast to ``shape`` if given; a copy
    only where the dtype or the layout needs one).

    Compiled functions that take their data this way are compiled once, whatever the writability
    of the caller's arrays (numba compiles one version per combination of writable and read-only
    arguments), and a read-only input (a :class:`~thumbopt.solvers.base.StandardLP`'s broadcast
    bounds, a chunk of a frozen batch) is not copied on every call. :func:`_certify` and the LP
    kernel take every input this way."""
    if type(a) is np.ndarray and a.dtype == np.float64 and not a.flags.writeable and a.flags.c_contiguous:
        if shape is None or a.shape == shape:  # (the common case, as cheap as can be: once per chunk)
            return a
    a = np.asarray(a, dtype=np.float64)
    if shape is not None and a.shape != shape:
        a = np.broadcast_to(a, shape)
    if not a.flags.c_contiguous:
        a = np.array(a, dtype=np.float64, order="C")
    v = a.view()
    v.flags.writeable = False
    return v


def certificate(P, q, G, h, A, b, lb, ub, x, y, nu) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(primal, dual, gap)``, each (N,), of the QP (``P`` None: an LP) at x, y, nu.

    Shapes: P (N, n, n) or None, q (N, n), G (N, m, n), h (N, m), A (N, p, n) or None, b (N, p),
    lb/ub (N, n), x (N, n), y (N, m), nu (N, p). h, b, lb, ub broadcast to their shapes.
    """
    q = np.asarray(q, dtype=np.float64)
    G = np.asarray(G, dtype=np.float64)
    if q.ndim != 2 or G.ndim != 3 or G.shape[0] != q.shape[0] or G.shape[2] != q.shape[1]:
        raise ValueError(f"certificate: q must be (N, n) and G (N, m, n), got {q.shape} and {G.shape}")
    N, n = q.shape
    m = G.shape[1]
    has_P = P is not None
    P = read_only(P, (N, n, n)) if has_P else np.zeros((0, 0, 0))
    if A is None or np.shape(A)[1] == 0:
        A, b, nu = np.zeros((N, 0, n)), np.zeros((N, 0)), np.zeros((N, 0))
    else:
        p = np.shape(A)[1]
        A, b, nu = read_only(A, (N, p, n)), read_only(b, (N, p)), read_only(nu, (N, p))
    args = (
        read_only(q, (N, n)),
        read_only(G, (N, m, n)),
        read_only(h, (N, m)),
        A,
        b,
        read_only(lb, (N, n)),
        read_only(ub, (N, n)),
        read_only(x, (N, n)),
        read_only(y, (N, m)),
        nu,
    )
    primal, dual, gap = np.empty(N), np.empty(N), np.empty(N)
    _certify(has_P, P, *args, primal, dual, gap)
    return primal, dual, gap
