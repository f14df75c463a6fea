"""Lower a spec tree to batched standard forms in numpy (no CVXPY on this path).

The lowered problem over ``x = (activations, epigraph variables)`` is::

    minimize    1/2 x' P x + q.x + r
    subject to  G x <= h,   A x == b,   lb <= x <= ub

with every array batched over the N samples. The spec's objective value is ``sign * f(x)``
(``sign = -1`` for maximize). Rules (DCP has been checked on the CVXPY side first):

- affine expressions become rows directly; products need one side free of the activations;
- a constraint ``lhs <= rhs`` whose ``lhs - rhs`` is one piecewise-linear atom plus affine terms
  (``abs(u) <= r``, ``max(v) <= r``, ``r <= min(v)``) expands into its pieces without a new
  variable: ``abs(u) <= r`` gives the rows ``u - r <= 0`` then ``-u - r <= 0``;
- other convex piecewise-linear atoms (abs, max, norm1 in convex position; min in concave
  position) get epigraph variables ``t`` with rows ``piece - t <= 0`` (``t - piece <= 0`` for
  min); their values at a given activation are the max (min) of their pieces, so any backend's
  activations can be completed to a full ``x`` (:meth:`Lowered.complete_x`);
- ``sum_squares(u)`` with affine ``u`` and a positive weight in a minimized objective is the
  quadratic part ``P = 2 U'U``;
- ``norm2`` anywhere and ``sum_squares`` in a constraint need a cone: :class:`NotLowerable`.

For the seed LP (``problems/max_force.toml``) this gives n = 9 variables and m = 6 rows in the
order off_axis_1 (+, -), off_axis_2 (+, -), axial_torque (+, -).

The tree is walked once per compiled problem, not per batch: :func:`plan_lowering` lowers it to
:class:`SymAff` rows whose coefficients are polynomials (:class:`Poly`) in the per-sample data
features (entries of C, direction vectors, max forces, stress per activation, targets). The
resulting :class:`LoweringPlan` evaluates every lowered array on a batch in one pass: the weight
polynomials (e.g. ``perp1 - 0.17 direction`` for a row) as a few weighted sums of feature rows,
then one batched product with C (``(N, m, n_out) @ (N, n_out, n)``) and elementwise products
with the max forces and stresses. :meth:`CompiledProblem.lowered
<thumbopt.problems.compiled.CompiledProblem.lowered>` keeps the plan.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from thumbopt.errors import SolverError
from thumbopt.problems.curvature import Analyzer
from thumbopt.problems.expr import Node, depends_on_activation
from thumbopt.problems.functions import CONVEX, FUNCTIONS, Cone, Linear, PiecewiseLinear, Product, Quadratic
from thumbopt.problems.shape import ProblemShape, component_index
from thumbopt.problems.spec import ProblemSpec
from thumbopt.solvers.base import StandardLP
from thumbopt.solvers.qp import StandardQP


class NotLowerable(Exception):
    """The spec is not an LP or a QP with linear constraints (it needs a cone)."""


class Aff:
    """Batched affine map of the lowered variables: ``sum_g coef[g] @ x_g + const``.

    ``coef[g]`` has shape (N, k, size_g) for variable group g; ``const`` has shape (N, k).
    """

    __slots__ = ("coef", "const")

    def __init__(self, coef: dict[int, np.ndarray], const: np.ndarray) -> None:
        self.coef = coef
        self.const = const

    def evaluate(self, xs: list[np.ndarray]) -> np.ndarray:
        """(N, k) value for the variable groups ``xs[g]`` of shape (N, size_g)."""
        out = self.const.copy()
        for g, c in self.coef.items():
            out += np.einsum("nkv,nv->nk", c, xs[g])
        return out


Monomial = tuple[int, ...]


class Poly:
    """A per-sample tensor of shape ``shape`` whose entries are polynomials in the data features:
    ``sum_m terms[m] * prod_{i in m} f_i`` (a monomial ``m`` is a sorted tuple of feature ids,
    ``()`` the constant; ``terms[m]`` a constant array of shape ``shape``). Built once per plan.
    """

    __slots__ = ("shape", "terms")

    def __init__(self, shape: tuple[int, ...], terms: dict[Monomial, np.ndarray]) -> None:
        self.shape = shape
        self.terms = {m: c for m, c in terms.items() if np.any(c != 0)}

    @staticmethod
    def constant(value) -> Poly:
        v = np.asarray(value, dtype=float)
        return Poly(v.shape, {(): v.copy()})

    @staticmethod
    def features(ids: np.ndarray) -> Poly:
        """Entry ``idx`` is the feature ``ids[idx]``."""
        terms: dict[Monomial, np.ndarray] = {}
        for idx in np.ndindex(ids.shape):
            one = np.zeros(ids.shape)
            one[idx] = 1.0
            terms[(int(ids[idx]),)] = one
        return Poly(ids.shape, terms)

    @property
    def is_constant(self) -> bool:
        return all(m == () for m in self.terms)

    def value(self) -> np.ndarray:
        """The constant value (``is_constant`` only)."""
        return self.terms.get((), np.zeros(self.shape)).copy()

    def map(self, f) -> Poly:
        """Apply the linear map ``f`` to every coefficient array."""
        terms = {m: f(c) for m, c in self.terms.items()}
        shape = f(np.zeros(self.shape)).shape
        return Poly(shape, terms)

    def broadcast(self, shape: tuple[int, ...]) -> Poly:
        return self if shape == self.shape else self.map(lambda c: np.broadcast_to(c, shape).copy())

    def __add__(self, other: Poly) -> Poly:
        shape = np.broadcast_shapes(self.shape, other.shape)
        terms = {m: np.broadcast_to(c, shape).copy() for m, c in self.terms.items()}
        for m, c in other.terms.items():
            terms[m] = terms[m] + c if m in terms else np.broadcast_to(c, shape).copy()
        return Poly(shape, terms)

    def __neg__(self) -> Poly:
        return self.map(lambda c: -c)

    def __mul__(self, other: Poly | float) -> Poly:
        """Elementwise product (broadcast like numpy)."""
        if not isinstance(other, Poly):
            return self.map(lambda c: c * other)
        shape = np.broadcast_shapes(self.shape, other.shape)
        terms: dict[Monomial, np.ndarray] = {}
        for m1, c1 in self.terms.items():
            for m2, c2 in other.terms.items():
                m = tuple(sorted(m1 + m2))
                prod = np.broadcast_to(c1 * c2, shape)
                terms[m] = terms[m] + prod if m in terms else prod.copy()
        return Poly(shape, terms)


class SymAff:
    """An affine map of the lowered variables whose coefficients are :class:`Poly` in the data:
    ``coef[g]`` of shape (k, size_g), ``const`` of shape (k,) (the plan of an :class:`Aff`)."""

    __slots__ = ("coef", "const")

    def __init__(self, coef: dict[int, Poly], const: Poly) -> None:
        self.coef = coef
        self.const = const

    @property
    def k(self) -> int:
        return self.const.shape[0]

    @property
    def is_data(self) -> bool:
        return not self.coef

    def _map(self, f) -> SymAff:
        return SymAff({g: c.map(f) for g, c in self.coef.items()}, self.const.map(f))

    def broadcast(self, k: int) -> SymAff:
        if self.k == k:
            return self
        if self.k != 1:
            raise ValueError(f"cannot broadcast length {self.k} to {k}")
        return self._map(lambda c: np.repeat(c, k, axis=0))

    def __add__(self, other: SymAff) -> SymAff:
        k = max(self.k, other.k)
        a, b = self.broadcast(k), other.broadcast(k)
        coef = dict(a.coef)
        for g, c in b.coef.items():
            coef[g] = coef[g] + c if g in coef else c
        return SymAff(coef, a.const + b.const)

    def __neg__(self) -> SymAff:
        return self._map(lambda c: -c)

    def __sub__(self, other: SymAff) -> SymAff:
        return self + (-other)

    def scale(self, s: Poly | float) -> SymAff:
        """Multiply elementwise by data ``s`` of shape (k,), (1,) or a scalar."""
        if not isinstance(s, Poly) or s.shape == ():
            return SymAff({g: c * s for g, c in self.coef.items()}, self.const * s)
        k = max(self.k, s.shape[0])
        a = self.broadcast(k)
        s = s.broadcast((k,))
        col = s.map(lambda c: c[:, None])
        return SymAff({g: c * col for g, c in a.coef.items()}, a.const * s)

    def sum(self) -> SymAff:
        return self._map(lambda c: c.sum(axis=0, keepdims=True))

    def dot(self, s: Poly) -> SymAff:
        """``self.scale(s).sum()``: the dot product with data ``s`` of shape (k,) or (1,)."""
        return self.scale(s).sum()

    def index(self, i: int) -> SymAff:
        return self._map(lambda c: c[i : i + 1])

    def split(self) -> list[SymAff]:
        return [self.index(i) for i in range(self.k)]


@dataclass(frozen=True)
class EpigraphVar:
    """Epigraph variables of group ``group``: the max (``mode="max"``) or min of ``pieces``."""

    group: int
    mode: str
    pieces: tuple[Aff, ...]


@dataclass(frozen=True)
class Lowered:
    """A spec lowered on a batch.

    Attributes
    ----------
    P : (N, n, n) or None (no quadratic part); q : (N, n); r : (N,) (minimized objective f).
    G : (N, m, n), h : (N, m) inequality rows; A : (N, p, n), b : (N, p) equality rows.
    lb, ub : (N, n) bounds (activation bounds, then -inf/inf for epigraph variables).
    sign : spec objective = sign * f(x) (-1 when the spec maximizes).
    n_activation : the first n_activation entries of x are the activations.
    epigraph : how to complete x from the activations.
    sizes : sizes of the variable groups (group 0: activations).
    """

    P: np.ndarray | None
    q: np.ndarray
    r: np.ndarray
    G: np.ndarray
    h: np.ndarray
    A: np.ndarray
    b: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    sign: float
    n_activation: int
    epigraph: tuple[EpigraphVar, ...]
    sizes: tuple[int, ...]

    @property
    def n(self) -> int:
        return self.q.shape[1]

    def complete_x(self, activations: np.ndarray) -> np.ndarray:
        """(N, n) full variable vector from (N, n_activation) activations (epigraph values filled)."""
        N = activations.shape[0]
        xs: list[np.ndarray] = [np.asarray(activations, dtype=float)]
        xs += [np.full((N, s), np.nan) for s in self.sizes[1:]]
        for ev in self.epigraph:  # in creation order: inner variables first
            vals = np.stack([p.evaluate(xs) for p in ev.pieces])
            xs[ev.group] = vals.max(axis=0) if ev.mode == "max" else vals.min(axis=0)
        return np.concatenate(xs, axis=1)

    def objective_value(self, x: np.ndarray) -> np.ndarray:
        """(N,) spec objective at x (N, n)."""
        with np.errstate(invalid="ignore", over="ignore"):
            f = np.einsum("nv,nv->n", self.q, x) + self.r
            if self.P is not None:
                f = f + 0.5 * np.einsum("nv,nvw,nw->n", x, self.P, x)
        return self.sign * f

    def standard_lp(self) -> StandardLP:
        """maximize c.x s.t. G x <= h, lb <= x <= ub: the inequality rows, then each equality row
        as ``a.x <= b`` and, after all of them, ``-a.x <= -b`` (LP specs only: P is None)."""
        if self.A.shape[1]:
            G = np.concatenate([self.G, self.A, -self.A], axis=1)
            h = np.concatenate([self.h, self.b, -self.b], axis=1)
        else:  # no equality rows: the inequality rows themselves (not copied)
            G, h = self.G, self.h
        return StandardLP(c=-self.q, G=G, h=h, lb=self.lb, ub=self.ub)

    def standard_qp(self) -> StandardQP:
        """minimize 1/2 x'Px + q.x s.t. G x <= h, A x == b, lb <= x <= ub (P = 0 for an LP)."""
        N, n = self.q.shape
        P = self.P if self.P is not None else np.zeros((N, n, n))
        return StandardQP(P=P, q=self.q, G=self.G, h=self.h, A=self.A, b=self.b, lb=self.lb, ub=self.ub)


