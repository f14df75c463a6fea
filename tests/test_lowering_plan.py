"""The planned lowering (one plan per compiled problem) against the reference lowering (the
numeric evaluation per call it replaced, tests/support/lowering_reference.py): every shipped
problem spec, on the 4-DOF and a 5-DOF shape, named and per-sample directions."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from support import lowering_reference
from support.lowering_check import assert_same_lowering
from thumbopt.problems.compiled import compile_problem
from thumbopt.problems.data import TaskData
from thumbopt.problems.lowering import plan_lowering
from thumbopt.problems.spec import load_spec, spec_from_mapping
from thumbopt.problems.synthetic import MUSCLES, OUTPUTS, synthetic_c_matrices

PROBLEMS = sorted((Path(__file__).resolve().parents[1] / "problems").glob("*.toml"))
SHAPES = {"4dof": OUTPUTS, "5dof": ("force_x", "force_y", "force_z", "torque_y", "torque_z")}


def _data(outputs, direction, seed: int, targets=None) -> TaskData:
    rng = np.random.default_rng(seed)
    N = 40
    C, F = synthetic_c_matrices(N, rng)
    if len(outputs) == 5:
        C = np.concatenate([C, rng.normal(0.0, 0.5, size=(N, 1, C.shape[2]))], axis=1)
    if isinstance(direction, str) and direction == "random":
        direction = rng.normal(size=(N, 3))
    return TaskData.build(
        C,
        output_names=outputs,
        muscle_names=MUSCLES,
        max_force_N=F,
        pcsa_cm2=rng.uniform(0.5, 5.0, size=(N, C.shape[2])),
        direction=direction,
        targets=targets,
    )


@pytest.mark.parametrize("path", PROBLEMS, ids=lambda p: p.stem)
@pytest.mark.parametrize("shape", sorted(SHAPES))
@pytest.mark.parametrize("direction", ["palmar", "random"])
def test_every_shipped_spec_lowers_as_the_reference(path, shape, direction):
    spec = load_spec(path)
    outputs = SHAPES[shape]
    cp = compile_problem(spec, outputs, MUSCLES)
    if cp.kind == "conic":
        pytest.skip(f"{path.name} is conic (no lowering)")
    targets = {t: 3.0 + i for i, t in enumerate(spec.target_names)}
    for seed in (1, 2):
        data = _data(outputs, direction, seed, targets)
        assert_same_lowering(cp.lowered(data), lowering_reference.lower(spec, cp.shape, data))
    assert len(cp._plans) == 1  # built once (on the probe), reused by every batch


SPECS = {
    "weighted_epigraph": {
        "sense": "minimize",
        "objective": "2.5 * max(stress) + norm1(activation) - min(muscle_force) / 100",
        "constraints": {"force": "dot(force, direction) >= 5", "torque": "abs(torque) <= 0.05"},
    },
    "target_division": {
        "sense": "maximize",
        "objective": "dot(force, direction) / 4",
        "constraints": {
            "force": "dot(force, perp1) == 0.1 * strength",
            "cap": "max(activation) <= strength * 0.025",
            "pinch": "abs(force.y - force.x / 3) <= 0.2 * dot(force, direction)",
        },
        "targets": {"strength": 20.0},
    },
    "quadratic_with_data": {
        "sense": "minimize",
        "objective": "sum_squares(stress - 1) + 0.5 * sum_squares(activation) + sum(muscle_force) / 1000",
        "constraints": {"force": "dot(force, direction) == 10", "x": "force.x <= 2 * force.z + 1"},
    },
}


@pytest.mark.parametrize("name", sorted(SPECS))
def test_specs_with_epigraphs_targets_and_quadratics_lower_as_the_reference(name):
    spec = spec_from_mapping(SPECS[name])
    cp = compile_problem(spec, OUTPUTS, MUSCLES)
    assert cp.kind != "conic"
    data = _data(OUTPUTS, "random", 3, {t: np.linspace(10.0, 30.0, 40) for t in spec.target_names})
    new = cp.lowered(data)
    assert_same_lowering(new, lowering_reference.lower(spec, cp.shape, data))
    act = np.random.default_rng(0).uniform(0, 1, size=(data.N, len(MUSCLES)))
    ref = lowering_reference.lower(spec, cp.shape, data)
    np.testing.assert_allclose(new.complete_x(act), ref.complete_x(act), rtol=1e-14, atol=0)


def test_a_plan_reads_only_the_features_it_needs_and_no_C_entries_one_by_one():
    # the seed LP: every coefficient is a weight (direction vectors) times rows of C, evaluated as
    # one batched product with C; the plan's monomials are the weights only
    spec = load_spec(PROBLEMS[0].parent / "max_force.toml")
    data = _data(OUTPUTS, "palmar", 1)
    plan = plan_lowering(spec, compile_problem(spec, OUTPUTS, MUSCLES).shape, data)
    c_ids = set(plan.features.ids["C"].ravel().tolist())
    assert not plan.used & c_ids
    assert plan.guards == ()


DIRECTIONS = ("palmar", "dorsal", "distal", "medial", "lateral")


def _slice(lw, a: int, b: int):
    """The Lowered of samples a:b of ``lw`` (its arrays sliced)."""
    from dataclasses import replace

    cut = {k: getattr(lw, k)[a:b] for k in ("q", "r", "G", "h", "A", "b", "lb", "ub")}
    return replace(lw, P=None if lw.P is None else lw.P[a:b], **cut)


@pytest.mark.parametrize("name", ["max_force_tip_torques", "max_force", "min_activation_squared", "min_stress_squared"])
def test_a_direction_major_batch_lowers_as_each_direction_alone(name, monkeypatch):
    # A study's batch: the same samples in every direction, one block after the other. The plan
    # evaluates its weights once per block (one run each) and multiplies each block's C by them;
    # every block lowers as that direction alone (through the reference) and as the per-sample
    # evaluation of the same batch.
    from thumbopt.problems import lowering

    path = next(p for p in PROBLEMS if p.stem == name)
    spec = load_spec(path)
    cp = compile_problem(spec, OUTPUTS, MUSCLES)
    targets = {t: 3.0 for t in spec.target_names}
    parts = [_data(OUTPUTS, d, 5, targets) for d in DIRECTIONS]
    batch = TaskData.concatenate(parts)
    plan = cp._plans[0]
    runs = plan.evaluator.runs(plan._rows(batch))
    assert runs is not None and runs[0].tolist() == [k * parts[0].N for k in range(len(DIRECTIONS))]
    lw = cp.lowered(batch)
    N = parts[0].N
    for k, part in enumerate(parts):
        assert_same_lowering(_slice(lw, k * N, (k + 1) * N), lowering_reference.lower(spec, cp.shape, part))
    monkeypatch.setattr(lowering, "MAX_RUN_FRACTION", 0.0)  # every sample evaluated
    assert plan.evaluator.runs(plan._rows(batch)) is None
    assert_same_lowering(lw, cp.lowered(batch))


def test_samples_of_varying_weights_are_evaluated_one_by_one():
    # Per-sample directions: no runs, each sample's own weights.
    spec = load_spec(next(p for p in PROBLEMS if p.stem == "max_force_tip_torques"))
    cp = compile_problem(spec, OUTPUTS, MUSCLES)
    data = _data(OUTPUTS, "random", 6)
    plan = cp._plans[0]
    assert plan.evaluator.runs(plan._rows(data)) is None
    assert_same_lowering(cp.lowered(data), lowering_reference.lower(spec, cp.shape, data))
