"""Figures: each plot function returns a Figure with the expected axes and saves a
non-empty PNG; the stick-figure GIF is written; only the flexitraj.plots package imports
matplotlib."""
from __future__ import annotations

import re
from types import SimpleNamespace

import numpy as np
import pytest

import flexitraj as ft
from flexitraj import results as io, plots
from flexitraj.reference.trajectory import Reference

matplotlib = pytest.importorskip("matplotlib")
from matplotlib.figure import Figure  # noqa: E402

from paths import PROBLEMS, ROOT
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def setup(arm):
    problem, model = arm            # arm2 with an AE elbow and its model (tests/conftest.py)
    from flexitraj.ocp.transcription import Collocation, minimum_jerk
    T, N = 0.4, 8
    c = Collocation(scheme="hermite-simpson", intervals=N, duration=T)
    q, v, a = minimum_jerk(c, [-0.5, 0.4], [0.1, -0.1])
    ref = Reference(kind="elastic", status="Solve_Succeeded", success=True, duration=T,
                    scheme="hermite-simpson", intervals=N, model=model,
                    q=q, v=v, a=a)
    ref.compute_motor_side()
    t = np.arange(401) * 1e-3
    sm = ref.sample(t)
    bump = np.sin(np.pi * t / T)[:, None]
    sim = SimpleNamespace(t=t, q=sm.q + 1e-3 * bump, dq=sm.dq, xi=sm.xi * 1.1, load=sm.load,
                          theta=sm.theta + 1e-4 * bump, dtheta=sm.dtheta, u=sm.u,
                          wrench=sm.wrench, zmp=0.05 * np.hstack([bump, -bump]),
                          joint_names=ref.joint_names, motor_names=ref.motor_names,
                          kind="elastic", success=True)
    return problem, ref, sim


def _check(fig, n_axes, tmp_path, name):
    assert isinstance(fig, Figure)
    assert len(fig.axes) == n_axes, [a.get_title() for a in fig.axes]
    assert fig.get_suptitle()
    paths = plots.save_figures({name: fig}, tmp_path)
    assert paths == [tmp_path / f"{name}.png"]
    data = paths[0].read_bytes()
    assert data.startswith(PNG) and len(data) > 5000
    return paths[0]


def test_each_plot(setup, tmp_path):
    problem, ref, sim = setup
    foot = problem.robot.foot
    nu, n = len(ref.motor_names), len(ref.joint_names)
    _check(plots.plot_motor_angles(ref, sim), nu, tmp_path, "fig07")
    _check(plots.plot_motor_angles(ref), nu, tmp_path, "fig07_ref_only")
    _check(plots.plot_motor_error(ref, sim), 1, tmp_path, "fig08")
    _check(plots.plot_link_error(ref, sim), 1, tmp_path, "link_error")
    _check(plots.plot_load_torques(ref, sim), n, tmp_path, "fig09")
    _check(plots.plot_deflections(ref, sim), 1, tmp_path, "fig10")          # elbow only
    _check(plots.plot_wrench(ref, sim), 6, tmp_path, "fig11")
    _check(plots.plot_zmp_time(ref, sim, foot=foot), 2, tmp_path, "fig12")
    _check(plots.plot_zmp_path(ref, sim, foot=foot), 1, tmp_path, "fig13")
    _check(plots.plot_zmp_paths({"reference °": ref, "simulated": sim,
                                 "array": np.array([[0.0, 0.0], [0.1, 0.02]])}, foot=foot),
           1, tmp_path, "zmp_overlay")
    _check(plots.plot_stick_figure(ref, frames=5, trace=("tip",)), 3, tmp_path, "stick")  # + colorbar


def test_deflections_without_elastic_joints(tmp_path):
    problem = ft.load_problem(PROBLEMS / "arm2.toml")
    model = ft.build_model(problem.robot)
    q = np.zeros((2, 3))
    ref = Reference(kind="rigid", status="x", success=True, duration=0.1, scheme="trapezoidal",
                    intervals=2, model=model, q=q, v=q, a=q)
    fig = plots.plot_deflections(ref)
    assert isinstance(fig, Figure)
    plots.save_figures({"none": fig}, tmp_path)


def test_standard_figures_and_saved_run(setup, tmp_path):
    problem, ref, sim = setup
    figs = plots.standard_figures(ref, sim, problem=problem)
    assert set(figs) == {"fig07_motor_angles", "fig08_motor_error", "link_error",
                         "fig09_load_torques", "fig10_deflections", "fig11_wrench",
                         "fig12_zmp_time", "fig13_zmp_path", "stick_figure"}
    folder = io.save(io.Run(reference=ref, simulation=sim, figures=figs), tmp_path / "run",
                     problem=problem)
    rec = io.load(folder)
    assert set(rec.figures) == set(figs)
    assert all(p.read_bytes().startswith(PNG) for p in rec.figures.values())
    # the saved equivalents plot the same way (no model rebuilt)
    figs2 = plots.standard_figures(rec.reference, rec.simulation, foot=problem.robot.foot)
    assert set(figs2) == set(figs)
    for k in figs:
        assert len(figs2[k].axes) == len(figs[k].axes), k
    assert rec.reference._exact is None
    plots.save_figures(figs2, tmp_path / "again")


