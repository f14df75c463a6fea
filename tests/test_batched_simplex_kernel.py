"""The compiled LP kernel: model and synthetic LPs against HiGHS, scale invariance, threads and
chunks, bad data, and the JIT plumbing (cache directory, first-compile notice).

The kernel is compiled (or loaded from numba's cache) once per test session, by the first test
that solves an LP; the notice tests use a small function of their own.
"""

from __future__ import annotations

import io

import numpy as np
import pytest

from support.lp_results import RESULT_ARRAYS
from test_batched_simplex import highs as _highs
from test_batched_simplex import rel_diff as rel
from thumbopt import _jit
from thumbopt.bench.lp import DIRECTIONS, max_force_lp, seed_lp_batch
from thumbopt.problems.synthetic import synthetic_c_matrices
from thumbopt.solvers._highs_single import HighsSingle
from thumbopt.solvers.base import StandardLP, lp_certificate
from thumbopt.solvers.batched_simplex import solve_standard_lp
from thumbopt.solvers.batched_simplex.result import default_chunk_size


def highs(lp: StandardLP):
    """(status (N,) str, objective (N,)) from HiGHS, one LP at a time."""
    status, obj = _highs(lp)
    return status.astype(str), obj


def general_lps(rng, N, n, m):
    """Random LPs of every status, some bounds infinite on either side."""
    G = rng.standard_normal((N, m, n))
    lb = np.where(rng.random((N, n)) < 0.2, -np.inf, -rng.random((N, n)))
    ub = np.where(rng.random((N, n)) < 0.2, np.inf, rng.random((N, n)))
    return StandardLP(rng.standard_normal((N, n)), G, rng.standard_normal((N, m)), lb, ub)


# ---------------------------------------------------------------------------------------------
# model and synthetic LPs against HiGHS
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("method", ["auto", "primal"])
def test_model_lps_match_highs(method):
    # C of the default model near lateral pinch: near-singular postures give entries up to ~1e5 N
    lp = seed_lp_batch(300, seed=21, source="model")
    res = solve_standard_lp(lp, fallback=False, method=method)
    hs_status, hs_obj = highs(lp)
    np.testing.assert_array_equal(res.status, hs_status)
    assert (res.status == "optimal").all() and res.certified.all() and res.fallbacks == 0
    assert rel(res.objective, hs_obj).max() <= 1e-9


def test_problem_layer_synthetic_lps_match_highs():
    C, _ = synthetic_c_matrices(250, np.random.default_rng(22))
    dirs = np.array(list(DIRECTIONS.values()))
    lp = max_force_lp(C, dirs[np.arange(250) % 5])
    res = solve_standard_lp(lp, fallback=False)
    hs_status, hs_obj = highs(lp)
    np.testing.assert_array_equal(res.status, hs_status)
    assert res.certified.all()
    assert rel(res.objective, hs_obj).max() <= 1e-9


def test_iterations_of_the_dual_simplex_on_seed_lps():
    # the dual simplex with bound flipping needs about half the pivots of the primal on these LPs
    lp = seed_lp_batch(500, seed=23, source="model")
    dual = solve_standard_lp(lp, fallback=False)
    primal = solve_standard_lp(lp, fallback=False, method="primal")
    assert dual.iterations.mean() < 0.7 * primal.iterations.mean()
    assert rel(dual.objective, primal.objective).max() <= 1e-9


# ---------------------------------------------------------------------------------------------
# scale invariance: the kernel's tolerances are relative
# ---------------------------------------------------------------------------------------------


def _scaled(lp: StandardLP, s_obj: float, s_rows: np.ndarray) -> StandardLP:
    return StandardLP(lp.c * s_obj, lp.G * s_rows[None, :, None], lp.h * s_rows[None, :], lp.lb, lp.ub)


