"""Backend ``batched-simplex``: LP specs solved by the batched exact LP engine.

A thin :class:`~thumbopt.solvers.contract.LPSolver` over the engine's
``solve_standard_lp(lp, ...) -> BatchedLPResult`` (:mod:`thumbopt.solvers.batched_simplex`):
``solve_lp(lp: StandardLP) -> LPAnswer``, with the engine's certificate (computed with
:func:`~thumbopt.solvers.base.lp_certificate` on exactly these arrays) passed along, so the problem
layer does not recompute it. A QP, a conic spec or anything else that is not an LP is refused by
:meth:`BatchedSimplexBackend.unsupported_reason`, which names this backend and the reason.
"""

from __future__ import annotations

import numpy as np

from thumbopt.errors import SolverError
from thumbopt.solvers.base import StandardLP, register_backend
from thumbopt.solvers.batched_simplex import solve_standard_lp
from thumbopt.solvers.contract import LPAnswer, ProblemInfo

NAME = "batched-simplex"


class BatchedSimplexBackend:
    """The batched exact LP engine as a registry backend.

    Parameters (stored, nothing else happens in the constructor)
    ----------
    chunk_size, tol, fallback, workers, method, refine : passed to ``solve_standard_lp``
        (``None`` chunk size: the engine's default; ``refine`` ``"auto"``, True or False).
    """

    name = NAME

    def __init__(
        self,
        chunk_size: int | None = None,
        tol: float = 1e-9,
        fallback: bool = True,
        workers: int = 1,
        method: str = "auto",
        refine: bool | str = "auto",
    ) -> None:
        self.chunk_size = chunk_size
        self.tol = tol
        self.fallback = fallback
        self.workers = workers
        self.method = method
        self.refine = refine

    def unsupported_reason(self, problem: ProblemInfo) -> str | None:
        """None for an LP; otherwise why this backend cannot solve ``problem``."""
        if problem.kind != "LP":
            why = f": {problem.reason}" if problem.reason else ""
            return f"{NAME} solves linear programs only; {problem.name!r} is {problem.kind}{why}"
        return None

    def solve_lp(self, lp: StandardLP) -> LPAnswer:
        """Solve every problem of ``lp``; per-problem trouble is a status, never an exception."""
        if not isinstance(lp, StandardLP):
            raise SolverError(f"{NAME}: expected a StandardLP, got {type(lp).__name__}")
        res = solve_standard_lp(
            lp,
            chunk_size=self.chunk_size,
            tol=self.tol,
            fallback=self.fallback,
            workers=self.workers,
            method=self.method,
            refine=self.refine,
        )
        warnings = []
        if res.fallbacks:
            warnings.append(
                f"{NAME}: {res.fallbacks} of {res.N} samples did not certify from the engine and were re-solved by highspy"
            )
        n_uncert = int(np.sum(~res.certified))
        if n_uncert:
            warnings.append(f"{NAME}: {n_uncert} of {res.N} samples have no certified answer (see their status)")
        return LPAnswer(
            x=res.x,
            y=res.y,
            status=res.status,
            seconds=np.full(res.N, res.seconds / max(res.N, 1)),  # the batch time, shared out
            fallbacks=int(res.fallbacks),
            warnings=tuple(warnings),
            certificate=(res.primal_residual, res.dual_residual, res.gap),  # lp_certificate on this lp, x, y
        )


def register() -> None:
    """Register ``batched-simplex`` (factory: :class:`BatchedSimplexBackend` with its options)."""
    register_backend(NAME, lambda **options: BatchedSimplexBackend(**options))
