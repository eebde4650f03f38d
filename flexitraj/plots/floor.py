"""Figures of floor runs (``plant="mujoco-floor"``): the stance foot's tilt and centre
of pressure over time, and stick figures drawn from MuJoCo's link frames with the sole.
"""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from flexitraj.plots.base import SIM_STYLE, _finish, new_figure

def plot_floor(runs: Mapping[str, Any], *, foot, title: str | None = None) -> Figure:
    """The stance foot on the floor (``plant="mujoco-floor"`` runs) over time.

    ``runs`` maps a label (e.g. "rigid reference") to a floor simulation (``t``,
    ``foot_tilt`` [rad], ``cop`` (m, 2) [m], ``zmp_ref``). Rows: foot tilt [mrad];
    CoP x and CoP y [m] with the reference's ZMP° (dotted) and the foot (grey).
    """
    lo, hi = foot.bounds()
    fig = new_figure(8.0, 7.0)
    axes = fig.subplots(3, 1, sharex=True)
    for k, (lab, sim) in enumerate(runs.items()):
        t = np.asarray(sim.t, float)
        axes[0].plot(t, 1e3 * np.asarray(sim.foot_tilt, float), color=f"C{k}", label=lab,
                     **SIM_STYLE)
        cop = np.asarray(sim.cop, float)
        zr = np.asarray(sim.zmp_ref, float)
        for i in (0, 1):
            axes[i + 1].plot(t, cop[:, i], color=f"C{k}", label=f"CoP, {lab}", **SIM_STYLE)
            axes[i + 1].plot(t, zr[:, i], color=f"C{k}", ls=":", lw=1.0,
                             label=f"ZMP°, {lab}")
    axes[0].set_ylabel("foot tilt [mrad]")
    for i, axis in ((0, "x"), (1, "y")):
        axes[i + 1].axhspan(lo[i], hi[i], color="0.85", alpha=0.6, lw=0, label="foot")
        axes[i + 1].set_ylabel(f"CoP {axis} [m]")
    for ax in axes:
        ax.grid(True, alpha=0.35)
    axes[-1].set_xlabel("t [s]")
    axes[0].legend(fontsize=8, loc="best")
    axes[1].legend(fontsize=7, loc="best", ncol=2)
    return _finish(fig, title or "Stance foot on the floor: tilt and centre of pressure")


def plot_floor_stick(runs: Mapping[str, Any], *, frames: int = 6, view: str = "front",
                     title: str | None = None) -> Figure:
    """Stick figures of floor runs (``plant="mujoco-floor"``) with the stance sole.

    ``runs`` maps a label to a floor simulation (``t``, ``link_positions`` (m, nj, 3),
    ``link_parents``, ``sole_position``, ``sole_corner_positions`` (m, 4, 3) [m]).
    One panel per run, ``frames`` instants from the first to the last sample (later
    ones darker), seen from the front (``view="front"``: y–z) or the side (x–z); the
    floor is the line z = 0, the stance sole its box outline.
    """
    dims = {"front": (1, 2), "side": (0, 2)}[view]
    fig = new_figure(4.0 * len(runs), 5.0)
    axes = np.atleast_1d(fig.subplots(1, len(runs), sharey=True))
    for ax, (lab, sim) in zip(axes, runs.items()):
        P = np.asarray(sim.link_positions, float)
        S = np.asarray(sim.sole_position, float)
        C = np.asarray(sim.sole_corner_positions, float)
        idx = np.unique(np.linspace(0, len(P) - 1, frames).round().astype(int))
        for n, k in enumerate(idx):
            shade = str(0.75 - 0.75 * n / max(len(idx) - 1, 1))
            segs = []
            for i, par in enumerate(sim.link_parents):
                a = S[k] if par < 0 else P[k, par]
                segs.append([a[list(dims)], P[k, i][list(dims)]])
            ax.add_collection(LineCollection(segs, colors=shade, linewidths=1.6))
            c = C[k][[0, 1, 3, 2, 0]] if view == "front" else C[k][[0, 2, 3, 1, 0]]
            ax.plot(c[:, dims[0]], c[:, dims[1]], color="C3", lw=1.0, alpha=0.8)
            top = P[k, int(np.argmax(P[k, :, 2]))]          # the highest link frame
            ax.annotate(f"{sim.t[k]:.2f} s", top[list(dims)], fontsize=7, color=shade,
                        ha="center", va="bottom")
        ax.axhline(0.0, color="0.3", lw=1.0)
        ax.set_aspect("equal", adjustable="datalim")
        ax.autoscale_view()
        ax.set_xlabel(f"{'xyz'[dims[0]]} [m]")
        ax.set_title(lab, fontsize=9)
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("z [m]")
    return _finish(fig, title or f"On the floor, seen from the {view} (later: darker)")
