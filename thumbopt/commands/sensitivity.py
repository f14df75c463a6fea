"""``thumbopt sensitivity run SPEC.toml -o DIR [--seed S] [--samples N] [--method sobol|morris]
[--grouping parameter|muscle|kind] [--workers N] [--resume] [--no-report] [--quiet]`` and
``thumbopt sensitivity report DIR``.

Writes DIR/samples.parquet, sobol.csv (or morris.csv), convergence.csv, manifest.json
(docs/sensitivity.md), prints the top groups per posture and direction and the consistency
checks, and writes the report (DIR/report/report.html).
"""

from __future__ import annotations

import sys

from thumbopt.commands._args import MAX_WORKERS, integer, seed
from thumbopt.commands._table import format_table
from thumbopt.errors import ThumboptError

#: Most Sobol base samples (or Morris trajectories): the analysis holds every design row of a
#: posture at once (N (D + 2) rows of about 130 columns: about 0.5 GB at this limit).
MAX_BASE_SAMPLES = 16384


def register(sub) -> None:
    parser = sub.add_parser("sensitivity", help="global sensitivity (Sobol' indices, Morris screening)")
    ssub = parser.add_subparsers(dest="sensitivity_command", metavar="SUBCOMMAND")
    ssub.required = True
    p = ssub.add_parser("run", help="run (or --resume) a sensitivity spec into a results directory")
    p.add_argument("spec", metavar="SPEC.toml")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="results directory (new, or --resume)")
    p.add_argument("--seed", type=seed, default=None, help="root seed of the design, 0..2**32-1 (overrides the spec)")
    p.add_argument(
        "--samples",
        type=integer(4, MAX_BASE_SAMPLES, why="memory: every design row is held at once"),
        default=None,
        help=f"Sobol base samples N (a power of 2, 16..{MAX_BASE_SAMPLES}) or Morris "
        f"trajectories (4..{MAX_BASE_SAMPLES}) (overrides the spec)",
    )
    p.add_argument("--method", choices=("sobol", "morris"), default=None, help="overrides the spec")
    p.add_argument("--grouping", choices=("parameter", "muscle", "kind"), default=None, help="overrides the spec")
    p.add_argument(
        "--workers",
        type=integer(1, MAX_WORKERS),
        default=1,
        help=f"worker processes, 1..{MAX_WORKERS} (default 1: in this process)",
    )
    p.add_argument("--resume", action="store_true", help="continue an interrupted run in DIR")
    p.add_argument("--no-report", action="store_true", help="do not write the HTML/Markdown report")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_run)
    r = ssub.add_parser("report", help="write the report of a stored sensitivity run")
    r.add_argument("results", metavar="DIR")
    r.add_argument("-o", "--output", default=None, metavar="OUT", help="report directory (default DIR/report)")
    r.set_defaults(func=cmd_report)


def print_result(result) -> None:
    s = result.plan.settings
    key = "ST" if s.method == "sobol" else "mu_star"
    rows = []
    for r in result.final:
        top = sorted(r.rows, key=lambda x: -x[key])[:3]
        cells = [f"{x['parameter']} {x[key]:.2f}" for x in top]
        checks = ("yes" if r.checks.get("ST_ge_S1_ok") and r.checks.get("sum_S1_ok") else "NO") if r.checks else "-"
        sum_s1 = f"{r.checks['sum_S1']:.2f} ± {r.checks['sum_S1_conf']:.2f}" if r.checks else "-"
        rows.append([r.context, r.output, f"{r.n_kept}/{r.n_blocks}", *cells, sum_s1, checks])
    label = "ST" if s.method == "sobol" else "mu* (N)"
    print(
        f"top groups by {label} ({s.method}, {s.base_count} {'base samples' if s.method == 'sobol' else 'trajectories'}, "
        f"grouping {s.grouping})"
    )
    print(format_table(["posture", "direction", "blocks kept", "1st", "2nd", "3rd", "sum S1", "consistent"], rows))


def cmd_run(args) -> int:
    from thumbopt.files import output_dir
    from thumbopt.sensitivity import load_sensitivity, run_sensitivity
    from thumbopt.specs import resolve_spec

    spec = load_sensitivity(resolve_spec(args.spec, "sensitivity", key="SPEC")).with_overrides(
        seed=args.seed, samples=args.samples, method=args.method, grouping=args.grouping
    )
    output_dir(args.output, what="results directory", key="-o", parents=True)
    bar = _bar(spec, args.quiet)
    try:
        result = run_sensitivity(
            spec,
            args.output,
            resume=args.resume,
            workers=args.workers,
            on_progress=None if bar is None else lambda r: bar.update(r.table.num_rows),
        )
    except KeyboardInterrupt:
        print(
            f"thumbopt: interrupted; finished chunks are kept in {args.output}: continue with --resume", file=sys.stderr
        )
        return 130
    finally:
        if bar is not None:
            bar.close()
    print_result(result)
    m = spec.design.method
    print(f"\nresults: {args.output}/samples.parquet, {m}.csv, convergence.csv, manifest.json")
    if not args.no_report:
        from thumbopt.report.sensitivity import write_sensitivity_report

        try:
            path = write_sensitivity_report(args.output)
        except ThumboptError as exc:
            print(
                f"thumbopt: the results are kept in {args.output}, but the report failed: {exc}; "
                f"retry with `thumbopt sensitivity report {args.output}`",
                file=sys.stderr,
            )
            return 1
        print(f"report: {path}")
    return 0


def _bar(spec, quiet: bool):
    if quiet or not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    from thumbopt.sensitivity.evaluate import ThumbEvaluator

    ev = ThumbEvaluator(spec)
    extra = 2 if spec.design.method == "sobol" else 1
    total = sum(spec.design.base_count * (len(ev.space(p).group_names) + extra) for p in spec.postures)
    return tqdm(total=total, unit="row", unit_scale=True, desc="sensitivity", file=sys.stderr)


def cmd_report(args) -> int:
    from thumbopt.report.sensitivity import write_sensitivity_report

    print(f"report: {write_sensitivity_report(args.results, args.output)}")
    return 0
