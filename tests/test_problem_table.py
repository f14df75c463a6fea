"""The function table: one definition per function, read by the parser, CVXPY, numpy, the shape
check and the lowering; its curvature and sign rules agree with CVXPY on random trees; nested
atoms lower (or are conic), never a traceback."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from thumbopt.errors import SpecError
from thumbopt.problems import FUNCTIONS, compile_problem, solve, spec_from_mapping
from thumbopt.problems.curvature import Analyzer
from thumbopt.problems.cvx import _Builder
from thumbopt.problems.evaluate import evaluate
from thumbopt.problems.functions import Cone, Function, Linear, PiecewiseLinear, Product, Quadratic
from thumbopt.problems.shape import ProblemShape, check_lengths
from thumbopt.problems.synthetic import MUSCLES, OUTPUTS, synthetic_task_data

REPO = Path(__file__).resolve().parents[1]
SHAPE = ProblemShape(OUTPUTS, MUSCLES)


def test_every_function_is_defined_once_with_every_part():
    assert set(FUNCTIONS) == {"dot", "abs", "sum", "sum_squares", "norm1", "norm2", "max", "min"}
    docs = (REPO / "docs" / "problems.md").read_text()
    for name, fn in FUNCTIONS.items():
        assert isinstance(fn, Function) and fn.name == name
        assert fn.curvature in ("affine", "convex", "concave")
        assert isinstance(fn.lowering, (Linear, Product, PiecewiseLinear, Quadratic, Cone))
        assert name in fn.doc and f"`{name}" in docs
        for part in (fn.evaluate, fn.cvxpy, fn.length, fn.sign, fn.monotonicity):
            assert callable(part)


def test_the_parser_accepts_exactly_the_table():
    for name in FUNCTIONS:
        arity = FUNCTIONS[name].arity or 1
        args = ", ".join(["force.x"] * arity) if name != "dot" else "force, direction"
        spec_from_mapping({"sense": "minimize", "objective": f"{name}({args})"})
    with pytest.raises(SpecError) as e:
        spec_from_mapping({"sense": "minimize", "objective": "exp(force.x)"})
    assert e.value.accepted == ", ".join(sorted(FUNCTIONS))


# -- random trees ---------------------------------------------------------------------------------
SCALARS = [
    "force.x",
    "force.y",
    "torque.z",
    "activation.FPL",
    "stress.APL",
    "2.5",
    "-1.5",
    "0",
    "off_axis",
    "direction.x",
    "target_N",
]
VEC3 = ["force", "direction", "perp1", "[1, -2, 0.5]", "[0.5, 1, 2]"]
VEC9 = ["activation", "muscle_force", "stress"]


@st.composite
def tree(draw, kind="s", depth=0):
    """Random expression text of a scalar (``s``) or a vector of 3 or 9 entries."""
    leaves = {"s": SCALARS, "3": VEC3, "9": VEC9}[kind]
    if depth >= 3 or draw(st.integers(0, 3)) == 0:
        return draw(st.sampled_from(leaves))
    if kind == "s":
        k = draw(st.sampled_from(["3", "9"]))
        op = draw(st.integers(0, 9))
        if op == 0:
            return f"dot({draw(tree(k, depth + 1))}, {draw(tree(k, depth + 1))})"
        if op == 1:
            fn = draw(st.sampled_from(["sum", "sum_squares", "norm1", "norm2", "max", "min"]))
            return f"{fn}({draw(tree(k, depth + 1))})"
        if op == 2:
            fn = draw(st.sampled_from(["max", "min"]))
            return f"{fn}({draw(tree('s', depth + 1))}, {draw(tree('s', depth + 1))})"
        if op == 3:
            return f"abs({draw(tree('s', depth + 1))})"
        if op == 4:
            return f"-({draw(tree('s', depth + 1))})"
        if op == 5:
            return f"({draw(tree('s', depth + 1))}) / {draw(st.sampled_from(['2', '-4', 'off_axis']))}"
    op = draw(st.integers(0, 5))
    if op == 0:
        return f"abs({draw(tree(kind, depth + 1))})"
    if op == 1:
        fn = draw(st.sampled_from(["max", "min"]))
        return f"{fn}({draw(tree(kind, depth + 1))}, {draw(tree('s', depth + 1))})"
    sym = draw(st.sampled_from(["+", "-", "*"]))
    return f"({draw(tree(kind, depth + 1))}) {sym} ({draw(tree(kind if draw(st.booleans()) else 's', depth + 1))})"


def _spec(objective: str, sense: str = "minimize", constraints=None):
    return spec_from_mapping(
        {
            "sense": sense,
            "objective": objective,
            "parameters": {"off_axis": 0.17},
            "targets": {"target_N": 3.0},
            "constraints": constraints or {},
        }
    )


def _cvx_values(builder, memo, data, a):
    """Set the CVXPY variables to activations a (and the wrench etc. consistent with them)."""
    builder.a.value = a
    builder.w.value = data.C[0] @ a
    for name, v in builder.aux.items():
        if name == "muscle_force":
            v.value = data.max_force_N[0] * a
        elif name == "stress":
            v.value = data.max_force_N[0] / data.pcsa_cm2[0] * a


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(text=tree(), seed=st.integers(0, 2**16))
@example(text="dot((stress) * (2.5), stress)", seed=0)  # CVXPY made a QuadForm of it and failed
def test_curvature_sign_and_values_agree_with_cvxpy(text, seed):
    spec = _spec(text)
    node = spec.objective
    try:
        check_lengths(node, SHAPE, dict(spec.parameters), lambda m, **k: SpecError(m))
    except SpecError:
        assume(False)
    data = synthetic_task_data(1, direction="distal", seed=seed, targets={"target_N": 3.0})
    b = _Builder(spec, SHAPE, None)
    memo: dict = {}
    try:
        b.expr(node, memo)
    except SpecError:  # a constant that overflows
        assume(False)
    for name, par in b.cp_params.items():
        par.value = {
            "C": data.C[0],
            "direction": data.direction[0],
            "perp1": data.perp1[0],
            "perp2": data.perp2[0],
            "max_force_N": data.max_force_N[0],
            "stress_per_activation": data.max_force_N[0] / data.pcsa_cm2[0],
        }[name]
    for par in b.target_params.values():
        par.value = 3.0
    a = np.random.default_rng(seed).uniform(0, 1, 9)
    _cvx_values(b, memo, data, a)
    ours = Analyzer(dict(spec.parameters))
    import cvxpy as cp

    for n in node.walk():
        if id(n) not in memo:  # the quantity under a component is not built on its own
            continue
        e = memo[id(n)]
        mine = ours(n)
        if not isinstance(e, cp.Expression):
            assert mine.constant, str(n)
            v = np.asarray(e, dtype=float)
            assert mine.sign == (bool(np.all(v >= 0)), bool(np.all(v <= 0))), str(n)
            continue
        assert (mine.constant, mine.convex, mine.concave) == (e.is_constant(), e.is_convex(), e.is_concave()), (
            str(n),
            mine,
            e.curvature,
        )
        assert mine.sign == (e.is_nonneg(), e.is_nonpos()), (str(n), mine.sign, e.sign)
        # numpy evaluation through the table equals CVXPY's value
        got = evaluate(n, spec, SHAPE, data, a[None])[0]
        np.testing.assert_allclose(got, np.atleast_1d(e.value), rtol=1e-9, atol=1e-9 * (1 + np.abs(got).max()))


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(text=tree(), where=st.sampled_from(["objective", "constraint"]))
@example(text="sum_squares(abs(force))", where="objective")  # zero optima: direct Clarabel stops short
@example(text="sum_squares(abs(([1, -2, 0.5]) * (force.x)))", where="objective")
def test_dcp_trees_lower_or_are_conic_and_solve_alike(text, where):
    """Any DCP-valid tree compiles to LP, QP or conic (never an internal error) and the lowered
    problem has the optimum the CVXPY reference finds."""
    if where == "objective":
        spec = _spec(text, constraints={"some": "sum(activation) >= 1"})
    else:
        spec = _spec("force.x", sense="maximize", constraints={"c": f"{text} <= 50"})
    try:
        compiled = compile_problem(spec, OUTPUTS, MUSCLES)
    except SpecError:  # not DCP, not DPP, or lengths that do not match
        assume(False)
    data = synthetic_task_data(3, direction="palmar", seed=1, targets={"target_N": 3.0})
    ref = solve(compiled, data, solver="cvxpy:CLARABEL")
    if compiled.kind == "conic":
        return
    direct = solve(compiled, data, solver="highspy" if compiled.is_lp else "clarabel")
    # "optimal" is each backend's certified verdict (at its own tolerance); an interior-point
    # answer that stops short (direct Clarabel on a QP whose optimum is 0: 1e-6 instead of 1e-13)
    # is "inaccurate", never "optimal", and is not compared
    both = (ref.status == "optimal") & (direct.status == "optimal") & ref.is_optimal(1e-6) & direct.is_optimal(1e-6)
    np.testing.assert_allclose(direct.objective[both], ref.objective[both], rtol=1e-5, atol=1e-6)
    # the verdicts never contradict: a problem one calls optimal the other does not call
    # infeasible or unbounded
    definite = {"infeasible", "unbounded"}
    for a, b in zip(direct.status, ref.status, strict=True):
        assert not ({a, b} & definite and "optimal" in {a, b}), (a, b)


@pytest.mark.parametrize(
    "objective, sense, constraints, kind, n, m",
    [
        # abs of a nonnegative argument is the argument: one epigraph variable t >= |force.x|
        ("-abs(abs(force.x))", "maximize", {}, "LP", 10, 2),
        # ... and in a constraint its pieces, without a variable: force.y <= 3, -force.y <= 3
        ("force.x", "maximize", {"c": "-abs(abs(force.y)) >= -3"}, "LP", 9, 2),
        ("force.x", "maximize", {"c": "max(abs(force.y), abs(force.z)) <= 3"}, "LP", 9, 4),  # max of maxes: 4 pieces
        # two atoms: epigraph variables for each (4), rows 2 + 2 + 2 + 2 + 1
        ("force.x", "maximize", {"c": "max(abs(force.y), abs(force.z)) + abs(torque.z) <= 3"}, "LP", 13, 9),
        # sum of squares of a nonnegative convex argument: of its epigraph (9 variables, 18 rows)
        ("sum_squares(abs(activation))", "minimize", {"c": "force.x >= 1"}, "QP", 18, 19),
        ("sum_squares(max(activation, 0.2))", "minimize", {"c": "force.x >= 1"}, "QP", 18, 19),
        ("norm1(abs(torque))", "minimize", {"c": "force.x >= 1"}, "LP", 10, 3),  # = sum(abs(torque))
        ("max(abs(force.y), norm1(force))", "minimize", {"c": "force.x >= 1"}, "LP", 14, 11),
    ],
)
def test_nested_atoms_lower(objective, sense, constraints, kind, n, m):
    compiled = compile_problem(
        spec_from_mapping({"sense": sense, "objective": objective, "constraints": constraints}), OUTPUTS, MUSCLES
    )
    assert (compiled.kind, compiled.n, compiled.m) == (kind, n, m)
    data = synthetic_task_data(4, direction="palmar", seed=2)
    direct = solve(compiled, data, solver="highspy" if kind == "LP" else "clarabel")
    ref = solve(compiled, data, solver="cvxpy:CLARABEL")
    assert direct.is_optimal(1e-6).all()
    ok = ref.is_optimal(1e-6)
    np.testing.assert_allclose(direct.objective[ok], ref.objective[ok], rtol=1e-6, atol=1e-7)


def test_sum_squares_in_a_constraint_is_conic_not_an_error():
    compiled = compile_problem(
        spec_from_mapping(
            {"sense": "maximize", "objective": "force.x", "constraints": {"c": "sum_squares(abs(force)) <= 100"}}
        ),
        OUTPUTS,
        MUSCLES,
    )
    assert compiled.kind == "conic" and "second-order cone" in compiled.reason
