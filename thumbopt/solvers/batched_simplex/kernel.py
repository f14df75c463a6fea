"""The LP kernel: a bounded-variable simplex for one small LP, compiled by numba, run per LP.

One LP of the batch: maximize ``c.x`` s.t. ``G x <= h``, ``lb <= x <= ub`` (n variables, m
rows). :func:`solve_block` runs :func:`solve_one` on every LP of a range of the batch, one after
the other, without the GIL; the driver runs ranges on several threads at once. Each LP's
arithmetic is the same whatever the range or the thread, so the answers are too.

Method (``docs/batched_lp.md`` has the full account)
---------------------------------------------------
- **Scaling.** Each row is divided by the power of two nearest above its scale
  ``max(|h_i|, max_j |G_ij| s_j)`` (``s_j = max(1, |finite bounds of x_j|)``) and the objective
  by the one above ``max|c_j|``. Powers of two scale without rounding, so an LP whose objective
  or rows are multiplied by any constant gives the same pivots and the same answer (up to the
  last bits where the constant is not a power of two), and the tolerances below are relative.
- **Tableau.** Slacks ``s = h - G x >= 0`` make the rows equalities over ``z = (x, s)``
  (variables ``0..n-1`` are x, ``n..n+m-1`` the slacks). Condensed (Tucker) tableau
  ``z_B = beta - T z_N`` with ``T = B^-1 N`` (m x n) and a last row of negated reduced costs;
  basic values ``xb`` and nonbasic values ``xn`` (each at a bound, a free one at 0) are kept
  explicitly. Every LP starts from the slack basis. A pivot is :func:`_pivot`.
- **Dual simplex** where the start is dual feasible (each x at the bound its cost sign asks
  for: needs a finite upper bound where ``c_j > 0`` and a finite lower one where ``c_j < 0``;
  every max-force LP qualifies). Leaving row: the basic variable farthest outside its bounds.
  Entering variable: dual ratio test on that row with bound flipping (the long-step rule):
  boxed candidates are passed in order of their ratios, each flipped to its other bound, as long
  as the dual objective still improves beyond their breakpoints. If rounding left a reduced cost
  of the wrong sign at the end, the primal simplex finishes from that (primal feasible) basis.
- **Primal simplex** elsewhere: Dantzig pricing, the bounded-variable ratio test with a flip of
  the entering variable when its own range is the shortest step, and a composite phase 1 where
  the start is infeasible (minimize the sum of bound violations; the step stops at the first
  breakpoint).
- **Ties and degeneracy.** Among ratios equal to a relative :data:`TIE_TOL` the larger pivot
  wins. After ``bland_after`` consecutive degenerate steps an LP uses Bland's rule (smallest
  index enters, smallest index leaves among ties; no bound flips) until a step is not
  degenerate; any cycle consists of degenerate steps only, so this ends it. ``max_iter`` caps
  the iterations (status :data:`ITERLIMIT`).
- **Infeasible** (no variable can move the leaving row, or phase 1 is stuck): the basic values
  are first recomputed once from the data (:func:`_refresh`); only if the same basis is still
  stuck is the LP infeasible, with a Farkas vector ``w = B^-T v`` (v: the blocked row, or the
  phase-1 costs). **Unbounded**: a feasible point and the improving ray of the entering column.
- **Answer.** The tableau only chooses the basis. x and the row multipliers ``y = B^-T c_B``
  are read off it and refined once from the data in float64 (``refine``):
  ``x_B += B^-1 (h - G x - s)``, ``y += B^-T (c_B - B^T y)``. Column i of B^-1 is the tableau
  column of slack i where it is nonbasic and ``e_r`` where it is basic in row r.

The certificate is not computed here: :mod:`.certify` checks every answer from the original
data. Tolerances (:data:`FEAS_TOL`, :data:`DUAL_TOL`, :data:`PIVOT_TOL`, ...) steer the method on
the scaled LP; the certificate decides.
"""

from __future__ import annotations

import math

from thumbopt._jit import bits_float, float_bits, kernel_inline, kernel_jit

# Status codes of one LP (the driver maps them to status words).
RUNNING, OPTIMAL, INFEASIBLE, UNBOUNDED, ITERLIMIT, FAILED, CROSSED, BAD_DATA = 0, 1, 2, 3, 4, 5, 6, 7

