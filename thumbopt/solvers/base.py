"""Contracts shared by every solver backend.

- :class:`StandardLP`: a batch of N linear programs of identical shape in the one standard form
  every LP backend accepts (maximize c.x subject to G x <= h, lb <= x <= ub).
- :func:`lp_certificate`: primal residual, dual residual and duality gap of a candidate primal
  point x and row multipliers y, recomputed from the original data in float64. It never trusts a
  solver's own status.
- :class:`SolutionBatch`: the one result type every backend returns.
- A registry of backends (:func:`register_backend`, :func:`get_backend`,
  :func:`available_backends`), filled by :mod:`thumbopt.solvers` with the backends whose imports
  work on this machine.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from thumbopt.errors import SolverError

#: Status words a backend may report per sample.
STATUSES = (
    "optimal",  # solver says optimal (check is_optimal() for thumbopt's own verdict)
    "inaccurate",  # solver says optimal to reduced accuracy
    "infeasible",
    "unbounded",
    "iteration_limit",
    "failed",  # the solver raised or returned garbage for this sample
    "not_solved",  # never attempted (e.g. an interrupted batch)
)


@dataclass(frozen=True)
class StandardLP:
    """N linear programs of one shape: maximize ``c @ x`` s.t. ``G @ x <= h``, ``lb <= x <= ub``.

    Attributes
    ----------
    c : (N, n) objective coefficients (maximized).
    G : (N, m, n) inequality rows.
    h : (N, m) right-hand sides.
    lb, ub : (N, n) variable bounds; ``-inf`` / ``+inf`` where unbounded.
    """

    c: np.ndarray
    G: np.ndarray
    h: np.ndarray
    lb: np.ndarray
    ub: np.ndarray

    def __post_init__(self) -> None:
        c = np.asarray(self.c, dtype=float)
        if c.ndim != 2:
            raise ValueError(f"StandardLP.c must have shape (N, n), got {c.shape}")
        N, n = c.shape
        G = np.asarray(self.G, dtype=float)
        if G.ndim != 3 or G.shape[0] != N or G.shape[2] != n:
            raise ValueError(f"StandardLP.G must have shape (N, m, n) = ({N}, m, {n}), got {G.shape}")
        m = G.shape[1]
        h = np.broadcast_to(np.asarray(self.h, dtype=float), (N, m))
        lb = np.broadcast_to(np.asarray(self.lb, dtype=float), (N, n))
        ub = np.broadcast_to(np.asarray(self.ub, dtype=float), (N, n))
        object.__setattr__(self, "c", c)
        object.__setattr__(self, "G", G)
        object.__setattr__(self, "h", h)
        object.__setattr__(self, "lb", lb)
        object.__setattr__(self, "ub", ub)

    @property
    def N(self) -> int:
        return self.c.shape[0]

    @property
    def n(self) -> int:
        return self.c.shape[1]

    @property
    def m(self) -> int:
        return self.G.shape[1]

    def take(self, index: np.ndarray | slice) -> StandardLP:
        """The sub-batch ``index`` (an index array, boolean mask or slice over N)."""
        return StandardLP(self.c[index], self.G[index], self.h[index], self.lb[index], self.ub[index])


def bound_multipliers(r: np.ndarray, y: np.ndarray, lb: np.ndarray, ub: np.ndarray):
    """The best bound multipliers for reduced costs ``r`` (N, n) and the dual violation they leave.

    ``zu = max(r, 0)`` (on the upper bounds), ``zl = max(-r, 0)`` (on the lower ones); a
    multiplier needed on an infinite bound, and a negative row multiplier in ``y`` (N, m), are
    dual infeasibility. Returns ``(zu, zl, violation (N,), inf_ub, inf_lb)``, the last two the
    masks of infinite bounds. Shared by :func:`lp_certificate` and the QP certificate.
    """
    zu = np.maximum(r, 0.0)
    zl = np.maximum(-r, 0.0)
    inf_ub = ~np.isfinite(ub)
    inf_lb = ~np.isfinite(lb)
    dual_inf = np.maximum(np.where(inf_ub, zu, 0.0), np.where(inf_lb, zl, 0.0)).max(axis=1, initial=0.0)
    neg_y = np.maximum(-y, 0.0).max(axis=1, initial=0.0)
    return zu, zl, np.maximum(dual_inf, neg_y), inf_ub, inf_lb


def lp_certificate(lp: StandardLP, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Relative primal residual, dual residual and duality gap, per problem, in float64.

    The dual of ``max c.x s.t. G x <= h, lb <= x <= ub`` is
    ``min h.y + ub.zu - lb.zl  s.t.  G^T y + zu - zl = c,  y, zu, zl >= 0``.
    Given the row multipliers ``y`` (N, m), the bound multipliers are the best ones for that y:
    ``zu = max(c - G^T y, 0)``, ``zl = max(G^T y - c, 0)``. A multiplier needed on an infinite
    bound is dual infeasibility and counts in the dual residual.

    Returns ``(primal, dual, gap)``, each of shape (N,):

    - primal: ``max(G x - h, lb - x, x - ub, 0)`` over rows and bounds, divided by ``1 + max|h|``;
    - dual: ``max(-y, |reduced cost on an infinite bound|, 0)`` divided by ``1 + max|c|``;
    - gap: ``|c.x - dual objective|`` divided by ``1 + |c.x|``.

    Non-finite inputs give ``inf`` residuals (never a false certificate).
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    c, G, h, lb, ub = lp.c, lp.G, lp.h, lp.lb, lp.ub
    with np.errstate(invalid="ignore", over="ignore"):
        Gx = np.einsum("kmn,kn->km", G, x)
        viol = np.maximum(Gx - h, 0.0).max(axis=1, initial=0.0)
        viol = np.maximum(viol, np.maximum(lb - x, 0.0).max(axis=1, initial=0.0))
        viol = np.maximum(viol, np.maximum(x - ub, 0.0).max(axis=1, initial=0.0))
        scale_h = 1.0 + np.abs(h).max(axis=1, initial=0.0)
        primal = viol / scale_h

        r = c - np.einsum("kmn,km->kn", G, y)  # reduced costs
        zu, zl, dual_viol, inf_ub, inf_lb = bound_multipliers(r, y, lb, ub)
        scale_c = 1.0 + np.abs(c).max(axis=1, initial=0.0)
        dual = dual_viol / scale_c

        ubf = np.where(inf_ub, 0.0, ub)
        lbf = np.where(inf_lb, 0.0, lb)
        dual_obj = np.einsum("km,km->k", h, y) + np.einsum("kn,kn->k", ubf, zu) - np.einsum("kn,kn->k", lbf, zl)
        primal_obj = np.einsum("kn,kn->k", c, x)
        gap = np.abs(primal_obj - dual_obj) / (1.0 + np.abs(primal_obj))
    bad = ~(np.isfinite(x).all(axis=1) & np.isfinite(y).all(axis=1))
    for arr in (primal, dual, gap):
        arr[bad | ~np.isfinite(arr)] = np.inf
    return primal, dual, gap


@dataclass(frozen=True)
class SolutionBatch:
    """What every backend returns for a batch of N problems.

    Attributes
    ----------
    solver : backend name (``"cvxpy:CLARABEL"``, ``"highspy"``, ``"batched-simplex"``, ...).
    status : (N,) str, one of :data:`STATUSES`; the solver's word, kept for the record.
    objective : (N,) objective value in the spec's sense (NaN when not solved).
    activations : (N, n_muscles) in [0, 1] for feasible answers; NaN rows when not solved.
    force_N : (N, 3) tip force in the tip frame.
    torque_Nm : (N, n_torques) tip torque components the model outputs.
    primal_residual, dual_residual, gap : (N,) recomputed by thumbopt from the original data.
    seconds : (N,) wall time per sample (batched backends: the batch time divided by N).
    muscle_names, torque_names : labels of the activation and torque columns.
    fallbacks : number of samples re-solved by a fallback solver.
    warnings : messages the backend wants a user to see (e.g. OSQP on an LP).
    """

    solver: str
    status: np.ndarray
    objective: np.ndarray
    activations: np.ndarray
    force_N: np.ndarray
    torque_Nm: np.ndarray
    primal_residual: np.ndarray
    dual_residual: np.ndarray
    gap: np.ndarray
    seconds: np.ndarray
    muscle_names: tuple[str, ...]
    torque_names: tuple[str, ...]
    fallbacks: int = 0
    warnings: tuple[str, ...] = field(default_factory=tuple)

    @property
    def N(self) -> int:
        return int(self.status.shape[0])

    def is_optimal(self, eps: float = 1e-6) -> np.ndarray:
        """(N,) bool: thumbopt's own verdict from the recomputed certificate, not the solver's.

        True where the objective is finite and the relative primal residual, dual residual and
        gap are all at most ``eps``.
        """
        return (
            np.isfinite(self.objective)
            & (self.primal_residual <= eps)
            & (self.dual_residual <= eps)
            & (self.gap <= eps)
        )


class Backend(Protocol):
    """A solver backend. Constructors store options and do nothing else."""

    name: str

    def unsupported_reason(self, problem: Any) -> str | None:
        """None if this backend can solve ``problem``, else the reason in words."""

    def solve_batch(self, problem: Any, data: Any) -> SolutionBatch:
        """Solve the compiled ``problem`` for every sample in ``data``; never raise per sample."""


_REGISTRY: dict[str, Callable[..., Backend]] = {}


def register_backend(name: str, factory: Callable[..., Backend]) -> None:
    """Make ``factory(**options)`` available as backend ``name``."""
    _REGISTRY[name] = factory


def available_backends() -> tuple[str, ...]:
    """Names of the registered backends (those whose imports work on this machine)."""
    return tuple(_REGISTRY)


def get_backend(name: str, **options: Any) -> Backend:
    """A new backend ``name`` built with ``options``; :class:`SolverError` if unknown."""
    try:
        factory = _REGISTRY[name]
    except KeyError:
        raise SolverError(
            f"unknown or unavailable solver backend {name!r} (available: {', '.join(_REGISTRY) or 'none'})"
        ) from None
    return factory(**options)