class _Features:
    """The data features a plan reads, one row each: the entries of C, direction, perp1, perp2,
    max forces, stress per activation (max force / PCSA) and the targets, then derived rows
    (functions of earlier rows that are not polynomials, e.g. ``1 / target``)."""

    def __init__(self, shape: ProblemShape, target_names: tuple[str, ...]) -> None:
        n_out, n = shape.n_out, shape.n_muscles
        sizes = [
            ("C", n_out * n),
            ("direction", 3),
            ("perp1", 3),
            ("perp2", 3),
            ("max_force_N", n),
            ("stress", n),
        ] + [(f"target:{t}", 1) for t in target_names]
        self.blocks: dict[str, tuple[int, int]] = {}
        off = 0
        for name, size in sizes:
            self.blocks[name] = (off, off + size)
            off += size
        self.n_base = off
        self.ids: dict[str, np.ndarray] = {name: np.arange(a, b) for name, (a, b) in self.blocks.items()}
        self.ids["C"] = self.ids["C"].reshape(n_out, n)
        #: (function of (N, k) arrays, its argument polynomials) per derived block, in order
        self.derived: list[tuple[Callable[[list[np.ndarray]], np.ndarray], list[Poly], int]] = []

    @property
    def n(self) -> int:
        return self.n_base + sum(size for _f, _a, size in self.derived)

    def base(self, data, used: set[int] | None = None) -> np.ndarray:
        """(n, N) rows of ``data`` (only the blocks holding ``used`` ids; derived rows empty)."""
        N = data.N
        rows = np.empty((self.n, N))
        for name, (a, b) in self.blocks.items():
            if used is not None and not any(a <= i < b for i in used):
                continue
            if name == "C":
                v = data.C.reshape(N, -1)
            elif name == "stress":
                v = data.max_force_N / data.pcsa_cm2
            elif name.startswith("target:"):
                t = data.targets.get(name[7:])
                if t is None:
                    raise SolverError(f"target {name[7:]!r} has no value in the data (resolve targets before lowering)")
                v = np.asarray(t, dtype=float)[:, None]
            else:
                v = getattr(data, name)
            rows[a:b] = v.T
        return rows


