"""``thumbopt bench study``: the full study spec as ``thumbopt study run`` runs it, in a fresh process,
phase by phase, in one process and on all cores; beside it the CVXPY loop's cost of the same LPs.

Each run is a child interpreter that runs the CLI command (``thumbopt study run SPEC -o TMP
--no-report``), so its time includes everything a user waits for: the interpreter's start and
imports, the checks and the preflight (the compiled kernels loaded from numba's cache), the tasks,
storage and the summaries. A tiny run of the same spec comes first, so that the kernels' cache
is warm (it compiles them after an install; its time is reported apart). Phases:

- measured in the study's process: ``import`` (process start to the study's start), ``preflight``
  (one sample of each cell through the tasks' code: the model, the problem, the kernels' cache
  loads), ``storage`` (task tables and files, samples.parquet), ``summaries`` (summary.csv,
  table3.csv, methods_summary.csv, manifest.json), ``tasks`` (the wall time of all tasks);
- summed over the tasks (in the worker processes when there are several): ``sampling`` (draws and
  parameters), ``moment_arms`` (the muscle paths), ``c_matrix`` (Jacobians and C), ``lowering``,
  ``lp_kernel``, ``certificate``, ``assembly`` (the SolutionBatch), ``task_files`` (the task's
  table built and its files written: by the worker with several, inside ``storage`` in one process).

Each worker count is run ``--repeat`` times (default 3), the counts alternating; the run of the
median wall time is reported with its phases (``wall_seconds_runs`` has every run's, in order), and
the best worker count is the one whose median run is fastest: on a shared machine one run says
little.

Each phase has its wall time and its CPU time (``phases_seconds``, ``phases_cpu_seconds``; the CPU
time of the thread that ran it, without the helper threads it starts: the moment arms' thread pool
is not counted, so their CPU time is a lower bound; ``import``'s is the process's up to the
study's start; ``tasks`` and ``exit`` have wall time only). On a shared machine the wall time includes waiting for a core.
Peak memory is the largest resident set of the child and of its workers (``resource.getrusage``);
a run's CPU time is the children's user plus system time. The CVXPY loop solves a subsample of the same LPs
(the first ``--cvxpy-subsample`` samples of one task per kinematics, every direction) and is
extrapolated to the study's LP count, saying so.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from thumbopt.bench.fresh import quiet_cli, run_fresh
from thumbopt.commands._args import MAX_WORKERS, integer
from thumbopt.machine import machine_info

#: The study's speed target: the full wohlman2013 study (400,000 certified LPs) in at most 2 s wall
#: (best of one process and all cores, warm kernel cache) on the 2-core development machine.
TARGET_S = 2.0
#: Peak resident memory of the run at most this (MiB).
MEMORY_TARGET_MB = 1024
#: Phases summed over the tasks (their records), in the order of a task.
TASK_PHASES = ("sampling", "moment_arms", "c_matrix", "lowering", "lp_kernel", "certificate", "assembly", "task_files")
#: Phases of the study's own process.
MAIN_PHASES = ("import", "preflight", "tasks", "storage", "summaries")


def register(sub) -> None:
    p = sub.add_parser("study", help="a full study phase by phase, one process and all cores, vs the CVXPY loop")
    p.add_argument(
        "--spec", default="wohlman2013", help="study spec: a .toml path or a shipped name (default wohlman2013)"
    )
    p.add_argument("--solver", default="batched-simplex")
    p.add_argument(
        "--samples",
        type=integer(10, 1_000_000),
        default=None,
        help="samples per cell and posture (default: the spec's)",
    )
    p.add_argument(
        "--workers",
        type=integer(1, MAX_WORKERS),
        default=None,
        help="worker processes of the all-cores run (default: the machine's cores); a one-process run is always measured",
    )
    p.add_argument(
        "--cvxpy-subsample",
        type=integer(0, 10_000, why="about 5 ms per LP"),
        default=40,
        help="samples per direction for the CVXPY loop, 0..10000 (default 40; 0: no CVXPY loop)",
    )
    p.add_argument(
        "--repeat",
        type=integer(1, 20),
        default=3,
        help="runs of each worker count, alternating, 1..20 (default 3; each count's middle run is reported)",
    )
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


# ---------------------------------------------------------------------------------------------- child
def _child(argv: list[str]) -> int:
    """In the child interpreter: ``thumbopt study run SPEC -o OUT --no-report --quiet --workers W
    --solver S`` with the study's start and end times and its phase sums written to ``RESULT``."""
    spec, out, workers, solver, samples, result = argv
    import thumbopt.study as study_pkg
    from thumbopt import cli, timing

    real = study_pkg.run_study
    marks: dict[str, float] = {}

    def timed_run_study(*a, **k):
        marks["start"], marks["start_cpu"] = time.time(), time.process_time()
        try:
            return real(*a, **k)
        finally:
            marks["end"] = time.time()

    study_pkg.run_study = timed_run_study
    argv = [
        "study",
        "run",
        spec,
        "-o",
        out,
        "--no-report",
        "--quiet",
        "--workers",
        workers,
        "--solver",
        solver,
        "--samples",
        samples,
    ]
    code = quiet_cli(argv)
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    Path(result).write_text(
        json.dumps(
            {
                "code": code,
                **marks,
                "phases": timing.snapshot(),
                "phases_cpu": timing.snapshot(cpu=True),
                "peak_rss_kb": max(own, kids),
            }
        )
    )
    cli.prepare_exit()  # as the thumbopt program does
    return 0


