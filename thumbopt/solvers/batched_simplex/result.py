"""The answer of the batched LP engine: :class:`BatchedLPResult`, status words, chunk sizes."""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from thumbopt.solvers.batched_simplex import kernel

#: Status word of each kernel code (index = code). A crossed-bounds LP is ``infeasible``; one with
#: bad data (not attempted) ``failed``.
STATUS_WORDS = np.array(
    ["not_solved", "optimal", "infeasible", "unbounded", "iteration_limit", "failed", "infeasible", "failed"],
    dtype="<U16",
)
assert STATUS_WORDS[kernel.CROSSED] == "infeasible" and STATUS_WORDS[kernel.BAD_DATA] == "failed"

#: Target bytes of one chunk's data and answers (c, G, h, lb, ub, x, y): the chunk is certified
#: right after the kernel, while they are still in the CPU's cache.
_CHUNK_TARGET_BYTES = 2**20


def default_chunk_size(n: int, m: int) -> int:
    """Default number of LPs with ``n`` variables and ``m`` rows solved and certified together.

    About 1 MiB of the chunk's data and answers (``m n + 4 n + 2 m`` floats per LP: 1285 seed
    LPs), clamped to [256, 65536]: the certificate reads them while they are in cache, and each
    call of it still covers many LPs.
    """
    per_lp = 8 * (m * n + 4 * n + 2 * m)
    return int(min(65536, max(256, _CHUNK_TARGET_BYTES // max(per_lp, 1))))


class Answers:
    """The per-LP arrays of one solve while it is being made (kernel, certificate, fallback).

    ``code`` (N,) int8 kernel codes; ``iterations`` (N,) int64; ``objective`` (N,); ``x``
    (N, n); ``y`` (N, m); ``farkas`` (N, m) and ``ray`` (N, n) (made when first used);
    ``certified``, ``fallback`` (N,) bool; ``primal_residual``, ``dual_residual``, ``gap`` (N,);
    ``status`` (N,) str once :meth:`words` has run. The kernel writes every entry of the first
    five; the Farkas vectors and rays it finds are copied in by :meth:`keep_special`.
    """

    def __init__(self, N: int, n: int, m: int) -> None:
        self.code = np.empty(N, dtype=np.int8)
        self.iterations = np.empty(N, dtype=np.int64)
        self.objective = np.empty(N)
        self.x = np.empty((N, n))
        self.y = np.empty((N, m))
        self.N, self.n, self.m = N, n, m
        self._farkas: np.ndarray | None = None  # made when the first LP needs one (few do)
        self._ray: np.ndarray | None = None
        self._lock = threading.Lock()
        self.certified = np.zeros(N, dtype=bool)
        self.fallback = np.zeros(N, dtype=bool)
        self.primal_residual = np.empty(N)
        self.dual_residual = np.empty(N)
        self.gap = np.empty(N)
        self.status = np.empty(N, dtype="<U16")

    @property
    def farkas(self) -> np.ndarray:
        """(N, m), NaN rows but where an LP has a Farkas vector (made on first use)."""
        self._make_special()
        assert self._farkas is not None
        return self._farkas

    @property
    def ray(self) -> np.ndarray:
        """(N, n), NaN rows but where an LP has an improving ray (made on first use)."""
        self._make_special()
        assert self._ray is not None
        return self._ray

    def _make_special(self) -> None:
        if self._farkas is None:
            with self._lock:
                if self._farkas is None:
                    self._ray = np.full((self.N, self.n), np.nan)
                    self._farkas = np.full((self.N, self.m), np.nan)

    def has_special(self) -> bool:
        """Whether any LP of the batch kept a Farkas vector or a ray."""
        return self._farkas is not None

    def keep_special(self, a: int, codes: np.ndarray, farkas: np.ndarray, ray: np.ndarray) -> None:
        """Copy the Farkas vectors and rays of LPs ``a : a + len(codes)`` out of the kernel's
        block buffers (rows ``0 : len(codes)``), where the codes say there are any."""
        has = np.flatnonzero((codes == kernel.INFEASIBLE) | (codes == kernel.UNBOUNDED))
        if has.size:
            self.farkas[a + has] = farkas[has]
            self.ray[a + has] = ray[has]

    def mask_special(self, index: np.ndarray) -> None:
        """NaN as the Farkas vectors and rays of LPs ``index`` (where any were kept)."""
        if self._farkas is not None and self._ray is not None:
            self._farkas[index] = np.nan
            self._ray[index] = np.nan

    def words(self) -> None:
        """Fill ``status`` with the word of each kernel code (a fill and a patch: several times
        faster than a take of unicode strings when most LPs are optimal)."""
        self.status.fill("optimal")
        other = np.flatnonzero(self.code != kernel.OPTIMAL)
        if other.size:
            self.status[other] = STATUS_WORDS[self.code[other]]

    def result(self, tol: float, seconds: float) -> BatchedLPResult:
        return BatchedLPResult(
            status=self.status,
            x=self.x,
            y=self.y,
            objective=self.objective,
            iterations=self.iterations,
            certified=self.certified,
            fallback=self.fallback,
            primal_residual=self.primal_residual,
            dual_residual=self.dual_residual,
            gap=self.gap,
            # (without an infeasible or unbounded LP: read-only NaN arrays that take no memory)
            farkas=self._farkas if self._farkas is not None else np.broadcast_to(np.nan, (self.N, self.m)),
            ray=self._ray if self._ray is not None else np.broadcast_to(np.nan, (self.N, self.n)),
            tol=tol,
            seconds=seconds,
        )


@dataclass(frozen=True)
class BatchedLPResult:
    """Result of :func:`~thumbopt.solvers.batched_simplex.solve_standard_lp` for N LPs with n
    variables and m rows.

    Attributes
    ----------
    status : (N,) str, one of ``optimal``, ``infeasible``, ``unbounded``, ``inaccurate``
        (HiGHS said optimal but its answer failed the certificate), ``iteration_limit``,
        ``failed``. ``optimal`` is only reported where ``certified`` is True.
    x : (N, n) primal solution; for ``unbounded`` a feasible point; NaN rows otherwise.
    y : (N, m) row multipliers (dual of ``G x <= h``, >= 0) for ``optimal``; NaN otherwise.
    objective : (N,) ``c.x`` for optimal, ``+inf`` for unbounded, NaN otherwise.
    iterations : (N,) int, simplex iterations of the kernel (pivots and primal bound flips; the
        bound flips inside one dual ratio test are part of its iteration), or HiGHS's simplex
        iteration count for an LP that fell back.
    certified : (N,) bool, the status is backed by thumbopt's own check from the original data
        (lp_certificate for optimal, a Farkas vector for infeasible, a point and a ray for
        unbounded, the bounds themselves where they cross) to relative tolerance ``tol``.
    fallback : (N,) bool, the LP was re-solved by HiGHS alone.
    primal_residual, dual_residual, gap : (N,) from :func:`~thumbopt.solvers.base.lp_certificate`
        (``inf`` where there is no optimal answer).
    farkas : (N, m) the Farkas multipliers ``w`` for ``infeasible`` LPs; NaN otherwise (a
        read-only NaN array, taking no memory, when no LP of the batch is infeasible).
    ray : (N, n) the improving ray for ``unbounded`` LPs; NaN otherwise (read-only NaN when no
        LP of the batch is unbounded).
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
        """Number of LPs re-solved by HiGHS."""
        return int(self.fallback.sum())
