"""Figures of a walk reference: the top view, the stick figure over the walk, the feet's
loads and the motion, and two walks compared.

Every function takes a :class:`flexitraj.reference.walk.WalkReference` or a loaded
:class:`flexitraj.results.saved.SavedWalk` (their ``grid()``, ``phase_table()``,
``stick_nodes()``): the world frame, lengths in m, times in s.
"""
from __future__ import annotations

from typing import Mapping

import matplotlib
import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.patches import Polygon, Rectangle

from flexitraj.analysis.walk import LOADED, foot_rectangle
from flexitraj.plots.base import _finish, _grid, new_figure

SIDE_COLOR = {"left": "C0", "right": "C3"}


def _foot_params(walk, foot):
    if foot is not None:
        return np.asarray(foot.center, float), np.asarray(foot.size, float)
    a = getattr(walk, "arrays", None) or {}
    if "foot_center" in a:
        return np.asarray(a["foot_center"], float), np.asarray(a["foot_size"], float)
    raise ValueError("the walk's foot rectangle is not known: pass foot=")


def _footsteps(walk):
    """``[(side, (x, y)), ...]``: every footstep of the walk, in order, once each."""
    seen, out = set(), []
    for row in walk.phase_table():
        other = "left" if row["stance"] == "right" else "right"
        for side, p in ((row["stance"], row["root_at"]), (other, row["other_from"]),
                        (other, row["other_to"])):
            key = (side, round(float(p[0]), 6), round(float(p[1]), 6))
            if key not in seen:
                seen.add(key)
                out.append((side, np.asarray(p, float)))
    return out


def _draw_footsteps(ax, walk, foot, *, lw: float) -> None:
    """Every footstep of ``walk``: its sole's rectangle, coloured by side."""
    root = (walk.stats or {}).get("root_side", "right")
    center, size = _foot_params(walk, foot)
    for side, p in _footsteps(walk):
        lo, hi = foot_rectangle(center, size, side, root)
        ax.add_patch(Rectangle(p + lo, *(hi - lo), fill=False, ec=SIDE_COLOR[side], lw=lw))


def plot_walk_top(walk, *, foot=None, title: str | None = None,
                  run=None) -> "matplotlib.figure.Figure":
    """The walk from above: the footsteps (each sole's rectangle), the support polygons
    of the double supports, ZMP° and each foot's centre of pressure [m]; with ``run`` (a
    :class:`~flexitraj.simulation.result.WalkSimulation` of this walk) also the run's ZMP
    and each foot's CoP where it carries :data:`LOADED` of the weight."""
    from scipy.spatial import ConvexHull
    g = walk.grid()
    root = (walk.stats or {}).get("root_side", "right")
    center, size = _foot_params(walk, foot)
    fig = new_figure(10.0, 4.6)
    ax = fig.subplots()
    _draw_footsteps(ax, walk, foot, lw=1.4)
    first = True
    for row in walk.phase_table():
        if row["kind"] != "double":
            continue
        other = "left" if row["stance"] == "right" else "right"
        corners = []
        for side, p in ((row["stance"], row["root_at"]), (other, row["other_to"])):
            lo, hi = foot_rectangle(center, size, side, root)
            corners += [np.asarray(p) + [x, y] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])]
        corners = np.array(corners)
        hull = corners[ConvexHull(corners).vertices]
        ax.add_patch(Polygon(hull, closed=True, fc="0.85", ec="0.6", lw=0.6, alpha=0.5,
                             label="double-support polygon" if first else None))
        first = False
    fz = {side: -np.asarray(g[f"{side}_wrench"], float)[:, 2] for side in ("left", "right")}
    weight = float(walk.weight)
    for side in ("left", "right"):
        # where the foot carries LOADED of the weight (near a lift-off the CoP is a moment
        # over a vanishing load)
        on = fz[side] >= LOADED * weight
        cop = np.asarray(g[f"{side}_cop"], float)[on]
        ax.plot(cop[:, 0], cop[:, 1], ".", ms=1.2, color=SIDE_COLOR[side],
                label=f"CoP° {side} foot (loaded ≥ {100 * LOADED:g} %)")
    zmp = np.asarray(g["zmp"], float)
    ax.plot(zmp[:, 0], zmp[:, 1], color="k", lw=1.3, label="ZMP°")
    if run is not None:
        for side in ("left", "right"):
            on = -np.asarray(run.feet[side]["wrench"], float)[:, 2] >= LOADED * weight
            cop = np.asarray(run.feet[side]["cop"], float)[on]
            ax.plot(cop[:, 0], cop[:, 1], "x", ms=2.0, mew=0.6, color=SIDE_COLOR[side],
                    alpha=0.6, label=f"CoP {side} foot, {run.plant} run")
        zr = np.asarray(run.zmp, float)
        ax.plot(zr[:, 0], zr[:, 1], ".", color="C2", ms=1.0,     # dots: impacts jump
                label=f"ZMP, {run.plant} run ({run.law})")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.35)
    ax.set_xlabel("x [m] (walking direction)")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=8, loc="upper left", ncols=2)
    steps = sum(r["kind"] == "single" for r in walk.phase_table())
    return _finish(fig, title or f"{walk.kind} walk reference from above: {steps} steps, "
                   f"{walk.duration:.2f} s (left blue, right red)")


