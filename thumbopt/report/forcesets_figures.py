"""Figures of feasible force sets: the polytope in 3-D with direction arrows, latitude/longitude
force maps, and the distribution of set volumes. Pure functions of arrays (built under the
report style, never through pyplot); used by the report's force-set section and by
``thumbopt forceset --plot`` / ``thumbopt forceset map --plot``.

Tip frame: +x palmar, +y ulnar, +z proximal (N). Map coordinates: longitude from palmar (0 deg)
toward ulnar (90 deg), dorsal at 180 deg, radial at -90 deg; latitude toward proximal (+90 deg),
distal at -90 deg (:mod:`thumbopt.forcesets.directions`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mpl_toolkits.mplot3d  # noqa: F401 - registers the 3-D projection
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from thumbopt.report import style as st

SET_FACE = st.OKABE_ITO["sky_blue"]
SET_EDGE = "#2b4a5e"
MAP_CMAP = st.HEATMAP_CMAP


@dataclass(frozen=True)
class Arrow:
    """A force arrow from the origin: ``vector_N`` (3,), drawn solid (``dashed=False``) or dashed."""

    label: str
    vector_N: np.ndarray
    colour: str
    dashed: bool = False


@dataclass(frozen=True)
class SetPanel:
    """One polytope to draw: vertices (V, 3) N, facet polygons (vertex index lists), arrows, title."""

    title: str
    vertices_N: np.ndarray
    polygons: Sequence[Sequence[int]]
    arrows: Sequence[Arrow] = ()


def padded_faces(V: np.ndarray, polygons: Sequence[Sequence[int]]) -> np.ma.MaskedArray | None:
    """(faces, most vertices, 3) N: the polygons of at least 3 vertices, each padded to the longest
    one with copies of its last vertex, the padding masked (None for no polygon).

    matplotlib (3.11) keeps polygons of different vertex counts in an array made by ``np.empty``
    and takes the axes' limits from all of it, its padding included: whatever that memory held
    (now and then numbers near the float64 maximum) made the limits overflow, and a report's
    3-D figure failed at random ("Axis limits cannot be NaN or Inf"; matplotlib issue #32272).
    Given this masked array it keeps these values, finite and on the set, for the limits, and
    draws each polygon without its masked vertices."""
    faces = [list(p) for p in polygons if len(p) >= 3]
    if not faces:
        return None
    longest = max(len(f) for f in faces)
    index = np.array([f + [f[-1]] * (longest - len(f)) for f in faces], dtype=np.intp)
    mask = np.arange(longest)[None, :] >= np.array([len(f) for f in faces])[:, None]
    return np.ma.MaskedArray(V[index], mask=np.broadcast_to(mask[:, :, None], (*mask.shape, 3)).copy())


def _draw_set(ax, panel: SetPanel) -> None:
    V = np.asarray(panel.vertices_N, dtype=float).reshape(-1, 3)
    faces = padded_faces(V, panel.polygons)
    if faces is not None:
        ax.add_collection3d(
            Poly3DCollection(faces, facecolor=SET_FACE, edgecolor=SET_EDGE, linewidths=0.35, alpha=0.28)
        )
    reach = [np.abs(V).max(initial=0.0)]
    for a in panel.arrows:
        x, y, z = np.asarray(a.vector_N, dtype=float)
        if a.dashed:
            ax.plot([0, x], [0, y], [0, z], color=a.colour, lw=1.6, ls="--")
            ax.scatter([x], [y], [z], color=a.colour, s=14, depthshade=False)
        else:
            ax.quiver(0, 0, 0, x, y, z, color=a.colour, lw=1.8, arrow_length_ratio=0.12)
        reach.append(float(np.abs([x, y, z]).max()))
    r = 1.05 * max(max(reach), 1e-9)
    lo = V.min(axis=0, initial=0.0) if len(V) else np.zeros(3)
    hi = V.max(axis=0, initial=0.0) if len(V) else np.zeros(3)
    for a in panel.arrows:
        lo = np.minimum(lo, a.vector_N)
        hi = np.maximum(hi, a.vector_N)
    centre = (lo + hi) / 2
    half = max(float((hi - lo).max()) / 2 * 1.08, r * 0.05)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("palmar +x (N)", labelpad=2)
    ax.set_ylabel("ulnar +y (N)", labelpad=2)
    ax.set_zlabel("proximal +z (N)", labelpad=2)
    ax.tick_params(labelsize=7, pad=0)
    ax.view_init(elev=18, azim=-58)
    ax.set_title(panel.title, fontsize=9.5)


def _legend(fig: Figure, panels: Sequence[SetPanel]) -> None:
    seen: dict[str, Line2D] = {}
    for p in panels:
        for a in p.arrows:
            key = a.label
            if key not in seen:
                seen[key] = Line2D([], [], color=a.colour, lw=1.8, ls="--" if a.dashed else "-")
    handles = [Line2D([], [], color=SET_FACE, lw=6, alpha=0.6)] + list(seen.values())
    labels = ["feasible force set"] + list(seen)
    fig.legend(handles, labels, loc="outside lower center", ncol=min(3, len(labels)), frameon=False, fontsize=8)


def polytope_figure(panels: Sequence[SetPanel], title: str = "", *, width_in: float | None = None) -> Figure:
    """One 3-D panel per set, side by side, with one legend for the arrows."""
    panels = list(panels)
    with st.style():
        w = width_in or min(10.0, max(7.0, 4.6 * len(panels) + 0.4))
        fig = st.new_figure(w, 5.2)
        for i, p in enumerate(panels):
            ax = fig.add_subplot(1, len(panels), i + 1, projection="3d")
            _draw_set(ax, p)
        _legend(fig, panels)
        if title:
            fig.suptitle(title)
    return fig


@dataclass(frozen=True)
class MapPanel:
    """One map: values (n_lat, n_lon) on the grid's cell centres, a title and the colour bar's label."""

    title: str
    values: np.ndarray
    label: str = "maximal force (N)"


@dataclass(frozen=True)
class MapMark:
    """A marked direction on the maps (longitude, latitude in degrees) with its label."""

    label: str
    lon_deg: float
    lat_deg: float
    colour: str = "white"


def _edges(centres: np.ndarray, lo: float, hi: float) -> np.ndarray:
    step = float(centres[1] - centres[0]) if len(centres) > 1 else hi - lo
    return np.concatenate([[centres[0] - step / 2], centres + step / 2]).clip(lo, hi)


def force_map_figure(
    lon: np.ndarray,
    lat: np.ndarray,
    panels: Sequence[MapPanel],
    marks: Sequence[MapMark] = (),
    title: str = "",
    *,
    shared_scale: bool = True,
) -> Figure:
    """Latitude/longitude heat maps (like vectormap), one per panel, stacked vertically."""
    panels = list(panels)
    with st.style():
        fig = st.new_figure(9.0, 0.6 + 3.5 * len(panels))
        axes = fig.subplots(len(panels), 1, squeeze=False)[:, 0]
        finite = [np.asarray(p.values)[np.isfinite(p.values)] for p in panels]
        vmax = max((float(f.max()) for f in finite if f.size), default=1.0)
        xe, ye = _edges(np.asarray(lon), -180, 180), _edges(np.asarray(lat), -90, 90)
        for ax, p, f in zip(axes, panels, finite, strict=True):
            top = vmax if shared_scale else (float(f.max()) if f.size else 1.0)
            mesh = ax.pcolormesh(xe, ye, np.asarray(p.values), cmap=MAP_CMAP, vmin=0.0, vmax=top, shading="flat")
            fig.colorbar(mesh, ax=ax, label=p.label, pad=0.01, fraction=0.04)
            for m in marks:
                at_seam = abs(abs(m.lon_deg) - 180.0) < 1e-6  # dorsal: on both edges, labelled on the left
                lons = [-180.0, 180.0] if at_seam else [m.lon_deg]
                ax.scatter(
                    lons,
                    [m.lat_deg] * len(lons),
                    s=36,
                    facecolor="none",
                    edgecolor=m.colour,
                    lw=1.4,
                    zorder=3,
                    clip_on=False,
                )
                right = lons[0] > 120  # labels near the right edge go to the left of their mark
                ax.annotate(
                    m.label,
                    (lons[0], m.lat_deg),
                    xytext=(-5 if right else 5, 4),
                    textcoords="offset points",
                    fontsize=8,
                    color=m.colour,
                    zorder=4,
                    annotation_clip=False,
                    ha="right" if right else "left",
                )
            ax.set_xlim(-180, 180)
            ax.set_ylim(-90, 90)
            ax.set_xticks(np.arange(-180, 181, 45))
            ax.set_yticks(np.arange(-90, 91, 30))
            ax.set_xlabel("longitude (deg): palmar 0, ulnar 90, dorsal ±180, radial −90")
            ax.set_ylabel("latitude (deg): proximal +90, distal −90")
            ax.grid(False)
            ax.set_title(p.title)
        if title:
            fig.suptitle(title)
    return fig


def volume_distribution_figure(groups: dict[str, np.ndarray], title: str = "", unit: str = "volume (N^3)") -> Figure:
    """Box plots (median, quartiles, 5-95 % whiskers) of per-sample values per group, log scale."""
    names = list(groups)
    with st.style():
        fig = st.new_figure(10.0, 0.9 + 0.32 * max(len(names), 4))
        ax = fig.subplots()
        data = [np.asarray(groups[n], dtype=float)[np.isfinite(groups[n]) & (np.asarray(groups[n]) > 0)] for n in names]
        style: dict[str, Any] = dict(
            whis=(5, 95),
            showfliers=False,
            widths=0.6,
            medianprops={"color": st.OKABE_ITO["vermillion"]},
            boxprops={"color": st.OURS},
            whiskerprops={"color": st.OURS},
            capprops={"color": st.OURS},
        )
        try:  # matplotlib >= 3.10
            ax.boxplot(data, orientation="horizontal", **style)
        except TypeError:
            ax.boxplot(data, vert=False, **style)
        ax.set_yticks(np.arange(1, len(names) + 1), names)
        ax.invert_yaxis()
        ax.set_xscale("log")
        ax.set_xlabel(unit + ", log scale")
        ax.grid(True, axis="x")
        if title:
            fig.suptitle(title)
    return fig