@pytest.mark.parametrize("s_obj", [1e-12, 1e9])
@pytest.mark.parametrize("rows", ["same", "each"])
def test_scaled_objective_and_rows_give_the_same_answer(s_obj, rows):
    lp = seed_lp_batch(200, seed=24, source="model")
    s_rows = np.full(lp.m, s_obj) if rows == "same" else np.geomspace(1e-12, 1e9, lp.m)
    ref = solve_standard_lp(lp, fallback=False)
    res = solve_standard_lp(_scaled(lp, s_obj, s_rows), fallback=False)
    np.testing.assert_array_equal(res.status, ref.status)
    assert res.certified.all() and res.fallbacks == 0
    assert rel(res.objective / s_obj, ref.objective).max() <= 1e-9
    np.testing.assert_allclose(res.x, ref.x, rtol=0, atol=1e-9)
    # row multipliers in the scaled LP's units: y_i s_rows_i / s_obj is the original y_i
    scale = np.maximum(1.0, np.abs(ref.y).max(axis=1, keepdims=True))
    assert (np.abs(res.y * s_rows[None, :] / s_obj - ref.y) / scale).max() <= 1e-9


def test_power_of_two_scaling_gives_identical_pivots():
    # scaling by powers of two is exact, so the kernel takes the very same steps
    rng = np.random.default_rng(25)
    for lp in (seed_lp_batch(100, seed=26, source="model"), general_lps(rng, 150, 5, 7)):
        s_rows = 2.0 ** rng.integers(-40, 30, size=lp.m).astype(float)
        ref = solve_standard_lp(lp, fallback=False)
        res = solve_standard_lp(_scaled(lp, 2.0**-37, s_rows), fallback=False)
        np.testing.assert_array_equal(res.status, ref.status)
        np.testing.assert_array_equal(res.iterations, ref.iterations)
        np.testing.assert_array_equal(res.x, ref.x)
        np.testing.assert_array_equal(res.objective, ref.objective * 2.0**-37)


def test_scaled_general_lps_keep_their_statuses():
    rng = np.random.default_rng(27)
    lp = general_lps(rng, 300, 5, 8)
    ref = solve_standard_lp(lp, fallback=False)
    assert set(ref.status) == {"optimal", "infeasible", "unbounded"}
    for s_obj, s_rows in ((1e-12, np.full(8, 1e9)), (1e9, np.geomspace(1e-12, 1e9, 8))):
        res = solve_standard_lp(_scaled(lp, s_obj, s_rows), fallback=False)
        np.testing.assert_array_equal(res.status, ref.status)
        assert res.certified.all()
        opt = ref.status == "optimal"
        assert rel(res.objective[opt] / s_obj, ref.objective[opt]).max() <= 1e-9


# ---------------------------------------------------------------------------------------------
# threads and chunks
# ---------------------------------------------------------------------------------------------


def test_results_identical_for_any_thread_count_and_chunk_size():
    rng = np.random.default_rng(28)
    for lp in (seed_lp_batch(700, seed=29, source="model"), general_lps(rng, 400, 4, 6)):
        ref = solve_standard_lp(lp)
        for workers, chunk in ((2, None), (2, 7), (4, 100), (1, 1), (3, 333)):
            res = solve_standard_lp(lp, workers=workers, chunk_size=chunk)
            for name in RESULT_ARRAYS:
                np.testing.assert_array_equal(
                    getattr(res, name), getattr(ref, name), err_msg=f"{name}, workers {workers}, chunk {chunk}"
                )


def test_default_chunk_size_targets_the_cache():
    assert 1000 <= default_chunk_size(9, 6) <= 2000  # about 1 MiB of the chunk's data and answers
    assert default_chunk_size(200, 200) == 256 and default_chunk_size(1, 1) == 2**20 // 56


# ---------------------------------------------------------------------------------------------
# bad data, answers of every status
# ---------------------------------------------------------------------------------------------


def test_bad_data_is_not_sent_to_highs(monkeypatch):
    lp0 = seed_lp_batch(5, seed=30)
    G, c = lp0.G.copy(), lp0.c.copy()
    G[1, 2, 3] = np.inf
    c[3, 0] = np.nan
    calls = []
    orig = HighsSingle.solve
    monkeypatch.setattr(HighsSingle, "solve", lambda self, *a, **k: calls.append(1) or orig(self, *a, **k))
    res = solve_standard_lp(StandardLP(c, G, lp0.h, lp0.lb, lp0.ub))
    assert list(res.status) == ["optimal", "failed", "optimal", "failed", "optimal"]
    assert not res.fallback.any() and calls == []
    assert np.isnan(res.x[[1, 3]]).all() and np.isnan(res.objective[[1, 3]]).all()


