"""The batch driver: options, chunks, threads, certification per chunk, the HiGHS fallback.

:func:`solve_standard_lp` runs the compiled kernel (:mod:`.kernel`) over the batch chunk by
chunk; each chunk's LPs are split over numba's threads (``workers``); each chunk is certified
(:mod:`.certify`) right after it is solved, while its data are in cache. LPs whose answers do
not certify are re-solved one by one by highspy at the end (``fallback``) and certified the
same way.
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np

from thumbopt import _jit, timing
from thumbopt.errors import SolverError
from thumbopt.solvers.base import StandardLP
from thumbopt.solvers.batched_simplex import kernel
from thumbopt.solvers.batched_simplex.certify import certify_chunk, certify_highs
from thumbopt.solvers.batched_simplex.result import Answers, BatchedLPResult, default_chunk_size
from thumbopt.solvers.certificate import read_only

METHODS = ("auto", "primal")
#: With ``refine="auto"``, an optimal answer read off the tableau is kept as it is only if its
#: residuals and gap are all at most this fraction of the certification tolerance (1e-12 for the
#: default 1e-9: about 1000 times inside the certificate); any other is solved again and refined.
#: On the 200,000 model LPs of ``thumbopt bench lp`` 5 answers are refined.
AUTO_REFINE_LEVEL = 1e-3


def _test_hook():
    """The package's ``_TEST_HOOK`` (tests set it to exercise the certificate-failure path)."""
    return getattr(sys.modules[__package__], "_TEST_HOOK", None)


