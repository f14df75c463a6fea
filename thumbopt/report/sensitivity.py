"""The report of a stored sensitivity run (``thumbopt sensitivity report DIR``), never a rerun.

Reads ``sobol.csv`` (or ``morris.csv``), ``convergence.csv``, ``by_kind.csv`` (Sobol) and
``manifest.json``; builds the same document model as the study report (each section and figure
on its own, a failing one reported in the page) and writes ``DIR/report/report.html``,
``report.md`` and ``figures/``:

- bar charts of S1 and ST with their intervals per direction, one figure per posture (Morris:
  mu* with its interval, and sigma);
- the top groups per posture and direction; the sums by kind (Sobol: sum of S1, a lower bound of
  the kind's own first-order index; sum of ST, an upper bound of its total index);
- the convergence check: the indices of the top groups at N/4, N/2 and N;
- the consistency checks (ST >= S1, sum of S1 <= 1, within the intervals), certification and
  the manifest (versions, machine, timings, sampling, assumptions).

It imports the report's document model and style, never the solver or problem layers.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from thumbopt.errors import ResultsError
from thumbopt.report import style as st
from thumbopt.report.content import _Builder, _f, _pm
from thumbopt.report.document import Bullets, Report, Table, Text
from thumbopt.report.results import _read_json

KIND_LABELS = {
    "joint_angles": "joint angles",
    "moment_arms": "moment arms",
    "max_forces": "maximal forces",
    "extensor_hood": "extensor hood",
    "bone_lengths": "bone lengths",
}
#: The seed's sensitivity factors that are sampled within a cell (kinematics is a model choice).
SEED_FACTOR_KINDS = ("moment_arms", "max_forces")


@dataclass(frozen=True)
class StoredSensitivity:
    """A sensitivity results directory: its manifest and index tables (floats parsed)."""

    directory: Path
    manifest: dict[str, Any]
    rows: tuple[dict, ...]
    convergence: tuple[dict, ...]
    by_kind: tuple[dict, ...]

    @property
    def method(self) -> str:
        return self.manifest["method"]

    @property
    def spec(self) -> dict:
        return self.manifest.get("spec") or {}

    @property
    def postures(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(r["posture"] for r in self.rows))

    @property
    def directions(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(r["direction"] for r in self.rows))

    @property
    def key(self) -> str:
        return "ST" if self.method == "sobol" else "mu_star"

    def select(self, posture: str, direction: str, rows=None) -> list[dict]:
        return [
            r for r in (self.rows if rows is None else rows) if r["posture"] == posture and r["direction"] == direction
        ]


def _read_rows(path: Path, numeric: tuple[str, ...]) -> tuple[dict, ...]:
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as exc:
        raise ResultsError(f"cannot read the file ({exc.strerror})", file=str(path)) from None
    out = []
    for i, r in enumerate(rows, 2):
        try:
            out.append({k: (float(v) if k in numeric else v) for k, v in r.items()})
        except (TypeError, ValueError):
            raise ResultsError(
                f"line {i}: a number column holds {r}", file=str(path), accepted=", ".join(numeric)
            ) from None
    if not out:
        raise ResultsError("no rows", file=str(path))
    missing = [c for c in numeric if c not in out[0]]
    if missing:
        raise ResultsError(f"missing column {missing[0]!r}", file=str(path), accepted=", ".join(numeric))
    return tuple(out)


def load_sensitivity_results(directory: str | Path) -> StoredSensitivity:
    """Read a directory written by ``thumbopt sensitivity run``; ResultsError names what is missing."""
    d = Path(directory)
    if not d.is_dir():
        raise ResultsError(
            "no such results directory", file=str(d), accepted="a directory written by thumbopt sensitivity run"
        )
    if not (d / "manifest.json").is_file():
        raise ResultsError(
            "missing manifest.json: not a complete sensitivity results directory",
            file=str(d),
            accepted="samples.parquet, sobol.csv or morris.csv, convergence.csv, manifest.json",
        )
    m = _read_json(d / "manifest.json")
    if not isinstance(m, dict) or m.get("format") != "thumbopt-sensitivity-manifest-1":
        raise ResultsError(
            "not the manifest of a sensitivity run",
            file=str(d / "manifest.json"),
            key="format",
            accepted="thumbopt-sensitivity-manifest-1",
        )
    method = m.get("method")
    cols = ("S1", "S1_conf", "ST", "ST_conf") if method == "sobol" else ("mu", "mu_star", "mu_star_conf", "sigma")
    for name in (f"{method}.csv", "convergence.csv"):
        if not (d / name).is_file():
            raise ResultsError(f"missing {name}", file=str(d / name))
    rows = _read_rows(d / f"{method}.csv", cols)
    conv = _read_rows(d / "convergence.csv", ("samples",) + cols)
    kinds = _read_rows(d / "by_kind.csv", ("groups", "sum_S1", "sum_ST")) if method == "sobol" else ()
    return StoredSensitivity(d, m, rows, conv, kinds)


# ---------------------------------------------------------------------------------------- figures
def _group_order(res: StoredSensitivity, posture: str) -> list[str]:
    return list(
        (res.manifest.get("groups") or {}).get(posture)
        or dict.fromkeys(r["parameter"] for r in res.rows if r["posture"] == posture)
    )


def _column(rows: dict[str, dict], groups: list[str], key: str) -> np.ndarray:
    """(len(groups),) ``key`` of each group's row in ``rows`` (by parameter), NaN where a group has none."""
    return np.array([rows[g][key] if g in rows else np.nan for g in groups])


