"""Evaluate a spec tree in numpy at given activations (objective values, constraint residuals).

Independent of any solver: what a backend reports is checked against the spec itself.
"""

from __future__ import annotations

import numpy as np

from thumbopt.problems.expr import Node
from thumbopt.problems.lowering import _NUMERIC
from thumbopt.problems.shape import ProblemShape, component_index
from thumbopt.problems.spec import ProblemSpec


def evaluate(node: Node, spec: ProblemSpec, shape: ProblemShape, data, activations: np.ndarray) -> np.ndarray:
    """(N, k) value of ``node`` (k = 1 for a scalar) at activations (N, n_muscles)."""
    a = np.asarray(activations, dtype=float)
    N = data.N
    params = dict(spec.parameters)

    def quantity(name: str) -> np.ndarray:
        if name == "force":
            return np.einsum("nkm,nm->nk", data.C[:, :3], a)
        if name == "torque":
            return np.einsum("nkm,nm->nk", data.C[:, 3:], a)
        if name == "activation":
            return a
        if name == "muscle_force":
            return data.max_force_N * a
        if name == "stress":
            return data.max_force_N / data.pcsa_cm2 * a
        return getattr(data, name)

    def ev(n: Node) -> np.ndarray:
        k = n.kind
        if k in ("num", "vec"):
            v = np.atleast_1d(np.asarray(n.value, dtype=float))
            return np.broadcast_to(v, (N, v.size))
        if k == "param":
            v = np.atleast_1d(np.asarray(params[n.value], dtype=float))
            return np.broadcast_to(v, (N, v.size))
        if k == "target":
            return np.asarray(data.targets[n.value], dtype=float)[:, None]
        if k == "quantity":
            return quantity(n.value)
        if k == "component":
            i = component_index(n, shape, ValueError)
            return quantity(n.args[0].value)[:, i : i + 1]
        args = [ev(x) for x in n.args]
        if k == "neg":
            return -args[0]
        if k == "add":
            return args[0] + args[1]
        if k == "sub":
            return args[0] - args[1]
        if k == "mul":
            return args[0] * args[1]
        if k == "div":
            return args[0] / args[1]
        if k == "call":
            return _NUMERIC[n.value](args)
        raise ValueError(f"cannot evaluate {k!r}")  # pragma: no cover

    return np.asarray(ev(node), dtype=float)


def constraint_violations(spec: ProblemSpec, shape: ProblemShape, data, activations: np.ndarray) -> np.ndarray:
    """(N,) largest violation of the spec's constraints and activation bounds, relative.

    Each constraint ``lhs <= rhs`` contributes ``max(lhs - rhs, 0) / (1 + |rhs|)`` (``>=``
    mirrored, ``==`` the absolute difference); bounds contribute their excess.
    """
    a = np.asarray(activations, dtype=float)
    lo, hi = spec.activation_bounds
    worst = np.maximum(np.maximum(lo - a, 0.0), np.maximum(a - hi, 0.0)).max(axis=1, initial=0.0)
    for _key, node in spec.constraints:
        lhs = evaluate(node.args[0], spec, shape, data, a)
        rhs = evaluate(node.args[1], spec, shape, data, a)
        if node.value == "<=":
            v = np.maximum(lhs - rhs, 0.0) / (1.0 + np.abs(rhs))
        elif node.value == ">=":
            v = np.maximum(rhs - lhs, 0.0) / (1.0 + np.abs(rhs))
        else:
            v = np.abs(lhs - rhs) / (1.0 + np.abs(rhs))
        worst = np.maximum(worst, v.max(axis=1, initial=0.0))
    worst[~np.isfinite(worst) | ~np.isfinite(a).all(axis=1)] = np.inf
    return worst
