"""The typed contract between the problem layer and the solver backends.

A backend never sees a task spec or a compiled problem. :func:`thumbopt.problems.solve` lowers
the batch and hands the backend the arrays of one of three forms; the backend answers with the
raw points and multipliers; the problem layer certifies them from the original data and
assembles the :class:`~thumbopt.solvers.base.SolutionBatch`:

============  ==========================================  ==========================================
form          the backend implements                      it receives / returns
============  ==========================================  ==========================================
LP            :class:`LPSolver` ``solve_lp(lp)``           :class:`StandardLP` / :class:`LPAnswer`
QP (and LP)   :class:`QPSolver` ``solve_qp(qp)``           :class:`StandardQP` / :class:`QPAnswer`
DPP (CVXPY)   :class:`DPPSolver` ``solve_dpp(batch)``      :class:`DPPBatch` / :class:`ActivationAnswer`
============  ==========================================  ==========================================

An LP spec goes to ``solve_lp`` when the backend has it, else to ``solve_qp`` (P = 0), else to
``solve_dpp``; a QP spec to ``solve_qp``, else ``solve_dpp``; a conic spec only to ``solve_dpp``
(the CVXPY reference backend, the only one that takes a second-order cone). Every backend also
has ``name`` and ``unsupported_reason(problem: ProblemInfo)``, and never raises for a single
sample: a sample that fails is a status word (:data:`~thumbopt.solvers.base.STATUSES`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from thumbopt.solvers.base import StandardLP
from thumbopt.solvers.qp import StandardQP

if TYPE_CHECKING:  # pragma: no cover
    import cvxpy

#: Problem kinds, from the most to the least specific.
KINDS = ("LP", "QP", "conic")


@dataclass(frozen=True)
class ProblemInfo:
    """What a backend may look at to decide whether it can take a problem.

    name : the spec's name (for messages).
    kind : ``"LP"``, ``"QP"`` (quadratic objective, linear constraints) or ``"conic"``.
    reason : why it is not an LP (None for an LP).
    cvxpy_build : a function that returns the compiled DPP CVXPY problem (built when first asked
        for: only a CVXPY backend needs it), or None.
    """

    name: str
    kind: str
    reason: str | None = None
    cvxpy_build: Callable[[], cvxpy.Problem] | None = field(default=None, compare=False, repr=False)

    @property
    def cvxpy_problem(self) -> cvxpy.Problem | None:
        """The compiled DPP CVXPY problem (for the CVXPY backend's own check of what its solver
        accepts), or None."""
        return None if self.cvxpy_build is None else self.cvxpy_build()


def _batch_array(a, N: int, what: str, dtype=float) -> np.ndarray:
    arr = np.asarray(a, dtype=dtype)
    if arr.ndim == 0:
        arr = np.full(N, arr.item(), dtype=dtype)
    if arr.shape != (N,):
        raise ValueError(f"{what} must have shape ({N},), got {arr.shape}")
    return arr


def status_words(status, N: int, what: str = "status") -> np.ndarray:
    """(N,) status words as a numpy str array (a scalar is broadcast): a str array of that shape
    is kept as it is (no copy); anything else (a list, objects, bytes) goes through ``str``."""
    if isinstance(status, np.ndarray) and status.dtype.kind == "U" and status.shape == (N,):
        return status
    return _batch_array(status, N, what, object).astype(str)


def _normalize(answer, first: str) -> None:
    """Arrays of an answer as float arrays; status (N,) words and seconds (N,) (a scalar is
    broadcast) over the N rows of its first field; warnings a tuple."""
    lead = np.asarray(getattr(answer, first), dtype=float)
    object.__setattr__(answer, first, lead)
    N, name = lead.shape[0], type(answer).__name__
    object.__setattr__(answer, "status", status_words(answer.status, N, f"{name}.status"))
    object.__setattr__(answer, "seconds", _batch_array(answer.seconds, N, f"{name}.seconds"))
    object.__setattr__(answer, "warnings", tuple(answer.warnings))


@dataclass(frozen=True)
class LPAnswer:
    """A backend's answer to a :class:`StandardLP` batch of N problems (n variables, m rows).

    x : (N, n) primal points (NaN rows where there is none).
    y : (N, m) row multipliers in the maximize convention of
        :func:`~thumbopt.solvers.base.lp_certificate` (>= 0, ``G'y + zu - zl = c``), or None to
        have thumbopt reconstruct them from x.
    status : (N,) status words; seconds : (N,) wall time per sample (a scalar is broadcast).
    fallbacks : samples re-solved by a fallback solver; warnings : messages for the user.
    certificate : ``(primal, dual, gap)``, each (N,), already computed with ``lp_certificate``
        on exactly the arrays received and this x, y (saves recomputing it), or None.
    """

    x: np.ndarray
    y: np.ndarray | None
    status: np.ndarray
    seconds: np.ndarray
    fallbacks: int = 0
    warnings: tuple[str, ...] = ()
    certificate: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def __post_init__(self) -> None:
        _normalize(self, "x")


@dataclass(frozen=True)
class QPAnswer:
    """A backend's answer to a :class:`StandardQP` batch: x (N, n), y (N, m) >= 0 for the G rows,
    nu (N, p) for the A rows (either None: reconstructed from x), and the rest as
    :class:`LPAnswer` (``certificate`` computed with ``qp_certificate`` on the arrays received)."""

    x: np.ndarray
    y: np.ndarray | None
    nu: np.ndarray | None
    status: np.ndarray
    seconds: np.ndarray
    fallbacks: int = 0
    warnings: tuple[str, ...] = ()
    certificate: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def __post_init__(self) -> None:
        _normalize(self, "x")


@dataclass(frozen=True)
class DPPBatch:
    """N samples of a DPP CVXPY problem (the reference path): the problem is compiled once;
    ``assign(i)`` puts sample i into its ``cp.Parameter`` values (no rebuilding).

    problem : the CVXPY problem; activation : its activation variable (n_muscles,).
    kind : the problem's kind (``"LP"``, ``"QP"``, ``"conic"``).
    """

    problem: cvxpy.Problem
    activation: cvxpy.Variable
    assign: Callable[[int], None]
    N: int
    kind: str


@dataclass(frozen=True)
class ActivationAnswer:
    """A DPP backend's answer: activations (N, n_muscles) (NaN rows where none), status (N,),
    seconds (N,), warnings. thumbopt completes the rest of the point and the multipliers."""

    activations: np.ndarray
    status: np.ndarray
    seconds: np.ndarray
    warnings: tuple[str, ...] = ()
    fallbacks: int = 0

    def __post_init__(self) -> None:
        _normalize(self, "activations")


@runtime_checkable
class Backend(Protocol):
    """What every backend has. Constructors store options and do nothing else."""

    name: str

    def unsupported_reason(self, problem: ProblemInfo) -> str | None:
        """None if this backend can take ``problem``, else the reason in words."""


@runtime_checkable
class LPSolver(Backend, Protocol):
    def solve_lp(self, lp: StandardLP) -> LPAnswer:
        """Solve every problem of ``lp``; never raise for a single problem."""


@runtime_checkable
class QPSolver(Backend, Protocol):
    def solve_qp(self, qp: StandardQP) -> QPAnswer:
        """Solve every problem of ``qp`` (P = 0 for an LP); never raise for a single problem."""


@runtime_checkable
class DPPSolver(Backend, Protocol):
    def solve_dpp(self, batch: DPPBatch) -> ActivationAnswer:
        """Solve the CVXPY problem for each of the batch's samples; never raise for one sample."""


def lp_qp_only(backend: str, problem: ProblemInfo) -> str | None:
    """The refusal of a direct LP/QP backend named ``backend``: None for an LP or a QP, the reason
    for a conic spec (only the CVXPY backends take a cone)."""
    if problem.kind == "conic":
        return f"the direct {backend} backend takes LPs and QPs; {problem.name!r}: {problem.reason}"
    return None


def form_for(backend: object, kind: str) -> str | None:
    """The form (``"lp"``, ``"qp"``, ``"dpp"``) in which ``backend`` takes a problem of ``kind``,
    or None when it has no entry point for it (see the module docstring for the order)."""
    order = {"LP": ("lp", "qp", "dpp"), "QP": ("qp", "dpp"), "conic": ("dpp",)}.get(kind, ())
    for form in order:
        if callable(getattr(backend, f"solve_{form}", None)):
            return form
    return None
