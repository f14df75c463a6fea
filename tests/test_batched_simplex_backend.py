"""The ``batched-simplex`` registry backend: the LPSolver contract, refusals, registration.

The backend implements ``solve_lp(lp: StandardLP) -> LPAnswer`` with the engine's certificate
(``lp_certificate`` on the same arrays) passed along; the problem layer certifies and assembles.
"""

from __future__ import annotations

import numpy as np
import pytest

from thumbopt.bench.lp import seed_lp_batch
from thumbopt.errors import SolverError
from thumbopt.solvers import base
from thumbopt.solvers import batched_simplex as bsx
from thumbopt.solvers.base import lp_certificate
from thumbopt.solvers.batched_simplex_backend import NAME, BatchedSimplexBackend, register
from thumbopt.solvers.contract import LPAnswer, LPSolver, ProblemInfo, form_for


def test_solves_an_lp_through_the_contract():
    lp = seed_lp_batch(64, seed=1)
    backend = BatchedSimplexBackend()
    assert isinstance(backend, LPSolver) and form_for(backend, "LP") == "lp"
    answer = backend.solve_lp(lp)
    assert isinstance(answer, LPAnswer)
    assert answer.fallbacks == 0 and answer.warnings == ()
    assert np.all(answer.seconds > 0)
    ref = bsx.solve_standard_lp(lp)
    np.testing.assert_array_equal(answer.x, ref.x)  # exact: the backend passes the engine's x through
    # the certificate handed back is lp_certificate on exactly these arrays
    mine = lp_certificate(lp, answer.x, answer.y)
    for theirs, ours in zip(answer.certificate, mine, strict=True):
        np.testing.assert_allclose(theirs, ours, rtol=1e-9, atol=1e-15)
    assert max(c.max() for c in mine) <= 1e-9


def test_fallbacks_are_counted_and_reported(monkeypatch):
    def corrupt(x, y, code, rows):
        x[rows < 5] += 0.3
        return x, y, code

    monkeypatch.setattr(bsx, "_TEST_HOOK", corrupt)
    answer = BatchedSimplexBackend(chunk_size=1000).solve_lp(seed_lp_batch(20, seed=2))
    assert answer.fallbacks == 5
    assert any("re-solved by highspy" in w for w in answer.warnings)
    assert max(c.max() for c in answer.certificate) <= 1e-9


@pytest.mark.parametrize(
    "kind,reason",
    [("QP", "the objective `sum_squares(stress)` is quadratic"), ("conic", "norm2(force) needs a second-order cone")],
)
def test_non_lp_is_refused_with_the_backend_name_and_reason(kind, reason):
    why = BatchedSimplexBackend().unsupported_reason(ProblemInfo("min_stress_squared", kind, reason))
    assert why is not None and why.startswith(f"{NAME} solves linear programs only")
    assert reason in why and "min_stress_squared" in why
    assert BatchedSimplexBackend().unsupported_reason(ProblemInfo("max_force", "LP")) is None


def test_something_else_than_a_standard_lp_is_refused():
    with pytest.raises(SolverError, match="batched-simplex: expected a StandardLP"):
        BatchedSimplexBackend().solve_lp(object())


def test_registration():
    register()
    assert NAME in base.available_backends()
    backend = base.get_backend(NAME, tol=1e-10, chunk_size=128)
    assert isinstance(backend, BatchedSimplexBackend) and backend.tol == 1e-10 and backend.chunk_size == 128
    from thumbopt.solvers import BACKEND_MODULES

    assert "thumbopt.solvers.batched_simplex_backend" in BACKEND_MODULES


def _problem_layer():
    import thumbopt.problems as problems
    import thumbopt.problems.synthetic as synthetic

    return problems, synthetic


def test_problem_layer_lp_agrees_with_highspy():
    problems, synthetic = _problem_layer()
    for direction in ("palmar", "dorsal", "medial", "lateral", "distal"):
        data = synthetic.synthetic_task_data(40, direction=direction, seed=5)
        compiled = problems.compile_problem(problems.MaxForce(direction).spec, synthetic.OUTPUTS, synthetic.MUSCLES)
        ours = problems.solve(compiled, data, solver=NAME)
        ref = problems.solve(compiled, data, solver="highspy")
        assert ours.solver == NAME and ours.fallbacks == 0
        assert ours.is_optimal(1e-9).all()
        np.testing.assert_array_equal(ours.status, ref.status)
        rel = np.abs(ours.objective - ref.objective) / np.maximum(1.0, np.abs(ref.objective))
        assert rel.max() <= 1e-9
        np.testing.assert_allclose(ours.force_N, np.einsum("nkm,nm->nk", data.C[:, :3], ours.activations))


def test_problem_layer_qp_is_refused():
    problems, synthetic = _problem_layer()
    data = synthetic.synthetic_task_data(3, direction="palmar", seed=6)
    compiled = problems.compile_problem(problems.MinStressSquared("palmar").spec, synthetic.OUTPUTS, synthetic.MUSCLES)
    assert not compiled.is_lp
    with pytest.raises(SolverError, match="batched-simplex solves linear programs only"):
        problems.solve(compiled, data, solver=NAME)


def test_min_max_activation_solves_in_the_batched_engine():
    """An LP with targets (a fraction of each sample's maximum) goes through the same path."""
    problems, synthetic = _problem_layer()
    data = synthetic.synthetic_task_data(30, direction="distal", seed=8)
    ours = problems.solve(problems.MinMaxActivation().spec, data, solver=NAME)
    ref = problems.solve(problems.MinMaxActivation().spec, data, solver="highspy")
    assert ours.is_optimal(1e-9).all() and ref.is_optimal(1e-9).all()
    np.testing.assert_allclose(ours.objective, ref.objective, rtol=1e-9)
