"""From a backend's answer to a :class:`~thumbopt.solvers.base.SolutionBatch`: certify, assemble.

Whatever the backend, thumbopt recomputes the certificate itself from the original data (the
standard arrays the backend received, or, for the CVXPY path, the lowering of the same batch),
the objective in the spec's sense from the primal point, and the tip wrench from C:

- :func:`from_arrays`: an :class:`~thumbopt.solvers.contract.LPAnswer` to a
  :class:`~thumbopt.solvers.base.StandardLP`, certified with ``lp_certificate``, or a
  :class:`~thumbopt.solvers.contract.QPAnswer` to a :class:`~thumbopt.solvers.qp.StandardQP`,
  certified with ``qp_certificate`` (an LP spec in QP form has P = 0, where it is the LP
  certificate); a certificate the backend computed on the same arrays is used as it is;
- :func:`from_activations`: an :class:`~thumbopt.solvers.contract.ActivationAnswer` (CVXPY):
  the epigraph variables are completed from the activations and the multipliers reconstructed;
  a conic spec gets its constraints evaluated in numpy and no dual residual or gap (NaN: never
  ``is_optimal``).

Samples whose status has no point (infeasible, unbounded, failed, not_solved) get NaN values and
inf residuals; ``optimal``, ``inaccurate`` and ``iteration_limit`` points are reported and
certified as they are.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from thumbopt.errors import SolverError
from thumbopt.problems.compiled import CompiledProblem
from thumbopt.problems.data import TaskData
from thumbopt.problems.evaluate import constraint_violations, evaluate
from thumbopt.problems.lowering import Lowered
from thumbopt.solvers.base import SolutionBatch, StandardLP, lp_certificate
from thumbopt.solvers.contract import ActivationAnswer, LPAnswer, QPAnswer, status_words
from thumbopt.solvers.qp import StandardQP, qp_certificate, reconstruct_multipliers

#: Statuses whose primal point is reported (and certified); others get NaN rows.
HAS_POINT = ("optimal", "inaccurate", "iteration_limit")


def _shape(name: str, a, shape: tuple[int, ...], solver: str) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.shape != shape:
        raise SolverError(f"backend {solver!r} returned {name} of shape {arr.shape}, expected {shape}")
    return arr


def _has_point(status: np.ndarray) -> np.ndarray:
    """(N,) bool: the status words in :data:`HAS_POINT` (one comparison when every row has the
    first row's word, as when a whole batch is optimal)."""
    if status.size and bool((status == status[0]).all()):
        return np.full(status.shape, str(status[0]) in HAS_POINT)
    return np.isin(status, HAS_POINT)


def _batch(
    problem: CompiledProblem,
    data: TaskData,
    activations,
    objective,
    certificate,
    *,
    solver: str,
    status,
    seconds,
    warnings,
    fallbacks,
) -> SolutionBatch:
    status = status_words(status, data.N)
    has = _has_point(status) & np.isfinite(activations).all(axis=1)
    every = bool(has.all())  # (then the arrays are kept as they are: no copies)
    a = np.asarray(activations, dtype=float) if every else np.where(has[:, None], activations, np.nan)
    with np.errstate(invalid="ignore", over="ignore"):
        wrench = np.einsum("nkm,nm->nk", data.C, a)
    primal, dual, gap = (np.asarray(c, dtype=float) if every else np.array(c, dtype=float) for c in certificate)
    if not every:
        for arr in (primal, dual, gap):
            arr[~has] = np.inf
    return SolutionBatch(
        solver=solver,
        status=status,
        objective=np.asarray(objective, dtype=float) if every else np.where(has, objective, np.nan),
        activations=a,
        force_N=wrench[:, :3],
        torque_Nm=wrench[:, 3:],
        primal_residual=primal,
        dual_residual=dual,
        gap=gap,
        seconds=np.broadcast_to(np.asarray(seconds, dtype=float), (data.N,)).copy(),
        muscle_names=problem.muscle_names,
        torque_names=problem.torque_names,
        fallbacks=int(fallbacks),
        warnings=tuple(warnings),
    )


def from_arrays(
    problem: CompiledProblem,
    data: TaskData,
    lowered: Lowered,
    arrays: StandardLP | StandardQP,
    answer: LPAnswer | QPAnswer,
    *,
    solver: str,
) -> SolutionBatch:
    """The SolutionBatch of an LP or QP answer (``arrays``: what the backend received)."""
    x = _shape("x", answer.x, (arrays.N, arrays.n), solver)
    if answer.certificate is not None:
        certificate = tuple(_shape("a certificate", c, (arrays.N,), solver) for c in answer.certificate)
    elif isinstance(arrays, StandardLP):
        y = answer.y if answer.y is not None else reconstruct_multipliers(_as_qp(arrays), x)[0]
        certificate = lp_certificate(arrays, x, _shape("y", y, (arrays.N, arrays.m), solver))
    else:
        nu_given = answer.nu if isinstance(answer, QPAnswer) else None
        if answer.y is None or nu_given is None:
            y, nu = reconstruct_multipliers(arrays, x)
        else:
            y, nu = answer.y, nu_given
        certificate = qp_certificate(
            arrays, x, _shape("y", y, (arrays.N, arrays.m), solver), _shape("nu", nu, (arrays.N, arrays.p), solver)
        )
    return _batch(
        problem,
        data,
        x[:, : problem.shape.n_muscles],
        lowered.objective_value(x),
        certificate,
        solver=solver,
        status=answer.status,
        seconds=answer.seconds,
        warnings=answer.warnings,
        fallbacks=answer.fallbacks,
    )


def from_activations(
    problem: CompiledProblem, data: TaskData, answer: ActivationAnswer, *, solver: str
) -> SolutionBatch:
    """The SolutionBatch of activations alone (N, n_muscles), e.g. from the CVXPY backend."""
    a = _shape("activations", answer.activations, (data.N, problem.shape.n_muscles), solver)
    common: dict[str, Any] = dict(
        solver=solver,
        status=answer.status,
        seconds=answer.seconds,
        warnings=answer.warnings,
        fallbacks=answer.fallbacks,
    )
    if problem.kind == "conic":
        primal = constraint_violations(problem.spec, problem.shape, data, a)
        objective = evaluate(problem.spec.objective, problem.spec, problem.shape, data, a)[:, 0]
        nan = np.full(data.N, np.nan)
        return _batch(problem, data, a, objective, (primal, nan, nan), **common)
    lw = problem.lowered(data)
    has = _has_point(answer.status) & np.isfinite(a).all(axis=1)
    x = np.full((data.N, lw.n), np.nan)
    if has.any():
        x[has] = lw.complete_x(a[has]) if lw.n > problem.shape.n_muscles else a[has]
    qp = lw.standard_qp()
    y, nu = reconstruct_multipliers(qp, x)
    return _batch(problem, data, a, lw.objective_value(x), qp_certificate(qp, x, y, nu), **common)


def _as_qp(lp: StandardLP) -> StandardQP:
    N, n = lp.N, lp.n
    return StandardQP(np.zeros((N, n, n)), -lp.c, lp.G, lp.h, np.zeros((N, 0, n)), np.zeros((N, 0)), lp.lb, lp.ub)
