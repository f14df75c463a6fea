"""The compiled muscle-path kernel: wrapping of one segment and a whole path, one posture at a time.

:mod:`thumbopt.model.wrapping` (the wrap geometry and its rules) and :mod:`thumbopt.model.paths`
(how a path is built from points and wrap objects, and its moment arms) describe the method;
this module is its one implementation, compiled by numba (one file, so that numba's cache never
holds a stale helper): scalar functions per segment (:func:`wrap_segment`, :func:`could_wrap`)
and :func:`evaluate_path`, the loop over postures that builds each posture's path exactly as the
numpy implementation it replaced did (same candidates, the same choice among them, the same
passes), in scalar arithmetic. Nothing here allocates per posture: the work arrays are made once
per call.

Wrap kinds: :data:`CYLINDER`, :data:`SPHERE`, :data:`ELLIPSOID`; a quadrant is an axis (0, 1, 2,
or -1 for ``all``) and a sign (+1 or -1). Statuses: ``NO_WRAP``, ``INSIDE``, ``WRAPPED``,
``MANDATORY`` (as :mod:`thumbopt.model.wrapping`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from thumbopt._jit import njit

NO_WRAP = 0
INSIDE = 1
WRAPPED = 2
MANDATORY = 3

CYLINDER = 0
SPHERE = 1
ELLIPSOID = 2

POINT_FIXED = 0
POINT_CONDITIONAL = 1
POINT_MOVING = 2

_TWO_PI = 2.0 * math.pi
_GL_X, _GL_W = np.polynomial.legendre.leggauss(24)
#: Gauss-Legendre nodes and weights on [0, 1] for elliptic arc lengths.
GL_X = 0.5 * (_GL_X + 1.0)
GL_W = 0.5 * _GL_W

_OPTS: dict[str, Any] = dict(nogil=True, error_model="numpy")
_INLINE = dict(_OPTS, inline="always")


@njit(nrt=False, **_INLINE)
def _dsign(x):
    """SIMM's DSIGN: +1 for x >= 0, -1 otherwise."""
    return 1 if x >= 0.0 else -1


@njit(nrt=False, **_INLINE)
def _norm3(x, y, z):
    return math.sqrt(x * x + y * y + z * z)


@njit(nrt=False, **_OPTS)
def _windings(x1, y1, x2, y2, r, a1, a2, D, s1, s2):
    """Both windings (index 0: w = +1, 1: w = -1) of the shortest path around a circle of radius r
    (centre 0) in a plane: tangent angles a1, a2, arc angle D in [0, 2 pi), straight lengths s1, s2
    (each a (2,) array, filled)."""
    rho1 = math.hypot(x1, y1)
    rho2 = math.hypot(x2, y2)
    th1 = math.atan2(y1, x1)
    th2 = math.atan2(y2, x2)
    b1 = math.acos(min(max(r / rho1, -1.0), 1.0))
    b2 = math.acos(min(max(r / rho2, -1.0), 1.0))
    l1 = math.sqrt(max(rho1 * rho1 - r * r, 0.0))
    l2 = math.sqrt(max(rho2 * rho2 - r * r, 0.0))
    for i in range(2):
        w = 1.0 if i == 0 else -1.0
        a1[i] = th1 + w * b1
        a2[i] = th2 - w * b2
        D[i] = (w * (a2[i] - a1[i])) % _TWO_PI
        s1[i] = l1
        s2[i] = l2


@njit(nrt=False, **_INLINE)
def _shorter(l0, l1):
    """np.argmin of (l0, l1): the first of equal values, the first NaN."""
    if l0 != l0:
        return 0
    return 1 if (l1 < l0 or l1 != l1) else 0


@njit(nrt=False, **_INLINE)
def _choose(shorter, ok0, ok1):
    """The winding whose arc lies on the active side, or the shorter one."""
    if ok0 and not ok1:
        return 0
    if ok1 and not ok0:
        return 1
    return shorter


@njit(nrt=False, **_OPTS)
def could_wrap(kind, ax, ay, az, bx, by, bz, radius, length, dx, dy, dz, axis, sign):
    """Could the segment a -> b (wrap frame) wrap: exactly the segments whose status would be
    WRAPPED or MANDATORY before the tangent-point tests (a cheap exact pre-filter)."""
    if kind != CYLINDER:
        if kind == SPHERE:
            sx, sy, sz = radius, radius, radius
        else:
            sx, sy, sz = dx, dy, dz
        pax, pay, paz = ax / sx, ay / sy, az / sz
        pbx, pby, pbz = bx / sx, by / sy, bz / sz
        ux, uy, uz = pbx - pax, pby - pay, pbz - paz
        uu = ux * ux + uy * uy + uz * uz
        t = -(pax * ux + pay * uy + paz * uz) / uu if uu > 1e-30 else 0.5
        nx, ny, nz = pax + t * ux, pay + t * uy, paz + t * uz
        inside = (pax * pax + pay * pay + paz * paz < 1.0) or (pbx * pbx + pby * pby + pbz * pbz < 1.0)
        cuts = (nx * nx + ny * ny + nz * nz < 1.0) and (t > 0.0) and (t < 1.0)
        return (not inside) and cuts
    r = radius
    half = 0.5 * length
    beyond = ((az > half) and (bz > half)) or ((az < -half) and (bz < -half))
    inside = (ax**2 + ay**2 < r * r) or (bx**2 + by**2 < r * r)
    ux, uy, uz = bx - ax, by - ay, bz - az
    uu = ux**2 + uy**2
    t = -(ax * ux + ay * uy) / uu if uu > 1e-30 else 0.5
    nx, ny, nz = ax + t * ux, ay + t * uy, az + t * uz
    hits = (nx**2 + ny**2 < r * r) and (t > 0.0) and (t < 1.0)
    if axis < 0:
        ok = hits
    else:
        pa = ax if axis == 0 else ay if axis == 1 else az
        pb = bx if axis == 0 else by if axis == 1 else bz
        pn = nx if axis == 0 else ny if axis == 1 else nz
        s1, s2 = _dsign(pa), _dsign(pb)
        either = (s1 == sign) or (s2 == sign)
        crossing = (s1 != s2) and (_dsign(pn) != sign)
        ok = (hits or crossing) if either else True
    return ok and (not inside) and (not beyond)


