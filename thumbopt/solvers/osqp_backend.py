"""Backend ``osqp``: LPs and QPs solved directly by OSQP (a first-order method), data updated in place.

A :class:`~thumbopt.solvers.contract.QPSolver`: ``solve_qp(qp: StandardQP) -> QPAnswer`` (no
CVXPY; an LP spec arrives with P = 0). OSQP's form is ``min 1/2 x'Px + q.x  s.t.  l <= A x <= u``;
thumbopt stacks, for every sample alike,

    rows [A_eq]   l = b,    u = b      (p rows)
         [G]      l = -inf, u = h      (m rows)
         [I]      l = lb,   u = ub     (n rows: the bounds)

with a dense, fixed sparsity pattern (explicit zeros kept), so one solver is set up for the first
sample and every later one is ``update(q=, l=, u=, Px=, Ax=)`` and ``solve()`` (warm-started from
the previous sample). OSQP's duals satisfy ``P x + q + A'y = 0`` with y >= 0 on active upper
rows, so ``nu`` = y of the equality rows and ``y`` = y of the G rows (negative entries, from the
ADMM iterate, count as 0 in thumbopt's certificate).

OSQP is an ADMM (first-order) method: it stops at eps_abs = eps_rel = 1e-3 or at max_iter, then
tries to polish the answer (``polishing=True`` here: the active set is guessed and its KKT system
solved). Polished answers often pass thumbopt's certificate at 1e-6; the others keep their status
(``optimal`` as OSQP says it, ``inaccurate``, ``iteration_limit``) and their certificate shows how
far off they are. :data:`FIRST_ORDER` is True: studies flag it as such.
"""

from __future__ import annotations

import time

import numpy as np
import osqp
from scipy import sparse

from thumbopt.solvers._direct import answer_buffers, dense_csc
from thumbopt.solvers.base import register_backend
from thumbopt.solvers.contract import ProblemInfo, QPAnswer, lp_qp_only
from thumbopt.solvers.qp import StandardQP

#: OSQP status text -> thumbopt status.
STATUS_MAP = {
    "solved": "optimal",
    "solved inaccurate": "inaccurate",
    "primal infeasible": "infeasible",
    "primal infeasible inaccurate": "infeasible",
    "dual infeasible": "unbounded",
    "dual infeasible inaccurate": "unbounded",
    "maximum iterations reached": "iteration_limit",
    "run time limit reached": "iteration_limit",
    "problem non convex": "failed",
    "interrupted": "failed",
    "unsolved": "failed",
}
#: Settings that differ from OSQP's defaults (polishing on; its defaults otherwise).
DEFAULT_SETTINGS = {"polishing": True}
#: OSQP is a first-order method (ADMM): accuracy is limited, iteration limits are expected.
FIRST_ORDER = True


def _triu_pattern(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rows, cols, indptr) of the full upper triangle of an n x n matrix, column by column."""
    rows = np.concatenate([np.arange(j + 1) for j in range(n)]) if n else np.zeros(0, dtype=np.int64)
    cols = np.concatenate([np.full(j + 1, j) for j in range(n)]) if n else np.zeros(0, dtype=np.int64)
    indptr = np.concatenate([[0], np.cumsum(np.arange(1, n + 1))]).astype(np.int64)
    return rows, cols, indptr


class OsqpBackend:
    """Direct OSQP for LP and QP specs; ``settings`` are OSQP settings (over :data:`DEFAULT_SETTINGS`)."""

    name = "osqp"
    first_order = FIRST_ORDER

    def __init__(self, **settings) -> None:
        self.settings = {**DEFAULT_SETTINGS, **settings}

    def unsupported_reason(self, problem: ProblemInfo) -> str | None:
        return lp_qp_only(self.name, problem)

    def solve_qp(self, qp: StandardQP) -> QPAnswer:
        """Solve each problem of ``qp`` in turn, updating one solver's data in place."""
        N, n, m, p = qp.N, qp.n, qp.m, qp.p
        A_all = np.concatenate([qp.A, qp.G, np.broadcast_to(np.eye(n), (N, n, n))], axis=1)
        lower = np.concatenate([qp.b, np.full((N, m), -np.inf), qp.lb], axis=1)
        upper = np.concatenate([qp.b, qp.h, qp.ub], axis=1)
        t_rows, t_cols, t_ptr = _triu_pattern(n)
        # (N, n(n+1)/2), column by column; C-contiguous rows: OSQP reads the raw buffer of what it is given
        P_vals = np.ascontiguousarray(qp.P[:, t_rows, t_cols])
        A_vals = np.ascontiguousarray(np.swapaxes(A_all, 1, 2)).reshape(N, -1)
        x, y, nu, status, seconds = answer_buffers(N, n, m, p)
        notes: list[str] = []
        solver = None
        for i in range(N):
            t0 = time.perf_counter()
            try:
                if solver is None:
                    solver = osqp.OSQP()
                    P = sparse.csc_matrix((P_vals[i], t_rows, t_ptr), shape=(n, n))
                    solver.setup(
                        P,
                        np.ascontiguousarray(qp.q[i]),
                        dense_csc(A_all[i]),
                        lower[i],
                        upper[i],
                        verbose=False,
                        **self.settings,
                    )
                else:
                    solver.update(q=np.ascontiguousarray(qp.q[i]), l=lower[i], u=upper[i], Px=P_vals[i], Ax=A_vals[i])
                res = solver.solve(raise_error=False)
                st = STATUS_MAP.get(str(res.info.status), "failed")
                if st in ("optimal", "inaccurate", "iteration_limit") and res.x is not None:
                    x[i] = np.asarray(res.x)
                    dual = np.asarray(res.y)
                    nu[i] = dual[:p]
                    y[i] = np.maximum(dual[p : p + m], 0.0)
            except Exception as exc:  # noqa: BLE001 - one sample's failure never loses the batch
                st = "failed"
                solver = None  # set up again on the next sample
                notes.append(f"osqp: sample {i} raised {type(exc).__name__}: {exc}")
            status[i] = st
            seconds[i] = time.perf_counter() - t0
        return QPAnswer(x=x, y=y, nu=nu, status=status, seconds=seconds, warnings=tuple(notes[:5]))


def register() -> None:
    register_backend("osqp", lambda **o: OsqpBackend(**o))
