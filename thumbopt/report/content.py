"""What the report says: sections built from a stored study (:class:`StoredResults`).

:func:`build_report` returns a :class:`~thumbopt.report.document.Report` (sections, rendered
figures, problems). Each section and each figure is built on its own: with ``strict=False``
(what :func:`thumbopt.report.write_report` uses) one that fails becomes a visible warning in
the report and an entry of ``Report.problems``, and the rest of the report is still written;
with ``strict=True`` the exception propagates (tests).

Figures are rendered in a pool of processes (:mod:`thumbopt.report.parallel`) while the next
sections are built, and the path-fit figures are drawn in a worker from the start: a figure that
fails to render is reported like one that fails to build, in the same place.
"""

from __future__ import annotations

import dataclasses
import json
import math
import traceback
from collections import Counter
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
from matplotlib.figure import Figure

from thumbopt.errors import ResultsError
from thumbopt.report import figures as figs
from thumbopt.report.document import Bullets, Details, FigureRef, RenderedFigure, Report, Section, Table, Text
from thumbopt.report.forcesets_section import forcesets_blocks
from thumbopt.report.methods import methods_blocks
from thumbopt.report.parallel import DEFAULT_TIMEOUT_S, FigurePool, FigureTimeout, Rendered
from thumbopt.report.pathfit_hook import PathfitFigures, pathfit_figures
from thumbopt.report.results import StoredResults, cell_label, load_results, read_manifest
from thumbopt.study.analysis import FACTOR_PAIRS, SEED_FACTOR_EFFECTS, factor_effects, published_table3
from thumbopt.study.compare import Comparison, comparison_of, method_infos, sampling_fingerprint_of
from thumbopt.study.spec import SIMULATION_NUMBER

PUBLISHED_LABEL = {
    "wohlman_2013": "Wohlman & Murray 2013",
    "valero_cuevas_2003": "Valero-Cuevas 2003",
    "valero_cuevas_2003_sim2": "Valero-Cuevas 2003 simulation 2",
}
HUMAN_LABEL = {"valero_cuevas_2003": "Valero-Cuevas et al. 2003 (7 nonimpaired subjects)"}
#: What the seed reports for its simulation 1 (Results, first paragraph).
SEED_SIM1 = (
    "its simulation 1 is on average 1.2 times stronger than the human subjects in lateral pinch and "
    "equivalent in strength in opposition pinch; its mean force lies within one SD of the human data in "
    "three of five directions in both postures."
)


#: The path-fit figures as renderings: (name, a function giving PNG, SVG and size or raising, caption).
RenderedPathfit = tuple[tuple[str, Callable[[], Rendered], str], ...]
#: Seconds each figure takes to build and render as PNG for the Wohlman results (400 000 rows;
#: `thumbopt bench report`, docs/report.md), by name prefix: the order in which queued figures
#: start (the costliest first, so that the children end together). Not a limit; a figure not
#: named: 0.3. (``methods_`` and ``forceset_``: estimates; those figures are not in that study.)
FIGURE_COST_S = {
    "convergence_": 0.55,  # (per posture; the grids are one job)
    "fig3_all_cells": 0.65,
    "activations_": 0.4,
    "methods_": 0.6,
    "forceset_": 0.5,
    "pathfit": 0.9,  # (both path-fit figures, one child from the start; 1.3-1.4 s from a model, no pathfit.json)
}


def figure_cost(name: str) -> float:
    """The expected seconds of figure ``name`` (:data:`FIGURE_COST_S`)."""
    return next((v for k, v in FIGURE_COST_S.items() if name.startswith(k)), 0.3)


def _pathfit_rendered(
    manifest: dict, pool: FigurePool | None = None, svg: bool = True, results_dir: Path | None = None
) -> tuple[PathfitFigures, RenderedPathfit]:
    """:func:`pathfit_figures` (without its figures) and its figures rendered: in a child, the whole of
    it; here, each figure through ``pool``."""
    out = pathfit_figures(manifest, results_dir=results_dir)
    pool = pool or FigurePool(1)
    rendered = tuple((name, pool.render(partial(_drawn, fig), svg=svg), caption) for name, fig, caption in out.figures)
    return dataclasses.replace(out, figures=()), rendered


def start_pathfit(
    pool: FigurePool, manifest: dict, svg: bool, results_dir: Path | None = None
) -> Callable[[], Any] | None:
    """The path-fit figures started in a child of ``pool`` (None when it makes none)."""
    return pool.call(_pathfit_rendered, manifest, None, svg, results_dir, cost=figure_cost("pathfit"))


def _isnan(v) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v))


def _f(v, fmt: str = "{:.2f}") -> str:
    return "-" if _isnan(v) else fmt.format(v)


def _pm(m, s, fmt: str = "{:.2f}") -> str:
    if _isnan(m):
        return "-"
    return fmt.format(m) + ("" if _isnan(s) else " ± " + fmt.format(s))


def _pct(v: float) -> str:
    return "-" if _isnan(v) or math.isinf(v) else f"{100 * v:.1f} %"


def _item(rendered: Callable[[], Any], k: int) -> Any:
    """Item ``k`` of a job's result (a job that renders several figures)."""
    return rendered()[k]


def _drawn(fig: Figure) -> Figure:
    """A figure drawn already (the path-fit provider's), as a figure builder's result."""
    return fig