#: Primal feasibility tolerance: a basic variable is in bounds within ``FEAS_TOL`` (scaled rows:
#: relative to the row's scale; x variables: times ``max(1, |finite bounds|)``).
FEAS_TOL = 1e-10
#: Pricing tolerance on the scaled objective (``max|c|`` in [0.5, 1)): a reduced cost counts as
#: improving above it, and a reduced cost below it counts as zero in the dual ratio test.
DUAL_TOL = 1e-11
#: Pivot tolerance relative to the largest entry of the pivot row (dual) or column (primal).
PIVOT_TOL = 1e-9
#: Relative tolerance under which two ratios are a tie.
TIE_TOL = 1e-12
#: A step at most this long (scaled units) is degenerate (counts toward the switch to Bland's rule).
DEGENERATE_STEP = 1e-12

_INF = math.inf


@kernel_inline
def _pow2_above(v):
    """The power of two p with ``v / p`` in [0.5, 1) (exponent within +-1000); 1 for v = 0.

    Read off the bits of v: exact, and several times cheaper than ``frexp`` / ``ldexp``.
    """
    if not (v > 0.0) or not (v < _INF):
        return 1.0
    # biased exponent of 2v, rounded down to a power of two (the ignore: mypy sees an @intrinsic
    # with numba's typing context as its first parameter; compiled code passes x alone)
    e = ((float_bits(v) >> 52) & 0x7FF) + 1  # type: ignore[call-arg]
    return bits_float(min(max(e, 1023 - 1000), 1023 + 1000) << 52)


@kernel_jit
def _pivot(T, prow, r, q):
    """Condensed pivot on (r, q) of the (m + 1, n) tableau: nonbasic position q and basic row r
    swap their variables. Row r becomes ``T[r] / p`` (``1 / p`` at q); every other row i becomes
    ``T[i] - T[i, q] T[r] / p`` (``-T[i, q] / p`` at q). ``prow`` (n,): scratch."""
    rows, n = T.shape
    ip = 1.0 / T[r, q]
    for j in range(n):
        prow[j] = T[r, j] * ip
    prow[q] = ip
    for j in range(n):
        T[r, j] = prow[j]
    prow[q] = 0.0
    for i in range(rows):
        if i == r:
            continue
        f = T[i, q]
        if f != 0.0:
            for j in range(n):
                T[i, j] -= f * prow[j]
            T[i, q] = -f * ip


@kernel_jit
def _values(z, xn, xb, vn, vb):
    """Every variable's value into z (n + m,): nonbasic ones from xn, basic ones from xb."""
    for j in range(vn.shape[0]):
        z[vn[j]] = xn[j]
    for i in range(vb.shape[0]):
        z[vb[i]] = xb[i]


@kernel_jit
def _bsolve_add(T, vn, vb, n, rho, out):
    """``out += B^-1 rho`` for a row-space vector rho (m,)."""
    m = vb.shape[0]
    for j in range(vn.shape[0]):
        k = vn[j]
        if k >= n:
            f = rho[k - n]
            for i in range(m):
                out[i] += T[i, j] * f
    for r in range(m):
        k = vb[r]
        if k >= n:
            out[r] += rho[k - n]


@kernel_jit
def _btsolve(T, vn, vb, n, v, out):
    """``out = B^-T v`` (m,) for v (m,) over the basic rows: entry i is column i of B^-1 dotted with v."""
    m = vb.shape[0]
    for j in range(vn.shape[0]):
        k = vn[j]
        if k >= n:
            s = 0.0
            for r in range(m):
                s += T[r, j] * v[r]
            out[k - n] = s
    for r in range(m):
        k = vb[r]
        if k >= n:
            out[k - n] = v[r]


@kernel_jit
def _row_residual(Gs, hs, z, n, rho):
    """``rho = hs - Gs x - s`` (m,) for the values z = (x, s) of the scaled rows."""
    m = hs.shape[0]
    for i in range(m):
        s = hs[i]
        for j in range(n):
            s -= Gs[i, j] * z[j]
        rho[i] = s - z[n + i]


@kernel_jit
def _refresh(T, Gs, hs, xn, xb, vn, vb, n, z, rho):
    """Basic values recomputed from the (scaled) data: one step of iterative refinement with the
    tableau's B^-1, ``xb += B^-1 (h - G x - s)``."""
    _values(z, xn, xb, vn, vb)
    _row_residual(Gs, hs, z, n, rho)
    _bsolve_add(T, vn, vb, n, rho, xb)


