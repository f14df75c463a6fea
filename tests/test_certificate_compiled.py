"""The compiled certificate gives the numbers of the numpy one it replaced (tests/support/
certificate_reference.py, kept for this test only) to 1e-12: the residuals and the gap are
unit-free ratios, so the comparison is absolute on them (relative where they exceed 1), and
infinite exactly where the reference is.

Cases: LPs and QPs, with and without equality rows, free (epigraph) variables, fixed variables,
infinite bounds, data scaled over 24 decades, x and y at and off their optimum, NaN and infinite
entries, broadcast and read-only arrays; the model LPs of the study with the engine's answers.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from support.certificate_reference import certificate as reference
from thumbopt.solvers import StandardLP, lp_certificate
from thumbopt.solvers.certificate import certificate

TOL = 1e-12


def same(got, want) -> None:
    for g, w in zip(got, want, strict=True):
        assert g.shape == w.shape
        np.testing.assert_array_equal(np.isinf(g), np.isinf(w))
        fin = np.isfinite(w)
        assert np.all(np.isfinite(g[fin]))
        assert np.all(np.abs(g[fin] - w[fin]) <= TOL * np.maximum(1.0, np.abs(w[fin]))), np.max(np.abs(g[fin] - w[fin]))


def random_problems(rng, N, n, m, p, *, qp: bool, free: int, scale: float):
    s = scale * 10 ** rng.uniform(-6, 6, size=(N, 1))
    q = rng.normal(size=(N, n)) * s
    G = rng.normal(size=(N, m, n)) * 10 ** rng.uniform(-3, 3, size=(N, m, 1))
    h = rng.normal(size=(N, m))
    A = rng.normal(size=(N, p, n)) if p else None
    b = rng.normal(size=(N, p)) if p else None
    P = None
    if qp:
        M = rng.normal(size=(N, n, n))
        P = np.einsum("kij,kil->kjl", M, M) * s[:, :, None]
    lb, ub = np.zeros((N, n)), np.ones((N, n))
    if free:
        lb[:, -free:], ub[:, -free:] = -np.inf, np.inf
        G[:, 0, -free:] = -1.0  # each free variable appears in a row (an epigraph t >= ...)
    lb[:, 0] = ub[:, 0] = 0.5  # a fixed variable
    x = rng.uniform(-0.1, 1.1, size=(N, n))
    y = rng.normal(size=(N, m)) * np.abs(q).max(axis=1, keepdims=True)
    nu = rng.normal(size=(N, p)) if p else None
    return P, q, G, h, A, b, lb, ub, x, y, nu


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    qp=st.booleans(),
    p=st.integers(0, 2),
    free=st.integers(0, 2),
    scale=st.sampled_from([1e-12, 1e-3, 1.0, 1e6]),
    n=st.integers(1, 9),
    m=st.integers(0, 7),
)
def test_the_compiled_certificate_equals_the_numpy_reference(seed, qp, p, free, scale, n, m):
    rng = np.random.default_rng(seed)
    free = min(free, n - 1) if m else 0
    args = random_problems(rng, 40, n, m, p, qp=qp, free=free, scale=scale)
    same(certificate(*args), reference(*args))


def test_non_finite_entries_give_inf_where_the_reference_does():
    rng = np.random.default_rng(3)
    P, q, G, h, A, b, lb, ub, x, y, nu = random_problems(rng, 200, 9, 6, 1, qp=True, free=1, scale=1.0)
    x[::23] = 1e-200  # below the underflow scale: taken as 0
    x[::7, 2] = np.nan
    y[::11, 1] = np.inf
    nu[::13, 0] = -np.inf
    G[::17, 3, 4] = np.inf
    lb[::19, 5] = np.nan
    h[::29, 0] = np.nan
    got = certificate(P, q, G, h, A, b, lb, ub, x, y, nu)
    same(got, reference(P, q, G, h, A, b, lb, ub, x, y, nu))
    assert np.isinf(got[0][::7]).all()


def test_broadcast_and_read_only_inputs():
    rng = np.random.default_rng(5)
    _, q, G, h, _, _, lb, ub, x, y, _ = random_problems(rng, 30, 9, 6, 0, qp=False, free=0, scale=1.0)
    lb1, ub1 = np.zeros(9), np.ones(9)
    G.setflags(write=False)
    got = certificate(None, q, G, h[0], None, None, lb1, ub1, x, y, None)
    same(
        got,
        reference(
            None,
            q,
            G,
            np.broadcast_to(h[0], (30, 6)),
            None,
            None,
            np.broadcast_to(lb1, (30, 9)),
            np.broadcast_to(ub1, (30, 9)),
            x,
            y,
            None,
        ),
    )


def test_one_problem_alone_and_in_a_batch_give_the_same_bits():
    rng = np.random.default_rng(8)
    P, q, G, h, A, b, lb, ub, x, y, nu = random_problems(rng, 50, 9, 6, 2, qp=True, free=1, scale=1.0)
    whole = certificate(P, q, G, h, A, b, lb, ub, x, y, nu)
    k = slice(17, 18)
    one = certificate(P[k], q[k], G[k], h[k], A[k], b[k], lb[k], ub[k], x[k], y[k], nu[k])
    for w, o in zip(whole, one, strict=True):
        assert w[17] == o[0]


@pytest.mark.numerics
def test_the_engine_answers_to_model_lps_certify_alike():
    from thumbopt.bench.lp import seed_lp_batch
    from thumbopt.solvers.batched_simplex import solve_standard_lp

    lp = seed_lp_batch(3000, seed=2, source="model")
    res = solve_standard_lp(lp)
    ok = res.status == "optimal"
    got = lp_certificate(lp, res.x[ok], res.y[ok]) if ok.all() else lp_certificate(lp.take(ok), res.x[ok], res.y[ok])
    sub = lp if ok.all() else lp.take(ok)
    same(got, reference(None, -sub.c, sub.G, sub.h, None, None, sub.lb, sub.ub, res.x[ok], res.y[ok], None))
    same((res.primal_residual[ok], res.dual_residual[ok], res.gap[ok]), got)
    assert isinstance(lp, StandardLP)
