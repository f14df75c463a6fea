"""The lowering as it was before plans (tests only): each call evaluated the spec's affine
structure numerically on the batch. Kept as the reference that the planned lowering
(:mod:`thumbopt.problems.lowering`) must reproduce (see support/lowering_check.py). It returns
the package's :class:`Lowered` (with its own :class:`Aff` pieces)."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from thumbopt.errors import SolverError
from thumbopt.problems.curvature import Analyzer
from thumbopt.problems.expr import Node, depends_on_activation
from thumbopt.problems.functions import CONVEX, FUNCTIONS, Cone, Linear, PiecewiseLinear, Product, Quadratic
from thumbopt.problems.lowering import EpigraphVar, Lowered, NotLowerable
from thumbopt.problems.shape import ProblemShape, component_index
from thumbopt.problems.spec import ProblemSpec


class Aff:
    """Batched affine map of the lowered variables: ``sum_g coef[g] @ x_g + const``.

    ``coef[g]`` has shape (N, k, size_g) for variable group g; ``const`` has shape (N, k).
    """

    __slots__ = ("coef", "const")

    def __init__(self, coef: dict[int, np.ndarray], const: np.ndarray) -> None:
        self.coef = coef
        self.const = const

    @property
    def k(self) -> int:
        return self.const.shape[1]

    @property
    def is_data(self) -> bool:
        return not self.coef

    def broadcast(self, k: int) -> Aff:
        if self.k == k:
            return self
        if self.k != 1:
            raise ValueError(f"cannot broadcast length {self.k} to {k}")
        return Aff({g: np.repeat(c, k, axis=1) for g, c in self.coef.items()}, np.repeat(self.const, k, axis=1))

    def __add__(self, other: Aff) -> Aff:
        k = max(self.k, other.k)
        a, b = self.broadcast(k), other.broadcast(k)
        coef = dict(a.coef)
        for g, c in b.coef.items():
            coef[g] = coef[g] + c if g in coef else c
        return Aff(coef, a.const + b.const)

    def __neg__(self) -> Aff:
        return Aff({g: -c for g, c in self.coef.items()}, -self.const)

    def __sub__(self, other: Aff) -> Aff:
        return self + (-other)

    def scale(self, s: np.ndarray | float) -> Aff:
        """Multiply elementwise by data ``s`` of shape (N, k), (N, 1) or a scalar."""
        s = np.asarray(s, dtype=float)
        if s.ndim == 0:
            return Aff({g: c * s for g, c in self.coef.items()}, self.const * s)
        k = max(self.k, s.shape[1])
        a = self.broadcast(k)
        s = np.broadcast_to(s, (s.shape[0], k))
        return Aff({g: c * s[:, :, None] for g, c in a.coef.items()}, a.const * s)

    def sum(self) -> Aff:
        return Aff(
            {g: c.sum(axis=1, keepdims=True) for g, c in self.coef.items()}, self.const.sum(axis=1, keepdims=True)
        )

    def dot(self, s: np.ndarray) -> Aff:
        """``self.scale(s).sum()`` (the dot product with data ``s`` of shape (N, k) or (N, 1)) in
        one pass per group, without the (N, k, size) product."""
        s = np.asarray(s, dtype=float)
        k = max(self.k, s.shape[1])
        a = self.broadcast(k)
        s = np.broadcast_to(s, (s.shape[0], k))
        return Aff(
            {g: np.einsum("nkv,nk->nv", c, s)[:, None, :] for g, c in a.coef.items()},
            (a.const * s).sum(axis=1, keepdims=True),
        )

    def index(self, i: int) -> Aff:
        return Aff({g: c[:, i : i + 1] for g, c in self.coef.items()}, self.const[:, i : i + 1])

    def split(self) -> list[Aff]:
        return [self.index(i) for i in range(self.k)]

    def evaluate(self, xs: list[np.ndarray]) -> np.ndarray:
        """(N, k) value for the variable groups ``xs[g]`` of shape (N, size_g)."""
        out = self.const.copy()
        for g, c in self.coef.items():
            out += np.einsum("nkv,nv->nk", c, xs[g])
        return out


class _Lowerer:
    def __init__(self, spec: ProblemSpec, shape: ProblemShape, data) -> None:
        self.spec, self.shape, self.data = spec, shape, data
        self.params = dict(spec.parameters)
        self.N = data.N
        self.sizes = [shape.n_muscles]
        self.epigraph: list[EpigraphVar] = []
        self.rows: list[Aff] = []
        self.eq_rows: list[Aff] = []
        self.dcp = Analyzer(self.params)
        #: node -> its Aff, or None where it is not affine: each subtree (by structure: the same
        #: ``dot(force, direction)`` in two constraints counts once) is evaluated once per lowering
        self._affine: dict[Node, Aff | None] = {}

    def err(self, message: str, *, accepted: Iterable[str] | str | None = None) -> SolverError:
        """An :class:`~thumbopt.problems.shape.ErrorFactory`: a SolverError (the spec was checked
        before lowering, so a failed check here is the caller's), naming what is accepted."""
        if accepted is None:
            return SolverError(message)
        return SolverError(f"{message} (accepted: {accepted if isinstance(accepted, str) else ', '.join(accepted)})")

    # -- leaves -------------------------------------------------------------------------------
    def const(self, value) -> Aff:
        v = np.atleast_1d(np.asarray(value, dtype=float))
        return Aff({}, np.broadcast_to(v, (self.N, v.shape[0])).copy())

    def quantity(self, name: str) -> Aff:
        d, N, n = self.data, self.N, self.shape.n_muscles
        if name == "force":
            return Aff({0: d.C[:, 0:3, :]}, np.zeros((N, 3)))
        if name == "torque":
            return Aff({0: d.C[:, 3:, :]}, np.zeros((N, d.C.shape[1] - 3)))
        if name == "activation":
            return Aff({0: np.broadcast_to(np.eye(n), (N, n, n))}, np.zeros((N, n)))
        if name == "muscle_force":
            return Aff({0: d.max_force_N[:, :, None] * np.eye(n)}, np.zeros((N, n)))
        if name == "stress":
            return Aff({0: (d.max_force_N / d.pcsa_cm2)[:, :, None] * np.eye(n)}, np.zeros((N, n)))
        return Aff({}, getattr(d, name).copy())  # direction, perp1, perp2

    def new_var(self, k: int) -> tuple[int, Aff]:
        g = len(self.sizes)
        self.sizes.append(k)
        return g, Aff({g: np.broadcast_to(np.eye(k), (self.N, k, k))}, np.zeros((self.N, k)))

    # -- affine -------------------------------------------------------------------------------
    def affine(self, node: Node) -> Aff:
        """The Aff of an affine ``node`` (memoized; no Aff is changed in place after it is made)."""
        if node in self._affine:
            hit = self._affine[node]
        else:
            try:
                hit = self._affine_of(node)
            except _NonAffine:
                hit = None
            self._affine[node] = hit
        if hit is None:
            raise _NonAffine(node)
        return hit

    def _affine_of(self, node: Node) -> Aff:
        k = node.kind
        if k == "num":
            return self.const(node.value)
        if k == "vec":
            return self.const(node.value)
        if k == "param":
            return self.const(self.params[node.value])
        if k == "target":
            t = self.data.targets.get(node.value)
            if t is None:
                raise SolverError(f"target {node.value!r} has no value in the data (resolve targets before lowering)")
            return Aff({}, np.asarray(t, dtype=float)[:, None].copy())
        if k == "quantity":
            return self.quantity(node.value)
        if k == "component":
            return self.quantity(node.args[0].value).index(component_index(node, self.shape, self.err))
        if k == "neg":
            return -self.affine(node.args[0])
        if k == "add":
            return self.affine(node.args[0]) + self.affine(node.args[1])
        if k == "sub":
            return self.affine(node.args[0]) - self.affine(node.args[1])
        if k in ("mul", "div"):
            x, y = self.affine(node.args[0]), self.affine(node.args[1])
            if k == "div":
                return x.scale(1.0 / y.const)
            if x.is_data:
                return y.scale(x.const)
            if y.is_data:
                return x.scale(y.const)
            raise NotLowerable(f"`{node}` multiplies two expressions of the activations")
        if k == "call":
            fn = FUNCTIONS[node.value]
            if not depends_on_activation(node):
                with np.errstate(all="ignore"):
                    return Aff({}, fn.evaluate([self.affine(a).const for a in node.args]))
            rule = fn.lowering
            if isinstance(rule, (Linear, Product)):
                args = [self.affine(a) for a in node.args]
                out = rule.apply(args)
                if out is None:
                    raise NotLowerable(f"`{node}` multiplies two expressions of the activations")
                return out
            raise _NonAffine(node)
        raise NotLowerable(f"cannot lower `{node}`")  # pragma: no cover

    def try_affine(self, node: Node) -> Aff | None:
        try:
            return self.affine(node)
        except _NonAffine:
            return None

    # -- constant weights ---------------------------------------------------------------------
    def weight(self, node: Node) -> np.ndarray | None:
        """The constant (N, k) value of ``node`` if it is free of activations, else None."""
        if depends_on_activation(node):
            return None
        return self.affine(node).const

    @staticmethod
    def sign_of(w: np.ndarray) -> int:
        if np.all(w >= 0):
            return 1
        if np.all(w <= 0):
            return -1
        return 0

    # -- convex / concave lowering -------------------------------------------------------------
    def lower(self, node: Node, s: int) -> Aff:
        """Affine t with ``s * node <= s * t`` attainable with equality (epigraph when needed)."""
        aff = self.try_affine(node)
        if aff is not None:
            return aff
        k = node.kind
        if k == "neg":
            return -self.lower(node.args[0], -s)
        if k == "add":
            return self.lower(node.args[0], s) + self.lower(node.args[1], s)
        if k == "sub":
            return self.lower(node.args[0], s) - self.lower(node.args[1], -s)
        if k in ("mul", "div") or (k == "call" and isinstance(FUNCTIONS[node.value].lowering, Product)):
            a, b = node.args
            w, other = (self.weight(a), b) if self.weight(a) is not None else (self.weight(b), a)
            if w is None:
                raise NotLowerable(f"`{node}` multiplies two expressions of the activations")
            if k == "div":
                w = 1.0 / w
            sg = self.sign_of(w)
            if sg == 0:
                raise NotLowerable(f"`{node}` scales a nonlinear expression by weights of mixed sign")
            out = self.lower(other, s * sg).scale(w)
            return out.sum() if k == "call" else out
        if k == "call":
            fn = FUNCTIONS[node.value]
            simpler = self.signed(node)
            if simpler is not None:
                return self.lower(simpler, s)
            rule = fn.lowering
            if isinstance(rule, Linear):  # increasing in its arguments (sum)
                return rule.apply([self.lower(a, s) for a in node.args])
            if isinstance(rule, PiecewiseLinear) and s == (1 if fn.curvature == CONVEX else -1):
                if rule.nested:
                    args = [self.lower(a, s) for a in node.args]
                else:
                    maybe = [self.try_affine(a) for a in node.args]
                    args = [a for a in maybe if a is not None]
                    if len(args) < len(maybe):
                        raise NotLowerable(f"`{node}`: {fn.name} of a nonlinear argument of unknown sign")
                pieces = rule.pieces([[a] for a in args])
                t = self.epigraph_var("max" if s == 1 else "min", pieces, pieces[0].k)
                return t.sum() if rule.total else t
            if isinstance(rule, (Quadratic, Cone)):
                raise NotLowerable(f"`{node}` needs a second-order cone here (not an LP or a linearly constrained QP)")
        raise NotLowerable(f"cannot lower `{node}` in a {'convex' if s == 1 else 'concave'} position")

    def signed(self, node: Node) -> Node | None:
        """An equivalent tree for a call whose nonlinear argument has a known sign (the table's
        ``signed`` rule, e.g. ``abs(v) = v`` for v >= 0), or None."""
        if len(node.args) != 1 or self.try_affine(node.args[0]) is not None:
            return None
        return FUNCTIONS[node.value].signed(node, self.dcp(node.args[0]).sign)

    def epigraph_var(self, mode: str, pieces: list[Aff], k: int) -> Aff:
        g, t = self.new_var(k)
        for p in pieces:
            self.rows.append(p - t if mode == "max" else t - p)
        self.epigraph.append(EpigraphVar(g, mode, tuple(pieces)))
        return t

    def pieces(self, node: Node, s: int) -> list[Aff] | None:
        """Affine pieces P_j with ``s * node = max_j P_j`` when node is one atom plus affine terms."""
        aff = self.try_affine(node)
        if aff is not None:
            return [aff if s == 1 else -aff]
        k = node.kind
        if k == "neg":
            return self.pieces(node.args[0], -s)
        if k in ("add", "sub"):
            a, b = node.args
            sb = s if k == "add" else -s
            fa, fb = self.try_affine(a), self.try_affine(b)
            if fb is not None:
                pa = self.pieces(a, s)
                return None if pa is None else [p + fb.scale(sb) for p in pa]
            if fa is not None:
                pb = self.pieces(b, sb)
                return None if pb is None else [fa.scale(s) + p for p in pb]
            return None
        if k == "mul":
            a, b = node.args
            w, other = (self.weight(a), b) if self.weight(a) is not None else (self.weight(b), a)
            if w is None or w.shape[1] != 1 or self.sign_of(w) == 0:
                return None
            inner = self.pieces(other, s * self.sign_of(w))
            return None if inner is None else [p.scale(np.abs(w)) for p in inner]
        if k == "call":
            fn = FUNCTIONS[node.value]
            simpler = self.signed(node)
            if simpler is not None:
                return self.pieces(simpler, s)
            rule = fn.lowering
            if isinstance(rule, PiecewiseLinear) and not rule.total and s == (1 if fn.curvature == CONVEX else -1):
                lists = []
                for a in node.args:
                    aff = self.try_affine(a)
                    ps = [aff.scale(s)] if aff is not None else (self.pieces(a, s) if rule.nested else None)
                    if ps is None:
                        return None
                    lists.append(ps)
                return rule.pieces(lists)
        return None

    # -- spec ---------------------------------------------------------------------------------
    def constraint(self, node: Node) -> None:
        lhs, rhs = node.args
        if node.value == "==":
            self.eq_rows.append(self.affine(lhs) - self.affine(rhs))
            return
        e = Node("sub", None, (lhs, rhs) if node.value == "<=" else (rhs, lhs))
        ps = self.pieces(e, 1)
        if ps is not None:
            self.rows.extend(ps)
        else:
            self.rows.append(self.lower(e, 1))

    def objective(self) -> tuple[Aff, list[tuple[float, Aff]], float]:
        sign = -1.0 if self.spec.sense == "maximize" else 1.0
        lin: list[Aff] = []
        quad: list[tuple[float, Aff]] = []
        self._split(self.spec.objective, sign, lin, quad)
        total = self.const(0.0)
        for a in lin:
            total = total + a
        return total, quad, sign

    def _split(self, node: Node, w: float, lin: list[Aff], quad: list[tuple[float, Aff]]) -> None:
        """Add ``w * node`` (minimized) to the linear terms ``lin`` and quadratic terms ``quad``."""
        aff = self.try_affine(node)
        if aff is not None:
            lin.append(aff.scale(w))
            return
        k = node.kind
        if k == "neg":
            return self._split(node.args[0], -w, lin, quad)
        if k in ("add", "sub"):
            self._split(node.args[0], w, lin, quad)
            return self._split(node.args[1], w if k == "add" else -w, lin, quad)
        if k in ("mul", "div"):
            a, b = node.args
            wa, wb = self.weight(a), self.weight(b)
            c, other = (wa, b) if wa is not None else (wb, a)
            if c is not None and c.shape[1] == 1 and np.all(c == c[0, 0]):
                scalar = float(c[0, 0])
                return self._split(other, w * (1.0 / scalar if k == "div" else scalar), lin, quad)
        if k == "call" and w > 0 and isinstance(FUNCTIONS[node.value].lowering, Quadratic):
            simpler = self.signed(node)
            if simpler is not None:
                return self._split(simpler, w, lin, quad)
            u = self.try_affine(node.args[0])
            if u is None and self.dcp(node.args[0]).sign[0]:
                # increasing for a nonnegative argument: its epigraph t >= v >= 0 is the same problem
                u = self.lower(node.args[0], 1)
            if u is not None:
                quad.append((w, u))
                return
        t = self.lower(node, 1 if w > 0 else -1)
        lin.append(t.scale(w))


class _NonAffine(Exception):
    pass


def lower(spec: ProblemSpec, shape: ProblemShape, data) -> Lowered:
    """Lower ``spec`` on the batch ``data`` (a TaskData with every target set).

    Raises :class:`NotLowerable` when the spec needs a cone, :class:`SolverError` when a target
    has no value.
    """
    lw = _Lowerer(spec, shape, data)
    for _key, node in spec.constraints:
        lw.constraint(node)
    lin, quad, sign = lw.objective()

    N = data.N
    sizes = tuple(lw.sizes)
    n = sum(sizes)
    offsets = np.concatenate([[0], np.cumsum(sizes)])

    def dense(affs: list[Aff]) -> tuple[np.ndarray, np.ndarray]:
        m = sum(a.k for a in affs)
        M = np.zeros((N, m, n))
        c = np.zeros((N, m))
        row = 0
        for a in affs:
            for g, coef in a.coef.items():
                M[:, row : row + a.k, offsets[g] : offsets[g + 1]] += coef
            c[:, row : row + a.k] = a.const
            row += a.k
        return M, c

    G, g_const = dense(lw.rows)
    A, a_const = dense(lw.eq_rows)
    Q, q_const = dense([lin])
    q, r = Q[:, 0, :], q_const[:, 0]
    P = None
    if quad:
        P = np.zeros((N, n, n))
        for w, u in quad:
            U, u0 = dense([u])
            P += 2.0 * w * np.einsum("nkv,nkw->nvw", U, U)
            q = q + 2.0 * w * np.einsum("nkv,nk->nv", U, u0)
            r = r + w * np.einsum("nk,nk->n", u0, u0)
    lo, hi = spec.activation_bounds
    lb = np.full((N, n), -np.inf)
    ub = np.full((N, n), np.inf)
    lb[:, : sizes[0]] = lo
    ub[:, : sizes[0]] = hi
    return Lowered(
        P=P,
        q=q,
        r=r,
        G=G,
        h=-g_const,
        A=A,
        b=-a_const,
        lb=lb,
        ub=ub,
        sign=sign,
        n_activation=sizes[0],
        epigraph=tuple(lw.epigraph),
        sizes=sizes,
    )
