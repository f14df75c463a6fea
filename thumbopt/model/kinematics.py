"""Forward kinematics of a reduced thumb model, batched over a leading sample axis.

Every body is fixed in its parent or moves through one revolute joint; the base body is the
identity frame. For joint angles ``q`` of shape (N, n_q) (radians, model coordinates) the chain
gives each body's pose in the base frame, each joint's axis and centre in the base frame, and
Jacobians of body-fixed points. No Python loop over N: the poses are one compiled loop over the
samples (:func:`thumbopt.model._sample_kernel.chain_pose`, the bodies' fixed transforms and
joints tabulated here once per chain).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from thumbopt import _jit
from thumbopt.errors import ModelFormatError
from thumbopt.model import _sample_kernel, spatial
from thumbopt.model.spec import ModelSpec


@dataclass(frozen=True)
class Pose:
    """Body poses and joint axes at N postures.

    R : dict body -> (N, 3, 3) rotation of the body frame in the base frame.
    p : dict body -> (N, 3) origin of the body frame in the base frame (m).
    axis : (N, n_q, 3) unit joint axes in the base frame, already scaled by d(angle)/dq.
    centre : (N, n_q, 3) a point on each joint axis in the base frame (m).
    R_all, p_all : (N, B, 3, 3) and (N, B, 3), every body's R and p stacked in the order of
        :attr:`Chain.body_index` (the arrays the dicts' entries are views of; None for a pose
        built from dicts alone).
    """

    R: dict[str, np.ndarray]
    p: dict[str, np.ndarray]
    axis: np.ndarray
    centre: np.ndarray
    R_all: np.ndarray | None = None
    p_all: np.ndarray | None = None


class Chain:
    """The kinematic tree of a :class:`ModelSpec`, compiled once."""

    def __init__(self, spec: ModelSpec) -> None:
        self.spec = spec
        self.base = spec.base_body
        self.coordinate_names = spec.coordinate_names
        self._index = {c: i for i, c in enumerate(self.coordinate_names)}
        by_name = {b.name: b for b in spec.bodies}
        order: list[str] = []
        seen: set[str] = set()

        def visit(name: str, stack: tuple[str, ...]) -> None:
            if name == self.base or name in seen:
                return
            if name in stack:
                raise ModelFormatError(f"body loop through {name!r}", key="body")
            b = by_name[name]
            visit(b.parent, stack + (name,))
            seen.add(name)
            order.append(name)

        for b in spec.bodies:
            visit(b.name, ())
        self.order = tuple(order)
        self.bodies = by_name
        # ancestors: joint coordinate indices on the path from the base to each body
        self.ancestors: dict[str, tuple[int, ...]] = {self.base: ()}
        for name in self.order:
            b = by_name[name]
            own = (self._index[b.joint.coordinate],) if b.joint is not None else ()
            self.ancestors[name] = self.ancestors[b.parent] + own
        # rigid groups: a body and everything fixed to it without a joint share a group id
        self.rigid_group: dict[str, str] = {self.base: self.base}
        for name in self.order:
            b = by_name[name]
            self.rigid_group[name] = name if b.joint is not None else self.rigid_group[b.parent]
        #: Index of each body in the stacked pose arrays (``Pose.R_all``): the base 0, then ``order``.
        self.body_index: dict[str, int] = {self.base: 0, **{name: k + 1 for k, name in enumerate(self.order)}}
        B = len(self.order) + 1
        #: (B, n_q) bool: the joints between the base and each body (rows by ``body_index``).
        self.ancestor_table = np.zeros((B, len(self.coordinate_names)), dtype=np.bool_)
        for name, k in self.body_index.items():
            self.ancestor_table[k, list(self.ancestors[name])] = True
        # the kernel's tables, rows by body_index (row 0, the base, is never read)
        t = dict(
            parent=np.zeros(B, dtype=np.int64),
            coord=np.full(B, -1, dtype=np.int64),
            axis=np.zeros((B, 3)),
            slope=np.zeros(B),
            intercept=np.zeros(B),
            Rpf=np.zeros((B, 3, 3)),
            ppf=np.zeros((B, 3)),
            Rmb=np.zeros((B, 3, 3)),
            pmb=np.zeros((B, 3)),
            K=np.zeros((B, 3, 3)),
            KK=np.zeros((B, 3, 3)),
        )
        for name in self.order:
            b = by_name[name]
            k = self.body_index[name]
            t["parent"][k] = self.body_index[b.parent]
            t["Rpf"][k] = np.array(b.parent_offset_rotation)
            t["ppf"][k] = np.array(b.parent_offset_m)
            t["Rmb"][k], t["pmb"][k] = spatial.invert(np.array(b.child_offset_rotation), np.array(b.child_offset_m))
            if b.joint is not None:
                ax = np.asarray(b.joint.axis, dtype=float)
                ax = ax / np.linalg.norm(ax)
                t["coord"][k] = self._index[b.joint.coordinate]
                t["axis"][k] = ax
                t["slope"][k] = b.joint.slope
                t["intercept"][k] = b.joint.intercept
                t["K"][k], t["KK"][k] = spatial.cross_matrices(ax)
        self._tables = t

    def coordinate_index(self, name: str) -> int:
        return self._index[name]

    def pose(self, q: np.ndarray) -> Pose:
        """Poses at ``q`` (N, n_q) radians."""
        q = np.ascontiguousarray(np.atleast_2d(np.asarray(q, dtype=float)))
        N, nq = q.shape
        if nq != len(self.coordinate_names):
            raise ValueError(f"q must have shape (N, {len(self.coordinate_names)}), got {q.shape}")
        B = len(self.body_index)
        R = np.empty((N, B, 3, 3))
        p = np.empty((N, B, 3))
        axis = np.zeros((N, nq, 3))
        centre = np.zeros((N, nq, 3))
        t = self._tables
        _jit.first_call(
            "the model's kinematics",
            _sample_kernel.chain_pose,
            q,
            t["parent"],
            t["coord"],
            t["axis"],
            t["slope"],
            t["intercept"],
            t["Rpf"],
            t["ppf"],
            t["Rmb"],
            t["pmb"],
            t["K"],
            t["KK"],
            R,
            p,
            axis,
            centre,
        )
        names = self.body_index
        return Pose({b: R[:, k] for b, k in names.items()}, {b: p[:, k] for b, k in names.items()}, axis, centre, R, p)

    def point_jacobian(self, pose: Pose, body: str, x_base: np.ndarray) -> np.ndarray:
        """d x / d q for points fixed on ``body`` at base-frame positions ``x_base`` (N, ..., 3).

        Returns (N, ..., n_q, 3): column j is ``axis_j x (x - centre_j)`` for joints j between
        the base and ``body``, zero otherwise.
        """
        x = np.asarray(x_base, dtype=float)
        N = x.shape[0]
        nq = pose.axis.shape[1]
        J = np.zeros(x.shape[:-1] + (nq, 3))
        extra = x.ndim - 2
        for j in self.ancestors[body]:
            a = pose.axis[:, j].reshape((N,) + (1,) * extra + (3,))
            c = pose.centre[:, j].reshape((N,) + (1,) * extra + (3,))
            J[..., j, :] = np.cross(a, x - c)
        return J
