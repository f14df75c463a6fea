"""``thumbopt forceset ...``: the exact feasible force set at a posture, and force maps.

- ``thumbopt forceset (--posture P | --coords c=deg,...) [--model PATH] [--torque-limit NM]
  [--off-axis A] [--format table|json|csv] [--plot FILE.png|.svg]``: vertices and facets of
  ``{C_F a : 0 <= a <= 1, |C_T a| <= NM}`` (every output tip torque limited; ``inf`` = the plain
  zonotope), its volume and Chebyshev ball, and the maximal force in the seed's five directions
  with and without the off-axis cone. JSON keys: ``vertices_N``, ``facets`` (``normals``,
  ``offsets``: n.F <= offset, ``polygons``), ``volume_N3``, ``chebyshev_center_N``,
  ``chebyshev_radius_N``, ``torque_limit_Nm`` (null: no limit), and the context. CSV: one row per
  vertex (``kind=vertex``, x, y, z in N) and per facet (``kind=facet``, unit normal x, y, z and
  ``offset_N``).
- ``thumbopt forceset map (--posture P | --coords ...) [--model PATH] [--torque-limit NM]
  [--off-axis A] [--step-deg S] [--format table|json|csv] [--plot FILE]``: the maximal force in
  every direction of a latitude/longitude grid (cell centres, ``S`` degrees), without and within
  the cone, as a heat map like vectormap's.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from thumbopt.commands._table import format_csv, format_table
from thumbopt.commands.model import add_posture_args
from thumbopt.errors import InputError

PLOT_SUFFIXES = (".png", ".svg")
OFF_AXIS = 0.17  # the seed's cone (Valero-Cuevas et al. 2003)


def _common(p) -> None:
    p.add_argument(
        "--model",
        default=None,
        metavar="PATH",
        help="model: 'default' (embedded), a thumbopt .toml or an OpenSim .osim file",
    )
    add_posture_args(p, required=False)  # required, but not of the parent parser when `map` follows
    p.add_argument(
        "--torque-limit",
        default=0.05,
        type=_nonnegative(True),
        metavar="NM",
        help="limit of every output tip torque, N m (default 0.05, the seed's; inf: none)",
    )
    p.add_argument(
        "--off-axis",
        default=OFF_AXIS,
        type=_nonnegative(False),
        metavar="A",
        help="cone of the seed's LP: perpendicular force <= A x force along the direction (default 0.17)",
    )
    p.add_argument("--plot", default=None, metavar="FILE", help="write a figure (.png or .svg)")


def register(sub) -> None:
    parser = sub.add_parser("forceset", help="the exact feasible force set at a posture; force maps")
    _common(parser)
    parser.add_argument("--format", choices=("table", "json", "csv"), default="table")
    parser.set_defaults(func=cmd_forceset)
    fsub = parser.add_subparsers(dest="forceset_command", metavar="SUBCOMMAND")
    p = fsub.add_parser("map", help="maximal force over a sphere of directions (latitude/longitude heat map)")
    _common(p)
    p.add_argument(
        "--step-deg",
        default=5.0,
        type=_nonnegative(False),
        metavar="S",
        help="grid cell size in degrees, dividing 180 (default 5)",
    )
    p.add_argument("--format", choices=("table", "json", "csv"), default="table")
    p.set_defaults(func=cmd_map)


def _nonnegative(allow_inf: bool):
    """argparse type: a number >= 0 (and ``inf`` when ``allow_inf``); NaN is refused."""
    accepted = "a number >= 0" + (", or inf for no limit" if allow_inf else "")

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r} (accepted: {accepted})") from None
        if math.isnan(v) or v < 0 or (math.isinf(v) and not allow_inf):
            raise argparse.ArgumentTypeError(f"{text!r} is not {accepted}")
        return v

    parse.__name__ = "number"
    return parse


def _plot_path(args) -> Path | None:
    if args.plot is None:
        return None
    from thumbopt.files import output_file

    p = Path(args.plot)
    if p.suffix.lower() not in PLOT_SUFFIXES:
        raise InputError(f"unknown figure format {p.suffix or '(none)'!r}", key="--plot", accepted=PLOT_SUFFIXES)
    return output_file(p, what="figure", key="--plot")


def _setup(args):
    """(model, q (n_q,), posture label, human posture name or None, C (1, n_out, n), torque limit, off-axis)."""
    from thumbopt.commands.model import _model, _posture_q

    if not args.posture and not args.coords:
        raise InputError(
            "give the posture", key="--posture", accepted="--posture lateral|opposition or --coords C=DEG,..."
        )
    limit, off_axis = args.torque_limit, args.off_axis
    model = _model(args.model)
    q, label = _posture_q(model, args)
    posture = args.posture or str(model.nearest_posture(q[None])[0])
    C = model.c_matrix(q[None])
    if not np.isfinite(C).all():
        raise InputError("the tip Jacobian is near singular at this posture: no C matrix", key="--coords")
    return model, q, (args.posture or "coords"), posture, C, limit, off_axis


def _seed_rows(fs, off_axis: float) -> list[dict]:
    from thumbopt.forcesets import SEED_DIRECTIONS, SEED_VECTORS

    sup = fs.support(SEED_VECTORS)[0]
    cone = fs.cone_max(SEED_VECTORS, off_axis)[0]
    return [
        {
            "direction": d,
            "vector": SEED_VECTORS[i].tolist(),
            "max_force_N": float(sup[i]),
            "max_force_cone_N": float(cone[i]),
        }
        for i, d in enumerate(SEED_DIRECTIONS)
    ]


def _context(model, q, label, limit, off_axis) -> dict:
    return {
        "model": model.name,
        "posture": label,
        "coordinates_deg": {c: float(math.degrees(v)) for c, v in zip(model.coordinate_names, q, strict=True)},
        "muscles": list(model.muscle_names),
        "output_names": list(model.output_names),
        "torque_limit_applies_to": list(model.output_names[3:]),
        "off_axis": off_axis,
        "frame": "tip: +x palmar, +y ulnar, +z proximal (N)",
    }


def cmd_forceset(args) -> int:
    from thumbopt.forcesets import feasible_sets

    plot = _plot_path(args)
    model, q, label, posture, C, limit, off_axis = _setup(args)
    fs = feasible_sets(C, limit)
    s = fs[0]
    seed = _seed_rows(fs, off_axis)
    if args.format == "json":
        out = s.to_dict()
        out.update(_context(model, q, label, limit, off_axis))
        out["seed_directions"] = seed
        print(json.dumps(out, indent=1))
    elif args.format == "csv":
        rows = [["vertex", i, float(x), float(y), float(z), ""] for i, (x, y, z) in enumerate(s.vertices_N)]
        rows += [
            ["facet", i, float(n[0]), float(n[1]), float(n[2]), float(h)]
            for i, (n, h) in enumerate(zip(s.facet_normals, s.facet_offsets_N, strict=True))
        ]
        sys.stdout.write(format_csv(["kind", "index", "x", "y", "z", "offset_N"], rows))
    else:
        lim = (
            "none (the force zonotope)"
            if math.isinf(limit)
            else f"{limit:g} N m on {', '.join(model.output_names[3:])}"
        )
        print(f"feasible force set, {model.name}, posture {label} (tip frame: +x palmar, +y ulnar, +z proximal)")
        print(f"torque limit: {lim}; status {s.status}, dimension {s.dimension}")
        print(
            f"{len(s.vertices_N)} vertices, {len(s.facet_normals)} facets; volume {s.volume_N3:.1f} N^3; "
            f"Chebyshev ball radius {s.chebyshev_radius_N:.2f} N at "
            f"({', '.join(f'{v:.2f}' for v in s.chebyshev_center_N)}) N"
        )
        print()
        print(
            format_table(
                ["direction", "max_force_N", f"within_cone_{off_axis:g}_N", "cone/max"],
                [
                    [
                        r["direction"],
                        r["max_force_N"],
                        r["max_force_cone_N"],
                        r["max_force_cone_N"] / r["max_force_N"] if r["max_force_N"] > 0 else float("nan"),
                    ]
                    for r in seed
                ],
                floatfmt="{:.2f}",
            )
        )
    if plot is not None:
        _write_set_plot(plot, s, seed, posture, label, model, limit)
        print(f"figure: {plot}", file=sys.stderr)
    return 0


def _write_set_plot(path: Path, s, seed, posture: str, label: str, model, limit: float) -> None:
    from thumbopt.report import style as st
    from thumbopt.report.forcesets_figures import Arrow, SetPanel, polytope_figure
    from thumbopt.study.analysis import human_forces

    human = human_forces()
    arrows = [
        Arrow(
            f"{r['direction']}: seed LP maximum",
            np.asarray(r["vector"]) * r["max_force_cone_N"],
            st.DIRECTION_COLOURS[r["direction"]],
        )
        for r in seed
    ]
    arrows += [
        Arrow(
            "human mean, Valero-Cuevas 2003 (dashed)",
            np.asarray(r["vector"]) * human[(posture, r["direction"])][0],
            st.HUMAN,
            dashed=True,
        )
        for r in seed
        if (posture, r["direction"]) in human
    ]
    lim = "no torque limit" if math.isinf(limit) else f"|tip torque| <= {limit:g} N m"
    title = f"Feasible tip forces, {label} posture ({lim})\narrows: the seed's five directions" + (
        "" if label == posture else f"; human data of the nearest posture ({posture})"
    )
    fig = polytope_figure(
        [SetPanel(f"volume {s.volume_N3:.0f} N^3", s.vertices_N, [p.tolist() for p in s.facet_polygons], arrows)], title
    )
    _save(fig, path)


def _save(fig, path: Path) -> None:
    from thumbopt.report import style as st

    with st.style():
        fig.savefig(path, format=path.suffix.lower().lstrip("."), dpi=st.PNG_DPI)


def cmd_map(args) -> int:
    from thumbopt.forcesets import SEED_DIRECTIONS, SEED_VECTORS, feasible_sets, grid_directions, lonlat_grid
    from thumbopt.forcesets.directions import vectors_to_lonlat

    plot = _plot_path(args)
    step = args.step_deg
    lon, lat = lonlat_grid(step)
    model, q, label, posture, C, limit, off_axis = _setup(args)
    fs = feasible_sets(C, limit, chebyshev=False)
    D = grid_directions(lon, lat)
    sup = fs.support(D)[0].reshape(len(lat), len(lon))
    cone = fs.cone_max(D, off_axis)[0].reshape(len(lat), len(lon))
    seed = _seed_rows(fs, off_axis)
    w = np.cos(np.radians(lat))[:, None] * np.ones_like(sup)  # cell areas on the sphere
    i_max = np.unravel_index(np.argmax(sup), sup.shape)
    summary: dict[str, Any] = {
        "strongest_direction_deg": {"lon": float(lon[i_max[1]]), "lat": float(lat[i_max[0]])},
        "strongest_max_force_N": float(sup[i_max]),
        "mean_max_force_N": float((sup * w).sum() / w.sum()),
        "mean_max_force_cone_N": float((cone * w).sum() / w.sum()),
    }
    if args.format == "json":
        out = _context(model, q, label, limit, off_axis)
        out.update(
            {
                "torque_limit_Nm": None if math.isinf(limit) else limit,
                "step_deg": step,
                "lon_deg": lon.tolist(),
                "lat_deg": lat.tolist(),
                "max_force_N": sup.tolist(),
                "max_force_cone_N": cone.tolist(),
                "seed_directions": seed,
                **summary,
            }
        )
        print(json.dumps(out, indent=1))
    elif args.format == "csv":
        LON, LAT = np.meshgrid(lon, lat)
        rows = [
            [float(a), float(b), float(d[0]), float(d[1]), float(d[2]), float(x), float(y)]
            for a, b, d, x, y in zip(LON.ravel(), LAT.ravel(), D, sup.ravel(), cone.ravel(), strict=True)
        ]
        sys.stdout.write(format_csv(["lon_deg", "lat_deg", "x", "y", "z", "max_force_N", "max_force_cone_N"], rows))
    else:
        print(f"maximal tip force over {sup.size} directions ({step:g} deg grid), {model.name}, posture {label}")
        print(
            f"strongest: {summary['strongest_max_force_N']:.1f} N at lon {summary['strongest_direction_deg']['lon']:.1f}, "
            f"lat {summary['strongest_direction_deg']['lat']:.1f} deg; sphere mean {summary['mean_max_force_N']:.1f} N, "
            f"within the cone {summary['mean_max_force_cone_N']:.1f} N"
        )
        print(
            format_table(
                ["direction", "max_force_N", f"within_cone_{off_axis:g}_N"],
                [[r["direction"], r["max_force_N"], r["max_force_cone_N"]] for r in seed],
                floatfmt="{:.2f}",
            )
        )
    if plot is not None:
        from thumbopt.report.forcesets_figures import MapMark, MapPanel, force_map_figure

        slon, slat = vectors_to_lonlat(SEED_VECTORS)
        marks = [MapMark(d, float(a), float(b)) for d, a, b in zip(SEED_DIRECTIONS, slon, slat, strict=True)]
        lim = "no torque limit" if math.isinf(limit) else f"|tip torque| <= {limit:g} N m"
        fig = force_map_figure(
            lon,
            lat,
            [
                MapPanel("maximal force in each direction (support of the set)", sup),
                MapPanel(f"within the seed's cone (perpendicular <= {off_axis:g} x along)", cone),
            ],
            marks,
            f"Maximal tip force over all directions, {label} posture ({lim})",
        )
        _save(fig, plot)
        print(f"figure: {plot}", file=sys.stderr)
    return 0
