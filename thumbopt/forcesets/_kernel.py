"""Numba kernels of the exact feasible-force-set method (the method and its proof: docs/forcesets.md).

One sample: force columns ``f_i`` (3,), limited torque columns ``tau_i`` (k,) with k = 0, 1 or 2
and limits ``t_j >= 0``; the set is ``F = {sum_i a_i f_i : a in [0, 1]^n, |sum_i a_i tau_ij| <= t_j}``.

1. Candidate facet normals ``d`` (unit), each with torque multipliers ``nu`` (k,):
   pairs ``a < b``: ``d = f_a x f_b``, ``nu = 0``; triples ``a < b < c`` per torque row ``j``:
   ``(d, -nu_j)`` normal to the three ``(f_i, tau_ij)`` in R^4; for k = 2, quadruples: ``(d, -nu)``
   normal to the four ``(f_i, tau_i)`` in R^5; each with its negative. Every facet normal of F is
   among them.
2. For each candidate, the face of F that maximizes ``d.F``, by complementary slackness with
   ``nu``: ``r_i = f_i.d - nu.tau_i``; activations with ``r_i > 0`` are 1, with ``r_i < 0`` are 0,
   the others (the set E) are free in [0, 1]; torque row j sits at ``sign(nu_j) t_j`` where
   ``nu_j != 0`` and within ``[-t_j, t_j]`` otherwise. The vertices of that small polytope are
   enumerated (at most k activations strictly between their bounds). No point: ``nu`` is not
   optimal for ``d``, and this candidate gives no facet. Any point: it is a maximizer (primal
   feasible and complementary to a dual feasible point), so the points span the face.
3. The face's convex hull in its plane; a facet when its area is positive.
4. Facets found twice (same plane) are merged: the hull of both copies; vertices = the corners of the facet polygons,
   deduplicated; volume = sum over facets of offset * area / 3.
5. Certificate: every directed edge of the facet polygons has exactly one reverse. The facets are
   faces of F by construction, so a closed surface of them is F's whole boundary. A sample that
   fails it comes back ``STATUS_FAILED`` (the caller rebuilds it by brute force).

Tolerances are relative to the data's scale (``REL_TOL``). A sample whose set is lower
dimensional comes back ``STATUS_DEGENERATE`` (the caller handles it); non-finite data
``STATUS_INVALID``; a buffer limit exceeded ``STATUS_FAILED`` (never a silent truncation).
"""

from __future__ import annotations

import numpy as np

from thumbopt._jit import njit

STATUS_OK = 0
STATUS_DEGENERATE = 1
STATUS_INVALID = 2
STATUS_FAILED = 3

#: Relative tolerance of every decision (reduced cost zero, torque on its limit, collinear, duplicate).
REL_TOL = 1e-9
#: A reduced cost f_i.d - nu.tau_i is zero within this times |f_i| + |nu||tau_i| (rounding of the
#: candidate normal and of the product; looser lets near-optimal points onto a face).
ZERO_REL = 1e-11
#: A face thinner than this times the scale (width = 2 area / perimeter) is an edge or a vertex.
THIN_REL = 1e-10
#: Most activations free on one face (more: STATUS_FAILED).
MAX_FREE = 12
#: Most points enumerated on one face.
FACE_POINTS = 1024
#: Most corners of one facet polygon.
POLY_MAX = 32


def candidate_count(n: int, k: int) -> int:
    """Number of candidate normals (with signs) for n columns and k limited torque rows."""
    from math import comb

    return 2 * (comb(n, 2) + k * comb(n, 3) + (comb(n, 4) if k == 2 else 0))


@njit()
def _det3(M, r0, r1, r2, c0, c1, c2):
    return (
        M[r0, c0] * (M[r1, c1] * M[r2, c2] - M[r1, c2] * M[r2, c1])
        - M[r0, c1] * (M[r1, c0] * M[r2, c2] - M[r1, c2] * M[r2, c0])
        + M[r0, c2] * (M[r1, c0] * M[r2, c1] - M[r1, c1] * M[r2, c0])
    )


@njit()
def _det4(M, c0, c1, c2, c3):
    """Determinant of rows 0..3 of M, columns c0..c3."""
    return (
        M[0, c0] * _det3(M, 1, 2, 3, c1, c2, c3)
        - M[0, c1] * _det3(M, 1, 2, 3, c0, c2, c3)
        + M[0, c2] * _det3(M, 1, 2, 3, c0, c1, c3)
        - M[0, c3] * _det3(M, 1, 2, 3, c0, c1, c2)
    )


@njit()
def _normal4(M, out):
    """out (4,) orthogonal to rows 0..2 of M (3, 4): the generalized cross product."""
    out[0] = _det3(M, 0, 1, 2, 1, 2, 3)
    out[1] = -_det3(M, 0, 1, 2, 0, 2, 3)
    out[2] = _det3(M, 0, 1, 2, 0, 1, 3)
    out[3] = -_det3(M, 0, 1, 2, 0, 1, 2)


@njit()
def _normal5(M, out):
    """out (5,) orthogonal to rows 0..3 of M (4, 5)."""
    out[0] = _det4(M, 1, 2, 3, 4)
    out[1] = -_det4(M, 0, 2, 3, 4)
    out[2] = _det4(M, 0, 1, 3, 4)
    out[3] = -_det4(M, 0, 1, 2, 4)
    out[4] = _det4(M, 0, 1, 2, 3)


