"""Solved walks of the 13-DOF humanoid, checked at 1 ms samples (coarse grids: 8 intervals
per single support):

* two steps, rigid and elastic references: each loaded foot's CoP in its sole, ZMP° in
  the support polygon (the convex hull of the loaded soles), the chain closed in double
  support (exactly at the knots, within the transcription's error between them), the
  feet's wrenches adding up to the wrench of the motion of all link masses (momentum
  rates, no recursion, no contact model), and q, v, a, θ, ξ, u continuous through every
  switch; the elastic reference's deflections obey eq. 15 at the collocation points;
* the periodic gait: its end relabelled left <-> right is its start (q, v, a, ξ, θ, u);
* the saved walk: its metrics and figures from the file are those of the synthesized one.
"""
from __future__ import annotations

import numpy as np
import pytest

import flexitraj as ft
from flexitraj.analysis.walk import foot_rectangle, walk_metrics
from flexitraj.errors import ProblemError
from flexitraj.ocp.walking import synthesize_walk

from paths import PROBLEMS

WALK = PROBLEMS / "walk13.toml"
SMALL = ["task.steps=2", "transcription.intervals=8"]


@pytest.fixture(scope="module")
def two_steps(walk13_two_steps):
    """tests/conftest.py's ``walk13_two_steps`` (two steps, 8 intervals per single
    support), solved once per run."""
    return walk13_two_steps


@pytest.mark.parametrize("kind", ["rigid", "elastic"])
def test_two_steps_contacts(two_steps, kind):
    problem, refs = two_steps
    ref = refs[kind]
    assert ref.success and [p.phase.kind for p in ref.phases] == ["double", "single"] * 2 + ["double"]
    m = walk_metrics(ref, foot=problem.robot.foot)
    # the CoP rows hold at the collocation points (and, for the root foot, between them);
    # the other foot's wrench is linear between its points: its CoP stays inside
    assert m["cop_excursion_max"] < 1e-6 and m["cop_moment_excess_max"] < 1e-3
    assert m["zmp_outside_support_max"] == 0.0
    assert m["min_normal_force"] > 0.05 * problem.robot.total_mass * 9.81 * 0.99
    g = ref.grid()
    root = ref.stats["root_side"]
    mg = problem.robot.total_mass * 9.81
    for side in ("left", "right"):
        lo, hi = foot_rectangle(problem.robot.foot.center, problem.robot.foot.size, side, root)
        # loaded with 5 % of the weight or more (a CoP is M / F: near a switch, where a
        # foot's load goes to zero, it is judged by its moment: cop_moment_excess_max)
        on = g[f"{side}_wrench"][:, 2] < -0.05 * mg
        rel = g[f"{side}_cop"][on] - g[f"{side}_at"][on]
        assert on.sum() > 100
        assert np.all(rel >= lo - 1e-6) and np.all(rel <= hi + 1e-6)
        # no foot pulls on the ground
        assert np.all(g[f"{side}_wrench"][:, 2] <= 1e-9 * mg)



@pytest.mark.parametrize("kind", ["rigid", "elastic"])
def test_two_steps_closed_chain(two_steps, kind):
    """The other sole on its footstep, flat: exactly at the knots, within 1 mm and 1 mrad
    between them on this coarse grid."""
    problem, refs = two_steps
    ref = refs[kind]
    for ps in ref.phases:
        if ps.phase.kind != "double":
            continue
        tk = ps.phase.t0 + ps.colloc.knot_times
        p = ref.sole_positions(tk, ps.phase.other)
        target = np.append(ps.phase.other_to, 0.0)
        np.testing.assert_allclose(p, np.repeat(target[None], tk.size, 0), atol=1e-8)
    m = walk_metrics(ref, foot=problem.robot.foot)
    assert m["closure_residual_max"] < 1e-3 and m["sole_tilt_max"] < 1e-3
    # the yaw, no row on the 13-DOF humanoid (made at second order only): a small slip
    assert 0.0 < m["sole_yaw_slip_max"] < 5e-3


