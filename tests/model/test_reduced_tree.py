"""The reduced tree (locked joints folded into their moving ancestors,
:func:`flexitraj.model.algorithms.rigid_bodies`) against the full tree (``reduce=False``: one
body per joint, the locked ones with their constant transforms).

Both run the same Newton–Euler, composite-body and articulated-body equations; the
reduced tree moves the locked links' inertias, the transforms between them and the
environment's push on a locked link to the moving ancestor (or, for links fixed to the
ground, to a constant ground-reaction term). On random states, controls and pushes
every dynamics output must agree to 1e-10 (relative): the forward dynamics, the load
torques and ground wrench (hence the ZMP), H, h, the gravity Jacobian and the energy.
Cases: halfstep13 (15 locked joints: at the root under the stance foot, between the
hips, the trunk, head and arms) pushed at the pelvis (a locked link between moving
ones), the head (the end of a locked chain) and the stance sole (a link fixed to the
ground); the 25-joint humanoid with locked joints in the middle of both legs and arms.
The recursions themselves are checked against Pinocchio in ``tests/model/test_pinocchio.py``.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import flexitraj as ft
from flexitraj.model.algorithms import rigid_bodies
from flexitraj.model.kinematics import Tree
from flexitraj.description.validate import load_robot
from paths import PROBLEMS

RTOL = 1e-10


def _humanoid25_locked():
    """robots/humanoid25 with a knee, a hip, the trunk roll and an elbow locked at
    non-zero angles (locked joints between moving ones in every limb)."""
    robot = load_robot(PROBLEMS / "robots" / "humanoid25.toml")
    lock = {"r_knee": 0.3, "l_hip_y": -0.2, "trunk_x": 0.1, "l_elbow": 0.5, "r_shoulder_x": 0.2}
    return robot.with_joints([replace(j, type="LR", q_locked=lock[j.name])
                              if j.name in lock else j for j in robot.joints])


def _pair(robot, point):
    return (ft.build_model(robot, force_point=point),
            ft.build_model(robot, force_point=point, reduce=False))


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))


CASES = [("halfstep13", "pelvis"), ("halfstep13", "head"), ("halfstep13", "r_sole"),
         ("humanoid25", "l_hand")]


@pytest.fixture(scope="module")
def robots():
    return {"halfstep13": ft.load_problem(PROBLEMS / "halfstep13.toml").robot,
            "humanoid25": _humanoid25_locked()}


def test_reduced_tree_has_only_moving_bodies(robots):
    for robot in robots.values():
        tree = Tree.of(robot)
        full, red = rigid_bodies(robot, tree, reduce=False), rigid_bodies(robot, tree)
        assert len(full.parent) == len(robot.joints)
        assert len(red.parent) == red.n == sum(j.type != "LR" for j in robot.joints)
        # the folded mass is all there: bodies plus the ground-fixed links
        mass = sum(I[5, 5] for I in red.inertia) + red.ground_inertia[5, 5]
        assert mass == pytest.approx(robot.total_mass, rel=1e-14)


@pytest.mark.parametrize("name,point", CASES)
def test_reduced_equals_full_tree(name, point, robots):
    robot = robots[name]
    red, full = _pair(robot, point)
    assert red.n == full.n
    rng = np.random.default_rng(7)
    K = 20
    q = rng.uniform(-1.5, 1.5, (K, red.n))
    dq = rng.uniform(-3, 3, (K, red.n))
    ae = red.index_AE        # motor angles near the link angles: spring torques of ~100 N m
    x = np.column_stack([q, dq, q[:, ae] + rng.uniform(-0.005, 0.005, (K, ae.size)),
                         dq[:, ae] + rng.uniform(-0.5, 0.5, (K, ae.size))])
    u = rng.uniform(-20, 20, (K, red.nu))
    F = rng.uniform(-50, 50, (K, 6))
    ddq = rng.uniform(-10, 10, (K, red.n))
    worst = {}
    for k in range(K):
        pairs = {
            "state_derivative": (red.state_derivative(x[k], u[k], F[k]),
                                 full.state_derivative(x[k], u[k], F[k])),
            "load_torque": (red.load_torque(q[k], dq[k], ddq[k], F[k]),
                            full.load_torque(q[k], dq[k], ddq[k], F[k])),
            "ground_wrench": (red.ground_wrench(q[k], dq[k], ddq[k], F[k]),
                              full.ground_wrench(q[k], dq[k], ddq[k], F[k])),
            "zmp": (red.zmp(q[k], dq[k], ddq[k], F[k]), full.zmp(q[k], dq[k], ddq[k], F[k])),
            "mass_matrix": (red.mass_matrix(q[k]), full.mass_matrix(q[k])),
            "bias": (red.bias(q[k], dq[k]), full.bias(q[k], dq[k])),
            "gravity_jacobian": (red.evaluate("gravity_jacobian", q[k]),
                                 full.evaluate("gravity_jacobian", q[k])),
            "energy": (np.array(red.energy(x[k]), float).ravel(),
                       np.array(full.energy(x[k]), float).ravel()),
        }
        for what, (a, b) in pairs.items():
            worst[what] = max(worst.get(what, 0.0), _rel(a, b))
    bad = {w: e for w, e in worst.items() if not e < RTOL}
    assert not bad, f"{name}, push at {point}: reduced vs full tree {bad}"
    # the push matters (the comparison is not between force-free models): it moves the
    # ground wrench, and the links unless it acts on a link fixed to the ground
    n = red.n
    w0 = red.ground_wrench(q[0], dq[0], ddq[0], np.zeros(6))
    assert _rel(red.ground_wrench(q[0], dq[0], ddq[0], F[0]), w0) > 1e-3
    a0 = red.state_derivative(x[0], u[0], np.zeros(6))[n:2 * n]
    a1 = red.state_derivative(x[0], u[0], F[0])[n:2 * n]
    if point == "r_sole":
        assert np.max(np.abs(a1 - a0)) < 1e-9 * np.max(np.abs(a0))
    else:
        assert np.max(np.abs(a1 - a0)) > 0.1           # rad/s^2


def test_reduction_pays(robots):
    """The reduced tree needs fewer instructions (halfstep13: 15 of 25 joints locked;
    measured 2242 against 2661 for the forward dynamics, 1001 against 1545 for the
    load torques and wrench, with the numbers bound)."""
    robot = robots["halfstep13"]
    red, full = ft.build_model(robot), ft.build_model(robot, reduce=False)
    count = {nm: (red.casadi[nm].n_instructions(), full.casadi[nm].n_instructions())
             for nm in ("state_derivative", "load_and_wrench")}
    assert count["state_derivative"][0] < 0.9 * count["state_derivative"][1], count
    assert count["load_and_wrench"][0] < 0.75 * count["load_and_wrench"][1], count


def test_structured_transforms_equal_dense():
    """The 3×3-block products of :mod:`flexitraj.model.spatial` against the dense 6×6 Plücker
    transform ``X = xlt(Rc Rz(theta), r)`` (numpy): ``X m``, ``X.T f``, ``X.T I X``."""
    import casadi as ca
    from scipy.spatial.transform import Rotation
    from flexitraj.model import spatial
    rng = np.random.default_rng(3)
    for _ in range(5):
        Rc = Rotation.random(random_state=rng).as_matrix()
        r, th = rng.normal(size=3), rng.uniform(-np.pi, np.pi)
        T = np.eye(4)
        T[:3, :3] = Rc @ Rotation.from_euler("z", th).as_matrix()
        T[:3, 3] = r
        X = spatial.xlt_pose(T)
        m, f = rng.normal(size=6), rng.normal(size=6)
        A = rng.normal(size=(6, 6))
        I = A @ A.T
        cs = (ca.DM(np.cos(th)), ca.DM(np.sin(th)))
        R_, r_ = ca.DM(Rc), ca.DM(r)
        got = [np.array(spatial.motion(R_, r_, cs, ca.DM(m))).ravel(),
               np.array(spatial.force(R_, r_, cs, ca.DM(f))).ravel(),
               np.array(spatial.transform_inertia(R_, r_, cs, ca.DM(I)))]
        for g, want in zip(got, [X @ m, X.T @ f, X.T @ I @ X]):
            assert np.allclose(g, want, rtol=1e-13, atol=1e-13)