@kernel_jit
def _dual_infeasibility(T, sn, freen):
    """Largest improving rate of a nonbasic variable (> 0: the basis is not dual feasible)."""
    m = T.shape[0] - 1
    worst = 0.0
    for j in range(T.shape[1]):
        d = T[m, j]
        worst = max(worst, d * sn[j] + freen[j] * abs(d))
    return worst


@kernel_inline
def _among_ties(ratio, pivot, var, lim, best, bland):
    """Among the entries with ``ratio <= lim``, the one with the largest ``|pivot|`` (Bland: the
    smallest variable index ``var``), starting from ``best``; ratio, pivot (k,), var (k,) int."""
    ab = abs(pivot[best])
    vq = var[best]
    for j in range(ratio.shape[0]):
        aj = abs(pivot[j])
        if bland:
            better = (ratio[j] <= lim) & (var[j] < vq)
        else:
            better = (ratio[j] <= lim) & (aj > ab)
        ab = aj if better else ab
        vq = var[j] if better else vq
        best = j if better else best
    return best


@kernel_inline
def _two_smallest(v, j, rmin, rsec, q):
    """One step of a scan for the smallest value, its position and the second smallest: value v at
    position j against ``(rmin, rsec, q)`` so far; returns them updated (selects, no branch)."""
    rsec = min(rsec, max(v, rmin))
    better = v < rmin
    return (v if better else rmin), rsec, (j if better else q)


@kernel_inline
def _exchange(T, prow, r, q, dz, to_lower, xb, lob, upb, tolb, xn, lon, upn, toln, sn, rngn, freen, vn, vb):
    """The basis change of one iteration: the entering variable (nonbasic position q) moves by
    ``dz``, the basic values follow, and it takes row r; the leaving variable of row r goes to
    position q, exactly at its lower bound (``to_lower``) or its upper one; then the pivot."""
    m = xb.shape[0]
    for i in range(m):
        xb[i] -= T[i, q] * dz
    xb[r] = xn[q] + dz
    lo_r, up_r, tol_r = lob[r], upb[r], tolb[r]
    lob[r], upb[r], tolb[r] = lon[q], upn[q], toln[q]
    lon[q], upn[q], toln[q] = lo_r, up_r, tol_r
    rngn[q] = up_r - lo_r
    freen[q] = 0.0  # (a free variable never leaves the basis)
    xn[q] = lo_r if to_lower else up_r
    sn[q] = 0.0 if lo_r == up_r else (-1.0 if to_lower else 1.0)
    kr = vb[r]
    vb[r] = vn[q]
    vn[q] = kr
    _pivot(T, prow, r, q)


