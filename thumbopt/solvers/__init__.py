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

Backend modules are imported when they are first needed, not with this package: ``get_backend``
imports the one module that provides the name asked for (:data:`BACKEND_OF`), and
``available_backends`` imports them all. So a study solved by ``batched-simplex`` never imports
CVXPY, HiGHS or Clarabel.
"""

import importlib

from thumbopt.solvers import base as _base
from thumbopt.solvers.base import (  # noqa: F401
    STATUSES,
    SolutionBatch,
    StandardLP,
    available_backends,
    get_backend,
    lp_certificate,
    register_backend,
    registered_backends,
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

#: Backend name (or name prefix ending in ``:``) -> the module that registers it.
BACKEND_OF = {
    "cvxpy": "thumbopt.solvers.cvxpy_backend",
    "cvxpy:": "thumbopt.solvers.cvxpy_backend",
    "highspy": "thumbopt.solvers.highspy_backend",
    "clarabel": "thumbopt.solvers.clarabel_backend",
    "osqp": "thumbopt.solvers.osqp_backend",
    "batched-simplex": "thumbopt.solvers.batched_simplex_backend",
    "batched-qp": "thumbopt.solvers.batched_qp_backend",
}

#: module name -> why it was not registered (for the modules tried so far; all of them once
#: :func:`available_backends` has run).
SKIPPED: dict[str, str] = {}
_tried: set[str] = set()


def _register(name: str) -> None:
    if name in _tried:
        return
    _tried.add(name)
    try:
        module = importlib.import_module(name)
    except ImportError as exc:
        SKIPPED[name] = f"{type(exc).__name__}: {exc}"
        return
    register = getattr(module, "register", None)
    if register is None:
        SKIPPED[name] = "module has no register()"
        return
    _base._registering_rank[0] = BACKEND_MODULES.index(name)
    try:
        register()
    finally:
        _base._registering_rank[0] = 1 << 30


def _load(backend: str | None) -> None:
    """Import and register the backend module that provides ``backend`` (every module for None
    or a name no module is known to provide)."""
    module = None if backend is None else BACKEND_OF.get(backend, BACKEND_OF.get(backend.split(":")[0] + ":"))
    for name in (module,) if module is not None else BACKEND_MODULES:
        _register(name)


_base._LOADER.append(_load)
