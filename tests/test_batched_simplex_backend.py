"""The ``batched-simplex`` registry backend: the problem-layer contract, refusals, registration.

The problem layer (issue 3) provides ``CompiledProblem`` with ``is_lp``, ``kind``, ``reason``,
``standard_lp(data)`` and ``solution_from_lp(data, x, y, *, solver, status, seconds, warnings,
fallbacks, lp)``. A stand-in with that contract tests the backend alone; the real problem
layer is tested too.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest

from thumbopt.bench.lp import seed_lp_batch
from thumbopt.errors import SolverError
from thumbopt.solvers import base
from thumbopt.solvers import batched_simplex as bsx
from thumbopt.solvers.base import SolutionBatch, StandardLP, lp_certificate
from thumbopt.solvers.batched_simplex_backend import NAME, BatchedSimplexBackend, register


@dataclass
class _Spec:
    name: str


@dataclass
class FakeLP:
    """Minimal stand-in for CompiledProblem: 'data' is a StandardLP already."""

    spec: _Spec = field(default_factory=lambda: _Spec("max_force"))
    kind: str = "LP"
    reason: str | None = None
    calls: list = field(default_factory=list)

    @property
    def is_lp(self) -> bool:
        return self.kind == "LP"

    def standard_lp(self, data: StandardLP) -> StandardLP:
        return data

    def solution_from_lp(self, data, x, y, *, solver, status, seconds, warnings=(), fallbacks=0, lp=None,
                         certificate=None):
        self.calls.append(dict(solver=solver, status=status, seconds=seconds, warnings=warnings, fallbacks=fallbacks, lp=lp,
                               certificate=certificate))
        lp = data if lp is None else lp
        p, d, g = lp_certificate(lp, np.nan_to_num(x), np.nan_to_num(y))
        if certificate is not None:  # the engine's own certificate is lp_certificate on the same data
            ok = np.isfinite(x).all(axis=1) & np.isfinite(y).all(axis=1)
            for mine, theirs in zip((p, d, g), certificate):
                assert np.allclose(np.asarray(theirs)[ok], mine[ok], rtol=1e-9, atol=1e-12)
        N = lp.N
        return SolutionBatch(
            solver=solver, status=np.asarray(status), objective=np.einsum("kn,kn->k", lp.c, x),
            activations=x, force_N=np.zeros((N, 3)), torque_Nm=np.zeros((N, 1)),
            primal_residual=p, dual_residual=d, gap=g,
            seconds=np.broadcast_to(np.asarray(seconds, dtype=float), (N,)).copy(),
            muscle_names=tuple(f"m{i}" for i in range(lp.n)), torque_names=("torque_z",),
            fallbacks=fallbacks, warnings=tuple(warnings),
        )


def test_solves_an_lp_through_the_contract():
    lp = seed_lp_batch(64, seed=1)
    prob = FakeLP()
    sol = BatchedSimplexBackend().solve_batch(prob, lp)
    assert sol.solver == NAME == "batched-simplex"
    assert sol.is_optimal(1e-9).all()
    assert sol.fallbacks == 0 and sol.warnings == ()
    call = prob.calls[0]
    assert call["lp"] is lp and call["fallbacks"] == 0
    assert np.all(call["seconds"] > 0)
    ref = bsx.solve_standard_lp(lp)
    np.testing.assert_array_equal(sol.activations, ref.x)


def test_fallbacks_are_counted_and_reported(monkeypatch):
    def corrupt(x, y, code):
        x[:5] += 0.3
        return x, y, code

    monkeypatch.setattr(bsx, "_TEST_HOOK", corrupt)
    sol = BatchedSimplexBackend(chunk_size=1000).solve_batch(FakeLP(), seed_lp_batch(20, seed=2))
    assert sol.fallbacks == 5
    assert any("re-solved by highspy" in w for w in sol.warnings)
    assert sol.is_optimal(1e-9).all()


@pytest.mark.parametrize("kind,reason", [("QP", "the objective `sum_squares(stress)` is quadratic"),
                                         ("conic", "norm2(force) needs a second-order cone")])
def test_non_lp_is_refused_with_the_backend_name_and_reason(kind, reason):
    prob = FakeLP(spec=_Spec("min_stress_squared"), kind=kind, reason=reason)
    backend = BatchedSimplexBackend()
    why = backend.unsupported_reason(prob)
    assert why is not None and reason in why and "min_stress_squared" in why
    with pytest.raises(SolverError) as err:
        backend.solve_batch(prob, seed_lp_batch(2, seed=3))
    assert str(err.value).startswith("batched-simplex:") and reason in str(err.value)
    assert prob.calls == []


def test_object_without_the_contract_is_refused():
    with pytest.raises(SolverError, match="batched-simplex: .*linear programs only"):
        BatchedSimplexBackend().solve_batch(object(), None)

    class HalfLP:
        is_lp = True

        def standard_lp(self, data):
            return data

    assert "solution_from_lp" in BatchedSimplexBackend().unsupported_reason(HalfLP())


def test_registration():
    register()
    assert NAME in base.available_backends()
    backend = base.get_backend(NAME, tol=1e-10, chunk_size=128)
    assert isinstance(backend, BatchedSimplexBackend) and backend.tol == 1e-10 and backend.chunk_size == 128
    bsx.register()  # the engine module registers the same backend (the solvers package lists it)
    assert base.get_backend(NAME).name == NAME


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
    with pytest.raises(SolverError, match="batched-simplex"):
        BatchedSimplexBackend().solve_batch(compiled, data)
