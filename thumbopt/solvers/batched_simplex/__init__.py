"""Batched exact LP engine: a compiled bounded-variable simplex per LP, certified per LP.

Solves a :class:`~thumbopt.solvers.base.StandardLP` (N LPs of one shape: maximize ``c.x`` s.t.
``G x <= h``, ``lb <= x <= ub``): each LP by its own scalar simplex loop compiled by numba,
LPs in parallel over numba's threads, every answer certified from the original data in float64
and re-solved by HiGHS where it does not certify. ``docs/batched_lp.md`` has the full account.

The package, one job per module:

- :mod:`.kernel`: the simplex for one LP (dual with bound flipping, primal with phase 1,
  Bland's rule after degenerate steps, refinement), compiled; a pivot can be traced there.
- :mod:`.certify`: the certificates (lp_certificate, :func:`farkas_margin`, :func:`ray_check`)
  applied to each chunk's answers.
- :mod:`.driver`: :func:`solve_standard_lp`: options, chunks, threads, the HiGHS fallback.
- :mod:`.result`: :class:`BatchedLPResult`, status words, :func:`default_chunk_size`.
- :mod:`._jit`: numba's cache directory, the first-compile notice, thread counts.

The registry backend ``batched-simplex`` lives in :mod:`thumbopt.solvers.batched_simplex_backend`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from thumbopt import _jit  # noqa: F401  (first: settles numba's cache directory)
from thumbopt.solvers.batched_simplex.certify import farkas_margin, ray_check
from thumbopt.solvers.batched_simplex.driver import solve_standard_lp
from thumbopt.solvers.batched_simplex.result import BatchedLPResult, default_chunk_size

__all__ = [
    "BatchedLPResult",
    "solve_standard_lp",
    "default_chunk_size",
    "farkas_margin",
    "ray_check",
]

#: Test hook (tests only, never set in library code): ``f(x, y, code, rows) -> (x, y, code)`` applied
#: to the kernel's raw answers of each chunk (x (k, n), y (k, m), code (k,) int8 kernel codes,
#: rows (k,) the LPs' positions in the batch given to ``solve_standard_lp``)
#: before they are certified, so that the certificate-failure path and the HiGHS fallback can be
#: exercised on purpose.
_TEST_HOOK: (
    Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]] | None
) = None


def register() -> None:
    """Register the ``batched-simplex`` backend (it lives in :mod:`.batched_simplex_backend`)."""
    from thumbopt.solvers.batched_simplex_backend import register as _register

    _register()
