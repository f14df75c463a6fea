"""The numba kernel: Goldfarb-Idnani dual active-set method, one small dense QP at a time.

For ``minimize 1/2 x'Px + q.x  s.t.  G x <= h,  A x == b,  lb <= x <= ub`` with P positive
definite (Goldfarb & Idnani 1983, Math. Programming 27:1-33; the factorization updates of
Powell's and Turlach's ``quadprog``). Internally every constraint is written ``n_i.x >= d_i``:

==============  ====================  ==========  ==========================
constraint      index i               n_i         d_i
==============  ====================  ==========  ==========================
``A x == b``    ``0 .. p-1``          ``A_e``     ``b_e`` (always active)
``G x <= h``    ``p .. p+m-1``        ``-G_k``    ``-h_k``
``x >= lb``     ``p+m .. p+m+n-1``    ``e_j``     ``lb_j`` (finite ones only)
``x <= ub``     ``p+m+n .. p+m+2n-1`` ``-e_j``    ``-ub_j`` (finite ones only)
==============  ====================  ==========  ==========================

The method starts at the unconstrained minimum ``x = -P^-1 q``, adds the equalities, then
repeatedly adds the most violated inequality (violation divided by the norm of its row),
dropping active constraints whose multiplier would turn negative on the way. It keeps
``J = L^-T Q`` (``P = L L'``) and the upper triangle R with ``J' N_active = [R; 0]``, updated by
Givens rotations. Every iterate is dual feasible; the dual objective rises monotonically; the
primal point is optimal once nothing is violated. The answer is then polished: x and the
multipliers are solved again from the data for the final active set with the factorization,
plus one step of iterative refinement (the steps accumulate rounding).

- **Infeasible**: a violated constraint p whose normal lies in the span of the active ones
  (``z = 0``) with no active inequality to drop: then ``n_p = sum_k r_k n_k`` with ``r_k <= 0``
  on the inequalities, and ``w = (1, -r)`` is a Farkas combination: ``sum w_i n_i = 0`` and
  ``sum w_i d_i = d_p - n_p.x > 0``. The row part of w is returned (the bounds are left to the
  certificate, which minimizes over the box).
- **Singular P**: when the Cholesky factorization of P has a pivot at most ``chol_tol`` times
  the largest diagonal entry, the kernel runs proximal-point iterations instead:
  ``x_{k+1} = argmin 1/2 x'Px + q.x + rho/2 |x - x_k|^2`` (strictly convex; each solved by the
  same method from scratch) until ``rho |x_{k+1} - x_k|`` is at most ``prox_tol`` relative to
  ``max|P x + q|`` (or, where that is 0, to ``rho`` times the scale of x). The multipliers of the last subproblem certify x on the original data
  up to that residual; for an LP this terminates finitely.
- **Tolerances** are relative, as the certificate's are: a row counts as violated beyond
  ``viol_rel`` times the magnitude of its terms, a bound beyond ``viol_rel`` times the scale of
  x (its values and boxes), so that the kernel behaves the same in any units.
- **Iteration cap**: ``max_iter`` add/drop steps per QP (and per proximal subproblem),
  ``max_prox`` proximal iterations: then ``ITERLIMIT``.

No allocation per QP: the work arrays are made once per block of QPs. :func:`solve_block`
releases the GIL, so that the driver can run blocks on several Python threads.
"""

from __future__ import annotations

import math
from collections import namedtuple
from typing import Any

import numpy as np

from thumbopt._jit import njit

# Kernel codes (mapped to status words by the driver).
RUNNING, OPTIMAL, INFEASIBLE, ITERLIMIT, FAILED = 0, 1, 2, 4, 5

#: ``(||z|| / ||J'n_p||)^2`` at most this: the new normal is dependent on the active ones.
_DEPENDENT = 1e-22
#: Rounding per step, relative to the step (a few units of float64 roundoff).
_EPS = 1e-15

#: Compiled once and cached on disk (``cache=True``, :func:`thumbopt._jit.njit`); IEEE arithmetic
#: (fastmath was tried: no faster here).
_OPTS: dict[str, Any] = dict(error_model="numpy", nogil=True)
#: Functions that allocate nothing run without numba's reference counting (``nrt=False``):
#: passing arrays to small helpers in the inner loops would otherwise cost atomic
#: increments and decrements per call, which numba's pruning pass does not always remove
#: (measured: 40x slower constraint scans).
_NOALLOC: dict[str, Any] = dict(_OPTS, nrt=False)
#: The small helpers of the inner loops are also inlined at numba IR level: an array argument is
#: passed as a struct of seven words, so a call with eight arrays costs more than the work of
#: the helper. The larger steps (factor, rotations, polish) stay calls: inlining them too was no
#: faster here and doubled the compile time (about 20 s to 45 s).
_HELPER = dict(_NOALLOC, inline="always")

