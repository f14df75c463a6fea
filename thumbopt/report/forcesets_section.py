"""The report's feasible-force-set section, from the files of the study option ``[forcesets]``
(``forcesets.parquet``, ``forcesets_map.parquet``, ``forcesets_sets.json``; see
:mod:`thumbopt.forcesets.study`): the set at the mean parameters per cell and posture, the
distribution of volumes across samples, the directional-max map with its Monte Carlo spread, and
how the five-direction LP maxima sit on it. Without those files the section says how to get them.
Like the rest of the report it reads stored files only.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from thumbopt.errors import ResultsError
from thumbopt.forcesets.directions import FIXED_NAMES, SEED_FIXED_NAME, SEED_VECTORS, vectors_to_lonlat
from thumbopt.report import forcesets_figures as ff
from thumbopt.report import style as st
from thumbopt.report.document import Table, Text
from thumbopt.report.results import cell_label
from thumbopt.study.analysis import human_forces
from thumbopt.study.compare import numpy_column

SAMPLES_FILE = "forcesets.parquet"
MAP_FILE = "forcesets_map.parquet"
SETS_FILE = "forcesets_sets.json"


def _columns(path: Path, names=None) -> dict[str, np.ndarray]:
    """The columns ``names`` (None: all) of a Parquet file as numpy (text as str; neither the file's
    reading nor the conversion goes through pyarrow's pandas layers, which import pandas)."""
    try:
        with pq.ParquetFile(path) as parquet:
            t = parquet.read(columns=names)
    except (OSError, ValueError) as exc:  # ArrowInvalid derives from ValueError
        raise ResultsError(f"cannot read the Parquet table ({exc})", file=str(path)) from None
    return {k: numpy_column(t, k) for k in t.column_names}


def _fmt(v: float, fmt: str = "{:.1f}") -> str:
    return "-" if v is None or not math.isfinite(v) else fmt.format(v)


def _task(sim: int, posture: str, sets: dict) -> dict | None:
    for k, v in sets.items():
        if k.startswith(f"sim{sim}_") and k.endswith(f"_{posture}"):
            return v
    return None


def forcesets_blocks(b) -> list:
    """The section's blocks for report builder ``b`` (``thumbopt.report.content._Builder``)."""
    r = b.res
    d = Path(r.directory)
    if not (d / SAMPLES_FILE).exists():
        return [
            Text(
                "This study ran without the feasible-force-set option, so there is nothing to show here. Add a "
                "`[forcesets]` table to the spec, or run `thumbopt study run SPEC -o DIR --forcesets`, to store per "
                "sample the exact set of tip forces the muscles can produce within the torque limit "
                "(docs/forcesets.md)."
            )
        ]
    for name in (MAP_FILE, SETS_FILE):
        if not (d / name).exists():
            raise ResultsError(f"missing {name} beside {SAMPLES_FILE}", file=str(d / name))
    fs = _columns(d / SAMPLES_FILE)
    try:
        sets = json.loads((d / SETS_FILE).read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ResultsError(f"not valid JSON ({exc.msg})", file=str(d / SETS_FILE)) from None
    opt = (r.manifest.get("forcesets") or {}).get("options", {})
    lim = opt.get("torque_limit_Nm", "?")
    off = opt.get("off_axis", 0.17)
    counts = (r.manifest.get("forcesets") or {}).get("counts", {})
    blocks: list = [
        Text(
            "The feasible force set of a sample is every tip force its muscles can produce within the torque limit: "
            f"`{{C_F a : 0 <= a <= 1, |C_T a| <= {lim} N m}}` on every output tip torque (the seed's LP without its "
            "direction constraint), computed exactly per sample (docs/forcesets.md). The five LP maxima of the study are "
            "points of these sets: each is the largest force along its direction within the "
            f"{100 * float(off):g} % cone."
        )
    ]
    blocks.append(
        Table(
            ("", ""),
            (
                (
                    "sets",
                    f"{len(fs['sample'])} ({counts.get('ok', '?')} three-dimensional, {counts.get('degenerate', 0)} flat, "
                    f"{counts.get('singular', 0)} singular postures; {counts.get('rebuilt_by_brute_force', 0)} rebuilt by brute "
                    "force after the closed-surface certificate)",
                ),
                ("Chebyshev balls certified", str(counts.get("chebyshev_certified", "?"))),
                (
                    "map",
                    f"{opt.get('map_step_deg', '?')} degree latitude/longitude grid, the first {opt.get('map_samples', '?')} "
                    "samples of each cell and posture",
                ),
            ),
        )
    )
    blocks += _mean_sets(b, sets, off)
    blocks += _volumes(b, fs)
    blocks += _maps(b, d)
    blocks += _lp_on_sets(b, d, fs)
    return blocks


def _mean_sets(b, sets: dict, off) -> list:
    r = b.res
    human = human_forces(r.spec.get("human", "valero_cuevas_2003"))
    out: list = [
        Text(
            "The set at the mean parameters (every sampled parameter at the mean of its distribution), per posture. Solid "
            f"arrows: the largest force along each of the five directions within the {100 * float(off):g} % cone (the seed's LP "
            "at these parameters), drawn along the direction; dashed grey: the human subjects' mean forces (Valero-Cuevas "
            "2003).",
            "p",
        )
    ]
    for sim in b.cells:
        panels = []
        for p in r.postures:
            m = _task(sim, p, sets)
            if not m or "vertices_N" not in m:
                continue
            arrows = [
                ff.Arrow(
                    f"{dn}: seed LP maximum",
                    SEED_VECTORS[i] * m["cone_max_seed_N"][dn],
                    st.DIRECTION_COLOURS.get(dn, st.OURS),
                )
                for i, dn in enumerate(m["cone_max_seed_N"])
            ]
            arrows += [
                ff.Arrow("human mean (Valero-Cuevas 2003)", SEED_VECTORS[i] * human[(p, dn)][0], st.HUMAN, True)
                for i, dn in enumerate(m["cone_max_seed_N"])
                if (p, dn) in human
            ]
            panels.append(
                ff.SetPanel(
                    f"{p} pinch: {m['volume_N3']:.0f} N^3", np.asarray(m["vertices_N"]), m["facets"]["polygons"], arrows
                )
            )
        if panels:
            out.append(
                b.figure(
                    f"forceset_mean_sim{sim}",
                    lambda panels=panels, sim=sim: ff.polytope_figure(
                        panels, f"Feasible tip forces at the mean parameters, {cell_label(sim)}"
                    ),
                    f"Feasible force set at the mean parameters, {cell_label(sim)}, per posture (tip frame: +x palmar, +y "
                    "ulnar, +z proximal; N); arrows as in the text.",
                    f"3-D feasible force sets of {cell_label(sim)}",
                )
            )
    rows = []
    for sim in r.simulations:
        for p in r.postures:
            m = _task(sim, p, sets)
            if not m or "vertices_N" not in m:
                rows.append((str(sim), p, "-", "-", "-", "-"))
                continue
            rows.append(
                (
                    str(sim),
                    p,
                    _fmt(m["volume_N3"], "{:,.0f}"),
                    _fmt(m["chebyshev_radius_N"]),
                    str(len(m["vertices_N"])),
                    str(len(m["facets"]["normals"])),
                )
            )
    out.append(
        Table(
            ("sim", "posture", "volume (N^3)", "Chebyshev radius (N)", "vertices", "facets"),
            tuple(rows),
            caption="The sets at the mean parameters",
        )
    )
    return out


def _volumes(b, fs: dict) -> list:
    r = b.res
    ok = fs["status"] == "ok"
    groups, rows, med = {}, [], {}
    for sim in r.simulations:
        for p in r.postures:
            sel = ok & (fs["simulation"] == sim) & (fs["posture"] == p)
            v, rad = fs["volume_N3"][sel], fs["chebyshev_radius_N"][sel]
            groups[f"sim {sim}, {p}"] = v
            med[(sim, p)] = float(np.median(v)) if v.size else math.nan
            q = np.percentile(v, [25, 50, 75]) if v.size else [math.nan] * 3
            rows.append(
                (
                    str(sim),
                    p,
                    str(int(sel.sum())),
                    f"{_fmt(q[1], '{:,.0f}')} ({_fmt(q[0], '{:,.0f}')}-{_fmt(q[2], '{:,.0f}')})",
                    _fmt(float(np.median(rad)) if rad.size else math.nan),
                )
            )
    out: list = [
        Text(
            "Volumes across the Monte Carlo samples: how much the set of producible forces varies with the "
            "sampled joint angles, moment arms and maximal forces."
        )
    ]
    out.append(
        b.figure(
            "forceset_volumes",
            lambda: ff.volume_distribution_figure(groups, "Volume of the feasible force set across samples"),
            "Volume of the feasible force set (N^3, log scale) per cell and posture: median (vermillion), quartiles "
            "(box) and 5-95 % (whiskers) over the three-dimensional sets.",
            "Box plots of set volumes per cell",
        )
    )
    out.append(
        Table(
            ("sim", "posture", "sets", "volume, median (quartiles) (N^3)", "Chebyshev radius, median (N)"),
            tuple(rows),
            caption="Set size across samples",
        )
    )
    from thumbopt.study.spec import SIMULATION_NUMBER

    levels = {v: k for k, v in SIMULATION_NUMBER.items()}
    ratios = []
    for sim in r.simulations:
        k, ma, mf = levels[sim]
        if k != "experimental":
            continue
        other = SIMULATION_NUMBER.get(("orthogonal", ma, mf))
        if other in r.simulations:
            ratios.append(
                (f"sim {sim} / sim {other} ({ma}, {mf})",)
                + tuple(_fmt(med[(sim, p)] / med[(other, p)], "{:.2f}") for p in r.postures)
            )
    if ratios:
        out.append(
            Table(
                ("experimental / orthogonal kinematics",) + tuple(r.postures),
                tuple(ratios),
                caption="Ratio of median set volumes, cells that differ only in the kinematics",
            )
        )
    return out


def _maps(b, d: Path) -> list:
    r = b.res
    mp = _columns(d / MAP_FILE)
    samples = _columns(
        d.joinpath("samples.parquet"),
        ["simulation", "posture", "direction", "certified", "force_x_N", "force_y_N", "force_z_N"],
    )
    out: list = [
        Text(
            "The maximal force in every direction (the support of the set) over the sphere, like vectormap's "
            "maps: the mean over samples, its SD (the Monte Carlo spread) and the mean within the cone. Circles: "
            "the mean direction of the study's LP optimal forces for each of the five directions."
        )
    ]
    for sim in b.cells:
        for p in r.postures:
            sel = (mp["simulation"] == sim) & (mp["posture"] == p)
            if not sel.any():
                continue
            lon, lat = np.unique(mp["lon_deg"][sel]), np.unique(mp["lat_deg"][sel])
            order = np.lexsort((mp["lon_deg"][sel], mp["lat_deg"][sel]))

            def grid(col, sel=sel, order=order, lon=lon, lat=lat):
                return mp[col][sel][order].reshape(len(lat), len(lon))

            marks = []
            for dn in r.directions:
                s = (
                    (samples["simulation"] == sim)
                    & (samples["posture"] == p)
                    & (samples["direction"] == dn)
                    & samples["certified"].astype(bool)
                )
                if s.any():
                    v = np.array([samples[f"force_{a}_N"][s].mean() for a in "xyz"])
                    lo, la = vectors_to_lonlat(v)
                    marks.append(ff.MapMark(f"{dn} {np.linalg.norm(v):.0f} N", float(lo), float(la)))
            n = int(mp["n_samples"][sel][0])
            panels = [
                ff.MapPanel(f"mean maximal force over {n} samples", grid("support_mean_N")),
                ff.MapPanel("its SD over the samples", grid("support_sd_N"), "SD (N)"),
                ff.MapPanel("mean maximal force within the cone", grid("cone_mean_N")),
            ]
            out.append(
                b.figure(
                    f"forceset_map_sim{sim}_{p}",
                    lambda lon=lon, lat=lat, panels=panels, marks=marks, sim=sim, p=p: ff.force_map_figure(
                        lon,
                        lat,
                        panels,
                        marks,
                        f"Maximal tip force over all directions, {cell_label(sim)}, {p} pinch",
                        shared_scale=False,
                    ),
                    f"Directional-max map, {cell_label(sim)}, {p} pinch: the maximal force (N) in each direction of the grid "
                    "(longitude from palmar toward ulnar, latitude toward proximal), mean and SD over the samples, and the mean "
                    "within the cone; circles: the five LP optimal forces' mean directions and magnitudes.",
                    f"Latitude/longitude maps of maximal force, {cell_label(sim)}, {p}",
                )
            )
    return out


def _lp_on_sets(b, d: Path, fs: dict) -> list:
    r = b.res
    s = _columns(d / "samples.parquet", ["simulation", "posture", "direction", "sample", "force_N", "certified"])
    ok = fs["status"] == "ok"
    rows, far_rows = [], []
    worst, worst_scale, n_both, n_close = 0.0, math.nan, 0, 0
    for sim in r.simulations:
        for p in r.postures:
            f_sel = (fs["simulation"] == sim) & (fs["posture"] == p)
            idx = fs["sample"][f_sel]
            lp_best = []
            for dn in r.directions:
                sel = (
                    (s["simulation"] == sim)
                    & (s["posture"] == p)
                    & (s["direction"] == dn)
                    & s["certified"].astype(bool)
                )
                lp = np.full(idx.size, np.nan)
                pos = np.searchsorted(idx, s["sample"][sel])
                lp[pos] = s["force_N"][sel]
                cone = fs[f"cone_max_{dn}_N"][f_sel]
                sup = fs[f"support_{SEED_FIXED_NAME[dn]}_N"][f_sel]
                both = np.isfinite(lp) & np.isfinite(cone) & ok[f_sel]
                rel = np.abs(lp[both] - cone[both]) / np.maximum(1.0, np.abs(lp[both]))
                diff = float(rel.max()) if rel.size else math.nan
                n_both += rel.size
                n_close += int((rel <= 1e-6).sum())
                if rel.size and diff > worst:
                    worst, worst_scale = diff, float(fs["scale_N"][f_sel][both][int(np.argmax(rel))])
                m_lp, m_sup = float(np.nanmean(lp)), float(np.nanmean(sup[ok[f_sel]]))
                lp_best.append(m_lp)
                rows.append(
                    (
                        str(sim),
                        p,
                        dn,
                        _fmt(m_lp),
                        _fmt(float(np.nanmean(cone[both])) if both.any() else math.nan),
                        _fmt(diff, "{:.1e}"),
                        _fmt(m_sup),
                        _fmt(m_lp / m_sup if m_sup else math.nan, "{:.2f}"),
                    )
                )
            far = fs["max_force_any_N"][f_sel & ok]
            share = fs["seed_hull_share"][f_sel & ok]
            far_rows.append(
                (
                    str(sim),
                    p,
                    _fmt(float(np.mean(far)) if far.size else math.nan),
                    _fmt(max(lp_best) if lp_best else math.nan),
                    _fmt(float(np.nanmedian(share)) * 100 if np.isfinite(share).any() else math.nan, "{:.1f} %"),
                )
            )
    named = [n for n in FIXED_NAMES if n in SEED_FIXED_NAME.values()]
    return [
        Text(
            "How the five-direction LP maxima sit on the sets. Per sample, the set's largest force within the cone is the "
            f"study's LP optimum: {n_close} of {n_both} certified LP answers agree with it within 1e-6 (relative); the "
            f"largest difference, {worst:.1e}, is at a sample whose force columns sum to {_fmt(worst_scale, '{:,.0f}')} N "
            "(J_s near singular: the LP's certificate is relative to that scale, docs/forcesets.md). A study whose problem "
            "limits other tip torques than the option's would differ everywhere. The support is the largest force along the "
            f"direction with no cone (the `support_` columns {', '.join(named)}); the last column is the share of it the "
            "LP reaches."
        ),
        Table(
            (
                "sim",
                "posture",
                "direction",
                "LP mean (N)",
                "set, within the cone (N)",
                "max relative difference",
                "support mean (N)",
                "LP / support",
            ),
            tuple(rows),
            caption="The five LP maxima on the sets",
        ),
        Table(
            (
                "sim",
                "posture",
                "largest force in any direction, mean (N)",
                "largest of the five LP means (N)",
                "hull of the origin and the five LP forces, median share of the set's volume",
            ),
            tuple(far_rows),
            caption="What the five directions miss",
        ),
    ]
