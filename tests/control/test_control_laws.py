"""Control laws for elastic joints (flexitraj.control.controller, flexitraj.control.lqr, flexitraj.sweep.law_comparison).

1. tvlqr on the one-AE-joint pendulum: the gain at and past the horizon equals the
   infinite-horizon gain of scipy.linalg.solve_discrete_are on an independently built
   ZOH model (finite-difference Jacobians, scipy's expm) to 1e-8; the closed-loop
   eigenvalues lie inside the unit circle at every control instant; the true plant under
   tvlqr returns to the reference from an offset;
2. pd+torque with Kt = 0 is pd bitwise; with Kt != 0 the compiled loop applies the
   documented law (checked against numpy on the recorded states); pd+zmp likewise;
3. on halfstep13 with its default weights tvlqr tracks the elastic reference with a
   smaller max ZMP error than pd at every estimate 0.6-1.0 (not above: measured);
4. every law's run of halfstep13_soft stays finite;
5. the `compare --laws` command writes laws.csv, laws.md and the figure; a pushed case
   is `simulate(..., push=...)` itself.
"""
from __future__ import annotations

import csv
import dataclasses

import numpy as np
import pytest
from scipy.linalg import expm, solve_discrete_are

import flexitraj as ft
from flexitraj.ocp.synthesis import synthesize  # (imported before flexitraj.reference.trajectory)
from flexitraj.analysis.metrics import tracking_metrics
from flexitraj.control.controller import (Controller, motor_state, spring_torque,
    zmp_sensitivity)
from flexitraj.reference.trajectory import ReferenceSample
from flexitraj.control.lqr import dare, discretize, tvlqr

from paths import PROBLEMS, ROOT
PENDULUM = PROBLEMS / "pendulum1.toml"
HALFSTEP = PROBLEMS / "halfstep13.toml"
SOFT = PROBLEMS / "halfstep13_soft.toml"
ESTIMATES = (0.6, 0.8, 1.0, 1.2, 1.4)


def with_law(problem, law, **fields):
    return dataclasses.replace(problem, control=dataclasses.replace(problem.control, law=law,
                                                                    **fields))


class PendulumReference:
    """An elastic-kind reference of the pendulum: ``q° = q0 + a (1 - cos w t)²/4`` for
    ``t < T_move``, then at rest at its end; the motor side exact (``xi° = -P/C`` would
    be static only; here ``C xi + Bxi dxi = -P`` is integrated finely), ``u°`` from
    eq. 16."""

    kind = "elastic"
    elasticity_estimate = 1.0

    def __init__(self, model, duration, *, q0=-1.2, amp=0.4, t_move=None):
        self.model, self.duration = model, float(duration)
        self.q0, self.amp = q0, amp
        self.t_move = self.duration / 2 if t_move is None else t_move
        self.w = 2 * np.pi / self.t_move / 2          # half a period: rest to rest
        tf = np.linspace(0.0, self.duration, 20001)
        q, dq, ddq = self._link(tf)
        C, B = model.stiffness[0], model.damping[0]
        P = np.ravel(model.evaluate("load_torque", q[:, None], dq[:, None], ddq[:, None]))
        xi = np.empty_like(tf)
        xi[0] = -P[0] / C
        h = tf[1] - tf[0]
        a = np.exp(-C / B * h)
        for k in range(len(tf) - 1):              # exact for P linear over the step
            p0, p1 = P[k], P[k + 1]
            s = (p1 - p0) / h
            x_inf0 = -p0 / C + s * B / C ** 2
            xi[k + 1] = (xi[k] - x_inf0) * a + (-p1 / C + s * B / C ** 2)
        self._tf, self._xi = tf, xi
        self._ddxi = np.gradient((-P - C * xi) / B, tf)

    def _link(self, t):
        tm = np.minimum(t, self.t_move)
        c, s = np.cos(self.w * tm), np.sin(self.w * tm)
        g, dg, ddg = (1 - c) / 2, self.w * s / 2, self.w ** 2 * c / 2
        moving = t < self.t_move
        q = self.q0 + self.amp * g
        dq = np.where(moving, self.amp * dg, 0.0)
        ddq = np.where(moving, self.amp * ddg, 0.0)
        return q, dq, ddq

    def sample(self, t):
        t = np.atleast_1d(np.asarray(t, float))
        m = self.model
        q, dq, ddq = self._link(t)
        P, w = (np.atleast_2d(a) for a in m.evaluate("load_and_wrench", q[:, None],
                                                        dq[:, None], ddq[:, None]))
        C, B = m.stiffness[0], m.damping[0]
        xi = np.interp(t, self._tf, self._xi)
        dxi = (-P[:, 0] - C * xi) / B
        ddxi = np.interp(t, self._tf, self._ddxi)
        theta, dtheta, ddtheta = q - xi, dq - dxi, ddq - ddxi
        u = m.motor_I[0] * ddtheta + m.motor_B[0] * dtheta + m.motor_S[0] * P[:, 0]
        zmp = np.stack([-w[:, 4] / w[:, 2], w[:, 3] / w[:, 2]], axis=1)
        col = lambda a: np.asarray(a, float).reshape(-1, 1)        # noqa: E731
        return ReferenceSample(t=t, q=col(q), dq=col(dq), ddq=col(ddq), xi=col(xi),
                               theta=col(theta), dtheta=col(dtheta), ddtheta=col(ddtheta),
                               u=col(u), load=P, wrench=w, zmp=zmp)


