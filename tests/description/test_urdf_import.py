"""URDF import (flexitraj.description.urdf_robot) against Pinocchio loading the same URDF.

Real robots no one here wrote (example-robot-data): Talos (talos_reduced.urdf) and
Unitree G1 (g1_29dof_rev_1_0.urdf), re-rooted at a sole, legs and torso moving (some AE,
some AR), the other joints LR at random locked angles.

The reference does not reuse flexitraj's code: Pinocchio loads the URDF with a
free-flyer base, the LR joints are locked at their angles (``pin.buildReducedModel``),
the base is placed so that the sole frame is the identity, and the sole is held still by
eliminating the base velocity and acceleration with the weld constraint
``J_sole v = 0``, ``J_sole a + (dJ v)_sole = 0`` (LOCAL frame)::

    v = G dq,   G = [-J_b^-1 J_q; I],   H_red = G^T M G,
    h_red = G^T rnea(q, v, a0),  a0 = [-J_b^-1 (dJ v)_sole; 0]

``H_red`` and ``h_red`` are the mass matrix and bias of the sole-fixed robot over the
moving joints, which is what flexitraj computes with the sole as the ground.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import flexitraj as ft
from flexitraj.export import urdf as urdf_export
from flexitraj.description.urdf_robot import load_urdf, z_to
from flexitraj.description.urdf_parse import resolve_uri

pin = pytest.importorskip("pinocchio")

N_STATES = 20
RTOL = 1e-9
from paths import BAD, PROBLEMS, ROOT

TALOS = "package://talos_data/robots/talos_reduced.urdf"
G1 = "package://g1_description/urdf/g1_29dof_rev_1_0.urdf"


def _talos_joints():
    legs = [f"leg_{s}_{i}_joint" for s in ("left", "right") for i in range(1, 7)]
    out = {n: {"type": "AR"} for n in legs + ["torso_1_joint", "torso_2_joint"]}
    for n in ("leg_right_4_joint", "leg_left_4_joint", "leg_right_3_joint",
              "leg_left_3_joint"):
        out[n] = {"type": "AE", "stiffness": 2.0e4, "damping": 30.0}
    out["leg_left_6_joint"] = {"type": "LE", "stiffness": 5.0e3, "damping": 10.0}
    return out


def _g1_joints():
    legs = [f"{s}_{j}_joint" for s in ("left", "right")
            for j in ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll")]
    out = {n: {"type": "AR"} for n in legs + ["waist_yaw_joint", "waist_roll_joint",
                                              "waist_pitch_joint"]}
    for n in ("right_knee_joint", "left_hip_pitch_joint", "waist_pitch_joint"):
        out[n] = {"type": "AE", "stiffness": 1.0e4, "damping": 20.0}
    return out


CASES = {
    "talos": (TALOS, "right_sole_link", _talos_joints),
    "g1": (G1, "right_ankle_roll_link", _g1_joints),
    "talos_left": (TALOS, "left_sole_link", _talos_joints),
    "talos_pelvis": (TALOS, "base_link", _talos_joints),
    "talos_full": ("package://talos_data/robots/talos_full_v2.urdf", "right_sole_link",
                   _talos_joints),
}


def _urdf_joint_limits(path):
    import xml.etree.ElementTree as ET
    out = {}
    for el in ET.parse(path).getroot().findall("joint"):
        lim = el.find("limit")
        if el.get("type") == "revolute" and lim is not None:
            out[el.get("name")] = (float(lim.get("lower")), float(lim.get("upper")))
    return out


class PinSoleFixed:
    """Pinocchio's free-flyer model of a URDF, LR joints locked, sole held at identity."""

    def __init__(self, path, sole, locked: dict[str, float], moving: tuple[str, ...]):
        full = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
        q0 = pin.neutral(full)
        ids = []
        for name, val in locked.items():
            jid = full.getJointId(name)
            ids.append(jid)
            j = full.joints[jid]
            q0[j.idx_q:j.idx_q + j.nq] = [val] if j.nq == 1 else [math.cos(val), math.sin(val)]
        self.model = pin.buildReducedModel(full, ids, q0)
        self.data = self.model.createData()
        self.fid = self.model.getFrameId(sole)
        jm = [self.model.joints[self.model.getJointId(n)] for n in moving]
        self.iq = np.array([j.idx_q for j in jm])
        self.nq = np.array([j.nq for j in jm])          # 2 for continuous (cos, sin)
        self.iv = np.array([j.idx_v for j in jm])
        assert self.model.nv == 6 + len(moving)

    def configure(self, q):
        m, d = self.model, self.data
        qp = pin.neutral(m)
        for i, nq, x in zip(self.iq, self.nq, q):
            qp[i:i + nq] = [x] if nq == 1 else [math.cos(x), math.sin(x)]
        pin.framesForwardKinematics(m, d, qp)
        base_to_sole = d.oMf[self.fid]
        qp[:7] = pin.SE3ToXYZQUAT(base_to_sole.inverse())
        pin.framesForwardKinematics(m, d, qp)
        assert np.allclose(d.oMf[self.fid].homogeneous, np.eye(4), atol=1e-12)
        J = pin.computeFrameJacobian(m, d, qp, self.fid, pin.LOCAL)
        G = np.zeros((m.nv, len(q)))
        G[self.iv, np.arange(len(q))] = 1.0
        Jb = J[:, :6]
        G[:6] = -np.linalg.solve(Jb, J[:, self.iv])
        return qp, G

    def dynamics(self, q, dq):
        m, d = self.model, self.data
        qp, G = self.configure(q)
        M = pin.crba(m, d, qp)
        M = np.triu(M) + np.triu(M, 1).T
        v = G @ dq
        J = pin.computeFrameJacobian(m, d, qp, self.fid, pin.LOCAL)
        pin.forwardKinematics(m, d, qp, v, np.zeros(m.nv))
        drift = pin.getFrameAcceleration(m, d, self.fid, pin.LOCAL).vector
        a0 = np.zeros(m.nv)
        a0[:6] = -np.linalg.solve(J[:, :6], drift)
        tau = pin.rnea(m, d, qp, v, a0)
        return G.T @ M @ G, G.T @ tau

    def platform_wrench(self, q, dq, ddq):
        """The wrench the robot exerts on the sole's platform, ``[force; moment about the
        sole origin]`` in the sole frame: minus the weld's constraint wrench ``lambda``,
        from the unactuated base rows ``rnea(q, v, a)[:6] = J_b^T lambda``."""
        m, d = self.model, self.data
        qp, G = self.configure(q)
        v = G @ dq
        J = pin.computeFrameJacobian(m, d, qp, self.fid, pin.LOCAL)
        pin.forwardKinematics(m, d, qp, v, np.zeros(m.nv))
        drift = pin.getFrameAcceleration(m, d, self.fid, pin.LOCAL).vector
        a = np.zeros(m.nv)
        a[self.iv] = ddq
        a[:6] = -np.linalg.solve(J[:, :6], J[:, self.iv] @ ddq + drift)
        tau = pin.rnea(m, d, qp, v, a)
        lam = np.linalg.solve(J[:, :6].T, tau[:6])        # [force; moment], LOCAL = world
        return -lam

    def frames(self, q):
        qp, _ = self.configure(q)
        return qp


