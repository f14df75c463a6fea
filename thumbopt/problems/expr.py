"""Task expressions: parsed with :mod:`ast` into a small allow-listed tree, never evaluated.

An expression such as ``abs(dot(force, perp1)) <= off_axis * dot(force, direction)`` is parsed by
:func:`parse_expression` into a tree of :class:`Node` values. Only the syntax below is accepted;
anything else is a :class:`~thumbopt.errors.SpecError` naming the file, the key and what is
accepted.

- numbers (``0.17``, ``1e-3``), lists of numbers (``[1, 0, 0]``, a constant vector);
- names: the quantities of :data:`QUANTITIES`, the spec's parameters and targets;
- components ``force.x``, ``torque.z``, ``activation.FPL`` (checked against the model when the
  problem is compiled);
- ``+ - * /`` and unary ``-``; a divisor must be a number or a parameter (or its negative), not 0;
- calls of the functions in :data:`FUNCTIONS` (positional arguments only; the function table is
  :mod:`thumbopt.problems.functions`);
- in constraints only, one comparison ``<=``, ``>=`` or ``==`` (chains like ``0 <= x <= 1`` are
  split into two).

Size limits (:data:`MAX_EXPRESSION_CHARS`, :data:`MAX_DEPTH`, :data:`MAX_NODES`,
:data:`MAX_NUMBER_CHARS`, finite floats) are checked before the tree is built, without recursion,
so no input reaches a RecursionError or an OverflowError.

The tree is hashable and compares by structure (the quoted source text is carried along for
messages but does not take part in comparisons), so a spec parsed from TOML equals the same spec
written in Python.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Mapping

from thumbopt.errors import SpecError
from thumbopt.problems.functions import FUNCTIONS
from thumbopt.problems.node import Node, render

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

COMPARISONS = {ast.LtE: "<=", ast.GtE: ">=", ast.Eq: "=="}
_BINOPS = {ast.Add: "add", ast.Sub: "sub", ast.Mult: "mul", ast.Div: "div"}

ACCEPTED_SYNTAX = (
    "numbers, lists of numbers, names, name.component, + - * /, unary -, "
    "function calls with positional arguments, and in constraints one of <= >= =="
)

#: Limits on one expression (objective or constraint); anything beyond is refused with a
#: SpecError naming the file and key, before the tree is built.
MAX_EXPRESSION_CHARS = 10_000
#: Nesting depth of the tree (each operator, call, list or comparison counts one level; numbers,
#: names and ``name.component`` count none: ``abs(force.x)`` is 1, ``a + b + c`` is 2).
MAX_DEPTH = 100
#: Nodes of the tree (names, numbers, operators, calls).
MAX_NODES = 2_000
#: Characters of one number literal (its value must also be a finite float).
MAX_NUMBER_CHARS = 64

__all__ = [
    "ACCEPTED_SYNTAX",
    "COMPARISONS",
    "DATA_QUANTITIES",
    "FUNCTIONS",
    "MAX_DEPTH",
    "MAX_EXPRESSION_CHARS",
    "MAX_NODES",
    "MAX_NUMBER_CHARS",
    "Node",
    "QUANTITIES",
    "VARIABLE_QUANTITIES",
    "depends_on_activation",
    "parse_expression",
    "render",
]


def printable(text: str, limit: int = 80) -> str:
    """``text`` for a one-line message: control characters escaped, cut to ``limit`` characters."""
    text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def depends_on_activation(node: Node) -> bool:
    """True if the expression involves the decision variables (force, torque, activation, ...)."""
    return any(n.kind == "quantity" and n.value in VARIABLE_QUANTITIES for n in node.walk())


_LEAVES = (ast.Name, ast.Constant, ast.Attribute)


def _size(tree: ast.AST) -> tuple[int, int]:
    """(depth, node count) of an ast tree, without recursion: every expression node counts, and
    each operator, call, list or comparison is one level of depth (a number, a name or
    ``name.component`` is a leaf, depth 0)."""
    depth = count = 0
    stack = [(tree, 0)]
    while stack:
        node, d = stack.pop()
        if isinstance(node, ast.expr):
            count += 1
            if isinstance(node, _LEAVES):
                continue
            d += 1
            depth = max(depth, d)
        stack.extend((child, d) for child in ast.iter_child_nodes(node))
    return depth, count


class _Parser:
    def __init__(self, source: str, names: Mapping[str, str], *, file, key, line, parameters=None) -> None:
        self.source = source
        self.names = names  # name -> "quantity" | "param" | "target"
        self.parameters = parameters or {}
        self.file, self.key, self.line = file, key, line

    def error(self, message: str, accepted=None) -> SpecError:
        return SpecError(message, file=self.file, key=self.key, line=self.line, accepted=accepted)

    def seg(self, node: ast.AST) -> str:
        return printable(ast.get_source_segment(self.source, node) or "", MAX_EXPRESSION_CHARS)

    def convert(self, node: ast.AST) -> Node:
        text = self.seg(node)
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
                raise self.error(f"`{text[:40]}` is not a number", accepted=ACCEPTED_SYNTAX)
            if len(text) > MAX_NUMBER_CHARS:
                raise self.error(
                    f"the number `{text[:20]}...` has {len(text)} characters",
                    accepted=f"numbers of at most {MAX_NUMBER_CHARS} characters",
                )
            try:
                value = float(node.value)
            except OverflowError:
                value = math.inf
            if not math.isfinite(value):
                raise self.error(f"the number `{text}` is not a finite float", accepted="|x| <= 1.7e308")
            return Node("num", value, text=text)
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
                raise self.error(f"`{text}`: only quantities have components", accepted=sorted(QUANTITIES))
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
            plain = right.args[0] if right.kind == "neg" else right
            if op == "div" and plain.kind not in ("num", "param"):
                raise self.error(f"`{text}`: a divisor must be a number or a parameter, not `{right}`")
            if op == "div" and _is_zero(plain, self.parameters):
                raise self.error(f"`{text}`: division by zero")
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
            arity = FUNCTIONS[name].arity
            n = len(node.args)
            if (arity is None and n < 1) or (arity is not None and n != arity):
                want = "one or more arguments" if arity is None else f"{arity} argument(s)"
                raise self.error(f"`{text}`: {name} takes {want}, got {n}", accepted=FUNCTIONS[name].doc)
            return Node("call", name, tuple(self.convert(a) for a in node.args), text=text)
        if isinstance(node, ast.Compare):
            raise self.error(f"`{text}`: a comparison may only be the whole constraint")
        raise self.error(f"`{text}`: {type(node).__name__} is not accepted", accepted=ACCEPTED_SYNTAX)


def _is_zero(node: Node, parameters) -> bool:
    if node.kind == "num":
        return node.value == 0.0
    v = parameters.get(node.value) if node.kind == "param" else None
    return isinstance(v, float) and v == 0.0


def parse_expression(
    source: str,
    names: Mapping[str, str],
    *,
    constraint: bool,
    file: str | None = None,
    key: str | None = None,
    line: int | None = None,
    parameters: Mapping | None = None,
) -> tuple[Node, ...]:
    """Parse one objective or constraint.

    Parameters
    ----------
    source : the expression text.
    names : every accepted name mapped to its kind (``"quantity"``, ``"param"``, ``"target"``).
    constraint : True for a constraint (one comparison, or a chain split in two), False for an
        objective (no comparison).
    parameters : the spec's parameter values (to refuse a division by a zero parameter).

    Expressions longer than :data:`MAX_EXPRESSION_CHARS`, deeper than :data:`MAX_DEPTH`, with
    more than :data:`MAX_NODES` nodes, or with a number literal longer than
    :data:`MAX_NUMBER_CHARS` or not a finite float are refused (SpecError).

    Returns
    -------
    A tuple of trees: one for an objective or a simple constraint, two for ``a <= b <= c``.
    """
    if not isinstance(source, str):
        shown = printable(repr(source), 60)
        raise SpecError(
            f"expected an expression in a string, got {type(source).__name__} {shown}",
            file=file,
            key=key,
            line=line,
            accepted='a string such as "dot(force, direction)"',
        )
    p = _Parser(source, names, file=file, key=key, line=line, parameters=parameters)
    if len(source) > MAX_EXPRESSION_CHARS:
        raise p.error(
            f"the expression has {len(source)} characters",
            accepted=f"expressions of at most {MAX_EXPRESSION_CHARS} characters",
        )
    text = source.strip()
    shown = printable(text)
    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError as exc:
        col = f" at column {exc.offset}" if exc.offset else ""
        raise p.error(f"syntax error in `{shown}`{col}: {exc.msg}") from None
    except (RecursionError, MemoryError):
        raise p.error(f"`{shown}` nests too deeply to be parsed", accepted=f"depth at most {MAX_DEPTH}") from None
    except ValueError as exc:  # e.g. a NUL character, or an integer too long to convert
        raise p.error(f"`{shown}` cannot be parsed: {exc}") from None
    depth, count = _size(tree)
    if depth > MAX_DEPTH:
        raise p.error(f"`{shown}` nests {depth} levels deep", accepted=f"depth at most {MAX_DEPTH}")
    if count > MAX_NODES:
        raise p.error(f"`{shown}` has {count} terms and operators", accepted=f"at most {MAX_NODES}")
    p.source = text
    body = tree.body
    if not constraint:
        if isinstance(body, ast.Compare):
            raise p.error(f"`{p.seg(body)}`: an objective is an expression, not a comparison")
        return (p.convert(body),)
    if not isinstance(body, ast.Compare):
        raise p.error(f"`{p.seg(body)}` is not a constraint: write lhs <= rhs, lhs >= rhs or lhs == rhs")
    operands = [body.left, *body.comparators]
    out = []
    for op, lhs, rhs in zip(body.ops, operands[:-1], operands[1:], strict=True):
        sym = COMPARISONS.get(type(op))
        if sym is None:
            raise p.error(f"comparison in `{p.seg(body)}` is not accepted", accepted="<=, >=, ==")
        left, right = p.convert(lhs), p.convert(rhs)
        text = f"{left} {sym} {right}"
        out.append(Node("compare", sym, (left, right), text=text))
    return tuple(out)
