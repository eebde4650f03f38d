"""Figures of a moving platform: its motion, and the ZMP relative to the foot of runs on it."""
from __future__ import annotations

from typing import Mapping

import numpy as np
from matplotlib.figure import Figure

from flexitraj.description.types import PLATFORM_AXES
from flexitraj.model.platform import platform_motion
from flexitraj.plots.base import REF_STYLE, SIM_STYLE, _grid

_UNITS = {"surge": ("mm", 1e3), "sway": ("mm", 1e3), "heave": ("mm", 1e3),
          "roll": ("deg", 180 / np.pi), "pitch": ("deg", 180 / np.pi), "yaw": ("deg", 180 / np.pi)}


def plot_platform(problem, runs: Mapping[str, object] | None = None, *, foot=None,
                  duration: float | None = None) -> Figure:
    """The platform's motion over time and, for each run, the ZMP relative to the foot.

    Parameters
    ----------
    problem : Problem
        Its ``[platform]`` (a moving one) gives the motion; an elastic one's motion is
        each run's (the deck's joints ``platform_<axis>`` of its ``q``).
    runs : mapping of str to Simulation, optional
        Label -> a closed-loop run on the platform (its ``zmp`` relative to the platform,
        solid, and ``zmp_ref`` dashed).
    foot : Foot, optional
        The support rectangle drawn as the bounds of the ZMP (default the robot's).
    duration : float, optional
        Time span of the motion panels [s] (default: the task's).

    Returns
    -------
    Figure
        Panels: translations [mm], rotations [deg], ZMP x and ZMP y [mm].

    Raises
    ------
    ValueError
        A fixed floor, or an elastic platform without runs.
    """
    runs = dict(runs or {})
    deck = problem.platform.elastic
    motion = platform_motion(problem.platform, problem.robot.gravity)
    if motion is None and not deck:
        raise ValueError("the problem's platform does not move")
    if deck and not runs:
        raise ValueError("an elastic platform moves with the robot: give the runs on it")
    T = duration or (problem.task.duration if problem.task is not None else 1.0)
    fig, axes = _grid(4 if runs else 2, ncols=2, cell=(4.2, 2.6))
    if deck:        # each run's own deck motion (its support joints), one colour a run
        curves = []
        for n, (label, sim) in enumerate(runs.items()):
            names = list(sim.joint_names)
            for j in problem.robot.support_joints:
                if j.name in names:
                    curves.append((j.support, np.asarray(sim.t),
                                   np.asarray(sim.q)[:, names.index(j.name)],
                                   dict(color=f"C{n}", label=f"{j.support}, {label}",
                                        ls=("-", "--", ":", "-.")[
                                            PLATFORM_AXES.index(j.support) % 4])))
        pivot = np.asarray(problem.robot.support_joints[0].origin, float)[:3, 3]
    else:
        t = np.linspace(0.0, T, 400)
        c = motion.coordinates(t)
        curves = [(name, t, c[:, k], dict(label=name, **SIM_STYLE))
                  for k, name in enumerate(PLATFORM_AXES) if np.abs(c[:, k]).max() > 0]
        pivot = motion.pivot
    for ax, group, unit in ((axes[0], PLATFORM_AXES[:3], "mm"), (axes[1], PLATFORM_AXES[3:], "deg")):
        for name, tt, y, style in curves:
            if name in group:
                ax.plot(tt, y * _UNITS[name][1], **style)
        ax.set_ylabel(f"{'deck' if deck else 'platform'} [{unit}]")
        ax.set_xlabel("t [s]")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7 if deck else 8)
    axes[0].set_title("translations of the pivot" + (" (on its springs)" if deck else ""))
    axes[1].set_title(f"rotations about the pivot {np.round(pivot, 3).tolist()} m")
    if runs:
        lo, hi = (foot if foot is not None else problem.robot.foot).bounds(0.0)
        for i, ax in enumerate(axes[2:4]):
            for n, (label, sim) in enumerate(runs.items()):
                color = f"C{n}"
                ax.plot(sim.t, np.asarray(sim.zmp)[:, i] * 1e3, color=color, label=label,
                        **SIM_STYLE)
                ax.plot(sim.t, np.asarray(sim.zmp_ref)[:, i] * 1e3, color=color, **REF_STYLE)
            for b in (lo[i], hi[i]):
                ax.axhline(b * 1e3, color="k", lw=0.8)
            ax.set_ylabel(f"ZMP {'xy'[i]} relative to the platform [mm]")
            ax.set_xlabel("t [s]")
        axes[2].set_title("ZMP (solid) and ZMP° (dashed); foot edges black")
        axes[2].legend(fontsize=7)
    return fig
