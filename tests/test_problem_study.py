"""Every spec ``thumbopt solve`` accepts runs in a study through the one solve path: the QP with a
fraction-of-max target (resolved per sample on the same C) in-process and with two workers, its
reference solved once and stored as a method of its own."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from thumbopt.problems import TaskData, load_spec, solve
from thumbopt.study import load_study, run_study
from thumbopt.study.execute import cached_model
from thumbopt.study.sampling import sample_task

REPO = Path(__file__).resolve().parents[1]


def qp_study(tmp_path, samples=10):
    text = (REPO / "studies" / "quick.toml").read_text()
    text = text.replace(
        'problem = "../problems/max_force_tip_torques.toml"', f'problem = "{REPO}/problems/min_stress_squared.toml"'
    )
    text = text.replace("samples = 300", f"samples = {samples}")
    p = tmp_path / "qp.toml"
    p.write_text(text)
    return load_study(p).with_overrides(solver="clarabel")


def column(table, name):
    return table.column(name).to_numpy(zero_copy_only=False)


def test_a_qp_with_fraction_targets_runs_in_a_study(tmp_path):
    spec = qp_study(tmp_path)
    run_study(spec, tmp_path / "one", progress=False)
    run_study(spec, tmp_path / "two", workers=2, executor="process", progress=False)
    a = pq.read_table(tmp_path / "one" / "samples.parquet")
    b = pq.read_table(tmp_path / "two" / "samples.parquet")
    # the QP's rows, then its reference's (max_force_tip_torques by the batched engine), stored as a method
    assert a.num_rows == 2 * 8 * 2 * 5 * 10 and a.column_names == b.column_names
    assert list(dict.fromkeys(column(a, "method"))) == [
        "min_stress_squared/clarabel",
        "max_force_tip_torques/batched-simplex",
    ]
    for name in ("force_N", "objective", "target_N", "certified", "status", "activation_FPL", "gap"):
        x, y = column(a, name), column(b, name)
        assert np.array_equal(x, y) if x.dtype.kind != "f" else np.allclose(x, y, rtol=1e-12, equal_nan=True), name
    assert column(a, "certified").mean() > 0.99
    manifest = json.loads((tmp_path / "one" / "manifest.json").read_text())
    roles = {m["label"]: m["role"] for m in manifest["methods"]}
    assert roles == {"min_stress_squared/clarabel": "method", "max_force_tip_torques/batched-simplex": "reference"}
    # Table 3 is about the maximal force (the reference), not about a force fixed at half of it
    assert manifest["analysis"]["method"] == "max_force_tip_torques/batched-simplex"
    assert manifest["solver"]["reference_solvers"] == {"max_force_tip_torques": "batched-simplex"}

    # the study's answer for one task is thumbopt.problems.solve on that task's samples: the target
    # is half of each sample's own maximal force along its own direction
    cell, posture = spec.tasks()[0]
    samples = sample_task(spec, cell, posture, cached_model(spec.model))
    problem = load_spec(spec.problem)
    data = TaskData.build(
        samples.C,
        output_names=samples.output_names,
        muscle_names=samples.muscle_names,
        max_force_N=samples.max_force_N,
        pcsa_cm2=samples.pcsa_cm2,
        direction="palmar",
    )
    direct = solve(problem, data, solver="clarabel")
    sel = (
        (column(a, "simulation") == cell.simulation)
        & (column(a, "posture") == posture)
        & (column(a, "direction") == "palmar")
    )
    qp = sel & (column(a, "method") == "min_stress_squared/clarabel")
    ref = sel & (column(a, "method") == "max_force_tip_torques/batched-simplex")
    ok = ~samples.singular
    np.testing.assert_allclose(column(a, "objective")[qp][ok], direct.objective[ok], rtol=1e-9)
    maxima = solve(problem.targets[0][1].reference, data, solver="highspy").objective
    np.testing.assert_allclose(column(a, "force_N")[ref][ok], maxima[ok], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(column(a, "target_N")[qp][ok], 0.5 * maxima[ok], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(column(a, "force_N")[qp][ok], 0.5 * maxima[ok], rtol=1e-6, atol=1e-9)


def test_references_are_found_after_an_equal_spec_without_a_file_was_compiled(tmp_path):
    """compile_problem caches on spec equality, which ignores the file: a study's fraction targets
    must still find their reference's file when the same problem was compiled from code first."""
    from thumbopt import problems
    from thumbopt.problems.compiled import _compile
    from thumbopt.study.methods import method_plan

    _compile.cache_clear()  # (the order of this process's compilations is what matters here)
    spec = qp_study(tmp_path)
    model = cached_model(spec.model)
    samples = sample_task(spec, *spec.tasks()[0], model)
    problems.compile_problem(problems.MinStressSquared("palmar").spec, samples.output_names, samples.muscle_names)
    plan = method_plan(spec.study_methods(), samples.output_names, samples.muscle_names)
    assert sorted(m.method.role for m in plan.methods) == ["method", "reference"]
