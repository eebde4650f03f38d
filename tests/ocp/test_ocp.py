"""Optimal control (flexitraj.ocp.synthesis): transcription accuracy, half-step references, derivatives.

1. analytic block move ``x'' = u``, x: 0 -> 1 in 1 s, rest to rest, min ∫u²: the
   Hermite–Simpson transcription is exact (J* = 12, u = 6 - 12 t), with a node that has
   no constraint rows at all (ng = 0);
2. grid convergence on a smooth nonlinear problem (pendulum swing, min ∫(a + sin q)²):
   the objective error falls at the scheme's order (4 Hermite–Simpson, 2 trapezoidal);
3. the 13-DOF half step (problems/halfstep13.toml rigid and elastic,
   problems/halfstep13_soft.toml elastic, which has LE sole joints): IPOPT succeeds,
   resampled at 1 ms the ZMP° stays in the foot, the swing point is at A and B, and the
   residual of eqs. 14–17 (load torque recomputed independently) is < 1e-3 of the peak
   load torque;
4. rigid limit: elastic references with stiffness x 10, x 100, x 1000 approach the rigid one;
5. derivatives: the NLP's structured jac_g, grad_f and hess_l against central finite
   differences of its own f and g (also with extra per-point variables, a C³ link
   motion, affine rows and a quadratic term: the elastic reference's structure);
6. grid convergence: halfstep13's elastic reference on N and 2N intervals (peak u°,
   closed-loop ZMP error within 10 %; the NLP's u° within 6 % of the exact motor pass).

The half-step references are solved once per run (fixtures, tests/conftest.py). The compiled per-point
derivatives are cached on disk (flexitraj.common.compiled): the first run of a configuration
compiles it (≈ 30–45 s each, see the report in tests 3–4), later runs start at once.
"""
from __future__ import annotations


import casadi as ca

import numpy as np
import pytest

import flexitraj as ft
from flexitraj.ocp.synthesis import synthesize  # (imported before flexitraj.reference.trajectory)
from flexitraj.ocp.nlp import MechanicalOCP, solve_nlp
from flexitraj.ocp.transcription import Collocation, graded_knots
from flexitraj.analysis.metrics import reference_metrics

from paths import PROBLEMS, ROOT
HALFSTEP = PROBLEMS / "halfstep13.toml"
SOFT = PROBLEMS / "halfstep13_soft.toml"
ARM2 = PROBLEMS / "arm2.toml"
DT = 1.0e-3                      # resampling step [s]
RESIDUAL_BOUND = 1.0e-3          # of the peak load torque


# ============================================================================ helpers
def no_row_bounds(colloc: Collocation):
    """Bounds of a node without constraint rows (ng = 0)."""
    K, nb = colloc.n_points, colloc.N * len(colloc.interior_fractions())
    return np.zeros((0, K)), np.zeros((0, K)), np.zeros((0, nb)), np.zeros((0, nb))


def rest_to_rest(node: ca.Function, q0: float, q1: float) -> MechanicalOCP:
    """A 1-DOF OCP from q0 to q1, at rest at both ends, without constraint rows."""
    zero = np.zeros(1)
    return MechanicalOCP(n=1, node=node, bounds=no_row_bounds,
                         fixed={("q", "start"): np.array([q0]), ("q", "end"): np.array([q1]),
                                ("v", "start"): zero, ("v", "end"): zero})


def cubic_guess(ocp: MechanicalOCP, colloc: Collocation, q1: float) -> np.ndarray:
    s = colloc.t / colloc.T
    return ocp.guess(colloc, (q1 * (3 * s ** 2 - 2 * s ** 3))[None],
                     (q1 * (6 * s - 6 * s ** 2) / colloc.T)[None],
                     (q1 * (6 - 12 * s) / colloc.T ** 2)[None])


def grid(ref) -> np.ndarray:
    """The 1 ms resampling grid of a reference, [0, T] inclusive."""
    return np.linspace(0.0, ref.duration, int(round(ref.duration / DT)) + 1)


def load_torque_pointwise(model, s) -> np.ndarray:
    """P = H ddq + h recomputed from the sampled q, dq, ddq, one point at a time (not the
    batched path the reference itself uses)."""
    return np.array([model.load_torque(s.q[i], s.dq[i], s.ddq[i]) for i in range(len(s.t))])


def dynamics_residuals(ref) -> dict:
    """Largest residual of every row block of eqs. 14–17 on the 1 ms resampling [N m].

    Rows LE/AE: ``P + C xi + Bxi dxi`` (dxi = dq on LE, dq - dtheta on AE);
    motor rows, divided by S to give N m: AR ``u - (I ddq + B dq + S P)``,
    AE ``u - (I ddtheta + B dtheta - S (C xi + Bxi dxi))``.
    A rigid reference is the rigid robot's (AE as AR, LE as LR): every motor row is an AR
    row, and xi° = 0, theta° = q°, LE joints at rest.
    Also returns ``peak`` = max |P| and the arrays used.
    """
    m = ref.model
    s = ref.sample(grid(ref))
    P = load_torque_pointwise(m, s)
    mot, is_ae = m.index_motor, m.motor_is_AE
    I, B, S = m.motor_I, m.motor_B, m.motor_S
    out = {"peak": float(np.abs(P).max()), "sample": s, "P": P, "model": m}
    if ref.kind == "rigid":
        out["AR (all motors)"] = np.abs((s.u - (I * s.ddq[:, mot] + B * s.dq[:, mot]
                                                + S * P[:, mot])) / S).max()
        out["rigid: |xi|, |theta - q|, |q_LE - rest|"] = max(
            np.abs(s.xi).max(), np.abs(s.theta - s.q[:, mot]).max(),
            np.abs(s.q[:, m.index_LE] - m.q_rest[m.index_LE]).max() if m.index_LE.size else 0.0)
        return out
    dxi = np.zeros_like(s.q)
    dxi[:, m.index_LE] = s.dq[:, m.index_LE]
    dxi[:, mot[is_ae]] = s.dq[:, mot[is_ae]] - s.dtheta[:, is_ae]
    spring = m.stiffness * s.xi + m.damping * dxi
    out["dxi"] = dxi
    out["row residual"] = P + spring
    for kind, idx in (("LE", m.index_LE), ("AE", m.index_AE)):
        if idx.size:
            out[kind] = np.abs(P[:, idx] + spring[:, idx]).max()
    ar = ~is_ae
    if ar.any():
        out["AR motor"] = np.abs((s.u[:, ar] - (I[ar] * s.ddq[:, mot[ar]] + B[ar] * s.dq[:, mot[ar]]
                                                + S[ar] * P[:, mot[ar]])) / S[ar]).max()
    if is_ae.any():
        out["AE motor"] = np.abs((s.u[:, is_ae] - (I[is_ae] * s.ddtheta[:, is_ae]
                                                   + B[is_ae] * s.dtheta[:, is_ae]
                                                   - S[is_ae] * spring[:, mot[is_ae]])) / S[is_ae]).max()
    return out