def _failure(what: str, exc: BaseException) -> tuple[str, Text]:
    """(the problem in words, the warning the report shows in place of the part)."""
    last = traceback.format_exception_only(type(exc), exc)[-1].strip()
    msg = f"{what} could not be made: {last}"
    return msg, Text(
        f"This {msg}. The rest of the report is unaffected; `thumbopt --debug report DIR` stops "
        "there with the traceback.",
        "warning",
    )


class _Builder:
    def __init__(
        self,
        res: StoredResults,
        cells: tuple[int, ...],
        compare: tuple[StoredResults, ...],
        strict: bool,
        pool: FigurePool | None = None,
        svg: bool = True,
        pathfit: Callable[[], Any] | None = None,
    ):
        """``svg``: render each figure as SVG too; ``pathfit``: the path-fit figures started already
        (:func:`start_pathfit`), else they are started here."""
        self.res = res
        self.cells = cells
        self.compare = compare
        self.strict = strict
        self.svg = svg
        self.pool = pool or FigurePool(1)
        self.figures: dict[str, RenderedFigure] = {}
        self.problems: list[str] = []
        #: figures being made: (name, rendering, caption, alt, the number of problems before it)
        self._pending: list[tuple[str, Callable[[], Rendered], str, str, int]] = []
        self._methods_cmp: Comparison | None = None
        # drawn beside this process meanwhile
        self._pathfit = pathfit if pathfit is not None else start_pathfit(self.pool, res.manifest, svg, res.directory)

    # -- isolation ------------------------------------------------------------------------------
    def _failed(self, what: str, exc: BaseException) -> Text:
        msg, text = _failure(what, exc)
        self.problems.append(msg)
        return text

    def figure(self, name: str, build: Callable[[], Figure], caption: str, alt: str) -> FigureRef:
        """Start making figure ``name`` (built and rendered beside this process, :mod:`thumbopt.report.parallel`);
        :meth:`collect` puts a warning in its place if it fails."""
        return self._add(name, self.pool.render(build, svg=self.svg, cost=figure_cost(name)), caption, alt)

    def _add(self, name: str, rendered: Callable[[], Rendered], caption: str, alt: str) -> FigureRef:
        self._pending.append((name, rendered, caption, alt, len(self.problems)))
        return FigureRef(name)

    def collect(self, sections: list[Section]) -> list[Section]:
        """Wait for the figures being rendered; ``sections`` with a warning in place of each that failed."""
        failed: dict[str, Text] = {}
        inserted = 0
        for name, rendered, caption, alt, before in self._pending:
            try:
                png, svg, size = rendered()
            except Exception as exc:  # isolated unless strict (see the module docstring)
                if self.strict:
                    raise
                msg, failed[name] = _failure(f"figure `{name}`", exc)
                self.problems.insert(before + inserted, msg)  # where it stood when figures were made in one process
                inserted += 1
                self.figures.pop(name, None)
                continue
            self.figures[name] = RenderedFigure(name, png, svg, size, caption, alt)
        self._pending.clear()
        if not failed:
            return sections
        return [
            Section(
                s.id,
                s.title,
                tuple(failed.get(b.name, b) if isinstance(b, FigureRef) else b for b in s.blocks),
                s.level,
            )
            for s in sections
        ]

    def section(self, sid: str, title: str, build: Callable[[], list], level: int = 2) -> Section:
        try:
            blocks = build()
        except Exception as exc:  # isolated unless strict (see the module docstring)
            if self.strict:
                raise
            blocks = [self._failed(f"section “{title}”", exc)]
        return Section(sid, title, tuple(blocks), level)

    def with_problems_first(self, sections: list[Section]) -> list[Section]:
        """``sections`` with a warning naming every part that failed at the top of the first."""
        if not self.problems:
            return sections
        first = sections[0]
        note = Text(
            f"{len(self.problems)} part(s) of this report could not be made: " + "; ".join(self.problems) + ".",
            "warning",
        )
        return [Section(first.id, first.title, (note,) + first.blocks, first.level), *sections[1:]]

    # -- helpers --------------------------------------------------------------------------------
    @property
    def comparison(self) -> Comparison:
        """Every method of the study on its samples (:mod:`thumbopt.study.compare`), made once."""
        if self._methods_cmp is None:
            self._methods_cmp = comparison_of([(str(self.res.directory), self._all_rows, self.res.manifest)])
        return self._methods_cmp

    @property
    def _all_rows(self) -> pa.Table:
        return self.res.all_methods if self.res.all_methods is not None else self.res.table

    @property
    def method_labels(self) -> tuple[str, ...]:
        """The study's methods as the comparison names them (without making it: a one-method study needs none)."""
        if self._methods_cmp is not None:
            return self._methods_cmp.labels
        return tuple(m.label for m in method_infos(str(self.res.directory), self._all_rows, self.res.manifest))

    @property
    def spec(self) -> dict:
        return self.res.spec

    @property
    def published(self) -> str:
        return self.spec.get("published", "wohlman_2013")

    @property
    def published_label(self) -> str:
        return PUBLISHED_LABEL.get(self.published, "published")

    def task_solvers(self) -> dict[str, str]:
        if self.res.tasks:
            return {k: str(v.get("solver", "?")) for k, v in self.res.tasks.items()}
        name = (self.res.manifest.get("solver") or {}).get("name") or self.spec.get("solver", "?")
        return {k: name for k in (self.res.manifest.get("timings_s") or {}).get("per_task", {})} or {"all": name}

    # -- sections -------------------------------------------------------------------------------
    def overview(self) -> list:
        r, spec, m = self.res, self.spec, self.res.manifest
        cert = r.column("certified").astype(bool)
        codes, words = r.codes("status")  # (words in the order of first appearance, as Counter counts them)
        status = Counter(dict(zip(map(str, words), np.bincount(codes, minlength=len(words)).tolist(), strict=True)))
        n = cert.size
        blocks: list = []
        if spec.get("description"):
            blocks.append(Text(spec["description"]))
        solvers = sorted(set(self.task_solvers().values()))
        rows = [
            ("study spec", f"`{spec.get('path', '?')}` (fingerprint `{m.get('fingerprint', '?')}`)"),
            ("cells", ", ".join(cell_label(s) for s in r.simulations)),
            ("samples", f"{spec.get('samples', '?')} per cell and posture (seed {spec.get('seed', '?')})"),
            ("postures, directions", f"{', '.join(r.postures)}; {', '.join(r.directions)}"),
            ("problem", f"`{Path(str(spec.get('problem', '?'))).name}`"),
            ("solver", ", ".join(f"`{s}`" for s in solvers)),
            *(
                (
                    (
                        "methods",
                        f"{len(self.method_labels)} on the same samples (section “Solution methods”); the "
                        f"sections before it are about `{r.method}`",
                    ),
                )
                if len(self.method_labels) > 1
                else ()
            ),
            ("model", f"{(m.get('model') or {}).get('name', spec.get('model', '?'))}"),
            (
                "sampling",
                f"{spec.get('distribution', '?')} distributions, joint angles out of range: "
                f"{spec.get('truncation', '?')}; varied: {', '.join(spec.get('vary', []))}",
            ),
            ("human reference", HUMAN_LABEL.get(spec.get("human", ""), str(spec.get("human", "?")))),
            ("published reference", PUBLISHED_LABEL.get(self.published, str(self.published))),
            (
                "linear programs",
                f"{n} ({int(cert.sum())} certified optimal, {100 * cert.mean():.2f} %); status: "
                + ", ".join(f"{k} {v}" for k, v in status.most_common()),
            ),
        ]
        blocks.append(Table(("", ""), tuple(rows)))
        bad = [x for x in r.summary.rows if not x["converged"]]
        if bad:
            worst = max(bad, key=lambda x: x["convergence_error"])
            blocks.append(
                Text(
                    f"Convergence: {len(bad)} of {len(r.summary.rows)} (cell, posture, direction) means did not converge "
                    f"by the seed's criterion (mean of the last {100 * float(spec['last_fraction']):g} % of samples within "
                    f"{100 * float(spec['tolerance']):g} % of the final mean; worst {_pct(worst['convergence_error'])}, "
                    f"sim {worst['simulation']} {worst['posture']} {worst['direction']}). Treat the means below as "
                    f"provisional; the seed used 5000 samples per cell.",
                    "warning",
                )
            )
        else:
            blocks.append(
                Text(f"Convergence: all {len(r.summary.rows)} means converged by the seed's criterion.", "note")
            )
        if r.summary.rows and "running_mean_converged" in r.summary.rows[0]:
            run_ok = sum(bool(x["running_mean_converged"]) for x in r.summary.rows)
            dev = max(float(x["running_mean_max_deviation"]) for x in r.summary.rows)
            blocks.append(
                Text(
                    f"By Valero-Cuevas 2003's wording of the criterion (the running mean stays within "
                    f"{100 * float(spec['tolerance']):g} % of the final mean over the last {100 * float(spec['last_fraction']):g} % "
                    f"of samples), {run_ok} of {len(r.summary.rows)} means converged (largest deviation {_pct(dev)}). "
                    "docs/study.md explains the two readings.",
                    "note",
                )
            )
        for issue in r.inconsistencies:
            blocks.append(Text(f"Stored summaries disagree with the samples: {issue}.", "warning"))
        blocks.append(
            Text(
                f"Made from the stored results in `{r.directory}` (nothing was rerun). Rerun the study with "
                f"`thumbopt study run {spec.get('path', 'SPEC.toml')} -o DIR --samples {spec.get('samples', 'N')} "
                f"--solver {spec.get('solver', 'NAME')}`; remake this report with `thumbopt report DIR`.",
                "note",
            )
        )
        return blocks

    def fig3(self) -> list:
        r = self.res
        blocks: list = [
            Text(
                "Force in each of the five directions at the thumb tip (the maximal force along that direction, one LP "
                "per sample), simulation mean ± 1 SD over the certified samples beside the human subjects' mean ± 1 SD "
                f"from {HUMAN_LABEL.get(self.spec.get('human', ''), 'the human reference data')}. The seed's Fig. 3 shows "
                "its simulation 1."
            )
        ]
        for sim in self.cells:
            blocks.append(Text(cell_label(sim), "p") if len(self.cells) > 1 else Text("", "p"))
            blocks.append(
                self.figure(
                    f"fig3_sim{sim}",
                    partial(figs.fig3, r, sim),
                    f"Fig. 3 analog, {cell_label(sim)}: force magnitude (N) per direction, lateral and opposition pinch; "
                    "blue = thumbopt (mean ± SD), grey = human subjects (mean ± SD); error bars are cut at 0 N. Numbers in "
                    "white at the foot of a bar: certified / all samples where some LPs were not certified.",
                    f"Bar chart of thumb-tip force per direction for {cell_label(sim)}",
                )
            )
            rows = []
            within: dict[str, int] = {}
            for x in r.rows(sim):
                ok = not _isnan(x["human_sd_N"]) and abs(x["force_mean_N"] - x["human_mean_N"]) <= x["human_sd_N"]
                within[x["posture"]] = within.get(x["posture"], 0) + int(ok)
                rows.append(
                    (
                        x["posture"],
                        x["direction"],
                        f"{x['n_certified']}/{x['n_samples']}",
                        _pm(x["force_mean_N"], x["force_sd_N"], "{:.1f}"),
                        _pm(x["human_mean_N"], x["human_sd_N"], "{:.1f}"),
                        _f(x["ratio"]),
                        "yes" if ok else "no",
                    )
                )
            blocks.append(
                Table(
                    ("posture", "direction", "certified", "thumbopt (N)", "human (N)", "ratio", "within 1 human SD"),
                    tuple(rows),
                    caption=f"{cell_label(sim)}: the numbers behind the figure (ratio = thumbopt mean / human mean)",
                )
            )
            t3 = {x["posture"]: x for x in r.summary.table3 if x["simulation"] == sim}
            said = "; ".join(
                f"{p}: {_f(t3[p]['mean_ratio'])} times the human force on average, mean within 1 SD "
                f"in {within.get(p, 0)} of {len(r.directions)} directions"
                for p in r.postures
                if p in t3
            )
            items = ((f"Seed: {SEED_SIM1}",) if sim == 1 else ()) + (f"thumbopt, {cell_label(sim)}: {said}.",)
            blocks.append(Bullets(items))
        if len(r.simulations) > 1:
            blocks.append(
                self.figure(
                    "fig3_all_cells",
                    lambda: figs.fig3_all_cells(r),
                    "Fig. 3 analog for every cell of the study (rows), lateral and opposition pinch (columns); force (N), "
                    "mean ± SD; blue = thumbopt, grey = human subjects.",
                    "Small multiples of thumb-tip force per direction for every cell",
                )
            )
        return [b for b in blocks if not (isinstance(b, Text) and not b.text)]

    def table3(self) -> list:
        r = self.res
        rows = []
        for x in r.summary.table3:
            dm = x["mean_ratio"] - x["published_mean_ratio"]
            ds = x["sd_ratio"] - x["published_sd_ratio"]
            rows.append(
                (
                    str(x["simulation"]),
                    x["kinematics"],
                    x["moment_arms"],
                    x["max_forces"],
                    x["posture"],
                    _pm(x["mean_ratio"], x["sd_ratio"]),
                    _pm(x["published_mean_ratio"], x["published_sd_ratio"]),
                    _f(dm, "{:+.2f}"),
                    _f(ds, "{:+.2f}"),
                )
            )
        pub = self.published_label
        blocks: list = [
            Text(
                "Times stronger than human subjects: per cell and posture, the mean and SD (ddof 1) over the five "
                "directions of the ratio thumbopt mean force / human mean force (the convention of Valero-Cuevas 2003 "
                "that the seed's Table 3 follows)."
            ),
            Table(
                (
                    "sim",
                    "kinematics",
                    "moment arms",
                    "max forces",
                    "posture",
                    "thumbopt mean ± SD",
                    f"{pub} mean ± SD",
                    "Δ mean",
                    "Δ SD",
                ),
                tuple(rows),
                caption=f"Table 3 analog beside {pub}"
                + (" (its Table 3 covers lateral pinch only)" if self.published == "wohlman_2013" else "")
                + "; Δ = thumbopt − published",
            ),
        ]
        if self.published == "valero_cuevas_2003":
            blocks.append(
                Text(
                    "Valero-Cuevas 2003 reports exp:model per direction; the published column is the mean "
                    "and SD of its inverse (model / human).",
                    "note",
                )
            )
        blocks.append(
            self.figure(
                "table3",
                lambda: figs.table3_figure(r, pub),
                f"Table 3 analog: force ratio model / human (dimensionless), mean ± SD over the five "
                f"directions, per cell; blue = thumbopt, grey = {pub}; dashed line = as strong as "
                "the human subjects.",
                "Dot plot of Table 3 ratios per cell",
            )
        )
        return blocks

    def factors(self) -> list:
        r = self.res
        eff = r.summary.factor_effects
        if not eff:
            return [
                Text(
                    f"No factor effects: they need pairs of cells that differ in one factor only, and this study "
                    f"has {len(r.simulations)} cell(s) ({', '.join(cell_label(s) for s in r.simulations)})."
                )
            ]
        levels = {v: k for k, v in SIMULATION_NUMBER.items()}
        pub = [
            {
                "kinematics": levels[s][0],
                "moment_arms": levels[s][1],
                "max_forces": levels[s][2],
                "posture": p,
                "mean_ratio": v[0],
            }
            for (s, p), v in published_table3("wohlman_2013").items()
        ]
        seed_recomputed = factor_effects(pub, ("lateral",))
        rows = []
        for f, (a, b) in FACTOR_PAIRS.items():
            if f not in eff:
                continue
            rows.append(
                (f"{f.replace('_', ' ')}: {a} / {b}",)
                + tuple(_f(eff[f].get(p)) for p in r.postures)
                + (
                    _f(eff[f].get("both")),
                    f"{SEED_FACTOR_EFFECTS[f]:.1f}",
                    _f(seed_recomputed.get(f, {}).get("lateral")),
                )
            )
        blocks: list = [
            Text(
                "For each factor, the mean over the pairs of cells that differ only in that factor of the ratio of "
                "their Table 3 mean ratios (first level over second). The seed states 3.2 (kinematics), 1.8 (maximal "
                "forces) and “equivalent on average” (moment arms); its Table 3 is lateral pinch only, so its values "
                "compare with the lateral column."
            ),
            Table(
                ("factor",)
                + tuple(r.postures)
                + ("both postures", "seed (stated)", "seed (from its Table 3, lateral)"),
                tuple(rows),
                caption="Factor effects: thumbopt beside Wohlman & Murray 2013",
            ),
            self.figure(
                "factor_effects",
                lambda: figs.factor_effects_figure(eff, SEED_FACTOR_EFFECTS, r.postures),
                "Factor effects (ratio of Table 3 mean ratios, dimensionless) per posture and over both, beside "
                "the seed's stated values (hatched grey); dashed line = no effect.",
                "Bar chart of the three factor effects",
            ),
        ]
        return blocks

    def convergence(self) -> list:
        r = self.res
        tol, last = float(self.spec["tolerance"]), float(self.spec["last_fraction"])
        bad = [x for x in r.summary.rows if not x["converged"]]
        blocks: list = [
            Text(
                f"The seed's criterion: the mean over the last {100 * last:g} % of the certified samples lies within "
                f"{100 * tol:g} % of the final mean, per cell, posture and direction. {len(r.summary.rows) - len(bad)} of "
                f"{len(r.summary.rows)} means pass it."
            )
        ]
        # both postures' grids drawn in one job, on one figure (its axes made once)
        rendered = self.pool.submit(
            figs.render_convergence_figures,
            r,
            r.postures,
            figs.certified_forces(r),
            self.svg,
            cost=figure_cost("convergence_") * len(r.postures),
        )
        for k, p in enumerate(r.postures):
            blocks.append(
                self._add(
                    f"convergence_{p}",
                    partial(_item, rendered, k),
                    f"Convergence, {p} pinch: running mean of the certified forces against the number of samples, as a "
                    f"difference from the final mean (% of the final mean; clipped at ± 30 %), per cell (rows) and "
                    f"direction (columns). Blue band: ± {100 * tol:g} %; grey: the last {100 * last:g} % of samples; red bar: "
                    "their mean, which the criterion requires inside the band (its error in each panel title).",
                    f"Small multiples of running means, {p} pinch",
                )
            )
        rows = []
        for sim in r.simulations:
            for p in r.postures:
                by = {x["direction"]: x for x in r.rows(sim, p)}
                rows.append(
                    (str(sim), p)
                    + tuple(
                        "-"
                        if d not in by
                        else _pct(by[d]["convergence_error"]) + ("" if by[d]["converged"] else " (fails)")
                        for d in r.directions
                    )
                )
        blocks.append(
            Table(
                ("sim", "posture") + r.directions,
                tuple(rows),
                caption="Convergence error |last-fraction mean − final mean| / final mean",
            )
        )
        return blocks

    def activations(self) -> list:
        r = self.res
        blocks: list = [
            Text(
                "Mean activation of each muscle (0 = inactive, 1 = at its maximal force) over the certified samples, for "
                "the force in each direction. An LP optimum can be non-unique: where several activation patterns give the "
                "same maximal force, the pattern shown is the solver's choice, averaged over samples."
            )
        ]
        for sim in self.cells:
            blocks.append(
                self.figure(
                    f"activations_sim{sim}",
                    partial(figs.activation_heatmap, r, sim),
                    f"Muscle activation patterns, {cell_label(sim)}: mean activation (fraction of maximal force) per "
                    "muscle (rows) and force direction (columns), lateral and opposition pinch.",
                    f"Heatmap of mean muscle activations for {cell_label(sim)}",
                )
            )
        return blocks

    def solvers(self) -> list:
        m = self.res.manifest
        per_task = self.task_solvers()
        timings = (m.get("timings_s") or {}).get("per_task", {})
        fallbacks = (m.get("solver") or {}).get("fallbacks_per_task", {})
        names = sorted(set(per_task.values()))
        rows = []
        for s in names:
            tasks = [k for k, v in per_task.items() if v == s]
            lps = sum(int((timings.get(k) or {}).get("lps", 0)) for k in tasks)
            solve = sum(float((timings.get(k) or {}).get("solving", 0.0)) for k in tasks)
            fb = sum(int(fallbacks.get(k, 0)) for k in tasks)
            cert = self._certified_fraction(tasks)
            rows.append(
                (
                    f"`{s}`",
                    str(len(tasks)),
                    str(lps),
                    f"{solve:.2f}",
                    f"{1e6 * solve / lps:.0f}" if lps else "-",
                    _pct(cert),
                    str(fb),
                )
            )
        table = Table(
            ("solver", "tasks", "LPs", "solving (s)", "µs per LP", "certified", "fallbacks"),
            tuple(rows),
            caption="Solvers used by this study (timings as recorded on the machine in the manifest)",
        )
        blocks: list = []
        records = [x for x in m.get("methods") or [] if isinstance(x, dict)]
        primary = next((x for x in records if x.get("label") == self.res.method), None)
        if len(records) > 1 and primary is not None:
            n, sec = int(primary.get("problems", 0)), float(primary.get("seconds_solving", 0.0))
            certified = self.res.column("certified").astype(bool)
            table = Table(
                ("method", "solver", "problems", "solving (s)", "µs per problem", "certified", "fallbacks"),
                (
                    (
                        f"`{primary['label']}`",
                        f"`{primary.get('solver', '?')}`",
                        str(n),
                        f"{sec:.2f}",
                        f"{1e6 * sec / n:.0f}" if n else "-",
                        _pct(float(certified.mean())),
                        str(primary.get("fallbacks", 0)),
                    ),
                ),
                caption="The solver of the method the sections above are about (timings as recorded on the "
                "machine in the manifest)",
            )
            blocks.append(
                Text(
                    f"This study solved {len(records)} methods on the same samples; the sections above are "
                    f"about `{self.res.method}`. Every method's solver, speed and certification, and how "
                    "their answers differ, are in the next section, “Solution methods”."
                )
            )
        elif len(names) == 1:
            fb = int((m.get("solver") or {}).get("fallbacks", 0))
            blocks.append(
                Text(
                    f"One solver: `{names[0]}` solved every task of this study, so there is no solver "
                    "comparison"
                    + (f" ({fb} LPs were handed to its fallback solver)." if fb else ".")
                    + " To compare solvers on the same samples, run the same spec with `--solver OTHER` into "
                    "another directory and pass it with `thumbopt report DIR --compare OTHER_DIR`."
                )
            )
        else:
            blocks.append(
                Text(
                    f"{len(names)} solvers solved the tasks of this study (results of an older thumbopt, "
                    "whose fingerprint left the solver out, could mix solvers on resume). Different tasks "
                    "are different cells or postures, so the rows below compare speed and certification, "
                    "not answers."
                )
            )
        blocks.append(table)
        warnings = (m.get("solver") or {}).get("warnings") or []
        if warnings:
            blocks.append(Bullets(tuple(f"solver warning: {w}" for w in warnings)))
        if self.compare:
            blocks.extend(self._comparison())
        return blocks

    def _certified_fraction(self, tasks: list[str]) -> float:
        r = self.res
        keys = set()
        for k in tasks:
            meta = r.tasks.get(k)
            if meta is not None:
                keys.add((int(meta.get("simulation", -1)), str(meta.get("posture", ""))))
        cert = r.column("certified").astype(bool)
        if not keys:
            return float(cert.mean())
        (sim, sims), (post, posts) = r.codes("simulation"), r.codes("posture")
        cell = np.zeros((len(sims), len(posts)), bool)  # the tasks' (simulation, posture) by codes
        for s, p in keys:
            if s in sims and p in posts:
                cell[sims.index(s), posts.index(p)] = True
        sel = cell[sim, post]
        return float(cert[sel].mean()) if sel.any() else float("nan")

    def _comparison(self) -> list:
        base = self.res
        base_name = sorted(set(self.task_solvers().values()))[0]
        pairs = {}
        rows = []
        for other in self.compare:
            on = _Builder(other, (), (), self.strict).task_solvers()
            oname = "+".join(sorted(set(on.values())))
            x, y, d = _joined_forces(base, other)
            pairs[f"{oname} ({other.directory.name})"] = (x, y, d)
            diff = np.abs(x - y)
            rel = diff / np.maximum(1.0, np.abs(x))
            for dirn in base.directions:
                sel = d == dirn
                rows.append(
                    (
                        f"`{oname}` ({other.directory.name})",
                        dirn,
                        str(int(sel.sum())),
                        _f(float(diff[sel].max()) if sel.any() else float("nan"), "{:.2e}"),
                        _f(float(np.median(diff[sel])) if sel.any() else float("nan"), "{:.2e}"),
                        _pct(float(np.mean(rel[sel] <= 1e-6)) if sel.any() else float("nan")),
                    )
                )
        blocks: list = [
            Text(
                f"Solver comparison on the same samples: each directory passed with `--compare` holds the same spec "
                f"(fingerprint `{base.manifest.get('fingerprint')}`), so its samples are the same draws; forces are "
                f"compared where both answers are certified. Base: `{base_name}`."
            ),
            Table(
                (
                    "other solver",
                    "direction",
                    "samples certified by both",
                    "max |Δ force| (N)",
                    "median |Δ force| (N)",
                    "agree within 1e-6 (relative)",
                ),
                tuple(rows),
                caption="Per-sample force differences between solvers",
            ),
            self.figure(
                "solver_agreement",
                lambda: figs.solver_agreement_figure(pairs, base_name),
                "Per-sample force (N) of the base solver (x) against each other solver (y) on the same samples, "
                "coloured by direction; dashed = identity.",
                "Scatter of per-sample forces of two solvers",
            ),
        ]
        return blocks

    def methods(self) -> list:
        return methods_blocks(self.method_labels, lambda: self.comparison, self.figure, self.cells)

    def pathfit(self) -> list:
        made = None
        if self._pathfit is not None:
            try:
                made = self._pathfit()
            except FigureTimeout as exc:  # not drawn again here: it would hang this process instead
                why = f"drawing them took too long: {exc}"
                made = (PathfitFigures(absent_reason=why, problem=why), ())
            except Exception:  # noqa: BLE001 - (a child that died) drawn here instead
                made = None
        out, rendered = (
            made if made is not None else _pathfit_rendered(self.res.manifest, self.pool, self.svg, self.res.directory)
        )
        blocks: list = []
        if out.problem:
            if self.strict:
                raise RuntimeError(out.problem)
            self.problems.append(f"path-fit figures: {out.problem}")
        if not rendered:
            blocks.append(
                Text(
                    f"The path-fit figures (the seed's Fig. 4: fitted intrinsic moment arms beside Smutz "
                    f"1998; Fig. 5: intrinsic endpoint forces beside Pearlman 2004) are absent: "
                    f"{out.absent_reason}.",
                    "warning" if out.problem else "p",
                )
            )
        for n in out.notes:
            blocks.append(Text(n, "warning"))
        for name, rendering, caption in rendered:
            blocks.append(self._add(f"pathfit_{name}", rendering, caption, caption))
        if rendered:
            blocks.append(Text(f"Drawn by {out.source}.", "note"))
        return blocks

    def manifest_sections(self) -> list[Section]:
        m = self.res.manifest
        out = [
            self.section(
                "manifest",
                "Manifest",
                lambda: [
                    Text(
                        "How the numbers were made, from the results directory's `manifest.json` (the whole file is at the end)."
                    )
                ],
            )
        ]

        def versions():
            v = m.get("versions") or {}
            return (
                [Table(("package", "version"), tuple((k, str(x)) for k, x in v.items()))]
                if v
                else [Text("The manifest records no versions.", "warning")]
            )

        def machine():
            mc, ex = m.get("machine") or {}, m.get("executor") or {}
            rows = [
                (k, ", ".join(f"{x:.2f}" for x in v) if k == "load_average" and isinstance(v, list) else str(v))
                for k, v in mc.items()
            ]
            rows += [(f"executor {k}", str(v)) for k, v in ex.items()]
            return [Table(("", ""), tuple(rows))]

        def timings():
            t = m.get("timings_s") or {}
            per = t.get("per_task") or {}
            rows = [
                (
                    k,
                    _f(v.get("sampling_and_C"), "{:.3f}"),
                    _f(v.get("solving"), "{:.3f}"),
                    _f(v.get("total"), "{:.3f}"),
                    str(v.get("lps", "-")),
                )
                for k, v in per.items()
            ]
            tot = [sum(float(v.get(c, 0.0)) for v in per.values()) for c in ("sampling_and_C", "solving", "total")]
            rows.append(
                (
                    "all tasks",
                    f"{tot[0]:.3f}",
                    f"{tot[1]:.3f}",
                    f"{tot[2]:.3f}",
                    str(sum(int(v.get("lps", 0)) for v in per.values())),
                )
            )
            return [
                Text(
                    f"Wall time of the last run: {_f(t.get('this_run_wall'), '{:.2f}')} s for "
                    f"{t.get('tasks_run_now', '?')} tasks run then (a resumed study ran the others earlier)."
                ),
                Table(("task", "sampling and C (s)", "solving (s)", "total (s)", "LPs"), tuple(rows)),
            ]

        def sampling():
            s = m.get("sampling") or {}
            dofs: list[str] = []
            for v in s.values():
                for k in v.get("joint_angle_mean_anatomical_deg") or {}:
                    if k not in dofs:
                        dofs.append(k)
            rows = [
                (k,)
                + tuple(_f((v.get("joint_angle_mean_anatomical_deg") or {}).get(d), "{:.1f}") for d in dofs)
                + (str(v.get("joint_angle_redraws", "-")), str(v.get("singular_postures", "-")))
                for k, v in s.items()
            ]
            seeds = m.get("seeds") or {}
            return [
                Table(
                    ("task",) + tuple(f"{d} (deg)" for d in dofs) + ("redraws", "singular"),
                    tuple(rows),
                    caption="Sampled joint-angle means (anatomical, deg), redraws out of range, singular postures",
                ),
                Text(f"Random streams: {seeds.get('scheme', '?')}; root seed {seeds.get('seed', '?')}.", "note"),
            ]

        def model():
            md = m.get("model") or {}
            srcs = md.get("moment_arms_of_muscles") or {}
            blocks: list = [Text(f"{md.get('name', '?')}: {md.get('source', '?')}.")]
            if srcs:
                blocks.append(Table(("muscle", "moment arms from"), tuple((k, v) for k, v in srcs.items())))
            if md.get("notes"):
                blocks.append(Bullets(tuple(md["notes"])))
            return blocks

        def data():
            ds = m.get("data_sources") or {}
            rows = []
            for k, v in ds.items():
                if isinstance(v, dict):
                    rows.append((f"{k}: `{v.get('path', '?')}`", f"`{str(v.get('sha256', '?'))[:16]}`"))
                else:
                    rows.append((f"`{k}`", f"`{str(v)[:16]}`"))
            return [Table(("data source", "sha256 (first 16 hex)"), tuple(rows))]

        def assumptions():
            a = m.get("assumptions") or []
            return (
                [
                    Table(
                        ("id", "layer", "assumption"),
                        tuple((str(x.get("id")), str(x.get("layer")), str(x.get("text"))) for x in a),
                    )
                ]
                if a
                else [Text("The manifest records no assumptions.", "warning")]
            )

        def raw():
            return [
                Details(
                    "The whole manifest.json",
                    json.dumps(m, indent=2, default=str),
                    str((self.res.directory / "manifest.json").resolve()),
                )
            ]

        for sid, title, fn in (
            ("versions", "Versions", versions),
            ("machine", "Machine and executor", machine),
            ("timings", "Timings", timings),
            ("sampling", "Sampling and seeds", sampling),
            ("model", "Model", model),
            ("data-sources", "Data sources", data),
            ("assumptions", "Assumptions", assumptions),
            ("manifest-json", "manifest.json", raw),
        ):
            out.append(self.section(sid, title, fn, level=3))
        return out


