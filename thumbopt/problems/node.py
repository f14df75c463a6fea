"""The expression tree of the task language: :class:`Node` values (built by the parser in
:mod:`thumbopt.problems.expr`, read by the interpreters through the function table
:mod:`thumbopt.problems.functions`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

#: Binary arithmetic node kinds and their operator text.
OP_TEXT = {"add": "+", "sub": "-", "mul": "*", "div": "/"}


@dataclass(frozen=True)
class Node:
    """One node of an expression tree.

    ``kind`` is one of:

    - ``"num"``: ``value`` is a float; ``"vec"``: ``value`` is a tuple of floats;
    - ``"quantity"``: ``value`` is a name of :data:`~thumbopt.problems.expr.QUANTITIES`;
    - ``"param"``: ``value`` is a spec parameter name (a constant fixed when compiling);
    - ``"target"``: ``value`` is a target name (a per-sample scalar, a ``cp.Parameter``);
    - ``"component"``: ``value`` is the component name, ``args == (quantity_node,)``;
    - ``"neg"``, ``"add"``, ``"sub"``, ``"mul"``, ``"div"``: arithmetic on ``args``;
    - ``"call"``: ``value`` is a function name of :data:`~thumbopt.problems.functions.FUNCTIONS`;
    - ``"compare"``: ``value`` is ``"<="``, ``">="`` or ``"=="``, ``args == (lhs, rhs)``.

    ``text`` is the source text, kept for messages; it does not take part in equality.
    """

    kind: str
    value: Any = None
    args: tuple[Node, ...] = ()
    text: str = field(default="", compare=False)

    def __str__(self) -> str:
        return self.text or render(self)

    def walk(self):
        """Yield this node and every node below it (pre-order)."""
        stack = [self]
        while stack:
            n = stack.pop()
            yield n
            stack.extend(reversed(n.args))


def render(node: Node) -> str:
    """Canonical text of a tree (used when a node has no source text, e.g. built in Python)."""
    k = node.kind
    if k == "num":
        return repr(node.value)
    if k == "vec":
        return "[" + ", ".join(repr(v) for v in node.value) + "]"
    if k in ("quantity", "param", "target"):
        return node.value
    if k == "component":
        return f"{render(node.args[0])}.{node.value}"
    if k == "neg":
        return f"-({render(node.args[0])})"
    if k in OP_TEXT:
        return f"({render(node.args[0])} {OP_TEXT[k]} {render(node.args[1])})"
    if k == "call":
        return f"{node.value}(" + ", ".join(render(a) for a in node.args) + ")"
    if k == "compare":
        return f"{render(node.args[0])} {node.value} {render(node.args[1])}"
    raise ValueError(f"unknown node kind {k!r}")  # pragma: no cover