@pytest.mark.parametrize("kind", ["rigid", "elastic"])
def test_two_steps_wrenches_are_the_motion_of_the_masses(two_steps, kind):
    """Both feet's wrenches as the reference reports them (``contacts``: the root's from
    the phase's recursion, the other sole's from its wrench variables, moved to where the
    sole is) add up to the link masses' momentum rates and weights (Vukobratović's route,
    no recursion): a check of the reference's bookkeeping through the changes of root."""
    _, refs = two_steps
    ref = refs[kind]
    t = np.linspace(0.0, ref.duration, 400)
    c = ref.contacts(t)
    s = ref.sample(t)
    for i in np.unique(s["phase"]):
        sel = s["phase"] == i
        ps = ref.phases[i]
        o = np.append(ps.phase.root_at, 0.0)
        wm = np.atleast_2d(ps.model.evaluate("wrench_masses", s["q"][sel], s["v"][sel],
                                             s["a"][sel]))
        total = np.zeros_like(wm)
        for side in ("left", "right"):
            w = c[side]["wrench"][sel]
            at = ref.sole_positions(t[sel], side) - o       # where the sole is (3-D)
            total[:, :3] += w[:, :3]
            total[:, 3:] += w[:, 3:] + np.cross(at, w[:, :3])
        np.testing.assert_allclose(total, wm, atol=1e-6 * np.abs(wm).max())


@pytest.mark.parametrize("kind", ["rigid", "elastic"])
def test_two_steps_continuous_through_the_switches(two_steps, kind):
    """q, v, a, θ, ξ continuous through every switch (the links: exact); the load torques
    and u° nearly so where the root changes: the other sole's yaw rate at the lift-off is
    free on the 13-DOF humanoid (design.md §9.1; measured 0.02 N m, u° 0.05 / 3.5 mV;
    without the acceleration rows at the lift-off the load jumped 3 N m, u° 7 / 1100 mV)."""
    _, refs = two_steps
    jumps = refs[kind].switch_jumps()
    for key in ("q", "v", "a", "xi", "theta"):
        assert jumps[key] < 1e-8, (key, jumps[key])
    assert jumps["load"] < 5e-2, jumps["load"]
    assert jumps["u"] < (2e-4 if kind == "rigid" else 1e-2), jumps["u"]
    if kind == "elastic":
        # the motor side is the springs': xi != 0 on the AE joints
        g = refs[kind].grid()
        assert np.abs(g["xi"]).max() > 1e-4


def test_elastic_walk_loads_are_the_model_s(two_steps):
    """The NLP's load torques of the motor side (the variables ``p`` of every motor joint,
    whose Hermite interpolant with the slopes ``pd`` drives eq. 15) are the phase model's
    load torques at every collocation point: ``P = H a + h`` (+ ``J^T F`` of the other
    sole in double support) evaluated afresh from ``q, v, a`` and the wrench variables."""
    from flexitraj.ocp.motor_rows import MotorSide
    _, refs = two_steps
    ref = refs["elastic"]
    worst, peak = 0.0, 0.0
    for ps in ref.phases:
        m, ph = ps.model, ps.phase
        ms = MotorSide(m, offset=8 if ph.kind == "double" else 2)
        _, p, _ = ms.split(ps.values["e"])
        q, v, a = (ps.values[k].T for k in ("q", "v", "a"))
        if ph.kind == "double":
            P, _ = m.evaluate("load_and_wrench", q, v, a, ps.values["e"][2:8].T)
        else:
            P, _ = m.evaluate("load_and_wrench", q, v, a)
        P = np.asarray(P, float)[:, m.index_motor]
        worst = max(worst, float(np.abs(p.T - P).max()))
        peak = max(peak, float(np.abs(P).max()))
    assert peak > 10.0 and worst < 1e-5, (worst, peak)


def test_periodic_gait_maps_onto_itself():
    problem = ft.load_problem(PROBLEMS / "walk13_periodic.toml",
                              overrides=["transcription.intervals=8"])
    ref = synthesize_walk(problem, reference="elastic")
    assert ref.success
    res = ref.periodic_residual()
    for key in ("q", "v", "a", "xi", "theta"):
        assert res[key] < 1e-7, (key, res[key])
    assert res["u"] < 1e-2 * np.abs(ref.grid()["u"]).max()       # as at a switch
    # a step: the swing sole moves from one step behind to one ahead of the stance sole
    table = ref.phase_table()
    assert table[0]["kind"] == "single"
    assert table[0]["other_to"][0] - table[0]["other_from"][0] == pytest.approx(0.6)
    m = walk_metrics(ref, foot=problem.robot.foot)
    assert m["periodic_residual_q"] < 1e-7 and m["zmp_outside_support_max"] == 0.0


