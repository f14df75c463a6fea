"""Brute force for the rare sets the fast method hands back: enumerate the vertices of the
activation polytope, project them, and build the set in its own dimension.

``P = {a in [0, 1]^n : |C_T a| <= t}`` (k <= 2 limited torque rows). A vertex of P has n active
constraints; at most k of them are torque rows, so at least n - k activations sit on a bound and
the others solve the active torque rows. :func:`activation_vertices` enumerates exactly those
points (2^n corners, and for each set of s <= k free activations and each choice of s active
rows and signs, 2^(n - s) patterns), so it costs O(2^n n^k) and serves sets that are lower
dimensional (a point, a segment, a polygon: the fast method needs facets) and, in the tests, as
an independent oracle for every set (the hull of the projected vertices).
"""

from __future__ import annotations

from itertools import combinations, product

import numpy as np

from thumbopt.forcesets._kernel import REL_TOL


def _bits(m: int) -> np.ndarray:
    """(2^m, m) every 0/1 pattern."""
    return ((np.arange(2**m)[:, None] >> np.arange(m)[None, :]) & 1).astype(float)


def activation_vertices(CT: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(P, n) the vertices of {a in [0, 1]^n : |CT a| <= t} (with duplicates removed).

    CT (k, n) with k <= 2 torque rows, t (k,) finite limits >= 0.
    """
    CT = np.asarray(CT, dtype=float).reshape(-1, np.shape(CT)[-1])
    k, n = CT.shape
    t = np.asarray(t, dtype=float).reshape(k)
    tol = REL_TOL * (np.abs(CT).sum(axis=1) + t)
    out = []
    for s in range(0, min(k, n) + 1):
        for J in combinations(range(n), s):
            others = [i for i in range(n) if i not in J]
            B = _bits(len(others))
            Tfix = B @ CT[:, others].T if k else np.zeros((B.shape[0], 0))
            if s == 0:
                ok = np.all(np.abs(Tfix) <= t + tol, axis=1)
                A = np.zeros((int(ok.sum()), n))
                A[:, others] = B[ok]
                out.append(A)
                continue
            for R in combinations(range(k), s):
                M = CT[np.ix_(R, J)]
                if abs(np.linalg.det(M)) <= 1e-14 * max(np.abs(M).max(), 1e-300) ** s:
                    continue
                for signs in product((-1.0, 1.0), repeat=s):
                    rhs = np.asarray(signs) * t[list(R)] - Tfix[:, list(R)]
                    x = np.linalg.solve(M, rhs.T).T
                    inbox = np.all((x >= -REL_TOL) & (x <= 1 + REL_TOL), axis=1)
                    x = np.clip(x, 0.0, 1.0)
                    T = Tfix + x @ CT[:, list(J)].T
                    ok = inbox & np.all(np.abs(T) <= t + tol, axis=1)
                    A = np.zeros((int(ok.sum()), n))
                    A[:, others] = B[ok]
                    A[:, list(J)] = x[ok]
                    out.append(A)
    A = np.concatenate(out) if out else np.zeros((0, n))
    return np.unique(np.round(A, 12), axis=0)


def projected_vertices(C: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(P, 3) forces of every vertex of the activation polytope (a superset of the set's vertices).

    C (3 + k, n): force rows, then the k limited torque rows; t (k,).
    """
    C = np.asarray(C, dtype=float)
    return activation_vertices(C[3:], t) @ C[:3].T


def _hull2d(xy: np.ndarray, eps: float) -> np.ndarray:
    """Indices of the counter-clockwise convex hull of points xy (P, 2) (monotone chain)."""
    order = np.lexsort((xy[:, 1], xy[:, 0]))

    def chain(idx):
        h: list[int] = []
        for i in idx:
            while len(h) >= 2:
                a, b = xy[h[-2]], xy[h[-1]]
                if (b[0] - a[0]) * (xy[i, 1] - a[1]) - (b[1] - a[1]) * (xy[i, 0] - a[0]) <= eps:
                    h.pop()
                else:
                    break
            h.append(int(i))
        return h

    lower, upper = chain(order), chain(order[::-1])
    return np.array(lower[:-1] + upper[:-1], dtype=int)


def lowdim_set(C: np.ndarray, t: np.ndarray) -> dict:
    """The set from the projected activation vertices, in its own dimension (0 to 3).

    Returns ``vertices`` (V, 3), ``normals`` (F, 3), ``offsets`` (F,), ``polygons`` (F lists of
    vertex indices: the face in that direction, counter-clockwise for a 2-D face), ``dimension``.
    For a set of dimension below 3 the facets are the halfspaces of its affine hull (both sides)
    and of its relative boundary, so that ``normals @ x <= offsets`` is the set.
    """
    P = projected_vertices(C, t)
    scale = float(np.abs(np.asarray(C)[:3]).sum()) or 1.0
    tol = REL_TOL * scale
    P = np.unique(np.round(P / tol) * tol, axis=0) if len(P) else np.zeros((1, 3))
    c = P.mean(axis=0)
    _, sv, Vt = np.linalg.svd(P - c, full_matrices=True)
    dim = int(np.sum(sv > 1e3 * tol)) if len(P) > 1 else 0
    normals: list[np.ndarray] = []
    offsets: list[float] = []
    polys: list[list[int]] = []
    if dim == 0:
        verts = c[None]
        for e in np.vstack([np.eye(3), -np.eye(3)]):
            normals.append(e)
            offsets.append(float(e @ c))
            polys.append([0])
    elif dim == 1:
        u = Vt[0]
        s = (P - c) @ u
        verts = P[[int(np.argmin(s)), int(np.argmax(s))]]
        for w in (Vt[1], Vt[2]):
            for sg in (1.0, -1.0):
                normals.append(sg * w)
                offsets.append(float(sg * w @ c))
                polys.append([0, 1])
        normals += [-u, u]
        offsets += [float(-u @ verts[0]), float(u @ verts[1])]
        polys += [[0], [1]]
    elif dim == 2:
        u, v, w = Vt[0], Vt[1], np.cross(Vt[0], Vt[1])
        xy = np.stack([(P - c) @ u, (P - c) @ v], axis=1)
        ring = _hull2d(xy, REL_TOL * scale * scale)
        verts = P[ring]
        m = len(ring)
        normals += [w, -w]
        offsets += [float(w @ c), float(-w @ c)]
        polys += [list(range(m)), list(range(m))[::-1]]
        for i in range(m):
            a, b = verts[i], verts[(i + 1) % m]
            e = np.cross(b - a, w)  # outward in the plane for a counter-clockwise polygon about w
            e /= np.linalg.norm(e)
            normals.append(e)
            offsets.append(float(e @ a))
            polys.append([i, (i + 1) % m])
    else:
        from scipy.spatial import ConvexHull

        hull = ConvexHull(P)
        verts = P[hull.vertices]
        remap = {int(j): i for i, j in enumerate(hull.vertices)}
        # qhull triangulates: merge the triangles of one plane into its facet polygon
        groups: list[tuple[np.ndarray, float, set[int]]] = []
        flat = REL_TOL * float(np.abs(P).max())  # of the set's own size: C may be far larger
        for eq, simplex in zip(hull.equations, hull.simplices, strict=True):
            for n_g, h_g, members in groups:
                if (
                    n_g @ eq[:3] > 1 - 1e-12
                    and abs(h_g + eq[3]) <= flat
                    and (np.abs(P[simplex] @ n_g - h_g) <= flat).all()
                ):
                    members.update(remap[int(j)] for j in simplex)
                    break
            else:
                groups.append((eq[:3], float(-eq[3]), {remap[int(j)] for j in simplex}))
        for n_g, h_g, members in groups:
            idx = np.array(sorted(members))
            e = np.eye(3)[int(np.argmin(np.abs(n_g)))]
            u = e - (e @ n_g) * n_g
            u /= np.linalg.norm(u)
            v = np.cross(n_g, u)
            ring = _hull2d(np.stack([verts[idx] @ u, verts[idx] @ v], axis=1), flat * float(np.abs(P).max()))
            normals.append(n_g)
            offsets.append(h_g)
            polys.append([int(i) for i in idx[ring]])
    return {
        "vertices": np.asarray(verts, dtype=float).reshape(-1, 3),
        "normals": np.asarray(normals).reshape(-1, 3),
        "offsets": np.asarray(offsets, dtype=float),
        "polygons": polys,
        "dimension": dim,
    }
