"""The robot re-rooted at its other sole (flexitraj.model.stance.reroot), checked against
the robot as described: the same joints and types, the same relative kinematics, and the
gravity torques of the re-rooted tree equal to the gradient of the potential energy
computed with the original tree's kinematics (an independent route: no recursion of the
re-rooted model enters it)."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import flexitraj as ft
from flexitraj.errors import ProblemError
from flexitraj.model.dynamics import build_model
from flexitraj.model.stance import carrier, reroot, sole_joints

from paths import PROBLEMS


@pytest.fixture(scope="module", params=["walk13.toml", "talos_walk.toml"])
def robots(request):
    """The DH humanoid and Talos (URDF), each re-rooted at its left sole."""
    robot = ft.load_problem(PROBLEMS / request.param).robot
    frames = ("trunk_x",) if "trunk_x" in {j.name for j in robot.joints} else ()
    return robot, reroot(robot, sole="l_sole", root_sole="r_sole", frames=frames)


def test_same_joints_types_springs(robots):
    R, L = robots
    assert L.joint_names == R.joint_names
    for nm in R.joint_names:
        a, b = R.joint(nm), L.joint(nm)
        assert (a.type, a.stiffness, a.damping, a.limits, a.motor) == \
            (b.type, b.stiffness, b.damping, b.limits, b.motor)
    assert abs(L.total_mass - R.total_mass) < 1e-9


def test_sole_joints():
    robot = ft.load_problem(PROBLEMS / "walk13.toml").robot
    assert sole_joints(robot, "r_sole") == ("sole_z", "sole_x", "sole_y")


def _sole_frame(model, q, point):
    """World pose (R, p) of the sole frame at ``point`` (aligned with the ground at q = 0)."""
    frame = model.robot.point(point).joint
    kj = model.frame_names.index(frame)
    R = model.casadi["frames"](q)[2 * kj]
    R0 = model.frame(np.zeros(model.n), frame)[:3, :3]
    p = model.casadi["points"](q)[:, model.point_names.index(point)]
    return R @ ca.DM(R0.T), p


def test_relative_kinematics(robots):
    """Every point seen from the left sole is the same in both trees."""
    R, L = robots
    mR, mL = build_model(R), build_model(L)
    q = ca.SX.sym("q", mR.n)
    Rl, pl = _sole_frame(mR, q, "l_sole")
    pts_R = mR.casadi["points"](q)
    rel = ca.Function("rel", [q], [Rl.T @ (pts_R - ca.repmat(pl, 1, pts_R.shape[1]))])
    rng = np.random.default_rng(3)
    names = [n for n in mR.point_names]
    for _ in range(4):
        qv = rng.uniform(-0.5, 0.5, mR.n)
        a = np.array(rel(qv))
        b = np.array(mL.casadi["points"](qv))[:, [mL.point_names.index(n) for n in names]]
        np.testing.assert_allclose(b, a, atol=1e-12)
    # the left sole is the ground origin of the re-rooted tree, flat at q = 0
    np.testing.assert_allclose(mL.point(np.zeros(mL.n), "l_sole"), 0.0, atol=1e-14)
    # a tracked frame is on the body that carries it (the trunk: the pelvis's)
    if "trunk_x" in {j.name for j in R.joints}:
        assert carrier(L, "trunk_x") in L.joint_names


def test_gravity_torques_are_the_potential_gradient(robots):
    """g(q) of the re-rooted model = dV/dq with V = m g · (CoM height above the left sole),
    the CoM and the sole frame from the original tree."""
    R, L = robots
    mR, mL = build_model(R), build_model(L)
    q = ca.SX.sym("q", mR.n)
    Rl, pl = _sole_frame(mR, q, "l_sole")
    com = mR.casadi["com"](q)
    g = float(np.linalg.norm(R.gravity))
    V = R.total_mass * g * (Rl.T @ (com - pl))[2]
    dV = ca.Function("dV", [q], [ca.gradient(V, q)])
    rng = np.random.default_rng(5)
    z = np.zeros(mL.n)
    for _ in range(4):
        qv = rng.uniform(-0.4, 0.4, mL.n)
        P = np.array(mL.casadi["load_torque"](qv, z, z)).ravel()
        np.testing.assert_allclose(P, np.array(dV(qv)).ravel(), rtol=1e-10, atol=1e-9)


def test_refused():
    robot = ft.load_problem(PROBLEMS / "walk13.toml").robot
    with pytest.raises(ProblemError, match="unknown point"):
        reroot(robot, sole="l_foot")
    soft = ft.load_problem(PROBLEMS / "walk13.toml", overrides=["joints.sole_x.type=LE"]).robot
    with pytest.raises(ProblemError, match="must be LR"):
        reroot(soft, sole="l_sole", root_sole="r_sole")


def test_mirror_signs_relabel_a_posture_into_its_mirror_image(robots):
    """The relabelling found by mirror_signs (one joint moved at a time) maps a whole
    random posture on one sole into its mirror image on the other: every named point of
    the re-rooted robot at ``S q`` is the reflection of its partner at ``q`` (an exact
    check of the signs on a posture far from the standing one). On the DH humanoid, whose
    right leg is described from the foot up, the pitch joints change sign and the roll
    joints keep it; on Talos, both legs from the pelvis, roll and yaw change sign."""
    from flexitraj.description.validate import derived_pairs
    from flexitraj.model.stance import mirror_signs
    from flexitraj.ocp.tasks.walk import relabel_matrix
    R, L = robots
    mR, mL = build_model(R.rigid()), build_model(L.rigid())
    pairs = derived_pairs(R.joint_names)
    signs = mirror_signs(mR, mL, sole_b="l_sole", pairs=pairs)
    assert 0 not in signs.values()
    flip = [nm for nm, s in signs.items() if s < 0]
    if "r_knee" in signs:
        assert set(flip) == {f"{s}_{j}" for s in "rl" for j in ("knee", "hip_y", "ankle_y")}
    else:
        assert set(flip) == {f"leg_{s}_{k}_joint" for s in ("left", "right")
                             for k in (1, 2, 6)} | {"torso_1_joint"}
    S = relabel_matrix(mR.joint_names, pairs, flip)
    q = np.random.default_rng(3).uniform(-0.3, 0.3, mR.n)
    pb0 = mR.point(np.zeros(mR.n), "l_sole")
    n = np.array([pb0[0], pb0[1], 0.0]) / np.linalg.norm(pb0[:2])
    mid = pb0 / 2
    PA = np.asarray(mR.points(q)).reshape(3, -1).T
    PA = PA - 2 * np.outer((PA - mid) @ n, n)             # reflected
    PB = np.asarray(mL.points(S @ q)).reshape(3, -1).T + pb0
    swap = {nm: nm.replace("l_", "#").replace("r_", "l_").replace("#", "r_")
            for nm in mR.point_names}
    for k, nm in enumerate(mR.point_names):
        if nm.startswith(("l_", "r_")):
            np.testing.assert_allclose(PB[mL.point_names.index(swap[nm])], PA[k], atol=1e-9)


def test_mirror_signs_refuse_a_wrong_pair():
    """Pairing the left knee with the right hip: no sign moves the points as the mirror."""
    from flexitraj.model.stance import mirror_signs
    robot = ft.load_problem(PROBLEMS / "walk13.toml").robot
    other = reroot(robot, sole="l_sole", root_sole="r_sole")
    signs = mirror_signs(build_model(robot.rigid()), build_model(other.rigid()),
                         sole_b="l_sole", pairs=(("l_knee", "r_hip_y"), ("l_hip_y", "r_knee")))
    assert signs["l_knee"] == 0 and signs["r_knee"] == 0
