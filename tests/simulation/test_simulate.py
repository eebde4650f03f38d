"""Closed-loop simulation (flexitraj.simulate, flexitraj.control.controller).

1. the compiled RK4 closed loop against an independent integrator: the same ZOH
   controller and reference, the plant integrated by scipy's Radau (rtol 1e-10,
   atol 1e-12) restarted at every control instant with the held u;
2. consistency: the elastic reference on the model it was built for tracks itself;
3. the seed's finding: the rigid reference on the elastic robot moves the ZMP >= 10x
   more than the elastic reference, which keeps it inside the foot;
4. passivity: controller off, dampings on, the total energy never increases;
5. the equilibrium start is static under the held control;
plus the sampling-margin check, pushes, divergence and the result's layout.
"""
from __future__ import annotations

import dataclasses
import warnings

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import flexitraj as ft
from flexitraj.ocp.synthesis import synthesize  # (imported before flexitraj.reference.trajectory)
from flexitraj.control.controller import (Controller, motor_state, sampling_limit,
    sampling_margin)
from flexitraj.reference.trajectory import ReferenceSample
from flexitraj.simulation.simulator import Push, Simulation, simulate
from flexitraj.simulation.closed_loop import equilibrium

from paths import PROBLEMS, ROOT
HALFSTEP = PROBLEMS / "halfstep13.toml"


# ----------------------------------------------------------------------------- helpers
class SmoothReference:
    """A cheap rigid-kind reference: every joint moves smoothly away from ``q0``,
    ``q° = q0 + a (1 - cos w t)^2 / 4`` (at rest with zero acceleration at t = 0), with
    the rigid feed-forward ``u° = I ddq + B dq + S P(q, dq, ddq)`` on every motor,
    ``theta° = q°``, ``xi° = 0``. Same interface as :class:`flexitraj.reference.trajectory.Reference`.
    """

    kind = "rigid"

    def __init__(self, model, duration, amp=0.015, q0=None, u_scale=1.0):
        self.model = model
        self.duration = float(duration)
        n = model.n
        self.q0 = np.zeros(n) if q0 is None else np.asarray(q0, float)
        self.amp = amp * np.cos(np.arange(n))                 # mixed signs and sizes
        self.w = 2 * np.pi / self.duration * (1 + 0.3 * np.arange(n) / n)
        self.u_scale = u_scale

    def sample(self, t):
        t = np.atleast_1d(np.asarray(t, float))[:, None]
        m = self.model
        c, s = np.cos(self.w * t), np.sin(self.w * t)
        g, dg, ddg = (1 - c) / 2, self.w * s / 2, self.w ** 2 * c / 2
        q = self.q0 + self.amp * g ** 2
        dq = self.amp * 2 * g * dg
        ddq = self.amp * 2 * (dg ** 2 + g * ddg)
        args = (q, dq, ddq) if m.force_point is None else (q, dq, ddq, np.zeros(6))
        P, w = (np.atleast_2d(a) for a in m.evaluate("load_and_wrench", *args))
        mot = m.index_motor
        u = self.u_scale * (m.motor_I * ddq[:, mot] + m.motor_B * dq[:, mot]
                            + m.motor_S * P[:, mot])
        zmp = np.stack([-w[:, 4] / w[:, 2], w[:, 3] / w[:, 2]], axis=1)
        return ReferenceSample(t=t[:, 0], q=q, dq=dq, ddq=ddq, xi=np.zeros_like(q),
                               theta=q[:, mot], dtheta=dq[:, mot], ddtheta=ddq[:, mot],
                               u=u, load=P, wrench=w, zmp=zmp)


