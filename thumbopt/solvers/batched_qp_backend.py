"""Backend ``batched-qp``: QP specs solved by the batched QP engine.

A thin :class:`~thumbopt.solvers.contract.QPSolver` over the engine's
``solve_standard_qp(qp, ...) -> BatchedQPResult`` (:mod:`thumbopt.solvers.batched_qp`), where all
the logic is: ``solve_qp(qp: StandardQP) -> QPAnswer``, with the engine's certificate (computed
with :func:`~thumbopt.solvers.qp.qp_certificate` on exactly these arrays) passed along, so the
problem layer does not recompute it. An LP (which the contract would hand over with P = 0), a
conic spec or anything else that is not a QP is refused by
:meth:`BatchedQPBackend.unsupported_reason`, which names this backend and the reason.
"""

from __future__ import annotations

import numpy as np

from thumbopt.errors import SolverError
from thumbopt.solvers.base import register_backend
from thumbopt.solvers.batched_qp import DEFAULT_TOL, solve_standard_qp
from thumbopt.solvers.batched_qp.engine import DEFAULT_CHUNK, NAME
from thumbopt.solvers.contract import ProblemInfo, QPAnswer
from thumbopt.solvers.qp import StandardQP


class BatchedQPBackend:
    """The batched QP engine as a registry backend.

    Parameters (stored, nothing else happens in the constructor)
    ----------
    tol, fallback, workers, chunk_size : passed to ``solve_standard_qp``.
    """

    name = NAME

    def __init__(
        self, tol: float = DEFAULT_TOL, fallback: bool = True, workers: int = 1, chunk_size: int = DEFAULT_CHUNK
    ) -> None:
        self.tol = tol
        self.fallback = fallback
        self.workers = workers
        self.chunk_size = chunk_size

    def unsupported_reason(self, problem: ProblemInfo) -> str | None:
        """None for a QP; otherwise why this backend cannot solve ``problem``."""
        if problem.kind != "QP":
            why = f": {problem.reason}" if problem.reason and problem.kind != "LP" else ""
            return f"{NAME} solves quadratic programs only; {problem.name!r} is {problem.kind}{why}"
        return None

    def solve_qp(self, qp: StandardQP) -> QPAnswer:
        """Solve every problem of ``qp``; per-problem trouble is a status, never an exception."""
        if not isinstance(qp, StandardQP):
            raise SolverError(f"{NAME}: expected a StandardQP, got {type(qp).__name__}")
        res = solve_standard_qp(
            qp, tol=self.tol, fallback=self.fallback, workers=self.workers, chunk_size=self.chunk_size
        )
        warnings = []
        if res.fallbacks:
            warnings.append(
                f"{NAME}: {res.fallbacks} of {res.N} samples did not certify from the engine and were "
                "re-solved by clarabel"
            )
        n_uncert = int(np.sum(~res.certified))
        if n_uncert:
            warnings.append(f"{NAME}: {n_uncert} of {res.N} samples have no certified answer (see their status)")
        return QPAnswer(
            x=res.x,
            y=res.y,
            nu=res.nu,
            status=res.status,
            seconds=np.full(res.N, res.seconds / max(res.N, 1)),  # the batch time, shared out
            fallbacks=res.fallbacks,
            warnings=tuple(warnings),
            certificate=(res.primal_residual, res.dual_residual, res.gap),  # qp_certificate on this qp, x, y, nu
        )


def register() -> None:
    """Register ``batched-qp`` (factory: :class:`BatchedQPBackend` with its options)."""
    register_backend(NAME, lambda **options: BatchedQPBackend(**options))
