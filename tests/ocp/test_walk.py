"""The walking task: its table, its phases, the multi-phase NLP and the one-step walk.

* a pendulum's OCP cut into two phases joined by the continuity links of a walk reaches
  the optimum of the uncut OCP on the same knots (the links are exact);
* a walk of one step without double support is the half step with the same footsteps:
  the same reference (an independent build of the same NLP through the walk's phases).
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import flexitraj as ft
from flexitraj.errors import ProblemError
from flexitraj.ocp.nlp import MechanicalOCP, solve_nlp
from flexitraj.ocp.phases import stack
from flexitraj.ocp.tasks.walk import Phase, plan, relabel_matrix, walk_links
from flexitraj.ocp.transcription import Collocation

from paths import PROBLEMS

WALK = PROBLEMS / "walk13.toml"


def test_walk_table():
    task = ft.load_problem(WALK).task
    w = task.walk
    assert task.kind == "walk" and w.steps == 4 and w.first_swing == "left"
    assert task.duration == pytest.approx(4 * 0.7 + 3 * 0.15 + 0.6 + 0.6)
    assert ("l_knee", "r_knee") in w.pairs and w.flip is None     # flips: from the geometry


@pytest.mark.parametrize("override, needle", [
    ("task.first_swing=middle", "task.first_swing"),
    ("task.footsteps=[[0.3, 0.2]]", "task.footsteps"),
    ("task.double_support=0.0", "task.double_support"),
    ("task.left_sole=l_toe", "task.left_sole"),
    ("task.start=[0.0, 0.2, 0.0]", "task.start"),
    ("task.steps=2.5", "task.steps"),
    ("task.pairs=[[\"l_knee\", \"r_kne\"]]", None),
    ("task.periodic=true", "task.double_support"),
])
def test_walk_table_errors(override, needle):
    over = [override] + (["task.periodic=true", "task.steps=1"] if "pairs" in override else [])
    if override == "task.periodic=true":
        over += ["task.steps=1", "task.double_support=0.0"]
    with pytest.raises(ProblemError) as err:
        ft.load_problem(WALK, overrides=over)
    msg = str(err.value)
    assert "\n" not in msg
    assert (needle or "task.pairs") in msg


def test_plan_of_walk13():
    task = ft.load_problem(WALK).task
    ph = plan(task, {"right": np.zeros(2), "left": np.array([0.0, 0.2])})
    assert [p.kind for p in ph] == ["double", "single"] * 4 + ["double"]
    assert [p.stance for p in ph if p.kind == "single"] == ["right", "left", "right", "left"]
    lands = [p.other_to[0] for p in ph if p.kind == "single"]
    np.testing.assert_allclose(lands, [0.3, 0.6, 0.9, 1.2])
    assert ph[0].static_start and ph[-1].static_end and not any(
        p.static_start or p.static_end for p in ph[1:-1])
    # the phases tile the walk
    np.testing.assert_allclose([p.t0 for p in ph[1:]], [p.t1 for p in ph[:-1]])
    assert ph[-1].t1 == pytest.approx(task.duration)
    # double supports: the landed foot starts free of load, the root lifts at the end
    assert [p.lifts for p in ph if p.kind == "double"] == ["other", "root", "root", "root", None]
    assert [p.landed for p in ph if p.kind == "double"] == [False, True, True, True, True]


def test_relabel_is_an_involution():
    """The periodic gait's relabelling from the robot's geometry: on the DH humanoid (its
    right leg described from the foot up) the pitch joints change sign, the roll joints
    keep it; a flip list that says otherwise is refused in one line."""
    from flexitraj.ocp.walking import Stances, _check_periodic
    problem = ft.load_problem(PROBLEMS / "walk13_periodic.toml")
    names = problem.robot.joint_names
    flip = _check_periodic(problem, Stances(problem.robot.rigid(), problem.task))
    S = relabel_matrix(names, problem.task.walk.pairs, flip)
    np.testing.assert_array_equal(S @ S, np.eye(len(names)))
    i, k = names.index("l_hip_x"), names.index("r_hip_x")
    assert S[i, k] == 1.0 and S[names.index("l_knee"), names.index("r_knee")] == -1.0
    bad = ft.load_problem(PROBLEMS / "walk13_periodic.toml",
                          overrides=['task.flip=["l_hip_x", "r_hip_x", "l_ankle_x", "r_ankle_x"]'])
    with pytest.raises(ProblemError, match="task.flip") as err:
        _check_periodic(bad, Stances(bad.robot.rigid(), bad.task))
    assert "\n" not in str(err.value)


def _pendulum(fixed):
    q, v, a = (ca.SX.sym(nm) for nm in "qva")
    node = ca.Function("node", [q, v, a], [(a + 9.81 * ca.sin(q)) ** 2 + 0.01 * a ** 2, q])

    def bounds(c):
        K, nb = c.n_points, c.N * 2
        return (-2 * np.ones((1, K)), 2 * np.ones((1, K)), -2 * np.ones((1, nb)),
                2 * np.ones((1, nb)))
    ends = tuple(end for (_, end) in fixed if _ == "q")
    return MechanicalOCP(n=1, node=node, bounds=bounds, fixed=fixed, jerk_weight=1e-4,
                         jerk_continuous=True, snap_weight=1e-6, crackle_weight=0.0,
                         static_ends=ends, compile=False)


def test_two_phases_reach_the_one_phase_optimum():
    z1 = np.zeros(1)
    start = {("q", "start"): z1, ("v", "start"): z1, ("a", "start"): z1}
    end = {("q", "end"): np.ones(1), ("v", "end"): z1, ("a", "end"): z1}
    whole = _pendulum({**start, **end})
    knots = np.array([0.0, 0.2, 0.4, 0.55, 0.7, 0.85, 1.0])
    cw = Collocation(scheme="hermite-simpson", intervals=6, duration=1.0, knots=knots)
    ref = solve_nlp(whole.transcribe(cw), guess=np.zeros(whole.layout(cw).size), verbose=False)
    assert ref.success
    c1 = Collocation(scheme="hermite-simpson", intervals=2, duration=0.4, knots=knots[:3])
    c2 = Collocation(scheme="hermite-simpson", intervals=4, duration=0.6,
                     knots=knots[2:] - 0.4)
    p1, p2 = _pendulum(start), _pendulum(end)
    nlps = [p1.transcribe(c1), p2.transcribe(c2)]
    phases = [Phase("single", "right", 0.0, 0.4, np.zeros(2), np.zeros(2), np.zeros(2)),
              Phase("single", "right", 0.4, 0.6, np.zeros(2), np.zeros(2), np.zeros(2))]
    lay = stack(nlps, names=["a", "b"], links=[]).layout
    links = walk_links(lay, phases, [p1, p2], [c1, c2], n=1)
    nlp = stack(nlps, names=["a", "b"], links=links)
    res = solve_nlp(nlp, guess=np.zeros(nlp.layout.size), verbose=False)
    assert res.success
    assert res.objective == pytest.approx(ref.objective, rel=1e-8)
    va, vb = nlp.layout.split(res.z)
    q_two = np.concatenate([va["q"][0], vb["q"][0, 1:]])
    np.testing.assert_allclose(q_two, ref.values["q"][0], atol=1e-7)


def test_one_step_walk_is_the_half_step():
    """steps = 1, double_support = 0: the walk's single phase is the half step from the
    left sole's place to 0.3 m ahead (the same NLP built through the walk's phases)."""
    from flexitraj.ocp.synthesis import synthesize
    from flexitraj.ocp.walking import synthesize_walk
    walk = ft.load_problem(WALK, overrides=["task.steps=1", "task.double_support=0.0",
                                            "transcription.intervals=10",
                                            "transcription.end_refinement=1.0"])
    ref_w = synthesize_walk(walk, reference="rigid")
    half = ft.load_problem(PROBLEMS / "halfstep13.toml", overrides=[
        "task.start=[0.0, 0.2, 0.0]", "task.end=[0.3, 0.2, 0.0]", "task.duration=0.7",
        "transcription.intervals=10", "transcription.end_refinement=1.0",
        "solver.initial_guess=blend",
        *[f"joints.{j}.type={t}" for j, t in (("r_knee", "AE"), ("r_hip_y", "AE"),
                                             ("r_hip_x", "AE"), ("l_hip_x", "AE"),
                                             ("l_hip_y", "AE"), ("l_knee", "AE"),
                                             ("l_ankle_y", "AR"), ("l_ankle_x", "AR"))]])
    ref_h = synthesize(half, reference="rigid")
    assert len(ref_w.phases) == 1
    t = np.linspace(0.0, 0.7, 141)
    qw = ref_w.sample(t)["q"]
    qh = ref_h.sample(t).q
    names = list(ref_h.model.joint_names)
    cols = [names.index(nm) for nm in ref_w.joint_names]
    np.testing.assert_allclose(qw, qh[:, cols], atol=1e-6)
    assert ref_w.stats["objective"] == pytest.approx(ref_h.stats["objective"], rel=1e-6)


def _standing_still(problem, N):
    from flexitraj.model.cache import cached_model
    from flexitraj.ocp.tasks.walk import double_support_ocp, double_support_pose
    from flexitraj.reference.walk import PhaseSolution, WalkReference
    task, robot = problem.task, problem.robot.rigid()
    model = cached_model(robot, force_point="l_sole")
    ph = Phase("double", "right", 0.0, 0.6, np.zeros(2), np.array([0.0, 0.2]),
               np.array([0.0, 0.2]), static_start=True, static_end=True)
    at = np.array([0.0, 0.2, 0.0])
    q0 = double_support_pose(model, task, sole="l_sole", at=at, com=np.array([0.0, 0.1]))
    c = Collocation(scheme="hermite-simpson", intervals=N, duration=0.6)
    ocp = double_support_ocp(model, task, problem.robot.foot, ph, sole="l_sole", colloc=c,
                             q_start=q0, q_end=q0, compile=False, postures=(q0, q0))
    K = c.n_points
    mg = robot.total_mass * 9.81
    e = np.zeros((8, K))
    e[1] = 0.1
    e[4] = -mg / 2
    Q = np.repeat(q0[:, None], K, axis=1)
    Z = np.zeros_like(Q)
    nlp = ocp.transcribe(c)
    res = solve_nlp(nlp, guess=ocp.guess(c, Q, Z, Z, e), verbose=False)
    assert res.success, res.status
    ref = WalkReference(kind="rigid", status=res.status, success=True, joint_names=model.joint_names,
                        phases=[PhaseSolution(phase=ph, colloc=c, values=res.values, model=model,
                                              other_sole="l_sole")],
                        stats={"soles": {"left": "l_sole", "right": "r_sole"}})
    return ref, model, at, mg


def test_double_support_standing_still():
    """A double support from a static posture back to it: the two feet's wrenches add up
    to the wrench of the motion of all link masses (Vukobratović's route: momentum rates
    and weights, no recursion, no contact model), each CoP is in its sole, each foot
    presses, and the chain stays closed: exactly at the knots, and between them (10 ms
    samples) within a transcription error that falls with the grid (6 and 12 intervals)."""
    problem = ft.load_problem(WALK)
    ref, model, at, mg = _standing_still(problem, 6)
    t = np.linspace(0.0, 0.6, 61)
    ct = ref.contacts(t)
    s = ref.sample(t)
    wm = np.atleast_2d(model.evaluate("wrench_masses", s["q"], s["v"], s["a"]))
    wl, wr = ct["left"]["wrench"], ct["right"]["wrench"]
    pl = np.append(ct["left"]["at"], np.zeros((t.size, 1)), axis=1)   # where the sole is
    total = wr + wl
    total[:, 3:6] += np.cross(pl, wl[:, 0:3])       # the left moment about the origin
    np.testing.assert_allclose(total, wm, atol=1e-6 * mg)
    np.testing.assert_allclose(ct["zmp"], model.evaluate("zmp_masses", s["q"], s["v"], s["a"]),
                               atol=1e-8)
    lo, hi = problem.robot.foot.bounds()
    for side, at_ in (("right", np.zeros(2)), ("left", at[:2])):
        assert np.all(ct[side]["cop"] >= at_ + lo - 1e-9) and np.all(ct[side]["cop"] <= at_ + hi + 1e-9)
        assert np.all(ct[side]["wrench"][:, 2] <= 1e-9)
    knots = ref.phases[0].colloc.knot_times
    err = {}
    for N, r in ((6, ref), (12, _standing_still(problem, 12)[0])):
        kn = r.phases[0].colloc.knot_times
        np.testing.assert_allclose(r.sole_positions(kn, "left"), np.repeat(at[None], kn.size, 0),
                                   atol=1e-9)
        err[N] = np.abs(r.sole_positions(t, "left") - at).max()
    assert knots.size == 7
    assert err[6] < 1e-6 and err[12] < err[6] / 4, err
