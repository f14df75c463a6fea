"""``thumbopt model ...``: inspect and convert thumb models.

- ``thumbopt model show [--model PATH]``: joints, axes, ranges, muscles, forces.
- ``thumbopt model moment-arms [--model PATH] --coords c=deg,... [--format table|csv]``
  (degrees, model coordinates; CSV columns ``muscle,coordinate,moment_arm_mm``).
- ``thumbopt model endpoint-forces [--model PATH] (--posture lateral|opposition | --coords ...)
  [--map auto|3x3|4x4] [--format table|csv]`` (CSV columns
  ``muscle,palmar_N_per_N,ulnar_N_per_N,proximal_N_per_N``, tip frame, per newton of tension).
- ``thumbopt model c-matrix [--model PATH] (--posture P | --coords ...) [--format table|csv|json]``:
  C = (J_s^T)^-1 R diag(F_max) at the posture, rows ``force_x, force_y, force_z`` (N per unit
  activation, tip frame) and the tip torque rows (``torque_z``, N m), one column per muscle (CSV
  header ``output,<muscle>...``; values at full precision, so others can check them).
- ``thumbopt model import FILE.osim -o FILE.toml [--wrist flexion=DEG,...] [--force]``: convert to
  the project's model format (an existing FILE.toml is replaced only with ``--force``; the file is
  loaded back before it is moved into place).
- ``thumbopt model build-default FILE.osim -o FILE.toml [--force]``: build the pre-fit default model
  (the embedded default is it after ``thumbopt pathfit run``, see thumbopt/model/default_model.py).

``PATH`` is ``default`` (the embedded model), a converted ``.toml`` or an ``.osim`` file. Joint
angles (``--coords``, ``--wrist``) outside the model's coordinate ranges are refused unless
``--allow-out-of-range`` is given.
"""

from __future__ import annotations

import math
import sys

import numpy as np

from thumbopt.commands._args import angles_deg
from thumbopt.commands._table import format_csv, format_table
from thumbopt.errors import InputError
from thumbopt.model.checks import RANGE_TOLERANCE
from thumbopt.model.constants import POSTURES_ANATOMICAL_DEG

_ALLOW_HELP = "accept joint angles outside the model's coordinate ranges (a note names them); default: refuse them"


def add_posture_args(p, required: bool = True) -> None:
    """``--posture`` or ``--coords`` (one of them; ``required``), and ``--allow-out-of-range``."""
    g = p.add_mutually_exclusive_group(required=required)
    g.add_argument("--posture", choices=tuple(POSTURES_ANATOMICAL_DEG), help="a seed Table 1 posture")
    g.add_argument(
        "--coords",
        metavar="C=DEG,...",
        type=angles_deg,
        help="posture in model coordinates, degrees: every coordinate once, within its range",
    )
    p.add_argument("--allow-out-of-range", action="store_true", help=_ALLOW_HELP)


def _add_model_arg(p) -> None:
    p.add_argument(
        "--model",
        default=None,
        metavar="PATH",
        help="model: 'default' (embedded), a thumbopt .toml or an OpenSim .osim file",
    )


def register(sub) -> None:
    parser = sub.add_parser("model", help="inspect and convert thumb models")
    msub = parser.add_subparsers(dest="model_command", metavar="SUBCOMMAND")
    msub.required = True

    p = msub.add_parser("show", help="joints, axes, ranges, muscles, forces")
    _add_model_arg(p)
    p.set_defaults(func=cmd_show)

    p = msub.add_parser("moment-arms", help="moment arms (mm) at a posture")
    _add_model_arg(p)
    add_posture_args(p)
    p.add_argument("--format", choices=("table", "csv"), default="table")
    p.set_defaults(func=cmd_moment_arms)

    p = msub.add_parser("endpoint-forces", help="tip force per newton of muscle tension")
    _add_model_arg(p)
    add_posture_args(p)
    p.add_argument(
        "--map",
        choices=("auto", "3x3", "4x4"),
        default="auto",
        help="auto: IP joint rigid (3x3) for muscles that do not cross it, 4x4 otherwise",
    )
    p.add_argument("--format", choices=("table", "csv"), default="table")
    p.set_defaults(func=cmd_endpoint_forces)

    p = msub.add_parser("c-matrix", help="C at a posture: tip force (N) and torque (N m) per unit activation")
    _add_model_arg(p)
    add_posture_args(p)
    p.add_argument("--format", choices=("table", "csv", "json"), default="table")
    p.set_defaults(func=cmd_c_matrix)

    p = msub.add_parser("pearlman", help="endpoint force directions against Pearlman et al. 2004")
    _add_model_arg(p)
    p.add_argument("--muscles", default="APL,EPB,EPL,FPL", help="comma-separated muscles (default the extrinsic four)")
    p.add_argument("--map", choices=("auto", "3x3", "4x4"), default="auto")
    p.add_argument("--format", choices=("table", "csv", "markdown"), default="table")
    p.set_defaults(func=cmd_pearlman)

    p = msub.add_parser("import", help="convert an OpenSim model to a thumbopt .toml")
    p.add_argument("osim", metavar="FILE.osim")
    p.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="FILE.toml",
        help="the thumbopt model to write (not the input; an existing file only with --force)",
    )
    p.add_argument(
        "--wrist",
        metavar="flexion=DEG,deviation=DEG",
        type=angles_deg,
        help="fixed posture of coordinates above the trapezium (degrees, within their ranges; default wrist neutral)",
    )
    p.add_argument(
        "--allow-out-of-range",
        action="store_true",
        help="accept --wrist angles outside the coordinates' ranges; default: refuse them",
    )
    p.add_argument("--force", action="store_true", help="replace FILE.toml if it exists")
    p.set_defaults(func=cmd_import)

    p = msub.add_parser(
        "build-default",
        help="build the pre-fit default model from the Holzbaur .osim "
        "(the embedded default is it after `thumbopt pathfit run`)",
    )
    p.add_argument("osim", metavar="Stanford_VA_upper_limb_model_0.osim")
    p.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="FILE.toml",
        help="the model to write (an existing file only with --force)",
    )
    p.add_argument("--force", action="store_true", help="replace FILE.toml if it exists")
    p.set_defaults(func=cmd_build_default)


