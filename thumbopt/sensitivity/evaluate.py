"""What a design is evaluated on: the :class:`Evaluator` contract, the thumb, and analytic checks.

An evaluator has *contexts* (a design is drawn per context: the postures) and *outputs* (one
index set per output: the directions). :meth:`Evaluator.evaluate` takes the unit values of some
design rows and returns an :class:`Evaluation`: per output the value, whether it is certified
(only certified rows enter the indices), and the columns stored for each row.

- :class:`ThumbEvaluator`: the study's mapping (:func:`thumbopt.study.sampling.samples_from_variates`)
  from the standard variates to C, then the maximal-force LP per direction through
  :func:`thumbopt.problems.solve`, certified by thumbopt's own certificate as in studies.
- :class:`Ishigami`: the Ishigami function (three uniform inputs on [-pi, pi]), whose indices are
  known in closed form; it runs through the same design, store and analysis (tests).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from thumbopt.sensitivity.space import Parameter, ParameterSpace, thumb_space
from thumbopt.sensitivity.spec import SensitivitySpec


@dataclass(frozen=True)
class Evaluation:
    """Outputs of n design rows.

    values, certified, status : {output: (n,)} (value NaN where not certified-able);
    columns : {name: (n,)} stored beside them (parameters in physical units, residuals...);
    seconds : {phase: s}; notes : for the manifest; warnings : solver messages.
    """

    values: dict[str, np.ndarray]
    certified: dict[str, np.ndarray]
    status: dict[str, np.ndarray]
    columns: dict[str, np.ndarray] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)
    notes: dict = field(default_factory=dict)
    warnings: tuple[str, ...] = ()


@runtime_checkable
class Evaluator(Protocol):
    """What the design, store and analysis need of a model (see the module docstring)."""

    @property
    def name(self) -> str: ...

    @property
    def stream(self) -> int:
        """First element of the design seeds' spawn key."""
        ...

    @property
    def contexts(self) -> tuple[str, ...]: ...

    @property
    def outputs(self) -> tuple[str, ...]: ...

    @property
    def value_label(self) -> str:
        """Column name stem of the outputs' values: ``f"{value_label}_{output}"``."""
        ...

    def space(self, context: str) -> ParameterSpace: ...

    def evaluate(self, context: str, unit: np.ndarray) -> Evaluation: ...

    def describe(self) -> dict: ...


# ------------------------------------------------------------------------------------------ thumb
@dataclass(frozen=True)
class ThumbEvaluator:
    """A study cell, solved per direction (see the module docstring)."""

    spec: SensitivitySpec

    @property
    def name(self) -> str:
        return f"thumb {self.spec.cell.key}"

    @property
    def stream(self) -> int:
        return self.spec.cell.simulation

    @property
    def contexts(self) -> tuple[str, ...]:
        return self.spec.postures

    @property
    def outputs(self) -> tuple[str, ...]:
        return self.spec.directions

    @property
    def value_label(self) -> str:
        return "force_N"

    def distributions(self, posture: str):
        from thumbopt.study.execute import cached_model
        from thumbopt.study.sampling import task_distributions

        s = self.spec
        return task_distributions(
            s.study, s.cell, posture, cached_model(s.study.model), hood_half_width=s.hood_half_width
        )

    def space(self, context: str) -> ParameterSpace:
        return thumb_space(self.distributions(context), self.spec.design.grouping)

    def describe(self) -> dict:
        s = self.spec
        return {
            "kind": "thumb",
            "cell": s.cell.key,
            "simulation": s.cell.simulation,
            "model": s.study.model,
            "problem": s.study.problem,
            "solver": s.study.solver,
            "muscles": list(s.study.muscles),
            "distribution": s.study.distribution,
            "truncation": s.study.truncation,
            "vary": list(s.study.vary),
            "extensor_hood_half_width": s.hood_half_width,
        }

    def manifest_extra(self) -> dict:
        """The model and data-source records of a study manifest, for this cell's run."""
        from thumbopt.model import load_spec
        from thumbopt.study.run import _data_sources

        model = self.spec.study.model
        mspec = load_spec(None if model == "default" else model)
        paths = {m.name: ("path" if m.has_path else f"table:{m.moment_arm_table}") for m in mspec.muscles}
        return {
            "model": {
                "name": mspec.name,
                "source": mspec.source,
                "moment_arms_of_muscles": paths,
                "notes": list(mspec.notes),
            },
            "data_sources": _data_sources(self.spec.study) | {"sensitivity": _sha(self.spec.path)},
        }

    def evaluate(self, context: str, unit: np.ndarray) -> Evaluation:
        from thumbopt.problems import solve
        from thumbopt.study.execute import CERTIFY_EPS, cached_model, cached_problem, directions_batch
        from thumbopt.study.sampling import BaseVariates, samples_from_variates

        t0 = time.perf_counter()
        model = cached_model(self.spec.study.model)
        dists = self.distributions(context)
        space = thumb_space(dists, self.spec.design.grouping)
        n = unit.shape[0]
        variates = space.to_variates(unit, BaseVariates.nominal(dists, n))
        s = samples_from_variates(dists, variates, model)
        t1 = time.perf_counter()
        ok = ~s.singular
        problem = cached_problem(self.spec.study.problem, s.output_names, s.muscle_names)
        data = directions_batch(s, tuple(self.outputs))
        sol = solve(problem, data, solver=self.spec.study.solver)
        cert = sol.is_optimal(CERTIFY_EPS)
        values, certified, status, cols = {}, {}, {}, _parameter_columns(s, dists, variates)
        for i, d in enumerate(self.outputs):
            sl = slice(i * n, (i + 1) * n)
            certified[d] = cert[sl] & ok
            values[d] = np.where(ok, sol.objective[sl], np.nan)
            status[d] = np.where(ok, np.asarray(sol.status[sl]).astype(str), "singular")
            for name in ("primal_residual", "dual_residual", "gap"):
                cols[f"{d}_{name}"] = np.where(ok, getattr(sol, name)[sl], np.nan)
        t2 = time.perf_counter()
        return Evaluation(
            values,
            certified,
            status,
            cols,
            seconds={"sampling_and_C": t1 - t0, "solving": t2 - t1, "total": t2 - t0, "lps": n * len(self.outputs)},
            notes=dict(s.notes) | {"fallbacks": int(sol.fallbacks)},
            warnings=tuple(sol.warnings),
        )