@njit()
def _row_ok(T, j, mode, t, tolT):
    """Torque row j at value T satisfies its face condition (on its limit, or within it)."""
    if mode[j] != 0:
        return abs(T - mode[j] * t[j]) <= tolT[j]
    return abs(T) <= t[j] + tolT[j]


@njit()
def _face(GF, GT, t, k, n, fnorm, fscale, tabs, tolT, d, nu, E, rest, mode, Tw, pts):
    """Points spanning the face of F maximizing d.F, by complementary slackness with nu.

    Returns the number of points written to ``pts`` (FACE_POINTS, 3): 0 when ``nu`` is not
    optimal for ``d`` (no feasible complementary point), -1 when E is too large or the points
    overflow. ``fscale`` = sum of the force column norms, ``tabs`` (k,) = sum of |tau_ij| per
    row; ``E``, ``rest`` (n,) int, ``mode`` (2,) int and ``Tw`` (2,) are work arrays.
    """
    bF0 = 0.0
    bF1 = 0.0
    bF2 = 0.0
    bT0 = 0.0
    bT1 = 0.0
    m = 0
    for i in range(n):
        r = GF[0, i] * d[0] + GF[1, i] * d[1] + GF[2, i] * d[2]
        tol = fnorm[i]
        for j in range(k):
            r -= nu[j] * GT[j, i]
            tol += abs(nu[j] * GT[j, i])
        tol *= ZERO_REL
        if r > tol:
            bF0 += GF[0, i]
            bF1 += GF[1, i]
            bF2 += GF[2, i]
            if k > 0:
                bT0 += GT[0, i]
            if k > 1:
                bT1 += GT[1, i]
        elif r >= -tol:
            E[m] = i
            m += 1
    if m > MAX_FREE:
        return -1
    # torque rows: on a limit (nu_j significant) or within the limits
    for j in range(k):
        if abs(nu[j]) * tabs[j] > 1e-12 * fscale:
            mode[j] = 1 if nu[j] > 0 else -1
        else:
            mode[j] = 0
    # quick test: can each row reach its condition at all?
    for j in range(k):
        lo = bT0 if j == 0 else bT1
        hi = lo
        for e in range(m):
            v = GT[j, E[e]]
            if v > 0:
                hi += v
            else:
                lo += v
        if mode[j] != 0:
            target = mode[j] * t[j]
            if target < lo - tolT[j] or target > hi + tolT[j]:
                return 0
        elif hi < -t[j] - tolT[j] or lo > t[j] + tolT[j]:
            return 0
    # levels with fewer free activations than rows on a limit only add points in degenerate
    # cases: a corner that meets the rows is also found at the level m_a (its solve lands on
    # the bounds) whenever those rows have full rank on E, so skip them then
    m_a = 0
    for j in range(k):
        if mode[j] != 0:
            m_a += 1
    smin = 0
    if m_a == 1:
        for j in range(k):
            if mode[j] != 0:
                for e in range(m):
                    if abs(GT[j, E[e]]) > REL_TOL * tabs[j]:
                        smin = 1
    elif m_a == 2:
        for e1 in range(m):
            for e2 in range(e1 + 1, m):
                i1 = E[e1]
                i2 = E[e2]
                det = GT[0, i1] * GT[1, i2] - GT[0, i2] * GT[1, i1]
                if abs(det) > REL_TOL * tabs[0] * tabs[1]:
                    smin = 2
    npts = 0
    # s = 0 free activations: corners of the box on E
    if smin == 0:
        for mask in range(1 << m):
            _torques(GT, k, E, m, mask, bT0, bT1, Tw)
            ok = True
            for j in range(k):
                if not _row_ok(Tw[j], j, mode, t, tolT):
                    ok = False
            if ok:
                if npts >= FACE_POINTS:
                    return -1
                _emit(pts, npts, GF, E, m, mask, bF0, bF1, bF2, -1, 0.0, -1, 0.0)
                npts += 1
    if k == 0 or m == 0:
        return npts
    # s = 1 free activation, one torque row on a limit
    for ef in range(m if smin <= 1 else 0):
        i_free = E[ef]
        nr = _rest(E, m, ef, -1, rest)
        for mask in range(1 << nr):
            _torques(GT, k, rest, nr, mask, bT0, bT1, Tw)
            for ja in range(k):
                a = GT[ja, i_free]
                if abs(a) <= 1e-300:
                    continue
                for sg in (-1, 1):
                    if not _sign_ok(mode, t, ja, sg):
                        continue
                    x = (sg * t[ja] - Tw[ja]) / a
                    if x < -REL_TOL or x > 1.0 + REL_TOL:
                        continue
                    x = min(max(x, 0.0), 1.0)
                    ok = True
                    for j in range(k):
                        if j != ja and not _row_ok(Tw[j] + GT[j, i_free] * x, j, mode, t, tolT):
                            ok = False
                    if not ok:
                        continue
                    if npts >= FACE_POINTS:
                        return -1
                    _emit(pts, npts, GF, rest, nr, mask, bF0, bF1, bF2, i_free, x, -1, 0.0)
                    npts += 1
    if k < 2 or m < 2:
        return npts
    # s = 2 free activations, both torque rows on a limit
    for e1 in range(m):
        for e2 in range(e1 + 1, m):
            i1 = E[e1]
            i2 = E[e2]
            a11 = GT[0, i1]
            a12 = GT[0, i2]
            a21 = GT[1, i1]
            a22 = GT[1, i2]
            det = a11 * a22 - a12 * a21
            if abs(det) <= 1e-14 * (abs(a11) + abs(a12)) * (abs(a21) + abs(a22)) or det == 0.0:
                continue
            nr = _rest(E, m, e1, e2, rest)
            for mask in range(1 << nr):
                _torques(GT, k, rest, nr, mask, bT0, bT1, Tw)
                for s0 in (-1, 1):
                    if not _sign_ok(mode, t, 0, s0):
                        continue
                    for s1 in (-1, 1):
                        if not _sign_ok(mode, t, 1, s1):
                            continue
                        b1 = s0 * t[0] - Tw[0]
                        b2 = s1 * t[1] - Tw[1]
                        x1 = (b1 * a22 - a12 * b2) / det
                        x2 = (a11 * b2 - a21 * b1) / det
                        if x1 < -REL_TOL or x1 > 1.0 + REL_TOL or x2 < -REL_TOL or x2 > 1.0 + REL_TOL:
                            continue
                        if npts >= FACE_POINTS:
                            return -1
                        _emit(
                            pts,
                            npts,
                            GF,
                            rest,
                            nr,
                            mask,
                            bF0,
                            bF1,
                            bF2,
                            i1,
                            min(max(x1, 0.0), 1.0),
                            i2,
                            min(max(x2, 0.0), 1.0),
                        )
                        npts += 1
    return npts