def rel(a, ref):
    return float(np.linalg.norm(np.asarray(a) - np.asarray(ref)) / np.linalg.norm(ref))


@pytest.fixture(scope="module")
def built():
    cache = {}

    def get(case):
        if case not in cache:
            uri, root, make = CASES[case]
            path = resolve_uri(uri, base=ROOT)
            limits = _urdf_joint_limits(path)
            joints = make()
            rng = np.random.default_rng(len(case))
            import xml.etree.ElementTree as ET
            for el in ET.parse(path).getroot().findall("joint"):
                n = el.get("name")
                if el.find("mimic") is not None:       # locked: follows its master
                    continue
                if el.get("type") in ("revolute", "continuous") and n not in joints:
                    lo, hi = limits.get(n, (-1.0, 1.0))
                    joints[n] = {"type": "LR", "q_locked": float(rng.uniform(lo, hi))}
            robot = load_urdf(path, root=root, joints=joints)
            model = ft.build_model(robot)
            locked = {j.name: j.q_locked for j in robot.joints     # mimic joints included
                      if j.type == "LR" and j.name != root}
            ref = PinSoleFixed(path, root, locked, model.joint_names)
            cache[case] = (robot, model, ref, path, root)
        return cache[case]

    return get


def _states(n, seed, count=N_STATES):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield rng.uniform(-1.2, 1.2, n), rng.uniform(-3.0, 3.0, n)


@pytest.mark.parametrize("case", list(CASES))
def test_mass_matrix_and_bias_vs_pinocchio(case, built):
    robot, model, ref, _, _ = built(case)
    assert model.n == len(ref.iv) >= 14
    worst = [0.0, 0.0]
    for q, dq in _states(model.n, 1):
        H_ref, h_ref = ref.dynamics(q, dq)
        worst[0] = max(worst[0], rel(model.mass_matrix(q), H_ref))
        worst[1] = max(worst[1], rel(model.bias(q, dq), h_ref))
    print(f"\n{case}: n = {model.n}, {N_STATES} states: max rel. error H {worst[0]:.1e}, "
          f"h {worst[1]:.1e}")
    assert worst[0] <= RTOL and worst[1] <= RTOL, worst


@pytest.mark.parametrize("case", ["talos", "g1"])
def test_ground_wrench_vs_pinocchio(case, built):
    """The platform wrench (hence the ZMP), root body's weight included."""
    robot, model, ref, _, _ = built(case)
    rng = np.random.default_rng(4)
    worst = 0.0
    for q, dq in _states(model.n, 4, count=10):
        ddq = rng.uniform(-10.0, 10.0, model.n)
        worst = max(worst, rel(model.ground_wrench(q, dq, ddq),
                               ref.platform_wrench(q, dq, ddq)))
    print(f"\n{case}: ground wrench max rel. error {worst:.1e}")
    assert worst <= RTOL, worst


@pytest.mark.parametrize("case", list(CASES))
def test_frames_mass_com_vs_pinocchio(case, built):
    robot, model, ref, _, _ = built(case)
    m_ref = pin.computeTotalMass(ref.model)
    assert abs(robot.total_mass - m_ref) <= RTOL * m_ref
    worst_p = worst_R = worst_c = 0.0
    for q, _ in _states(model.n, 2, count=10):
        qp = ref.frames(q)
        for j in robot.joints:
            want = ref.data.oMf[ref.model.getFrameId(j.urdf_link)]
            got = model.frame(q, j.name)
            scale = max(1.0, float(np.linalg.norm(want.translation)))
            worst_p = max(worst_p, float(np.linalg.norm(got[:3, 3] - want.translation)) / scale)
            worst_R = max(worst_R, float(np.abs(got[:3, :3] - want.rotation).max()))
        c_ref = pin.centerOfMass(ref.model, ref.data, qp)
        worst_c = max(worst_c, rel(model.com(q), c_ref))
    print(f"\n{case}: mass {robot.total_mass:.6f} kg (rel. error "
          f"{abs(robot.total_mass - m_ref) / m_ref:.1e}), frames: position {worst_p:.1e}, "
          f"rotation {worst_R:.1e}, CoM {worst_c:.1e}")
    assert max(worst_p, worst_R, worst_c) <= RTOL, (worst_p, worst_R, worst_c)


def _random_urdf(seed: int, prismatic=()) -> str:
    """A random tree URDF: oblique unit axes, origins and inertial frames with random rpy,
    fixed joints inside the tree, a continuous joint, and a massless fixed "sole" leaf
    deep in the tree (rooting there reverses several joints); the joints ``j<k>`` for
    ``k`` in ``prismatic`` slide along their axes."""
    rng = np.random.default_rng(seed)
    n = 10
    parent = [-1] + [int(rng.integers(0, i)) for i in range(1, n)]
    deepest = max(range(n), key=lambda k: _depth(parent, k))
    kinds = ["revolute"] * (n - 1)
    kinds[2], kinds[5], kinds[7] = "fixed", "fixed", "continuous"
    for k in prismatic:
        kinds[k - 1] = "prismatic"

    def vec(v):
        return " ".join(repr(float(x)) for x in v)

    out = ['<?xml version="1.0"?>', f'<robot name="random{seed}">']
    for k in range(n):
        moments = (rng.uniform(0.1, 1.0, 3) ** 2)
        a, b, c = moments[0] + moments[1], moments[1] + moments[2], moments[0] + moments[2]
        I = 0.05 * np.diag([a, b, c])                    # from a box: triangle inequality
        out.append(f'<link name="l{k}"><inertial><origin xyz="{vec(rng.normal(0, 0.1, 3))}" '
                   f'rpy="{vec(rng.uniform(-3, 3, 3))}"/><mass value="{float(rng.uniform(0.5, 5))!r}"/>'
                   f'<inertia ixx="{float(I[0, 0])!r}" ixy="0" ixz="0" iyy="{float(I[1, 1])!r}" '
                   f'iyz="0" izz="{float(I[2, 2])!r}"/></inertial></link>')
    out.append('<link name="sole"/>')
    for k in range(1, n):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        lim = ('<limit lower="-3" upper="3" effort="100" velocity="10"/>'
               if kinds[k - 1] in ("revolute", "prismatic") else "")
        out.append(f'<joint name="j{k}" type="{kinds[k - 1]}"><parent link="l{parent[k]}"/>'
                   f'<child link="l{k}"/><origin xyz="{vec(rng.normal(0, 0.3, 3))}" '
                   f'rpy="{vec(rng.uniform(-3, 3, 3))}"/><axis xyz="{vec(axis)}"/>{lim}</joint>')
    out.append(f'<joint name="sole_fix" type="fixed"><parent link="l{deepest}"/>'
               f'<child link="sole"/><origin xyz="{vec(rng.normal(0, 0.1, 3))}" '
               f'rpy="{vec(rng.uniform(-3, 3, 3))}"/></joint>')
    out.append("</robot>")
    return "\n".join(out)