# ====================================================================== 1. block move
@pytest.fixture(scope="module")
def block_move():
    q, v, a = (ca.SX.sym(nm, 1) for nm in "qva")
    node = ca.Function("block_move", [q, v, a], [a ** 2, ca.SX(0, 1)])
    ocp = rest_to_rest(node, 0.0, 1.0)
    colloc = Collocation(scheme="hermite-simpson", intervals=8, duration=1.0)
    nlp = ocp.transcribe(colloc)
    res = solve_nlp(nlp, guess=np.zeros(nlp.layout.size), verbose=False, tol=1e-12)
    return ocp, colloc, nlp, res


def test_block_move_has_no_constraint_rows(block_move):
    ocp, colloc, nlp, res = block_move
    assert ocp.ng == 0
    # g holds only the linear rows: 4 Hermite–Simpson defects per interval
    assert nlp.g.shape[0] == 4 * colloc.N * ocp.n
    assert all(nm == "collocation" for nm in nlp.gnames)
    assert res.success, res.status


def test_crackle_quadratic_is_the_sum_of_snap_jumps():
    """``crackle_quadratic``: Σ (s_k+1 − s_k)² / h̄ over the interior knots, plus, with
    ``ends``, s_0² / (h_0 / 2) + s_N-1² / (h_N-1 / 2); the snap of each interval computed
    here from the quadratic acceleration directly."""
    colloc = Collocation(scheme="hermite-simpson", intervals=7, duration=0.75,
                         knots=graded_knots(7, 0.75, 3.0))
    a = np.random.default_rng(3).standard_normal(colloc.n_points)
    h = colloc.widths
    snap = np.array([np.polyfit([0.0, h[k] / 2, h[k]], a[2 * k:2 * k + 3], 2)[0] * 2
                     for k in range(colloc.N)])
    inner = np.sum(np.diff(snap) ** 2 / ((h[:-1] + h[1:]) / 2))
    ends = snap[0] ** 2 / (h[0] / 2) + snap[-1] ** 2 / (h[-1] / 2)
    assert a @ colloc.crackle_quadratic(ends=False) @ a == pytest.approx(inner, rel=1e-10)
    assert a @ colloc.crackle_quadratic() @ a == pytest.approx(inner + ends, rel=1e-10)


def test_graded_knots():
    np.testing.assert_allclose(graded_knots(8, 0.75, 1.0), np.linspace(0, 0.75, 9), atol=1e-15)
    k = graded_knots(40, 0.75, 6.0)
    h = np.diff(k)
    assert k[0] == 0.0 and k[-1] == pytest.approx(0.75, abs=1e-15)
    np.testing.assert_allclose(h, h[::-1], atol=1e-15)              # symmetric
    assert np.all(h > 0) and h.max() / h.min() == pytest.approx(6.0, rel=0.05)
    with pytest.raises(ValueError, match="knots"):
        Collocation(scheme="hermite-simpson", intervals=3, duration=1.0, knots=[0, 0.6, 0.5, 1])
    with pytest.raises(ValueError, match="end_refinement"):
        graded_knots(4, 1.0, 0.5)


def test_block_move_scaled_gives_the_same_solution(block_move):
    """Scaling the variables changes IPOPT's iterates, not the solution."""
    ocp, colloc, nlp, res = block_move
    scale = ocp.scale_from(colloc, np.ones((1, colloc.n_points)), 3 * np.ones((1, colloc.n_points)),
                           np.full((1, colloc.n_points), 40.0))
    assert scale["a"][0] == 40.0
    res_s = solve_nlp(ocp.transcribe(colloc, scale=scale), guess=np.zeros(nlp.layout.size),
                      verbose=False, tol=1e-12)
    assert res_s.success
    assert res_s.objective == pytest.approx(12.0, abs=1e-6)
    for k in "qva":
        np.testing.assert_allclose(res_s.values[k], res.values[k], atol=1e-7)


def test_block_move_is_exact_on_a_graded_grid():
    """The cubic optimum lies in the Hermite–Simpson space on any grid."""
    q, v, a = (ca.SX.sym(nm, 1) for nm in "qva")
    ocp = rest_to_rest(ca.Function("block_move", [q, v, a], [a ** 2, ca.SX(0, 1)]), 0.0, 1.0)
    colloc = Collocation(scheme="hermite-simpson", intervals=7, duration=1.0,
                         knots=graded_knots(7, 1.0, 5.0))
    assert not colloc.uniform
    res = solve_nlp(ocp.transcribe(colloc), guess=np.zeros(3 * colloc.n_points), verbose=False,
                    tol=1e-12)
    assert res.objective == pytest.approx(12.0, abs=1e-6)
    np.testing.assert_allclose(res.values["a"][0], 6 - 12 * colloc.t, atol=1e-6)
    # the interpolants between the (unequal) points are the exact cubic too
    t = np.linspace(0, 1, 101)
    qs, vs, as_, js = colloc.sample(res.values["q"], res.values["v"], res.values["a"], t)
    np.testing.assert_allclose(qs[:, 0], 3 * t ** 2 - 2 * t ** 3, atol=1e-8)
    np.testing.assert_allclose(vs[:, 0], 6 * t - 6 * t ** 2, atol=1e-8)
    np.testing.assert_allclose(js[:, 0], -12.0, atol=1e-5)


def test_block_move_hermite_simpson_is_exact(block_move):
    ocp, colloc, nlp, res = block_move
    t = colloc.t
    assert res.objective == pytest.approx(12.0, abs=1e-6)
    np.testing.assert_allclose(res.values["a"][0], 6 - 12 * t, atol=1e-6)
    # the cubic x = 3 t² - 2 t³ is in the Hermite–Simpson space: states exact as well
    np.testing.assert_allclose(res.values["q"][0], 3 * t ** 2 - 2 * t ** 3, atol=1e-8)
    np.testing.assert_allclose(res.values["v"][0], 6 * t - 6 * t ** 2, atol=1e-8)


# ================================================================ 2. grid convergence
GRIDS = (5, 10, 20, 40)


