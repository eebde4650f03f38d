"""The C³ link motion and the motor side inside the elastic NLP (flexitraj.ocp.motor_rows).

1. the exact step of the deflection's second derivative (exponential time differencing
   with a cubic Hermite load) and its moments against scipy's stiff integrator and
   quadrature, up to a thousand times the half step's stiffness, and the deflections
   recovered from it against eq. 15 integrated directly;
2. ``MechanicalOCP(jerk_continuous=True)`` on the minimum-jerk move (x: 0 -> 1 in 1 s,
   v = a = 0 at both ends, min ∫ jerk²; analytic optimum: the quintic 10 s³ − 15 s⁴ +
   6 s⁵, J* = 720): the jerk is continuous at every knot, and the objective converges to
   720 as the grid is refined (plain Hermite–Simpson, with a jerk that jumps, goes below
   it: it is not a C³ motion);
3. the motor side's voltage map ``u = I (a − ddxi) + B (v − dxi) + S p`` against eq. 16
   evaluated directly.
"""
from __future__ import annotations

from paths import PROBLEMS

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flexitraj.ocp.motor_rows import etd_curvature_weights, etd_moments
from flexitraj.ocp.nlp import MechanicalOCP, solve_nlp
from flexitraj.ocp.transcription import Collocation, graded_knots


def _cubic(h, f0, d0, f1, d1):
    """The cubic with f(0) = f0, f'(0) = d0, f(h) = f1, f'(h) = d1, and its derivatives."""
    def f(t, k=0):
        s = t / h
        if k == 0:
            return ((2 * s ** 3 - 3 * s ** 2 + 1) * f0 + h * (s ** 3 - 2 * s ** 2 + s) * d0
                    + (-2 * s ** 3 + 3 * s ** 2) * f1 + h * (s ** 3 - s ** 2) * d1)
        if k == 1:
            return ((6 * s ** 2 - 6 * s) * (f0 - f1) / h + (3 * s ** 2 - 4 * s + 1) * d0
                    + (3 * s ** 2 - 2 * s) * d1)
        return ((12 * s - 6) * (f0 - f1) / h ** 2 + (6 * s - 4) * d0 / h
                + (6 * s - 2) * d1 / h)
    return f


@pytest.mark.parametrize("lam, h", [(-2.0e4 / 30, 0.015), (-2.0e3 / 10, 0.004), (-5.0, 0.1),
                                    (-2.0e6 / 30, 0.0125), (-2.0e7 / 30, 0.025)])
def test_exact_deflection_acceleration_step_matches_a_stiff_integrator(lam, h):
    """y' = lam y + f''(t), f the cubic with f(0) = f0, f'(0) = d0, f(h) = f1, f'(h) = d1;
    up to lam h = -1.7e4 (a thousand times halfstep13_soft's stiffness), where a
    quadrature of the kernel e^{lam (h - s)} alone was wrong by 1e-3."""
    f0, d0, f1, d1, y0 = 0.7, -30.0, -0.4, 55.0, 2e-3
    E, w0, w0d, w1, w1d = etd_curvature_weights(np.array([lam]), h)[0]
    step = E * y0 + w0 * f0 + w0d * d0 + w1 * f1 + w1d * d1
    f = _cubic(h, f0, d0, f1, d1)
    sol = solve_ivp(lambda t, x: lam * x + f(t, 2), (0.0, h), [y0], method="Radau",
                    rtol=1e-12, atol=1e-15, first_step=min(h, 0.01 / abs(lam)))
    assert step == pytest.approx(sol.y[0, -1], rel=1e-8, abs=1e-14)


