"""Backend ``highspy``: LPs solved directly by HiGHS (dual simplex, presolve off by default).

An :class:`~thumbopt.solvers.contract.LPSolver`: ``solve_lp(lp: StandardLP) -> LPAnswer`` (no
CVXPY): one ``HighsLp`` is filled per sample and passed to a reused ``Highs`` object. HiGHS minimizes ``-c.x``; its row duals ``d`` satisfy
``-c - G'd = reduced costs``, so the multipliers of the maximize form are ``y = -d`` (>= 0 on
active upper rows). Presolve is off because these LPs are tiny (9 to 20 columns): presolve costs
more than it saves; it can be turned back on with ``presolve=True``.
"""

from __future__ import annotations

import os
import sys
import time

import highspy
import numpy as np

from thumbopt.solvers.base import StandardLP, register_backend
from thumbopt.solvers.contract import LPAnswer, ProblemInfo

_MS = highspy.HighsModelStatus
STATUS_MAP = {
    _MS.kOptimal: "optimal",
    _MS.kInfeasible: "infeasible",
    _MS.kUnbounded: "unbounded",
    _MS.kIterationLimit: "iteration_limit",
    _MS.kTimeLimit: "iteration_limit",
}


def _quiet_first_highs() -> None:
    """HiGHS prints a banner on stdout when the first Highs object of a process is made (even with
    output_flag off); make that first one here with stdout pointed at /dev/null, so JSON output on
    stdout stays clean (this also covers cvxpy:HIGHS, which makes its own Highs objects)."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError):  # no real stdout (e.g. captured): nothing to protect
        highspy.Highs()
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            highspy.Highs()
    finally:
        os.dup2(saved, 1)
        os.close(saved)


_quiet_first_highs()


class HighspyBackend:
    """Direct HiGHS for LP specs. ``presolve``: HiGHS presolve; ``solver``: "simplex" or "ipm"."""

    name = "highspy"

    def __init__(self, presolve: bool = False, solver: str = "simplex", time_limit: float | None = None) -> None:
        self.presolve = presolve
        self.solver = solver
        self.time_limit = time_limit

    def unsupported_reason(self, problem: ProblemInfo) -> str | None:
        if problem.kind != "LP":
            return f"highspy here solves LPs only; {problem.name!r} is {problem.kind}: {problem.reason}"
        return None

    def _highs(self) -> highspy.Highs:
        h = highspy.Highs()
        h.setOptionValue("output_flag", False)
        h.setOptionValue("presolve", "on" if self.presolve else "off")
        h.setOptionValue("solver", self.solver)
        if self.time_limit is not None:
            h.setOptionValue("time_limit", float(self.time_limit))
        return h

    def solve_lp(self, lp: StandardLP) -> LPAnswer:
        """Solve each problem of ``lp`` in turn; a problem that fails is a status."""
        N, n, m = lp.N, lp.n, lp.m
        inf = highspy.kHighsInf
        h = self._highs()
        model = highspy.HighsLp()
        model.num_col_ = n
        model.num_row_ = m
        model.sense_ = highspy.ObjSense.kMinimize
        model.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        model.a_matrix_.start_ = np.arange(0, (n + 1) * m, m, dtype=np.int32)
        model.a_matrix_.index_ = np.tile(np.arange(m, dtype=np.int32), n)
        model.row_lower_ = np.full(m, -inf)
        x = np.full((N, n), np.nan)
        y = np.full((N, m), np.nan)
        status = np.full(N, "failed", dtype=object)
        seconds = np.zeros(N)
        notes: list[str] = []
        for i in range(N):
            t0 = time.perf_counter()
            try:
                model.col_cost_ = -lp.c[i]
                model.col_lower_ = np.where(np.isfinite(lp.lb[i]), lp.lb[i], -inf)
                model.col_upper_ = np.where(np.isfinite(lp.ub[i]), lp.ub[i], inf)
                model.row_upper_ = lp.h[i]
                model.a_matrix_.value_ = np.ascontiguousarray(lp.G[i].T).ravel()
                h.passModel(model)
                h.run()
                ms = h.getModelStatus()
                if ms == _MS.kUnboundedOrInfeasible:
                    # HiGHS could not tell: decide with the feasibility problem (zero objective)
                    model.col_cost_ = np.zeros(n)
                    h.passModel(model)
                    h.run()
                    feasible = h.getModelStatus() == _MS.kOptimal
                    st = "unbounded" if feasible else "infeasible"
                else:
                    st = STATUS_MAP.get(ms, "failed")
                if st in ("optimal", "iteration_limit"):
                    sol = h.getSolution()
                    x[i] = np.asarray(sol.col_value)
                    y[i] = -np.asarray(sol.row_dual)
            except Exception as exc:  # noqa: BLE001 - one sample's failure never loses the batch
                st = "failed"
                notes.append(f"highspy: sample {i} raised {type(exc).__name__}: {exc}")
            status[i] = st
            seconds[i] = time.perf_counter() - t0
        return LPAnswer(x=x, y=y, status=status, seconds=seconds, warnings=tuple(notes[:5]))


def register() -> None:
    register_backend("highspy", lambda **o: HighspyBackend(**o))
