"""Problem layer: declarative thumb tasks compiled once to CVXPY (DPP), lowered to standard forms.

- :func:`load_spec` / :func:`spec_from_mapping`: a task spec from TOML or from Python
  (:class:`ProblemSpec`); the expression language is in :mod:`thumbopt.problems.expr`.
- :class:`TaskData`: the batch a problem is solved on (C, names, muscle data, direction).
- :func:`compile_problem` -> :class:`CompiledProblem`: compiled once per (spec, shape), with
  ``standard_lp`` / ``standard_qp`` lowerings and ``solution_from_*`` certificates.
- :func:`solve`: solve a batch with a named backend (targets resolved first).
- :mod:`thumbopt.problems.tasks`: the shipped tasks built in Python (:func:`MaxForce`, ...).

This layer knows nothing of sampling (no study-layer imports). See ``docs/problems.md``.
"""

from thumbopt.problems.compiled import CompiledProblem, compile_problem
from thumbopt.problems.data import DIRECTION_NAMES, TaskData, direction_vectors
from thumbopt.problems.expr import FUNCTIONS, QUANTITIES, Node, parse_expression
from thumbopt.problems.shape import ProblemShape
from thumbopt.problems.solve import DEFAULT_SOLVER, resolve_targets, solve
from thumbopt.problems.spec import FixedTarget, FractionOfMax, ProblemSpec, load_spec, spec_from_mapping
from thumbopt.problems.tasks import (
    MaxForce,
    MaxForceFreeTorque,
    MinActivationSquared,
    MinMaxActivation,
    MinStressSquared,
    Task,
    max_force_spec,
)

__all__ = [
    "CompiledProblem",
    "compile_problem",
    "DIRECTION_NAMES",
    "TaskData",
    "direction_vectors",
    "FUNCTIONS",
    "QUANTITIES",
    "Node",
    "parse_expression",
    "ProblemShape",
    "DEFAULT_SOLVER",
    "resolve_targets",
    "solve",
    "FixedTarget",
    "FractionOfMax",
    "ProblemSpec",
    "load_spec",
    "spec_from_mapping",
    "MaxForce",
    "MaxForceFreeTorque",
    "MinActivationSquared",
    "MinMaxActivation",
    "MinStressSquared",
    "Task",
    "max_force_spec",
]
