"""``thumbopt bench report``: ``thumbopt report DIR`` in a fresh process, everything in one process
against the figures in forked children, and each figure's own time.

Each run is a child interpreter that runs the CLI command (``thumbopt report DIR -o TMP``), so its
wall time includes what a user waits for: the interpreter's start, the imports, reading the
samples, the sections, the figures and writing the files. The two ways alternate (``--repeat``
times each; the best and the median are reported): ``workers=1`` (every figure in the report's
process) and the default (one forked child per figure, at most one per core, the longest first).
A run's CPU time is the user plus system time of the child and everything it waited for (its
forked children). Phases, measured in the child: ``import`` (the interpreter's start up to the
command), ``load`` (samples.parquet and the summaries), ``build`` (the sections and the wait for
the figures), ``write`` (report.html, report.md, figures/), ``exit`` (from there to the end of the
process, the interpreter's teardown after :func:`thumbopt.cli.prepare_exit`, as the ``thumbopt``
program ends). Per figure (from the one-process run,
where each is built and rendered in turn): its seconds; the path-fit figures are one job (the
provider draws both), and so are the convergence grids (drawn on one figure).

Without ``--results`` a ``studies/quick.toml`` study is run into a temporary directory first (a few
seconds); the target is stated for the full ``studies/wohlman2013.toml`` results (400,000 rows):
``thumbopt study run studies/wohlman2013.toml -o DIR --no-report`` then ``thumbopt bench report
--results DIR``.
"""

from __future__ import annotations

import json
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from thumbopt.bench.fresh import quiet_cli, run_fresh
from thumbopt.commands._args import integer
from thumbopt.machine import machine_info

#: The report's speed target: ``thumbopt report DIR`` on the wohlman2013 results in under 4 s wall
#: (best run with the figures in parallel) on the 2-core development machine.
TARGET_S = 4.0
#: Phases of the report's process.
PHASES = ("import", "load", "build", "write", "exit")