def radau_closed_loop(model, reference, problem, x0, t, push=None):
    """The closed loop integrated independently: at every t_k the controller (numpy)
    computes u_k from the solve_ivp state, then Radau integrates the plant with u_k held
    to t_{k+1}. Returns the states (len(t), nx)."""
    f = model.casadi["state_derivative"]
    xs, us = ca.SX.sym("x", model.nx), ca.SX.sym("u", model.nu)
    Fs = ca.SX.sym("F", 6)
    if model.force_point is None:
        rhs = ca.Function("rhs", [xs, us, Fs], [f(xs, us)])
    else:
        rhs = ca.Function("rhs", [xs, us, Fs], [f(xs, us, Fs)])
    jac = ca.Function("rhs_jac", [xs, us, Fs], [ca.jacobian(rhs(xs, us, Fs), xs)])
    ctrl = Controller.from_control(problem.control)
    s = reference.sample(t)
    x = np.array(x0, float)
    out = [x]
    for k in range(len(t) - 1):
        th, dth = motor_state(model, x)
        u = ctrl(s.u[k], s.theta[k], s.dtheta[k], th, dth)
        F = np.zeros(6)
        if push is not None and push.active(t[k]):
            F = -push.wrench
        sol = solve_ivp(lambda _t, y: np.asarray(rhs(y, u, F)).ravel(), (t[k], t[k + 1]), x,
                        method="Radau", rtol=1e-10, atol=1e-12,
                        jac=lambda _t, y: np.asarray(jac(y, u, F)))
        assert sol.success, sol.message
        x = sol.y[:, -1]
        out.append(x)
    return np.array(out)


def energy(model, X):
    kin, pot = model.energy(X)
    return np.ravel(kin) + np.ravel(pot)


# ----------------------------------------------------------------------------- fixtures
# problem, model and the two references are shared with the ocp and control tests, each
# solved once per run (tests/conftest.py)
@pytest.fixture(scope="module")
def problem(halfstep13_problem):
    """ft.load_problem(HALFSTEP)."""
    return halfstep13_problem


@pytest.fixture(scope="module")
def model(halfstep13_model):
    """ft.build_model(problem.robot)."""
    return halfstep13_model


@pytest.fixture(scope="module")
def rigid_ref(halfstep13_rigid):
    """synthesize(problem, reference="rigid", plant_model=model)."""
    return halfstep13_rigid


@pytest.fixture(scope="module")
def elastic_ref(problem, halfstep13_elastic):
    """synthesize(problem, reference="elastic", warm_start=rigid_ref)."""
    assert problem.reference.elasticity_estimate == 1.0
    return halfstep13_elastic


@pytest.fixture(scope="module")
def runs(problem, model, rigid_ref, elastic_ref):
    return {"rigid": simulate(problem, rigid_ref, model=model),
            "elastic": simulate(problem, elastic_ref, model=model)}


def zmp_deviation(run) -> np.ndarray:
    return np.linalg.norm(run.zmp - run.zmp_ref, axis=1)


# --------------------------------------------------------------------- 1. independent
def test_matches_radau_smooth_reference(problem, model):
    """simulate == scipy Radau (rtol 1e-10) to 1e-6 in every state component, 0.1 s."""
    ref = SmoothReference(model, 0.1)
    run = simulate(problem, ref, model=model)
    assert run.success and run.t.shape == (101,)
    assert run.substeps == 8                    # rho = 1.18e4 1/s, rho h <= 1.5
    X = radau_closed_loop(model, ref, problem, run.x[0], run.t)
    err = np.abs(run.x - X)
    assert np.max(np.abs(X[:, model.n:2 * model.n])) > 1.0     # the motion is not trivial
    assert err.max() < 1e-6, (err.max(), np.unravel_index(err.argmax(), err.shape))
    # the applied inputs agree too
    th, dth = motor_state(model, X)
    s = ref.sample(run.t)
    u = Controller.from_control(problem.control)(s.u, s.theta, s.dtheta, th, dth)
    assert np.max(np.abs(run.u - u)) < 1e-4


def test_matches_radau_real_reference(problem, model, rigid_ref):
    """The same check with the synthesized rigid reference (first 0.1 s)."""
    run = simulate(problem, rigid_ref, model=model, duration=0.1)
    X = radau_closed_loop(model, rigid_ref, problem, run.x[0], run.t)
    err = np.abs(run.x - X)
    assert err.max() < 1e-6, (err.max(), np.unravel_index(err.argmax(), err.shape))


def test_more_substeps_converge(problem, model):
    """Halving the step divides the difference by about 2^4 (RK4)."""
    ref = SmoothReference(model, 0.05)
    a, b, c = (simulate(problem, ref, model=model, substeps=k) for k in (8, 16, 32))
    d1, d2 = np.abs(a.x - c.x).max(), np.abs(b.x - c.x).max()
    assert d1 / d2 > 10