def test_answers_carry_what_their_status_needs():
    rng = np.random.default_rng(31)
    lp = general_lps(rng, 200, 4, 6)
    res = solve_standard_lp(lp, fallback=False)
    opt, inf_, unb = (res.status == s for s in ("optimal", "infeasible", "unbounded"))
    assert opt.any() and inf_.any() and unb.any()
    p, d, g = lp_certificate(lp.take(opt), res.x[opt], res.y[opt])
    assert max(p.max(), d.max(), g.max()) <= 1e-9
    assert np.isfinite(res.farkas[inf_]).all() and np.isnan(res.farkas[~inf_]).all()
    assert np.isfinite(res.ray[unb]).all() and np.isnan(res.ray[~unb]).all()
    assert np.isfinite(res.x[unb]).all() and np.isnan(res.y[unb]).all() and (res.objective[unb] == np.inf).all()
    assert np.isnan(res.x[inf_]).all() and np.isnan(res.objective[inf_]).all()


# ---------------------------------------------------------------------------------------------
# the JIT plumbing
# ---------------------------------------------------------------------------------------------


class _Stream(io.StringIO):
    def __init__(self, tty: bool) -> None:
        super().__init__()
        self.tty = tty

    def isatty(self) -> bool:
        return self.tty


def _fresh_function():
    @_jit.numba.njit(cache=False)
    def add(a, b):
        return a + b

    return add


def test_first_compile_prints_one_line_on_a_terminal(monkeypatch):
    monkeypatch.setattr(_jit, "_first_done", set())
    tty = _Stream(True)
    add = _fresh_function()
    assert _jit.first_call("the LP kernel", add, 1, 2, stream=tty) == 3
    assert tty.getvalue() == _jit.COMPILE_NOTICE + "\n"
    assert _jit.first_call("the LP kernel", add, 3, 4, stream=tty) == 7  # not the first call any more
    assert _jit.first_call("add again", add, 5, 6, stream=tty) == 11  # compiled already: nothing to say
    assert tty.getvalue() == _jit.COMPILE_NOTICE + "\n"
    assert (
        _jit.notice("the certificate")
        == "thumbopt: compiling the certificate, once (later runs load it from the cache)"
    )


def test_first_compile_is_silent_off_a_terminal(monkeypatch):
    monkeypatch.setattr(_jit, "_first_done", set())
    pipe = _Stream(False)
    assert _jit.first_call("add", _fresh_function(), 1, 2, stream=pipe) == 3
    assert pipe.getvalue() == ""


def test_cache_directory_of_a_read_only_install(monkeypatch, tmp_path):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setattr(_jit, "_package_dir_writable", lambda: True)
    assert _jit._choose_cache_dir() is None  # numba's own __pycache__ beside each compiled module
    monkeypatch.setattr(_jit, "_package_dir_writable", lambda: False)
    assert _jit._choose_cache_dir() == str(_jit.USER_CACHE_DIR)
    import os

    assert os.environ["NUMBA_CACHE_DIR"] == str(_jit.USER_CACHE_DIR)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))  # the user's choice wins
    assert _jit._choose_cache_dir() == str(tmp_path)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert _jit._user_cache_dir() == tmp_path / "xdg" / "thumbopt" / "numba"


_BLAS_PROBE = """
import sys
import numpy as np
from thumbopt import _jit
from thumbopt.solvers.base import StandardLP, lp_certificate
lp = StandardLP(np.ones((1, 2)), np.ones((1, 1, 2)), np.ones((1, 1)), np.zeros((1, 2)), np.ones((1, 2)))
lp_certificate(lp, np.array([[0.5, 0.5]]), np.array([[1.0]]))  # a compiled function, from the cache
print(_jit.BLAS_CHECK_DEFERRED, "scipy.linalg" in sys.modules)
import numba.np.arraymath as arraymath, numba.np.linalg as linalg
print(arraymath.ensure_blas is linalg.ensure_blas, linalg.ensure_blas.__module__, arraymath._HAVE_BLAS)
@_jit.numba.njit(cache=False)
def product(a, b):
    return np.dot(a, b)
a = np.arange(6.0).reshape(2, 3)
print(np.array_equal(product(a, a.T), a @ a.T), "scipy.linalg" in sys.modules)
"""


