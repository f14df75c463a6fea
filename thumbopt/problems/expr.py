"""Task expressions: parsed with :mod:`ast` into a small allow-listed tree, never evaluated.

An expression such as ``abs(dot(force, perp1)) <= off_axis * dot(force, direction)`` is parsed by
:func:`parse_expression` into a tree of :class:`Node` values. Only the syntax below is accepted;
anything else is a :class:`~thumbopt.errors.SpecError` naming the file, the key and what is
accepted.

- numbers (``0.17``, ``1e-3``), lists of numbers (``[1, 0, 0]``, a constant vector);
- names: the quantities of :data:`QUANTITIES`, the spec's parameters and targets;
- components ``force.x``, ``torque.z``, ``activation.FPL`` (checked against the model when the
  problem is compiled);
- ``+ - * /`` and unary ``-``; a divisor must be a number or a parameter;
- calls of the functions in :data:`FUNCTIONS` (positional arguments only);
- in constraints only, one comparison ``<=``, ``>=`` or ``==`` (chains like ``0 <= x <= 1`` are
  split into two).

The tree is hashable and compares by structure (the quoted source text is carried along for
messages but does not take part in comparisons), so a spec parsed from TOML equals the same spec
written in Python.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass, field
from typing import Any

from thumbopt.errors import SpecError

#: Named quantities and what they are (units in the text).
QUANTITIES: dict[str, str] = {
    "force": "tip force, 3-vector in the tip frame (+x palmar, +y ulnar, +z proximal), N",
    "torque": "tip torque components the model outputs (torque.z is the axial torque), N m",
    "activation": "muscle activations, one per muscle, dimensionless (activation.FPL)",
    "muscle_force": "muscle forces, max_force_N * activation, N",
    "stress": "muscle stress, muscle force / PCSA, N/cm^2",
    "direction": "unit vector of the requested direction (data, per sample)",
    "perp1": "first unit vector perpendicular to direction (data, per sample)",
    "perp2": "second unit vector perpendicular to direction (data, per sample)",
}

#: Quantities that depend on the activations (the decision variables).
VARIABLE_QUANTITIES = frozenset({"force", "torque", "activation", "muscle_force", "stress"})
#: Quantities that are per-sample data (cp.Parameters in the compiled problem).
DATA_QUANTITIES = frozenset({"direction", "perp1", "perp2"})

#: Functions and their arities (``None``: one or more arguments).
FUNCTIONS: dict[str, tuple[int | None, str]] = {
    "dot": (2, "dot(u, v): inner product of two vectors of one length"),
    "abs": (1, "abs(x): elementwise absolute value (convex)"),
    "sum": (1, "sum(v): sum of the entries"),
    "sum_squares": (1, "sum_squares(v): sum of squared entries (convex)"),
    "norm1": (1, "norm1(v): sum of absolute values (convex)"),
    "norm2": (1, "norm2(v): Euclidean norm (convex, a second-order cone)"),
    "max": (None, "max(v): largest entry; max(a, b, ...): elementwise maximum (convex)"),
    "min": (None, "min(v): smallest entry; min(a, b, ...): elementwise minimum (concave)"),
}

COMPARISONS = {ast.LtE: "<=", ast.GtE: ">=", ast.Eq: "=="}
_BINOPS = {ast.Add: "add", ast.Sub: "sub", ast.Mult: "mul", ast.Div: "div"}
_OP_TEXT = {"add": "+", "sub": "-", "mul": "*", "div": "/"}

ACCEPTED_SYNTAX = (
    "numbers, lists of numbers, names, name.component, + - * /, unary -, "
    "function calls with positional arguments, and in constraints one of <= >= =="
)


@dataclass(frozen=True)
class Node:
    """One node of an expression tree.

    ``kind`` is one of:

    - ``"num"``: ``value`` is a float; ``"vec"``: ``value`` is a tuple of floats;
    - ``"quantity"``: ``value`` is a name of :data:`QUANTITIES`;
    - ``"param"``: ``value`` is a spec parameter name (a constant fixed when compiling);
    - ``"target"``: ``value`` is a target name (a per-sample scalar, a ``cp.Parameter``);
    - ``"component"``: ``value`` is the component name, ``args == (quantity_node,)``;
    - ``"neg"``, ``"add"``, ``"sub"``, ``"mul"``, ``"div"``: arithmetic on ``args``;
    - ``"call"``: ``value`` is a function name of :data:`FUNCTIONS`;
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
        yield self
        for a in self.args:
            yield from a.walk()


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
    if k in _OP_TEXT:
        return f"({render(node.args[0])} {_OP_TEXT[k]} {render(node.args[1])})"
    if k == "call":
        return f"{node.value}(" + ", ".join(render(a) for a in node.args) + ")"
    if k == "compare":
        return f"{render(node.args[0])} {node.value} {render(node.args[1])}"
    raise ValueError(f"unknown node kind {k!r}")  # pragma: no cover


def depends_on_activation(node: Node) -> bool:
    """True if the expression involves the decision variables (force, torque, activation, ...)."""
    return any(n.kind == "quantity" and n.value in VARIABLE_QUANTITIES for n in node.walk())


