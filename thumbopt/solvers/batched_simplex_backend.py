"""Backend ``batched-simplex``: LP specs solved by the batched exact LP engine.

A thin plug-in over :func:`thumbopt.solvers.batched_simplex.solve_standard_lp`. It uses the
problem layer's contract (``docs/solvers.md``): ``problem.is_lp``, ``problem.standard_lp(data)``
(a :class:`~thumbopt.solvers.base.StandardLP`) and ``problem.solution_from_lp(data, x, y, *,
solver, status, seconds, warnings, fallbacks, lp)`` (a :class:`~thumbopt.solvers.base.SolutionBatch`,
with the certificate recomputed by thumbopt from the original data). A QP, a conic spec or
anything else that is not an LP is refused with a :class:`~thumbopt.errors.SolverError` that
names this backend and the reason.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from thumbopt.errors import SolverError
from thumbopt.solvers.base import SolutionBatch, register_backend
from thumbopt.solvers.batched_simplex import solve_standard_lp

NAME = "batched-simplex"


class BatchedSimplexBackend:
    """The batched exact LP engine as a registry backend.

    Parameters (stored, nothing else happens in the constructor)
    ----------
    chunk_size, tol, fallback, workers, method : passed to :func:`solve_standard_lp`
        (``None`` chunk size: the engine's default).
    """

    name = NAME

    def __init__(
        self,
        chunk_size: int | None = None,
        tol: float = 1e-9,
        fallback: bool = True,
        workers: int = 1,
        method: str = "auto",
    ) -> None:
        self.chunk_size = chunk_size
        self.tol = tol
        self.fallback = fallback
        self.workers = workers
        self.method = method

    def unsupported_reason(self, problem: Any) -> str | None:
        """None for an LP spec; otherwise why this backend cannot solve ``problem``."""
        label = _label(problem)
        if not getattr(problem, "is_lp", False):
            kind = getattr(problem, "kind", None) or type(problem).__name__
            why = getattr(problem, "reason", None)
            return f"{NAME} solves linear programs only; {label} is {kind}" + (f": {why}" if why else "")
        missing = [m for m in ("standard_lp", "solution_from_lp") if not callable(getattr(problem, m, None))]
        if missing:
            return f"{label} does not provide {', '.join(missing)} (the problem layer's LP contract)"
        return None

    def solve_batch(self, problem: Any, data: Any) -> SolutionBatch:
        """Solve every sample of ``data``; per-sample trouble is a status, never an exception."""
        reason = self.unsupported_reason(problem)
        if reason is not None:
            raise SolverError(f"{NAME}: {reason}")
        lp = problem.standard_lp(data)
        res = solve_standard_lp(
            lp, chunk_size=self.chunk_size, tol=self.tol, fallback=self.fallback, workers=self.workers, method=self.method
        )
        warnings = []
        if res.fallbacks:
            warnings.append(
                f"{NAME}: {res.fallbacks} of {res.N} samples did not certify from the engine and were re-solved by highspy"
            )
        n_uncert = int(np.sum(~res.certified))
        if n_uncert:
            warnings.append(f"{NAME}: {n_uncert} of {res.N} samples have no certified answer (see their status)")
        seconds = res.seconds / max(res.N, 1)
        return problem.solution_from_lp(
            data,
            res.x,
            res.y,
            solver=NAME,
            status=res.status,
            seconds=seconds,
            warnings=tuple(warnings),
            fallbacks=res.fallbacks,
            lp=lp,
            certificate=(res.primal_residual, res.dual_residual, res.gap),  # lp_certificate on this lp, x, y
        )


def _label(problem: Any) -> str:
    spec = getattr(problem, "spec", None)
    name = getattr(spec, "name", None)
    return repr(name) if name else f"the {type(problem).__name__}"


def register() -> None:
    """Register ``batched-simplex`` (factory: :class:`BatchedSimplexBackend` with its options)."""
    register_backend(NAME, lambda **options: BatchedSimplexBackend(**options))
