"""Figures of references and simulations (the seed's Figs. 7–13 and more).

The only package of flexitraj that imports matplotlib. Figures are built with the
object-oriented API (:class:`matplotlib.figure.Figure` on an Agg canvas), never
through ``pyplot``: nothing depends on a display or on the global backend, nothing
is shown, and figures are garbage-collected like any object. In a notebook, a
returned Figure displays itself; :func:`save_figures` writes PNGs.

One module per kind of figure, every function importable from ``flexitraj.plots``:

* :mod:`~flexitraj.plots.base`: the canvas (:func:`new_figure`), styles, :func:`save_figures`;
* :mod:`~flexitraj.plots.run`: one run, a reference and optionally its simulation
  (Figs. 7–13, the link error, ZMP paths of several runs, :func:`standard_figures`);
* :mod:`~flexitraj.plots.stick`: stick figures and the GIF of a reference;
* :mod:`~flexitraj.plots.floor`: floor runs (``plant="mujoco-floor"``);
* :mod:`~flexitraj.plots.walk`: walks (the top view, the stick figure over the walk, the
  feet's loads, two walks compared);
* :mod:`~flexitraj.plots.sweeps`: many runs, a sweep's summary and the control laws' bars;
* :mod:`~flexitraj.plots.identification`: an identification's fits and estimates;
* :mod:`~flexitraj.plots.platform`: a moving platform's motion and the ZMP relative to it.
"""
from __future__ import annotations

from flexitraj.plots.base import REF_STYLE, SIM_STYLE, WRENCH, new_figure, save_figures
from flexitraj.plots.floor import plot_floor, plot_floor_stick
from flexitraj.plots.identification import plot_estimates, plot_identification
from flexitraj.plots.platform import plot_platform
from flexitraj.plots.run import (plot_deflections, plot_link_error, plot_load_torques,
    plot_motor_angles, plot_motor_error, plot_wrench, plot_zmp_path, plot_zmp_paths,
    plot_zmp_time, standard_figures)
from flexitraj.plots.stick import animate_stick_figure, plot_stick_figure
from flexitraj.plots.sweeps import plot_laws, sweep_summary_figures
from flexitraj.plots.walk import (plot_walk_feet, plot_walk_joints, plot_walk_stick,
    plot_walk_top, plot_walk_tracking, plot_walk_zmp_paths, walk_figures)

__all__ = ["REF_STYLE", "SIM_STYLE", "WRENCH", "animate_stick_figure", "new_figure",
           "plot_deflections", "plot_estimates", "plot_identification", "plot_floor", "plot_floor_stick", "plot_laws",
           "plot_link_error", "plot_load_torques", "plot_motor_angles", "plot_motor_error", "plot_platform",
           "plot_stick_figure", "plot_walk_feet", "plot_walk_joints", "plot_walk_stick",
           "plot_walk_top", "plot_walk_tracking", "plot_walk_zmp_paths", "plot_wrench", "plot_zmp_path",
           "plot_zmp_paths", "plot_zmp_time", "save_figures", "standard_figures",
           "sweep_summary_figures", "walk_figures"]
