"""A spec compiled once for a model shape: the DPP CVXPY problem, its class and its lowerings.

:func:`compile_problem` is cached on ``(spec, shape)``: the CVXPY problem is built once with
``cp.Parameter`` values for C, the direction vectors, the muscle data and the targets; a batch is
handed to the CVXPY backend as a :class:`~thumbopt.solvers.contract.DPPBatch` whose ``assign(i)``
sets the parameters of sample i (:meth:`CompiledProblem.set_parameters`). For LP and QP specs the
numpy lowering :meth:`CompiledProblem.lowered` gives the standard arrays the direct backends take
(:meth:`standard_lp`, :meth:`standard_qp`). Answers are certified and assembled by
:mod:`thumbopt.problems.assemble`, called from :func:`thumbopt.problems.solve`.

The CVXPY problem is built when it is first needed (a CVXPY backend, :attr:`CompiledProblem.cvx`)
if thumbopt's own analysis (:func:`builds_without_error`: lengths, components, finite constants,
DCP and DPP by :class:`~thumbopt.problems.curvature.Analyzer`) shows that it will build; otherwise
it is built at once, so a spec CVXPY refuses is refused by ``compile_problem`` with CVXPY's
diagnosis, as before. A study solved by a direct backend therefore never imports CVXPY.
"""

from __future__ import annotations

import functools
import threading
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from thumbopt.errors import SolverError, SpecError
from thumbopt.problems.curvature import Analyzer
from thumbopt.problems.data import TaskData
from thumbopt.problems.expr import depends_on_activation
from thumbopt.problems.lowering import Lowered, LoweringPlan, NotLowerable, plan_lowering
from thumbopt.problems.shape import ProblemShape, check_lengths
from thumbopt.problems.spec import ProblemSpec
from thumbopt.solvers.base import StandardLP
from thumbopt.solvers.contract import DPPBatch, ProblemInfo
from thumbopt.solvers.qp import StandardQP

if TYPE_CHECKING:  # pragma: no cover
    from thumbopt.problems.cvx import CvxBuild


class _LazyCvx:
    """The CVXPY side of a compiled problem, built on first use (once, under a lock)."""

    def __init__(self, spec: ProblemSpec, shape: ProblemShape) -> None:
        self.spec, self.shape = spec, shape
        self._build: CvxBuild | None = None
        self._lock = threading.Lock()

    @property
    def built(self) -> bool:
        return self._build is not None

    def get(self) -> CvxBuild:
        with self._lock:
            if self._build is None:
                from thumbopt.problems.cvx import build_cvxpy

                build = build_cvxpy(self.spec, self.shape)
                _assign(build, _probe_data(self.shape, self.spec), 0)  # every parameter has a value from here on
                self._build = build
        return self._build


