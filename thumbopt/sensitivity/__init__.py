"""Global sensitivity of thumb-tip force: Sobol' indices (Saltelli design) and Morris screening
over every sampled parameter of a study cell, with SALib.

>>> from thumbopt.sensitivity import load_sensitivity, run_sensitivity
>>> spec = load_sensitivity("studies/sobol.toml")
>>> result = run_sensitivity(spec, "results/sobol")    # samples.parquet, sobol.csv, convergence.csv, manifest.json

Modules: :mod:`.spec` (the spec), :mod:`.space` (parameters, groups, the unit-cube mapping),
:mod:`.design` (SALib designs in blocks), :mod:`.evaluate` (the thumb and analytic evaluators),
:mod:`.analysis` (indices, dropping, checks), :mod:`.run` (tasks, store, outputs). See
docs/sensitivity.md.
"""

from thumbopt.sensitivity.evaluate import Evaluation, Evaluator, Ishigami, ThumbEvaluator, ishigami_indices
from thumbopt.sensitivity.run import Plan, SensitivityResult, run_design, run_sensitivity
from thumbopt.sensitivity.space import Parameter, ParameterSpace, standard_quantile, thumb_space
from thumbopt.sensitivity.spec import DesignSettings, SensitivitySpec, load_sensitivity

__all__ = [
    "DesignSettings",
    "Evaluation",
    "Evaluator",
    "Ishigami",
    "Parameter",
    "ParameterSpace",
    "Plan",
    "SensitivityResult",
    "SensitivitySpec",
    "ThumbEvaluator",
    "ishigami_indices",
    "load_sensitivity",
    "run_design",
    "run_sensitivity",
    "standard_quantile",
    "thumb_space",
]
