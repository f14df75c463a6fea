"""``thumbopt bench study`` and the phase timers behind it: the benchmark runs end to end on a small
study (speed is measured there, never asserted here)."""

from __future__ import annotations

import json
import threading
import time

from thumbopt import timing
from thumbopt.bench.study import MAIN_PHASES, TASK_PHASES, format_report, middle_run, verdicts
from thumbopt.cli import main


def test_phase_sums_what_was_timed_and_since_keeps_only_what_moved():
    before = timing.snapshot()
    with timing.phase("test-phase-a"):
        time.sleep(0.01)
    timing.add("test-phase-b", 0.25)
    got = timing.since(before)
    assert 0.01 <= got["test-phase-a"] < 5.0
    assert abs(got["test-phase-b"] - 0.25) < 1e-12
    assert set(got) <= set(timing.snapshot())
    assert "test-phase-a" not in timing.since(timing.snapshot())  # nothing moved since
    try:  # a phase that raises is still timed
        with timing.phase("test-phase-c"):
            raise ValueError("x")
    except ValueError:
        pass
    assert timing.since(before)["test-phase-c"] >= 0.0


def test_phase_sums_from_threads_add_up():
    before = timing.snapshot()

    def work():
        for _ in range(1000):
            timing.add("test-phase-threads", 0.001)

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert abs(timing.since(before)["test-phase-threads"] - 4.0) < 1e-9


def test_bench_study_reports_every_phase_and_its_verdicts(capsys):
    # one process only (--workers 1), 10 samples, no CVXPY loop: a warm-up run and one measured run
    assert (
        main(
            [
                "bench",
                "study",
                "--spec",
                "quick",
                "--samples",
                "10",
                "--workers",
                "1",
                "--cvxpy-subsample",
                "0",
                "--repeat",
                "2",
                "--json",
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["lps"] == 16 * 10 * 5 and out["best_workers"] == 1 and set(out["runs"]) == {"1"}
    r = out["runs"]["1"]
    walls = r["wall_seconds_runs"]  # both runs, the faster of the two reported (the middle of an even count)
    assert len(walls) == 2 and r["wall_seconds"] == r["wall_seconds_min"] == min(walls) == out["wall_seconds"]
    assert out["machine"]["writes_bytecode"] in (True, False)
    assert set(r["phases_seconds"]) == set(MAIN_PHASES) | set(TASK_PHASES) | {"exit"}
    assert all(v >= 0.0 for v in r["phases_seconds"].values())
    for k in ("import", "tasks", "lp_kernel", "certificate", "lowering", "moment_arms", "c_matrix"):
        assert r["phases_seconds"][k] > 0.0, k
    assert r["phases_seconds"]["tasks"] < r["wall_seconds"]
    cpu = r["phases_cpu_seconds"]
    assert set(cpu) == set(r["phases_seconds"]) - {"tasks", "exit"} and all(v >= 0.0 for v in cpu.values())
    assert cpu["lp_kernel"] > 0.0 and cpu["import"] > 0.0
    assert sum(cpu.values()) <= r["cpu_seconds"] * 1.05  # a part of the run's CPU time (clock granularity)
    assert r["lps"] == out["lps"] and r["certified"] == r["rows"] == out["lps"] and r["fallbacks"] == 0
    assert r["cpu_seconds"] > 0.0 and 10.0 < r["peak_memory_mb"] < 100_000.0
    assert "cvxpy_backend" not in out
    text = format_report(out)
    for word in (
        "wall/CPU",
        "peak memory",
        "(800 LPs) in at most",
        "lp_kernel",
        "certificate",
        "storage",
        "summaries",
        "load average",
    ):
        assert word in text
    lines = [line for line in text.splitlines() if line.lstrip().startswith("target:")]
    assert len(lines) == len(verdicts(out)) == 3 and all(line.endswith(" met") for line in lines)


def test_verdicts_follow_the_measured_numbers():
    run = {"certified": 400_000, "rows": 400_000, "peak_memory_mb": 900.0}
    out = {
        "runs": {"1": dict(run), "2": dict(run, peak_memory_mb=1000.0)},
        "best_workers": 2,
        "wall_seconds": 1.9,
        "lps": 400_000,
    }
    assert [ok for _, ok in verdicts(out)] == [True, True, True]
    out["wall_seconds"] = 2.1
    out["runs"]["2"]["certified"] = 399_999
    out["runs"]["1"]["peak_memory_mb"] = 1100.0
    assert [ok for _, ok in verdicts(out)] == [False, False, False]


def test_middle_run_is_a_run_that_happened():
    runs = [{"wall_seconds": w, "tag": i} for i, w in enumerate((3.0, 1.0, 2.0))]
    mid = middle_run(runs)
    assert mid["tag"] == 2 and mid["wall_seconds"] == 2.0  # the median run itself, with its own phases
    assert mid["wall_seconds_runs"] == [3.0, 1.0, 2.0] and mid["wall_seconds_min"] == 1.0
    assert middle_run(runs[:2])["tag"] == 1  # an even count: the faster of the two middle ones
    assert middle_run(runs[:1])["wall_seconds_runs"] == [3.0]
