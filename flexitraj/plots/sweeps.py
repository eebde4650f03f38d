"""Figures of many runs: a sweep's summary (a metric against a varied field, heat
maps over two axes) and the control-law comparison's grouped bars.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from flexitraj.plots.base import _finish, new_figure

def _sweep_label(key: str) -> str:
    return key.replace("joints.", "").replace("reference.", "")


def _sweep_fmt(v: Any) -> str:
    import json
    if isinstance(v, float):
        return f"{v:.4g}"
    return json.dumps(v) if not isinstance(v, str) else v


def sweep_summary_figures(rows: Sequence[Mapping], sweep, *, metric: str = "zmp_error_max"
                          ) -> dict:
    """Figures of a sweep's rows (:func:`flexitraj.sweep.read_results`) for its
    :class:`flexitraj.sweep.Sweep`.

    * ``<metric>_vs_<field>``: the metric [mm for lengths] against the first numeric
      field, a curve per reference kind (and per value of the other fields, up to 12);
      failed cases are marked x on the axis;
    * ``<metric>_heatmap``: over the first two numeric axes (grid sweeps), a panel per
      reference kind, the worst value over any other axes; failed cells marked x.

    Returns ``{name: matplotlib.figure.Figure}`` (nothing is shown).
    """
    from collections import OrderedDict

    from flexitraj.analysis.metrics import METRIC_INFO
    from flexitraj.analysis.metrics import is_number
    from flexitraj.description.types import REFERENCE_KINDS as KINDS
    figs = {}
    num = sweep.numeric_fields
    if not num or not rows:
        return figs
    label, unit = METRIC_INFO.get(metric, (metric, ""))
    scale, unit = (1e3, "mm") if unit == "m" else (1.0, unit)
    ylab = f"{label} [{unit}]" if unit else label
    x = num[0]
    others = [k for k in sweep.fields if k not in (x, "reference")]
    kinds = [k for k in KINDS if any(r.get("reference") == k for r in rows)]

    # ---- metric against the first numeric field
    fig = new_figure(7.5, 4.6)
    ax = fig.subplots()
    ax.grid(True, alpha=0.35)
    style = {"rigid": dict(ls="--", marker="s"), "elastic": dict(ls="-", marker="o")}
    randomized = x in {k for k, _, _ in sweep.ranges}
    series = OrderedDict()
    for r in rows:
        if r.get(x) is None:
            continue
        combo = tuple(_sweep_fmt(r.get(k)) for k in others) if not randomized else ()
        series.setdefault((r.get("reference"), combo), []).append(r)
    drawn = 0
    failed_x = []
    for (kind, combo), rs in series.items():
        rs = sorted(rs, key=lambda r: r[x])
        good = [r for r in rs if r.get("ok") and r.get(metric) is not None]
        failed_x += [r[x] for r in rs if not r.get("ok")]
        if not good or drawn >= 12:
            continue
        name = f"{kind} reference" + (", " + ", ".join(f"{_sweep_label(k)} = {v}"
                                                        for k, v in zip(others, combo))
                                      if combo else "")
        st = dict(style.get(kind, {}))
        if randomized:
            st["ls"] = "none"
        ax.plot([r[x] for r in good], [scale * r[metric] for r in good], ms=4, lw=1.3,
                label=name, **st)
        drawn += 1
    if failed_x:                      # on the x axis, whatever the y scale
        ax.plot(failed_x, [0.0] * len(failed_x), "x", color="tab:red", ms=8, mew=2,
                label=f"failed ({len(failed_x)})", clip_on=False,
                transform=ax.get_xaxis_transform())
    xs = [r[x] for r in rows if is_number(r.get(x))]
    if xs and min(xs) > 0 and max(xs) / min(xs) >= 20:
        ax.set_xscale("log")
    ys = [scale * r[metric] for r in rows if r.get("ok") and is_number(r.get(metric))]
    if ys and min(ys) > 0 and max(ys) / min(ys) >= 30:
        ax.set_yscale("log")          # e.g. rigid vs elastic references: decades apart
    elif ys:
        ax.set_ylim(bottom=0.0)
    ax.set_xlabel(_sweep_label(x))
    ax.set_ylabel(ylab)
    if drawn or failed_x:
        ax.legend(fontsize=8, loc="best")
    title = sweep.description or Path(sweep.file).stem
    fig.suptitle(f"{title}: {label} against {_sweep_label(x)}", fontsize=12)
    figs[f"{metric}_vs_{_sweep_safe(x)}"] = fig

    # ---- heat map over two axes
    grid_axes = [k for k, _ in sweep.axes if k in num]
    if len(grid_axes) >= 2 and kinds:
        a1, a2 = grid_axes[:2]
        v1 = list(dict(sweep.axes)[a1])
        v2 = list(dict(sweep.axes)[a2])
        rest = [k for k in sweep.fields if k not in (a1, a2, "reference")]
        fig = new_figure(4.6 * len(kinds) + 0.8, 4.2)
        axs = fig.subplots(1, len(kinds), squeeze=False).ravel()
        for ax, kind in zip(axs, kinds):
            Z = np.full((len(v2), len(v1)), np.nan)
            bad = np.zeros_like(Z, bool)
            for r in rows:
                if r.get("reference") != kind or r.get(a1) not in v1 or r.get(a2) not in v2:
                    continue
                i, j = v2.index(r[a2]), v1.index(r[a1])
                if not r.get("ok") or r.get(metric) is None:
                    bad[i, j] = True
                    continue
                val = scale * r[metric]
                Z[i, j] = val if np.isnan(Z[i, j]) else max(Z[i, j], val)
            im = ax.imshow(Z, origin="lower", aspect="auto", cmap="viridis")
            ax.set_xticks(range(len(v1)), [_sweep_fmt(v) for v in v1], fontsize=8)
            ax.set_yticks(range(len(v2)), [_sweep_fmt(v) for v in v2], fontsize=8)
            ax.set_xlabel(_sweep_label(a1))
            ax.set_ylabel(_sweep_label(a2))
            ax.set_title(f"{kind} reference", fontsize=10)
            finite = Z[np.isfinite(Z)]
            mid = (finite.min() + finite.max()) / 2 if finite.size else 0.0
            for i in range(len(v2)):
                for j in range(len(v1)):
                    if np.isfinite(Z[i, j]):   # "x": some case of the cell failed
                        ax.text(j, i, f"{Z[i, j]:.3g}" + (" x" if bad[i, j] else ""),
                                ha="center", va="center", fontsize=7,
                                color="white" if Z[i, j] < mid else "black")
                    elif bad[i, j]:
                        ax.text(j, i, "x", ha="center", va="center", fontsize=12,
                                color="tab:red", fontweight="bold")
            fig.colorbar(im, ax=ax, label=ylab)
        extra = f" (worst over {', '.join(_sweep_label(k) for k in rest)})" if rest else ""
        fig.suptitle(f"{title}: {label}{extra}; x = failed", fontsize=11)
        figs[f"{metric}_heatmap"] = fig
    return figs


def _sweep_safe(key: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in key).strip("_")


# --------------------------------------------------------------------------- control laws
def _estimate(e):
    """An estimate of a laws row: a factor (float) or a label (str, e.g. "identified")."""
    try:
        return float(e)
    except (TypeError, ValueError):
        return str(e)


def _same_estimate(a, b) -> bool:
    a, b = _estimate(a), _estimate(b)
    if isinstance(a, float) and isinstance(b, float):
        return abs(a - b) < 1e-12
    return a == b


def plot_laws(rows: Sequence[Mapping], laws: Sequence[str], estimates: Sequence,
              path=None, *, title: str = "control laws", dpi: int = 120):
    """Grouped bars of the closed-loop max ``|ZMP − ZMP°|`` [mm] (log scale) per stiffness
    estimate (a factor, or a label such as "identified": the per-joint identified
    values), one bar per control law, one panel per reference kind (rows of
    :func:`flexitraj.sweep.law_comparison.laws_rows`). Failed cases are hatched at their last value.

    Returns the Figure, or the path written when ``path`` is given.
    """
    fig = new_figure(11.0, 4.2)
    axes = fig.subplots(1, 2, sharey=True)
    width = 0.8 / max(len(laws), 1)
    x = np.arange(len(estimates))
    for ax, kind in zip(axes, ("rigid", "elastic")):
        for i, law in enumerate(laws):
            vals, failed = [], []
            for e in estimates:
                r = next((r for r in rows if r["law"] == law and r["reference"] == kind
                          and r["estimate"] is not None
                          and _same_estimate(r["estimate"], e)), None)
                v = None if r is None else r.get("max_zmp_error_m")
                vals.append(np.nan if v is None else 1e3 * float(v))
                failed.append(r is not None and not r["success"])
            bars = ax.bar(x + (i - (len(laws) - 1) / 2) * width, vals, width, label=law)
            for b, f in zip(bars, failed):
                if f:
                    b.set_hatch("xx")
        ax.set_yscale("log")
        ax.set_xticks(x, [f"{_estimate(e):g}" if isinstance(_estimate(e), float) else str(e)
                          for e in estimates])
        ax.set_xlabel("stiffness estimate (× true C, Bξ; identified: per joint)")
        ax.set_title(f"{kind} reference")
        ax.grid(True, axis="y", which="both", alpha=0.3)
    axes[0].set_ylabel("max |ZMP − ZMP°| [mm]")
    axes[1].legend(fontsize=8)
    _finish(fig, title)
    if path is None:
        return fig
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path
