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

The singular values are computed by one-sided Jacobi rotations in a compiled loop over the
samples (:func:`thumbopt.model._sample_kernel.unit_free_condition`): columns of the scaled matrix
are rotated in pairs until all are orthogonal to float precision, and the singular values are
their lengths. Jacobi computes the small singular values to high relative accuracy; it agrees
with LAPACK's SVD (``numpy.linalg.svd``) to about float epsilon times the condition number,
which is LAPACK's own error in the smallest singular value (tests/test_model_sample_kernel.py).
"""

from __future__ import annotations

import numpy as np

from thumbopt import _jit
from thumbopt.model import _sample_kernel


def jacobian_condition(Js: np.ndarray) -> np.ndarray:
    """(N,) 2-norm condition number of J_s (N, n, n) with each row scaled to unit length; inf
    where J_s is singular (or has a zero row)."""
    Js = np.ascontiguousarray(Js, dtype=float)
    cond = np.empty(Js.shape[:-2])
    flat = Js.reshape((-1,) + Js.shape[-2:])
    pairs = _sample_kernel.sweep_order(Js.shape[-1])
    _jit.first_call("the condition numbers", _sample_kernel.unit_free_condition, flat, pairs, cond.reshape(-1))
    return cond