#: Work arrays of one QP (made once per block of QPs by :func:`_work`).
Work = namedtuple("Work", "J Jsave R L d z r u xk qk rownorm act asg isact s a dx du c w box")

#: Layout of the ``params`` array of :func:`solve_block`.
PARAMS = ("chol_tol", "viol_rel", "prox_rel", "rho_rel", "max_iter", "max_prox")


@njit(**_NOALLOC)
def _factor(P, rho, chol_tol, J, L):
    """J = L^-T for ``P + rho I = L L'``; False if a pivot is at most chol_tol * max diag."""
    n = P.shape[0]
    dmax = 0.0
    for j in range(n):
        dmax = max(dmax, P[j, j] + rho)
    thr = chol_tol * dmax
    for j in range(n):
        s = P[j, j] + rho
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not (s > thr) or not (s > 0.0):
            return False
        ljj = math.sqrt(s)
        L[j, j] = ljj
        for i in range(j + 1, n):
            t = P[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / ljj
    # J = (L^-1)': column j of L^-1 is row j of J
    for i in range(n):
        for j in range(n):
            J[i, j] = 0.0
    for j in range(n):
        J[j, j] = 1.0 / L[j, j]
        for i in range(j + 1, n):
            t = 0.0
            for k in range(j, i):
                t -= L[i, k] * J[j, k]
            J[j, i] = t / L[i, i]
    return True


@njit(**_HELPER)
def _slack(i, x, G, h, A, b, lb, ub, p, m, n):
    """``n_i.x - d_i`` of constraint i (see the module docstring)."""
    if i < p:
        s = -b[i]
        for j in range(n):
            s += A[i, j] * x[j]
        return s
    if i < p + m:
        k = i - p
        s = h[k]
        for j in range(n):
            s -= G[k, j] * x[j]
        return s
    if i < p + m + n:
        j = i - p - m
        return x[j] - lb[j]
    j = i - p - m - n
    return ub[j] - x[j]


@njit(**_HELPER)
def _absmax(v, n):
    t = 0.0
    for j in range(n):
        t = max(t, abs(v[j]))
    return t


@njit(**_HELPER)
def _tolerance(i, x, box, xmax, viol_rel, G, h, A, b, p, m, n):
    """How far constraint i may be violated before it counts, relative to its own magnitude (as
    the certificate measures it): a row, ``viol_rel (|d_i| + sum_j |n_ij| max(|x_j|, 1e-4
    box_j))``; a bound, ``viol_rel`` times ``xmax`` (the largest of |x| and the boxes)."""
    if i < p + m:
        if i < p:
            t = abs(b[i])
            for j in range(n):
                t += abs(A[i, j]) * max(abs(x[j]), 1e-4 * box[j])
        else:
            k = i - p
            t = abs(h[k])
            for j in range(n):
                t += abs(G[k, j]) * max(abs(x[j]), 1e-4 * box[j])
        return viol_rel * t
    return viol_rel * xmax


@njit(**_HELPER)
def _jt_normal(i, sg, J, G, A, p, m, n, d):
    """``d = J' (sg n_i)``; returns ``|d|^2``."""
    dd = 0.0
    if i < p + m:
        for l in range(n):
            t = 0.0
            if i < p:
                for j in range(n):
                    t += J[j, l] * A[i, j]
            else:
                k = i - p
                for j in range(n):
                    t -= J[j, l] * G[k, j]
            t *= sg
            d[l] = t
            dd += t * t
    else:
        j = i - p - m
        s = sg
        if j >= n:
            j -= n
            s = -sg
        for l in range(n):
            t = s * J[j, l]
            d[l] = t
            dd += t * t
    return dd


@njit(**_NOALLOC)
def _add_column(nact, J, R, d, n):
    """Rotate columns nact.. of J so that ``J' n_p`` has zeros below nact; append it to R."""
    for j in range(n - 1, nact, -1):
        a = d[j - 1]
        bb = d[j]
        if bb == 0.0:
            continue
        if a == 0.0:  # a swap (with a sign): no arithmetic on J
            d[j - 1] = abs(bb)
            d[j] = 0.0
            sg = 1.0 if bb > 0.0 else -1.0
            for i in range(n):
                t1 = J[i, j - 1]
                J[i, j - 1] = sg * J[i, j]
                J[i, j] = -sg * t1
            continue
        rr = math.hypot(a, bb)
        c = a / rr
        s = bb / rr
        d[j - 1] = rr
        d[j] = 0.0
        for i in range(n):
            t1 = J[i, j - 1]
            t2 = J[i, j]
            J[i, j - 1] = c * t1 + s * t2
            J[i, j] = -s * t1 + c * t2
    for i in range(nact + 1):
        R[i, nact] = d[i]


@njit(**_NOALLOC)
def _drop(l, nact, J, R, act, asg, u, n):
    """Remove active position l; restore R to upper triangular by rotations (also on J)."""
    for k in range(l, nact - 1):
        act[k] = act[k + 1]
        asg[k] = asg[k + 1]
        u[k] = u[k + 1]
        for i in range(nact):
            R[i, k] = R[i, k + 1]
    for i in range(nact):
        R[i, nact - 1] = 0.0
    for k in range(l, nact - 1):
        a = R[k, k]
        bb = R[k + 1, k]
        if bb == 0.0:
            continue
        rr = math.hypot(a, bb)
        c = a / rr
        s = bb / rr
        for col in range(k, nact - 1):
            t1 = R[k, col]
            t2 = R[k + 1, col]
            R[k, col] = c * t1 + s * t2
            R[k + 1, col] = -s * t1 + c * t2
        R[k + 1, k] = 0.0
        for i in range(n):
            t1 = J[i, k]
            t2 = J[i, k + 1]
            J[i, k] = c * t1 + s * t2
            J[i, k + 1] = -s * t1 + c * t2
    return nact - 1


@njit(**_HELPER)
def _rhs(i, b, h, lb, ub, p, m, n):
    """``d_i`` of constraint i (see the module docstring)."""
    if i < p:
        return b[i]
    if i < p + m:
        return -h[i - p]
    if i < p + m + n:
        return lb[i - p - m]
    return -ub[i - p - m - n]


@njit(**_NOALLOC)
def _kkt(nact, J, R, s, a, dx, du, c, w, n):
    """Solve the KKT system of the active set with the factorization ``J' N_A = [R; 0]``.

    ``(P + rho I) dx - N_A du = s``, ``N_A' dx = a``: ``w = R^-T a``, ``c = J' s``,
    ``dx = J1 w + J2 c2``, ``du = R^-1 (w - c1)``.
    """
    for i in range(nact):
        t = a[i]
        for l in range(i):
            t -= R[l, i] * w[l]
        w[i] = t / R[i, i]
    for l in range(n):
        t = 0.0
        for j in range(n):
            t += J[j, l] * s[j]
        c[l] = t
    for i in range(n):
        t = 0.0
        for l in range(nact):
            t += J[i, l] * w[l]
        for l in range(nact, n):
            t += J[i, l] * c[l]
        dx[i] = t
    for i in range(nact - 1, -1, -1):
        t = w[i] - c[i]
        for l in range(i + 1, nact):
            t -= R[i, l] * du[l]
        du[i] = t / R[i, i]


@njit(**_NOALLOC)
def _polish(P, rho, q, G, h, A, b, lb, ub, x, J, R, act, asg, u, nact, W):
    """Recompute x and the multipliers of the final active set from the data, then refine once.

    The active-set steps accumulate rounding in x; solving the KKT system of the final active set
    directly (and one step of iterative refinement with residuals from the original data) gives
    the answer to the accuracy of the factorization.
    """
    n = q.shape[0]
    m = h.shape[0]
    p = b.shape[0]
    s, a, dx, du, c, w = W.s, W.a, W.dx, W.du, W.c, W.w
    for j in range(n):
        s[j] = -q[j]
    for k in range(nact):
        a[k] = asg[k] * _rhs(act[k], b, h, lb, ub, p, m, n)
    _kkt(nact, J, R, s, a, x, u, c, w, n)
    # residuals from the data: s = N_A u - (P + rho I) x - q, a = d_A - N_A' x
    for i in range(n):
        t = -q[i] - rho * x[i]
        for j in range(n):
            t -= P[i, j] * x[j]
        s[i] = t
    for k in range(nact):
        i = act[k]
        sg = asg[k]
        _add_normal(i, sg * u[k], s, G, A, p, m, n)
        a[k] = -sg * _slack(i, x, G, h, A, b, lb, ub, p, m, n)
    _kkt(nact, J, R, s, a, dx, du, c, w, n)
    for i in range(n):
        x[i] += dx[i]
    for k in range(nact):
        u[k] += du[k]


@njit(**_HELPER)
def _add_normal(i, coef, v, G, A, p, m, n):
    """``v += coef n_i``."""
    if i < p:
        for j in range(n):
            v[j] += coef * A[i, j]
    elif i < p + m:
        k = i - p
        for j in range(n):
            v[j] -= coef * G[k, j]
    elif i < p + m + n:
        v[i - p - m] += coef
    else:
        v[i - p - m - n] -= coef


@njit(**_NOALLOC)
def _gi(P, rho, q, G, h, A, b, lb, ub, viol_rel, x, wrow, W, max_iter, it0):
    """One strictly convex QP, ``P + rho I`` factored into ``W.J`` = L^-T. Returns (code, nact,
    iterations).

    When the steps so far were long enough for their rounding to pass for a violation (an
    unconstrained minimum far away, as in proximal subproblems), x and the multipliers are
    solved again from the data after the next added constraint (:func:`_polish`).

    On OPTIMAL: x, and ``act[:nact]``, ``asg[:nact]``, ``u[:nact]`` hold the active set and its
    multipliers. On INFEASIBLE: ``wrow`` (m + p) holds the Farkas weights of the rows ``[G; A]`` in the
    ``<=`` convention (G rows >= 0; equality rows free).
    """
    n = q.shape[0]
    m = h.shape[0]
    p = b.shape[0]
    nc = p + m + 2 * n
    J, R, d, z, r, u, act, asg, isact, rownorm = W.J, W.R, W.d, W.z, W.r, W.u, W.act, W.asg, W.isact, W.rownorm
    for i in range(nc):
        isact[i] = False
    # x = -J J' q: the KKT solution with no active constraint
    for j in range(n):
        W.s[j] = -q[j]
    _kkt(0, J, R, W.s, W.a, x, u, W.c, W.w, n)
    nact = 0
    it = it0
    # rounding the steps may have put into x (bounded by eps * step length), against the
    # violation tolerance: when it could pass for a violation, x is solved again from the data
    drift = 0.0
    box = W.box
    bmax = 0.0
    for j in range(n):
        bmax = max(bmax, box[j])
    nxt = 0  # next equality to add; then the most violated inequality
    while True:
        if nxt < p:
            ip = nxt
            nxt += 1
            sp = _slack(ip, x, G, h, A, b, lb, ub, p, m, n)
            sg = 1.0
            if sp > 0.0:
                sg = -1.0
                sp = -sp
        else:
            ip = -1
            best = 0.0
            xmax = bmax
            for j in range(n):
                xmax = max(xmax, abs(x[j]))
            for i in range(p, nc):
                if isact[i]:
                    continue
                if i >= p + m:
                    j = i - p - m
                    if j < n:
                        if not (lb[j] > -np.inf):
                            continue
                    elif not (ub[j - n] < np.inf):
                        continue
                s = _slack(i, x, G, h, A, b, lb, ub, p, m, n)
                if s < 0.0 and -s > _tolerance(i, x, box, xmax, viol_rel, G, h, A, b, p, m, n):
                    sc = -s / rownorm[i]
                    if sc > best:
                        best = sc
                        ip = i
            if ip < 0:
                return OPTIMAL, nact, it
            sp = _slack(ip, x, G, h, A, b, lb, ub, p, m, n)
            sg = 1.0
        up = 0.0
        while True:
            it += 1
            if it > max_iter:
                return ITERLIMIT, nact, it
            dd = _jt_normal(ip, sg, J, G, A, p, m, n, d)
            zn = 0.0
            for l in range(nact, n):
                zn += d[l] * d[l]
            # r = R^-1 d[:nact]
            for k in range(nact - 1, -1, -1):
                t = d[k]
                for l in range(k + 1, nact):
                    t -= R[k, l] * r[l]
                r[k] = t / R[k, k]
            t1 = np.inf
            drop = -1
            for k in range(nact):
                if act[k] >= p and r[k] > 0.0:
                    ratio = u[k] / r[k]
                    if ratio < t1:
                        t1 = ratio
                        drop = k
            dependent = not (zn > _DEPENDENT * dd)
            if dependent:
                if ip < p and -sp <= _tolerance(ip, x, box, bmax, viol_rel, G, h, A, b, p, m, n):
                    break  # a consistent, redundant equality: nothing to add
                if drop < 0:
                    for i in range(p + m):
                        wrow[i] = 0.0
                    _farkas_weight(ip, sg, 1.0, wrow, p, m)
                    for k in range(nact):
                        _farkas_weight(act[k], asg[k], -r[k], wrow, p, m)
                    return INFEASIBLE, nact, it
                for k in range(nact):
                    u[k] -= t1 * r[k]
                up += t1
                isact[act[drop]] = False
                nact = _drop(drop, nact, J, R, act, asg, u, n)
                continue
            # primal step direction z = J2 J2' n_p
            for i in range(n):
                t = 0.0
                for l in range(nact, n):
                    t += J[i, l] * d[l]
                z[i] = t
            t2 = max(-sp / zn, 0.0)
            tstep = min(t1, t2)
            for i in range(n):
                dxi = tstep * z[i]
                x[i] += dxi
                drift += _EPS * abs(dxi)
            for k in range(nact):
                u[k] -= tstep * r[k]
            up += tstep
            if t2 <= t1:
                _add_column(nact, J, R, d, n)
                act[nact] = ip
                asg[nact] = sg
                u[nact] = up
                isact[ip] = True
                nact += 1
                if drift > 0.1 * viol_rel * max(bmax, _absmax(x, n)):
                    _polish(P, rho, q, G, h, A, b, lb, ub, x, J, R, act, asg, u, nact, W)
                    drift = 0.0
                break
            isact[act[drop]] = False
            nact = _drop(drop, nact, J, R, act, asg, u, n)
            sp = sg * _slack(ip, x, G, h, A, b, lb, ub, p, m, n)


@njit(**_HELPER)
def _farkas_weight(i, sg, w, wrow, p, m):
    """Add weight w of constraint ``sg n_i.x >= sg d_i`` to the ``<=`` row weights ``[G (m), A (p)]``.

    A G row ``-G_k x >= -h_k`` is ``G_k x <= h_k`` with the same weight; an equality row
    ``sg A_e x >= sg b_e`` is ``A_e x <= b_e`` with weight ``-sg w`` (free sign); bounds are left
    to the box of the certificate.
    """
    if i < p:
        wrow[m + i] += -sg * w
    elif i < p + m:
        wrow[i - p] += w


@njit(**_NOALLOC)
def _solve_one(P, q, G, h, A, b, lb, ub, x, y, nu, wrow, W, params):
    """Solve one QP (finite data, ``lb <= ub``) into x (n), y (m), nu (p), or the Farkas row
    weights wrow (m + p). Returns (code, iterations)."""
    n = q.shape[0]
    m = h.shape[0]
    p = b.shape[0]
    chol_tol, viol_rel, prox_rel, rho_rel = params[0], params[1], params[2], params[3]
    max_iter = int(params[4])
    max_prox = int(params[5])
    J, R, L = W.J, W.R, W.L
    u, xk, qk, rownorm = W.u, W.xk, W.qk, W.rownorm
    act, asg = W.act, W.asg
    # row norms (for choosing the most violated row) and the boxes (for the violation tolerance)
    for e in range(p):
        t = 0.0
        for j in range(n):
            t += A[e, j] * A[e, j]
        rownorm[e] = math.sqrt(t) if t > 0.0 else 1.0
    for k in range(m):
        t = 0.0
        for j in range(n):
            t += G[k, j] * G[k, j]
        rownorm[p + k] = math.sqrt(t) if t > 0.0 else 1.0
    for j in range(2 * n):
        rownorm[p + m + j] = 1.0
    for j in range(n):
        bj = 0.0
        if lb[j] > -np.inf:
            bj = abs(lb[j])
        if ub[j] < np.inf:
            bj = max(bj, abs(ub[j]))
        W.box[j] = bj
    for i in range(p + m):
        wrow[i] = np.nan
    it = 0
    nact = 0
    if _factor(P, 0.0, chol_tol, J, L):
        code, nact, it = _gi(P, 0.0, q, G, h, A, b, lb, ub, viol_rel, x, wrow, W, max_iter, 0)
        if code == OPTIMAL:
            _polish(P, 0.0, q, G, h, A, b, lb, ub, x, J, R, act, asg, u, nact, W)
    else:
        # proximal point on the singular P
        dmax = 0.0
        xs = 0.0
        qmax = 0.0
        for j in range(n):
            dmax = max(dmax, P[j, j])
            qmax = max(qmax, abs(q[j]))
            if lb[j] > -np.inf:
                xs = max(xs, abs(lb[j]))
            if ub[j] < np.inf:
                xs = max(xs, abs(ub[j]))
        if xs == 0.0:
            xs = 1.0
        scale = max(dmax, qmax / xs)
        rho = rho_rel * (scale if scale > 0.0 else 1.0)  # P = 0, q = 0: any rho (the objective is 0)
        if not _factor(P, rho, 0.0, J, L):
            return FAILED, 0
        for j in range(n):
            xk[j] = min(max(0.0, lb[j]), ub[j])
        it = 0
        code = ITERLIMIT
        nact = 0
        Jsave = W.Jsave
        for i in range(n):
            for j in range(n):
                Jsave[i, j] = J[i, j]
        converged = False
        for _k in range(max_prox):
            for j in range(n):
                qk[j] = q[j] - rho * xk[j]
                for i in range(n):
                    J[i, j] = Jsave[i, j]
            code, nact, it = _gi(P, rho, qk, G, h, A, b, lb, ub, viol_rel, x, wrow, W, max_iter + it, it)
            if code != OPTIMAL:
                break
            _polish(P, rho, qk, G, h, A, b, lb, ub, x, J, R, act, asg, u, nact, W)
            step = 0.0
            gmax = 0.0
            for i in range(n):
                step = max(step, abs(x[i] - xk[i]))
                t = q[i]
                for j in range(n):
                    t += P[i, j] * x[j]
                gmax = max(gmax, abs(t))
                xk[i] = x[i]
            if rho * step <= prox_rel * max(gmax, rho * max(xs, _absmax(x, n))):
                converged = True
                break
        if code == OPTIMAL and not converged:
            code = ITERLIMIT
    if code != OPTIMAL:
        for j in range(n):
            x[j] = np.nan
        for k in range(m):
            y[k] = np.nan
        for e in range(p):
            nu[e] = np.nan
        return code, it
    for k in range(m):
        y[k] = 0.0
    for e in range(p):
        nu[e] = 0.0
    for k in range(nact):
        i = act[k]
        if i < p:
            nu[i] = -asg[k] * u[k]
        elif i < p + m:
            y[i - p] = u[k]
    return OPTIMAL, it


@njit(**_OPTS)
def _work(n, m, p):
    nc = p + m + 2 * n
    return Work(
        np.zeros((n, n)),
        np.zeros((n, n)),
        np.zeros((n, n)),
        np.zeros((n, n)),
        np.zeros(n),
        np.zeros(n),
        np.zeros(n + 1),
        np.zeros(n + 1),
        np.zeros(n),
        np.zeros(n),
        np.ones(nc),
        np.zeros(n + 1, dtype=np.int64),
        np.ones(n + 1),
        np.zeros(nc, dtype=np.bool_),
        np.zeros(n),
        np.zeros(n + 1),
        np.zeros(n),
        np.zeros(n + 1),
        np.zeros(n),
        np.zeros(n + 1),
        np.zeros(n),
    )


@njit(**_OPTS)
def solve_block(P, q, G, h, A, b, lb, ub, start, stop, params, x, y, nu, wrow, obj, code, iters):
    """Solve QPs ``start:stop`` of the batch into the output arrays (one thread, GIL released).

    P (N, n, n), q (N, n), G (N, m, n), h (N, m), A (N, p, n), b (N, p), lb, ub (N, n);
    outputs x (N, n), y (N, m), nu (N, p), wrow (N, m + p), obj (N,) (``1/2 x'Px + q.x`` from
    the original data where optimal), code (N,) int8, iters (N,) int64.
    """
    n = q.shape[1]
    m = h.shape[1]
    p = b.shape[1]
    W = _work(n, m, p)
    for k in range(start, stop):
        c, it = _solve_one(P[k], q[k], G[k], h[k], A[k], b[k], lb[k], ub[k], x[k], y[k], nu[k], wrow[k], W, params)
        code[k] = c
        iters[k] = it
        f = np.nan
        if c == OPTIMAL:
            f = 0.0
            for i in range(n):
                t = 0.0
                for j in range(n):
                    t += P[k, i, j] * x[k, j]
                f += (0.5 * t + q[k, i]) * x[k, i]
        obj[k] = f