@pytest.mark.parametrize("z", [-1e-6, -0.3, -3.99, -4.01, -40.0, -1.7e4, 2.5])
def test_etd_moments_match_adaptive_quadrature(z):
    """M_j(z) = ∫_0^1 e^{z (1 - x)} x^j dx on both sides of the switch between the
    quadrature and the recurrence (``|z|`` = 4), against scipy's adaptive quadrature."""
    from scipy.integrate import quad
    M = etd_moments(np.array([z]), 3)[0]
    for j in range(4):
        # in u = 1 - x the kernel's layer is at u = 0, of width 1 / |z|
        cut = min(1.0, 60.0 / abs(z))
        ref = sum(quad(lambda u: np.exp(z * u) * (1 - u) ** j, lo, hi, epsabs=0,
                       epsrel=1e-13, limit=200)[0] for lo, hi in ((0.0, cut), (cut, 1.0)))
        assert M[j] == pytest.approx(ref, rel=1e-10)


def test_deflections_solve_eq15_from_the_static_start():
    """The deflections the motor side recovers from ``ddxi`` (``MotorSide.guess``, the
    same exact steps the NLP's rows take) against eq. 15 integrated directly by scipy
    for the same Hermite-interpolated load, from the static start ``xi = -P / C``: ``xi``,
    its rate and its second derivative agree at every point."""
    from flexitraj.common.hermite import hermite
    from flexitraj.ocp.motor_rows import MotorSide
    ms = MotorSide(_Model())
    t = np.concatenate([[0.0], np.cumsum(np.full(12, 0.01))])
    P = np.zeros((t.size, 2))
    P[:, 0] = 40 * np.sin(np.pi * t / t[-1]) ** 2 + 5
    P[:, 1] = 3 * t
    E = ms.guess(t, P)
    xi, dxi, dd = ms.deflections(E)
    pd = ms.split(E)[2][0]
    C, B = _Model.stiffness[0], _Model.damping[0]

    def load(tt):
        k = min(int(np.searchsorted(t, tt, side="right") - 1), t.size - 2)
        h = t[k + 1] - t[k]
        return hermite(P[k, 0], pd[k], P[k + 1, 0], pd[k + 1], h, (tt - t[k]) / h)

    sol = solve_ivp(lambda tt, x: [-(load(tt) + C * x[0]) / B], (0, t[-1]), [-P[0, 0] / C],
                    t_eval=t, method="Radau", rtol=1e-12, atol=1e-14, max_step=1e-3)
    np.testing.assert_allclose(xi[0], sol.y[0], rtol=0, atol=1e-9 * np.abs(sol.y[0]).max())
    dxi_ode = -(P[:, 0] + C * sol.y[0]) / B
    np.testing.assert_allclose(dxi[0], dxi_ode, rtol=0, atol=1e-6 * np.abs(dxi_ode).max())
    # ddxi: the rate of eq. 15's right-hand side, -(pd + C dxi) / B, along scipy's xi
    np.testing.assert_allclose(dd[0], -(pd + C * dxi_ode) / B, rtol=0,
                               atol=1e-5 * np.abs(dd[0]).max())
    assert dxi[0, 0] == pytest.approx(0.0, abs=1e-15)        # the static start


def _min_jerk(N: int, continuous: bool, refine: float = 1.0, cost=None):
    q, v, a = (ca.SX.sym(nm, 1) for nm in "qva")
    L = ca.SX(0) if cost is None else cost(q, v, a)
    node = ca.Function("free", [q, v, a], [L, ca.SX(0, 1)])
    z = np.zeros(1)
    ocp = MechanicalOCP(n=1, node=node, bounds=lambda c: (np.zeros((0, c.n_points)),) * 2
                        + (np.zeros((0, c.N * 2)),) * 2,
                        fixed={("q", "start"): z, ("q", "end"): np.ones(1),
                               ("v", "start"): z, ("v", "end"): z,
                               ("a", "start"): z, ("a", "end"): z},
                        jerk_weight=1.0 if cost is None else 1e-6, jerk_continuous=continuous)
    colloc = Collocation(scheme="hermite-simpson", intervals=N, duration=1.0,
                         knots=graded_knots(N, 1.0, refine))
    nlp = ocp.transcribe(colloc)
    res = solve_nlp(nlp, guess=np.zeros(nlp.layout.size), verbose=False, tol=1e-12)
    assert res.success, res.status
    return colloc, res


