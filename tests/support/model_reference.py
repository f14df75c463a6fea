"""The numpy implementations of the model core's per-sample kernels, kept as the tests' reference
(tests/test_model_sample_kernel.py): poses of a chain, the tip Jacobian of a ThumbModel and of the
orthogonal thumb, the wrench matrix (numpy's LU inverse and determinant) and the unit-free
condition number (numpy's SVD). Vectorized over samples, as they were in thumbopt.model before
the compiled kernels (thumbopt/model/_sample_kernel.py) replaced them."""

from __future__ import annotations

import numpy as np

from thumbopt.model import spatial
from thumbopt.model.kinematics import Chain, Pose
from thumbopt.model.orthogonal import OrthogonalThumbModel
from thumbopt.model.thumb import ThumbModel


def pose(chain: Chain, q: np.ndarray) -> Pose:
    """Poses at q (N, n_q), body by body in numpy."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    N, nq = q.shape
    R = {chain.base: np.broadcast_to(np.eye(3), (N, 3, 3))}
    p = {chain.base: np.zeros((N, 3))}
    axis = np.zeros((N, nq, 3))
    centre = np.zeros((N, nq, 3))
    for name in chain.order:
        b = chain.bodies[name]
        Rpf = np.array(b.parent_offset_rotation)
        ppf = np.array(b.parent_offset_m)
        Rmb, pmb = spatial.invert(np.array(b.child_offset_rotation), np.array(b.child_offset_m))
        RP, pP = R[b.parent], p[b.parent]
        RF = RP @ Rpf
        pF = pP + RP @ ppf
        if b.joint is not None:
            j = chain.coordinate_index(b.joint.coordinate)
            ax = np.asarray(b.joint.axis, dtype=float)
            ax = ax / np.linalg.norm(ax)
            angle = b.joint.slope * q[:, j] + b.joint.intercept
            RM = RF @ spatial.axis_angle(ax, angle)
            axis[:, j] = b.joint.slope * (RF @ ax)
            centre[:, j] = pF
        else:
            RM = RF
        R[name] = RM @ Rmb
        p[name] = pF + RM @ pmb
    return Pose(R, p, axis, centre)


def tip_jacobian(model: ThumbModel, q: np.ndarray) -> np.ndarray:
    """(N, 6, n_q) of a ThumbModel."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    ps = pose(model.chain, q)
    b = model.spec.tip_body
    tip = np.einsum("nij,j->ni", ps.R[b], np.asarray(model.spec.tip_location_m)) + ps.p[b]
    Jv = np.swapaxes(model.chain.point_jacobian(ps, b, tip), -1, -2)
    mask = np.zeros(model.n_q)
    mask[list(model.chain.ancestors[b])] = 1.0
    Jw = np.swapaxes(ps.axis, -1, -2) * mask
    Rt = np.swapaxes(ps.R[b] @ model.tip_frame, -1, -2)
    return np.concatenate([Rt @ Jv, Rt @ Jw], axis=1)


def orthogonal_tip_jacobian(model: OrthogonalThumbModel, q: np.ndarray, bone_lengths=None) -> np.ndarray:
    """(N, 6, 5) of the orthogonal thumb, from its (numpy) frames."""
    axes, centres, tip, R = model.frames(q, bone_lengths)
    Jv = np.cross(axes, tip[:, None, :] - centres)
    Rt = np.swapaxes(R, -1, -2)
    return np.concatenate([Rt @ np.swapaxes(Jv, -1, -2), Rt @ np.swapaxes(axes, -1, -2)], axis=1)


def inverse_and_condition(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batched inverse of square A (N, n, n) and its 1-norm condition number (inf if singular)."""
    with np.errstate(all="ignore"):
        det_ok = np.abs(np.linalg.det(A)) > 0
        inv = np.full(A.shape, np.nan)
        if det_ok.any():
            inv[det_ok] = np.linalg.inv(A[det_ok])
        cond = np.abs(A).sum(axis=-2).max(axis=-1) * np.abs(inv).sum(axis=-2).max(axis=-1)
    return inv, np.where(det_ok & np.isfinite(cond), cond, np.inf)


def wrench_matrix(Js: np.ndarray, tau: np.ndarray, singular_condition: float = 1e8):
    """((J_s^T)^-1 tau, singular, 1-norm condition of J_s^T)."""
    inv, cond = inverse_and_condition(np.swapaxes(Js, -1, -2))
    singular = ~(cond < singular_condition)
    out = np.full(np.shape(tau), np.nan)
    good = ~singular
    if good.any():
        out[good] = inv[good] @ np.asarray(tau)[good]
    return out, singular, cond


def jacobian_condition(Js: np.ndarray) -> np.ndarray:
    """(N,) 2-norm condition number of J_s with unit rows, by numpy's SVD."""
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


# ---------------------------------------------------------------------- extended precision
def _ld(x: np.ndarray) -> np.ndarray:
    return np.asarray(x, dtype=np.longdouble)


def solve_extended(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A^-1 B for A (N, n, n), B (N, n, m) by Gaussian elimination with partial pivoting in
    numpy's long double (64-bit mantissa on x86: 2^11 times float64's precision); the oracle
    that the float64 solves are compared with."""
    A = _ld(A).copy()
    X = _ld(B).copy()
    N, n, _ = A.shape
    rows = np.arange(N)
    for k in range(n):
        at = k + np.argmax(np.abs(A[:, k:, k]), axis=1)
        for M in (A, X):
            top = M[rows, k].copy()
            M[rows, k] = M[rows, at]
            M[rows, at] = top
        for i in range(k + 1, n):
            f = A[:, i, k] / A[:, k, k]
            A[:, i, k:] -= f[:, None] * A[:, k, k:]
            X[:, i] -= f[:, None] * X[:, k]
    for i in range(n - 1, -1, -1):
        X[:, i] = (X[:, i] - np.einsum("nk,nkm->nm", A[:, i, i + 1 :], X[:, i + 1 :])) / A[:, i, i][:, None]
    return X


def condition_extended(Js: np.ndarray, sweeps: int = 30) -> np.ndarray:
    """(N,) the unit-free 2-norm condition number of J_s (N, n, n) by one-sided Jacobi in long
    double (vectorized over the samples), the oracle of the float64 kernel and of numpy's SVD."""
    S = _ld(Js)
    S = S / np.sqrt((S * S).sum(axis=-1, keepdims=True))
    n = S.shape[-1]
    for _ in range(sweeps):
        for a in range(n - 1):
            for b in range(a + 1, n):
                x, y = S[:, :, a].copy(), S[:, :, b].copy()
                al, be, ga = (x * x).sum(axis=1), (y * y).sum(axis=1), (x * y).sum(axis=1)
                live = ga != 0
                g = np.where(live, ga, 1)
                zeta = (be - al) / (2 * g)
                t = np.where(live, np.sign(zeta) + (zeta == 0), 0) / (np.abs(zeta) + np.sqrt(1 + zeta * zeta))
                c = 1 / np.sqrt(1 + t * t)
                s = c * t
                S[:, :, a] = c[:, None] * x - s[:, None] * y
                S[:, :, b] = s[:, None] * x + c[:, None] * y
    sv = np.sqrt((S * S).sum(axis=1))
    return (sv.max(axis=1) / sv.min(axis=1)).astype(float)
