"""Figures of references and simulations (the seed's Figs. 7–13 and more).

The only module of flexitraj that imports matplotlib. Figures are built with the
object-oriented API (:class:`matplotlib.figure.Figure` on an Agg canvas), never
through ``pyplot``: nothing depends on a display or on the global backend, nothing
is shown, and figures are garbage-collected like any object. In a notebook, a
returned Figure displays itself; :func:`save_figures` writes PNGs.

Every function takes a reference (:class:`flexitraj.reference.Reference`, synthesized
or loaded) and, optionally, a simulation (anything
with the attributes of :class:`flexitraj.simulate.Simulation`), and returns a
Figure. Reference curves are dashed and marked ``°``; simulated curves are solid.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping, Sequence

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from .analysis import foot_of, frame_positions, point_positions, skeleton, uniform_grid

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
    return fig, list(axes[:n])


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


# --------------------------------------------------------------------------- Fig. 7
def plot_motor_angles(reference, simulation=None, *, motors: Sequence[str] | None = None,
                      label: str | None = None) -> Figure:
    """Fig. 7: motor angles ``theta°`` and ``theta`` [rad], one panel per motor."""
    motors = tuple(motors or reference.motor_names)
    t = _ref_grid(reference)
    s = reference.sample(t)
    th = _cols(s.theta, reference.motor_names, motors)
    fig, axes = _grid(len(motors))
    if simulation is not None:
        sth = _cols(simulation.theta, _sim_names(simulation, "motor_names", reference.motor_names),
                    motors)
    for k, (ax, nm) in enumerate(zip(axes, motors)):
        ax.plot(t, th[:, k], color="C0", label=_ref_label(reference), **REF_STYLE)
        if simulation is not None:
            ax.plot(simulation.t, sth[:, k], color="C1", label=_sim_label(simulation, label),
                    **SIM_STYLE)
        ax.set_title(nm, fontsize=10)
        ax.set_ylabel("θ [rad]")
    for ax in axes[-min(len(axes), 3):]:
        ax.set_xlabel("t [s]")
    _legend_once(axes)
    return _finish(fig, "Motor angles θ° (reference) and θ (simulated) [rad]")


# --------------------------------------------------------------------------- Fig. 8
def _tracking_error(reference, simulation, attr: str, names_attr: str, symbol: str,
                    what: str, label: str | None) -> Figure:
    """``attr°(t) − attr(t)`` [mrad] per named column, over the simulation's times."""
    ref_names = getattr(reference, names_attr)
    names = _sim_names(simulation, names_attr, ref_names)
    s = reference.sample(np.asarray(simulation.t, float))
    e = (_cols(getattr(s, attr), ref_names, names) - np.asarray(getattr(simulation, attr))) * 1e3
    fig = new_figure(8.0, 4.2)
    ax = fig.subplots()
    for k, nm in enumerate(names):
        ax.plot(simulation.t, e[:, k], lw=1.1, label=nm)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{symbol}° − {symbol} [mrad]")
    ax.grid(True, alpha=0.35)
    ax.legend(fontsize=8, ncols=2 if len(names) > 5 else 1, loc="best")
    return _finish(fig, f"{what} {symbol}° − {symbol} [mrad], {_sim_label(simulation, label)}")


def plot_motor_error(reference, simulation, *, label: str | None = None) -> Figure:
    """Fig. 8: motor tracking error ``theta° − theta`` [mrad] of every motor."""
    return _tracking_error(reference, simulation, "theta", "motor_names", "θ",
                           "Motor tracking error", label)


def plot_link_error(reference, simulation, *, label: str | None = None) -> Figure:
    """Link tracking error ``q° − q`` [mrad] of every joint (DESIGN §10: the measure
    that discriminates rigid from elastic references)."""
    return _tracking_error(reference, simulation, "q", "joint_names", "q",
                           "Link tracking error", label)