@njit()
def _rest(E, m, skip1, skip2, rest):
    """rest[:nr] = E[:m] without the entries at positions skip1, skip2 (-1: none); returns nr."""
    nr = 0
    for e in range(m):
        if e != skip1 and e != skip2:
            rest[nr] = E[e]
            nr += 1
    return nr


@njit()
def _torques(GT, k, idx, nidx, mask, bT0, bT1, Tw):
    """Tw[:k] = base torques + the columns idx[e] whose bit e is set in mask."""
    Tw[0] = bT0
    Tw[1] = bT1
    for e in range(nidx):
        if (mask >> e) & 1:
            for j in range(k):
                Tw[j] += GT[j, idx[e]]


@njit()
def _sign_ok(mode, t, j, sg):
    """Row j may sit on its limit of sign sg: its own sign when on a limit by complementary
    slackness; either sign otherwise, but only once for a zero limit."""
    if mode[j] != 0:
        return sg == mode[j]
    return not (sg == 1 and t[j] == 0.0)


@njit()
def _emit(pts, q, GF, idx, nidx, mask, b0, b1, b2, f1, x1, f2, x2):
    """pts[q] = base force + the columns idx[e] set in mask + x1 f_{f1} + x2 f_{f2} (f = -1: none)."""
    for e in range(nidx):
        if (mask >> e) & 1:
            b0 += GF[0, idx[e]]
            b1 += GF[1, idx[e]]
            b2 += GF[2, idx[e]]
    if f1 >= 0:
        b0 += GF[0, f1] * x1
        b1 += GF[1, f1] * x1
        b2 += GF[2, f1] * x1
    if f2 >= 0:
        b0 += GF[0, f2] * x2
        b1 += GF[1, f2] * x2
        b2 += GF[2, f2] * x2
    pts[q, 0] = b0
    pts[q, 1] = b1
    pts[q, 2] = b2


@njit()
def _plane_basis(d, u, v):
    """u, v (3,) orthonormal with u x v = d (d unit)."""
    a0 = abs(d[0])
    a1 = abs(d[1])
    a2 = abs(d[2])
    e = 0
    if a1 < a0 and a1 <= a2:
        e = 1
    elif a2 < a0 and a2 < a1:
        e = 2
    u[0] = -d[e] * d[0]
    u[1] = -d[e] * d[1]
    u[2] = -d[e] * d[2]
    u[e] += 1.0
    nu_ = np.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    u[0] /= nu_
    u[1] /= nu_
    u[2] /= nu_
    v[0] = d[1] * u[2] - d[2] * u[1]
    v[1] = d[2] * u[0] - d[0] * u[2]
    v[2] = d[0] * u[1] - d[1] * u[0]


@njit()
def _hull2(xs, ys, npts, order, hull, tol_len):
    """Counter-clockwise convex hull (Andrew's monotone chain) of points (xs, ys)[:npts].

    Writes point indices to ``hull`` and returns their count. A point within ``tol_len`` of the
    line through its neighbours (or on its wrong side) is dropped: collinear and duplicate
    points do not become corners.
    """
    for i in range(npts):
        order[i] = i
    for i in range(1, npts):  # insertion sort by (x, y)
        key = order[i]
        j = i - 1
        while j >= 0 and (xs[order[j]] > xs[key] or (xs[order[j]] == xs[key] and ys[order[j]] > ys[key])):
            order[j + 1] = order[j]
            j -= 1
        order[j + 1] = key
    h = 0
    for ii in range(npts):  # lower hull
        i = order[ii]
        while h >= 2 and _not_left(xs, ys, hull[h - 2], hull[h - 1], i, tol_len):
            h -= 1
        hull[h] = i
        h += 1
    lower = h + 1
    for ii in range(npts - 2, -1, -1):  # upper hull
        i = order[ii]
        while h >= lower and _not_left(xs, ys, hull[h - 2], hull[h - 1], i, tol_len):
            h -= 1
        hull[h] = i
        h += 1
    h = max(h - 1, 1) if npts > 0 else 0
    # the chain always keeps its first point; near-ties in x can make it (or another point) sit
    # on an edge: drop corners within tol_len of the line through their neighbours
    changed = True
    while changed and h > 3:
        changed = False
        for q in range(h):
            a = hull[(q - 1) % h]
            b = hull[q]
            c = hull[(q + 1) % h]
            if _not_left(xs, ys, a, b, c, tol_len):
                for r in range(q, h - 1):
                    hull[r] = hull[r + 1]
                h -= 1
                changed = True
                break
    return h


