"""Single elastic joint (AE pendulum) against closed-form references.

Robot: one revolute joint on the ground, axis horizontal (world -y), one link of
mass m whose CoM lies at distance L from the pivot, inertia about the pivot
``I_l = Izz_com + m L^2``; DC motor (I, B, S) behind a spring C (damping Bxi).

Geometry (derived, and checked below against ``model.com``): with
``origin.rpy = [pi/2, 0, 0]`` the joint frame maps local x -> world x and local
y -> world z, and ``theta0 = -pi/2`` makes q = 0 the *hanging-down* pose: the CoM
is at ``L (sin q, 0, -cos q)``. Potential ``V = -m g L cos q``, so the gravity
load torque is ``P = dV/dq = m g L sin q`` and the gravity stiffness about the
hanging-down pose is ``+m g L`` (about the upright pose q = pi it is ``-m g L``).

Linearized, undamped (B = 0, Bxi = 0), with J = I/S the reflected rotor inertia::

    I_l ddq      + k_g q + C (q - theta) = 0        (link, eq. 14 with P = I_l ddq + k_g q)
    J   ddtheta  + C (theta - q)         = 0        (motor, eq. 16 with u = 0, divided by S)

whose characteristic polynomial is
``I_l J s^4 + [C (I_l + J) + k_g J] s^2 + C k_g = 0``.
The seed's polynomial ``I_l J s^4 + [C (I_l + J) + m g L J] s^2 + C m g L`` is
this with ``k_g = +m g L``: it is the **hanging-down (stable) equilibrium**. The
upright equilibrium has ``k_g = -m g L`` (one real unstable pair).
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
M, L = 2.0, 0.5
IZZ = 0.05                      # about the CoM, about the joint axis
I_L = IZZ + M * L ** 2          # about the pivot
MI, MB, MS = 0.0229, 0.0328, 0.0022
J_ROT = MI / MS                 # reflected rotor inertia


def _robot_toml(C=100.0, jtype="AE"):
    return f"""