def register(sub) -> None:
    p = sub.add_parser("report", help="thumbopt report in a fresh process: one process vs figures in parallel")
    p.add_argument(
        "--results",
        default=None,
        metavar="DIR",
        help="a results directory (default: a studies/quick.toml study run into a temporary directory first)",
    )
    p.add_argument(
        "--repeat",
        type=integer(1, 20),
        default=2,
        help="runs of each way, alternated (default 2)",
    )
    p.add_argument("--svg", action="store_true", help="the report with --svg (SVG files too)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


# ---------------------------------------------------------------------------------------------- child
def _timed(fn: Callable[..., Any], record: Callable[[tuple, float], None]) -> Callable[..., Any]:
    """``fn`` that gives its arguments and its seconds to ``record`` after each call."""

    def timed(*a: Any, **k: Any) -> Any:
        t = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            record(a, time.perf_counter() - t)

    return timed


def _child(argv: list[str]) -> int:
    """In the child interpreter: ``thumbopt report DIR -o OUT`` with ``workers`` and the phase and
    per-figure times written to ``RESULT``."""
    results, out, workers, svg, result = argv
    import thumbopt.report as report_pkg
    from thumbopt import cli
    from thumbopt.report import content

    marks: dict[str, float] = {"load": 0.0}
    figures: dict[str, float] = {}
    real_build = content.build_report

    def build_report(*a, **k):
        marks["build_start"] = time.time()
        try:
            return real_build(*a, **{**k, "workers": int(workers)})
        finally:
            marks["build_end"] = time.time()

    def job(name: str) -> Callable[[tuple, float], None]:
        return lambda a, seconds: figures.__setitem__(name, seconds)

    report_pkg.build_report = build_report
    content.load_results = _timed(content.load_results, lambda a, s: marks.__setitem__("load", marks["load"] + s))
    # with one worker each figure is made in the call that starts it
    content._Builder.figure = _timed(content._Builder.figure, lambda a, s: figures.__setitem__(a[1], s))  # type: ignore[method-assign]
    content._pathfit_rendered = _timed(content._pathfit_rendered, job("pathfit (both figures, one job)"))
    content.figs.render_convergence_figures = _timed(
        content.figs.render_convergence_figures, job("convergence_* (every posture, one job)")
    )
    code = quiet_cli(["report", results, "-o", out] + (["--svg"] if svg == "1" else []))
    marks["end"] = time.time()
    Path(result).write_text(
        json.dumps(
            {
                "code": code,
                **marks,
                "figures": figures if int(workers) == 1 else {},
                "peak_rss_kb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
            }
        )
    )
    cli.prepare_exit()  # as the thumbopt program does
    return 0


def _run_child(results: str, out: Path, workers: int, svg: bool) -> dict:
    """One ``thumbopt report`` in a fresh interpreter: wall and CPU time, phases, figures, memory."""
    run = run_fresh(
        "thumbopt.bench.report",
        [results, str(out), str(workers), "1" if svg else "0"],
        out.parent / f"{out.name}.json",
        "the report",
    )
    r, load = run.result, run.result["load"]
    return {
        "workers": workers,
        "wall_seconds": run.wall_seconds,
        "cpu_seconds": run.cpu_seconds,
        "peak_memory_mb": r["peak_rss_kb"] / 1024.0,
        "phases_seconds": {
            "import": r["build_start"] - run.started,
            "load": load,
            "build": r["build_end"] - r["build_start"] - load,
            "write": r["end"] - r["build_end"],
            "exit": run.ended - r["end"],
        },
        "figures_seconds": r["figures"],
        "files_mb": sum(p.stat().st_size for p in out.rglob("*") if p.is_file()) / 1e6,
    }


# ---------------------------------------------------------------------------------------------- report
def _summary(runs: list[dict]) -> dict:
    walls = [r["wall_seconds"] for r in runs]
    best = min(runs, key=lambda r: r["wall_seconds"])
    return {
        "runs": runs,
        "best_wall_seconds": best["wall_seconds"],
        "median_wall_seconds": statistics.median(walls),
        "best_cpu_seconds": best["cpu_seconds"],
        "median_cpu_seconds": statistics.median(r["cpu_seconds"] for r in runs),
        "best": best,
    }


def verdicts(out: dict) -> list[tuple[str, bool]]:
    """(what, met) for each target of the benchmark."""
    par = out["parallel"]
    return [
        (
            f"thumbopt report on these results ({out['rows']:,} rows) under {TARGET_S:.0f} s wall (best run, figures "
            f"in parallel): {par['best_wall_seconds']:.2f} s (the target is for the wohlman2013 results, 400,000 rows)",
            par["best_wall_seconds"] < TARGET_S,
        ),
    ]


def format_report(out: dict) -> str:
    lines = [
        f"report of {out['results']} ({out['rows']:,} rows{', with SVG' if out['svg'] else ''}), a fresh process "
        f"each run, {out['repeat']} run(s) of each way alternated",
    ]
    for key, what in (("one_process", "1 process "), ("parallel", f"{out['workers']} children")):
        s = out[key]
        b = s["best"]
        ph = b["phases_seconds"]
        lines.append(
            f"  {what}  wall best {s['best_wall_seconds']:6.2f} s, median {s['median_wall_seconds']:6.2f} s   CPU "
            f"best-run {s['best_cpu_seconds']:6.2f} s, median {s['median_cpu_seconds']:6.2f} s   peak memory "
            f"{b['peak_memory_mb']:5.0f} MiB (the report's process)   files {b['files_mb']:.1f} MB"
        )
        lines.append("      phases of the best run: " + ", ".join(f"{k} {ph[k]:.2f} s" for k in PHASES))
    lines.append(
        f"  ratio one process / parallel (best wall): {out['one_process']['best_wall_seconds'] / out['parallel']['best_wall_seconds']:.2f}"
    )
    figs = out["one_process"]["best"]["figures_seconds"]
    if figs:
        lines.append("  per figure, built and rendered in the one-process run (s), longest first:")
        for name, sec in sorted(figs.items(), key=lambda kv: -kv[1]):
            lines.append(f"      {sec:5.2f}  {name}")
        lines.append(f"      {sum(figs.values()):5.2f}  all figures")
    for what, met in verdicts(out):
        lines.append(f"  target: {what}: {'met' if met else 'NOT met'}")
    m = out["machine"]
    lines.append(
        f"  machine: {m['cpu']}, {m['cores']} cores, load average {m['loadavg_1_5_15']} (1/5/15 min); "
        "times are wall time of a shared machine unless marked CPU"
    )
    return "\n".join(lines)


def _quick_study(tmp: Path) -> Path:
    from thumbopt.specs import resolve_spec

    out = tmp / "quick"
    subprocess.run(
        [sys.executable, "-m", "thumbopt", "study", "run", str(resolve_spec("quick", "study", key="--results")), "-o"]
        + [str(out), "--no-report", "--quiet"],
        check=True,
        capture_output=True,
        text=True,
    )
    return out


def run(args) -> int:
    from thumbopt.errors import ResultsError
    from thumbopt.report.parallel import default_workers
    from thumbopt.report.results import read_manifest

    with tempfile.TemporaryDirectory(prefix="thumbopt-bench-report-") as tmp_name:
        tmp = Path(tmp_name)
        results = Path(args.results) if args.results else _quick_study(tmp)
        read_manifest(results)  # a ResultsError naming the file before any run
        try:
            import pyarrow.parquet as pq

            rows = pq.ParquetFile(results / "samples.parquet").metadata.num_rows
        except OSError as exc:
            raise ResultsError(
                f"cannot read the Parquet table ({exc})", file=str(results / "samples.parquet")
            ) from None
        workers = default_workers()
        one, par = [], []
        for i in range(args.repeat):
            one.append(_run_child(str(results), tmp / f"one{i}", 1, args.svg))
            par.append(_run_child(str(results), tmp / f"par{i}", workers, args.svg))
    out = {
        "results": str(results) if args.results else "a studies/quick.toml study (temporary)",
        "rows": rows,
        "svg": bool(args.svg),
        "repeat": args.repeat,
        "workers": workers,
        "one_process": _summary(one),
        "parallel": _summary(par),
        "target_seconds": TARGET_S,
        "machine": machine_info(),
    }
    out["meets_target"] = all(met for _, met in verdicts(out))
    print(json.dumps(out, indent=2) if args.json else format_report(out))
    return 0


if __name__ == "__main__":
    sys.exit(_child(sys.argv[1:]))