@pytest.mark.parametrize("refine", [1.0, 4.0])
def test_jerk_continuous_spline_is_c3_and_converges(refine):
    errors = []
    for N in (4, 8, 16):
        colloc, res = _min_jerk(N, True, refine)
        Q, V, A = (res.values[k] for k in "qva")
        tk = colloc.knot_times[1:-1]
        left = colloc.sample(Q, V, A, tk - 1e-9)[3][:, 0]
        right = colloc.sample(Q, V, A, tk + 1e-9)[3][:, 0]
        assert np.abs(left - right).max() < 1e-5 * np.abs(right).max(), (left, right)
        errors.append(res.objective - 720.0)
    # a C³ spline cannot beat the smooth optimum; the gap closes at least quadratically
    assert all(e > -1e-6 for e in errors), errors
    assert errors[1] < errors[0] / 4 and errors[2] < errors[1] / 4, errors


@pytest.mark.parametrize("continuous", [False, True])
def test_jerk_jumps_only_without_continuity(continuous):
    """min ∫ v² + 1e-3 a² with v = a = 0 at both ends: the optimum has boundary layers,
    Hermite–Simpson's jerk jumps at the knots; the C³ spline's does not."""
    colloc, res = _min_jerk(8, continuous, cost=lambda q, v, a: v ** 2 + 1e-3 * a ** 2)
    Q, V, A = (res.values[k] for k in "qva")
    tk = colloc.knot_times[1:-1]
    right = colloc.sample(Q, V, A, tk + 1e-9)[3][:, 0]
    jump = np.abs(right - colloc.sample(Q, V, A, tk - 1e-9)[3][:, 0]).max()
    if continuous:
        assert jump < 1e-6 * np.abs(right).max(), jump
    else:
        assert jump > 0.1 * np.abs(right).max(), jump


class _Model:
    """Two motors: joint 0 AE (C, Bxi), joint 1 AR."""
    index_motor = np.array([0, 1])
    index_AE = np.array([0])
    stiffness = np.array([2.0e4, 0.0])
    damping = np.array([30.0, 0.0])
    motor_I = np.array([0.0229, 0.0229])
    motor_B = np.array([0.0328, 0.0328])
    motor_S = np.array([0.0022, 0.0022])
    joint_names = ("a", "b")


def test_voltage_map_is_eq16():
    from flexitraj.ocp.motor_rows import MotorSide
    ms = MotorSide(_Model())
    rng = np.random.default_rng(1)
    K = 5
    dd, p, pd = rng.normal(size=(1, K)) * 1e-1, rng.normal(size=(2, K)) * 50, rng.normal(size=(1, K)) * 500
    v, a = rng.normal(size=(2, K)), rng.normal(size=(2, K)) * 10
    u = ms.voltage(np.vstack([dd, p, pd]), v, a)
    C, B = 2.0e4, 30.0
    xi, dxi, ddxi = (x[0] for x in ms.deflections(np.vstack([dd, p, pd])))
    assert B * dxi + C * xi == pytest.approx(-p[0], rel=1e-12)          # eq. 15
    assert B * ddxi + C * dxi == pytest.approx(-pd[0], rel=1e-12)       # its time derivative
    np.testing.assert_array_equal(ddxi, dd[0])
    xi = xi[None, :]
    I, Bm, S = 0.0229, 0.0328, 0.0022
    u_ae = I * (a[0] - ddxi) + Bm * (v[0] - dxi) - S * (C * xi[0] + B * dxi)   # eq. 16
    u_ar = I * a[1] + Bm * v[1] + S * p[1]                                     # eq. 17
    np.testing.assert_allclose(u[0], u_ae, rtol=1e-12)
    np.testing.assert_allclose(u[1], u_ar, rtol=1e-12)
    # the same map on casadi symbols (the NLP's rows and objective)
    E = ca.MX.sym("e", 4, K)
    Vs, As = ca.MX.sym("v", 2, K), ca.MX.sym("a", 2, K)
    f = ca.Function("u", [E, Vs, As], [ms.voltage(E, Vs, As)])
    np.testing.assert_allclose(np.array(f(np.vstack([dd, p, pd]), v, a)), u, rtol=1e-12)


