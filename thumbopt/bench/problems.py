"""``thumbopt bench problems``: per-solve cost of the compiled DPP path against a per-sample rebuild.

Both are measured in the same run, on the same samples, with the same CVXPY solver:

- compiled: the problem is compiled once (:func:`compile_problem`); each sample assigns the
  ``cp.Parameter`` values and calls ``Problem.solve`` (CVXPY reuses its DPP canonicalization);
- rebuild: each sample builds a new ``cp.Problem`` from the spec with that sample's numbers as
  constants (:func:`build_cvxpy` in constant mode) and solves it.

The direct backends (``highspy``, ``clarabel``) are timed too, for reference. The data are
synthetic C matrices (:mod:`thumbopt.problems.synthetic`): solver cost does not depend on which
thumb produced the numbers. Reported: mean wall time per solve over the samples (best of
``--rounds`` rounds) and the ratio rebuild / compiled.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from thumbopt.commands._args import integer
from thumbopt.machine import machine_info

DEFAULT_PROBLEM = "max_force"  # a shipped name (thumbopt.specs.resolve_spec)


def measure(
    problem_path: str | Path,
    samples: int = 200,
    solver: str = "CLARABEL",
    rounds: int = 2,
    direction: str = "palmar",
    seed: int = 0,
) -> dict:
    """Per-solve seconds of the compiled and rebuild paths (and direct backends), as a dict."""
    # imported here, not at module level: `thumbopt --help` should not pay for CVXPY
    from thumbopt.problems import compile_problem, load_spec, resolve_targets, solve, unsupported_reason
    from thumbopt.problems.cvx import build_cvxpy, sample_values
    from thumbopt.problems.synthetic import synthetic_task_data
    from thumbopt.solvers import available_backends
    from thumbopt.specs import resolve_spec

    spec = load_spec(resolve_spec(problem_path, "problem", key="--problem"))
    data = synthetic_task_data(samples, direction=direction, seed=seed)
    compiled = compile_problem(spec, data.output_names, data.muscle_names)
    data, _ = resolve_targets(compiled, data)
    prob = compiled.cvx.problem

    t0 = time.perf_counter()
    compiled.set_parameters(data, 0)
    prob.solve(solver=solver)  # first solve: DPP canonicalization, once
    first = time.perf_counter() - t0

    obj_c = np.empty(samples)
    obj_r = np.empty(samples)
    best_c = best_r = np.inf
    for _ in range(rounds):
        t0 = time.perf_counter()
        for i in range(samples):
            compiled.set_parameters(data, i)
            prob.solve(solver=solver)
            obj_c[i] = prob.value
        best_c = min(best_c, (time.perf_counter() - t0) / samples)
        t0 = time.perf_counter()
        for i in range(samples):
            fresh = build_cvxpy(spec, compiled.shape, values=sample_values(data, i)).problem
            fresh.solve(solver=solver)
            obj_r[i] = fresh.value
        best_r = min(best_r, (time.perf_counter() - t0) / samples)

    direct = {}
    for name in ("highspy", "clarabel"):
        if name in available_backends():
            if unsupported_reason(name, compiled) is None:
                t0 = time.perf_counter()
                sol = solve(compiled, data, solver=name)
                direct[name] = {
                    "seconds_per_solve": (time.perf_counter() - t0) / samples,
                    "certified": int(sol.is_optimal(1e-6).sum()),
                }
    with np.errstate(invalid="ignore", divide="ignore"):
        agree = float(np.nanmax(np.abs(obj_c - obj_r) / (1 + np.abs(obj_r))))
    return {
        "problem": spec.name,
        "kind": compiled.kind,
        "samples": samples,
        "solver": solver,
        "first_solve_seconds": first,
        "compiled_seconds_per_solve": best_c,
        "rebuild_seconds_per_solve": best_r,
        "ratio": best_r / best_c,
        "max_relative_objective_difference": agree,
        "direct": direct,
        "machine": _machine(),
    }


def _machine() -> str:
    m = machine_info()
    return f"{m['cpu']}, {m['cores']} cores, Python {m['python']}"


def run(args) -> int:
    r = measure(args.problem, samples=args.samples, solver=args.solver, rounds=args.rounds)
    print(
        f"problem {r['problem']} ({r['kind']}), {r['samples']} synthetic samples, CVXPY solver {r['solver']}, "
        f"best of {args.rounds} rounds; machine: {r['machine']}"
    )
    print(f"  first solve (DPP canonicalization)       {1e3 * r['first_solve_seconds']:8.2f} ms")
    print(f"  compiled DPP path, per solve             {1e3 * r['compiled_seconds_per_solve']:8.3f} ms")
    print(f"  new CVXPY Problem per sample, per solve  {1e3 * r['rebuild_seconds_per_solve']:8.3f} ms")
    print(f"  ratio rebuild / compiled                 {r['ratio']:8.2f} x")
    print(f"  objectives agree to                      {r['max_relative_objective_difference']:8.1e} (relative)")
    for name, d in r["direct"].items():
        print(
            f"  direct {name:<10} per solve (certified {d['certified']}/{r['samples']})"
            f"{1e3 * d['seconds_per_solve']:8.3f} ms"
        )
    return 0


def register(sub) -> None:
    p = sub.add_parser("problems", help="compiled DPP path against a new CVXPY Problem per sample")
    p.add_argument(
        "--problem", default=DEFAULT_PROBLEM, help="problem spec: a .toml path or a shipped name (default max_force)"
    )
    p.add_argument(
        "--samples",
        type=integer(1, 100_000, why="each sample is a CVXPY solve"),
        default=200,
        help="samples per round, 1..100000 (default 200)",
    )
    p.add_argument("--rounds", type=integer(1, 100), default=2, help="rounds, 1..100; the best is reported (default 2)")
    p.add_argument("--solver", default="CLARABEL", help="CVXPY solver for both paths (default CLARABEL)")
    p.set_defaults(func=run)