# --------------------------------------------------------------------------- Fig. 9
def plot_load_torques(reference, simulation=None, *, joints: Sequence[str] | None = None,
                      label: str | None = None) -> Figure:
    """Fig. 9: load torques ``P°`` and ``P`` [N m], one panel per joint."""
    joints = tuple(joints or reference.joint_names)
    t = _ref_grid(reference)
    P = _cols(reference.sample(t).load, reference.joint_names, joints)
    fig, axes = _grid(len(joints))
    has_sim = simulation is not None and getattr(simulation, "load", None) is not None
    if has_sim:
        sP = _cols(simulation.load, _sim_names(simulation, "joint_names", reference.joint_names),
                   joints)
    for k, (ax, nm) in enumerate(zip(axes, joints)):
        ax.plot(t, P[:, k], color="C0", label="P° " + _ref_label(reference), **REF_STYLE)
        if has_sim:
            ax.plot(simulation.t, sP[:, k], color="C1", label="P " + _sim_label(simulation, label),
                    **SIM_STYLE)
        ax.set_title(nm, fontsize=10)
        ax.set_ylabel("P [N m]")
    for ax in axes[-min(len(axes), 3):]:
        ax.set_xlabel("t [s]")
    _legend_once(axes)
    return _finish(fig, "Load torques P° (reference) and P (simulated) [N m]")


# --------------------------------------------------------------------------- Fig. 10
def _elastic_joints(reference) -> tuple[str, ...]:
    from .analysis import model_parameters
    m = model_parameters(reference)
    return tuple(nm for nm, ty in zip(m.joint_names, m.types) if ty in ("AE", "LE"))


def plot_deflections(reference, simulation=None, *, joints: Sequence[str] | None = None,
                     label: str | None = None) -> Figure:
    """Fig. 10: deflections ``xi°`` and ``xi`` [mrad] of the elastic (AE, LE) joints."""
    joints = tuple(joints or _elastic_joints(reference))
    if not joints:
        fig = new_figure(6.0, 3.0)
        ax = fig.subplots()
        ax.text(0.5, 0.5, "no elastic joints (AE/LE) in this configuration",
                ha="center", va="center", transform=ax.transAxes)
        ax.set_axis_off()
        return _finish(fig, "Deflections ξ [mrad]")
    t = _ref_grid(reference)
    xi = _cols(reference.sample(t).xi, reference.joint_names, joints) * 1e3
    fig, axes = _grid(len(joints))
    has_sim = simulation is not None and getattr(simulation, "xi", None) is not None
    if has_sim:
        sxi = _cols(simulation.xi, _sim_names(simulation, "joint_names", reference.joint_names),
                    joints) * 1e3
    for k, (ax, nm) in enumerate(zip(axes, joints)):
        ax.plot(t, xi[:, k], color="C0", label="ξ° " + _ref_label(reference), **REF_STYLE)
        if has_sim:
            ax.plot(simulation.t, sxi[:, k], color="C1",
                    label="ξ " + _sim_label(simulation, label), **SIM_STYLE)
        ax.set_title(nm, fontsize=10)
        ax.set_ylabel("ξ [mrad]")
    for ax in axes[-min(len(axes), 3):]:
        ax.set_xlabel("t [s]")
    _legend_once(axes)
    return _finish(fig, "Deflections ξ° (reference) and ξ (simulated) of the elastic joints [mrad]")


# --------------------------------------------------------------------------- Fig. 11
def plot_wrench(reference, simulation=None, *, label: str | None = None) -> Figure:
    """Fig. 11: ground wrench ``F°/M°`` and ``F/M`` in all six directions."""
    t = _ref_grid(reference)
    w = np.asarray(reference.sample(t).wrench)
    fig, axes = _grid(6, ncols=3, cell=(3.4, 2.5))
    for k, (ax, (name, unit)) in enumerate(zip(axes, WRENCH)):
        ax.plot(t, w[:, k], color="C0", label=_ref_label(reference), **REF_STYLE)
        if simulation is not None:
            ax.plot(simulation.t, np.asarray(simulation.wrench)[:, k], color="C1",
                    label=_sim_label(simulation, label), **SIM_STYLE)
        ax.set_title(f"${name}$ [{unit}]", fontsize=10)
        ax.set_ylabel(f"[{unit}]")
    for ax in axes[3:]:
        ax.set_xlabel("t [s]")
    _legend_once(axes)
    return _finish(fig, "Wrench on the platform: force F [N] and moment M [N m] about the "
                   "ground origin")