def test_snap_quadratic_is_the_integral_of_the_snap_squared():
    """a(t) = 3 t² - t on a graded grid: snap = 6, ∫_0^T 36 dt = 36 T."""
    c = Collocation(scheme="hermite-simpson", intervals=5, duration=0.8,
                    knots=graded_knots(5, 0.8, 3.0))
    a = 3 * c.t ** 2 - c.t
    assert a @ c.snap_quadratic() @ a == pytest.approx(36 * 0.8, rel=1e-12)


def test_load_rate_uses_the_jerk_the_le_dynamics_imply():
    """``motor.load_rate_function`` on halfstep13_soft (LE sole x, y): along a motion in
    which the LE coordinates obey eq. 14 exactly (integrated by scipy, rtol 1e-11, for a
    prescribed smooth motion of the other coordinates) the load rate equals the central
    difference of the load torque along it, whatever jerk is passed on the LE rows (here
    garbage): the LE jerk is the one their dynamics imply, so the motor side does not
    see the jumps of the Hermite–Simpson LE jerk at the knots."""
    import flexitraj as ft
    from flexitraj.model.spring_inverse import load_rate_function

    problem = ft.load_problem(PROBLEMS / "halfstep13_soft.toml")
    model = ft.build_model(problem.robot)
    le = np.asarray(model.index_LE, int)
    other = np.setdiff1d(np.arange(model.n), le)
    assert le.size == 2
    P = model.casadi["load_torque"]
    C, Bxi, q_rest = (np.asarray(x, float)[le] for x in (model.stiffness, model.damping,
                                                        model.q_rest))
    rng = np.random.default_rng(3)
    amp, w, ph = rng.uniform(0.05, 0.2, model.n), rng.uniform(2, 8, model.n), rng.uniform(0, 6, model.n)

    def prescribed(t):
        """q, v, a, jerk of the non-LE coordinates (sinusoids) at time t."""
        s = amp * np.sin(w * t + ph)
        c = amp * np.cos(w * t + ph)
        return s, w * c, -w ** 2 * s, -w ** 3 * c

    def load(q, v, a):
        return np.array(P(q, v, a)).ravel()

    def le_accel(t, y):
        q, v, a, _ = prescribed(t)
        q[le], v[le], a[le] = y[:2], y[2:], 0.0
        base = load(q, v, a)
        H = np.column_stack([load(q, v, np.eye(model.n)[i] + a) - base for i in le])
        # eq. 14: P_L + Bxi v_L + C (q_L - q_rest) = 0, P affine in a
        return np.linalg.solve(H[le], -(base[le] + Bxi * v[le] + C * (q[le] - q_rest)))

    y0 = np.zeros(4)
    sol = solve_ivp(lambda t, y: np.concatenate([y[2:], le_accel(t, y)]), (0.0, 0.2), y0,
                    rtol=1e-11, atol=1e-12, dense_output=True, method="DOP853")

    def state(t):
        q, v, a, j = prescribed(t)
        y = sol.sol(t)
        q[le], v[le] = y[:2], y[2:]
        a[le] = le_accel(t, y)
        return q, v, a, j

    rate = load_rate_function(model)
    d = 1e-5
    for t in (0.05, 0.1, 0.15):
        q, v, a, j = state(t)
        j[le] = rng.normal(size=le.size) * 1e3          # not the LE jerk: must not matter
        dP = np.array(rate(q, v, a, j)).ravel()
        fd = (load(*state(t + d)[:3]) - load(*state(t - d)[:3])) / (2 * d)
        scale = np.abs(fd).max()
        assert np.abs(dP - fd).max() < 1e-6 * scale, (t, np.abs(dP - fd).max(), scale)


