"""The one solve path: a task on a batch, with a named backend, for one sample and a study alike.

:func:`solve` compiles the spec (cached), checks that the backend can take it, fills targets that
have no value yet (a fixed number, or a fraction of the reference spec's maximum solved on the
same samples), lowers the batch to the standard arrays of the backend's form
(:mod:`thumbopt.solvers.contract`), calls the backend, and certifies and assembles its answer
(:mod:`thumbopt.problems.assemble`). Samples whose reference maximum is not certified optimal
are not solved (status ``not_solved``, with a warning); the rest of the batch is.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace

import numpy as np

from thumbopt import timing
from thumbopt.errors import SolverError
from thumbopt.problems.assemble import from_activations, from_arrays
from thumbopt.problems.compiled import CompiledProblem, compile_problem
from thumbopt.problems.data import TaskData
from thumbopt.problems.spec import FixedTarget, FractionOfMax, ProblemSpec
from thumbopt.solvers.base import SolutionBatch, get_backend
from thumbopt.solvers.contract import Backend, DPPSolver, LPSolver, QPSolver, form_for

DEFAULT_SOLVER = "cvxpy:CLARABEL"
#: Backends tried, in order, for the reference maximum of a fraction target (the first
#: registered one that can solve the reference is used, whatever backend solves the task itself,
#: so every solver compared on a task gets the same targets).
REFERENCE_SOLVERS = ("batched-simplex", "highspy", "clarabel", DEFAULT_SOLVER)
#: Certificate tolerance a reference maximum must meet before a fraction of it is used.
REFERENCE_EPS = 1e-6


def _as_compiled(problem, data: TaskData) -> CompiledProblem:
    if isinstance(problem, CompiledProblem):
        return problem
    spec = getattr(problem, "spec", problem)
    if not isinstance(spec, ProblemSpec):
        raise TypeError(f"expected a ProblemSpec, a task or a CompiledProblem, got {type(problem).__name__}")
    return compile_problem(spec, data.output_names, data.muscle_names)


def unsupported_reason(backend: Backend | str, problem: CompiledProblem) -> str | None:
    """None if ``backend`` (an object or a registry name) can solve ``problem``, else why not: the
    backend's own reason, or that it has no entry point for the problem's kind."""
    if isinstance(backend, str):
        backend = get_backend(backend)
    reason = backend.unsupported_reason(problem.info)
    if reason is None and form_for(backend, problem.kind) is None:
        reason = f"{backend.name} has no entry point for a {problem.kind} problem ({problem.spec.name!r})"
    return reason


def _solve_with(problem: CompiledProblem, data: TaskData, backend: Backend) -> SolutionBatch:
    """Lower ``data`` to the backend's form, call it, certify and assemble (targets already set)."""
    form = form_for(backend, problem.kind)  # the isinstance checks below hold for that form
    if form == "dpp" and isinstance(backend, DPPSolver):
        return from_activations(problem, data, backend.solve_dpp(problem.dpp_batch(data)), solver=backend.name)
    if form == "lp" and isinstance(backend, LPSolver):
        with timing.phase("lowering"):
            lowered = problem.lowered(data)
            lp = lowered.standard_lp()
        lp_answer = backend.solve_lp(lp)
        with timing.phase("assembly"):
            return from_arrays(problem, data, lowered, lp, lp_answer, solver=backend.name)
    if form == "qp" and isinstance(backend, QPSolver):
        with timing.phase("lowering"):
            lowered = problem.lowered(data)
            qp = lowered.standard_qp()
        qp_answer = backend.solve_qp(qp)
        with timing.phase("assembly"):
            return from_arrays(problem, data, lowered, qp, qp_answer, solver=backend.name)
    raise SolverError(f"backend {backend.name!r} cannot solve {problem.spec.name!r} ({problem.kind})")


def _reference_backend(ref: CompiledProblem) -> Backend:
    for name in REFERENCE_SOLVERS:
        try:
            backend = get_backend(name)  # (imports only that backend's module)
        except SolverError:  # not registered on this machine
            continue
        if unsupported_reason(backend, ref) is None:
            return backend
    raise SolverError(f"no registered backend can solve the reference {ref.spec.name!r}")


def reference_solver(ref: CompiledProblem) -> str:
    """The backend that solves ``ref`` as the reference of fraction targets: the first of
    :data:`REFERENCE_SOLVERS` that is registered and can solve it (SolverError if none)."""
    return _reference_backend(ref).name


def resolve_targets(
    problem: CompiledProblem, data: TaskData, references: Mapping[ProblemSpec, SolutionBatch] | None = None
):
    """``(data, warnings)`` with every target of ``problem`` given a value per sample.

    A fraction target solves its reference spec on the same samples (same C, same direction)
    with the first of :data:`REFERENCE_SOLVERS` that can, unless ``references`` holds that spec's
    answer on exactly these samples already (a study solves each reference once per task and
    hands it to every problem that needs it); samples whose reference is not certified optimal
    (``is_optimal(REFERENCE_EPS)``) get NaN.
    """
    values: dict[str, np.ndarray] = {}
    warnings: list[str] = []
    for name, target in problem.spec.targets:
        if name in data.targets:
            continue
        if isinstance(target, FixedTarget):
            values[name] = np.full(data.N, target.value)
        elif isinstance(target, FractionOfMax):
            ref_sol = (references or {}).get(target.reference)
            if ref_sol is None:
                ref = compile_problem(target.reference, data.output_names, data.muscle_names)
                ref_sol = _solve_with(ref, data, _reference_backend(ref))
            elif ref_sol.N != data.N:
                raise SolverError(
                    f"the reference answer of {target.reference.name!r} has {ref_sol.N} samples, the batch {data.N}"
                )
            ok = ref_sol.is_optimal(REFERENCE_EPS)
            values[name] = np.where(ok, target.fraction * ref_sol.objective, np.nan)
            if not ok.all():
                warnings.append(
                    f"{int((~ok).sum())} of {data.N} samples: the reference {target.reference.name!r} for target "
                    f"{name!r} was not certified optimal ({ref_sol.solver}); those samples were not solved"
                )
    return (data.with_targets(**values) if values else data), warnings


def solve(problem, data: TaskData, solver: str = DEFAULT_SOLVER, **options) -> SolutionBatch:
    """Solve ``problem`` (a ProblemSpec, a task from :mod:`thumbopt.problems.tasks`, or a
    CompiledProblem) on every sample of ``data`` with backend ``solver``.

    Raises :class:`~thumbopt.errors.SolverError` only for what concerns the whole batch (unknown
    backend, a backend that cannot solve this kind of problem); a sample that fails is a status.
    """
    compiled = _as_compiled(problem, data)
    backend = get_backend(solver, **options)
    reason = unsupported_reason(backend, compiled)
    if reason is not None:
        raise SolverError(f"backend {backend.name!r} cannot solve {compiled.spec.name!r}: {reason}")
    data, warnings = resolve_targets(compiled, data)
    ok = np.ones(data.N, dtype=bool)
    for name in compiled.spec.target_names:
        ok &= np.isfinite(data.targets[name])
    if ok.all():
        sol = _solve_with(compiled, data, backend)
    elif ok.any():
        sol = _solve_with(compiled, data.take(ok), backend).where(ok)
    else:
        sol = SolutionBatch.not_solved(
            data.N, solver=backend.name, muscle_names=compiled.muscle_names, torque_names=compiled.torque_names
        )
    return replace(sol, warnings=tuple(sol.warnings) + tuple(warnings)) if warnings else sol