# --------------------------------------------------------------------------- Fig. 12
def plot_zmp_time(reference, simulation=None, *, foot=None, label: str | None = None) -> Figure:
    """Fig. 12: ``ZMP°`` and ``ZMP`` in x and y over time [m], foot limits shaded."""
    foot = foot if foot is not None else foot_of(reference, simulation)
    lo, hi = foot.bounds()
    t = _ref_grid(reference)
    z = np.asarray(reference.sample(t).zmp)
    fig = new_figure(8.0, 5.2)
    axes = fig.subplots(2, 1, sharex=True)
    for k, (ax, axis) in enumerate(zip(axes, "xy")):
        ax.axhspan(lo[k], hi[k], color="0.85", alpha=0.6, lw=0, label="foot")
        ax.plot(t, z[:, k], color="C0", label=_ref_label(reference), **REF_STYLE)
        if simulation is not None:
            ax.plot(simulation.t, np.asarray(simulation.zmp)[:, k], color="C1",
                    label=_sim_label(simulation, label), **SIM_STYLE)
        ax.set_ylabel(f"ZMP {axis} [m]")
        ax.grid(True, alpha=0.35)
    axes[-1].set_xlabel("t [s]")
    axes[0].legend(fontsize=8, loc="best")
    return _finish(fig, "Zero-moment point ZMP° (reference) and ZMP (simulated) [m]; "
                   "grey: the foot")


# --------------------------------------------------------------------------- Fig. 13
def _foot_patch(ax, foot, **kw):
    lo, hi = foot.bounds()
    style = dict(facecolor="0.85", edgecolor="0.4", lw=1.0, alpha=0.7, label="foot")
    style.update(kw)
    ax.add_patch(Rectangle(tuple(lo), *(hi - lo), **style))


def _path_of(obj, grid_dt=1.0e-3) -> np.ndarray:
    if isinstance(obj, np.ndarray) or isinstance(obj, (list, tuple)):
        return np.atleast_2d(np.asarray(obj, float))
    if hasattr(obj, "sample") and hasattr(obj, "duration"):
        return np.asarray(obj.sample(_ref_grid(obj, grid_dt)).zmp)
    return np.asarray(obj.zmp, float)


def _zmp_axes(ax, foot, paths):
    ax.set_aspect("equal", adjustable="datalim")
    ax.margins(0.08)
    ax.autoscale_view()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.35)


def plot_zmp_path(reference, simulation=None, *, foot=None, label: str | None = None) -> Figure:
    """Fig. 13: the ZMP path in the x–y plane [m] with the foot rectangle shaded."""
    foot = foot if foot is not None else foot_of(reference, simulation)
    zr = _path_of(reference)
    fig = new_figure(6.5, 5.0)
    ax = fig.subplots()
    _foot_patch(ax, foot)
    ax.plot(zr[:, 0], zr[:, 1], color="C0", label=_ref_label(reference), **REF_STYLE)
    paths = [zr]
    if simulation is not None:
        zs = np.asarray(simulation.zmp, float)
        ax.plot(zs[:, 0], zs[:, 1], color="C1", label=_sim_label(simulation, label), **SIM_STYLE)
        ax.plot(*zs[0], "o", color="C1", ms=5, label="start")
        ax.plot(*zs[-1], "s", color="C1", ms=5, label="end")
        paths.append(zs)
    else:
        ax.plot(*zr[0], "o", color="C0", ms=5, label="start")
        ax.plot(*zr[-1], "s", color="C0", ms=5, label="end")
    _zmp_axes(ax, foot, paths)
    ax.legend(fontsize=8, loc="best")
    return _finish(fig, "ZMP path on the sole plane [m]")


