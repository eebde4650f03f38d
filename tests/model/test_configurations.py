"""Any joint-type assignment of the 13 joints of halfstep13 builds a consistent model.

Hypothesis draws AE/LE/AR/LR for the 13 joints of DESIGN §8 (the 12 always-locked
joints stay LR). For each assignment: the sizes follow from the counts, and at the
static equilibrium of ``static_state(q)`` the elastic dynamics stand still under the
static motor voltages, derived from eqs. 14-17 with dq = ddq = dtheta = ddtheta = 0:

    elastic (AE, LE):  0 = P + C xi                  ->  C xi = -P
    AE motor:          u = -S (C xi)                 ->  u = -S C xi  (= S P)
    AR motor:          u = S P

where ``P = load_torque(q, 0, 0)`` is the gravity load, itself checked against
``M g d z_com / dq`` by central differences of ``model.com``.
"""
from __future__ import annotations

import dataclasses

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import flexitraj as ft

from paths import PROBLEMS, ROOT

THIRTEEN = ("sole_z", "sole_x", "sole_y", "r_ankle_x", "r_ankle_y", "r_knee", "r_hip_y",
            "r_hip_x", "l_hip_x", "l_hip_y", "l_knee", "l_ankle_y", "l_ankle_x")
TYPES = ("AE", "LE", "AR", "LR")

_BASE = {}


def _base():
    if "robot" not in _BASE:
        _BASE["robot"] = ft.load_problem(PROBLEMS / "halfstep13.toml").robot
    return _BASE["robot"]


def test_thirteen_joints_present():
    r = _base()
    names = [j.name for j in r.joints]
    assert set(THIRTEEN) <= set(names)
    others = [j for j in r.joints if j.name not in THIRTEEN]
    assert len(others) == 12 and all(j.type == "LR" for j in others)
    assert all(r.joint(nm).stiffness > 0 for nm in THIRTEEN)


@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(types=st.lists(st.sampled_from(TYPES), min_size=13, max_size=13),
       seed=st.integers(0, 2 ** 31 - 1))
def test_random_configuration(types, seed):
    base = _base()
    assign = dict(zip(THIRTEEN, types))
    robot = base.with_joints([dataclasses.replace(j, type=assign[j.name], q_locked=0.0)
                              if j.name in assign else j for j in base.joints])
    model = ft.build_model(robot)

    # ---- sizes and orders
    file_types = [j.type for j in robot.joints]
    n = sum(t != "LR" for t in file_types)
    n_ae = file_types.count("AE")
    n_ar = file_types.count("AR")
    assert model.n == n
    assert model.n_theta == n_ae
    assert model.nu == n_ae + n_ar
    assert model.nx == 2 * n + 2 * n_ae
    s = model.structure
    assert (s.ne, s.eo, s.nr, s.nc) == (file_types.count("LE"), n_ae, n_ar,
                                         file_types.count("LR"))
    assert (s.n, s.nx, s.nu) == (model.n, model.nx, model.nu)
    assert tuple(model.joint_names) == tuple(j.name for j in robot.joints if j.type != "LR")
    assert tuple(model.motor_names) == tuple(j.name for j in robot.joints
                                             if j.type in ("AE", "AR"))
    assert tuple(model.elastic_motor_names) == tuple(j.name for j in robot.joints
                                                     if j.type == "AE")
    if n == 0:
        return

    # ---- static equilibrium
    rng = np.random.default_rng(seed)
    q_req = rng.uniform(-0.15, 0.15, n)
    x = model.static_state(q_req)
    assert x.shape == (model.nx,)
    q, dq, theta, dtheta = model.split_state(x)
    jt = dict(zip(model.joint_names, [robot.joint(nm).type for nm in model.joint_names]))
    kinds = np.array([jt[nm] for nm in model.joint_names])
    # AE/AR link angles are where we asked; dq = dtheta = 0
    np.testing.assert_array_equal(q[kinds != "LE"], q_req[kinds != "LE"])
    np.testing.assert_array_equal(dq, 0.0)
    np.testing.assert_array_equal(dtheta, 0.0)

    zero = np.zeros(n)
    P = model.load_torque(q, zero, zero)
    Pscale = max(np.max(np.abs(P)), 1.0)

    # P is the gravity load: M g dz_com/dq (central differences; independent route)
    M, g = robot.total_mass, -robot.gravity[2]
    h = 1e-5
    P_fd = np.array([M * g * (model.com(q + h * e)[2] - model.com(q - h * e)[2]) / (2 * h)
                     for e in np.eye(n)])
    assert np.max(np.abs(P - P_fd)) <= 1e-7 * Pscale, (P, P_fd)

    # elastic joints: spring torque C xi = -P
    C = np.array([robot.joint(nm).stiffness for nm in model.joint_names])
    xi = np.zeros(n)
    ae = kinds == "AE"
    le = kinds == "LE"
    xi[ae] = q[ae] - theta
    xi[le] = q[le] - 0.0                      # rest angle q_locked = 0
    np.testing.assert_allclose(model.deflection(q, theta), xi, rtol=0, atol=1e-15)
    el = ae | le
    if el.any():
        assert np.max(np.abs(C[el] * xi[el] + P[el])) <= 1e-9 * Pscale, \
            (C[el] * xi[el], -P[el])

    # static motor voltages (eqs. 16, 17) hold everything still
    S = {nm: robot.joint(nm).motor.S for nm in model.motor_names}
    idx = {nm: i for i, nm in enumerate(model.joint_names)}
    u = np.array([-S[nm] * C[idx[nm]] * xi[idx[nm]] if jt[nm] == "AE" else S[nm] * P[idx[nm]]
                  for nm in model.motor_names])
    dx = model.state_derivative(x, u)
    assert dx.shape == (model.nx,)
    assert np.max(np.abs(dx)) <= 1e-8, np.max(np.abs(dx))

    # control: a small voltage error on any motor (or a missing one) moves the robot
    if model.nu:
        k = int(rng.integers(model.nu))
        du = np.zeros(model.nu)
        du[k] = 1e-2
        assert np.max(np.abs(model.state_derivative(x, u + du))) > 1e-4
