"""Shared pieces of the direct per-sample QP backends (``clarabel``, ``osqp``): a dense CSC pattern
whose values can be updated in place, and the answer arrays a batch fills sample by sample."""

from __future__ import annotations

import numpy as np
from scipy import sparse


def dense_csc(M: np.ndarray) -> sparse.csc_matrix:
    """CSC with every entry structural (zeros kept), so values can be updated in place."""
    rows, cols = M.shape
    indptr = np.arange(0, (cols + 1) * rows, rows)
    indices = np.tile(np.arange(rows), cols)
    return sparse.csc_matrix((np.ascontiguousarray(M.T).ravel(), indices, indptr), shape=M.shape)


def answer_buffers(N: int, n: int, m: int, p: int):
    """``(x, y, nu, status, seconds)`` for N problems: NaN points and multipliers, status ``failed``
    until a sample is solved, zero seconds."""
    return (
        np.full((N, n), np.nan),
        np.full((N, m), np.nan),
        np.full((N, p), np.nan),
        np.full(N, "failed", dtype=object),
        np.zeros(N),
    )
