"""Figure style of the reports: the Okabe-Ito palette, sizes readable at 100 % zoom, Agg only.

Figures are built as :class:`matplotlib.figure.Figure` objects (never through ``pyplot``), so no
GUI backend is ever selected and no global figure state is touched: PNG is rendered by Agg and
SVG by matplotlib's SVG backend.
"""

from __future__ import annotations

import io
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any, Literal

import matplotlib
from matplotlib.figure import Figure

if TYPE_CHECKING:  # the names of the rcParams keys, for mypy only
    from matplotlib.typing import RcKeyType

#: Okabe & Ito (2008) colour-blind-safe palette.
OKABE_ITO = {
    "black": "#000000",
    "orange": "#E69F00",
    "sky_blue": "#56B4E9",
    "bluish_green": "#009E73",
    "yellow": "#F0E442",
    "blue": "#0072B2",
    "vermillion": "#D55E00",
    "reddish_purple": "#CC79A7",
}
#: Roles: what each colour stands for in every figure.
SIMULATION = OKABE_ITO["blue"]
HUMAN = "#999999"  # grey, as the seed's Fig. 3 shows the human data
PUBLISHED = "#999999"
OURS = OKABE_ITO["blue"]
POSTURE_COLOURS = {
    "lateral": OKABE_ITO["blue"],
    "opposition": OKABE_ITO["vermillion"],
    "both": OKABE_ITO["bluish_green"],
}
DIRECTION_COLOURS = {
    "palmar": OKABE_ITO["blue"],
    "dorsal": OKABE_ITO["orange"],
    "distal": OKABE_ITO["bluish_green"],
    "medial": OKABE_ITO["vermillion"],
    "lateral": OKABE_ITO["reddish_purple"],
}
BAND = OKABE_ITO["sky_blue"]
FAIL = OKABE_ITO["vermillion"]
#: Sequential map for activations: cividis is designed to read the same with colour-vision deficiency.
HEATMAP_CMAP = "cividis"

#: PNG resolution; the HTML shows the PNG at DISPLAY_DPI (so 10 pt text is ~13 px at 100 % zoom
#: and stays sharp on high-density screens).
PNG_DPI = 144
DISPLAY_DPI = 96

RC: dict[RcKeyType, Any] = {
    "font.size": 10,
    "axes.titlesize": 10.5,
    "axes.labelsize": 10,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "legend.fontsize": 9,
    "figure.titlesize": 11.5,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.grid": True,
    "axes.grid.axis": "y",
    "grid.color": "#dddddd",
    "grid.linewidth": 0.6,
    "axes.axisbelow": True,
    "svg.fonttype": "none",  # text stays text in the SVG (searchable, small)
    "svg.hashsalt": "thumbopt-report",  # reproducible SVG ids
    "path.simplify": True,
}


@contextmanager
def style():
    """Use the report's rcParams for building and saving figures."""
    with matplotlib.rc_context(RC):
        yield


def new_figure(
    width_in: float,
    height_in: float,
    layout: Literal["constrained", "compressed", "tight"] | None = "constrained",
    **kwargs,
) -> Figure:
    """A figure not attached to pyplot (rendered by Agg / the SVG backend on save).

    ``layout=None`` for large small-multiple grids: the caller places the axes (constrained layout
    costs seconds on a grid of 40 panels)."""
    return Figure(figsize=(width_in, height_in), layout=layout, **kwargs)


def render(fig: Figure, svg: bool = True) -> tuple[bytes, bytes | None, tuple[int, int]]:
    """(PNG bytes, SVG bytes or None without ``svg``, PNG size in pixels) of ``fig``."""
    with style():
        png = io.BytesIO()
        fig.savefig(png, format="png", dpi=PNG_DPI, metadata={"Software": None})
        vector = None
        if svg:
            buf = io.BytesIO()
            fig.savefig(buf, format="svg", metadata={"Date": None, "Creator": "thumbopt"})
            vector = buf.getvalue()
    w, h = fig.get_size_inches()
    return png.getvalue(), vector, (int(round(w * PNG_DPI)), int(round(h * PNG_DPI)))