def _model(path):
    from thumbopt.model import load_model

    return load_model(path)


def _posture_q(model, args) -> tuple[np.ndarray, str]:
    """(n_q,) rad of ``--posture`` or ``--coords`` (checked against the coordinate ranges)."""
    if getattr(args, "posture", None):
        return model.posture(args.posture), args.posture
    q = model.coords_from_degrees(args.coords)
    out = [
        f"{c.name}={math.degrees(v):g} (range {math.degrees(c.range_rad[0]):g}..{math.degrees(c.range_rad[1]):g})"
        for c, v in zip(model.spec.coordinates, q, strict=True)
        if not c.range_rad[0] - RANGE_TOLERANCE <= v <= c.range_rad[1] + RANGE_TOLERANCE
    ]
    if out and not args.allow_out_of_range:
        raise InputError(
            f"outside the model's coordinate range: {', '.join(out)} deg",
            file=args.model,
            key="--coords",
            accepted="angles within the ranges, or --allow-out-of-range",
        )
    if out:
        print(f"thumbopt: note: outside the coordinate range: {', '.join(out)} deg", file=sys.stderr)
    return q, "coords"


def _tabled_note(model, q) -> None:
    tabled = [m for m in model.muscle_names if m not in model.paths]
    if tabled:
        near = model.nearest_posture(q[None])[0]
        print(
            f"thumbopt: note: {', '.join(tabled)} have no path; their moment arms are Smutz 1998 values for the "
            f"{near} posture (the nearest seed posture)",
            file=sys.stderr,
        )


def cmd_show(args) -> int:
    model = _model(args.model)
    spec = model.spec
    print(f"model: {spec.name}")
    print(f"source: {spec.source}")
    for n in spec.notes:
        print(f"  note: {n}")
    fixed = ", ".join(f"{k}={math.degrees(v):g} deg" for k, v in spec.fixed_posture_rad.items()) or "file defaults"
    print(f"base body: {spec.base_body}; held fixed above it: {fixed}")
    print(f"tip: {spec.tip_body} at {[round(x * 1000, 3) for x in spec.tip_location_m]} mm ({spec.tip_source[:80]}...)")
    print()
    rows = []
    for c in spec.coordinates:
        b = next(b for b in spec.bodies if b.joint is not None and b.joint.coordinate == c.name)
        pos, neg = ("abduction", "adduction") if "abduction" in c.anatomical_dof else ("flexion", "extension")
        meaning = f"+ = {pos if c.anatomical_sign > 0 else neg}"
        ax = ", ".join(f"{x:+.4f}" for x in b.joint.axis)
        rows.append(
            [
                b.joint.name,
                f"{b.parent} -> {b.name}",
                c.name,
                f"[{ax}]",
                f"{math.degrees(c.range_rad[0]):g} .. {math.degrees(c.range_rad[1]):g}",
                f"{c.anatomical_dof} ({meaning})",
            ]
        )
    print(format_table(["joint", "bodies", "coordinate", "axis (parent frame)", "range_deg", "anatomical"], rows))
    print()
    rows = []
    for m in spec.muscles:
        if m.has_path:
            kind = f"{len(m.points)} points"
            wr = (
                ", ".join(f"{w.wrap}" + ("" if w.start < 1 and w.end < 1 else f"[{w.start}-{w.end}]") for w in m.wraps)
                or "-"
            )
        else:
            kind, wr = f"table: {m.moment_arm_table}", "-"
        used = "yes" if m.name in model.muscle_names else "no"
        rows.append([m.name, float(m.max_isometric_force_N), kind, wr, used])
    print(format_table(["muscle", "max_force_N", "path", "wraps", "in C"], rows, floatfmt="{:.1f}"))
    if spec.wraps:
        print()
        rows = []
        for w in spec.wraps:
            size = (
                f"r={w.radius_m * 1000:g} mm, L={w.length_m * 1000:g} mm"
                if w.kind == "cylinder"
                else f"r={w.radius_m * 1000:g} mm"
                if w.kind == "sphere"
                else "semi-axes " + "x".join(f"{d * 1000:g}" for d in w.dimensions_m) + " mm"
            )
            rows.append([w.name, w.kind, w.body, size, w.quadrant])
        print(format_table(["wrap", "kind", "body", "size", "quadrant"], rows))
    print()
    print(f"C matrix: (N, {len(model.output_names)}, {len(model.muscle_names)}) rows {', '.join(model.output_names)}")
    return 0