def plot_walk_stick(walk, *, every: float = 0.15, title: str | None = None):
    """The stick figure over the whole walk, side view (x–z): an instant every ``every``
    seconds, coloured by time; the soles' paths dotted."""
    g = walk.grid()
    names, seg = walk.stick_nodes()
    t = np.asarray(g["t"], float)
    P = np.asarray(g["stick_p"], float)
    idx = np.unique(np.searchsorted(t, np.arange(0.0, t[-1] + 1e-9, every)).clip(0, t.size - 1))
    cmap = matplotlib.colormaps["viridis"]
    xr = float(np.ptp(P[idx][:, :, 0])) + 0.1
    zr = float(np.ptp(P[idx][:, :, 2])) + 0.1
    fig = new_figure(max(6.0, min(1.5 + 6.0 * xr / zr, 16.0)), 6.0)
    ax = fig.subplots()
    for k in idx:
        c = cmap(t[k] / max(t[-1], 1e-12))
        lines = [[(P[k, i, 0], P[k, i, 2]), (P[k, j, 0], P[k, j, 2])] for i, j in seg]
        ax.add_collection(LineCollection(lines, colors=[c], lw=1.3, alpha=0.85))
    for side in ("left", "right"):
        sole = np.asarray(g[f"{side}_sole"], float)
        ax.plot(sole[:, 0], sole[:, 2], ":", color=SIDE_COLOR[side], lw=1.0,
                label=f"{side} sole")
    pad = 0.05
    ax.set_xlim(P[idx][:, :, 0].min() - pad, P[idx][:, :, 0].max() + pad)
    ax.set_ylim(min(P[idx][:, :, 2].min(), 0.0) - pad, P[idx][:, :, 2].max() + pad)
    ax.set_aspect("equal", adjustable="box")
    ax.axhline(0.0, color="0.4", lw=0.8)
    ax.grid(True, alpha=0.35)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.legend(fontsize=8, loc="upper left")
    sm = matplotlib.cm.ScalarMappable(cmap=cmap, norm=matplotlib.colors.Normalize(0, t[-1]))
    fig.colorbar(sm, ax=ax, shrink=0.8, pad=0.01).set_label("t [s]")
    return _finish(fig, title or f"{walk.kind} walk reference: the robot every {every:g} s, "
                   "side view")


def _shade_phases(ax, walk):
    for row in walk.phase_table():
        if row["kind"] == "double":
            ax.axvspan(row["t0"], row["t1"], color="0.9", lw=0)


def plot_walk_feet(walk, *, title: str | None = None):
    """Each foot's normal load and centre of pressure (where it carries 5 % of the
    weight), and ZMP°, over time (double supports shaded)."""
    g = walk.grid()
    t = np.asarray(g["t"], float)
    fig, axes = _grid(3, ncols=1, cell=(9.5, 2.1))
    for ax in axes:
        _shade_phases(ax, walk)
    for side in ("left", "right"):
        fz = -np.asarray(g[f"{side}_wrench"])[:, 2]
        axes[0].plot(t, fz, color=SIDE_COLOR[side], label=f"{side} foot")
        cop = np.asarray(g[f"{side}_cop"], float).copy()
        cop[fz < LOADED * float(walk.weight)] = np.nan     # a moment over a vanishing load
        axes[1].plot(t, cop[:, 0], color=SIDE_COLOR[side], lw=1.0)
        axes[2].plot(t, cop[:, 1], color=SIDE_COLOR[side], lw=1.0)
    zmp = np.asarray(g["zmp"], float)
    axes[1].plot(t, zmp[:, 0], "k", lw=1.2, label="ZMP°")
    axes[2].plot(t, zmp[:, 1], "k", lw=1.2)
    axes[0].set_ylabel("normal load [N]")
    axes[1].set_ylabel("x [m]")
    axes[2].set_ylabel("y [m]")
    axes[2].set_xlabel("t [s]")
    axes[0].legend(fontsize=8, loc="best")
    axes[1].legend(fontsize=8, loc="best")
    return _finish(fig, title or f"{walk.kind} walk reference: the feet's loads, CoP° "
                   "(coloured) and ZMP° (black); double supports shaded")


