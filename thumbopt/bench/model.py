"""``thumbopt bench model``: C matrices for N sampled postures of the default model.

Measures ``ThumbModel.c_matrix`` (moment arms with wrapping, tip Jacobian, J_s^-T R F) on N
postures drawn around the seed's lateral posture, best of ``--repeat`` runs, with one thread
and with all cores; and, as the same-run baseline, the cost per posture of calling it one
posture at a time on a subsample (extrapolated to N, and saying so).
"""

from __future__ import annotations

import json
import os
import time

import numpy as np

from thumbopt.commands._args import integer
from thumbopt.machine import machine_info

#: Largest --n: every posture's path and wrap arrays are held at once.
MAX_POSTURES = 200_000

#: The model core's speed target: C matrices of N = 5000 postures, wrapping included, in under
#: 0.25 s on the 2-core development machine (docs/model.md, docs/benchmarks.md).
TARGET_S = 0.25


def register(sub) -> None:
    p = sub.add_parser("model", help="C matrices for N sampled postures (with wrapping)")
    p.add_argument(
        "--n",
        type=integer(1, MAX_POSTURES, why="memory"),
        default=5000,
        help=f"postures, 1..{MAX_POSTURES} (default 5000)",
    )
    p.add_argument(
        "--repeat", type=integer(1, 100), default=5, help="timed runs, 1..100; the best is reported (default 5)"
    )
    p.add_argument(
        "--loop-subsample",
        type=integer(1, 10_000, why="about 8 ms per posture"),
        default=50,
        help="postures for the one-at-a-time baseline, 1..10000 (default 50)",
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=run)


def _time(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def run(args) -> int:
    from thumbopt.errors import InputError
    from thumbopt.model import load_model, thumb

    if args.n < 1 or args.repeat < 1 or args.loop_subsample < 1:
        raise InputError("--n, --repeat and --loop-subsample must be >= 1", key="--n")
    model = load_model()
    rng = np.random.default_rng(0)
    lo = np.array([c.range_rad[0] for c in model.spec.coordinates])
    hi = np.array([c.range_rad[1] for c in model.spec.coordinates])
    Q = np.clip(model.posture("lateral") + rng.normal(0.0, np.radians(10.0), (args.n, model.n_q)), lo, hi)
    model.c_matrix(Q[:10])  # warm up (compiles paths)
    old = os.environ.get("THUMBOPT_THREADS")
    try:
        os.environ["THUMBOPT_THREADS"] = "1"
        t1 = _time(lambda: model.c_matrix(Q), args.repeat)
        os.environ["THUMBOPT_THREADS"] = str(os.cpu_count() or 1)
        tn = _time(lambda: model.c_matrix(Q), args.repeat)
    finally:
        if old is None:
            os.environ.pop("THUMBOPT_THREADS", None)
        else:
            os.environ["THUMBOPT_THREADS"] = old
    k = min(args.loop_subsample, args.n)
    t_loop = _time(lambda: [model.c_matrix(Q[i : i + 1]) for i in range(k)], 1) / k * args.n
    pose = model.pose(Q)
    wrapped = {m: float(p.evaluate(pose, Q).wrapped.any(axis=1).mean()) for m, p in model.paths.items() if p.wraps}
    out = {
        "n": args.n,
        "seconds_one_thread": t1,
        "seconds_all_threads": tn,
        "threads": os.cpu_count(),
        "seconds_loop_extrapolated": t_loop,
        "loop_subsample": k,
        "speedup_vs_loop": t_loop / tn,
        "target_seconds": TARGET_S,
        "meets_target": tn < TARGET_S,
        "fraction_wrapped": wrapped,
        "parallel_min_samples": thumb.PARALLEL_MIN_SAMPLES,
        "machine": machine_info(),
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"C matrices for {args.n} postures of the default model (lateral +- 10 deg), best of {args.repeat}")
    print(f"  one thread        {t1:8.3f} s   ({t1 / args.n * 1e6:7.1f} us per posture)")
    print(
        f"  {out['threads']} threads         {tn:8.3f} s   ({tn / args.n * 1e6:7.1f} us per posture)   target < {TARGET_S} s: "
        f"{'met' if out['meets_target'] else 'NOT met'}"
    )
    print(
        f"  one at a time     {t_loop:8.3f} s   (measured on {k} postures, extrapolated to {args.n})  -> "
        f"batched is {out['speedup_vs_loop']:.0f}x faster"
    )
    print("  postures with a wrap in use: " + ", ".join(f"{m} {v:.0%}" for m, v in wrapped.items()))
    m = out["machine"]
    print(f"  machine: {m['cpu']}, {m['cores']} cores, load average {m['loadavg_1_5_15']} (1/5/15 min)")
    return 0