def _run_child(spec: str, out: Path, workers: int, solver: str, samples: int) -> dict:
    """One study run in a fresh interpreter: wall and CPU time, phases, peak memory."""
    run = run_fresh(
        "thumbopt.bench.study",
        [spec, str(out), str(workers), solver, str(samples)],
        out.parent / f"{out.name}.json",
        "the study run",
    )
    r, t0, t1 = run.result, run.started, run.ended
    manifest = json.loads((out / "manifest.json").read_text())
    per_task = manifest["timings_s"]["per_task"]
    task = {k: 0.0 for k in TASK_PHASES}
    task_cpu = {k: 0.0 for k in TASK_PHASES}
    for v in per_task.values():
        for sums, ph in ((task, v["phases"]), (task_cpu, v["phases_cpu"])):
            for k in TASK_PHASES[1:]:
                sums[k] += ph.get(k, 0.0)
            sums["sampling"] += ph.get("sampling_and_C", 0.0) - ph.get("moment_arms", 0.0) - ph.get("c_matrix", 0.0)
    main, main_cpu = r["phases"], r["phases_cpu"]
    phases = {
        "import": r["start"] - t0,
        "preflight": main.get("preflight", 0.0),
        "tasks": manifest["timings_s"]["this_run_wall"],
        "storage": main.get("storage", 0.0),
        "summaries": main.get("summaries", 0.0),
        **task,
        "exit": t1 - r["end"],
    }
    # CPU: the study process's own (import: the interpreter's start up to the study's) and the tasks' threads
    phases_cpu = {
        "import": r["start_cpu"],
        **{k: main_cpu.get(k, 0.0) for k in ("preflight", "storage", "summaries")},
        **task_cpu,
    }
    import pyarrow.parquet as pq

    table = pq.read_table(out / "samples.parquet", columns=["certified"])
    return {
        "workers": workers,
        "wall_seconds": run.wall_seconds,
        "cpu_seconds": run.cpu_seconds,
        "peak_memory_mb": r["peak_rss_kb"] / 1024.0,
        "phases_seconds": phases,
        "phases_cpu_seconds": phases_cpu,
        "lps": int(sum(v.get("lps", 0) for v in per_task.values())),
        "certified": int(table.column("certified").to_numpy().sum()),
        "rows": table.num_rows,
        "fallbacks": manifest["solver"]["fallbacks"],
    }


