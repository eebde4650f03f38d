"""Every control law on the MuJoCo plants (flexitraj.simulation.mujoco_loop).

The welded MuJoCo plant runs ``pd+torque``, ``tvlqr`` and ``pd+zmp`` with the numpy law
of the law's :meth:`~flexitraj.control.laws.base.ControlLaw.output` once per control period; flexitraj's plant runs
the same law inside its compiled closed-loop step (casadi, generated C). The two
engines agree on halfstep13 (rigid reference, N = 12) to 1e-6 rad, and the floor plant
runs a non-pd law end to end, applying the documented law at every control instant.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

import flexitraj as ft                                     # noqa: E402
from flexitraj.ocp.synthesis import synthesize  # noqa: E402  (before reference)
from flexitraj.control.controller import Controller, motor_state, spring_torque  # noqa: E402
from flexitraj.control.lqr import reference_states, tvlqr  # noqa: E402

from paths import PROBLEMS, ROOT
HALFSTEP = PROBLEMS / "halfstep13.toml"
DURATION = 0.3


def with_law(problem, law, **fields):
    return dataclasses.replace(problem, control=dataclasses.replace(problem.control, law=law,
                                                                    **fields))


@pytest.fixture(scope="module")
def halfstep(halfstep13_model, halfstep13_rigid_on):
    """halfstep13's rigid reference on N = 12 (as tests/control/test_control_laws.py solves
    it: the same solve, once per run, tests/conftest.py) and the pd run of the welded
    MuJoCo plant."""
    problem = ft.load_problem(HALFSTEP, overrides={"transcription.intervals": 12})
    model = halfstep13_model                # ft.build_model(problem.robot)
    rigid = halfstep13_rigid_on(12)         # synthesize(problem, reference="rigid", plant_model=model)
    assert rigid.success, rigid.status
    pd = ft.simulate(problem, rigid, model=model, duration=DURATION, plant="mujoco")
    assert pd.success, pd.message
    return problem, model, rigid, pd


@pytest.mark.parametrize("law", ["pd+torque", "tvlqr", "pd+zmp"])
def test_welded_mujoco_runs_every_law_as_flexitraj(halfstep, law):
    """Same law, two engines: max |q - q_mj| <= 1e-6 rad, |u - u_mj| <= 1e-6 V and
    |ZMP - ZMP_mj| <= 0.01 mm over 0.3 s (measured: ~1e-12 rad); and the law acts (the
    run is not pd's)."""
    problem, model, rigid, pd = halfstep
    p = with_law(problem, law)
    a = ft.simulate(p, rigid, model=model, duration=DURATION)
    b = ft.simulate(p, rigid, model=model, duration=DURATION, plant="mujoco")
    assert a.success and b.success, (a.message, b.message)
    assert b.plant == "mujoco" and f"under the {law} law" in b.message
    assert len(a.t) == len(b.t) == round(DURATION / problem.control.dt) + 1
    assert np.max(np.abs(a.q - b.q)) <= 1e-6
    assert np.max(np.abs(a.x - b.x)[:, model.nx // 2:]) <= 1e-4     # velocities [rad/s]
    assert np.max(np.abs(a.u - b.u)) <= 1e-6
    assert np.max(np.abs(a.zmp - b.zmp)) <= 1e-5
    assert np.max(np.abs(b.u - pd.u)) > 1e-4           # [V] (measured >= 3e-3): not pd


def test_welded_mujoco_tvlqr_is_the_documented_law(halfstep):
    """The MuJoCo run's inputs are ``u°_k - K_k (x_k - x°_k)`` of the recorded states,
    with the gains of an independent call of ``ft.tvlqr``."""
    problem, model, rigid, _ = halfstep
    p = with_law(problem, "tvlqr")
    sim = ft.simulate(p, rigid, model=model, duration=DURATION, plant="mujoco")
    lq = tvlqr(p, rigid)
    xr, ur = reference_states(model, rigid, sim.t)
    u = ur - np.einsum("kij,kj->ki", lq.gains_at(np.arange(len(sim.t))), sim.x - xr)
    np.testing.assert_allclose(sim.u, u, rtol=0, atol=1e-9)


def test_floor_runs_pd_torque_end_to_end(halfstep):
    """On the floor (free stance foot, settled under the law itself) ``pd+torque`` runs
    to the end, keeps the foot down and applies ``pd + Kt (tau_s° - tau_s)`` to the
    recorded states at every control instant."""
    problem, model, rigid, _ = halfstep
    p = with_law(problem, "pd+torque")
    sim = ft.simulate(p, rigid, model=model, duration=DURATION, plant="mujoco-floor")
    assert sim.success, sim.message
    assert sim.plant == "mujoco-floor" and "under the pd+torque law" in sim.message
    assert sim.t[-1] == pytest.approx(DURATION)
    assert not sim.fell and np.all(np.isfinite(sim.cop))
    assert np.max(sim.foot_tilt) < 1e-3
    s = rigid.sample(sim.t)
    kt = np.asarray(p.control.kt, float)
    assert np.any(kt != 0)
    th, dth = motor_state(model, sim.x)
    tau_ref = np.where(model.motor_is_AE, -s.load[:, model.index_motor], 0.0)
    u = Controller.from_control(p.control)(s.u, s.theta, s.dtheta, th, dth) \
        + kt * (tau_ref - spring_torque(model, sim.x))
    np.testing.assert_allclose(sim.u, u, rtol=0, atol=1e-9)


def test_cli_simulate_runs_a_law_on_mujoco(halfstep, tmp_path, capsys):
    """`flexitraj simulate P --plant mujoco --set control.law=...` (an input error, exit 2,
    before the MuJoCo plants ran every law): exit 0 and the law's run saved."""
    from flexitraj.cli import parser as cli
    problem, _, rigid, _ = halfstep
    saved = ft.save(rigid, tmp_path / "ref", problem=problem)
    rc = cli.main(["simulate", str(HALFSTEP), "--set", "transcription.intervals=12",
                   "--set", 'control.law="pd+torque"', "--reference-result", str(saved),
                   "--plant", "mujoco", "--results", str(tmp_path / "res"), "--run", "torque",
                   "--quiet"])
    out = capsys.readouterr().out
    assert rc == 0, out
    run = ft.load(tmp_path / "res" / "halfstep13" / "torque")
    assert run.simulation.plant == "mujoco" and run.simulation.success
    assert "under the pd+torque law" in run.simulation.message


def test_floor_pd_zmp_without_a_zmp_reading_runs_on(halfstep):
    """The rigid reference starts in double support and its soles bounce: at a few
    instants the floor carries no load and has no ZMP. ``pd+zmp`` keeps its last reading
    there (it used to feed NaN to the motors: a MuJoCo BADCTRL warning at 0.18 s) and
    the run says so."""
    problem, model, _, _ = halfstep
    # the half step without the swing-lane bound (its swing foot circles 18 cm outward):
    # the one whose soles bounce; in its lane the floor stays loaded on this grid
    free = ft.load_problem(HALFSTEP, overrides={"transcription.intervals": 12,
                                                "task.lane_half_width": False})
    rigid = ft.synthesize(free, reference="rigid", plant_model=model)
    assert rigid.success, rigid.status
    sim = ft.simulate(with_law(free, "pd+zmp"), rigid, model=model, duration=DURATION,
                      plant="mujoco-floor")
    assert sim.success, sim.message
    assert "the floor carried no load at" in sim.message
    assert np.all(np.isfinite(sim.u)) and sim.t[-1] == pytest.approx(DURATION)