def _factor(p: Poly, feat: _Features, n: int) -> tuple[Poly, Poly, Poly, Poly]:
    """Split an (m, width) coefficient polynomial ``p`` whose first n columns are the activations:
    ``p = rest + (Lc @ C, Lm * max_force_N, Ls * stress)`` on those columns, where Lc (m, n_out),
    Lm (m, n) and Ls (m, n) are polynomials in the other features (the weights). A term of C[o, v]
    goes to Lc only when its weight is the same for every muscle v (scaling rows keeps it so)."""
    rows, n_out = p.shape[0], feat.ids["C"].shape[0]
    sources: dict[int, tuple[str, int, int]] = {}
    for o in range(n_out):
        for v in range(n):
            sources[int(feat.ids["C"][o, v])] = ("C", o, v)
    for name in ("max_force_N", "stress"):
        for v, i in enumerate(feat.ids[name]):
            sources[int(i)] = (name, 0, v)
    rest: dict[Monomial, np.ndarray] = {}
    lc: dict[Monomial, tuple[np.ndarray, list[tuple[Monomial, np.ndarray]]]] = {}
    diag: dict[str, dict[Monomial, np.ndarray]] = {"max_force_N": {}, "stress": {}}
    for m, c in p.terms.items():
        src = [i for i in m if i in sources]
        kind, o, v = sources[src[0]] if len(src) == 1 else ("", 0, 0)
        others = np.delete(c, v, axis=1) if kind else None
        if not kind or np.any(others != 0):
            rest[m] = c
            continue
        w = list(m)
        w.remove(src[0])
        key = tuple(w)
        if kind == "C":
            arr, orig = lc.setdefault(key, (np.zeros((rows, n_out, n)), []))
            arr[:, o, v] += c[:, v]
            orig.append((m, c))
        else:
            d = diag[kind].setdefault(key, np.zeros((rows, n)))
            d[:, v] += c[:, v]
    lc_terms = {}
    for key, (arr, orig) in lc.items():
        if np.all(arr == arr[:, :, :1]):
            lc_terms[key] = arr[:, :, 0]
        else:
            for m, c in orig:
                rest[m] = rest[m] + c if m in rest else c
    return (
        Poly(p.shape, rest),
        Poly((rows, n_out), lc_terms),
        Poly((rows, n), diag["max_force_N"]),
        Poly((rows, n), diag["stress"]),
    )


