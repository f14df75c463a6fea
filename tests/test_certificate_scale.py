"""Certificates relative to the data's scale: units do not change a verdict.

Scaling a spec's objective, its constraint rows, or C (with the torque limit, i.e. other units of
force) by 1e-15 ... 1e+9 must not change which answers are certified: certified answers give the
same force (relative 1e-6), and a wrong answer (the optimal x or y perturbed) is never certified,
at any scale.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from thumbopt.problems import TaskData, compile_problem, load_spec, solve, spec_from_mapping
from thumbopt.problems.synthetic import MUSCLES, OUTPUTS, synthetic_task_data
from thumbopt.solvers import StandardLP, StandardQP, get_backend, lp_certificate, qp_certificate

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
SCALES = (1e-15, 1e-12, 1e-9, 1e-6, 1e-3, 1.0, 1e3, 1e6, 1e9)
EPS = 1e-6
OFF = "abs(dot(force, {p})) <= off_axis * dot(force, direction)"


def max_force(scale_objective=1.0, scale_rows=1.0, torque_limit=0.05):
    s, r = repr(scale_objective), repr(scale_rows)
    return spec_from_mapping(
        {
            "name": "max_force_scaled",
            "sense": "maximize",
            "objective": f"{s} * dot(force, direction)",
            "parameters": {"off_axis": 0.17, "torque_limit_Nm": torque_limit},
            "constraints": {
                "off_axis_1": f"{r} * abs(dot(force, perp1)) <= {r} * off_axis * dot(force, direction)",
                "off_axis_2": f"{r} * abs(dot(force, perp2)) <= {r} * off_axis * dot(force, direction)",
                "axial_torque": f"{r} * abs(torque.z) <= {r} * torque_limit_Nm",
            },
        }
    )


@pytest.fixture(scope="module")
def data():
    return synthetic_task_data(12, direction="distal", seed=21)


@pytest.fixture(scope="module")
def reference(data):
    return solve(max_force(), data, solver="highspy")


def scaled_c(data, s):
    return TaskData.build(
        data.C * s,
        output_names=OUTPUTS,
        muscle_names=MUSCLES,
        max_force_N=data.max_force_N,
        pcsa_cm2=data.pcsa_cm2,
        direction="distal",
    )


@pytest.mark.parametrize("scale", SCALES)
@pytest.mark.parametrize("what", ["objective", "rows", "C"])
def test_certified_answers_give_the_same_force_at_every_scale(what, scale, data, reference):
    assert reference.is_optimal(1e-9).all()
    if what == "objective":
        spec, d, unit = max_force(scale_objective=scale), data, 1.0
    elif what == "rows":
        spec, d, unit = max_force(scale_rows=scale), data, 1.0
    else:  # other units of force: C and the torque limit scaled together
        spec, d, unit = max_force(torque_limit=0.05 * scale), scaled_c(data, scale), scale
    ref_along = reference.objective  # the force along the direction (the force vector need not be unique)
    certified_somewhere = np.zeros(data.N, dtype=bool)
    for solver in ("highspy", "batched-simplex", "clarabel", "cvxpy:CLARABEL"):
        sol = solve(spec, d, solver=solver)
        ok = sol.is_optimal(EPS)
        certified_somewhere |= ok
        along = np.einsum("nk,nk->n", sol.force_N[ok], d.direction[ok]) / unit
        err = np.abs(along - ref_along[ok]) / ref_along[ok]
        assert np.all(err <= 1e-6), (solver, what, scale, err.max())
    if 1e-6 <= scale <= 1e6:  # (beyond, solvers with absolute tolerances may not find the answer: then
        assert certified_somewhere.all(), (what, scale)  # it is not certified, which is what counts)


def _lp_and_exact(data):
    compiled = compile_problem(load_spec(PROBLEMS / "max_force.toml"), OUTPUTS, MUSCLES)
    lp = compiled.standard_lp(data)
    ans = get_backend("highspy").solve_lp(lp)
    return lp, ans.x, ans.y


def _scaled_lp(lp, x, y, what, s):
    """The LP in other units and the same answer expressed in them."""
    if what == "objective":
        return StandardLP(s * lp.c, lp.G, lp.h, lp.lb, lp.ub), x, s * y
    if what == "rows":
        return StandardLP(lp.c, s * lp.G, s * lp.h, lp.lb, lp.ub), x, y / s
    return StandardLP(s * lp.c, s * lp.G, s * lp.h, lp.lb, lp.ub), x, y  # C (and the torque limit) scaled


def _perturbations(lp, x, y):
    """Wrong answers: feasible but 0.1 % short, one activation moved, multipliers 0.1 % off."""
    x_short = 0.999 * x
    x_moved = x.copy()
    j = np.argmax(np.abs(lp.c), axis=1)
    x_moved[np.arange(lp.N), j] = (
        np.clip(x_moved[np.arange(lp.N), j] + 0.01, 0.0, 1.0) - (x_moved[np.arange(lp.N), j] >= 0.995) * 0.02
    )
    return {
        "x short": (x_short, y),
        "x moved": (x_moved, y),
        "y up": (x, 1.001 * y),
        "y halved": (x, 0.5 * y),
        "y on an inactive row": (x, y + 1e-3 * np.abs(y).max(axis=1, keepdims=True) * (y == 0)),
    }


@pytest.mark.parametrize("what", ["objective", "rows", "C"])
def test_lp_certificate_is_scale_invariant_and_refuses_wrong_answers(what, data):
    lp, x, y = _lp_and_exact(data)
    base = np.stack(lp_certificate(lp, x, y))
    assert base.max() <= 1e-9
    wrong = {k: np.stack(lp_certificate(lp, *xy)) for k, xy in _perturbations(lp, x, y).items()}
    for name, cert in wrong.items():
        refused = cert.max(axis=0) > EPS
        assert refused[np.abs(y).sum(axis=1) > 0].all() if name.startswith("y") else refused.all(), name
    for s in SCALES:
        lps, xs, ys = _scaled_lp(lp, x, y, what, s)
        cert = np.stack(lp_certificate(lps, xs, ys))
        assert cert.max() <= 1e-9, (what, s)
        for name, (xw, yw) in _perturbations(lp, x, y).items():
            _, xws, yws = _scaled_lp(lp, xw, yw, what, s)
            got = np.stack(lp_certificate(lps, xws, yws))
            np.testing.assert_allclose(got, wrong[name], rtol=1e-6, atol=1e-12, err_msg=f"{what} {s} {name}")


def _scaled_answer(what: str, s: float, x, y, nu):
    """The answer (x, y, nu) of a QP whose objective (``what == "objective"``) or rows are scaled by s."""
    return (x, s * y, s * nu) if what == "objective" else (x, y / s, nu / s)


@pytest.mark.parametrize("what", ["objective", "rows"])
def test_qp_certificate_is_scale_invariant_and_refuses_wrong_answers(what, data):
    compiled = compile_problem(load_spec(PROBLEMS / "min_stress_squared.toml"), OUTPUTS, MUSCLES)
    d = data.with_targets(target_N=0.5 * solve(max_force(), data, solver="highspy").objective)
    qp = compiled.standard_qp(d)
    ans = get_backend("clarabel").solve_qp(qp)
    x, y, nu = ans.x, ans.y, ans.nu
    base = np.stack(qp_certificate(qp, x, y, nu))
    assert base.max() <= 1e-7
    wrong = {
        "x short": (0.999 * x, y, nu),
        "y up": (x, 1.01 * y + 1e-3 * np.abs(nu).max(), nu),
        "nu off": (x, y, 1.001 * nu),
    }
    for name, args in wrong.items():
        assert (np.stack(qp_certificate(qp, *args)).max(axis=0) > EPS).all(), name
    for s in SCALES:
        if what == "objective":
            qps = StandardQP(s * qp.P, s * qp.q, qp.G, qp.h, qp.A, qp.b, qp.lb, qp.ub)
        else:
            qps = StandardQP(qp.P, qp.q, s * qp.G, s * qp.h, s * qp.A, s * qp.b, qp.lb, qp.ub)
        np.testing.assert_allclose(
            np.stack(qp_certificate(qps, *_scaled_answer(what, s, x, y, nu))), base, rtol=1e-6, atol=1e-12
        )
        for name, args in wrong.items():
            got = np.stack(qp_certificate(qps, *_scaled_answer(what, s, *args)))
            np.testing.assert_allclose(got, np.stack(qp_certificate(qp, *args)), rtol=1e-6, atol=1e-12)
            assert (got.max(axis=0) > EPS).all(), (what, s, name)
