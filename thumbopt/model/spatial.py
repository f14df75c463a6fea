"""Rotations and rigid transforms, batched over leading axes (pure numpy).

Conventions: a rotation matrix ``R_AB`` (shape (..., 3, 3)) maps vectors expressed in frame B to
frame A; a transform is the pair ``(R_AB, p_AB)`` with ``p_AB`` the origin of B in A.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def cross_matrices(axis: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """(K, K @ K) (3, 3) each: the cross-product matrix of ``axis`` (3,) made unit, and its square
    (Rodrigues' formula, :func:`axis_angle`: R = I + sin(a) K + (1 - cos(a)) K^2)."""
    k = np.asarray(axis, dtype=float)
    k = k / np.linalg.norm(k)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return K, K @ K


def axis_angle(axis: ArrayLike, angle: ArrayLike) -> np.ndarray:
    """Rotation matrices about unit ``axis`` (3,) by ``angle`` (...,) radians -> (..., 3, 3)."""
    K, KK = cross_matrices(axis)
    a = np.asarray(angle, dtype=float)
    c = np.cos(a)[..., None, None]
    s = np.sin(a)[..., None, None]
    return np.eye(3) + s * K + (1.0 - c) * KK


def body_fixed_xyz(angles: np.ndarray) -> np.ndarray:
    """OpenSim orientation convention: body-fixed X-Y-Z Euler angles (3,) -> R (3, 3)."""
    a, b, c = (float(v) for v in angles)
    Rx = axis_angle(np.array([1.0, 0.0, 0.0]), a)
    Ry = axis_angle(np.array([0.0, 1.0, 0.0]), b)
    Rz = axis_angle(np.array([0.0, 0.0, 1.0]), c)
    return Rx @ Ry @ Rz


def compose(R1: np.ndarray, p1: np.ndarray, R2: np.ndarray, p2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R1, p1) * (R2, p2), broadcasting over leading axes."""
    return R1 @ R2, p1 + np.einsum("...ij,...j->...i", R1, p2)


def invert(R: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    Rt = np.swapaxes(R, -1, -2)
    return Rt, -np.einsum("...ij,...j->...i", Rt, p)


def apply(R: np.ndarray, p: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Transform points ``x`` (..., 3) by (R, p)."""
    return np.einsum("...ij,...j->...i", R, x) + p


def unit(v: np.ndarray, axis: int = -1) -> np.ndarray:
    return v / np.linalg.norm(v, axis=axis, keepdims=True)