def plot_zmp_paths(paths: Mapping[str, Any], *, foot, title: str | None = None) -> Figure:
    """Overlay of several ZMP paths on the foot (e.g. rigid vs elastic reference).

    ``paths`` maps a label to a simulation (``.zmp``), a reference (sampled at
    1 ms), a :class:`flexitraj.reference.ReferenceSample` or an (m, 2) array [m].
    """
    fig = new_figure(6.5, 5.0)
    ax = fig.subplots()
    _foot_patch(ax, foot)
    arrays = []
    for k, (lab, obj) in enumerate(paths.items()):
        z = _path_of(obj)
        arrays.append(z)
        is_ref = hasattr(obj, "sample")
        ax.plot(z[:, 0], z[:, 1], color=f"C{k}", label=lab, **(REF_STYLE if is_ref else SIM_STYLE))
        ax.plot(*z[-1], "s", color=f"C{k}", ms=4)
    _zmp_axes(ax, foot, arrays)
    ax.legend(fontsize=8, loc="best")
    return _finish(fig, title or "ZMP paths on the foot [m] (■: end)")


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


# --------------------------------------------------------------------------- stick figures
def _segments(sk) -> list[tuple[int, int]]:
    """(parent, child) pairs over frames; parent -1 is the ground origin."""
    return [(int(p), i) for i, p in enumerate(sk["frame_parents"])]


def _stick_lines(origins: np.ndarray, points: np.ndarray, sk, dims: tuple[int, int]):
    """Line coordinates for one instant: list of (xs, ys) in the two ``dims``."""
    a, b = dims
    lines = []
    ground = np.zeros(3)
    for p, i in _segments(sk):
        p0 = ground if p < 0 else origins[p]
        p1 = origins[i]
        lines.append(([p0[a], p1[a]], [p0[b], p1[b]]))
    for k, j in enumerate(sk["point_joints"]):
        p0, p1 = origins[int(j)], points[k]
        lines.append(([p0[a], p1[a]], [p0[b], p1[b]]))
    return lines


def _stick_data(reference, times):
    sk = skeleton(reference)
    O = frame_positions(reference, times)
    Pp = point_positions(reference, times) if len(sk["point_names"]) else \
        np.zeros((len(times), 0, 3))
    return sk, O, Pp


def _view_limits(ax, O, Pp, dims, foot):
    a, b = dims
    allp = np.concatenate([O.reshape(-1, 3), Pp.reshape(-1, 3), np.zeros((1, 3))])
    lo_f, hi_f = (foot.bounds() if foot is not None else (np.zeros(2), np.zeros(2)))
    xs = np.concatenate([allp[:, a], [lo_f[a], hi_f[a]] if a < 2 else []])
    ys = allp[:, b]
    pad = 0.05 * max(np.ptp(xs), np.ptp(ys)) + 0.02
    ax.set_xlim(xs.min() - pad, xs.max() + pad)
    ax.set_ylim(min(ys.min(), 0.0) - pad, ys.max() + pad)
    ax.set_aspect("equal", adjustable="box")
    ax.grid(True, alpha=0.35)


def _draw_ground(ax, foot, a):
    ax.axhline(0.0, color="0.5", lw=0.8)
    if foot is not None and a < 2:
        lo, hi = foot.bounds()
        ax.plot([lo[a], hi[a]], [0, 0], color="0.2", lw=4, solid_capstyle="butt", label="foot")


