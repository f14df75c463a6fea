"""Map a spec tree to CVXPY, with DCP/DPP diagnosis that quotes the expression and says why.

:func:`build_cvxpy` makes the CVXPY problem of a spec for one model shape. In parameter mode
(the default) C, the direction vectors, max forces, stress per activation and the targets are
``cp.Parameter`` values and the problem is DPP: it is canonicalized once and re-solved for each
sample by assigning parameter values. In constant mode (``values=...``) the same problem is built
with the numbers of one sample (the per-sample rebuild that the benchmark measures against).

Variables: ``activation`` (n_muscles) bounded by the spec's activation bounds; the wrench
``w = C a`` (force rows then torques) and, when the spec uses them, ``muscle_force = F_max * a``
and ``stress = (F_max / PCSA) * a`` are auxiliary variables tied by equalities, so that products
with per-sample data (``dot(force, direction)``) stay DPP.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, TypeGuard

import cvxpy as cp
import numpy as np

from thumbopt.errors import SpecError
from thumbopt.problems.expr import Node, depends_on_activation
from thumbopt.problems.functions import ARITHMETIC, CONCAVE, FUNCTIONS, requirement
from thumbopt.problems.shape import ProblemShape, check_lengths, component_index
from thumbopt.problems.spec import ProblemSpec

#: Parameter names of a compiled problem and their shapes for one sample.
PARAMETER_NAMES = ("C", "direction", "perp1", "perp2", "max_force_N", "stress_per_activation")


@dataclass
class CvxBuild:
    """The CVXPY side of a compiled problem (mutable CVXPY objects: do not share across threads)."""

    problem: cp.Problem
    activation: cp.Variable
    wrench: cp.Variable
    parameters: dict[str, cp.Parameter] = field(default_factory=dict)
    target_parameters: dict[str, cp.Parameter] = field(default_factory=dict)


def _curv(e) -> str:
    if isinstance(e, (int, float, np.ndarray)):
        return "constant"
    return e.curvature.lower()


def _is_expr(e: object) -> TypeGuard[cp.Expression]:
    return isinstance(e, cp.Expression)


def _sign(e) -> tuple[bool, bool]:
    if _is_expr(e):
        return (bool(e.is_nonneg()), bool(e.is_nonpos()))
    v = np.asarray(e, dtype=float)
    return (bool(np.all(v >= 0)), bool(np.all(v <= 0)))


class _Builder:
    def __init__(self, spec: ProblemSpec, shape: ProblemShape, values: dict[str, Any] | None) -> None:
        self.spec, self.shape, self.values = spec, shape, values
        self.params = dict(spec.parameters)
        n = shape.n_muscles
        self.a = cp.Variable(n, name="activation")
        self.w = cp.Variable(shape.n_out, name="wrench")
        self.cp_params: dict[str, cp.Parameter] = {}
        self.target_params: dict[str, cp.Parameter] = {}
        self.aux: dict[str, cp.Variable] = {}
        self.aux_constraints: list = []
        self.key = "objective"

    # -- errors -------------------------------------------------------------------------------
    def err(self, message: str, accepted=None) -> SpecError:
        return SpecError(
            message, file=self.spec.file, key=self.key, line=self.spec.line_of(self.key), accepted=accepted
        )

    # -- data ---------------------------------------------------------------------------------
    def data(self, name: str, shape: tuple[int, ...], nonneg: bool = False):
        if self.values is not None:
            return np.asarray(self.values[name], dtype=float)
        if name not in self.cp_params:
            self.cp_params[name] = cp.Parameter(shape, name=name, nonneg=nonneg)
        return self.cp_params[name]

    def target(self, name: str):
        if self.values is not None:
            return float(self.values["targets"][name])
        if name not in self.target_params:
            self.target_params[name] = cp.Parameter(name=name)
        return self.target_params[name]

    def quantity(self, name: str):
        s = self.shape
        if name == "force":
            self._wrench()
            return self.w[0:3]
        if name == "torque":
            self._wrench()
            return self.w[3:]
        if name == "activation":
            return self.a
        if name in ("muscle_force", "stress"):
            if name not in self.aux:
                coef_name = "max_force_N" if name == "muscle_force" else "stress_per_activation"
                coef = self.data(coef_name, (s.n_muscles,), nonneg=True)
                v = cp.Variable(s.n_muscles, name=name)
                self.aux[name] = v
                self.aux_constraints.append(v == cp.multiply(coef, self.a))
            return self.aux[name]
        return self.data(name, (3,))  # direction, perp1, perp2

    def _wrench(self) -> None:
        if "wrench" not in self.aux:
            self.aux["wrench"] = self.w
            self.aux_constraints.append(self.w == self.data("C", (self.shape.n_out, self.shape.n_muscles)) @ self.a)

    # -- tree -> cvxpy --------------------------------------------------------------------------
    def expr(self, node: Node, memo: dict[int, Any]):
        if id(node) in memo:
            return memo[id(node)]
        k = node.kind
        if k == "num":
            out = node.value
        elif k == "vec":
            out = np.array(node.value)
        elif k == "param":
            v = self.params[node.value]
            out = np.array(v) if isinstance(v, tuple) else v
        elif k == "target":
            out = self.target(node.value)
        elif k == "quantity":
            out = self.quantity(node.value)
        elif k == "component":
            out = self.quantity(node.args[0].value)[component_index(node, self.shape, self.err)]
        else:
            args = [self.expr(a, memo) for a in node.args]
            out = self._apply(node, args)
            if not _is_expr(out) and not np.all(np.isfinite(out)):
                raise self.err(
                    f"`{node}` is not a finite number (it overflows or divides by zero)",
                    accepted="constants of magnitude below 1.7e308",
                )
        memo[id(node)] = out
        return out

    def _apply(self, node: Node, args: list):
        k = node.kind
        if k == "mul" and np.ndim(args[0]) and np.ndim(args[1]) and (_is_expr(args[0]) or _is_expr(args[1])):
            return cp.multiply(*args)  # elementwise, with an expression on one side
        if k in ARITHMETIC:
            return ARITHMETIC[k](args)
        if k == "call":
            fn = FUNCTIONS[node.value]
            if not any(_is_expr(a) for a in args):  # pure numbers: the table's numpy evaluation
                return numeric_call(fn, args)
            return fn.cvxpy(cp, args)
        raise self.err(f"cannot map `{node}` to CVXPY")  # pragma: no cover

    # -- diagnosis ----------------------------------------------------------------------------
    def explain(self, node: Node, memo: dict[int, Any]) -> str | None:
        """Why the innermost non-DCP (or non-DPP) subexpression of ``node`` fails, or None."""
        for child in node.args:
            why = self.explain(child, memo)
            if why:
                return why
        if node.kind == "compare":
            return None
        e = memo.get(id(node))
        if not _is_expr(e):
            return None
        if e.is_dcp():
            if self.values is None and not e.is_dcp(dpp=True):  # type: ignore[call-arg]  # cvxpy's compute_once hides dpp
                data = [str(a) for a in node.args if not depends_on_activation(a) and _is_expr(memo.get(id(a)))]
                return (
                    f"`{node}` multiplies per-sample data ({', '.join(f'`{d}`' for d in data) or 'two data quantities'})"
                    " in a way that is not DPP, so the problem could not be compiled once: multiply data only by"
                    " numbers, parameters or expressions of the activations"
                )
            return None
        args = [memo.get(id(a)) for a in node.args]
        k = node.kind
        if k in ("mul", "div") or (k == "call" and node.value == "dot"):
            a, b = node.args[0], node.args[1]
            if depends_on_activation(a) and depends_on_activation(b):
                return (
                    f"`{node}` multiplies `{a}` by `{b}`, both of which depend on the activations: "
                    "a product of two such expressions is neither convex nor concave in general"
                )
            nonlin, other = (a, b) if _curv(args[0]) not in ("affine", "constant") else (b, a)
            return (
                f"`{node}` multiplies the {_curv(memo.get(id(nonlin)))} `{nonlin}` by `{other}`, whose sign is not "
                "known (per-sample data) or not one sign: the product has no known curvature"
            )
        if k in ("add", "sub"):
            ca, cb = _curv(args[0]), _curv(args[1])
            return f"`{node}` combines the {ca} `{node.args[0]}` and the {cb} `{node.args[1]}`: the result has no known curvature"
        if k == "call":
            fn = FUNCTIONS[node.value]
            signs = [_sign(x) for x in args]
            for a, x, mono in zip(node.args, args, fn.monotonicity(signs), strict=True):
                if not _is_expr(x):
                    continue
                incr, decr = mono
                up, down = (
                    (x.is_concave(), x.is_convex()) if fn.curvature == CONCAVE else (x.is_convex(), x.is_concave())
                )
                if not (x.is_affine() or (up and incr) or (down and decr)):
                    return (
                        f"`{node}`: {fn.name} is {fn.curvature} and needs {requirement(fn, mono)}, "
                        f"but `{a}` is {_curv(x)}"
                    )
        return f"`{node}` is {_curv(e)}, not DCP"

    # -- problem ------------------------------------------------------------------------------
    def build(self) -> CvxBuild:
        spec = self.spec
        constraints = []
        lo, hi = spec.activation_bounds
        if np.isfinite(lo):
            constraints.append(self.a >= lo)
        if np.isfinite(hi):
            constraints.append(self.a <= hi)

        self.key = "objective"
        check_lengths(spec.objective, self.shape, self.params, self.err)
        memo: dict[int, Any] = {}
        obj = self.expr(spec.objective, memo)
        if np.ndim(obj) != 0:
            raise self.err(f"the objective `{spec.objective}` must be a scalar, it has shape {np.shape(obj)}")
        if not _is_expr(obj):
            obj = cp.Constant(obj)
        why = self.explain(spec.objective, memo)
        if why:
            raise self.err(f"the objective is not DCP: {why}")
        want = "concave" if spec.sense == "maximize" else "convex"
        if not (obj.is_concave() if spec.sense == "maximize" else obj.is_convex()):
            raise self.err(f"{spec.sense} needs a {want} objective; `{spec.objective}` is {_curv(obj)}")
        objective = cp.Maximize(obj) if spec.sense == "maximize" else cp.Minimize(obj)

        for key, node in spec.constraints:
            self.key = f"constraints.{key}"
            check_lengths(node, self.shape, self.params, self.err)
            memo = {}
            lhs = self.expr(node.args[0], memo)
            rhs = self.expr(node.args[1], memo)
            if not (_is_expr(lhs) or _is_expr(rhs)):
                raise self.err(f"`{node}` involves no quantity that depends on the activations")
            why = self.explain(node, memo)
            if why:
                raise self.err(f"the constraint is not DCP: {why}")
            lhs_e, rhs_e = (
                cp.Constant(lhs) if not _is_expr(lhs) else lhs,
                cp.Constant(rhs) if not _is_expr(rhs) else rhs,
            )
            op = node.value
            if op == "==":
                if not (lhs_e.is_affine() and rhs_e.is_affine()):
                    raise self.err(
                        f"`{node}` is not DCP: an equality needs affine sides; the left side is {_curv(lhs_e)} "
                        f"and the right side is {_curv(rhs_e)}"
                    )
                c = lhs_e == rhs_e
            else:
                small, big = (lhs_e, rhs_e) if op == "<=" else (rhs_e, lhs_e)
                if not (small.is_convex() and big.is_concave()):
                    side_small, side_big = ("left", "right") if op == "<=" else ("right", "left")
                    raise self.err(
                        f"`{node}` is not DCP: the {side_small} side of {op} must be convex and the {side_big} side "
                        f"concave; here the {side_small} side is {_curv(small)} and the {side_big} side is {_curv(big)}"
                    )
                c = small <= big
            constraints.append(c)

        problem = cp.Problem(objective, self.aux_constraints + constraints)
        self.key = "objective"
        if not problem.is_dcp():  # pragma: no cover - each piece was checked above
            raise self.err("the problem is not DCP")
        if self.values is None and not problem.is_dpp():  # pragma: no cover
            raise self.err("the problem is not DPP, so it cannot be compiled once")
        return CvxBuild(problem, self.a, self.w, dict(self.cp_params), dict(self.target_params))


def numeric_call(fn, args: list) -> Any:
    """``fn`` on numbers (floats and 1-d arrays) through the table's numpy evaluation: a float for
    a scalar result, a 1-d array for a vector."""
    lens = [None if np.ndim(a) == 0 else int(np.size(a)) for a in args]
    with np.errstate(all="ignore"):
        out = fn.evaluate([np.atleast_1d(np.asarray(a, dtype=float))[None, :] for a in args])[0]
    return float(out[0]) if fn.length(lens) is None else out


def build_cvxpy(spec: ProblemSpec, shape: ProblemShape, values: dict[str, Any] | None = None) -> CvxBuild:
    """The CVXPY problem of ``spec`` for ``shape``.

    ``values=None``: parameter mode (DPP, ``cp.Parameter`` for the data). Otherwise a mapping
    with the one-sample arrays of :data:`PARAMETER_NAMES` (C (n_out, n_muscles), direction,
    perp1, perp2 (3,), max_force_N, stress_per_activation (n_muscles,)) and ``"targets"`` (name ->
    float): constant mode, a fresh problem with those numbers.
    """
    return _Builder(spec, shape, values).build()


def sample_values(data, i: int) -> dict[str, Any]:
    """The one-sample values of :func:`build_cvxpy`'s constant mode from a TaskData."""
    return {
        "C": data.C[i],
        "direction": data.direction[i],
        "perp1": data.perp1[i],
        "perp2": data.perp2[i],
        "max_force_N": data.max_force_N[i],
        "stress_per_activation": data.max_force_N[i] / data.pcsa_cm2[i],
        "targets": {k: float(v[i]) for k, v in data.targets.items()},
    }
