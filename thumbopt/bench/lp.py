"""``thumbopt bench lp``: the batched LP engine against direct highspy and two CVXPY loops, one run.

The LP family is the seed's max-force LP (Wohlman & Murray 2013, section 2.2): for direction d
with perpendicular unit vectors p1, p2, maximize ``(d.C_F) a`` subject to
``(+-p_i - 0.17 d).C_F a <= 0`` (i = 1, 2), ``+-C_tau a <= 0.05`` and ``0 <= a <= 1``
(9 activations, 6 rows), directions cycling over the seed's five. C comes from a *source*:
``model`` (the default model's C at postures near lateral pinch, :func:`model_c_matrices`) or
``synthetic`` (seed-shaped random matrices, :func:`synthetic_c_matrices`, no model needed).
Speed is measured here and reported with the machine and its load; tests never assert it.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from thumbopt.commands._args import integer, seed
from thumbopt.errors import InputError
from thumbopt.machine import machine_info
from thumbopt.model import DIRECTIONS, load_model  # DIRECTIONS: the seed's five, in the tip frame

#: Largest --n and --highs-n: the C matrices and the engine's tableaux of all N are held at once.
MAX_LPS = 1_000_000

if TYPE_CHECKING:  # the solver layer (and CVXPY with it) is imported when a benchmark runs
    from thumbopt.solvers.base import StandardLP


def perpendiculars(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors p1, p2 (3,) with (d, p1, p2) orthonormal, for a unit 3-vector d."""
    d = np.asarray(d, dtype=float)
    e = np.eye(3)[int(np.argmin(np.abs(d)))]
    p1 = np.cross(d, e)
    p1 /= np.linalg.norm(p1)
    p2 = np.cross(d, p1)
    return p1, p2


def max_force_lp(
    C: np.ndarray, direction: np.ndarray, *, off_axis: float = 0.17, torque_limit: float = 0.05
) -> StandardLP:
    """The seed's max-force LP for each C.

    Parameters
    ----------
    C : (N, 4, k) rows force_x, force_y, force_z (N, tip frame) and torque_z (N m), k muscles.
    direction : (3,) or (N, 3) unit vector(s) d.
    off_axis : each perpendicular force component is at most this fraction of the force along d.
    torque_limit : |torque_z| at most this (N m).

    Returns a :class:`StandardLP` with n = k activations and m = 6 rows:
    ``(p1 - f d), (-p1 - f d), (p2 - f d), (-p2 - f d)`` applied to C_F, then ``+C_tau``, ``-C_tau``.
    """
    from thumbopt.solvers.base import StandardLP

    C = np.asarray(C, dtype=float)
    N, _, k = C.shape
    D = np.broadcast_to(np.asarray(direction, dtype=float), (N, 3))
    CF, Ct = C[:, :3, :], C[:, 3, :]
    P1 = np.empty((N, 3))
    P2 = np.empty((N, 3))
    for key in {tuple(r) for r in np.unique(D, axis=0)}:
        sel = (D == np.asarray(key)).all(axis=1)
        p1, p2 = perpendiculars(np.asarray(key))
        P1[sel], P2[sel] = p1, p2
    rows = [P1 - off_axis * D, -P1 - off_axis * D, P2 - off_axis * D, -P2 - off_axis * D]
    Gf = np.stack([np.einsum("kc,kcj->kj", r, CF) for r in rows], axis=1)
    G = np.concatenate([Gf, Ct[:, None, :], -Ct[:, None, :]], axis=1)
    c = np.einsum("kc,kcj->kj", D, CF)
    h = np.concatenate([np.zeros((N, 4)), np.full((N, 2), torque_limit)], axis=1)
    return StandardLP(c=c, G=G, h=h, lb=np.zeros((N, k)), ub=np.ones((N, k)))