def _sha(path: str) -> dict:
    import hashlib
    from pathlib import Path

    p = Path(path)
    return {"path": str(p), "sha256": hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "absent"}


def _parameter_columns(s, dists, v) -> dict[str, np.ndarray]:
    """The sampled parameters in physical units (what entered C), one column each."""
    cols: dict[str, np.ndarray] = {}
    for j, dof in enumerate(s.anatomical_dofs):
        cols[f"angle_{dof}_deg"] = s.angles_anatomical_deg[:, j]
    for j, c in enumerate(s.coordinate_names):
        for k, m in enumerate(s.muscle_names):
            cols[f"moment_arm_{c}_{m}_mm"] = s.moment_arms_m[:, j, k] * 1e3
    for k, m in enumerate(s.muscle_names):
        cols[f"max_force_{m}_N"] = s.max_force_N[:, k]
    if v.extensor_hood is not None and dists.hood_nominal is not None:
        for k, m in enumerate(s.muscle_names):
            if dists.hood_nominal[k] > 0:
                cols[f"hood_fraction_{m}"] = dists.hood_nominal[k] * (1 + dists.hood_half_width * v.extensor_hood[:, k])
    if s.bone_lengths_m is not None:
        for i, b in enumerate(("metacarpal", "proximal_phalanx", "distal_phalanx")):
            cols[f"bone_{b}_m"] = s.bone_lengths_m[:, i]
    if s.jacobian_condition is not None:
        cols["jacobian_condition"] = s.jacobian_condition
    return cols


# --------------------------------------------------------------------------------------- analytic
ISHIGAMI_A, ISHIGAMI_B = 7.0, 0.1


def ishigami_indices(a: float = ISHIGAMI_A, b: float = ISHIGAMI_B) -> dict[str, tuple[float, float]]:
    """{x_i: (S1, ST)} of f = sin x1 + a sin^2 x2 + b x3^4 sin x1, x_i ~ U(-pi, pi) (closed form)."""
    pi = math.pi
    v1 = 0.5 * (1 + b * pi**4 / 5) ** 2
    v2 = a**2 / 8
    v13 = b**2 * pi**8 * (1 / 18 - 1 / 50)
    var = v1 + v2 + v13
    return {"x1": (v1 / var, (v1 + v13) / var), "x2": (v2 / var, v2 / var), "x3": (0.0, v13 / var)}


@dataclass(frozen=True)
class Ishigami:
    """The Ishigami function as an evaluator: inputs "mean 0 +- 1 SD = pi", uniform, one group
    each (or ``grouping = "kind"``: x1 and x3 in one group); one context, one output ``f``."""

    grouping: str = "parameter"
    a: float = ISHIGAMI_A
    b: float = ISHIGAMI_B

    name = "ishigami"
    stream = 0
    contexts = ("ishigami",)
    outputs = ("f",)
    value_label = "value"

    def space(self, context: str) -> ParameterSpace:
        kinds = {"x1": "x13", "x2": "x2", "x3": "x13"}
        return ParameterSpace(
            tuple(Parameter(x, kinds[x], x, "x", (i,), "uniform") for i, x in enumerate(("x1", "x2", "x3"))),
            self.grouping,
        )

    def describe(self) -> dict:
        return {"kind": "ishigami", "a": self.a, "b": self.b, "grouping": self.grouping}

    def evaluate(self, context: str, unit: np.ndarray) -> Evaluation:
        x = math.pi * self.space(context).standard(unit)  # mean 0, "SD" pi: uniform on [-pi, pi]
        f = np.sin(x[:, 0]) + self.a * np.sin(x[:, 1]) ** 2 + self.b * x[:, 2] ** 4 * np.sin(x[:, 0])
        n = f.size
        return Evaluation(
            {"f": f},
            {"f": np.isfinite(f)},
            {"f": np.full(n, "optimal")},
            {f"x{i + 1}": x[:, i] for i in range(3)},
            seconds={"total": 0.0, "lps": n},
        )