class _Parser:
    def __init__(self, source: str, names: dict[str, str], *, file, key, line) -> None:
        self.source = source
        self.names = names  # name -> "quantity" | "param" | "target"
        self.file, self.key, self.line = file, key, line

    def error(self, message: str, accepted=None) -> SpecError:
        return SpecError(message, file=self.file, key=self.key, line=self.line, accepted=accepted)

    def seg(self, node: ast.AST) -> str:
        return ast.get_source_segment(self.source, node) or ""

    def convert(self, node: ast.AST) -> Node:
        text = self.seg(node)
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
                raise self.error(f"`{text}` is not a number", accepted=ACCEPTED_SYNTAX)
            return Node("num", float(node.value), text=text)
        if isinstance(node, ast.List):
            values = []
            for elt in node.elts:
                e = self.convert(elt)
                if e.kind == "neg" and e.args[0].kind == "num":
                    values.append(-e.args[0].value)
                elif e.kind == "num":
                    values.append(e.value)
                else:
                    raise self.error(f"a list may hold numbers only; `{self.seg(elt)}` is not a number")
            if not values:
                raise self.error("an empty list is not a vector")
            return Node("vec", tuple(values), text=text)
        if isinstance(node, ast.Name):
            kind = self.names.get(node.id)
            if kind is None:
                if node.id in FUNCTIONS:
                    raise self.error(f"`{node.id}` is a function; call it, e.g. `{node.id}(...)`")
                raise self.error(f"unknown name `{node.id}`", accepted=sorted(self.names))
            return Node(kind, node.id, text=text)
        if isinstance(node, ast.Attribute):
            if not isinstance(node.value, ast.Name):
                raise self.error(f"`{text}`: a component is written name.component (e.g. force.x)")
            base = self.convert(node.value)
            if base.kind != "quantity":
                raise self.error(
                    f"`{text}`: only quantities have components", accepted=sorted(QUANTITIES)
                )
            return Node("component", node.attr, (base,), text=text)
        if isinstance(node, ast.UnaryOp):
            if isinstance(node.op, ast.USub):
                return Node("neg", None, (self.convert(node.operand),), text=text)
            if isinstance(node.op, ast.UAdd):
                return self.convert(node.operand)
            raise self.error(f"operator in `{text}` is not accepted", accepted=ACCEPTED_SYNTAX)
        if isinstance(node, ast.BinOp):
            op = _BINOPS.get(type(node.op))
            if op is None:
                hint = " (for squares use sum_squares)" if isinstance(node.op, ast.Pow) else ""
                raise self.error(f"operator in `{text}` is not accepted{hint}", accepted=ACCEPTED_SYNTAX)
            left, right = self.convert(node.left), self.convert(node.right)
            if op == "div" and right.kind not in ("num", "param"):
                raise self.error(f"`{text}`: a divisor must be a number or a parameter, not `{right}`")
            return Node(op, None, (left, right), text=text)
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name):
                raise self.error(f"`{text}`: only plain function names can be called", accepted=sorted(FUNCTIONS))
            name = node.func.id
            if name not in FUNCTIONS:
                raise self.error(f"unknown function `{name}` in `{text}`", accepted=sorted(FUNCTIONS))
            if node.keywords:
                raise self.error(f"`{text}`: keyword arguments are not accepted")
            if any(isinstance(a, ast.Starred) for a in node.args):
                raise self.error(f"`{text}`: starred arguments are not accepted")
            arity = FUNCTIONS[name][0]
            n = len(node.args)
            if (arity is None and n < 1) or (arity is not None and n != arity):
                want = "one or more arguments" if arity is None else f"{arity} argument(s)"
                raise self.error(f"`{text}`: {name} takes {want}, got {n}", accepted=FUNCTIONS[name][1])
            return Node("call", name, tuple(self.convert(a) for a in node.args), text=text)
        if isinstance(node, ast.Compare):
            raise self.error(f"`{text}`: a comparison may only be the whole constraint")
        raise self.error(f"`{text}`: {type(node).__name__} is not accepted", accepted=ACCEPTED_SYNTAX)


def parse_expression(
    source: str,
    names: dict[str, str],
    *,
    constraint: bool,
    file: str | None = None,
    key: str | None = None,
    line: int | None = None,
) -> tuple[Node, ...]:
    """Parse one objective or constraint.

    Parameters
    ----------
    source : the expression text.
    names : every accepted name mapped to its kind (``"quantity"``, ``"param"``, ``"target"``).
    constraint : True for a constraint (one comparison, or a chain split in two), False for an
        objective (no comparison).

    Returns
    -------
    A tuple of trees: one for an objective or a simple constraint, two for ``a <= b <= c``.
    """
    if not isinstance(source, str):
        raise SpecError(f"expected an expression in a string, got {source!r}", file=file, key=key, line=line)
    p = _Parser(source, names, file=file, key=key, line=line)
    try:
        tree = ast.parse(source.strip(), mode="eval")
    except SyntaxError as exc:
        col = f" at column {exc.offset}" if exc.offset else ""
        raise p.error(f"syntax error in `{source.strip()}`{col}: {exc.msg}") from None
    p.source = source.strip()
    body = tree.body
    if not constraint:
        if isinstance(body, ast.Compare):
            raise p.error(f"`{p.seg(body)}`: an objective is an expression, not a comparison")
        return (p.convert(body),)
    if not isinstance(body, ast.Compare):
        raise p.error(f"`{p.seg(body)}` is not a constraint: write lhs <= rhs, lhs >= rhs or lhs == rhs")
    operands = [body.left, *body.comparators]
    out = []
    for op, lhs, rhs in zip(body.ops, operands[:-1], operands[1:]):
        sym = COMPARISONS.get(type(op))
        if sym is None:
            raise p.error(f"comparison in `{p.seg(body)}` is not accepted", accepted="<=, >=, ==")
        left, right = p.convert(lhs), p.convert(rhs)
        text = f"{left} {sym} {right}"
        out.append(Node("compare", sym, (left, right), text=text))
    return tuple(out)