@pytest.fixture(scope="module")
def pendulum():
    """min ∫(a + sin q)², q: 0 -> 1 in 1 s, rest to rest: a smooth nonlinear problem."""
    q, v, a = (ca.SX.sym(nm, 1) for nm in "qva")
    node = ca.Function("pendulum", [q, v, a], [(a + ca.sin(q)) ** 2, ca.SX(0, 1)])
    ocp = rest_to_rest(node, 0.0, 1.0)

    def solve(scheme, N, refine=1.0):
        colloc = Collocation(scheme=scheme, intervals=N, duration=1.0,
                             knots=graded_knots(N, 1.0, refine))
        res = solve_nlp(ocp.transcribe(colloc), guess=cubic_guess(ocp, colloc, 1.0),
                        verbose=False, tol=1e-13)
        assert res.success, (scheme, N, res.status)
        return res.objective

    # reference: Hermite–Simpson on a fine grid (its error ≈ 4e-10, 300x below the
    # smallest error measured here); the continuous optimum is the same for both schemes
    J_ref = solve("hermite-simpson", 160)
    return solve, J_ref


@pytest.mark.parametrize("scheme, order, refine", [("hermite-simpson", 4, 1.0), ("trapezoidal", 2, 1.0),
                                                   ("hermite-simpson", 4, 4.0),
                                                   ("trapezoidal", 2, 4.0)])
def test_objective_converges_at_scheme_order(pendulum, scheme, order, refine):
    """Also on grids refined towards the ends (the same smooth map at every N)."""
    solve, J_ref = pendulum
    assert Collocation(scheme=scheme, intervals=1, duration=1.0).order == order
    err = np.array([abs(solve(scheme, N, refine) - J_ref) for N in GRIDS])
    pairwise = np.log2(err[:-1] / err[1:])
    slope = -np.polyfit(np.log(GRIDS), np.log(err), 1)[0]
    print(f"\n{scheme} (end refinement {refine}): errors {err}, pairwise orders {pairwise}, "
          f"fitted order {slope:.3f}")
    assert np.all(np.abs(pairwise - order) < 0.3), pairwise
    assert abs(slope - order) < 0.3, slope


# ===================================================================== 3. half step
# The problems and their references are solved once per run, shared with the simulation
# and control tests (tests/conftest.py).
@pytest.fixture(scope="module")
def problems(halfstep13_problem, soft_problem):
    """ft.load_problem(HALFSTEP), ft.load_problem(SOFT)."""
    return {"halfstep13": halfstep13_problem, "halfstep13_soft": soft_problem}


@pytest.fixture(scope="module")
def rigid13(halfstep13_rigid):
    """synthesize(problems["halfstep13"], reference="rigid")."""
    return halfstep13_rigid


@pytest.fixture(scope="module")
def elastic13(halfstep13_elastic):
    """synthesize(problems["halfstep13"], reference="elastic", warm_start=rigid13)."""
    return halfstep13_elastic


@pytest.fixture(scope="module")
def rigid_soft(soft_rigid):
    """synthesize(problems["halfstep13_soft"], reference="rigid")."""
    return soft_rigid


@pytest.fixture(scope="module")
def elastic_soft(soft_elastic):
    """synthesize(problems["halfstep13_soft"], reference="elastic", warm_start=rigid_soft)."""
    return soft_elastic


CASES = [("rigid13", "halfstep13"), ("elastic13", "halfstep13"),
         ("elastic_soft", "halfstep13_soft")]


@pytest.fixture(scope="module")
def residuals(request):
    cache = {}

    def get(name):
        if name not in cache:
            cache[name] = dynamics_residuals(request.getfixturevalue(name))
        return cache[name]
    return get


@pytest.mark.slow
@pytest.mark.parametrize("name, problem", CASES)
def test_halfstep_solves(request, problems, name, problem):
    ref = request.getfixturevalue(name)
    print(f"\n{name}: {ref.status} after {ref.stats['iterations']} iterations, objective "
          f"{ref.stats['objective']:.6g}, max violation {ref.stats['max_violation']:.1e}")
    assert ref.success and ref.status == "Solve_Succeeded", ref.status
    assert ref.kind == ("rigid" if name.startswith("rigid") else "elastic")
    assert ref.stats["max_violation"] < 1e-6, (ref.stats["worst_constraint"],
                                               ref.stats["max_violation"])
    assert ref.joint_names == problems[problem].robot.joint_names