@dataclass(frozen=True)
class CompiledProblem:
    """A spec compiled for one model shape.

    Attributes
    ----------
    spec, shape : what was compiled.
    kind : ``"LP"``, ``"QP"`` (quadratic objective, linear constraints) or ``"conic"`` (needs a
        second-order cone: only the CVXPY backends solve it).
    reason : why the spec is not an LP (None for an LP).
    n, m, p : sizes of the lowered problem (variables, inequality rows, equality rows); for
        ``standard_lp`` the rows are ``m + 2p`` (each equality as two inequalities). 0 for conic.
    cvx : the CVXPY problem and its parameters (mutable CVXPY objects: one thread at a time),
        built when first asked for.
    """

    spec: ProblemSpec
    shape: ProblemShape
    kind: str
    reason: str | None
    n: int
    m: int
    p: int
    _cvx: _LazyCvx = field(compare=False, repr=False)
    #: lowering plans (:class:`~thumbopt.problems.lowering.LoweringPlan`), built once: the first on
    #: the probe data; another only for a batch whose data-valued weights fail every plan's guards
    _plans: list[LoweringPlan] = field(default_factory=list, compare=False, repr=False)
    _plans_lock: threading.Lock = field(default_factory=threading.Lock, compare=False, repr=False)

    @property
    def cvx(self) -> CvxBuild:
        return self._cvx.get()

    # -- classification -----------------------------------------------------------------------
    @property
    def is_lp(self) -> bool:
        return self.kind == "LP"

    @property
    def is_qp(self) -> bool:
        """True for a QP with linear constraints; an LP is not counted as a QP here."""
        return self.kind == "QP"

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def info(self) -> ProblemInfo:
        """What a backend sees of the problem when asked whether it can take it."""
        return ProblemInfo(self.spec.name, self.kind, self.reason, lambda: self.cvx.problem)

    @property
    def muscle_names(self) -> tuple[str, ...]:
        return self.shape.muscle_names

    @property
    def torque_names(self) -> tuple[str, ...]:
        return self.shape.output_names[3:]

    # -- data ---------------------------------------------------------------------------------
    def check_data(self, data: TaskData) -> None:
        """SolverError unless ``data`` matches the shape and every target has a value."""
        if data.output_names != self.shape.output_names or data.muscle_names != self.shape.muscle_names:
            raise SolverError(
                f"data (outputs {data.output_names}, muscles {data.muscle_names}) does not match the compiled "
                f"problem (outputs {self.shape.output_names}, muscles {self.shape.muscle_names})"
            )
        missing = [t for t in self.spec.target_names if t not in data.targets]
        if missing:
            raise SolverError(
                f"targets {missing} of {self.spec.name!r} have no values: solve through thumbopt.problems.solve "
                "(which resolves them) or set them with TaskData.with_targets"
            )

    def set_parameters(self, data: TaskData, i: int) -> None:
        """Assign sample ``i`` of ``data`` to the CVXPY parameters (no rebuilding)."""
        _assign(self.cvx, data, i)

    def dpp_batch(self, data: TaskData) -> DPPBatch:
        """The batch for a CVXPY (DPP) backend: the compiled problem and how to load sample i."""
        self.check_data(data)
        return DPPBatch(
            self.cvx.problem, self.cvx.activation, lambda i: self.set_parameters(data, i), data.N, self.kind
        )

    # -- lowerings (numpy, vectorized over the batch) -------------------------------------------
    def lowered(self, data: TaskData) -> Lowered:
        """The lowered batch (raises SolverError for a conic spec)."""
        if self.kind == "conic":
            raise SolverError(f"{self.spec.name!r} has no LP/QP lowering: {self.reason}")
        self.check_data(data)
        for plan in list(self._plans):
            out = plan.lower(data)
            if out is not None:
                return out
        plan = plan_lowering(self.spec, self.shape, data)
        with self._plans_lock:
            self._plans.append(plan)
        out = plan.lower(data)
        assert out is not None  # the plan's guards were taken on this data
        return out

    def standard_lp(self, data: TaskData) -> StandardLP:
        """The batch as :class:`StandardLP` (maximize c.x s.t. G x <= h, lb <= x <= ub).

        Variables: the activations, then epigraph variables (if any). Rows: the spec's inequality
        rows in file order, then each equality row as ``a.x <= b`` followed, after all of them, by
        ``-a.x <= -b``. Raises SolverError (with the reason) when the spec is not an LP.
        """
        if not self.is_lp:
            raise SolverError(f"{self.spec.name!r} is not an LP: {self.reason}")
        return self.lowered(data).standard_lp()

    def standard_qp(self, data: TaskData) -> StandardQP:
        """The batch as :class:`StandardQP` (minimize 1/2 x'Px + q.x s.t. G x <= h, A x == b, bounds).

        An LP spec gives P = 0 (and q = -c of :meth:`standard_lp` when it maximizes).
        """
        return self.lowered(data).standard_qp()


def _probe_data(shape: ProblemShape, spec: ProblemSpec) -> TaskData:
    rng = np.random.default_rng(0)
    n = shape.n_muscles
    return TaskData.build(
        rng.normal(size=(1, shape.n_out, n)),
        output_names=shape.output_names,
        muscle_names=shape.muscle_names,
        max_force_N=np.ones(n),
        pcsa_cm2=np.ones(n),
        direction="palmar",
        targets={t: 1.0 for t in spec.target_names},
    )