def test_push_matches_radau(problem):
    """A push (on the control grid) at the pelvis: simulate == Radau. The force steps
    excite the stiff spring modes harder than the ZOH steps of u do: 5e-6 rad/s at the
    default 8 substeps, below 1e-6 with 16."""
    push = Push("pelvis", [30.0, -20.0, 0.0, 0.0, 0.0, 2.0], start=0.01, stop=0.03)
    m = ft.build_model(problem.robot, force_point="pelvis")
    ref = SmoothReference(m, 0.05)
    run = simulate(problem, ref, model=m, push=push)
    X = radau_closed_loop(m, ref, problem, run.x[0], run.t, push=push)
    assert np.abs(run.x - X).max() < 1e-5
    fine = simulate(problem, ref, model=m, push=push, substeps=16)
    assert np.abs(fine.x - X).max() < 1e-6
    quiet = simulate(problem, ref, model=m)
    assert np.abs(run.x - quiet.x).max() > 1e-3          # the push did something


def test_push_sign_static(problem):
    """Pushed from t0 and started in the closed-loop equilibrium under the push, the
    robot exerts on the platform its weight plus the push (the environment's wrench on
    the robot), about the ground origin."""
    force = np.array([25.0, 10.0, 0.0])
    push = Push("pelvis", np.r_[force, 0.0, 0.0, 0.0], start=0.0, stop=1.0)
    m = ft.build_model(problem.robot, force_point="pelvis")
    ref = SmoothReference(m, 0.02, amp=0.0)
    run = simulate(problem, ref, model=m, push=push)
    w = run.wrench[0]
    weight = m.total_mass * np.asarray(problem.robot.gravity)
    np.testing.assert_allclose(w[:3], weight + force, atol=1e-6)
    p = m.point(run.q[0], "pelvis")
    com = m.com(run.q[0])
    np.testing.assert_allclose(w[3:], np.cross(com, m.total_mass * np.asarray(problem.robot.gravity))
                               + np.cross(p, force), atol=1e-6)


# --------------------------------------------------------------------- 2. consistency
def test_elastic_reference_tracks_itself(runs):
    run = runs["elastic"]
    assert run.success and run.kind == "elastic" and run.initial_state == "equilibrium"
    assert np.max(np.abs(run.theta_ref - run.theta)) < 1e-3
    dev = zmp_deviation(run)
    k = int(np.argmax(dev))
    assert dev[k] < 5e-3, f"max |ZMP - ZMP°| = {dev[k] * 1e3:.2f} mm at t = {run.t[k]:.3f} s"


# --------------------------------------------------------------------- 3. the finding
def test_rigid_vs_elastic_reference(problem, runs):
    rigid, elastic = runs["rigid"], runs["elastic"]
    assert rigid.success and elastic.success
    d_rigid, d_elastic = zmp_deviation(rigid).max(), zmp_deviation(elastic).max()
    assert d_rigid >= 10 * d_elastic, (d_rigid, d_elastic)
    assert elastic.zmp_exit_time is None and elastic.fraction_outside == 0.0
    assert np.all(problem.robot.foot.contains(elastic.zmp))
    assert elastic.t[-1] == pytest.approx(problem.task.duration)
    # the rigid reference is tracked worse on the link side as well (DESIGN §10)
    assert np.abs(rigid.q - rigid.q_ref).max() > 5 * np.abs(elastic.q - elastic.q_ref).max()


# --------------------------------------------------------------------- 4. passivity
def test_passivity_controller_off(problem, model):
    """u = 0 (gains 0, u° = 0), dampings on, from a deflected and moving state: the
    total energy (links, rotors, gravity, springs) never increases."""
    ref = SmoothReference(model, 0.3, amp=0.0, u_scale=0.0)
    rng = np.random.default_rng(1)
    x0 = model.static_state(np.zeros(model.n))
    x0 = x0 + np.r_[rng.normal(0, 0.01, model.n), rng.normal(0, 0.5, model.n),
                    rng.normal(0, 0.01, model.n_theta), rng.normal(0, 0.5, model.n_theta)]
    run = simulate(problem, ref, model=model, gains=(0.0, 0.0), initial_state=x0)
    assert run.success and np.all(run.u == 0.0)
    E = energy(model, run.x)
    assert E[-1] < E[0] - 1e-3                       # it does dissipate
    assert np.max(np.diff(E)) < 1e-9 * np.max(np.abs(E)), np.max(np.diff(E))


