"""``thumbopt report DIR [-o OUT] [--cell N ... | --cell all] [--compare DIR2 ...]``.

Writes OUT/report.html (self-contained), OUT/report.md and OUT/figures/*.png (*.svg with ``--svg``) from the
stored study results in DIR (default OUT = DIR/report); never reruns the study. See
docs/report.md. A part of the report that cannot be made is named in the page and on stderr
(exit status 1); ``thumbopt --debug report ...`` stops at it with the traceback instead.
"""

from __future__ import annotations

import sys
from pathlib import Path

from thumbopt.commands._args import cell, integer
from thumbopt.errors import InputError, ResultsError


def register(sub) -> None:
    p = sub.add_parser("report", help="write the HTML/Markdown report of a stored study results directory")
    p.add_argument("results", metavar="DIR", help="a results directory written by thumbopt study run")
    p.add_argument("-o", "--output", default=None, metavar="OUT", help="report directory (default DIR/report)")
    p.add_argument(
        "--cell",
        action="append",
        default=None,
        metavar="N",
        type=cell,
        help="a cell (the seed's Table 3 number) that gets its own Fig. 3 analog and activation heatmap; "
        "repeat for several, or 'all' (default: simulation 1 when present)",
    )
    p.add_argument(
        "--compare",
        action="append",
        default=[],
        metavar="DIR2",
        help="results of the same spec with another --solver: compare forces sample by sample",
    )
    p.add_argument("--svg", action="store_true", help="also write figures/<name>.svg beside each PNG (and link it)")
    p.add_argument(
        "--timeout",
        type=integer(1, 86400, why="a day"),
        default=None,
        metavar="S",
        help="seconds a figure may take in its process before it is reported as failed (default 120)",
    )
    p.set_defaults(func=cmd_report)


def _cells(values: list[str] | None):
    if not values:
        return None
    if "all" in values:
        return "all"
    out = []
    for v in values:
        try:
            out.append(int(v))
        except ValueError:
            raise InputError(f"not a cell number: {v!r}", key="--cell", accepted="1-8, all") from None
    return out


def check_paths(results: str, compare: list[str], output: str | None) -> Path:
    """The report directory, after checking every path of the command before any work: ``DIR``
    and each ``--compare`` are readable directories; ``OUT`` (default ``DIR/report``) is a
    directory that can be created or written (its missing parents are created), and, when it
    exists and is not empty, holds a report thumbopt wrote (its figure list): a report never
    replaces files it did not make. ResultsError naming the path and option otherwise."""
    from thumbopt.files import input_dir, output_dir
    from thumbopt.report import FIGURE_LIST

    input_dir(results, what="results directory", key="DIR", error=ResultsError)
    for c in compare:
        input_dir(c, what="results directory to compare", key="--compare", error=ResultsError)
    out = Path(results) / "report" if output is None else Path(output)
    key = "-o" if output is not None else "DIR"
    output_dir(out, what="report directory", key=key, error=ResultsError, parents=True)
    try:
        foreign = out.is_dir() and any(out.iterdir()) and not (out / "figures" / FIGURE_LIST).is_file()
    except OSError as exc:
        raise ResultsError(f"cannot read the report directory: {exc.strerror}", file=str(out), key=key) from None
    if foreign:
        raise ResultsError(
            "the report directory is not empty and holds no thumbopt report (no figures/"
            f"{FIGURE_LIST}); writing report.html, report.md and figures/ there could replace your "
            "files",
            file=str(out),
            key=key,
            accepted="a new or empty directory, or one thumbopt report wrote",
        )
    return out


def cmd_report(args) -> int:
    from thumbopt.report import build_report, write_files
    from thumbopt.report.parallel import DEFAULT_TIMEOUT_S

    cells = _cells(args.cell)
    out = check_paths(args.results, args.compare, args.output)
    report = build_report(
        args.results,
        cells=cells,
        compare=args.compare,
        strict=bool(getattr(args, "debug", False)),
        svg=args.svg,
        timeout_s=DEFAULT_TIMEOUT_S if args.timeout is None else float(args.timeout),
    )
    path = write_files(report, out)
    print(f"report: {path} (and report.md, figures/ beside it)")
    if report.problems:
        for p in report.problems:
            print(f"thumbopt: report problem: {p}", file=sys.stderr)
        print(
            f"thumbopt: the report was written, but {len(report.problems)} part(s) could not be made (named in "
            "the page); `thumbopt --debug report ...` shows the traceback",
            file=sys.stderr,
        )
        return 1
    return 0