def cmd_moment_arms(args) -> int:
    model = _model(args.model)
    q, _ = _posture_q(model, args)
    R = model.moment_arms(q[None])[0] * 1000.0
    _tabled_note(model, q)
    if args.format == "csv":
        rows = [
            [m, c, float(R[j, k])]
            for k, m in enumerate(model.muscle_names)
            for j, c in enumerate(model.coordinate_names)
        ]
        sys.stdout.write(format_csv(["muscle", "coordinate", "moment_arm_mm"], rows))
        return 0
    header = ["muscle"] + [f"{c}_mm" for c in model.coordinate_names]
    rows = [[m] + [float(R[j, k]) for j in range(model.n_q)] for k, m in enumerate(model.muscle_names)]
    print("moment arms r = -dL/dq (mm), model coordinates (extensor hood included)")
    print(format_table(header, rows))
    return 0


def cmd_endpoint_forces(args) -> int:
    model = _model(args.model)
    q, _ = _posture_q(model, args)
    F = model.endpoint_forces(q[None], map=args.map)[0]
    _tabled_note(model, q)
    ip = model.ip_index
    if args.format == "csv":
        rows = [[m, float(F[0, k]), float(F[1, k]), float(F[2, k])] for k, m in enumerate(model.muscle_names)]
        sys.stdout.write(format_csv(["muscle", "palmar_N_per_N", "ulnar_N_per_N", "proximal_N_per_N"], rows))
        return 0
    rows = []
    for k, m in enumerate(model.muscle_names):
        used = args.map if args.map != "auto" else ("4x4" if ip is not None and model.crosses(m)[ip] else "3x3")
        rows.append([m, float(F[0, k]), float(F[1, k]), float(F[2, k]), float(np.linalg.norm(F[:, k])), used])
    print("tip force per newton of tension (tip frame: +x palmar, +y ulnar, +z proximal)")
    print(format_table(["muscle", "palmar_N_per_N", "ulnar_N_per_N", "proximal_N_per_N", "magnitude", "map"], rows))
    return 0


def cmd_pearlman(args) -> int:
    from thumbopt.model.validation import compare_model

    model = _model(args.model)
    muscles = tuple(m.strip() for m in args.muscles.split(",") if m.strip())
    unknown = [m for m in muscles if m not in model.muscle_names]
    if unknown or not muscles:
        raise InputError(
            f"unknown muscles {unknown}" if unknown else "no muscles given",
            key="--muscles",
            accepted=model.muscle_names,
        )
    twice = sorted({m for m in muscles if muscles.count(m) > 1})
    if twice:
        raise InputError(f"muscles given twice: {twice}", key="--muscles", accepted="each muscle once")
    rows = []
    for c in compare_model(model, muscles, map=args.map):
        rows.append(
            [
                c.muscle,
                c.posture,
                c.map,
                "({:.2f}, {:.2f}, {:.2f})".format(*c.model_force_N),
                "({:.1f}, {:.1f}, {:.1f})".format(*c.target_force_N),
                float(c.magnitude_error_pct),
                float(c.angle_deg),
                float(c.radial_view_deg),
                float(c.radial_view_sd_deg),
                float(c.dorsal_view_deg),
                float(c.dorsal_view_sd_deg),
                "yes" if c.within_sd else "no",
            ]
        )
    header = [
        "muscle",
        "posture",
        "map",
        "model_N (plm, uln, prx)",
        "pearlman_N",
        "magnitude_error_pct",
        "angle_deg",
        "radial_view_diff_deg",
        "radial_view_sd_deg",
        "dorsal_view_diff_deg",
        "dorsal_view_sd_deg",
        "within_1sd",
    ]
    if args.format == "csv":
        sys.stdout.write(format_csv(header, rows))
    elif args.format == "markdown":
        print("| " + " | ".join(header) + " |")
        print("|" + "---|" * len(header))
        for r in rows:
            print("| " + " | ".join(f"{v:.1f}" if isinstance(v, float) else str(v) for v in r) + " |")
    else:
        print("model tip force at Pearlman's applied load vs Pearlman et al. 2004 Table 1 (tip frame)")
        print(format_table(header, rows, floatfmt="{:.1f}"))
    return 0


