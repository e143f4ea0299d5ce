"""A report figure (matplotlib, object API, Agg canvas: no display, no pyplot state), the
report's style and colours, and ``png(plot)``, which renders a figure to PNG bytes with no
timestamp and no software metadata, so the same study gives the same bytes."""

from __future__ import annotations

import io
from dataclasses import dataclass

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogLocator


DPI = 110
STYLE = {"font.size": 9, "axes.titlesize": 10, "axes.labelsize": 9, "legend.fontsize": 8, "axes.grid": True,
         "grid.alpha": 0.3, "axes.spines.top": False, "axes.spines.right": False, "font.family": "DejaVu Sans",
         "svg.hashsalt": "wingopt", "image.cmap": "viridis"}
#: One colour per method, model, partition and role, on every figure.
COLOURS = {"raw": "#8c8c8c", "marginal": "#e1a03c", "global_joint": "#1f77b4", "support_mondrian": "#2ca02c",
           "support_normalised": "#17becf", "weighted_joint": "#9467bd",
           "physics_ensemble": "#1f77b4", "physics_single": "#6baed6", "lightgbm": "#2ca02c",
           "compact_mlp": "#e1a03c", "ridge": "#8c8c8c", "train": "#1f77b4", "validation": "#6baed6",
           "calibration": "#000000", "id_test": "#2ca02c", "hidden": "#9467bd", "ood": "#d62728",
           "min_drag": "#1f77b4", "min_bending": "#d62728", "min_directional": "#2ca02c", "knee": "#9467bd",
           "diverse": "#8c8c8c", "paper": "#000000"}
MARKERS = {"min_drag": "o", "min_bending": "s", "min_directional": "^", "knee": "D"}


@dataclass
class Plot:
    """A built figure: its key, title and caption on the page, and the matplotlib figure."""

    key: str
    title: str
    caption: str
    figure: Figure


def new_figure(w: float = 6.4, h: float = 3.8) -> Figure:
    """An empty figure, ``w`` x ``h`` inches, on its own Agg canvas."""
    fig = Figure(figsize=(w, h), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def log_labels(axis) -> None:
    """Plain-number labels at 1, 2 and 5 of each decade of a log axis."""
    axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(FuncFormatter(lambda v, _: ""))


def png(plot: Plot) -> bytes:
    """The figure as PNG bytes, without the software metadata, so the same figure gives the same bytes."""
    buf = io.BytesIO()
    plot.figure.savefig(buf, format="png", dpi=DPI, metadata={"Software": None})
    return buf.getvalue()


def style():
    """The report's matplotlib style, as a context (rcParams restored afterwards)."""
    from matplotlib import rc_context

    return rc_context(STYLE)