def test_saved_walk_is_the_walk(two_steps, tmp_path):
    from flexitraj import plots
    from flexitraj.results.run import load, save
    problem, refs = two_steps
    ref = refs["elastic"]
    folder = save({"reference": ref, "problem": problem}, tmp_path / "w")
    rec = load(folder)
    assert (folder / "walk.npz").is_file() and not (folder / "reference.npz").exists()
    saved = rec.reference
    assert saved.kind == "elastic" and saved.phase_table() == ref.phase_table()
    live = walk_metrics(ref, foot=problem.robot.foot)
    again = walk_metrics(saved)
    for key in ("cop_excursion_max", "zmp_outside_support_max", "closure_residual_max",
                "min_normal_force", "swing_clearance_max"):
        assert again[key] == pytest.approx(live[key], rel=1e-12, abs=1e-15)
    assert rec.metrics["reference"]["switch_jump_theta"] < 1e-8
    g, h = ref.grid(), saved.grid()
    for key in ("q", "u", "zmp", "left_cop", "stick_p"):
        np.testing.assert_array_equal(np.asarray(g[key]), np.asarray(h[key]))
    figs = plots.walk_figures(saved, foot=problem.robot.foot)
    assert {"walk_top", "walk_stick", "walk_feet", "walk_joints", "walk_voltages"} <= set(figs)
    # the top view draws every footstep: the two start soles and the two landings
    top = figs["walk_top"].axes[0]
    assert sum(type(p).__name__ == "Rectangle" for p in top.patches) == 4


def test_view_of_a_walk(two_steps, tmp_path):
    """The 3D view of the walk, synthesized and saved: its nodes at the key frames are the
    walk's world stick nodes, each sole stands on one of the drawn footsteps wherever it
    is on the ground, and the saved walk gives the same scene."""
    pytest.importorskip("meshcat")
    from flexitraj.plots import view
    from flexitraj.results.run import load, save
    problem, refs = two_steps
    ref = refs["rigid"]
    saved = load(save({"reference": ref, "problem": problem}, tmp_path / "w")).reference
    skel, feet = view.run_scene(ref, problem=problem)
    skel2, feet2 = view.run_scene(saved, problem=problem)
    assert len(feet) == 4 and len(skel) == 1 and skel[0].label == "rigid walk"
    g = ref.grid()
    tk = np.arange(0.0, ref.duration, 0.02)
    k = np.rint(tk / 1e-3).astype(int)
    np.testing.assert_allclose(skel[0].at(tk), np.asarray(g["stick_p"])[k], atol=1e-12)
    np.testing.assert_array_equal(skel2[0].nodes, skel[0].nodes)
    assert [(f.lo.tolist(), f.hi.tolist()) for f in feet2] == \
        [(f.lo.tolist(), f.hi.tolist()) for f in feet]
    for side in ("left", "right"):
        sole = np.asarray(g[f"{side}_sole"])
        down = sole[:, 2] < 1e-4                            # on the ground
        on = [np.all((sole[down, :2] >= f.lo - 1e-9) & (sole[down, :2] <= f.hi + 1e-9),
                     axis=1) for f in feet if f.label.startswith(side)]
        assert down.any() and np.any(on, axis=0).all(), side
    page = view.view_html(skel + [view.walk_skeleton(refs["elastic"], foot=problem.robot.foot)],
                          footprints=feet)
    assert page.count('"label":"') == 2
    # each foot a box of the sole at its sole point, each foot's CoP where it carries
    sk = skel[0]
    assert [s.name for s in sk.soles] == ["left", "right"] and \
        [n for n, _ in sk.cops] == ["left", "right"]
    for (side, cop), sole in zip(sk.cops, sk.soles):
        loaded = np.asarray(g[f"{side}_loaded"], bool)
        assert np.isnan(cop[~loaded]).all()
        np.testing.assert_allclose(cop[loaded], np.asarray(g[f"{side}_cop"])[loaded])
        np.testing.assert_allclose(sole.size, problem.robot.foot.size)
        np.testing.assert_allclose(sole.center[:, 2], np.asarray(g[f"{side}_sole"])[:, 2])
    assert sk.xi is None or sk.xi.shape[1] == len(sk.elastic)