def indices_figure(res: StoredSensitivity, posture: str) -> Figure:
    """Horizontal bars per group, one panel per direction: S1 and ST (Sobol) or mu* and sigma (Morris)."""
    groups = _group_order(res, posture)
    dirs = res.directions
    y = np.arange(len(groups))
    sobol = res.method == "sobol"
    with st.style():
        fig = st.new_figure(2.3 * len(dirs) + 2.4, 1.2 + 0.2 * len(groups))
        axes = fig.subplots(1, len(dirs), sharey=True, squeeze=False)[0]
        for ax, d in zip(axes, dirs, strict=True):
            get = partial(_column, {r["parameter"]: r for r in res.select(posture, d)}, groups)
            h = 0.4
            err = {"ecolor": "#333333", "capsize": 1.5, "error_kw": {"elinewidth": 0.7}}
            if sobol:
                ax.barh(
                    y - h / 2,
                    get("S1"),
                    h,
                    xerr=get("S1_conf"),
                    color=st.OKABE_ITO["sky_blue"],
                    label="S1 (first order) ± 95 % CI",
                    **err,
                )
                ax.barh(
                    y + h / 2,
                    get("ST"),
                    h,
                    xerr=get("ST_conf"),
                    color=st.OKABE_ITO["vermillion"],
                    label="ST (total) ± 95 % CI",
                    **err,
                )
                ax.axvline(0, color="#555555", lw=0.6)
                ax.set_xlim(-0.1, 1.0)
                ax.set_xlabel("index (share of variance)")
            else:
                ax.barh(
                    y,
                    get("mu_star"),
                    2 * h,
                    xerr=get("mu_star_conf"),
                    color=st.OKABE_ITO["blue"],
                    label="mu* ± 95 % CI",
                    **err,
                )
                ax.plot(get("sigma"), y, "o", ms=3, color=st.OKABE_ITO["orange"], label="sigma")
                ax.set_xlabel("elementary effect (N)")
            ax.set_title(d)
            ax.grid(axis="x", color="#dddddd", lw=0.6)
        axes[0].set_yticks(y, groups, fontsize=8)
        axes[0].invert_yaxis()
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncol=3, frameon=False)
        fig.suptitle(f"{'Sobol’ indices' if sobol else 'Morris screening'} of thumb-tip force, {posture} pinch")
    return fig


def convergence_figure(res: StoredSensitivity, posture: str, k: int = 3) -> Figure:
    """The index of each direction's top k groups (at N) against the base-sample count, with intervals."""
    key = res.key
    dirs = res.directions
    counts = sorted({int(r["samples"]) for r in res.convergence})
    colours = list(st.OKABE_ITO.values())[1:]
    with st.style():
        fig = st.new_figure(2.3 * len(dirs) + 0.8, 4.0)
        axes = fig.subplots(1, len(dirs), sharey=res.method == "sobol", squeeze=False)[0]
        for ax, d in zip(axes, dirs, strict=True):
            top = sorted(res.select(posture, d), key=lambda r: -r[key])[:k]
            for c, t in zip(colours, top, strict=False):  # more colours than lines
                pts = sorted(
                    (int(r["samples"]), r[key], r[f"{key}_conf"])
                    for r in res.convergence
                    if r["posture"] == posture and r["direction"] == d and r["parameter"] == t["parameter"]
                )
                n, v, e = (np.array(z, dtype=float) for z in zip(*pts, strict=True))
                ax.errorbar(n, v, yerr=e, marker="o", ms=3, capsize=2, color=c, label=t["parameter"])
            ax.set_xscale("log", base=2)
            ax.set_xticks(counts, [str(c) for c in counts])
            ax.set_title(d)
            ax.set_xlabel("base samples" if res.method == "sobol" else "trajectories")
            ax.legend(fontsize=7, frameon=False, loc="upper center", bbox_to_anchor=(0.5, -0.22))
        axes[0].set_ylabel("ST" if res.method == "sobol" else "mu* (N)")
        fig.suptitle(f"Convergence, {posture} pinch: the top groups' indices at N/4, N/2, N")
    return fig


