"""Problem layer: declarative thumb tasks compiled once to CVXPY (DPP), lowered to standard forms.

- :func:`load_spec` / :func:`spec_from_mapping`: a task spec from TOML or from Python
  (:class:`ProblemSpec`); the expression language is in :mod:`thumbopt.problems.expr`.
- :class:`TaskData`: the batch a problem is solved on (C, names, muscle data, direction).
- :func:`compile_problem` -> :class:`CompiledProblem`: compiled once per (spec, shape), with
  ``standard_lp`` / ``standard_qp`` lowerings and the DPP CVXPY problem.
- :func:`solve`: the one solve path (targets, lowering to the backend's form, the backend's call,
  thumbopt's certificate, the SolutionBatch), for one sample and for a study alike.
- :data:`FUNCTIONS`: the function table of the task language (:mod:`thumbopt.problems.functions`),
  read by every interpreter.
- :mod:`thumbopt.problems.tasks`: the shipped tasks built in Python (:func:`MaxForce`, ...).

This layer knows nothing of sampling (no study-layer imports). See ``docs/problems.md``.
"""

from thumbopt.problems.compiled import CompiledProblem, compile_problem
from thumbopt.problems.data import DIRECTION_NAMES, TaskData, direction_vectors
from thumbopt.problems.expr import QUANTITIES, Node, parse_expression
from thumbopt.problems.functions import FUNCTIONS, Function
from thumbopt.problems.shape import ProblemShape
from thumbopt.problems.solve import DEFAULT_SOLVER, reference_solver, resolve_targets, solve, unsupported_reason
from thumbopt.problems.spec import (
    FixedTarget,
    FractionOfMax,
    ProblemSpec,
    load_spec,
    load_spec_cached,
    spec_from_mapping,
)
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
    "Function",
    "QUANTITIES",
    "Node",
    "parse_expression",
    "ProblemShape",
    "DEFAULT_SOLVER",
    "reference_solver",
    "resolve_targets",
    "solve",
    "unsupported_reason",
    "FixedTarget",
    "FractionOfMax",
    "ProblemSpec",
    "load_spec",
    "load_spec_cached",
    "spec_from_mapping",
    "MaxForce",
    "MaxForceFreeTorque",
    "MinActivationSquared",
    "MinMaxActivation",
    "MinStressSquared",
    "Task",
    "max_force_spec",
]