class _Model3:
    """Three AE joints (C/Bxi = 10, 1000, 18 1/s) and one AR motor."""
    index_motor = np.array([0, 1, 2, 3])
    index_AE = np.array([0, 1, 2])
    stiffness = np.array([300.0, 3.0e4, 540.0, 0.0])
    damping = np.array([30.0, 30.0, 30.0, 0.0])
    motor_I = np.full(4, 0.0229)
    motor_B = np.full(4, 0.0328)
    motor_S = np.full(4, 0.0022)
    joint_names = ("a", "b", "c", "d")


def test_rest_row_at_T_only_on_the_resolved_joints():
    """With a last step of 5 ms, ``|lambda| h`` = 0.05, 5, 0.09: the rest row ``dxi(T) = 0``
    (``Bxi ddxi + pd = 0``) is kept on the first and third joints only, and reads their
    own values; the start's on all three."""
    from flexitraj.ocp.motor_rows import MotorSide
    ms = MotorSide(_Model3())
    # the first steps shorter: the rows must read the last one
    t = np.array([0.0, 1e-5, 2e-5, 0.01, 0.02, 0.03, 0.04, 0.045, 0.05])
    np.testing.assert_array_equal(ms.resolved_rest(0.005), [True, False, True])
    np.testing.assert_array_equal(ms.resolved_rest(1e-5), [True, True, True])
    E = ca.SX.sym("e", ms.size, t.size)
    Z = {"e": E, "v": ca.SX.zeros(4, t.size), "a": ca.SX.zeros(4, t.size)}
    rows = {name: expr for expr, _, _, name in ms.linear_rows(t, 100.0)(None, Z)}
    val = np.arange(ms.size * t.size, dtype=float) + 1.0
    dd, _, pd = ms.split(val.reshape(ms.size, t.size, order="F"))
    f = ca.Function("f", [ca.vec(E)], [rows["AE static end (dxi = 0)"],
                                         rows["AE static start (dxi = 0)"]])
    end, start = (np.ravel(np.array(x)) for x in f(val))
    scale = 0.05 / 100.0
    np.testing.assert_allclose(end, ((30.0 * dd + pd) * scale)[[0, 2], -1], rtol=1e-12)
    np.testing.assert_allclose(start, ((30.0 * dd + pd) * scale)[:, 0], rtol=1e-12)


def test_step_rows_hold_on_the_exact_motor_side():
    """The NLP's rows of the motor side (``MotorSide.linear_rows``: the exact steps of
    ``ddxi``, the C² spline of the load, the static start) vanish on the motor side
    that ``MotorSide.guess`` builds by its own step recursion, on a graded grid whose
    ``|lambda| h`` runs from 0.005 to 10 (the quadrature's and the recurrence's
    branches of the moments); and they do not on a perturbed one."""
    from flexitraj.ocp.motor_rows import MotorSide
    ms = MotorSide(_Model3())
    h = np.geomspace(5e-4, 1e-2, 12)
    t = np.concatenate([[0.0], np.cumsum(h)])
    P = np.zeros((t.size, 4))
    P[:, :3] = 30 * np.sin(np.pi * t / t[-1])[:, None] ** 2 * np.array([1.0, -2.0, 0.5])
    P[:, 3] = 4.0
    E = ms.guess(t, P)
    Es = ca.SX.sym("e", ms.size, t.size)
    Z = {"e": Es, "v": ca.SX.zeros(4, t.size), "a": ca.SX.zeros(4, t.size)}
    rows = ms.linear_rows(t, 100.0, static=("start",))(None, Z)
    names = [name for _, _, _, name in rows]
    assert "AE deflection acceleration step (eq. 15 twice differentiated, exact)" in names
    f = ca.Function("g", [Es], [ca.vertcat(*[ca.vec(r) for r, _, _, _ in rows])])
    g = np.ravel(np.array(f(E)))
    assert np.abs(g).max() < 1e-10, np.abs(g).max()
    bad = E.copy()
    bad[1, 6] *= 1.01                                    # one ddxi off by 1 %
    assert np.abs(np.ravel(np.array(f(bad)))).max() > 1e-4


