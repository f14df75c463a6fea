"""The study path imports no CVXPY and no scipy.optimize: the CVXPY problem of a spec is built when
a CVXPY backend needs it, and only when thumbopt's own DCP and DPP analysis vouches that it will
build (otherwise at once, with CVXPY's diagnosis); backend modules are imported when asked for."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from test_problem_table import _spec, tree
from thumbopt.errors import SpecError
from thumbopt.problems import compile_problem, load_spec, solve
from thumbopt.problems.compiled import builds_without_error
from thumbopt.problems.curvature import Analyzer
from thumbopt.problems.cvx import _Builder, build_cvxpy
from thumbopt.problems.shape import ProblemShape, check_lengths
from thumbopt.problems.synthetic import MUSCLES, OUTPUTS, synthetic_task_data

REPO = Path(__file__).resolve().parents[1]
SHAPE = ProblemShape(OUTPUTS, MUSCLES)
SLOW_OK = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


@settings(max_examples=200, **SLOW_OK)
@given(text=tree())
def test_dpp_curvature_agrees_with_cvxpy_node_by_node(text):
    """Analyzer(dpp=True) gives every node CVXPY's curvature inside its DPP scope."""
    import cvxpy as cp
    from cvxpy.utilities import scopes

    spec = _spec(text)
    node = spec.objective
    try:
        check_lengths(node, SHAPE, dict(spec.parameters), lambda m, **k: SpecError(m))
    except SpecError:
        assume(False)
    b = _Builder(spec, SHAPE, None)
    memo: dict = {}
    try:
        b.expr(node, memo)
    except SpecError:  # a constant that overflows
        assume(False)
    ours = Analyzer(dict(spec.parameters), dpp=True)
    for n in node.walk():
        e = memo.get(id(n))
        if not isinstance(e, cp.Expression):
            continue
        with scopes.dpp_scope():
            theirs = (e.is_constant(), e.is_convex(), e.is_concave())
        mine = ours(n)
        assert (mine.constant, mine.convex, mine.concave) == theirs, (str(n), mine)


@settings(max_examples=300, **SLOW_OK)
@given(
    text=tree(),
    where=st.sampled_from(["objective", "constraint", "equality"]),
    sense=st.sampled_from(["minimize", "maximize"]),
)
def test_a_spec_vouched_for_builds_in_cvxpy(text, where, sense):
    """builds_without_error never vouches for a spec CVXPY refuses (it may leave one to CVXPY)."""
    if where == "objective":
        spec = _spec(text, sense=sense, constraints={"some": "sum(activation) >= 1"})
    elif where == "constraint":
        spec = _spec("force.x", sense="maximize", constraints={"c": f"{text} <= 50"})
    else:
        spec = _spec("force.x", sense="maximize", constraints={"c": f"{text} == 2"})
    vouched = builds_without_error(spec, SHAPE)
    try:
        build_cvxpy(spec, SHAPE)
        builds = True
    except SpecError:
        builds = False
    assert builds or not vouched, text


def test_every_shipped_spec_is_vouched_for_and_builds():
    for path in sorted((REPO / "problems").glob("*.toml")):
        spec = load_spec(path)
        for outputs in (OUTPUTS, ("force_x", "force_y", "force_z", "torque_x", "torque_y")):
            shape = ProblemShape(outputs, MUSCLES)
            if builds_without_error(spec, shape):
                build_cvxpy(spec, shape)
            elif outputs == OUTPUTS:
                pytest.fail(f"{path.name} is left to CVXPY")


def test_a_refused_spec_is_still_refused_when_compiled(tmp_path):
    """What CVXPY refuses, compile_problem refuses with CVXPY's words (it builds at once)."""
    path = tmp_path / "bad.toml"
    path.write_text(
        'name = "bad"\nsense = "maximize"\nobjective = "force.x"\n[constraints]\n'
        'c = "dot(force, direction) == target_N * dot(direction, perp1)"\n[targets]\ntarget_N = 3.0\n'
    )
    with pytest.raises(SpecError, match="not DPP"):
        compile_problem(load_spec(path), OUTPUTS, MUSCLES)


def test_the_cvxpy_problem_is_built_when_a_cvxpy_backend_asks():
    spec = load_spec(REPO / "problems" / "max_force.toml")
    compiled = compile_problem(spec, OUTPUTS, MUSCLES)
    data = synthetic_task_data(3, direction="palmar", seed=4)
    direct = solve(compiled, data, solver="highspy")
    ref = solve(compiled, data, solver="cvxpy:CLARABEL")  # builds the DPP problem now
    assert compiled.cvx.problem.is_dpp() and compiled.info.cvxpy_problem is compiled.cvx.problem
    np.testing.assert_allclose(direct.objective, ref.objective, rtol=1e-6)


def test_the_study_path_imports_neither_cvxpy_nor_scipy_optimize(tmp_path):
    code = (
        "import sys\n"
        "from thumbopt.study import load_study, run_study\n"
        "spec = load_study('studies/quick.toml').with_overrides(samples=10)\n"
        "run_study(spec, sys.argv[1], progress=False)\n"
        "bad = [m for m in ('cvxpy', 'scipy.optimize', 'highspy', 'clarabel', 'matplotlib') if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path / "out")], cwd=REPO, capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0, out.stderr[-3000:]


def test_every_backend_module_is_found_by_the_names_it_registers():
    """BACKEND_OF names the module of every backend a module registers (so get_backend imports
    only that module)."""
    from thumbopt.solvers import BACKEND_MODULES, BACKEND_OF, available_backends

    names = available_backends()
    for name in names:
        module = BACKEND_OF.get(name, BACKEND_OF.get(name.split(":")[0] + ":"))
        assert module in BACKEND_MODULES, name
    assert set(BACKEND_OF.values()) <= set(BACKEND_MODULES)
