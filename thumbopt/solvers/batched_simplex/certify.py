"""Certificates of the kernel's answers, recomputed from the original data in float64.

- optimal: :func:`~thumbopt.solvers.base.lp_certificate` (primal residual, dual residual, gap),
  each at most ``tol``, called on each chunk's rows of the batch right after the kernel solved
  them (the data are still in cache). It is a compiled loop over the LPs that sums each LP in a
  fixed order, so the residuals do not depend on the chunk size.
- infeasible: a Farkas vector, :func:`farkas_margin`; crossed bounds are their own proof.
- unbounded: a feasible point and an improving ray, :func:`ray_check`.

:func:`certify_chunk` applies them to the kernel's raw answers of one chunk and masks what is
not certified; :func:`certify_highs` does the same for one HiGHS answer (the fallback).
"""

from __future__ import annotations

import numpy as np

from thumbopt._jit import njit
from thumbopt.solvers.base import StandardLP, lp_certificate, lp_certificate_arrays
from thumbopt.solvers.batched_simplex import kernel
from thumbopt.solvers.batched_simplex.result import Answers

_OPTIMAL = kernel.OPTIMAL


@njit(nrt=False, nogil=True, error_model="numpy")
def _verdicts(code, pr, du, gp, tol, level, cert, again):
    """Per LP of a chunk, in one pass (was a dozen array operations a chunk): the residuals of an
    LP the kernel did not call optimal set to inf (no certificate of optimality); ``cert``: optimal
    with primal, dual and gap all at most ``tol``; ``again``: optimal and not (certified with all
    three at most ``level``), the tableau answers ``refine="auto"`` solves again (NaN compares
    false: a NaN residual is neither certified nor within ``level``). Returns (how many are not
    certified, how many again)."""
    bad = 0
    n_again = 0
    for k in range(code.shape[0]):
        opt = code[k] == _OPTIMAL
        if not opt:
            pr[k] = np.inf
            du[k] = np.inf
            gp[k] = np.inf
        p, d, g = pr[k], du[k], gp[k]
        c = opt and p <= tol and d <= tol and g <= tol
        a = opt and not (c and p <= level and d <= level and g <= level)
        cert[k] = c
        again[k] = a
        bad += 0 if c else 1
        n_again += 1 if a else 0
    return bad, n_again


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """num / den, with 0 where both are 0 (and inf where only den is 0), as the certificate's ratios."""
    out = np.zeros(np.broadcast(num, den).shape)
    pos = den > 0
    np.divide(num, den, out=out, where=pos)
    out[~pos & (num > 0)] = np.inf
    return out