def _output(args):
    """The checked ``-o`` path of a command that writes a model file."""
    from thumbopt.files import output_file

    out = output_file(
        args.output,
        what="output model file",
        key="-o",
        overwrite=args.force,
        inputs=[args.osim],
        force_option="--force",
    )
    if out.suffix.lower() != ".toml":
        raise InputError(
            "the output model must be a .toml file", file=str(out), key="-o", accepted="a path ending in .toml"
        )
    return out


def cmd_import(args) -> int:
    from thumbopt.model.osim import check_fixed_posture, parse_osim, reduce_to_thumb
    from thumbopt.model.spec import write_spec

    out = _output(args)
    doc = parse_osim(args.osim)
    fixed = {k: math.radians(v) for k, v in args.wrist.items()} if args.wrist else None
    if fixed:
        check_fixed_posture(
            doc, fixed, allow_out_of_range=args.allow_out_of_range, key="--wrist", hint="--allow-out-of-range"
        )
    spec = reduce_to_thumb(doc, fixed_coordinates_rad=fixed, allow_out_of_range=args.allow_out_of_range)
    write_spec(spec, out, header=f"thumbopt model imported from {args.osim}\nby `thumbopt model import`.")
    print(
        f"wrote {out}: {len(spec.coordinates)} coordinates, {len(spec.muscles)} muscles "
        f"({', '.join(m.name for m in spec.muscles)}), {len(spec.wraps)} wrap objects"
    )
    return 0


def cmd_build_default(args) -> int:
    from thumbopt.model.default_model import build_default_spec
    from thumbopt.model.spec import write_spec

    out = _output(args)
    spec = build_default_spec(args.osim)
    header = (
        "thumbopt pre-fit default model: Holzbaur et al. 2005 thumb + five intrinsic muscles with Smutz 1998\n"
        "moment arms (no paths yet). Generated; do not edit by hand. Rebuild with:\n"
        "  thumbopt model build-default ../shared/reference/model/Stanford_VA_upper_limb_model_0.osim -o prefit.toml\n"
        "The embedded default (thumbopt/data/holzbaur2005_thumb.toml) is this model with fitted intrinsic paths:\n"
        "  thumbopt pathfit run --model prefit.toml -o thumbopt/data/holzbaur2005_thumb.toml\n"
        "Every value carries its source (the `source` keys); docs/model.md explains the changes from the file."
    )
    write_spec(spec, out, header=header)
    print(f"wrote {out}")
    return 0


def cmd_c_matrix(args) -> int:
    import json

    model = _model(args.model)
    q, _ = _posture_q(model, args)
    C = model.c_matrix(q[None])[0]
    if not np.isfinite(C).all():
        raise InputError("the tip Jacobian is near singular at this posture: no C matrix", key="--coords")
    _tabled_note(model, q)
    outputs, muscles = model.output_names, model.muscle_names
    if args.format == "csv":
        sys.stdout.write(
            format_csv(["output", *muscles], [[o, *(float(v) for v in C[i])] for i, o in enumerate(outputs)])
        )
    elif args.format == "json":
        print(
            json.dumps(
                {
                    "model": model.name,
                    "posture": args.posture or "coords",
                    "coordinates_deg": {
                        c: math.degrees(float(v)) for c, v in zip(model.coordinate_names, q, strict=True)
                    },
                    "outputs": list(outputs),
                    "muscles": list(muscles),
                    "units": {o: ("N" if o.startswith("force") else "N m") + " per unit activation" for o in outputs},
                    "frame": "tip: +x palmar, +y ulnar, +z proximal",
                    "definition": "C = (J_s^T)^-1 R diag(F_max) (Wohlman & Murray 2013 eq. 4); wrench = C a, 0 <= a <= 1",
                    "max_force_N": [float(v) for v in model.max_force_N],
                    "C": [[float(v) for v in row] for row in C],
                },
                indent=1,
            )
        )
    else:
        print(
            f"C at posture {args.posture or 'coords'}: tip wrench per unit activation (force N, torque N m; "
            "tip frame +x palmar, +y ulnar, +z proximal)"
        )
        print(format_table(["output", *muscles], [[o, *(float(v) for v in C[i])] for i, o in enumerate(outputs)]))
    return 0
