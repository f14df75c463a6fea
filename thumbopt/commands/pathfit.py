"""``thumbopt pathfit ...``: intrinsic muscle paths fitted to cadaveric endpoint forces (the seed's
section 2.1 method, Pearlman et al. 2004 targets).

- ``thumbopt pathfit run [--model PATH] [-o FILE] [--muscles ...] [--starts N] [--seed S] [--force]``:
  fit the intrinsic paths (seed section 2.1) and write the model (default ``pathfit.toml``) with
  its fit record beside it (``<stem>.pathfit.json``). With ``--from-record RECORD.json`` it does
  not fit: it rebuilds the model from the record's solution (against the current bone proxies)
  and writes it with its record, the record's starts kept. The paths are checked before the fit,
  and an existing file is replaced only if it is a fitted model with its record (or with
  ``--force``).
- ``thumbopt pathfit report [--model PATH] [-o DIR] [--arms PATH|auto|none] [--no-figures]``: the
  table, CSV, figures and checks of a model's intrinsic muscles (it never refits).
- ``thumbopt pathfit proxies GEOMETRY_DIR OSIM -o FILE``: re-derive ``bone_proxies.toml`` from the
  bone meshes and the Holzbaur .osim.

``PATH`` is ``default`` (the embedded model), a thumbopt ``.toml`` or an ``.osim`` file.
"""

from __future__ import annotations

import os
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from thumbopt.commands._args import integer, seed
from thumbopt.commands._table import format_table
from thumbopt.errors import InputError

ARMS_FILE = "Hand_Wrist_Model_for_development.osim"


def register(sub) -> None:
    parser = sub.add_parser("pathfit", help="intrinsic muscle paths fitted to cadaveric endpoint forces")
    psub = parser.add_subparsers(dest="pathfit_command", metavar="SUBCOMMAND")
    psub.required = True

    p = psub.add_parser("run", help="fit the intrinsic paths and write a model file")
    p.add_argument("--model", default=None, metavar="PATH", help="model to fit: 'default', a .toml or an .osim")
    p.add_argument(
        "-o",
        "--output",
        default="pathfit.toml",
        metavar="FILE.toml",
        help="fitted model (default pathfit.toml); the fit record goes beside it",
    )
    p.add_argument("--muscles", default="APB,ADPt,ADPo,FPB,OPP", help="comma-separated intrinsic muscles")
    p.add_argument(
        "--starts",
        type=integer(1, 1024, why="each start is a least-squares fit"),
        default=None,
        help="starts per muscle, 1..1024 (default 16)",
    )
    p.add_argument("--seed", type=seed, default=None, help="seed of the Sobol starts, 0..2**32-1 (default 0)")
    p.add_argument(
        "--from-record",
        default=None,
        metavar="RECORD.json",
        help="do not fit: rebuild the model from this fit record's solution (all its muscles)",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="replace FILE.toml and its record even if they are not a fitted model and its record",
    )
    p.set_defaults(func=cmd_run)

    p = psub.add_parser("report", help="fitted vs Pearlman forces, moment arms vs Smutz, figures (no refit)")
    p.add_argument("--model", default=None, metavar="PATH", help="model to report: 'default', a .toml or an .osim")
    p.add_argument("-o", "--output", default="pathfit_report", metavar="DIR", help="output directory")
    p.add_argument(
        "--arms",
        default="auto",
        metavar="PATH",
        help=f"the ARMS hand-wrist model ({ARMS_FILE}) to compare with: a path, 'auto' (look in "
        "$THUMBOPT_REFERENCE/model and ../shared/reference/model) or 'none'",
    )
    p.add_argument("--no-figures", action="store_true", help="write the tables only")
    p.set_defaults(func=cmd_report)

    p = psub.add_parser("proxies", help="re-derive bone_proxies.toml from the bone meshes")
    p.add_argument(
        "geometry", metavar="GEOMETRY_DIR", help="folder with trapezium.vtp, 1mc.vtp, thumbprox.vtp, thumbdist.vtp"
    )
    p.add_argument("osim", metavar="Stanford_VA_upper_limb_model_0.osim")
    p.add_argument("-o", "--output", required=True, metavar="FILE.toml")
    p.add_argument("--force", action="store_true", help="replace FILE.toml if it exists")
    p.set_defaults(func=cmd_proxies)


