"""The shipped thumb tasks built in Python: equal to the specs in ``problems/*.toml``.

Each function returns a :class:`Task` (a spec and, optionally, the direction it is meant for).
``MaxForce(direction="palmar", off_axis=0.17, torque_limit=0.05).spec`` equals
``load_spec("problems/max_force.toml")``: both go through :func:`spec_from_mapping` with the
same content (checked in ``tests/test_problem_tasks.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from thumbopt.problems.compiled import CompiledProblem, compile_problem
from thumbopt.problems.data import TaskData
from thumbopt.problems.spec import FixedTarget, FractionOfMax, ProblemSpec, Target, spec_from_mapping

OFF_AXIS = 0.17  # Valero-Cuevas et al. (2003): perpendicular components <= 17 % (about 10 degrees)
TORQUE_LIMIT_NM = 0.05  # Valero-Cuevas et al. (2003) simulation 1: |tip torque| <= 0.05 N m

_OFF_AXIS_ROWS = {
    "off_axis_1": "abs(dot(force, perp1)) <= off_axis * dot(force, direction)",
    "off_axis_2": "abs(dot(force, perp2)) <= off_axis * dot(force, direction)",
}
_TARGET_ROWS = {
    "along": "dot(force, direction) == target_N",
    "off_axis_1": "abs(dot(force, perp1)) <= off_axis * target_N",
    "off_axis_2": "abs(dot(force, perp2)) <= off_axis * target_N",
    "tip_torques": "abs(torque) <= torque_limit_Nm",  # every output tip torque (tz on the 4-DOF thumb)
}


@dataclass(frozen=True)
class Task:
    """A spec and the direction it is meant for (None: the direction comes with the data)."""

    spec: ProblemSpec
    direction: str | tuple[float, float, float] | None = None

    def compile(self, output_names, muscle_names) -> CompiledProblem:
        return compile_problem(self.spec, output_names, muscle_names)

    def data(
        self,
        C: np.ndarray,
        *,
        output_names,
        muscle_names,
        max_force_N: np.ndarray,
        pcsa_cm2: np.ndarray,
        direction=None,
    ) -> TaskData:
        """TaskData for this task's direction (or ``direction`` if given)."""
        d = direction if direction is not None else self.direction
        if d is None:
            raise ValueError(f"task {self.spec.name!r} has no direction: pass direction=")
        return TaskData.build(
            C,
            output_names=output_names,
            muscle_names=muscle_names,
            max_force_N=max_force_N,
            pcsa_cm2=pcsa_cm2,
            direction=d,
        )


def max_force_spec(off_axis: float = OFF_AXIS, torque_limit: float | None = TORQUE_LIMIT_NM) -> ProblemSpec:
    """The seed LP; ``torque_limit=None`` drops the axial torque limit (max_force_free_torque)."""
    if torque_limit is None:
        return spec_from_mapping(
            {
                "name": "max_force_free_torque",
                "sense": "maximize",
                "objective": "dot(force, direction)",
                "parameters": {"off_axis": off_axis},
                "constraints": dict(_OFF_AXIS_ROWS),
            }
        )
    return spec_from_mapping(
        {
            "name": "max_force",
            "sense": "maximize",
            "objective": "dot(force, direction)",
            "parameters": {"off_axis": off_axis, "torque_limit_Nm": torque_limit},
            "constraints": {**_OFF_AXIS_ROWS, "axial_torque": "abs(torque.z) <= torque_limit_Nm"},
        }
    )


def max_force_tip_torques_spec(off_axis: float = OFF_AXIS, torque_limit: float = TORQUE_LIMIT_NM) -> ProblemSpec:
    """The seed LP with every output tip torque limited (``problems/max_force_tip_torques.toml``):
    on the 4-DOF thumb the same problem as :func:`max_force_spec`; the target tasks' reference."""
    return spec_from_mapping(
        {
            "name": "max_force_tip_torques",
            "description": "Maximal tip force along a direction; every output tip torque |torque_i| <= 0.05 N m",
            "sense": "maximize",
            "objective": "dot(force, direction)",
            "parameters": {"off_axis": off_axis, "torque_limit_Nm": torque_limit},
            "constraints": {**_OFF_AXIS_ROWS, "tip_torques": "abs(torque) <= torque_limit_Nm"},
        }
    )


def MaxForce(direction=None, off_axis: float = OFF_AXIS, torque_limit: float = TORQUE_LIMIT_NM) -> Task:
    """Maximal tip force along ``direction``: the seed LP (``problems/max_force.toml``)."""
    return Task(max_force_spec(off_axis, torque_limit), direction)


def MaxForceFreeTorque(direction=None, off_axis: float = OFF_AXIS) -> Task:
    """The seed LP without the torque limit (``problems/max_force_free_torque.toml``)."""
    return Task(max_force_spec(off_axis, None), direction)


def _target_task(
    name: str, sense: str, objective: str, direction, target_fraction, target_N, off_axis, torque_limit
) -> Task:
    target: Target
    if target_N is not None:
        target = FixedTarget(float(target_N))
    else:
        target = FractionOfMax(float(target_fraction), max_force_tip_torques_spec(off_axis, torque_limit))
    spec = spec_from_mapping(
        {
            "name": name,
            "sense": sense,
            "objective": objective,
            "parameters": {"off_axis": off_axis, "torque_limit_Nm": torque_limit},
            "targets": {"target_N": target},
            "constraints": dict(_TARGET_ROWS),
        }
    )
    return Task(spec, direction)


def MinStressSquared(
    direction=None,
    target_fraction: float = 0.5,
    target_N: float | None = None,
    off_axis: float = OFF_AXIS,
    torque_limit: float = TORQUE_LIMIT_NM,
) -> Task:
    """QP: least sum of squared muscle stress producing the target force along ``direction``
    (``target_N`` newtons, or ``target_fraction`` of that direction's maximum with every tip
    torque limited), within the off-axis cone and the torque limit on every output tip torque
    (``problems/min_stress_squared.toml``)."""
    return _target_task(
        "min_stress_squared",
        "minimize",
        "sum_squares(stress)",
        direction,
        target_fraction,
        target_N,
        off_axis,
        torque_limit,
    )


def MinActivationSquared(
    direction=None,
    target_fraction: float = 0.5,
    target_N: float | None = None,
    off_axis: float = OFF_AXIS,
    torque_limit: float = TORQUE_LIMIT_NM,
) -> Task:
    """QP: least sum of squared activations for the target (``problems/min_activation_squared.toml``)."""
    return _target_task(
        "min_activation_squared",
        "minimize",
        "sum_squares(activation)",
        direction,
        target_fraction,
        target_N,
        off_axis,
        torque_limit,
    )


def MinMaxActivation(
    direction=None,
    target_fraction: float = 0.5,
    target_N: float | None = None,
    off_axis: float = OFF_AXIS,
    torque_limit: float = TORQUE_LIMIT_NM,
) -> Task:
    """LP by epigraph: least largest activation for the target (``problems/min_max_activation.toml``)."""
    return _target_task(
        "min_max_activation",
        "minimize",
        "max(activation)",
        direction,
        target_fraction,
        target_N,
        off_axis,
        torque_limit,
    )
