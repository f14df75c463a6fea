"""Figures of the path-fit report (matplotlib, Agg backend): analogs of the seed's Figs. 5 and 4.

- :func:`fig5`: fitted against Pearlman's endpoint forces in the proximal-palmar plane (Pearlman's
  radial view), with the +-1 SD region (radial-view direction SD and magnitude SD), one panel per
  muscle and posture.
- :func:`fig4`: model moment arms against Smutz 1998 mean +- SD at CMC flexion, CMC abduction and
  MCP flexion (flexion and abduction positive), both postures.

Colours: the Okabe-Ito colour-blind-safe palette (:data:`thumbopt.pathfit.report.COLOURS`).
``fig5_figure``/``fig4_figure`` build ``matplotlib.figure.Figure`` objects (no pyplot; drawn by
Agg when saved); ``fig5``/``fig4`` write ``<stem>.png`` and ``<stem>.svg`` and return both paths.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from thumbopt.model.spec import INTRINSIC
from thumbopt.pathfit.report import COLOURS, DOF_LABEL, FIG4_DOFS, POSTURES, PathfitReport, radial_view, sd_region


def _save(fig, stem: Path) -> list[Path]:
    from thumbopt.files import atomic_write

    out = [stem.with_suffix(".png"), stem.with_suffix(".svg")]
    atomic_write(out[0], lambda tmp: fig.savefig(tmp, format="png", dpi=150, bbox_inches="tight"))
    atomic_write(out[1], lambda tmp: fig.savefig(tmp, format="svg", bbox_inches="tight"))
    return out


def fig5_figure(rep: PathfitReport) -> Figure:
    from matplotlib.patches import Polygon

    muscles = [m for m in INTRINSIC if any(r.muscle == m for r in rep.forces)]
    fig = Figure(figsize=(3.0 * len(muscles), 7.0))
    axes = fig.subplots(len(POSTURES), len(muscles), squeeze=False)
    arms = {(r.muscle, r.posture): r.comparison for r in rep.arms_forces}
    for i, posture in enumerate(POSTURES):
        for j, m in enumerate(muscles):
            ax = axes[i, j]
            c = next(r.comparison for r in rep.forces if r.muscle == m and r.posture == posture)
            poly = sd_region(c)
            ax.add_patch(
                Polygon(
                    poly,
                    closed=True,
                    facecolor=COLOURS["sd"],
                    alpha=0.35,
                    edgecolor="none",
                    label="Pearlman 2004 mean +- 1 SD",
                )
            )
            # Pearlman's mean drawn widest and first, so an equal model vector shows inside it
            vecs = [
                (radial_view(c.target_force_N), COLOURS["target"], "-", 3.2, "Pearlman 2004 mean"),
                (radial_view(c.model_force_N), COLOURS["fit"], "-", 1.5, "model (fitted path)"),
            ]
            if (m, posture) in arms:
                vecs.append((radial_view(arms[(m, posture)].model_force_N), COLOURS["arms"], "--", 1.5, "ARMS model"))
            lim = max(np.abs(poly).max(), *[max(abs(a), abs(b)) for (a, b), *_ in vecs]) * 1.15 + 0.05
            for (x, y), col, ls, lw, lab in vecs:
                ax.annotate(
                    "",
                    xy=(x, y),
                    xytext=(0.0, 0.0),
                    arrowprops={
                        "arrowstyle": "-|>",
                        "color": col,
                        "lw": lw,
                        "linestyle": ls,
                        "shrinkA": 0,
                        "shrinkB": 0,
                        "mutation_scale": 8 + 3 * lw,
                    },
                )
                ax.plot([], [], color=col, linestyle=ls, lw=lw, label=lab)
            ax.axhline(0.0, color="0.8", lw=0.6)
            ax.axvline(0.0, color="0.8", lw=0.6)
            ax.set_xlim(-lim, lim)
            ax.set_ylim(-lim, lim)
            ax.set_aspect("equal")
            ax.set_title(f"{m}, {posture}", fontsize=10)
            if i == len(POSTURES) - 1:
                ax.set_xlabel("proximal force (N)")
            if j == 0:
                ax.set_ylabel("palmar force (N)")
            ax.tick_params(labelsize=8)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=9, frameon=False)
    fig.suptitle(
        "Tip forces in the proximal-palmar plane (Pearlman's radial view), at Pearlman's applied loads", fontsize=11
    )
    # A fixed layout, with the legend inside the figure (the report saves figures at their own
    # size): the panels are square (equal aspect) and their tick labels at most five characters
    # at Pearlman's loads, which these margins leave room for. tight_layout measured every tick
    # label of the 10 panels (0.36 s, a fifth of the report's path-fit figures).
    fig.subplots_adjust(left=0.05, right=0.99, bottom=0.14, top=0.86, wspace=0.3, hspace=0.32)
    return fig


def fig5(rep: PathfitReport, stem: str | Path) -> list[Path]:
    return _save(fig5_figure(rep), Path(stem))


def fig4_figure(rep: PathfitReport) -> Figure:
    muscles = [m for m in INTRINSIC if any(r.muscle == m for r in rep.moment_arms)]
    has_arms = any(r.arms_mm is not None for r in rep.moment_arms)
    fig = Figure(figsize=(10.0, 9.0))
    axes = fig.subplots(len(FIG4_DOFS), len(POSTURES), squeeze=False, sharey="row")
    width = 0.27 if has_arms else 0.38
    x = np.arange(len(muscles))
    for i, dof in enumerate(FIG4_DOFS):
        for j, posture in enumerate(POSTURES):
            ax = axes[i, j]
            rows = {r.muscle: r for r in rep.moment_arms if r.dof == dof and r.posture == posture}
            model = np.array([rows[m].model_mm for m in muscles])
            smean = np.array([np.nan if rows[m].smutz_mean_mm is None else rows[m].smutz_mean_mm for m in muscles])
            ssd = np.array([np.nan if rows[m].smutz_sd_mm is None else rows[m].smutz_sd_mm for m in muscles])
            off = -width if has_arms else -width / 2
            ax.bar(x + off, model, width, color=COLOURS["fit"], label="model (fitted paths)")
            ax.bar(
                x + off + width,
                np.nan_to_num(smean),
                width,
                color=COLOURS["smutz"],
                label="Smutz 1998 mean +- SD",
                yerr=np.nan_to_num(ssd),
                capsize=3,
                error_kw={"lw": 1.0},
            )
            if has_arms:
                arms = np.array([np.nan if rows[m].arms_mm is None else rows[m].arms_mm for m in muscles])
                ax.bar(x + off + 2 * width, np.nan_to_num(arms), width, color=COLOURS["arms"], label="ARMS model")
            for k, m in enumerate(muscles):
                if rows[m].smutz_mean_mm is None:
                    ax.text(x[k], 0.0, "does not\ncross", ha="center", va="bottom", fontsize=7, color="0.3")
                elif rows[m].sign_opposite:
                    ax.text(
                        x[k] + off,
                        model[k],
                        "*",
                        ha="center",
                        va="bottom" if model[k] >= 0 else "top",
                        fontsize=12,
                        color=COLOURS["seed"],
                    )
            ax.axhline(0.0, color="0.3", lw=0.8)
            ax.set_xticks(x)
            ax.set_xticklabels(muscles)
            if j == 0:
                ax.set_ylabel(f"{DOF_LABEL[dof]}\nmoment arm (mm)", fontsize=9)
            if i == 0:
                ax.set_title(f"{posture} pinch", fontsize=10)
            ax.tick_params(labelsize=8)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=9, frameon=False)
    fig.suptitle("Intrinsic moment arms against Smutz et al. 1998 (* = sign opposite to Smutz)", fontsize=11)
    fig.tight_layout(rect=(0, 0.035, 1, 0.97))
    return fig


def fig4(rep: PathfitReport, stem: str | Path) -> list[Path]:
    return _save(fig4_figure(rep), Path(stem))
