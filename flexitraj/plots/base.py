"""The canvas of every figure: a Figure on an Agg canvas, the styles, saving PNGs.

Figures are built with the object-oriented API (:class:`matplotlib.figure.Figure` on an
Agg canvas), never through ``pyplot``: nothing depends on a display or on the global
backend, nothing is shown, and figures are garbage-collected like any object.
Reference curves are dashed (:data:`REF_STYLE`), simulated ones solid (:data:`SIM_STYLE`).
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from flexitraj.analysis.metrics import uniform_grid

REF_STYLE = dict(ls="--", lw=1.4)
SIM_STYLE = dict(ls="-", lw=1.1)
WRENCH = (("F_x", "N"), ("F_y", "N"), ("F_z", "N"), ("M_x", "N m"), ("M_y", "N m"),
          ("M_z", "N m"))


# --------------------------------------------------------------------------- basics
def new_figure(width: float = 8.0, height: float = 5.0) -> Figure:
    """A Figure on an Agg canvas (constrained layout), independent of pyplot."""
    fig = Figure(figsize=(width, height), layout="constrained", dpi=100)
    FigureCanvasAgg(fig)
    return fig


def _grid(n: int, *, ncols: int | None = None, cell=(3.3, 2.3), sharex=True):
    n = max(int(n), 1)
    ncols = ncols or min(n, 3 if n > 4 else 2 if n > 1 else 1)
    nrows = int(np.ceil(n / ncols))
    fig = new_figure(cell[0] * ncols + 0.6, cell[1] * nrows + 0.7)
    axes = fig.subplots(nrows, ncols, sharex=sharex, squeeze=False).ravel()
    for ax in axes[n:]:
        fig.delaxes(ax)
    for ax in axes[:n]:
        ax.grid(True, alpha=0.35)
    # shared x axes label only the grid's last row: a column whose last cells were
    # removed needs the tick labels on its lowest panel
    for ax in column_bottoms(axes[:n]):
        ax.xaxis.set_tick_params(which="both", labelbottom=True)
    return fig, list(axes[:n])


def column_bottoms(axes) -> list:
    """The lowest of ``axes`` (subplots of one grid) in each column, left to right."""
    lowest: dict[int, tuple[int, object]] = {}
    for ax in axes:
        spec = ax.get_subplotspec()
        col, row = spec.colspan.start, spec.rowspan.stop
        if col not in lowest or row > lowest[col][0]:
            lowest[col] = (row, ax)
    return [lowest[c][1] for c in sorted(lowest)]


def _ref_grid(reference, dt: float = 1.0e-3) -> np.ndarray:
    return uniform_grid(float(reference.duration), dt)


def _sim_label(simulation, label: str | None) -> str:
    if label:
        return label
    kind = getattr(simulation, "kind", None)
    return f"simulated ({kind} ref.)" if kind else "simulated"


def _ref_label(reference) -> str:
    return f"{getattr(reference, 'kind', '')} reference °".strip()


def _cols(values, src_names, names) -> np.ndarray:
    src_names = tuple(src_names)
    pos = {nm: i for i, nm in enumerate(src_names)}
    return np.asarray(values)[:, [pos[nm] for nm in names]]


def _sim_names(simulation, attr, fallback):
    names = tuple(getattr(simulation, attr, ()) or ())
    return names or tuple(fallback)


def _finish(fig: Figure, title: str) -> Figure:
    fig.suptitle(title, fontsize=12)
    return fig


def _legend_once(axes, **kw):
    axes[0].legend(fontsize=8, loc="best", **kw)


def save_figures(figs: Mapping[str, Figure], folder, *, dpi: int = 120) -> list[Path]:
    """Write each Figure as ``folder/<name>.png``; returns the paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for name, fig in figs.items():
        stem = "".join(c if c.isalnum() or c in "_-.+=" else "_" for c in str(name))
        p = folder / (stem if stem.lower().endswith(".png") else stem + ".png")
        fig.savefig(p, dpi=dpi)
        out.append(p)
    return out
