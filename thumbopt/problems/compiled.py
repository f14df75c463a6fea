"""A spec compiled once for a model shape: the DPP CVXPY problem, its class and its lowerings.

:func:`compile_problem` is cached on ``(spec, shape)``: the CVXPY problem is built once with
``cp.Parameter`` values for C, the direction vectors, the muscle data and the targets; a batch is
handed to the CVXPY backend as a :class:`~thumbopt.solvers.contract.DPPBatch` whose ``assign(i)``
sets the parameters of sample i (:meth:`CompiledProblem.set_parameters`). For LP and QP specs the
numpy lowering :meth:`CompiledProblem.lowered` gives the standard arrays the direct backends take
(:meth:`standard_lp`, :meth:`standard_qp`). Answers are certified and assembled by
:mod:`thumbopt.problems.assemble`, called from :func:`thumbopt.problems.solve`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from thumbopt.errors import SolverError, SpecError
from thumbopt.problems.cvx import CvxBuild, build_cvxpy
from thumbopt.problems.data import TaskData
from thumbopt.problems.lowering import Lowered, NotLowerable, lower
from thumbopt.problems.shape import ProblemShape
from thumbopt.problems.spec import ProblemSpec
from thumbopt.solvers.base import StandardLP
from thumbopt.solvers.contract import DPPBatch, ProblemInfo
from thumbopt.solvers.qp import StandardQP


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
    cvx : the CVXPY problem and its parameters (mutable CVXPY objects: one thread at a time).
    """

    spec: ProblemSpec
    shape: ProblemShape
    kind: str
    reason: str | None
    n: int
    m: int
    p: int
    cvx: CvxBuild = field(compare=False, repr=False)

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
        return ProblemInfo(self.spec.name, self.kind, self.reason, self.cvx.problem)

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
        prm = self.cvx.parameters
        if "C" in prm:
            prm["C"].value = data.C[i]
        for name in ("direction", "perp1", "perp2", "max_force_N"):
            if name in prm:
                prm[name].value = getattr(data, name)[i]
        if "stress_per_activation" in prm:
            prm["stress_per_activation"].value = data.max_force_N[i] / data.pcsa_cm2[i]
        for name, par in self.cvx.target_parameters.items():
            par.value = float(data.targets[name][i])

    def dpp_batch(self, data: TaskData) -> DPPBatch:
        """The batch for a CVXPY (DPP) backend: the compiled problem and how to load sample i."""
        self.check_data(data)
        return DPPBatch(self.cvx.problem, self.cvx.activation, lambda i: self.set_parameters(data, i), data.N,
                        self.kind)

    # -- lowerings (numpy, vectorized over the batch) -------------------------------------------
    def lowered(self, data: TaskData) -> Lowered:
        """The lowered batch (raises SolverError for a conic spec)."""
        if self.kind == "conic":
            raise SolverError(f"{self.spec.name!r} has no LP/QP lowering: {self.reason}")
        self.check_data(data)
        return lower(self.spec, self.shape, data)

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


@functools.lru_cache(maxsize=64)
def _compile(spec: ProblemSpec, shape: ProblemShape) -> CompiledProblem:
    cvx = build_cvxpy(spec, shape)
    probe = _probe_data(shape, spec)
    try:
        lw = lower(spec, shape, probe)
        kind = "QP" if lw.P is not None else "LP"
        reason = None if kind == "LP" else f"the objective `{spec.objective}` is quadratic"
        n, m, p = lw.n, lw.G.shape[1], lw.A.shape[1]
    except NotLowerable as exc:
        kind, reason, n, m, p = "conic", str(exc), 0, 0, 0
    problem = CompiledProblem(spec=spec, shape=shape, kind=kind, reason=reason, n=n, m=m, p=p, cvx=cvx)
    problem.set_parameters(probe, 0)  # every parameter has a value from here on
    return problem


def compile_problem(spec: ProblemSpec, output_names, muscle_names) -> CompiledProblem:
    """Compile ``spec`` for a model with these output rows and muscles (cached on (spec, shape)).

    Raises :class:`~thumbopt.errors.SpecError` (naming file and key) for unknown components, shape
    mismatches, and expressions that are not DCP or not DPP.
    """
    try:
        return _compile(spec, ProblemShape(tuple(output_names), tuple(muscle_names)))
    except RecursionError:
        raise SpecError(f"{spec.name!r}: the expressions nest too deeply to be compiled", file=spec.file,
                        accepted="expressions of moderate depth (see docs/problems.md)") from None
