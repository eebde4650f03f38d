"""Stick figures of a reference: a sequence of instants in side and front view, and
an animated GIF of the motion (lines from each joint frame to its parent's, named points
to their joints, the ground and the foot).
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import matplotlib
import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from flexitraj.analysis.metrics import foot_of, frame_positions, point_positions, skeleton
from flexitraj.plots.base import _finish, _ref_grid, new_figure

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