# --------------------------------------------------------------------- 5. equilibrium
@pytest.mark.parametrize("which", ["smooth", "elastic"])
def test_equilibrium_start_is_static(problem, model, which, request):
    ref = SmoothReference(model, 0.1, q0=np.full(model.n, 0.05)) if which == "smooth" \
        else request.getfixturevalue("elastic_ref")
    run = simulate(problem, ref, model=model, duration=0.01)
    n = model.n
    q, dq, th, dth = model.split_state(run.x[0])
    assert np.all(dq == 0) and np.all(dth == 0)
    dx = model.state_derivative(run.x[0], run.u[0])
    assert np.max(np.abs(dx)) < 1e-8, np.max(np.abs(dx))
    # the springs carry the gravity load: deflections are not zero
    assert np.max(np.abs(run.xi[0][model.index_AE])) > 1e-4
    # the held control is the controller's output at t0
    s = ref.sample(0.0)
    c = Controller.from_control(problem.control)
    np.testing.assert_allclose(run.u[0], c(s.u[0], s.theta[0], s.dtheta[0], run.theta[0],
                                           run.dtheta[0]), atol=1e-12)
    assert run.q.shape == (11, n)


def test_initial_offsets_and_reference_start(problem, model):
    ref = SmoothReference(model, 0.05, q0=np.full(model.n, 0.02))
    base = simulate(problem, ref, model=model, duration=0.005)
    d0 = np.linspace(0.001, 0.01, model.nu)
    dd0 = np.linspace(-0.1, 0.1, model.nu)
    off = simulate(problem, ref, model=model, duration=0.005, dtheta0=d0, ddtheta0=dd0)
    np.testing.assert_allclose(off.theta[0] - base.theta[0], d0, atol=1e-15)
    np.testing.assert_allclose(off.dtheta[0] - base.dtheta[0], dd0, atol=1e-15)
    # AR motors: the offset moves the link (theta = q)
    ar = ~model.motor_is_AE
    np.testing.assert_allclose((off.q[0] - base.q[0])[model.index_motor[ar]], d0[ar], atol=1e-15)
    on_ref = simulate(problem, ref, model=model, duration=0.005, initial_state="reference")
    s = ref.sample(0.0)
    assert on_ref.initial_state == "reference"
    np.testing.assert_allclose(on_ref.q[0], s.q[0], atol=0)
    np.testing.assert_allclose(on_ref.theta[0], s.theta[0], atol=0)
    # problem.simulation supplies the defaults
    p2 = dataclasses.replace(problem, simulation=dataclasses.replace(
        problem.simulation, initial_state="reference"))
    assert simulate(p2, ref, model=model, duration=0.002).initial_state == "reference"


def test_equilibrium_newton_from_far(problem, model):
    c = Controller.from_control(problem.control)
    x_ref = model.static_state(np.full(model.n, 0.1))
    th = model.motor_angles(x_ref[:model.n], x_ref[2 * model.n:2 * model.n + model.n_theta])
    u = np.zeros(model.nu)
    x = equilibrium(model, c, u, th, q_guess=np.zeros(model.n))
    assert np.max(np.abs(model.state_derivative(
        x, c(u, th, 0.0, *motor_state(model, x))))) < 1e-8


# --------------------------------------------------------------------- control & limits
def test_sampling_margin(problem, model):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        margin = sampling_margin(model, problem.control)
    # DESIGN §10: 2 I / (Kv + B) = 1.31 ms, 76 % at 1 ms
    np.testing.assert_allclose(sampling_limit(model, problem.control), 2 * 0.0229 / 35.0328)
    np.testing.assert_allclose(margin, 1e-3 / (2 * 0.0229 / 35.0328))
    assert 0.76 < margin.max() < 0.77
    fast = dataclasses.replace(problem.control, dt=1.25e-3)
    with pytest.warns(RuntimeWarning, match="stability limit"):
        m2 = sampling_margin(model, fast)
    assert np.all(m2 > 0.9)
    # gains off: a (tiny) margin, no warning, nothing raised
    ctl = Controller.from_control(problem.control, gains=(0.0, 0.0))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert np.all(sampling_margin(model, ctl) < 1e-2)