def test_gif(setup, tmp_path):
    _, ref, _ = setup
    path = plots.animate_stick_figure(ref, tmp_path / "anim" / "stick.gif", frames=4, fps=10,
                                      trace=("tip",))
    assert path.is_file()
    data = path.read_bytes()
    assert data[:4] == b"GIF8" and len(data) > 1000
    from PIL import Image
    with Image.open(path) as im:
        assert im.n_frames == 4


def test_only_plots_imports_matplotlib():
    pkg = ROOT / "flexitraj"
    plotting = sorted((pkg / "plots").glob("*.py"))
    offenders = [p.relative_to(ROOT).as_posix() for p in pkg.rglob("*.py")
                 if p not in plotting
                 and re.search(r"^\s*(import|from)\s+matplotlib", p.read_text(), re.M)]
    assert offenders == []
    assert any(re.search(r"^\s*(import|from)\s+matplotlib", p.read_text(), re.M)
               for p in plotting)
    for p in plotting:
        src = p.read_text()
        assert not re.search(r"^\s*(import|from)\s+matplotlib\.pyplot|import pyplot", src, re.M)
        assert ".show(" not in src


def _fake_run(problem):
    """A reference (minimum-jerk link motion, no solve) and a simulation-like copy of it
    on ``problem``'s robot."""
    from flexitraj.ocp.transcription import Collocation, minimum_jerk
    model = ft.build_model(problem.robot)
    T, N = 0.4, 6
    c = Collocation(scheme="hermite-simpson", intervals=N, duration=T)
    n = model.n
    q, v, a = minimum_jerk(c, np.zeros(n), 0.05 * np.ones(n))
    ref = Reference(kind="elastic", status="Solve_Succeeded", success=True, duration=T,
                    scheme="hermite-simpson", intervals=N, model=model, q=q, v=v, a=a)
    ref.compute_motor_side()
    t = np.arange(401) * 1e-3
    sm = ref.sample(t)
    sim = SimpleNamespace(t=t, q=sm.q, dq=sm.dq, xi=sm.xi, load=sm.load, theta=sm.theta,
                          dtheta=sm.dtheta, u=sm.u, wrench=sm.wrench, zmp=sm.zmp,
                          joint_names=ref.joint_names, motor_names=ref.motor_names,
                          kind="elastic", success=True)
    return ref, sim


def _bottoms_without_tick_labels(fig) -> list[str]:
    """Titles of the panels that are the lowest of their column but show no x tick
    label (panels of a grid only: colour bars and hidden axes are left out)."""
    fig.canvas.draw()
    panels = [ax for ax in fig.axes if ax.get_subplotspec() is not None and ax.axison
              and ax.get_label() != "<colorbar>"]
    bad = []
    for ax in panels:
        spec = ax.get_subplotspec()
        below = [o for o in panels if o is not ax
                 and o.get_subplotspec().get_gridspec() is spec.get_gridspec()
                 and o.get_subplotspec().colspan.start <= spec.colspan.start
                 < o.get_subplotspec().colspan.stop
                 and o.get_subplotspec().rowspan.start >= spec.rowspan.stop]
        if below:
            continue
        labels = [t for t in ax.get_xticklabels() if t.get_visible() and t.get_text()]
        if not labels:
            bad.append(ax.get_title() or repr(ax))
    return bad


def test_every_bottom_panel_has_x_tick_labels():
    """Shared x axes hide the tick labels of all but a grid's last row: the lowest panel
    of every column keeps them, also when the last row is not full (Fig. 7 of the 13-DOF
    half step: 10 motors in 4 x 3)."""
    problem = ft.load_problem(ROOT / "problems" / "halfstep13.toml")
    ref, sim = _fake_run(problem)
    figs = dict(plots.standard_figures(ref, sim, problem=problem))
    for k in range(1, len(ref.motor_names) + 1):           # every fill of the last row
        figs[f"fig07 of {k} motors"] = plots.plot_motor_angles(
            ref, sim, motors=ref.motor_names[:k])
    figs["zmp_overlay"] = plots.plot_zmp_paths({"elastic reference": sim},
                                               foot=problem.robot.foot)
    assert len(figs["fig07_motor_angles"].axes) == 10
    bad = {name: b for name, fig in figs.items() if (b := _bottoms_without_tick_labels(fig))}
    assert bad == {}


def test_platform_figure():
    """The platform's motion (its nonzero coordinates) and each run's ZMP relative to it."""
    from flexitraj.plots import plot_platform
    deck = ft.load_problem(PROBLEMS / "halfstep13_deck.toml")
    t = np.linspace(0.0, deck.task.duration, 50)
    run = SimpleNamespace(t=t, zmp=np.c_[0.01 * np.sin(t), 0.02 * t],
                          zmp_ref=np.zeros((t.size, 2)))
    fig = plot_platform(deck, {"a run": run})
    axes = fig.get_axes()
    assert len(axes) == 4
    assert {ln.get_label() for ln in axes[0].get_lines()} == {"heave"}
    assert {ln.get_label() for ln in axes[1].get_lines()} == {"roll", "pitch"}
    y = axes[3].get_lines()[0].get_ydata()
    assert np.allclose(y, 1e3 * run.zmp[:, 1])        # mm
    assert len(plot_platform(deck).get_axes()) == 2
    with pytest.raises(ValueError, match="does not move"):
        plot_platform(ft.load_problem(PROBLEMS / "halfstep13.toml"))
