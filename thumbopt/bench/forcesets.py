"""``thumbopt bench forcesets``: exact feasible force sets of one posture's Monte Carlo samples,
beside pycapacity's force polytope on the same C (when pycapacity is installed) and a
per-direction LP loop (vectormap's method), all in one run.

C comes from the study sampling of the shipped ``wohlman2013`` spec (or ``--spec``; default:
simulation 1, lateral pinch, 5000 samples). The timed call is :func:`thumbopt.forcesets.feasible_sets` (vertices,
facets, volume and Chebyshev ball of every sample), pinned to one core where the OS allows, best
of ``--repeat``; the first call (loading or compiling the kernels) is reported apart.

Baselines, measured on subsamples of the same C and extrapolated to all samples (saying so):

- pycapacity 2.x ``human.force_polytope`` (iterative convex hull) on the same set: the torque
  limit is a tenth actuator, ``J^T f = [C | -e_4] x`` with ``J = [I_3 0]`` and
  ``x in [0, 1]^9 x [-t, t]`` (force rows give f = C_F a, the torque row C_T a = x_10); its volume
  is compared with ours. pycapacity is not a dependency: ``pip install pycapacity`` to include it.
- one HiGHS LP per direction on a latitude/longitude grid (the support function only: an outer
  approximation of the set, not the set); its values are compared with ours.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path
from typing import TypeVar

import numpy as np

from thumbopt.machine import machine_info

TARGET_S = 5.0  # 5000 samples' exact sets at one posture in at most 5 s on one core
TARGET_SAMPLES = 5000


def register(sub) -> None:
    p = sub.add_parser("forcesets", help="exact feasible force sets vs pycapacity and a per-direction LP loop")
    p.add_argument(
        "--spec",
        default="wohlman2013",
        help="study spec for the samples: a .toml path or a shipped name (default wohlman2013)",
    )
    from thumbopt.commands._args import MAX_STUDY_SAMPLES, integer
    from thumbopt.commands.forceset import _nonnegative

    p.add_argument("--samples", type=integer(10, MAX_STUDY_SAMPLES), default=5000, help="samples (default 5000)")
    p.add_argument(
        "--simulation", type=integer(1, 8), default=1, help="the cell, by the seed's Table 3 number (default 1)"
    )
    p.add_argument("--posture", default="lateral", choices=("lateral", "opposition"))
    p.add_argument(
        "--torque-limit",
        type=_nonnegative(True),
        default=0.05,
        help="N m on every output torque (default 0.05; inf: none)",
    )
    p.add_argument("--repeat", type=integer(1, 100), default=3, help="timed runs; the best is reported (default 3)")
    p.add_argument(
        "--pycapacity-subsample", type=integer(1, 10_000), default=20, help="sets built by pycapacity (default 20)"
    )
    p.add_argument(
        "--pycapacity-tol", type=_nonnegative(False), default=1e-6, help="pycapacity's tolerance, N (default 1e-6)"
    )
    p.add_argument(
        "--lp-subsample", type=integer(1, 10_000), default=5, help="samples for the per-direction LP loop (default 5)"
    )
    p.add_argument(
        "--lp-step-deg", type=_nonnegative(False), default=10.0, help="grid step of the LP loop, deg (default 10)"
    )
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


@contextmanager
def one_core():
    """Pin this process to one core for the block (Linux); yields the core or None."""
    try:
        old = os.sched_getaffinity(0)
    except (AttributeError, OSError):
        yield None
        return
    core = min(old)
    try:
        os.sched_setaffinity(0, {core})
        yield core
    finally:
        os.sched_setaffinity(0, old)


T = TypeVar("T")


def _best(fn: Callable[[], T], repeat: int) -> tuple[float, float, T]:
    """(best wall s, its CPU s, last result) of ``repeat`` >= 1 calls."""
    best, cpu = math.inf, math.inf
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        w = time.perf_counter() - t
        if w < best:
            best, cpu = w, time.process_time() - c
    return best, cpu, out


def samples_C(spec_path: Path, simulation: int, posture: str, samples: int) -> np.ndarray:
    """(N, n_out, n) C matrices of one (cell, posture) of the study spec (singular samples dropped)."""
    from thumbopt.errors import InputError
    from thumbopt.study import load_study
    from thumbopt.study.execute import cached_model
    from thumbopt.study.sampling import sample_task

    spec = load_study(spec_path).with_overrides(samples=samples)
    cells = {c.simulation: c for c in spec.cells}
    if simulation not in cells:
        raise InputError(
            f"simulation {simulation} is not a cell of {spec_path}", key="--simulation", accepted=sorted(cells)
        )
    s = sample_task(spec, cells[simulation], posture, cached_model(spec.model))
    return s.C[~s.singular]


def pycapacity_sets(C: np.ndarray, t: float, tol: float) -> tuple[float, np.ndarray] | None:
    """(seconds per set, volumes (N,)) of pycapacity's force polytope on each C, or None if absent."""
    import warnings

    try:
        with warnings.catch_warnings():  # pycapacity 2.1 imports numpy.matlib
            warnings.simplefilter("ignore", PendingDeprecationWarning)
            from pycapacity.human import force_polytope
    except ImportError:
        return None
    from scipy.spatial import ConvexHull

    n = C.shape[2]
    k = C.shape[1] - 3
    vols = []
    t0 = time.perf_counter()
    for Ci in C:
        if math.isinf(t) or k == 0:
            P = force_polytope(np.eye(3), Ci[:3], np.zeros(n), np.ones(n), tol)
        else:
            J = np.hstack([np.eye(3), np.zeros((3, k))])
            N = np.hstack([Ci, np.vstack([np.zeros((3, k)), -np.eye(k)])])
            P = force_polytope(J, N, np.r_[np.zeros(n), -np.full(k, t)], np.r_[np.ones(n), np.full(k, t)], tol)
        vols.append(ConvexHull(np.asarray(P.vertices).T).volume)
    return (time.perf_counter() - t0) / len(C), np.asarray(vols)