@pytest.mark.slow
@pytest.mark.parametrize("name, problem", CASES)
def test_halfstep_zmp_in_foot_at_1ms(request, problems, residuals, name, problem):
    ref = request.getfixturevalue(name)
    s = residuals(name)["sample"]
    foot = problems[problem].robot.foot
    inside = foot.contains(s.zmp)
    assert inside.all(), f"ZMP° leaves the foot at t = {s.t[~inside][:5]}: {s.zmp[~inside][:5]}"
    # the sampled ZMP is the one of the platform wrench of the sampled motion; and it agrees
    # with the ZMP computed from the motion of the link masses (an independent path)
    k = np.arange(0, len(s.t), 25)
    zm = np.array([ref.model.zmp_from_masses(s.q[i], s.dq[i], s.ddq[i]) for i in k])
    np.testing.assert_allclose(s.zmp[k], zm, atol=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("name, problem", CASES)
def test_halfstep_swing_point_at_A_and_B(request, problems, name, problem):
    ref = request.getfixturevalue(name)
    task = problems[problem].task
    s = ref.sample(np.array([0.0, ref.duration]))
    a = ref.model.point(s.q[0], task.swing_point)
    b = ref.model.point(s.q[1], task.swing_point)
    assert np.linalg.norm(a - np.asarray(task.start)) < 1e-3, a
    assert np.linalg.norm(b - np.asarray(task.end)) < 1e-3, b


@pytest.mark.slow
@pytest.mark.parametrize("name, problem", CASES)
def test_halfstep_swing_sole_lifts_off(request, problems, name, problem):
    """Every corner of the swing sole (a foot-sized rectangle under the swing point, from
    the model's frame in numpy, not the NLP's rows) stays above the lift-off profile
    ``swing_lift * clearance * sin⁶(π t / T)`` at 1 ms, up to 0.05 mm between the
    constrained points; it leaves the floor at once and never moves along it."""
    ref = request.getfixturevalue(name)
    prob = problems[problem]
    task, m = prob.task, ref.model
    assert task.swing_lift == 1.0
    t = grid(ref)
    q = ref.sample(t).q
    frame = prob.robot.point(task.swing_point).joint
    R0 = m.frame(np.zeros(m.n), frame)[:3, :3]
    sx, sy = prob.robot.foot.size / 2
    c = np.array([[a, b, 0.0] for a in (-sx, sx) for b in (-sy, sy)])
    low = np.array([(m.point(qk, task.swing_point)
                     + c @ (m.frame(qk, frame)[:3, :3] @ R0.T).T)[:, 2].min() for qk in q])
    # the profile the task states ([task] swing_lift, clearance), written out here
    prof = task.swing_lift * task.clearance * np.sin(np.pi * t / task.duration) ** 6
    assert np.all(low >= prof - 5e-5), (t[np.argmin(low - prof)], np.min(low - prof))
    assert np.all(low[(t > 0.15) & (t < ref.duration - 0.15)] > 1e-3)   # off the floor
    assert np.max(prof) == pytest.approx(task.clearance, rel=1e-4)


LANE_INTERVALS = 16              # a coarse grid: ~5 s a solve once compiled


@pytest.fixture(scope="module")
def lane_refs(problems):
    """halfstep13 on 16 intervals with its lane (the default [task] lane_half_width,
    rigid and elastic) and with a lane too wide to bind (1 m: the same NLP rows)."""
    wide = ft.load_problem(HALFSTEP, overrides=["task.lane_half_width=1.0"])
    rigid = synthesize(problems["halfstep13"], reference="rigid", intervals=LANE_INTERVALS)
    return {"rigid": (problems["halfstep13"], rigid),
            "elastic": (problems["halfstep13"],
                        synthesize(problems["halfstep13"], reference="elastic",
                                   intervals=LANE_INTERVALS, warm_start=rigid)),
            "rigid, 1 m lane": (wide, synthesize(wide, reference="rigid",
                                                 intervals=LANE_INTERVALS))}


def _lateral_at_1ms(problem, ref) -> np.ndarray:
    """Horizontal distance [m] of the swing point from the line A -> B at 1 ms, from the
    model's kinematics in numpy (not the NLP's rows)."""
    task = problem.task
    pts = np.array([ref.model.point(q, task.swing_point) for q in ref.sample(grid(ref)).q])
    d = (task.end - task.start)[:2] / np.linalg.norm((task.end - task.start)[:2])
    return np.abs((pts[:, :2] - task.start[:2]) @ np.array([-d[1], d[0]]))


@pytest.mark.slow
def test_halfstep_swing_foot_stays_in_its_lane(lane_refs):
    """The swing point stays within [task] lane_half_width (0.03 m) of the line A -> B
    on the 1 ms resampling, not only at the constrained points (up to 0.05 mm between
    them; measured 0.02 mm at 16 intervals), rigid and elastic; the reference metric
    says the same. With a 1 m lane the optimum swings the foot far outwards (measured
    0.177 m at 16 intervals, 0.178 m at 50): the bound is what keeps it in."""
    for label, (problem, ref) in lane_refs.items():
        assert ref.success, (label, ref.status)
        lat = _lateral_at_1ms(problem, ref)
        m = reference_metrics(ref, problem)
        print(f"\n{label}: max distance from the line A-B {1e3 * lat.max():.3f} mm, "
              f"max height {1e3 * m['swing_clearance_max_m']:.2f} mm, "
              f"{m['swing_air_time_s']:.3f} s above 1 mm, {ref.stats['iterations']} "
              f"iterations, objective {ref.stats['objective']:.5g}")
        assert m["swing_lateral_max_m"] == pytest.approx(lat.max(), abs=1e-9)
        assert m["swing_clearance_max_m"] >= problem.task.clearance - 1e-6
        hw = problem.task.lane_half_width
        if hw < 1.0:
            assert hw == 0.03
            assert lat.max() <= hw + 5e-5, (label, lat.max(), grid(ref)[np.argmax(lat)])
        else:
            assert lat.max() > 3 * 0.03, lat.max()
            assert ref.stats["objective"] < lane_refs["rigid"][1].stats["objective"]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["rigid13", "elastic13", "elastic_soft"])
def test_halfstep_dynamics_residual_actuated_rows(residuals, name):
    """Eqs. 14–17 on every AE row and every motor row (LE rows: next tests)."""
    r = residuals(name)
    rows = {k: v for k, v in r.items() if k in ("AE", "AR motor", "AE motor", "AR (all motors)")}
    print(f"\n{name}: peak |P| {r['peak']:.2f} N m, residuals [N m] "
          + ", ".join(f"{k} {v:.2e}" for k, v in rows.items()))
    assert rows
    for k, v in rows.items():
        assert v < RESIDUAL_BOUND * r["peak"], (k, v, r["peak"])
    if "rigid: |xi|, |theta - q|, |q_LE - rest|" in r:
        assert r["rigid: |xi|, |theta - q|, |q_LE - rest|"] == 0.0


def _fd_samples(ref, s, delta=1e-5):
    """The 1 ms points that are not knots (where the jerk of the Hermite–Simpson
    interpolant jumps), and the reference sampled at ``t ± delta`` there."""
    knots = ref.colloc.knot_times
    off = np.abs(s.t[:, None] - knots[None, :]).min(axis=1) > 1e-6 * ref.colloc.h
    t = s.t[off]
    return off, ref.sample(t + delta), ref.sample(t - delta), 2 * delta


@pytest.mark.slow
@pytest.mark.parametrize("name", ["elastic13", "elastic_soft"])
def test_halfstep_deflection_rate_is_derivative(request, residuals, name):
    """The AE residual above uses the sampled dxi = dq - dtheta; it is the time derivative
    of the sampled xi (central differences, 10 µs step, off the knots), so the residual is
    not small by construction only. Measured as the torque Bxi |dxi - dxi_fd|."""
    ref = request.getfixturevalue(name)
    r = residuals(name)
    m, s = r["model"], r["sample"]
    off, sp, sm, d = _fd_samples(ref, s)
    ae = m.index_AE
    err = np.abs(m.damping[ae] * (r["dxi"][off][:, ae] - (sp.xi[:, ae] - sm.xi[:, ae]) / d)).max()
    print(f"\n{name}: |Bxi (dxi - dxi_fd)| {err:.2e} N m, peak |P| {r['peak']:.1f} N m")
    assert err < RESIDUAL_BOUND * r["peak"]


@pytest.mark.slow
def test_soft_voltage_is_continuous_at_the_knots(elastic_soft):
    """halfstep13_soft's elastic reference (LE sole x, y): u° just after and just before
    every interior knot (±0.1 µs) within 1e-4 of the peak |u°|. The LE coordinates keep
    Hermite–Simpson's motion, whose jerk jumps at the knots; the motor side reads the
    jerk their dynamics imply instead (flexitraj.model.spring_inverse.load_rate_function). Measured on
    the file's grid (N = 40): jumps of 1.7e-6 V (peak 0.414 V); at N = 50, 0.010 V when
    the LE jerk was the interpolant's (docs/optimal-control.md, "Convergence")."""
    knots = elastic_soft.colloc.knot_times[1:-1]
    after = elastic_soft.sample(knots + 1e-7).u
    before = elastic_soft.sample(knots - 1e-7).u
    peak = np.abs(elastic_soft.sample(grid(elastic_soft)).u).max()
    jump = np.abs(after - before).max()
    print(f"\nhalfstep13_soft elastic: largest u° jump at a knot {jump:.2e} V, peak {peak:.3f} V")
    assert jump < 1e-4 * peak, (jump, peak)


