"""Muscle-tendon paths: length and moment arms, batched over postures.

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

The evaluation is compiled (:func:`thumbopt.model._path_kernel.evaluate_path`, one posture at a
time, every muscle's path built exactly as described here); this module prepares the arrays it
reads: the chain's stacked pose (``Pose.R_all``, ``Pose.p_all``), the moving points' locations
(their functions of the coordinates are evaluated here, vectorized), and the points' and wrap
objects' tables. :class:`PathSet` evaluates several muscles in one compiled call
(:func:`thumbopt.model._path_kernel.evaluate_paths`, their tables concatenated), as
``ThumbModel.geometric_moment_arms`` does for all of a model's paths.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from thumbopt import _jit
from thumbopt.errors import UnsupportedElementError
from thumbopt.model import _path_kernel as K
from thumbopt.model.kinematics import Chain, Pose
from thumbopt.model.spec import ModelSpec, Muscle, WrapObject
from thumbopt.model.wrapping import quadrant_axis_sign

MAX_PASSES = 8
_KINDS = {"cylinder": K.CYLINDER, "sphere": K.SPHERE, "ellipsoid": K.ELLIPSOID}
_POINT_KINDS = {"fixed": K.POINT_FIXED, "conditional": K.POINT_CONDITIONAL, "moving": K.POINT_MOVING}
#: Ellipsoid wraps without a quadrant: plane angles tried, then golden-section steps (as
#: :func:`thumbopt.model.wrapping.wrap_ellipsoid`).
ELLIPSOID_GRID, ELLIPSOID_REFINE = 24, 30


@dataclass(frozen=True)
class PathResult:
    """length_m (N,); moment_arm_m (N, n_q); wrapped (N, n_wraps) bool; passes used."""

    length_m: np.ndarray
    moment_arm_m: np.ndarray
    wrapped: np.ndarray
    passes: int


class _Wrap:
    def __init__(self, wo: WrapObject, start: int, end: int, n_points: int) -> None:
        if wo.kind not in _KINDS:
            raise UnsupportedElementError(
                f"wrap kind {wo.kind!r}", key=f"wrap {wo.name!r}", accepted="cylinder, sphere, ellipsoid"
            )
        self.obj = wo
        self.R = np.array(wo.rotation, dtype=float)
        self.t = np.array(wo.translation_m, dtype=float)
        self.first = 0 if start < 1 else min(start - 1, n_points - 1)
        self.last = n_points - 1 if end < 1 else min(end - 1, n_points - 1)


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
        self.owner = np.array([-1] * P + [w for w in range(W) for _ in (0, 1)], dtype=np.int64)
        self._idx = {c: i for i, c in enumerate(spec.coordinate_names)}
        # the tables of its points and wrap objects (kernel layout; bodies by the chain's body_index)
        bi = chain.body_index
        self.pt_kind = np.array([_POINT_KINDS[pt.kind] for pt in self.points], dtype=np.int64)
        self.pt_body = np.array([bi[pt.body] for pt in self.points], dtype=np.int64)
        self.pt_loc = np.array([pt.location_m for pt in self.points], dtype=float).reshape(P, 3)
        self.pt_coord = np.zeros(P, dtype=np.int64)
        self.pt_lo, self.pt_hi = np.zeros(P), np.zeros(P)
        for i, pt in enumerate(self.points):
            if pt.kind == "conditional":
                assert (
                    pt.coordinate is not None and pt.range_rad is not None
                )  # a conditional point has both (check_spec)
                self.pt_coord[i] = self._idx[pt.coordinate]
                self.pt_lo[i], self.pt_hi[i] = pt.range_rad
        self.moving = [i for i, pt in enumerate(self.points) if pt.kind == "moving"]
        self.mov_index = np.full(P, -1, dtype=np.int64)
        self.mov_index[self.moving] = np.arange(len(self.moving))
        axes = [quadrant_axis_sign(w.obj.quadrant) for w in self.wraps]
        self.w_kind = np.array([_KINDS[w.obj.kind] for w in self.wraps], dtype=np.int64)
        self.w_body = np.array([bi[w.obj.body] for w in self.wraps], dtype=np.int64)
        self.w_R = np.array([w.R for w in self.wraps], dtype=float).reshape(W, 3, 3)
        self.w_t = np.array([w.t for w in self.wraps], dtype=float).reshape(W, 3)
        self.w_first = np.array([w.first for w in self.wraps], dtype=np.int64)
        self.w_last = np.array([w.last for w in self.wraps], dtype=np.int64)
        self.w_radius = np.array([float(w.obj.radius_m) for w in self.wraps])
        self.w_length = np.array([float(w.obj.length_m) for w in self.wraps])
        self.w_dims = np.array([w.obj.dimensions_m for w in self.wraps], dtype=float).reshape(W, 3)
        self.w_axis = np.array([-1 if a is None else a for a, _ in axes], dtype=np.int64)
        self.w_sign = np.array([sg for _, sg in axes], dtype=np.int64)

    # ------------------------------------------------------------------ points
    def _moving(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Locations (N, P_m, 3) of the moving points in their bodies and their derivatives
        (N, P_m, n_q, 3) with respect to q."""
        N, nq = q.shape
        loc = np.zeros((N, len(self.moving), 3))
        dloc = np.zeros((N, len(self.moving), nq, 3))
        for m, i in enumerate(self.moving):
            pt = self.points[i]
            loc[:, m] = np.asarray(pt.location_m, dtype=float)
            for term in pt.terms:
                j = self._idx[term.coordinate]
                ax = np.asarray(term.axis, dtype=float)
                loc[:, m] += term.function(q[:, j])[:, None] * ax
                dloc[:, m, j] += term.function.derivative(q[:, j])[:, None] * ax
        return loc, dloc

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, pose: Pose, q: np.ndarray) -> PathResult:
        L, r, wrapped, passes = PathSet((self,)).evaluate(pose, q)
        return PathResult(L[:, 0], r[:, 0], wrapped, int(passes.max(initial=0)))


