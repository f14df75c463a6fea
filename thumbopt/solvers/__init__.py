"""Solver backends. Each lives in its own module and is registered only if its import works.

See :mod:`thumbopt.solvers.base` for the contracts (StandardLP, SolutionBatch, the registry).
"""

from thumbopt.solvers.base import (  # noqa: F401
    STATUSES,
    SolutionBatch,
    StandardLP,
    available_backends,
    get_backend,
    lp_certificate,
    register_backend,
)
