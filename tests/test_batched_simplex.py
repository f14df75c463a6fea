"""The batched exact LP engine against HiGHS: random, degenerate and special instances.

Every comparison runs the engine with ``fallback=False`` (so HiGHS cannot hide an engine
failure), for both methods (``auto``: dual simplex where the start is dual feasible; ``primal``).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from support.lp_results import RESULT_ARRAYS
from thumbopt.bench.lp import max_force_lp, seed_lp_batch, synthetic_c_matrices
from thumbopt.errors import SolverError
from thumbopt.solvers import batched_simplex as bsx
from thumbopt.solvers._highs_single import HighsSingle
from thumbopt.solvers.base import StandardLP, lp_certificate
from thumbopt.solvers.batched_simplex import (
    BatchedLPResult,
    default_chunk_size,
    farkas_margin,
    ray_check,
    solve_standard_lp,
)

TOL_OBJ = 1e-9
METHODS = ("auto", "primal")

_HS = None


def highs(lp: StandardLP):
    """(status (N,) object, objective (N,)) from HiGHS, one problem at a time."""
    global _HS
    if _HS is None:  # tolerances below HiGHS's default 1e-7: its answers are then exact to ~1e-16 too
        _HS = HighsSingle(feasibility_tol=1e-10)
    status = np.empty(lp.N, dtype=object)
    obj = np.full(lp.N, np.nan)
    for k in range(lp.N):
        a = _HS.solve(lp.c[k], lp.G[k], lp.h[k], lp.lb[k], lp.ub[k])
        status[k], obj[k] = a.status, a.objective
    return status, obj


def rel_diff(a, b):
    return np.abs(a - b) / np.maximum(1.0, np.abs(b))


def assert_matches_highs(lp: StandardLP, res: BatchedLPResult, *, allow_fallback: bool = False):
    hs_status, hs_obj = highs(lp)
    # HiGHS (presolve off) now and then answers 'unknown' (e.g. all bounds one-sided at -inf);
    # those problems are compared on the engine's certificate alone
    known = np.isin(hs_status, ("optimal", "infeasible", "unbounded"))
    assert res.certified[~known & (res.status != "failed")].all()
    np.testing.assert_array_equal(res.status[known], hs_status[known].astype(str))
    opt = known & (hs_status == "optimal")
    if opt.any():
        assert rel_diff(res.objective[opt], hs_obj[opt]).max() <= TOL_OBJ
    # every status the engine reports is backed by its own certificate
    assert res.certified[known].all()
    if not allow_fallback:
        assert res.fallbacks == 0
    return hs_status, hs_obj


def assert_optimal_certified(lp: StandardLP, res: BatchedLPResult, tol: float = 1e-9):
    opt = res.status == "optimal"
    p, d, g = lp_certificate(lp.take(opt), res.x[opt], res.y[opt])
    assert (p <= tol).all() and (d <= tol).all() and (g <= tol).all()
    assert res.certified[opt].all()


def random_lp(rng, N, n, m, *, kind="general"):
    """Random LPs; kinds: feasible0 (x = lb feasible), general (any status), integer (degenerate)."""
    if kind == "integer":
        G = rng.integers(-2, 3, size=(N, m, n)).astype(float)
        c = rng.integers(-2, 3, size=(N, n)).astype(float)
        h = rng.integers(0, 3, size=(N, m)).astype(float)
        lb = np.zeros((N, n))
        ub = rng.integers(0, 3, size=(N, n)).astype(float)  # includes lb = ub = 0
        return StandardLP(c, G, h, lb, ub)
    G = rng.standard_normal((N, m, n))
    c = rng.standard_normal((N, n))
    if kind == "feasible0":  # x = 0 is feasible: h >= 0, lb = 0, some upper bounds infinite
        h = np.abs(rng.standard_normal((N, m)))
        lb = np.zeros((N, n))
        ub = np.where(rng.random((N, n)) < 0.2, np.inf, rng.random((N, n)))
    else:  # any sign of h, some infinite bounds on either side
        h = rng.standard_normal((N, m))
        lb = np.where(rng.random((N, n)) < 0.2, -np.inf, -rng.random((N, n)))
        ub = np.where(rng.random((N, n)) < 0.2, np.inf, rng.random((N, n)))
    return StandardLP(c, G, h, lb, ub)


# ---------------------------------------------------------------------------------------------
# the seed LP and random LPs
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("method", METHODS)
def test_seed_lps_match_highs(method):
    lp = seed_lp_batch(400, seed=11)
    res = solve_standard_lp(lp, fallback=False, method=method)
    assert (res.status == "optimal").all()
    assert_matches_highs(lp, res)
    assert_optimal_certified(lp, res)
    # activations within bounds, force constraints hold
    assert (res.x >= -1e-12).all() and (res.x <= 1 + 1e-12).all()


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("kind", ["feasible0", "general", "integer"])
@pytest.mark.parametrize("n,m", [(1, 1), (3, 2), (9, 6), (4, 10), (16, 12), (32, 32)])
def test_random_lps_match_highs(method, kind, n, m):
    rng = np.random.default_rng(1000 * n + m + (7 if kind == "general" else 0))
    N = 60 if n < 20 else 25
    lp = random_lp(rng, N, n, m, kind=kind)
    res = solve_standard_lp(lp, fallback=False, method=method, chunk_size=17)
    assert_matches_highs(lp, res)
    assert_optimal_certified(lp, res)


def test_general_lps_cover_every_status():
    rng = np.random.default_rng(5)
    lp = random_lp(rng, 300, 5, 8, kind="general")
    res = solve_standard_lp(lp, fallback=False)
    assert set(res.status) == {"optimal", "infeasible", "unbounded"}
    assert res.certified.all()
    # each LP's Farkas vector and ray are where its status has one (from every chunk), NaN elsewhere
    for chunk_size in (None, 7, 64):
        r = solve_standard_lp(lp, fallback=False, chunk_size=chunk_size)
        assert np.isfinite(r.farkas).all(axis=1).tolist() == (r.status == "infeasible").tolist()
        assert np.isfinite(r.ray).all(axis=1).tolist() == (r.status == "unbounded").tolist()
        assert np.isnan(r.farkas[r.status != "infeasible"]).all() and np.isnan(r.ray[r.status != "unbounded"]).all()
        np.testing.assert_array_equal(r.farkas, res.farkas)
        np.testing.assert_array_equal(r.ray, res.ray)


def test_a_batch_without_infeasible_or_unbounded_lps_has_nan_farkas_and_ray():
    lp = seed_lp_batch(50, seed=2)
    res = solve_standard_lp(lp)
    assert (res.status == "optimal").all()
    assert res.farkas.shape == (50, 6) and res.ray.shape == (50, 9)
    assert np.isnan(res.farkas).all() and np.isnan(res.ray).all()


# ---------------------------------------------------------------------------------------------
# degenerate instances
# ---------------------------------------------------------------------------------------------


def _check(lp, *, methods=METHODS):
    out = {}
    for method in methods:
        res = solve_standard_lp(lp, fallback=False, method=method, chunk_size=5)
        assert_matches_highs(lp, res)
        assert_optimal_certified(lp, res)
        out[method] = res
    return out


def test_zero_optimum():
    rng = np.random.default_rng(2)
    N, n, m = 20, 6, 4
    G = rng.standard_normal((N, m, n))
    c = -np.abs(rng.standard_normal((N, n)))  # every activation costs: the optimum is a = 0
    lp = StandardLP(c, G, np.abs(rng.standard_normal((N, m))), np.zeros((N, n)), np.ones((N, n)))
    for res in _check(lp).values():  # exact by construction: the optimum is the all-at-bound start, no pivots
        np.testing.assert_array_equal(res.objective, 0.0)
    # the seed LP with C = 0: nothing can push, every bound and row is degenerate
    zero = max_force_lp(np.zeros((5, 4, 9)), np.array([1.0, 0.0, 0.0]))
    for res in _check(zero).values():
        np.testing.assert_array_equal(res.objective, 0.0)


def test_ties_in_the_ratio_test():
    # identical rows and identical columns: every ratio test has ties
    N = 12
    G = np.tile(np.array([[1.0, 1.0, 1.0], [1.0, 1.0, 1.0], [2.0, 2.0, 2.0]]), (N, 1, 1))
    c = np.tile(np.array([1.0, 1.0, 1.0]), (N, 1))
    h = np.tile(np.array([1.0, 1.0, 2.0]), (N, 1))
    lp = StandardLP(c, G, h, np.zeros((N, 3)), np.ones((N, 3)))
    for res in _check(lp).values():
        np.testing.assert_allclose(res.objective, 1.0, rtol=0, atol=1e-12)
    # a classic degenerate vertex: several rows tight at x = 0 with h = 0
    rng = np.random.default_rng(3)
    G = rng.integers(-1, 2, size=(40, 6, 4)).astype(float)
    lp = StandardLP(
        rng.integers(-1, 2, size=(40, 4)).astype(float), G, np.zeros((40, 6)), np.zeros((40, 4)), np.ones((40, 4))
    )
    _check(lp)


def test_zero_columns_in_C():
    rng = np.random.default_rng(4)
    C = synthetic_c_matrices(50, rng)
    C[:, :, [1, 4, 7]] = 0.0  # three muscles with no moment arms at all
    C[::5] = 0.0  # some samples with no muscle at all
    for d in ([1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]):
        _check(max_force_lp(C, np.array(d)))


def test_redundant_rows():
    lp0 = seed_lp_batch(40, seed=5)
    G = np.concatenate([lp0.G, lp0.G, 3.0 * lp0.G[:, :2]], axis=1)  # duplicates and a multiple
    h = np.concatenate([lp0.h, lp0.h, 3.0 * lp0.h[:, :2]], axis=1)
    lp = StandardLP(lp0.c, G, h, lp0.lb, lp0.ub)
    ref = solve_standard_lp(lp0, fallback=False)
    for res in _check(lp).values():
        assert rel_diff(res.objective, ref.objective).max() <= 1e-12


def test_bounds_that_coincide():
    lp0 = seed_lp_batch(60, seed=6)
    lb, ub = lp0.lb.copy(), lp0.ub.copy()
    lb[:, 2] = ub[:, 2] = 0.0  # a muscle switched off
    lb[:, 5] = ub[:, 5] = 0.3  # a muscle held at 30 %
    lb[::3, :] = ub[::3, :] = 0.0  # every activation fixed at 0 in some samples
    out = _check(StandardLP(lp0.c, lp0.G, lp0.h, lb, ub))
    held = np.ones(lp0.N, dtype=bool)
    held[::3] = False
    for res in out.values():  # holding a muscle at 30 % can make the force cone unreachable
        ok = res.status == "optimal"
        assert ok[::3].all() and ok.sum() > 20 and set(res.status) <= {"optimal", "infeasible"}
        np.testing.assert_array_equal(res.x[ok, 2], 0.0)  # exact: a fixed variable sits at its bound
        np.testing.assert_allclose(res.x[ok & held, 5], 0.3, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(res.x[::3], 0.0)


def test_free_variables_and_phase_one():
    rng = np.random.default_rng(8)
    N, n, m = 80, 4, 6
    G = rng.standard_normal((N, m, n))
    x0 = rng.standard_normal((N, n))
    x0[:, 0] = np.maximum(x0[:, 0], -3.0)
    x0[:, 1] = np.minimum(x0[:, 1], 2.0)
    h = np.einsum("kmn,kn->km", G, x0) + rng.random((N, m))  # feasible, h of either sign
    lb = np.full((N, n), -np.inf)
    ub = np.full((N, n), np.inf)
    lb[:, 0] = -3.0
    ub[:, 1] = 2.0
    lp = StandardLP(rng.standard_normal((N, n)), G, h, lb, ub)
    res = _check(lp)
    assert {"optimal", "unbounded"} >= set(res["auto"].status)


# ---------------------------------------------------------------------------------------------
# hypothesis: small LPs of every kind
# ---------------------------------------------------------------------------------------------

_BOUNDS = (-np.inf, -1.0, 0.0, 0.5, 1.0, np.inf)


@st.composite
def small_lps(draw):
    n = draw(st.integers(1, 6))
    m = draw(st.integers(1, 6))
    N = draw(st.integers(1, 6))
    ints = draw(st.booleans())
    # floats on a 1e-3 grid: HiGHS drops matrix entries below 1e-9 (small_matrix_value), which
    # changes the problem it solves, so entries like 1e-13 are not a fair comparison
    elem = st.integers(-3, 3).map(float) if ints else st.integers(-5000, 5000).map(lambda v: v / 1000.0)
    G = np.array(draw(st.lists(elem, min_size=N * m * n, max_size=N * m * n))).reshape(N, m, n)
    c = np.array(draw(st.lists(elem, min_size=N * n, max_size=N * n))).reshape(N, n)
    h = np.array(draw(st.lists(elem, min_size=N * m, max_size=N * m))).reshape(N, m)
    pairs = draw(
        st.lists(st.tuples(st.sampled_from(_BOUNDS), st.sampled_from(_BOUNDS)), min_size=N * n, max_size=N * n)
    )
    lb = np.array([min(a, b) for a, b in pairs]).reshape(N, n)
    ub = np.array([max(a, b) for a, b in pairs]).reshape(N, n)
    lb = np.where(lb == np.inf, 1.0, lb)
    ub = np.where(ub == -np.inf, -1.0, ub)
    return StandardLP(c, G, h, lb, ub)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(lp=small_lps(), method=st.sampled_from(METHODS))
def test_hypothesis_small_lps_match_highs(lp, method):
    res = solve_standard_lp(lp, fallback=False, method=method, chunk_size=3)
    assert_matches_highs(lp, res)
    assert_optimal_certified(lp, res)


# ---------------------------------------------------------------------------------------------
# certificates, the fallback path, chunks and workers
# ---------------------------------------------------------------------------------------------


def test_certificate_failure_falls_back_to_highs(monkeypatch):
    lp = seed_lp_batch(90, seed=7)
    clean = solve_standard_lp(lp)
    assert clean.fallbacks == 0

    def corrupt(x, y, code, rows):  # every third LP's answer is pushed off its optimum, every time
        x[rows % 3 == 0] += 0.25
        return x, y, code

    monkeypatch.setattr(bsx, "_TEST_HOOK", corrupt)
    res = solve_standard_lp(lp, chunk_size=32)
    bad = np.arange(lp.N) % 3 == 0
    assert res.fallbacks == bad.sum()
    np.testing.assert_array_equal(res.fallback, bad)
    assert (res.status == "optimal").all() and res.certified.all()
    assert rel_diff(res.objective, clean.objective).max() <= TOL_OBJ
    assert_optimal_certified(lp, res)

    # without the fallback the corrupted answers are never reported optimal
    res = solve_standard_lp(lp, chunk_size=32, fallback=False)
    assert res.fallbacks == 0
    assert (res.status[bad] == "failed").all() and not res.certified[bad].any()
    assert np.isnan(res.objective[bad]).all() and np.isnan(res.x[bad]).all()
    assert (res.status[~bad] == "optimal").all()


def test_iteration_limit_goes_to_highs():
    lp = seed_lp_batch(50, seed=8)
    free = solve_standard_lp(lp)
    res = solve_standard_lp(lp, max_iter=1, fallback=False)
    limited = free.iterations > 1
    assert limited.any()
    assert (res.status[limited] == "iteration_limit").all() and not res.certified[limited].any()
    res = solve_standard_lp(lp, max_iter=1)
    assert res.fallbacks == limited.sum()
    assert (res.status == "optimal").all()
    assert rel_diff(res.objective, free.objective).max() <= TOL_OBJ


def test_infeasible_and_unbounded_are_certified():
    # x1 + x2 <= -1 with x >= 0: infeasible; maximize x1 with x1 - x2 <= 0, x free above: unbounded
    G = np.array([[[1.0, 1.0]], [[1.0, -1.0]]])
    lp = StandardLP(
        np.array([[1.0, 1.0], [1.0, 0.0]]),
        G,
        np.array([[-1.0], [0.0]]),
        np.zeros((2, 2)),
        np.array([[1.0, 1.0], [np.inf, np.inf]]),
    )
    for method in METHODS:
        res = solve_standard_lp(lp, fallback=False, method=method)
        assert list(res.status) == ["infeasible", "unbounded"]
        assert res.certified.all()
        marg, resid = farkas_margin(lp.take(slice(0, 1)), res.farkas[:1])
        assert marg[0] > 1e-9 and resid[0] <= 1e-9
        viol, gain = ray_check(lp.take(slice(1, 2)), res.ray[1:])
        assert viol[0] <= 1e-9 and gain[0] > 1e-9
        assert np.isnan(res.objective[0]) and res.objective[1] == np.inf


def test_bad_data_is_a_status_not_an_exception():
    lp0 = seed_lp_batch(6, seed=9)
    G, lb, ub = lp0.G.copy(), lp0.lb.copy(), lp0.ub.copy()
    G[1, 0, 0] = np.nan
    lb[3, 2], ub[3, 2] = 0.7, 0.2  # crossed bounds
    lp = StandardLP(lp0.c, G, lp0.h, lb, ub)
    res = solve_standard_lp(lp)
    assert res.status[1] == "failed" and not res.certified[1]
    assert res.status[3] == "infeasible" and res.certified[3]
    good = np.array([0, 2, 4, 5])
    ref = solve_standard_lp(lp0.take(good))
    # exact on purpose: the same samples on the same machine (a bad sample must not perturb the others)
    np.testing.assert_array_equal(res.objective[good], ref.objective)


def test_results_identical_for_any_chunk_size():
    # Exact on purpose: the same LPs on the same machine; chunking must not change one bit.
    rng = np.random.default_rng(10)
    lps = [
        seed_lp_batch(300, seed=12),
        random_lp(rng, 200, 5, 7, kind="general"),
        random_lp(rng, 150, 4, 4, kind="integer"),
    ]
    for lp in lps:
        ref = solve_standard_lp(lp)
        for cs in (1, 7, 64, 299, 10_000):
            res = solve_standard_lp(lp, chunk_size=cs)
            for name in RESULT_ARRAYS:
                np.testing.assert_array_equal(getattr(res, name), getattr(ref, name), err_msg=f"{name}, chunk {cs}")


def test_results_identical_with_workers():
    # Exact on purpose: worker processes on the same machine run the same kernels.
    lp = seed_lp_batch(500, seed=13)
    ref = solve_standard_lp(lp, chunk_size=64)
    res = solve_standard_lp(lp, chunk_size=64, workers=2)
    for name in RESULT_ARRAYS:
        np.testing.assert_array_equal(getattr(res, name), getattr(ref, name), err_msg=name)


def test_result_shapes_and_empty_batch():
    lp = seed_lp_batch(7, seed=14)
    res = solve_standard_lp(lp)
    assert res.x.shape == (7, 9) and res.y.shape == (7, 6) and res.ray.shape == (7, 9) and res.farkas.shape == (7, 6)
    for name in ("status", "objective", "iterations", "certified", "fallback", "primal_residual", "gap"):
        assert getattr(res, name).shape == (7,)
    assert res.tol == 1e-9 and res.seconds > 0
    empty = solve_standard_lp(lp.take(slice(0, 0)))
    assert empty.N == 0 and empty.x.shape == (0, 9) and empty.fallbacks == 0


def test_default_chunk_size_and_option_errors():
    assert 256 <= default_chunk_size(9, 6) <= 65536
    assert default_chunk_size(32, 32) >= 256
    lp = seed_lp_batch(3, seed=1)
    from thumbopt.errors import SolverError

    for kwargs in ({"tol": 0.0}, {"chunk_size": 0}, {"workers": 0}, {"method": "interior"}):
        with pytest.raises(SolverError, match="batched-simplex"):
            solve_standard_lp(lp, **kwargs)
    with pytest.raises(SolverError, match="StandardLP"):
        solve_standard_lp("not an lp")


def test_refine_off_is_still_certified():
    lp = seed_lp_batch(200, seed=15)
    res = solve_standard_lp(lp, refine=False, fallback=False)
    assert res.certified.all()
    ref = solve_standard_lp(lp)
    assert rel_diff(res.objective, ref.objective).max() <= TOL_OBJ
    assert ref.gap.max() <= res.gap.max() or ref.gap.max() <= 1e-12


def test_refine_auto_refines_exactly_the_answers_not_well_inside_the_certificate():
    from thumbopt.solvers.batched_simplex.driver import AUTO_REFINE_LEVEL

    lp = seed_lp_batch(300, seed=4)
    for tol in (1e-9, 1e-11):  # the default, and one that some tableau answers do not meet
        raw = solve_standard_lp(lp, refine=False, fallback=False, tol=tol)
        refined = solve_standard_lp(lp, refine=True, fallback=False, tol=tol)
        auto = solve_standard_lp(lp, refine="auto", fallback=False, tol=tol)
        worst = np.maximum(np.maximum(raw.primal_residual, raw.dual_residual), raw.gap)
        kept = raw.certified & (worst <= AUTO_REFINE_LEVEL * tol)
        assert kept.sum() > 200 and refined.certified.all()
        assert auto.certified.all() and auto.fallbacks == 0
        np.testing.assert_array_equal(auto.x[kept], raw.x[kept])
        np.testing.assert_array_equal(auto.x[~kept], refined.x[~kept])
        np.testing.assert_array_equal(auto.y[~kept], refined.y[~kept])
        assert rel_diff(auto.objective, refined.objective).max() <= 1e-11
    assert (~kept).sum() > 0  # (at tol 1e-11 some answers are refined)
    with pytest.raises(SolverError, match="refine"):
        solve_standard_lp(lp, refine="sometimes")


@pytest.mark.slow
def test_400k_batch_peak_memory_under_1GB(tmp_path):
    import subprocess
    import sys

    code = (
        "import resource\n"
        "from thumbopt.bench.lp import seed_lp_batch\n"
        "from thumbopt.solvers.batched_simplex import solve_standard_lp\n"
        "lp = seed_lp_batch(400_000, seed=0)\n"
        "res = solve_standard_lp(lp)\n"
        "assert res.certified.all(), res.fallbacks\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    peak_kib = int(out.stdout.strip().splitlines()[-1])
    assert peak_kib < 1024 * 1024, f"peak RSS {peak_kib / 1024:.0f} MB"


def _one_lp(c, G, h, lb, ub) -> StandardLP:
    return StandardLP(
        np.array([c], float), np.array([G], float), np.array([h], float), np.array([lb], float), np.array([ub], float)
    )


def test_rounding_level_entries_do_not_spoil_farkas_or_ray_proofs():
    # found by hypothesis: the kernel's Farkas vector carried a 9e-15 entry (against 256) on a row
    # whose column has an infinite bound, and a ray a 1e-16 entry on a row of zero slope; each
    # failed its relative check although the rest of the vector is an exact proof
    inf = np.inf
    infeasible = _one_lp(
        [0, 0, 0, 0, 0, -0.001],
        [[0] * 6, [0, 0, 0, 0, -0.003, -0.001], [0, 0.003, 0, 0, 0.003, 0]],
        [0, 0, 0],
        [-inf, -inf, -inf, -inf, -1, -inf],
        [-1, 0.5, -1, -1, 0, -1],
    )
    unbounded = _one_lp(
        [0, -0.001, 0, 0, 0, 0],
        [[-0.001, 0, 0, 0, 0, -0.001], [0.001, 0.001, 0, 0, 0, 0], [0, 0.003, 0, 0, 0, 0]],
        [0, 0, 0],
        [-inf] * 6,
        [inf, 0.5, -1, -1, -1, -1],
    )
    for lp, word in ((infeasible, "infeasible"), (unbounded, "unbounded")):
        res = solve_standard_lp(lp, fallback=False)
        assert res.status.tolist() == [word] and res.certified.all()
        assert_matches_highs(lp, res)


def test_auto_refine_solves_the_loose_answers_of_every_chunk_as_one_sub_batch(monkeypatch):
    # With the level at 0 every optimal answer whose residuals and gap are not all exactly zero is
    # loose, so refine="auto" solves it again refined: the LPs of all chunks go to one sub-batch,
    # and each LP's answer is the one it gets in a single chunk (exact on purpose: the same LPs on
    # the same machine).
    from thumbopt.solvers.batched_simplex import driver

    lp = seed_lp_batch(300, seed=14)
    calls = []
    real = driver._solve_again_refined

    def spy(lp_, ans, index, *args):
        calls.append(index.size)
        return real(lp_, ans, index, *args)

    monkeypatch.setattr(driver, "AUTO_REFINE_LEVEL", 0.0)
    monkeypatch.setattr(driver, "_solve_again_refined", spy)
    one = solve_standard_lp(lp, refine="auto", chunk_size=10_000)
    res = solve_standard_lp(lp, refine="auto", chunk_size=32)
    assert len(calls) == 2 and calls[0] == calls[1] > 32  # (more than a chunk's worth, in one call)
    plain = solve_standard_lp(lp, refine=False, chunk_size=32)
    assert not np.array_equal(plain.x, res.x)  # (the refined answers are in the result)
    for name in RESULT_ARRAYS:
        np.testing.assert_array_equal(getattr(res, name), getattr(one, name), err_msg=name)
