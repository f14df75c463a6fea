"""The batched QP engine: model QPs and random QPs against Clarabel, infeasible targets, singular P,
equality rows, degenerate active sets, chunk and thread invariance, the certificate-failure path.

numba compiles the kernel once per session (cached on disk); no test pays for it twice.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from thumbopt.bench.qp import clarabel_reference as _clarabel
from thumbopt.bench.qp import model_qp_batch
from thumbopt.errors import SolverError
from thumbopt.problems import compile_problem, load_spec, solve
from thumbopt.solvers.batched_qp import engine as bqp
from thumbopt.solvers.batched_qp import solve_standard_qp
from thumbopt.solvers.batched_qp.certify import farkas_rows, take
from thumbopt.solvers.batched_simplex import solve_standard_lp
from thumbopt.solvers.qp import StandardQP, qp_certificate

TOL = 1e-9
#: Objectives of answers certified by both the engine and Clarabel agree to this (relative).
AGREE = 1e-6
#: Clarabel's answers count as certified at this tolerance (its own default accuracy is ~1e-8).
CLARABEL_EPS = 1e-6


def clarabel_reference(qp: StandardQP):
    """The ``clarabel`` backend per QP: (status, objective, certified at CLARABEL_EPS), each (N,)."""
    return _clarabel(qp, CLARABEL_EPS)[:3]


def rel_diff(a, b, floor: float = 1.0):
    """``|a - b| / max(floor, |a|, |b|)``: floor 1 for random QPs of unit scale whose optima can be
    0; floor 0 (purely relative) for model QPs, whose optima are positive."""
    den = np.maximum(floor, np.maximum(np.abs(a), np.abs(b)))
    return np.abs(a - b) / np.where(den > 0, den, 1.0)


def assert_certified_optimal(qp: StandardQP, res) -> None:
    """Every optimal answer passes qp_certificate, recomputed here from the original data."""
    opt = res.status == "optimal"
    assert res.certified[opt].all()
    pr, du, gp = qp_certificate(take(qp, opt), res.x[opt], res.y[opt], res.nu[opt])
    assert (pr <= TOL).all() and (du <= TOL).all() and (gp <= TOL).all()
    assert (res.y[opt] >= 0.0).all()
    np.testing.assert_allclose(res.primal_residual[opt], pr, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(res.objective[opt], take(qp, opt).objective(res.x[opt]), rtol=1e-12, atol=1e-12)


@pytest.fixture(scope="module", params=["min_stress_squared", "min_activation_squared"])
def model_qps(request, repo_dir):
    qp, compiled, data = model_qp_batch(150, seed=3, problem=repo_dir / "problems" / f"{request.param}.toml")
    return qp, compiled, data


# ---------------------------------------------------------------------------------------------
# model QPs
# ---------------------------------------------------------------------------------------------


def test_model_qps_are_certified_and_agree_with_clarabel(model_qps):
    qp, _, _ = model_qps
    assert (qp.n, qp.m, qp.p) == (9, 6, 1) and qp.N == 150
    res = solve_standard_qp(qp)
    assert (res.status == "optimal").all() and res.certified.all() and res.fallbacks == 0
    assert_certified_optimal(qp, res)
    assert (res.x >= -1e-12).all() and (res.x <= 1 + 1e-12).all()
    status, obj, cert = clarabel_reference(qp)
    assert cert.sum() >= 0.95 * qp.N
    assert (obj[cert] > 0).all() and rel_diff(res.objective[cert], obj[cert], floor=0.0).max() <= AGREE
    assert (res.iterations >= 1).all()


def test_model_qps_agree_with_the_cvxpy_path(model_qps):
    qp, compiled, data = model_qps
    sub = data.take(np.arange(12))
    ref = solve(compiled, sub, solver="cvxpy:CLARABEL")
    res = solve_standard_qp(qp)
    ok = ref.is_optimal(CLARABEL_EPS)
    assert ok.sum() >= 10
    assert rel_diff(res.objective[:12][ok], ref.objective[ok], floor=0.0).max() <= AGREE


def test_targets_above_the_maximum_are_certified_infeasible(repo_dir):
    qp, _, _ = model_qp_batch(40, seed=5, problem=repo_dir / "problems" / "min_stress_squared.toml", fraction=1.05)
    res = solve_standard_qp(qp, fallback=False)
    assert (res.status == "infeasible").all() and res.certified.all()
    marg, resid = farkas_rows(qp, res.farkas)
    assert (marg > TOL).all() and (resid <= TOL).all()
    assert np.isnan(res.x).all() and np.isnan(res.objective).all()
    status, _, _ = clarabel_reference(take(qp, slice(0, 10)))
    assert (status == "infeasible").all()
    # the same QPs at 95 % of the maximum are feasible: the certificate is not a formality
    qp95, _, _ = model_qp_batch(40, seed=5, problem=repo_dir / "problems" / "min_stress_squared.toml", fraction=0.95)
    assert (solve_standard_qp(qp95).status == "optimal").all()
    marg, _ = farkas_rows(qp95, res.farkas)
    assert not (marg > TOL).any()


def test_lp_spec_as_a_qp_has_singular_p_and_matches_the_lp_engine(repo_dir):
    """max_force lowered to the QP form has P = 0: the proximal-point path, against batched-simplex."""
    qp_s, compiled, data = model_qp_batch(60, seed=8, problem=repo_dir / "problems" / "min_stress_squared.toml")
    lp_prob = compile_problem(load_spec(repo_dir / "problems" / "max_force.toml"), data.output_names, data.muscle_names)
    qp = lp_prob.standard_qp(data)
    assert not qp.P.any()
    res = solve_standard_qp(qp, fallback=False)
    assert (res.status == "optimal").all() and res.certified.all()
    assert_certified_optimal(qp, res)
    lp = solve_standard_lp(lp_prob.standard_lp(data))
    assert rel_diff(-res.objective, lp.objective, floor=0.0).max() <= AGREE


@pytest.mark.parametrize("what", ["objective", "rows", "units of x"])
@pytest.mark.parametrize("scale", [1e-9, 1e-3, 1e6, 1e9])
def test_answers_do_not_depend_on_units(what, scale, model_qps):
    """The certificate is relative to the data's magnitudes, and so are the kernel's tolerances:
    the same QPs in other units are certified without fallback, with the same point."""
    qp, _, _ = model_qps
    base = solve_standard_qp(qp)
    s = scale
    if what == "objective":
        scaled = StandardQP(qp.P * s, qp.q * s, qp.G, qp.h, qp.A, qp.b, qp.lb, qp.ub)
    elif what == "rows":
        scaled = StandardQP(qp.P, qp.q, qp.G * s, qp.h * s, qp.A * s, qp.b * s, qp.lb, qp.ub)
    else:  # x' = x / s
        scaled = StandardQP(qp.P * s * s, qp.q * s, qp.G * s, qp.h, qp.A * s, qp.b, qp.lb / s, qp.ub / s)
    res = solve_standard_qp(scaled, fallback=False)
    assert (res.status == "optimal").all() and res.certified.all()
    x = res.x * (s if what == "units of x" else 1.0)
    np.testing.assert_allclose(x, base.x, rtol=0, atol=1e-9)


# ---------------------------------------------------------------------------------------------
# random QPs (hypothesis)
# ---------------------------------------------------------------------------------------------


def random_qps(
    seed: int,
    N: int,
    n: int,
    m: int,
    p: int,
    *,
    rank: int | None = None,
    degenerate: bool = False,
    infinite: bool = False,
) -> StandardQP:
    """N feasible QPs: x0 inside the box satisfies every row; P = M'M (+ 1e-3 I unless ``rank``).

    ``degenerate``: rows pass through x0 (zero slack), the first row is repeated and its
    negation added, so that more rows than variables can be active at once. ``infinite``: some
    bounds are infinite (only with P positive definite, so that the QP stays bounded).
    """
    rng = np.random.default_rng(seed)
    P, q, G, h, A, b, lb, ub = ([] for _ in range(8))
    for _ in range(N):
        r = n if rank is None else rank
        M = rng.standard_normal((r, n))
        P.append(M.T @ M + (1e-3 * np.eye(n) if rank is None else 0.0))
        lo = rng.uniform(-1.0, 0.0, n)
        hi = lo + rng.uniform(0.5, 2.0, n)
        x0 = lo + rng.uniform(0.1, 0.9, n) * (hi - lo)
        Gk = rng.standard_normal((m, n)) * rng.choice([1.0, 100.0], size=(m, 1))
        slack = np.zeros(m) if degenerate else rng.uniform(0.0, 1.0, m) * (rng.random(m) < 0.7)
        if degenerate and m >= 3:
            Gk[1], Gk[2] = 2.0 * Gk[0], -Gk[0]
        G.append(Gk)
        h.append(Gk @ x0 + slack)
        Ak = rng.standard_normal((p, n))
        if degenerate and p >= 2:
            Ak[1] = -3.0 * Ak[0]  # a redundant, consistent equality
        A.append(Ak)
        b.append(Ak @ x0)
        q.append(rng.standard_normal(n) * rng.choice([0.1, 10.0]))
        if infinite:
            lo = np.where(rng.random(n) < 0.4, -np.inf, lo)
            hi = np.where(rng.random(n) < 0.4, np.inf, hi)
        lb.append(lo)
        ub.append(hi)
    arrays = [
        np.array(a, dtype=float).reshape(shape)
        for a, shape in zip(
            (P, q, G, h, A, b, lb, ub),
            ((N, n, n), (N, n), (N, m, n), (N, m), (N, p, n), (N, p), (N, n), (N, n)),
            strict=True,
        )
    ]
    return StandardQP(*arrays)


@st.composite
def qp_batches(draw):
    n = draw(st.integers(1, 9))
    kind = draw(st.sampled_from(["pd", "degenerate", "singular", "lp", "infinite"]))
    rank = {"singular": draw(st.integers(1, max(1, n - 1))), "lp": 0}.get(kind)
    return random_qps(
        draw(st.integers(0, 2**31)),
        6,
        n,
        draw(st.integers(0, 7)),
        draw(st.integers(0, min(3, n))),
        rank=rank,
        degenerate=kind == "degenerate",
        infinite=kind == "infinite",
    )


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(qp=qp_batches())
def test_hypothesis_random_qps_match_clarabel(qp):
    res = solve_standard_qp(qp)
    # feasible by construction and bounded (P positive definite or every bound finite)
    assert (res.status == "optimal").all(), (res.status, res.primal_residual, res.dual_residual, res.gap)
    assert_certified_optimal(qp, res)
    _, obj, cert = clarabel_reference(qp)
    if cert.any():
        assert rel_diff(res.objective[cert], obj[cert]).max() <= AGREE


def test_singular_and_lp_batches_solve_without_fallback():
    for rank in (0, 1, 3):
        qp = random_qps(11 + rank, 40, 6, 5, 1, rank=rank)
        res = solve_standard_qp(qp, fallback=False)
        assert (res.status == "optimal").all() and res.certified.all(), rank
        assert_certified_optimal(qp, res)


def test_degenerate_active_sets_and_redundant_equalities():
    qp = random_qps(21, 40, 5, 7, 2, degenerate=True)
    assert np.allclose(qp.A[:, 1], -3.0 * qp.A[:, 0])
    res = solve_standard_qp(qp, fallback=False)
    assert (res.status == "optimal").all() and res.certified.all()
    _, obj, cert = clarabel_reference(qp)
    assert rel_diff(res.objective[cert], obj[cert]).max() <= AGREE


def test_equality_rows_hold_at_the_answer():
    qp = random_qps(31, 30, 7, 4, 3)
    res = solve_standard_qp(qp)
    assert res.certified.all()
    np.testing.assert_allclose(np.einsum("kpn,kn->kp", qp.A, res.x), qp.b, rtol=0, atol=1e-9)


def test_inconsistent_equalities_are_certified_infeasible():
    qp = random_qps(41, 20, 5, 3, 2)
    A = qp.A.copy()
    b = qp.b.copy()
    A[:, 1] = 2.0 * A[:, 0]
    b[:, 1] = 2.0 * b[:, 0] + 1.0  # parallel and inconsistent
    bad = StandardQP(qp.P, qp.q, qp.G, qp.h, A, b, qp.lb, qp.ub)
    res = solve_standard_qp(bad, fallback=False)
    assert (res.status == "infeasible").all() and res.certified.all()
    marg, resid = farkas_rows(bad, res.farkas)
    assert (marg > TOL).all() and (resid <= TOL).all()


def test_unbounded_qp_is_never_reported_optimal():
    """P = 0 and a free variable with a cost: no minimum; the kernel gives up, Clarabel says so."""
    n = 3
    qp = StandardQP(
        P=np.zeros((2, n, n)),
        q=np.tile([1.0, 0.0, 0.0], (2, 1)),
        G=np.zeros((2, 0, n)),
        h=np.zeros((2, 0)),
        A=np.zeros((2, 0, n)),
        b=np.zeros((2, 0)),
        lb=np.tile([-np.inf, 0.0, 0.0], (2, 1)),
        ub=np.ones((2, n)),
    )
    res = solve_standard_qp(qp, fallback=False)
    assert (res.status == "iteration_limit").all() and not res.certified.any()
    res = solve_standard_qp(qp)
    assert (res.status == "unbounded").all() and res.fallbacks == 2 and not res.certified.any()


# ---------------------------------------------------------------------------------------------
# invariance, the certificate-failure path, the iteration cap, bad input
# ---------------------------------------------------------------------------------------------


def test_chunk_size_and_workers_do_not_change_the_answers():
    qp = random_qps(51, 300, 6, 5, 1)
    ref = solve_standard_qp(qp)
    for opts in ({"chunk_size": 1}, {"chunk_size": 7}, {"chunk_size": 64, "workers": 2}, {"workers": 3}):
        res = solve_standard_qp(qp, **opts)
        np.testing.assert_array_equal(res.status, ref.status)
        np.testing.assert_array_equal(res.certified, ref.certified)
        np.testing.assert_allclose(res.x, ref.x, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(res.y, ref.y, rtol=1e-13, atol=1e-15)
        np.testing.assert_array_equal(res.iterations, ref.iterations)


def test_certificate_failure_falls_back_to_clarabel(monkeypatch, model_qps):
    qp, _, _ = model_qps
    clean = solve_standard_qp(qp)
    assert clean.fallbacks == 0

    def corrupt(x, y, nu, code):  # every third answer is pushed off its optimum, every fifth claims infeasible
        x[::3] *= 0.5
        code[1::5] = 2
        return x, y, nu, code

    monkeypatch.setattr(bqp, "_TEST_HOOK", corrupt)
    res = solve_standard_qp(qp, chunk_size=50)
    halved = np.zeros(qp.N, dtype=bool)
    claimed = np.zeros(qp.N, dtype=bool)
    for a in range(0, qp.N, 50):  # the hook sees each chunk
        halved[a : a + 50][::3] = True
        claimed[a : a + 50][1::5] = True
    bad = halved | claimed
    np.testing.assert_array_equal(res.fallback, bad)
    assert res.fallbacks == bad.sum()
    assert (res.status == "optimal").all() and res.certified.all()
    assert rel_diff(res.objective, clean.objective, floor=0.0).max() <= AGREE
    assert_certified_optimal(qp, res)

    # without the fallback the corrupted answers are never reported optimal
    res = solve_standard_qp(qp, chunk_size=50, fallback=False)
    assert res.fallbacks == 0 and not res.certified[bad].any()
    assert (res.status[halved & ~claimed] == "inaccurate").all()
    inacc = halved & ~claimed
    np.testing.assert_allclose(res.objective[inacc], take(qp, inacc).objective(res.x[inacc]), rtol=1e-12)
    assert (
        res.objective[inacc] < clean.objective[inacc]
    ).all()  # half the target force: lower, infeasible, not certified
    assert (res.status[claimed] == "infeasible").all() and np.isnan(res.farkas[claimed]).all()
    assert (res.status[~bad] == "optimal").all() and res.certified[~bad].all()


def test_iteration_cap_then_fallback(model_qps):
    qp, _, _ = model_qps
    res = solve_standard_qp(qp, max_iter=2, fallback=False)
    assert (res.status == "iteration_limit").all() and np.isnan(res.x).all()
    res = solve_standard_qp(qp, max_iter=2)
    assert res.fallbacks == qp.N and (res.status == "optimal").all() and res.certified.all()
    assert_certified_optimal(qp, res)


def test_bad_data_is_a_status():
    qp = random_qps(61, 6, 4, 3, 1)
    q = qp.q.copy()
    q[1, 0] = np.nan
    lb = qp.lb.copy()
    lb[2, 1] = qp.ub[2, 1] + 1.0
    G = qp.G.copy()
    G[3, 0, 0] = np.inf
    res = solve_standard_qp(StandardQP(qp.P, q, G, qp.h, qp.A, qp.b, lb, qp.ub))
    assert list(res.status) == ["optimal", "failed", "infeasible", "failed", "optimal", "optimal"]
    assert list(res.certified) == [True, False, True, False, True, True]
    assert res.fallbacks == 0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"tol": 0.0}, "tol must be"),
        ({"tol": float("nan")}, "tol must be"),
        ({"workers": 0}, "workers must be"),
        ({"chunk_size": 0}, "chunk_size must be"),
        ({"regularization": -1.0}, "regularization must be"),
    ],
)
def test_bad_options_are_solver_errors(kwargs, match):
    with pytest.raises(SolverError, match=match):
        solve_standard_qp(random_qps(0, 2, 3, 1, 1), **kwargs)
    with pytest.raises(SolverError, match="expected a StandardQP"):
        solve_standard_qp("not a qp")