def synthetic_c_matrices(N: int, rng: np.random.Generator, n_muscles: int = 9) -> np.ndarray:
    """(N, 4, n_muscles) seed-shaped C = J^-T R diag(F), random but physically scaled.

    J (4 x 4): a random well-conditioned matrix (orthogonal times singular values in [0.5, 1.5]
    times orthogonal) whose three linear rows are scaled to ~0.05 m (the angular row stays ~1);
    R: moment arms ~N(0, 10 mm), shape (4, n_muscles); F: maximal muscle forces uniform in
    [20, 200] N. Generated in blocks of 50,000 (bounded temporaries).
    """
    out = np.empty((N, 4, n_muscles))
    for a in range(0, N, 50_000):
        k = min(N, a + 50_000) - a
        Q1 = np.linalg.qr(rng.standard_normal((k, 4, 4)))[0]
        Q2 = np.linalg.qr(rng.standard_normal((k, 4, 4)))[0]
        sv = rng.uniform(0.5, 1.5, size=(k, 4))
        W = np.einsum("kij,kj,kjl->kil", Q1, sv, Q2)
        J = W * np.array([0.05, 0.05, 0.05, 1.0])[None, :, None]
        R = rng.normal(0.0, 0.010, size=(k, 4, n_muscles))
        F = rng.uniform(20.0, 200.0, size=(k, n_muscles))
        JinvT = np.linalg.inv(np.swapaxes(J, 1, 2))
        out[a : a + k] = np.einsum("kij,kjl->kil", JinvT, R) * F[:, None, :]
    return out


def model_c_matrices(N: int, rng: np.random.Generator, posture: str = "lateral", sd_deg: float = 5.0) -> np.ndarray:
    """(N, 4, 9) C of the default model at postures ~N(posture, sd_deg) per coordinate.

    Only the joint angles vary (the study also samples moment arms and muscle forces); postures
    near a singular tip Jacobian give large entries (up to ~1e5 N), which the LPs must survive.
    """
    m = load_model(None)
    q0 = np.asarray(m.posture(posture), dtype=float)
    q = q0[None, :] + np.deg2rad(sd_deg) * rng.standard_normal((N, q0.shape[-1]))
    block = 10_000  # the model core's temporaries grow with N: evaluate in blocks
    C = [np.asarray(m.c_matrix(q[a : a + block]), dtype=float) for a in range(0, N, block)]
    return np.concatenate(C, axis=0) if C else np.zeros((0, 4, 9))


#: C sources the benchmark can use: name -> f(N, rng) -> (N, 4, 9).
C_SOURCES: dict[str, Callable[[int, np.random.Generator], np.ndarray]] = {
    "synthetic": synthetic_c_matrices,
    "model": model_c_matrices,
}


def seed_lp_batch(N: int, *, seed: int = 0, source: str = "synthetic") -> StandardLP:
    """N seed LPs: C from ``source``, directions cycling over the five seed directions."""
    rng = np.random.default_rng(seed)
    if source not in C_SOURCES:
        raise InputError(f"unknown C source {source!r}", key="--source", accepted=sorted(C_SOURCES))
    C = C_SOURCES[source](N, rng)
    dirs = np.array(list(DIRECTIONS.values()))
    D = dirs[np.arange(N) % len(dirs)]
    return max_force_lp(C, D)


# ------------------------------------------------------------------------------------------
# the benchmark
# ------------------------------------------------------------------------------------------


def _peak_rss_mb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def _bench_engine(lp: StandardLP, repeat: int, chunk_size: int | None, workers: int = 1):
    from thumbopt.solvers.batched_simplex import solve_standard_lp

    solve_standard_lp(lp.take(slice(0, min(lp.N, 4096))), chunk_size=chunk_size, workers=workers)  # warm up
    times, cpu, res = [], [], None
    for _ in range(max(1, repeat)):
        t, c = time.perf_counter(), time.process_time()
        res = solve_standard_lp(lp, chunk_size=chunk_size, workers=workers)
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return res, times, cpu