def _depth(parent, k):
    d = 0
    while parent[k] >= 0:
        k, d = parent[k], d + 1
    return d


@pytest.mark.parametrize("seed, prismatic", [(1, ()), (2, ()), (3, ()), (1, (1, 4, 9)),
                                             (2, (2, 5, 7, 9))])
def test_random_oblique_tree_vs_pinocchio(seed, prismatic, tmp_path):
    """Any unit axis, origin and inertial rpy, fixed joints inside the tree, a continuous
    joint, re-rooted at a sole deep in the tree: H, h, ground wrench, frames, CoM; with
    prismatic joints too (forward and reversed by the re-rooting, Pinocchio reading the
    same URDF)."""
    path = tmp_path / "random.urdf"
    path.write_text(_random_urdf(seed, prismatic), encoding="utf-8")
    moving = [f"j{k}" for k in range(1, 10) if k - 1 not in (2, 5)]
    joints = {nm: {"type": "AR"} for nm in moving}
    joints[moving[0]] = {"type": "LR", "q_locked": 0.7}
    joints[moving[3]] = {"type": "AE", "stiffness": 1e3, "damping": 1.0}
    robot = load_urdf(path, root="sole", joints=joints)
    model = ft.build_model(robot)
    ref = PinSoleFixed(path, "sole", {moving[0]: 0.7}, model.joint_names)
    rng = np.random.default_rng(seed)
    worst = {}
    for q, dq in _states(model.n, seed, count=10):
        ddq = rng.uniform(-10, 10, model.n)
        H_ref, h_ref = ref.dynamics(q, dq)
        qp = ref.frames(q)
        errs = {"H": rel(model.mass_matrix(q), H_ref), "h": rel(model.bias(q, dq), h_ref),
                "wrench": rel(model.ground_wrench(q, dq, ddq), ref.platform_wrench(q, dq, ddq)),
                "com": rel(model.com(q), pin.centerOfMass(ref.model, ref.data, qp))}
        for j in robot.joints:
            want = ref.data.oMf[ref.model.getFrameId(j.urdf_link)].homogeneous
            errs["frames"] = max(errs.get("frames", 0.0),
                                 float(np.abs(model.frame(q, j.name) - want).max()))
        for k, v in errs.items():
            worst[k] = max(worst.get(k, 0.0), v)
    print(f"\nrandom tree {seed}: n = {model.n}, " +
          ", ".join(f"{k} {v:.1e}" for k, v in worst.items()))
    assert any(j.parent != "ground" and j.urdf_link == f"l{_parent_of(path, j.name)}"
               for j in robot.joints), "no joint was reversed"
    assert max(worst.values()) <= RTOL, worst


def _parent_of(path, joint):
    import xml.etree.ElementTree as ET
    for el in ET.parse(path).getroot().findall("joint"):
        if el.get("name") == joint:
            return el.find("parent").get("link")[1:]
    return None


def test_q_keeps_urdf_meaning_whatever_the_root(built):
    """q_flexitraj = q_urdf: the same q gives the same relative pose of the two soles
    (and of the pelvis) whether the tree is rooted at the right sole, the left sole or
    the pelvis."""
    poses = {}
    for case in ("talos", "talos_left", "talos_pelvis"):
        robot, model, *_ = built(case)
        assert model.joint_names == built("talos")[1].joint_names
        rng = np.random.default_rng(5)
        q = rng.uniform(-0.8, 0.8, model.n)
        link_frame = {j.urdf_link: j.name for j in robot.joints}
        # leg_*_5_link: moved by a joint (forward or reversed) in all three trees
        a = model.frame(q, link_frame["leg_right_5_link"])
        b = model.frame(q, link_frame["leg_left_5_link"])
        poses[case] = np.linalg.inv(a) @ b
    for case in ("talos_left", "talos_pelvis"):
        assert np.abs(poses[case] - poses["talos"]).max() < 1e-12, case


def test_reference_is_discriminating(built):
    """Negative control: a 1e-3 rad change of one locked angle on the Pinocchio side is
    seen far above the tolerance."""
    robot, model, ref, path, root = built("talos")
    locked = {j.name: j.q_locked for j in robot.joints
              if j.type == "LR" and j.name != root}
    locked["arm_left_4_joint"] += 1e-3
    other = PinSoleFixed(path, root, locked, model.joint_names)
    q, dq = next(_states(model.n, 3))
    H_ref, h_ref = other.dynamics(q, dq)
    assert rel(model.bias(q, dq), h_ref) > 1e3 * RTOL
    assert rel(model.mass_matrix(q), H_ref) > 1e3 * RTOL


def test_z_to_takes_z_onto_the_axis():
    rng = np.random.default_rng(0)
    axes = [np.eye(3)[i] * s for i in range(3) for s in (1, -1)]
    axes += [v / np.linalg.norm(v) for v in rng.normal(size=(20, 3))]
    for a in axes:
        R = z_to(a)[:3, :3]
        assert np.abs(R @ [0, 0, 1] - a).max() < 1e-15
        assert np.abs(R.T @ R - np.eye(3)).max() < 1e-15
        assert abs(np.linalg.det(R) - 1.0) < 1e-15


