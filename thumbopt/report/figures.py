"""The report's figures: pure functions of a :class:`~thumbopt.report.results.StoredResults`.

Each function returns a :class:`matplotlib.figure.Figure` (built under the report style, not
through pyplot). Only certified samples enter any figure (as in the study's summaries).

- :func:`fig3`: the seed's Fig. 3 analog for one cell: force in each direction, simulation
  mean +- SD beside the human mean +- SD (Valero-Cuevas 2003), lateral and opposition.
- :func:`fig3_all_cells`: the same for every cell, compactly (rows = cells).
- :func:`table3_figure`: Table 3 analog, our mean ratio +- SD per cell beside the published one.
- :func:`factor_effects_figure`: the three factor effects, ours beside the seed's.
- :func:`convergence_figure`: running mean against sample count, per cell and direction, with the
  +- tolerance band around the final mean (one figure per posture).
- :func:`activation_heatmap`: mean activation of each muscle per direction (one cell).
- :func:`solver_agreement_figure`: per-sample force of two solvers on the same samples.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from thumbopt.report import style as st
from thumbopt.report.results import StoredResults, cell_label
from thumbopt.study.analysis import FACTOR_PAIRS

FORCE_LABEL = "force magnitude (N)"


def _legend_below(fig: Figure, ax, ncol: int = 2) -> None:
    """One legend for the figure, below the axes (never over the data)."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncol=ncol, frameon=False)


def _nan_to_zero(v: float) -> float:
    return 0.0 if v is None or (isinstance(v, float) and math.isnan(v)) else v


def _fig3_panel(ax, rows: list[dict], directions: Sequence[str], *, annotate: bool) -> float:
    """Draw one posture's bars; return the top of the highest error bar (N)."""
    by = {r["direction"]: r for r in rows}
    x = np.arange(len(directions))
    w = 0.38
    sim_m = np.array([by[d]["force_mean_N"] if d in by else np.nan for d in directions])
    sim_s = np.array([_nan_to_zero(by[d]["force_sd_N"]) if d in by else 0.0 for d in directions])
    hum_m = np.array([by[d]["human_mean_N"] if d in by else np.nan for d in directions])
    hum_s = np.array([_nan_to_zero(by[d]["human_sd_N"]) if d in by else 0.0 for d in directions])
    err = {"ecolor": "#333333", "capsize": 3, "error_kw": {"elinewidth": 1.0}}
    ax.bar(x - w / 2, sim_m, w, yerr=sim_s, color=st.SIMULATION, label="simulation (mean ± SD)", **err)
    ax.bar(x + w / 2, hum_m, w, yerr=hum_s, color=st.HUMAN, label="human, Valero-Cuevas 2003 (mean ± SD)", **err)
    if annotate:
        for i, d in enumerate(directions):
            if d in by and by[d]["n_certified"] < by[d]["n_samples"]:
                ax.annotate(
                    f"{by[d]['n_certified']}/{by[d]['n_samples']}",
                    (x[i] - w / 2, 0),
                    xytext=(0, 2),
                    textcoords="offset points",
                    ha="center",
                    va="bottom",
                    fontsize=8,
                    color="white",
                )
    ax.set_xticks(x, directions)
    ax.set_xlabel("force direction at the thumb tip")
    return float(np.nanmax(np.concatenate([sim_m + sim_s, hum_m + hum_s, [1.0]])))


def fig3(res: StoredResults, simulation: int) -> Figure:
    """Fig. 3 analog for one cell: two panels (postures), five directions, mean +- 1 SD."""
    with st.style():
        fig = st.new_figure(10.0, 4.0)
        axes = fig.subplots(1, len(res.postures), sharey=True, squeeze=False)[0]
        top = 1.0
        for j, (ax, posture) in enumerate(zip(axes, res.postures, strict=True)):
            rows = res.rows(simulation, posture)
            top = max(top, _fig3_panel(ax, rows, res.directions, annotate=True))
            n = min((r["n_certified"] for r in rows), default=0)
            ax.set_title(f"{posture} pinch (n = {n} certified samples per direction)")
            if j == 0:
                ax.set_ylabel(FORCE_LABEL)
        axes[0].set_ylim(0, 1.04 * top)
        _legend_below(fig, axes[0])
        fig.suptitle(f"Thumb-tip force, {cell_label(simulation)}: simulation beside human subjects")
    return fig


