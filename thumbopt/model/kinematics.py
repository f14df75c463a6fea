"""Forward kinematics of a reduced thumb model, batched over a leading sample axis.

Every body is fixed in its parent or moves through one revolute joint; the base body is the
identity frame. For joint angles ``q`` of shape (N, n_q) (radians, model coordinates) the chain
gives each body's pose in the base frame, each joint's axis and centre in the base frame, and
Jacobians of body-fixed points. No Python loop over N.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from thumbopt.errors import ModelFormatError
from thumbopt.model import spatial
from thumbopt.model.spec import ModelSpec


@dataclass(frozen=True)
class Pose:
    """Body poses and joint axes at N postures.

    R : dict body -> (N, 3, 3) rotation of the body frame in the base frame.
    p : dict body -> (N, 3) origin of the body frame in the base frame (m).
    axis : (N, n_q, 3) unit joint axes in the base frame, already scaled by d(angle)/dq.
    centre : (N, n_q, 3) a point on each joint axis in the base frame (m).
    """

    R: dict[str, np.ndarray]
    p: dict[str, np.ndarray]
    axis: np.ndarray
    centre: np.ndarray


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
        self._fixed = {}
        for name in self.order:
            b = by_name[name]
            Rpf = np.array(b.parent_offset_rotation)
            ppf = np.array(b.parent_offset_m)
            Rbm = np.array(b.child_offset_rotation)
            pbm = np.array(b.child_offset_m)
            Rmb, pmb = spatial.invert(Rbm, pbm)
            self._fixed[name] = (Rpf, ppf, Rmb, pmb)

    def coordinate_index(self, name: str) -> int:
        return self._index[name]

    def pose(self, q: np.ndarray) -> Pose:
        """Poses at ``q`` (N, n_q) radians."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        N, nq = q.shape
        if nq != len(self.coordinate_names):
            raise ValueError(f"q must have shape (N, {len(self.coordinate_names)}), got {q.shape}")
        R = {self.base: np.broadcast_to(np.eye(3), (N, 3, 3))}
        p = {self.base: np.zeros((N, 3))}
        axis = np.zeros((N, nq, 3))
        centre = np.zeros((N, nq, 3))
        for name in self.order:
            b = self.bodies[name]
            Rpf, ppf, Rmb, pmb = self._fixed[name]
            RP, pP = R[b.parent], p[b.parent]
            RF = RP @ Rpf  # joint frame F in base
            pF = pP + RP @ ppf
            if b.joint is not None:
                j = self._index[b.joint.coordinate]
                ax = np.asarray(b.joint.axis, dtype=float)
                ax = ax / np.linalg.norm(ax)
                angle = b.joint.slope * q[:, j] + b.joint.intercept
                RM = RF @ spatial.axis_angle(ax, angle)
                axis[:, j] = b.joint.slope * (RF @ ax)
                centre[:, j] = pF
            else:
                RM = RF
            R[name] = RM @ Rmb
            p[name] = pF + RM @ pmb
        return Pose(R, p, axis, centre)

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
