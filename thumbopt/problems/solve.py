"""Solve a task on a batch with a named backend, resolving targets first.

:func:`solve` is the one entry point: it compiles the spec (cached), fills targets that have no
value yet (a fixed number, or a fraction of the reference spec's maximum solved on the same
samples), and hands the batch to the backend. Samples whose reference maximum is not certified
optimal are not solved (status ``not_solved``, with a warning); the rest of the batch is.
"""

from __future__ import annotations

import numpy as np

from thumbopt.errors import SolverError
from thumbopt.problems.compiled import CompiledProblem, compile_problem
from thumbopt.problems.data import TaskData
from thumbopt.problems.spec import FixedTarget, FractionOfMax, ProblemSpec
from thumbopt.solvers.base import SolutionBatch, available_backends, get_backend

DEFAULT_SOLVER = "cvxpy:CLARABEL"
#: Backends tried, in order, for the reference maximum of a fraction target (the first
#: registered one that can solve the reference is used, whatever backend solves the task itself,
#: so every solver compared on a task gets the same targets).
REFERENCE_SOLVERS = ("highspy", "clarabel", DEFAULT_SOLVER)
#: Certificate tolerance a reference maximum must meet before a fraction of it is used.
REFERENCE_EPS = 1e-6


def _as_compiled(problem, data: TaskData) -> CompiledProblem:
    if isinstance(problem, CompiledProblem):
        return problem
    spec = getattr(problem, "spec", problem)
    if not isinstance(spec, ProblemSpec):
        raise TypeError(f"expected a ProblemSpec, a task or a CompiledProblem, got {type(problem).__name__}")
    return compile_problem(spec, data.output_names, data.muscle_names)


def _reference_backend(ref: CompiledProblem):
    registered = available_backends()
    for name in REFERENCE_SOLVERS:
        if name in registered:
            backend = get_backend(name)
            if backend.unsupported_reason(ref) is None:
                return backend
    raise SolverError(f"no registered backend can solve the reference {ref.spec.name!r}")


def resolve_targets(problem: CompiledProblem, data: TaskData):
    """``(data, warnings)`` with every target of ``problem`` given a value per sample.

    A fraction target solves its reference spec with the first of :data:`REFERENCE_SOLVERS`
    that can; samples whose reference is not certified optimal (``is_optimal(REFERENCE_EPS)``)
    get NaN.
    """
    values: dict[str, np.ndarray] = {}
    warnings: list[str] = []
    for name, target in problem.spec.targets:
        if name in data.targets:
            continue
        if isinstance(target, FixedTarget):
            values[name] = np.full(data.N, target.value)
        elif isinstance(target, FractionOfMax):
            ref = compile_problem(target.reference, data.output_names, data.muscle_names)
            backend = _reference_backend(ref)
            ref_sol = backend.solve_batch(ref, data)
            ok = ref_sol.is_optimal(REFERENCE_EPS)
            values[name] = np.where(ok, target.fraction * ref_sol.objective, np.nan)
            if not ok.all():
                warnings.append(
                    f"{int((~ok).sum())} of {data.N} samples: the reference {target.reference.name!r} for target "
                    f"{name!r} was not certified optimal ({backend.name}); those samples were not solved"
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
    reason = backend.unsupported_reason(compiled)
    if reason is not None:
        raise SolverError(f"backend {backend.name!r} cannot solve {compiled.spec.name!r}: {reason}")
    data, warnings = resolve_targets(compiled, data)
    ok = np.ones(data.N, dtype=bool)
    for name in compiled.spec.target_names:
        ok &= np.isfinite(data.targets[name])
    if ok.all():
        sol = backend.solve_batch(compiled, data)
        return _with_warnings(sol, warnings) if warnings else sol
    if not ok.any():
        return _empty(compiled, data, backend.name, warnings)
    part = backend.solve_batch(compiled, data.take(ok))
    return _scatter(part, ok, compiled, data, warnings)


def _with_warnings(sol: SolutionBatch, warnings: list[str]) -> SolutionBatch:
    from dataclasses import replace

    return replace(sol, warnings=tuple(sol.warnings) + tuple(warnings))


def _empty(compiled: CompiledProblem, data: TaskData, solver: str, warnings) -> SolutionBatch:
    N, n_m, n_t = data.N, compiled.shape.n_muscles, compiled.shape.n_out - 3
    nan = np.full(N, np.nan)
    inf = np.full(N, np.inf)
    return SolutionBatch(
        solver=solver,
        status=np.full(N, "not_solved", dtype=object).astype(str),
        objective=nan,
        activations=np.full((N, n_m), np.nan),
        force_N=np.full((N, 3), np.nan),
        torque_Nm=np.full((N, n_t), np.nan),
        primal_residual=inf,
        dual_residual=inf.copy(),
        gap=inf.copy(),
        seconds=np.zeros(N),
        muscle_names=compiled.muscle_names,
        torque_names=compiled.torque_names,
        warnings=tuple(warnings),
    )


def _scatter(part: SolutionBatch, ok: np.ndarray, compiled, data, warnings) -> SolutionBatch:
    from dataclasses import replace

    full = _empty(compiled, data, part.solver, tuple(part.warnings) + tuple(warnings))
    arrays = {}
    for name in ("status", "objective", "activations", "force_N", "torque_Nm", "primal_residual",
                 "dual_residual", "gap", "seconds"):
        arr = getattr(full, name).astype(object if name == "status" else float)
        arr[ok] = getattr(part, name)
        arrays[name] = arr.astype(str) if name == "status" else arr
    return replace(full, fallbacks=part.fallbacks, **arrays)