def fig3_all_cells(res: StoredResults) -> Figure:
    """Fig. 3 analog for every cell: rows = cells, columns = postures; one force axis per column."""
    sims = res.simulations
    with st.style():
        height = 1.3 + 1.7 * len(sims)
        fig = st.new_figure(10.0, height, layout=None)  # fixed placement: fast for many panels
        fig.subplots_adjust(
            left=0.075, right=0.99, bottom=0.95 / height, top=1 - 0.5 / height, hspace=0.38, wspace=0.12
        )
        axes = fig.subplots(len(sims), len(res.postures), squeeze=False)
        tops = [1.0] * len(res.postures)
        for i, sim in enumerate(sims):
            for j, posture in enumerate(res.postures):
                ax = axes[i, j]
                tops[j] = max(tops[j], _fig3_panel(ax, res.rows(sim, posture), res.directions, annotate=False))
                ax.set_title(f"{cell_label(sim)}, {posture}", fontsize=9, loc="left", y=1.0, pad=3)
                if i < len(sims) - 1:
                    ax.set_xlabel("")
                    ax.tick_params(labelbottom=False)
                if j == 0:
                    ax.set_ylabel("force (N)")
        for j, t in enumerate(tops):
            ticks = MaxNLocator(nbins=4).tick_values(0, 1.04 * t)
            for i in range(len(sims)):
                axes[i, j].set_ylim(0, 1.04 * t)
                axes[i, j].set_yticks([v for v in ticks if v <= 1.04 * t])
        handles, labels = axes[0, 0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="lower center", ncol=2, frameon=False)
        fig.suptitle(
            "Thumb-tip force in every cell (simulation in blue, human subjects in grey; ± 1 SD)",
            y=1 - 0.12 / height,
            va="top",
        )
    return fig


def table3_figure(res: StoredResults, published_label: str) -> Figure:
    """Per posture: our Table 3 mean ratio +- SD per cell, beside the published values."""
    with st.style():
        fig = st.new_figure(10.0, 3.8)
        axes = fig.subplots(1, len(res.postures), sharey=True, squeeze=False)[0]
        for j, (ax, posture) in enumerate(zip(axes, res.postures, strict=True)):
            rows = [r for r in res.summary.table3 if r["posture"] == posture]
            x = np.arange(len(rows))
            ours = np.array([r["mean_ratio"] for r in rows])
            ours_sd = np.array([_nan_to_zero(r["sd_ratio"]) for r in rows])
            pub = np.array([r["published_mean_ratio"] for r in rows])
            pub_sd = np.array([_nan_to_zero(r["published_sd_ratio"]) for r in rows])
            ax.axhline(1.0, color="#555555", lw=0.8, ls="--", zorder=1)
            ax.errorbar(x - 0.12, ours, yerr=ours_sd, fmt="o", color=st.OURS, capsize=3, label="thumbopt (mean ± SD)")
            if np.isfinite(pub).any():
                ax.errorbar(
                    x + 0.12,
                    pub,
                    yerr=pub_sd,
                    fmt="s",
                    color=st.PUBLISHED,
                    capsize=3,
                    label=f"{published_label} (mean ± SD)",
                )
            else:
                ax.text(
                    0.5,
                    0.97,
                    f"no published values for {posture}",
                    transform=ax.transAxes,
                    ha="center",
                    va="top",
                    fontsize=9,
                    color="#555555",
                )
            ax.set_xticks(x, [f"sim {r['simulation']}" for r in rows])
            ax.set_xlim(-0.6, len(rows) - 0.4)
            ax.set_title(f"{posture} pinch")
            ax.set_xlabel("factorial cell (seed's Table 3 number)")
            if j == 0:
                ax.set_ylabel("force ratio, model / human (dimensionless)")
        axes[0].set_ylim(bottom=0)
        _legend_below(fig, axes[0])
        fig.suptitle("Table 3 analog: times stronger than human subjects (mean and SD over the five directions)")
    return fig


FACTOR_TITLES = {f: f"{f.replace('_', ' ')}: {a} / {b}" for f, (a, b) in FACTOR_PAIRS.items()}