#: Run in a fresh interpreter with an empty numba cache: the kernel's first call compiles it.
_JIT_PROBE = """
import json, sys, time
from thumbopt.bench.lp import seed_lp_batch
from thumbopt.solvers.batched_simplex import solve_standard_lp
lp = seed_lp_batch(64, seed=0)
t = time.perf_counter(); solve_standard_lp(lp); first = time.perf_counter() - t
t = time.perf_counter(); solve_standard_lp(lp); second = time.perf_counter() - t
json.dump({"first": first, "second": second}, sys.stdout)
"""


def _jit_probe(cache_dir: str) -> dict:
    import os
    import subprocess

    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", _JIT_PROBE], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def measure_jit() -> dict:
    """Cold compile and cached load of the LP kernel, each in a fresh interpreter.

    ``jit_compile_seconds``: the first call with an empty numba cache directory (it compiles
    the kernel and writes the cache) minus a second, warm call; ``jit_cache_load_seconds``: the
    same in a second fresh interpreter that finds that cache (what every later process pays).
    Imports are not included. Returns both, in seconds.
    """
    import tempfile

    with tempfile.TemporaryDirectory(prefix="thumbopt-numba-") as d:
        cold = _jit_probe(d)
        warm = _jit_probe(d)
    return {
        "jit_compile_seconds": max(0.0, cold["first"] - cold["second"]),
        "jit_cache_load_seconds": max(0.0, warm["first"] - warm["second"]),
    }


def _bench_highspy(lp: StandardLP, n: int):
    from thumbopt.solvers._highs_single import HighsSingle

    hs = HighsSingle(presolve=False)
    obj = np.full(n, np.nan)
    status = np.empty(n, dtype=object)
    t, c = time.perf_counter(), time.process_time()
    for k in range(n):
        a = hs.solve(lp.c[k], lp.G[k], lp.h[k], lp.lb[k], lp.ub[k])
        obj[k] = a.objective
        status[k] = a.status
    return obj, status, time.perf_counter() - t, time.process_time() - c


def _bench_cvxpy_problem(lp: StandardLP, n: int):
    """A new CVXPY Problem per LP (the straightforward loop, measured at 5.5-6.9 ms per LP before the
    batched engine existed), CVXPY's default solver. Returns (objectives, seconds, solver)."""
    import cvxpy as cp

    obj = np.full(n, np.nan)
    solver_name = ""
    t = time.perf_counter()
    for k in range(n):
        a = cp.Variable(lp.n)
        prob = cp.Problem(cp.Maximize(lp.c[k] @ a), [lp.G[k] @ a <= lp.h[k], a >= lp.lb[k], a <= lp.ub[k]])
        prob.solve()
        obj[k] = prob.value
        solver_name = prob.solver_stats.solver_name
    return obj, time.perf_counter() - t, solver_name


def _bench_cvxpy(lp: StandardLP, n: int):
    """One CVXPY Problem with Parameters for c, G, h and the bounds, re-solved per LP (the first,
    compiling, solve not timed). Returns (objectives, seconds, solver)."""
    import cvxpy as cp

    nv, m = lp.n, lp.m
    a = cp.Variable(nv)
    c = cp.Parameter(nv)
    G = cp.Parameter((m, nv))
    h = cp.Parameter(m)
    lb = cp.Parameter(nv)
    ub = cp.Parameter(nv)
    prob = cp.Problem(cp.Maximize(c @ a), [G @ a <= h, a >= lb, a <= ub])
    obj = np.full(n, np.nan)
    c.value, G.value, h.value, lb.value, ub.value = lp.c[0], lp.G[0], lp.h[0], lp.lb[0], lp.ub[0]
    prob.solve()  # the first solve compiles the parametrized problem: not timed
    solver_name = prob.solver_stats.solver_name
    t = time.perf_counter()
    for k in range(n):
        c.value, G.value, h.value, lb.value, ub.value = lp.c[k], lp.G[k], lp.h[k], lp.lb[k], lp.ub[k]
        prob.solve()
        obj[k] = prob.value
        solver_name = prob.solver_stats.solver_name
    return obj, time.perf_counter() - t, solver_name


