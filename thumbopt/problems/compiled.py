"""A spec compiled once for a model shape: the DPP CVXPY problem, its lowerings and certificates.

:func:`compile_problem` is cached on ``(spec, shape)``: the CVXPY problem is built once with
``cp.Parameter`` values for C, the direction vectors, the muscle data and the targets; a batch is
solved by assigning parameters (:meth:`CompiledProblem.set_parameters`). For LP and QP specs the
numpy lowerings :meth:`CompiledProblem.standard_lp` / :meth:`CompiledProblem.standard_qp` feed
the direct backends, and the ``solution_from_*`` methods turn any backend's answer into a
:class:`~thumbopt.solvers.base.SolutionBatch` whose certificate thumbopt recomputes itself.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from thumbopt.errors import SolverError
from thumbopt.problems.cvx import CvxBuild, build_cvxpy
from thumbopt.problems.data import TaskData
from thumbopt.problems.evaluate import constraint_violations, evaluate
from thumbopt.problems.lowering import Lowered, NotLowerable, lower
from thumbopt.problems.shape import ProblemShape
from thumbopt.problems.spec import ProblemSpec
from thumbopt.solvers.base import SolutionBatch, StandardLP, lp_certificate
from thumbopt.solvers.qp import StandardQP, qp_certificate, reconstruct_multipliers

#: Statuses whose primal point is reported (and certified); others get NaN rows.
_HAS_POINT = ("optimal", "inaccurate", "iteration_limit")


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
        lw = self.lowered(data)
        G = np.concatenate([lw.G, lw.A, -lw.A], axis=1)
        h = np.concatenate([lw.h, lw.b, -lw.b], axis=1)
        return StandardLP(c=-lw.q, G=G, h=h, lb=lw.lb, ub=lw.ub)

    def standard_qp(self, data: TaskData) -> StandardQP:
        """The batch as :class:`StandardQP` (minimize 1/2 x'Px + q.x s.t. G x <= h, A x == b, bounds).

        An LP spec gives P = 0 (and q = -c of :meth:`standard_lp` when it maximizes).
        """
        lw = self.lowered(data)
        P = lw.P if lw.P is not None else np.zeros((data.N, lw.n, lw.n))
        return StandardQP(P=P, q=lw.q, G=lw.G, h=lw.h, A=lw.A, b=lw.b, lb=lw.lb, ub=lw.ub)

    # -- results ------------------------------------------------------------------------------
    def _batch(self, data, activations, objective, primal, dual, gap, *, solver, status, seconds, warnings, fallbacks):
        status = np.asarray(status, dtype=object).astype(str)
        has = np.isin(status, _HAS_POINT) & np.isfinite(activations).all(axis=1)
        a = np.where(has[:, None], activations, np.nan)
        wrench = np.einsum("nkm,nm->nk", data.C, a)
        objective = np.where(has, objective, np.nan)
        for arr in (primal, dual, gap):
            arr[~has] = np.inf
        seconds = np.broadcast_to(np.asarray(seconds, dtype=float), (data.N,)).copy()
        return SolutionBatch(
            solver=solver,
            status=status,
            objective=objective,
            activations=a,
            force_N=wrench[:, :3],
            torque_Nm=wrench[:, 3:],
            primal_residual=primal,
            dual_residual=dual,
            gap=gap,
            seconds=seconds,
            muscle_names=self.muscle_names,
            torque_names=self.torque_names,
            fallbacks=int(fallbacks),
            warnings=tuple(warnings),
        )

    def solution_from_lp(
        self,
        data: TaskData,
        x: np.ndarray,
        y: np.ndarray | None,
        *,
        solver: str,
        status,
        seconds,
        warnings=(),
        fallbacks: int = 0,
        lp: StandardLP | None = None,
        certificate: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> SolutionBatch:
        """SolutionBatch from standard-form LP answers.

        Parameters
        ----------
        x : (N, n) primal points of :meth:`standard_lp` (NaN rows where there is none).
        y : (N, m + 2p) row multipliers (>= 0, maximize convention of
            :func:`~thumbopt.solvers.base.lp_certificate`), or None to reconstruct them from x.
        status : (N,) status words (:data:`thumbopt.solvers.base.STATUSES`).
        seconds : (N,) per-sample wall time, or a scalar for every sample.
        lp : the StandardLP already built for ``data`` (saves lowering it again).
        certificate : ``(primal, dual, gap)`` already computed with :func:`lp_certificate` on
            this ``lp`` and these ``x``, ``y`` (a backend that certifies its own answers passes
            them to save recomputing them); None: computed here.

        The certificate is :func:`lp_certificate` on the original data; the objective is
        recomputed from x in the spec's sense.
        """
        lp = self.standard_lp(data) if lp is None else lp
        x = np.asarray(x, dtype=float)
        if certificate is not None:
            primal, dual, gap = (np.array(c, dtype=float, copy=True) for c in certificate)
        else:
            if y is None:
                qp = StandardQP(np.zeros((lp.N, lp.n, lp.n)), -lp.c, lp.G, lp.h, np.zeros((lp.N, 0, lp.n)),
                                np.zeros((lp.N, 0)), lp.lb, lp.ub)
                y, _ = reconstruct_multipliers(qp, x)
            primal, dual, gap = lp_certificate(lp, x, y)
        lw_sign = -1.0 if self.spec.sense == "maximize" else 1.0
        with np.errstate(invalid="ignore"):
            objective = -lw_sign * np.einsum("nv,nv->n", lp.c, x)
        return self._batch(data, x[:, : self.shape.n_muscles], objective, primal, dual, gap, solver=solver,
                           status=status, seconds=seconds, warnings=warnings, fallbacks=fallbacks)

    def solution_from_qp(
        self,
        data: TaskData,
        x: np.ndarray,
        y: np.ndarray | None,
        nu: np.ndarray | None,
        *,
        solver: str,
        status,
        seconds,
        warnings=(),
        fallbacks: int = 0,
        qp: StandardQP | None = None,
    ) -> SolutionBatch:
        """SolutionBatch from standard-form QP answers (x (N, n); y (N, m) >= 0; nu (N, p)).

        ``y``/``nu`` None: reconstructed from x (:func:`reconstruct_multipliers`). The certificate
        is :func:`qp_certificate`; for an LP spec this equals the LP certificate.
        """
        qp = self.standard_qp(data) if qp is None else qp
        x = np.asarray(x, dtype=float)
        if y is None or nu is None:
            y, nu = reconstruct_multipliers(qp, x)
        primal, dual, gap = qp_certificate(qp, x, y, nu)
        lw = self.lowered(data)
        with np.errstate(invalid="ignore"):
            objective = lw.objective_value(x)
        return self._batch(data, x[:, : self.shape.n_muscles], objective, primal, dual, gap, solver=solver,
                           status=status, seconds=seconds, warnings=warnings, fallbacks=fallbacks)

    def solution_from_activations(
        self,
        data: TaskData,
        activations: np.ndarray,
        *,
        solver: str,
        status,
        seconds,
        warnings=(),
        fallbacks: int = 0,
    ) -> SolutionBatch:
        """SolutionBatch from activations alone (N, n_muscles), e.g. from the CVXPY backend.

        LP/QP specs: the epigraph variables are completed from the activations and the
        multipliers reconstructed, then certified as above. Conic specs: the primal residual is
        the spec's constraints evaluated in numpy; dual residual and gap are NaN (not certified,
        so ``is_optimal`` is False).
        """
        a = np.asarray(activations, dtype=float)
        status = np.asarray(status, dtype=object).astype(str)
        if self.kind == "conic":
            primal = constraint_violations(self.spec, self.shape, data, np.nan_to_num(a, nan=np.inf))
            primal[~np.isfinite(a).all(axis=1)] = np.inf
            with np.errstate(invalid="ignore"):
                objective = evaluate(self.spec.objective, self.spec, self.shape, data, a)[:, 0]
            nan = np.full(data.N, np.nan)
            return self._batch(data, a, objective, primal, nan, nan.copy(), solver=solver, status=status,
                               seconds=seconds, warnings=warnings, fallbacks=fallbacks)
        lw = self.lowered(data)
        has = np.isin(status, _HAS_POINT) & np.isfinite(a).all(axis=1)
        x = np.full((data.N, lw.n), np.nan)
        if has.any():
            x[has] = lw.complete_x(a[has]) if lw.n > self.shape.n_muscles else a[has]
        if self.is_lp:
            return self.solution_from_lp(data, x, None, solver=solver, status=status, seconds=seconds,
                                         warnings=warnings, fallbacks=fallbacks)
        return self.solution_from_qp(data, x, None, None, solver=solver, status=status, seconds=seconds,
                                     warnings=warnings, fallbacks=fallbacks)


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
    return _compile(spec, ProblemShape(tuple(output_names), tuple(muscle_names)))