def fd_linearization(model, x, u, h=1e-6):
    """Central finite differences of the plant's state derivative (numpy)."""
    f = lambda xx, uu: np.ravel(model.state_derivative(xx, uu))   # noqa: E731
    A = np.column_stack([(f(x + h * e, u) - f(x - h * e, u)) / (2 * h) for e in np.eye(len(x))])
    B = np.column_stack([(f(x, u + h * e) - f(x, u - h * e)) / (2 * h) for e in np.eye(len(u))])
    return A, B


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def pendulum():
    problem = ft.load_problem(PENDULUM)
    model = ft.build_model(problem.robot)
    return problem, model, PendulumReference(model, 0.6)


# ``(problem, plant model, rigid reference)`` of halfstep13 and halfstep13_soft:
# ft.load_problem(path), ft.build_model(problem.robot) and
# synthesize(problem, reference="rigid", plant_model=model), shared with the ocp and
# simulation tests, each solved once per run (tests/conftest.py)
@pytest.fixture(scope="module")
def halfstep(halfstep13_problem, halfstep13_model, halfstep13_rigid):
    return halfstep13_problem, halfstep13_model, halfstep13_rigid


# --------------------------------------------------------------------------- 1. tvlqr
def fd_zmp(model, x, u, h=1e-6):
    """``dzmp/dx``, ``dzmp/du`` of the sampled ZMP by central differences."""
    n = model.n

    def z(xx, uu):
        ddq = np.ravel(model.state_derivative(xx, uu))[n:2 * n]
        return np.ravel(model.zmp(xx[:n], xx[n:2 * n], ddq))

    Cz = np.column_stack([(z(x + h * e, u) - z(x - h * e, u)) / (2 * h) for e in np.eye(len(x))])
    Dz = np.column_stack([(z(x, u + h * e) - z(x, u - h * e)) / (2 * h) for e in np.eye(len(u))])
    return Cz, Dz