def run_benchmark(
    n: int = 100_000,
    *,
    seed: int = 0,
    source: str = "model",
    repeat: int = 3,
    highs_n: int | None = None,
    cvxpy_n: int = 500,
    chunk_size: int | None = None,
    jit: bool = True,
) -> dict:
    """Solve ``n`` seed LPs with the engine, direct highspy and two CVXPY loops; one run.

    The engine solves all ``n`` ``repeat`` times on one core (``workers=1``; its rate is the
    median of those runs, after a warm-up on a few thousand LPs), then ``repeat`` times on all
    cores (``workers`` = the cores numba found; ``engine_lps_per_s_all_cores``). highspy solves
    the first ``highs_n`` (default all ``n``) once, one LP at a time, presolve off, HiGHS's
    default tolerances. Two CVXPY loops, CVXPY's default solver, each on the first ``cvxpy_n``
    LPs with its rate extrapolated from that subsample: *the CVXPY loop* (``cvxpy_lps_per_s``), a
    new ``cp.Problem`` per LP, as the seed's study would be written; and the *Parameter loop*
    (``cvxpy_param_lps_per_s``), one Problem with Parameters for c, G, h and the bounds, first
    (compiling) solve not timed. With ``jit``, :func:`measure_jit` measures the kernel's cold
    compile (``jit_compile_seconds``) in a fresh interpreter with an empty cache; the rates
    above are warm. Returns a dict with the JSON keys and the details under ``_details``.
    """
    from thumbopt._jit import max_threads

    if n < 1:
        raise InputError("the number of LPs must be at least 1", key="--n")
    lp = seed_lp_batch(n, seed=seed, source=source)
    res, times, cpu = _bench_engine(lp, repeat, chunk_size)
    t_med = float(np.median(times))
    cores = max_threads()
    res_all, times_all, _ = _bench_engine(lp, repeat, chunk_size, workers=cores)
    identical = all(
        np.array_equal(getattr(res, k), getattr(res_all, k), equal_nan=k not in ("status", "certified", "fallback"))
        for k in ("status", "x", "y", "objective", "iterations", "certified", "fallback")
    )
    from thumbopt.solvers.batched_simplex.driver import time_parts

    parts = [time_parts(lp, chunk_size=chunk_size) for _ in range(max(1, repeat))]
    t_kernel = float(np.median([p["kernel"] for p in parts]))
    t_cert = float(np.median([p["certificate"] for p in parts]))
    peak_mb = _peak_rss_mb()
    jit_times = measure_jit() if jit else {"jit_compile_seconds": float("nan"), "jit_cache_load_seconds": float("nan")}
    nh = n if highs_n is None else max(1, min(n, highs_n))
    h_obj, h_status, t_h, cpu_h = _bench_highspy(lp, nh)
    nc = max(1, min(n, cvxpy_n))
    c_obj, t_c, cvx_solver = _bench_cvxpy_problem(lp, nc)
    p_obj, t_p, par_solver = _bench_cvxpy(lp, nc)

    both = (res.status[:nh] == "optimal") & (h_status == "optimal")
    with np.errstate(invalid="ignore"):
        rel = np.abs(res.objective[:nh] - h_obj) / np.maximum(1.0, np.abs(h_obj))
    max_rel = float(rel[both].max()) if both.any() else float("nan")
    mismatch = int(np.sum(res.status[:nh] != h_status))
    with np.errstate(invalid="ignore"):
        rel_c = np.abs(res.objective[:nc] - np.stack([c_obj, p_obj])) / np.maximum(1.0, np.abs(c_obj))
    eng = n / t_med
    hsp = nh / t_h
    cvx = nc / t_c
    par = nc / t_p
    return {
        "engine_lps_per_s": eng,
        "engine_lps_per_s_all_cores": n / float(np.median(times_all)),
        "jit_compile_seconds": jit_times["jit_compile_seconds"],
        "highspy_lps_per_s": hsp,
        "cvxpy_lps_per_s": cvx,
        "cvxpy_param_lps_per_s": par,
        "max_rel_diff_vs_highs": max_rel,
        "fallbacks": int(res.fallbacks),
        "n": int(n),
        "_details": {
            "engine_times_s": times,
            "engine_all_cores_times_s": times_all,
            "engine_all_cores_workers": cores,
            "engine_all_cores_identical": bool(identical),
            "jit_cache_load_seconds": jit_times["jit_cache_load_seconds"],
            "engine_cpu_us_per_lp": 1e6 * float(np.median(cpu)) / n,
            "highspy_cpu_us_per_lp": 1e6 * cpu_h / nh,
            "kernel_lps_per_s": n / t_kernel,
            "certificate_lps_per_s": n / t_cert,
            "engine_certified": int(res.certified.sum()),
            "engine_status_counts": {
                str(k): int(v) for k, v in zip(*np.unique(res.status, return_counts=True), strict=True)
            },
            "engine_mean_iterations": float(res.iterations.mean()),
            "engine_max_iterations": int(res.iterations.max()),
            "highspy_n": nh,
            "highspy_seconds": t_h,
            "status_mismatches_vs_highs": mismatch,
            "cvxpy_n": nc,
            "cvxpy_seconds": t_c,
            "cvxpy_solver": cvx_solver,
            "cvxpy_param_seconds": t_p,
            "cvxpy_param_solver": par_solver,
            "cvxpy_max_rel_diff": float(np.nanmax(rel_c)) if np.isfinite(rel_c).any() else float("nan"),
            "peak_rss_mb": peak_mb,
            "source": source,
            "seed": seed,
            "machine": machine_info(),
        },
    }


