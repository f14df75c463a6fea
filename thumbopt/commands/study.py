"""``thumbopt study run SPEC -o DIR [--samples N] [--solver NAME] [--resume]
[--workers N | --executor dask --scheduler ADDRESS] [--no-report] [--forcesets]``;
``thumbopt study compare DIR [DIR...] -o OUT`` (the methods of one or several results directories,
on the same samples: :mod:`thumbopt.study.compare`, :mod:`thumbopt.report.methods`);
``thumbopt study vc2003-choices [SIM1 SIM2] -o DIR [--samples N] [--workers N]``
(:mod:`thumbopt.study.vc2003_choices`).

SPEC is a study spec file or the name of a shipped one (``wohlman2013``, ``quick``, ``methods``,
...; :func:`thumbopt.specs.resolve_spec`). ``run`` writes DIR/samples.parquet, summary.csv,
table3.csv, methods_summary.csv, manifest.json (docs/study.md) and prints the Table 3 analog
beside the published values, the factor effects and, with several methods, one line per method.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

from thumbopt.commands._args import MAX_STUDY_SAMPLES, MAX_WORKERS, integer
from thumbopt.commands._table import format_table
from thumbopt.errors import InputError, ThumboptError
from thumbopt.specs import shipped_names


def register(sub) -> None:
    parser = sub.add_parser("study", help="Monte Carlo factorial studies")
    ssub = parser.add_subparsers(dest="study_command", metavar="SUBCOMMAND")
    ssub.required = True
    p = ssub.add_parser("run", help="run (or --resume) a study spec into a results directory")
    p.add_argument(
        "spec",
        metavar="SPEC",
        help="study spec: a .toml path or a shipped name (" + ", ".join(shipped_names("study")) + ")",
    )
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="results directory (new, or --resume)")
    p.add_argument(
        "--samples",
        type=integer(10, MAX_STUDY_SAMPLES, why="memory: a task holds all its samples"),
        default=None,
        help=f"samples per cell and posture, 10..{MAX_STUDY_SAMPLES} (overrides the spec)",
    )
    p.add_argument("--solver", default=None, help="solver backend (overrides the spec; e.g. batched-simplex, highspy)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted study in DIR")
    p.add_argument(
        "--workers",
        type=integer(1, MAX_WORKERS),
        default=1,
        help=f"worker processes, 1..{MAX_WORKERS} (default 1: in this process)",
    )
    p.add_argument("--executor", choices=("inprocess", "process", "dask"), default=None)
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="dask.distributed scheduler address")
    p.add_argument("--no-report", action="store_true", help="do not write the HTML/Markdown report")
    p.add_argument(
        "--forcesets",
        action="store_true",
        help="also store per-sample feasible force sets (the spec's [forcesets] table, or its defaults)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_run)
    c = ssub.add_parser("compare", help="compare the solution methods of results directories on the same samples")
    c.add_argument(
        "results",
        nargs="+",
        metavar="DIR",
        help="results directories of thumbopt study run (several: their samples must share a sampling fingerprint)",
    )
    c.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="OUT",
        help="output directory (new, empty, or an earlier comparison): compare.csv, methods.csv, figures/",
    )
    c.set_defaults(func=cmd_compare)
    from thumbopt.study.vc2003_choices import add_arguments, main_args

    c = ssub.add_parser("vc2003-choices", help="score the choices Valero-Cuevas 2003 leave unstated (docs/study.md)")
    add_arguments(c)
    c.set_defaults(func=main_args)


def _f(v: float, fmt: str = "{:.2f}") -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else fmt.format(v)


def print_summary(summary, spec, methods: list[dict] | None = None) -> None:
    """The Table 3 analog, factor effects and convergence of ``summary``; with several ``methods``
    (the manifest's records), which one they are about and one line per method."""
    rows = []
    for r in summary.table3:
        rows.append(
            [
                r["simulation"],
                r["kinematics"],
                r["moment_arms"],
                r["max_forces"],
                r["posture"],
                _f(r["mean_ratio"]),
                _f(r["sd_ratio"]),
                _f(r["published_mean_ratio"]),
                _f(r["published_sd_ratio"]),
            ]
        )
    methods = methods or []
    primary = next((m["label"] for m in methods if m.get("primary")), None)
    about = f", method {primary}" if primary and len(methods) > 1 else ""
    print(
        f"Table 3 analog ({spec.name}{about}): Monte Carlo mean force / human mean force (Valero-Cuevas 2003), "
        "mean and SD over the five directions"
    )
    print(
        format_table(
            [
                "sim",
                "kinematics",
                "moment_arms",
                "max_forces",
                "posture",
                "mean_ratio",
                "sd_ratio",
                "published_mean",
                "published_sd",
            ],
            rows,
        )
    )
    print_samples_and_headline(summary, spec)
    if summary.factor_effects:
        from thumbopt.study.analysis import FACTOR_PAIRS, SEED_FACTOR_EFFECTS

        print()
        print("factor effects (mean ratio of Table-3 mean ratios over cells differing only in that factor)")
        rows = []
        for f, (a, b) in FACTOR_PAIRS.items():
            eff = summary.factor_effects.get(f)
            if eff is None:
                continue
            rows.append(
                [f"{a}/{b}"]
                + [_f(eff.get(p, float("nan"))) for p in spec.postures]
                + [_f(eff["both"]), _f(SEED_FACTOR_EFFECTS[f], "{:.1f}")]
            )
        print(format_table(["factor"] + list(spec.postures) + ["both", "seed"], rows))
    from thumbopt.study.analysis import constant_mean

    bad = [r for r in summary.rows if not r["converged"]]
    bad_run = [r for r in summary.rows if not r["running_mean_converged"]]
    measured = [r for r in bad if not math.isnan(r["convergence_error"])]
    n = len(summary.rows)
    print()
    if bad:
        line = (
            f"convergence (mean of the last {spec.last_fraction:.0%} of samples within {spec.tolerance:.0%} of the "
            f"final mean): {len(bad)} of {n} (cell, posture, direction) means did NOT converge"
        )
        if measured:
            worst = max(measured, key=lambda r: r["convergence_error"])
            line += (
                f"; worst sim{worst['simulation']} {worst['posture']} {worst['direction']}: "
                f"{worst['convergence_error']:.1%}"
            )
        if len(measured) < len(bad):
            line += (
                f"; {len(bad) - len(measured)} undefined (no certified sample, or a final mean of 0 from samples "
                "that differ: the criterion is relative to the mean)"
            )
        print(line)
    else:
        print(
            f"convergence (mean of the last {spec.last_fraction:.0%} within {spec.tolerance:.0%} of the final mean): "
            f"all {n} means converged"
        )
    print(
        f"running mean within {spec.tolerance:.0%} of the final mean over the last {spec.last_fraction:.0%} of samples "
        f"(Valero-Cuevas 2003's wording): {n - len(bad_run)} of {n}"
    )
    same = [r for r in summary.rows if constant_mean(r)]
    if same:
        zero = sum(r["force_mean_N"] == 0 for r in same)
        print(
            f"note: {len(same)} of {n} means are the same in every certified sample"
            + (f" ({zero} of them 0 N: the muscles cannot push the tip that way at all)" if zero else "")
            + "; they converge trivially (error 0)"
        )
    if methods and len(methods) > 1:
        print_methods(methods)


def print_methods(methods: list[dict]) -> None:
    """One line per method: kind, problems, certified share, what was not certified, time per problem."""
    print()
    print(
        "methods (every one on the same samples; per direction in methods_summary.csv; compare them with "
        "`thumbopt study compare DIR -o OUT`)"
    )
    rows = []
    for m in methods:
        singular = int(m["statuses"].get("singular", 0))
        solvable = max(1, m["problems"] - singular)
        failed = {k: v for k, v in m["statuses"].items() if k != "singular"}
        not_cert = m["problems"] - singular - m["n_certified"]
        note = [
            x
            for x in (
                "Table 3" if m.get("primary") else "",
                "first-order method" if m.get("first_order") else "",
                "reference" if m.get("role") == "reference" else "",
                "target: " + ", ".join(f"{k} of {v}" for k, v in m["references"].items())
                if m.get("references")
                else "",
            )
            if x
        ]
        rows.append(
            [
                m["label"],
                m["kind"],
                m["problems"],
                f"{100 * m['n_certified'] / solvable:.2f} %",
                f"{not_cert}"
                + (
                    f" ({', '.join(f'{k} {v}' for k, v in failed.items() if k != 'optimal')})"
                    if not_cert and len(failed) > 1
                    else ""
                ),
                _f(1e6 * m["seconds_per_problem"], "{:.0f}"),
                "; ".join(note) or "-",
            ]
        )
    print(format_table(["method", "kind", "problems", "certified", "not certified", "us/problem", "note"], rows))


def print_samples_and_headline(summary, spec) -> None:
    """Which samples the means average (with a validity filter: how many are valid), and for a
    Valero-Cuevas 2003 replication exp:model and the tip torque beside theirs."""
    from thumbopt.study.analysis import VC2003_SIMULATION, vc2003_simulation_results

    if spec.analysis.validity != "none":
        print(f"means over {summary.sample_set}")
        print(
            "valid samples: "
            + "; ".join(
                f"sim{r['simulation']} {r['posture']} {r['n_valid']} of {r['n_samples']} "
                f"({r['n_valid'] / max(1, r['n_samples']):.1%})"
                for r in summary.table3
            )
        )
    sim = VC2003_SIMULATION.get(spec.published)
    if sim is None:
        return
    pub = vc2003_simulation_results()
    h = summary.headline
    em, tq, valid = pub.get((sim, "exp_model_ratio")), pub.get((sim, "tip_torque")), pub.get((sim, "valid_runs_min"))
    line = (
        f"exp:model (subjects / model, mean +- SD over the {h['n_means']} means): {_f(h['exp_model_mean'])} +- "
        f"{_f(h['exp_model_sd'])}" + (f" (VC2003 simulation {sim}: {em[0]:g} +- {em[1]:g})" if em else "")
    )
    line += f"; tip torque |tau|: {_f(h['tip_torque_mean_Nm'])} +- {_f(h['tip_torque_sd_Nm'])} N m" + (
        f" (VC2003: {tq[0]:g} +- {tq[1]:g})" if tq else ""
    )
    if valid:
        line += f"; VC2003 kept at least {valid[0]:.0f} of 5000 runs per posture"
    print(line)


def _executor(args) -> str:
    """The executor the options ask for; contradictory options are refused, naming them."""
    if args.executor == "inprocess" and args.workers > 1:
        raise InputError(
            f"--executor inprocess runs one task at a time; --workers {args.workers} needs "
            "--executor process (or no --executor)",
            key="--executor",
            accepted="process with --workers",
        )
    if args.executor == "dask" and args.workers > 1:
        raise InputError(
            "with --executor dask the cluster's workers run the tasks; --workers is for --executor process",
            key="--workers",
            accepted="1 with --executor dask",
        )
    if args.scheduler and args.executor != "dask":
        raise InputError("--scheduler names a dask scheduler and needs --executor dask", key="--scheduler")
    return args.executor or ("process" if args.workers > 1 else "inprocess")


def cmd_run(args) -> int:
    from thumbopt.specs import resolve_spec
    from thumbopt.study import load_study, run_study

    executor = _executor(args)
    spec = load_study(resolve_spec(args.spec, "study", key="SPEC")).with_overrides(
        samples=args.samples, solver=args.solver, forcesets=args.forcesets
    )
    try:
        summary = run_study(
            spec,
            args.output,
            resume=args.resume,
            executor=executor,
            workers=args.workers,
            scheduler=args.scheduler,
            progress=False if args.quiet else None,
        )
    except KeyboardInterrupt:
        kept = len(list(Path(args.output).glob("tasks/*.json")))
        print(
            f"thumbopt: interrupted; {kept} finished tasks are kept in {args.output}: continue with --resume"
            if kept
            else "thumbopt: interrupted before the first task finished; nothing was kept",
            file=sys.stderr,
        )
        return 130
    methods = _manifest_methods(args.output)
    print_summary(summary, spec, methods)
    print(f"\nresults: {args.output}/samples.parquet, summary.csv, table3.csv, methods_summary.csv, manifest.json")
    if not args.no_report:
        write_report = _report_writer()
        try:
            path = write_report(args.output)
        except ThumboptError as exc:
            print(
                f"thumbopt: the results are kept in {args.output}, but the report failed: {exc}; "
                f"retry with `thumbopt report {args.output}`",
                file=sys.stderr,
            )
            return 1
        print(f"report: {path}")
    return 0


def _manifest_methods(out_dir) -> list[dict]:
    import json
    from pathlib import Path

    try:
        return json.loads((Path(out_dir) / "manifest.json").read_text(encoding="utf-8")).get("methods") or []
    except (OSError, ValueError):
        return []


def check_compare_output(out: str):
    """OUT of ``study compare``: a new or empty directory, or one that holds an earlier comparison
    (its comparison.json); ResultsError naming ``-o`` otherwise."""
    from pathlib import Path

    from thumbopt.errors import ResultsError
    from thumbopt.files import output_dir

    p = output_dir(out, what="comparison directory", key="-o", error=ResultsError)
    if p.is_dir() and any(p.iterdir()) and not (p / "comparison.json").is_file():
        raise ResultsError(
            "the directory is not empty and holds no earlier comparison (comparison.json): writing "
            "compare.csv, methods.csv and figures/ there could replace your files",
            file=str(p),
            key="-o",
            accepted="a new or empty directory, or one thumbopt study compare wrote",
        )
    return Path(p)


def cmd_compare(args) -> int:
    from thumbopt.report.methods import pair_rows, timing_rows, write_comparison
    from thumbopt.study.compare import load_comparison

    out = check_compare_output(args.output)
    cmp = load_comparison(args.results)
    written = write_comparison(cmp, out)
    print(
        f"{len(cmp.labels)} methods on the same samples (sampling fingerprint {cmp.sampling_fingerprint}); "
        f"Table 3 of {cmp.directories[0]} is about {cmp.primary}"
    )
    strip = lambda rows: [[c.replace("`", "") for c in r] for r in rows]  # noqa: E731
    print(
        format_table(
            [
                "method",
                "kind",
                "problems",
                "us/problem",
                "problems/s",
                "certified",
                "not certified",
                "statuses",
                "target miss",
                "note",
            ],
            strip(timing_rows(cmp)),
        )
    )
    print()
    print("pairs, over the samples both certify (per cell, posture and direction in compare.csv):")
    print(
        format_table(
            ["method a", "method b", "both certified", "objective max rel", "force max rel", "activation rms"],
            strip(pair_rows(cmp)),
        )
    )
    print(f"\nwritten: {out}/compare.csv, methods.csv, comparison.json, figures/ ({len(written)} files)")
    return 0


def _report_writer():
    from thumbopt.report import write_report

    return write_report