def _interpolant_load_rate(model) -> ca.Function:
    """``dP/dt`` along the link motion with the jerk as given on every row (the LE rows
    too), by forward-mode AD of the load torque: what the motor side read before it took
    the LE jerk from the LE dynamics."""
    n = model.n
    q, v, a, j = (ca.SX.sym(nm, n) for nm in ("q", "v", "a", "j"))
    P = model.casadi["load_torque"](q, v, a)
    return ca.Function("dP", [q, v, a, j],
                       [ca.jtimes(P, q, v) + ca.jtimes(P, v, a) + ca.jtimes(P, a, j)])


@pytest.mark.slow
@pytest.mark.parametrize("name", ["rigid13", "elastic13", "elastic_soft"])
def test_halfstep_sampled_rates_are_derivatives(request, residuals, name):
    """dq, dtheta, ddtheta of the sample are the time derivatives of its q, theta, dtheta
    (central differences, 10 µs step, off the knots): |dq - d/dt q| < 1e-3 of peak |dq|,
    and the motor rows recomputed with the differentiated rates, (I/S)|Δddtheta| +
    (B/S)|Δdtheta|, < 1e-3 of the peak load torque.

    With LE joints (elastic_soft) the motor side reads the LE jerk that the LE dynamics
    imply (flexitraj.model.spring_inverse.load_rate_function), not the derivative of the
    Hermite–Simpson LE motion that the central differences follow: there ``ddtheta`` on
    the AE motors is the differentiated ``dtheta`` plus exactly ``(dP_implied -
    dP_interpolant) / Bxi`` (``ddxi = -(dP + C dxi) / Bxi``). The correction is computed
    with ``load_rate_function`` itself, so on elastic_soft this checks the rest of the
    sampling (the interpolant path); tests/ocp/test_motorside.py checks the implied jerk
    against an independent integration."""
    ref = request.getfixturevalue(name)
    r = residuals(name)
    m, s = r["model"], r["sample"]
    off, sp, sm, d = _fd_samples(ref, s)
    dq_err = np.abs(s.dq[off] - (sp.q - sm.q) / d).max()
    dth = np.abs(s.dtheta[off] - (sp.theta - sm.theta) / d)
    ddth_fd = (sp.dtheta - sm.dtheta) / d
    correction = np.zeros_like(ddth_fd)
    if m.index_LE.size and ref.kind == "elastic":
        from flexitraj.model.spring_inverse import load_rate_function
        q, dq, ddq, jerk = ref.link_motion(s.t[off])
        implied = np.array(load_rate_function(m).map(q.shape[0])(q.T, dq.T, ddq.T, jerk.T)).T
        interp = np.array(_interpolant_load_rate(m).map(q.shape[0])(q.T, dq.T, ddq.T, jerk.T)).T
        ae = m.index_AE
        cols = [list(m.index_motor).index(i) for i in ae]
        correction[:, cols] = (implied - interp)[:, ae] / m.damping[ae]
        print(f"\n{name}: the LE jerk the LE dynamics imply moves ddtheta by up to "
              f"{np.abs(correction).max():.2e} rad/s² from the interpolant's")
    ddth = np.abs(s.ddtheta[off] - ddth_fd - correction)
    motor = (m.motor_I / m.motor_S * ddth + m.motor_B / m.motor_S * dth).max()
    peak_dq = np.abs(s.dq).max()
    print(f"\n{name}: |dq - d/dt q| {dq_err:.2e} rad/s ({dq_err / peak_dq:.1e} of peak |dq|), "
          f"|ddtheta - d/dt dtheta| {ddth.max():.2e} rad/s², motor-row equivalent "
          f"{motor:.2e} N m ({motor / r['peak']:.1e} of peak |P|)")
    assert dq_err < RESIDUAL_BOUND * peak_dq
    assert motor < RESIDUAL_BOUND * r["peak"]


@pytest.mark.slow
def test_soft_le_rows_hold_at_collocation_points(elastic_soft):
    """The LE rows (0 = P + C xi + Bxi dxi) are constraints of the NLP at its points:
    they hold on the solution's own values (ref.q, ref.v, ref.a)."""
    ref, m = elastic_soft, elastic_soft.model
    le = m.index_LE
    assert le.size == 2
    P = np.array([m.load_torque(ref.q[:, k], ref.v[:, k], ref.a[:, k])
                  for k in range(ref.q.shape[1])])
    r = P[:, le] + m.stiffness[le] * (ref.q[le].T - m.q_rest[le]) + m.damping[le] * ref.v[le].T
    assert np.abs(r).max() < 1e-6 * np.abs(P).max(), np.abs(r).max()


@pytest.mark.slow
@pytest.mark.parametrize("name", ["rigid13", "elastic_soft"])
def test_halfstep_sample_passes_through_collocation_values(request, name):
    """The resampled reference reproduces the NLP solution at its own points."""
    ref = request.getfixturevalue(name)
    s = ref.sample(ref.t)
    err = {k: np.abs(getattr(s, k).T - getattr(ref, x)).max()
           for k, x in (("q", "q"), ("dq", "v"), ("ddq", "a"))}
    print(f"\n{name}: sample vs collocation values " + ", ".join(f"{k} {v:.1e}" for k, v in err.items()))
    assert max(err.values()) < 1e-9, err


@pytest.mark.slow
def test_soft_le_rows_hold_at_1ms(residuals):
    """Between the points too: the soft problem's grid is refined towards the ends, where
    the motion starts and stops fast (25 uniform intervals: 1.8e-2 of the peak load)."""
    r = residuals("elastic_soft")
    print(f"\nelastic_soft: LE residual {r['LE']:.3e} N m = {r['LE'] / r['peak']:.2e} of "
          f"peak |P| {r['peak']:.1f} N m")
    assert r["LE"] < RESIDUAL_BOUND * r["peak"]