@njit()
def _area_perimeter(xs, ys, hull, h):
    """(area, perimeter) of the polygon with corners hull[:h] (counter-clockwise)."""
    area = 0.0
    perim = 0.0
    for q in range(h):
        a = hull[q]
        b = hull[(q + 1) % h]
        area += xs[a] * ys[b] - xs[b] * ys[a]
        perim += np.hypot(xs[b] - xs[a], ys[b] - ys[a])
    return 0.5 * area, perim


@njit()
def _not_left(xs, ys, a, b, i, tol_len):
    """b is not a strict left turn from a to i: within tol_len of the line a-i, or right of it."""
    cr = (xs[b] - xs[a]) * (ys[i] - ys[a]) - (ys[b] - ys[a]) * (xs[i] - xs[a])
    return cr <= tol_len * np.hypot(xs[i] - xs[a], ys[i] - ys[a])


@njit()
def sets_chunk(C, t, status, nfac, normals, offsets, pn, pflat, nvert, verts, volume, scale):
    """Exact sets of a chunk of samples (see the module docstring).

    C (N, 3 + k, n): force rows, then the k limited torque rows; t (k,) limits (finite, >= 0).
    Outputs per sample s: ``status[s]``; ``nfac[s]`` facets with unit ``normals[s, f]`` and
    ``offsets[s, f]`` (n.F <= offset); facet f's corners (counter-clockwise seen from outside,
    indices into ``verts[s, :nvert[s]]``) are ``pflat[s, :]`` in facet order, ``pn[s, f]`` each;
    ``volume[s]``; ``scale[s]`` = sum of the force column norms (the tolerance scale, N).
    """
    N = C.shape[0]
    k = C.shape[1] - 3
    n = C.shape[2]
    FMAX = normals.shape[1]
    GF = np.empty((3, n))
    GT = np.empty((max(k, 1), n))
    fnorm = np.empty(n)
    tolT = np.empty(2)
    E = np.empty(n, np.int64)
    rest = np.empty(n, np.int64)
    tabs = np.zeros(2)
    mode = np.zeros(2, np.int64)
    Tw = np.zeros(2)
    d = np.empty(3)
    nu = np.zeros(2)
    u = np.empty(3)
    v = np.empty(3)
    M4 = np.empty((3, 4))
    M5 = np.empty((4, 5))
    n4 = np.empty(4)
    n5 = np.empty(5)
    pts = np.empty((FACE_POINTS, 3))
    xs = np.empty(FACE_POINTS)
    ys = np.empty(FACE_POINTS)
    order = np.empty(FACE_POINTS, np.int64)
    hull = np.empty(FACE_POINTS + 1, np.int64)
    areas = np.empty(FMAX)
    mp = np.empty((2 * POLY_MAX, 3))
    ppts = np.empty((FMAX, POLY_MAX, 3))
    allp = np.empty((FMAX * POLY_MAX, 3))
    allx = np.empty(FMAX * POLY_MAX)
    uniq_of = np.empty(FMAX * POLY_MAX, np.int64)
    ekeys = np.empty(pflat.shape[1], np.int64)
    for s in range(N):
        nfac[s] = 0
        nvert[s] = 0
        volume[s] = 0.0
        finite = True
        for r in range(3 + k):
            for i in range(n):
                if not np.isfinite(C[s, r, i]):
                    finite = False
        if not finite:
            status[s] = STATUS_INVALID
            scale[s] = np.nan
            continue
        # drop columns that are zero in force and torque
        fmax = 0.0
        tmax = 0.0
        for i in range(n):
            fmax = max(fmax, np.sqrt(C[s, 0, i] ** 2 + C[s, 1, i] ** 2 + C[s, 2, i] ** 2))
            for j in range(k):
                tmax = max(tmax, abs(C[s, 3 + j, i]))
        nn = 0
        for i in range(n):
            fi = np.sqrt(C[s, 0, i] ** 2 + C[s, 1, i] ** 2 + C[s, 2, i] ** 2)
            ti = 0.0
            for j in range(k):
                ti = max(ti, abs(C[s, 3 + j, i]))
            if fi <= 1e-13 * fmax and ti <= 1e-13 * tmax:
                continue
            for r in range(3):
                GF[r, nn] = C[s, r, i]
            for j in range(k):
                GT[j, nn] = C[s, 3 + j, i]
            fnorm[nn] = fi
            nn += 1
        sc = 0.0
        for i in range(nn):
            sc += fnorm[i]
        scale[s] = sc
        if nn < 3 or sc <= 0.0:
            status[s] = STATUS_DEGENERATE
            continue
        for j in range(k):
            ts = 0.0
            for i in range(nn):
                ts += abs(GT[j, i])
            tabs[j] = ts
            tolT[j] = REL_TOL * (ts + t[j])
        tol_len = REL_TOL * sc
        failed = False
        nf = 0
        used = 0
        # ------------------------------------------------------------ candidates
        ntypes = 1 + (k if k > 0 else 0) + (1 if k == 2 else 0)
        for typ in range(ntypes):
            if failed:
                break
            # typ 0: pairs; 1..k: triples on torque row typ - 1; k + 1 (k == 2): quadruples
            size = 2 if typ == 0 else (3 if typ <= k else 4)
            if nn < size:
                continue
            idx = np.zeros(4, np.int64)
            for q in range(size):
                idx[q] = q
            while True:
                # candidate normal of the subset idx[:size]
                good = _candidate(GF, GT, fnorm, typ, size, idx, d, nu, M4, M5, n4, n5)
                if good:
                    for sign in (1.0, -1.0):
                        if sign < 0:
                            for r in range(3):
                                d[r] = -d[r]
                            nu[0] = -nu[0]
                            nu[1] = -nu[1]
                        npts = _face(GF, GT, t, k, nn, fnorm, sc, tabs, tolT, d, nu, E, rest, mode, Tw, pts)
                        if npts < 0:
                            failed = True
                            break
                        if npts < 3:
                            continue
                        _plane_basis(d, u, v)
                        for p in range(npts):
                            xs[p] = pts[p, 0] * u[0] + pts[p, 1] * u[1] + pts[p, 2] * u[2]
                            ys[p] = pts[p, 0] * v[0] + pts[p, 1] * v[1] + pts[p, 2] * v[2]
                        h = _hull2(xs, ys, npts, order, hull, tol_len)
                        if h < 3:
                            continue
                        area, perim = _area_perimeter(xs, ys, hull, h)
                        if area <= 0.5 * THIN_REL * sc * perim:  # thinner than THIN_REL * sc: an edge or a vertex
                            continue
                        off = 0.0
                        for q in range(h):
                            p = hull[q]
                            off += pts[p, 0] * d[0] + pts[p, 1] * d[1] + pts[p, 2] * d[2]
                        off /= h
                        # a plane found before: the same face (a supporting plane touches F in one face);
                        # with tolerances a candidate may see part of it, so keep the hull of both
                        # (the same plane: every corner of each copy within tol_len of the other's plane;
                        # distinct facets can be parallel to 1e-6 rad, so normals alone do not tell)
                        g_dup = -1
                        for g in range(nf):
                            dot = normals[s, g, 0] * d[0] + normals[s, g, 1] * d[1] + normals[s, g, 2] * d[2]
                            if dot < 1.0 - 1e-10 or abs(offsets[s, g] - off) > 10.0 * tol_len:
                                continue
                            same = True
                            for q in range(h):
                                p = hull[q]
                                if (
                                    abs(
                                        pts[p, 0] * normals[s, g, 0]
                                        + pts[p, 1] * normals[s, g, 1]
                                        + pts[p, 2] * normals[s, g, 2]
                                        - offsets[s, g]
                                    )
                                    > tol_len
                                ):
                                    same = False
                            for q in range(pn[s, g]):
                                if (
                                    abs(ppts[g, q, 0] * d[0] + ppts[g, q, 1] * d[1] + ppts[g, q, 2] * d[2] - off)
                                    > tol_len
                                ):
                                    same = False
                            if same:
                                g_dup = g
                                break
                        if g_dup >= 0:
                            npm = 0
                            for q in range(pn[s, g_dup]):
                                for r in range(3):
                                    mp[npm, r] = ppts[g_dup, q, r]
                                npm += 1
                            for q in range(h):
                                for r in range(3):
                                    mp[npm, r] = pts[hull[q], r]
                                npm += 1
                            for q in range(npm):
                                xs[q] = mp[q, 0] * u[0] + mp[q, 1] * u[1] + mp[q, 2] * u[2]
                                ys[q] = mp[q, 0] * v[0] + mp[q, 1] * v[1] + mp[q, 2] * v[2]
                            h2 = _hull2(xs, ys, npm, order, hull, tol_len)
                            if h2 > POLY_MAX or used - pn[s, g_dup] + h2 > pflat.shape[1]:
                                failed = True
                                break
                            areas[g_dup], _ = _area_perimeter(xs, ys, hull, h2)
                            used += h2 - pn[s, g_dup]
                            pn[s, g_dup] = h2
                            for q in range(h2):
                                for r in range(3):
                                    ppts[g_dup, q, r] = mp[hull[q], r]
                            continue
                        if h > POLY_MAX or nf >= FMAX or used + h > pflat.shape[1]:
                            failed = True
                            break
                        normals[s, nf, 0] = d[0]
                        normals[s, nf, 1] = d[1]
                        normals[s, nf, 2] = d[2]
                        offsets[s, nf] = off
                        areas[nf] = area
                        pn[s, nf] = h
                        used += h
                        for q in range(h):
                            p = hull[q]
                            ppts[nf, q, 0] = pts[p, 0]
                            ppts[nf, q, 1] = pts[p, 1]
                            ppts[nf, q, 2] = pts[p, 2]
                        nf += 1
                    if failed:
                        break
                # next subset (lexicographic combinations of size `size` from nn)
                q = size - 1
                while q >= 0 and idx[q] == nn - size + q:
                    q -= 1
                if q < 0:
                    break
                idx[q] += 1
                for r in range(q + 1, size):
                    idx[r] = idx[r - 1] + 1
        if failed:
            status[s] = STATUS_FAILED
            nfac[s] = 0
            continue
        nfac[s] = nf
        # ------------------------------------------------------------ vertices
        nv = _vertices(ppts, pn[s], nf, tol_len, allp, allx, uniq_of, verts[s])
        if nv < 0:
            status[s] = STATUS_FAILED
            nfac[s] = 0
            continue
        nvert[s] = nv
        tot = 0
        vol = 0.0
        for g in range(nf):
            for _ in range(pn[s, g]):
                pflat[s, tot] = uniq_of[tot]
                tot += 1
            vol += offsets[s, g] * areas[g] / 3.0
        volume[s] = vol
        total_area = 0.0
        for g in range(nf):
            total_area += areas[g]
        if nf < 4 or vol <= 10.0 * tol_len * total_area:  # thinner than ~30 tol_len: flat
            status[s] = STATUS_DEGENERATE
        elif not _watertight(pflat[s], pn[s], nf, nv, ekeys):
            status[s] = STATUS_FAILED  # a facet is missing or malformed: the caller's brute force rebuilds it
        else:
            status[s] = STATUS_OK


