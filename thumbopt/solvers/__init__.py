"""Solver backends. Each lives in its own module and is registered only if its import works.

- :mod:`thumbopt.solvers.contract`: the typed contract a backend implements (``solve_lp`` on a
  :class:`StandardLP`, ``solve_qp`` on a :class:`StandardQP`, or ``solve_dpp`` on the compiled
  CVXPY problem) and the answers it returns;
- :mod:`thumbopt.solvers.base`: StandardLP, the LP certificate, SolutionBatch, the registry;
- :mod:`thumbopt.solvers.qp`: the QP form and its certificate;
- :mod:`thumbopt.solvers.certificate`: the one certificate construction behind both.

``docs/solvers.md`` describes how a backend plugs in. A backend module exposes ``register()``,
which calls :func:`register_backend` for each name it offers; it is listed in
:data:`BACKEND_MODULES`. Backends never see a spec: :func:`thumbopt.problems.solve` lowers,
calls, certifies and assembles.
"""

import importlib

from thumbopt.solvers.base import (  # noqa: F401
    STATUSES,
    SolutionBatch,
    StandardLP,
    available_backends,
    get_backend,
    lp_certificate,
    register_backend,
)
from thumbopt.solvers.contract import (  # noqa: F401
    ActivationAnswer,
    Backend,
    DPPBatch,
    DPPSolver,
    LPAnswer,
    LPSolver,
    ProblemInfo,
    QPAnswer,
    QPSolver,
)
from thumbopt.solvers.qp import StandardQP, qp_certificate, reconstruct_multipliers  # noqa: F401

#: Backend modules tried in this order; one whose import fails (its solver package is not
#: installed) is skipped and its reason kept in :data:`SKIPPED`.
BACKEND_MODULES = (
    "thumbopt.solvers.cvxpy_backend",
    "thumbopt.solvers.highspy_backend",
    "thumbopt.solvers.clarabel_backend",
    "thumbopt.solvers.osqp_backend",
    "thumbopt.solvers.batched_simplex_backend",
    "thumbopt.solvers.batched_qp_backend",
)

#: module name -> why it was not registered.
SKIPPED: dict[str, str] = {}


def _register_all() -> None:
    for name in BACKEND_MODULES:
        try:
            module = importlib.import_module(name)
        except ImportError as exc:
            SKIPPED[name] = f"{type(exc).__name__}: {exc}"
            continue
        register = getattr(module, "register", None)
        if register is None:
            SKIPPED[name] = "module has no register()"
            continue
        register()


_register_all()