@pytest.mark.slow
def test_soft_elastic_reference_is_tracked_in_closed_loop(problems, rigid_soft, elastic_soft):
    """The point of the elastic reference: the true elastic robot (elastic sole, AE
    motors), started in equilibrium under the seed's 1 ms PD loop, follows it. Measured
    max |ZMP - ZMP°| 0.07 mm (rigid reference: 95 mm). With the sole's zero-jerk end rows
    dropped it was 2.6 mm: the reference then starts the sole with a jump the plant
    cannot follow."""
    from flexitraj.analysis.metrics import tracking_metrics
    from flexitraj.simulation.simulator import simulate
    problem = problems["halfstep13_soft"]
    err = {}
    for name, ref in (("rigid", rigid_soft), ("elastic", elastic_soft)):
        sim = simulate(problem, ref)
        assert sim.success, sim.message
        err[name] = tracking_metrics(ref, sim, foot=problem.robot.foot)["zmp_error_max"]
    print(f"\nhalfstep13_soft closed loop: max |ZMP - ZMP°| rigid {1e3 * err['rigid']:.2f} mm, "
          f"elastic {1e3 * err['elastic']:.3f} mm")
    assert err["elastic"] < 1e-3 and err["elastic"] < err["rigid"] / 100, err


# ===================================================================== 4. rigid limit
SCALES = (1, 10, 100, 1000)


@pytest.fixture(scope="module")
def rigid_limit(problems, rigid_soft, elastic_soft):
    """Elastic references of halfstep13_soft with every stiffness (LE and AE) times k
    (dampings unchanged), compared with the rigid reference on the 1 ms grid.

    Three more elastic solves of halfstep13_soft with its motor side (16-21 iterations
    each, about a minute in all; before the motor side carried the deflection's second
    derivative the x 100 solve stopped at 300 iterations, the x 1000 one at IPOPT's
    acceptable level, and the study ran only on request); the model's own rigid limit is tested too
    (tests/model/test_single_joint.py::test_rigid_limit)."""
    base = problems["halfstep13_soft"]
    t = grid(rigid_soft)
    q_rigid = rigid_soft.sample(t).q
    out = []
    for k in SCALES:
        if k == 1:
            ref, status = elastic_soft, elastic_soft.status
        else:
            ovr = [f"joints.{j.name}.stiffness={j.stiffness * k!r}"
                   for j in base.robot.joints if j.type in ("LE", "AE")]
            problem = ft.load_problem(SOFT, overrides=ovr)
            try:
                ref = synthesize(problem, reference="elastic", warm_start=rigid_soft,
                                 max_iter=300)
                status = ref.status
            except ft.SolverError as exc:           # keep the partial result, report it
                ref, status = exc.result, exc.status
        assert ref.joint_names == rigid_soft.joint_names
        q = ref.link_motion(t)[0]
        out.append({"k": k, "success": bool(ref.success), "status": status,
                    "dq": float(np.abs(q - q_rigid).max()),
                    "le": float(np.abs(q[:, ref.model.index_LE]).max()),
                    "objective": ref.stats.get("objective"),
                    "iterations": ref.stats.get("iterations")})
    print("\nrigid limit (stiffness x k): " + "; ".join(
        f"k={r['k']}: {r['status']}, max|q-q_rigid| {r['dq']:.3e} rad, max|q_LE| {r['le']:.2e}"
        for r in out))
    return out


@pytest.mark.slow
def test_rigid_limit_converges(rigid_limit):
    """Every elastic NLP of the study (k = 1 and the stiffened ones) converges to IPOPT's
    optimal level (not "acceptable") within 50 iterations (the aim: 150), warm-started
    from the rigid reference. (Measured: 16 / 17 /
    21 iterations at k = 10 / 100 / 1000; before the motor side carried the deflection's
    second derivative and dropped the unresolved rest rows, 31 / 300 (the limit) / 62
    at the acceptable level.)"""
    assert all(r["status"] == "Solve_Succeeded" for r in rigid_limit), \
        [(r["k"], r["status"]) for r in rigid_limit]
    assert all(r["iterations"] <= 50 for r in rigid_limit), \
        [(r["k"], r["iterations"]) for r in rigid_limit]


@pytest.mark.slow
def test_rigid_limit_deflection_vanishes(rigid_limit):
    """The LE deflection falls like 1/k (the spring carries the same load)."""
    le = np.array([r["le"] for r in rigid_limit])
    ratio = le[:-1] / le[1:]
    assert np.all((ratio > 5) & (ratio < 20)), ratio


@pytest.mark.slow
def test_rigid_limit_approaches_rigid_reference(rigid_soft, rigid_limit):
    """max|q° - q°_rigid| and the objective gap to the rigid optimum fall monotonically as
    the stiffness grows. (Measured on the half step in its lane, N = 40 graded: 9.1e-3,
    4.5e-3, 2.3e-3, 6.0e-4 rad for k = 1, 10, 100, 1000, objective gap 0.364, 0.146,
    0.067, 0.017, every solve converged. Up to k = 100
    the sole's zero-jerk end rows hold, and with them the continuous motion's sole layer
    at the ends, of duration ~1/omega; at k = 1000 the end interval no longer resolves
    omega and the rows are dropped, see MechanicalOCP.driven_frequency.)"""
    dq = np.array([r["dq"] for r in rigid_limit])
    gap = np.array([r["objective"] for r in rigid_limit]) - rigid_soft.stats["objective"]
    print(f"\nmax|q - q_rigid| {dq}, objective - rigid objective {gap}")
    assert np.all(np.diff(dq) < 0), dq
    assert dq[-1] < dq[0] / 4, dq
    assert np.all(np.diff(np.abs(gap)) < 0), gap
    assert abs(gap[-1]) < 0.05 * rigid_soft.stats["objective"], gap