@njit()
def _candidate(GF, GT, fnorm, typ, size, idx, d, nu, M4, M5, n4, n5):
    """The candidate (d, nu) of the columns idx[:size]: a pair (size 2, nu = 0), a triple on torque
    row typ - 1 (size 3) or a quadruple on both rows (size 4); (d, -nu) is orthogonal to the
    columns (force, the torque rows used). False when the columns are dependent or d vanishes."""
    if size == 2:
        a = idx[0]
        b = idx[1]
        d[0] = GF[1, a] * GF[2, b] - GF[2, a] * GF[1, b]
        d[1] = GF[2, a] * GF[0, b] - GF[0, a] * GF[2, b]
        d[2] = GF[0, a] * GF[1, b] - GF[1, a] * GF[0, b]
        nd = np.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
        if nd <= 1e-12 * fnorm[a] * fnorm[b] or nd == 0.0:
            return False
        for r in range(3):
            d[r] /= nd
        nu[0] = 0.0
        nu[1] = 0.0
        return True
    M = M4 if size == 3 else M5
    n = n4 if size == 3 else n5
    rows = size - 2  # torque rows in the normal: typ - 1 alone (triples) or 0 and 1 (quadruples)
    prod = 1.0
    for q in range(size):
        i = idx[q]
        norm2 = fnorm[i] ** 2
        for r in range(3):
            M[q, r] = GF[r, i]
        for c in range(rows):
            j = typ - 1 if size == 3 else c
            M[q, 3 + c] = GT[j, i]
            norm2 += GT[j, i] ** 2
        prod *= np.sqrt(norm2)
    if size == 3:
        _normal4(M, n)
    else:
        _normal5(M, n)
    nn = 0.0
    for r in range(size + 1):
        nn += n[r] ** 2
    nn = np.sqrt(nn)
    nd = np.sqrt(n[0] ** 2 + n[1] ** 2 + n[2] ** 2)
    if nn <= 1e-12 * prod or nd <= 1e-12 * nn or nd == 0.0:
        return False
    for r in range(3):
        d[r] = n[r] / nd
    nu[0] = 0.0
    nu[1] = 0.0
    for c in range(rows):
        nu[typ - 1 if size == 3 else c] = -n[3 + c] / nd
    return True


