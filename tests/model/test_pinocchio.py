"""flexitraj's dynamics against Pinocchio, an independent implementation.

The Pinocchio model is built straight from ``robot.joints`` (``tests/pinocchio_ref.py``:
``pin.SE3``/``pin.Inertia``, LR joints folded in as fixed placements), not from the URDF
exporter and not from flexitraj's kinematics. For each robot, at 50 seeded random
states: H vs ``pin.crba``, h vs ``pin.rnea(q, v, 0)``, P vs ``pin.rnea(q, v, a)``, the
platform wrench vs the root-joint forces of ``pin.rnea``, and the forward dynamics
(``state_derivative``) vs ``pin.aba`` with the motors' armature ``I/S``. Everything to
1e-9 relative to the norm of the Pinocchio value. ``slidetree`` has prismatic joints (a
root, an AE, an LR and an AE leaf: Pinocchio's ``JointModelPZ``).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import flexitraj as ft

try:
    from . import pinocchio_ref as pr
except ImportError:
    import pinocchio_ref as pr

N_STATES = 50
RTOL = 1e-9


@pytest.fixture(scope="module")
def cases():
    """Cache: robot name -> (robot, ElasticModel, PinRef)."""
    cache = {}

    def get(name, robot=None):
        if name not in cache:
            r = robot if robot is not None else pr.load(name)
            cache[name] = (r, ft.build_model(r), pr.build(r))
        return cache[name]

    return get


def states(n, seed, count=N_STATES):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield (rng.uniform(-np.pi, np.pi, n), rng.uniform(-3.0, 3.0, n),
               rng.uniform(-10.0, 10.0, n))


def rel(a, ref):
    return float(np.linalg.norm(np.asarray(a) - np.asarray(ref)) / np.linalg.norm(ref))


@pytest.mark.parametrize("name", pr.ROBOTS)
def test_q_order_map(name, cases):
    robot, model, ref = cases(name)
    assert model.joint_names == ref.joint_names
    assert sorted(ref.iq.tolist()) == list(range(model.n)) == list(range(ref.model.nv))
    for i, nm in enumerate(model.joint_names):
        assert ref.model.names[ref.model.joints[ref.model.getJointId(nm)].id] == nm
        assert ref.model.idx_vs[ref.model.getJointId(nm)] == ref.iq[i]


@pytest.mark.parametrize("name", pr.ROBOTS)
def test_mass_matrix(name, cases):
    robot, model, ref = cases(name)
    worst = 0.0
    for q, _, _ in states(model.n, 1):
        H = model.mass_matrix(q)
        Hp = ref.mass_matrix(q)
        worst = max(worst, rel(H, Hp))
    assert worst < RTOL, f"{name}: max relative error of H {worst:.2e}"


@pytest.mark.parametrize("name", pr.ROBOTS)
def test_bias(name, cases):
    robot, model, ref = cases(name)
    worst = 0.0
    for q, dq, _ in states(model.n, 2):
        worst = max(worst, rel(model.bias(q, dq), ref.rnea(q, dq, np.zeros(model.n))))
    assert worst < RTOL, f"{name}: max relative error of h {worst:.2e}"


@pytest.mark.parametrize("name", pr.ROBOTS)
def test_load_torque(name, cases):
    robot, model, ref = cases(name)
    worst = 0.0
    for q, dq, ddq in states(model.n, 3):
        worst = max(worst, rel(model.load_torque(q, dq, ddq), ref.rnea(q, dq, ddq)))
    assert worst < RTOL, f"{name}: max relative error of P {worst:.2e}"


@pytest.mark.parametrize("name", pr.ROBOTS)
def test_ground_wrench(name, cases):
    robot, model, ref = cases(name)
    worst = 0.0
    for q, dq, ddq in states(model.n, 4):
        worst = max(worst, rel(model.ground_wrench(q, dq, ddq), ref.ground_wrench(q, dq, ddq)))
    assert worst < RTOL, f"{name}: max relative error of the ground wrench {worst:.2e}"


@pytest.mark.parametrize("name", pr.ROBOTS)
def test_ground_wrench_static_sign(name, cases):
    """Standing still the robot pushes on the platform with its weight, F = m g, at its
    centre of mass: M = c × (m g) (DESIGN §1; Pinocchio's CoM, not flexitraj's)."""
    import pinocchio as pin

    robot, model, ref = cases(name)
    m, g = robot.total_mass, np.asarray(robot.gravity)
    for q, _, _ in states(model.n, 5, count=5):
        w = model.ground_wrench(q, np.zeros(model.n), np.zeros(model.n))
        # centre of mass from Pinocchio's placements: universe body (links welded to
        # the ground) plus every joint's lumped inertia
        pin.forwardKinematics(ref.model, ref.data, ref.to_pin(q))
        mc = ref.model.inertias[0].mass * ref.model.inertias[0].lever
        mass = ref.model.inertias[0].mass
        for i in range(1, ref.model.njoints):
            Y = ref.model.inertias[i]
            mc = mc + Y.mass * ref.data.oMi[i].act(Y.lever)
            mass += Y.mass
        assert mass == pytest.approx(m, rel=1e-12)
        c = mc / m
        np.testing.assert_allclose(w[:3], m * g, rtol=0, atol=1e-9 * m * 9.81)
        np.testing.assert_allclose(w[3:], np.cross(c, m * g), rtol=0, atol=1e-9 * m * 9.81)
        assert w[2] < 0.0


def _tau_and_armature(model, q, dq, theta, dtheta, u):
    """DESIGN §1 rows, written independently: joint torque on the link side and the
    armature per joint; the AE motor accelerations."""
    n = model.n
    joints = {j.name: j for j in model.robot.joints}
    mot = {nm: k for k, nm in enumerate(model.motor_names)}
    ae = list(model.elastic_motor_names)
    tau, arm, ddtheta = np.zeros(n), np.zeros(n), np.zeros(len(ae))
    for i, (nm, ty) in enumerate(zip(model.joint_names, model.types)):
        j = joints[nm]
        if ty == "AR":
            tau[i] = (u[mot[nm]] - j.motor.B * dq[i]) / j.motor.S
            arm[i] = j.motor.I / j.motor.S
        elif ty == "LE":
            tau[i] = -(j.stiffness * (q[i] - j.q_locked) + j.damping * dq[i])
        else:  # AE
            a = ae.index(nm)
            spring = j.stiffness * (q[i] - theta[a]) + j.damping * (dq[i] - dtheta[a])
            tau[i] = -spring
            # u = I ddtheta + B dtheta - S (C xi + Bxi dxi)
            ddtheta[a] = (u[mot[nm]] - j.motor.B * dtheta[a] + j.motor.S * spring) / j.motor.I
    return tau, arm, ddtheta


@pytest.mark.parametrize("name", ["humanoid25_AR", "toytree_AR", "randomtree_AR",
                                  "slidetree_AR", "halfstep13", "toytree", "randomtree",
                                  "slidetree"])
def test_forward_dynamics(name, cases):
    """``state_derivative`` vs ``pin.aba``: all-AR robots (armature I/S, torque
    (u - B dq)/S), and the mixed AE/LE/AR configurations (spring torques on AE/LE)."""
    if name.endswith("_AR"):
        robot, model, ref = cases(name, pr.all_ar(pr.load(name[:-3])))
        assert set(model.types) == {"AR"}
    else:
        robot, model, ref = cases(name)
    rng = np.random.default_rng(6)
    worst_q, worst_th = 0.0, 0.0
    for q, dq, _ in states(model.n, 7):
        ne = model.n_theta
        theta = q[model.index_AE] + rng.normal(0.0, 0.02, ne)
        dtheta = dq[model.index_AE] + rng.normal(0.0, 0.5, ne)
        u = rng.uniform(-10.0, 10.0, model.nu)
        x = model.join_state(q, dq, theta, dtheta)
        dx = model.state_derivative(x, u)
        tau, arm, ddtheta = _tau_and_armature(model, q, dq, theta, dtheta, u)
        ddq_ref = ref.aba(q, dq, tau, arm)
        n = model.n
        np.testing.assert_array_equal(dx[:n], dq)
        np.testing.assert_array_equal(dx[2 * n:2 * n + ne], dtheta)
        worst_q = max(worst_q, rel(dx[n:2 * n], ddq_ref))
        if ne:
            worst_th = max(worst_th, rel(dx[2 * n + ne:], ddtheta))
    assert worst_q < RTOL, f"{name}: max relative error of ddq {worst_q:.2e}"
    assert worst_th < RTOL, f"{name}: max relative error of ddtheta {worst_th:.2e}"


def test_armature_reaches_pinocchio():
    """The reference ABA really uses the armature (else the AR test would be vacuous)."""
    robot = pr.load("toytree")
    ref = pr.build(robot)
    q, dq, tau = (np.full(ref.model.nv, 0.3), np.zeros(ref.model.nv), np.ones(ref.model.nv))
    a0 = ref.aba(q, dq, tau, np.zeros(ref.model.nv))
    a1 = ref.aba(q, dq, tau, np.full(ref.model.nv, 10.0))
    assert rel(a1, a0) > 0.1


@pytest.mark.parametrize("field", ["theta0", "alpha", "d", "com", "lr_angle", "origin"])
def test_reference_is_discriminating(field):
    """Negative control: a 1e-3 change of one description field in the reference robot
    is seen far above the tolerance, so the comparisons above can fail."""
    robot = pr.load("randomtree")
    model = ft.build_model(robot)
    joints = list(robot.joints)
    k = [j.name for j in joints].index("c4" if field == "lr_angle" else "c1")
    j = joints[k]
    if field in ("theta0", "alpha", "d"):
        j = replace(j, dh=replace(j.dh, **{field: getattr(j.dh, field) + 1e-3}))
    elif field == "com":
        j = replace(j, com=j.com + 1e-3)
    elif field == "lr_angle":
        j = replace(j, q_locked=j.q_locked + 1e-3)
    else:
        o = np.array(j.origin)
        o[:3, 3] += 1e-3
        j = replace(j, origin=o)
    joints[k] = j
    ref = pr.build(robot.with_joints(joints))
    errs = []
    for q, dq, ddq in states(model.n, 8, count=3):
        errs.append(max(rel(model.mass_matrix(q), ref.mass_matrix(q)),
                        rel(model.load_torque(q, dq, ddq), ref.rnea(q, dq, ddq)),
                        rel(model.ground_wrench(q, dq, ddq), ref.ground_wrench(q, dq, ddq))))
    assert max(errs) > 1e-6