@njit(nrt=False, **_OPTS)
def _cylinder(p1, p2, r, length, axis, sign, t1, t2, work):
    """Wrap p1 -> p2 over a cylinder of radius r along the local z axis, centred at z = 0: the
    status; the tangent points t1, t2 (3,) and the surface length (returned) where it wraps."""
    a1, a2, D, s1, s2 = work[0], work[1], work[2], work[3], work[4]
    rho1 = math.hypot(p1[0], p1[1])
    rho2 = math.hypot(p2[0], p2[1])
    inside = (rho1 < r) or (rho2 < r)
    ux, uy = p2[0] - p1[0], p2[1] - p1[1]
    uu = ux**2 + uy**2
    t12 = -(p1[0] * ux + p1[1] * uy) / uu if uu > 1e-30 else 0.5
    nx = p1[0] + t12 * ux
    ny = p1[1] + t12 * uy
    nz = p1[2] + t12 * (p2[2] - p1[2])
    hits = (math.hypot(nx, ny) < r) and (t12 > 0.0) and (t12 < 1.0)
    if axis < 0:
        status = MANDATORY if hits else NO_WRAP
    else:
        q1 = p1[axis]
        q2 = p2[axis]
        qn = nx if axis == 0 else ny if axis == 1 else nz
        e1, e2 = _dsign(q1), _dsign(q2)
        either = (e1 == sign) or (e2 == sign)
        crossing = (e1 != e2) and (_dsign(qn) != sign)
        status = (MANDATORY if hits else (WRAPPED if crossing else NO_WRAP)) if either else WRAPPED
    if inside:
        status = INSIDE
    for i in range(3):
        t1[i] = np.nan
        t2[i] = np.nan
    if status < WRAPPED:
        return status, 0.0
    _windings(p1[0], p1[1], p2[0], p2[1], r, a1, a2, D, s1, s2)
    dz = p2[2] - p1[2]
    H0 = s1[0] + r * D[0] + s2[0]
    H1 = s1[1] + r * D[1] + s2[1]
    tot0 = math.sqrt(H0 * H0 + dz * dz)
    tot1 = math.sqrt(H1 * H1 + dz * dz)
    k = _shorter(tot0, tot1)
    if axis >= 0:
        m0 = a1[0] + D[0] / 2.0
        m1 = a1[1] - D[1] / 2.0
        c0 = r * math.cos(m0) if axis == 0 else r * math.sin(m0) if axis == 1 else 0.0
        c1 = r * math.cos(m1) if axis == 0 else r * math.sin(m1) if axis == 1 else 0.0
        k = _choose(k, _dsign(c0) == sign, _dsign(c1) == sign)
    Hk = H0 if k == 0 else H1
    z1 = p1[2] + dz * s1[k] / Hk
    z2 = p1[2] + dz * (s1[k] + r * D[k]) / Hk
    half = 0.5 * length
    if ((z1 < -half) or (z1 > half)) and ((z2 < -half) or (z2 > half)):
        return NO_WRAP, 0.0
    t1[0], t1[1], t1[2] = r * math.cos(a1[k]), r * math.sin(a1[k]), z1
    t2[0], t2[1], t2[2] = r * math.cos(a2[k]), r * math.sin(a2[k]), z2
    return status, r * D[k] * math.sqrt(1.0 + (dz / Hk) ** 2)


@njit(nrt=False, **_OPTS)
def _unit_cut(ax, ay, az, bx, by, bz):
    """For a -> b scaled to the unit sphere: the status (INSIDE, MANDATORY or NO_WRAP)."""
    ux, uy, uz = bx - ax, by - ay, bz - az
    uu = ux * ux + uy * uy + uz * uz
    t = -(ax * ux + ay * uy + az * uz) / uu if uu > 1e-30 else 0.5
    nx, ny, nz = ax + t * ux, ay + t * uy, az + t * uz
    if (ax * ax + ay * ay + az * az < 1.0) or (bx * bx + by * by + bz * bz < 1.0):
        return INSIDE
    if (nx * nx + ny * ny + nz * nz < 1.0) and (t > 0.0) and (t < 1.0):
        return MANDATORY
    return NO_WRAP