@kernel_inline
def solve_one(k, kw, c, G, h, lb, ub, primal_only, max_iter, bland_after, refine, FS, IS, x, y, farkas, ray):
    """Solve LP ``k`` of the batch; returns ``(code, iterations, objective)`` and writes its answer.

    Data (the whole batch; LP k is read): c (N, n), G (N, m, n), h (N, m), lb, ub (N, n).
    Options: ``primal_only`` (primal simplex even where the dual could start), ``max_iter``,
    ``bland_after``, ``refine``. Scratch (any contents): the tuples ``FS`` and ``IS`` of
    :func:`solve_block`. Answer, row k of: x (N, n) (optimal: the solution; unbounded: a
    feasible point), y (N, m) row multipliers (optimal); row kw of: farkas (., m) Farkas
    multipliers (infeasible), ray (., n) improving ray (unbounded) (block-local buffers: few LPs
    have either); NaN where the status has none. Codes:
    :data:`OPTIMAL`, :data:`INFEASIBLE`, :data:`UNBOUNDED`, :data:`ITERLIMIT`, :data:`FAILED`
    (a numerical dead end), :data:`BAD_DATA` (NaN or infinite c, G, h, or a NaN bound: not
    attempted), :data:`CROSSED` (a lower bound above its upper bound: infeasible by the bounds
    alone).

    The batch arrays are indexed, not sliced, and the function runs without numba's reference
    counting (nothing here allocates): a view or a counted argument per LP would cost more
    than the simplex itself on the seed LP. The scans over rows and columns are written so that
    they compile to selects rather than branches.
    """
    (T, Gs, prow, hs, rs, xb, lob, upb, tolb, wm, wm2, xn, lon, upn, toln, sn, rngn, freen, wn, cost, z) = FS
    vn, vb, flips = IS
    n = c.shape[1]
    m = h.shape[1]
    nan = math.nan
    for j in range(n):
        ray[kw, j] = nan
    for i in range(m):
        farkas[kw, i] = nan

    # ---- the data (finite c, G, h; no NaN bound; bounds that do not cross) and the scales ----
    # Rows are divided by the power of two above max(|h_i|, |G_ij| s_j), s_j = max(1, |finite
    # bounds of x_j|), the objective by the one above max|c_j|.
    good = True  # every c, G, h finite, no bound NaN
    cmax = 0.0
    crossed = False
    for j in range(n):
        cj = c[k, j]
        good &= abs(cj) < _INF
        cmax = max(cmax, abs(cj))
        lj = lb[k, j]
        uj = ub[k, j]
        good &= (lj == lj) & (uj == uj)
        crossed |= (lj > uj) | (lj == _INF) | (uj == -_INF)
        s = 1.0
        if lj > -_INF:
            s = max(s, abs(lj))
        if uj < _INF:
            s = max(s, abs(uj))
        toln[j] = s  # the variable's scale, for now
    for i in range(m):
        hi = h[k, i]
        good &= abs(hi) < _INF
        s = abs(hi)
        for j in range(n):
            g = abs(G[k, i, j])
            good &= g < _INF
            s = max(s, g * toln[j])
        rs[i] = s
    if not good:
        for j in range(n):
            x[k, j] = nan
        for i in range(m):
            y[k, i] = nan
        return BAD_DATA, 0, nan
    if crossed:
        for j in range(n):
            x[k, j] = nan
        for i in range(m):
            y[k, i] = nan
        return CROSSED, 0, nan
    cs = _pow2_above(cmax)
    ics = 1.0 / cs

    # ---- the slack basis; nonbasic x at the bound the method's start asks for ----
    # Dual simplex where that start is dual feasible (a finite upper bound where c_j > 0, a finite
    # lower one where c_j < 0): each x at the bound its cost sign asks for.
    dual = not primal_only
    for j in range(n):
        cj = c[k, j]
        dual &= not ((cj > 0.0 and ub[k, j] == _INF) or (cj < 0.0 and lb[k, j] == -_INF))
    for j in range(n):
        cj = c[k, j]
        lj = lb[k, j]
        uj = ub[k, j]
        cost[j] = cj * ics
        T[m, j] = -cost[j]
        vn[j] = j
        lon[j] = lj
        upn[j] = uj
        rngn[j] = uj - lj  # inf unless boxed
        toln[j] *= FEAS_TOL
        flo = lj > -_INF
        fup = uj < _INF
        freen[j] = 0.0 if (flo or fup) else 1.0
        at_up = ((cj > 0.0 or not flo) if dual else (not flo)) and fup
        if at_up:
            xn[j] = uj
            sn[j] = 1.0
        elif flo:
            xn[j] = lj
            sn[j] = -1.0
        else:
            xn[j] = 0.0
            sn[j] = 0.0
        if lj == uj:
            sn[j] = 0.0
    # the scaled rows (into the tableau and the copy kept for refinement) and, in the same pass,
    # the slacks' values h - G x at the start
    for i in range(m):
        p = _pow2_above(rs[i])
        rs[i] = p
        ip = 1.0 / p
        sh = h[k, i] * ip
        hs[i] = sh
        s = sh
        for j in range(n):
            g = G[k, i, j] * ip
            Gs[i, j] = g
            T[i, j] = g
            s -= g * xn[j]
        xb[i] = s
        cost[n + i] = 0.0
        vb[i] = n + i
        lob[i] = 0.0
        upb[i] = _INF
        tolb[i] = FEAS_TOL

    it = 0
    deg = 0
    fresh = False  # basic values recomputed from the data at this basis
    code = RUNNING
    use_dual = dual
    while code == RUNNING:
        bland = deg >= bland_after
        if use_dual:
            # ================ dual simplex iteration ================
            # leaving row: the basic variable farthest outside its bounds (Bland: smallest index)
            r = -1
            vmax = 0.0
            for i in range(m):
                v = max(lob[i] - xb[i], xb[i] - upb[i])
                if bland:
                    better = (v > tolb[i]) & ((r < 0) or (vb[i] < vb[max(r, 0)]))
                else:
                    better = (v > tolb[i]) & (v > vmax)
                vmax = v if better else vmax
                r = i if better else r
            if r < 0:  # primal feasible
                if _dual_infeasibility(T, sn, freen) > DUAL_TOL:
                    use_dual = False  # rounding left a wrong-signed reduced cost: primal finishes
                    continue
                code = OPTIMAL
                break
            if it >= max_iter:
                code = ITERLIMIT
                break
            below = lob[r] - xb[r] > xb[r] - upb[r]
            sigma = 1.0 if below else -1.0
            amax = 0.0
            for j in range(n):
                amax = max(amax, abs(T[r, j]))
            ptol = PIVOT_TOL * amax
            # dual ratios |d_j| / |a_rj| of the variables that move the leaving row toward its
            # bound (inf for the others); reduced costs below DUAL_TOL count as 0
            # (the smallest ratio, its position and the second smallest are found in the same
            # pass, for the first round of the ratio test below)
            nc = 0
            rmin = _INF
            rsec = _INF
            q = -1
            for j in range(n):
                a = T[r, j]
                aa = abs(a)
                s = sn[j]
                ok = (a * s * sigma > ptol) | ((freen[j] != 0.0) & (aa > ptol))
                d = max(-T[m, j] * s, 0.0) + freen[j] * abs(T[m, j])
                d = 0.0 if d < DUAL_TOL else d
                v = d / aa if ok else _INF
                wn[j] = v
                nc += ok
                rmin, rsec, q = _two_smallest(v, j, rmin, rsec, q)
            if nc == 0:
                if not fresh:  # the violation may be rounding: recompute and look again
                    _refresh(T, Gs, hs, xn, xb, vn, vb, n, z, wm)
                    fresh = True
                    continue
                for i in range(m):  # infeasible: w = B^-T (sigma e_r), in the original rows' units
                    wm2[i] = 0.0
                wm2[r] = sigma
                _btsolve(T, vn, vb, n, wm2, wm)
                for i in range(m):
                    farkas[kw, i] = wm[i] / rs[i]
                code = INFEASIBLE
                break
            # bound-flipping ratio test: boxed candidates are passed (flipped) in order of their
            # ratios while the dual objective still improves beyond them (the slope stays > 0)
            slope = vmax
            left = nc
            nflip = 0
            while True:
                if nflip:  # after a pass: the smallest remaining ratio, its position, the second smallest
                    rmin = _INF
                    rsec = _INF
                    q = -1
                    for j in range(n):
                        rmin, rsec, q = _two_smallest(wn[j], j, rmin, rsec, q)
                lim = rmin * (1.0 + TIE_TOL)
                if rsec <= lim:  # ties: the larger pivot (Bland: the smaller index)
                    q = _among_ties(wn, T[r], vn, lim, q, bland)
                if bland or left == 1:
                    break
                w = abs(T[r, q]) * rngn[q]  # slope lost by passing q (inf if q is not boxed)
                if not (slope - w > 0.0):
                    break
                slope -= w
                flips[nflip] = q
                nflip += 1
                wn[q] = _INF
                left -= 1
            step = wn[q]
            for f in range(nflip):  # the passed candidates go to their other bound
                j = flips[f]
                if sn[j] < 0.0:
                    new = upn[j]
                    sn[j] = 1.0
                else:
                    new = lon[j]
                    sn[j] = -1.0
                dz = new - xn[j]
                xn[j] = new
                for i in range(m):
                    xb[i] -= T[i, j] * dz
            # the leaving variable goes exactly to its violated bound; the entering one takes its row
            dzq = (xb[r] - (lob[r] if below else upb[r])) / T[r, q]
            _exchange(T, prow, r, q, dzq, below, xb, lob, upb, tolb, xn, lon, upn, toln, sn, rngn, freen, vn, vb)
            it += 1
            fresh = False
            deg = deg + 1 if step <= DEGENERATE_STEP else 0
        else:
            # ================ primal simplex iteration ================
            # phase-1 costs from the infeasibility pattern: +1 below the lower bound, -1 above
            ph1 = False
            for i in range(m):
                lo_i = xb[i] < lob[i] - tolb[i]
                hi_i = xb[i] > upb[i] + tolb[i]
                wm[i] = 1.0 if lo_i else (-1.0 if hi_i else 0.0)
                ph1 |= lo_i | hi_i
            if ph1:  # negated reduced costs of the phase-1 objective (the sum of violations)
                for j in range(n):
                    s = 0.0
                    for i in range(m):
                        s += wm[i] * T[i, j]
                    wn[j] = s
            else:
                for j in range(n):
                    wn[j] = T[m, j]
            # pricing (Dantzig; Bland: smallest index among the improving ones)
            q = -1
            smax = DUAL_TOL
            for j in range(n):
                d = wn[j]
                sc = d * sn[j] + freen[j] * abs(d)
                if bland:
                    better = (sc > DUAL_TOL) & ((q < 0) or (vn[j] < vn[max(q, 0)]))
                else:
                    better = sc > smax
                smax = sc if better else smax
                q = j if better else q
            if q < 0:
                if not ph1:
                    code = OPTIMAL
                    break
                if not fresh:
                    _refresh(T, Gs, hs, xn, xb, vn, vb, n, z, wm2)
                    fresh = True
                    continue
                _btsolve(T, vn, vb, n, wm, wm2)  # Farkas: the phase-1 costs through B^-T
                for i in range(m):
                    farkas[kw, i] = wm2[i] / rs[i]
                code = INFEASIBLE
                break
            if it >= max_iter:
                code = ITERLIMIT
                break
            if freen[q] != 0.0:
                delta = -1.0 if wn[q] > 0.0 else 1.0
            else:
                delta = -sn[q]
            amax = 0.0
            for i in range(m):
                amax = max(amax, abs(T[i, q]))
            ptol = PIVOT_TOL * amax
            # ratio test: basic value i moves by -al per unit step of the entering variable
            tmin = _INF
            for i in range(m):
                al = T[i, q] * delta
                if ph1 and wm[i] != 0.0:  # infeasible: may only move toward its bound, up to it
                    if wm[i] > 0.0:
                        dist = (lob[i] - xb[i]) if al < 0.0 else _INF
                    else:
                        dist = (xb[i] - upb[i]) if al > 0.0 else _INF
                else:
                    dist = max((xb[i] - lob[i]) if al > 0.0 else (upb[i] - xb[i]), 0.0)
                ratio = dist / abs(al) if abs(al) > ptol else _INF
                wm2[i] = ratio
                tmin = min(tmin, ratio)
            r = -1
            if tmin < _INF:  # among the ties, the larger pivot (Bland: the smaller index)
                r = 0
                while not (wm2[r] <= tmin):
                    r += 1
                r = _among_ties(wm2, T[:m, q], vb, tmin * (1.0 + TIE_TOL), r, bland)
            rng = rngn[q]
            if rng <= tmin and rng < _INF:  # the entering variable reaches its other bound first: a flip
                new = upn[q] if delta > 0.0 else lon[q]
                dz = new - xn[q]
                xn[q] = new
                sn[q] = -sn[q]
                for i in range(m):
                    xb[i] -= T[i, q] * dz
                it += 1
                fresh = False
                deg = deg + 1 if rng <= DEGENERATE_STEP else 0
                continue
            if r < 0:  # nothing blocks
                if ph1:  # (phase 1 is bounded in exact arithmetic)
                    code = FAILED
                    break
                if not fresh:
                    _refresh(T, Gs, hs, xn, xb, vn, vb, n, z, wm2)
                _values(z, xn, xb, vn, vb)
                for j in range(n):
                    x[k, j] = z[j]
                    ray[kw, j] = 0.0
                kq = vn[q]
                if kq < n:
                    ray[kw, kq] = delta
                for i in range(m):
                    if vb[i] < n:
                        ray[kw, vb[i]] = -T[i, q] * delta
                for i in range(m):
                    y[k, i] = nan
                return UNBOUNDED, it, _INF
            if ph1 and wm[r] != 0.0:
                at_lo = wm[r] > 0.0
            else:
                at_lo = T[r, q] * delta > 0.0
            _exchange(
                T, prow, r, q, delta * tmin, at_lo, xb, lob, upb, tolb, xn, lon, upn, toln, sn, rngn, freen, vn, vb
            )
            it += 1
            fresh = False
            deg = deg + 1 if tmin <= DEGENERATE_STEP else 0

    if code != OPTIMAL:
        for j in range(n):
            x[k, j] = nan
        for i in range(m):
            y[k, i] = nan
        return code, it, nan

    # ---- the answer off the final basis, refined once from the data ----
    _values(z, xn, xb, vn, vb)
    if refine:  # x_B += B^-1 (h - G x - s)
        _row_residual(Gs, hs, z, n, wm)
        _bsolve_add(T, vn, vb, n, wm, xb)
        for i in range(m):
            z[vb[i]] = xb[i]
    for r in range(m):
        wm2[r] = cost[vb[r]]  # c_B
    _btsolve(T, vn, vb, n, wm2, wm)  # y = B^-T c_B
    if refine:  # y += B^-T (c_B - B^T y)
        for r in range(m):
            kb = vb[r]
            if kb < n:
                s = 0.0
                for i in range(m):
                    s += Gs[i, kb] * wm[i]
            else:
                s = wm[kb - n]
            wm2[r] -= s
        _btsolve(T, vn, vb, n, wm2, xb)  # (xb is free now)
        for i in range(m):
            wm[i] += xb[i]
    obj = 0.0
    for j in range(n):
        x[k, j] = z[j]
        obj += c[k, j] * z[j]
    for i in range(m):
        y[k, i] = wm[i] * cs / rs[i]
    return OPTIMAL, it, obj


