"""Study layer: Monte Carlo sampling, the factorial design, executors, the results store.

>>> from thumbopt.study import load_study, run_study
>>> spec = load_study("studies/quick.toml")
>>> summary = run_study(spec, "results/quick")       # samples.parquet, summary.csv, table3.csv, manifest.json

See docs/study.md.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from thumbopt._lazy import lazy_names

if TYPE_CHECKING:
    from thumbopt.study.analysis import Summary, summarize
    from thumbopt.study.run import run_study
    from thumbopt.study.spec import Cell, StudySpec, load_study

__all__ = ["Cell", "StudySpec", "Summary", "load_study", "run_study", "summarize"]

#: The package's names, each imported from its module when first used (PEP 562): a reader of
#: stored results (the report) imports ``thumbopt.study.analysis`` without the runner, its
#: executors and the compiled kernels they load.
_LAZY = {
    "Summary": "thumbopt.study.analysis",
    "summarize": "thumbopt.study.analysis",
    "run_study": "thumbopt.study.run",
    "Cell": "thumbopt.study.spec",
    "StudySpec": "thumbopt.study.spec",
    "load_study": "thumbopt.study.spec",
}


__getattr__, __dir__ = lazy_names(__name__, _LAZY, __all__)