def solve_standard_lp(
    lp: StandardLP,
    *,
    chunk_size: int | None = None,
    tol: float = 1e-9,
    fallback: bool = True,
    workers: int = 1,
    method: str = "auto",
    max_iter: int | None = None,
    bland_after: int = 10,
    refine: bool | str = "auto",
) -> BatchedLPResult:
    """Solve the N LPs of ``lp``; certify each answer; re-solve uncertified ones by HiGHS.

    Parameters
    ----------
    lp : the batch (maximize ``c.x`` s.t. ``G x <= h``, ``lb <= x <= ub``), N LPs of n
        variables and m rows. c, G and h must be finite; lb/ub may be infinite.
    chunk_size : LPs solved and certified together (default :func:`default_chunk_size`).
        Results do not depend on it, bit for bit.
    tol : certification tolerance: each of the relative primal residual, dual residual and
        duality gap of :func:`~thumbopt.solvers.base.lp_certificate` at most ``tol``; Farkas
        margin above ``tol`` with residual at most ``tol``; ray violation at most ``tol`` and
        gain above ``tol``.
    fallback : re-solve every LP that does not certify (or that the kernel gives up on) by
        highspy, alone, and certify HiGHS's answer the same way. If False, such LPs keep the
        kernel's status word, except that an uncertified ``optimal`` becomes ``failed``.
    workers : threads the kernel splits each chunk over (numba threads; clamped to the cores
        numba found). Results are identical for any number.
    method : ``"auto"`` (dual simplex where the start is dual feasible, primal simplex
        elsewhere) or ``"primal"`` (primal simplex for every LP).
    max_iter : iteration cap per LP (default ``50 * (n + m) + 100``).
    bland_after : consecutive degenerate steps after which an LP uses Bland's rule.
    refine : ``"auto"`` (default): the tableau's x and y where their residuals and gap are all
        at most :data:`AUTO_REFINE_LEVEL` times ``tol``; elsewhere the LP is solved again and
        its answer refined from the final basis and the original data (one step of iterative
        refinement, in float64) and certified again. True: every answer refined; False: the
        tableau's values only. The certificate is the same in every mode, so every reported
        optimum is within ``tol`` whichever it is (refinement costs about 15 % of the kernel's
        time on the seed LPs, and changes their kept objectives by at most 3e-12 relative).

    LPs whose data are not finite (NaN anywhere, or infinite c, G, h) are not attempted:
    status ``failed``. LPs whose bounds cross (``lb > ub``, ``lb = +inf`` or ``ub = -inf``)
    are ``infeasible``, certified by the bounds themselves.

    The first call of a process loads the compiled kernel from numba's cache, or compiles it
    (tens of seconds, once; one line on stderr when it is a terminal).

    Returns
    -------
    :class:`~thumbopt.solvers.batched_simplex.BatchedLPResult`.
    """
    t0 = time.perf_counter()
    if not isinstance(lp, StandardLP):
        raise SolverError(f"batched-simplex: expected a StandardLP, got {type(lp).__name__}")
    n, m = lp.n, lp.m
    if not (tol > 0.0 and math.isfinite(tol)):
        raise SolverError(f"batched-simplex: tol must be a positive finite number, got {tol!r}")
    chunk_size = default_chunk_size(n, m) if chunk_size is None else int(chunk_size)
    if chunk_size < 1:
        raise SolverError(f"batched-simplex: chunk_size must be >= 1, got {chunk_size}")
    max_iter = 50 * (n + m) + 100 if max_iter is None else int(max_iter)
    workers = int(workers)
    if workers < 1:
        raise SolverError(f"batched-simplex: workers must be >= 1, got {workers}")
    if method not in METHODS:
        raise SolverError(f"batched-simplex: method must be 'auto' or 'primal', got {method!r}")

    data, ans, chunks = _setup(lp, chunk_size)
    if refine not in (True, False, "auto"):
        raise SolverError(f"batched-simplex: refine must be True, False or 'auto', got {refine!r}")
    opts = (method == "primal", max_iter, int(bland_after), refine)
    k = max(1, min(workers, _jit.max_threads(), len(chunks)))
    if k == 1:
        again = _solve_chunks(lp, ans, data, opts, chunks, chunk_size, tol)
    else:  # the kernel releases the GIL, and numpy does in the certificate's array operations
        from concurrent.futures import ThreadPoolExecutor

        again = _solve_chunks(lp, ans, data, opts, chunks[:1], chunk_size, tol)  # (loads or compiles the kernel once)
        per = -(-(len(chunks) - 1) // k)
        parts = [chunks[1 + i * per : 1 + (i + 1) * per] for i in range(k)]
        with ThreadPoolExecutor(max_workers=k) as pool:
            for f in [pool.submit(_solve_chunks, lp, ans, data, opts, part, chunk_size, tol) for part in parts]:
                again = np.concatenate([again, f.result()])
    if again.size:  # (timed as kernel and certificate by the call itself)
        _solve_again_refined(lp, ans, np.sort(again), opts, tol, None, None)
    ans.words()
    bad = np.flatnonzero(~ans.certified & (ans.code != kernel.BAD_DATA))  # (bad data is not attempted)
    if bad.size and fallback:
        _fallback(lp, ans, bad, tol)
    elif bad.size:
        said_optimal = ans.status[bad] == "optimal"
        ans.status[bad[said_optimal]] = "failed"
    return ans.result(tol, time.perf_counter() - t0)


def _setup(lp: StandardLP, chunk_size: int):
    """``(data, answers, chunks)``: the batch's arrays as the kernel reads them (c, G, h, lb, ub
    by :func:`~thumbopt.solvers.certificate.read_only`: one compiled version of the kernel for
    every caller), the empty :class:`Answers`, and the chunks ``[(a, b), ...]``."""
    data = tuple(read_only(a) for a in (lp.c, lp.G, lp.h, lp.lb, lp.ub))
    return data, Answers(lp.N, lp.n, lp.m), [(a, min(lp.N, a + chunk_size)) for a in range(0, lp.N, chunk_size)]


def _solve_chunks(
    lp: StandardLP,
    ans: Answers,
    data,
    opts,
    chunks,
    chunk_size: int,
    tol: float,
    timings: dict[str, float] | None = None,
    rows: np.ndarray | None = None,
) -> np.ndarray:
    """Solve and certify the chunks ``[(a, b), ...]`` of the batch, one after the other (the
    certificate reads each chunk's data while they are still in cache). With ``timings``, the
    seconds spent in the kernel and in the certificate are added to its ``"kernel"`` and
    ``"certificate"`` entries. ``rows``: the positions of this batch's LPs in the batch the caller
    of :func:`solve_standard_lp` gave (None: the same; the test hook is told them).

    Returns the LPs (positions in this batch) to solve again refined (``refine="auto"``: the
    optima whose tableau values are not well inside the certificate), which the caller solves
    together (:func:`_solve_again_refined`: one sub-batch for the whole batch, not one per chunk;
    each LP's answer is the same either way)."""
    n, m = lp.n, lp.m
    nf, ni = kernel.scratch_sizes(n, m)
    scratch = (np.empty(nf), np.empty(ni, dtype=np.int64))
    # Farkas vectors and rays go to block buffers first and are kept only where an LP has one
    fbuf, rbuf = np.empty((chunk_size, m)), np.empty((chunk_size, n))
    outs = (ans.code, ans.iterations, ans.objective, ans.x, ans.y, fbuf, rbuf)
    primal_only, max_iter, bland_after, refine = opts
    auto = refine == "auto"
    kopts = (primal_only, max_iter, bland_after, bool(refine) and not auto)
    level = AUTO_REFINE_LEVEL * tol if auto else -np.inf  # (-inf: every optimum "again", none asked for)
    hook = _test_hook()
    again_all: list[np.ndarray] = []
    for a, b in chunks:
        c0 = timing.clock()
        t0 = c0[0]
        special = _jit.first_call("the LP kernel", kernel.solve_block, a, b, *data, *kopts, *scratch, *outs)
        c1 = timing.add_since("lp_kernel", c0)
        t1 = c1[0]
        if special:
            ans.keep_special(a, ans.code[a:b], fbuf, rbuf)
        if hook is not None:
            _apply_hook(hook, ans, data[0], a, b, rows)
        # with "auto": the optima whose tableau values are not well inside the certificate
        again = _jit.first_call("the certificate", certify_chunk, lp, ans, a, b, data, tol, level)
        t2 = timing.add_since("certificate", c1)[0]
        if timings is not None:
            timings["kernel"] = timings.get("kernel", 0.0) + t1 - t0
            timings["certificate"] = timings.get("certificate", 0.0) + t2 - t1
        if auto and again is not None:
            again_all.append(a + np.flatnonzero(again))
    return np.concatenate(again_all) if again_all else np.zeros(0, dtype=np.int64)


def _solve_again_refined(
    lp: StandardLP,
    ans: Answers,
    index: np.ndarray,
    opts,
    tol: float,
    timings: dict[str, float] | None,
    rows: np.ndarray | None,
) -> None:
    """Solve LPs ``index`` of the batch again, as one sub-batch, with every answer refined; their
    answers, certificates and statuses replace those in ``ans``."""
    sub = lp.take(index)
    size = min(index.size, default_chunk_size(lp.n, lp.m))
    data, sans, chunks = _setup(sub, size)
    primal_only, max_iter, bland_after, _ = opts
    sub_rows = index if rows is None else rows[index]
    refined = (primal_only, max_iter, bland_after, True)
    _solve_chunks(sub, sans, data, refined, chunks, size, tol, timings, sub_rows)  # (refined: none again)
    for name in ("code", "iterations", "objective", "x", "y", "certified", "primal_residual", "dual_residual", "gap"):
        getattr(ans, name)[index] = getattr(sans, name)
    if sans.has_special():
        ans.farkas[index] = sans.farkas
        ans.ray[index] = sans.ray


def time_parts(lp: StandardLP, *, chunk_size: int | None = None, tol: float = 1e-9) -> dict[str, float]:
    """Seconds of the kernel and of the certificate when :func:`solve_standard_lp` solves ``lp``
    on one thread (for ``thumbopt bench lp``; no fallback). Keys ``kernel``, ``certificate``."""
    chunk_size = default_chunk_size(lp.n, lp.m) if chunk_size is None else int(chunk_size)
    data, ans, chunks = _setup(lp, chunk_size)
    opts = (False, 50 * (lp.n + lp.m) + 100, 10, "auto")
    timings: dict[str, float] = {}
    again = _solve_chunks(lp, ans, data, opts, chunks, chunk_size, tol, timings)
    if again.size:
        _solve_again_refined(lp, ans, again, opts, tol, timings, None)
    return timings


def _apply_hook(hook, ans: Answers, c: np.ndarray, a: int, b: int, rows: np.ndarray | None) -> None:
    """``hook(x, y, code, rows) -> (x, y, code)`` on the raw answers of LPs ``a:b`` (tests only;
    ``rows``: their positions in the caller's batch)."""
    where = np.arange(a, b) if rows is None else rows[a:b]
    x, y, code = hook(ans.x[a:b].copy(), ans.y[a:b].copy(), ans.code[a:b].copy(), where)
    ans.x[a:b], ans.y[a:b], ans.code[a:b] = x, y, code
    ans.objective[a:b] = np.einsum("kn,kn->k", c[a:b], ans.x[a:b])


def _fallback(lp: StandardLP, ans: Answers, bad: np.ndarray, tol: float) -> None:
    """Re-solve LPs ``bad`` one by one with highspy and certify HiGHS's answers."""
    from thumbopt.solvers._highs_single import HighsSingle

    solver = HighsSingle(feasibility_tol=min(1e-7, 0.1 * tol))
    for k in bad:
        k = int(k)
        answer = solver.solve(lp.c[k], lp.G[k], lp.h[k], lp.lb[k], lp.ub[k])
        status, cert, x, y, objective, w, r, (pr, du, gp) = certify_highs(lp.take(slice(k, k + 1)), answer, tol)
        ans.fallback[k] = True
        ans.iterations[k] = answer.iterations
        ans.status[k] = status
        ans.certified[k] = cert
        ans.x[k], ans.y[k], ans.objective[k], ans.farkas[k], ans.ray[k] = x, y, objective, w, r
        ans.primal_residual[k], ans.dual_residual[k], ans.gap[k] = pr, du, gp