def test_chained_guess_meets_the_switch_rows_and_eq15():
    """The motor-side guess of consecutive phases (``chain_guess``, a walk's) across a
    switch where the load jumps (the tree's root changes): the load rate is one C²
    spline (the rows of each phase and ``walk_links``'s switch row hold, ``pd``
    continuous, clamped to 0 at both ends), the deflection is continuous, and ``xi``
    agrees with eq. 15 integrated by scipy through both phases for the same
    Hermite-interpolated load (jumping at the switch)."""
    from flexitraj.common.hermite import hermite
    from flexitraj.ocp.motor_rows import MotorSide, chain_guess
    sides = [MotorSide(_Model3()), MotorSide(_Model3())]
    times = [np.concatenate([[0.0], np.cumsum(np.linspace(0.004, 0.012, 16))]),
             np.concatenate([[0.0], np.cumsum(np.full(10, 0.01))])]
    T0 = times[0][-1]
    loads = []
    for k, t in enumerate(times):
        tg = t + (T0 if k else 0.0)
        P = np.zeros((t.size, 4))
        P[:, 0] = 40 * np.sin(3 * tg) + 5 + 0.5 * k       # the jump: 0.5 N m at the switch
        P[:, 1] = 20 * np.cos(5 * tg) - 2 * k
        P[:, 2] = 3 * tg + 10 * tg ** 2
        P[:, 3] = 1.0
        loads.append(P)
    E = chain_guess(sides, times, loads)
    parts = [ms.split(e) for ms, e in zip(sides, E)]
    pA = [P[:, :3].T for P in loads]
    (dd0, _, pd0), (dd1, _, pd1) = parts
    # the spline's rows: interior knots of each phase, the switch row, the ends
    for t, p, pd in ((times[0], pA[0], pd0), (times[1], pA[1], pd1)):
        h0, h1 = np.diff(t)[:-1], np.diff(t)[1:]
        r = (pd[:, :-2] / h0 + 2 * pd[:, 1:-1] * (1 / h0 + 1 / h1) + pd[:, 2:] / h1
             - 3 * ((p[:, 1:-1] - p[:, :-2]) / h0 ** 2 + (p[:, 2:] - p[:, 1:-1]) / h1 ** 2))
        assert np.abs(r).max() < 1e-9 * np.abs(p).max() / h0.min() ** 2
    g0, g1 = np.diff(times[0])[-1], np.diff(times[1])[0]
    sw = (pd0[:, -2] / g0 + 2 * pd1[:, 0] * (1 / g0 + 1 / g1) + pd1[:, 1] / g1
          - 3 * ((pA[1][:, 0] - pA[0][:, -2]) / g0 ** 2 + (pA[1][:, 1] - pA[1][:, 0]) / g1 ** 2))
    assert np.abs(sw).max() < 1e-9 * np.abs(pA[1]).max() / g1 ** 2
    np.testing.assert_allclose(pd0[:, -1], pd1[:, 0], rtol=1e-12, atol=1e-9)
    assert np.abs(pd0[:, 0]).max() < 1e-9 and np.abs(pd1[:, -1]).max() < 1e-9
    # the deflection is continuous at the switch; its rate jumps with the load
    xs = [ms.deflections(e) for ms, e in zip(sides, E)]
    np.testing.assert_allclose(xs[0][0][:, -1], xs[1][0][:, 0], rtol=1e-10, atol=1e-14)
    # eq. 15 through both phases: C xi + Bxi dxi = -p, from the static start
    ms = sides[0]
    for j in range(3):
        def load(tt, j=j):
            k = 0 if tt < T0 else 1
            t, p, pd = times[k], pA[k][j], (pd0, pd1)[k][j]
            s = tt - (T0 if k else 0.0)
            i = min(int(np.searchsorted(t, s, side="right") - 1), t.size - 2)
            h = t[i + 1] - t[i]
            return hermite(p[i], pd[i], p[i + 1], pd[i + 1], h, (s - t[i]) / h)
        C, B = ms.C[j], ms.Bxi[j]
        t_all = np.concatenate([times[0], T0 + times[1][1:]])
        sol = solve_ivp(lambda tt, x: [-(load(tt) + C * x[0]) / B], (0, t_all[-1]),
                        [-pA[0][j, 0] / C], t_eval=t_all, method="Radau", rtol=1e-12,
                        atol=1e-15, max_step=5e-4)
        xi = np.concatenate([xs[0][0][j], xs[1][0][j, 1:]])
        np.testing.assert_allclose(xi, sol.y[0], rtol=0, atol=1e-7 * np.abs(sol.y[0]).max())