@njit(nrt=False, **_OPTS)
def _sphere(p1, p2, r, axis, sign, t1, t2, work):
    """Wrap p1 -> p2 over a sphere of radius r at the origin (great-circle path)."""
    a1, a2, D, s1, s2 = work[0], work[1], work[2], work[3], work[4]
    for i in range(3):
        t1[i] = np.nan
        t2[i] = np.nan
    status = _unit_cut(p1[0] / r, p1[1] / r, p1[2] / r, p2[0] / r, p2[1] / r, p2[2] / r)
    if status < WRAPPED:
        return status, 0.0
    n1 = _norm3(p1[0], p1[1], p1[2])
    e1x, e1y, e1z = p1[0] / n1, p1[1] / n1, p1[2] / n1
    cx = p1[1] * p2[2] - p1[2] * p2[1]
    cy = p1[2] * p2[0] - p1[0] * p2[2]
    cz = p1[0] * p2[1] - p1[1] * p2[0]
    nn = _norm3(cx, cy, cz)
    if nn > 1e-12:
        d = max(nn, 1e-300)
        nx, ny, nz = cx / d, cy / d, cz / d
    else:  # the centre on the segment's line: any plane through the line
        hx, hy, hz = (1.0, 0.0, 0.0) if abs(e1x) < 0.9 else (0.0, 1.0, 0.0)
        fx = e1y * hz - e1z * hy
        fy = e1z * hx - e1x * hz
        fz = e1x * hy - e1y * hx
        fn = _norm3(fx, fy, fz)
        nx, ny, nz = fx / fn, fy / fn, fz / fn
    e2x = ny * e1z - nz * e1y
    e2y = nz * e1x - nx * e1z
    e2z = nx * e1y - ny * e1x
    x1 = n1
    x2 = p2[0] * e1x + p2[1] * e1y + p2[2] * e1z
    y2 = p2[0] * e2x + p2[1] * e2y + p2[2] * e2z
    _windings(x1, 0.0, x2, y2, r, a1, a2, D, s1, s2)
    tot0 = s1[0] + r * D[0] + s2[0]
    tot1 = s1[1] + r * D[1] + s2[1]
    k = _shorter(tot0, tot1)
    if axis >= 0:
        e1a = e1x if axis == 0 else e1y if axis == 1 else e1z
        e2a = e2x if axis == 0 else e2y if axis == 1 else e2z
        m0 = a1[0] + D[0] / 2.0
        m1 = a1[1] - D[1] / 2.0
        k = _choose(
            k,
            _dsign(r * (math.cos(m0) * e1a + math.sin(m0) * e2a)) == sign,
            _dsign(r * (math.cos(m1) * e1a + math.sin(m1) * e2a)) == sign,
        )
    c1, sn1 = math.cos(a1[k]), math.sin(a1[k])
    c2, sn2 = math.cos(a2[k]), math.sin(a2[k])
    t1[0], t1[1], t1[2] = r * (c1 * e1x + sn1 * e2x), r * (c1 * e1y + sn1 * e2y), r * (c1 * e1z + sn1 * e2z)
    t2[0], t2[1], t2[2] = r * (c2 * e1x + sn2 * e2x), r * (c2 * e1y + sn2 * e2y), r * (c2 * e1z + sn2 * e2z)
    return status, r * D[k]


