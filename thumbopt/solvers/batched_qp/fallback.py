"""One QP at a time with Clarabel: the engine's fallback and the benchmark's baseline.

:class:`ClarabelSingle` keeps one ``clarabel.DefaultSolver`` for QPs of one shape and updates its
data in place for each new QP (dense, fixed sparsity pattern, presolve off), as the ``clarabel``
backend does for a batch (``thumbopt/solvers/clarabel_backend.py``, whose matrix helpers and
status map it uses). Rows, in Clarabel's ``A x + s = b``:

    [A_eq]                       zero cone      (p rows)
    [G]                          nonneg cone    (m rows)
    [I on finite upper bounds]   nonneg cone
    [-I on finite lower bounds]  nonneg cone

Its duals ``z`` give ``nu`` (zero cone) and ``y`` (the G rows) in thumbopt's convention
(``P x + q + G'y + A'nu + zu - zl = 0``). For a primal-infeasible QP the same ``z`` is Clarabel's
Farkas vector (``A'z = 0``, ``b.z < 0``), returned as row weights on ``[G; A]`` for
:func:`thumbopt.solvers.batched_qp.certify.farkas_rows`.
"""

from __future__ import annotations

from dataclasses import dataclass

import clarabel
import numpy as np

from thumbopt.solvers.clarabel_backend import STATUS_MAP, _dense_csc, _triu_csc, _triu_values


@dataclass(frozen=True)
class ClarabelAnswer:
    """Clarabel's answer to one QP with n variables, m rows, p equality rows.

    status : a word of :data:`thumbopt.solvers.base.STATUSES`.
    x : (n,), y : (m,), nu : (p,) for optimal, inaccurate or iteration_limit answers, else None.
    farkas : (m + p,) row weights on ``[G; A]`` for an infeasible answer, else None.
    iterations : Clarabel's interior-point iteration count.
    """

    status: str
    x: np.ndarray | None
    y: np.ndarray | None
    nu: np.ndarray | None
    farkas: np.ndarray | None
    iterations: int


class ClarabelSingle:
    """A reusable direct Clarabel solver for single small dense QPs (see the module docstring).

    ``settings``: Clarabel ``DefaultSettings`` fields (verbose and presolve are off, explicit
    zeros are kept so that the data can be updated in place).
    """

    def __init__(self, **settings) -> None:
        s = clarabel.DefaultSettings()
        s.verbose = False
        s.presolve_enable = False
        s.input_sparse_dropzeros = False
        for k, v in settings.items():
            setattr(s, k, v)
        self._settings = s
        self._solver = None
        self._shape: tuple | None = None

    def solve(self, P, q, G, h, A, b, lb, ub) -> ClarabelAnswer:
        """Solve one QP: P (n, n), q (n,), G (m, n), h (m,), A (p, n), b (p,), lb/ub (n,)."""
        n, m, p = q.shape[0], h.shape[0], b.shape[0]
        fin_u = np.flatnonzero(np.isfinite(ub))
        fin_l = np.flatnonzero(np.isfinite(lb))
        Iu = np.zeros((fin_u.size, n))
        Iu[np.arange(fin_u.size), fin_u] = 1.0
        Il = np.zeros((fin_l.size, n))
        Il[np.arange(fin_l.size), fin_l] = -1.0
        M = np.concatenate([A, G, Iu, Il], axis=0)
        rhs = np.concatenate([b, h, ub[fin_u], -lb[fin_l]])
        shape = (n, m, p, tuple(fin_u), tuple(fin_l))
        try:
            if self._solver is None or shape != self._shape:
                cones = []
                if p:
                    cones.append(clarabel.ZeroConeT(p))
                if M.shape[0] > p:
                    cones.append(clarabel.NonnegativeConeT(M.shape[0] - p))
                self._solver = clarabel.DefaultSolver(_triu_csc(P), q, _dense_csc(M), rhs, cones, self._settings)
                self._shape = shape
            else:
                self._solver.update(P=_triu_values(P) if n else None, q=q, A=np.ascontiguousarray(M.T).ravel(),
                                    b=rhs)
            sol = self._solver.solve()
        except Exception:  # noqa: BLE001 - a per-problem failure is a status, never an exception
            self._solver = None
            return ClarabelAnswer("failed", None, None, None, None, 0)
        status = STATUS_MAP.get(str(sol.status).split(".")[-1], "failed")
        iters = int(sol.iterations)
        z = np.asarray(sol.z, dtype=float)
        if status in ("optimal", "inaccurate", "iteration_limit"):
            return ClarabelAnswer(status, np.asarray(sol.x, dtype=float), z[p : p + m], z[:p], None, iters)
        if status == "infeasible":
            return ClarabelAnswer(status, None, None, None, np.concatenate([z[p : p + m], z[:p]]), iters)
        return ClarabelAnswer(status, None, None, None, None, iters)
