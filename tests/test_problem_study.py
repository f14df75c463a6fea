"""Every spec ``thumbopt solve`` accepts runs in a study through the one solve path: the QP with a
fraction-of-max target (resolved per sample on the same C) in-process and with two workers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from thumbopt.problems import TaskData, load_spec, solve
from thumbopt.study import load_study, run_study
from thumbopt.study.execute import _model
from thumbopt.study.sampling import sample_task

REPO = Path(__file__).resolve().parents[1]


def qp_study(tmp_path, samples=10):
    text = (REPO / "studies" / "quick.toml").read_text()
    text = text.replace('problem = "../problems/max_force_tip_torques.toml"',
                        f'problem = "{REPO}/problems/min_stress_squared.toml"')
    text = text.replace("samples = 300", f"samples = {samples}")
    p = tmp_path / "qp.toml"
    p.write_text(text)
    return load_study(p).with_overrides(solver="clarabel")


def test_a_qp_with_fraction_targets_runs_in_a_study(tmp_path):
    spec = qp_study(tmp_path)
    run_study(spec, tmp_path / "one", progress=False)
    run_study(spec, tmp_path / "two", workers=2, executor="process", progress=False)
    a = pq.read_table(tmp_path / "one" / "samples.parquet")
    b = pq.read_table(tmp_path / "two" / "samples.parquet")
    assert a.num_rows == 8 * 2 * 5 * 10 and a.column_names == b.column_names
    for name in ("force_N", "certified", "status", "activation_FPL", "gap"):
        x, y = a.column(name).to_numpy(zero_copy_only=False), b.column(name).to_numpy(zero_copy_only=False)
        assert np.array_equal(x, y) if x.dtype.kind != "f" else np.allclose(x, y, rtol=1e-12, equal_nan=True), name
    certified = a.column("certified").to_numpy(zero_copy_only=False)
    assert certified.mean() > 0.99

    # the study's answer for one task is thumbopt.problems.solve on that task's samples: the target
    # is half of each sample's own maximal force along its own direction
    cell, posture = spec.tasks()[0]
    samples = sample_task(spec, cell, posture, _model(spec.model))
    problem = load_spec(spec.problem)
    data = TaskData.build(samples.C, output_names=samples.output_names, muscle_names=samples.muscle_names,
                          max_force_N=samples.max_force_N, pcsa_cm2=samples.pcsa_cm2, direction="palmar")
    direct = solve(problem, data, solver="clarabel")
    rows = [i for i, (s, p, d) in enumerate(zip(a.column("simulation").to_pylist(), a.column("posture").to_pylist(),
                                                 a.column("direction").to_pylist()))
            if s == cell.simulation and p == posture and d == "palmar"]
    ok = ~samples.singular
    np.testing.assert_allclose(a.column("force_N").to_numpy()[rows][ok], direct.objective[ok], rtol=1e-9)
    maxima = solve(problem.targets[0][1].reference, data, solver="highspy").objective
    along = np.einsum("nk,nk->n", direct.force_N, data.direction)
    np.testing.assert_allclose(along[ok], 0.5 * maxima[ok], rtol=1e-6)
