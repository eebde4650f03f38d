"""Energy of the 13-DOF humanoid's elastic dynamics (state_derivative vs energy).

Undamped (every motor B = 0, every Bxi = 0) and unactuated (u = 0), the elastic
model is conservative: kinetic (links + rotors ``I/S dtheta^2 / 2``) plus potential
(gravity + springs) energy is constant. With the dampings on it is passive, and the
energy lost equals the dissipation integrated along the motion,
``sum Bxi dxi^2 + sum (B/S) dtheta^2`` (AR joints: ``(B/S) dq^2``), which follows from
eqs. 14-17 with u = 0.

Stiffnesses are lowered (AE 1e3, LE sole 2e3 N m/rad, the sole above the ~700 N m/rad
of gravity so that it still holds the robot up) to keep the spring modes slow enough for
an explicit integrator; every term of the model is still exercised. The passivity
test keeps the description's dampings (Bxi 10..100 N m s/rad, motor B = 0.0328 V s/rad).
"""
from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import flexitraj as ft

from paths import PROBLEMS, ROOT
C_AE, C_LE = 1.0e3, 2.0e3


def _robot(name, *, damped, damping_scale=1.0):
    r = ft.load_problem(PROBLEMS / f"{name}.toml").robot
    joints = []
    for j in r.joints:
        if j.type == "LR":
            joints.append(j)
            continue
        C = C_LE if j.type == "LE" else C_AE
        Bxi = j.damping * damping_scale if damped else 0.0
        B = j.motor.B if damped else 0.0
        joints.append(dataclasses.replace(j, stiffness=C if j.elastic else j.stiffness,
                                          damping=Bxi,
                                          motor=ft.Motor(j.motor.I, B, j.motor.S)))
    return r.with_joints(joints)


def _initial_state(model, seed):
    rng = np.random.default_rng(seed)
    x = model.static_state(rng.normal(scale=0.05, size=model.n))
    return x + rng.normal(scale=0.02, size=model.nx)


def _energy_traj(model, Y):
    """K, V along the columns of Y (nx × N)."""
    Ef = model.casadi["energy"].map(Y.shape[1])
    K, V = Ef(ca.DM(Y))
    return np.array(K).ravel(), np.array(V).ravel()


@pytest.mark.parametrize("name", ["halfstep13", "halfstep13_soft"])
def test_conservative(name):
    model = ft.build_model(_robot(name, damped=False))
    assert np.all(model.damping == 0.0) and np.all(model.motor_B == 0.0)
    f = model.casadi["state_derivative"]
    u0 = ca.DM.zeros(model.nu)
    x0 = _initial_state(model, seed=1)
    sol = solve_ivp(lambda t, x: np.array(f(x, u0)).ravel(), (0.0, 1.0), x0,
                    method="DOP853", rtol=1e-12, atol=1e-12)
    assert sol.success, sol.message
    K, V = _energy_traj(model, sol.y)
    E = K + V
    # it really moved: joints swing far, energy flows between K and V
    q = sol.y[:model.n]
    assert np.max(np.abs(q - q[:, :1])) > 0.3
    assert K.max() > 50.0
    scale = abs(E[0])                       # ~ m g h_com ~ 700 J
    drift = np.max(np.abs(E - E[0]))
    assert drift <= 1e-7 * scale, f"energy drift {drift:.3e} J of {scale:.3e} J"
    # the check can fail: energy of a slightly wrong state derivative drifts
    bad = solve_ivp(lambda t, x: np.array(f(x, u0)).ravel() * (1 + 1e-4 * (np.arange(x.size)
                    >= model.n)), (0.0, 0.2), x0, method="DOP853", rtol=1e-12, atol=1e-12)
    Kb, Vb = _energy_traj(model, bad.y)
    assert np.max(np.abs(Kb + Vb - E[0])) > 1e3 * drift


def _dissipation(model, x):
    q, dq, th, dth = model.split_state(x)
    dxi = np.zeros(model.n)
    dxi[model.index_AE] = dq[model.index_AE] - dth
    dxi[model.index_LE] = dq[model.index_LE]
    motor_rate = model.motor_angles(dq, dth)          # dtheta (AE) or dq (AR)
    return float(np.sum(model.damping * dxi ** 2)
                 + np.sum(model.motor_B / model.motor_S * motor_rate ** 2))


@pytest.mark.parametrize("name", ["halfstep13", "halfstep13_soft"])
def test_passive(name):
    """Dampings on, u = 0: E never increases, and E(t) + dissipated(t) = E(0)."""
    robot = _robot(name, damped=True)
    model = ft.build_model(robot)
    assert np.any(model.damping > 0.0) and np.all(model.motor_B > 0.0)
    # dissipation uses the description's values, independently of the model's arrays
    byname = {j.name: j for j in robot.joints}
    np.testing.assert_allclose(model.damping[model.index_AE],
                               [byname[nm].damping for nm in np.array(model.joint_names)[
                                   model.index_AE]])
    f = model.casadi["state_derivative"]
    u0 = ca.DM.zeros(model.nu)
    x0 = _initial_state(model, seed=2)
    nx = model.nx

    def rhs(t, y):
        return np.append(np.array(f(y[:nx], u0)).ravel(), _dissipation(model, y[:nx]))

    sol = solve_ivp(rhs, (0.0, 1.0), np.append(x0, 0.0), method="DOP853",
                    rtol=1e-11, atol=1e-11)
    assert sol.success, sol.message
    K, V = _energy_traj(model, sol.y[:nx])
    E, D = K + V, sol.y[nx]
    scale = abs(E[0])
    assert D[-1] > 1.0                                 # damping really acted
    assert np.all(np.diff(E) <= 1e-9 * scale), np.max(np.diff(E))
    balance = np.max(np.abs(E + D - E[0]))
    assert balance <= 1e-7 * scale, f"energy balance error {balance:.3e} J"
