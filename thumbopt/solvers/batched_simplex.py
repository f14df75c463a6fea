"""Batched exact LP engine: bounded-variable dual and primal simplex, vectorized over N problems.

Solves a :class:`~thumbopt.solvers.base.StandardLP` (N problems of one shape: maximize ``c.x``
s.t. ``G x <= h``, ``lb <= x <= ub``) with every problem of a chunk advanced together: one
simplex iteration is a fixed sequence of numpy operations on arrays whose last axis runs over
the problems. There is no Python loop over problems in the hot path; Python loops run over
simplex iterations, chunks, the few rows/columns of one LP, and (at the end) over the few
problems that need the per-problem HiGHS fallback.

Method (``docs/batched_lp.md`` has the full account)
---------------------------------------------------
- Slacks ``s = h - G x >= 0`` make the rows equalities over ``z = (x, s)`` (n + m variables, m
  rows). Every problem starts from the slack basis.
- Condensed (Tucker) tableau ``z_B = beta - T z_N``, ``T = B^-1 N`` (m x n), plus an objective
  row of negated reduced costs; a pivot is a rank-1 update of the (m + 1) x n array. Basic values
  are carried explicitly; a nonbasic variable sits on one of its bounds (0 if free).
- Dual simplex (problems whose start is dual feasible: each x at the bound its cost sign asks
  for, which needs a finite upper bound where c > 0 and a finite lower one where c < 0; every
  max-force LP qualifies): the leaving row is the largest bound violation; the entering variable
  comes from the dual ratio test with a bound-flipping ("long step") pass over up to
  ``_BFRT_FLIPS`` boxed candidates.
- Primal simplex (all other problems): Dantzig pricing, textbook bounded-variable ratio test with
  bound flips, and a composite phase 1 (minimize the sum of bound violations, step stopped at the
  first breakpoint) where the start is infeasible.
- Anti-cycling, both methods: after ``bland_after`` consecutive degenerate steps a problem uses
  Bland's rule (smallest index enters, smallest index leaves among ties; no bound-flipping
  passes) until it makes a nondegenerate step. Any cycle consists of degenerate steps only, so
  this terminates; an iteration cap backs it up (status ``iteration_limit`` -> fallback).
- The tableau only chooses the basis. The answer is read off the final basis and refined from
  the original data in float64 (``refine=True``): residuals ``h - G x - s`` and
  ``c_B - B^T y`` are recomputed and corrected with the tableau's copy of B^-1.

Certificate (all from the original data, float64, relative tolerance ``tol``)
---------------------------------------------------------------------------
- optimal: :func:`~thumbopt.solvers.base.lp_certificate`: primal residual, dual residual and
  duality gap all at most ``tol``.
- infeasible: a Farkas vector ``w >= 0`` (phase-1 duals, or the dual simplex's blocked row of
  B^-1) with ``min over the box of (G^T w).x > w.h`` (:func:`farkas_margin`).
- unbounded: a feasible point (primal residual at most ``tol``) and an improving ray
  (:func:`ray_check`).

A problem that does not certify, or on which the engine stops without an answer (iteration
limit, numerical failure), is re-solved by HiGHS (highspy) alone when ``fallback=True``; HiGHS's
answer is then certified the same way. Only a certified answer is reported as ``"optimal"``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from thumbopt.errors import SolverError
from thumbopt.solvers.base import StandardLP, lp_certificate

__all__ = [
    "BatchedLPResult",
    "solve_standard_lp",
    "default_chunk_size",
    "farkas_margin",
    "ray_check",
]

# Internal status codes (mapped to words of thumbopt.solvers.base.STATUSES at the end).
_RUNNING, _OPTIMAL, _INFEASIBLE, _UNBOUNDED, _ITERLIMIT, _FAILED = 0, 1, 2, 3, 4, 5
_STATUS_WORDS = np.array(["not_solved", "optimal", "infeasible", "unbounded", "iteration_limit", "failed"])

#: Relative pricing tolerance: a reduced cost counts as improving above ``_DUAL_TOL * (1 + max|c|)``.
_DUAL_TOL = 1e-11
#: Relative primal feasibility tolerance used by phase 1 to call a basic variable in bounds.
_FEAS_TOL = 1e-10
#: Pivot tolerance relative to the largest entry of the entering column.
_PIVOT_TOL = 1e-9
#: Relative tolerance under which two ratios are a tie.
_TIE_TOL = 1e-13
#: Compact the working arrays once this fraction (1 / value) of their problems has finished.
_COMPACT_FRACTION = 4
#: Bound flips per dual iteration (bound-flipping ratio test), at most.
_BFRT_FLIPS = 2
#: Iterative refinement steps of the final basic solution and duals (``refine=True``).
_REFINE_STEPS = 1
#: Added to ratio-test denominators: keeps 1 / 0 finite and lets the larger pivot win among
#: the degenerate (zero-ratio) candidates.
_TINY = 1e-290
#: A step at most this long is degenerate (counts toward the switch to Bland's rule).
_DEGENERATE_STEP = 1e-12

#: Test hook (tests only, never set in library code): ``f(x, y, status) -> (x, y, status)`` applied
#: to the engine's raw answer of each chunk before it is certified, so that the certificate-failure
#: path and the HiGHS fallback can be exercised on purpose.
_TEST_HOOK: Callable[[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None

#: Target bytes of the simplex working arrays per chunk (tableau + temporaries) for the default
#: chunk size: small enough to stay in cache-friendly sizes, large enough to amortize numpy calls.
_CHUNK_TARGET_BYTES = 6 * 2**20


def default_chunk_size(n: int, m: int) -> int:
    """Default number of problems solved together for LPs with ``n`` variables and ``m`` rows.

    About 6 MiB of packed simplex state per chunk (``(m + 1) n + 4 n + 4 m + 7`` floats per
    problem: 6000 seed LPs, 600 LPs of 32 x 32), clamped to [256, 65536]: small enough for
    cache-friendly working arrays, large enough to amortize the cost of each numpy call.
    """
    per_problem = 8 * _Layout(n, m).R
    return int(min(65536, max(256, _CHUNK_TARGET_BYTES // per_problem)))


@dataclass(frozen=True)
class BatchedLPResult:
    """Result of :func:`solve_standard_lp` for a batch of N problems with n variables, m rows.

    Attributes
    ----------
    status : (N,) str, one of ``optimal``, ``infeasible``, ``unbounded``, ``inaccurate``
        (HiGHS said optimal but its answer failed the certificate), ``iteration_limit``,
        ``failed``. ``optimal`` is only reported where ``certified`` is True.
    x : (N, n) primal solution; for ``unbounded`` a feasible point; NaN rows otherwise.
    y : (N, m) row multipliers (dual of ``G x <= h``, >= 0) for ``optimal``; NaN otherwise.
    objective : (N,) ``c.x`` for optimal, ``+inf`` for unbounded, NaN otherwise.
    iterations : (N,) int, simplex iterations (pivots and bound flips) of the engine, or HiGHS's
        simplex iteration count for a problem that fell back.
    certified : (N,) bool, the status is backed by thumbopt's own check from the original data
        (lp_certificate for optimal, a Farkas vector for infeasible, a point and a ray for
        unbounded) to relative tolerance ``tol``.
    fallback : (N,) bool, the problem was re-solved by HiGHS alone.
    primal_residual, dual_residual, gap : (N,) from :func:`lp_certificate` (``inf`` where there
        is no optimal answer).
    farkas : (N, m) the Farkas multipliers ``w`` for ``infeasible`` problems; NaN otherwise.
    ray : (N, n) the improving ray for ``unbounded`` problems; NaN otherwise.
    tol : the certification tolerance used.
    seconds : wall time of the whole call.
    """

    status: np.ndarray
    x: np.ndarray
    y: np.ndarray
    objective: np.ndarray
    iterations: np.ndarray
    certified: np.ndarray
    fallback: np.ndarray
    primal_residual: np.ndarray
    dual_residual: np.ndarray
    gap: np.ndarray
    farkas: np.ndarray
    ray: np.ndarray
    tol: float
    seconds: float

    @property
    def N(self) -> int:
        return int(self.status.shape[0])

    @property
    def fallbacks(self) -> int:
        """Number of problems re-solved by HiGHS."""
        return int(self.fallback.sum())


# --------------------------------------------------------------------------------------------
# certificates for infeasible and unbounded answers (from the original data, float64)
# --------------------------------------------------------------------------------------------


def farkas_margin(lp: StandardLP, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Relative Farkas margin and residual of row multipliers ``w`` (N, m), each (N,).

    Infeasibility is proven, to relative tolerance ``tol``, where ``margin > tol`` and
    ``residual <= tol``. With ``w+ = max(w, 0)`` and ``g = G^T w+``, every x in the box satisfies
    ``g.x >= L = sum_j min(g_j lb_j, g_j ub_j)``, while ``G x <= h`` would imply ``g.x <= w+.h``;
    so ``L > w+.h`` proves infeasibility. A component ``g_j`` that would multiply an infinite
    bound (``g_j > 0`` with ``lb_j = -inf``, or ``g_j < 0`` with ``ub_j = +inf``) must be zero: it
    is left out of L and counted in the residual, as are negative entries of w. (A residual at
    most tol means the problem is provably infeasible after a relative perturbation of G of
    that size, the same sense in which :func:`lp_certificate` accepts residuals.)

    - margin: ``(L - w+.h) / (sum_i w+_i (1 + |h_i|) + sum_j |g_j| max(|lb_j|, |ub_j|))`` over
      finite bounds; ``-inf`` where w is 0 or not finite;
    - residual: ``max(|g_j| on infinite bounds, max(-w_i)) / (sum_i |w_i| (1 + max|G|))``.
    """
    w = np.asarray(w, dtype=float)
    G, h, lb, ub = lp.G, lp.h, lp.lb, lp.ub
    with np.errstate(invalid="ignore", over="ignore"):
        wp = np.maximum(w, 0.0)
        g = np.einsum("kmn,km->kn", G, wp)
        on_inf = ((g > 0.0) & ~np.isfinite(lb)) | ((g < 0.0) & ~np.isfinite(ub))
        gg = np.where(on_inf, 0.0, g)
        low = np.minimum(np.where(gg == 0.0, 0.0, gg * lb), np.where(gg == 0.0, 0.0, gg * ub)).sum(axis=1)
        wh = np.einsum("km,km->k", wp, h)
        bmax = np.maximum(np.where(np.isfinite(lb), np.abs(lb), 0.0), np.where(np.isfinite(ub), np.abs(ub), 0.0))
        scale = (wp * (1.0 + np.abs(h))).sum(axis=1) + (np.abs(gg) * bmax).sum(axis=1)
        margin = (low - wh) / scale
        wscale = np.abs(w).sum(axis=1) * (1.0 + np.abs(G).max(axis=(1, 2), initial=0.0))
        resid = np.maximum(np.where(on_inf, np.abs(g), 0.0).max(axis=1, initial=0.0),
                           np.maximum(-w, 0.0).max(axis=1, initial=0.0)) / wscale
    bad = ~np.isfinite(margin) | ~np.isfinite(w).all(axis=1) | (scale <= 0.0) | ~(wscale > 0.0)
    margin[bad] = -np.inf
    resid = np.where(bad | ~np.isfinite(resid), np.inf, resid)
    return margin, resid