@njit(nrt=False, **_OPTS)
def _planar_ellipse(p1, p2, dims, psi, n0, m0, axis, sign, T1, T2, work):
    """Wrap in the plane through p1, p2 with normal cos(psi) n0 + sin(psi) m0: the total length
    (inf where the plane misses the ellipsoid), the surface length, the tangent points T1, T2 (3,)
    (filled) and whether the plane cuts the ellipsoid."""
    a1, a2, D, s1, s2 = work[0], work[1], work[2], work[3], work[4]
    Ax, Ay, Az = 1.0 / (dims[0] * dims[0]), 1.0 / (dims[1] * dims[1]), 1.0 / (dims[2] * dims[2])
    cp, sp = math.cos(psi), math.sin(psi)
    nx, ny, nz = cp * n0[0] + sp * m0[0], cp * n0[1] + sp * m0[1], cp * n0[2] + sp * m0[2]
    ex, ey, ez = p2[0] - p1[0], p2[1] - p1[1], p2[2] - p1[2]
    en = _norm3(ex, ey, ez)
    e1x, e1y, e1z = ex / en, ey / en, ez / en
    e2x = ny * e1z - nz * e1y
    e2y = nz * e1x - nx * e1z
    e2z = nx * e1y - ny * e1x
    Q11 = e1x * (e1x * Ax) + e1y * (e1y * Ay) + e1z * (e1z * Az)
    Q12 = e1x * (e2x * Ax) + e1y * (e2y * Ay) + e1z * (e2z * Az)
    Q22 = e2x * (e2x * Ax) + e2y * (e2y * Ay) + e2z * (e2z * Az)
    l1 = e1x * (p1[0] * Ax) + e1y * (p1[1] * Ay) + e1z * (p1[2] * Az)
    l2 = e2x * (p1[0] * Ax) + e2y * (p1[1] * Ay) + e2z * (p1[2] * Az)
    k0 = p1[0] * (p1[0] * Ax) + p1[1] * (p1[1] * Ay) + p1[2] * (p1[2] * Az)
    det = Q11 * Q22 - Q12 * Q12
    s0 = -(Q22 * l1 - Q12 * l2) / det
    t0 = -(-Q12 * l1 + Q11 * l2) / det
    rho2 = 1.0 - (k0 + l1 * s0 + l2 * t0)
    cuts = rho2 > 1e-14
    if not cuts:
        rho2 = 1.0
    tr = Q11 + Q22
    disc = math.sqrt(max((Q11 - Q22) ** 2 / 4.0 + Q12 * Q12, 0.0))
    lam1 = tr / 2.0 + disc
    lam2 = tr / 2.0 - disc
    ang = 0.5 * math.atan2(2.0 * Q12, Q11 - Q22)
    c, s = math.cos(ang), math.sin(ang)
    a_len = math.sqrt(rho2 / lam1)
    b_len = math.sqrt(rho2 / lam2)
    # p1 and p2 in the ellipse's own axes
    ss, tt = -s0, -t0  # (p1 - p1) . e1 - s0, (p1 - p1) . e2 - t0
    u1, v1 = c * ss + s * tt, -s * ss + c * tt
    ss = ex * e1x + ey * e1y + ez * e1z - s0
    tt = ex * e2x + ey * e2y + ez * e2z - t0
    u2, v2 = c * ss + s * tt, -s * ss + c * tt
    _windings(u1 / a_len, v1 / b_len, u2 / a_len, v2 / b_len, 1.0, a1, a2, D, s1, s2)
    tot, Sw, mid = work[5], work[6], work[7]
    for i in range(2):
        w = 1.0 if i == 0 else -1.0
        acc = 0.0
        for g in range(GL_X.size):
            tau = a1[i] + w * D[i] * GL_X[g]
            acc += math.sqrt((a_len * math.sin(tau)) ** 2 + (b_len * math.cos(tau)) ** 2) * GL_W[g]
        Sw[i] = D[i] * acc
        length = Sw[i]
        for end in range(2):
            tau = a1[i] if end == 0 else a2[i]
            uu, vv = a_len * math.cos(tau), b_len * math.sin(tau)
            sse, tte = c * uu - s * vv + s0, s * uu + c * vv + t0
            x = p1[0] + sse * e1x + tte * e2x
            y = p1[1] + sse * e1y + tte * e2y
            z = p1[2] + sse * e1z + tte * e2z
            if end == 0:
                length += _norm3(x - p1[0], y - p1[1], z - p1[2])
            else:
                length += _norm3(p2[0] - x, p2[1] - y, p2[2] - z)
        tot[i] = length
        if axis >= 0:
            tau = a1[i] + w * D[i] / 2.0
            uu, vv = a_len * math.cos(tau), b_len * math.sin(tau)
            sse, tte = c * uu - s * vv + s0, s * uu + c * vv + t0
            mid[i] = (
                p1[0] + sse * e1x + tte * e2x
                if axis == 0
                else p1[1] + sse * e1y + tte * e2y
                if axis == 1
                else p1[2] + sse * e1z + tte * e2z
            )
    best = _shorter(tot[0], tot[1])
    if axis >= 0:
        best = _choose(best, _dsign(mid[0]) == sign, _dsign(mid[1]) == sign)
    for end in range(2):
        tau = a1[best] if end == 0 else a2[best]
        uu, vv = a_len * math.cos(tau), b_len * math.sin(tau)
        sse, tte = c * uu - s * vv + s0, s * uu + c * vv + t0
        out = T1 if end == 0 else T2
        out[0] = p1[0] + sse * e1x + tte * e2x
        out[1] = p1[1] + sse * e1y + tte * e2y
        out[2] = p1[2] + sse * e1z + tte * e2z
    return (tot[best] if cuts else math.inf), Sw[best], cuts