@pytest.mark.filterwarnings("ignore::flexitraj.errors.ProblemWarning")   # an AR joint's spring
def test_periodic_pairs_must_be_alike():
    """A periodic pair of other types, or of other springs, is refused; springs on rigid
    joints do not matter."""
    from flexitraj.ocp.walking import Stances, _check_periodic
    with pytest.raises(ProblemError, match="task.pairs"):
        synthesize_walk(ft.load_problem(PROBLEMS / "walk13_periodic.toml",
                                        overrides=['joints.l_knee.type="AR"']))
    with pytest.raises(ProblemError, match="task.pairs"):
        synthesize_walk(ft.load_problem(PROBLEMS / "walk13_periodic.toml",
                                        overrides=["joints.l_knee.stiffness=1e4"]))
    rigid_knees = ft.load_problem(PROBLEMS / "walk13_periodic.toml", overrides=[
        'joints.l_knee.type="AR"', 'joints.r_knee.type="AR"', "joints.l_knee.stiffness=1e3"])
    flip = _check_periodic(rigid_knees, Stances(rigid_knees.robot.rigid(), rigid_knees.task))
    assert "l_knee" in flip and "r_knee" in flip



def _elastic_start(problem, rigid, monkeypatch, solver_options=None):
    """The elastic walk's NLP, its start from the ``rigid`` walk and the solver's
    options (the solve itself is stopped before it begins)."""
    import flexitraj.ocp.walking as walking
    seen = {}

    class Stop(Exception):
        pass

    def capture(nlp, *, guess, options, **kw):
        seen["nlp"], seen["guess"], seen["options"] = nlp, guess, options
        raise Stop

    monkeypatch.setattr(walking, "solve_nlp", capture)
    with pytest.raises(Stop):
        synthesize_walk(problem, reference="elastic", warm_start=rigid,
                        solver_options=solver_options)
    return seen["nlp"], seen["guess"], seen["options"]


def test_elastic_walk_starts_feasible_from_the_rigid_one(two_steps, monkeypatch):
    """The elastic walk's start from the rigid walk (its motion, and the motor side
    chained across the switches, ``motor_rows.chain_guess``) meets every row of the
    elastic NLP, the switch rows included, so it gets the feasible-start options."""
    from flexitraj.ocp.nlp import (FEASIBLE_START_OPTIONS, FEASIBLE_START_TOL,
                                   warm_start_options)
    problem, refs = two_steps
    nlp, z, opts = _elastic_start(problem, refs["rigid"], monkeypatch)
    viol, worst = nlp.violation(z)
    assert viol <= FEASIBLE_START_TOL, (viol, worst)
    assert any("phase switch: AE" in nm for nm in nlp.gnames)
    assert warm_start_options(nlp, z) == FEASIBLE_START_OPTIONS
    assert opts["ipopt.mu_init"] == FEASIBLE_START_OPTIONS["ipopt.mu_init"]
    # the caller's options over the warm start's (the same key from both)
    _, _, opts = _elastic_start(problem, refs["rigid"], monkeypatch,
                                solver_options={"ipopt.mu_init": 1e-5})
    assert opts["ipopt.mu_init"] == 1e-5 and opts["ipopt.acceptable_iter"] == 10


def test_elastic_periodic_gait_starts_feasible(monkeypatch):
    """The same on the periodic gait: the closing switch (its end joined to its
    relabelled start) is met by the chained guess too (``chain_guess(closing=...)``)."""
    from flexitraj.ocp.nlp import FEASIBLE_START_TOL
    problem = ft.load_problem(PROBLEMS / "walk13_periodic.toml",
                              overrides=["transcription.intervals=8"])
    rigid = synthesize_walk(problem, reference="rigid")
    nlp, z, _ = _elastic_start(problem, rigid, monkeypatch)
    viol, worst = nlp.violation(z)
    assert viol <= FEASIBLE_START_TOL, (viol, worst)
