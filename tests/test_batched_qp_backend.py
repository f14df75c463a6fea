"""The ``batched-qp`` registry backend: the QPSolver contract, refusals, registration, fallbacks.

The backend implements ``solve_qp(qp: StandardQP) -> QPAnswer`` with the engine's certificate
(``qp_certificate`` on the same arrays) passed along; the problem layer certifies and assembles.
"""

from __future__ import annotations

import numpy as np
import pytest

from thumbopt.errors import SolverError
from thumbopt.problems import load_spec, solve, spec_from_mapping
from thumbopt.problems.synthetic import synthetic_task_data
from thumbopt.solvers import BACKEND_MODULES, SKIPPED, available_backends, get_backend
from thumbopt.solvers.batched_qp import engine as bqp
from thumbopt.solvers.batched_qp import solve_standard_qp
from thumbopt.solvers.batched_qp_backend import BatchedQPBackend
from thumbopt.solvers.contract import ProblemInfo, QPAnswer, QPSolver, form_for
from thumbopt.solvers.qp import qp_certificate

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
    assert isinstance(backend, QPSolver) and form_for(backend, "QP") == "qp"


def test_solve_qp_hands_back_the_engine_answer_and_its_certificate(repo_dir):
    from thumbopt.bench.qp import model_qp_batch

    qp, _, _ = model_qp_batch(30, seed=6, problem=repo_dir / "problems" / "min_stress_squared.toml")
    answer = BatchedQPBackend().solve_qp(qp)
    assert isinstance(answer, QPAnswer) and answer.fallbacks == 0 and answer.warnings == ()
    assert list(answer.status) == ["optimal"] * qp.N and np.all(answer.seconds > 0)
    np.testing.assert_allclose(answer.x, solve_standard_qp(qp).x, rtol=1e-13, atol=1e-15)
    mine = qp_certificate(qp, answer.x, answer.y, answer.nu)  # what the problem layer would compute
    for theirs, ours in zip(answer.certificate, mine, strict=True):
        np.testing.assert_allclose(theirs, ours, rtol=1e-9, atol=1e-15)
    assert max(c.max() for c in mine) <= 1e-9


@pytest.mark.parametrize("stem", ["min_stress_squared", "min_activation_squared"])
def test_qp_specs_solve_certified_and_agree_with_clarabel(stem, data, repo_dir):
    a = solve(spec(repo_dir, stem), data, solver="batched-qp")
    b = solve(spec(repo_dir, stem), data, solver="clarabel")
    assert a.solver == "batched-qp" and list(a.status) == ["optimal"] * data.N
    assert a.is_optimal(1e-9).all() and a.fallbacks == 0 and a.warnings == ()
    ok = b.is_optimal(EPS)
    assert ok.sum() >= 0.9 * data.N
    # relative to the batch's objective magnitude: some distal samples have a zero maximum, so a
    # zero target and an optimum of 0 (Clarabel's ~1e-21 and the engine's 0 are equally right)
    np.testing.assert_allclose(a.objective[ok], b.objective[ok], rtol=EPS, atol=EPS * np.abs(b.objective[ok]).max())
    np.testing.assert_allclose(a.force_N, np.einsum("nkm,nm->nk", data.C[:, :3], a.activations))


@pytest.mark.parametrize("kind,reason", [("LP", None), ("conic", "norm2(force) needs a second-order cone")])
def test_lp_and_conic_are_refused_with_the_backend_name_and_reason(kind, reason, data, repo_dir):
    why = BatchedQPBackend().unsupported_reason(ProblemInfo("max_force", kind, reason))
    assert why == f"batched-qp solves quadratic programs only; 'max_force' is {kind}" + (
        f": {reason}" if reason else ""
    )
    assert BatchedQPBackend().unsupported_reason(ProblemInfo("min_stress_squared", "QP", "quadratic")) is None
    with pytest.raises(SolverError, match="batched-qp solves quadratic programs only; 'max_force' is LP"):
        solve(spec(repo_dir, "max_force"), data, solver="batched-qp")
    with pytest.raises(SolverError, match="batched-qp: expected a StandardQP"):
        BatchedQPBackend().solve_qp(object())


def test_fallbacks_are_counted_and_reported(monkeypatch, data, repo_dir):
    def corrupt(x, y, nu, code):
        x[:5] = 0.0
        return x, y, nu, code

    monkeypatch.setattr(bqp, "_TEST_HOOK", corrupt)
    sol = solve(spec(repo_dir, "min_stress_squared"), data, solver="batched-qp")
    assert sol.fallbacks == 5 and sol.is_optimal(1e-9).all()
    assert sol.warnings == (
        "batched-qp: 5 of 40 samples did not certify from the engine and were re-solved by clarabel",
    )
    sol = solve(spec(repo_dir, "min_stress_squared"), data, solver="batched-qp", fallback=False)
    assert sol.fallbacks == 0 and not sol.is_optimal(EPS)[:5].any() and sol.is_optimal(1e-9)[5:].all()
    assert list(sol.status[:5]) == ["inaccurate"] * 5
    assert sol.warnings == ("batched-qp: 5 of 40 samples have no certified answer (see their status)",)


def test_infeasible_fixed_target_is_a_status(data):
    s = spec_from_mapping(
        {
            "sense": "minimize",
            "objective": "sum_squares(activation)",
            "targets": {"target_N": 1e6},
            "constraints": {"along": "dot(force, direction) == target_N"},
        }
    )
    sol = solve(s, data, solver="batched-qp")
    assert list(sol.status) == ["infeasible"] * data.N
    assert np.isnan(sol.objective).all() and not sol.is_optimal(EPS).any()