def farkas_margin(lp: StandardLP, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Relative Farkas margin and residual of row multipliers ``w`` (N, m), each (N,).

    Infeasibility is proven, to relative tolerance ``tol``, where ``margin > tol`` and
    ``residual <= tol``. With ``w+ = max(w, 0)`` and ``g = G^T w+``, every x in the box satisfies
    ``g.x >= L = sum_j min(g_j lb_j, g_j ub_j)``, while ``G x <= h`` would imply ``g.x <= w+.h``;
    so ``L > w+.h`` proves infeasibility (negative entries of w play no part). A component
    ``g_j`` that would multiply an infinite bound (``g_j > 0`` with ``lb_j = -inf``, or
    ``g_j < 0`` with ``ub_j = +inf``) must be zero: it is left out of L and measured by the
    residual (a residual at most tol means the LP is provably infeasible after a relative
    perturbation of G of that size, the sense in which :func:`lp_certificate` accepts residuals).

    Both are relative to the magnitude of the terms they are made of, so that multiplying the
    objective, a row, or all of the data by a positive constant (w scaling inversely) leaves
    them unchanged:

    - margin: ``(L - w+.h) / (sum_i w+_i |h_i| + sum_j (|G|^T w+)_j max(|lb_j|, |ub_j|))``, finite
      bounds only; ``-inf`` where w is not finite or the denominator is 0;
    - residual: the largest ``|g_j| / (|G|^T w+)_j`` over the components on an infinite bound.
    """
    w = np.asarray(w, dtype=float)
    G, h, lb, ub = lp.G, lp.h, lp.lb, lp.ub
    with np.errstate(invalid="ignore", over="ignore"):
        wp = np.maximum(w, 0.0)
        g = np.einsum("kmn,km->kn", G, wp)
        gmag = np.einsum("kmn,km->kn", np.abs(G), wp)  # the magnitude of the terms of each g_j
        on_inf = ((g > 0.0) & ~np.isfinite(lb)) | ((g < 0.0) & ~np.isfinite(ub))
        gg = np.where(on_inf, 0.0, g)
        low = np.minimum(np.where(gg == 0.0, 0.0, gg * lb), np.where(gg == 0.0, 0.0, gg * ub)).sum(axis=1)
        wh = np.einsum("km,km->k", wp, h)
        bmax = np.maximum(np.where(np.isfinite(lb), np.abs(lb), 0.0), np.where(np.isfinite(ub), np.abs(ub), 0.0))
        scale = np.einsum("km,km->k", wp, np.abs(h)) + np.einsum("kn,kn->k", np.where(on_inf, 0.0, gmag), bmax)
        margin = (low - wh) / scale
        resid = np.where(on_inf, _ratio(np.abs(g), gmag), 0.0).max(axis=1, initial=0.0)
    bad = ~np.isfinite(margin) | ~np.isfinite(w).all(axis=1) | ~(scale > 0.0)
    margin[bad] = -np.inf
    resid = np.where(bad | ~np.isfinite(resid), np.inf, resid)
    return margin, resid


#: Row multipliers at most this fraction of the largest one are rounding noise of the kernel's
#: B^-T solve (see :func:`without_rounding_level`).
ROUNDING_LEVEL = 1e-12


def without_rounding_level(w: np.ndarray) -> np.ndarray:
    """``w`` (N, k) with the entries of magnitude at most :data:`ROUNDING_LEVEL` times the row's
    largest set to 0 (a Farkas vector or an improving ray).

    A Farkas vector ``w = B^-T v`` can carry such an entry on a row whose column has an infinite
    bound: a component ``g_j`` made only of noise then needs a 100 % perturbation of G to vanish
    (:func:`farkas_margin`'s residual is relative per component), although dropping a 1e-16
    relative part of w gives an exact proof; likewise a ray with a 1e-16 entry that pushes a row
    of zero slope (:func:`ray_check` is relative per row). The cleaned vector is a candidate like
    any other: it is checked from the data, never trusted.
    """
    w = np.asarray(w, dtype=float)
    big = np.abs(w).max(axis=1, initial=0.0, keepdims=True)
    return np.where(np.abs(w) <= ROUNDING_LEVEL * big, 0.0, w)


def ray_check(lp: StandardLP, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Relative violation and gain of candidate improving rays ``r`` (N, n), each (N,).

    Together with a feasible point, a ray proves the LP unbounded, to relative tolerance ``tol``,
    where ``violation <= tol`` and ``gain > tol``. Each is relative to the magnitude of its terms
    (unchanged when the objective, a row, or the ray is multiplied by a positive constant):

    - violation: the largest of ``max(G_i r, 0) / (|G_i| |r|)`` over rows (moving along r must
      keep ``G x <= h``), and ``r_j / max|r|`` where ``ub_j`` is finite, ``-r_j / max|r|`` where
      ``lb_j`` is finite (it must stay in the box); ``inf`` for a zero or non-finite r;
    - gain: ``c.r / (|c|.|r|)``, the cosine-like rate at which the objective grows along r.
    """
    r = np.asarray(r, dtype=float)
    G, c, lb, ub = lp.G, lp.c, lp.lb, lp.ub
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        rmax = np.abs(r).max(axis=1, initial=0.0)
        rn = r / rmax[:, None]
        ra = np.abs(rn)
        v = _ratio(np.maximum(np.einsum("kmn,kn->km", G, rn), 0.0), np.einsum("kmn,kn->km", np.abs(G), ra))
        v = v.max(axis=1, initial=0.0)
        v = np.maximum(v, np.where(np.isfinite(ub), np.maximum(rn, 0.0), 0.0).max(axis=1, initial=0.0))
        v = np.maximum(v, np.where(np.isfinite(lb), np.maximum(-rn, 0.0), 0.0).max(axis=1, initial=0.0))
        gain = np.einsum("kn,kn->k", c, rn) / np.einsum("kn,kn->k", np.abs(c), ra)
    bad = ~np.isfinite(v) | ~np.isfinite(gain) | ~(rmax > 0.0) | ~np.isfinite(r).all(axis=1)
    return np.where(bad, np.inf, v), np.where(bad, -np.inf, gain)


def certify_chunk(
    lp: StandardLP, ans: Answers, a: int, b: int, data, tol: float, level: float = -np.inf
) -> np.ndarray | None:
    """Certify the kernel's answers of LPs ``a:b`` of ``lp`` in ``ans`` and mask what fails.

    Sets ``certified``, the residuals and the objective of those rows; x, y, farkas and ray stay
    only where they back a certified status. ``data``: the batch's (c, G, h, lb, ub) as the kernel
    read them (C-contiguous float64: the chunk's rows are views, not copies). Returns the optima
    (positions in the chunk, a bool mask) that are not certified with every residual and the gap
    at most ``level`` (``refine="auto"``: solved again refined), or None where there is none.
    """
    sl = slice(a, b)
    code = ans.code[sl]
    c, G, h, lb, ub = (d[sl] for d in data)
    # (NaN in x or y, as in the rows that are not optimal, gives inf residuals: no false certificate)
    pr, du, gp = lp_certificate_arrays(c, G, h, lb, ub, ans.x[sl], ans.y[sl])
    cert = np.empty(b - a, dtype=bool)
    again = np.empty(b - a, dtype=bool)
    bad, n_again = _verdicts(code, pr, du, gp, float(tol), float(level), cert, again)
    ans.primal_residual[sl], ans.dual_residual[sl], ans.gap[sl] = pr, du, gp
    if not bad:  # the common case: nothing to mask
        ans.certified[sl] = True
        return again if n_again else None
    _mask_uncertified(lp, ans, a, b, code, cert, tol)
    return again if n_again else None


def _mask_uncertified(lp: StandardLP, ans: Answers, a: int, b: int, code, cert, tol: float) -> None:
    """The rest of :func:`certify_chunk` where some LP of the chunk is not certified optimal:
    Farkas vectors and rays checked, what fails masked."""
    sl = slice(a, b)
    opt = code == kernel.OPTIMAL
    inf_ = code == kernel.INFEASIBLE
    if inf_.any():
        ii = np.flatnonzero(inf_)
        sub = lp.take(a + ii)
        w = np.where(np.isnan(ans.farkas[a + ii]), 0.0, ans.farkas[a + ii])
        marg, fres = farkas_margin(sub, w)
        ok = (marg > tol) & (fres <= tol)
        if not ok.all():  # a multiplier at rounding level can spoil an otherwise exact proof
            w2 = without_rounding_level(w)
            marg2, fres2 = farkas_margin(sub, w2)
            ok2 = (marg2 > tol) & (fres2 <= tol)
            use = ~ok & ok2
            w[use] = w2[use]
            ans.farkas[a + ii] = w
            ok |= ok2
        cert[ii] = ok
    cert |= code == kernel.CROSSED  # lb_j > ub_j is its own proof
    unb = code == kernel.UNBOUNDED
    if unb.any():
        ii = np.flatnonzero(unb)
        sub = lp.take(a + ii)
        xu = ans.x[a + ii]
        prx, _, _ = lp_certificate(sub, np.where(np.isnan(xu), 0.0, xu), np.zeros((ii.size, lp.m)))
        ru = np.where(np.isnan(ans.ray[a + ii]), 0.0, ans.ray[a + ii])
        viol, gain = ray_check(sub, ru)
        ok = (viol <= tol) & (gain > tol)
        if not ok.all():  # as for Farkas vectors: rounding-level entries of the ray
            r2 = without_rounding_level(ru)
            viol2, gain2 = ray_check(sub, r2)
            ok2 = (viol2 <= tol) & (gain2 > tol)
            use = ~ok & ok2
            ru[use] = r2[use]
            ans.ray[a + ii] = ru
            ok |= ok2
        cert[ii] = (prx <= tol) & ok & np.isfinite(xu).all(axis=1)
    ans.certified[sl] = cert
    bad = ~cert
    if bad.any():
        ii = a + np.flatnonzero(bad)
        ans.objective[ii] = np.nan
        ans.x[ii] = np.nan
        ans.y[ii] = np.nan
        ans.mask_special(ii)
    keep_y = ~(opt & cert)
    if keep_y.any():  # a certified unbounded LP keeps its point x, but has no multipliers
        ans.y[a + np.flatnonzero(keep_y)] = np.nan


def certify_highs(one: StandardLP, ans_h, tol: float):
    """Certify HiGHS's answer ``ans_h`` (a :class:`~thumbopt.solvers._highs_single.HighsAnswer`)
    to the single LP ``one``, as :func:`certify_chunk` does the kernel's.

    Returns ``(status, certified, x, y, objective, farkas, ray, (primal, dual, gap))``; an answer
    HiGHS called optimal that fails the certificate is ``inaccurate``.
    """
    n, m = one.n, one.m
    x = np.full(n, np.nan)
    y = np.full(m, np.nan)
    w = np.full(m, np.nan)
    r = np.full(n, np.nan)
    res = (np.inf, np.inf, np.inf)
    status, cert, objective = ans_h.status, False, np.nan
    if ans_h.status == "optimal":
        pr, du, gp = lp_certificate(one, ans_h.x[None, :], ans_h.y[None, :])
        res = (pr[0], du[0], gp[0])
        cert = bool(pr[0] <= tol and du[0] <= tol and gp[0] <= tol)
        if cert:
            x, y = ans_h.x, ans_h.y
            objective = float(one.c[0] @ ans_h.x)
        else:
            status = "inaccurate"
    elif ans_h.status == "infeasible":
        if ans_h.farkas is not None:  # HiGHS's dual ray, either sign (its convention varies)
            for cand in (ans_h.farkas, -ans_h.farkas):
                marg, fres = farkas_margin(one, cand[None, :])
                if marg[0] > tol and fres[0] <= tol:
                    cert = True
                    w = cand
                    break
    elif ans_h.status == "unbounded":
        objective = np.inf
        if ans_h.x is not None and ans_h.ray is not None:
            prx, _, _ = lp_certificate(one, ans_h.x[None, :], np.zeros((1, m)))
            viol, gain = ray_check(one, ans_h.ray[None, :])
            cert = bool(prx[0] <= tol and viol[0] <= tol and gain[0] > tol)
            if cert:
                x = ans_h.x
                r = ans_h.ray
    return status, cert, x, y, objective, w, r, res