# ---------------------------------------------------------------------------------------- content
class _SensitivityBuilder(_Builder):
    """The study report's builder (section and figure isolation, manifest sections) on a
    :class:`StoredSensitivity`: the inherited parts read only its manifest and directory, which
    it has as a :class:`StoredResults` has them (hence the two ignores)."""

    res: StoredSensitivity  # type: ignore[assignment]

    def __init__(self, res: StoredSensitivity, strict: bool) -> None:
        super().__init__(res, (), (), strict)  # type: ignore[arg-type]

    def overview(self) -> list:
        r, m = self.res, self.res.manifest
        d = m.get("design") or {}
        s = d.get("settings") or {}
        cert = m.get("certification") or {}
        dropped = sum(int(v.get("dropped", 0)) for v in cert.values())
        blocks = sum(int(v.get("blocks", 0)) for v in cert.values())
        ev = m.get("evaluator") or {}
        groups = m.get("groups") or {}
        rows = [
            ("spec", f"`{r.spec.get('path', '?')}` (fingerprint `{m.get('fingerprint', '?')}`)"),
            ("cell", f"{ev.get('cell', '?')} (seed Table 3 simulation {ev.get('simulation', '?')})"),
            (
                "method",
                f"{r.method}: {d.get('base_count', '?')} {'base samples' if r.method == 'sobol' else 'trajectories'}, "
                f"seed {s.get('seed', '?')}, grouping {s.get('grouping', '?')}, bootstrap {s.get('bootstrap', '?')} "
                f"resamples, {100 * float(s.get('confidence', 0.95)):g} % intervals",
            ),
            ("groups", "; ".join(f"{p}: {len(g)}" for p, g in groups.items())),
            (
                "design rows",
                "; ".join(f"{p}: {n}" for p, n in (d.get("rows_per_posture") or {}).items())
                + f" (each solved in {len(r.directions)} directions)",
            ),
            (
                "sampling",
                f"{ev.get('distribution', '?')} distributions, joint angles out of range: "
                f"{ev.get('truncation', '?')}; varied: {', '.join(ev.get('vary', []))}"
                + (
                    f"; extensor-hood fractions uniform over nominal × (1 ± {ev['extensor_hood_half_width']:g})"
                    if ev.get("extensor_hood_half_width")
                    else ""
                ),
            ),
            ("problem, solver", f"`{Path(str(ev.get('problem', '?'))).name}`, `{ev.get('solver', '?')}`"),
            (
                "certification",
                f"{blocks - dropped} of {blocks} (posture, direction, block) sets kept; {dropped} dropped "
                "for an uncertified or singular row",
            ),
            (
                "wall time",
                f"{_f((m.get('timings_s') or {}).get('this_run_wall'), '{:.1f}')} s for the design rows (C matrices and LPs), "
                f"{_f((m.get('timings_s') or {}).get('analysis'), '{:.1f}')} s for the indices",
            ),
        ]
        out: list = [Table(("", ""), tuple(rows))]
        if dropped:
            out.append(
                Text(
                    f"{dropped} blocks were dropped: the indices rest on the remaining base samples "
                    "(docs/sensitivity.md, “Certification”).",
                    "warning",
                )
            )
        out.append(
            Text(
                f"Made from the stored results in `{r.directory}` (nothing was rerun); remake it with "
                f"`thumbopt sensitivity report {r.directory}`.",
                "note",
            )
        )
        return out

    def indices(self) -> list:
        r = self.res
        blocks: list = []
        what = (
            (
                "S1 is the share of the force's variance a group explains alone; ST adds every interaction it "
                "takes part in. Bars show the 95 % bootstrap intervals."
            )
            if r.method == "sobol"
            else (
                "mu* is the mean absolute elementary effect of a group (N of force per design step), sigma their SD "
                "(non-linearity and interactions)."
            )
        )
        blocks.append(Text(what))
        for p in r.postures:
            blocks.append(
                self.figure(
                    f"indices_{p}",
                    partial(indices_figure, r, p),
                    f"{'Sobol’ indices' if r.method == 'sobol' else 'Morris screening'}, {p} pinch: "
                    "one panel per force direction, one row per parameter group.",
                    f"Bar charts of sensitivity indices per group, {p} pinch",
                )
            )
        return blocks

    def top(self) -> list:
        r, key = self.res, self.res.key
        rows = []
        for p in r.postures:
            for d in r.directions:
                top = sorted(r.select(p, d), key=lambda x: -x[key])[:3]
                if r.method == "sobol":
                    rows.append(
                        (p, d)
                        + tuple(
                            f"{t['parameter']} ({_pm(t['ST'], t['ST_conf'])}; S1 {_pm(t['S1'], t['S1_conf'])})"
                            for t in top
                        )
                    )
                else:
                    rows.append(
                        (p, d)
                        + tuple(f"{t['parameter']} ({_pm(t['mu_star'], t['mu_star_conf'], '{:.1f}')} N)" for t in top)
                    )
        label = "ST ± CI; S1 ± CI" if r.method == "sobol" else "mu* ± CI"
        return [
            Table(
                ("posture", "direction", "1st", "2nd", "3rd"),
                tuple(rows),
                caption=f"The three groups with the largest {'total index' if r.method == 'sobol' else 'mu*'} "
                f"({label})",
            )
        ]

    def kinds(self) -> list:
        r = self.res
        if r.method != "sobol":
            return [Text("Sums by kind are given for Sobol’ indices only.")]
        rows = []
        kinds = list(dict.fromkeys(k["kind"] for k in r.by_kind))
        for p in r.postures:
            for d in r.directions:
                by = {k["kind"]: k for k in r.by_kind if k["posture"] == p and k["direction"] == d}
                rows.append(
                    (p, d) + tuple(f"{by[k]['sum_S1']:.2f} / {by[k]['sum_ST']:.2f}" if k in by else "-" for k in kinds)
                )
        seed = [k for k in kinds if k in SEED_FACTOR_KINDS]
        return [
            Text(
                "Per kind of parameter: the sum of its groups’ S1 (a lower bound of the kind’s own first-order "
                "index) / the sum of their ST (an upper bound of its total index). The seed’s factors sampled "
                f"within a cell are {', '.join(KIND_LABELS[k] for k in seed)}; the joint axes (kinematics) are a "
                "model choice between cells and cannot appear here."
            ),
            Table(
                ("posture", "direction") + tuple(KIND_LABELS.get(k, k) for k in kinds),
                tuple(rows),
                caption="Sum of S1 / sum of ST per kind",
            ),
        ]

    def convergence(self) -> list:
        r, key = self.res, self.res.key
        counts = sorted({int(x["samples"]) for x in r.convergence})
        blocks: list = [
            Text(
                f"The indices recomputed on the first {', '.join(map(str, counts))} base samples (the "
                "first blocks of a Sobol’ sequence of 2^m points are themselves a balanced design)."
            )
        ]
        for p in r.postures:
            blocks.append(
                self.figure(
                    f"convergence_{p}",
                    partial(convergence_figure, r, p),
                    f"Convergence, {p} pinch: {key} of each direction's top three groups (at the "
                    "full N) against the number of base samples, with 95 % intervals.",
                    f"Convergence of the top groups' indices, {p} pinch",
                )
            )
        half, full = (counts[-2], counts[-1]) if len(counts) > 1 else (counts[-1], counts[-1])
        rows, same_top = [], 0
        for p in r.postures:
            for d in r.directions:
                a = {x["parameter"]: x for x in r.select(p, d, r.convergence) if int(x["samples"]) == half}
                b = {x["parameter"]: x for x in r.select(p, d, r.convergence) if int(x["samples"]) == full}
                ta, tb = max(a.values(), key=lambda x: x[key]), max(b.values(), key=lambda x: x[key])
                same_top += ta["parameter"] == tb["parameter"]
                dmax = max(abs(b[g][key] - a[g][key]) for g in b if g in a)
                rows.append((p, d, tb["parameter"], "yes" if ta["parameter"] == tb["parameter"] else "no", _f(dmax)))
        blocks.append(
            Table(
                (
                    "posture",
                    "direction",
                    f"top group at N = {full}",
                    f"same top at N = {half}",
                    f"max |Δ{key}| N/2 → N",
                ),
                tuple(rows),
                caption=f"Top group at N/2 and N: the same in {same_top} of {len(rows)}",
            )
        )
        return blocks

    def checks(self) -> list:
        r, m = self.res, self.res.manifest
        if r.method != "sobol":
            return [Text("Consistency checks apply to Sobol’ indices.")]
        checks, moments, cert = m.get("checks") or {}, m.get("output_moments") or {}, m.get("certification") or {}
        rows = []
        bad = 0
        for k, c in checks.items():
            ok = bool(c.get("sum_S1_ok")) and bool(c.get("ST_ge_S1_ok"))
            bad += not ok
            mo = moments.get(k) or {}
            low = min(c.get("interval_gap") or [float("nan")])
            rows.append(
                (
                    *k.split(" ", 1),
                    _pm(c.get("sum_S1"), c.get("sum_S1_conf")),
                    _f(low),
                    "yes" if ok else "NO",
                    f"{cert.get(k, {}).get('kept', '?')}/{cert.get(k, {}).get('blocks', '?')}",
                    _pm(mo.get("mean"), mo.get("sd"), "{:.1f}"),
                    _f(mo.get("cv")),
                )
            )
        out: list = [
            Text(
                "ST ≥ S1 within the intervals (for every group, the upper end of ST’s interval is at least the "
                "lower end of S1’s) and the S1 of a direction sum to at most 1 within the interval of the sum."
            ),
            Table(
                (
                    "posture",
                    "direction",
                    "sum S1 ± CI",
                    "min interval gap",
                    "consistent",
                    "blocks kept",
                    "force mean ± SD (N)",
                    "CV",
                ),
                tuple(rows),
                caption="Consistency and the force's spread",
            ),
        ]
        out.append(
            Text(
                f"{len(rows) - bad} of {len(rows)} (posture, direction) pass both checks.",
                "note" if not bad else "warning",
            )
        )
        return out

    def reading(self) -> list:
        r = self.res
        if r.method != "sobol":
            return [Text("See the Sobol’ run for the variance decomposition.")]
        items = []
        for p in r.postures:
            for d in r.directions:
                top = sorted(r.select(p, d), key=lambda x: -x["ST"])[:2]
                by = {k["kind"]: k for k in r.by_kind if k["posture"] == p and k["direction"] == d}
                lead = max(by.values(), key=lambda k: k["sum_ST"]) if by else None
                items.append(
                    f"{p} {d}: {top[0]['parameter']} (ST {top[0]['ST']:.2f}), then {top[1]['parameter']} "
                    f"(ST {top[1]['ST']:.2f}); by kind, {KIND_LABELS.get(lead['kind'], lead['kind'])} lead "
                    f"(sum ST {lead['sum_ST']:.2f})"
                    if lead
                    else f"{p} {d}: {top[0]['parameter']}"
                )
        return [Bullets(tuple(items))]


