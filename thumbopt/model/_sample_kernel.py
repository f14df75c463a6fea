"""Compiled per-sample kernels of the model core: poses, tip Jacobians, the wrench matrix and the
condition numbers, each a loop over N samples in scalar arithmetic (numba, cached; no allocation
per sample).

The numpy formulas they replaced are kept as the tests' reference (``tests/support/model_reference.py``)
and say what each computes; :mod:`thumbopt.model.kinematics`, :mod:`thumbopt.model.thumb`,
:mod:`thumbopt.model.orthogonal` and :mod:`thumbopt.model.conditioning` prepare the tables and
arrays these read and document the quantities.

- :func:`chain_pose`: every body's rotation and origin, every joint's axis and centre in the
  base frame, bodies in parent-before-child order (body 0 is the base);
- :func:`tip_jacobian`: (v; w) of the tip point per unit q in the tip frame;
- :func:`orthogonal_jacobian`: the same for the five-hinge orthogonal thumb;
- :func:`wrench`: ``(J_s^T)^-1 tau`` by LU with partial pivoting, the 1-norm condition number of
  ``J_s^T`` (``||A||_1 ||A^-1||_1``) and the near-singular flag;
- :func:`unit_free_condition`: the 2-norm condition number of J_s with unit rows, from its
  singular values by one-sided Jacobi rotations.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from thumbopt._jit import njit

_OPTS: dict[str, Any] = dict(nogil=True, error_model="numpy")
#: One-sided Jacobi stops rotating a pair of columns once their cosine is below this (float64 eps).
JACOBI_TOL = 2.220446049250313e-16
#: Sweeps of one-sided Jacobi at most (a 5 x 5 matrix needs 4-7).
JACOBI_SWEEPS = 40


@njit(inline="always", **_OPTS)
def _rotated(R, K, KK, k, angle, A, out):
    """out = R A (3 x 3), A the rotation by ``angle`` about the unit axis whose cross-product matrix
    and its square are K[k], KK[k] (Rodrigues: I + sin K + (1 - cos) KK; A (3, 3): scratch)."""
    c = math.cos(angle)
    s = math.sin(angle)
    for i in range(3):
        for j in range(3):
            A[i, j] = ((1.0 if i == j else 0.0) + s * K[k, i, j]) + (1.0 - c) * KK[k, i, j]
    for i in range(3):
        for j in range(3):
            out[i, j] = R[i, 0] * A[0, j] + R[i, 1] * A[1, j] + R[i, 2] * A[2, j]


@njit(**_OPTS)
def chain_pose(q, parent, coord, axis, slope, intercept, Rpf, ppf, Rmb, pmb, K, KK, R, p, jaxis, centre):
    """Poses at q (N, nq) of B bodies (index 0 the base; parent (B,) before child).

    Body b: fixed frame F in its parent (Rpf, ppf (B, 3, 3), (B, 3)); a revolute joint about the
    unit ``axis`` (B, 3) of F by ``slope * q[coord] + intercept`` (coord -1: no joint; K, KK (B, 3, 3)
    the axis's cross-product matrix and its square), moving frame M; the body in M (Rmb, pmb).
    Writes R (N, B, 3, 3), p (N, B, 3), jaxis and centre (N, nq, 3) (joint axes scaled by the
    slope, and a point on each, in the base frame)."""
    N = q.shape[0]
    B = parent.shape[0]
    RF = np.empty((3, 3))
    RM = np.empty((3, 3))
    A = np.empty((3, 3))
    pF = np.empty(3)
    for n in range(N):
        for i in range(3):
            for j in range(3):
                R[n, 0, i, j] = 1.0 if i == j else 0.0
            p[n, 0, i] = 0.0
        for b in range(1, B):
            a = parent[b]
            for i in range(3):
                for j in range(3):
                    RF[i, j] = (
                        R[n, a, i, 0] * Rpf[b, 0, j] + R[n, a, i, 1] * Rpf[b, 1, j] + R[n, a, i, 2] * Rpf[b, 2, j]
                    )
                pF[i] = p[n, a, i] + (R[n, a, i, 0] * ppf[b, 0] + R[n, a, i, 1] * ppf[b, 1] + R[n, a, i, 2] * ppf[b, 2])
            j0 = coord[b]
            if j0 >= 0:
                angle = slope[b] * q[n, j0] + intercept[b]
                _rotated(RF, K, KK, b, angle, A, RM)
                for i in range(3):
                    jaxis[n, j0, i] = slope[b] * (RF[i, 0] * axis[b, 0] + RF[i, 1] * axis[b, 1] + RF[i, 2] * axis[b, 2])
                    centre[n, j0, i] = pF[i]
            else:
                for i in range(3):
                    for j in range(3):
                        RM[i, j] = RF[i, j]
            for i in range(3):
                for j in range(3):
                    R[n, b, i, j] = RM[i, 0] * Rmb[b, 0, j] + RM[i, 1] * Rmb[b, 1, j] + RM[i, 2] * Rmb[b, 2, j]
                p[n, b, i] = pF[i] + (RM[i, 0] * pmb[b, 0] + RM[i, 1] * pmb[b, 1] + RM[i, 2] * pmb[b, 2])


@njit(**_OPTS)
def tip_jacobian(R, p, jaxis, centre, tip_body, tip_location, tip_frame, mask, J):
    """J (N, 6, nq): rows v (tip point velocity) and w (angular velocity) per unit q, in the tip
    frame (its columns ``tip_frame`` (3, 3) in the tip body); joints with ``mask`` 0 do not move
    the tip. Pose arrays as :func:`chain_pose` writes them."""
    N, nq = jaxis.shape[0], jaxis.shape[1]
    T = np.empty((3, 3))
    x = np.empty(3)
    v = np.empty(3)
    for n in range(N):
        for i in range(3):
            for j in range(3):
                T[i, j] = (
                    R[n, tip_body, i, 0] * tip_frame[0, j]
                    + R[n, tip_body, i, 1] * tip_frame[1, j]
                    + R[n, tip_body, i, 2] * tip_frame[2, j]
                )
            x[i] = (
                R[n, tip_body, i, 0] * tip_location[0]
                + R[n, tip_body, i, 1] * tip_location[1]
                + R[n, tip_body, i, 2] * tip_location[2]
            ) + p[n, tip_body, i]
        for j in range(nq):
            ax, ay, az = jaxis[n, j, 0], jaxis[n, j, 1], jaxis[n, j, 2]
            if mask[j] != 0.0:
                dx, dy, dz = x[0] - centre[n, j, 0], x[1] - centre[n, j, 1], x[2] - centre[n, j, 2]
                v[0] = ay * dz - az * dy
                v[1] = az * dx - ax * dz
                v[2] = ax * dy - ay * dx
            else:
                v[0] = v[1] = v[2] = 0.0
            wx, wy, wz = ax * mask[j], ay * mask[j], az * mask[j]
            for i in range(3):
                J[n, i, j] = T[0, i] * v[0] + T[1, i] * v[1] + T[2, i] * v[2]
                J[n, 3 + i, j] = T[0, i] * wx + T[1, i] * wy + T[2, i] * wz


@njit(**_OPTS)
def orthogonal_jacobian(q, lengths, plan_coord, plan_axis, plan_bone, K, KK, distal, J):
    """J (N, 6, 5) of the orthogonal thumb at q (N, 5), bone lengths (N, 3): the joints in the
    plan's order (coordinate, unit axis in the proximal body (5, 3) with its K and KK, the bone
    that follows or -1); each bone lies along ``distal`` in its body. Rows v and w in the distal
    phalanx frame."""
    N = q.shape[0]
    nj = plan_coord.shape[0]
    Rc = np.empty((3, 3))
    Rn = np.empty((3, 3))
    A = np.empty((3, 3))
    pc = np.empty(3)
    axes = np.empty((nj, 3))
    centres = np.empty((nj, 3))
    v = np.empty(3)
    for n in range(N):
        for i in range(3):
            for j in range(3):
                Rc[i, j] = 1.0 if i == j else 0.0
            pc[i] = 0.0
        for k in range(nj):
            jq = plan_coord[k]
            for i in range(3):
                axes[jq, i] = Rc[i, 0] * plan_axis[k, 0] + Rc[i, 1] * plan_axis[k, 1] + Rc[i, 2] * plan_axis[k, 2]
                centres[jq, i] = pc[i]
            _rotated(Rc, K, KK, k, q[n, jq], A, Rn)
            for i in range(3):
                for j in range(3):
                    Rc[i, j] = Rn[i, j]
            bone = plan_bone[k]
            if bone >= 0:
                L = lengths[n, bone]
                for i in range(3):
                    pc[i] = pc[i] + L * (Rc[i, 0] * distal[0] + Rc[i, 1] * distal[1] + Rc[i, 2] * distal[2])
        for j in range(nj):
            ax, ay, az = axes[j, 0], axes[j, 1], axes[j, 2]
            dx, dy, dz = pc[0] - centres[j, 0], pc[1] - centres[j, 1], pc[2] - centres[j, 2]
            v[0] = ay * dz - az * dy
            v[1] = az * dx - ax * dz
            v[2] = ax * dy - ay * dx
            for i in range(3):
                J[n, i, j] = Rc[0, i] * v[0] + Rc[1, i] * v[1] + Rc[2, i] * v[2]
                J[n, 3 + i, j] = Rc[0, i] * ax + Rc[1, i] * ay + Rc[2, i] * az


@njit(nrt=False, **_OPTS)
def _lu_inverse(A, inv, piv, work):
    """inv = A^-1 (n, n) by LU with partial pivoting (the first largest pivot); False (inv not
    filled) where a pivot is exactly zero or not a number."""
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            work[i, j] = A[i, j]
    for k in range(n):
        best = abs(work[k, k])
        at = k
        for i in range(k + 1, n):
            a = abs(work[i, k])
            if a > best:
                best = a
                at = i
        if not (best > 0.0):
            return False
        piv[k] = at
        if at != k:
            for j in range(n):
                t = work[k, j]
                work[k, j] = work[at, j]
                work[at, j] = t
        r = 1.0 / work[k, k]
        for i in range(k + 1, n):
            work[i, k] *= r
            f = work[i, k]
            for j in range(k + 1, n):
                work[i, j] -= f * work[k, j]
    for i in range(n):
        for j in range(n):
            inv[i, j] = 1.0 if i == j else 0.0
    for k in range(n):  # the row exchanges, applied to the identity
        at = piv[k]
        if at != k:
            for j in range(n):
                t = inv[k, j]
                inv[k, j] = inv[at, j]
                inv[at, j] = t
    for c in range(n):
        for i in range(n):  # unit lower triangle
            s = inv[i, c]
            for k in range(i):
                s -= work[i, k] * inv[k, c]
            inv[i, c] = s
        for i in range(n - 1, -1, -1):  # upper triangle
            s = inv[i, c]
            for k in range(i + 1, n):
                s -= work[i, k] * inv[k, c]
            inv[i, c] = s / work[i, i]
    return True


@njit(**_OPTS)
def wrench(Js, tau, threshold, C, singular, condition):
    """For each sample: A = J_s^T (Js (N, n, n)), C = A^-1 tau (tau (N, n, m), C (N, n, m)),
    ``condition`` (N,) = ||A||_1 ||A^-1||_1 (inf where A is singular or the product is not
    finite) and ``singular`` (N,) = not (condition < threshold); C is NaN where singular."""
    N, n = Js.shape[0], Js.shape[1]
    m = tau.shape[2]
    A = np.empty((n, n))
    inv = np.empty((n, n))
    work = np.empty((n, n))
    piv = np.empty(n, dtype=np.int64)
    for s in range(N):
        for i in range(n):
            for j in range(n):
                A[i, j] = Js[s, j, i]
        cond = math.inf
        if _lu_inverse(A, inv, piv, work):
            na = 0.0
            ni = 0.0
            for j in range(n):
                ca = 0.0
                ci = 0.0
                for i in range(n):
                    ca += abs(A[i, j])
                    ci += abs(inv[i, j])
                na = max(na, ca)
                ni = max(ni, ci)
            cond = na * ni
            if not (cond < math.inf):
                cond = math.inf
        condition[s] = cond
        bad = not (cond < threshold)
        singular[s] = bad
        for i in range(n):
            for k in range(m):
                if bad:
                    C[s, i, k] = np.nan
                else:
                    acc = 0.0
                    for j in range(n):
                        acc += inv[i, j] * tau[s, j, k]
                    C[s, i, k] = acc


@njit(nrt=False, **_OPTS)
def _jacobi_condition(S, work, norms, pairs):
    """sigma_max / sigma_min of S (n, n) by one-sided Jacobi (Hestenes): pairs of columns of a
    copy are rotated until every pair is orthogonal to float precision (|a.b| <= eps |a| |b|);
    the singular values are then the column lengths. The squared lengths are carried along the
    rotations (a rotation by t = tan(angle) moves t (a.b) from one to the other) and computed
    afresh at the end. ``pairs`` (n (n - 1) / 2, 2): the order of a sweep (:func:`sweep_order`).
    inf where the smallest is zero."""
    n = S.shape[0]
    for j in range(n):
        ss = 0.0
        for i in range(n):
            work[i, j] = S[i, j]
            ss += S[i, j] * S[i, j]
        norms[j] = ss
    tol2 = JACOBI_TOL * JACOBI_TOL
    for _ in range(JACOBI_SWEEPS):
        rotated = False
        for k in range(pairs.shape[0]):
            a = pairs[k, 0]
            b = pairs[k, 1]
            ga = 0.0
            for i in range(n):
                ga += work[i, a] * work[i, b]
            al = norms[a]
            be = norms[b]
            if not (ga * ga > tol2 * (al * be)):
                continue
            rotated = True
            zeta = (be - al) / (2.0 * ga)
            t = (1.0 if zeta >= 0.0 else -1.0) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
            c = 1.0 / math.sqrt(1.0 + t * t)
            sn = c * t
            for i in range(n):
                x = work[i, a]
                y = work[i, b]
                work[i, a] = c * x - sn * y
                work[i, b] = sn * x + c * y
            norms[a] = al - t * ga
            norms[b] = be + t * ga
        if not rotated:
            break
    smax = 0.0
    smin = math.inf
    for j in range(n):
        ss = 0.0
        for i in range(n):
            ss += work[i, j] * work[i, j]
        sv = math.sqrt(ss)
        smax = max(smax, sv)
        smin = min(smin, sv)
    return smax / smin if smin > 0.0 else math.inf


def sweep_order(n: int) -> np.ndarray:
    """(n (n - 1) / 2, 2) the column pairs of one Jacobi sweep, in rounds of disjoint pairs (the
    round-robin order of parallel Jacobi): consecutive rotations share no column, so the
    processor overlaps them."""
    m = n + n % 2  # a column that is never rotated pads an odd n
    ring = list(range(m))
    out = []
    for _ in range(m - 1):
        for i in range(m // 2):
            a, b = ring[i], ring[m - 1 - i]
            if max(a, b) < n:
                out.append((min(a, b), max(a, b)))
        ring = [ring[0], ring[-1], *ring[1:-1]]
    return np.array(out, dtype=np.int64).reshape(-1, 2)


@njit(**_OPTS)
def unit_free_condition(Js, pairs, out):
    """out (N,): the 2-norm condition number of each J_s (N, n, n) with every row scaled to unit
    length; inf where a row is zero or not finite, or J_s is singular. ``pairs``: :func:`sweep_order` (n)."""
    N, n = Js.shape[0], Js.shape[1]
    S = np.empty((n, n))
    work = np.empty((n, n))
    norms = np.empty(n)
    for s in range(N):
        ok = True
        for i in range(n):
            r = 0.0
            for j in range(n):
                r += Js[s, i, j] * Js[s, i, j]
            r = math.sqrt(r)
            if not (r > 0.0 and r < math.inf):
                ok = False
            for j in range(n):
                S[i, j] = Js[s, i, j] / r
                if not (abs(S[i, j]) < math.inf):
                    ok = False
        out[s] = _jacobi_condition(S, work, norms, pairs) if ok else math.inf