[robot]
name = "pendulum_ae"
gravity = [0.0, 0.0, -{G}]
[[robot.joints]]
name = "j"
parent = "ground"
type = "{jtype}"
dh = {{ theta0 = {-math.pi / 2!r} }}
origin = {{ rpy = [{math.pi / 2!r}, 0.0, 0.0] }}
stiffness = {C!r}
damping = 0.0
motor = {{ I = {MI}, B = 0.0, S = {MS} }}
mass = {M}
com = [{L}, 0.0, 0.0]
inertia = [0.01, {IZZ}, {IZZ}, 0.0, 0.0, 0.0]
"""


@pytest.fixture(scope="module")
def robot(tmp_path_factory):
    path = tmp_path_factory.mktemp("pend") / "pendulum_ae.toml"
    path.write_text(_robot_toml())
    return ft.load_robot(path)


def _variant(robot, *, jtype="AE", C=100.0, Bxi=0.0, B=0.0):
    j = robot.joints[0]
    return robot.with_joints([dataclasses.replace(
        j, type=jtype, stiffness=C, damping=Bxi, motor=ft.Motor(MI, B, MS))])


def _linearization(model, x0, u0):
    f = model.casadi["state_derivative"]
    x = ca.SX.sym("x", model.nx)
    u = ca.SX.sym("u", model.nu)
    A = ca.Function("A", [x, u], [ca.jacobian(f(x, u), x)])
    return np.array(A(x0, u0))


def _analytic_eigs(C, k_g):
    s2 = np.roots([I_L * J_ROT, C * (I_L + J_ROT) + k_g * J_ROT, C * k_g]).astype(complex)
    s = np.sqrt(s2)
    return np.concatenate([s, -s])


def _sort(e):
    e = np.asarray(e, complex)
    return e[np.lexsort((np.round(e.real, 9), np.round(e.imag, 9)))]


def test_geometry_matches_derivation(robot):
    m = ft.build_model(robot)
    for q in (0.0, 0.4, -1.1, math.pi):
        np.testing.assert_allclose(m.com([q]), [L * math.sin(q), 0.0, -L * math.cos(q)],
                                   atol=1e-14)
        # (mass_matrix of a 1-DOF model comes back with shape (1,), not (1, 1): reshape)
        np.testing.assert_allclose(np.reshape(m.mass_matrix([q]), (1, 1)), [[I_L]], rtol=1e-13)
        np.testing.assert_allclose(m.load_torque([q], [0.0], [0.0]),
                                   [M * G * L * math.sin(q)], rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("C", [30.0, 100.0, 2.0e4])
@pytest.mark.parametrize("pose", ["down", "up"])
def test_linearized_eigenvalues(robot, C, pose):
    """Eigenvalues of d(state_derivative)/dx vs roots of the quartic (1e-6 relative)."""
    m = ft.build_model(_variant(robot, C=C))
    assert m.nx == 4 and m.nu == 1 and m.n_theta == 1
    q0, k_g = (0.0, M * G * L) if pose == "down" else (math.pi, -M * G * L)
    x0 = m.static_state([q0])
    # the static state of a pendulum at its equilibria has no deflection
    np.testing.assert_allclose(x0, [q0, 0.0, q0, 0.0], atol=1e-12)
    np.testing.assert_allclose(m.state_derivative(x0, [0.0]), 0.0, atol=1e-12)
    eig = _sort(np.linalg.eigvals(_linearization(m, x0, [0.0])))
    ref = _sort(_analytic_eigs(C, k_g))
    scale = np.abs(ref)
    assert np.all(np.abs(eig - ref) <= 1e-6 * scale), (eig, ref)
    if pose == "down":       # purely oscillatory: two undamped modes
        assert np.all(np.abs(eig.real) <= 1e-9 * scale)
    else:                    # upright: one real unstable pair (C > m g L here)
        assert np.sum(eig.real > 1e-6) == 1


@pytest.mark.parametrize("q", [0.3, -0.8, 1.2, 2.5])
@pytest.mark.parametrize("C", [50.0, 2.0e4])
def test_static_deflection(robot, q, C):
    """xi = q - theta = -m g L sin(q) / C at the static state (C xi = -P, P = m g L sin q)."""
    m = ft.build_model(_variant(robot, C=C, B=MB, Bxi=3.0))
    x = m.static_state([q])
    qq, dq, th, dth = m.split_state(x)
    assert qq[0] == pytest.approx(q, abs=1e-15)
    xi = qq[0] - th[0]
    ref = -M * G * L * math.sin(q) / C
    assert xi == pytest.approx(ref, rel=1e-10, abs=1e-15)
    np.testing.assert_allclose(m.deflection(qq, th), [ref], rtol=1e-10)
    np.testing.assert_array_equal(dq, 0.0)
    np.testing.assert_array_equal(dth, 0.0)
    # holding it needs u = -S C xi (eq. 16 with ddtheta = dtheta = 0): then nothing moves
    u = np.array([-MS * C * xi])
    dx = m.state_derivative(x, u)
    np.testing.assert_allclose(dx, 0.0, atol=1e-9)
    # and a different voltage does not hold it (the check can fail)
    assert np.max(np.abs(m.state_derivative(x, u + 1e-3))) > 1e-3


# ------------------------------------------------------------------ C -> infinity
T_SIM = 0.5


def _u(t):
    return np.array([0.05 * (1.0 - math.cos(2.0 * math.pi * t / T_SIM))])


def _simulate(model, ts):
    f = model.casadi["state_derivative"]
    x = ca.SX.sym("x", model.nx)
    u = ca.SX.sym("u", model.nu)
    jf = ca.Function("jf", [x, u], [ca.jacobian(f(x, u), x)])
    sol = solve_ivp(lambda t, y: np.array(f(y, _u(t))).ravel(), (0.0, T_SIM),
                    np.zeros(model.nx), method="Radau", rtol=1e-10, atol=1e-12,
                    jac=lambda t, y: np.array(jf(y, _u(t))), t_eval=ts)
    assert sol.success, sol.message
    return sol.y


def test_rigid_limit(robot):
    """AE -> AR as C -> infinity, same voltage input, from rest hanging down."""
    ts = np.linspace(0.0, T_SIM, 1001)
    q_ar = _simulate(ft.build_model(_variant(robot, jtype="AR", B=MB)), ts)[0]

    # independent reference for the AR joint: (I_l + I/S) ddq + (B/S) dq + m g L sin q = u/S
    def rigid(t, y):
        return [y[1], (_u(t)[0] / MS - MB / MS * y[1] - M * G * L * math.sin(y[0]))
                / (I_L + J_ROT)]
    ref = solve_ivp(rigid, (0.0, T_SIM), [0.0, 0.0], method="DOP853", rtol=1e-12,
                    atol=1e-14, t_eval=ts).y[0]
    np.testing.assert_allclose(q_ar, ref, atol=1e-8)
    assert np.max(np.abs(q_ar)) > 0.2        # the input really moves the link

    errs = []
    for C in (1e3, 1e4, 1e5, 1e6):
        q_ae = _simulate(ft.build_model(_variant(robot, jtype="AE", C=C, B=MB)), ts)[0]
        errs.append(np.max(np.abs(q_ae - q_ar)))
    errs = np.array(errs)
    # the deflection is O(P/C): each decade of C must shrink the gap (measured ~10x)
    assert np.all(errs[1:] < errs[:-1] / 5.0), errs
    assert errs[-1] < 1e-5, errs
    assert errs[0] > 1e-4, errs              # and at C = 1e3 the spring visibly matters