@njit(nrt=False, **_OPTS)
def _ellipsoid(p1, p2, dims, axis, sign, t1, t2, work, grid, refine):
    """Wrap p1 -> p2 over an ellipsoid with semi-axes ``dims`` at the origin: the shortest path
    in one plane through the end points, minimized over the plane's angle (``grid`` angles, then
    ``refine`` golden-section steps); under a quadrant restriction the plane through the centre."""
    for i in range(3):
        t1[i] = np.nan
        t2[i] = np.nan
    status = _unit_cut(
        p1[0] / dims[0], p1[1] / dims[1], p1[2] / dims[2], p2[0] / dims[0], p2[1] / dims[1], p2[2] / dims[2]
    )
    if status < WRAPPED:
        return status, 0.0
    dx, dy, dz = p2[0] - p1[0], p2[1] - p1[1], p2[2] - p1[2]
    dn = _norm3(dx, dy, dz)
    dx, dy, dz = dx / dn, dy / dn, dz / dn
    hx, hy, hz = (1.0, 0.0, 0.0) if abs(dx) < 0.9 else (0.0, 1.0, 0.0)
    n0, m0, T1, T2 = work[8], work[9], work[10], work[11]
    n0[0], n0[1], n0[2] = dy * hz - dz * hy, dz * hx - dx * hz, dx * hy - dy * hx
    nn = _norm3(n0[0], n0[1], n0[2])
    n0[0], n0[1], n0[2] = n0[0] / nn, n0[1] / nn, n0[2] / nn
    m0[0], m0[1], m0[2] = dy * n0[2] - dz * n0[1], dz * n0[0] - dx * n0[2], dx * n0[1] - dy * n0[0]
    if axis >= 0:  # the plane through the centre (the sphere's great circle)
        cx = p1[1] * p2[2] - p1[2] * p2[1]
        cy = p1[2] * p2[0] - p1[0] * p2[2]
        cz = p1[0] * p2[1] - p1[1] * p2[0]
        psi = math.atan2(cx * m0[0] + cy * m0[1] + cz * m0[2], cx * n0[0] + cy * n0[1] + cz * n0[2])
    else:
        h = math.pi / grid
        best_psi = -math.pi / 2
        best_val = math.inf
        found = False
        for i in range(grid):
            ps = -math.pi / 2 + i * h
            v, _, _ = _planar_ellipse(p1, p2, dims, ps, n0, m0, axis, sign, T1, T2, work)
            if not found:
                best_val, best_psi, found = v, ps, True
            elif best_val == best_val and (v < best_val or v != v):  # np.argmin: first minimum, first NaN
                best_val, best_psi = v, ps
        lo = best_psi - h
        hi = best_psi + h
        gr = (math.sqrt(5.0) - 1.0) / 2.0
        xc = hi - gr * (hi - lo)
        xd = lo + gr * (hi - lo)
        fc, _, _ = _planar_ellipse(p1, p2, dims, xc, n0, m0, axis, sign, T1, T2, work)
        fd, _, _ = _planar_ellipse(p1, p2, dims, xd, n0, m0, axis, sign, T1, T2, work)
        for _ in range(refine):
            left = fc < fd
            if left:
                hi = xd
            else:
                lo = xc
            x_new = hi - gr * (hi - lo) if left else lo + gr * (hi - lo)
            f_new, _, _ = _planar_ellipse(p1, p2, dims, x_new, n0, m0, axis, sign, T1, T2, work)
            if left:
                xc, fc, xd, fd = x_new, f_new, xc, fc
            else:
                xc, fc, xd, fd = xd, fd, x_new, f_new
        psi = 0.5 * (lo + hi)
    tot, S, cuts = _planar_ellipse(p1, p2, dims, psi, n0, m0, axis, sign, T1, T2, work)
    if not (cuts and math.isfinite(tot)):
        return NO_WRAP, 0.0
    for i in range(3):
        t1[i] = T1[i]
        t2[i] = T2[i]
    return status, S


@njit(nrt=False, **_OPTS)
def wrap_segment(kind, p1, p2, radius, length, dims, axis, sign, t1, t2, work, grid, refine):
    """Wrap the segment p1 -> p2 (wrap frame, (3,) each) over one surface: ``(status, surface
    length)``, the tangent points in t1, t2 (NaN where it does not wrap). ``work``: (12, 3) floats
    (:func:`work_array`)."""
    if kind == CYLINDER:
        return _cylinder(p1, p2, radius, length, axis, sign, t1, t2, work)
    if kind == SPHERE:
        return _sphere(p1, p2, radius, axis, sign, t1, t2, work)
    return _ellipsoid(p1, p2, dims, axis, sign, t1, t2, work, grid, refine)


@njit(**_OPTS)
def wrap_segments(kind, p1, p2, radius, length, dims, axis, sign, grid, refine, status, t1, t2, surface):
    """:func:`wrap_segment` for K segments p1, p2 (K, 3), into status (K,), t1, t2 (K, 3), surface (K,)."""
    work = np.empty((12, 3))
    a = np.empty(3)
    b = np.empty(3)
    ta = np.empty(3)
    tb = np.empty(3)
    for k in range(p1.shape[0]):
        for i in range(3):
            a[i] = p1[k, i]
            b[i] = p2[k, i]
        st, s = wrap_segment(kind, a, b, radius, length, dims, axis, sign, ta, tb, work, grid, refine)
        status[k] = st
        surface[k] = s
        for i in range(3):
            t1[k, i] = ta[i]
            t2[k, i] = tb[i]


@njit(nrt=False, **_OPTS)
def _body_point(R, p, n, b, lx, ly, lz, x):
    """x = R_b l + p_b (posture n)."""
    for i in range(3):
        x[i] = R[n, b, i, 0] * lx + R[n, b, i, 1] * ly + R[n, b, i, 2] * lz + p[n, b, i]


@njit(nrt=False, **_OPTS)
def _point_jacobian(axis, centre, anc, n, b, x, jac, slot):
    """jac[slot, j] = axis_j x (x - centre_j) for the joints j between the base and body b, else 0."""
    nq = axis.shape[1]
    for j in range(nq):
        if anc[b, j]:
            ax, ay, az = axis[n, j, 0], axis[n, j, 1], axis[n, j, 2]
            dx, dy, dz = x[0] - centre[n, j, 0], x[1] - centre[n, j, 1], x[2] - centre[n, j, 2]
            jac[slot, j, 0] = ay * dz - az * dy
            jac[slot, j, 1] = az * dx - ax * dz
            jac[slot, j, 2] = ax * dy - ay * dx
        else:
            jac[slot, j, 0] = 0.0
            jac[slot, j, 1] = 0.0
            jac[slot, j, 2] = 0.0


@njit(nrt=False, **_OPTS)
def _stable_order(keys, order, M):
    """order[:M] = the indices of keys[:M] sorted by key, ties in index order (an insertion sort)."""
    for i in range(M):
        order[i] = i
    for i in range(1, M):
        v = order[i]
        kv = keys[v]
        j = i - 1
        while j >= 0 and keys[order[j]] > kv:
            order[j + 1] = order[j]
            j -= 1
        order[j + 1] = v


