"""Curvature and sign of an expression tree from the function table (CVXPY's DCP rules).

:class:`Analyzer` gives each node its curvature (constant, affine, convex, concave or unknown)
and sign, with the rules of CVXPY for these atoms: a numeric constant has the sign of its value;
per-sample data (``direction``, ``perp1``, ``perp2``, targets) are constants of unknown sign; the
activation quantities are affine of unknown sign; a function composes by the DCP rule (a convex
function of arguments each affine, or convex where it increases, or concave where it decreases);
a product needs one constant side. The lowering uses it to rewrite nested atoms whose argument
has a known sign; ``tests/test_problem_table.py`` checks that it agrees with CVXPY on random
trees.

With ``dpp=True`` it follows CVXPY's DPP rules instead (``cvxpy.utilities.scopes.dpp_scope``):
the per-sample data, which the compiled problem holds as ``cp.Parameter`` values, are affine and
not constant, and a product needs one constant side, or one side free of the activations and
affine in the data times one side free of the data. :func:`thumbopt.problems.compiled.compile_problem`
uses both modes to know, without CVXPY, that the CVXPY problem of a spec will build.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from thumbopt.problems.expr import DATA_QUANTITIES, VARIABLE_QUANTITIES, depends_on_activation
from thumbopt.problems.functions import (
    ARITHMETIC,
    CONCAVE,
    CONVEX,
    FUNCTIONS,
    UNKNOWN,
    Product,
    Sign,
    add_sign,
    mul_sign,
    value_sign,
)
from thumbopt.problems.node import Node


@dataclass(frozen=True)
class Dcp:
    """Curvature and sign of one node: ``constant``, ``convex``, ``concave`` (affine = both)."""

    constant: bool
    convex: bool
    concave: bool
    sign: Sign

    @property
    def affine(self) -> bool:
        return self.convex and self.concave

    @property
    def curvature(self) -> str:
        if self.constant:
            return "constant"
        if self.affine:
            return "affine"
        return CONVEX if self.convex else CONCAVE if self.concave else "unknown"


def _constant(sign: Sign) -> Dcp:
    return Dcp(True, True, True, sign)


def _compose(fn_convex: bool, fn_concave: bool, args: list[Dcp], mono) -> tuple[bool, bool]:
    """(convex, concave) of a function of ``args`` by the DCP rule: each argument affine, or convex
    where the function increases in it, or concave where it decreases (mirrored for concave)."""
    convex = fn_convex and all(
        a.affine or (a.convex and m[0]) or (a.concave and m[1]) for a, m in zip(args, mono, strict=True)
    )
    concave = fn_concave and all(
        a.affine or (a.concave and m[0]) or (a.convex and m[1]) for a, m in zip(args, mono, strict=True)
    )
    return convex, concave


def _scaled(e: Dcp, w: Sign, sign: Sign) -> Dcp:
    """``w * e`` for a constant w of sign ``w``: increasing in e where w >= 0, decreasing where w <= 0."""
    if e.constant:
        return _constant(sign)
    return Dcp(False, *_compose(True, True, [e], [w]), sign)


def depends_on_data(node: Node) -> bool:
    """True if the tree contains per-sample data (``direction``, ``perp1``, ``perp2``, a target)."""
    for n in node.walk():
        if n.kind == "target":
            return True
        if (
            n.kind in ("quantity", "component")
            and (n.value if n.kind == "quantity" else n.args[0].value) in DATA_QUANTITIES
        ):
            return True
    return False


class Analyzer:
    """Curvature and sign of the nodes of a spec's trees (memoized per node object); ``dpp``:
    CVXPY's DPP rules (the per-sample data are parameters: affine, not constant)."""

    def __init__(self, parameters: dict, dpp: bool = False) -> None:
        self.parameters = parameters
        self.dpp = dpp
        self._memo: dict[int, tuple[Node, Dcp]] = {}

    def __call__(self, node: Node) -> Dcp:
        hit = self._memo.get(id(node))
        if hit is not None and hit[0] is node:
            return hit[1]
        out = self._analyze(node)
        self._memo[id(node)] = (node, out)
        return out

    def numeric(self, node: Node) -> bool:
        """True when the node is a number known now (no quantity, no target)."""
        return all(n.kind not in ("quantity", "target") for n in node.walk())

    def value(self, node: Node) -> np.ndarray:
        """(1, k) value of a numeric node (see :meth:`numeric`)."""
        k = node.kind
        if k in ("num", "vec"):
            return np.atleast_2d(np.asarray(node.value, dtype=float))
        if k == "param":
            return np.atleast_2d(np.asarray(self.parameters[node.value], dtype=float))
        args = [self.value(a) for a in node.args]
        if k in ARITHMETIC:
            return ARITHMETIC[k](args)
        if k == "call":
            return FUNCTIONS[node.value].evaluate(args)
        raise ValueError(f"not a numeric node: {k!r}")  # pragma: no cover

    def _analyze(self, node: Node) -> Dcp:
        k = node.kind
        if k in ("num", "vec", "param"):
            return _constant(value_sign(self.value(node)))
        if k == "target":
            return Dcp(False, True, True, UNKNOWN) if self.dpp else _constant(UNKNOWN)
        if k in ("quantity", "component"):
            name = node.value if k == "quantity" else node.args[0].value
            if name in DATA_QUANTITIES:
                return Dcp(False, True, True, UNKNOWN) if self.dpp else _constant(UNKNOWN)
            assert name in VARIABLE_QUANTITIES
            return Dcp(False, True, True, UNKNOWN)
        if self.numeric(node):
            with np.errstate(all="ignore"):
                return _constant(value_sign(self.value(node)))
        args = [self(a) for a in node.args]
        if k == "neg":
            (a,) = args
            return Dcp(a.constant, a.concave, a.convex, (a.sign[1], a.sign[0]))
        if k in ("add", "sub"):
            a, b = args
            if k == "sub":
                b = Dcp(b.constant, b.concave, b.convex, (b.sign[1], b.sign[0]))
            return Dcp(
                a.constant and b.constant, a.convex and b.convex, a.concave and b.concave, add_sign(a.sign, b.sign)
            )
        if k in ("mul", "div"):
            a, b = args
            return self._product(a, b, node=node)
        if k == "call":
            fn = FUNCTIONS[node.value]
            signs = [a.sign for a in args]
            sign = fn.sign(signs)
            if all(a.constant for a in args):
                return _constant(sign)
            if isinstance(fn.lowering, Product):  # (of two arguments: dot)
                a, b = args
                return self._product(a, b, node=node)
            convex, concave = _compose(fn.curvature != CONCAVE, fn.curvature != CONVEX, args, fn.monotonicity(signs))
            return Dcp(False, convex, concave, sign)
        raise ValueError(f"cannot analyze {k!r}")  # pragma: no cover

    def _product(self, a: Dcp, b: Dcp, node: Node) -> Dcp:
        sign = mul_sign(a.sign, b.sign)
        if a.constant:
            return _scaled(b, a.sign, sign)
        if b.constant:
            return _scaled(a, b.sign, sign)
        if self.dpp:  # one side affine in the data and free of the activations, the other free of the data
            na, nb = node.args[0], node.args[1]
            if a.affine and not depends_on_activation(na) and not depends_on_data(nb):
                return Dcp(False, *_compose(True, True, [b], [a.sign]), sign)
            if b.affine and not depends_on_activation(nb) and not depends_on_data(na):
                return Dcp(False, *_compose(True, True, [a], [b.sign]), sign)
        return Dcp(False, False, False, sign)
