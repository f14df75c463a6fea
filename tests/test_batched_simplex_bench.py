"""``thumbopt bench lp``: runs end to end on a small N (speed is measured there, never asserted here)."""

from __future__ import annotations

import json

import numpy as np

from thumbopt.bench.lp import (
    DIRECTIONS,
    TARGETS,
    max_force_lp,
    perpendiculars,
    run_benchmark,
    seed_lp_batch,
    synthetic_c_matrices,
    target_verdicts,
)
from thumbopt.cli import main

KEYS = {"engine_lps_per_s", "highspy_lps_per_s", "cvxpy_lps_per_s", "max_rel_diff_vs_highs", "fallbacks", "n"}
#: Beyond the benchmark's target keys: the rate of the CVXPY Parameter loop (the target keys' cvxpy rate is
#: the loop with a new Problem per LP), and those of the compiled kernel: all cores, cold compile.
EXTRA_KEYS = {"cvxpy_param_lps_per_s", "engine_lps_per_s_all_cores", "jit_compile_seconds"}


def test_json_has_the_target_keys_and_the_parameter_loop(capsys):
    # --no-jit: the cold compile (a fresh interpreter, tens of seconds) is measured in the bench only
    assert main(["bench", "lp", "--n", "150", "--cvxpy-n", "3", "--repeat", "1", "--json", "--no-jit"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == KEYS | EXTRA_KEYS
    assert out["n"] == 150 and out["fallbacks"] == 0
    assert out["max_rel_diff_vs_highs"] <= 1e-9
    assert out["jit_compile_seconds"] is None  # not measured
    assert all(
        out[k] > 0
        for k in (
            "engine_lps_per_s",
            "engine_lps_per_s_all_cores",
            "highspy_lps_per_s",
            "cvxpy_lps_per_s",
            "cvxpy_param_lps_per_s",
        )
    )


def test_table_report_says_what_was_measured(capsys):
    assert main(["bench", "lp", "--n", "120", "--cvxpy-n", "2", "--highs-n", "50", "--repeat", "2", "--no-jit"]) == 0
    text = capsys.readouterr().out
    for word in (
        "LPs/s",
        "us/LP",
        "extrapolated",
        "fallbacks to highspy: 0",
        "largest relative objective difference",
        "load average",
        "CPUs",
        "new Problem per LP",
        "Parameter loop",
        "all cores",
        "identical to one core: yes",
        "cold compile not measured",
        "the engine's targets",
    ):
        assert word in text
    verdicts = [line for line in text.splitlines() if line.rstrip().endswith(" met")]  # "met" or "NOT met"
    assert len(verdicts) == len(TARGETS) == 5  # one per target


def test_target_verdicts_follow_the_measured_ratios():
    r = {
        "engine_lps_per_s": 1_200_000.0,
        "highspy_lps_per_s": 10_000.0,
        "cvxpy_lps_per_s": 3_000.0,
        "max_rel_diff_vs_highs": 2e-12,
        "fallbacks": 0,
    }
    got = target_verdicts(r)
    assert [v for _, v, _ in got] == [1_200_000.0, 120.0, 400.0, 2e-12, 0.0]
    assert [ok for _, _, ok in got] == [True, False, True, True, True]
    r.update(engine_lps_per_s=999_999.0, max_rel_diff_vs_highs=2e-9, fallbacks=1)
    assert [ok for _, _, ok in target_verdicts(r)] == [False, False, True, False, False]
    r["max_rel_diff_vs_highs"] = float("nan")  # no LP to compare: not met
    assert not target_verdicts(r)[3][2]


def test_jit_probe_measures_a_cold_compile_in_a_fresh_interpreter(monkeypatch):
    import thumbopt.bench.lp as bench

    dirs = []

    def probe(cache_dir):
        dirs.append(cache_dir)
        return {"first": 30.0, "second": 0.01} if len(dirs) == 1 else {"first": 0.5, "second": 0.01}

    monkeypatch.setattr(bench, "_jit_probe", probe)
    got = bench.measure_jit()
    assert dirs[0] == dirs[1]  # the second interpreter finds the cache the first one wrote
    assert got == {"jit_compile_seconds": 30.0 - 0.01, "jit_cache_load_seconds": 0.5 - 0.01}


def test_run_benchmark_details():
    r = run_benchmark(80, cvxpy_n=2, highs_n=80, repeat=1, jit=False)
    d = r["_details"]
    assert d["status_mismatches_vs_highs"] == 0 and d["engine_certified"] == 80
    assert d["cvxpy_max_rel_diff"] < 1e-5  # CVXPY's default (interior point) solver is not exact


def test_seed_lp_construction():
    rng = np.random.default_rng(0)
    C = synthetic_c_matrices(5, rng)
    assert C.shape == (5, 4, 9) and np.isfinite(C).all()
    for name, d in DIRECTIONS.items():
        p1, p2 = perpendiculars(np.array(d))
        M = np.stack([d, p1, p2])
        np.testing.assert_allclose(M @ M.T, np.eye(3), atol=1e-15, err_msg=name)
        lp = max_force_lp(C, np.array(d))
        F, tz = C[:, :3], C[:, 3]
        np.testing.assert_allclose(lp.c, np.einsum("c,kcj->kj", d, F))
        np.testing.assert_allclose(lp.G[:, 0], np.einsum("c,kcj->kj", p1 - 0.17 * np.array(d), F))
        np.testing.assert_allclose(lp.G[:, 4], tz)
        np.testing.assert_allclose(lp.G[:, 5], -tz)
        np.testing.assert_array_equal(lp.h, [[0, 0, 0, 0, 0.05, 0.05]] * 5)
    lp = seed_lp_batch(10, seed=1)
    assert (lp.n, lp.m, lp.N) == (9, 6, 10)


def test_model_source_builds_seed_lps():
    lp = seed_lp_batch(4, seed=0, source="model")
    assert (lp.n, lp.m) == (9, 6)