def ray_check(lp: StandardLP, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Relative violation and gain of candidate improving rays ``r`` (N, n), each (N,).

    Together with a feasible point, a ray proves the problem unbounded, to relative tolerance
    ``tol``, where ``violation <= tol`` and ``gain > tol``. With ``r`` scaled to ``max|r_j| = 1``:

    - violation: the largest of ``max(G r)_+ / (1 + max|G|)`` (moving along r must keep
      ``G x <= h``), ``r_j`` where ``ub_j`` is finite and ``-r_j`` where ``lb_j`` is finite (it
      must stay in the box); ``inf`` for a zero or non-finite r;
    - gain: ``c.r / (1 + max|c|)``, the objective's relative increase per unit step.
    """
    r = np.asarray(r, dtype=float)
    G, c, lb, ub = lp.G, lp.c, lp.lb, lp.ub
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        rmax = np.abs(r).max(axis=1, initial=0.0)
        rn = r / rmax[:, None]
        Gr = np.einsum("kmn,kn->km", G, rn)
        v = np.maximum(Gr, 0.0).max(axis=1, initial=0.0) / (1.0 + np.abs(G).max(axis=(1, 2), initial=0.0))
        v = np.maximum(v, np.where(np.isfinite(ub), np.maximum(rn, 0.0), 0.0).max(axis=1, initial=0.0))
        v = np.maximum(v, np.where(np.isfinite(lb), np.maximum(-rn, 0.0), 0.0).max(axis=1, initial=0.0))
        gain = np.einsum("kn,kn->k", c, rn) / (1.0 + np.abs(c).max(axis=1, initial=0.0))
    bad = ~np.isfinite(v) | ~np.isfinite(gain) | ~(rmax > 0.0) | ~np.isfinite(r).all(axis=1)
    return np.where(bad, np.inf, v), np.where(bad, -np.inf, gain)


# --------------------------------------------------------------------------------------------
# the engine on one chunk
#
# Layout: the problem axis is LAST (contiguous). All per-problem state lives in one packed
# float array S (R, P), one column per problem, so that every per-problem reduction over the
# few rows or columns is an elementwise operation over long vectors, and moving problems
# around is a single gather. Rows of S (see _Layout):
#   T  (m + 1) * n   condensed tableau: rows 0..m-1 = B^-1 N, row m = negated reduced costs
#   VN, SN, RN, FN   (n each) nonbasic position j: variable index, pricing sign (-1 at its
#       lower bound, +1 at its upper bound, 0 if fixed or free), range ub - lb, free flag. The
#       value of a nonbasic variable follows from its sign and its bounds (a free one sits at 0)
#   VB, LB, UB, XB   (m each) basic row r: variable index, lower and upper bound, value
#   ID, DT, FT, PH, DG, IT, RF   per problem: position of the problem in the chunk, dual
#       tolerance, feasibility tolerance, phase-1 flag, consecutive degenerate steps, iterations,
#       'basic values fresh from the data at this basis' flag
# Variables are numbered x_0..x_{n-1}, then slack_0..slack_{m-1}.
# --------------------------------------------------------------------------------------------


class _Layout:
    """Row offsets (ints) and row blocks (slices) of the packed state for n variables, m rows.

    The rows a finished problem needs for its answer (VN, SN, VB, XB, ID and B^-1 N) come first
    and together, so that finished columns are gathered with one take of rows ``[0, fin)``.
    """

    def __init__(self, n: int, m: int) -> None:
        self.n, self.m = n, m
        off = 0

        def block(k: int) -> int:
            nonlocal off
            start = off
            off += k
            return start

        self.VN, self.SN, self.VB, self.XB, self.ID = block(n), block(n), block(m), block(m), block(1)
        self.T = block((m + 1) * n)  # rows 0..m-1 of T first: B^-1 N, then the objective row
        self.fin = self.T + m * n
        self.RN, self.FN, self.LB, self.UB = block(n), block(n), block(m), block(m)
        self.DT, self.FT, self.PH, self.DG, self.IT, self.RF = (block(1) for _ in range(6))
        self.R = off
        for name, k in (("VN", n), ("SN", n), ("RN", n), ("FN", n), ("VB", m), ("XB", m), ("LB", m), ("UB", m)):
            setattr(self, "s" + name, slice(getattr(self, name), getattr(self, name) + k))
        self.sT = slice(self.T, self.T + (m + 1) * n)
        self.sTm = slice(self.T, self.T + m * n)


class _Chunk:
    """The chunk's original data, problem axis last, in chunk order (for lookups by ``ID``)."""

    def __init__(self, c, G, h, lb, ub):
        N, m, n = G.shape
        self.N, self.n, self.m = N, n, m
        self.GT = np.ascontiguousarray(G.transpose(1, 2, 0))  # (m, n, N)
        self.cT = np.ascontiguousarray(c.T)  # (n, N)
        self.hT = np.ascontiguousarray(h.T)  # (m, N)
        self.lbT = np.ascontiguousarray(lb.T)
        self.ubT = np.ascontiguousarray(ub.T)
        self.cz = np.concatenate([self.cT, np.zeros((m, N))], axis=0)  # (K, N) costs of all variables
        self.loz = np.concatenate([self.lbT, np.zeros((m, N))], axis=0)  # (K, N) lower bounds
        self.upz = np.concatenate([self.ubT, np.full((m, N), np.inf)], axis=0)  # (K, N) upper bounds


def _initial_state(ch: _Chunk, L: _Layout, dual: np.ndarray) -> np.ndarray:
    """(R, N) packed state at the slack basis.

    Nonbasic x sit at a finite bound: for the problems marked ``dual`` (N,) at the bound that
    makes the start dual feasible (the upper bound where c > 0, the lower one where c < 0);
    otherwise at lb if finite, else ub, else 0 (free).
    """
    n, m, N = ch.n, ch.m, ch.N
    S = np.empty((L.R, N))
    lb, ub, c = ch.lbT, ch.ubT, ch.cT
    T = S[L.sT].reshape(m + 1, n, N)
    T[:m] = ch.GT
    T[m] = -c  # c_B = 0 at the slack basis
    S[L.sVN] = np.arange(n, dtype=float)[:, None]
    flo, fup = np.isfinite(lb), np.isfinite(ub)
    # every bound finite and every start dual feasible (every max-force LP): the same values by
    # shorter arithmetic
    boxed = bool(dual.all() and flo.all() and fup.all())
    if boxed:
        at_up = c > 0.0
        sg = np.where(at_up, 1.0, -1.0)
    else:
        at_up = np.where(dual, (c > 0.0) | ~flo, ~flo) & fup
        sg = np.where(at_up, 1.0, np.where(flo, -1.0, 0.0))
    S[L.sSN] = np.where(lb < ub, sg, 0.0)
    S[L.sRN] = ub - lb
    S[L.sFN] = 0.0 if boxed else (~flo & ~fup).astype(float)
    xN = np.where(at_up, ub, lb) if boxed else np.where(at_up, ub, np.where(flo, lb, 0.0))
    S[L.sVB] = np.arange(n, n + m, dtype=float)[:, None]
    S[L.sLB] = 0.0
    S[L.sUB] = np.inf
    S[L.sXB] = ch.hT - _mv(ch.GT, xN)
    S[L.DT] = _DUAL_TOL * (1.0 + np.abs(c).max(axis=0, initial=0.0))
    if boxed:
        bnd = np.maximum(np.abs(lb).max(axis=0, initial=0.0), np.abs(ub).max(axis=0, initial=0.0))
    else:
        bnd = np.maximum(
            np.where(flo, np.abs(lb), 0.0).max(axis=0, initial=0.0), np.where(fup, np.abs(ub), 0.0).max(axis=0, initial=0.0)
        )
    S[L.FT] = _FEAS_TOL * (1.0 + np.abs(ch.hT).max(axis=0, initial=0.0) + bnd)
    if boxed:
        S[L.PH] = 0.0  # (phase 1 is for the primal simplex)
    else:
        xb = S[L.sXB]
        S[L.PH] = ((xb < S[L.sLB] - S[L.FT]) | (xb > S[L.sUB] + S[L.FT])).any(axis=0) & ~dual
    S[L.DG] = 0.0
    S[L.IT] = 0.0
    S[L.RF] = 0.0
    S[L.ID] = np.arange(N, dtype=float)
    return S


def _dual_feasible_start(ch: _Chunk) -> np.ndarray:
    """(N,) bool: the slack basis with each x at the bound its cost sign asks for is dual feasible.

    Needs a finite upper bound wherever c > 0 and a finite lower bound wherever c < 0 (a free
    variable with c = 0 is fine). True for every max-force LP (0 <= a <= 1).
    """
    c, lb, ub = ch.cT, ch.lbT, ch.ubT
    return ~(((c > 0.0) & ~np.isfinite(ub)) | ((c < 0.0) & ~np.isfinite(lb))).any(axis=0)


def _solve_chunk(
    c: np.ndarray, G: np.ndarray, h: np.ndarray, lb: np.ndarray, ub: np.ndarray,
    *, max_iter: int, bland_after: int, refine: bool, method: str = "auto",
) -> dict[str, np.ndarray]:
    """Run the vectorized simplex on one chunk; returns raw (uncertified) answers.

    Shapes (problem axis first, as in StandardLP): c (N, n), G (N, m, n), h (N, m), lb/ub (N, n).
    ``method``: ``"auto"`` (dual simplex where the start is dual feasible, primal elsewhere),
    ``"primal"`` or ``"dual"`` (dual where possible, primal elsewhere).
    Returns a dict with ``code`` (N,) int8, ``x`` (N, n), ``y`` (N, m), ``farkas`` (N, m),
    ``ray`` (N, n), ``iters`` (N,) int64.
    """
    N, m, n = G.shape
    out = dict(
        code=np.zeros(N, dtype=np.int8),
        iters=np.zeros(N, dtype=np.int64),
        xT=np.full((n, N), np.nan),  # problem axis last; returned as x = xT.T
        yT=np.full((m, N), np.nan),
        farkas=np.full((N, m), np.nan),
        ray=np.full((N, n), np.nan),
    )
    ch = _Chunk(c, G, h, lb, ub)
    out["chunk"] = ch
    if N == 0:
        return _with_views(out)
    L = _Layout(n, m)
    dual = _dual_feasible_start(ch) if method != "primal" else np.zeros(N, dtype=bool)
    S = _initial_state(ch, L, dual)
    has_free = bool(S[L.sFN].any())
    done: list[np.ndarray] = []
    opts = dict(max_iter=max_iter, bland_after=bland_after, has_free=has_free)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        if dual.all():
            _run(S, L, ch, out, done, dual=True, **opts)
        elif not dual.any():
            _run(S, L, ch, out, done, dual=False, **opts)
        else:
            _run(np.take(S, np.flatnonzero(dual), axis=1), L, ch, out, done, dual=True, **opts)
            _run(np.take(S, np.flatnonzero(~dual), axis=1), L, ch, out, done, dual=False, **opts)
        _finalize(_in_chunk_order(done, L, N), L, ch, out, refine=refine)
    return _with_views(out)


def _in_chunk_order(done: list[np.ndarray], L: _Layout, N: int) -> np.ndarray:
    """The finished columns of every level (blocks of rows [0, fin) of the state), as one array
    with column k = problem k of the chunk."""
    if len(done) == 1 and (done[0][L.ID] == np.arange(N)).all():
        return done[0]
    F = np.empty((L.fin, N))
    for blk in done:
        F[:, blk[L.ID].astype(np.int64)] = blk
    return F


def _with_views(out: dict) -> dict:
    out["x"], out["y"] = out["xT"].T, out["yT"].T  # (N, n), (N, m) views, problem axis contiguous
    return out


class _Idx:
    """Flat row offsets into a state of P columns (see _Layout), shared by the primal and dual
    loops. Each is a (k, 1) column: ``ix.T + (q * P + ar)`` are the flat indices of column q of
    T's rows, for per-problem positions q (P,) and ``ar = arange(P)``."""

    def __init__(self, L: _Layout, P: int, has_free: bool) -> None:
        n, m = L.n, L.m
        self.ar = np.arange(P)
        self.T = ((L.T + np.arange(m + 1) * n) * P)[:, None]  # T's rows (m + 1, 1)
        self.Tc = self.T[:m]  # the rows of B^-1 N (m, 1)
        self.Tn = ((L.T + np.arange(n)) * P)[:, None]  # the n entries of T's row 0 (n, 1)
        nrows = 4 if has_free else 3
        self.N = (np.array([L.VN, L.SN, L.RN, L.FN][:nrows]) * P)[:, None]  # VN, SN, RN (, FN) at position 0
        self.B = (np.array([L.VB, L.LB, L.UB, L.XB]) * P)[:, None]  # VB, LB, UB, XB at row 0
        self.jn = np.arange(n, dtype=np.int64)[:, None]
        self.jm = np.arange(m, dtype=np.int64)[:, None]


def _run(S, L: _Layout, ch: _Chunk, out, done: list, *, dual, max_iter, bland_after, has_free) -> None:
    """Iterate the primal (``dual=False``) or dual simplex on the columns of S until each finishes.

    When a share (1 / _COMPACT_FRACTION) of the columns has finished, the running ones are
    gathered into a new, narrower state and this function recurses on it. The finished columns
    of every level are appended to ``done`` (blocks of S) for :func:`_finalize`.
    """
    n, m = L.n, L.m
    P = S.shape[1]
    Sf = S.reshape(-1)
    T = S[L.sT].reshape(m + 1, n, P)
    XB = S[L.sXB]
    DG, IT = S[L.DG], S[L.IT]
    ix = _Idx(L, P, has_free)
    ar = ix.ar
    ID_int = S[L.ID].astype(np.int64)

    live = np.ones(P, dtype=bool)
    n_dead = 0
    handed = None  # columns handed over to a narrower level

    def finish(mask: np.ndarray, code: int) -> None:
        nonlocal n_dead
        ii = ID_int[mask]
        out["code"][ii] = code
        out["iters"][ii] = IT[mask].astype(np.int64)
        live[mask] = False
        n_dead += int(mask.sum())

    while n_dead < P:
        if n_dead and _COMPACT_FRACTION * n_dead >= P:
            handed = np.flatnonzero(live)
            _run(np.take(S, handed, axis=1), L, ch, out, done, dual=dual, max_iter=max_iter,
                 bland_after=bland_after, has_free=has_free)
            break
        if dual:
            step = _dual_select(S, Sf, T, L, ix, ch, out, live, bland_after, has_free, finish)
        else:
            step = _primal_select(S, Sf, T, L, ix, ch, out, live, bland_after, has_free, finish)
        if step is None:
            continue
        has, q, r, col, colidx, dq, lo_q, up_q, vq, delta, t, flip, leave_at_lo, degenerate, row_r = step
        over = has & (IT >= max_iter)
        if over.any():
            finish(over, _ITERLIMIT)
            has = has & ~over
        # problems that are not moving (finished now, or earlier) keep their final state
        # untouched: every update below is masked
        flip = flip & has
        piv = has & ~flip
        dx = np.where(has, t * delta, 0.0)  # signed step of the entering variable

        # move along the edge: entering variable by dx, basic values by -dx * column
        XB -= col[:m] * dx
        qP, rP = q * P, r * P
        rk = rP + ar
        iB = ix.B + rk
        db = Sf.take(iB)  # (4, P): VB, LB, UB, XB of the leaving variable (after the move)
        leave_sg = np.where(db[1] < db[2], np.where(leave_at_lo, -1.0, 1.0), 0.0)
        # new nonbasic data at position q: the leaving variable (pivot) or the flipped sign
        newN = dq.copy()
        newN[0] = np.where(piv, db[0], dq[0])
        newN[1] = np.where(piv, leave_sg, np.where(flip, -dq[1], dq[1]) if not dual else dq[1])
        newN[2] = np.where(piv, db[2] - db[1], dq[2])
        if has_free:
            newN[3] = np.where(piv, 0.0, dq[3])  # a free variable never leaves the basis
        # new basic data at row r: the entering variable
        newB = np.where(piv, np.stack([dq[0], lo_q, up_q, vq + dx]), db)
        Sf.put(ix.N + (qP + ar), newN)
        Sf.put(iB, newB)

        # condensed (Tucker) pivot on (r, q) where piv: rank-1 update, then column q
        colf = col.reshape(-1)
        p = np.where(piv, colf.take(rk), 1.0)
        ip = 1.0 / p
        if row_r is None:  # (the dual simplex has the pivot row already; flips do not change T)
            row_r = Sf.take(ix.Tn + (rP * n + ar))
        prow = row_r * ip  # (n, P): pivot row / pivot
        u = col * piv
        uf = u.reshape(-1)
        uf.put(rk, uf.take(rk) - piv)
        for i in range(m + 1):
            T[i] -= u[i] * prow
        # new column q: -col / p, and 1 / p in row r (unchanged where no pivot)
        newcol = col * np.where(piv, -ip, 1.0)
        ncf = newcol.reshape(-1)
        ncf.put(rk, np.where(piv, ip, ncf.take(rk)))
        Sf.put(colidx, newcol)

        IT += has
        S[L.RF] *= ~has  # the basis or the values moved: basic values no longer fresh from the data
        deg = has & degenerate
        DG[...] = (DG + 1.0) * deg + DG * ~has

    # keep the rows [0, fin) a finished column needs for its answer
    if handed is None:
        done.append(S[: L.fin])
    else:
        own = np.ones(P, dtype=bool)
        own[handed] = False
        done.append(np.take(S[: L.fin], np.flatnonzero(own), axis=1))


def _primal_select(S, Sf, T, L, ix, ch, out, live, bland_after, has_free, finish):
    """One primal iteration's choices for every column: entering q, leaving row r, step t.

    Returns None if no column moves, else the tuple consumed by :func:`_run`. Finishes
    (optimal, infeasible after phase 1, unbounded) the columns that stop here.
    """
    n, m, N = L.n, L.m, ch.N
    P = S.shape[1]
    ar = ix.ar
    nd = T[m]
    VN, SN, FN = S[L.sVN], S[L.sSN], S[L.sFN]
    VB, LB, UB, XB = S[L.sVB], S[L.sLB], S[L.sUB], S[L.sXB]
    DT, FT, PH, DG = S[L.DT], S[L.FT], S[L.PH], S[L.DG]
    ID_int = S[L.ID].astype(np.int64)
    big = float(n + m + 1)

    # phase 1: objective row from the current infeasibility pattern
    c1 = None
    ph = (PH != 0.0) & live
    if ph.any():
        c1 = _phase1_costs(XB, LB, UB, FT) * ph
        now_feas = ph & ~(c1 != 0.0).any(axis=0)
        if now_feas.any():  # feasible: switch to phase 2 (the real objective row)
            cB = _lookup(ch.cz, VB, ID_int, N)
            cN = _lookup(ch.cz, VN, ID_int, N)
            nd[...] = np.where(now_feas, _wT(cB, T[:m]) - cN, nd)
            PH[now_feas] = 0.0
            ph &= ~now_feas
        if ph.any():
            nd[...] = np.where(ph, _wT(c1, T[:m]), nd)
        else:
            c1 = None

    # pricing (Dantzig): score = improvement rate of each nonbasic variable
    score = nd * SN
    if has_free:
        score += np.abs(nd) * FN
    q, smax = _argmax0(score, ix.jn)
    has = (smax > DT) & live
    stop = live & ~has
    if stop.any():
        if c1 is not None:
            infeas = stop & ph
            if infeas.any():  # as in the dual: recompute the basic values once before deciding
                _infeasible_unless_rounding(S, L, ch, out, infeas, finish, c1=c1)
            stop &= ~infeas
        if stop.any():
            finish(stop, _OPTIMAL)
    if not has.any():
        return None

    bland = DG >= bland_after
    any_bland = bool(bland.any())
    if any_bland:  # Bland: the eligible variable of smallest index enters
        qb = np.where(score > DT, VN, big).argmin(axis=0)
        q = np.where(bland, qb, q)
    qP, dq, lo_q, up_q, vq, colidx, col = _entering(Sf, ix, ch, q, ID_int)
    delta = -dq[1]
    if has_free:
        delta -= dq[3] * np.sign(nd.reshape(-1).take(qP + ar))
    alpha = col[:m] * delta  # basic values move by -t * alpha

    # ratio test as rates: a row blocks at step 1 / rate; distances clipped at 0
    aabs = np.abs(alpha)
    a_eff = alpha * (aabs > _PIVOT_TOL * aabs.max(axis=0))
    if c1 is None:
        dl = np.maximum(XB - LB, 0.0) + _TINY  # room to decrease (_TINY: see rate)
        ndu = np.minimum(XB - UB, 0.0) - _TINY  # minus the room to increase
    else:  # infeasible rows may only move toward their violated bound, up to it
        below = c1 > 0.0
        above = c1 < 0.0
        dl = np.where(above, XB - UB, np.where(below, np.inf, np.maximum(XB - LB, 0.0))) + _TINY
        ndu = -np.where(below, LB - XB, np.where(above, np.inf, np.maximum(UB - XB, 0.0))) - _TINY
    # rate = 1 / ratio >= 0 (0: does not block); _TINY keeps it finite at a zero distance and
    # lets the larger pivot win among such (degenerate) rows
    rate = np.fmax(a_eff / dl, a_eff / ndu)
    r, rmax = _argmax0(rate, ix.jm)
    tmin = np.where(rmax > 0.0, 1.0 / rmax, np.inf)  # inf if nothing blocks
    if any_bland:  # Bland: among the minimum-ratio rows, the basic variable of smallest index leaves
        ratio = np.where(rate > 0.0, 1.0 / rate, np.inf)
        ties = ratio <= tmin * (1.0 + _TIE_TOL) + 1e40 * _TINY  # zero-distance rows: ratio ~ _TINY / |a|
        rb = np.where(ties, VB, big).argmin(axis=0)
        r = np.where(bland, rb, r)
    rng = dq[2]
    flip = rng <= tmin
    t = np.minimum(rng, tmin)
    unb = has & ~(t < np.inf)
    if unb.any():
        ph1 = unb & ph
        if ph1.any():  # cannot happen in exact arithmetic: phase 1 is bounded
            finish(ph1, _FAILED)
        un2 = unb & ~ph
        if un2.any():
            _record_unbounded(out, S, L, ch, un2, q, delta, alpha)
            finish(un2, _UNBOUNDED)
        has = has & ~unb
    # the leaving variable lands exactly on the bound it reached
    a_r = a_eff.reshape(-1).take(r * P + ar)
    if c1 is None:
        at_lo = a_r > 0.0
    else:
        c1r = c1.reshape(-1).take(r * P + ar)
        at_lo = np.where(a_r > 0.0, c1r >= 0.0, c1r > 0.0)
    return has, q, r, col, colidx, dq, lo_q, up_q, vq, delta, t, flip, at_lo, t <= _DEGENERATE_STEP, None


def _dual_select(S, Sf, T, L, ix, ch, out, live, bland_after, has_free, finish):
    """One dual-simplex iteration's choices for every column, with bound-flipping ratio test.

    The leaving row is the basic variable farthest outside its bounds (Bland mode: the
    infeasible one of smallest index). The entering variable comes from the dual ratio test on
    that row; up to _BFRT_FLIPS boxed candidates with the smallest ratios are passed (flipped to
    their other bound) while the dual objective keeps improving (the slope stays positive).
    Returns None if no column moves, else the tuple consumed by :func:`_run`; the flips are
    applied here. Finishes (optimal, infeasible) the columns that stop here.
    """
    n, m = L.n, L.m
    P = S.shape[1]
    ar = ix.ar
    nd = T[m]
    VN, SN, FN = S[L.sVN], S[L.sSN], S[L.sFN]
    VB, LB, UB, XB = S[L.sVB], S[L.sLB], S[L.sUB], S[L.sXB]
    FT, DG = S[L.FT], S[L.DG]
    ID_int = S[L.ID].astype(np.int64)
    big = float(n + m + 1)

    # leaving row: largest bound violation
    vlo = LB - XB
    viol = np.maximum(vlo, XB - UB)
    r, vmax = _argmax0(viol, ix.jm)
    has = (vmax > FT) & live
    stop = live & ~has
    if stop.any():
        finish(stop, _OPTIMAL)
    if not has.any():
        return None
    bland = DG >= bland_after
    any_bland = bool(bland.any())
    if any_bland:
        rb = np.where(viol > FT, VB, big).argmin(axis=0)
        r = np.where(bland, rb, r)
    rP = r * P
    rk = rP + ar
    below = vlo.reshape(-1).take(rk) > 0.0  # the leaving variable must rise to its lower bound
    slope = viol.reshape(-1).take(rk)  # rate of dual improvement; falls as candidates are passed
    sigma = np.where(below, 1.0, -1.0)

    # dual ratio test on the pivot row: rate = 1 / ratio = |a_rj| / |d_j| for eligible candidates
    # (0 for the others); _TINY keeps it finite where d_j = 0 and lets the larger pivot win there
    arow = Sf.take(ix.Tn + (rP * n + ar))  # (n, P): row r of B^-1 N
    aabs = np.abs(arow)
    ptol = _PIVOT_TOL * aabs.max(axis=0)
    # eligible: moves the leaving row toward its bound (sign), by a large enough pivot; for
    # SN = +-1, arow * SN * sigma is +-|arow|
    elig = arow * (SN * sigma) > ptol
    den = _TINY - np.minimum(nd * SN, 0.0)  # |reduced cost| + _TINY (dual feasible: nd * SN <= 0)
    if has_free:
        den += np.abs(nd) * FN
        elig |= (FN != 0.0) & (aabs > ptol)
    rate = aabs / den * elig
    jq, rmax, key = _argmax0(rate, ix.jn, keys=True)
    none = has & ~(rmax > 0.0)
    if none.any():  # nothing can move the leaving row toward its bound
        has = has & ~none
        # first recompute the basic values from the data (the violation may be rounding);
        # infeasible only if the row is still stuck at the same basis with exact values
        _infeasible_unless_rounding(S, L, ch, out, none, finish, row=r, sigma=sigma)
        if not has.any():
            return None
    if any_bland:  # Bland: among the minimum-ratio candidates, the smallest index enters
        ratio = np.where(elig, (den - _TINY) / np.where(elig, aabs, 1.0), np.inf)
        rmin = ratio.min(axis=0)
        jb = np.where(ratio <= rmin * (1.0 + _TIE_TOL) + _TINY, VN, big).argmin(axis=0)
        jq = np.where(bland, jb, jq)
    # bound-flipping passes: pass (flip) the best candidate while the dual objective still
    # improves beyond its breakpoint (slope stays positive) and another candidate is left
    kf, af = key.reshape(-1), aabs.reshape(-1)
    flips = []
    for _ in range(_BFRT_FLIPS):
        jk = jq * P + ar
        w = af.take(jk) * Sf.take(L.RN * P + jk)  # slope lost by passing it: |a_rj| * range (inf if not boxed)
        can = has & (slope - w > 0.0)
        if any_bland:
            can &= ~bland
        if not can.any():
            break
        # pass the candidate: its rate becomes 0, whose key is its row index alone; the next
        # best follows (a column without another eligible candidate gets 0 and does not pass;
        # its key is not looked at again: it cannot pass in a later round either)
        kf.put(jk, np.where(can, jq, kf.take(jk)))
        j2, r2 = _argmax_keys(key)
        can &= r2 > 0.0
        slope = np.where(can, slope - w, slope)
        flips.append((jq, can))
        jq = np.where(can, j2, jq)
        rmax = np.where(can, r2, rmax)
    q = jq
    # apply the flips of passed candidates: x_j to its other bound, basic values follow (on the
    # columns that flip only: a pass flips a fraction of them)
    for jf, mask in flips:
        cols = np.flatnonzero(mask)
        base = jf.take(cols) * P + cols  # flat offset of nonbasic position jf in row 0
        i_sn = L.SN * P + base
        sn = Sf.take(i_sn)
        dx = -sn * Sf.take(i_sn + (L.RN - L.SN) * P)  # +range from the lower bound, -range from the upper
        XB[:, cols] -= Sf.take(ix.Tc + base) * dx
        Sf.put(i_sn, -sn)
    _, dq, lo_q, up_q, vq, colidx, col = _entering(Sf, ix, ch, q, ID_int)
    # the leaving variable goes exactly to its violated bound: x_Br - a_rq * dxq = bound
    a_rq = np.where(has, col.reshape(-1).take(rk), 1.0)
    xr = XB.reshape(-1).take(rk)
    target = Sf.take(np.where(below, L.LB * P, L.UB * P) + rk)
    dxq = (xr - target) / a_rq
    delta = np.where(dxq >= 0.0, 1.0, -1.0)
    t = np.abs(dxq)
    flip = np.zeros(P, dtype=bool)
    degenerate = rmax * _DEGENERATE_STEP >= 1.0  # dual step 1 / rmax at most _DEGENERATE_STEP
    return has, q, r, col, colidx, dq, lo_q, up_q, vq, delta, t, flip, below, degenerate, arow


def _entering(Sf: np.ndarray, ix: _Idx, ch: _Chunk, q: np.ndarray, ID_int: np.ndarray):
    """The entering variable at nonbasic position ``q`` (P,) of each column, for either loop.

    Returns ``qP = q * P``; ``dq`` (3 or 4, P): its VN, SN, RN (, FN) rows; its bounds ``lo_q``,
    ``up_q`` and current value ``vq`` (P,); the flat indices ``colidx`` of its tableau column
    and the column itself (m + 1, P), objective row included.
    """
    qP = q * ix.ar.size
    dq = Sf.take(ix.N + (qP + ix.ar))
    zq = dq[0].astype(np.int64) * ch.N + ID_int
    lo_q, up_q = ch.loz.reshape(-1).take(zq), ch.upz.reshape(-1).take(zq)
    vq = np.where(dq[1] > 0.0, up_q, np.where(lo_q > -np.inf, lo_q, 0.0))
    colidx = ix.T + (qP + ix.ar)
    return qP, dq, lo_q, up_q, vq, colidx, Sf.take(colidx)


def _infeasible_unless_rounding(S, L: _Layout, ch: _Chunk, out, mask, finish, **farkas) -> None:
    """The columns ``mask`` look infeasible (no step reduces the bound violation). Those whose
    basic values are not fresh from the data get them recomputed once and go on (the violation
    may be rounding); the others are infeasible: :func:`_record_farkas` with ``farkas``
    (``c1=`` for the primal phase 1, ``row=, sigma=`` for the dual) and ``finish``."""
    fresh = mask & (S[L.RF] == 0.0)
    if fresh.any():
        _refresh_basic_values(S, L, ch, fresh)
    stuck = mask & ~fresh
    if stuck.any():
        _record_farkas(out, S, L, ch, stuck, **farkas)
        finish(stuck, _INFEASIBLE)


def _finalize(S: np.ndarray, L: _Layout, ch: _Chunk, out, *, refine: bool) -> None:
    """Read x and y off the final bases of the optimal columns of S (rows [0, fin) of the state,
    one column per problem of the chunk, in chunk order).

    ``y = B^-T c_B`` from the tableau; with ``refine``, one step of iterative refinement from
    the original data: ``x_B += B^-1 (h - G x - s)`` and ``y += B^-T (c_B - B^T y)``.
    """
    n, m = L.n, L.m
    opt = out["code"] == _OPTIMAL  # the columns of S are the chunk's problems, in order
    if not opt.any():
        return
    every = bool(opt.all())
    F = S if every else S[:, opt]
    ii = np.flatnonzero(opt)
    Q = ii.size
    bas = _Basis(F, L, ch, ii)
    XB = F[L.sXB]
    y = bas.btsolve(bas.cB)
    z = bas.z(XB)
    if refine:
        GT = ch.GT if every else np.take(ch.GT.reshape(m * n, ch.N), ii, axis=1).reshape(m, n, Q)
        hT = ch.hT if every else np.take(ch.hT, ii, axis=1)
        for _ in range(_REFINE_STEPS):
            rho = hT - _mv(GT, z[:n]) - z[n:]
            XB = XB + bas.bsolve(rho)
            z.reshape(-1).put(bas.kB, XB)
            ext = np.concatenate([_wT(y, GT), y], axis=0)  # (n + m, Q): a_j . y for every variable j
            y = y + bas.btsolve(bas.cB - ext.reshape(-1).take(bas.kB))
    if every:
        out["xT"][...] = z[:n]
        out["yT"][...] = y
    else:
        out["xT"][:, ii] = z[:n]
        out["yT"][:, ii] = y


def _refresh_basic_values(S, L: _Layout, ch: _Chunk, mask) -> None:
    """Recompute the basic values of the columns ``mask`` from the original data (one step of
    iterative refinement with the tableau's B^-1) and mark them fresh (row RF)."""
    n, m = L.n, L.m
    F = S[:, mask]
    ids = F[L.ID].astype(np.int64)
    Q = ids.size
    bas = _Basis(F, L, ch, ids)
    XB = F[L.sXB]
    z = bas.z(XB)
    GT = np.take(ch.GT.reshape(m * n, ch.N), ids, axis=1).reshape(m, n, Q)
    rho = np.take(ch.hT, ids, axis=1) - _mv(GT, z[:n]) - z[n:]
    cols = np.flatnonzero(mask)
    S[L.XB : L.XB + m, cols] = XB + bas.bsolve(rho)
    S[L.RF, cols] = 1.0


def _record_farkas(out, S, L: _Layout, ch: _Chunk, mask, *, c1=None, row=None, sigma=None) -> None:
    """Store the Farkas multipliers w = B^-T v of the columns ``mask`` that stopped infeasible.

    Primal phase 1: v = the phase-1 costs ``c1`` (m, P); dual simplex: v = sigma e_row for the
    leaving row that no variable can move toward its bound (sigma = +1 below, -1 above).
    """
    m = L.m
    F = S[:, mask]
    Q = F.shape[1]
    ids = F[L.ID].astype(np.int64)
    if c1 is not None:
        v = c1[:, mask]
    else:
        v = np.zeros((m, Q))
        v[row[mask], np.arange(Q)] = sigma[mask]
    out["farkas"][ids] = _Basis(F, L, ch, ids).btsolve(v).T


def _argmax0(a: np.ndarray, j: np.ndarray, *, keys: bool = False):
    """Index and (rounded) value of the maximum over axis 0 of ``a`` (k, P), for a positive maximum.

    ``j`` is ``arange(k)`` as a (k, 1) int64 column. The row index is written into the low bits
    of each float64's bit pattern and one integer max is taken: for non-negative floats the
    integer order of the bit patterns is the float order, and negative floats have negative
    patterns. So where the maximum is positive, the index returned is that of a row holding the
    maximum up to its last few mantissa bits (a relative 1e-14 or so, immaterial to the pricing
    and ratio rules, which need *an* eligible row) and the value is that maximum, rounded down
    in those bits. Deterministic; several times faster than ``np.argmax(axis=0)`` here. ``a``
    must not contain NaN. With ``keys``, the (k, P) key array is returned as a third value:
    setting an entry of it to its bare row index is setting that value to 0 (for a rerun of
    the maximum with :func:`_argmax_keys`, as the bound-flipping ratio test does).
    """
    k = a.shape[0]
    key = a.view(np.int64) & ~_low_mask(k)
    key |= j
    if keys:
        return (*_argmax_keys(key), key)
    return _argmax_keys(key)


def _low_mask(k: int) -> np.int64:
    """The low bits of a float64 pattern that hold a row index below ``k`` (see _argmax0)."""
    return np.int64((1 << max(1, (k - 1).bit_length())) - 1)


def _argmax_keys(key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index and value of the maximum over axis 0 of the keys (k, P) built by :func:`_argmax0`."""
    low = _low_mask(key.shape[0])
    km = key.max(axis=0)
    return km & low, (km & ~low).view(np.float64)


def _mv(GT: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(m, P) = G @ v per problem for GT (m, n, P), v (n, P); fixed summation order."""
    out = GT[:, 0, :] * v[0]
    for j in range(1, GT.shape[1]):
        out += GT[:, j, :] * v[j]
    return out


def _wT(w: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(n, P) = sum_i w_i T_i per problem for w (m, P), T (m, n, P); fixed summation order."""
    out = w[0] * T[0]
    for i in range(1, T.shape[0]):
        out += w[i] * T[i]
    return out


def _lookup(table: np.ndarray, var: np.ndarray, cols: np.ndarray, stride: int) -> np.ndarray:
    """(k, P) ``table[var[a, p], cols[p]]`` for a (K, stride) table and float indices var (k, P)."""
    return table.reshape(-1).take(var.astype(np.int64) * stride + cols)


def _phase1_costs(xB: np.ndarray, loB: np.ndarray, upB: np.ndarray, ftol: np.ndarray) -> np.ndarray:
    """(m, P) phase-1 costs of the basic variables: +1 below its lower bound, -1 above its upper."""
    return (xB < loB - ftol).astype(float) - (xB > upB + ftol).astype(float)


class _Basis:
    """The final bases of Q columns of the state (rows [0, fin) suffice), for reading answers off.

    Holds the tableau rows ``Tm`` = B^-1 N (m, n, Q), flat indices of each nonbasic position and
    basic row into (n + m, Q) arrays (``kN``, ``kB``) and of the slack each one is into
    (m + 1, Q) arrays (``sNk``, ``sBk``; row m for non-slacks), the nonbasic values ``XN`` and
    the basic costs ``cB``. Column i of B^-1 is ``T[:m, j]`` for slack i nonbasic at position j,
    and ``e_r`` for slack i basic in row r (B e_r is then the slack's own column e_i).
    """

    def __init__(self, F: np.ndarray, L: _Layout, ch: _Chunk, ids: np.ndarray) -> None:
        n, m = L.n, L.m
        Q = F.shape[1]
        self.n, self.m, self.Q = n, m, Q
        ar = np.arange(Q)
        self.Tm = F[L.sTm].reshape(m, n, Q)
        vn = F[L.sVN].astype(np.int64)
        vb = F[L.sVB].astype(np.int64)
        self.kN, self.kB = vn * Q + ar, vb * Q + ar
        self.sNk = np.where(vn >= n, vn - n, m) * Q + ar
        self.sBk = np.where(vb >= n, vb - n, m) * Q + ar
        zN = vn * ch.N + ids
        lo, up = ch.loz.reshape(-1).take(zN), ch.upz.reshape(-1).take(zN)
        self.XN = np.where(F[L.sSN] > 0.0, up, np.where(lo > -np.inf, lo, 0.0))
        self.cB = ch.cz.reshape(-1).take(vb * ch.N + ids)

    def bsolve(self, v: np.ndarray) -> np.ndarray:
        """(m, Q) B^-1 v."""
        buf = np.empty((self.m + 1, self.Q))
        buf[: self.m] = v
        buf[self.m] = 0.0
        bf = buf.reshape(-1)
        return _mv(self.Tm, bf.take(self.sNk)) + bf.take(self.sBk)

    def btsolve(self, v: np.ndarray) -> np.ndarray:
        """(m, Q) B^-T v: entry i is column i of B^-1 dotted with v."""
        y = np.zeros((self.m + 1, self.Q))  # row m: dump for non-slacks
        yf = y.reshape(-1)
        yf.put(self.sNk, _wT(v, self.Tm))
        yf.put(self.sBk, v)
        return y[: self.m]

    def z(self, XB: np.ndarray) -> np.ndarray:
        """(n + m, Q) every variable's value (x then slacks) for basic values XB (m, Q)."""
        z = np.empty((self.n + self.m, self.Q))
        zf = z.reshape(-1)
        zf.put(self.kN, self.XN)
        zf.put(self.kB, XB)
        return z


def _record_unbounded(out, S, L: _Layout, ch: _Chunk, mask, q, delta, alpha) -> None:
    """Store the feasible point and the improving ray (x parts) of the problems ``mask``."""
    n, m = L.n, L.m
    ii = np.flatnonzero(mask)
    k = ii.size
    F = S[:, ii]
    ids = F[L.ID].astype(np.int64)
    out["xT"][:, ids] = _Basis(F, L, ch, ids).z(F[L.sXB])[:n]
    ray = np.zeros((k, n + 1))
    ent = F[L.sVN][q[ii], np.arange(k)].astype(np.int64)
    ray[np.arange(k), np.where(ent < n, ent, n)] = delta[ii]
    vb = F[L.sVB].astype(np.int64)
    for r in range(m):
        ray[np.arange(k), np.where(vb[r] < n, vb[r], n)] = -alpha[r, ii]
    out["ray"][ids] = ray[:, :n]


# --------------------------------------------------------------------------------------------
# public entry point
# --------------------------------------------------------------------------------------------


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
    refine: bool = True,
) -> BatchedLPResult:
    """Solve the N LPs of ``lp`` together; certify each answer; re-solve uncertified ones by HiGHS.

    Parameters
    ----------
    lp : the batch (maximize ``c.x`` s.t. ``G x <= h``, ``lb <= x <= ub``), N problems of n
        variables and m rows. c, G and h must be finite; lb/ub may be infinite.
    chunk_size : problems advanced together (default :func:`default_chunk_size`). Results do not
        depend on it, bit for bit.
    tol : certification tolerance: each of the relative primal residual, dual residual and
        duality gap of :func:`lp_certificate` at most ``tol``; Farkas margin above ``tol`` with
        residual at most ``tol``; ray violation at most ``tol`` and gain above ``tol``.
    fallback : re-solve every problem that does not certify (or that the engine gives up on) by
        highspy, alone, and certify HiGHS's answer the same way. If False, such problems keep
        the engine's status word, except that an uncertified ``optimal`` becomes ``failed``.
    workers : processes to split the chunks over (1: this process). Results are identical.
    method : ``"auto"`` (dual simplex where the start is dual feasible, primal simplex
        elsewhere) or ``"primal"`` (primal simplex for every problem).
    max_iter : iteration cap per problem (default ``50 * (n + m) + 100``).
    bland_after : consecutive degenerate steps after which a problem uses Bland's rule.
    refine : refine x and y from the final basis and the original data (one step of iterative
        refinement, in float64); False reports the tableau's values.

    Problems whose data are not finite (NaN anywhere, or infinite c, G, h) are not attempted:
    status ``failed``. Problems whose bounds cross (``lb > ub``, ``lb = +inf`` or
    ``ub = -inf``) are ``infeasible``, certified by the bounds themselves.

    Returns
    -------
    :class:`BatchedLPResult`.
    """
    t0 = time.perf_counter()
    if not isinstance(lp, StandardLP):
        raise SolverError(f"batched-simplex: expected a StandardLP, got {type(lp).__name__}")
    N, n, m = lp.N, lp.n, lp.m
    if not (tol > 0.0 and math.isfinite(tol)):
        raise SolverError(f"batched-simplex: tol must be a positive finite number, got {tol!r}")
    if chunk_size is None:
        chunk_size = default_chunk_size(n, m)
    chunk_size = int(chunk_size)
    if chunk_size < 1:
        raise SolverError(f"batched-simplex: chunk_size must be >= 1, got {chunk_size}")
    if max_iter is None:
        max_iter = 50 * (n + m) + 100
    workers = int(workers)
    if workers < 1:
        raise SolverError(f"batched-simplex: workers must be >= 1, got {workers}")
    if method not in ("auto", "primal"):
        raise SolverError(f"batched-simplex: method must be 'auto' or 'primal', got {method!r}")

    if np.isfinite(lp.c).all() and np.isfinite(lp.G).all() and np.isfinite(lp.h).all():
        bad = np.zeros(N, dtype=bool)  # (the common case, without per-problem reductions)
    else:
        bad = ~(np.isfinite(lp.c).all(axis=1) & np.isfinite(lp.G).all(axis=(1, 2)) & np.isfinite(lp.h).all(axis=1))
    bad |= np.isnan(lp.lb).any(axis=1) | np.isnan(lp.ub).any(axis=1)
    with np.errstate(invalid="ignore"):
        crossed = ~bad & ((lp.lb > lp.ub) | (lp.lb == np.inf) | (lp.ub == -np.inf)).any(axis=1)
    ok = ~bad & ~crossed
    work = lp if ok.all() else lp.take(ok)

    opts = dict(chunk_size=chunk_size, tol=tol, fallback=fallback, max_iter=max_iter, bland_after=bland_after,
                refine=refine, method=method)
    if work.N == 0:
        parts = [_solve_range(work, 0, 0, **opts)]
    elif workers == 1 or work.N <= chunk_size:
        parts = [_solve_range(work, 0, work.N, **opts)]
    else:
        parts = _solve_parallel(work, workers, **opts)
    res = parts[0] if len(parts) == 1 else {k: np.concatenate([p[k] for p in parts], axis=0) for k in parts[0]}
    if not ok.all():
        full = _empty_results(N, n, m)
        for k, v in res.items():
            full[k][ok] = v
        full["status"][bad] = "failed"
        full["status"][crossed] = "infeasible"
        full["certified"][crossed] = True  # lb_j > ub_j is its own proof
        res = full
    return BatchedLPResult(
        status=res["status"],
        x=res["x"],
        y=res["y"],
        objective=res["objective"],
        iterations=res["iterations"],
        certified=res["certified"],
        fallback=res["fallback"],
        primal_residual=res["primal_residual"],
        dual_residual=res["dual_residual"],
        gap=res["gap"],
        farkas=res["farkas"],
        ray=res["ray"],
        tol=tol,
        seconds=time.perf_counter() - t0,
    )


def _empty_results(N: int, n: int, m: int) -> dict[str, np.ndarray]:
    return dict(
        status=np.full(N, "not_solved", dtype="<U16"),
        x=np.full((N, n), np.nan),
        y=np.full((N, m), np.nan),
        objective=np.full(N, np.nan),
        iterations=np.zeros(N, dtype=np.int64),
        certified=np.zeros(N, dtype=bool),
        fallback=np.zeros(N, dtype=bool),
        primal_residual=np.full(N, np.inf),
        dual_residual=np.full(N, np.inf),
        gap=np.full(N, np.inf),
        farkas=np.full((N, m), np.nan),
        ray=np.full((N, n), np.nan),
    )


def _solve_range(lp: StandardLP, start: int, stop: int, *, chunk_size, tol, fallback, max_iter, bland_after, refine,
                 method):
    """Solve problems ``start:stop`` of ``lp`` chunk by chunk; returns a dict of per-problem arrays."""
    out = _empty_results(stop - start, lp.n, lp.m)
    for a in range(start, stop, chunk_size):
        b = min(a + chunk_size, stop)
        sub = lp.take(slice(a, b))
        raw = _solve_chunk(  # (the chunk's problem-last copies are made from these views)
            sub.c, sub.G, sub.h, sub.lb, sub.ub, max_iter=max_iter, bland_after=bland_after, refine=refine,
            method=method,
        )
        code, x, y = raw["code"], raw["x"], raw["y"]
        if _TEST_HOOK is not None:
            x, y, code = _TEST_HOOK(x.copy(), y.copy(), code.copy())
        _certify_into(out, a - start, sub, _nlast_view(raw["chunk"]), code, x, y, raw["farkas"], raw["ray"], raw["iters"], tol)
    bad = np.flatnonzero(~out["certified"])
    if bad.size and fallback:
        _fallback_into(out, lp, start, bad, tol)
    elif bad.size:
        engine_said_optimal = out["status"][bad] == "optimal"
        out["status"][bad[engine_said_optimal]] = "failed"
    return out


def _nlast_view(ch: _Chunk) -> StandardLP:
    """The chunk's LP as views of its problem-last copies (the same numbers as the chunk).

    :func:`lp_certificate` on these views reduces over the few rows and columns with the
    problem axis contiguous, about three times faster than on the problem-first arrays.
    """
    return StandardLP(ch.cT.T, ch.GT.transpose(2, 0, 1), ch.hT.T, ch.lbT.T, ch.ubT.T)


def _certificate(lpv: StandardLP, x: np.ndarray, y: np.ndarray):
    """lp_certificate on problem-last views; a 1-problem chunk is computed as 2 copies of itself,
    so that numpy sums each problem in the same order whatever the chunk size."""
    if lpv.N != 1:
        return lp_certificate(lpv, x, y)
    def two(a):  # (1, ...) problem-first view -> 2 copies, problem axis last, viewed back
        return np.ascontiguousarray(np.repeat(np.moveaxis(a, 0, -1), 2, axis=-1)).transpose(-1, *range(a.ndim - 1))

    pr, du, gp = lp_certificate(StandardLP(two(lpv.c), two(lpv.G), two(lpv.h), two(lpv.lb), two(lpv.ub)), two(x), two(y))
    return pr[:1], du[:1], gp[:1]


def _certify_into(out, off, sub: StandardLP, subv: StandardLP, code, x, y, farkas, ray, iters, tol) -> None:
    """Certify one chunk's raw answers and store them at rows ``off:off+len`` of ``out``.

    ``sub``: the chunk's LP (problem-first, as given); ``subv``: the same as problem-last views.
    """
    k = code.shape[0]
    sl = slice(off, off + k)
    out["iterations"][sl] = iters
    status = _STATUS_WORDS[code]
    cert = np.zeros(k, dtype=bool)
    # (NaN in x or y, as in the columns that are not optimal, gives inf residuals: no false certificate)
    pr, du, gp = _certificate(subv, x, y)
    opt = code == _OPTIMAL
    pr = np.where(opt, pr, np.inf)
    du = np.where(opt, du, np.inf)
    gp = np.where(opt, gp, np.inf)
    cert |= opt & (pr <= tol) & (du <= tol) & (gp <= tol)
    inf_ = code == _INFEASIBLE
    if inf_.any():
        marg, fres = farkas_margin(sub, np.where(np.isnan(farkas), 0.0, farkas))
        cert |= inf_ & (marg > tol) & (fres <= tol)
    unb = code == _UNBOUNDED
    if unb.any():
        xs = np.where(np.isnan(x), 0.0, x)
        prx, _, _ = lp_certificate(sub, xs, np.zeros_like(y))
        viol, gain = ray_check(sub, np.where(np.isnan(ray), 0.0, ray))
        cert |= unb & (prx <= tol) & (viol <= tol) & (gain > tol) & np.isfinite(x).all(axis=1)
    out["status"][sl] = status
    out["certified"][sl] = cert
    out["primal_residual"][sl] = pr
    out["dual_residual"][sl] = du
    out["gap"][sl] = gp
    c_x = sub.c[:, 0] * x[:, 0]  # c.x summed in a fixed order (the same for any chunk size); used where optimal
    for j in range(1, sub.n):
        c_x += sub.c[:, j] * x[:, j]
    out["objective"][sl] = np.where(opt & cert, c_x, np.where(unb & cert, np.inf, np.nan))
    keep_x = (opt | unb) & cert
    out["x"][sl] = np.where(keep_x[:, None], x, np.nan)
    out["y"][sl] = np.where((opt & cert)[:, None], y, np.nan)
    out["farkas"][sl] = np.where((inf_ & cert)[:, None], farkas, np.nan)
    out["ray"][sl] = np.where((unb & cert)[:, None], ray, np.nan)


def _fallback_into(out, lp: StandardLP, start: int, bad: np.ndarray, tol: float) -> None:
    """Re-solve problems ``start + bad`` one by one with highspy and certify HiGHS's answers."""
    from thumbopt.solvers._highs_single import HighsSingle

    solver = HighsSingle(feasibility_tol=min(1e-7, 0.1 * tol))
    n, m = lp.n, lp.m
    for i in bad:
        k = start + int(i)
        ans = solver.solve(lp.c[k], lp.G[k], lp.h[k], lp.lb[k], lp.ub[k])
        out["fallback"][i] = True
        out["iterations"][i] = ans.iterations
        one = lp.take(slice(k, k + 1))
        x = np.full(n, np.nan)
        y = np.full(m, np.nan)
        cert = False
        status = ans.status
        if ans.status == "optimal":
            pr, du, gp = lp_certificate(one, ans.x[None, :], ans.y[None, :])
            cert = bool(pr[0] <= tol and du[0] <= tol and gp[0] <= tol)
            out["primal_residual"][i], out["dual_residual"][i], out["gap"][i] = pr[0], du[0], gp[0]
            if cert:
                x, y = ans.x, ans.y
                out["objective"][i] = float(lp.c[k] @ ans.x)
            else:
                status = "inaccurate"
                out["objective"][i] = np.nan
        elif ans.status == "infeasible":
            out["objective"][i] = np.nan
            if ans.farkas is not None:  # HiGHS's dual ray, either sign (its convention varies)
                for w in (ans.farkas, -ans.farkas):
                    marg, fres = farkas_margin(one, w[None, :])
                    if marg[0] > tol and fres[0] <= tol:
                        cert = True
                        out["farkas"][i] = w
                        break
        elif ans.status == "unbounded":
            out["objective"][i] = np.inf
            if ans.x is not None and ans.ray is not None:
                prx, _, _ = lp_certificate(one, ans.x[None, :], np.zeros((1, m)))
                viol, gain = ray_check(one, ans.ray[None, :])
                cert = bool(prx[0] <= tol and viol[0] <= tol and gain[0] > tol)
                if cert:
                    x = ans.x
                    out["ray"][i] = ans.ray
        else:
            out["objective"][i] = np.nan
        out["status"][i] = status
        out["certified"][i] = cert
        out["x"][i] = x
        out["y"][i] = y


#: The batch of the current parallel solve, inherited by forked workers (no pickling of the input).
_FORK_LP: StandardLP | None = None


def _worker(args):
    lp, a, b, opts = args
    if lp is None:  # forked: the batch is inherited from the parent
        lp = _FORK_LP
    return _solve_range(lp, a, b, **opts)


def _solve_parallel(lp: StandardLP, workers: int, **opts):
    """Split the batch into ``workers`` contiguous, chunk-aligned ranges, one process each.

    On platforms with ``fork`` the workers inherit the batch (only the results travel back);
    elsewhere each range is pickled to a spawned process.
    """
    import concurrent.futures as cf
    import multiprocessing as mp

    global _FORK_LP
    N, cs = lp.N, opts["chunk_size"]
    n_chunks = -(-N // cs)
    per = -(-n_chunks // workers)
    bounds = [(i * per * cs, min(N, (i + 1) * per * cs)) for i in range(workers) if i * per * cs < N]
    fork = "fork" in mp.get_all_start_methods()
    ctx = mp.get_context("fork" if fork else "spawn")
    _FORK_LP = lp if fork else None
    try:
        with cf.ProcessPoolExecutor(max_workers=len(bounds), mp_context=ctx) as ex:
            jobs = [(None, a, b, opts) if fork else (lp.take(slice(a, b)), 0, b - a, opts) for a, b in bounds]
            return [f.result() for f in [ex.submit(_worker, j) for j in jobs]]
    finally:
        _FORK_LP = None


def register() -> None:
    """Register the ``batched-simplex`` backend (it lives in :mod:`.batched_simplex_backend`)."""
    from thumbopt.solvers.batched_simplex_backend import register as _register

    _register()