def test_controller_numpy_and_casadi_agree(problem, model):
    c = Controller.from_control(problem)
    rng = np.random.default_rng(0)
    a = [rng.normal(size=model.nu) for _ in range(5)]
    syms = [ca.SX.sym(f"a{i}", model.nu) for i in range(5)]
    f = ca.Function("u", syms, [c.casadi(*syms)])
    np.testing.assert_allclose(np.array(f(*a)).ravel(), c(*a), atol=1e-14)
    with pytest.raises(ValueError):
        Controller(dt=1e-3, kp=np.ones(3), kv=np.ones(2))
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.dt = 2.0


def test_divergence_is_reported(problem, model):
    """Beyond the sampling limit (1.45 ms > 1.31 ms) the loop diverges: the result stops
    at the last good sample, success False, status 'diverged', t_fail set."""
    p2 = dataclasses.replace(problem, control=dataclasses.replace(problem.control, dt=1.45e-3))
    ref = SmoothReference(model, 1.0)
    with pytest.warns(RuntimeWarning, match="stability limit"):
        run = simulate(p2, ref, model=model)
    assert not run.success and run.status == "diverged"
    assert run.t_fail is not None and 0 < run.t_fail < 1.0
    assert run.t[-1] < run.t_fail and len(run.t) == len(run.q) == len(run.zmp)
    assert np.all(np.isfinite(run.x)) and np.max(np.abs(run.q)) <= 10


def test_result_layout(problem, model, runs):
    run = runs["elastic"]
    assert isinstance(run, Simulation)
    K = round(problem.task.duration / problem.control.dt)
    m, n, nu = K + 1, model.n, model.nu
    np.testing.assert_allclose(run.t, np.arange(m) * problem.control.dt)
    for name, shape in (("q", (m, n)), ("dq", (m, n)), ("xi", (m, n)), ("load", (m, n)),
                        ("theta", (m, nu)), ("dtheta", (m, nu)), ("u", (m, nu)),
                        ("wrench", (m, 6)), ("zmp", (m, 2)), ("x", (m, model.nx))):
        assert getattr(run, name).shape == shape, name
        assert not getattr(run, name).flags.writeable
    assert run.joint_names == model.joint_names and run.motor_names == model.motor_names
    assert run.status == "ok" and run.t_fail is None and run.wall_time > 0
    # AR joints: theta = q; xi = q - theta on AE
    ar = ~model.motor_is_AE
    np.testing.assert_array_equal(run.theta[:, ar], run.q[:, model.index_motor[ar]])
    np.testing.assert_allclose(run.xi[:, model.index_AE],
                               run.q[:, model.index_AE] - run.theta[:, model.motor_is_AE])
    # load and wrench agree with the model's own functions at a few samples
    for k in (0, K // 3, K):
        dx = model.state_derivative(run.x[k], run.u[k])
        ddq = dx[n:2 * n]
        np.testing.assert_allclose(run.load[k], model.load_torque(run.q[k], run.dq[k], ddq),
                                   atol=1e-8)
        np.testing.assert_allclose(run.zmp[k], model.zmp(run.q[k], run.dq[k], ddq), atol=1e-10)
    # the rigid run leaves the foot: exit time and fraction are consistent
    rigid = runs["rigid"]
    out = ~problem.robot.foot.contains(rigid.zmp)
    # time-weighted (each sample stands for half of each neighbouring step): within one
    # sample of the count of samples outside
    dt = np.diff(rigid.t)
    weights = np.r_[dt, 0.0] / 2 + np.r_[0.0, dt] / 2
    assert rigid.fraction_outside == pytest.approx(weights[out].sum() / (rigid.t[-1] - rigid.t[0]))
    assert abs(rigid.fraction_outside - out.mean()) <= 1.0 / out.size
    if out.any():
        assert rigid.zmp_exit_time == pytest.approx(rigid.t[np.argmax(out)])