def test_loading_kernels_skips_numbas_blas_import_and_blas_still_works():
    """numba's numpy support is loaded without its import-time ``scipy.linalg`` import (0.2 s of a
    study's start), numba's own check is back in place afterwards, and numba code that uses BLAS
    still compiles, imports scipy's BLAS then and computes the right product. A fresh interpreter:
    this one has loaded numba's numpy support long ago."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _BLAS_PROBE], capture_output=True, text=True, check=True)
    assert out.stdout.split("\n")[:3] == ["True False", "True numba.np.linalg True", "True True"], out.stderr


def test_blas_check_is_left_alone_once_numpy_support_is_loaded():
    import numba.np.arraymath  # (loaded already in this process)
    import numba.np.linalg

    check = numba.np.linalg.ensure_blas
    assert _jit._load_numpy_support_without_blas_check() is False
    assert numba.np.linalg.ensure_blas is check


def test_kernel_sources_name_every_module_that_compiles_through_jit():
    import re

    compiles = re.compile(r"^from thumbopt\._jit import .*\b(njit|kernel_jit|kernel_inline)\b", re.M)
    found = {
        p.relative_to(_jit.PACKAGE_DIR).as_posix()
        for p in _jit.PACKAGE_DIR.rglob("*.py")
        if compiles.search(p.read_text(encoding="utf-8"))
    }
    assert found and set(_jit.KERNEL_SOURCES) == found | {"_jit.py"}


def test_thumbopt_kernels_are_cached_with_every_kernel_source_in_their_stamp():
    from thumbopt.solvers.batched_simplex import certify

    assert _jit.KERNEL_STAMPS
    locator = certify._verdicts._cache._impl.locator
    assert isinstance(locator, _jit.KernelSourcesStamp)
    own, kernels = locator.get_source_stamp()
    assert kernels == _jit.kernel_sources_digest() and isinstance(own, bytes)


_STALE_PROBE = """
import importlib.util, sys
from pathlib import Path
from thumbopt import _jit
pkg = Path(sys.argv[1])
_jit.PACKAGE_DIR = pkg  # (a package of two files: a compiled module and a kernel source it uses)
_jit.KERNEL_SOURCES = ("mod.py", "dep.py")
spec = importlib.util.spec_from_file_location("mod", pkg / "mod.py")
mod = sys.modules["mod"] = importlib.util.module_from_spec(spec)
spec.loader.exec_module(mod)
assert isinstance(mod.f._cache._impl.locator, _jit.KernelSourcesStamp)
print(mod.f(2.0), "hit" if mod.f.stats.cache_hits else "compiled")
"""


def test_a_changed_kernel_source_recompiles_the_kernels_that_did_not_change(tmp_path):
    """numba's own stamp is the function's file: a cached kernel would outlive a change of the
    module whose intrinsic or constant it uses. Here mod.py is never touched; changing dep.py
    (a kernel source) makes the next process compile f again, and the one after loads it."""
    import subprocess
    import sys

    (tmp_path / "mod.py").write_text(
        "from thumbopt._jit import njit\n\n@njit()\ndef f(x):\n    return x + 1.0\n", encoding="utf-8"
    )
    (tmp_path / "dep.py").write_text("K = 1\n", encoding="utf-8")

    def run() -> str:
        out = subprocess.run(
            [sys.executable, "-c", _STALE_PROBE, str(tmp_path)], capture_output=True, text=True, check=True
        )
        return out.stdout.strip()

    assert run() == "3.0 compiled"
    assert run() == "3.0 hit"
    (tmp_path / "dep.py").write_text("K = 22\n", encoding="utf-8")
    assert run() == "3.0 compiled"
    assert run() == "3.0 hit"
