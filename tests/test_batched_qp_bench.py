"""``thumbopt bench qp``: runs end to end on a small N (speed is measured there, never asserted here)."""

from __future__ import annotations

import json

import numpy as np

from thumbopt.bench.qp import JSON_KEYS, model_qp_batch, run_benchmark
from thumbopt.cli import main


def test_json_has_the_headline_keys(capsys):
    assert main(["bench", "qp", "--n", "60", "--clarabel-n", "20", "--cvxpy-n", "2", "--repeat", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == set(JSON_KEYS)
    assert out["n"] == 60 and out["fallbacks"] == 0 and out["certified_share"] == 1.0
    assert out["max_rel_diff_vs_clarabel"] <= 1e-6
    assert 1.0 <= out["mean_iterations"] <= out["max_iterations"]
    assert all(
        out[k] > 0 for k in ("engine_qps_per_s", "clarabel_qps_per_s", "cvxpy_qps_per_s", "cvxpy_param_qps_per_s")
    )


def test_table_report_says_what_was_measured(capsys):
    assert (
        main(
            [
                "bench",
                "qp",
                "--n",
                "40",
                "--clarabel-n",
                "10",
                "--cvxpy-n",
                "2",
                "--repeat",
                "2",
                "--problem",
                "min_activation_squared",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    for word in (
        "QPs/s",
        "us/QP",
        "extrapolated",
        "fallbacks to Clarabel: 0",
        "largest relative objective difference",
        "min_activation_squared",
        "load average",
        "new Problem per QP",
        "Parameter (DPP) loop",
        "CLARABEL",
    ):
        assert word in text


def test_details_and_the_cvxpy_loops_agree():
    r = run_benchmark(50, clarabel_n=50, cvxpy_n=3, repeat=1)
    d = r["_details"]
    assert d["engine_status_counts"] == {"optimal": 50} and d["compared"] == 50
    assert d["cvxpy_max_rel_diff"] < 1e-5 and d["cvxpy_solver"] == d["cvxpy_param_solver"] == "CLARABEL"


def test_model_batch_and_infeasible_fraction(repo_dir):
    qp, compiled, data = model_qp_batch(25, seed=2, fraction=1.1)
    assert compiled.spec.name == "min_stress_squared" and qp.N == data.N == 25
    assert (qp.n, qp.m, qp.p) == (9, 6, 1)
    np.testing.assert_allclose(qp.b[:, 0], data.targets["target_N"])
    assert [data.direction_name] == [None] and np.unique(data.direction, axis=0).shape[0] == 5


def test_bad_problem_exits_2(capsys):
    assert main(["bench", "qp", "--n", "5", "--problem", "max_force"]) == 2
    assert "not a QP" in capsys.readouterr().err
    assert main(["bench", "qp", "--n", "5", "--problem", "no_such_spec"]) == 2
    assert "no such problem spec" in capsys.readouterr().err