#: :meth:`_Evaluator.run` evaluates the weights once per run of equal samples when the runs are
#: at most this fraction of the samples (a study's batch of D directions has D runs).
MAX_RUN_FRACTION = 1 / 16


class _Evaluator:
    """Evaluates polynomials on feature rows: the monomials once, then each output entry as a
    weighted sum of its monomials. With ``factor`` = (features, n), the polynomials numbered in
    ``matrices`` (coefficient blocks whose first n columns are the activations) are evaluated as
    :func:`_factor` splits them: small weight polynomials, then one batched product with C."""

    def __init__(
        self, polys: list[Poly], factor: tuple[_Features, int] | None = None, matrices: frozenset[int] = frozenset()
    ) -> None:
        self.n_out = len(polys)
        self.splits: list[tuple[int, int, int, int] | None] = []
        if factor is not None:
            feat, n = factor
            self.n_act = n
            self.blocks = {name: feat.blocks[name] for name in ("max_force_N", "stress")}
            extra: list[Poly] = []
            polys = list(polys)
            for i in range(len(polys)):
                if i not in matrices:
                    self.splits.append(None)
                    continue
                r, lc, lm, ls = _factor(polys[i], feat, n)
                polys[i] = r
                at = len(polys) + len(extra)
                idx = []
                for q in (lc, lm, ls):
                    if q.terms:
                        extra.append(q)
                        idx.append(at)
                        at += 1
                    else:
                        idx.append(-1)
                self.splits.append((i, idx[0], idx[1], idx[2]))
            polys = polys + extra
        self.shapes = [p.shape for p in polys]
        monos: dict[Monomial, int] = {}
        entries: dict[int, tuple[list[int], list[float]]] = {}
        off = 0
        self.offsets: list[int] = []  # of each polynomial with terms among the evaluated rows
        for p in polys:
            self.offsets.append(off)
            if not p.terms:
                continue
            for m, c in p.terms.items():
                j = monos.setdefault(m, len(monos))
                flat = np.ravel(c)
                for e in np.flatnonzero(flat != 0):
                    cols, vals = entries.setdefault(off + int(e), ([], []))
                    cols.append(j)
                    vals.append(float(flat[e]))
            off += int(np.prod(p.shape, dtype=int))
        self.size = off
        self.filled = [bool(p.terms) for p in polys]
        self.monos = list(monos)
        self.entries = [(e, np.array(cols), np.array(vals)) for e, (cols, vals) in sorted(entries.items())]
        deg = [len(m) for m in self.monos]
        self.deg0 = np.array([j for j, d in enumerate(deg) if d == 0], dtype=int)
        self.deg1 = np.array([j for j, d in enumerate(deg) if d == 1], dtype=int)
        self.deg1_f = np.array([self.monos[j][0] for j in self.deg1], dtype=int)
        self.deg2 = np.array([j for j, d in enumerate(deg) if d == 2], dtype=int)
        self.deg2_f = np.array([self.monos[j] for j in self.deg2], dtype=int).reshape(-1, 2)
        self.higher = [j for j, d in enumerate(deg) if d > 2]
        #: the feature ids the monomials read (the samples of a run agree on these)
        self.mono_features = np.array(sorted({i for m in self.monos for i in m}), dtype=int)

    @property
    def used(self) -> set[int]:
        """The feature ids the evaluation reads (C through ``data`` where factored)."""
        out = {i for m in self.monos for i in m}
        for split in self.splits:
            if split is None:
                continue
            for at, name in zip(split[2:], ("max_force_N", "stress"), strict=True):
                if at >= 0:
                    out |= set(range(*self.blocks[name]))
        return out

    def runs(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """``(starts, counts)`` of the runs of consecutive samples whose monomials read the same
        feature values (a study's batch: one run per direction), or None when there are more than
        :data:`MAX_RUN_FRACTION` of the samples (then every sample is evaluated)."""
        N = rows.shape[1]
        if N < 2:
            return None
        f = rows[self.mono_features]
        change = np.flatnonzero((f[:, 1:] != f[:, :-1]).any(axis=0)) + 1
        if change.size + 1 > MAX_RUN_FRACTION * N:
            return None
        starts = np.concatenate([[0], change])
        return starts, np.diff(np.append(starts, N))

    def run(self, rows: np.ndarray, data=None) -> list[np.ndarray]:
        """The polynomials' values, each (N, *shape), on the (n_features, N) ``rows`` (and the
        batch ``data`` for its C when polynomials were factored).

        Where the samples come in runs of equal weights (:meth:`runs`), each run's values are
        evaluated once and repeated over its samples, and each run's weights multiply its
        samples' C in one broadcast product (the same numbers, without an (N, m, n_out) array of
        weights)."""
        N = rows.shape[1]
        runs = self.runs(rows)
        if runs is None:
            res = self._run(rows)

            def expand(v: np.ndarray) -> np.ndarray:
                return v

            def times_C(w: np.ndarray) -> np.ndarray:
                return np.matmul(w, data.C)

        else:
            starts, counts = runs
            res = self._run(rows[:, starts])
            bounds = np.append(starts, N)

            def expand(v: np.ndarray) -> np.ndarray:
                return np.repeat(v, counts, axis=0)

            def times_C(w: np.ndarray) -> np.ndarray:
                C = data.C
                out = np.empty((N, w.shape[1], C.shape[2]))
                for r in range(len(counts)):
                    a, b = int(bounds[r]), int(bounds[r + 1])
                    np.matmul(w[r], C[a:b], out=out[a:b])
                return out

        out: list[np.ndarray] = []
        for i in range(self.n_out):
            split = self.splits[i] if self.splits else None
            base = res[i]
            if split is None:
                out.append(np.zeros((N, *self.shapes[i])) if base is None else expand(base))
                continue
            _i, lc, lm, ls = split
            terms = []
            # (the weight polynomials were added only with terms: their values are not None)
            if lc >= 0:
                terms.append(times_C(np.asarray(res[lc])))
            for at, name in ((lm, "max_force_N"), (ls, "stress")):
                if at >= 0:
                    a, b = self.blocks[name]
                    terms.append(expand(np.asarray(res[at])) * rows[a:b].T[:, None, :])
            if base is None and len(terms) == 1 and self.shapes[i][1] == self.n_act:
                out.append(terms[0])  # the product itself: no zero fill
                continue
            full = np.zeros((N, *self.shapes[i])) if base is None else expand(base)
            for t in terms:
                full[:, :, : self.n_act] += t
            out.append(full)
        return out

    def _run(self, rows: np.ndarray) -> list[np.ndarray | None]:
        """The values of the polynomials with terms (None for the others)."""
        N = rows.shape[1]
        mono = np.empty((len(self.monos), N))
        mono[self.deg0] = 1.0
        mono[self.deg1] = rows[self.deg1_f]
        mono[self.deg2] = rows[self.deg2_f[:, 0]] * rows[self.deg2_f[:, 1]]
        for j in self.higher:
            m = self.monos[j]
            mono[j] = rows[m[0]]
            for i in m[1:]:
                mono[j] *= rows[i]
        out = np.zeros((self.size, N))
        for e, cols, vals in self.entries:
            if len(cols) == 1:
                np.multiply(mono[cols[0]], vals[0], out=out[e])
            else:
                np.dot(vals, mono[cols], out=out[e])
        res: list[np.ndarray | None] = []
        for shape, filled, off in zip(self.shapes, self.filled, self.offsets, strict=True):
            size = int(np.prod(shape, dtype=int))
            res.append(np.ascontiguousarray(out[off : off + size].T).reshape((N, *shape)) if filled else None)
        return res


def _stack(polys: list[Poly], width: int) -> Poly:
    """Rows of ``polys`` (each (k_i, width) or (k_i,) with width 0) stacked: (sum k_i, width)."""
    shape = (sum(p.shape[0] for p in polys), width) if width else (sum(p.shape[0] for p in polys),)
    terms: dict[Monomial, np.ndarray] = {}
    row = 0
    for p in polys:
        for m, c in p.terms.items():
            t = terms.setdefault(m, np.zeros(shape))
            t[row : row + p.shape[0]] += c
        row += p.shape[0]
    return Poly(shape, terms)


class _Lowerer:
    """Lowers a spec to :class:`SymAff` rows (coefficients polynomial in the data features).

    Choices that depend on data values (the sign of a data weight, whether a weight is one scalar)
    are taken on ``data`` and recorded as guards that a later batch must pass to reuse the plan.
    """

    def __init__(self, spec: ProblemSpec, shape: ProblemShape, data) -> None:
        self.spec, self.shape, self.data = spec, shape, data
        self.params = dict(spec.parameters)
        self.N = data.N
        self.feat = _Features(shape, spec.target_names)
        self.frows = self.feat.base(data)
        self.guards: list[tuple[Poly, str, object]] = []
        self.sizes = [shape.n_muscles]
        self.epigraph: list[tuple[int, str, tuple[SymAff, ...]]] = []
        self.rows: list[SymAff] = []
        self.eq_rows: list[SymAff] = []
        self.dcp = Analyzer(self.params)
        #: node -> its SymAff, or None where it is not affine: each subtree (by structure: the same
        #: ``dot(force, direction)`` in two constraints counts once) is planned once
        self._affine: dict[Node, SymAff | None] = {}

    def err(self, message: str, *, accepted: Iterable[str] | str | None = None) -> SolverError:
        """An :class:`~thumbopt.problems.shape.ErrorFactory`: a SolverError (the spec was checked
        before lowering, so a failed check here is the caller's), naming what is accepted."""
        if accepted is None:
            return SolverError(message)
        return SolverError(f"{message} (accepted: {accepted if isinstance(accepted, str) else ', '.join(accepted)})")

    # -- data values (for choices) ------------------------------------------------------------
    def numeric(self, p: Poly) -> np.ndarray:
        """(N, *shape) value of ``p`` on the data being lowered."""
        if p.is_constant:
            return np.broadcast_to(p.value(), (self.N, *p.shape))
        return _Evaluator([p]).run(self.frows)[0]

    def derive(self, fn, args: list[Poly]) -> Poly:
        """New feature rows ``fn(args)`` ((N, k) arrays) for a function of data that is not a
        polynomial; a constant when every argument is."""
        with np.errstate(all="ignore"):
            if all(a.is_constant for a in args):
                return Poly.constant(np.asarray(fn([a.value()[None] for a in args]), dtype=float)[0])
            vals = np.asarray(fn([self.numeric(a) for a in args]), dtype=float)
        vals = np.broadcast_to(vals, (self.N, vals.shape[1]))
        start = self.feat.n
        self.feat.derived.append((fn, args, vals.shape[1]))
        self.frows = np.concatenate([self.frows, vals.T])
        return Poly.features(np.arange(start, start + vals.shape[1]))

    # -- leaves -------------------------------------------------------------------------------
    def const(self, value) -> SymAff:
        return SymAff({}, Poly.constant(np.atleast_1d(np.asarray(value, dtype=float))))

    def quantity(self, name: str) -> SymAff:
        ids, n = self.feat.ids, self.shape.n_muscles
        if name == "force":
            return SymAff({0: Poly.features(ids["C"][0:3])}, Poly.constant(np.zeros(3)))
        if name == "torque":
            k = ids["C"].shape[0] - 3
            return SymAff({0: Poly.features(ids["C"][3:])}, Poly.constant(np.zeros(k)))
        if name == "activation":
            return SymAff({0: Poly.constant(np.eye(n))}, Poly.constant(np.zeros(n)))
        if name in ("muscle_force", "stress"):
            diag = Poly.features(ids["max_force_N" if name == "muscle_force" else "stress"])
            return SymAff({0: diag.map(lambda c: c[:, None] * np.eye(n))}, Poly.constant(np.zeros(n)))
        return SymAff({}, Poly.features(ids[name]))  # direction, perp1, perp2

    def new_var(self, k: int) -> tuple[int, SymAff]:
        g = len(self.sizes)
        self.sizes.append(k)
        return g, SymAff({g: Poly.constant(np.eye(k))}, Poly.constant(np.zeros(k)))

    # -- affine -------------------------------------------------------------------------------
    def affine(self, node: Node) -> SymAff:
        """The SymAff of an affine ``node`` (memoized; none is changed in place after it is made)."""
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

    def _affine_of(self, node: Node) -> SymAff:
        k = node.kind
        if k == "num":
            return self.const(node.value)
        if k == "vec":
            return self.const(node.value)
        if k == "param":
            return self.const(self.params[node.value])
        if k == "target":
            return SymAff({}, Poly.features(self.feat.ids[f"target:{node.value}"]))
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
                return x.scale(self.derive(_reciprocal, [y.const]))
            if x.is_data:
                return y.scale(x.const)
            if y.is_data:
                return x.scale(y.const)
            raise NotLowerable(f"`{node}` multiplies two expressions of the activations")
        if k == "call":
            fn = FUNCTIONS[node.value]
            if not depends_on_activation(node):
                return SymAff({}, self.derive(fn.evaluate, [self.affine(a).const for a in node.args]))
            rule = fn.lowering
            if isinstance(rule, (Linear, Product)):
                args = [self.affine(a) for a in node.args]
                out = rule.apply(args)
                if out is None:
                    raise NotLowerable(f"`{node}` multiplies two expressions of the activations")
                return out
            raise _NonAffine(node)
        raise NotLowerable(f"cannot lower `{node}`")  # pragma: no cover

    def try_affine(self, node: Node) -> SymAff | None:
        try:
            return self.affine(node)
        except _NonAffine:
            return None

    # -- constant weights ---------------------------------------------------------------------
    def weight(self, node: Node) -> Poly | None:
        """The (k,) data value of ``node`` if it is free of activations, else None."""
        if depends_on_activation(node):
            return None
        return self.affine(node).const

    def sign_of(self, w: Poly) -> int:
        """1 (-1) when every value of ``w`` on the data is >= 0 (<= 0), else 0 (a guard when
        ``w`` depends on the data)."""
        v = self.numeric(w)
        sg = 1 if np.all(v >= 0) else -1 if np.all(v <= 0) else 0
        if not w.is_constant:
            self.guards.append((w, "sign", sg))
        return sg

    def uniform(self, w: Poly) -> float | None:
        """The one value of a (1,) weight ``w`` over the batch, or None (a guard when ``w``
        depends on the data)."""
        v = self.numeric(w)
        out = float(v[0, 0]) if v.shape[0] and np.all(v == v[0, 0]) else None
        if not w.is_constant:
            self.guards.append((w, "uniform", out))
        return out

    # -- convex / concave lowering -------------------------------------------------------------
    def lower(self, node: Node, s: int) -> SymAff:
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
                w = self.derive(_reciprocal, [w])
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

    def epigraph_var(self, mode: str, pieces: list[SymAff], k: int) -> SymAff:
        g, t = self.new_var(k)
        for p in pieces:
            self.rows.append(p - t if mode == "max" else t - p)
        self.epigraph.append((g, mode, tuple(pieces)))
        return t

    def pieces(self, node: Node, s: int) -> list[SymAff] | None:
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
            if w is None or w.shape[0] != 1:
                return None
            sg = self.sign_of(w)
            if sg == 0:
                return None
            inner = self.pieces(other, s * sg)
            return None if inner is None else [p.scale(w * float(sg)) for p in inner]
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

    def objective(self) -> tuple[SymAff, list[tuple[float, SymAff]], float]:
        sign = -1.0 if self.spec.sense == "maximize" else 1.0
        lin: list[SymAff] = []
        quad: list[tuple[float, SymAff]] = []
        self._split(self.spec.objective, sign, lin, quad)
        total = self.const(0.0)
        for a in lin:
            total = total + a
        return total, quad, sign

    def _split(self, node: Node, w: float, lin: list[SymAff], quad: list[tuple[float, SymAff]]) -> None:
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
            scalar = self.uniform(c) if c is not None and c.shape[0] == 1 else None
            if scalar is not None:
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


def _reciprocal(a: list[np.ndarray]) -> np.ndarray:
    return 1.0 / a[0]


def _dense(affs: list[SymAff], offsets: np.ndarray, n: int) -> tuple[Poly, Poly]:
    """The rows ``affs`` as one (m, n) coefficient polynomial and one (m,) constant."""
    blocks = []
    for a in affs:
        full = Poly((a.k, n), {})
        for g, coef in a.coef.items():
            full = full + coef.map(lambda c, g=g: np.pad(c, ((0, 0), (int(offsets[g]), int(n - offsets[g + 1])))))
        blocks.append(full)
    return _stack(blocks, n), _stack([a.const for a in affs], 0)


class LoweringPlan:
    """How a spec lowers on any batch, built once per compiled problem (:func:`plan_lowering`):
    every lowered array (G, h, A, b, q, r, the quadratic factors and the epigraph pieces) is a
    polynomial in the data features (C entries, direction vectors, max forces, stress, targets),
    evaluated in one pass (:class:`_Evaluator`) by :meth:`lower`.

    ``guards``: choices taken on the data the plan was built on (the sign of a weight that depends
    on the data, whether such a weight is one scalar); a batch that does not pass them needs a
    plan of its own (:meth:`lower` returns None). Specs whose weights are numbers or parameters
    have none.
    """

    def __init__(self, lw: _Lowerer, lin: SymAff, quad: list[tuple[float, SymAff]], sign: float) -> None:
        self.features = lw.feat
        self.guards = tuple(lw.guards)
        self.sign = sign
        self.sizes = tuple(lw.sizes)
        self.bounds = lw.spec.activation_bounds
        n = sum(self.sizes)
        offsets = np.concatenate([[0], np.cumsum(self.sizes)])
        G, g0 = _dense(lw.rows, offsets, n)
        A, a0 = _dense(lw.eq_rows, offsets, n)
        Q, q0 = _dense([lin], offsets, n)
        polys = [G, g0, A, a0, Q, q0]
        for _w, u in quad:
            polys += list(_dense([u], offsets, n))
        self.quad_weights = tuple(w for w, _u in quad)
        self.epigraph_layout: list[tuple[int, str, list[tuple[tuple[int, ...], int]]]] = []
        for g, mode, pieces in lw.epigraph:
            layout = []
            for p in pieces:
                groups = tuple(sorted(p.coef))
                polys += [p.coef[h] for h in groups] + [p.const]
                layout.append((groups, len(groups) + 1))
            self.epigraph_layout.append((g, mode, layout))
        matrices = frozenset(i for i, p in enumerate(polys) if len(p.shape) == 2)
        self.evaluator = _Evaluator(polys, (self.features, self.sizes[0]), matrices)
        self.guard_evaluator = _Evaluator([p for p, _kind, _v in self.guards])
        derived_args = {i for _f, args, _k in self.features.derived for a in args for m in a.terms for i in m}
        self.used = self.evaluator.used | self.guard_evaluator.used | derived_args
        self.derived = [(fn, _Evaluator(args), k) for fn, args, k in self.features.derived]

    def _rows(self, data) -> np.ndarray:
        rows = self.features.base(data, self.used)
        start = self.features.n_base
        for fn, ev, k in self.derived:
            with np.errstate(all="ignore"):
                vals = np.asarray(fn(ev.run(rows)), dtype=float)
            rows[start : start + k] = np.broadcast_to(vals, (data.N, k)).T
            start += k
        return rows

    def _passes(self, rows: np.ndarray) -> bool:
        for (_p, kind, expected), v in zip(self.guards, self.guard_evaluator.run(rows), strict=True):
            if kind == "sign":
                got: object = 1 if np.all(v >= 0) else -1 if np.all(v <= 0) else 0
            else:
                got = float(v[0, 0]) if np.all(v == v[0, 0]) else None
            if got != expected:
                return False
        return True

    def lower(self, data) -> Lowered | None:
        """The lowered batch ``data`` (a TaskData with every target set), or None when it does not
        pass the plan's guards."""
        rows = self._rows(data)
        if self.guards and not self._passes(rows):
            return None
        vals = self.evaluator.run(rows, data)
        G, g0, A, a0, Q, q0 = vals[:6]
        N, n = data.N, sum(self.sizes)
        q, r = Q[:, 0, :], q0[:, 0]
        P = None
        at = 6
        if self.quad_weights:
            P = np.zeros((N, n, n))
            for w in self.quad_weights:
                U, u0 = vals[at], vals[at + 1]
                at += 2
                P += 2.0 * w * np.einsum("nkv,nkw->nvw", U, U)
                q = q + 2.0 * w * np.einsum("nkv,nk->nv", U, u0)
                r = r + w * np.einsum("nk,nk->n", u0, u0)
        epigraph = []
        for g, mode, layout in self.epigraph_layout:
            pieces = []
            for groups, count in layout:
                coef = dict(zip(groups, vals[at : at + count - 1], strict=True))
                pieces.append(Aff(coef, vals[at + count - 1]))
                at += count
            epigraph.append(EpigraphVar(g, mode, tuple(pieces)))
        lo, hi = self.bounds
        lb = np.full((N, n), -np.inf)
        ub = np.full((N, n), np.inf)
        lb[:, : self.sizes[0]] = lo
        ub[:, : self.sizes[0]] = hi
        return Lowered(
            P=P,
            q=q,
            r=r,
            G=G,
            h=-g0,
            A=A,
            b=-a0,
            lb=lb,
            ub=ub,
            sign=self.sign,
            n_activation=self.sizes[0],
            epigraph=tuple(epigraph),
            sizes=self.sizes,
        )


def plan_lowering(spec: ProblemSpec, shape: ProblemShape, data) -> LoweringPlan:
    """The plan of ``spec`` (choices that depend on data values taken on ``data``, a TaskData).

    Raises :class:`NotLowerable` when the spec needs a cone, :class:`SolverError` when a target
    has no value.
    """
    lw = _Lowerer(spec, shape, data)
    for _key, node in spec.constraints:
        lw.constraint(node)
    lin, quad, sign = lw.objective()
    return LoweringPlan(lw, lin, quad, sign)


def lower(spec: ProblemSpec, shape: ProblemShape, data) -> Lowered:
    """Lower ``spec`` on the batch ``data`` (a TaskData with every target set) through a plan
    built on it (:meth:`CompiledProblem.lowered` keeps its plans).

    Raises :class:`NotLowerable` when the spec needs a cone, :class:`SolverError` when a target
    has no value.
    """
    out = plan_lowering(spec, shape, data).lower(data)
    assert out is not None  # the plan's guards were taken on this data
    return out
