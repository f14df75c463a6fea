"""``thumbopt bench study``: the full study spec with the batched LP engine, wall time, and the
same study's cost with the CVXPY Parameter loop measured on a subsample in the same run.

The study is run into a temporary directory (sampling, C matrices, 400,000 LPs for
``studies/wohlman2013.toml``, storage, summaries). The CVXPY loop solves a subsample of the
same LPs (first ``--cvxpy-subsample`` samples of one task per kinematics, every direction) and
is extrapolated to the study's LP count, saying so.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

from thumbopt.commands._args import MAX_WORKERS, integer
from thumbopt.machine import machine_info

#: The study's speed target: the full wohlman2013 study (400,000 certified LPs) in at most 10 s wall
#: with the batched LP engine on the 2-core development machine (docs/benchmarks.md).
TARGET_S = 10.0


def register(sub) -> None:
    p = sub.add_parser("study", help="a full study with the batched LP engine vs the CVXPY loop")
    p.add_argument("--spec", default="wohlman2013", help="study spec: a .toml path or a shipped name (default wohlman2013)")
    p.add_argument("--solver", default="batched-simplex")
    p.add_argument("--workers", type=integer(1, MAX_WORKERS), default=None,
                   help="worker processes for the second run (default: the machine's cores); a one-process run is always measured")
    p.add_argument("--cvxpy-subsample", type=integer(1, 10_000, why="about 5 ms per LP"), default=40,
                   help="samples per direction for the CVXPY loop, 1..10000 (default 40)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    from thumbopt.model import load_model
    from thumbopt.problems import TaskData, solve
    from thumbopt.solvers import available_backends, get_backend
    from thumbopt.specs import resolve_spec
    from thumbopt.study import load_study, run_study
    from thumbopt.study.execute import _problem
    from thumbopt.study.sampling import sample_task

    spec_path = resolve_spec(args.spec, "study", key="--spec")
    spec = load_study(spec_path).with_overrides(solver=args.solver)
    n_lps = len(spec.tasks()) * spec.samples * len(spec.directions)
    import os

    counts = sorted({1, args.workers or (os.cpu_count() or 1)})
    runs = {}
    for w in counts:
        with tempfile.TemporaryDirectory(prefix="thumbopt-bench-study-") as tmp:
            t = time.perf_counter()
            run_study(spec, Path(tmp) / "out", workers=w, executor="process" if w > 1 else "inprocess", progress=False)
            wall = time.perf_counter() - t
            manifest = json.loads((Path(tmp) / "out" / "manifest.json").read_text())
        per_task = manifest["timings_s"]["per_task"]
        runs[w] = {"wall_seconds": wall, "fallbacks": manifest["solver"]["fallbacks"],
                   "sampling_and_C_seconds": sum(v["sampling_and_C"] for v in per_task.values()),
                   "lp_seconds": sum(v["solving"] for v in per_task.values())}
    best_w = min(runs, key=lambda w: runs[w]["wall_seconds"])
    wall = runs[best_w]["wall_seconds"]
    fallbacks = runs[best_w]["fallbacks"]
    t_c = runs[1]["sampling_and_C_seconds"]
    t_lp = runs[1]["lp_seconds"]

    # the CVXPY Parameter loop on a subsample of the same LPs
    model = load_model(None if spec.model == "default" else spec.model)
    backend = get_backend("cvxpy:HIGHS" if "cvxpy:HIGHS" in available_backends() else "cvxpy:CLARABEL")
    k = args.cvxpy_subsample
    solved, seconds = 0, 0.0
    seen = set()
    for cell, posture in spec.tasks():
        if cell.kinematics in seen:
            continue
        seen.add(cell.kinematics)
        s = sample_task(spec.with_overrides(samples=max(k, 10)), cell, posture, model)
        problem = _problem(spec.problem, s.output_names, s.muscle_names)
        for d in spec.directions:
            data = TaskData.build(s.C[:k], output_names=s.output_names, muscle_names=s.muscle_names,
                                  max_force_N=s.max_force_N[:k], pcsa_cm2=s.pcsa_cm2[:k], direction=d)
            t = time.perf_counter()
            solve(problem, data, solver=backend.name)
            seconds += time.perf_counter() - t
            solved += k
    cvx_per_lp = seconds / solved
    cvx_study = cvx_per_lp * n_lps + t_c
    out = {
        "spec": str(spec_path), "lps": n_lps, "solver": spec.solver, "runs_by_workers": runs, "best_workers": best_w,
        "wall_seconds": wall, "sampling_and_C_seconds": t_c, "lp_seconds": t_lp, "fallbacks": fallbacks,
        "target_seconds": TARGET_S, "meets_target": wall <= TARGET_S,
        "cvxpy_backend": backend.name, "cvxpy_seconds_per_lp": cvx_per_lp, "cvxpy_lps_measured": solved,
        "cvxpy_study_seconds_extrapolated": cvx_study, "ratio_cvxpy_to_engine": cvx_study / wall,
        "machine": machine_info(),
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"study {spec.name}: {len(spec.tasks())} tasks, {n_lps} LPs with sampling and C matrices, solver {spec.solver}")
    for w, r in runs.items():
        print(f"  {w} worker{'s' if w > 1 else ' '}   wall {r['wall_seconds']:7.2f} s   (tasks: sampling + C {r['sampling_and_C_seconds']:.2f} s, "
              f"LPs {r['lp_seconds']:.2f} s = {n_lps / max(r['lp_seconds'], 1e-9):,.0f} LPs/s; fallbacks {r['fallbacks']})")
    print(f"  best: {wall:.2f} s with {best_w} worker(s); target <= {TARGET_S:.0f} s: {'met' if out['meets_target'] else 'NOT met'}")
    print(f"  CVXPY loop ({backend.name}): {cvx_per_lp * 1e3:.2f} ms per LP measured on {solved} LPs; the study would take "
          f"about {cvx_study:,.0f} s (extrapolated, plus the same sampling) -> {out['ratio_cvxpy_to_engine']:.0f}x the batched run")
    m = out["machine"]
    print(f"  machine: {m['cpu']}, {m['cores']} cores, load average {m['loadavg_1_5_15']} (1/5/15 min)")
    return 0
