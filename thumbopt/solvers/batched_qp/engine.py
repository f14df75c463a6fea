"""The batched QP engine's driver: checks, the kernel chunk by chunk, certificates, fallback.

:func:`solve_standard_qp` solves the N QPs of a :class:`~thumbopt.solvers.qp.StandardQP` with the
numba kernel (:mod:`._kernel`, a dual active-set method per QP), certifies every answer from the
original data (:mod:`.certify`) and re-solves the QPs that do not certify one by one with the
``clarabel`` backend (:mod:`thumbopt.solvers.clarabel_backend`), certifying Clarabel's answers the
same way. Only a certified answer
is reported ``optimal``; ``docs/solvers.md`` ("The batched QP engine") has the full account.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from thumbopt import _jit
from thumbopt.errors import SolverError
from thumbopt.solvers.batched_qp import _kernel
from thumbopt.solvers.batched_qp.certify import farkas_rows, take
from thumbopt.solvers.qp import StandardQP, qp_certificate

NAME = "batched-qp"

#: Default certification tolerance (relative primal residual, dual residual and gap).
DEFAULT_TOL = 1e-9
#: Default QPs per chunk: solved by the kernel, then certified, before the next chunk.
DEFAULT_CHUNK = 8192
#: A Cholesky pivot at most this times the largest diagonal entry of P: P is treated as singular
#: (proximal-point iterations instead of a direct solve).
CHOL_TOL = 1e-10
#: Proximal weight rho, relative to ``max(max diag P, max|q| / bound scale)``, for singular P.
REGULARIZATION = 1e-6
#: Proximal iterations at most, per QP.
MAX_PROX = 50

#: Test hook (tests only, never set in library code): ``f(x, y, nu, code) -> (x, y, nu, code)``
#: applied to the kernel's raw answer of each chunk before it is certified (``code``: the
#: kernel's int8 codes, :data:`CODE_WORDS`), so that the certificate-failure path and the
#: Clarabel fallback can be exercised on purpose.
_TEST_HOOK: Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], tuple] | None = None

#: Status word of each kernel code (index = code; 3 is unused).
CODE_WORDS = np.array(["not_solved", "optimal", "infeasible", "failed", "iteration_limit", "failed"])


@dataclass(frozen=True)
class BatchedQPResult:
    """Result of :func:`solve_standard_qp` for N QPs with n variables, m rows, p equality rows.

    Attributes
    ----------
    status : (N,) str: ``optimal`` (always certified), ``infeasible`` (certified unless
        ``certified`` says otherwise), ``inaccurate`` (an answer said optimal that failed the
        certificate: the kernel's with ``fallback=False``, or Clarabel's), ``iteration_limit``,
        ``unbounded`` (Clarabel's word after a fallback, not certified), ``failed``.
    x : (N, n) primal points where status is optimal, inaccurate or iteration_limit (with a
        point), NaN rows otherwise.
    y : (N, m) multipliers of ``G x <= h`` (>= 0); nu : (N, p) of ``A x == b``; NaN where x is.
    objective : (N,) ``1/2 x'Px + q.x`` where x is finite, NaN otherwise.
    certified : (N,) bool: the status is backed by thumbopt's check from the original data to
        relative tolerance ``tol`` (:func:`qp_certificate` for optimal, a Farkas vector for
        infeasible).
    fallback : (N,) bool: re-solved by Clarabel.
    primal_residual, dual_residual, gap : (N,) from :func:`qp_certificate` (inf without a point).
    farkas : (N, m + p) row weights on ``[G; A]`` proving infeasibility (the kernel's), NaN
        elsewhere; an infeasibility only Clarabel found is its word, not certified.
    iterations : (N,) int: the kernel's active-set steps; 0 after a fallback.
    tol : the certification tolerance; seconds : wall time of the whole call.
    """

    status: np.ndarray
    x: np.ndarray
    y: np.ndarray
    nu: np.ndarray
    objective: np.ndarray
    certified: np.ndarray
    fallback: np.ndarray
    primal_residual: np.ndarray
    dual_residual: np.ndarray
    gap: np.ndarray
    farkas: np.ndarray
    iterations: np.ndarray
    tol: float
    seconds: float

    @property
    def N(self) -> int:
        return int(self.status.shape[0])

    @property
    def fallbacks(self) -> int:
        """Number of QPs re-solved by Clarabel."""
        return int(self.fallback.sum())


def solve_standard_qp(
    qp: StandardQP,
    *,
    tol: float = DEFAULT_TOL,
    fallback: bool = True,
    workers: int = 1,
    chunk_size: int = DEFAULT_CHUNK,
    max_iter: int | None = None,
    max_prox: int = MAX_PROX,
    regularization: float = REGULARIZATION,
) -> BatchedQPResult:
    """Solve the N QPs of ``qp``; certify each answer; re-solve uncertified ones by Clarabel.

    Parameters
    ----------
    qp : the batch (minimize ``1/2 x'Px + q.x`` s.t. ``G x <= h``, ``A x == b``,
        ``lb <= x <= ub``), P symmetric positive semidefinite; P, q, G, h, A, b finite.
    tol : certification tolerance: relative primal residual, dual residual and gap of
        :func:`qp_certificate` each at most ``tol``; a Farkas margin above ``tol`` with residual
        at most ``tol``.
    fallback : re-solve every QP that does not certify (or that the kernel gives up on) by the
        ``clarabel`` backend (one QP at a time, gap and feasibility tolerances at
        ``min(1e-10, tol / 1000)``), and certify its answer the same way. False: such QPs keep the kernel's word, an uncertified ``optimal``
        becoming ``inaccurate``.
    workers : threads over which the chunks are spread (the kernel releases the GIL; the
        certificates are numpy); 1: this thread only. Results do not depend on it.
    chunk_size : QPs solved and certified together. Results do not depend on it.
    max_iter : active-set steps per QP at most (default ``20 (n + m + p) + 100``); then
        ``iteration_limit`` and the fallback.
    max_prox : proximal iterations per QP at most (singular P only).
    regularization : relative proximal weight for singular P (see :mod:`._kernel`).

    QPs with non-finite data are not attempted (status ``failed``); QPs whose bounds cross
    (``lb > ub``) are ``infeasible``, certified by the bounds themselves.
    """
    t0 = time.perf_counter()
    if not isinstance(qp, StandardQP):
        raise SolverError(f"{NAME}: expected a StandardQP, got {type(qp).__name__}")
    if not (isinstance(tol, (int, float)) and tol > 0.0 and math.isfinite(tol)):
        raise SolverError(f"{NAME}: tol must be a positive finite number, got {tol!r}")
    workers, chunk_size, max_prox = int(workers), int(chunk_size), int(max_prox)
    if workers < 1:
        raise SolverError(f"{NAME}: workers must be >= 1, got {workers}")
    if chunk_size < 1:
        raise SolverError(f"{NAME}: chunk_size must be >= 1, got {chunk_size}")
    if not (regularization > 0.0 and math.isfinite(regularization)):
        raise SolverError(f"{NAME}: regularization must be a positive finite number, got {regularization!r}")
    N, n, m, p = qp.N, qp.n, qp.m, qp.p
    if max_iter is None:
        max_iter = 20 * (n + m + p) + 100
    out = _empty(N, n, m, p)

    finite = np.ones(N, dtype=bool)
    for arr in (qp.P, qp.q, qp.G, qp.h, qp.A, qp.b):
        if not np.isfinite(arr).all():
            finite &= np.isfinite(arr.reshape(N, -1)).all(axis=1)
    finite &= ~(np.isnan(qp.lb).any(axis=1) | np.isnan(qp.ub).any(axis=1))
    with np.errstate(invalid="ignore"):
        crossed = finite & ((qp.lb > qp.ub) | (qp.lb == np.inf) | (qp.ub == -np.inf)).any(axis=1)
    out["status"][~finite] = "failed"
    out["status"][crossed] = "infeasible"
    out["certified"][crossed] = True  # lb_j > ub_j is its own proof
    ok = np.flatnonzero(finite & ~crossed)
    work = qp if ok.size == N else take(qp, ok)

    params = np.array([CHOL_TOL, 1e-3 * tol, 1e-4 * tol, float(regularization), float(max_iter), float(max_prox)])
    work = StandardQP(
        *(
            np.ascontiguousarray(a, dtype=float)
            for a in (work.P, work.q, work.G, work.h, work.A, work.b, work.lb, work.ub)
        )
    )
    res = _solve_all(work, params, tol, chunk_size, workers)
    if ok.size == N:
        out.update(res)
    else:
        for k, v in res.items():
            out[k][ok] = v

    bad = np.flatnonzero(~out["certified"] & finite & ~crossed)
    if bad.size and fallback:
        _fallback_into(out, qp, bad, tol)
    elif bad.size:
        said_optimal = bad[out["status"][bad] == "optimal"]
        out["status"][said_optimal] = "inaccurate"
    return BatchedQPResult(tol=tol, seconds=time.perf_counter() - t0, **out)


def _empty(N: int, n: int, m: int, p: int) -> dict[str, np.ndarray]:
    return dict(
        status=np.full(N, "not_solved", dtype="<U16"),
        x=np.full((N, n), np.nan),
        y=np.full((N, m), np.nan),
        nu=np.full((N, p), np.nan),
        objective=np.full(N, np.nan),
        certified=np.zeros(N, dtype=bool),
        fallback=np.zeros(N, dtype=bool),
        primal_residual=np.full(N, np.inf),
        dual_residual=np.full(N, np.inf),
        gap=np.full(N, np.inf),
        farkas=np.full((N, m + p), np.nan),
        iterations=np.zeros(N, dtype=np.int64),
    )


def _solve_all(work: StandardQP, params: np.ndarray, tol: float, chunk_size: int, workers: int) -> dict:
    """Kernel and certificates for every QP of ``work`` (finite, uncrossed), chunk by chunk.

    Each chunk writes its own rows of the arrays, so that several chunks run at once on threads
    (the kernel releases the GIL). Returns the result arrays (the keys of :func:`_empty` but
    ``fallback``).
    """
    N, n, m, p = work.N, work.n, work.m, work.p
    k: dict[str, np.ndarray] = dict(
        x=np.empty((N, n)),
        y=np.empty((N, m)),
        nu=np.empty((N, p)),
        wrow=np.empty((N, m + p)),
        obj=np.empty(N),
        code=np.zeros(N, dtype=np.int8),
        iters=np.zeros(N, dtype=np.int64),
        primal=np.full(N, np.inf),
        dual=np.full(N, np.inf),
        gap=np.full(N, np.inf),
        certified=np.zeros(N, dtype=bool),
    )
    chunks = [(a, min(N, a + chunk_size)) for a in range(0, N, chunk_size)]
    if workers == 1 or len(chunks) <= 1:
        for a, b in chunks:
            _solve_chunk(work, a, b, params, tol, k)
    else:
        import concurrent.futures as cf

        with cf.ThreadPoolExecutor(max_workers=min(workers, len(chunks))) as ex:
            for f in [ex.submit(_solve_chunk, work, a, b, params, tol, k) for a, b in chunks]:
                f.result()
    code = k["code"]
    opt = (code == _kernel.OPTIMAL)[:, None]  # an uncertified optimal keeps its point until the fallback
    inf_cert = ((code == _kernel.INFEASIBLE) & k["certified"])[:, None]
    return dict(
        status=CODE_WORDS[np.clip(code, 0, CODE_WORDS.size - 1)].astype("<U16"),
        x=np.where(opt, k["x"], np.nan),
        y=np.where(opt, k["y"], np.nan),
        nu=np.where(opt, k["nu"], np.nan),
        objective=np.where(opt[:, 0], k["obj"], np.nan),
        certified=k["certified"],
        primal_residual=k["primal"],
        dual_residual=k["dual"],
        gap=k["gap"],
        farkas=np.where(inf_cert, k["wrow"], np.nan),
        iterations=k["iters"],
    )


def _solve_chunk(work: StandardQP, a: int, b: int, params: np.ndarray, tol: float, k: dict) -> None:
    """Kernel, test hook and certificates for QPs ``a:b`` of ``work``, into rows ``a:b`` of ``k``."""
    _jit.first_call(
        "the QP kernel",
        _kernel.solve_block,
        work.P,
        work.q,
        work.G,
        work.h,
        work.A,
        work.b,
        work.lb,
        work.ub,
        a,
        b,
        params,
        k["x"],
        k["y"],
        k["nu"],
        k["wrow"],
        k["obj"],
        k["code"],
        k["iters"],
    )
    s = slice(a, b)
    x, y, nu, code = k["x"][s], k["y"][s], k["nu"][s], k["code"][s]
    sub = take(work, s)
    if _TEST_HOOK is not None:
        x[:], y[:], nu[:], code[:] = _TEST_HOOK(x.copy(), y.copy(), nu.copy(), code.copy())
        with np.errstate(invalid="ignore", over="ignore"):
            k["obj"][s] = sub.objective(x)  # of the point as it now is
    opt = code == _kernel.OPTIMAL
    if opt.any():
        pr, du, gp = qp_certificate(sub, x, y, nu)
        k["primal"][s] = np.where(opt, pr, np.inf)
        k["dual"][s] = np.where(opt, du, np.inf)
        k["gap"][s] = np.where(opt, gp, np.inf)
        k["certified"][s] = opt & (k["primal"][s] <= tol) & (k["dual"][s] <= tol) & (k["gap"][s] <= tol)
    inf_ = np.flatnonzero(code == _kernel.INFEASIBLE)
    if inf_.size:
        marg, res = farkas_rows(take(sub, inf_), k["wrow"][s][inf_])
        k["certified"][a + inf_] = (marg > tol) & (res <= tol)


def _fallback_into(out, qp: StandardQP, bad: np.ndarray, tol: float) -> None:
    """Re-solve QPs ``bad`` one by one with the ``clarabel`` backend and certify its answers."""
    from thumbopt.solvers.clarabel_backend import ClarabelBackend

    sub = take(qp, bad)
    t = min(1e-10, 1e-3 * tol)  # Clarabel's stopping rules are not the certificate: well below tol
    ans = ClarabelBackend(tol_gap_rel=t, tol_feas=t, tol_gap_abs=1e-2 * t).solve_qp(sub)
    assert ans.y is not None and ans.nu is not None  # the clarabel backend returns both multipliers
    has = np.isfinite(ans.x).all(axis=1) & np.isfinite(ans.y).all(axis=1) & np.isfinite(ans.nu).all(axis=1)
    pr, du, gp = qp_certificate(sub, np.where(has[:, None], ans.x, np.nan), ans.y, ans.nu)
    cert = has & (ans.status == "optimal") & (pr <= tol) & (du <= tol) & (gp <= tol)
    status = np.where((ans.status == "optimal") & ~cert, "inaccurate", ans.status)
    with np.errstate(invalid="ignore", over="ignore"):
        obj = sub.objective(np.where(has[:, None], ans.x, 0.0))
    out["fallback"][bad] = True
    out["iterations"][bad] = 0  # the clarabel backend does not report its iteration count
    out["certified"][bad] = cert
    out["status"][bad] = status
    for key, value in (("x", ans.x), ("y", ans.y), ("nu", ans.nu)):
        out[key][bad] = np.where(has[:, None], value, np.nan)
    out["objective"][bad] = np.where(has, obj, np.nan)
    out["primal_residual"][bad] = np.where(has, pr, np.inf)
    out["dual_residual"][bad] = np.where(has, du, np.inf)
    out["gap"][bad] = np.where(has, gp, np.inf)
    out["farkas"][bad] = np.nan  # Clarabel's infeasibility is its word (its backend returns no Farkas vector)
