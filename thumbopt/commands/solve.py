"""``thumbopt solve`` and ``thumbopt compare``: solve task specs on one posture of the model.

``thumbopt solve PROBLEM.toml [--model PATH] --posture lateral|opposition
--direction palmar|dorsal|distal|medial|lateral [--solver NAME|all] [--format table|json]``
(``ulnar``/``radial`` are accepted for medial/lateral). With ``--solver all`` there is one row per
registered backend that can solve the problem (the others are named on stderr). JSON is a list
of objects with the keys ``solver``, ``status``, ``objective``, ``activations`` (muscle ->
value), ``force_N`` ([x, y, z] in the tip frame), ``torque_Nm`` (list, in the order of
``torque_names``), ``primal_residual``, ``dual_residual``, ``gap``, ``seconds``, and also
``certified`` (thumbopt's own verdict, ``is_optimal(1e-6)``), ``torque_names``, ``problem``,
``posture``, ``direction``. Non-finite numbers are ``null``.

``thumbopt compare PROBLEM.toml PROBLEM.toml ... --posture ... --direction ... [--solver NAME]``
shows the activation patterns of several tasks side by side (JSON: one object per problem, keys
as above).
"""

from __future__ import annotations

import json
import math
import sys
import warnings
from pathlib import Path

import numpy as np

from thumbopt.errors import InputError
from thumbopt.model import load_model
from thumbopt.model.constants import DIRECTION_NAMES, POSTURES_ANATOMICAL_DEG

# The problem and solver layers (and CVXPY with them) are imported by the handlers, not here:
# building the parser for any command (`thumbopt model show`, `--help`) should not pay for them.

POSTURES = tuple(POSTURES_ANATOMICAL_DEG)  # the model's named postures (seed Table 1)
CERTIFY_EPS = 1e-6
#: Registry names that are aliases of another entry (left out of ``--solver all``).
ALIASES = ("cvxpy",)
#: What `--help` says the default is (a test keeps it equal to thumbopt.problems.DEFAULT_SOLVER).
_DEFAULT_SOLVER_HELP = "cvxpy:CLARABEL"


def _load_model(path: str | None):
    return load_model(path)


def problem_path(name: str) -> Path:
    """A spec path as given, or a shipped problem by name (``max_force``, ``max_force.toml``)."""
    from thumbopt.specs import resolve_spec

    return resolve_spec(name, "problem", key="PROBLEM")


def model_task_data(model, posture: str, direction: str):
    """TaskData (N = 1) for ``model`` at a named posture and direction."""
    from thumbopt.problems import TaskData

    q = np.asarray(model.posture(posture), dtype=float)
    C = model.c_matrix(q[None, :])
    return TaskData.build(
        C,
        output_names=tuple(model.output_names),
        muscle_names=tuple(model.muscle_names),
        max_force_N=np.asarray(model.max_force_N, dtype=float),
        pcsa_cm2=np.asarray(model.pcsa_cm2, dtype=float),
        direction=direction,
    )


def _num(v) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def solution_record(sol, i: int = 0) -> dict:
    """The JSON object of sample ``i`` of a SolutionBatch."""
    return {
        "solver": sol.solver,
        "status": str(sol.status[i]),
        "objective": _num(sol.objective[i]),
        "activations": {m: _num(a) for m, a in zip(sol.muscle_names, sol.activations[i], strict=True)},
        "force_N": [_num(f) for f in sol.force_N[i]],
        "torque_Nm": [_num(t) for t in sol.torque_Nm[i]],
        "torque_names": list(sol.torque_names),
        "primal_residual": _num(sol.primal_residual[i]),
        "dual_residual": _num(sol.dual_residual[i]),
        "gap": _num(sol.gap[i]),
        "seconds": _num(sol.seconds[i]),
        "certified": bool(sol.is_optimal(CERTIFY_EPS)[i]),
    }


def _solver_names(requested: str, compiled) -> tuple[list[str], list[str]]:
    if requested != "all":
        return [requested], []
    from thumbopt.problems import unsupported_reason
    from thumbopt.solvers import available_backends

    names, skipped = [], []
    for name in available_backends():
        if name in ALIASES:
            continue
        reason = unsupported_reason(name, compiled)
        if reason is None:
            names.append(name)
        else:
            skipped.append(f"{name}: {reason}")
    return names, skipped


def _fmt(v, spec: str) -> str:
    if v is None:
        return "-"
    s = format(v, spec)
    if "-" in s and float(s) == 0.0:  # "-0.000" from a tiny negative interior-point value
        s = s.replace("-", " ", 1)
    return s


def _solve_records(path: Path, args) -> tuple[str, list[dict], list[str]]:
    from thumbopt.problems import compile_problem, load_spec, solve

    spec = load_spec(path)
    model = _load_model(args.model)
    data = model_task_data(model, args.posture, args.direction)
    compiled = compile_problem(spec, data.output_names, data.muscle_names)
    names, notes = _solver_names(args.solver, compiled)
    records = []
    for name in names:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            sol = solve(compiled, data, solver=name)
        rec = solution_record(sol)
        rec.update(problem=spec.name, posture=args.posture, direction=data.direction_name)
        records.append(rec)
        notes.extend(f"{name}: {w}" for w in sol.warnings)
        notes.extend(f"{name}: {w.message}" for w in caught if str(w.message) not in " ".join(sol.warnings))
    return spec.name, records, notes


