"""Property tests on random C matrices: the LP certificate holds and the reported force obeys
every constraint of the task, for any direction."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from thumbopt.problems import compile_problem, load_spec, solve
from thumbopt.problems.synthetic import MUSCLES, OUTPUTS, synthetic_task_data

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
MAX_FORCE = compile_problem(load_spec(PROBLEMS / "max_force.toml"), OUTPUTS, MUSCLES)
MIN_STRESS = compile_problem(load_spec(PROBLEMS / "min_stress_squared.toml"), OUTPUTS, MUSCLES)
TOL = 1e-7

directions = st.one_of(
    st.sampled_from(["palmar", "dorsal", "medial", "lateral", "distal", "ulnar", "radial"]),
    st.tuples(*[st.floats(-1, 1, allow_nan=False)] * 3).filter(lambda v: np.linalg.norm(v) > 0.1),
)
fast = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def check_max_force(sol, data):
    a, f = sol.activations, sol.force_N
    d, p1, p2 = data.direction, data.perp1, data.perp2
    along = np.einsum("nk,nk->n", f, d)
    scale = 1.0 + np.abs(along)
    assert np.all(a >= -TOL) and np.all(a <= 1 + TOL)
    for p in (p1, p2):
        assert np.all(np.abs(np.einsum("nk,nk->n", f, p)) <= 0.17 * along + TOL * scale)
    assert np.all(np.abs(sol.torque_Nm[:, 0]) <= 0.05 + TOL)
    np.testing.assert_allclose(sol.objective, along, rtol=1e-9, atol=1e-9)
    assert np.all(along >= -TOL)  # a = 0 is feasible, so the maximum is never negative


@fast
@given(seed=st.integers(0, 2**31 - 1), direction=directions)
def test_lp_certificate_holds_and_force_obeys_constraints(seed, direction):
    data = synthetic_task_data(3, direction=direction, seed=seed)
    sol = solve(MAX_FORCE, data, solver="highspy")
    assert sol.is_optimal(1e-7).all(), (sol.status, sol.primal_residual, sol.dual_residual, sol.gap)
    check_max_force(sol, data)
    # a different method agrees and is certified as well
    other = solve(MAX_FORCE, data, solver="clarabel")
    assert other.is_optimal(1e-6).all()
    np.testing.assert_allclose(other.objective, sol.objective, rtol=1e-6, atol=1e-6)
    check_max_force(other, data)


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), direction=directions, fraction=st.floats(0.05, 0.95))
def test_stress_qp_meets_its_target_within_the_cone(seed, direction, fraction):
    data = synthetic_task_data(2, direction=direction, seed=seed)
    ref = solve(MAX_FORCE, data, solver="highspy")
    target = fraction * ref.objective
    sol = solve(MIN_STRESS, data.with_targets(target_N=target), solver="clarabel")
    assert sol.is_optimal(1e-6).all(), (sol.status, sol.primal_residual, sol.dual_residual, sol.gap)
    f = sol.force_N
    along = np.einsum("nk,nk->n", f, data.direction)
    np.testing.assert_allclose(along, target, rtol=1e-6, atol=1e-9)
    for p in (data.perp1, data.perp2):
        assert np.all(np.abs(np.einsum("nk,nk->n", f, p)) <= 0.17 * target + 1e-7 * (1 + target))
    assert np.all(np.abs(sol.torque_Nm[:, 0]) <= 0.05 + 1e-7)
    stress = data.max_force_N / data.pcsa_cm2 * sol.activations
    np.testing.assert_allclose(sol.objective, (stress**2).sum(axis=1), rtol=1e-9)
    # scaling the max-force activations by the fraction is feasible, so it cannot beat the optimum
    # by more than the certified gap (relative to the objective; a zero optimum, where the direction
    # has no force, is certified to a fraction of the objective's magnitude over the box instead)
    scaled = ((data.max_force_N / data.pcsa_cm2 * fraction * ref.activations) ** 2).sum(axis=1)
    assert np.all(sol.objective <= scaled + 1e-6 * (1 + sol.objective))
