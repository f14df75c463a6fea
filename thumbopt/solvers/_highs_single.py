"""One LP at a time with highspy: the fallback of the batched engine and the benchmark's baseline.

:class:`HighsSingle` keeps one ``highspy.Highs`` object (presolve off by default, output off) and
solves ``maximize c.x s.t. G x <= h, lb <= x <= ub`` for one problem per call, returning HiGHS's
status word, x, the row multipliers y (>= 0 for this maximization, the sign convention of
:func:`thumbopt.solvers.base.lp_certificate`), and a Farkas vector or an improving ray when HiGHS
has one.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass

import numpy as np

from thumbopt.errors import SolverError

_BANNER_DONE = False


def _new_highs(highspy):
    """A Highs object; the first of the process is made with stdout at /dev/null, because HiGHS
    prints its banner on stdout then (even with output_flag off), which would spoil JSON output."""
    global _BANNER_DONE
    if _BANNER_DONE:
        return highspy.Highs()
    _BANNER_DONE = True
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError):  # no real stdout (captured): nothing to protect
        return highspy.Highs()
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            h = highspy.Highs()
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    return h


@dataclass(frozen=True)
class HighsAnswer:
    """HiGHS's answer to one LP with n variables and m rows.

    status : ``optimal``, ``infeasible``, ``unbounded``, ``iteration_limit`` or ``failed``.
    x : (n,) or None; y : (m,) or None (row multipliers, >= 0).
    farkas : (m,) candidate Farkas multipliers (``infeasible``), or None.
    ray : (n,) improving primal ray (``unbounded``), or None.
    objective : c.x as HiGHS reports it (NaN if none).
    iterations : HiGHS simplex iteration count.
    """

    status: str
    x: np.ndarray | None
    y: np.ndarray | None
    farkas: np.ndarray | None
    ray: np.ndarray | None
    objective: float
    iterations: int


class HighsSingle:
    """A reusable highspy solver for single small dense LPs (see the module docstring).

    ``presolve``: HiGHS presolve (off: these LPs are tiny). ``feasibility_tol``: HiGHS's primal
    and dual feasibility tolerances (default HiGHS's own, 1e-7); the engine's fallback sets it
    below its certification tolerance, so that HiGHS's answer can pass the same certificate.
    """

    def __init__(self, *, presolve: bool = False, feasibility_tol: float | None = None) -> None:
        try:
            import highspy
        except ImportError as exc:  # pragma: no cover - highspy is a hard dependency
            raise SolverError(f"highspy is not installed: {exc}") from exc
        self._hs = highspy
        self._h = _new_highs(highspy)
        self._h.setOptionValue("output_flag", False)
        self._h.setOptionValue("presolve", "on" if presolve else "off")
        if feasibility_tol is not None:  # HiGHS's defaults are 1e-7 (primal and dual)
            self._h.setOptionValue("primal_feasibility_tolerance", float(feasibility_tol))
            self._h.setOptionValue("dual_feasibility_tolerance", float(feasibility_tol))
        self._shape: tuple[int, int] | None = None
        self._lp = None
        ms = highspy.HighsModelStatus
        self._status = {
            ms.kOptimal: "optimal",
            ms.kInfeasible: "infeasible",
            ms.kUnbounded: "unbounded",
            ms.kIterationLimit: "iteration_limit",
        }
        self._unb_or_inf = ms.kUnboundedOrInfeasible

    def _model(self, n: int, m: int):
        if self._shape != (n, m):
            hs = self._hs
            lp = hs.HighsLp()
            lp.num_col_ = n
            lp.num_row_ = m
            lp.sense_ = hs.ObjSense.kMaximize
            lp.a_matrix_.format_ = hs.MatrixFormat.kRowwise
            lp.a_matrix_.start_ = np.arange(0, m * n + 1, n, dtype=np.int32)
            lp.a_matrix_.index_ = np.tile(np.arange(n, dtype=np.int32), m)
            lp.row_lower_ = np.full(m, -hs.kHighsInf)
            self._lp = lp
            self._shape = (n, m)
        return self._lp

    def solve(self, c: np.ndarray, G: np.ndarray, h: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> HighsAnswer:
        """Solve one LP: c (n,), G (m, n), h (m,), lb/ub (n,) (``+-inf`` allowed)."""
        m, n = G.shape
        hs = self._hs
        inf = hs.kHighsInf
        lp = self._model(n, m)
        lp.col_cost_ = np.asarray(c, dtype=float)
        lp.col_lower_ = np.where(np.isfinite(lb), lb, -inf)
        lp.col_upper_ = np.where(np.isfinite(ub), ub, inf)
        lp.row_upper_ = np.where(np.isfinite(h), h, inf)
        lp.a_matrix_.value_ = np.ascontiguousarray(G, dtype=float).ravel()
        h_ = self._h
        try:
            h_.clearSolver()
            h_.passModel(lp)
            h_.run()
            ms = h_.getModelStatus()
            info = h_.getInfo()
            iters = int(info.simplex_iteration_count)
            status = self._status.get(ms)
            if ms == self._unb_or_inf:  # HiGHS could not tell: settle it with the feasibility problem
                lp.col_cost_ = np.zeros(n)
                h_.clearSolver()
                h_.passModel(lp)
                h_.run()
                feasible = h_.getModelStatus() == self._hs.HighsModelStatus.kOptimal
                lp.col_cost_ = np.asarray(c, dtype=float)
                h_.clearSolver()
                h_.passModel(lp)
                h_.run()  # the original problem again, for its rays
                status = "unbounded" if feasible else "infeasible"
            if status is None:
                return HighsAnswer("failed", None, None, None, None, float("nan"), iters)
            if status == "optimal":
                sol = h_.getSolution()
                x = np.array(sol.col_value, dtype=float)
                y = np.array(sol.row_dual, dtype=float)
                return HighsAnswer("optimal", x, y, None, None, float(info.objective_function_value), iters)
            if status == "infeasible":
                st, has, ray = h_.getDualRay()
                farkas = np.asarray(ray, dtype=float) if has else None  # sign: see the caller
                return HighsAnswer("infeasible", None, None, farkas, None, float("nan"), iters)
            if status == "unbounded":
                sol = h_.getSolution()
                x_at = np.array(sol.col_value, dtype=float) if sol.value_valid else None
                st, has, ray = h_.getPrimalRay()
                r = np.asarray(ray, dtype=float) if has else None
                return HighsAnswer("unbounded", x_at, None, None, r, float("inf"), iters)
            return HighsAnswer(status, None, None, None, None, float("nan"), iters)
        except Exception:  # noqa: BLE001 - a per-problem failure is a status, never an exception
            return HighsAnswer("failed", None, None, None, None, float("nan"), 0)