def _check_same_spec(a: StoredResults, b: StoredResults) -> None:
    """The same draws (sampling fingerprint) and the same problem behind both Table 3 methods."""
    fa, fb = sampling_fingerprint_of(a.manifest), sampling_fingerprint_of(b.manifest)
    if not fa or fa != fb:
        raise ResultsError(
            f"the results to compare come from a different spec (sampling fingerprint {fb}, this study "
            f"{fa}): the samples are not the same draws",
            file=str(b.directory / "manifest.json"),
            key="--compare",
            accepted="a results directory of the same spec with another --solver",
        )
    pa_, pb = (
        str(r.column("problem")[0]) if "problem" in r.table.column_names else Path(str(r.spec.get("problem"))).stem
        for r in (a, b)
    )
    if pa_ != pb:
        raise ResultsError(
            f"the results to compare solve a different problem ({pb}, this study {pa_}): compare "
            "different problems with `thumbopt study compare DIR DIR2 -o OUT`",
            file=str(b.directory / "manifest.json"),
            key="--compare",
            accepted="a results directory of the same spec with another --solver",
        )


def _joined_forces(a: StoredResults, b: StoredResults) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Forces of the same (simulation, posture, direction, sample) in two results, both certified."""
    _check_same_spec(a, b)

    def keyed(r: StoredResults):
        k = np.char.add(
            np.char.add(
                np.char.add(r.column("simulation").astype(str), "|" + r.column("posture").astype(str)),
                "|" + r.column("direction").astype(str),
            ),
            "|" + r.column("sample").astype(str),
        )
        return (
            k,
            r.column("force_N").astype(float),
            r.column("certified").astype(bool),
            r.column("direction").astype(str),
        )

    ka, xa, ca, da = keyed(a)
    kb, xb, cb, _ = keyed(b)
    common, ia, ib = np.intersect1d(ka, kb, assume_unique=True, return_indices=True)
    ok = ca[ia] & cb[ib]
    return xa[ia][ok], xb[ib][ok], da[ia][ok]


def resolve_cells(res: StoredResults, cells: Sequence[int] | str | None) -> tuple[int, ...]:
    """The cells that get their own Fig. 3 and heatmap: the baseline by default, ``"all"``, or numbers."""
    if cells is None:
        return (res.baseline,)
    if isinstance(cells, str):
        if cells == "all":
            return res.simulations
        raise ResultsError(
            f"unknown cell selection {cells!r}",
            key="--cell",
            accepted="all, or simulation numbers present: " + ", ".join(map(str, res.simulations)),
        )
    out = []
    for c in cells:
        if int(c) not in res.simulations:
            raise ResultsError(
                f"simulation {c} is not in this study",
                file=str(res.directory),
                key="--cell",
                accepted=", ".join(map(str, res.simulations)) + ", all",
            )
        if int(c) not in out:
            out.append(int(c))
    return tuple(out) or (res.baseline,)


def build_report(
    results: StoredResults | str | Path,
    *,
    cells: Sequence[int] | str | None = None,
    compare: Sequence[StoredResults | str | Path] = (),
    strict: bool = False,
    workers: int | None = None,
    svg: bool = False,
    timeout_s: float = DEFAULT_TIMEOUT_S,
) -> Report:
    """The report of a stored study (see the module docstring). ``workers``: processes that render
    the figures (default: the cores this process may use; 1: all in this process); ``svg``: render
    each figure as SVG too (PNG always); ``timeout_s``: seconds a figure's process may take before
    it is stopped and the figure reported as failed."""
    with FigurePool(workers, timeout_s=timeout_s) as pool:
        pathfit = None
        if not isinstance(results, StoredResults):  # the path-fit figures need only the manifest: start them first
            pathfit = start_pathfit(pool, read_manifest(results), svg, Path(results))
        res = results if isinstance(results, StoredResults) else load_results(results)
        others = tuple(c if isinstance(c, StoredResults) else load_results(c) for c in compare)
        for o in others:  # refuse a comparison of different draws before any work
            _check_same_spec(res, o)
        cells_ = resolve_cells(res, cells)
        return _build(_Builder(res, cells_, others, strict, pool, svg, pathfit))


def _build(b: _Builder) -> Report:
    res = b.res
    sections = [
        b.section("overview", "Study", b.overview),
        b.section("fig3", "Force in five directions (Fig. 3 analog)", b.fig3),
        b.section("table3", "Times stronger than human subjects (Table 3 analog)", b.table3),
        b.section("factors", "Factor effects", b.factors),
        b.section("convergence", "Convergence", b.convergence),
        b.section("activations", "Muscle activation patterns", b.activations),
        b.section("forcesets", "Feasible force sets", lambda: forcesets_blocks(b)),
        b.section("solvers", "Solvers", b.solvers),
        b.section("methods", "Solution methods", b.methods),
        b.section("pathfit", "Path-fit figures (Fig. 4 and Fig. 5 analogs)", b.pathfit),
        *b.manifest_sections(),
    ]
    sections = b.with_problems_first(b.collect(sections))
    m = res.manifest
    v = (m.get("versions") or {}).get("thumbopt", "?")
    subtitle = (
        f"thumbopt {v} · {len(res.simulations)} cell(s) × {len(res.postures)} posture(s) × "
        f"{len(res.directions)} directions × {res.spec.get('samples', '?')} samples · results: `{res.directory}`"
    )
    return Report(
        title=f"Study report: {res.name}",
        subtitle=subtitle,
        sections=tuple(sections),
        figures=dict(b.figures),
        problems=tuple(b.problems),
    )