def _muscles(text: str) -> tuple[str, ...]:
    from thumbopt.model.spec import INTRINSIC

    ms = tuple(m.strip() for m in text.split(",") if m.strip())
    bad = [m for m in ms if m not in INTRINSIC]
    if bad or not ms:
        raise InputError(f"not intrinsic muscles: {bad or text!r}", key="--muscles", accepted=INTRINSIC)
    return ms


def cmd_run(args) -> int:
    from thumbopt.model import load_spec
    from thumbopt.pathfit.fit import FitOptions
    from thumbopt.pathfit.fitted import load_record, rebuild_from_record, run_fit, write_fitted_model

    if args.from_record is not None and (args.starts is not None or args.seed is not None):
        raise InputError(
            "--from-record rebuilds a recorded solution: --starts and --seed do not apply", key="--from-record"
        )
    muscles = _muscles(args.muscles)
    _check_fit_outputs(args.output, args.model, args.force)
    opts = FitOptions()
    if args.starts is not None:
        if args.starts < 1:
            raise InputError("--starts must be >= 1", key="--starts", accepted="an integer >= 1")
        opts = replace(opts, n_starts=args.starts)
    if args.seed is not None:
        opts = replace(opts, seed=args.seed)
    spec = load_spec(args.model)
    if args.from_record is not None:
        run = rebuild_from_record(spec, load_record(args.from_record))
    else:
        run = run_fit(spec, muscles, options=opts)
    rec = write_fitted_model(run, args.output)
    rows = []
    for m, f in run.fits.items():
        for i, posture in enumerate(("lateral", "opposition")):
            err = float(np.linalg.norm(f.fitted_force_N[i] - f.target_force_N[i]))
            rows.append(
                [
                    m,
                    posture,
                    "({:+.3f}, {:+.3f}, {:+.3f})".format(*f.fitted_force_N[i]),
                    "({:+.2f}, {:+.2f}, {:+.2f})".format(*f.target_force_N[i]),
                    err,
                    1e3 * float(f.clearance_m[i]),
                    f"{f.spread['n_equivalent']}/{f.spread['n_starts']}",
                    f.spread["origin_spread_mm"],
                    f.spread["insertion_spread_mm"],
                ]
            )
    print("fitted tip force at Pearlman's load (N; palmar, ulnar, proximal), seed eq. 2 with the IP joint rigid")
    print(
        format_table(
            [
                "muscle",
                "posture",
                "fit_N",
                "pearlman_N",
                "error_N",
                "bone_clearance_mm",
                "equivalent_starts",
                "origin_spread_mm",
                "insertion_spread_mm",
            ],
            rows,
            floatfmt="{:.4f}",
        )
    )
    print(f"wrote {args.output} and {rec}")
    return 0


def _check_fit_outputs(output: str, model: str | None, force: bool) -> None:
    """The fitted model and its record beside it can be written (checked before the fit, which
    takes minutes): not a directory, not the model being fitted, directory writable. An existing
    file is replaced only when it is a fitted model with its fit record beside it (what a
    ``pathfit run`` wrote, such as the embedded default that docs/pathfit.md rebuilds) or with
    ``--force``."""
    from thumbopt.files import output_file
    from thumbopt.pathfit.fitted import read_record, record_path

    if not str(output).lower().endswith(".toml"):
        raise InputError("the fitted model must be a .toml file", file=str(output), key="-o", accepted="FILE.toml")
    inputs = [model] if model not in (None, "default", "embedded") else []
    try:
        ours = read_record(output) is not None
    except (InputError, OSError, UnicodeDecodeError):
        ours = False
    output_file(output, what="fitted model", key="-o", overwrite=force or ours, inputs=inputs, force_option="--force")
    output_file(
        record_path(output), what="fit record", key="-o", overwrite=force or ours, inputs=inputs, force_option="--force"
    )