def _assign(cvx: CvxBuild, data: TaskData, i: int) -> None:
    """Sample ``i`` of ``data`` into the parameters of ``cvx``."""
    prm = cvx.parameters
    if "C" in prm:
        prm["C"].value = data.C[i]
    for name in ("direction", "perp1", "perp2", "max_force_N"):
        if name in prm:
            prm[name].value = getattr(data, name)[i]
    if "stress_per_activation" in prm:
        prm["stress_per_activation"].value = data.max_force_N[i] / data.pcsa_cm2[i]
    for name, par in cvx.target_parameters.items():
        par.value = float(data.targets[name][i])


def builds_without_error(spec: ProblemSpec, shape: ProblemShape) -> bool:
    """True when thumbopt's own checks show that the CVXPY problem of ``spec`` builds without a
    SpecError: every length matches and the objective is a scalar, every constant is finite,
    every subexpression is DCP and DPP (:class:`~thumbopt.problems.curvature.Analyzer` in both
    modes), the objective has the curvature its sense needs, and every constraint involves the
    activations and has the curvature its comparison needs. False means only that CVXPY must
    decide (it then builds at once, and says what is wrong)."""
    params = dict(spec.parameters)

    def err(message, **_kw):
        return SpecError(message)

    dcp, dpp = Analyzer(params), Analyzer(params, dpp=True)
    try:
        if check_lengths(spec.objective, shape, params, err) is not None:
            return False
        for _key, node in spec.constraints:
            check_lengths(node, shape, params, err)
        trees = [spec.objective] + [node for _key, node in spec.constraints]
        for tree in trees:
            for n in tree.walk():
                if n.kind == "compare":
                    continue
                if dcp.numeric(n):
                    with np.errstate(all="ignore"):
                        if not np.all(np.isfinite(dcp.value(n))):
                            return False
                for mode in (dcp, dpp):
                    d = mode(n)
                    if not (d.convex or d.concave):
                        return False
    except (SpecError, KeyError, ValueError, TypeError, IndexError, ZeroDivisionError, OverflowError):
        return False
    for mode in (dcp, dpp):
        d = mode(spec.objective)
        if not (d.concave if spec.sense == "maximize" else d.convex):
            return False
        for _key, node in spec.constraints:
            if node.kind != "compare" or not depends_on_activation(node):
                return False
            lhs, rhs = mode(node.args[0]), mode(node.args[1])
            if node.value == "==":
                ok = lhs.affine and rhs.affine
            else:
                small, big = (lhs, rhs) if node.value == "<=" else (rhs, lhs)
                ok = small.convex and big.concave
            if not ok:
                return False
    return True


@functools.lru_cache(maxsize=64)
def _compile(spec: ProblemSpec, shape: ProblemShape) -> CompiledProblem:
    lazy = _LazyCvx(spec, shape)
    if not builds_without_error(spec, shape):
        lazy.get()  # CVXPY decides now (and raises its SpecError for a spec it refuses)
    probe = _probe_data(shape, spec)
    plans = []
    try:
        plan = plan_lowering(spec, shape, probe)
        lw = plan.lower(probe)
        assert lw is not None  # the plan's guards were taken on the probe
        plans.append(plan)
        kind = "QP" if lw.P is not None else "LP"
        reason = None if kind == "LP" else f"the objective `{spec.objective}` is quadratic"
        n, m, p = lw.n, lw.G.shape[1], lw.A.shape[1]
    except NotLowerable as exc:
        kind, reason, n, m, p = "conic", str(exc), 0, 0, 0
    return CompiledProblem(spec=spec, shape=shape, kind=kind, reason=reason, n=n, m=m, p=p, _cvx=lazy, _plans=plans)


def compile_problem(spec: ProblemSpec, output_names, muscle_names) -> CompiledProblem:
    """Compile ``spec`` for a model with these output rows and muscles (cached on (spec, shape)).

    Raises :class:`~thumbopt.errors.SpecError` (naming file and key) for unknown components, shape
    mismatches, and expressions that are not DCP or not DPP.
    """
    try:
        return _compile(spec, ProblemShape(tuple(output_names), tuple(muscle_names)))
    except RecursionError:
        raise SpecError(
            f"{spec.name!r}: the expressions nest too deeply to be compiled",
            file=spec.file,
            accepted="expressions of moderate depth (see docs/problems.md)",
        ) from None