def _print_notes(notes: list[str]) -> None:
    for n in dict.fromkeys(notes):
        print(f"note: {n}", file=sys.stderr)


def _default_solver(args) -> None:
    if args.solver is None:
        from thumbopt.problems import DEFAULT_SOLVER

        args.solver = DEFAULT_SOLVER


def run_solve(args) -> int:
    _default_solver(args)
    name, records, notes = _solve_records(problem_path(args.problem), args)
    if args.format == "json":
        print(json.dumps(records, indent=2))
        _print_notes(notes)
        return 0
    muscles = list(records[0]["activations"]) if records else []
    tnames = records[0]["torque_names"] if records else []
    print(f"{name}   posture {args.posture}   direction {records[0]['direction'] if records else args.direction}")
    head = (
        f"{'solver':<16} {'status':<15} {'objective':>11} "
        + " ".join(f"{m:>5}" for m in muscles)
        + f" {'force_N (x, y, z)':>26} "
        + " ".join(f"{t + '_Nm':>11}" for t in tnames)
        + f" {'primal':>8} {'dual':>8} {'gap':>8} {'ms':>7} certified"
    )
    print(head)
    for r in records:
        acts = " ".join(_fmt(v, "5.3f") for v in r["activations"].values())
        force = ", ".join(_fmt(v, "7.3f") for v in r["force_N"])
        torques = " ".join(_fmt(v, "11.5f") for v in r["torque_Nm"])
        ms = None if r["seconds"] is None else 1e3 * r["seconds"]
        print(
            f"{r['solver']:<16} {r['status']:<15} {_fmt(r['objective'], '11.5g')} {acts} {force:>26} {torques} "
            f"{_fmt(r['primal_residual'], '8.1e')} {_fmt(r['dual_residual'], '8.1e')} {_fmt(r['gap'], '8.1e')} "
            f"{_fmt(ms, '7.2f')} {'yes' if r['certified'] else 'NO'}"
        )
    _print_notes(notes)
    return 0


def run_compare(args) -> int:
    _default_solver(args)
    if args.solver == "all":
        raise InputError("compare takes one solver", key="--solver")
    rows, notes = [], []
    for p in args.problems:
        _name, records, n = _solve_records(problem_path(p), args)
        rows.extend(records)
        notes.extend(n)
    if args.format == "json":
        print(json.dumps(rows, indent=2))
        _print_notes(notes)
        return 0
    width = max(12, *(len(r["problem"]) for r in rows))
    print(f"posture {args.posture}   direction {rows[0]['direction']}   solver {args.solver}")
    print(f"{'':<16}" + "".join(f"{r['problem']:>{width + 2}}" for r in rows))
    print(f"{'status':<16}" + "".join(f"{r['status']:>{width + 2}}" for r in rows))
    print(f"{'certified':<16}" + "".join(f"{'yes' if r['certified'] else 'NO':>{width + 2}}" for r in rows))
    print(f"{'objective':<16}" + "".join(f"{_fmt(r['objective'], '.5g'):>{width + 2}}" for r in rows))
    for m in rows[0]["activations"]:
        print(f"{'a.' + m:<16}" + "".join(f"{_fmt(r['activations'][m], '.4f'):>{width + 2}}" for r in rows))
    for j, axis in enumerate("xyz"):
        print(f"{'force_' + axis + '_N':<16}" + "".join(f"{_fmt(r['force_N'][j], '.4f'):>{width + 2}}" for r in rows))
    for j, t in enumerate(rows[0]["torque_names"]):
        print(f"{t + '_Nm':<16}" + "".join(f"{_fmt(r['torque_Nm'][j], '.5f'):>{width + 2}}" for r in rows))
    _print_notes(notes)
    return 0


def _common(p) -> None:
    p.add_argument("--model", default=None, help="model file (.toml or .osim); default: the embedded model")
    p.add_argument("--posture", required=True, choices=POSTURES, help="named posture of the model (seed Table 1)")
    p.add_argument("--direction", required=True, choices=DIRECTION_NAMES, help="tip-force direction")
    p.add_argument("--format", default="table", choices=("table", "json"))


def register(sub) -> None:
    p = sub.add_parser("solve", help="solve a task spec at a posture and direction with one or all solvers")
    p.add_argument("problem", metavar="PROBLEM.toml", help="problem spec file (or a shipped name, e.g. max_force)")
    _common(p)
    p.add_argument(
        "--solver",
        default=None,
        help=f"backend name or 'all' (default: {_DEFAULT_SOLVER_HELP}; see available_backends())",
    )
    p.set_defaults(func=run_solve)

    c = sub.add_parser("compare", help="activation patterns of several task specs side by side")
    c.add_argument("problems", metavar="PROBLEM.toml", nargs="+", help="problem spec files (or shipped names)")
    _common(c)
    c.add_argument("--solver", default=None, help=f"backend name (default: {_DEFAULT_SOLVER_HELP})")
    c.set_defaults(func=run_compare)
