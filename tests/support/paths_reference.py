"""The numpy muscle-path evaluation thumbopt used before it was compiled, kept as a reference for
the tests only (tests/test_model_path_kernel.py): the compiled kernel in thumbopt.model._path_kernel
must give the same lengths and moment arms. (Original docstring below.)

Muscle-tendon paths: length and moment arms, batched over postures.

A path is an ordered list of points on bodies (fixed, conditional on a coordinate range, or
moving with coordinates) plus wrap objects allowed over ranges of those points. For each
posture the path is built as OpenSim builds it (:mod:`thumbopt.model.wrapping` says how one
segment wraps): each wrap object, in turn, is tried on every segment of the current path within
its range (segments between other wrap objects' tangent points included); the first segment the
object cuts (a *mandatory* wrap) wins, otherwise the wrap that lengthens its segment least. With
two or more wrap objects this is repeated until the path stops changing (at most 8 passes).

Moment arms are ``r = -dL/dq`` in model coordinates, computed with the partial-velocity method:
``dL/dq_j = sum over straight segments of u . (v_end - v_start)`` where ``u`` is the segment's
unit vector and ``v`` the velocity of each end point per unit ``q_j`` (a tangent point moves with
its wrap object's body). Because every wrap is an exact shortest path over its surface, this is
the exact derivative of the path length (tested against central differences of ``length``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from support import wrapping_reference as wrapping
from thumbopt.errors import UnsupportedElementError
from thumbopt.model.kinematics import Chain, Pose
from thumbopt.model.spec import ModelSpec, Muscle, WrapObject

MAX_PASSES = 8


@dataclass(frozen=True)
class PathResult:
    """length_m (N,); moment_arm_m (N, n_q); wrapped (N, n_wraps) bool; passes used."""

    length_m: np.ndarray
    moment_arm_m: np.ndarray
    wrapped: np.ndarray
    passes: int


class _Wrap:
    def __init__(self, wo: WrapObject, start: int, end: int, n_points: int) -> None:
        if wo.kind not in ("cylinder", "sphere", "ellipsoid"):
            raise UnsupportedElementError(
                f"wrap kind {wo.kind!r}", key=f"wrap {wo.name!r}", accepted="cylinder, sphere, ellipsoid"
            )
        self.obj = wo
        self.R = np.array(wo.rotation, dtype=float)
        self.t = np.array(wo.translation_m, dtype=float)
        self.first = 0 if start < 1 else min(start - 1, n_points - 1)
        self.last = n_points - 1 if end < 1 else min(end - 1, n_points - 1)

    def segment(self, p1: np.ndarray, p2: np.ndarray) -> wrapping.SegmentWrap:
        wo = self.obj
        if wo.kind == "cylinder":
            return wrapping.wrap_cylinder(p1, p2, wo.radius_m, wo.length_m, wo.quadrant)
        if wo.kind == "sphere":
            return wrapping.wrap_sphere(p1, p2, wo.radius_m, wo.quadrant)
        return wrapping.wrap_ellipsoid(p1, p2, np.asarray(wo.dimensions_m), wo.quadrant)


class MusclePath:
    """One muscle's path, compiled once for a model's kinematic chain."""

    def __init__(self, muscle: Muscle, chain: Chain, spec: ModelSpec) -> None:
        if not muscle.has_path:
            raise ValueError(f"muscle {muscle.name!r} has no path")
        self.name = muscle.name
        self.chain = chain
        self.points = muscle.points
        P = len(self.points)
        self.P = P
        self.wraps = [
            _Wrap(spec.wrap(pw.wrap), pw.start, pw.end, P) for pw in muscle.wraps if spec.wrap(pw.wrap).active
        ]
        W = len(self.wraps)
        self.M = P + 2 * W
        self.owner = np.array([-1] * P + [w for w in range(W) for _ in (0, 1)])
        self._idx = {c: i for i, c in enumerate(spec.coordinate_names)}
        self._memo: dict = {}
        groups: dict[str, list[int]] = {}
        for i, pt in enumerate(self.points):
            if pt.kind != "moving":
                groups.setdefault(pt.body, []).append(i)
        self._fixed_groups = [
            (b, np.array(ix), np.array([self.points[i].location_m for i in ix], dtype=float))
            for b, ix in groups.items()
        ]

    # ------------------------------------------------------------------ points
    def _points(self, pose: Pose, q: np.ndarray):
        N = q.shape[0]
        nq = q.shape[1]
        pos = np.zeros((N, self.P, 3))
        jac = np.zeros((N, self.P, nq, 3))
        active = np.ones((N, self.P), dtype=bool)
        # fixed and conditional points: all points of one body at once
        for body, idx, locs in self._fixed_groups:
            R, p = pose.R[body], pose.p[body]
            x = np.matmul(R, locs.T[None])
            x = np.swapaxes(x, 1, 2) + p[:, None, :]
            pos[:, idx] = x
            jac[:, idx] = self.chain.point_jacobian(pose, body, x)
        for i, pt in enumerate(self.points):
            if pt.kind == "moving":
                R, p = pose.R[pt.body], pose.p[pt.body]
                loc = np.broadcast_to(np.asarray(pt.location_m, dtype=float), (N, 3)).copy()
                dloc = np.zeros((N, nq, 3))
                for term in pt.terms:
                    j = self._idx[term.coordinate]
                    ax = np.asarray(term.axis, dtype=float)
                    loc += term.function(q[:, j])[:, None] * ax
                    dloc[:, j] += term.function.derivative(q[:, j])[:, None] * ax
                x = np.matmul(R, loc[:, :, None])[:, :, 0] + p
                pos[:, i] = x
                jac[:, i] = self.chain.point_jacobian(pose, pt.body, x) + np.einsum("nij,nkj->nki", R, dloc)
            elif pt.kind == "conditional":
                j = self._idx[pt.coordinate]
                lo, hi = pt.range_rad
                active[:, i] = (q[:, j] >= lo) & (q[:, j] <= hi)
        return pos, jac, active

    # ------------------------------------------------------------------ evaluation
    def _static_in(self, wi: int) -> np.ndarray:
        """(P,) bool: original points whose position in wrap ``wi``'s frame never changes
        (fixed points on bodies rigidly attached to the wrap's body)."""
        key = ("static", wi)
        if key not in self._memo:
            group = self.chain.rigid_group
            wbody = self.wraps[wi].obj.body
            self._memo[key] = np.array([pt.kind == "fixed" and group[pt.body] == group[wbody] for pt in self.points])
        return self._memo[key]

    def evaluate(self, pose: Pose, q: np.ndarray) -> PathResult:
        q = np.atleast_2d(np.asarray(q, dtype=float))
        N, nq = q.shape
        P, M, W = self.P, self.M, len(self.wraps)
        ppos, pjac, pact = self._points(pose, q)
        pos = np.full((N, M, 3), np.nan)
        jac = np.zeros((N, M, nq, 3))
        pos[:, :P], jac[:, :P] = ppos, pjac
        active = np.zeros((N, M), dtype=bool)
        active[:, :P] = pact
        key = np.zeros((N, M))
        key[:, :P] = np.arange(P)
        surface = np.zeros((N, max(W, 1)))
        wrapped = np.zeros((N, W), dtype=bool)

        # Range of each wrap, as keys of the first and last active original point in range.
        ranges = []
        for w in self.wraps:
            idx = np.arange(w.first, w.last + 1)
            act = pact[:, w.first : w.last + 1]
            anyact = act.any(axis=1)
            k0 = np.where(anyact, idx[np.argmax(act, axis=1)], np.inf)
            k1 = np.where(anyact, idx[act.shape[1] - 1 - np.argmax(act[:, ::-1], axis=1)], -np.inf)
            ranges.append((k0, k1))
        frames = []
        for w in self.wraps:
            Rb, pb = pose.R[w.obj.body], pose.p[w.obj.body]
            frames.append((Rb @ w.R, pb + np.einsum("nij,j->ni", Rb, w.t)))

        # Each object is (re)wrapped on the rows where another object's tangent points changed
        # since its own last evaluation; the first pass evaluates every object on every row.
        stale = np.ones((W, N), dtype=bool)
        used = 0
        for _ in range(MAX_PASSES if W > 1 else 1):
            if not stale.any():
                break
            used += 1
            for wi in range(W):
                rows = np.nonzero(stale[wi])[0]
                stale[wi] = False
                if rows.size == 0:
                    continue
                before = pos[rows, P + 2 * wi : P + 2 * wi + 2].copy()
                self._wrap_pass(wi, rows, pos, jac, active, key, surface, wrapped, ranges[wi], frames[wi], pose)
                after = pos[rows, P + 2 * wi : P + 2 * wi + 2]
                same = np.all((np.isnan(before) & np.isnan(after)) | (np.abs(before - after) <= 1e-12), axis=(1, 2))
                moved = rows[~same]
                if moved.size:
                    others = [j for j in range(W) if j != wi]
                    stale[np.ix_(others, moved)] = True
        L, r = self._length_and_moment_arms(pos, jac, active, key, surface)
        return PathResult(L, r, wrapped, used)

    def _wrap_pass(self, wi, rows, pos, jac, active, key, surface, wrapped, rng, frame, pose) -> None:
        """Re-wrap object ``wi`` on the current path of samples ``rows`` (arrays updated in place)."""
        P, M = self.P, self.M
        w = self.wraps[wi]
        i1, i2 = P + 2 * wi, P + 2 * wi + 1
        n = rows.size
        act = active[rows]
        act[:, i1] = act[:, i2] = False
        kk = np.where(act, key[rows], np.inf)
        order = np.argsort(kk, axis=1, kind="stable")
        ks = np.take_along_axis(kk, order, axis=1)
        own = self.owner[order]
        ka, kb = ks[:, :-1], ks[:, 1:]
        k0, k1 = rng[0][rows], rng[1][rows]
        valid = np.isfinite(ka) & np.isfinite(kb) & (ka >= k0[:, None]) & (kb <= k1[:, None])
        valid &= ~((own[:, :-1] == own[:, 1:]) & (own[:, :-1] >= 0))
        # The segments in range are consecutive along the sorted path: work on a window of them
        # (its width bounds the original points in range plus the other objects' tangent points).
        width = min(M - 1, (w.last - w.first) + 2 * (len(self.wraps) - 1))
        start = np.argmax(valid, axis=1)
        gidx = np.minimum(start[:, None] + np.arange(width), M - 2)
        vw = np.take_along_axis(valid, gidx, axis=1) & (start[:, None] + np.arange(width) <= M - 2)
        nodes = np.take_along_axis(order, np.minimum(start[:, None] + np.arange(width + 1), M - 1), axis=1)
        xw = np.take_along_axis(pos[rows], nodes[..., None], axis=1)
        ls = np.matmul(xw - frame[1][rows][:, None, :], frame[0][rows])  # R^T (x - p), row vectors, wrap frame
        # Only segments the object could wrap go on to the full computation (an exact pre-filter).
        obj = w.obj
        with np.errstate(invalid="ignore"):
            vw &= wrapping.could_wrap(
                obj.kind,
                ls[:, :-1],
                ls[:, 1:],
                radius=obj.radius_m,
                length=obj.length_m,
                dimensions=np.asarray(obj.dimensions_m),
                quadrant=obj.quadrant,
            )
        r_i, gw = np.nonzero(vw)  # candidate segments, row-major: by sample, then along the path
        g_i = gidx[r_i, gw]
        loc = np.arange(n)
        g = np.zeros(n, dtype=int)
        chosen = np.zeros(n, dtype=bool)
        t1c = np.zeros((n, 3))
        t2c = np.zeros((n, 3))
        Sc = np.zeros(n)
        if r_i.size:
            na, nb = order[r_i, g_i], order[r_i, g_i + 1]
            xa = ls[r_i, gw]
            xb = ls[r_i, gw + 1]
            static = self._static_in(wi)
            is_static = (na < P) & (nb < P)
            is_static[is_static] = static[na[is_static]] & static[nb[is_static]]
            K = r_i.size
            status = np.zeros(K, dtype=int)
            t1 = np.full((K, 3), np.nan)
            t2 = np.full((K, 3), np.nan)
            S = np.zeros(K)
            # Segments fixed in the wrap's frame wrap the same way at every posture: once per pair.
            if is_static.any():
                where = np.nonzero(is_static)[0]
                codes = na[where] * M + nb[where]
                uniq, first, inv = np.unique(codes, return_index=True, return_inverse=True)
                seg = w.segment(xa[where[first]], xb[where[first]])
                inv = inv.ravel()
                status[where], t1[where], t2[where], S[where] = (
                    seg.status[inv],
                    seg.t1[inv],
                    seg.t2[inv],
                    seg.surface_length_m[inv],
                )
            dyn = np.nonzero(~is_static)[0]
            if dyn.size:
                seg = w.segment(xa[dyn], xb[dyn])
                status[dyn], t1[dyn], t2[dyn], S[dyn] = seg.status, seg.t1, seg.t2, seg.surface_length_m
            mand = status == wrapping.MANDATORY
            ok = status == wrapping.WRAPPED
            pick = np.full(n, -1)
            if ok.any():
                k_ok = np.nonzero(ok)[0]
                change = (
                    np.linalg.norm(t1[k_ok] - xa[k_ok], axis=1)
                    + S[k_ok]
                    + np.linalg.norm(xb[k_ok] - t2[k_ok], axis=1)
                    - np.linalg.norm(xb[k_ok] - xa[k_ok], axis=1)
                )
                srt = np.lexsort((change, r_i[k_ok]))  # by sample, then by length change
                rr, fi = np.unique(r_i[k_ok][srt], return_index=True)
                pick[rr] = k_ok[srt[fi]]
            if mand.any():  # the first segment the object cuts wins
                k_m = np.nonzero(mand)[0]
                rr, fi = np.unique(r_i[k_m], return_index=True)
                pick[rr] = k_m[fi]
            chosen = pick >= 0
            kp = pick[chosen]
            g[chosen] = g_i[kp]
            t1c[chosen], t2c[chosen], Sc[chosen] = t1[kp], t2[kp], S[kp]
        Rw, pw = frame[0][rows], frame[1][rows]
        T1 = np.matmul(Rw, t1c[:, :, None])[:, :, 0] + pw
        T2 = np.matmul(Rw, t2c[:, :, None])[:, :, 0] + pw
        pos[rows, i1] = np.where(chosen[:, None], T1, np.nan)
        pos[rows, i2] = np.where(chosen[:, None], T2, np.nan)
        kg, kg1 = ka[loc, g], kb[loc, g]
        key[rows, i1] = np.where(chosen, kg + (kg1 - kg) / 3.0, 0.0)
        key[rows, i2] = np.where(chosen, kg + 2.0 * (kg1 - kg) / 3.0, 0.0)
        active[rows, i1] = chosen
        active[rows, i2] = chosen
        surface[rows, wi] = np.where(chosen, Sc, 0.0)
        wrapped[rows, wi] = chosen
        Tboth = np.stack([np.where(chosen[:, None], T1, 0.0), np.where(chosen[:, None], T2, 0.0)], axis=1)
        sub = (
            Pose(
                {k: v[rows] for k, v in pose.R.items()},
                {k: v[rows] for k, v in pose.p.items()},
                pose.axis[rows],
                pose.centre[rows],
            )
            if n != pose.axis.shape[0]
            else pose
        )
        jac[rows, i1 : i2 + 1] = self.chain.point_jacobian(sub, w.obj.body, Tboth)

    def _sorted(self, pos, active, key):
        k_sorted = np.where(active, key, np.inf)
        order = np.argsort(k_sorted, axis=1, kind="stable")
        act = np.take_along_axis(active, order, axis=1)
        own = self.owner[order]
        return order, act, own

    def _length_and_moment_arms(self, pos, jac, active, key, surface):
        if self.M == self.P and active.all():  # straight path, every point present: no reordering
            dx = pos[:, 1:] - pos[:, :-1]
            d = np.linalg.norm(dx, axis=2)
            u = dx / d[..., None]
            dLdq = np.einsum("ngi,ngji->nj", u, jac[:, 1:] - jac[:, :-1])
            return d.sum(axis=1), -dLdq
        order, act, own = self._sorted(pos, active, key)
        xs = np.take_along_axis(pos, order[..., None], axis=1)
        both = act[:, :-1] & act[:, 1:]
        on_surface = (own[:, :-1] == own[:, 1:]) & (own[:, :-1] >= 0)
        straight = both & ~on_surface
        dx = np.nan_to_num(xs[:, 1:] - xs[:, :-1])
        d = np.linalg.norm(dx, axis=2)
        L = np.where(straight, d, 0.0).sum(axis=1) + surface.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.where(straight[..., None], dx / np.where(d > 0, d, 1.0)[..., None], 0.0)
        # dL/dx of each node (in path order): incoming unit vector minus outgoing one; then back
        # to the node's own slot, so the Jacobians need no reordering.
        N, M = order.shape
        c_sorted = np.zeros((N, M, 3))
        c_sorted[:, 1:] += u
        c_sorted[:, :-1] -= u
        c = np.zeros_like(c_sorted)
        np.put_along_axis(c, order[..., None], c_sorted, axis=1)
        dLdq = np.einsum("nmi,nmji->nj", c, jac)
        return L, -dLdq
