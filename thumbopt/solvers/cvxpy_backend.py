"""Backend ``cvxpy:NAME``: the compiled DPP CVXPY problem solved by any installed CVXPY solver.

This is the reference path and the only one that takes conic specs. A
:class:`~thumbopt.solvers.contract.DPPSolver`: ``solve_dpp(batch: DPPBatch) -> ActivationAnswer``.
Per sample: ``batch.assign(i)`` (sets the ``cp.Parameter`` values), ``problem.solve(solver=NAME)``,
read the activations; thumbopt then recomputes objective and certificate itself from the
activations (:func:`thumbopt.problems.assemble.from_activations`). A solver exception on one
sample is status ``failed`` for that sample only.

OSQP on an LP is allowed but flagged: it is a first-order QP method and, measured elsewhere, hits
its iteration limit on a large share of these LPs; the warning is in ``SolutionBatch.warnings``
and the certificate of each sample shows how far off it is.
"""

from __future__ import annotations

import time
import warnings as _warnings

import cvxpy as cp
import numpy as np

from thumbopt.solvers.base import register_backend
from thumbopt.solvers.contract import ActivationAnswer, DPPBatch, ProblemInfo

#: CVXPY status -> thumbopt status.
STATUS_MAP = {
    cp.OPTIMAL: "optimal",
    cp.OPTIMAL_INACCURATE: "inaccurate",
    cp.INFEASIBLE: "infeasible",
    cp.INFEASIBLE_INACCURATE: "infeasible",
    cp.UNBOUNDED: "unbounded",
    cp.UNBOUNDED_INACCURATE: "unbounded",
    cp.USER_LIMIT: "iteration_limit",
    cp.SOLVER_ERROR: "failed",
    # "infeasible or unbounded" (the solver could not tell) stays "failed": thumbopt will not guess
}

#: CVXPY solvers offered as ``cvxpy:NAME`` when installed (LP/QP/SOCP capable ones).
KNOWN_SOLVERS = (
    "CLARABEL",
    "HIGHS",
    "OSQP",
    "SCS",
    "ECOS",
    "PIQP",
    "PROXQP",
    "DAQP",
    "CVXOPT",
    "GUROBI",
    "MOSEK",
    "SCIPY",
    "GLPK",
    "COPT",
    "XPRESS",
    "CPLEX",
)

OSQP_LP_WARNING = (
    "OSQP on an LP: OSQP is a first-order QP method and often stops at its iteration limit or at low "
    "accuracy on these LPs; check each sample's certificate (primal/dual residual, gap)"
)


class CvxpyBackend:
    """Solve with CVXPY and solver ``solver``; ``options`` go to ``Problem.solve``."""

    def __init__(self, solver: str = "CLARABEL", **options) -> None:
        self.solver = solver.upper()
        self.options = options
        self.name = f"cvxpy:{self.solver}"
        self._support: dict[int, str | None] = {}

    def unsupported_reason(self, problem: ProblemInfo) -> str | None:
        if self.solver not in cp.installed_solvers():
            return f"CVXPY solver {self.solver} is not installed"
        prob = problem.cvxpy_problem
        if prob is None:
            return f"{self.name} solves the compiled CVXPY problem; {problem.name!r} has none"
        key = id(prob)
        if key not in self._support:
            try:
                prob.get_problem_data(self.solver)
                self._support[key] = None
            except (cp.error.SolverError, cp.error.DCPError, ValueError) as exc:
                self._support[key] = f"CVXPY cannot hand this {problem.kind} to {self.solver}: {exc}"
        return self._support[key]

    def solve_dpp(self, batch: DPPBatch) -> ActivationAnswer:
        """Solve the compiled problem for each sample of ``batch`` (parameters assigned in turn)."""
        N, n = batch.N, batch.activation.shape[0]
        status = np.full(N, "not_solved", dtype=object)
        acts = np.full((N, n), np.nan)
        seconds = np.zeros(N)
        notes: list[str] = []
        if self.solver == "OSQP" and batch.kind == "LP":
            notes.append(OSQP_LP_WARNING)
            _warnings.warn(OSQP_LP_WARNING, UserWarning, stacklevel=2)
        prob, a = batch.problem, batch.activation
        failures = 0
        for i in range(N):
            t0 = time.perf_counter()
            try:
                batch.assign(i)
                prob.solve(solver=self.solver, **self.options)
                st = STATUS_MAP.get(prob.status, "failed")
                if a.value is not None:
                    acts[i] = a.value
            except Exception as exc:  # noqa: BLE001 - one sample's failure never loses the batch
                st = "failed"
                failures += 1
                if failures == 1:
                    notes.append(f"{self.name}: sample {i} raised {type(exc).__name__}: {exc}")
            seconds[i] = time.perf_counter() - t0
            status[i] = st
        if failures > 1:
            notes.append(f"{self.name}: {failures} samples raised in the solver")
        return ActivationAnswer(activations=acts, status=status, seconds=seconds, warnings=tuple(notes))


def register() -> None:
    """Register ``cvxpy`` (CLARABEL) and ``cvxpy:NAME`` for each installed known solver."""
    installed = set(cp.installed_solvers())
    register_backend("cvxpy", lambda **o: CvxpyBackend("CLARABEL", **o))
    for name in KNOWN_SOLVERS:
        if name in installed:
            register_backend(f"cvxpy:{name}", lambda _n=name, **o: CvxpyBackend(_n, **o))
