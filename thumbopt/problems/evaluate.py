"""Evaluate a spec tree in numpy at given activations (objective values, constraint residuals).

Independent of any solver: what a backend reports is checked against the spec itself. Functions
are evaluated through the table :data:`thumbopt.problems.functions.FUNCTIONS`.
"""

from __future__ import annotations

import numpy as np

from thumbopt.errors import SpecError
from thumbopt.problems.expr import Node
from thumbopt.problems.functions import ARITHMETIC, FUNCTIONS
from thumbopt.problems.shape import ProblemShape, component_index
from thumbopt.problems.spec import ProblemSpec
from thumbopt.solvers.certificate import MAGNITUDE_FLOOR


def _quantities(data, a: np.ndarray, magnitude: bool):
    """name -> (N, k) value of a quantity at activations a (or an upper bound of its magnitude)."""
    C = np.abs(data.C) if magnitude else data.C
    spa = data.max_force_N / data.pcsa_cm2

    def quantity(name: str) -> np.ndarray:
        if name == "force":
            return np.einsum("nkm,nm->nk", C[:, :3], a)
        if name == "torque":
            return np.einsum("nkm,nm->nk", C[:, 3:], a)
        if name == "activation":
            return a
        if name == "muscle_force":
            return np.abs(data.max_force_N) * a if magnitude else data.max_force_N * a
        if name == "stress":
            return np.abs(spa) * a if magnitude else spa * a
        v = getattr(data, name)
        return np.abs(v) if magnitude else v

    return quantity


def evaluate(
    node: Node, spec: ProblemSpec, shape: ProblemShape, data, activations: np.ndarray, *, magnitude: bool = False
) -> np.ndarray:
    """(N, k) value of ``node`` (k = 1 for a scalar) at activations (N, n_muscles).

    ``magnitude=True``: an upper bound of the magnitude of the value's terms instead (every
    coefficient and number in absolute value, ``activations`` taken as magnitudes, each function
    by the table's ``magnitude`` rule): the scale a residual of this expression is relative to.
    """
    a = np.asarray(activations, dtype=float)
    N = data.N
    params = dict(spec.parameters)
    quantity = _quantities(data, a, magnitude)

    def const(v) -> np.ndarray:
        v = np.atleast_1d(np.asarray(v, dtype=float))
        return np.broadcast_to(np.abs(v) if magnitude else v, (N, v.size))

    def ev(n: Node) -> np.ndarray:
        k = n.kind
        if k in ("num", "vec"):
            return const(n.value)
        if k == "param":
            return const(params[n.value])
        if k == "target":
            t = np.asarray(data.targets[n.value], dtype=float)[:, None]
            return np.abs(t) if magnitude else t
        if k == "quantity":
            return quantity(n.value)
        if k == "component":
            i = component_index(n, shape, SpecError)
            return quantity(n.args[0].value)[:, i : i + 1]
        args = [ev(x) for x in n.args]
        if magnitude and k in ("neg", "sub"):  # |-a| = |a|, |a - b| <= |a| + |b|
            return args[0] if k == "neg" else args[0] + args[1]
        if k in ARITHMETIC:
            return ARITHMETIC[k](args)
        if k == "call":
            fn = FUNCTIONS[n.value]
            return fn.result_magnitude(args) if magnitude else fn.evaluate(args)
        raise ValueError(f"cannot evaluate {k!r}")  # pragma: no cover

    with np.errstate(invalid="ignore", over="ignore"):
        return np.asarray(ev(node), dtype=float)


def constraint_violations(spec: ProblemSpec, shape: ProblemShape, data, activations: np.ndarray) -> np.ndarray:
    """(N,) largest violation of the spec's constraints and activation bounds, relative.

    Each constraint ``lhs <= rhs`` contributes ``max(lhs - rhs, 0)`` (``>=`` mirrored, ``==`` the
    absolute difference) divided by the magnitude of its terms (:func:`evaluate` with
    ``magnitude=True`` on both sides, each activation counted as at least 1e-4 of its bound, as in
    the LP/QP certificate); bounds contribute their excess over the largest bound magnitude.
    """
    a = np.asarray(activations, dtype=float)
    lo, hi = spec.activation_bounds
    box = max(abs(lo), abs(hi))  # > 0: the spec reader keeps 0 <= lo < hi <= 1
    u = np.maximum(np.abs(a), MAGNITUDE_FLOOR * box)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        worst = np.maximum(np.maximum(lo - a, 0.0), np.maximum(a - hi, 0.0)).max(axis=1, initial=0.0) / box
        for _key, node in spec.constraints:
            lhs = evaluate(node.args[0], spec, shape, data, a)
            rhs = evaluate(node.args[1], spec, shape, data, a)
            scale = evaluate(node.args[0], spec, shape, data, u, magnitude=True) + evaluate(
                node.args[1], spec, shape, data, u, magnitude=True
            )
            if node.value == "<=":
                v = np.maximum(lhs - rhs, 0.0)
            elif node.value == ">=":
                v = np.maximum(rhs - lhs, 0.0)
            else:
                v = np.abs(lhs - rhs)
            rel = np.where(v > 0, v / np.where(scale > 0, scale, np.nan), 0.0)
            worst = np.maximum(worst, np.nan_to_num(rel, nan=np.inf).max(axis=1, initial=0.0))
    worst[~np.isfinite(worst) | ~np.isfinite(a).all(axis=1)] = np.inf
    return worst
