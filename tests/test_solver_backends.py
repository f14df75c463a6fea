"""Backends: every shipped problem solves, LP backends agree, statuses for infeasible/unbounded/failed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from thumbopt.errors import SolverError, SpecError
from thumbopt.problems import compile_problem, load_spec, solve, spec_from_mapping
from thumbopt.problems.assemble import from_activations
from thumbopt.problems.synthetic import MUSCLES, OUTPUTS, synthetic_task_data
from thumbopt.solvers import ActivationAnswer, StandardLP, StandardQP, available_backends, get_backend

REPO = Path(__file__).resolve().parents[1]
PROBLEMS = REPO / "problems"
LPS = ("max_force", "max_force_free_torque", "min_max_activation")
QPS = ("min_stress_squared", "min_activation_squared")
EPS = 1e-6


def spec(stem: str):
    return load_spec(PROBLEMS / f"{stem}.toml")


@pytest.fixture(scope="module")
def data():
    return synthetic_task_data(6, direction="palmar", seed=11)


def test_registry_has_the_backends():
    names = available_backends()
    for n in ("cvxpy", "cvxpy:CLARABEL", "cvxpy:HIGHS", "cvxpy:OSQP", "highspy", "clarabel"):
        assert n in names
    with pytest.raises(SolverError, match="unknown or unavailable solver backend 'nope'"):
        get_backend("nope")


@pytest.mark.parametrize("stem", LPS + QPS)
@pytest.mark.parametrize("solver", ["cvxpy:CLARABEL", "clarabel", "highspy"])
def test_every_shipped_problem_solves_and_is_certified(stem, solver, data):
    compiled = compile_problem(spec(stem), OUTPUTS, MUSCLES)
    if solver == "highspy" and not compiled.is_lp:
        with pytest.raises(SolverError, match="LPs only"):
            solve(compiled, data, solver=solver)
        return
    sol = solve(compiled, data, solver=solver)
    assert sol.N == data.N and sol.solver == solver
    assert list(sol.status) == ["optimal"] * data.N
    assert sol.is_optimal(EPS).all(), (sol.primal_residual, sol.dual_residual, sol.gap)
    assert np.all(sol.activations >= -1e-7) and np.all(sol.activations <= 1 + 1e-7)
    np.testing.assert_allclose(sol.force_N, np.einsum("nkm,nm->nk", data.C[:, :3], sol.activations))
    assert sol.torque_names == ("torque_z",) and sol.muscle_names == MUSCLES
    assert np.all(sol.seconds > 0)


@pytest.mark.parametrize("stem", LPS)
def test_highs_and_clarabel_agree_on_lps(stem, data):
    a = solve(spec(stem), data, solver="highspy")
    b = solve(spec(stem), data, solver="clarabel")
    c = solve(spec(stem), data, solver="cvxpy:CLARABEL")
    np.testing.assert_allclose(b.objective, a.objective, rtol=1e-6)
    np.testing.assert_allclose(c.objective, a.objective, rtol=1e-6)


@pytest.mark.parametrize("stem", QPS)
def test_qp_backends_agree(stem, data):
    a = solve(spec(stem), data, solver="clarabel")
    b = solve(spec(stem), data, solver="cvxpy:CLARABEL")
    np.testing.assert_allclose(a.objective, b.objective, rtol=1e-6)
    # the target was met: force along the direction = 0.5 x the max_force optimum
    ref = solve(spec("max_force"), data, solver="highspy")
    along = np.einsum("nk,nk->n", a.force_N, data.direction)
    np.testing.assert_allclose(along, 0.5 * ref.objective, rtol=1e-6)


def test_fixed_target_in_newtons(data):
    s = spec("min_stress_squared")
    ref = solve(spec("max_force"), data, solver="highspy")
    target = float(0.3 * ref.objective.min())
    s_fixed = spec_from_mapping(
        {
            "sense": s.sense,
            "objective": "sum_squares(stress)",
            "parameters": dict(s.parameters),
            "targets": {"target_N": target},
            "constraints": {
                "along": "dot(force, direction) == target_N",
                "off_axis_1": "abs(dot(force, perp1)) <= off_axis * target_N",
                "off_axis_2": "abs(dot(force, perp2)) <= off_axis * target_N",
                "axial_torque": "abs(torque.z) <= torque_limit_Nm",
            },
        }
    )
    sol = solve(s_fixed, data, solver="clarabel")
    assert sol.is_optimal(EPS).all()
    np.testing.assert_allclose(np.einsum("nk,nk->n", sol.force_N, data.direction), target, rtol=1e-7)


INFEASIBLE = {
    "sense": "maximize",
    "objective": "dot(force, direction)",
    "constraints": {"too_much": "dot(force, direction) >= 1e6"},
}
CONE = {
    "off_axis_1": "abs(dot(force, perp1)) <= 0.17 * dot(force, direction)",
    "off_axis_2": "abs(dot(force, perp2)) <= 0.17 * dot(force, direction)",
}


@pytest.mark.parametrize("solver", ["cvxpy:CLARABEL", "cvxpy:HIGHS", "highspy", "clarabel", "batched-simplex"])
def test_infeasible_is_a_status(solver, data):
    sol = solve(spec_from_mapping(INFEASIBLE), data, solver=solver)
    assert list(sol.status) == ["infeasible"] * data.N
    assert np.isnan(sol.objective).all() and np.isnan(sol.activations).all()
    assert np.isinf(sol.primal_residual).all() and not sol.is_optimal(EPS).any()


def _unbounded_lp(data) -> StandardLP:
    """The seed cone without saturation (0 <= a, no upper bound): unbounded on these samples. A spec
    cannot say this (activations are at most 1), so the backends get the arrays directly."""
    lp = compile_problem(
        spec_from_mapping({"sense": "maximize", "objective": "dot(force, direction)", "constraints": CONE}),
        OUTPUTS,
        MUSCLES,
    ).standard_lp(data)
    return StandardLP(lp.c, lp.G, lp.h, lp.lb, np.full_like(lp.ub, np.inf))


@pytest.mark.parametrize("solver", ["highspy", "clarabel", "batched-simplex"])
def test_unbounded_is_a_status_of_the_backend(solver, data):
    lp = _unbounded_lp(data)
    backend = get_backend(solver)
    if hasattr(backend, "solve_lp"):
        answer = backend.solve_lp(lp)
    else:
        qp = StandardQP(
            np.zeros((lp.N, lp.n, lp.n)),
            -lp.c,
            lp.G,
            lp.h,
            np.zeros((lp.N, 0, lp.n)),
            np.zeros((lp.N, 0)),
            lp.lb,
            lp.ub,
        )
        answer = backend.solve_qp(qp)
    assert list(answer.status) == ["unbounded"] * data.N
    # the bounded problem has a positive optimum, so this is not a zero objective in disguise
    assert (
        solve(
            spec_from_mapping({"sense": "maximize", "objective": "dot(force, direction)", "constraints": CONE}),
            data,
            solver="highspy",
        ).objective
        > 0
    ).all()


@pytest.mark.parametrize("solver", ["cvxpy:CLARABEL", "highspy", "clarabel"])
def test_a_failing_sample_does_not_lose_the_batch(solver, data):
    bad = data.take(np.arange(3))
    C = bad.C.copy()
    C[1, 0, 0] = np.nan
    from thumbopt.problems import TaskData

    bad = TaskData.build(
        C,
        output_names=OUTPUTS,
        muscle_names=MUSCLES,
        max_force_N=bad.max_force_N,
        pcsa_cm2=bad.pcsa_cm2,
        direction="palmar",
    )
    sol = solve(spec("max_force"), bad, solver=solver)
    assert sol.status[0] == "optimal" and sol.status[2] == "optimal"
    assert sol.status[1] != "optimal" or not sol.is_optimal(EPS)[1]
    assert list(sol.is_optimal(EPS)) == [True, False, True]


def test_osqp_on_an_lp_is_flagged_and_the_certificate_says_how_far(data):
    with pytest.warns(UserWarning, match="OSQP on an LP"):
        sol = solve(spec("max_force"), data, solver="cvxpy:OSQP")
    assert any("OSQP on an LP" in w for w in sol.warnings)
    exact = solve(spec("max_force"), data, solver="highspy")
    finite = np.isfinite(sol.objective)
    # wherever thumbopt certifies an OSQP sample, it really is optimal
    ok = sol.is_optimal(EPS)
    np.testing.assert_allclose(sol.objective[ok], exact.objective[ok], rtol=1e-4)
    # and a sample that is off shows it in its certificate
    off = finite & (np.abs(sol.objective - exact.objective) > 1e-4 * np.abs(exact.objective))
    assert off.any()  # on these samples OSQP does stop short (seeded data)
    assert not ok[off].any()


def test_compiled_problem_is_reused_not_rebuilt(data):
    compiled = compile_problem(spec("max_force"), OUTPUTS, MUSCLES)
    prob = compiled.cvx.problem
    solve(compiled, data.take(slice(0, 2)), solver="cvxpy:CLARABEL")
    assert compile_problem(spec("max_force"), OUTPUTS, MUSCLES) is compiled
    assert compiled.cvx.problem is prob
    np.testing.assert_array_equal(compiled.cvx.parameters["C"].value, data.C[1])


def test_reference_failure_marks_samples_not_solved(data):
    s = spec("min_max_activation")
    from dataclasses import replace

    from thumbopt.problems import FractionOfMax

    infeasible_ref = spec_from_mapping(INFEASIBLE)
    s_bad = replace(s, targets=(("target_N", FractionOfMax(0.5, infeasible_ref)),))
    sol = solve(s_bad, data, solver="highspy")
    assert list(sol.status) == ["not_solved"] * data.N
    assert any("not certified optimal" in w for w in sol.warnings)


def test_certificate_is_not_fooled_by_a_wrong_point(data):
    compiled = compile_problem(spec("max_force"), OUTPUTS, MUSCLES)
    good = solve(compiled, data, solver="highspy")
    # a feasible but suboptimal point (half the optimum) claimed "optimal" must not certify
    claimed = ActivationAnswer(0.5 * good.activations, status=["optimal"] * data.N, seconds=0.0)
    fake = from_activations(compiled, data, claimed, solver="fake")
    assert fake.primal_residual.max() < 1e-9
    assert not fake.is_optimal(EPS).any()
    # the true optimum from activations alone (reconstructed duals) certifies
    again = from_activations(
        compiled, data, ActivationAnswer(good.activations, status=["optimal"] * data.N, seconds=0.0), solver="again"
    )
    assert again.is_optimal(EPS).all()


def test_five_dof_model_torques_are_generic():
    rng = np.random.default_rng(4)
    from thumbopt.problems import TaskData
    from thumbopt.problems.synthetic import synthetic_c_matrices

    C4, F = synthetic_c_matrices(3, rng)
    C = np.concatenate([C4[:, :3], 0.5 * C4[:, 3:], C4[:, 3:]], axis=1)  # force, torque_x, torque_z
    outputs = ("force_x", "force_y", "force_z", "torque_x", "torque_z")
    data = TaskData.build(
        C, output_names=outputs, muscle_names=MUSCLES, max_force_N=F, pcsa_cm2=np.ones(9), direction="palmar"
    )
    both = spec_from_mapping(
        {"sense": "maximize", "objective": "dot(force, direction)", "constraints": {**CONE, "t": "abs(torque) <= 0.05"}}
    )
    compiled = compile_problem(both, outputs, MUSCLES)
    assert compiled.kind == "LP" and compiled.m == 8
    a = solve(compiled, data, solver="highspy")
    b = solve(compiled, data, solver="cvxpy:CLARABEL")
    assert a.is_optimal(EPS).all() and b.is_optimal(EPS).all()
    assert a.torque_names == ("torque_x", "torque_z") and a.torque_Nm.shape == (3, 2)
    assert np.all(np.abs(a.torque_Nm) <= 0.05 + 1e-9)
    np.testing.assert_allclose(a.objective, b.objective, rtol=1e-6)
    # the seed spec on a 5-DOF model limits torque.z only: fewer constraints, so at least as much force
    seed = solve(spec("max_force"), data, solver="highspy")
    assert np.all(np.abs(seed.torque_Nm[:, 1]) <= 0.05 + 1e-9) and np.all(seed.objective >= a.objective - 1e-9)


def test_conic_spec_solves_with_cvxpy_but_is_not_certified(data):
    s = spec_from_mapping(
        {
            "sense": "maximize",
            "objective": "dot(force, direction)",
            "constraints": {"cone": "norm2(force - dot(force, direction) * direction) <= 0.17 * dot(force, direction)"},
        }
    )
    with pytest.raises(SpecError):
        compile_problem(s, OUTPUTS, MUSCLES)  # data x data: not DPP
    s = spec_from_mapping({"sense": "maximize", "objective": "force.x", "constraints": {"cone": "norm2(force) <= 20"}})
    compiled = compile_problem(s, OUTPUTS, MUSCLES)
    assert compiled.kind == "conic"
    with pytest.raises(SolverError, match="LPs and QPs"):
        solve(compiled, data, solver="clarabel")
    sol = solve(compiled, data, solver="cvxpy:CLARABEL")
    assert list(sol.status) == ["optimal"] * data.N
    assert np.all(sol.primal_residual <= 1e-7)
    assert np.all(np.linalg.norm(sol.force_N, axis=1) <= 20 + 1e-6)
    assert np.isnan(sol.gap).all() and not sol.is_optimal(EPS).any()


def test_highspy_with_presolve_tells_infeasible_from_unbounded(data):
    assert (
        list(solve(spec_from_mapping(INFEASIBLE), data, solver="highspy", presolve=True).status)
        == ["infeasible"] * data.N
    )
    answer = get_backend("highspy", presolve=True).solve_lp(_unbounded_lp(data))
    assert list(answer.status) == ["unbounded"] * data.N