def test_chained_guess_closes_a_periodic_gait():
    """With ``closing`` (a periodic gait's relabelling of the AE joints, here a signed
    3-cycle, not its own inverse): the load rate and the deflection at the start are the relabelled
    ones at the end, and the closing switch's spline row (``walk_links``'s, the last
    phase's end joined to the first one's start) holds, with a load that jumps there."""
    from flexitraj.ocp.motor_rows import MotorSide, chain_guess
    sides = [MotorSide(_Model3()), MotorSide(_Model3())]
    times = [np.concatenate([[0.0], np.cumsum(np.linspace(0.006, 0.012, 12))]),
             np.concatenate([[0.0], np.cumsum(np.full(8, 0.01))])]
    S = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])   # S != S^T
    rng = np.random.default_rng(3)
    loads = [np.column_stack([20 * np.sin(7 * t + k) + rng.normal(0, 0.1, t.size)
                              for k in range(4)]) for t in times]
    E = chain_guess(sides, times, loads, closing=S)
    (dd0, _, pd0), (dd1, _, pd1) = (ms.split(e) for ms, e in zip(sides, E))
    pA = [P[:, :3].T for P in loads]
    np.testing.assert_allclose(pd0[:, 0], S @ pd1[:, -1], atol=1e-9)
    np.testing.assert_allclose(pd0[:, -1], pd1[:, 0], atol=1e-9)
    xs = [ms.deflections(e)[0] for ms, e in zip(sides, E)]
    np.testing.assert_allclose(xs[0][:, 0], S @ xs[1][:, -1], rtol=0,
                               atol=1e-10 * np.abs(xs[1]).max())
    np.testing.assert_allclose(xs[0][:, -1], xs[1][:, 0], rtol=0,
                               atol=1e-10 * np.abs(xs[1]).max())
    g0, g1 = np.diff(times[1])[-1], np.diff(times[0])[0]
    row = (S @ pd1[:, -2] / g0 + 2 * pd0[:, 0] * (1 / g0 + 1 / g1) + pd0[:, 1] / g1
           - 3 * ((pA[0][:, 0] - S @ pA[1][:, -2]) / g0 ** 2
                  + (pA[0][:, 1] - pA[0][:, 0]) / g1 ** 2))
    assert np.abs(row).max() < 1e-9 * np.abs(pA[0]).max() / g1 ** 2
    for t, p, pd in ((times[0], pA[0], pd0), (times[1], pA[1], pd1)):
        h0, h1 = np.diff(t)[:-1], np.diff(t)[1:]
        r = (pd[:, :-2] / h0 + 2 * pd[:, 1:-1] * (1 / h0 + 1 / h1) + pd[:, 2:] / h1
             - 3 * ((p[:, 1:-1] - p[:, :-2]) / h0 ** 2 + (p[:, 2:] - p[:, 1:-1]) / h1 ** 2))
        assert np.abs(r).max() < 1e-9 * np.abs(p).max() / h0.min() ** 2
