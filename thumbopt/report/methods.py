"""Solution methods compared on the same samples: figures, the report section, and the files of
``thumbopt study compare DIR [DIR...] -o OUT`` (:func:`write_comparison`).

The numbers come from :class:`thumbopt.study.compare.Comparison` (stored results, no solver
imports); this module draws and writes them:

- :func:`activation_patterns_figure`: per cell, the mean activation of each muscle (x) per method
  (bars side by side) over the samples every method certifies, one panel per direction (rows)
  and posture (columns);
- :func:`differences_figure`: the distribution over samples of (left) the relative objective
  difference of every pair of methods that solve the same problem, on a log scale with the
  1e-6 agreement line, and (right) the RMS activation difference of every method from the first
  (the method Table 3 is about);
- :func:`methods_blocks`: the report's "Solution methods" section;
- :func:`write_comparison`: OUT/compare.csv, OUT/methods.csv, OUT/comparison.json and
  OUT/figures/*.png, *.svg, each written atomically.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib.figure import Figure

from thumbopt.report import style as st
from thumbopt.report.document import Table, Text
from thumbopt.study.analysis import write_csv
from thumbopt.study.compare import TIMING_COLUMNS, Comparison

#: Colours of the methods, in order (Okabe-Ito without black; cycled, with hatching, beyond seven).
METHOD_COLOURS = tuple(v for k, v in st.OKABE_ITO.items() if k != "black")
HATCHES = ("", "//", "..", "xx")
#: The agreement line of the objective differences (the certificate's tolerance).
AGREEMENT = 1e-6
#: Horizontal box plots: ``orientation`` from matplotlib 3.10 (``vert`` is deprecated there), ``vert`` before.
HORIZONTAL = (
    {"orientation": "horizontal"}
    if tuple(int(x) for x in matplotlib.__version__.split(".")[:2]) >= (3, 10)
    else {"vert": False}
)
#: Files of a comparison directory (a directory holding ``comparison.json`` may be rewritten).
COMPARE_FILES = ("compare.csv", "methods.csv", "comparison.json")


def _style_of(i: int) -> dict[str, Any]:
    return {
        "color": METHOD_COLOURS[i % len(METHOD_COLOURS)],
        "hatch": HATCHES[(i // len(METHOD_COLOURS)) % len(HATCHES)],
        "edgecolor": "white",
        "linewidth": 0.3,
    }


def _short(label: str, n: int = 42) -> str:
    return label if len(label) <= n else label[: n - 1] + "…"


def activation_patterns_figure(cmp: Comparison, simulation: int) -> Figure:
    """Mean activation per muscle of every method, side by side, per direction and posture (one cell)."""
    postures = [p for p in cmp.postures if any(g[0] == simulation and g[1] == p for g in cmp.groups())]
    directions = [d for d in cmp.directions if any(g[0] == simulation and g[2] == d for g in cmp.groups())]
    labels = cmp.labels
    n_m = len(cmp.muscles)
    with st.style():
        legend_rows = -(-len(labels) // 3)
        height = 1.9 * max(1, len(directions)) + 0.6 + 0.22 * legend_rows
        # fixed placement: constrained layout costs seconds on a grid of bar charts
        fig = st.new_figure(6.2 * max(1, len(postures)), height, layout=None)
        fig.subplots_adjust(
            left=0.07,
            right=0.99,
            top=1 - 0.3 / height,
            bottom=(0.45 + 0.22 * legend_rows) / height,
            hspace=0.45,
            wspace=0.06,
        )
        axes = fig.subplots(max(1, len(directions)), max(1, len(postures)), squeeze=False, sharex=True, sharey=True)
        x = np.arange(n_m)
        w = 0.84 / max(1, len(labels))
        for i, d in enumerate(directions):
            for j, p in enumerate(postures):
                ax = axes[i, j]
                means, n = cmp.mean_activations(simulation, p, d)
                for k, label in enumerate(labels):
                    ax.bar(x - 0.42 + (k + 0.5) * w, np.nan_to_num(means[k]), w, label=_short(label), **_style_of(k))
                ax.set_ylim(0, 1.0)
                ax.set_title(f"{p} pinch, {d} (n = {n} samples every method certifies)")
                if j == 0:
                    ax.set_ylabel("mean activation")
                ax.set_xticks(x, cmp.muscles)
        handles, names = axes[0, 0].get_legend_handles_labels()
        fig.legend(handles, names, loc="lower center", ncol=min(3, len(labels)), frameon=False)
    return fig


def differences_figure(cmp: Comparison) -> Figure:
    """Distributions over samples certified by both: relative objective differences of the pairs
    that solve the same problem (log scale), RMS activation differences from the first method."""
    labels = cmp.labels
    same = [(a, b) for i, a in enumerate(labels) for b in labels[i + 1 :] if cmp.info(a).problem == cmp.info(b).problem]
    base = cmp.primary or labels[0]
    others = [b for b in labels if b != base]
    with st.style():
        n_obj, n_act = max(len(same), 1), max(len(others), 1)
        fig = st.new_figure(10.0, 2.0 + 0.36 * (n_obj + n_act))
        ax_obj, ax_act = fig.subplots(2, 1, height_ratios=[n_obj + 1.2, n_act + 1.2])
        floor = 1e-17
        if same:
            data = [np.maximum(cmp.differences(a, b)["objective_rel"], floor) for a, b in same]
            _boxes(ax_obj, data, [f"{_short(a, 30)} vs {_short(b, 30)}" for a, b in same])
            ax_obj.set_xscale("log")
            ax_obj.axvline(AGREEMENT, color=st.FAIL, linestyle="--", linewidth=1.0)
            ax_obj.text(
                AGREEMENT, 1.0, " 1e-6", transform=ax_obj.get_xaxis_transform(), color=st.FAIL, fontsize=8, va="bottom"
            )
            ax_obj.set_xlabel(f"relative objective difference (dimensionless; a difference of 0 is shown at {floor:g})")
        else:
            ax_obj.text(
                0.5, 0.5, "no two methods solve the same problem", ha="center", va="center", transform=ax_obj.transAxes
            )
            ax_obj.set_axis_off()
        ax_obj.set_title("the same problem, different solvers: objectives")
        if others:
            data = [cmp.differences(base, b)["activation_rms"] for b in others]
            _boxes(ax_act, data, [_short(b, 40) for b in others])
            ax_act.set_xlabel("RMS activation difference (fraction of maximal force)")
        else:
            ax_act.set_axis_off()
        ax_act.set_title(f"activation patterns against {_short(base, 50)}")
    return fig


def _boxes(ax, data: list[np.ndarray], names: list[str]) -> None:
    """Horizontal boxes (quartiles, whiskers at the 1st and 99th percentiles) with each maximum as a dot."""
    pos = np.arange(len(data))[::-1]
    shown = [d if d.size else np.array([np.nan]) for d in data]
    ax.boxplot(
        shown,
        positions=pos,
        **HORIZONTAL,
        whis=(1, 99),
        showfliers=False,
        widths=0.6,
        medianprops={"color": st.OURS},
        boxprops={"color": "#333333"},
    )
    for y, d in zip(pos, data, strict=True):
        if d.size:
            ax.plot([np.nanmax(d)], [y], "o", color=st.FAIL, markersize=3)
    ax.set_yticks(pos, names)
    ax.grid(axis="x", color="#dddddd", linewidth=0.6)


# --------------------------------------------------------------------------------------- tables
def _f(v, fmt: str = "{:.3g}") -> str:
    return "-" if v is None or (isinstance(v, float) and (math.isnan(v) or math.isinf(v))) else fmt.format(v)


def timing_rows(cmp: Comparison) -> tuple[tuple[str, ...], ...]:
    rows = []
    for t in cmp.timings():
        note = ", ".join(
            x
            for x in (
                "first-order method" if t["first_order"] else "",
                "Table 3" if t["method"] == cmp.primary else "",
                "reference only" if t["role"] == "reference" else "",
            )
            if x
        )
        rows.append(
            (
                f"`{t['method']}`",
                t["kind"],
                f"{t['problems']}",
                _f(1e6 * t["seconds_per_problem"], "{:.0f}"),
                _f(t["problems_per_second"], "{:,.0f}"),
                f"{100 * t['certified_share']:.2f} %",
                str(t["n_not_certified"]),
                t["statuses"],
                _f(t["target_max_rel_error"], "{:.1e}"),
                note or "-",
            )
        )
    return tuple(rows)


TIMING_HEADER = (
    "method",
    "kind",
    "problems",
    "µs per problem",
    "problems/s",
    "certified",
    "not certified",
    "statuses",
    "target miss (max rel.)",
    "note",
)
PAIR_HEADER = (
    "method a",
    "method b",
    "both certified",
    "objective max rel. diff",
    "force max rel. diff",
    "activation RMS diff",
)


def pair_rows(cmp: Comparison) -> tuple[tuple[str, ...], ...]:
    return tuple(
        (
            f"`{r['method_a']}`",
            f"`{r['method_b']}`",
            f"{r['n_both_certified']} of {r['n_samples']}",
            _f(r["objective_max_rel_diff"], "{:.1e}") if r["same_problem"] else "(different problems)",
            _f(r["force_max_rel_diff"], "{:.1e}"),
            _f(r["activation_rms_diff"], "{:.3f}"),
        )
        for r in cmp.pair_summary()
    )


def methods_blocks(
    labels: tuple[str, ...],
    comparison: Callable[[], Comparison],
    figure: Callable[[str, Callable[[], Figure], str, str], Any],
    cells: tuple[int, ...],
) -> list:
    """The blocks of the report's "Solution methods" section: ``labels``, the study's methods;
    ``comparison`` makes their :class:`Comparison` (asked only with several methods); ``figure``:
    the report's isolated figure builder."""
    if len(labels) == 1:
        return [
            Text(
                f"One method: `{labels[0]}` solved every sample. A study spec with several "
                "`[[methods]]` (e.g. `studies/methods.toml`) solves each on the same samples; this section then "
                "compares them (docs/study.md)."
            )
        ]
    cmp = comparison()
    blocks: list = [
        Text(
            f"{len(cmp.labels)} methods solved the same samples (each sample's parameters are drawn once per cell "
            f"and posture). The summaries, Table 3 and the factor effects above are about `{cmp.primary}` (the first "
            "maximal-force method). A problem with a fraction target is solved at that fraction of the same sample's "
            "maximal force in the same direction, from its reference method's answer. Seconds are the study's solve "
            "times on the machine in the manifest; only answers thumbopt certifies count as certified."
        ),
        Table(
            TIMING_HEADER,
            timing_rows(cmp),
            caption="Methods: speed and certification (a first-order method's "
            "uncertified answers are counted, not hidden)",
        ),
        Table(
            PAIR_HEADER,
            pair_rows(cmp),
            caption="Pairs of methods over every cell, posture and direction, on the "
            "samples both certify (per direction: `thumbopt study compare DIR -o OUT`, compare.csv)",
        ),
        figure(
            "methods_differences",
            lambda: differences_figure(cmp),
            "Distributions over the samples both methods certify: left, the relative objective difference of every "
            "pair of methods that solve the same problem (log scale; dashed: 1e-6); right, the RMS activation "
            f"difference of every method from `{cmp.primary}` (fraction of maximal force). Boxes: quartiles; "
            "whiskers: 1st and 99th percentiles; dots: the largest.",
            "Box plots of per-sample differences between methods",
        ),
    ]
    sims = sorted({g[0] for g in cmp.groups()})
    for sim in [c for c in cells if c in sims] or sims[:1]:
        blocks.append(
            figure(
                f"methods_activations_sim{sim}",
                partial(activation_patterns_figure, cmp, sim),
                f"Muscle activation patterns by method, sim {sim}: mean activation (fraction of maximal "
                "force) of each muscle over the samples every method certifies (n in each panel), per "
                "direction (rows) and posture (columns).",
                f"Grouped bar charts of mean activations per method, sim {sim}",
            )
        )
    return blocks