# ====================================================================== 5. derivatives
@pytest.fixture(scope="module")
def arm_nlps():
    """A made-up node over the arm2 robot's model functions (load torque P, platform
    wrench, tip point): nonlinear cost and rows; Hermite–Simpson (static ends) and
    trapezoidal, with a jerk regularisation (a quadratic term of f)."""
    model = ft.build_model(ft.load_problem(ARM2).robot)
    n = model.n
    q, v, a = (ca.SX.sym(nm, n) for nm in "qva")
    P, w = model.casadi["load_and_wrench"](q, v, a)
    tip = model.casadi["points"](q)[:, 0]
    L = 1e-2 * ca.sumsqr(P) + 1e-3 * w[2] ** 2 + ca.sin(q[0]) * v[1] ** 2 + ca.dot(tip, tip) * a[0]
    G = ca.vertcat(P, w, tip, w[3] / w[2], q[0] * q[1] * v[0])
    node = ca.Function("arm_node", [q, v, a], [L, G])
    ng = G.shape[0]

    def bounds(colloc):
        K, nb = colloc.n_points, colloc.N * len(colloc.interior_fractions())
        return (-np.ones((ng, K)), np.ones((ng, K)),
                -np.full((ng, nb), np.inf), np.full((ng, nb), np.inf))

    nlps = {}
    for scheme in ("hermite-simpson", "trapezoidal"):
        plain = MechanicalOCP(n=n, node=node, bounds=bounds, static_ends=True, jerk_weight=0.3,
                              fixed={("q", "start"): np.zeros(n), ("v", "start"): np.zeros(n)})
        nlps[scheme] = plain.transcribe(Collocation(scheme=scheme, intervals=3, duration=0.6))
        # a graded grid, the second coordinate driven by its rows
        ocp = MechanicalOCP(n=n, node=node, bounds=bounds, static_ends=True, jerk_weight=0.3,
                            fixed={("q", "start"): np.zeros(n), ("v", "start"): np.zeros(n),
                                   ("a", "start"): np.zeros(n)}, driven=(1,),
                            driven_frequency=(1.0e3,))      # unresolved: omega h = 200
        knots = graded_knots(3, 0.6, 4.0)
        nlps[scheme + " graded"] = ocp.transcribe(Collocation(scheme=scheme, intervals=3,
                                                              duration=0.6, knots=knots))
        # every variable scaled (the functions are over z / s)
        nlps[scheme + " scaled"] = plain.transcribe(
            Collocation(scheme=scheme, intervals=3, duration=0.6),
            scale={"q": np.array([0.3, 2.0]), "v": 5.0, "a": np.array([40.0, 0.02])})
    # a node of (q, v, a, jerk, e) with two extra variables per point, a C³ link motion,
    # affine linear rows with bounds and a quadratic objective term (the elastic
    # reference's structure), on a graded scaled grid
    j, e = ca.SX.sym("j", n), ca.SX.sym("e", 2)
    node5 = ca.Function("arm_node5", [q, v, a, j, e],
                        [L + e[0] * j[0] ** 2 + ca.cos(e[1]) * j[1],
                         ca.vertcat(G, e - P[0:2] * q[1], j[0] * v[1])])
    ng5 = ng + 3

    def bounds5(colloc):
        K, nb = colloc.n_points, colloc.N * len(colloc.interior_fractions())
        return (-np.ones((ng5, K)), np.ones((ng5, K)),
                -np.full((ng5, nb), np.inf), np.full((ng5, nb), np.inf))

    def linear(colloc, Z):
        E = Z["e"]
        return [(E[0, 1:] - 0.5 * E[0, :-1] + 0.1, -1.0, 1.0, "extra step"),
                (Z["a"][0, :] - 2 * E[1, :], 0.0, 0.0, "extra tie")]

    def quadratic(colloc, Z):
        return ca.sumsqr(Z["e"][0, :] - Z["v"][1, :]) + 0.5 * ca.sumsqr(Z["e"][1, :])

    for scheme in ("hermite-simpson", "trapezoidal"):
        ocp5 = MechanicalOCP(n=n, node=node5, bounds=bounds5, static_ends=True,
                             jerk_weight=0.3, jerk_continuous=True, extra=2, linear=linear,
                             quadratic=quadratic,
                             fixed={("q", "start"): np.zeros(n), ("v", "start"): np.zeros(n)})
        nlps[scheme + " extra"] = ocp5.transcribe(
            Collocation(scheme=scheme, intervals=3, duration=0.6, knots=graded_knots(3, 0.6, 3.0)),
            scale={"q": 0.5, "e": np.array([3.0, 0.1])})
    return nlps


NLP_CASES = ["hermite-simpson", "trapezoidal", "hermite-simpson graded", "trapezoidal graded",
             "hermite-simpson scaled", "trapezoidal scaled", "hermite-simpson extra",
             "trapezoidal extra"]