@njit()
def _vertices(ppts, pn, nf, tol_len, allp, allx, uniq_of, verts):
    """The distinct corners of the nf facet polygons ppts[f, :pn[f]] (within tol_len) into verts;
    uniq_of maps each polygon corner, in order, to its vertex. Returns the count, -1 if verts is full."""
    tot = 0
    for g in range(nf):
        for q in range(pn[g]):
            for r in range(3):
                allp[tot, r] = ppts[g, q, r]
            allx[tot] = ppts[g, q, 0]
            tot += 1
    srt = np.argsort(allx[:tot])
    nv = 0
    for ii in range(tot):  # in order of x: a duplicate is among the last vertices within tol_len in x
        p = srt[ii]
        found = -1
        j = nv - 1
        while j >= 0 and verts[j, 0] >= allp[p, 0] - tol_len:
            if (
                abs(verts[j, 1] - allp[p, 1]) <= tol_len
                and abs(verts[j, 2] - allp[p, 2]) <= tol_len
                and abs(verts[j, 0] - allp[p, 0]) <= tol_len
            ):
                found = j
                break
            j -= 1
        if found < 0:
            if nv >= verts.shape[0]:
                return -1
            for r in range(3):
                verts[nv, r] = allp[p, r]
            found = nv
            nv += 1
        uniq_of[p] = found
    return nv


@njit()
def _watertight(flat, pn, nf, nv, keys):
    """Every directed edge a->b of the facet polygons has exactly one reverse b->a, and none is
    repeated: the facets close up into the boundary of a polytope. Since each facet is a face of
    F (by construction), a closed surface of them is F's whole boundary: this certifies the set."""
    nk = 0
    tot = 0
    for f in range(nf):
        m = pn[f]
        for q in range(m):
            a = flat[tot + q]
            b = flat[tot + (q + 1) % m]
            if a == b:
                return False
            keys[nk] = a * nv + b
            nk += 1
        tot += m
    ks = np.sort(keys[:nk])
    for q in range(1, nk):
        if ks[q] == ks[q - 1]:
            return False
    for q in range(nk):
        a = ks[q] // nv
        b = ks[q] % nv
        rev = b * nv + a
        lo = 0
        hi = nk - 1
        found = False
        while lo <= hi:
            mid = (lo + hi) // 2
            if ks[mid] == rev:
                found = True
                break
            if ks[mid] < rev:
                lo = mid + 1
            else:
                hi = mid - 1
        if not found:
            return False
    return True