#: The engine's targets, one core, warm: (what, JSON key, JSON key of the
#: baseline rate or None, bound, ">=" or "<="). The measured value is ``r[key]``, or
#: ``r[key] / r[baseline]`` for a ratio against a baseline measured in the same run.
TARGETS = (
    ("engine at least 1,000,000 LPs/s (one core, warm)", "engine_lps_per_s", None, 1_000_000.0, ">="),
    ("engine at least 150x direct highspy", "engine_lps_per_s", "highspy_lps_per_s", 150.0, ">="),
    ("engine at least 300x the CVXPY loop (new Problem per LP)", "engine_lps_per_s", "cvxpy_lps_per_s", 300.0, ">="),
    ("largest relative difference to HiGHS at most 1e-9", "max_rel_diff_vs_highs", None, 1e-9, "<="),
    ("no fallbacks to highspy", "fallbacks", None, 0.0, "<="),
)


def target_verdicts(r: dict) -> list[tuple[str, float, bool]]:
    """(target, measured value, met) for each of :data:`TARGETS` on a :func:`run_benchmark` result."""
    out = []
    for what, key, base, bound, sense in TARGETS:
        value = float(r[key]) if base is None else r[key] / r[base]
        met = value >= bound if sense == ">=" else value <= bound  # (NaN: not met)
        out.append((what, value, bool(met)))
    return out


def _row(label: str, rate: float, engine: float | None) -> str:
    ratio = "" if engine is None else f"{engine / rate:.1f}x"
    return f"{label:<68} {rate:>10,.0f} {1e6 / rate:>9.2f} {ratio:>10}"


