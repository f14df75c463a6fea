"""The numpy wrapping functions thumbopt used before they were compiled, kept as a reference for the
tests only (tests/test_model_path_kernel.py). (Original docstring below.)

Wrapping of one straight path segment over a surface, vectorized over segments.

Each function takes the segment end points ``p1``, ``p2`` of shape (K, 3) in the wrap object's
own frame and returns a :class:`SegmentWrap`: per segment a status, the two tangent points (in
the wrap frame) and the length of the path on the surface.

When a segment wraps is decided as in OpenSim (``WrapCylinder``/``WrapSphere`` ``wrapLine``):

- an end point inside the surface: no wrap (status ``INSIDE``);
- spheres and ellipsoids wrap only a segment that cuts them (``MANDATORY``); a quadrant only
  picks the side the path goes around;
- cylinders, unconstrained (quadrant ``all``): only a segment that cuts the (infinite)
  cylinder wraps (``MANDATORY``); constrained to a quadrant (axis ``a``, sign ``s``): if an end
  point lies on the active side, the segment wraps if it cuts the cylinder (``MANDATORY``) or
  if its end points lie on opposite sides and its closest approach lies on the inactive side
  (``WRAPPED``); if neither end point lies on the active side, it always wraps around the
  active side (``WRAPPED``);
- a cylinder wrap whose two tangent points both lie beyond the cylinder's length: no wrap.

Where it wraps, the path is the exact shortest path over the surface (not OpenSim's iterative
approximation of it): on a cylinder the helix that unrolls to a straight line, on a sphere the
great-circle arc. The winding is the shorter one (unconstrained) or the one whose arc lies on the
active side of the quadrant (constrained). Because the path is a true local shortest path, the
derivative of its length with respect to the end points is the sum of the straight parts'
directions (the envelope theorem), which :mod:`thumbopt.model.paths` uses for moment arms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NO_WRAP = 0
INSIDE = 1
WRAPPED = 2
MANDATORY = 3

_TWO_PI = 2.0 * np.pi


@dataclass(frozen=True)
class SegmentWrap:
    """status (K,) int; t1, t2 (K, 3) tangent points in the wrap frame; surface_length_m (K,)."""

    status: np.ndarray
    t1: np.ndarray
    t2: np.ndarray
    surface_length_m: np.ndarray

    @property
    def wraps(self) -> np.ndarray:
        return self.status >= WRAPPED


def quadrant_axis_sign(quadrant: str) -> tuple[int | None, int]:
    """('all' -> (None, 0)), ('-x' -> (0, -1)), ('+y' -> (1, +1)), ..."""
    if quadrant == "all":
        return None, 0
    return "xyz".index(quadrant[1]), (1 if quadrant[0] == "+" else -1)


def _dsign(x: np.ndarray) -> np.ndarray:
    """SIMM's DSIGN: +1 for x >= 0, -1 otherwise."""
    return np.where(x >= 0.0, 1, -1)


def _decide(p1, p2, near, hits, inside, wrap_axis, wrap_sign):
    """OpenSim's wrap / no-wrap decision (see the module docstring)."""
    if wrap_axis is None:
        status = np.where(hits, MANDATORY, NO_WRAP)
    else:
        s1 = _dsign(p1[:, wrap_axis])
        s2 = _dsign(p2[:, wrap_axis])
        either_active = (s1 == wrap_sign) | (s2 == wrap_sign)
        crossing = (s1 != s2) & (_dsign(near[:, wrap_axis]) != wrap_sign)
        status = np.where(either_active, np.where(hits, MANDATORY, np.where(crossing, WRAPPED, NO_WRAP)), WRAPPED)
    return np.where(inside, INSIDE, status)


