"""Backend ``batched-qp``: QP specs solved by the batched QP engine.

A thin plug-in over :func:`thumbopt.solvers.batched_qp.solve_standard_qp`: all logic is in the
engine, which takes the standard arrays. It uses the problem layer's contract
(``docs/solvers.md``): ``problem.is_qp``, ``problem.standard_qp(data)`` (a
:class:`~thumbopt.solvers.qp.StandardQP`) and ``problem.solution_from_qp(data, x, y, nu, *,
solver, status, seconds, warnings, fallbacks, qp)`` (the certificate is recomputed there from
the original data). An LP, a conic spec or anything else that is not a QP is refused with a
:class:`~thumbopt.errors.SolverError` that names this backend and the reason.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from thumbopt.errors import SolverError
from thumbopt.solvers.base import SolutionBatch, register_backend
from thumbopt.solvers.batched_qp import DEFAULT_TOL, solve_standard_qp
from thumbopt.solvers.batched_qp.engine import NAME


class BatchedQPBackend:
    """The batched QP engine as a registry backend.

    Parameters (stored, nothing else happens in the constructor)
    ----------
    tol, fallback, workers, chunk_size : passed to :func:`solve_standard_qp`.
    """

    name = NAME

    def __init__(self, tol: float = DEFAULT_TOL, fallback: bool = True, workers: int = 1,
                 chunk_size: int | None = None) -> None:
        self.tol = tol
        self.fallback = fallback
        self.workers = workers
        self.chunk_size = chunk_size

    def unsupported_reason(self, problem: Any) -> str | None:
        """None for a QP spec; otherwise why this backend cannot solve ``problem``."""
        spec = getattr(problem, "spec", None)
        label = repr(spec.name) if getattr(spec, "name", None) else f"the {type(problem).__name__}"
        if not getattr(problem, "is_qp", False):
            kind = getattr(problem, "kind", None) or type(problem).__name__
            why = getattr(problem, "reason", None)
            return f"{NAME} solves quadratic programs only; {label} is {kind}" + (f": {why}" if why else "")
        missing = [m for m in ("standard_qp", "solution_from_qp") if not callable(getattr(problem, m, None))]
        if missing:
            return f"{label} does not provide {', '.join(missing)} (the problem layer's QP contract)"
        return None

    def solve_batch(self, problem: Any, data: Any) -> SolutionBatch:
        """Solve every sample of ``data``; per-sample trouble is a status, never an exception."""
        reason = self.unsupported_reason(problem)
        if reason is not None:
            raise SolverError(f"{NAME}: {reason}")
        qp = problem.standard_qp(data)
        options = {} if self.chunk_size is None else {"chunk_size": self.chunk_size}
        res = solve_standard_qp(qp, tol=self.tol, fallback=self.fallback, workers=self.workers, **options)
        warnings = []
        if res.fallbacks:
            warnings.append(f"{NAME}: {res.fallbacks} of {res.N} samples did not certify from the engine and were "
                            "re-solved by clarabel")
        n_uncert = int(np.sum(~res.certified))
        if n_uncert:
            warnings.append(f"{NAME}: {n_uncert} of {res.N} samples have no certified answer (see their status)")
        return problem.solution_from_qp(data, res.x, res.y, res.nu, solver=NAME, status=res.status,
                                        seconds=res.seconds / max(res.N, 1), warnings=tuple(warnings),
                                        fallbacks=res.fallbacks, qp=qp)


def register() -> None:
    """Register ``batched-qp`` (factory: :class:`BatchedQPBackend` with its options)."""
    register_backend(NAME, lambda **options: BatchedQPBackend(**options))
