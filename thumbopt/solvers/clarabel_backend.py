"""Backend ``clarabel``: LPs and QPs solved directly by Clarabel, data updated in place.

A :class:`~thumbopt.solvers.contract.QPSolver`: ``solve_qp(qp: StandardQP) -> QPAnswer`` (no
CVXPY; an LP spec arrives with P = 0). Clarabel's form is
``min 1/2 x'Px + q.x  s.t.  A x + s = b, s in K``; thumbopt stacks, for every sample alike,

    rows [A_eq]                     in the zero cone      (p rows)
         [G]                        in the nonneg cone    (m rows)
         [I on finite upper bounds] in the nonneg cone
         [-I on finite lower bounds] in the nonneg cone

with a dense, fixed sparsity pattern (explicit zeros kept), so one solver object is built for the
first sample and every later sample is ``solver.update(P=..., q=..., A=..., b=...)`` followed by
``solve()`` (presolve off, which data updates require). Clarabel's duals ``z`` give ``nu`` (zero
cone) and ``y`` (the G rows) directly in thumbopt's convention (``P x + q + A'z = 0``).
"""

from __future__ import annotations

import time

import clarabel
import numpy as np
from scipy import sparse

from thumbopt.solvers._direct import answer_buffers, dense_csc
from thumbopt.solvers.base import register_backend
from thumbopt.solvers.contract import ProblemInfo, QPAnswer, lp_qp_only
from thumbopt.solvers.qp import StandardQP

STATUS_MAP = {
    "Solved": "optimal",
    "AlmostSolved": "inaccurate",
    "PrimalInfeasible": "infeasible",
    "AlmostPrimalInfeasible": "infeasible",
    "DualInfeasible": "unbounded",
    "AlmostDualInfeasible": "unbounded",
    "MaxIterations": "iteration_limit",
    "MaxTime": "iteration_limit",
    "NumericalError": "failed",
    "InsufficientProgress": "inaccurate",
}


def _triu_csc(P: np.ndarray) -> sparse.csc_matrix:
    n = P.shape[0]
    cols = [np.arange(j + 1) for j in range(n)]
    indptr = np.concatenate([[0], np.cumsum([c.size for c in cols])]).astype(np.int64)
    indices = np.concatenate(cols) if n else np.zeros(0, dtype=np.int64)
    data = np.concatenate([P[: j + 1, j] for j in range(n)]) if n else np.zeros(0)
    return sparse.csc_matrix((data, indices, indptr), shape=(n, n))


def _triu_values(P: np.ndarray) -> np.ndarray:
    return np.concatenate([P[: j + 1, j] for j in range(P.shape[0])])


#: Settings that differ from Clarabel's defaults. Clarabel stops when the duality gap is below
#: 1e-8 in absolute terms, which for a task with a small optimum (a target of a few hundredths of
#: a newton) is a relative accuracy of 1e-3 that thumbopt's certificate, relative to the data's
#: scale, rightly refuses; with these the relative criteria decide.
TIGHT_SETTINGS = {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}


class ClarabelBackend:
    """Direct Clarabel for LP and QP specs; ``settings`` are Clarabel ``DefaultSettings`` fields
    (over :data:`TIGHT_SETTINGS`)."""

    name = "clarabel"

    def __init__(self, **settings) -> None:
        self.settings = {**TIGHT_SETTINGS, **settings}

    def unsupported_reason(self, problem: ProblemInfo) -> str | None:
        return lp_qp_only(self.name, problem)

    def _settings(self) -> clarabel.DefaultSettings:
        s = clarabel.DefaultSettings()
        s.verbose = False
        s.presolve_enable = False
        s.input_sparse_dropzeros = False
        for k, v in self.settings.items():
            setattr(s, k, v)
        return s

    def solve_qp(self, qp: StandardQP) -> QPAnswer:
        """Solve each problem of ``qp`` in turn, updating one solver's data in place."""
        t_setup = time.perf_counter()
        N, n, m, p = qp.N, qp.n, qp.m, qp.p
        fin_u = np.flatnonzero(np.isfinite(qp.ub[0]))
        fin_l = np.flatnonzero(np.isfinite(qp.lb[0]))
        Iu = np.zeros((fin_u.size, n))
        Iu[np.arange(fin_u.size), fin_u] = 1.0
        Il = np.zeros((fin_l.size, n))
        Il[np.arange(fin_l.size), fin_l] = -1.0
        A_all = np.concatenate(
            [qp.A, qp.G, np.broadcast_to(Iu, (N, *Iu.shape)), np.broadcast_to(Il, (N, *Il.shape))], axis=1
        )
        b_all = np.concatenate([qp.b, qp.h, qp.ub[:, fin_u], -qp.lb[:, fin_l]], axis=1)
        cones = []
        if p:
            cones.append(clarabel.ZeroConeT(p))
        if m + fin_u.size + fin_l.size:
            cones.append(clarabel.NonnegativeConeT(m + fin_u.size + fin_l.size))
        t_setup = (time.perf_counter() - t_setup) / max(N, 1)

        x, y, nu, status, seconds = answer_buffers(N, n, m, p)
        notes: list[str] = []
        solver = None
        settings = self._settings()
        for i in range(N):
            t0 = time.perf_counter()
            try:
                if solver is None:
                    solver = clarabel.DefaultSolver(
                        _triu_csc(qp.P[i]), qp.q[i], dense_csc(A_all[i]), b_all[i], cones, settings
                    )
                else:
                    solver.update(
                        P=_triu_values(qp.P[i]) if n else None,
                        q=qp.q[i],
                        A=np.ascontiguousarray(A_all[i].T).ravel(),
                        b=b_all[i],
                    )
                sol = solver.solve()
                st = STATUS_MAP.get(str(sol.status).split(".")[-1], "failed")
                if st in ("optimal", "inaccurate", "iteration_limit"):
                    x[i] = np.asarray(sol.x)
                    z = np.asarray(sol.z)
                    nu[i] = z[:p]
                    y[i] = z[p : p + m]
            except Exception as exc:  # noqa: BLE001 - one sample's failure never loses the batch
                st = "failed"
                solver = None  # rebuild on the next sample
                notes.append(f"clarabel: sample {i} raised {type(exc).__name__}: {exc}")
            status[i] = st
            seconds[i] = time.perf_counter() - t0 + t_setup
        return QPAnswer(x=x, y=y, nu=nu, status=status, seconds=seconds, warnings=tuple(notes[:5]))


def register() -> None:
    register_backend("clarabel", lambda **o: ClarabelBackend(**o))