@njit(nrt=False, **_OPTS)
def evaluate_path(
    R,
    p,
    axis,
    centre,
    q,
    anc,
    pt_kind,
    pt_body,
    pt_loc,
    pt_coord,
    pt_lo,
    pt_hi,
    mov_index,
    mov_loc,
    mov_dloc,
    w_kind,
    w_body,
    w_R,
    w_t,
    w_first,
    w_last,
    w_radius,
    w_length,
    w_dims,
    w_axis,
    w_sign,
    owner,
    max_passes,
    grid,
    refine,
    L,
    r,
    wrapped,
    passes,
    pos,
    jac,
    active,
    key,
    surface,
    stale,
    k0,
    k1,
    Rw,
    pw,
    kk,
    order,
    valid,
    ls,
    cand_gw,
    x,
    a,
    b,
    ta,
    tb,
    best1,
    best2,
    before,
    work,
    c,
):
    """Length L (N,), moment arms r (N, nq) (``-dL/dq``), wrapped (N, W) and passes (N,) of one
    muscle's path at N postures (:class:`thumbopt.model.paths.MusclePath` has the method).

    Pose: R (N, B, 3, 3), p (N, B, 3) of the chain's bodies; axis, centre (N, nq, 3); q (N, nq);
    anc (B, nq): joints between the base and each body. Points (P): kind, body, location (P, 3),
    the coordinate and range of a conditional point, the moving points' locations and their
    derivatives (N, P_m, 3), (N, P_m, nq, 3) by ``mov_index`` (-1 for the others). Wraps (W): kind,
    body, rotation (W, 3, 3) and translation (W, 3) in the body, first and last point index of
    the range, radius, length, dimensions (W, 3), quadrant axis (-1: all) and sign. owner (M,):
    the wrap of each node (-1 for an original point), M = P + 2 W. The rest: work arrays
    (:func:`evaluate_paths` makes them); nothing here allocates, and it is compiled without
    reference counting.
    """
    N, nq = q.shape
    P = pt_kind.shape[0]
    W = w_kind.shape[0]
    M = P + 2 * W
    straight_path = M == P
    for n in range(N):
        # ---- the original points: positions, Jacobians, presence
        all_active = True
        for i in range(P):
            bi = pt_body[i]
            k = pt_kind[i]
            if k == POINT_MOVING:
                mi = mov_index[i]
                _body_point(R, p, n, bi, mov_loc[n, mi, 0], mov_loc[n, mi, 1], mov_loc[n, mi, 2], x)
            else:
                _body_point(R, p, n, bi, pt_loc[i, 0], pt_loc[i, 1], pt_loc[i, 2], x)
            for d in range(3):
                pos[i, d] = x[d]
            _point_jacobian(axis, centre, anc, n, bi, x, jac, i)
            if k == POINT_MOVING:
                mi = mov_index[i]
                for j in range(nq):
                    for d in range(3):
                        jac[i, j, d] += (
                            R[n, bi, d, 0] * mov_dloc[n, mi, j, 0]
                            + R[n, bi, d, 1] * mov_dloc[n, mi, j, 1]
                            + R[n, bi, d, 2] * mov_dloc[n, mi, j, 2]
                        )
            if k == POINT_CONDITIONAL:
                v = q[n, pt_coord[i]]
                active[i] = (v >= pt_lo[i]) and (v <= pt_hi[i])
            else:
                active[i] = True
            all_active = all_active and active[i]
            key[i] = float(i)
        for i in range(P, M):
            for d in range(3):
                pos[i, d] = np.nan
                for j in range(nq):
                    jac[i, j, d] = 0.0
            active[i] = False
            key[i] = 0.0
        for wi in range(W):
            surface[wi] = 0.0
            wrapped[n, wi] = False
            stale[wi] = True
            # the range: the first and last active original point within it
            k0[wi] = math.inf
            k1[wi] = -math.inf
            for i in range(w_first[wi], w_last[wi] + 1):
                if active[i]:
                    if k0[wi] == math.inf:
                        k0[wi] = float(i)
                    k1[wi] = float(i)
            # the wrap frame in the base frame
            bw = w_body[wi]
            for i in range(3):
                for j in range(3):
                    Rw[wi, i, j] = (
                        R[n, bw, i, 0] * w_R[wi, 0, j] + R[n, bw, i, 1] * w_R[wi, 1, j] + R[n, bw, i, 2] * w_R[wi, 2, j]
                    )
                pw[wi, i] = p[n, bw, i] + (
                    R[n, bw, i, 0] * w_t[wi, 0] + R[n, bw, i, 1] * w_t[wi, 1] + R[n, bw, i, 2] * w_t[wi, 2]
                )

        # ---- wrap each object on the current path until no tangent point moves
        used = 0
        for _ in range(max_passes if W > 1 else 1):
            any_stale = False
            for wi in range(W):
                any_stale = any_stale or stale[wi]
            if not any_stale:
                break
            used += 1
            for wi in range(W):
                if not stale[wi]:
                    continue
                stale[wi] = False
                i1 = P + 2 * wi
                i2 = i1 + 1
                for d in range(3):
                    before[d] = pos[i1, d]
                    before[3 + d] = pos[i2, d]
                # the path without this object's own tangent points, in order
                for i in range(M):
                    kk[i] = key[i] if (active[i] and i != i1 and i != i2) else math.inf
                _stable_order(kk, order, M)
                for s in range(M - 1):
                    ka, kb = kk[order[s]], kk[order[s + 1]]
                    oa, ob = owner[order[s]], owner[order[s + 1]]
                    valid[s] = (
                        math.isfinite(ka)
                        and math.isfinite(kb)
                        and ka >= k0[wi]
                        and kb <= k1[wi]
                        and not (oa == ob and oa >= 0)
                    )
                width = min(M - 1, (w_last[wi] - w_first[wi]) + 2 * (W - 1))
                start = 0
                for s in range(M - 1):
                    if valid[s]:
                        start = s
                        break
                # the window's nodes in the wrap frame
                for g in range(width + 1):
                    node = order[min(start + g, M - 1)]
                    for j in range(3):
                        ls[g, j] = (
                            (pos[node, 0] - pw[wi, 0]) * Rw[wi, 0, j]
                            + (pos[node, 1] - pw[wi, 1]) * Rw[wi, 1, j]
                            + (pos[node, 2] - pw[wi, 2]) * Rw[wi, 2, j]
                        )
                nc = 0
                for g in range(width):
                    if start + g > M - 2 or not valid[min(start + g, M - 2)]:
                        continue
                    if could_wrap(
                        w_kind[wi],
                        ls[g, 0],
                        ls[g, 1],
                        ls[g, 2],
                        ls[g + 1, 0],
                        ls[g + 1, 1],
                        ls[g + 1, 2],
                        w_radius[wi],
                        w_length[wi],
                        w_dims[wi, 0],
                        w_dims[wi, 1],
                        w_dims[wi, 2],
                        w_axis[wi],
                        w_sign[wi],
                    ):
                        cand_gw[nc] = g
                        nc += 1
                # the first segment the object cuts (mandatory) wins, else the least lengthening wrap
                pick = -1
                pick_mand = False
                best_change = math.inf
                best_S = 0.0
                for ci in range(nc):
                    g = cand_gw[ci]
                    for j in range(3):
                        a[j] = ls[g, j]
                        b[j] = ls[g + 1, j]
                    st, S = wrap_segment(
                        w_kind[wi],
                        a,
                        b,
                        w_radius[wi],
                        w_length[wi],
                        w_dims[wi],
                        w_axis[wi],
                        w_sign[wi],
                        ta,
                        tb,
                        work,
                        grid,
                        refine,
                    )
                    if st == MANDATORY:
                        if not pick_mand:
                            pick, pick_mand, best_S = g, True, S
                            for j in range(3):
                                best1[j] = ta[j]
                                best2[j] = tb[j]
                    elif st == WRAPPED and not pick_mand:
                        change = (
                            _norm3(ta[0] - a[0], ta[1] - a[1], ta[2] - a[2])
                            + S
                            + _norm3(b[0] - tb[0], b[1] - tb[1], b[2] - tb[2])
                            - _norm3(b[0] - a[0], b[1] - a[1], b[2] - a[2])
                        )
                        # the least change, the first of equal ones (NaN last, as a sort puts it)
                        if pick < 0 or (best_change != best_change and change == change) or change < best_change:
                            pick, best_change, best_S = g, change, S
                            for j in range(3):
                                best1[j] = ta[j]
                                best2[j] = tb[j]
                bw = w_body[wi]
                if pick >= 0:
                    gs = min(start + pick, M - 2)  # the segment's index along the sorted path
                    kg, kg1 = kk[order[gs]], kk[order[gs + 1]]
                    for end in range(2):
                        t = best1 if end == 0 else best2
                        slot = i1 if end == 0 else i2
                        for i in range(3):
                            x[i] = Rw[wi, i, 0] * t[0] + Rw[wi, i, 1] * t[1] + Rw[wi, i, 2] * t[2] + pw[wi, i]
                            pos[slot, i] = x[i]
                        _point_jacobian(axis, centre, anc, n, bw, x, jac, slot)
                    key[i1] = kg + (kg1 - kg) / 3.0
                    key[i2] = kg + 2.0 * (kg1 - kg) / 3.0
                    active[i1] = True
                    active[i2] = True
                    surface[wi] = best_S
                    wrapped[n, wi] = True
                else:
                    x[0] = x[1] = x[2] = 0.0
                    for slot in (i1, i2):
                        for i in range(3):
                            pos[slot, i] = np.nan
                        _point_jacobian(axis, centre, anc, n, bw, x, jac, slot)
                    key[i1] = 0.0
                    key[i2] = 0.0
                    active[i1] = False
                    active[i2] = False
                    surface[wi] = 0.0
                    wrapped[n, wi] = False
                same = True
                for d in range(6):
                    af = pos[i1, d] if d < 3 else pos[i2, d - 3]
                    bf = before[d]
                    if not ((bf != bf and af != af) or abs(bf - af) <= 1e-12):
                        same = False
                if not same:
                    for wj in range(W):
                        if wj != wi:
                            stale[wj] = True
        passes[n] = used

        # ---- length and moment arms: dL/dq = sum over straight segments of u . (v_end - v_start)
        total = 0.0
        for j in range(nq):
            r[n, j] = 0.0
        if straight_path and all_active:
            for s in range(P - 1):
                dx = pos[s + 1, 0] - pos[s, 0]
                dy = pos[s + 1, 1] - pos[s, 1]
                dz = pos[s + 1, 2] - pos[s, 2]
                dd = _norm3(dx, dy, dz)
                total += dd
                ux, uy, uz = dx / dd, dy / dd, dz / dd
                for j in range(nq):
                    r[n, j] -= (
                        ux * (jac[s + 1, j, 0] - jac[s, j, 0])
                        + uy * (jac[s + 1, j, 1] - jac[s, j, 1])
                        + uz * (jac[s + 1, j, 2] - jac[s, j, 2])
                    )
            L[n] = total
            continue
        for i in range(M):
            kk[i] = key[i] if active[i] else math.inf
            c[i, 0] = c[i, 1] = c[i, 2] = 0.0
        _stable_order(kk, order, M)
        for s in range(M - 1):
            ia, ib = order[s], order[s + 1]
            if not (active[ia] and active[ib]) or (owner[ia] == owner[ib] and owner[ia] >= 0):
                continue
            dx = pos[ib, 0] - pos[ia, 0]
            dy = pos[ib, 1] - pos[ia, 1]
            dz = pos[ib, 2] - pos[ia, 2]
            dd = _norm3(dx, dy, dz)
            total += dd
            den = dd if dd > 0.0 else 1.0
            ux, uy, uz = dx / den, dy / den, dz / den
            c[ib, 0] += ux
            c[ib, 1] += uy
            c[ib, 2] += uz
            c[ia, 0] -= ux
            c[ia, 1] -= uy
            c[ia, 2] -= uz
        for wi in range(W):
            total += surface[wi]
        L[n] = total
        for m in range(M):
            if c[m, 0] == 0.0 and c[m, 1] == 0.0 and c[m, 2] == 0.0:
                continue
            for j in range(nq):
                r[n, j] -= c[m, 0] * jac[m, j, 0] + c[m, 1] * jac[m, j, 1] + c[m, 2] * jac[m, j, 2]