# ------------------------------------------------------------------ round trip
def test_export_import_round_trip_humanoid25(tmp_path):
    """flexitraj export-urdf -> import: the same H, h and ground wrench (≤ 1e-12)."""
    robot = ft.load_problem(PROBLEMS / "halfstep13.toml").robot
    path = tmp_path / "h25.urdf"
    path.write_text(urdf_export.to_urdf(robot), encoding="utf-8")
    joints = {j.name: {"type": j.type, "stiffness": j.stiffness, "damping": j.damping}
              if j.elastic else {"type": j.type} for j in robot.joints if j.type != "LR"}
    back = load_urdf(path, root="ground", joints=joints, foot={
        "center": robot.foot.center.tolist(), "size": robot.foot.size.tolist()})
    assert back.joint_names == robot.joint_names
    assert back.motor_names == robot.motor_names
    assert abs(back.total_mass - robot.total_mass) <= 1e-12 * robot.total_mass
    m0, m1 = ft.build_model(robot), ft.build_model(back)
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(10):
        q, dq, ddq = (rng.uniform(-math.pi, math.pi, m0.n), rng.uniform(-3, 3, m0.n),
                      rng.uniform(-10, 10, m0.n))
        worst = max(worst, rel(m1.mass_matrix(q), m0.mass_matrix(q)),
                    rel(m1.bias(q, dq), m0.bias(q, dq)),
                    rel(m1.ground_wrench(q, dq, ddq), m0.ground_wrench(q, dq, ddq)))
    print(f"\nround trip: max rel. error of H, h, ground wrench {worst:.1e}")
    assert worst <= 1e-12, worst


# ------------------------------------------------------------------ problem files
TALOS_PROBLEM = PROBLEMS / "talos_halfstep.toml"


def test_talos_problem_file():
    problem = ft.load_problem(TALOS_PROBLEM)
    robot = problem.robot
    hips_knees = {f"leg_{s}_{i}_joint" for s in ("left", "right") for i in (1, 2, 3, 4)}
    assert set(robot.joint_names) == hips_knees | {
        f"leg_{s}_{i}_joint" for s in ("left", "right") for i in (5, 6)} | {
        "torso_1_joint", "torso_2_joint"}
    for j in robot.joints:
        if j.name in hips_knees:
            assert (j.type, j.stiffness, j.damping) == ("AE", 2.0e4, 30.0)
        elif j.name in robot.joint_names:
            assert j.type == "AR"
        else:
            assert j.type == "LR"
        assert (j.motor.I, j.motor.B, j.motor.S) == (0.0229, 0.0328, 0.0022)
    assert robot.foot.size.tolist() == [0.21, 0.13]
    model = ft.build_model(robot)
    q0 = np.zeros(model.n)
    # the two soles of the URDF's zero pose: 0.17 m apart, flat, on the ground
    assert np.abs(model.point(q0, "l_sole") - [0.0, 0.17, 0.0]).max() < 1e-12
    # a URDF limit taken over: the knee bends one way only
    assert robot.joint("leg_left_4_joint").limits.q == (0.0, 2.618)


def test_set_overrides_a_urdf_joint():
    p = ft.load_problem(TALOS_PROBLEM, overrides=["joints.leg_left_5_joint.type=\"LR\"",
                                                  "joints.leg_left_5_joint.q_locked=0.1"])
    j = p.robot.joint("leg_left_5_joint")
    assert (j.type, j.q_locked) == ("LR", 0.1)
    assert p.sha256 != ft.load_problem(TALOS_PROBLEM).sha256


def test_package_path_and_hash(tmp_path, monkeypatch):
    """package:// looks in FLEXITRAJ_PACKAGE_PATH first; the URDF's text enters the hash."""
    pkg = tmp_path / "pkgs" / "tiny_description" / "urdf"
    pkg.mkdir(parents=True)
    text = (BAD / "_urdf_ok.urdf").read_text(encoding="utf-8")
    (pkg / "tiny.urdf").write_text(text, encoding="utf-8")
    prob = (BAD / "_problem_urdf_ok.toml").read_text(encoding="utf-8").replace(
        '"_urdf_ok.urdf"', '"package://tiny_description/urdf/tiny.urdf"')
    (tmp_path / "p.toml").write_text(prob, encoding="utf-8")
    monkeypatch.setenv("FLEXITRAJ_PACKAGE_PATH", str(tmp_path / "pkgs"))
    monkeypatch.setenv("ROS_PACKAGE_PATH", "")
    a = ft.load_problem(tmp_path / "p.toml")
    assert a.robot.file == str(pkg / "tiny.urdf")
    assert a.robot.joint_names == ("knee", "hip")
    (pkg / "tiny.urdf").write_text(text.replace('value="6.0"', 'value="6.5"'), encoding="utf-8")
    b = ft.load_problem(tmp_path / "p.toml")
    assert a.sha256 != b.sha256
    assert b.robot.total_mass == pytest.approx(a.robot.total_mass + 0.5, abs=1e-12)
    monkeypatch.setenv("FLEXITRAJ_PACKAGE_PATH", "")
    with pytest.raises(ft.ProblemError, match="package 'tiny_description' not found"):
        ft.load_problem(tmp_path / "p.toml")


def test_tiny_urdf_against_hand_computed_values():
    """The corpus' tiny URDF rooted at its foot: the rigid body foot + shank (welded by
    a fixed joint) is the ground, so the root LR body carries 3.5 kg at the combined CoM;
    the knee is reversed (its URDF child is the shank) and keeps the URDF's sign."""
    robot = ft.load_problem(BAD / "_problem_urdf_ok.toml").robot
    root = robot.joints[0]
    assert (root.name, root.type, root.parent) == ("foot", "LR", "ground")
    assert root.mass == pytest.approx(3.5, abs=1e-15)
    # foot CoM (0.05, 0, 0.02) in the foot frame; shank CoM (0, 0, 0.2) in the shank
    # frame, which is the foot frame shifted by +0.05 in z (the fixed joint's inverse)
    want = (0.5 * np.array([0.05, 0, 0.02]) + 3.0 * np.array([0, 0, 0.25])) / 3.5
    assert np.abs(root.com - want).max() < 1e-15
    model = ft.build_model(robot)
    # knee angle q: thigh = shank · Rot(y, q)^-1 · origin^-1: the thigh's CoM, 0.2 m above
    # the knee, rotates by -q about y seen from the shank
    q = np.array([0.3, 0.0])
    T = model.frame(q, "knee")                     # the thigh link frame
    knee_at = np.array([0, 0, 0.05])               # the knee axis in the foot frame
    c, s = math.cos(-0.3), math.sin(-0.3)
    Ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    assert np.abs(T[:3, :3] - Ry).max() < 1e-15
    assert np.abs(T[:3, 3] - knee_at).max() < 1e-15


