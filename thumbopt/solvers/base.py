"""Standard LP form, the LP certificate, the result type and the registry of backends.

(The typed contract a backend implements, ``solve_lp`` / ``solve_qp`` / ``solve_dpp``, is in
:mod:`thumbopt.solvers.contract`.)

- :class:`StandardLP`: a batch of N linear programs of identical shape in the one standard form
  every LP backend accepts (maximize c.x subject to G x <= h, lb <= x <= ub).
- :func:`lp_certificate`: primal residual, dual residual and duality gap of a candidate primal
  point x and row multipliers y, recomputed from the original data in float64. It never trusts a
  solver's own status.
- :class:`SolutionBatch`: the one result type of :func:`thumbopt.problems.solve`.
- A registry of backends (:func:`register_backend`, :func:`get_backend`,
  :func:`available_backends`), filled by :mod:`thumbopt.solvers` with the backends whose imports
  work on this machine.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from thumbopt.errors import SolverError
from thumbopt.solvers.certificate import certificate

if TYPE_CHECKING:  # pragma: no cover
    from thumbopt.solvers.contract import Backend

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


def lp_certificate(lp: StandardLP, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Relative primal residual, dual residual and duality gap, per problem, in float64.

    The dual of ``max c.x s.t. G x <= h, lb <= x <= ub`` is
    ``min h.y + ub.zu - lb.zl  s.t.  G^T y + zu - zl = c,  y, zu, zl >= 0``.
    Given the row multipliers ``y`` (N, m) (negative entries count as 0), the bound multipliers
    are the best ones for that y: ``zu = max(c - G^T y, 0)``, ``zl = max(G^T y - c, 0)``; one
    needed on an infinite bound is dual infeasibility.

    Returns ``(primal, dual, gap)``, each of shape (N,), every one relative to the magnitudes of
    the data it involves (so multiplying c, a row, or all of the data by a positive constant
    leaves them unchanged; :mod:`thumbopt.solvers.certificate` has the exact definitions):

    - primal: ``max(G_i x - h_i, 0) / (|G_i| u + |h_i|)`` over rows, bound violations over
      ``max_j max(|x_j|, |bounds_j|)``;
    - dual: the reduced cost left on an infinite bound over ``max_j (|c_j| + |G_j|^T y)``;
    - gap: ``|c.x - dual objective|`` over the larger of the two (a relative objective error).

    ``u_j = max(|x_j|, 1e-4 |bound_j|)``; the gap's denominator is at least 1e-4 of what the
    objective's terms can reach over the box (for a zero optimum). Non-finite inputs give
    ``inf`` residuals (never a false certificate). This is the one LP certificate: every
    backend's answers (and the batched engine's, internally) are certified with it.
    """
    return lp_certificate_arrays(lp.c, lp.G, lp.h, lp.lb, lp.ub, x, y)