@njit()
def pack_chunk(nfac, normals, offsets, pn, pflat, nvert, verts):
    """Compact the padded outputs of :func:`sets_chunk`; also every sample's edges.

    Returns ``(vertices (V, 3), normals (F, 3), offsets (F,), polygon corners (FV,) with their
    counts per facet (F,), edges (E, 2) local vertex indices, edge counts per sample (N,))``.
    """
    N = nfac.shape[0]
    V = 0
    F = 0
    FV = 0
    for s in range(N):
        V += nvert[s]
        F += nfac[s]
        for f in range(nfac[s]):
            FV += pn[s, f]
    vo = np.empty((V, 3))
    no = np.empty((F, 3))
    oo = np.empty(F)
    fvo = np.empty(FV, np.int64)
    pno = np.empty(F, np.int64)
    eo = np.empty((FV, 2), np.int64)
    ne = np.zeros(N, np.int64)
    iv = 0
    jf = 0
    jv = 0
    je = 0
    keys = np.empty(pflat.shape[1], np.int64)
    for s in range(N):
        for i in range(nvert[s]):
            vo[iv, 0] = verts[s, i, 0]
            vo[iv, 1] = verts[s, i, 1]
            vo[iv, 2] = verts[s, i, 2]
            iv += 1
        nv = nvert[s]
        tot = 0
        nk = 0
        for f in range(nfac[s]):
            no[jf, 0] = normals[s, f, 0]
            no[jf, 1] = normals[s, f, 1]
            no[jf, 2] = normals[s, f, 2]
            oo[jf] = offsets[s, f]
            m = pn[s, f]
            pno[jf] = m
            for q in range(m):
                a = pflat[s, tot + q]
                b = pflat[s, tot + (q + 1) % m]
                fvo[jv] = a
                jv += 1
                if a != b:
                    keys[nk] = min(a, b) * nv + max(a, b)
                    nk += 1
            tot += m
            jf += 1
        ks = np.sort(keys[:nk])
        for q in range(nk):
            if q == 0 or ks[q] != ks[q - 1]:
                eo[je, 0] = ks[q] // nv
                eo[je, 1] = ks[q] % nv
                je += 1
                ne[s] += 1
    return vo, no, oo, fvo, pno, eo[:je].copy(), ne


@njit()
def support_dual(C, t, D, out):
    """Exact support function by LP duality, without the set: out[s, q] = max d_q.C_F a over
    a in [0, 1]^n with |C_T a| <= t, = min over mu of sum_i max(0, f_i.d - mu.tau_i) + t.|mu|.

    The minimum of this convex piecewise-linear function is attained at a vertex of the
    arrangement of its break lines and the axes (k = 2), or at a breakpoint or 0 (k = 1), all of
    which are evaluated. C (N, 3 + k, n), t (k,), D (M, 3) unit directions, out (N, M).
    """
    N = C.shape[0]
    k = C.shape[1] - 3
    n = C.shape[2]
    M = D.shape[0]
    r0 = np.empty(n)
    la = np.empty((n + 2, 3))
    for s in range(N):
        for q in range(M):
            for i in range(n):
                r0[i] = C[s, 0, i] * D[q, 0] + C[s, 1, i] * D[q, 1] + C[s, 2, i] * D[q, 2]
            if k == 0:
                h = 0.0
                for i in range(n):
                    h += max(r0[i], 0.0)
                out[s, q] = h
                continue
            if k == 1:
                best = np.inf
                for b in range(n + 1):
                    if b == n:
                        mu = 0.0
                    else:
                        tau = C[s, 3, b]
                        if tau == 0.0:
                            continue
                        mu = r0[b] / tau
                    val = t[0] * abs(mu)
                    for i in range(n):
                        val += max(0.0, r0[i] - mu * C[s, 3, i])
                    best = min(best, val)
                out[s, q] = best
                continue
            nl = 0
            for i in range(n):
                if C[s, 3, i] != 0.0 or C[s, 4, i] != 0.0:
                    la[nl, 0] = C[s, 3, i]
                    la[nl, 1] = C[s, 4, i]
                    la[nl, 2] = r0[i]
                    nl += 1
            la[nl, 0] = 1.0
            la[nl, 1] = 0.0
            la[nl, 2] = 0.0
            la[nl + 1, 0] = 0.0
            la[nl + 1, 1] = 1.0
            la[nl + 1, 2] = 0.0
            nl += 2
            best = np.inf
            for p in range(nl):
                for p2 in range(p + 1, nl):
                    det = la[p, 0] * la[p2, 1] - la[p, 1] * la[p2, 0]
                    if det == 0.0:
                        continue
                    m0 = (la[p, 2] * la[p2, 1] - la[p, 1] * la[p2, 2]) / det
                    m1 = (la[p, 0] * la[p2, 2] - la[p, 2] * la[p2, 0]) / det
                    val = t[0] * abs(m0) + t[1] * abs(m1)
                    for i in range(n):
                        val += max(0.0, r0[i] - m0 * C[s, 3, i] - m1 * C[s, 4, i])
                    best = min(best, val)
            out[s, q] = best