# ---------------------------------------------------------------------------------------- files
def write_comparison(cmp: Comparison, out_dir: str | Path) -> list[Path]:
    """Write OUT/compare.csv, methods.csv, comparison.json and figures/*.png, *.svg (atomically);
    return the paths written."""
    from thumbopt.files import atomic_write_bytes, atomic_write_text

    out = Path(out_dir)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    written = []
    for name, rows, columns in (
        ("compare.csv", cmp.pairs(), cmp.pair_columns()),
        ("methods.csv", cmp.timings(), TIMING_COLUMNS),
    ):
        atomic_write_text(out / name, write_csv(rows, columns))
        written.append(out / name)
    figures: dict[str, Callable[[], Figure]] = {"differences": partial(differences_figure, cmp)}
    for sim in sorted({g[0] for g in cmp.groups()}):
        figures[f"activation_patterns_sim{sim}"] = partial(activation_patterns_figure, cmp, sim)
    for name, build in figures.items():
        png, svg, _ = st.render(build())
        for ext, data in (("png", png), ("svg", svg)):
            if data is not None:
                atomic_write_bytes(out / "figures" / f"{name}.{ext}", data)
                written.append(out / "figures" / f"{name}.{ext}")
    record = {
        "format": "thumbopt-study-compare-1",
        "directories": list(cmp.directories),
        "sampling_fingerprint": cmp.sampling_fingerprint,
        "primary": cmp.primary,
        "methods": [m.__dict__ for m in cmp.methods],
        "pairs": cmp.pair_summary(),
        "files": [str(p.relative_to(out)) for p in written],
    }
    atomic_write_text(out / "comparison.json", json.dumps(record, indent=2, default=float))
    written.append(out / "comparison.json")
    return written