@pytest.mark.parametrize("zmp_weight", [0.0, None], ids=["Q,R", "default with ZMP"])
def test_tvlqr_gain_past_horizon_is_scipy_dare(pendulum, zmp_weight):
    problem, model, ref = pendulum
    lq = tvlqr(problem, ref, zmp_weight=zmp_weight)
    wz = problem.control.lqr_zmp if zmp_weight is None else zmp_weight
    m = int(np.floor(ref.duration / problem.control.dt + 1e-9)) + 1
    assert lq.K.shape == (m, model.nu, model.nx) and lq.t.shape == (m,)
    assert lq.Q.shape == (model.nx, model.nx) and lq.R.shape == (model.nu, model.nu)
    # independent model of the final posture: FD Jacobians, scipy's expm, scipy's DARE
    s = ref.sample(ref.duration)
    x = np.r_[s.q[0], s.dq[0], s.theta[0], s.dtheta[0]]
    A, B = fd_linearization(model, x, s.u[0])
    M = np.zeros((model.nx + model.nu,) * 2)
    M[:model.nx, :model.nx], M[:model.nx, model.nx:] = A, B
    E = expm(M * problem.control.dt)
    Ad, Bd = E[:model.nx, :model.nx], E[:model.nx, model.nx:]
    np.testing.assert_allclose(lq.A_final, Ad, rtol=0, atol=1e-9 * np.abs(Ad).max())
    np.testing.assert_allclose(lq.B_final, Bd, rtol=0, atol=1e-9 * np.abs(Bd).max())
    Cz, Dz = fd_zmp(model, x, s.u[0])
    Q = lq.Q + wz * Cz.T @ Cz
    R = lq.R + wz * Dz.T @ Dz
    N = wz * Cz.T @ Dz
    P = solve_discrete_are(Ad, Bd, Q, R, s=N)
    K_scipy = np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad + N.T)
    scale = np.abs(K_scipy).max()
    assert np.abs(lq.K[-1] - K_scipy).max() <= 1e-8 * scale
    assert np.abs(lq.gains_at([m + 100])[0] - K_scipy).max() <= 1e-8 * scale
    # the reference rests from T/2 on: the recursion has converged to the same gain there
    assert np.abs(lq.K[m // 2 + 50] - K_scipy).max() <= 1e-6 * scale


def test_expm_stack_matches_scipy():
    from flexitraj.control.lqr import expm_stack
    rng = np.random.default_rng(1)
    R = rng.normal(size=(7, 7, 7))
    M = np.array([*(a * r for a, r in zip((1e-3, 0.1, 1.0, 5.0), R)),
                  # large, stiff and stable (like the ZOH blocks of the soft springs)
                  *(-a * (r @ r.T / 7 + np.eye(7)) + r for a, r in zip((100.0, 3000.0, 1e4), R[4:]))])
    E = expm_stack(M)
    for m, e in zip(M, E):
        ref = expm(m)
        assert np.abs(e - ref).max() <= 1e-11 * np.abs(ref).max()


def test_dare_doubling_matches_scipy_on_random_systems():
    rng = np.random.default_rng(3)
    for n, k in ((2, 1), (5, 2), (8, 3)):
        A = rng.normal(size=(n, n)) * 0.7
        B = rng.normal(size=(n, k))
        Q = np.diag(rng.uniform(0.1, 10, n))
        R = np.diag(rng.uniform(0.1, 10, k))
        P = dare(A, B, Q, R)
        Ps = solve_discrete_are(A, B, Q, R)
        assert np.abs(P - Ps).max() <= 1e-9 * np.abs(Ps).max()


def test_tvlqr_closed_loop_eigenvalues_inside_unit_circle(pendulum):
    problem, model, ref = pendulum
    lq = tvlqr(problem, ref)
    # the design model's ZOH linearization at every control instant
    from flexitraj.control.lqr import _jacobians
    jac = _jacobians(model)
    # frozen-time closed loops over the resting second half of the horizon (the static
    # end posture: there the LQR guarantee holds) and the final gain
    worst = 0.0
    for k in range(len(lq.t) // 2, len(lq.t), 5):
        Ac, Bc = (np.array(a) for a in jac(lq.x_ref[k], lq.u_ref[k])[:2])
        Ad, Bd = discretize(Ac, Bc, lq.dt)
        worst = max(worst, np.abs(np.linalg.eigvals(Ad - Bd @ lq.K[k])).max())
    assert worst < 1.0
    # the open loop at the final posture (pendulum off its lowest point, spring) is
    # marginal: the feedback is what makes it converge
    assert np.abs(np.linalg.eigvals(lq.A_final - lq.B_final @ lq.K[-1])).max() < \
        np.abs(np.linalg.eigvals(lq.A_final)).max()


def test_tvlqr_plant_returns_to_reference(pendulum):
    problem, model, ref = pendulum
    p = with_law(problem, "tvlqr", lqr_zmp=0.0, lqr_q=(1e4, 1.0, 1e4, 1.0))  # state errors only
    s0 = ref.sample(0.0)
    x0 = np.r_[s0.q[0] + 0.02, s0.dq[0], s0.theta[0] + 0.02, s0.dtheta[0]]
    sim = ft.simulate(p, ref, model=model, initial_state=x0, duration=1.5)
    assert sim.success
    err = np.abs(sim.q[:, 0] - sim.q_ref[:, 0])
    assert err[0] == pytest.approx(0.02)
    assert err[-1] < 0.005 * err[0] and err[-200:].max() < 0.02 * err[0]
    # the compiled loop applies u° - K (x - x°) (the reference held past T)
    from flexitraj.control.lqr import reference_states
    lq = tvlqr(p, ref)
    xr, ur = reference_states(model, ref, sim.t)
    u = ur - np.einsum("kij,kj->ki", lq.gains_at(np.arange(len(sim.t))), sim.x - xr)
    np.testing.assert_allclose(sim.u, u, rtol=0, atol=1e-12)


# ------------------------------------------------------------- 2. pd+torque and pd+zmp
def test_pd_torque_with_zero_gain_is_pd_bitwise(halfstep):
    problem, model, rigid = halfstep
    for ref in (rigid,):
        pd = ft.simulate(problem, ref, model=model)
        tq = ft.simulate(with_law(problem, "pd+torque",
                                  kt=np.zeros(model.nu)), ref, model=model)
        assert np.array_equal(pd.x, tq.x) and np.array_equal(pd.u, tq.u)
        assert np.array_equal(pd.zmp, tq.zmp)


def test_pd_torque_applies_the_documented_law(halfstep):
    problem, model, rigid = halfstep
    kt = np.where(model.motor_is_AE, -0.2, 0.0)
    p = with_law(problem, "pd+torque", kt=kt)
    sim = ft.simulate(p, rigid, model=model)
    assert sim.success
    s = rigid.sample(sim.t)
    th, dth = motor_state(model, sim.x)
    tau_ref = np.where(model.motor_is_AE, -s.load[:, model.index_motor], 0.0)
    u = Controller.from_control(p.control)(s.u, s.theta, s.dtheta, th, dth) \
        + kt * (tau_ref - spring_torque(model, sim.x))
    np.testing.assert_allclose(sim.u, u, rtol=0, atol=1e-12)
    pd = ft.simulate(problem, rigid, model=model)
    assert np.abs(sim.x - pd.x).max() > 1e-6          # the torque term acts


def test_torque_sampling_limit(halfstep):
    problem, model, rigid = halfstep
    from flexitraj.control.controller import torque_sampling_margin
    ae = model.motor_is_AE
    m0 = torque_sampling_margin(model, problem.control, np.zeros(model.nu), warn=False)
    np.testing.assert_allclose(m0, ft.sampling_margin(model, problem.control, warn=False))
    # the limit Kt at which the AE motors reach the margin 1
    I, B, Bxi = model.motor_I[ae][0], model.motor_B[ae][0], model.damping[model.index_AE][0]
    kt_limit = -(2 * I / problem.control.dt - problem.control.kv[0] - B) / Bxi
    assert -0.5 < kt_limit < -0.3                 # measured: -0.3 runs, -0.5 diverges
    m = torque_sampling_margin(model, problem.control, np.where(ae, kt_limit, 0.0), warn=False)
    np.testing.assert_allclose(m[ae], 1.0)
    with pytest.warns(RuntimeWarning, match="pd\\+torque"):
        torque_sampling_margin(model, problem.control, np.where(ae, -0.34, 0.0))


def test_spring_torque_matches_model_deflection(halfstep):
    _, model, rigid = halfstep
    rng = np.random.default_rng(0)
    x = rng.normal(size=(4, model.nx)) * 0.1
    q, dq, th, dth = model.split_state(x)
    tau = spring_torque(model, x)
    ae = model.index_AE
    expect = model.stiffness[ae] * (q[:, ae] - th) + model.damping[ae] * (dq[:, ae] - dth)
    np.testing.assert_allclose(tau[:, model.motor_is_AE], expect, rtol=1e-14)
    assert np.all(tau[:, ~model.motor_is_AE] == 0)


def test_pd_zmp_applies_the_documented_law(halfstep):
    problem, model, rigid = halfstep
    p = with_law(problem, "pd+zmp", zmp_gain=0.1)
    sim = ft.simulate(p, rigid, model=model)
    assert sim.success
    from flexitraj.control.controller import stance_ankles, zmp_gain_matrix
    joints = stance_ankles(model)
    assert joints == ("r_ankle_x", "r_ankle_y")
    s = rigid.sample(sim.t)
    G = zmp_gain_matrix(model, s.q[0], joints, 0.1, p.control.kp)
    # the ZMP read at t_k from x_k under u_{k-1}
    cl_w = np.array([model.ground_wrench(*model.split_state(sim.x[k])[:2],
                                         np.ravel(model.state_derivative(sim.x[k], sim.u[k - 1]))[model.n:2 * model.n])
                     for k in range(1, 60)])
    zmp = np.stack([-cl_w[:, 4] / cl_w[:, 2], cl_w[:, 3] / cl_w[:, 2]], axis=1)
    th, dth = motor_state(model, sim.x[1:60])
    theta_ref = s.theta[1:60] + (zmp - s.zmp[1:60]) @ G.T
    u = Controller.from_control(p.control)(s.u[1:60], theta_ref, s.dtheta[1:60], th, dth)
    np.testing.assert_allclose(sim.u[1:60], u, rtol=0, atol=1e-9)
    # the correction's sign: a reference change along -pinv(S) e moves the ZMP by -e
    S = zmp_sensitivity(model, s.q[0], joints, p.control.kp)
    np.testing.assert_allclose(S @ (G[[model.motor_names.index(j) for j in joints]] / 0.1),
                               -np.eye(2), atol=1e-9)


# ------------------------------------------------------------- 3. tvlqr beats pd
@pytest.mark.parametrize("intervals", [25, 12], ids=["N25", "N12"])
@pytest.mark.parametrize("estimate", ESTIMATES)
def test_tvlqr_beats_pd_on_halfstep13(halfstep, halfstep13_rigid_on, estimate, intervals):
    """A claim about the law, so checked on two references (N = 25 and N = 12; docs/control-laws.md
    reports the problem's grid, N = 50). tvlqr beats pd for estimates 0.6-1.0. With a
    design model too stiff it does not on the current references (the half step with the
    swing foot's lift-off and the smooth snap): at 1.2 and 1.4 measured 7.3 vs 5.5 mm and
    14.9 vs 9.3 mm at N = 50, 15.0 vs 9.3 mm at 1.4 and N = 25 (before the elastic NLP
    dropped its unresolved rest rows 7.06 vs 6.69 mm and 14.3 vs 11.4 mm at N = 25, 7.4 vs
    6.1 mm and 15.1 vs 10.3 mm at N = 50: those references cost pd more, tvlqr the same;
    just before the lane bound 6.9 vs 6.3 mm and 14.5 vs 10.8 mm at N = 50; on older references it lost at 1.4 only, 17.4 vs 16.2 mm at N = 50; on the earlier,
    jerk-discontinuous ones at none), so there the test holds it within 2 x pd."""
    problem, model, rigid = halfstep
    if intervals != problem.transcription.intervals:
        # synthesize(ft.load_problem(HALFSTEP, overrides={"transcription.intervals": intervals}),
        # reference="rigid", plant_model=model), once per run (tests/conftest.py)
        rigid = halfstep13_rigid_on(intervals)
    p = ft.load_problem(HALFSTEP, overrides={"reference.elasticity_estimate": estimate,
                                             "transcription.intervals": intervals})
    est_model = ft.build_model(p.robot.scaled_elasticity(estimate))
    ref = synthesize(p, reference="elastic", warm_start=rigid, estimate_model=est_model)
    pd = ft.simulate(p, ref, model=model)
    lq = ft.simulate(with_law(p, "tvlqr"), ref, model=model)
    assert pd.success and lq.success
    e_pd = tracking_metrics(ref, pd, foot=p.robot.foot)["zmp_error_max"]
    e_lq = tracking_metrics(ref, lq, foot=p.robot.foot)["zmp_error_max"]
    if estimate <= 1.0:
        assert e_lq < e_pd, (estimate, e_lq, e_pd)
    else:
        assert e_lq < 2.0 * e_pd, (estimate, e_lq, e_pd)


# ------------------------------------------------------------- 4. soft configuration
@pytest.fixture(scope="module")
def soft(soft_problem, soft_model, soft_rigid):
    return soft_problem, soft_model, soft_rigid


@pytest.mark.parametrize("law", ["pd", "pd+torque", "tvlqr", "pd+zmp"])
def test_every_law_on_soft_stays_finite(soft, law):
    problem, model, rigid = soft
    p = with_law(problem, law)                    # the default gains of every law
    sim = ft.simulate(p, rigid, model=model)
    assert sim.success, sim.message
    assert np.all(np.isfinite(sim.x)) and np.all(np.isfinite(sim.u))
    assert np.all(np.isfinite(sim.zmp))


# ------------------------------------------------------------- 5. the comparison command
def test_compare_laws_command(tmp_path, halfstep):
    from flexitraj.cli.parser import main
    out = tmp_path / "laws"
    code = main(["compare", str(HALFSTEP), "--laws", "pd,pd+torque", "--estimates", "1.0",
                 "--push", "pelvis:40,0,0:0.2:0.3", "--out", str(out), "--workers", "0",
                 "--quiet"])
    assert code == 0
    with open(out / "laws.csv") as fh:
        rows = list(csv.DictReader(fh))
    pushed = [r for r in rows if r["push"] != "none"]
    rows = [r for r in rows if r["push"] == "none"]
    assert len(pushed) == 4 and pushed[0]["push"] == "pelvis F=(40, 0, 0) N, 0.2-0.3 s"
    # the pushed pd run of the rigid reference is simulate(..., push=...) itself
    problem, _, rigid = halfstep
    push = ft.Push(point="pelvis", wrench=[40, 0, 0, 0, 0, 0], start=0.2, stop=0.3)
    sim = ft.simulate(problem, rigid, push=push)
    m = tracking_metrics(rigid, sim, foot=problem.robot.foot)
    r = next(r for r in pushed if r["law"] == "pd" and r["reference"] == "rigid")
    assert float(r["max_zmp_error_m"]) == pytest.approx(m["zmp_error_max"], rel=1e-9)
    r0 = next(r for r in rows if r["law"] == "pd" and r["reference"] == "rigid")
    assert float(r["rms_zmp_error_m"]) != float(r0["rms_zmp_error_m"])
    assert (out / "figures" / "laws_push1.png").is_file()
    for col in ("law", "reference", "estimate", "push", "max_zmp_error_m", "rms_zmp_error_m",
                "time_outside_s", "max_link_error_rad", "peak_u_V", "success"):
        assert col in rows[0]
    assert sorted((r["law"], r["reference"]) for r in rows) == [
        ("pd", "elastic"), ("pd", "rigid"), ("pd+torque", "elastic"), ("pd+torque", "rigid")]
    assert all(r["success"] == "True" for r in rows)
    # the rigid reference leaves the ZMP error far above the elastic one's (seed finding)
    by = {(r["law"], r["reference"]): float(r["max_zmp_error_m"]) for r in rows}
    assert by[("pd", "rigid")] > 10 * by[("pd", "elastic")]
    assert "| pd | rigid |" in (out / "laws.md").read_text()
    assert (out / "figures" / "laws.png").stat().st_size > 1000


def test_invalid_law_is_an_input_error(tmp_path):
    from flexitraj.cli.parser import main
    assert main(["compare", str(HALFSTEP), "--laws", "pd,lqr", "--out", str(tmp_path)]) == 2
    assert main(["compare", str(HALFSTEP), "--laws", "pd", "--push", "nowhere:1,0,0:0:1",
                 "--out", str(tmp_path)]) == 2
    assert main(["compare", str(HALFSTEP), "--laws", "pd", "--push", "pelvis:1,0:0:1",
                 "--out", str(tmp_path)]) == 2
    assert main(["simulate", str(HALFSTEP), "--set", "control.law=lqr"]) == 2
    with pytest.raises(ft.ProblemError, match="zmp_joints"):
        ft.load_problem(HALFSTEP, overrides={"control.zmp_joints": ["sole_z"]})