def build_sensitivity_report(results: StoredSensitivity | str | Path, *, strict: bool = False) -> Report:
    res = results if isinstance(results, StoredSensitivity) else load_sensitivity_results(results)
    b = _SensitivityBuilder(res, strict)
    sections = [
        b.section("overview", "Sensitivity run", b.overview),
        b.section("indices", "Indices per direction", b.indices),
        b.section("top", "Top parameter groups", b.top),
        b.section("kinds", "By kind of parameter", b.kinds),
        b.section("reading", "Reading", b.reading),
        b.section("convergence", "Convergence (N/4, N/2, N)", b.convergence),
        b.section("checks", "Consistency and certification", b.checks),
        *b.manifest_sections(),
    ]
    sections = b.with_problems_first(b.collect(sections))
    v = (res.manifest.get("versions") or {}).get("thumbopt", "?")
    subtitle = (
        f"thumbopt {v} · {res.method} · {len(res.postures)} posture(s) × {len(res.directions)} directions · "
        f"results: `{res.directory}`"
    )
    return Report(
        title=f"Sensitivity report: {res.manifest.get('study', '?')}",
        subtitle=subtitle,
        sections=tuple(sections),
        figures=dict(b.figures),
        problems=tuple(b.problems),
    )


def write_sensitivity_report(
    results_dir: str | Path, out_dir: str | Path | None = None, *, strict: bool = False
) -> Path:
    """Write the report of the sensitivity run in ``results_dir``; return the path of report.html."""
    import warnings

    from thumbopt.report import ReportWarning, write_files

    report = build_sensitivity_report(results_dir, strict=strict)
    path = write_files(report, Path(results_dir) / "report" if out_dir is None else out_dir)
    for p in report.problems:
        warnings.warn(f"report {path}: {p}", ReportWarning, stacklevel=2)
    return path