def lp_loop(C: np.ndarray, D: np.ndarray, t: float) -> tuple[float, np.ndarray]:
    """(seconds per sample, support (N, M)) from one HiGHS LP per sample and direction."""
    from thumbopt.solvers._highs_single import HighsSingle

    hs = HighsSingle()
    N, n_out, n = C.shape
    k = n_out - 3
    G = np.concatenate([C[:, 3:], -C[:, 3:]], axis=1) if k and math.isfinite(t) else np.zeros((N, 0, n))
    h = np.full(G.shape[1], t)
    out = np.empty((N, D.shape[0]))
    t0 = time.perf_counter()
    for i in range(N):
        for q, d in enumerate(D):
            ans = hs.solve(d @ C[i, :3], G[i], h, np.zeros(n), np.ones(n))
            out[i, q] = ans.objective if ans.status == "optimal" else np.nan
    return (time.perf_counter() - t0) / N, out


def run(args) -> int:
    from thumbopt.forcesets import feasible_sets, grid_directions, lonlat_grid
    from thumbopt.specs import resolve_spec

    spec_path = Path(resolve_spec(args.spec, "study", key="--spec"))
    C = samples_C(spec_path, args.simulation, args.posture, args.samples)
    N = C.shape[0]
    t = args.torque_limit
    t0 = time.perf_counter()
    feasible_sets(C[:10], t)  # loads (or compiles) the kernels; imports the LP engine
    first = time.perf_counter() - t0
    with one_core() as core:
        wall, cpu, fs = _best(lambda: feasible_sets(C, t), args.repeat)
        wall_sets, _, _ = _best(lambda: feasible_sets(C, t, chebyshev=False), args.repeat)
        lon, lat = lonlat_grid(args.lp_step_deg)
        D = grid_directions(lon, lat)
        wall_map, _, _ = _best(lambda: (fs.support(D), fs.cone_max(D)), 1)
    status = {str(w): int((fs.status == w).sum()) for w in np.unique(fs.status)}
    out: dict = {
        "spec": str(spec_path),
        "simulation": args.simulation,
        "posture": args.posture,
        "samples": N,
        "torque_limit_Nm": None if math.isinf(t) else t,
        "torque_rows": C.shape[1] - 3,
        "pinned_core": core,
        "first_call_seconds": first,
        "seconds": wall,
        "cpu_seconds": cpu,
        "seconds_without_chebyshev": wall_sets,
        "microseconds_per_set": 1e6 * wall / N,
        "target_seconds": TARGET_S,
        "meets_target": (wall <= TARGET_S) if N >= TARGET_SAMPLES else None,
        "status": status,
        "mean_vertices": float(fs.n_vertices.mean()),
        "mean_facets": float(fs.n_facets.mean()),
        "chebyshev_certified": int(fs.chebyshev_certified.sum()),
        "rebuilt_by_brute_force": int(fs.rebuilt.sum()),
        "map_directions": int(D.shape[0]),
        "map_seconds_support_and_cone": wall_map,
    }
    k = min(args.pycapacity_subsample, N)
    pyc = pycapacity_sets(C[:k], t, args.pycapacity_tol)
    if pyc is None:
        out["pycapacity"] = "not installed (pip install pycapacity to include it)"
    else:
        per, vols = pyc
        from importlib import metadata

        rel = np.abs(vols - fs.volume_N3[:k]) / fs.volume_N3[:k]
        out["pycapacity"] = {
            "version": metadata.version("pycapacity"),
            "tol_N": args.pycapacity_tol,
            "sets": k,
            "seconds_per_set": per,
            "seconds_extrapolated": per * N,
            "ratio_to_thumbopt": per * N / wall,
            "max_relative_volume_difference": float(rel.max()),
        }
    k = min(args.lp_subsample, N)
    per, sup = lp_loop(C[:k], D, t)
    ours = fs.support(D)[:k]
    out["lp_loop"] = {
        "solver": "highspy, one LP per direction",
        "samples": k,
        "directions": int(D.shape[0]),
        "seconds_per_sample": per,
        "seconds_extrapolated": per * N,
        "ratio_to_thumbopt": per * N / wall,
        "max_abs_support_difference_N": float(np.nanmax(np.abs(sup - ours))),
    }
    out["machine"] = machine_info()
    if args.json:
        print(json.dumps(out, indent=2, default=str))
        return 0
    print(
        f"feasible force sets: {N} samples of simulation {args.simulation}, {args.posture} pinch "
        f"({out['torque_rows']} limited torque row(s), t = {t:g} N m), on "
        + (f"core {core} only" if core is not None else "this process (could not pin a core)")
    )
    print(
        f"  exact sets (vertices, facets, volume, Chebyshev ball): {wall:.3f} s wall ({cpu:.3f} s CPU) = "
        f"{out['microseconds_per_set']:.0f} us per set; without the Chebyshev LPs {wall_sets:.3f} s; "
        f"best of {args.repeat}; first call {first:.2f} s (kernel load or compile)"
    )
    verdict = {True: "met", False: "NOT met", None: f"not judged (it is for {TARGET_SAMPLES} samples)"}[
        out["meets_target"]
    ]
    print(
        f"  target <= {TARGET_S:.0f} s for {TARGET_SAMPLES} sets: {verdict}; status {status}; "
        f"{out['mean_vertices']:.1f} vertices and {out['mean_facets']:.1f} facets per set on average; "
        f"{out['rebuilt_by_brute_force']} rebuilt by brute force (failed the closed-surface certificate)"
    )
    print(f"  maps: support and cone maximum in {D.shape[0]} directions for all {N} sets: {wall_map:.3f} s")
    if isinstance(out["pycapacity"], dict):
        p = out["pycapacity"]
        print(
            f"  pycapacity {p['version']} force_polytope (tol {p['tol_N']:g} N): {1e3 * p['seconds_per_set']:.1f} ms per set "
            f"on {p['sets']} sets -> {p['seconds_extrapolated']:.0f} s for {N} (extrapolated) = "
            f"{p['ratio_to_thumbopt']:.0f}x ours; volumes agree within {p['max_relative_volume_difference']:.1e} (relative)"
        )
    else:
        print(f"  pycapacity: {out['pycapacity']}")
    lp = out["lp_loop"]
    print(
        f"  per-direction LP loop ({lp['directions']} directions, support only): {lp['seconds_per_sample']:.2f} s per sample "
        f"on {lp['samples']} -> {lp['seconds_extrapolated']:.0f} s for {N} (extrapolated) = {lp['ratio_to_thumbopt']:.0f}x ours; "
        f"max |difference| {lp['max_abs_support_difference_N']:.1e} N"
    )
    m = out["machine"]
    print(
        f"  machine: {m['cpu']}, {m['cores']} cores, load average {m['loadavg_1_5_15']} (timings are noisy under load)"
    )
    return 0
