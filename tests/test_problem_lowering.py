"""Lowering to standard forms: the seed LP exactly, Python tasks equal to TOML, epigraph LPs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from thumbopt.errors import SolverError
from thumbopt.problems import (
    MaxForce,
    MaxForceFreeTorque,
    MinActivationSquared,
    MinMaxActivation,
    MinStressSquared,
    TaskData,
    compile_problem,
    direction_vectors,
    load_spec,
    spec_from_mapping,
)
from thumbopt.problems.synthetic import MUSCLES, OUTPUTS, synthetic_task_data

REPO = Path(__file__).resolve().parents[1]
PROBLEMS = REPO / "problems"


@pytest.mark.parametrize("direction", ["palmar", "dorsal", "medial", "lateral", "distal", "ulnar", "radial"])
def test_seed_lp_rows(direction):
    data = synthetic_task_data(4, direction=direction, seed=3)
    compiled = compile_problem(load_spec(PROBLEMS / "max_force.toml"), OUTPUTS, MUSCLES)
    lp = compiled.standard_lp(data)
    assert (lp.n, lp.m) == (9, 6)
    d, p1, p2 = data.direction, data.perp1, data.perp2
    F = data.C[:, :3, :]  # (N, 3, 9)
    tz = data.C[:, 3, :]
    row = lambda v: np.einsum("nk,nkm->nm", v, F)  # noqa: E731
    np.testing.assert_allclose(lp.c, row(d), atol=1e-12)
    expected = np.stack(
        [row(p1 - 0.17 * d), row(-p1 - 0.17 * d), row(p2 - 0.17 * d), row(-p2 - 0.17 * d), tz, -tz], axis=1
    )
    np.testing.assert_allclose(lp.G, expected, atol=1e-12)
    np.testing.assert_allclose(lp.h, [[0, 0, 0, 0, 0.05, 0.05]] * 4)
    np.testing.assert_array_equal(lp.lb, 0.0)
    np.testing.assert_array_equal(lp.ub, 1.0)


def test_named_directions_and_perpendiculars():
    expect = {
        "palmar": [1, 0, 0],
        "dorsal": [-1, 0, 0],
        "medial": [0, 1, 0],
        "ulnar": [0, 1, 0],
        "lateral": [0, -1, 0],
        "radial": [0, -1, 0],
        "distal": [0, 0, -1],
    }
    for name, v in expect.items():
        d, p1, p2, _ = direction_vectors(name)
        np.testing.assert_array_equal(d, v)
        M = np.stack([d, p1, p2])
        np.testing.assert_allclose(M @ M.T, np.eye(3), atol=1e-15)
        assert set(map(tuple, np.abs(np.stack([p1, p2])).astype(int))) == {
            tuple(e) for e in np.eye(3, dtype=int) if not np.allclose(e, np.abs(d))
        }
    d, p1, p2, name = direction_vectors([1.0, 1.0, 0.0])
    assert name is None
    M = np.stack([d, p1, p2])
    np.testing.assert_allclose(M @ M.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(np.cross(d, p1), p2, atol=1e-12)


def test_python_tasks_equal_toml_specs():
    pairs = [
        (MaxForce(direction="palmar", off_axis=0.17, torque_limit=0.05), "max_force"),
        (MaxForceFreeTorque(), "max_force_free_torque"),
        (MinStressSquared(target_fraction=0.5), "min_stress_squared"),
        (MinActivationSquared(), "min_activation_squared"),
        (MinMaxActivation(), "min_max_activation"),
    ]
    data = synthetic_task_data(3, seed=5, targets={"target_N": [1.0, 2.0, 3.0]})
    for task, stem in pairs:
        toml = load_spec(PROBLEMS / f"{stem}.toml")
        assert task.spec == toml, stem
        a = compile_problem(task.spec, OUTPUTS, MUSCLES)
        b = compile_problem(toml, OUTPUTS, MUSCLES)
        assert a is b  # one compiled problem for equal specs
        d = data if toml.targets else synthetic_task_data(3, seed=5)
        qa, qb = task.compile(OUTPUTS, MUSCLES).standard_qp(d), b.standard_qp(d)
        for f in ("P", "q", "G", "h", "A", "b", "lb", "ub"):  # exact: one compiled problem, same data, same machine
            np.testing.assert_array_equal(getattr(qa, f), getattr(qb, f))
    assert MaxForce(off_axis=0.2).spec != load_spec(PROBLEMS / "max_force.toml")
    assert MinStressSquared(target_N=20.0).spec != load_spec(PROBLEMS / "min_stress_squared.toml")


def test_kinds_and_sizes():
    kinds = {}
    for stem in (
        "max_force",
        "max_force_free_torque",
        "min_stress_squared",
        "min_activation_squared",
        "min_max_activation",
    ):
        c = compile_problem(load_spec(PROBLEMS / f"{stem}.toml"), OUTPUTS, MUSCLES)
        kinds[stem] = (c.kind, c.n, c.m, c.p)
    assert kinds["max_force"] == ("LP", 9, 6, 0)
    assert kinds["max_force_free_torque"] == ("LP", 9, 4, 0)
    assert kinds["min_stress_squared"] == ("QP", 9, 6, 1)
    assert kinds["min_activation_squared"] == ("QP", 9, 6, 1)
    assert kinds["min_max_activation"] == ("LP", 10, 6 + 9, 1)  # epigraph t: 9 rows a_i - t <= 0


def test_qp_is_not_an_lp_and_says_why():
    c = compile_problem(load_spec(PROBLEMS / "min_stress_squared.toml"), OUTPUTS, MUSCLES)
    data = synthetic_task_data(2, targets={"target_N": 5.0})
    with pytest.raises(SolverError, match="not an LP.*sum_squares"):
        c.standard_lp(data)
    qp = c.standard_qp(data)
    # P = 2 diag(stress_per_activation^2): sum_squares(stress)
    s = data.max_force_N / data.pcsa_cm2
    np.testing.assert_allclose(qp.P, 2 * np.einsum("nm,mk->nmk", s**2, np.eye(9)))


def test_conic_spec_is_solved_by_cvxpy_only():
    spec = spec_from_mapping(
        {"sense": "maximize", "objective": "force.x", "constraints": {"cone": "norm2(force) <= 30"}}
    )
    c = compile_problem(spec, OUTPUTS, MUSCLES)
    assert c.kind == "conic" and "second-order cone" in c.reason
    with pytest.raises(SolverError, match="no LP/QP lowering"):
        c.standard_qp(synthetic_task_data(1))


def test_epigraph_completion_matches_definition():
    spec = spec_from_mapping(
        {"sense": "minimize", "objective": "max(activation) + norm1(torque)", "constraints": {"push": "force.x >= 1"}}
    )
    c = compile_problem(spec, OUTPUTS, MUSCLES)
    assert c.kind == "LP"
    data = synthetic_task_data(3, seed=2)
    lw = c.lowered(data)
    a = np.random.default_rng(0).uniform(size=(3, 9))
    x = lw.complete_x(a)
    torque = np.einsum("nm,nm->n", data.C[:, 3, :], a)
    np.testing.assert_allclose(lw.objective_value(x), a.max(axis=1) + np.abs(torque), rtol=1e-12)
    # the completed point satisfies every epigraph row with equality somewhere
    Gx = np.einsum("nmv,nv->nm", lw.G, x) - lw.h
    assert np.all(Gx[:, 1:] <= 1e-12)


def test_task_data_validation():
    data = synthetic_task_data(2)
    with pytest.raises(ValueError, match="output_names"):
        TaskData.build(
            data.C,
            output_names=("fx", "fy", "fz", "tz"),
            muscle_names=MUSCLES,
            max_force_N=data.max_force_N,
            pcsa_cm2=data.pcsa_cm2,
            direction="palmar",
        )
    with pytest.raises(ValueError, match="max_force_N"):
        TaskData.build(
            data.C,
            output_names=OUTPUTS,
            muscle_names=MUSCLES,
            max_force_N=np.ones(8),
            pcsa_cm2=data.pcsa_cm2,
            direction="palmar",
        )
    sub = data.take(np.array([1]))
    assert sub.N == 1 and np.array_equal(sub.C[0], data.C[1])


def test_concatenated_task_data_lowers_to_the_stacked_parts():
    """One batch of several directions (as the study solves them) is the parts one after another."""
    compiled = compile_problem(load_spec(PROBLEMS / "max_force.toml"), OUTPUTS, MUSCLES)
    parts = [synthetic_task_data(3, direction=d, seed=5) for d in ("palmar", "distal", "ulnar")]
    data = TaskData.concatenate(parts)
    assert data.N == 9 and data.direction_name is None
    lp, lps = compiled.standard_lp(data), [compiled.standard_lp(p) for p in parts]  # compared exactly: per-sample
    # arithmetic on the same machine does not depend on what else is in the batch
    for field in ("c", "G", "h", "lb", "ub"):
        np.testing.assert_array_equal(getattr(lp, field), np.concatenate([getattr(p, field) for p in lps]))
    np.testing.assert_array_equal(data.perp2, np.concatenate([p.perp2 for p in parts]))
    same = TaskData.concatenate(parts[:1] * 2)
    assert same.direction_name == "palmar" and same.N == 6
    other = TaskData.build(
        parts[0].C[:, :, :8],
        output_names=OUTPUTS,
        muscle_names=MUSCLES[:8],
        max_force_N=parts[0].max_force_N[:, :8],
        pcsa_cm2=parts[0].pcsa_cm2[:, :8],
        direction="palmar",
    )
    with pytest.raises(ValueError, match="differ in output, muscle or target names"):
        TaskData.concatenate([parts[0], other])
    with pytest.raises(ValueError, match="at least one part"):
        TaskData.concatenate([])


def test_lowering_an_unknown_component_is_a_solver_error_naming_the_accepted_ones():
    # the data's shape lacks a muscle the spec names: lowering's error factory takes accepted=
    from thumbopt.problems.lowering import lower
    from thumbopt.problems.shape import ProblemShape

    spec = spec_from_mapping(
        {"sense": "maximize", "objective": "force.x", "constraints": {"one": f"activation.{MUSCLES[0]} <= 0.5"}}
    )
    shape = ProblemShape(OUTPUTS, ("other", *MUSCLES[1:]))
    with pytest.raises(SolverError, match=rf"no component '{MUSCLES[0]}' \(accepted: other, {MUSCLES[1]}, "):
        lower(spec, shape, synthetic_task_data(2))
