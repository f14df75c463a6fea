"""The ``batched-qp`` registry backend: registration, refusals, the problem-layer contract, fallbacks."""

from __future__ import annotations

import numpy as np
import pytest

from thumbopt.errors import SolverError
from thumbopt.problems import compile_problem, load_spec, solve, spec_from_mapping
from thumbopt.problems.synthetic import MUSCLES, OUTPUTS, synthetic_task_data
from thumbopt.solvers import BACKEND_MODULES, SKIPPED, available_backends, get_backend
from thumbopt.solvers.batched_qp import engine as bqp
from thumbopt.solvers.batched_qp_backend import BatchedQPBackend

EPS = 1e-6


@pytest.fixture(scope="module")
def data():
    return synthetic_task_data(40, direction="distal", seed=4)


def spec(repo_dir, stem):
    return load_spec(repo_dir / "problems" / f"{stem}.toml")


def test_registered():
    assert "thumbopt.solvers.batched_qp_backend" in BACKEND_MODULES
    assert "thumbopt.solvers.batched_qp_backend" not in SKIPPED
    assert "batched-qp" in available_backends()
    backend = get_backend("batched-qp", tol=1e-8, workers=2)
    assert isinstance(backend, BatchedQPBackend) and backend.tol == 1e-8 and backend.workers == 2


@pytest.mark.parametrize("stem", ["min_stress_squared", "min_activation_squared"])
def test_qp_specs_solve_certified_and_agree_with_clarabel(stem, data, repo_dir):
    a = solve(spec(repo_dir, stem), data, solver="batched-qp")
    b = solve(spec(repo_dir, stem), data, solver="clarabel")
    assert a.solver == "batched-qp" and list(a.status) == ["optimal"] * data.N
    assert a.is_optimal(1e-9).all() and a.fallbacks == 0 and a.warnings == ()
    ok = b.is_optimal(EPS)
    assert ok.sum() >= 0.9 * data.N
    np.testing.assert_allclose(a.objective[ok], b.objective[ok], rtol=EPS, atol=EPS)  # eps (1 + |f|), as certified
    np.testing.assert_allclose(a.force_N, np.einsum("nkm,nm->nk", data.C[:, :3], a.activations))
    assert np.all(a.seconds > 0)


def test_lp_and_conic_specs_are_refused(data, repo_dir):
    lp = compile_problem(spec(repo_dir, "max_force"), OUTPUTS, MUSCLES)
    reason = BatchedQPBackend().unsupported_reason(lp)
    assert reason == "batched-qp solves quadratic programs only; 'max_force' is LP"
    with pytest.raises(SolverError, match="batched-qp solves quadratic programs only; 'max_force' is LP"):
        solve(lp, data, solver="batched-qp")
    conic = compile_problem(spec_from_mapping({"sense": "maximize", "objective": "force.x",
                                               "constraints": {"cone": "norm2(force) <= 20"}}), OUTPUTS, MUSCLES)
    assert "is conic" in BatchedQPBackend().unsupported_reason(conic)
    with pytest.raises(SolverError, match="batched-qp: "):
        BatchedQPBackend().solve_batch(conic, data)
    assert "does not provide" in BatchedQPBackend().unsupported_reason(type("P", (), {"is_qp": True})())


def test_fallbacks_are_counted_and_reported(monkeypatch, data, repo_dir):
    def corrupt(x, y, nu, code):
        x[:5] = 0.0
        return x, y, nu, code

    monkeypatch.setattr(bqp, "_TEST_HOOK", corrupt)
    sol = solve(spec(repo_dir, "min_stress_squared"), data, solver="batched-qp")
    assert sol.fallbacks == 5 and sol.is_optimal(1e-9).all()
    assert sol.warnings == ("batched-qp: 5 of 40 samples did not certify from the engine and were re-solved by "
                            "clarabel",)
    sol = solve(spec(repo_dir, "min_stress_squared"), data, solver="batched-qp", fallback=False)
    assert sol.fallbacks == 0 and not sol.is_optimal(EPS)[:5].any() and sol.is_optimal(1e-9)[5:].all()
    assert list(sol.status[:5]) == ["inaccurate"] * 5
    assert sol.warnings == ("batched-qp: 5 of 40 samples have no certified answer (see their status)",)


def test_infeasible_fixed_target_is_a_status(data):
    s = spec_from_mapping({"sense": "minimize", "objective": "sum_squares(activation)",
                           "targets": {"target_N": 1e6}, "constraints": {"along": "dot(force, direction) == target_N"}})
    sol = solve(s, data, solver="batched-qp")
    assert list(sol.status) == ["infeasible"] * data.N
    assert np.isnan(sol.objective).all() and not sol.is_optimal(EPS).any()
