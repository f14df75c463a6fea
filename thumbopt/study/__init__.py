"""Study layer: Monte Carlo sampling, the factorial design, executors, the results store.

>>> from thumbopt.study import load_study, run_study
>>> spec = load_study("studies/quick.toml")
>>> summary = run_study(spec, "results/quick")       # samples.parquet, summary.csv, table3.csv, manifest.json

See docs/study.md.
"""

from thumbopt.study.analysis import Summary, summarize
from thumbopt.study.run import run_study
from thumbopt.study.spec import Cell, StudySpec, load_study

__all__ = ["Cell", "StudySpec", "Summary", "load_study", "run_study", "summarize"]