@njit(**_OPTS)
def evaluate_paths(
    R,
    p,
    axis,
    centre,
    q,
    anc,
    pt_off,
    pt_kind,
    pt_body,
    pt_loc,
    pt_coord,
    pt_lo,
    pt_hi,
    mov_index,
    mov_loc,
    mov_dloc,
    w_off,
    w_kind,
    w_body,
    w_R,
    w_t,
    w_first,
    w_last,
    w_radius,
    w_length,
    w_dims,
    w_axis,
    w_sign,
    owner_off,
    owner,
    max_passes,
    grid,
    refine,
    L,
    r,
    wrapped,
    passes,
):
    """:func:`evaluate_path` for K muscles in one call: their point, wrap and owner tables
    concatenated, muscle k's rows ``pt_off[k]:pt_off[k + 1]`` (and ``w_off``, ``owner_off``;
    ``mov_index`` into the concatenated moving points). Writes L (N, K), r (N, K, nq), wrapped
    (N, W_total) and passes (N, K)."""
    K = pt_off.shape[0] - 1
    nq = q.shape[1]
    for k in range(K):
        p0, p1 = pt_off[k], pt_off[k + 1]
        w0, w1 = w_off[k], w_off[k + 1]
        o0, o1 = owner_off[k], owner_off[k + 1]
        P = p1 - p0
        W = w1 - w0
        M = P + 2 * W
        pos = np.empty((M, 3))
        jac = np.empty((M, nq, 3))
        active = np.empty(M, dtype=np.bool_)
        key = np.empty(M)
        surface = np.empty(max(W, 1))
        stale = np.empty(max(W, 1), dtype=np.bool_)
        k0 = np.empty(max(W, 1))
        k1 = np.empty(max(W, 1))
        Rw = np.empty((max(W, 1), 3, 3))
        pw = np.empty((max(W, 1), 3))
        kk = np.empty(M)
        order = np.empty(M, dtype=np.int64)
        valid = np.empty(M, dtype=np.bool_)
        ls = np.empty((M + 1, 3))
        cand_gw = np.empty(M, dtype=np.int64)
        x = np.empty(3)
        a = np.empty(3)
        b = np.empty(3)
        ta = np.empty(3)
        tb = np.empty(3)
        best1 = np.empty(3)
        best2 = np.empty(3)
        before = np.empty(6)
        work = np.empty((12, 3))
        c = np.empty((M, 3))
        evaluate_path(
            R,
            p,
            axis,
            centre,
            q,
            anc,
            pt_kind[p0:p1],
            pt_body[p0:p1],
            pt_loc[p0:p1],
            pt_coord[p0:p1],
            pt_lo[p0:p1],
            pt_hi[p0:p1],
            mov_index[p0:p1],
            mov_loc,
            mov_dloc,
            w_kind[w0:w1],
            w_body[w0:w1],
            w_R[w0:w1],
            w_t[w0:w1],
            w_first[w0:w1],
            w_last[w0:w1],
            w_radius[w0:w1],
            w_length[w0:w1],
            w_dims[w0:w1],
            w_axis[w0:w1],
            w_sign[w0:w1],
            owner[o0:o1],
            max_passes,
            grid,
            refine,
            L[:, k],
            r[:, k, :],
            wrapped[:, w0:w1],
            passes[:, k],
            pos,
            jac,
            active,
            key,
            surface,
            stale,
            k0,
            k1,
            Rw,
            pw,
            kk,
            order,
            valid,
            ls,
            cand_gw,
            x,
            a,
            b,
            ta,
            tb,
            best1,
            best2,
            before,
            work,
            c,
        )