def plot_stick_figure(reference, *, frames: int = 7, trace: Sequence[str] = (), foot=None,
                      times: Sequence[float] | None = None) -> Figure:
    """Stick-figure sequence of the motion: side view (x–z) and front view (y–z) [m].

    Lines join the origins of each joint frame to its parent's (the ground origin for
    the roots) and the named points to their joints; colour runs from dark (t = 0)
    to light (t = T). ``trace`` names points whose path is drawn (e.g. the swing sole).
    """
    T = float(reference.duration)
    times = np.linspace(0.0, T, max(int(frames), 2)) if times is None else \
        np.asarray(times, float)
    try:
        foot = foot if foot is not None else foot_of(reference)
    except ValueError:
        foot = None
    sk, O, Pp = _stick_data(reference, times)
    cmap = matplotlib.colormaps["viridis"]
    fig = new_figure(8.5, 7.0)
    axes = fig.subplots(1, 2)
    views = (("side view (x–z)", (0, 2), "x [m]"), ("front view (y–z)", (1, 2), "y [m]"))
    tg = _ref_grid(reference, 5.0e-3)
    tr_pts = point_positions(reference, tg) if trace else None
    for ax, (title, dims, xlabel) in zip(axes, views):
        _draw_ground(ax, foot, dims[0])
        for i, ti in enumerate(times):
            c = cmap(i / max(len(times) - 1, 1))
            for xs, ys in _stick_lines(O[i], Pp[i], sk, dims):
                ax.plot(xs, ys, color=c, lw=1.6, alpha=0.9, solid_capstyle="round")
            ax.plot(O[i][:, dims[0]], O[i][:, dims[1]], "o", color=c, ms=2.5)
        for name in trace:
            k = sk["point_names"].index(name)
            ax.plot(tr_pts[:, k, dims[0]], tr_pts[:, k, dims[1]], color="C3", lw=1.2,
                    ls=":", label=f"{name} path")
        _view_limits(ax, O, Pp, dims, foot)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("z [m]")
    sm = matplotlib.cm.ScalarMappable(cmap=cmap, norm=matplotlib.colors.Normalize(0, T))
    cb = fig.colorbar(sm, ax=list(axes), shrink=0.7, pad=0.02)
    cb.set_label("t [s]")
    if trace or foot is not None:
        fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center",
                   ncols=2, fontsize=8)
    return _finish(fig, f"Stick figure of the {getattr(reference, 'kind', '')} reference, "
                   f"{len(times)} instants over {T:g} s")