def format_report(r: dict) -> str:
    d = r["_details"]
    eng, hsp, cvx = r["engine_lps_per_s"], r["highspy_lps_per_s"], r["cvxpy_lps_per_s"]
    times = ", ".join(f"{t:.3f}" for t in d["engine_times_s"])
    m = d["machine"]
    lines = [
        f"thumbopt bench lp: {r['n']} seed max-force LPs (9 activations, 6 rows), C source: {d['source']}, seed {d['seed']}",
        f"machine: {m['nproc']} CPUs ({m['cpu']}), load average {m['loadavg_1_5_15']} (1/5/15 min), "
        f"Python {m['python']}, numpy {m['numpy']}; engine on one core (workers=1)",
        "",
        f"{'method':<68} {'LPs/s':>10} {'us/LP':>9} {'engine is':>10}",
        _row(f"batched engine, one core (median of {len(d['engine_times_s'])} runs of all N)", eng, None),
        _row(
            f"batched engine, all {d['engine_all_cores_workers']} cores (median of {len(d['engine_all_cores_times_s'])} runs)",
            r["engine_lps_per_s_all_cores"],
            None,
        ),
        _row(f"highspy direct, presolve off ({d['highspy_n']} LPs, one by one)", hsp, eng),
        _row(f"CVXPY loop, new Problem per LP, {d['cvxpy_solver']} ({d['cvxpy_n']} LPs, extrapolated)", cvx, eng),
        _row(
            f"CVXPY Parameter loop, {d['cvxpy_param_solver']} ({d['cvxpy_n']} LPs, extrapolated)",
            r["cvxpy_param_lps_per_s"],
            eng,
        ),
        "",
        f"engine runs (s): {times}; certified {d['engine_certified']} of {r['n']}; statuses {d['engine_status_counts']}; "
        f"iterations mean {d['engine_mean_iterations']:.2f}, max {d['engine_max_iterations']}",
        f"where one core's time goes (median of {len(d['engine_times_s'])} runs): the compiled kernel "
        f"{1e6 / d['kernel_lps_per_s']:.2f} us/LP ({d['kernel_lps_per_s']:,.0f} LPs/s), lp_certificate and the "
        f"other checks {1e6 / d['certificate_lps_per_s']:.2f} us/LP ({d['certificate_lps_per_s']:,.0f} LPs/s)",
        f"engine on all cores: runs (s) {', '.join(f'{t:.3f}' for t in d['engine_all_cores_times_s'])}; "
        f"{r['engine_lps_per_s_all_cores'] / eng:.2f}x one core; "
        f"results identical to one core: {'yes' if d['engine_all_cores_identical'] else 'NO'}",
        f"CPU time of this process per LP (less sensitive than wall time to other work on the machine): engine "
        f"{d['engine_cpu_us_per_lp']:.2f} us, highspy {d['highspy_cpu_us_per_lp']:.1f} us "
        f"(engine {d['highspy_cpu_us_per_lp'] / d['engine_cpu_us_per_lp']:.0f}x highspy)",
        f"LP kernel JIT: cold compile {_seconds(r['jit_compile_seconds'])} (fresh interpreter, empty cache), "
        f"cached load {_seconds(d['jit_cache_load_seconds'])} (fresh interpreter); the rates above are warm",
        f"fallbacks to highspy: {r['fallbacks']}",
        f"largest relative objective difference to HiGHS (|f - f_HiGHS| / max(1, |f_HiGHS|), {d['highspy_n']} LPs): "
        f"{r['max_rel_diff_vs_highs']:.2e}; status mismatches: {d['status_mismatches_vs_highs']}",
        f"largest relative objective difference to the CVXPY loops ({d['cvxpy_n']} LPs): {d['cvxpy_max_rel_diff']:.2e}",
        f"CVXPY rates extrapolated from {d['cvxpy_n']} LPs ({d['cvxpy_seconds']:.2f} s and {d['cvxpy_param_seconds']:.2f} s) "
        f"to {r['n']}: {r['n'] / cvx:.0f} s and {r['n'] / r['cvxpy_param_lps_per_s']:.0f} s for the whole batch",
        f"peak resident memory of this process: {d['peak_rss_mb']:.0f} MB",
        "",
        "the engine's targets (one core, this run; the machine's load moves the rates, not the ratios):",
    ]
    for (what, key, base, _, _), (_, value, met) in zip(TARGETS, target_verdicts(r), strict=True):
        if key == "engine_lps_per_s" and base is None:
            shown = f"{value:,.0f} LPs/s"
        elif base is not None:
            shown = f"{value:.0f}x" if value >= 10 else f"{value:.1f}x"
        elif key == "fallbacks":
            shown = f"{value:.0f}"
        else:
            shown = f"{value:.1e}"
        lines.append(f"  {what:<58} {shown:>14}  {'met' if met else 'NOT met'}")
    return "\n".join(lines)