_POINT_TABLES = ("pt_kind", "pt_body", "pt_loc", "pt_coord", "pt_lo", "pt_hi")
_WRAP_TABLES = (
    "w_kind",
    "w_body",
    "w_R",
    "w_t",
    "w_first",
    "w_last",
    "w_radius",
    "w_length",
    "w_dims",
    "w_axis",
    "w_sign",
)


class PathSet:
    """Several muscles' paths on one chain, evaluated in one compiled call (their tables
    concatenated, :func:`thumbopt.model._path_kernel.evaluate_paths`)."""

    def __init__(self, paths: tuple[MusclePath, ...]) -> None:
        self.paths = tuple(paths)
        if not self.paths:
            raise ValueError("a PathSet needs at least one path")
        self.chain = self.paths[0].chain

        def offsets(sizes: list[int]) -> np.ndarray:
            return np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)

        self.pt_off = offsets([m.P for m in self.paths])
        self.w_off = offsets([len(m.wraps) for m in self.paths])
        self.owner_off = offsets([m.M for m in self.paths])
        self.tables = {
            name: np.ascontiguousarray(np.concatenate([getattr(m, name) for m in self.paths]))
            for name in _POINT_TABLES + _WRAP_TABLES
        }
        self.owner = np.ascontiguousarray(np.concatenate([m.owner for m in self.paths]))
        n_moving = offsets([len(m.moving) for m in self.paths])
        self.n_moving = int(n_moving[-1])
        self.mov_index = np.ascontiguousarray(
            np.concatenate(
                [np.where(m.mov_index >= 0, m.mov_index + n_moving[k], -1) for k, m in enumerate(self.paths)]
            )
        )

    def _moving(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        parts = [m._moving(q) for m in self.paths if m.moving]
        if not parts:
            N, nq = q.shape
            return np.zeros((N, 0, 3)), np.zeros((N, 0, nq, 3))
        return (
            np.ascontiguousarray(np.concatenate([a for a, _ in parts], axis=1)),
            np.ascontiguousarray(np.concatenate([b for _, b in parts], axis=1)),
        )

    def evaluate(self, pose: Pose, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(length_m (N, K), moment_arm_m (N, K, n_q), wrapped (N, W_total), passes (N, K)) of the
        K paths at ``q`` (N, n_q) and its ``pose``; wrapped columns are each path's wraps in turn."""
        q = np.ascontiguousarray(np.atleast_2d(np.asarray(q, dtype=float)))
        N, nq = q.shape
        R, p = pose.R_all, pose.p_all
        if R is None or p is None:  # a pose made from dicts: stack its bodies in the chain's order
            names = self.chain.body_index
            R = np.stack([np.broadcast_to(pose.R[b], (N, 3, 3)) for b in names], axis=1)
            p = np.stack([np.broadcast_to(pose.p[b], (N, 3)) for b in names], axis=1)
        loc, dloc = self._moving(q)
        K_ = len(self.paths)
        L = np.empty((N, K_))
        r = np.empty((N, K_, nq))
        wrapped = np.empty((N, int(self.w_off[-1])), dtype=np.bool_)
        passes = np.empty((N, K_), dtype=np.int64)
        t = self.tables
        _jit.first_call(
            "the muscle-path kernel",
            K.evaluate_paths,
            np.ascontiguousarray(R, dtype=float),
            np.ascontiguousarray(p, dtype=float),
            np.ascontiguousarray(pose.axis, dtype=float),
            np.ascontiguousarray(pose.centre, dtype=float),
            q,
            self.chain.ancestor_table,
            self.pt_off,
            *(t[name] for name in _POINT_TABLES),
            self.mov_index,
            loc,
            dloc,
            self.w_off,
            *(t[name] for name in _WRAP_TABLES),
            self.owner_off,
            self.owner,
            MAX_PASSES,
            ELLIPSOID_GRID,
            ELLIPSOID_REFINE,
            L,
            r,
            wrapped,
            passes,
        )
        return L, r, wrapped, passes