def factor_effects_figure(
    effects: dict[str, dict[str, float]], seed: dict[str, float], postures: Sequence[str]
) -> Figure:
    """Grouped bars: per factor, our effect per posture and over both, beside the seed's value."""
    factors = [f for f in FACTOR_PAIRS if f in effects]
    groups = list(postures) + ["both"]
    with st.style():
        fig = st.new_figure(8.5, 3.8)
        ax = fig.subplots()
        n = len(groups) + 1
        w = 0.8 / n
        x = np.arange(len(factors))
        for k, g in enumerate(groups):
            vals = [effects[f].get(g, np.nan) for f in factors]
            label = f"thumbopt, {g}" + (" postures" if g == "both" else " pinch")
            ax.bar(x - 0.4 + w * (k + 0.5), vals, w, color=st.POSTURE_COLOURS.get(g, st.OURS), label=label)
        ax.bar(
            x - 0.4 + w * (n - 0.5),
            [seed[f] for f in factors],
            w,
            color=st.PUBLISHED,
            label="Wohlman & Murray 2013 (lateral)",
            hatch="//",
            edgecolor="white",
        )
        for k, f in enumerate(factors):
            ax.annotate(
                f"{seed[f]:.1f}",
                (x[k] - 0.4 + w * (n - 0.5), seed[f]),
                xytext=(0, 2),
                textcoords="offset points",
                ha="center",
                va="bottom",
                fontsize=8,
            )
        ax.axhline(1.0, color="#555555", lw=0.8, ls="--")
        ax.set_xticks(x, [FACTOR_TITLES[f] for f in factors])
        ax.set_ylabel("factor effect (ratio of Table 3 mean ratios)")
        ax.set_ylim(bottom=0)
        _legend_below(fig, ax, ncol=2)
        fig.suptitle("Factor effects: how much stronger one level makes the thumb than the other")
    return fig


def running_mean(values: np.ndarray) -> np.ndarray:
    """(n,) running mean of ``values`` in draw order."""
    return np.cumsum(values) / np.arange(1, values.size + 1)


