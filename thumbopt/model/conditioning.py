"""A unit-free condition number of the selected tip Jacobian J_s, batched.

The rows of J_s have different units (tip velocity in m per rad, tip angular velocity in rad per
rad), so its ordinary condition number depends on the unit of length: the same orthogonal thumb
has a 1-norm condition number of 620 with lengths in metres, 93 in centimetres and 578 in
millimetres at VC2003's key posture (x, y torques). :func:`jacobian_condition` scales every row
of J_s to unit length first and then takes the 2-norm condition number, which is the same in
any units (a change of unit rescales a row, and the row scaling undoes it) and for any thumb
size. It measures how close J_s is to singular: the ratio of the largest to the
smallest singular value of the row-normalized matrix (1 for orthonormal rows, inf if singular).

The near-singular flag of ``thumb.wrench_matrix`` (status ``singular``) is a separate, older
test on the 1-norm condition number in SI units (threshold 1e8); this number is what studies
report (``jacobian_condition`` in ``samples.parquet``, docs/study.md).
"""

from __future__ import annotations

import numpy as np


def jacobian_condition(Js: np.ndarray) -> np.ndarray:
    """(N,) 2-norm condition number of J_s (N, n, n) with each row scaled to unit length; inf
    where J_s is singular (or has a zero row)."""
    Js = np.asarray(Js, dtype=float)
    with np.errstate(all="ignore"):
        norms = np.linalg.norm(Js, axis=-1, keepdims=True)
        scaled = Js / np.where(norms > 0, norms, np.nan)
        ok = np.isfinite(scaled).all(axis=(-2, -1))
        cond = np.full(Js.shape[:-2], np.inf)
        if ok.any():
            s = np.linalg.svd(scaled[ok], compute_uv=False)
            cond[ok] = np.where(s[..., -1] > 0, s[..., 0] / s[..., -1], np.inf)
    return cond
