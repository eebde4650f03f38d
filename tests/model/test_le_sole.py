"""LE joint (passive spring, e.g. the foot sole) under an inverted pendulum.

One revolute joint on the ground, axis horizontal (world -y; ``origin.rpy = [pi/2, 0, 0]``),
``theta0 = +pi/2`` so that at q = 0 the link points straight up: the CoM (mass m at
distance h from the pivot) is at ``h (-sin q, 0, cos q)``. Potential
``V = m g h cos q + C q^2 / 2`` (rest angle 0), so about q = 0 the stiffness is
``C - m g h`` and the small-oscillation frequency is
``omega = sqrt((C - m g h) / I_pivot)``, ``I_pivot = Izz_com + m h^2``.
"""
from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import flexitraj as ft

G = 9.81
M, H = 5.0, 0.8
IZZ = 0.2
I_P = IZZ + M * H ** 2


def _toml(C):
    return f"""
[robot]
name = "sole_pendulum"
gravity = [0.0, 0.0, -{G}]
[[robot.joints]]
name = "sole"
parent = "ground"
type = "LE"
dh = {{ theta0 = {math.pi / 2!r} }}
origin = {{ rpy = [{math.pi / 2!r}, 0.0, 0.0] }}
stiffness = {C!r}
damping = 0.0
q_locked = 0.0
mass = {M}
com = [{H}, 0.0, 0.0]
inertia = [0.05, {IZZ}, {IZZ}, 0.0, 0.0, 0.0]
"""


@pytest.fixture(scope="module")
def robot(tmp_path_factory):
    path = tmp_path_factory.mktemp("le") / "sole_pendulum.toml"
    path.write_text(_toml(500.0))
    return ft.load_robot(path)


def _with(robot, C, Bxi=0.0):
    return robot.with_joints([dataclasses.replace(robot.joints[0], stiffness=C, damping=Bxi)])


def _omega(C):
    return math.sqrt((C - M * G * H) / I_P)


def test_structure_and_geometry(robot):
    m = ft.build_model(robot)
    assert (m.n, m.n_theta, m.nu, m.nx) == (1, 0, 0, 2)
    assert m.structure.ne == 1
    for q in (0.0, 0.2, -0.5):
        np.testing.assert_allclose(m.com([q]), [-H * math.sin(q), 0.0, H * math.cos(q)],
                                   atol=1e-14)
    # the rest pose is an equilibrium: nothing moves, no deflection
    x0 = m.static_state([0.0])
    np.testing.assert_allclose(x0, [0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(m.state_derivative(x0, np.zeros(0)), 0.0, atol=1e-12)


@pytest.mark.parametrize("C", [60.0, 500.0, 2.0e4])
def test_linearized_frequency(robot, C):
    m = ft.build_model(_with(robot, C))
    f = m.casadi["state_derivative"]
    x = ca.SX.sym("x", 2)
    u = ca.SX.sym("u", 0)
    A = np.array(ca.Function("A", [x, u], [ca.jacobian(f(x, u), x)])([0.0, 0.0], []))
    eig = np.linalg.eigvals(A)
    w = _omega(C)
    np.testing.assert_allclose(np.sort(eig.imag), [-w, w], rtol=1e-10)
    np.testing.assert_allclose(eig.real, 0.0, atol=1e-10 * w)
    # A = [[0, 1], [-(C - m g h)/I, 0]] exactly
    np.testing.assert_allclose(A, [[0.0, 1.0], [-w ** 2, 0.0]], rtol=1e-12, atol=1e-12)


def test_soft_spring_below_gravity_is_unstable(robot):
    """C < m g h: the sole cannot hold the pendulum up (real eigenvalue pair)."""
    C = 0.5 * M * G * H
    m = ft.build_model(_with(robot, C))
    f = m.casadi["state_derivative"]
    x = ca.SX.sym("x", 2)
    u = ca.SX.sym("u", 0)
    A = np.array(ca.Function("A", [x, u], [ca.jacobian(f(x, u), x)])([0.0, 0.0], []))
    lam = math.sqrt((M * G * H - C) / I_P)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(A).real), [-lam, lam], rtol=1e-10)


@pytest.mark.parametrize("C", [60.0, 500.0])
def test_simulated_period(robot, C):
    """Period from upward zero crossings of a small free oscillation equals 2 pi / omega."""
    m = ft.build_model(_with(robot, C))
    f = m.casadi["state_derivative"]
    w = _omega(C)
    T = 2.0 * math.pi / w
    q0 = 1e-4                                 # amplitude: nonlinear shift ~ q0^2 ~ 1e-8

    def up(t, y):
        return y[0]
    up.direction = 1.0
    sol = solve_ivp(lambda t, y: np.array(f(y, [])).ravel(), (0.0, 5.2 * T), [q0, 0.0],
                    method="DOP853", rtol=1e-12, atol=1e-16, events=up)
    assert sol.success
    tc = sol.t_events[0]
    assert len(tc) == 5
    period = np.diff(tc).mean()
    assert period == pytest.approx(T, rel=1e-6)
    # the first upward crossing happens at 3/4 of the period (q = q0 cos w t)
    assert tc[0] == pytest.approx(0.75 * T, rel=1e-6)
    # undamped: amplitude kept
    assert np.max(np.abs(sol.y[0])) == pytest.approx(q0, rel=1e-6)


def test_static_sag(robot):
    """Off-rest static balance of the sole spring: C q = m g h sin q (q_rest = 0).

    static_state keeps AE/AR angles and lets LE joints settle; with a rest angle the
    spring sags the pendulum until ``C (q - q_rest) = m g h sin q``.
    """
    C, q_rest = 500.0, 0.1
    r = robot.with_joints([dataclasses.replace(robot.joints[0], stiffness=C, q_locked=q_rest)])
    m = ft.build_model(r)
    x = m.static_state([q_rest])
    q = x[0]
    assert C * (q - q_rest) == pytest.approx(M * G * H * math.sin(q), rel=1e-10)
    assert q > q_rest * 1.05                     # gravity really tipped it further
    np.testing.assert_allclose(m.state_derivative(x, []), 0.0, atol=1e-9)
