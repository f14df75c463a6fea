"""``thumbopt bench qp``: the batched QP engine against direct Clarabel and two CVXPY loops, one run.

The QPs are a shipped QP spec (default ``problems/min_stress_squared.toml``: least sum of squared
muscle stress producing a target force along the direction, inside the off-axis cone and the
axial torque limit; 9 activations in [0, 1], 6 inequality rows, 1 equality row) on the default
model's C at postures near lateral pinch (:func:`thumbopt.bench.lp.model_c_matrices`), N / 5
samples per seed direction, the target a fraction (default the spec's) of the max-force LP of
the same sample, solved by the batched LP engine. Speed is measured here and reported with the
machine and its load; tests never assert it.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from thumbopt.bench.lp import _row, model_c_matrices  # _row: the table row of both benchmarks
from thumbopt.errors import InputError
from thumbopt.machine import machine_info

if TYPE_CHECKING:  # the problem and solver layers (and CVXPY) are imported when a benchmark runs
    from thumbopt.problems import CompiledProblem, TaskData
    from thumbopt.solvers.qp import StandardQP

DEFAULT_PROBLEM = Path(__file__).resolve().parents[2] / "problems" / "min_stress_squared.toml"
#: Solver of both CVXPY loops: thumbopt's default CVXPY solver (CVXPY's own default for these QPs
#: is OSQP, whose default tolerances leave objectives off by up to 20 % here).
CVXPY_SOLVER = "CLARABEL"
#: Certificate tolerance under which an answer counts as certified when objectives are compared.
COMPARE_EPS = 1e-6


def model_qp_batch(
    N: int,
    *,
    seed: int = 0,
    problem: str | Path = DEFAULT_PROBLEM,
    fraction: float | None = None,
    posture: str = "lateral",
    sd_deg: float = 5.0,
) -> tuple[StandardQP, CompiledProblem, TaskData]:
    """N model QPs of a QP spec with one fraction target: ``(qp, compiled, data)``.

    C: :func:`model_c_matrices` (default model, ``posture`` +- ``sd_deg`` per coordinate); sample
    i has the seed direction ``i * 5 // N`` (N / 5 per direction, in the order of
    :data:`thumbopt.model.DIRECTIONS`); the target is ``fraction`` (default: the spec's) times
    the maximum of the spec's reference LP on the same sample, solved by ``batched-simplex``.
    Samples whose reference maximum is not certified (``REFERENCE_EPS``) are dropped, so the
    batch may have fewer than N QPs.
    """
    from thumbopt.model import DIRECTIONS, load_model
    from thumbopt.problems import TaskData, compile_problem, load_spec, solve
    from thumbopt.problems.solve import REFERENCE_EPS
    from thumbopt.problems.spec import FractionOfMax

    if N < 1:
        raise InputError("the number of QPs must be at least 1", key="--n")
    spec = load_spec(problem)
    model = load_model(None)
    compiled = compile_problem(spec, model.output_names, model.muscle_names)
    if not compiled.is_qp:
        raise InputError(f"{spec.name!r} is {compiled.kind}, not a QP", key="--problem")
    targets = [(name, t) for name, t in spec.targets if isinstance(t, FractionOfMax)]
    if len(spec.targets) != 1 or not targets:
        raise InputError(f"{spec.name!r} must have exactly one fraction_of_max target", key="--problem")
    name, target = targets[0]
    frac = target.fraction if fraction is None else float(fraction)
    C = model_c_matrices(N, np.random.default_rng(seed), posture=posture, sd_deg=sd_deg)
    parts = []
    bounds = np.linspace(0, N, len(DIRECTIONS) + 1).astype(int)
    for d, (a, b) in zip(DIRECTIONS, zip(bounds[:-1], bounds[1:], strict=True), strict=True):
        if b > a:
            parts.append(
                TaskData.build(
                    C[a:b],
                    output_names=model.output_names,
                    muscle_names=model.muscle_names,
                    max_force_N=model.max_force_N,
                    pcsa_cm2=model.pcsa_cm2,
                    direction=d,
                )
            )
    data = TaskData.concatenate(parts)
    ref = solve(target.reference, data, solver="batched-simplex")
    ok = ref.is_optimal(REFERENCE_EPS)
    data = data.take(np.flatnonzero(ok)).with_targets(**{name: frac * ref.objective[ok]})
    return compiled.standard_qp(data), compiled, data


# ------------------------------------------------------------------------------------------
# the benchmark
# ------------------------------------------------------------------------------------------


def _bench_engine(qp: StandardQP, repeat: int, workers: int):
    from thumbopt.solvers.batched_qp import solve_standard_qp
    from thumbopt.solvers.batched_qp.certify import take

    solve_standard_qp(take(qp, slice(0, min(qp.N, 2048))), workers=workers)  # warm up (and compile, once)
    times, res = [], None
    for _ in range(max(1, repeat)):
        t = time.perf_counter()
        res = solve_standard_qp(qp, workers=workers)
        times.append(time.perf_counter() - t)
    return res, times


def clarabel_reference(qp: StandardQP, eps: float = COMPARE_EPS):
    """The ``clarabel`` backend (direct Clarabel, one QP at a time, data updated in place) on
    ``qp``, its answers certified by thumbopt at ``eps``: (status (N,), objective (N,),
    certified (N,), seconds of the solve)."""
    from thumbopt.solvers.clarabel_backend import ClarabelBackend
    from thumbopt.solvers.qp import qp_certificate

    t = time.perf_counter()
    ans = ClarabelBackend().solve_qp(qp)
    seconds = time.perf_counter() - t
    assert ans.y is not None and ans.nu is not None  # the clarabel backend returns both multipliers
    pr, du, gp = qp_certificate(qp, ans.x, ans.y, ans.nu)
    cert = (ans.status == "optimal") & (pr <= eps) & (du <= eps) & (gp <= eps)
    with np.errstate(invalid="ignore"):
        obj = qp.objective(ans.x)
    return ans.status, obj, cert, seconds


def _bench_cvxpy_problem(compiled: CompiledProblem, data: TaskData, n: int):
    """A new CVXPY Problem per QP with that sample's numbers (the project's constant-mode build),
    solved by :data:`CVXPY_SOLVER`. Returns (objectives in the spec's sense, seconds, solver)."""
    from thumbopt.problems.cvx import build_cvxpy, sample_values

    obj = np.full(n, np.nan)
    solver_name = ""
    t = time.perf_counter()
    for i in range(n):
        prob = build_cvxpy(compiled.spec, compiled.shape, values=sample_values(data, i)).problem
        prob.solve(solver=CVXPY_SOLVER)
        obj[i] = prob.value
        solver_name = prob.solver_stats.solver_name
    return obj, time.perf_counter() - t, solver_name


def _bench_cvxpy_param(compiled: CompiledProblem, data: TaskData, n: int):
    """The compiled DPP problem (Parameters assigned per QP, then solved) with :data:`CVXPY_SOLVER`;
    the first, compiling, solve not timed. Returns (objectives, seconds, solver)."""
    prob = compiled.cvx.problem
    compiled.set_parameters(data, 0)
    prob.solve(solver=CVXPY_SOLVER)  # DPP canonicalization, once: not timed
    obj = np.full(n, np.nan)
    t = time.perf_counter()
    for i in range(n):
        compiled.set_parameters(data, i)
        prob.solve(solver=CVXPY_SOLVER)
        obj[i] = prob.value
    return obj, time.perf_counter() - t, prob.solver_stats.solver_name


def run_benchmark(
    n: int = 100_000,
    *,
    seed: int = 0,
    problem: str | Path = DEFAULT_PROBLEM,
    fraction: float | None = None,
    repeat: int = 3,
    clarabel_n: int = 10_000,
    cvxpy_n: int = 300,
    workers: int = 1,
) -> dict:
    """Solve ``n`` model QPs with the engine, direct Clarabel and two CVXPY loops; one run.

    The engine solves all ``n`` ``repeat`` times (``workers`` threads; its rate is the median,
    after a warm-up on a few thousand QPs); direct Clarabel solves the first ``clarabel_n`` once,
    one QP at a time; the two CVXPY loops (a new ``cp.Problem`` per QP; the compiled DPP problem
    with its Parameters assigned per QP) each the first ``cvxpy_n``, their rates extrapolated
    from that subsample. Objectives are compared where the engine's answer and Clarabel's are
    both certified (:data:`COMPARE_EPS`): ``|f - f_Clarabel| / max(|f|, |f_Clarabel|)``.
    Returns a dict with the JSON keys and the details under ``_details``.
    """
    t_build = time.perf_counter()
    qp, compiled, data = model_qp_batch(n, seed=seed, problem=problem, fraction=fraction)
    t_build = time.perf_counter() - t_build
    N = qp.N
    res, times = _bench_engine(qp, repeat, workers)
    t_med = float(np.median(times))
    nc = max(1, min(N, clarabel_n))
    from thumbopt.solvers.batched_qp.certify import take

    _, c_obj, c_cert, t_c = clarabel_reference(take(qp, slice(0, nc)))
    nv = max(1, min(N, cvxpy_n))
    v_obj, t_v, v_solver = _bench_cvxpy_problem(compiled, data, nv)
    p_obj, t_p, p_solver = _bench_cvxpy_param(compiled, data, nv)

    eng_cert = res.certified & (res.status == "optimal")
    both = eng_cert[:nc] & c_cert
    rel = _rel_diff(res.objective[:nc], c_obj)
    rel_v = np.maximum(_rel_diff(res.objective[:nv], v_obj), _rel_diff(res.objective[:nv], p_obj))
    rate = N / t_med
    return {
        "engine_qps_per_s": rate,
        "clarabel_qps_per_s": nc / t_c,
        "cvxpy_qps_per_s": nv / t_v,
        "cvxpy_param_qps_per_s": nv / t_p,
        "max_rel_diff_vs_clarabel": float(rel[both].max()) if both.any() else float("nan"),
        "certified_share": float(res.certified.mean()),
        "fallbacks": int(res.fallbacks),
        "mean_iterations": float(res.iterations.mean()),
        "max_iterations": int(res.iterations.max()),
        "n": int(N),
        "_details": {
            "problem": compiled.spec.name,
            "requested_n": int(n),
            "build_seconds": t_build,
            "engine_times_s": times,
            "engine_workers": int(workers),
            "engine_status_counts": {
                str(k): int(v) for k, v in zip(*np.unique(res.status, return_counts=True), strict=True)
            },
            "clarabel_n": nc,
            "clarabel_seconds": t_c,
            "clarabel_certified": int(c_cert.sum()),
            "compared": int(both.sum()),
            "cvxpy_n": nv,
            "cvxpy_seconds": t_v,
            "cvxpy_solver": v_solver,
            "cvxpy_param_seconds": t_p,
            "cvxpy_param_solver": p_solver,
            "cvxpy_max_rel_diff": float(np.nanmax(rel_v)) if np.isfinite(rel_v).any() else float("nan"),
            "seed": seed,
            "machine": machine_info(),
        },
    }


def _rel_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``|a - b| / max(|a|, |b|)``: 0 where both are 0, NaN where either is NaN."""
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.abs(a - b) / np.maximum(np.abs(a), np.abs(b))
    out[(a == 0.0) & (b == 0.0)] = 0.0
    return out


def format_report(r: dict) -> str:
    d = r["_details"]
    eng = r["engine_qps_per_s"]
    m = d["machine"]
    times = ", ".join(f"{t:.3f}" for t in d["engine_times_s"])
    return "\n".join(
        [
            f"thumbopt bench qp: {r['n']} model QPs of {d['problem']} (9 activations, 6 rows, 1 equality), seed {d['seed']} "
            f"(built in {d['build_seconds']:.1f} s)",
            f"machine: {m['nproc']} CPUs ({m['cpu']}), load average {m['loadavg_1_5_15']} (1/5/15 min), "
            f"Python {m['python']}, numpy {m['numpy']}; engine on {d['engine_workers']} thread(s)",
            "",
            f"{'method':<68} {'QPs/s':>10} {'us/QP':>9} {'engine is':>10}",
            _row(f"batched QP engine, certified (median of {len(d['engine_times_s'])} runs of all N)", eng, None),
            _row(
                f"clarabel backend, direct, in place ({d['clarabel_n']} QPs, one by one)", r["clarabel_qps_per_s"], eng
            ),
            _row(
                f"CVXPY loop, new Problem per QP, {d['cvxpy_solver']} ({d['cvxpy_n']} QPs, extrapolated)",
                r["cvxpy_qps_per_s"],
                eng,
            ),
            _row(
                f"CVXPY Parameter (DPP) loop, {d['cvxpy_param_solver']} ({d['cvxpy_n']} QPs, extrapolated)",
                r["cvxpy_param_qps_per_s"],
                eng,
            ),
            "",
            f"engine runs (s): {times}; certified share {r['certified_share']:.6f}; statuses {d['engine_status_counts']}; "
            f"iterations mean {r['mean_iterations']:.2f}, max {r['max_iterations']}",
            f"fallbacks to Clarabel: {r['fallbacks']}",
            f"largest relative objective difference to Clarabel (|f - f_C| / max(|f|, |f_C|), {d['compared']} QPs certified "
            f"by both at {COMPARE_EPS:g}; Clarabel certified {d['clarabel_certified']} of {d['clarabel_n']}): "
            f"{r['max_rel_diff_vs_clarabel']:.2e}",
            f"largest relative objective difference to the CVXPY loops ({d['cvxpy_n']} QPs): {d['cvxpy_max_rel_diff']:.2e}",
            f"CVXPY rates extrapolated from {d['cvxpy_n']} QPs ({d['cvxpy_seconds']:.2f} s and "
            f"{d['cvxpy_param_seconds']:.2f} s) to {r['n']}: {r['n'] / r['cvxpy_qps_per_s']:.0f} s and "
            f"{r['n'] / r['cvxpy_param_qps_per_s']:.0f} s for the whole batch",
        ]
    )


#: JSON keys of ``--json``.
JSON_KEYS = (
    "engine_qps_per_s",
    "clarabel_qps_per_s",
    "cvxpy_qps_per_s",
    "cvxpy_param_qps_per_s",
    "max_rel_diff_vs_clarabel",
    "certified_share",
    "fallbacks",
    "mean_iterations",
    "max_iterations",
    "n",
)


def _command(args: argparse.Namespace) -> int:
    from thumbopt.commands.solve import problem_path

    r = run_benchmark(
        args.n,
        seed=args.seed,
        problem=problem_path(args.problem),
        fraction=args.fraction,
        repeat=args.repeat,
        clarabel_n=args.clarabel_n,
        cvxpy_n=args.cvxpy_n,
        workers=args.workers,
    )
    if args.json:
        json.dump({k: r[k] for k in JSON_KEYS}, sys.stdout)
        sys.stdout.write("\n")
    else:
        print(format_report(r))
    return 0


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def register(sub) -> None:
    p = sub.add_parser(
        "qp",
        help="batched QP engine vs direct Clarabel vs CVXPY loops on model QPs (one run)",
        description="Solve N model QPs (min_stress_squared by default) with the batched QP engine, direct "
        "Clarabel one QP at a time, and two CVXPY loops (a new Problem per QP, and the compiled DPP problem; "
        "each on a subsample, extrapolated) in one run; print QPs/s, us/QP, ratios, the certified share, "
        "fallbacks, iterations and the largest relative objective difference to Clarabel.",
    )
    p.add_argument("--n", type=_positive, default=100_000, help="number of QPs (default 100000)")
    p.add_argument("--json", action="store_true", help="print one JSON object with the headline numbers")
    p.add_argument(
        "--problem",
        default=str(DEFAULT_PROBLEM),
        help="QP spec with one fraction target, a path or a shipped name (default min_stress_squared)",
    )
    p.add_argument("--fraction", type=float, default=None, help="target fraction of the maximum (default: the spec's)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the postures")
    p.add_argument("--repeat", type=_positive, default=3, help="engine runs over all N (the median is reported)")
    p.add_argument("--workers", type=_positive, default=1, help="engine threads (default 1)")
    p.add_argument("--clarabel-n", type=_positive, default=10_000, help="QPs for direct Clarabel (default 10000)")
    p.add_argument("--cvxpy-n", type=_positive, default=300, help="QPs for each CVXPY loop (default 300, extrapolated)")
    p.set_defaults(func=_command)