def test_scaled_nlp_is_the_same_problem(arm_nlps):
    """f and g of the scaled NLP at z / s equal those of the unscaled one at z."""
    for scheme in ("hermite-simpson", "trapezoidal"):
        plain, scaled = arm_nlps[scheme], arm_nlps[scheme + " scaled"]
        z = _point(plain, 7)
        f0, g0 = plain.functions()
        f1, g1 = scaled.functions()
        x = scaled.scaled(z)
        assert not np.allclose(x, z)
        np.testing.assert_allclose(float(f1(x)), float(f0(z)), rtol=1e-12)
        np.testing.assert_allclose(np.array(g1(x)).ravel(), np.array(g0(z)).ravel(),
                                   rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(scaled.physical(x), z, rtol=1e-15)
        np.testing.assert_array_equal(scaled.lbz, plain.lbz)       # bounds stay physical


def test_driven_coordinates_keep_free_end_accelerations(arm_nlps):
    """``driven`` coordinates get their q, v fixed but not a, and no zero-jerk row where
    the end interval does not resolve their mode."""
    nlp = arm_nlps["hermite-simpson graded"]
    n = nlp.layout.unpack(np.zeros(nlp.layout.size))["q"].shape[0]
    lo = nlp.layout.unpack(nlp.lbz)
    hi = nlp.layout.unpack(nlp.ubz)
    assert lo["a"][0, 0] == hi["a"][0, 0] == 0.0                 # coordinate 0: fixed
    assert lo["a"][1, 0] == -np.inf and hi["a"][1, 0] == np.inf   # coordinate 1: driven
    assert lo["v"][1, 0] == hi["v"][1, 0] == 0.0
    plain = arm_nlps["hermite-simpson"]
    jerk = [nm for nm in nlp.gnames if "zero jerk" in nm]
    assert len(jerk) == 2 * (n - 1)
    assert len([nm for nm in plain.gnames if "zero jerk" in nm]) == 2 * n
    q, v, a = (ca.SX.sym(nm, 3) for nm in "qva")
    node = ca.Function("zero", [q, v, a], [ca.SX(0), ca.SX(0, 1)])
    ocp = MechanicalOCP(n=3, node=node, driven=(0, 2), driven_frequency=(10.0, 100.0))
    assert ocp.unresolved_driven(0.01) == []              # omega h = 0.1, 1.0 <= pi/2
    assert ocp.unresolved_driven(0.02) == [2]             # 2.0 > pi/2
    with pytest.raises(ValueError, match="out of range"):
        MechanicalOCP(n=3, node=ocp.node, driven=(3,))
    with pytest.raises(ValueError, match="one value per driven"):
        MechanicalOCP(n=3, node=ocp.node, driven=(0, 1), driven_frequency=(1.0,))


def _fd(fun, z, h=1e-5):
    """Central differences of a vector function: (m, nz)."""
    cols = []
    for i in range(z.size):
        e = np.zeros(z.size)
        e[i] = h * max(1.0, abs(z[i]))
        cols.append((fun(z + e) - fun(z - e)) / (2 * e[i]))
    return np.column_stack(cols)


def _point(nlp, seed):
    rng = np.random.default_rng(seed)
    z = rng.normal(scale=0.5, size=nlp.layout.size)
    return z


@pytest.mark.parametrize("scheme", NLP_CASES)
def test_jac_g_matches_finite_differences(arm_nlps, scheme):
    nlp = arm_nlps[scheme]
    z = _point(nlp, 1)
    g = nlp.functions()[1]
    gval, J = nlp.jac_g(z, [])
    np.testing.assert_allclose(np.array(gval).ravel(), np.array(g(z)).ravel(), rtol=0, atol=1e-12)
    J = np.array(ca.densify(J))
    J_fd = _fd(lambda x: np.array(g(x)).ravel(), z)
    err = np.abs(J - J_fd).max()
    assert err < 1e-6 * np.abs(J).max(), err
    # and the declared sparsity holds every nonzero of the finite differences
    assert np.all(np.abs(J_fd[J == 0]) < 1e-6 * np.abs(J).max())


@pytest.mark.parametrize("scheme", NLP_CASES)
def test_grad_f_matches_finite_differences(arm_nlps, scheme):
    nlp = arm_nlps[scheme]
    z = _point(nlp, 2)
    f = nlp.functions()[0]
    fval, grad = nlp.grad_f(z, [])
    assert float(fval) == pytest.approx(float(f(z)), rel=1e-12, abs=1e-12)
    grad = np.array(ca.densify(grad)).ravel()
    grad_fd = _fd(lambda x: np.array(f(x)).ravel(), z)[0]
    err = np.abs(grad - grad_fd).max()
    assert err < 1e-6 * np.abs(grad).max(), err


@pytest.mark.parametrize("scheme", NLP_CASES)
def test_hess_l_matches_finite_differences(arm_nlps, scheme):
    nlp = arm_nlps[scheme]
    z = _point(nlp, 3)
    rng = np.random.default_rng(4)
    lam_f = 0.7
    lam_g = rng.normal(size=nlp.g.shape[0])

    def grad_lagrangian(x):
        gf = np.array(ca.densify(nlp.grad_f(x, [])[1])).ravel()
        J = np.array(ca.densify(nlp.jac_g(x, [])[1]))
        return lam_f * gf + J.T @ lam_g

    H = np.array(ca.densify(nlp.hess_l(z, [], lam_f, lam_g)))
    assert np.all(np.tril(H, -1) == 0)                   # upper triangle only (IPOPT)
    H = H + np.triu(H, 1).T
    H_fd = _fd(grad_lagrangian, z)
    err = np.abs(H - H_fd).max()
    assert err < 1e-6 * np.abs(H).max(), err


# ===================================================================== 6. grid convergence
@pytest.fixture(scope="module")
def halfstep13_grids(problems, rigid13, elastic13):
    """The elastic reference of halfstep13 on its default grid N (50) and on 2N,
    simulated on the true elastic plant: peak |u°| (1 ms resampling), closed-loop max
    ZMP error, and the gap between the NLP's own u° and the exact motor pass."""
    from flexitraj.analysis.metrics import tracking_metrics
    problem = problems["halfstep13"]
    N = elastic13.intervals
    rigid_2N = synthesize(problem, reference="rigid", intervals=2 * N)
    elastic_2N = synthesize(problem, reference="elastic", intervals=2 * N, warm_start=rigid_2N)
    out = {}
    for n_, ref in ((N, elastic13), (2 * N, elastic_2N)):
        run = ft.simulate(problem, ref)
        u = ref.sample(grid(ref)).u
        out[n_] = {"ref": ref, "u_peak": float(np.abs(u).max()),
                   "du_max": float(np.abs(np.diff(u, axis=0)).max()),
                   "metrics": tracking_metrics(ref, run)}
    print("\nhalfstep13 elastic: " + "; ".join(
        f"N = {n_}: peak u° {r['u_peak']:.4f} V, max |Δu°| per ms {r['du_max']:.4f} V, "
        f"max ZMP error "
        f"{1e3 * r['metrics']['zmp_error_max']:.4f} mm, NLP - exact u° "
        f"{r['ref'].stats['motor_side_gap']:.2e} V" for n_, r in out.items()))
    return out


@pytest.mark.slow
def test_elastic_reference_holds_when_the_grid_is_refined(halfstep13_grids):
    """Peak u° and the elastic reference's closed-loop max ZMP error at N and 2N within
    10 % (before the C³ link motion and the motor side in the NLP both grew with N:
    2.29 -> 4.03 -> 4.67 V and 2.64 -> 4.61 -> 11.4 mm at N = 25, 50, 100)."""
    (N, a), (N2, b) = sorted(halfstep13_grids.items())
    assert b["metrics"]["success"] and a["metrics"]["success"]
    assert abs(b["u_peak"] - a["u_peak"]) <= 0.10 * b["u_peak"], (a["u_peak"], b["u_peak"])
    za, zb = a["metrics"]["zmp_error_max"], b["metrics"]["zmp_error_max"]
    assert abs(zb - za) <= 0.10 * zb, (za, zb)


@pytest.mark.slow
def test_voltage_rate_holds_when_the_grid_is_refined(halfstep13_grids):
    """The largest |Δu°| per ms of the elastic reference (1 ms resampling) at N and 2N
    within 10 % (measured 0.0177 and 0.0174 V at N = 50 and 100). It is a quasi-step of
    u°, ``I (H Δsnap) / C`` over the spring's time constant, where the snap of the link
    motion jumps: it grew with N (0.036 -> 0.051 V) while the crackle term penalized the
    snap's jump from rest at both ends, which forced a snap layer one or two intervals
    wide on every grid (docs/optimal-control.md, "Convergence")."""
    (N, a), (N2, b) = sorted(halfstep13_grids.items())
    assert abs(b["du_max"] - a["du_max"]) <= 0.10 * b["du_max"], (a["du_max"], b["du_max"])
    assert b["du_max"] < 0.1 * b["u_peak"]


@pytest.mark.slow
def test_nlp_motor_side_is_close_to_the_exact_pass(halfstep13_grids):
    """u° of the NLP (deflections by exact steps, load rate from the spline of the load)
    against the exact inverse dynamics through the springs over the same q°, at the
    points: within 6 % of the peak voltage on N and 2N. (Measured: 0.014 and 0.0058 V at
    N = 50 and 100, peak 0.54 V; before the rest row's change 0.014 and 0.0087 V; 0.027 and 0.029 V while the crackle term also penalized
    the snap's jump from rest, which put a quasi-step of u° the spline of the load does
    not see at the first interior knot; see docs/optimal-control.md, "Convergence".)"""
    for n_, r in sorted(halfstep13_grids.items()):
        gap = r["ref"].stats["motor_side_gap"]
        assert gap < 0.06 * r["u_peak"], (n_, gap, r["u_peak"])