def animate_stick_figure(reference, path, *, fps: int = 20, frames: int | None = None,
                         trace: Sequence[str] = (), foot=None, dpi: int = 80) -> Path:
    """Write an animated GIF of the stick figure (side and front views) to ``path``.

    ``frames`` defaults to ``fps`` frames per second of motion (real time).
    Uses :class:`matplotlib.animation.PillowWriter`. Returns the path.
    """
    from matplotlib.animation import FuncAnimation, PillowWriter
    path = Path(path)
    T = float(reference.duration)
    n = int(frames) if frames else max(int(round(T * fps)) + 1, 2)
    times = np.linspace(0.0, T, n)
    try:
        foot = foot if foot is not None else foot_of(reference)
    except ValueError:
        foot = None
    sk, O, Pp = _stick_data(reference, times)
    fig = new_figure(7.0, 5.0)
    axes = fig.subplots(1, 2)
    views = (("side view (x–z)", (0, 2), "x [m]"), ("front view (y–z)", (1, 2), "y [m]"))
    artists = []
    tr = point_positions(reference, times) if trace else None
    for ax, (title, dims, xlabel) in zip(axes, views):
        _draw_ground(ax, foot, dims[0])
        sticks = LineCollection([np.column_stack(xy) for xy in _stick_lines(O[0], Pp[0], sk, dims)],
                                colors="C0", linewidths=2.0, capstyle="round")
        ax.add_collection(sticks)
        dots = ax.plot([], [], "o", color="C0", ms=3)[0]
        trails = [ax.plot([], [], color="C3", lw=1.0, ls=":")[0] for _ in trace]
        artists.append((dims, sticks, dots, trails))
        _view_limits(ax, O, Pp, dims, foot)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("z [m]")
    stamp = fig.suptitle(f"{getattr(reference, 'kind', '')} reference, t = {0.0:.3f} s",
                         fontsize=11)
    fig.canvas.draw()
    fig.set_layout_engine("none")    # freeze the layout: frames only move the lines

    def update(i):
        out = []
        for dims, sticks, dots, trails in artists:
            sticks.set_segments([np.column_stack(xy)
                                 for xy in _stick_lines(O[i], Pp[i], sk, dims)])
            dots.set_data(O[i][:, dims[0]], O[i][:, dims[1]])
            for tl, name in zip(trails, trace):
                k = sk["point_names"].index(name)
                tl.set_data(tr[:i + 1, k, dims[0]], tr[:i + 1, k, dims[1]])
            out += [sticks, dots] + trails
        stamp.set_text(f"{getattr(reference, 'kind', '')} reference, t = {times[i]:.3f} s")
        return out

    anim = FuncAnimation(fig, update, frames=n, blit=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    anim.save(os.fspath(path), writer=PillowWriter(fps=fps), dpi=dpi)
    return path


# --------------------------------------------------------------------------- sets
# --------------------------------------------------------------------------- sweeps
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

    from .analysis import METRIC_INFO
    from .sweep.spec import KINDS, _is_number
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
    xs = [r[x] for r in rows if _is_number(r.get(x))]
    if xs and min(xs) > 0 and max(xs) / min(xs) >= 20:
        ax.set_xscale("log")
    ys = [scale * r[metric] for r in rows if r.get("ok") and _is_number(r.get(metric))]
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


def standard_figures(reference, simulation=None, *, problem=None, foot=None,
                     label: str | None = None) -> dict[str, Figure]:
    """The seed's Figs. 7–13 (and the link error and stick figure) for one run.

    Keys are file stems for :func:`save_figures`: ``fig07_motor_angles``,
    ``fig08_motor_error``, ``link_error``, ``fig09_load_torques``,
    ``fig10_deflections``, ``fig11_wrench``, ``fig12_zmp_time``, ``fig13_zmp_path``,
    ``stick_figure`` (those needing a simulation only when one is given).
    """
    if foot is None and problem is not None:
        foot = problem.robot.foot
    trace = ()
    task = getattr(problem, "task", None)
    if task is not None:
        trace = (task.swing_point,)
    figs: dict[str, Figure] = {}
    figs["fig07_motor_angles"] = plot_motor_angles(reference, simulation, label=label)
    if simulation is not None:
        figs["fig08_motor_error"] = plot_motor_error(reference, simulation, label=label)
        figs["link_error"] = plot_link_error(reference, simulation, label=label)
    figs["fig09_load_torques"] = plot_load_torques(reference, simulation, label=label)
    figs["fig10_deflections"] = plot_deflections(reference, simulation, label=label)
    figs["fig11_wrench"] = plot_wrench(reference, simulation, label=label)
    figs["fig12_zmp_time"] = plot_zmp_time(reference, simulation, foot=foot, label=label)
    figs["fig13_zmp_path"] = plot_zmp_path(reference, simulation, foot=foot, label=label)
    figs["stick_figure"] = plot_stick_figure(reference, trace=trace, foot=foot)
    return figs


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


# --------------------------------------------------------------------------- control laws
def plot_laws(rows: Sequence[Mapping], laws: Sequence[str], estimates: Sequence[float],
              path=None, *, title: str = "control laws", dpi: int = 120):
    """Grouped bars of the closed-loop max |ZMP − ZMP°| [mm] (log scale) per stiffness
    estimate, one bar per control law, one panel per reference kind (rows of
    :func:`flexitraj.laws.laws_rows`). Failed cases are hatched at their last value.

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
                          and abs(float(r["estimate"]) - float(e)) < 1e-12), None)
                v = None if r is None else r.get("max_zmp_error_m")
                vals.append(np.nan if v is None else 1e3 * float(v))
                failed.append(r is not None and not r["success"])
            bars = ax.bar(x + (i - (len(laws) - 1) / 2) * width, vals, width, label=law)
            for b, f in zip(bars, failed):
                if f:
                    b.set_hatch("xx")
        ax.set_yscale("log")
        ax.set_xticks(x, [f"{e:g}" for e in estimates])
        ax.set_xlabel("stiffness estimate (× true C, Bξ)")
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