def _unit_sphere_cut(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For segments a -> b in coordinates scaled to the unit sphere (any leading shape, last
    axis 3): (an end point inside, the segment cuts the sphere, the closest point's parameter)."""
    u = b - a
    uu = np.einsum("...i,...i->...", u, u)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(uu > 1e-30, -np.einsum("...i,...i->...", a, u) / uu, 0.5)
    near = a + t[..., None] * u
    inside = (np.einsum("...i,...i->...", a, a) < 1.0) | (np.einsum("...i,...i->...", b, b) < 1.0)
    cuts = (np.einsum("...i,...i->...", near, near) < 1.0) & (t > 0.0) & (t < 1.0)
    return inside, cuts, t


def _circle_windings(x1, y1, x2, y2, r):
    """Both windings of the shortest path around a circle of radius r (centre 0) in a plane.

    Returns, for winding w = +1 (counter-clockwise on the surface) and w = -1, arrays of shape
    (2, K): tangent angles a1, a2, arc angle D in [0, 2 pi), and the straight lengths s1, s2.
    """
    rho1 = np.hypot(x1, y1)
    rho2 = np.hypot(x2, y2)
    th1 = np.arctan2(y1, x1)
    th2 = np.arctan2(y2, x2)
    b1 = np.arccos(np.clip(r / rho1, -1.0, 1.0))
    b2 = np.arccos(np.clip(r / rho2, -1.0, 1.0))
    w = np.array([1.0, -1.0])[:, None]
    a1 = th1[None] + w * b1[None]
    a2 = th2[None] - w * b2[None]
    D = np.mod(w * (a2 - a1), _TWO_PI)
    s1 = np.sqrt(np.maximum(rho1 * rho1 - r * r, 0.0))
    s2 = np.sqrt(np.maximum(rho2 * rho2 - r * r, 0.0))
    return a1, a2, D, w, np.broadcast_to(s1, a1.shape), np.broadcast_to(s2, a1.shape)


def _choose_winding(a1, D, w, lengths, r, wrap_axis, wrap_sign, basis=None):
    """Index (K,) of the winding to use: shorter, or the one whose arc lies on the active side."""
    shorter = np.argmin(lengths, axis=0)
    if wrap_axis is None:
        return shorter
    mid = a1 + w * D / 2.0
    if basis is None:  # cylinder: plane coordinates are the wrap frame's x and y
        coord = [r * np.cos(mid), r * np.sin(mid), np.zeros_like(mid)][wrap_axis]
    else:
        e1, e2 = basis
        coord = r * (np.cos(mid) * e1[None, :, wrap_axis] + np.sin(mid) * e2[None, :, wrap_axis])
    ok = _dsign(coord) == wrap_sign
    only0 = ok[0] & ~ok[1]
    only1 = ok[1] & ~ok[0]
    return np.where(only0, 0, np.where(only1, 1, shorter))


def could_wrap(
    kind: str,
    p1: np.ndarray,
    p2: np.ndarray,
    *,
    radius: float = 0.0,
    length: float = np.inf,
    dimensions: np.ndarray | None = None,
    quadrant: str = "all",
) -> np.ndarray:
    """Bool mask over segments (any leading shape, last axis 3) that the wrap functions could
    wrap: exactly those whose status would be WRAPPED or MANDATORY before the tangent-point
    tests. A cheap pre-filter: segments outside it are NO_WRAP or INSIDE for certain."""
    p1 = np.asarray(p1, dtype=float)
    p2 = np.asarray(p2, dtype=float)
    if kind in ("sphere", "ellipsoid"):
        s = np.ones(3) * radius if kind == "sphere" else np.asarray(dimensions, dtype=float)
        inside, cuts, _ = _unit_sphere_cut(p1 / s, p2 / s)
        return ~inside & cuts
    r = float(radius)
    half = 0.5 * float(length)
    za, zb = p1[..., 2], p2[..., 2]
    beyond = ((za > half) & (zb > half)) | ((za < -half) & (zb < -half))  # tangent z lies between za and zb
    inside = (p1[..., 0] ** 2 + p1[..., 1] ** 2 < r * r) | (p2[..., 0] ** 2 + p2[..., 1] ** 2 < r * r)
    u = p2 - p1
    uu = u[..., 0] ** 2 + u[..., 1] ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(uu > 1e-30, -(p1[..., 0] * u[..., 0] + p1[..., 1] * u[..., 1]) / uu, 0.5)
    near = p1 + t[..., None] * u
    hits = (near[..., 0] ** 2 + near[..., 1] ** 2 < r * r) & (t > 0.0) & (t < 1.0)
    axis, sign = quadrant_axis_sign(quadrant)
    if axis is None:
        ok = hits
    else:
        s1, s2 = _dsign(p1[..., axis]), _dsign(p2[..., axis])
        either = (s1 == sign) | (s2 == sign)
        crossing = (s1 != s2) & (_dsign(near[..., axis]) != sign)
        ok = np.where(either, hits | crossing, True)
    return ok & ~inside & ~beyond


def wrap_cylinder(p1: np.ndarray, p2: np.ndarray, radius: float, length: float, quadrant: str = "all") -> SegmentWrap:
    """Wrap segments over a cylinder of ``radius`` along the local z axis, centred at z = 0."""
    p1 = np.asarray(p1, dtype=float)
    p2 = np.asarray(p2, dtype=float)
    K = p1.shape[0]
    r = float(radius)
    axis, sign = quadrant_axis_sign(quadrant)
    rho1 = np.hypot(p1[:, 0], p1[:, 1])
    rho2 = np.hypot(p2[:, 0], p2[:, 1])
    inside = (rho1 < r) | (rho2 < r)
    u = p2 - p1
    uu = u[:, 0] ** 2 + u[:, 1] ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        t12 = np.where(uu > 1e-30, -(p1[:, 0] * u[:, 0] + p1[:, 1] * u[:, 1]) / uu, 0.5)
    near = p1 + t12[:, None] * u
    dmin = np.hypot(near[:, 0], near[:, 1])
    hits = (dmin < r) & (t12 > 0.0) & (t12 < 1.0)
    status = _decide(p1, p2, near, hits, inside, axis, sign)

    t1 = np.full((K, 3), np.nan)
    t2 = np.full((K, 3), np.nan)
    surf = np.zeros(K)
    go = status >= WRAPPED
    if np.any(go):
        q1, q2 = p1[go], p2[go]
        a1, a2, D, w, s1, s2 = _circle_windings(q1[:, 0], q1[:, 1], q2[:, 0], q2[:, 1], r)
        dz = (q2[:, 2] - q1[:, 2])[None]
        H = s1 + r * D + s2
        total = np.sqrt(H * H + dz * dz)
        k = _choose_winding(a1, D, w, total, r, axis, sign)
        idx = np.arange(k.size)
        a1k, a2k, Dk, Hk, s1k = a1[k, idx], a2[k, idx], D[k, idx], H[k, idx], s1[k, idx]
        dzk = dz[0]
        z1 = q1[:, 2] + dzk * s1k / Hk
        z2 = q1[:, 2] + dzk * (s1k + r * Dk) / Hk
        T1 = np.stack([r * np.cos(a1k), r * np.sin(a1k), z1], axis=1)
        T2 = np.stack([r * np.cos(a2k), r * np.sin(a2k), z2], axis=1)
        arc = r * Dk
        S = arc * np.sqrt(1.0 + (dzk / Hk) ** 2)
        half = 0.5 * float(length)
        beyond = ((z1 < -half) | (z1 > half)) & ((z2 < -half) | (z2 > half))
        st = status[go]
        st = np.where(beyond, NO_WRAP, st)
        status = status.copy()
        status[go] = st
        keep = st >= WRAPPED
        T1[~keep] = np.nan
        T2[~keep] = np.nan
        S = np.where(keep, S, 0.0)
        t1[go], t2[go], surf[go] = T1, T2, S
    return SegmentWrap(status, t1, t2, surf)


def _cut_or_nothing(a: np.ndarray, b: np.ndarray):
    """OpenSim's rule for spheres and ellipsoids (WrapSphere, WrapEllipsoid): a segment wraps
    only if it cuts the surface. ``a``, ``b`` (K, 3): the end points scaled to the unit sphere.

    Returns the status per segment (INSIDE, MANDATORY or NO_WRAP), tangent points ``t1``, ``t2``
    (K, 3) to fill (NaN), surface lengths ``surf`` (K,) to fill (0) and the mask ``go`` of the
    segments that wrap.
    """
    K = a.shape[0]
    inside, hits, _ = _unit_sphere_cut(a, b)
    status = np.where(inside, INSIDE, np.where(hits, MANDATORY, NO_WRAP))
    return status, np.full((K, 3), np.nan), np.full((K, 3), np.nan), np.zeros(K), status >= WRAPPED


def wrap_sphere(p1: np.ndarray, p2: np.ndarray, radius: float, quadrant: str = "all") -> SegmentWrap:
    """Wrap segments over a sphere of ``radius`` centred at the origin (great-circle path)."""
    p1 = np.asarray(p1, dtype=float)
    p2 = np.asarray(p2, dtype=float)
    r = float(radius)
    axis, sign = quadrant_axis_sign(quadrant)
    status, t1, t2, surf, go = _cut_or_nothing(p1 / r, p2 / r)
    if np.any(go):
        q1, q2 = p1[go], p2[go]
        e1 = q1 / np.linalg.norm(q1, axis=1, keepdims=True)
        nrm = np.cross(q1, q2)
        nn = np.linalg.norm(nrm, axis=1, keepdims=True)
        # Degenerate (centre on the segment's line): any plane through the line; pick one.
        fallback = np.cross(e1, np.where(np.abs(e1[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]]))
        nrm = np.where(
            nn > 1e-12, nrm / np.maximum(nn, 1e-300), fallback / np.linalg.norm(fallback, axis=1, keepdims=True)
        )
        e2 = np.cross(nrm, e1)
        x1, y1 = np.linalg.norm(q1, axis=1), np.zeros(q1.shape[0])
        x2, y2 = np.einsum("ki,ki->k", q2, e1), np.einsum("ki,ki->k", q2, e2)
        a1, a2, D, w, s1, s2 = _circle_windings(x1, y1, x2, y2, r)
        total = s1 + r * D + s2
        k = _choose_winding(a1, D, w, total, r, axis, sign, basis=(e1, e2))
        idx = np.arange(k.size)
        a1k, a2k, Dk = a1[k, idx], a2[k, idx], D[k, idx]
        T1 = r * (np.cos(a1k)[:, None] * e1 + np.sin(a1k)[:, None] * e2)
        T2 = r * (np.cos(a2k)[:, None] * e1 + np.sin(a2k)[:, None] * e2)
        t1[go], t2[go], surf[go] = T1, T2, r * Dk
    return SegmentWrap(status, t1, t2, surf)


# Gauss-Legendre nodes on [0, 1] for elliptic arc lengths.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(24)
_GL_X = 0.5 * (_GL_X + 1.0)
_GL_W = 0.5 * _GL_W


def _planar_ellipse_wrap(p1, p2, dims, psi, n0, m0, wrap_axis, wrap_sign):
    """Wrap in the plane through p1, p2 with normal cos(psi) n0 + sin(psi) m0.

    Returns total length (K,), tangent points (K, 3) x2, surface length (K,), and a mask of the
    planes that cut the ellipsoid.
    """
    A = 1.0 / (dims * dims)
    n = np.cos(psi)[:, None] * n0 + np.sin(psi)[:, None] * m0
    e1 = p2 - p1
    e1 = e1 / np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(n, e1)
    # x = p1 + s e1 + t e2;  x^T A x = 1  ->  [s t] Q [s t]^T + 2 l.[s t] + k = 1
    Ae1, Ae2, Ap1 = e1 * A, e2 * A, p1 * A
    Q11 = np.einsum("ki,ki->k", e1, Ae1)
    Q12 = np.einsum("ki,ki->k", e1, Ae2)
    Q22 = np.einsum("ki,ki->k", e2, Ae2)
    l1 = np.einsum("ki,ki->k", e1, Ap1)
    l2 = np.einsum("ki,ki->k", e2, Ap1)
    k0 = np.einsum("ki,ki->k", p1, Ap1)
    det = Q11 * Q22 - Q12 * Q12
    s0 = -(Q22 * l1 - Q12 * l2) / det
    t0 = -(-Q12 * l1 + Q11 * l2) / det
    rho2 = 1.0 - (k0 + l1 * s0 + l2 * t0)  # = 1 - k + l^T Q^-1 l
    cuts = rho2 > 1e-14
    rho2 = np.where(cuts, rho2, 1.0)
    # principal axes of Q
    tr = Q11 + Q22
    disc = np.sqrt(np.maximum((Q11 - Q22) ** 2 / 4.0 + Q12 * Q12, 0.0))
    lam1 = tr / 2.0 + disc
    lam2 = tr / 2.0 - disc
    ang = 0.5 * np.arctan2(2.0 * Q12, Q11 - Q22)  # direction of the lam1 eigenvector
    c, s = np.cos(ang), np.sin(ang)
    a_len = np.sqrt(rho2 / lam1)
    b_len = np.sqrt(rho2 / lam2)

    def to_ellipse(x3):
        d = x3 - p1
        ss = np.einsum("ki,ki->k", d, e1) - s0
        tt = np.einsum("ki,ki->k", d, e2) - t0
        return c * ss + s * tt, -s * ss + c * tt

    u1, v1 = to_ellipse(p1)
    u2, v2 = to_ellipse(p2)
    a1, a2, D, w, _, _ = _circle_windings(u1 / a_len, v1 / b_len, u2 / a_len, v2 / b_len, 1.0)

    def to_3d(tau):
        uu = a_len * np.cos(tau)
        vv = b_len * np.sin(tau)
        ss = c * uu - s * vv + s0
        tt = s * uu + c * vv + t0
        return p1[None] + ss[..., None] * e1[None] + tt[..., None] * e2[None]

    T1 = to_3d(a1)
    T2 = to_3d(a2)
    # arc length: integral of sqrt(a^2 sin^2 + b^2 cos^2) over tau from a1 along w by D
    taus = a1[..., None] + w[..., None] * D[..., None] * _GL_X
    speed = np.sqrt((a_len[None, :, None] * np.sin(taus)) ** 2 + (b_len[None, :, None] * np.cos(taus)) ** 2)
    S = D * np.einsum("wkg,g->wk", speed, _GL_W)
    total = np.linalg.norm(T1 - p1[None], axis=2) + S + np.linalg.norm(p2[None] - T2, axis=2)
    if wrap_axis is None:
        k = np.argmin(total, axis=0)
    else:
        mid = to_3d(a1 + w * D / 2.0)[..., wrap_axis]
        ok = _dsign(mid) == wrap_sign
        k = np.where(ok[0] & ~ok[1], 0, np.where(ok[1] & ~ok[0], 1, np.argmin(total, axis=0)))
    idx = np.arange(k.size)
    tot = np.where(cuts, total[k, idx], np.inf)
    return tot, T1[k, idx], T2[k, idx], S[k, idx], cuts


def wrap_ellipsoid(
    p1: np.ndarray, p2: np.ndarray, dimensions: np.ndarray, quadrant: str = "all", grid: int = 24, refine: int = 30
) -> SegmentWrap:
    """Wrap segments over an ellipsoid with semi-axes ``dimensions`` (3,) centred at the origin.

    The segment wraps only if it cuts the ellipsoid (tested in coordinates scaled to the unit
    sphere). The path is the shortest one among paths lying in one plane through the two end
    points (under a quadrant restriction: the plane through the centre): tangent lines to the plane's
    ellipse section plus the elliptic arc between them, minimized over the plane's angle (a grid
    of ``grid`` angles refined by ``refine`` golden-section steps). For a sphere this is the exact
    geodesic; for an ellipsoid it is close to, not exactly, the geodesic, and its length
    derivative differs from the straight parts' directions by the plane constraint's share
    (docs/model.md "Wrapping"). No thumb coordinate of the shipped models depends on it.
    """
    p1 = np.asarray(p1, dtype=float)
    p2 = np.asarray(p2, dtype=float)
    dims = np.asarray(dimensions, dtype=float)
    axis, sign = quadrant_axis_sign(quadrant)
    status, t1, t2, surf, go = _cut_or_nothing(p1 / dims, p2 / dims)
    if np.any(go):
        q1, q2 = p1[go], p2[go]
        d = q2 - q1
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        helper = np.where(np.abs(d[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        n0 = np.cross(d, helper)
        n0 /= np.linalg.norm(n0, axis=1, keepdims=True)
        m0 = np.cross(d, n0)
        Kg = q1.shape[0]
        if axis is not None:
            refine, grid = 0, 1
        psis = np.linspace(-np.pi / 2, np.pi / 2, grid, endpoint=False)
        vals = np.stack([_planar_ellipse_wrap(q1, q2, dims, np.full(Kg, ps), n0, m0, axis, sign)[0] for ps in psis])
        best = np.argmin(vals, axis=0)
        h = np.pi / grid
        lo = psis[best] - h
        hi = psis[best] + h
        gr = (np.sqrt(5.0) - 1.0) / 2.0

        def f(x):
            return _planar_ellipse_wrap(q1, q2, dims, x, n0, m0, axis, sign)[0]

        xc = hi - gr * (hi - lo)
        xd = lo + gr * (hi - lo)
        fc, fd = f(xc), f(xd)
        for _ in range(refine):  # golden-section search, one new evaluation per step
            left = fc < fd
            hi = np.where(left, xd, hi)
            lo = np.where(left, lo, xc)
            x_new = np.where(left, hi - gr * (hi - lo), lo + gr * (hi - lo))
            f_new = f(x_new)
            xc, fc, xd, fd = (
                np.where(left, x_new, xd),
                np.where(left, f_new, fd),
                np.where(left, xc, x_new),
                np.where(left, fc, f_new),
            )
        psi = 0.5 * (lo + hi)
        # Under a quadrant restriction the path uses the plane through the centre (a great circle
        # on a sphere) and the sphere's choice of winding.
        if axis is not None:
            nc = np.cross(q1, q2)
            psi = np.arctan2(np.einsum("ki,ki->k", nc, m0), np.einsum("ki,ki->k", nc, n0))
        tot, T1, T2, S, cuts = _planar_ellipse_wrap(q1, q2, dims, psi, n0, m0, axis, sign)
        st = status[go]
        st = np.where(cuts & np.isfinite(tot), st, NO_WRAP)
        status = status.copy()
        status[go] = st
        keep = st >= WRAPPED
        T1[~keep] = np.nan
        T2[~keep] = np.nan
        t1[go], t2[go], surf[go] = T1, T2, np.where(keep, S, 0.0)
    return SegmentWrap(status, t1, t2, surf)