def plot_walk_joints(walks: Mapping[str, object], *, key: str = "q", title: str | None = None):
    """A quantity of the grid (``q`` [rad], ``u`` [V], ``xi`` [rad], ...) of one or more
    walks, one panel per joint (or motor), double supports shaded."""
    walks = dict(walks)
    first = next(iter(walks.values()))
    names = first.motor_names if key in ("theta", "dtheta", "u") else first.joint_names
    fig, axes = _grid(len(names), cell=(3.4, 1.9))
    for ax in axes:
        _shade_phases(ax, first)
    for i, (label, w) in enumerate(walks.items()):
        g = w.grid()
        for ax, k in zip(axes, range(len(names))):
            ax.plot(g["t"], np.asarray(g[key])[:, k], lw=1.0, color=f"C{i}", label=label)
    for ax, nm in zip(axes, names):
        ax.set_title(nm, fontsize=8)
    axes[0].legend(fontsize=7)
    unit = {"q": "rad", "xi": "rad", "theta": "rad", "u": "V", "load": "N m"}.get(key, "")
    return _finish(fig, title or f"{key}° [{unit}] of the walk; double supports shaded")


def plot_walk_zmp_paths(walks: Mapping[str, object], *, foot=None, title: str | None = None):
    """ZMP° of several walks from above, over the first one's footsteps."""
    walks = dict(walks)
    first = next(iter(walks.values()))
    fig = new_figure(10.0, 4.2)
    ax = fig.subplots()
    _draw_footsteps(ax, first, foot, lw=1.2)
    for i, (label, w) in enumerate(walks.items()):
        z = np.asarray(w.grid()["zmp"], float)
        ax.plot(z[:, 0], z[:, 1], color=f"C{i + 1}", lw=1.2, label=label)
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.35)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=8)
    return _finish(fig, title or "ZMP° of the walks from above")


def walk_figures(walk, *, foot=None) -> dict:
    """The standard figures of a walk reference: ``walk_top``, ``walk_stick``,
    ``walk_feet``, ``walk_joints`` (and ``walk_voltages`` of an elastic one)."""
    figs = {"walk_top": plot_walk_top(walk, foot=foot), "walk_stick": plot_walk_stick(walk),
            "walk_feet": plot_walk_feet(walk),
            "walk_joints": plot_walk_joints({f"{walk.kind} q°": walk}, key="q")}
    if walk.kind == "elastic":
        figs["walk_voltages"] = plot_walk_joints({"elastic u°": walk}, key="u")
    return figs


__all__ = ["plot_walk_feet", "plot_walk_joints", "plot_walk_stick", "plot_walk_top",
           "plot_walk_tracking", "plot_walk_zmp_paths", "walk_figures"]


def plot_walk_tracking(runs: dict, *, title: str | None = None):
    """A walk's closed-loop runs against their references over time: the ZMP's x and y
    (run and ZMP°) and each foot's normal force (run and plan).

    Parameters
    ----------
    runs : dict
        ``{label: WalkSimulation}``.
    """
    fig = new_figure(9.0, 7.5)
    ax = fig.subplots(3, 1, sharex=True)
    for k, (label, sim) in enumerate(runs.items()):
        c = f"C{k}"
        t = np.asarray(sim.t)
        for j, name in enumerate(("x", "y")):
            ax[j].plot(t, 1e3 * np.asarray(sim.zmp)[:, j], c, lw=1.2, label=f"{label}: ZMP")
            ax[j].plot(t, 1e3 * np.asarray(sim.zmp_ref)[:, j], c, lw=0.8, ls="--",
                       label=f"{label}: ZMP°")
            ax[j].set_ylabel(f"ZMP {name} [mm]")
        if getattr(sim, "extra", {}).get("fell"):
            for a in ax:
                a.axvline(float(t[-1]), color=c, lw=0.8, ls="-.")
            ax[0].annotate(f"{label}: fell", (float(t[-1]), ax[0].get_ylim()[1]), color=c,
                           fontsize=8, ha="right", va="top")
        for side, ls in (("left", "-"), ("right", ":")):
            ax[2].plot(t, -np.asarray(sim.feet[side]["wrench"])[:, 2], c, ls=ls, lw=1.0,
                       label=f"{label}: {side} foot")
    top = max(float(np.nanpercentile(-np.asarray(sm.feet[sd]["wrench"])[:, 2], 99))
              for sm in runs.values() for sd in ("left", "right"))
    ax[2].set_ylim(-0.05 * top, 1.5 * top)     # the impacts' spikes clipped
    ax[2].set_ylabel("normal force [N]")
    ax[2].set_xlabel("t [s]")
    ax[0].legend(fontsize=7, ncol=2)
    ax[2].legend(fontsize=7, ncol=2)
    first = next(iter(runs.values()))
    return _finish(fig, title or f"the walk in closed loop ({first.plant}, {first.law} law)")