def _thin(n: int, m: int = 400) -> np.ndarray:
    """At most ~m indices of 0..n-1, dense at the start (log-spaced) and even later, always the last."""
    if n <= m:
        return np.arange(n)
    idx = np.unique(
        np.concatenate([np.geomspace(1, n, m // 2).astype(int) - 1, np.linspace(0, n - 1, m // 2).astype(int)])
    )
    return idx


def certified_forces(res: StoredResults) -> dict[tuple[int, str, str], np.ndarray]:
    """{(simulation, posture, direction): certified force_N in draw order} (the summaries' samples)."""
    sim = res.column("simulation").astype(np.int64)
    post, post_words = res.codes("posture")
    dirn, dirn_words = res.codes("direction")
    group = (sim * len(post_words) + post) * len(dirn_words) + dirn  # (rows,) one integer per group
    order = np.lexsort((res.column("sample"), group))
    group, force = group[order], res.column("force_N").astype(float)[order]
    cert = res.column("certified").astype(bool)[order]
    bounds = [*np.flatnonzero(np.diff(group)) + 1, group.size]
    out = {}
    for a, b in zip([0, *bounds[:-1]], bounds, strict=True):
        first = order[a]
        out[(int(sim[first]), str(post_words[post[first]]), str(dirn_words[dirn[first]]))] = force[a:b][cert[a:b]]
    return out


def convergence_figure(
    res: StoredResults,
    posture: str,
    forces: dict[tuple[int, str, str], np.ndarray] | None = None,
    ylim_pct: float = 30.0,
) -> Figure:
    """Small multiples (rows = cells, columns = directions) of the running mean of the certified
    forces as a percentage of the final mean, with the +- tolerance band and the last-fraction
    window the criterion uses. Panel titles give the criterion's error; red when it fails."""
    forces = certified_forces(res) if forces is None else forces
    with st.style():
        fig, axes = _convergence_grid(res, forces, ylim_pct)
        _convergence_panels(fig, axes, res, posture, forces, ylim_pct)
    return fig


def render_convergence_figures(
    res: StoredResults,
    postures: Sequence[str],
    forces: dict[tuple[int, str, str], np.ndarray] | None = None,
    svg: bool = True,
    ylim_pct: float = 30.0,
) -> list[tuple[bytes, bytes | None, tuple[int, int]]]:
    """:func:`convergence_figure` of each posture rendered (:func:`thumbopt.report.style.render`),
    drawn on one figure: its grid of axes, ticks and labels (most of the drawing time) is made once,
    and each posture's curves, bars and titles replace the previous one's (the same pixels as a
    figure made for the posture alone)."""
    forces = certified_forces(res) if forces is None else forces
    out = []
    with st.style():
        fig, axes = _convergence_grid(res, forces, ylim_pct)
        for posture in postures:
            added = _convergence_panels(fig, axes, res, posture, forces, ylim_pct)
            out.append(st.render(fig, svg=svg))
            for artist in added:
                artist.remove()
    return out


def _convergence_grid(
    res: StoredResults, forces: dict[tuple[int, str, str], np.ndarray], ylim_pct: float
) -> tuple[Figure, np.ndarray]:
    """The figure and its (cells, directions) axes with what every posture shares: limits, ticks,
    the tolerance band, the zero line, the direction and cell labels."""
    tol = float(res.spec["tolerance"])
    sims = res.simulations
    dirs = res.directions
    height = 1.1 + 1.25 * len(sims)
    fig = st.new_figure(10.0, height, layout=None)
    # fixed placement (no layout engine) and fixed title positions: a 40-panel grid draws in a second
    fig.subplots_adjust(left=0.075, right=0.99, bottom=0.55 / height, top=1 - 0.95 / height, hspace=0.55, wspace=0.12)
    axes = fig.subplots(len(sims), len(dirs), squeeze=False)  # not shared: sharing 40 axes is slow
    n_max = max((v.size for v in forces.values()), default=1)
    xticks = MaxNLocator(nbins=3, integer=True).tick_values(1, n_max)
    xticks = [t for t in xticks if 0 <= t <= n_max]
    for i, sim in enumerate(sims):
        for j, d in enumerate(dirs):
            ax = axes[i, j]
            ax.grid(False)
            ax.set_xlim(0, n_max + 1)
            ax.set_ylim(-ylim_pct, ylim_pct)
            ax.set_autoscale_on(False)
            # ticks only on the outer panels (every panel has the same limits)
            ax.set_xticks(xticks if i == len(sims) - 1 else [])
            ax.set_yticks([-ylim_pct, -10, 0, 10, ylim_pct] if j == 0 else [])
            ax.axhspan(-100 * tol, 100 * tol, color=st.BAND, alpha=0.35, lw=0)
            ax.axhline(0, color="#555555", lw=0.6)
            ax.tick_params(labelsize=8)
            if i == 0:
                ax.annotate(
                    d,
                    (0.5, 1.0),
                    xycoords="axes fraction",
                    xytext=(0, 14),
                    textcoords="offset points",
                    ha="center",
                    fontsize=9,
                    fontweight="bold",
                )
            if j == 0:
                ax.set_ylabel(f"sim {sim}\n(% of final)", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("certified samples", fontsize=8)
    return fig, axes


def _convergence_panels(
    fig: Figure,
    axes: np.ndarray,
    res: StoredResults,
    posture: str,
    forces: dict[tuple[int, str, str], np.ndarray],
    ylim_pct: float,
) -> list:
    """One posture's running means, last-fraction windows, their means and the panel titles (and
    the suptitle) on the grid of :func:`_convergence_grid`; the artists added (to remove them)."""
    tol = float(res.spec["tolerance"])
    last = float(res.spec["last_fraction"])
    verdict = {(r["simulation"], r["posture"], r["direction"]): r for r in res.summary.rows}
    added: list = []
    for i, sim in enumerate(res.simulations):
        for j, d in enumerate(res.directions):
            ax = axes[i, j]
            v = forces.get((sim, posture, d), np.empty(0))
            row = verdict.get((sim, posture, d))
            if v.size and row is not None and row["force_mean_N"] != 0:
                rm = running_mean(v)
                idx = _thin(v.size)
                pct = 100 * (rm[idx] / row["force_mean_N"] - 1)
                added += ax.plot(idx + 1, np.clip(pct, -ylim_pct, ylim_pct), color=st.OKABE_ITO["black"], lw=0.9)
                k = max(1, int(round(last * v.size)))
                added.append(ax.axvspan(v.size - k + 1, v.size, color="#cccccc", alpha=0.5, lw=0))
                tail = 100 * (float(np.mean(v[-k:])) / row["force_mean_N"] - 1)
                added += ax.plot(
                    [v.size - k + 1, v.size],
                    [np.clip(tail, -ylim_pct, ylim_pct)] * 2,
                    color=st.FAIL,
                    lw=2.0,
                    solid_capstyle="butt",
                )
                ok = row["converged"]
                ax.set_title(
                    f"{'ok' if ok else 'NOT converged'}: {100 * row['convergence_error']:.1f} %",
                    fontsize=8,
                    color=st.OKABE_ITO["black"] if ok else st.FAIL,
                    pad=2,
                    y=1.0,
                )
            else:
                ax.set_title("")  # (a previous posture's title on a reused grid)
                added.append(ax.text(0.5, 0.5, "no certified samples", transform=ax.transAxes, ha="center", fontsize=7))
    fig.suptitle(
        f"Convergence, {posture} pinch: running mean force minus final mean (% of final mean, black); "
        f"band ± {100 * tol:g} %;\ngrey = last {100 * last:g} % of samples, red bar = their mean (the "
        "seed's criterion: within the band)",
        fontsize=10,
    )
    return added


def mean_activations(res: StoredResults, simulation: int, posture: str) -> tuple[np.ndarray, tuple[str, ...]]:
    """(n_muscles, n_directions) mean activation over the certified samples, and the muscle names."""
    muscles = res.muscles
    post, post_words = res.codes("posture")
    dirn, dirn_words = res.codes("direction")
    A = np.full((len(muscles), len(res.directions)), np.nan)
    if posture not in post_words:
        return A, muscles
    rows = np.flatnonzero(
        (res.column("simulation").astype(int) == simulation)
        & (post == post_words.index(posture))
        & res.column("certified").astype(bool)
    )
    # each row's direction as a column of A (-1: a direction the spec does not list)
    column = np.array([res.directions.index(d) if d in res.directions else -1 for d in dirn_words], dtype=np.int64)
    j = column[dirn[rows]] if column.size else np.empty(0, dtype=np.int64)
    rows, j = rows[j >= 0], j[j >= 0]
    n = np.bincount(j, minlength=len(res.directions))
    for k, m in enumerate(muscles):
        total = np.bincount(j, weights=res.column(f"activation_{m}").astype(float)[rows], minlength=len(res.directions))
        A[k] = np.where(n > 0, total / np.maximum(n, 1), np.nan)
    return A, muscles


def activation_heatmap(res: StoredResults, simulation: int) -> Figure:
    """Mean activation (0 to 1, fraction of maximal force) of each muscle per direction, per posture."""
    with st.style():
        fig = st.new_figure(10.0, 0.9 + 0.34 * max(len(res.muscles), 4))
        axes = fig.subplots(1, len(res.postures), squeeze=False)[0]
        im = None
        for ax, posture in zip(axes, res.postures, strict=True):
            A, muscles = mean_activations(res, simulation, posture)
            ax.grid(False)
            im = ax.imshow(A, cmap=st.HEATMAP_CMAP, vmin=0, vmax=1, aspect="auto")
            ax.set_xticks(range(len(res.directions)), res.directions)
            ax.set_yticks(range(len(muscles)), muscles)
            ax.set_xlabel("force direction at the thumb tip")
            ax.set_title(f"{posture} pinch")
            for (k, j), v in np.ndenumerate(A):
                if np.isfinite(v):
                    ax.text(
                        j, k, f"{v:.2f}", ha="center", va="center", fontsize=8, color="black" if v > 0.55 else "white"
                    )
            for s in ax.spines.values():
                s.set_visible(False)
        if im is not None:
            fig.colorbar(im, ax=list(axes), label="mean activation (fraction of maximal force)", shrink=0.9)
        fig.suptitle(f"Muscle activation patterns, {cell_label(simulation)}: mean over certified samples")
    return fig


def solver_agreement_figure(pairs: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]], base: str) -> Figure:
    """Scatter of per-sample force: ``base`` solver (x) against each other solver (y), coloured by
    direction. ``pairs``: {other solver: (base force_N, other force_N, direction names)}."""
    with st.style():
        fig = st.new_figure(4.2 * max(1, len(pairs)) + 1.0, 4.2)
        axes = fig.subplots(1, max(1, len(pairs)), squeeze=False)[0]
        for ax, (other, (x, y, d)) in zip(axes, pairs.items(), strict=False):  # one empty axis without pairs
            for name, colour in st.DIRECTION_COLOURS.items():
                sel = d == name
                if sel.any():
                    ax.scatter(x[sel], y[sel], s=6, color=colour, label=name, alpha=0.8, lw=0)
            hi = float(np.nanmax(np.concatenate([x, y]))) if x.size else 1.0
            ax.plot([0, hi], [0, hi], color="#555555", lw=0.8, ls="--")
            ax.set_xlabel(f"force, {base} (N)")
            ax.set_ylabel(f"force, {other} (N)")
            ax.set_aspect("equal", adjustable="box")
            ax.grid(True, axis="both")
        axes[0].legend(loc="upper left", frameon=False, markerscale=2)
        fig.suptitle("Solver agreement on the same samples (certified by both)")
    return fig
