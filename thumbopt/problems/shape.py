"""Sizes of the quantities for one model (output rows, muscles) and the shape check of a tree.

A node is a scalar (length ``None``) or a vector of a known length. Arithmetic broadcasts a
scalar against a vector; two vectors must have one length. The check runs when a spec is compiled
for a model shape, so unknown components (``torque.y`` on a model without it, ``activation.XYZ``)
are reported with the accepted names.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Protocol

from thumbopt.problems.data import FORCE_NAMES
from thumbopt.problems.functions import FUNCTIONS
from thumbopt.problems.node import Node


class ErrorFactory(Protocol):
    """What a failed check raises: ``err(message)``, or ``err(message, accepted=names)`` where the
    accepted values are known (:class:`~thumbopt.errors.SpecError` is one)."""

    def __call__(self, message: str, *, accepted: Iterable[str] | str | None = None) -> Exception: ...


@dataclass(frozen=True)
class ProblemShape:
    """The model side of a compiled problem: output row names and muscle names."""

    output_names: tuple[str, ...]
    muscle_names: tuple[str, ...]

    def __post_init__(self) -> None:
        names = tuple(self.output_names)
        if names[:3] != FORCE_NAMES or not all(n.startswith("torque_") for n in names[3:]):
            raise ValueError(f"output_names must be {FORCE_NAMES} then torque_<c> names, got {names}")
        object.__setattr__(self, "output_names", names)
        object.__setattr__(self, "muscle_names", tuple(self.muscle_names))

    @property
    def n_out(self) -> int:
        return len(self.output_names)

    @property
    def n_muscles(self) -> int:
        return len(self.muscle_names)

    @property
    def torque_components(self) -> tuple[str, ...]:
        """``("z",)`` for outputs ``(..., "torque_z")``."""
        return tuple(n[len("torque_") :] for n in self.output_names[3:])

    def quantity_length(self, name: str) -> int:
        if name in ("force", "direction", "perp1", "perp2"):
            return 3
        if name == "torque":
            return self.n_out - 3
        return self.n_muscles

    def components(self, name: str) -> tuple[str, ...]:
        if name in ("force", "direction", "perp1", "perp2"):
            return ("x", "y", "z")
        if name == "torque":
            return self.torque_components
        return self.muscle_names


def component_index(node: Node, shape: ProblemShape, err: ErrorFactory) -> int:
    """Index of ``quantity.component`` in its quantity's vector."""
    base = node.args[0].value
    comps = shape.components(base)
    if node.value not in comps:
        raise err(f"`{node}`: {base} has no component {node.value!r}", accepted=comps)
    return comps.index(node.value)


def check_lengths(
    node: Node,
    shape: ProblemShape,
    parameters: dict,
    err: ErrorFactory,
    memo: dict[int, int | None] | None = None,
) -> int | None:
    """Length of ``node`` (None for a scalar); raise ``err(...)`` on a shape mismatch."""
    memo = {} if memo is None else memo
    if id(node) in memo:
        return memo[id(node)]

    def sub(n: Node) -> int | None:
        return check_lengths(n, shape, parameters, err, memo)

    k = node.kind
    if k == "num" or k == "target":
        out = None
    elif k == "vec":
        out = len(node.value)
    elif k == "param":
        v = parameters[node.value]
        out = len(v) if isinstance(v, tuple) else None
    elif k == "quantity":
        out = shape.quantity_length(node.value)
    elif k == "component":
        component_index(node, shape, err)
        out = None
    elif k == "neg":
        out = sub(node.args[0])
    elif k in ("add", "sub", "mul", "div", "compare"):
        a, b = sub(node.args[0]), sub(node.args[1])
        if a is not None and b is not None and a != b:
            raise err(f"`{node}`: lengths {a} and {b} do not match")
        if k == "div" and b is not None:
            raise err(f"`{node}`: a divisor must be a scalar")
        den = node.args[1].args[0] if k == "div" and node.args[1].kind == "neg" else node.args[1]
        if k == "div" and den.kind == "param" and parameters[den.value] == 0.0:
            raise err(f"`{node}`: division by zero (parameter {den.value} is 0)")
        out = a if a is not None else b
    elif k == "call":
        lens = [sub(a) for a in node.args]
        try:
            out = FUNCTIONS[node.value].length(lens)
        except ValueError as exc:
            raise err(f"`{node}`: {exc}") from None
    else:  # pragma: no cover
        raise err(f"unknown node kind {k!r}")
    memo[id(node)] = out
    return out