@njit()
def support_vertices(vstart, V, sel, D, out):
    """out[k, q] = max over the vertices V[vstart[s]:vstart[s+1]] of sample s = sel[k] of D[q].v
    (NaN if it has none)."""
    M = D.shape[0]
    for k in range(sel.shape[0]):
        s = sel[k]
        for q in range(M):
            best = -np.inf
            for i in range(vstart[s], vstart[s + 1]):
                best = max(best, V[i, 0] * D[q, 0] + V[i, 1] * D[q, 1] + V[i, 2] * D[q, 2])
            out[k, q] = best if vstart[s + 1] > vstart[s] else np.nan


@njit()
def cone_max(vstart, V, fstart, Nrm, Off, estart, Ed, scale, sel, D, P1, P2, alpha, out):
    """Largest d.F over F within the cone |p1.F| <= alpha d.F, |p2.F| <= alpha d.F.

    The maximum sits at a vertex of (F cut by the cone): the origin (value 0, always feasible),
    a vertex of F inside the cone, a crossing of an edge of F with a face plane of the cone,
    or the exit point of an edge ray of the cone through a facet of F; all are evaluated (an
    edge whose two ends are below the best value so far cannot cross higher, and is skipped).
    vstart/fstart/estart (N + 1,) index V (vertices), Nrm/Off (facets), Ed (edges, as vertex
    indices local to each sample); sel (K,) the samples to evaluate; D, P1, P2 (M, 3); out (K, M).
    """
    M = D.shape[0]
    a = np.empty(V.shape[0] + 1)
    for k in range(sel.shape[0]):
        s = sel[k]
        v0 = vstart[s]
        v1 = vstart[s + 1]
        if v1 == v0:
            for q in range(M):
                out[k, q] = np.nan
            continue
        tol = REL_TOL * scale[s]
        for q in range(M):
            d0 = D[q, 0]
            d1 = D[q, 1]
            d2 = D[q, 2]
            best = 0.0
            for i in range(v0, v1):
                ai = V[i, 0] * d0 + V[i, 1] * d1 + V[i, 2] * d2
                a[i - v0] = ai
                if ai <= best:
                    continue
                b1 = V[i, 0] * P1[q, 0] + V[i, 1] * P1[q, 1] + V[i, 2] * P1[q, 2]
                b2 = V[i, 0] * P2[q, 0] + V[i, 1] * P2[q, 1] + V[i, 2] * P2[q, 2]
                if abs(b1) <= alpha * ai + tol and abs(b2) <= alpha * ai + tol:
                    best = ai
            for s1 in (-1.0, 1.0):
                for s2 in (-1.0, 1.0):
                    r0 = d0 + alpha * (s1 * P1[q, 0] + s2 * P2[q, 0])
                    r1 = d1 + alpha * (s1 * P1[q, 1] + s2 * P2[q, 1])
                    r2 = d2 + alpha * (s1 * P1[q, 2] + s2 * P2[q, 2])
                    step = np.inf
                    for f in range(fstart[s], fstart[s + 1]):
                        dn = Nrm[f, 0] * r0 + Nrm[f, 1] * r1 + Nrm[f, 2] * r2
                        if dn > 0.0:
                            step = min(step, max(Off[f], 0.0) / dn)
                            if step <= best:  # the exit only comes earlier: no gain from this ray
                                break
                    if np.isfinite(step):
                        best = max(best, step)  # d.r = 1
            for e in range(estart[s], estart[s + 1]):
                ia = Ed[e, 0]
                ib = Ed[e, 1]
                if a[ia] <= best and a[ib] <= best:
                    continue
                xa0 = V[v0 + ia, 0]
                xa1 = V[v0 + ia, 1]
                xa2 = V[v0 + ia, 2]
                xb0 = V[v0 + ib, 0]
                xb1 = V[v0 + ib, 1]
                xb2 = V[v0 + ib, 2]
                pa1 = xa0 * P1[q, 0] + xa1 * P1[q, 1] + xa2 * P1[q, 2]
                pb1 = xb0 * P1[q, 0] + xb1 * P1[q, 1] + xb2 * P1[q, 2]
                pa2 = xa0 * P2[q, 0] + xa1 * P2[q, 1] + xa2 * P2[q, 2]
                pb2 = xb0 * P2[q, 0] + xb1 * P2[q, 1] + xb2 * P2[q, 2]
                for face in range(4):
                    sg = 1.0 if face % 2 == 0 else -1.0
                    if face < 2:  # the plane sg p1.x = alpha d.x
                        ga = sg * pa1 - alpha * a[ia]
                        gb = sg * pb1 - alpha * a[ib]
                    else:
                        ga = sg * pa2 - alpha * a[ia]
                        gb = sg * pb2 - alpha * a[ib]
                    if ga * gb >= 0.0:
                        continue
                    lam = ga / (ga - gb)
                    ax = a[ia] + lam * (a[ib] - a[ia])
                    if ax <= best:
                        continue
                    b1 = pa1 + lam * (pb1 - pa1)
                    b2 = pa2 + lam * (pb2 - pa2)
                    if abs(b1) <= alpha * ax + tol and abs(b2) <= alpha * ax + tol:
                        best = ax
            out[k, q] = best
