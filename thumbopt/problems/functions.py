"""The functions of the task language, each defined once: one table read by every interpreter.

Each :class:`Function` of :data:`FUNCTIONS` carries

- its arity and the one-line text the parser's messages quote;
- ``evaluate``: the numpy evaluation on batched arguments, each (N, k) (a scalar is (N, 1)), read
  by :mod:`thumbopt.problems.evaluate`, by constant folding in :mod:`thumbopt.problems.cvx` and
  in :mod:`thumbopt.problems.lowering`;
- ``cvxpy``: the CVXPY construction, read by :mod:`thumbopt.problems.cvx`;
- ``length``: the shape rule (result length from the argument lengths, None for a scalar), read
  by :mod:`thumbopt.problems.shape`;
- ``curvature``, ``sign`` and ``monotonicity``: the DCP rules (CVXPY's, for these atoms), read by
  :mod:`thumbopt.problems.curvature` (which the lowering and the refusal messages use);
- ``lowering``: how the LP/QP lowering (:mod:`thumbopt.problems.lowering`) treats it: a linear
  map, a piecewise-linear atom (max or min of affine pieces), a quadratic (QP objective term) or
  a cone (not lowerable: the spec is conic);
- ``signed``: the equivalent tree when the argument's sign is known (``abs(v) = v`` for v >= 0),
  so that nested atoms lower without a cone;
- ``magnitude``: an upper bound of |f| from the magnitudes of the arguments (for residuals that
  are relative to the size of the terms).

Signs are pairs ``(nonneg, nonpos)`` of booleans (``(True, True)``: zero); curvatures are the
strings of :data:`CURVATURES`; a monotonicity is a pair ``(increasing, decreasing)`` of booleans
per argument (both for a zero argument, neither where the function is not monotone there).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from thumbopt.problems.node import Node

Sign = tuple[bool, bool]
ZERO: Sign = (True, True)
NONNEG: Sign = (True, False)
NONPOS: Sign = (False, True)
UNKNOWN: Sign = (False, False)
Mono = tuple[bool, bool]
INCREASING: Mono = (True, False)
AFFINE, CONVEX, CONCAVE = "affine", "convex", "concave"
CURVATURES = ("constant", AFFINE, CONVEX, CONCAVE, "unknown")


def sign_words(s: Sign) -> str:
    return {ZERO: "zero", NONNEG: "nonnegative", NONPOS: "nonpositive", UNKNOWN: "of unknown sign"}[s]


def mul_sign(a: Sign, b: Sign) -> Sign:
    """Sign of a product (CVXPY's rule)."""
    if a == ZERO or b == ZERO:
        return ZERO
    return ((a[0] and b[0]) or (a[1] and b[1]), (a[0] and b[1]) or (a[1] and b[0]))


def add_sign(a: Sign, b: Sign) -> Sign:
    return (a[0] and b[0], a[1] and b[1])


def value_sign(v: np.ndarray) -> Sign:
    """Sign of a numeric constant (all entries)."""
    v = np.asarray(v, dtype=float)
    return (bool(np.all(v >= 0)), bool(np.all(v <= 0)))


# -- lowering rules ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Linear:
    """An affine map of the argument values, increasing in each argument (``sum``):
    ``apply(args)`` on lowered affine arguments (objects with ``sum()``, ``split()``, ...)."""

    apply: Callable[[list[Any]], Any]


@dataclass(frozen=True)
class Product:
    """A bilinear map (``dot``): affine when one side is free of the activations (a weight).
    ``apply(args)`` on two lowered affine arguments, None when both depend on the activations;
    a nonlinear side is lowered with the sign of the weight (as for ``*``)."""

    apply: Callable[[list[Any]], Any]


@dataclass(frozen=True)
class PiecewiseLinear:
    """The max (convex atom) or min (concave atom) of affine pieces, elementwise.

    ``pieces(lists)``: the pieces of the atom from the pieces of each argument (``lists[i]``: the
    affine pieces whose max (min) is argument i; one piece for an affine argument). ``nested``:
    the atom is increasing in every argument, so an argument may itself be piecewise linear in
    the same position (max of maxes); otherwise every argument must be affine. ``total``: the
    atom's value is the sum of the elementwise result (``norm1``).
    """

    pieces: Callable[[list[list[Any]]], list[Any]]
    nested: bool
    total: bool = False


@dataclass(frozen=True)
class Quadratic:
    """A sum of squares: the quadratic part of a minimized QP objective; a cone anywhere else."""


@dataclass(frozen=True)
class Cone:
    """Needs a second-order cone wherever it appears (the spec is conic: CVXPY only)."""


Lowering = Linear | Product | PiecewiseLinear | Quadratic | Cone


@dataclass(frozen=True)
class Function:
    """One function of the task language (see the module docstring for each field)."""

    name: str
    arity: int | None  # None: one or more arguments
    doc: str
    curvature: str  # AFFINE, CONVEX or CONCAVE
    evaluate: Callable[[Sequence[np.ndarray]], np.ndarray]
    cvxpy: Callable[[Any, Sequence[Any]], Any]
    length: Callable[[Sequence[int | None]], int | None]
    sign: Callable[[Sequence[Sign]], Sign]
    monotonicity: Callable[[Sequence[Sign]], tuple[Mono, ...]]
    lowering: Lowering
    signed: Callable[[Node, Sign], Node | None] = lambda node, s: None
    magnitude: Callable[[Sequence[np.ndarray]], np.ndarray] | None = None

    def result_magnitude(self, mags: Sequence[np.ndarray]) -> np.ndarray:
        return (self.magnitude or self.evaluate)(mags)


# -- rules shared by several functions ----------------------------------------------------------
def _one(lens):
    return lens[0]


def _scalar(lens):
    return None


def _elementwise(name):
    def length(lens):
        if len(lens) == 1:
            return None
        vec = {n for n in lens if n is not None}
        if len(vec) > 1:
            raise ValueError(f"elementwise {name} needs arguments of one length, got {sorted(vec)}")
        return vec.pop() if vec else None

    return length


def _by_argument_sign(signs):  # abs, norms, sum of squares: increasing for x >= 0, decreasing for x <= 0
    return (tuple(signs[0]),)


def _increasing(signs):
    return tuple(INCREASING for _ in signs)


def _nonneg(signs):
    return NONNEG


def _dot_length(lens):
    if lens[0] is None or lens[1] is None or lens[0] != lens[1]:
        raise ValueError(f"dot needs two vectors of one length, got lengths {lens[0]} and {lens[1]}")
    return None


def _dot_monotonicity(signs):  # increasing in one side where the other is nonnegative
    return (tuple(signs[1]), tuple(signs[0]))


def _dot_lower(args):  # one side is data (a weight)
    x, y = args
    if x.is_data:
        return y.dot(x.const)
    if y.is_data:
        return x.dot(y.const)
    return None


def _pair_pieces(lists):  # abs, norm1 of an affine u: max(u, -u)
    (u,) = lists[0]
    return [u, -u]


def _flat_pieces(lists):  # max / min: the pieces of every argument (of every entry for one vector)
    if len(lists) == 1:
        return [q for p in lists[0] for q in p.split()]
    k = max(p.k for ps in lists for p in ps)
    return [p.broadcast(k) for ps in lists for p in ps]


def _maximum(a):
    return np.maximum.reduce(np.broadcast_arrays(*a))


def _minimum(a):
    return np.minimum.reduce(np.broadcast_arrays(*a))


def _neg(n: Node) -> Node:
    return Node("neg", None, (n,), text=f"-({n})")


def _abs_signed(node: Node, s: Sign) -> Node | None:
    a = node.args[0]
    return a if s[0] else _neg(a) if s[1] else None


def _norm1_signed(node: Node, s: Sign) -> Node | None:
    a = node.args[0]
    total = Node("call", "sum", (a,), text=f"sum({a})")
    return total if s[0] else _neg(total) if s[1] else None


def _of_negated(node: Node, s: Sign) -> Node | None:  # f(v) = f(-v) for the even functions
    a = node.args[0]
    if s[1] and not s[0]:
        return Node("call", node.value, (_neg(a),), text=f"{node.value}(-({a}))")
    return None


#: The arithmetic of the language on numbers and numpy arrays, node kind -> value of the
#: arguments (the numpy evaluator, constant folding and the CVXPY mapping read it; CVXPY's
#: elementwise product of two expressions is ``cp.multiply``, which cvx.py builds itself).
ARITHMETIC: dict[str, Callable[[Sequence[Any]], Any]] = {
    "neg": lambda a: -a[0],
    "add": lambda a: a[0] + a[1],
    "sub": lambda a: a[0] - a[1],
    "mul": lambda a: a[0] * a[1],
    "div": lambda a: a[0] / a[1],
}


def _dot_cvxpy(cp, a):
    """``a[0] @ a[1]``, except for two non-constant expressions: CVXPY turns ``(x * c) @ x`` into a
    quadratic form and fails on a scalar c (IndexError in QuadForm); the elementwise product's sum
    is the same quantity, and CVXPY judges it like thumbopt (a product of two expressions of the
    activations: no known curvature)."""
    u, v = a
    if isinstance(u, cp.Expression) and isinstance(v, cp.Expression) and not (u.is_constant() or v.is_constant()):
        return cp.sum(cp.multiply(u, v))
    return u @ v


FUNCTIONS: dict[str, Function] = {
    f.name: f
    for f in (
        Function(
            "dot",
            2,
            "dot(u, v): inner product of two vectors of one length",
            AFFINE,
            evaluate=lambda a: (a[0] * a[1]).sum(axis=1, keepdims=True),
            cvxpy=_dot_cvxpy,
            length=_dot_length,
            sign=lambda s: mul_sign(s[0], s[1]),
            monotonicity=_dot_monotonicity,
            lowering=Product(_dot_lower),
        ),
        Function(
            "abs",
            1,
            "abs(x): elementwise absolute value (convex)",
            CONVEX,
            evaluate=lambda a: np.abs(a[0]),
            cvxpy=lambda cp, a: cp.abs(a[0]),
            length=_one,
            sign=_nonneg,
            monotonicity=_by_argument_sign,
            lowering=PiecewiseLinear(_pair_pieces, nested=False),
            signed=_abs_signed,
        ),
        Function(
            "sum",
            1,
            "sum(v): sum of the entries",
            AFFINE,
            evaluate=lambda a: a[0].sum(axis=1, keepdims=True),
            cvxpy=lambda cp, a: cp.sum(a[0]),
            length=_scalar,
            sign=lambda s: s[0],
            monotonicity=_increasing,
            lowering=Linear(lambda a: a[0].sum()),
        ),
        Function(
            "sum_squares",
            1,
            "sum_squares(v): sum of squared entries (convex)",
            CONVEX,
            evaluate=lambda a: (a[0] ** 2).sum(axis=1, keepdims=True),
            cvxpy=lambda cp, a: cp.sum_squares(a[0]),
            length=_scalar,
            sign=_nonneg,
            monotonicity=_by_argument_sign,
            lowering=Quadratic(),
            signed=_of_negated,
        ),
        Function(
            "norm1",
            1,
            "norm1(v): sum of absolute values (convex)",
            CONVEX,
            evaluate=lambda a: np.abs(a[0]).sum(axis=1, keepdims=True),
            cvxpy=lambda cp, a: cp.norm1(a[0]),
            length=_scalar,
            sign=_nonneg,
            monotonicity=_by_argument_sign,
            lowering=PiecewiseLinear(_pair_pieces, nested=False, total=True),
            signed=_norm1_signed,
        ),
        Function(
            "norm2",
            1,
            "norm2(v): Euclidean norm (convex, a second-order cone)",
            CONVEX,
            evaluate=lambda a: np.sqrt((a[0] ** 2).sum(axis=1, keepdims=True)),
            cvxpy=lambda cp, a: cp.norm2(a[0]),
            length=_scalar,
            sign=_nonneg,
            monotonicity=_by_argument_sign,
            lowering=Cone(),
            signed=_of_negated,
        ),
        Function(
            "max",
            None,
            "max(v): largest entry; max(a, b, ...): elementwise maximum (convex)",
            CONVEX,
            evaluate=lambda a: a[0].max(axis=1, keepdims=True) if len(a) == 1 else _maximum(a),
            cvxpy=lambda cp, a: cp.max(a[0]) if len(a) == 1 else cp.maximum(*a),
            length=_elementwise("max"),
            sign=lambda s: s[0] if len(s) == 1 else (any(x[0] for x in s), all(x[1] for x in s)),
            monotonicity=_increasing,
            lowering=PiecewiseLinear(_flat_pieces, nested=True),
        ),
        Function(
            "min",
            None,
            "min(v): smallest entry; min(a, b, ...): elementwise minimum (concave)",
            CONCAVE,
            evaluate=lambda a: a[0].min(axis=1, keepdims=True) if len(a) == 1 else _minimum(a),
            cvxpy=lambda cp, a: cp.min(a[0]) if len(a) == 1 else cp.minimum(*a),
            length=_elementwise("min"),
            sign=lambda s: s[0] if len(s) == 1 else (all(x[0] for x in s), any(x[1] for x in s)),
            monotonicity=_increasing,
            lowering=PiecewiseLinear(_flat_pieces, nested=True),
            # |min(v)| <= max|v_i|
            magnitude=lambda a: a[0].max(axis=1, keepdims=True) if len(a) == 1 else _maximum(a),
        ),
    )
}


def requirement(fn: Function, mono: Mono) -> str:
    """What the convex or concave ``fn`` needs of an argument with monotonicity ``mono`` (DCP)."""
    incr, decr = mono
    if incr and decr:
        return "an argument of any curvature"
    if not (incr or decr):
        return "an affine argument here"
    want = fn.curvature if incr else (CONCAVE if fn.curvature == CONVEX else CONVEX)
    return f"{want} arguments"