def middle_run(runs: list[dict]) -> dict:
    """The run of the median wall time (for an even count the faster of the two middle ones: a run
    that happened, with its own phases), with every run's wall time in ``wall_seconds_runs`` (in the
    order they ran) and the fastest in ``wall_seconds_min``."""
    ordered = sorted(runs, key=lambda r: r["wall_seconds"])
    walls = [r["wall_seconds"] for r in runs]
    return dict(ordered[(len(ordered) - 1) // 2], wall_seconds_runs=walls, wall_seconds_min=min(walls))


# ---------------------------------------------------------------------------------------------- CVXPY
def _cvxpy_loop(spec, k: int) -> tuple[str, float, int]:
    """The CVXPY Parameter loop on the first ``k`` samples of one task per kinematics, every direction:
    (backend, seconds per LP, LPs measured)."""
    from thumbopt.model import load_model
    from thumbopt.problems import TaskData, solve
    from thumbopt.solvers import available_backends, get_backend
    from thumbopt.study.execute import cached_problem
    from thumbopt.study.sampling import sample_task

    model = load_model(None if spec.model == "default" else spec.model)
    backend = get_backend("cvxpy:HIGHS" if "cvxpy:HIGHS" in available_backends() else "cvxpy:CLARABEL")
    solved, seconds = 0, 0.0
    seen = set()
    for cell, posture in spec.tasks():
        if cell.kinematics in seen:
            continue
        seen.add(cell.kinematics)
        s = sample_task(spec.with_overrides(samples=max(k, 10)), cell, posture, model)
        problem = cached_problem(spec.problem, s.output_names, s.muscle_names)
        for d in spec.directions:
            data = TaskData.build(
                s.C[:k],
                output_names=s.output_names,
                muscle_names=s.muscle_names,
                max_force_N=s.max_force_N[:k],
                pcsa_cm2=s.pcsa_cm2[:k],
                direction=d,
            )
            t = time.perf_counter()
            solve(problem, data, solver=backend.name)
            seconds += time.perf_counter() - t
            solved += k
    return backend.name, seconds / max(solved, 1), solved


# ---------------------------------------------------------------------------------------------- report
def verdicts(out: dict) -> list[tuple[str, bool]]:
    """(what, met) for each target of the benchmark."""
    best = out["runs"][str(out["best_workers"])]
    return [
        (
            f"the study ({out['lps']:,} LPs) in at most {TARGET_S:.1f} s wall (best of one process and all cores): "
            f"{out['wall_seconds']:.2f} s with {out['best_workers']} worker(s)",
            out["wall_seconds"] <= TARGET_S,
        ),
        (f"every LP certified: {best['certified']:,} of {best['rows']:,}", best["certified"] == best["rows"]),
        (
            f"peak memory at most {MEMORY_TARGET_MB} MiB: {max(r['peak_memory_mb'] for r in out['runs'].values()):.0f} MiB",
            all(r["peak_memory_mb"] <= MEMORY_TARGET_MB for r in out["runs"].values()),
        ),
    ]


def format_report(out: dict) -> str:
    lines = [
        f"study {out['spec_name']}: {out['tasks']} tasks, {out['lps']:,} LPs (sampling, C matrices, LPs with "
        f"certificates, storage, summaries), solver {out['solver']}, in a fresh process each run",
        f"  kernel cache warmed by a {out['warmup_samples']}-sample run first: {out['warmup_seconds']:.2f} s",
    ]

    def both(r: dict, names) -> str:
        ph, cpu = r["phases_seconds"], r["phases_cpu_seconds"]
        return ", ".join(f"{k} {ph[k]:.2f}" + (f"/{cpu[k]:.2f}" if k in cpu else "") + " s" for k in names)

    for w, r in out["runs"].items():
        ph = r["phases_seconds"]
        where = "in this process" if int(w) == 1 else f"summed over the {w} workers"
        walls = r.get("wall_seconds_runs") or [r["wall_seconds"]]
        lines.append(
            f"  {w} worker{'s' if int(w) > 1 else ' '}  wall {r['wall_seconds']:6.2f} s"
            + (
                f" (middle of {len(walls)} runs: " + ", ".join(f"{v:.2f}" for v in walls) + ")"
                if len(walls) > 1
                else ""
            )
            + f"   CPU {r['cpu_seconds']:6.2f} s"
            f"   peak memory {r['peak_memory_mb']:5.0f} MiB   certified {r['certified']:,}/{r['rows']:,}"
            f"   fallbacks {r['fallbacks']}"
        )
        lines.append("      study process (wall/CPU): " + both(r, MAIN_PHASES) + f", exit {ph['exit']:.2f} s")
        lines.append(
            f"      tasks ({where}, wall/CPU): "
            + both(r, TASK_PHASES)
            + f"  ({r['lps'] / max(ph['lp_kernel'] + ph['certificate'], 1e-9):,.0f} certified LPs/s)"
        )
    for what, met in verdicts(out):
        lines.append(f"  target: {what}: {'met' if met else 'NOT met'}")
    if out.get("cvxpy_backend"):
        lines.append(
            f"  CVXPY loop ({out['cvxpy_backend']}): {out['cvxpy_seconds_per_lp'] * 1e3:.2f} ms per LP measured on "
            f"{out['cvxpy_lps_measured']} LPs; the study's LPs would take about "
            f"{out['cvxpy_study_seconds_extrapolated']:,.0f} s (extrapolated) -> "
            f"{out['ratio_cvxpy_to_engine']:.0f}x the best run"
        )
    m = out["machine"]
    lines.append(
        f"  machine: {m['cpu']}, {m['cores']} cores, load average {m['loadavg_1_5_15']} (1/5/15 min); "
        "times are wall time of a shared machine unless marked CPU"
    )
    if m.get("writes_bytecode") is False:
        lines.append(
            "  PYTHONDONTWRITEBYTECODE is set: every run compiles the modules that have no .pyc file yet "
            "(part of import)"
        )
    return "\n".join(lines)


def run(args) -> int:
    from thumbopt.specs import resolve_spec
    from thumbopt.study import load_study

    spec_path = resolve_spec(args.spec, "study", key="--spec")
    spec = load_study(spec_path).with_overrides(solver=args.solver, samples=args.samples)
    n_lps = len(spec.tasks()) * spec.samples * len(spec.directions)
    counts = sorted({1, args.workers or (os.cpu_count() or 1)})
    with tempfile.TemporaryDirectory(prefix="thumbopt-bench-study-") as tmp:
        warm = 10
        t = time.perf_counter()
        subprocess.run(
            [
                sys.executable,
                "-m",
                "thumbopt",
                "study",
                "run",
                str(spec_path),
                "-o",
                str(Path(tmp) / "warm"),
                "--no-report",
                "--quiet",
                "--samples",
                str(warm),
                "--solver",
                args.solver,
            ],
            check=True,
            capture_output=True,
            text=True,
        )
        warm_s = time.perf_counter() - t
        every: dict[str, list[dict]] = {str(w): [] for w in counts}
        for i in range(args.repeat):  # (alternating: a slow minute of a shared machine hits each count alike)
            for w in counts:
                every[str(w)].append(
                    _run_child(str(spec_path), Path(tmp) / f"out{w}_{i}", w, args.solver, spec.samples)
                )
        runs = {w: middle_run(rs) for w, rs in every.items()}
    best_w = min(runs, key=lambda w: runs[w]["wall_seconds"])
    out = {
        "spec": str(spec_path),
        "spec_name": spec.name,
        "tasks": len(spec.tasks()),
        "lps": n_lps,
        "solver": spec.solver,
        "warmup_samples": warm,
        "warmup_seconds": warm_s,
        "runs": runs,
        "best_workers": int(best_w),
        "wall_seconds": runs[best_w]["wall_seconds"],
        "target_seconds": TARGET_S,
        "memory_target_mb": MEMORY_TARGET_MB,
        "machine": machine_info(),
    }
    out["meets_target"] = all(met for _, met in verdicts(out))
    if args.cvxpy_subsample:
        name, per_lp, solved = _cvxpy_loop(spec, args.cvxpy_subsample)
        out.update(
            {
                "cvxpy_backend": name,
                "cvxpy_seconds_per_lp": per_lp,
                "cvxpy_lps_measured": solved,
                "cvxpy_study_seconds_extrapolated": per_lp * n_lps,
                "ratio_cvxpy_to_engine": per_lp * n_lps / out["wall_seconds"],
            }
        )
    print(json.dumps(out, indent=2) if args.json else format_report(out))
    return 0


if __name__ == "__main__":
    sys.exit(_child(sys.argv[1:]))