def scratch_sizes(n, m):
    """Floats and int64s of scratch :func:`solve_block` needs for LPs of n variables and m rows."""
    return (m + 1) * n + m * n + 10 * m + 9 * n + (n + m) * 2, 2 * n + m


@kernel_jit
def solve_block(
    a0, a1, c, G, h, lb, ub, primal_only, max_iter, bland_after, refine, F, I, code, iters, objective, x, y, farkas, ray
):
    """:func:`solve_one` on LPs ``a0:a1`` with the scratch buffers F, I (:func:`scratch_sizes`).

    code, iters, objective (N,), x (N, n), y (N, m): the batch's; farkas (a1 - a0, m) and ray
    (a1 - a0, n): the block's (row ``k - a0`` for LP k). Returns the number of LPs of the block
    that are infeasible or unbounded (those that have a Farkas vector or a ray)."""
    n = c.shape[1]
    m = h.shape[1]
    K = n + m
    o = 0
    T = F[o : o + (m + 1) * n].reshape((m + 1, n))
    o += (m + 1) * n
    Gs = F[o : o + m * n].reshape((m, n))
    o += m * n
    mv = F[o : o + 10 * m]
    o += 10 * m
    hs, rs, xb, lob, upb, tolb, wm, wm2 = (
        mv[0:m],
        mv[m : 2 * m],
        mv[2 * m : 3 * m],
        mv[3 * m : 4 * m],
        mv[4 * m : 5 * m],
        mv[5 * m : 6 * m],
        mv[6 * m : 7 * m],
        mv[7 * m : 8 * m],
    )
    nv = F[o : o + 9 * n]
    o += 9 * n
    prow, xn, lon, upn, toln, sn, rngn, freen, wn = (
        nv[0:n],
        nv[n : 2 * n],
        nv[2 * n : 3 * n],
        nv[3 * n : 4 * n],
        nv[4 * n : 5 * n],
        nv[5 * n : 6 * n],
        nv[6 * n : 7 * n],
        nv[7 * n : 8 * n],
        nv[8 * n : 9 * n],
    )
    cost = F[o : o + K]
    z = F[o + K : o + 2 * K]
    vn = I[0:n]
    flips = I[n : 2 * n]
    vb = I[2 * n : 2 * n + m]
    special = 0
    FS = (T, Gs, prow, hs, rs, xb, lob, upb, tolb, wm, wm2, xn, lon, upn, toln, sn, rngn, freen, wn, cost, z)
    IS = (vn, vb, flips)
    for k in range(a0, a1):
        cd, itn, ob = solve_one(
            k, k - a0, c, G, h, lb, ub, primal_only, max_iter, bland_after, refine, FS, IS, x, y, farkas, ray
        )
        code[k] = cd
        iters[k] = itn
        objective[k] = ob
        special += (cd == INFEASIBLE) | (cd == UNBOUNDED)
    return special