def _seconds(v: float | None) -> str:
    return "not measured" if v is None or not np.isfinite(v) else f"{v:.1f} s"


def _command(args: argparse.Namespace) -> int:
    r = run_benchmark(
        args.n,
        seed=args.seed,
        source=args.source,
        repeat=args.repeat,
        highs_n=args.highs_n,
        cvxpy_n=args.cvxpy_n,
        chunk_size=args.chunk_size,
        jit=not args.no_jit,
    )
    if args.json:
        keys = (
            "engine_lps_per_s",
            "engine_lps_per_s_all_cores",
            "jit_compile_seconds",
            "highspy_lps_per_s",
            "cvxpy_lps_per_s",
            "cvxpy_param_lps_per_s",
            "max_rel_diff_vs_highs",
            "fallbacks",
            "n",
        )
        json.dump({k: (None if isinstance(r[k], float) and not np.isfinite(r[k]) else r[k]) for k in keys}, sys.stdout)
        sys.stdout.write("\n")
    else:
        print(format_report(r))
    return 0


def register(sub) -> None:
    p = sub.add_parser(
        "lp",
        help="batched LP engine vs direct highspy vs CVXPY loops on seed LPs (one run)",
        description="Solve N seed max-force LPs with the batched engine (one core and all cores), direct "
        "highspy and two CVXPY loops (a new Problem per LP, and one Problem with Parameters; each on a "
        "subsample, extrapolated) in one run; measure the LP kernel's cold compile in a fresh interpreter; "
        "print LPs/s, us/LP, ratios, the fallback count, the largest relative objective difference to "
        "HiGHS and the engine's targets met or not.",
    )
    p.add_argument(
        "--n",
        type=integer(1, MAX_LPS, why="memory"),
        default=100_000,
        help=f"number of LPs, 1..{MAX_LPS} (default 100000)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object with the headline numbers")
    p.add_argument(
        "--source",
        choices=sorted(C_SOURCES),
        default="model",
        help="C matrices: 'model' (the default model near lateral pinch, +-5 deg) or 'synthetic'",
    )
    p.add_argument("--seed", type=seed, default=0, help="random seed of the C matrices (0..2**32-1)")
    p.add_argument(
        "--repeat", type=integer(1, 100), default=3, help="engine runs over all N, 1..100 (the median is reported)"
    )
    p.add_argument(
        "--highs-n",
        type=integer(1, MAX_LPS, why="memory"),
        default=None,
        help=f"LPs for highspy, 1..{MAX_LPS} (default: all N)",
    )
    p.add_argument(
        "--cvxpy-n",
        type=integer(1, 10_000, why="about 5 ms per LP"),
        default=500,
        help="LPs for each CVXPY loop, 1..10000 (default 500, extrapolated)",
    )
    p.add_argument(
        "--chunk-size",
        type=integer(1, MAX_LPS),
        default=None,
        help=f"engine chunk size, 1..{MAX_LPS} (default: the engine's)",
    )
    p.add_argument(
        "--no-jit",
        action="store_true",
        help="skip the cold-compile measurement (jit_compile_seconds: null), which takes a fresh "
        "interpreter and tens of seconds",
    )
    p.set_defaults(func=_command)
