"""Study reports: HTML and Markdown from a stored results directory (never a rerun).

>>> from thumbopt.report import write_report
>>> write_report("results/quick")                 # -> results/quick/report/report.html
PosixPath('results/quick/report/report.html')

``write_report`` writes, in ``out_dir`` (default ``results_dir/report``):

- ``report.html``: one self-contained page (inline CSS, figures as data URIs, no script, no
  network);
- ``report.md``: the same content, figures referenced as ``figures/<name>.png``;
- ``figures/<name>.png`` (and ``figures/<name>.svg`` with ``svg=True``).

The report reads ``samples.parquet``, ``summary.csv``, ``table3.csv``, ``manifest.json`` (and
``tasks/*.json`` when present) and recomputes its summaries with
:func:`thumbopt.study.analysis.summarize`. It imports the study's analysis and the model core,
never the solver or problem layers. See docs/report.md.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path

from thumbopt.errors import ResultsError
from thumbopt.files import atomic_write_bytes
from thumbopt.report.content import build_report
from thumbopt.report.document import Report, render_html, render_markdown
from thumbopt.report.parallel import DEFAULT_TIMEOUT_S
from thumbopt.report.pathfit_hook import PathfitFigures, pathfit_figures
from thumbopt.report.results import StoredResults, load_results

__all__ = [
    "Report",
    "ReportWarning",
    "StoredResults",
    "PathfitFigures",
    "build_report",
    "load_results",
    "pathfit_figures",
    "render_html",
    "render_markdown",
    "write_report",
    "write_files",
]

#: Lists the figure files a report wrote, so that rewriting it removes figures it no longer has.
FIGURE_LIST = ".thumbopt-report-figures"


class ReportWarning(UserWarning):
    """A part of a report (a section or a figure) could not be made; the report says which."""


def write_files(report: Report, out_dir: str | Path) -> Path:
    """Write ``report`` as report.html, report.md and figures/ into ``out_dir``; the HTML's path."""
    out = Path(out_dir)
    try:
        fig_dir = out / "figures"
        fig_dir.mkdir(parents=True, exist_ok=True)
        listing = fig_dir / FIGURE_LIST
        old = set(listing.read_text(encoding="utf-8").split()) if listing.exists() else set()
        new = set()
        for f in report.figures.values():
            for ext, data in (("png", f.png), ("svg", f.svg)):
                if data is not None:  # (an SVG only when asked for; one a previous report wrote is removed)
                    atomic_write_bytes(fig_dir / f"{f.name}.{ext}", data)
                    new.add(f"{f.name}.{ext}")
        for stale in sorted(old - new):
            (fig_dir / stale).unlink(missing_ok=True)
        atomic_write_bytes(listing, ("\n".join(sorted(new)) + "\n").encode())
        atomic_write_bytes(out / "report.md", render_markdown(report, "figures", link_base=out).encode("utf-8"))
        html_path = out / "report.html"
        atomic_write_bytes(html_path, render_html(report).encode("utf-8"))
    except OSError as exc:
        raise ResultsError(
            f"cannot write the report ({exc.strerror or exc})", file=str(exc.filename or out), key="-o"
        ) from None
    return html_path


def write_report(
    results_dir: str | Path,
    out_dir: str | Path | None = None,
    *,
    cells: Sequence[int] | str | None = None,
    compare: Sequence[str | Path] = (),
    strict: bool = False,
    workers: int | None = None,
    svg: bool = False,
    timeout_s: float = DEFAULT_TIMEOUT_S,
) -> Path:
    """Write the report of the stored study in ``results_dir``; return the path of report.html.

    ``out_dir``: default ``results_dir/report``. ``cells``: the cells (seed Table 3 numbers) that
    get their own Fig. 3 analog and activation heatmap (default: simulation 1 when present, else
    the lowest; ``"all"`` for every cell). ``compare``: results directories of the same spec run
    with another solver (solver comparison on the same samples). ``strict``: raise on the first
    section or figure that fails instead of reporting it in the page (and as a
    :class:`ReportWarning`). ``workers``: processes that render the figures (default: the cores this
    process may use; 1: all in this process). ``svg``: write ``figures/<name>.svg`` beside each PNG
    (and link it). ``timeout_s``: seconds a figure's process may take before the figure is reported
    as failed.

    Raises :class:`~thumbopt.errors.ResultsError` for a missing or malformed results file (named
    in the message), an unknown cell, a comparison of different specs, or an unwritable
    ``out_dir``. It never reruns a study.
    """
    report = build_report(
        results_dir, cells=cells, compare=compare, strict=strict, workers=workers, svg=svg, timeout_s=timeout_s
    )
    path = write_files(report, Path(results_dir) / "report" if out_dir is None else out_dir)
    for p in report.problems:
        warnings.warn(f"report {path}: {p}", ReportWarning, stacklevel=2)
    return path