# ------------------------------------------------------------------ fuzz
from collections import Counter  # noqa: E402
import re  # noqa: E402

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_OK_URDF = (BAD / "_urdf_ok.urdf").read_text(encoding="utf-8")
_OK_PROBLEM = (BAD / "_problem_urdf_ok.toml").read_text(encoding="utf-8")
_ATTR = list(re.finditer(r'(\w+)="([^"]*)"', _OK_URDF))
_ELEMENTS = list(re.finditer(r"<(inertial|origin|axis|limit|mass|inertia|parent|child)\b"
                             r"[^>]*?(/>|>.*?</\1>)", _OK_URDF, re.S))
_VALUES = st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "", "1 2", "0 0 0 0", "-1", "abc", "1e400",
                     "0 0 0", "1 0 0", "foot", "shank", "thigh", "tip", "knee", "hip",
                     "fixed", "continuous", "prismatic", "floating", "0", "1e-300"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.lists(st.floats(-2, 2), min_size=1, max_size=4).map(lambda v: " ".join(map(repr, v))),
    st.text(max_size=8))


def _escape_attr(v: str) -> str:
    return (v.replace("&", "&amp;").replace("<", "&lt;").replace('"', "&quot;"))


@settings(max_examples=200, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def _fuzz_urdf_once(data, tmp, outcomes):
    text = _OK_URDF
    kind = data.draw(st.sampled_from(["attribute", "delete", "truncate", "root"]))
    if kind == "attribute":
        m = data.draw(st.sampled_from(_ATTR))
        v = _escape_attr(data.draw(_VALUES))
        text = text[:m.start(2)] + v + text[m.end(2):]
    elif kind == "delete":
        m = data.draw(st.sampled_from(_ELEMENTS))
        text = text[:m.start()] + text[m.end():]
    elif kind == "truncate":
        text = text[:data.draw(st.integers(0, len(text) - 1))]
    root = data.draw(st.sampled_from(["foot", "shank", "thigh", "tip"])) if kind == "root" \
        else "foot"
    (tmp / "_urdf_ok.urdf").write_text(text, encoding="utf-8")
    (tmp / "p.toml").write_text(_OK_PROBLEM.replace('root = "foot"', f'root = "{root}"'),
                                encoding="utf-8")
    try:
        problem = ft.load_problem(tmp / "p.toml")
    except ft.ProblemError as err:
        msg = str(err)
        assert len(msg.splitlines()) == 1 and msg.isprintable(), msg
        assert err.file in (str(tmp / "p.toml"), str(tmp / "_urdf_ok.urdf")), msg
        assert err.reason
        outcomes["ProblemError"] += 1
    else:
        for j in problem.robot.joints:
            for a in (j.origin, j.link, j.com, j.inertia):
                assert np.all(np.isfinite(a))
            assert j.mass >= 0.0 and np.linalg.eigvalsh(j.inertia)[0] >= -1e-12
        outcomes["loaded"] += 1
    outcomes[kind] += 1


def test_fuzz_urdf(tmp_path):
    """Mutated URDFs (attribute values, deleted elements, truncation, other roots): a
    Problem or a one-line ProblemError naming the problem or the URDF file, nothing else."""
    outcomes: Counter = Counter()
    _fuzz_urdf_once(tmp=tmp_path, outcomes=outcomes)
    assert outcomes["loaded"] + outcomes["ProblemError"] >= 150, outcomes
    assert outcomes["loaded"] > 0 and outcomes["ProblemError"] > 0, outcomes


def test_export_of_an_imported_robot(built):
    """``flexitraj export-urdf`` of the re-rooted Talos (frame + axis joints, reversed
    ones included), read back by Pinocchio with a fixed base: the same H and h."""
    robot, model, *_ = built("talos")
    pm = pin.buildModelFromXML(urdf_export.to_urdf(robot))
    pd = pm.createData()
    iv = np.array([pm.joints[pm.getJointId(n)].idx_v for n in model.joint_names])
    assert pm.nv == model.n
    worst = 0.0
    for q, dq in _states(model.n, 6, count=5):
        qp, vp = np.zeros(pm.nq), np.zeros(pm.nv)
        qp[iv], vp[iv] = q, dq
        M = pin.crba(pm, pd, qp)
        M = (np.triu(M) + np.triu(M, 1).T)[np.ix_(iv, iv)]
        h = pin.rnea(pm, pd, qp, vp, np.zeros(pm.nv))[iv]
        worst = max(worst, rel(model.mass_matrix(q), M), rel(model.bias(q, dq), h))
    assert worst <= RTOL, worst


def test_cli_model_and_record_of_a_urdf_problem(capsys):
    """``flexitraj model`` on the Talos problem; a saved run's problem record rebuilds the
    same problem (same hash: the URDF read again through package://)."""
    from flexitraj.cli import parser as cli
    from flexitraj.results.provenance import record_problem, problem_from_record
    assert cli.main(["model", str(TALOS_PROBLEM)]) == 0
    out = capsys.readouterr().out
    assert "AE (active, elastic)  eo =  8" in out and "leg_right_4_joint" in out
    problem = ft.load_problem(TALOS_PROBLEM, overrides=["joints.torso_1_joint.type=\"LR\""])
    again = problem_from_record(record_problem(problem))
    assert again.sha256 == problem.sha256
    assert again.robot.joint_names == problem.robot.joint_names


def test_locked_mimic_joints_follow_their_master(built):
    import xml.etree.ElementTree as ET
    robot, _, _, path, _ = built("talos_full")
    mimics = [(el.get("name"), el.find("mimic")) for el in ET.parse(path).getroot().findall("joint")
              if el.find("mimic") is not None and el.get("type") != "fixed"]
    assert len(mimics) >= 4
    for name, m in mimics:
        want = (float(m.get("multiplier", 1.0)) * robot.joint(m.get("joint")).q_locked
                + float(m.get("offset", 0.0)))
        assert robot.joint(name).type == "LR"
        assert abs(robot.joint(name).q_locked - want) < 1e-15
    tiny = BAD / "_urdf_mimic.urdf"                 # knee mimics hip
    r = load_urdf(tiny, root="foot", joints={"hip": {"type": "LR", "q_locked": 0.5},
                                             "knee": {"type": "LR"}})
    assert r.joint("knee").q_locked == 0.5
    with pytest.raises(ft.ProblemError, match="follows 'hip'"):
        load_urdf(tiny, root="foot", joints={"hip": {"type": "LR"},
                                             "knee": {"type": "LR", "q_locked": 0.1}})
    with pytest.raises(ft.ProblemError, match="must both be LR"):
        load_urdf(tiny, root="foot", joints={"hip": {"type": "AR"}, "knee": {"type": "LR"}})


def test_urdf_robot_file_named_by_a_problem(tmp_path):
    """``robot = "robots/x.toml"`` whose [robot] table names a URDF (relative to the robot
    file); the problem's [joints] set the URDF joints' types; load_robot reads it too."""
    (tmp_path / "robots").mkdir()
    (tmp_path / "robots" / "tiny.urdf").write_text(
        (BAD / "_urdf_ok.urdf").read_text(encoding="utf-8"), encoding="utf-8")
    (tmp_path / "robots" / "tiny.toml").write_text(
        '[robot]\nurdf = "tiny.urdf"\nroot = "foot"\ndefault_type = "AR"\n', encoding="utf-8")
    (tmp_path / "p.toml").write_text(
        'robot = "robots/tiny.toml"\n[joints]\nknee = { type = "AE", stiffness = 1e4, '
        'damping = 5.0 }\n', encoding="utf-8")
    p = ft.load_problem(tmp_path / "p.toml")
    assert [(j.name, j.type) for j in p.robot.joints] == [("foot", "LR"), ("knee", "AE"),
                                                          ("hip", "AR")]
    r = ft.load_robot(tmp_path / "robots" / "tiny.toml")
    assert [j.type for j in r.joints] == ["LR", "AR", "AR"]
    (tmp_path / "q.toml").write_text('robot = "robots/tiny.toml"\n[joints]\nankle = {}\n',
                                     encoding="utf-8")
    with pytest.raises(ft.ProblemError) as info:
        ft.load_problem(tmp_path / "q.toml")
    assert info.value.file == str(tmp_path / "q.toml") and info.value.field == "ankle"


# ------------------------------------------------------------------ example-robot-data's humanoids
ERD_HUMANOIDS = {
    # name: (URDF URI, the sole or foot link rooted at, inertias to balance)
    "talos_full_v2": ("package://talos_data/robots/talos_full_v2.urdf", "right_sole_link", 0),
    "talos_full_v2_box": ("package://talos_data/robots/talos_full_v2_box.urdf",
                          "left_sole_link", 0),
    "talos_reduced": (TALOS, "right_sole_link", 0),
    "talos_reduced_box": ("package://talos_data/robots/talos_reduced_box.urdf",
                          "right_sole_link", 0),
    "talos_reduced_corrected": ("package://talos_data/robots/talos_reduced_corrected.urdf",
                                "left_sole_link", 0),
    "romeo": ("package://romeo_description/urdf/romeo.urdf", "r_sole", 0),
    "romeo_small": ("package://romeo_description/urdf/romeo_small.urdf", "r_sole", 2),
    "romeo_laas_small": ("package://romeo_description/urdf/romeo_laas_small.urdf",
                         "l_sole", 5),
    "icub": ("package://icub_description/robots/icub.urdf", "r_sole", 0),
    "icub_reduced": ("package://icub_description/robots/icub_reduced.urdf", "l_sole", 0),
    "g1_29dof": (G1, "left_ankle_roll_link", 0),
    "g1_29dof_with_hand": ("package://g1_description/urdf/g1_29dof_with_hand_rev_1_0.urdf",
                           "right_ankle_roll_link", 0),
    "alexander_lower_body": ("package://alexander_description/urdf/"
                             "alexander_v1.lowerBodyOnly.urdf", "RIGHT_FOOT", 0),
    "bolt": ("package://bolt_description/robots/bolt.urdf", "FR_FOOT", 2),
    "simple_humanoid": ("package://simple_humanoid_description/urdf/simple_humanoid.urdf",
                        "r_ankle", 0),
    "simple_humanoid_classical": ("package://simple_humanoid_description/urdf/"
                                  "simple_humanoid_classical.urdf", "l_ankle", 0),
    "human": ("package://human_description/robots/human.urdf", "right_foot", 0),
}
#: moving joints whose links carry no mass (locked, else H is singular)
MASSLESS_JOINTS = {"romeo_laas_small": ("l_gripper_joint", "r_gripper_joint")}


def _locked_mimics(path) -> dict:
    """LR for every mimic joint and its master (flexitraj locks mimic joints only)."""
    import xml.etree.ElementTree as ET
    out = {}
    for el in ET.parse(path).getroot().findall("joint"):
        m = el.find("mimic")
        if m is not None and el.get("type") != "fixed":
            out[el.get("name")] = out[m.get("joint")] = {"type": "LR"}
    return out


@pytest.mark.parametrize("name", list(ERD_HUMANOIDS))
def test_every_humanoid_of_example_robot_data(name):
    """Every biped URDF example-robot-data ships loads rooted at a sole or foot link,
    every joint moving (AR) but mimic joints and massless ones, and builds its model:
    mass, CoM and link frames equal Pinocchio's (H and h too where no inertia had to be
    balanced: balancing changes only rotational inertias)."""
    import time
    import warnings
    uri, root, n_balanced = ERD_HUMANOIDS[name]
    path = resolve_uri(uri, base=ROOT)
    joints = _locked_mimics(path)
    for nm in MASSLESS_JOINTS.get(name, ()):
        joints[nm] = {"type": "LR"}
    if n_balanced:
        with pytest.raises(ft.ProblemError) as info:
            load_urdf(path, root=root, default_type="AR", joints=joints)
        msg = str(info.value)
        assert "balance_inertia" in msg and len(msg.splitlines()) == 1, msg
        assert info.value.file == str(path) and info.value.table.startswith("link[")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = load_urdf(path, root=root, default_type="AR", joints=joints,
                          balance_inertia=bool(n_balanced))
    notes = [str(w.message) for w in caught if "balance" in str(w.message)
             or "massless link" in str(w.message)]
    assert len(notes) == n_balanced, notes
    t0 = time.perf_counter()
    model = ft.build_model(robot)
    build = time.perf_counter() - t0
    locked = {j.name: j.q_locked for j in robot.joints if j.type == "LR" and j.name != root}
    ref = PinSoleFixed(path, root, locked, model.joint_names)
    m_ref = pin.computeTotalMass(ref.model)
    assert abs(robot.total_mass - m_ref) <= RTOL * m_ref
    worst = {}
    for q, dq in _states(model.n, 8, count=2):
        qp = ref.frames(q)
        errs = {"com": rel(model.com(q), pin.centerOfMass(ref.model, ref.data, qp))}
        errs["frames"] = max(
            float(np.abs(model.frame(q, j.name)
                         - ref.data.oMf[ref.model.getFrameId(j.urdf_link)].homogeneous).max())
            for j in robot.joints)
        if not n_balanced:
            H_ref, h_ref = ref.dynamics(q, dq)
            errs["H"] = rel(model.mass_matrix(q), H_ref)
            errs["h"] = rel(model.bias(q, dq), h_ref)
        for k, v in errs.items():
            worst[k] = max(worst.get(k, 0.0), v)
    # its MJCF: MuJoCo compiles it (balanced inertias included), the same mass, a visual
    # geom on every link body
    mujoco = pytest.importorskip("mujoco")
    import dataclasses
    from flexitraj.export.mjcf import to_mjcf
    problem = dataclasses.replace(ft.load_problem(ROOT / "problems" / "pendulum1.toml"),
                                  robot=robot, task=None)
    xml = to_mjcf(problem)
    mm = mujoco.MjModel.from_xml_string(xml)
    assert abs(float(np.sum(mm.body_mass)) - robot.total_mass) <= 1e-8 * robot.total_mass
    visual = np.flatnonzero(mm.geom_group == 2)
    assert set(mm.geom_bodyid[visual]) >= {mm.body(j.name).id for j in robot.joints}
    print(f"\n{name}: rooted at {root}, n = {model.n} moving of {len(robot.joints)} joints, "
          f"{robot.total_mass:.2f} kg, build_model {build:.2f} s, "
          + ", ".join(f"{k} {v:.1e}" for k, v in worst.items())
          + f"; MJCF {len(visual)} visual geoms, {len(xml)} characters"
          + "".join(f"\n  {n.split(': ', 1)[1]}" for n in notes))
    assert model.n >= 6
    assert max(worst.values()) <= RTOL, worst


# ------------------------------------------------------------------ inertias, locked angles
def _tiny_with(tmp_path, link: str, inertial: str):
    """The corpus' tiny URDF with the ``<inertial>`` of ``link`` replaced."""
    text = _OK_URDF
    start = text.index(f'<link name="{link}">')
    a = text.index("<inertial>", start)
    b = text.index("</inertial>", a) + len("</inertial>")
    path = tmp_path / "tiny.urdf"
    path.write_text(text[:a] + inertial + text[b:], encoding="utf-8")
    return path


def _inertial(mass, ixx, iyy, izz, ixz=0.0, xyz="0 0 0.2"):
    return (f'<inertial><origin xyz="{xyz}" rpy="0 0 0"/><mass value="{mass!r}"/>'
            f'<inertia ixx="{ixx!r}" ixy="0" ixz="{ixz!r}" iyy="{iyy!r}" iyz="0" '
            f'izz="{izz!r}"/></inertial>')


def test_inertia_checks_up_to_round_off(tmp_path):
    """A zero inertia up to round-off (iCub's head: principal moments [-2.4e-35, 0,
    2.4e-35]) is a point mass, not a refused body; beyond round-off it is refused."""
    from flexitraj.description.urdf_parse import parse_urdf
    icub = parse_urdf(resolve_uri("package://icub_description/robots/icub.urdf", base=ROOT))
    head = icub.links["head"]
    assert head.mass == pytest.approx(1.33687) and not np.any(head.inertia)
    path = _tiny_with(tmp_path, "thigh", _inertial(6.0, 0.0, 0.0, 0.0, ixz=2.40741e-35))
    robot = load_urdf(path, root="foot", default_type="AR")
    assert parse_urdf(path).links["thigh"].inertia.tolist() == np.zeros((3, 3)).tolist()
    assert robot.total_mass == pytest.approx(10.5)
    for bad in (_inertial(6.0, 0.0, 0.0, 0.0, ixz=1e-6),          # moments -1e-6, 0, 1e-6
                _inertial(6.0, 0.06, 0.06, 0.12 + 1e-6)):          # A + B < C by 1e-6
        path = _tiny_with(tmp_path, "thigh", bad)
        with pytest.raises(ft.ProblemError, match="not the inertia of a body") as info:
            load_urdf(path, root="foot", default_type="AR")
        assert info.value.table == "link[thigh]" and info.value.field == "inertial.inertia"
    # on the triangle's edge (a thin rod, A + B = C) up to round-off: accepted
    path = _tiny_with(tmp_path, "thigh", _inertial(6.0, 0.06, 0.06, 0.12 * (1 + 1e-12)))
    load_urdf(path, root="foot", default_type="AR")


def test_balance_inertia(tmp_path):
    """A non-physical inertia is refused naming the option that repairs it;
    ``balance_inertia`` replaces its principal moments by their mean (MuJoCo's
    balanceinertia: the trace is kept) and says so; a massless link's inertia is dropped."""
    from flexitraj.description.urdf_parse import parse_urdf
    path = _tiny_with(tmp_path, "thigh", _inertial(6.0, 0.001, 0.001, 0.01))
    with pytest.raises(ft.ProblemError) as info:
        load_urdf(path, root="foot", default_type="AR")
    msg = str(info.value)
    assert len(msg.splitlines()) == 1 and msg.startswith(f"{path}: link[thigh].inertial.inertia:")
    assert "triangle inequality" in msg and "balance_inertia = true" in msg
    with pytest.warns(UserWarning, match=r"link\[thigh\].*\[0.001, 0.001, 0.01\] -> "
                                         r"\[0.004, 0.004, 0.004\]"):
        robot = load_urdf(path, root="foot", default_type="AR", balance_inertia=True)
    assert np.abs(parse_urdf(path, balance_inertia=True).links["thigh"].inertia
                  - 0.004 * np.eye(3)).max() < 1e-18
    assert robot.total_mass == pytest.approx(10.5)
    # Romeo's right shoulder (romeo_small.urdf): 0.00066 + 0.00068 < 0.0066
    romeo = resolve_uri("package://romeo_description/urdf/romeo_small.urdf", base=ROOT)
    raw = parse_urdf(romeo, balance_inertia=True)
    I = raw.links["RShoulderYawLink"].inertia        # ixx, iyy, izz as written: the trace
    assert np.allclose(np.linalg.eigvalsh(I), (0.000742356 + 0.00649989 + 0.000664209) / 3,
                       rtol=1e-12, atol=0)
    assert [n.split(": ")[1] for n in raw.notes] == ["link[RShoulderYawLink].inertial.inertia",
                                                     "link[RElbowYawLink].inertial.inertia"]
    # a massless link with an inertia (Bolt's feet)
    path = _tiny_with(tmp_path, "tip", _inertial(0.0, 5.7e-7, 8.4e-7, 5.3e-7))
    with pytest.raises(ft.ProblemError, match="zero mass must have zero inertia.*"
                                              "balance_inertia"):
        load_urdf(path, root="foot", default_type="AR")
    with pytest.warns(UserWarning, match=r"link\[tip\].*massless link: inertia dropped"):
        load_urdf(path, root="foot", default_type="AR", joints={"hip": {"type": "LR"}},
                  balance_inertia=True)


def test_balance_inertia_in_a_problem_file(tmp_path):
    """``[robot] balance_inertia = true``; a value that is not a boolean is refused on one
    line naming the problem file and the field."""
    base = ('[robot]\nurdf = "package://romeo_description/urdf/romeo_small.urdf"\n'
            'root = "r_sole"\ndefault_type = "AR"\n')
    (tmp_path / "p.toml").write_text(base, encoding="utf-8")
    with pytest.raises(ft.ProblemError, match="RShoulderYawLink.*balance_inertia"):
        ft.load_problem(tmp_path / "p.toml")
    (tmp_path / "p.toml").write_text(base + "balance_inertia = true\n", encoding="utf-8")
    with pytest.warns(UserWarning) as caught:
        p = ft.load_problem(tmp_path / "p.toml")
    assert [str(w.message).split(": ")[1] for w in caught] == [
        "link[RShoulderYawLink].inertial.inertia", "link[RElbowYawLink].inertial.inertia"]
    assert p.robot.total_mass == pytest.approx(40.52937)
    (tmp_path / "p.toml").write_text(base + 'balance_inertia = "yes"\n', encoding="utf-8")
    with pytest.raises(ft.ProblemError) as info:
        ft.load_problem(tmp_path / "p.toml")
    assert str(info.value) == (f"{tmp_path / 'p.toml'}: robot.balance_inertia: expected "
                               "true or false, got 'yes'")


TALOS_FULL = "package://talos_data/robots/talos_full_v2.urdf"
TALOS_SRDF = "package://talos_data/srdf/talos.srdf"


def test_locked_angle_outside_limits_is_moved_into_them():
    """Talos full, every other joint locked: 0 is outside arm_*_2_joint's limits; the
    joint is locked at its nearest limit and a warning says so."""
    import warnings
    path = resolve_uri(TALOS_FULL, base=ROOT)
    limits = _urdf_joint_limits(path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = load_urdf(path, root="right_sole_link", default_type="LR",
                          joints={"leg_right_4_joint": {"type": "AR"}})
    notes = sorted(str(w.message) for w in caught)
    assert len(notes) == 2 and all(n.startswith(f"{path}: joint[arm_") for n in notes), notes
    assert "joint[arm_left_2_joint]: locked at 0.00872665 rad" in notes[0]
    assert robot.joint("arm_left_2_joint").q_locked == limits["arm_left_2_joint"][0]
    assert robot.joint("arm_right_2_joint").q_locked == limits["arm_right_2_joint"][1]
    assert robot.joint("arm_left_1_joint").q_locked == 0.0
    ft.build_model(robot)
    # an explicit q_locked outside the limits is still an error
    with pytest.raises(ft.ProblemError, match="outside limits.q"):
        load_urdf(path, root="right_sole_link",
                  joints={"arm_left_2_joint": {"type": "LR", "q_locked": 0.0}})


def test_posture_from_an_srdf_and_a_table(tmp_path):
    """``posture`` = an SRDF group state (``srdf`` = its file) or a table of angles: the
    default locked angles; ``[joints] q_locked`` wins; errors name the field."""
    import warnings
    from flexitraj.description.urdf_parse import srdf_group_state
    path = resolve_uri(TALOS_FULL, base=ROOT)
    srdf = resolve_uri(TALOS_SRDF, base=ROOT)
    half = srdf_group_state(srdf, "half_sitting")
    assert "root_joint" not in half and half["arm_left_2_joint"] == 0.173046
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = load_urdf(TALOS_FULL, root="right_sole_link", srdf=TALOS_SRDF,
                          posture="half_sitting",
                          joints={"torso_1_joint": {"type": "LR", "q_locked": 0.1}})
    assert not caught, [str(w.message) for w in caught]
    for j in robot.joints:
        if j.name in half and j.name != "torso_1_joint":
            assert j.q_locked == half[j.name], j.name
    assert robot.joint("torso_1_joint").q_locked == 0.1
    assert robot.joint("leg_left_4_joint").q_locked > 0.5                  # knees bent
    with pytest.warns(UserWarning, match=r"joint\[arm_right_2_joint\]"):
        r2 = load_urdf(TALOS_FULL, root="right_sole_link",
                       posture={"arm_left_2_joint": 0.5, "leg_left_4_joint": 0.3})
    assert (r2.joint("arm_left_2_joint").q_locked, r2.joint("leg_left_4_joint").q_locked) == (
        0.5, 0.3)
    # the problem file: srdf relative to it (or package://), its text in the hash
    (tmp_path / "talos.srdf").write_text(srdf.read_text(encoding="utf-8"), encoding="utf-8")
    base = ('[robot]\nurdf = "package://talos_data/robots/talos_full_v2.urdf"\n'
            'root = "right_sole_link"\n')
    (tmp_path / "p.toml").write_text(base + 'srdf = "talos.srdf"\nposture = "half_sitting"\n',
                                     encoding="utf-8")
    a = ft.load_problem(tmp_path / "p.toml")
    assert a.robot.joint("arm_left_4_joint").q_locked == half["arm_left_4_joint"]
    (tmp_path / "talos.srdf").write_text(srdf.read_text(encoding="utf-8").replace(
        '"arm_left_4_joint" value="-0.525366"', '"arm_left_4_joint" value="-0.5"'),
        encoding="utf-8")
    b = ft.load_problem(tmp_path / "p.toml")
    assert b.robot.joint("arm_left_4_joint").q_locked == -0.5 and a.sha256 != b.sha256
    cases = {
        'posture = { arm_left_2_joint = 3.0 }': ("robot.posture", "arm_left_2_joint",
                                                 "outside the limits"),
        'posture = { arm_left_9_joint = 0.0 }': ("robot.posture", "arm_left_9_joint",
                                                 "no moving joint"),
        'posture = "half_sitting"': ("robot", "posture", "give the SRDF"),
        'srdf = "talos.srdf"\nposture = "sitting"': (None, None, "half_sitting"),
        'srdf = "talos.srdf"': ("robot", "srdf", "needs posture"),
        'posture = 1.0': ("robot", "posture", "expected a table"),
    }
    for extra, (table, field, fragment) in cases.items():
        (tmp_path / "p.toml").write_text(base + extra + "\n", encoding="utf-8")
        with pytest.raises(ft.ProblemError) as info:
            ft.load_problem(tmp_path / "p.toml")
        msg = str(info.value)
        assert fragment in msg and len(msg.splitlines()) == 1, msg
        if table is not None:
            assert (info.value.table, info.value.field) == (table, field), msg
            assert info.value.file == str(tmp_path / "p.toml")
        else:
            assert info.value.file == str(tmp_path / "talos.srdf"), msg