def lp_certificate_arrays(c, G, h, lb, ub, x, y) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`lp_certificate` of the LPs given by their arrays (c (N, n), G (N, m, n), h (N, m),
    lb, ub (N, n)), without building a :class:`StandardLP` (the batched engine's chunks)."""
    return certificate(None, -c, G, h, None, None, lb, ub, x, y, None)


#: The per-sample fields of a SolutionBatch (each has the batch as its first axis).
SAMPLE_FIELDS = (
    "status",
    "objective",
    "activations",
    "force_N",
    "torque_Nm",
    "primal_residual",
    "dual_residual",
    "gap",
    "seconds",
)


@dataclass(frozen=True)
class SolutionBatch:
    """What :func:`thumbopt.problems.solve` returns for a batch of N samples, whatever the backend.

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
    fallbacks : number of samples re-solved by a fallback solver (a count for the whole batch).
    warnings : messages the backend wants a user to see (e.g. OSQP on an LP).

    :meth:`take`, :meth:`where` and :meth:`concatenate` make sub-batches, fill and join batches;
    :meth:`not_solved` is a batch of samples that were never attempted.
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

    # -- sub-batches, filling, joining ----------------------------------------------------------
    @classmethod
    def not_solved(cls, N: int, *, solver: str, muscle_names, torque_names, warnings=()) -> SolutionBatch:
        """N samples that were never attempted: status ``not_solved``, NaN values, inf residuals."""
        nan, inf = np.full(N, np.nan), np.full(N, np.inf)
        return cls(
            solver=solver,
            status=np.full(N, "not_solved", dtype="<U16"),
            objective=nan,
            activations=np.full((N, len(muscle_names)), np.nan),
            force_N=np.full((N, 3), np.nan),
            torque_Nm=np.full((N, len(torque_names)), np.nan),
            primal_residual=inf,
            dual_residual=inf.copy(),
            gap=inf.copy(),
            seconds=np.zeros(N),
            muscle_names=tuple(muscle_names),
            torque_names=tuple(torque_names),
            warnings=tuple(warnings),
        )

    def take(self, index) -> SolutionBatch:
        """The sub-batch ``index`` (index array, boolean mask or slice over N); ``fallbacks`` and
        ``warnings`` stay those of the whole batch."""
        return replace(self, **{f: getattr(self, f)[index] for f in SAMPLE_FIELDS})

    def where(self, mask, other: SolutionBatch | None = None) -> SolutionBatch:
        """A batch of ``len(mask)`` samples: this batch's rows where ``mask`` is true, ``other``'s
        rows (or ``not_solved``) where it is false.

        This batch has either ``len(mask)`` rows (those under a true entry are kept in place) or
        ``mask.sum()`` rows (placed, in order, on the true entries: a sub-batch scattered back).
        ``other`` has ``len(mask)`` rows and the same muscle and torque names; the result keeps
        this batch's solver name, adds the fallbacks and joins the warnings of both.
        """
        mask = np.asarray(mask, dtype=bool)
        N = mask.shape[0]
        if self.N not in (N, int(mask.sum())):
            raise ValueError(f"SolutionBatch.where: {self.N} rows for a mask of {N} with {int(mask.sum())} true")
        base = (
            other
            if other is not None
            else SolutionBatch.not_solved(
                N, solver=self.solver, muscle_names=self.muscle_names, torque_names=self.torque_names
            )
        )
        if base.N != N or (base.muscle_names, base.torque_names) != (self.muscle_names, self.torque_names):
            raise ValueError("SolutionBatch.where: the other batch differs in size, muscle or torque names")
        fields: dict[str, Any] = {}  # (the per-sample arrays, by field name)
        for f in SAMPLE_FIELDS:
            mine, theirs = getattr(self, f), getattr(base, f)
            out = np.array(theirs, dtype=np.result_type(mine, theirs), copy=True)
            out[mask] = mine[mask] if self.N == N else mine
            fields[f] = out
        return replace(
            self,
            fallbacks=self.fallbacks + base.fallbacks,
            warnings=tuple(dict.fromkeys(self.warnings + base.warnings)),
            **fields,
        )

    @classmethod
    def concatenate(cls, parts: Sequence[SolutionBatch]) -> SolutionBatch:
        """One batch of ``parts`` in order (same muscle and torque names). The solver name is the
        parts' common one (or their names joined by ``+``); fallbacks add up; warnings join."""
        if not parts:
            raise ValueError("SolutionBatch.concatenate needs at least one part")
        first = parts[0]
        for p in parts[1:]:
            if (p.muscle_names, p.torque_names) != (first.muscle_names, first.torque_names):
                raise ValueError("SolutionBatch.concatenate: the parts differ in muscle or torque names")
        arrays: dict[str, Any] = {f: np.concatenate([getattr(p, f) for p in parts]) for f in SAMPLE_FIELDS}
        return replace(
            first,
            solver="+".join(dict.fromkeys(p.solver for p in parts)),
            fallbacks=sum(p.fallbacks for p in parts),
            warnings=tuple(dict.fromkeys(w for p in parts for w in p.warnings)),
            **arrays,
        )


_REGISTRY: dict[str, Callable[..., Backend]] = {}
#: name -> (rank of the module that registered it, registration count): the order of available_backends()
_RANK: dict[str, tuple[int, int]] = {}
#: rank given to the names registered now (thumbopt.solvers sets it while a backend module registers)
_registering_rank = [1 << 30]
#: ``loader(name)`` imports the backend module(s) that may provide ``name`` (None: all of them);
#: set by :mod:`thumbopt.solvers`, so that a backend's solver package is imported when it is asked for
_LOADER: list[Callable[[str | None], None]] = []


def register_backend(name: str, factory: Callable[..., Backend]) -> None:
    """Make ``factory(**options)`` available as backend ``name``."""
    _REGISTRY[name] = factory
    _RANK.setdefault(name, (_registering_rank[0], len(_RANK)))


def _load(name: str | None) -> None:
    for loader in _LOADER:
        loader(name)


def available_backends() -> tuple[str, ...]:
    """Names of the registered backends (those whose imports work on this machine)."""
    _load(None)
    return tuple(sorted(_REGISTRY, key=lambda n: _RANK[n]))


def registered_backends() -> tuple[str, ...]:
    """Names of the backends registered so far in this process, without importing any other
    backend module (what a run has loaded; :func:`available_backends` has them all)."""
    return tuple(sorted(_REGISTRY, key=lambda n: _RANK[n]))


def get_backend(name: str, **options: Any) -> Backend:
    """A new backend ``name`` built with ``options``; :class:`SolverError` if unknown.

    Only the backend module that provides ``name`` is imported (with its solver package), not
    every backend's."""
    if name not in _REGISTRY:
        _load(name)
    try:
        factory = _REGISTRY[name]
    except KeyError:
        raise SolverError(
            f"unknown or unavailable solver backend {name!r} (available: {', '.join(available_backends()) or 'none'})"
        ) from None
    return factory(**options)