def _check_report_dir(output: str) -> None:
    """``pathfit report -o DIR``: creatable or writable, and when not empty a pathfit report's
    own directory (it holds pathfit.csv): the report never replaces files it did not make."""
    from thumbopt.files import output_dir

    out = output_dir(output, what="report directory", key="-o", parents=True)
    try:
        foreign = out.is_dir() and any(out.iterdir()) and not (out / "pathfit.csv").is_file()
    except OSError as exc:
        raise InputError(f"cannot read the report directory: {exc.strerror}", file=str(out), key="-o") from None
    if foreign:
        raise InputError(
            "the report directory is not empty and holds no pathfit report (no pathfit.csv); writing "
            "there could replace your files",
            file=str(out),
            key="-o",
            accepted="a new or empty directory, or one pathfit report wrote",
        )


def find_arms(arg: str) -> Path | None:
    """The ARMS .osim for ``--arms`` (a path, 'auto' or 'none'); InputError if a given path is missing."""
    if arg == "none":
        return None
    if arg != "auto":
        p = Path(arg)
        if not p.is_file():
            raise InputError("ARMS model file not found", file=str(p), key="--arms", accepted="a path, auto, none")
        return p
    candidates = []
    env = os.environ.get("THUMBOPT_REFERENCE")
    if env:
        candidates.append(Path(env) / "model" / ARMS_FILE)
    candidates.append(Path.cwd().parent / "shared" / "reference" / "model" / ARMS_FILE)
    candidates.append(Path(__file__).resolve().parents[2].parent / "shared" / "reference" / "model" / ARMS_FILE)
    return next((c for c in candidates if c.is_file()), None)


def cmd_report(args) -> int:
    from thumbopt.model import load_osim, load_spec
    from thumbopt.pathfit.fitted import read_record
    from thumbopt.pathfit.report import build_report, force_table, write_report

    _check_report_dir(args.output)
    spec = load_spec(args.model)
    model_path = None
    if args.model in (None, "default", "embedded"):
        from thumbopt.model.default_model import default_model_path

        model_path = default_model_path()
    elif str(args.model).lower().endswith(".toml"):
        model_path = Path(args.model)
    record = read_record(model_path) if model_path is not None else None
    arms_path = find_arms(args.arms)
    arms = None
    if arms_path is not None:
        arms = load_osim(arms_path)
    else:
        print(f"thumbopt: note: no ARMS comparison ({ARMS_FILE} not found or --arms none)", file=sys.stderr)
    rep = build_report(spec, arms_spec=arms, arms_source=f"{arms_path.name}" if arms_path else "", record=record)
    paths = write_report(rep, args.output, figures=not args.no_figures)
    header, rows = force_table(rep.forces)
    print("intrinsic tip forces vs Pearlman et al. 2004 (N; palmar, ulnar, proximal)")
    print(format_table(header, rows, floatfmt="{:.1f}"))
    print()
    ours = (
        ", ".join(
            f"{r.muscle} {r.dof} {r.posture} ({r.model_mm:+.2f} mm vs {r.smutz_mean_mm:+.2f})"
            for r in rep.sign_mismatches
        )
        or "none"
    )
    print(f"moment arms opposite in sign to Smutz 1998: {ours}")
    print(
        "the seed's list: FPB CMC_abduction lateral and opposition, OPP CMC_abduction lateral, ADPt MP_flexion lateral"
    )
    print(
        f"endpoint forces with Smutz 1998 moment arms: {rep.smutz.mean_ratio:.2f} x Pearlman's magnitudes on average "
        f"(the seed: nearly 4); with this model's moment arms {rep.fitted_smutz_ratio:.2f} x"
    )
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0


def cmd_proxies(args) -> int:
    from thumbopt.files import atomic_write_text, output_file
    from thumbopt.pathfit.proxies import proxy_file_text

    output_file(
        args.output, what="bone proxy file", key="-o", overwrite=args.force, inputs=[args.osim], force_option="--force"
    )
    text = proxy_file_text(args.geometry, args.osim)
    atomic_write_text(args.output, text)
    print(f"wrote {args.output}")
    return 0
