"""The figures of one run: a reference and, optionally, its simulation (the seed's
Figs. 7–13, the link error, the ZMP path overlay of several runs) and
:func:`standard_figures`, the set a run folder holds.

Every function takes a reference (:class:`flexitraj.reference.trajectory.Reference`, synthesized or
loaded) and, optionally, a simulation (anything with the attributes of
:class:`flexitraj.simulation.simulator.Simulation`), and returns a Figure. Reference curves are
dashed and marked ``°``; simulated curves are solid.
"""
from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from flexitraj.analysis.metrics import foot_of
from flexitraj.plots.base import (REF_STYLE, SIM_STYLE, WRENCH, _cols, _finish, _grid,
    _legend_once, _ref_grid, _ref_label, _sim_label, _sim_names, column_bottoms, new_figure)
from flexitraj.plots.stick import plot_stick_figure

def _panels(reference, simulation, names, attr: str, names_attr: str, *, ylabel: str,
            title: str, label: str | None, symbol: str = "", scale: float = 1.0) -> Figure:
    """One panel per name in ``names``: the reference's ``attr`` over its duration
    (dashed) and, when the simulation has it, the simulation's (solid), times ``scale``;
    columns picked by name from ``names_attr``; legend labels start with ``symbol°``
    and ``symbol``."""
    t = _ref_grid(reference)
    ref_names = getattr(reference, names_attr)
    ref = _cols(getattr(reference.sample(t), attr), ref_names, names) * scale
    sim = None
    if simulation is not None and getattr(simulation, attr, None) is not None:
        sim = _cols(getattr(simulation, attr), _sim_names(simulation, names_attr, ref_names),
                    names) * scale
    fig, axes = _grid(len(names))
    ref_label = f"{symbol}° {_ref_label(reference)}" if symbol else _ref_label(reference)
    for k, (ax, nm) in enumerate(zip(axes, names)):
        ax.plot(t, ref[:, k], color="C0", label=ref_label, **REF_STYLE)
        if sim is not None:
            sim_label = _sim_label(simulation, label)
            ax.plot(simulation.t, sim[:, k], color="C1",
                    label=f"{symbol} {sim_label}" if symbol else sim_label, **SIM_STYLE)
        ax.set_title(nm, fontsize=10)
        ax.set_ylabel(ylabel)
    for ax in column_bottoms(axes):
        ax.set_xlabel("t [s]")
    _legend_once(axes)
    return _finish(fig, title)


# --------------------------------------------------------------------------- Fig. 7
def plot_motor_angles(reference, simulation=None, *, motors: Sequence[str] | None = None,
                      label: str | None = None) -> Figure:
    """Fig. 7: motor angles ``theta°`` and ``theta`` [rad], one panel per motor."""
    return _panels(reference, simulation, tuple(motors or reference.motor_names), "theta",
                   "motor_names", ylabel="θ [rad]", label=label,
                   title="Motor angles θ° (reference) and θ (simulated) [rad]")


# --------------------------------------------------------------------------- Fig. 8
def _robot_joints(reference, names) -> tuple[str, ...]:
    """``names`` without an elastic platform's coordinates (in m and rad, not the robot's
    links: :func:`flexitraj.plots.plot_platform` draws them)."""
    from flexitraj.analysis.metrics import deck_joints
    deck = set(deck_joints(reference))
    return tuple(nm for nm in names if nm not in deck)


def _tracking_error(reference, simulation, attr: str, names_attr: str, symbol: str,
                    what: str, label: str | None) -> Figure:
    """``attr°(t) − attr(t)`` [mrad] per named column, over the simulation's times."""
    ref_names = getattr(reference, names_attr)
    names = _robot_joints(reference, _sim_names(simulation, names_attr, ref_names))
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
    return _panels(reference, simulation,
                   tuple(joints or _robot_joints(reference, reference.joint_names)), "load",
                   "joint_names", ylabel="P [N m]", label=label, symbol="P",
                   title="Load torques P° (reference) and P (simulated) [N m]")


# --------------------------------------------------------------------------- Fig. 10
def _elastic_joints(reference) -> tuple[str, ...]:
    from flexitraj.analysis.metrics import model_parameters
    m = model_parameters(reference)
    return _robot_joints(reference, tuple(nm for nm, ty in zip(m.joint_names, m.types)
                                          if ty in ("AE", "LE")))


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
    return _panels(reference, simulation, joints, "xi", "joint_names", ylabel="ξ [mrad]",
                   label=label, symbol="ξ", scale=1e3,
                   title="Deflections ξ° (reference) and ξ (simulated) of the elastic joints "
                         "[mrad]")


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
    for ax in column_bottoms(axes):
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
    1 ms), a :class:`flexitraj.reference.trajectory.ReferenceSample` or an (m, 2) array [m].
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


def standard_figures(reference, simulation=None, *, problem=None, foot=None,
                     label: str | None = None) -> dict[str, Figure]:
    """The seed's Figs. 7–13 (and the link error and stick figure) for one run.

    Keys are file stems for :func:`save_figures`: ``fig07_motor_angles``,
    ``fig08_motor_error``, ``link_error``, ``fig09_load_torques``,
    ``fig10_deflections``, ``fig11_wrench``, ``fig12_zmp_time``, ``fig13_zmp_path``,
    ``stick_figure`` (those needing a simulation only when one is given); for a floor
    run (``plant="mujoco-floor"``: a simulation with ``cop`` and ``foot_tilt``) also
    ``floor`` (the stance foot's tilt and CoP, :func:`flexitraj.plots.plot_floor`) and
    ``floor_stick`` (:func:`flexitraj.plots.plot_floor_stick`).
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
    if simulation is not None and foot is not None and all(
            getattr(simulation, k, None) is not None for k in ("cop", "foot_tilt")):
        from flexitraj.plots.floor import plot_floor, plot_floor_stick
        lab = label or "simulation"
        figs["floor"] = plot_floor({lab: simulation}, foot=foot)
        if getattr(simulation, "link_positions", None) is not None:
            figs["floor_stick"] = plot_floor_stick({lab: simulation})
    return figs
