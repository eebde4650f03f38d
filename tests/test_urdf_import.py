"""URDF import (flexitraj.urdf_import) against Pinocchio loading the same URDF.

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
from pathlib import Path

import numpy as np
import pytest

import flexitraj as ft
from flexitraj import urdf as urdf_export
from flexitraj.urdf_import import load_urdf, resolve_uri, z_to

pin = pytest.importorskip("pinocchio")

N_STATES = 20
RTOL = 1e-9
ROOT = Path(__file__).resolve().parents[1]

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
            q0[full.joints[jid].idx_q] = val
        self.model = pin.buildReducedModel(full, ids, q0)
        self.data = self.model.createData()
        self.fid = self.model.getFrameId(sole)
        self.iq = np.array([self.model.joints[self.model.getJointId(n)].idx_q for n in moving])
        self.iv = np.array([self.model.joints[self.model.getJointId(n)].idx_v for n in moving])
        assert self.model.nv == 6 + len(moving)

    def configure(self, q):
        m, d = self.model, self.data
        qp = pin.neutral(m)
        qp[self.iq] = q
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
                if el.get("type") in ("revolute", "continuous") and n not in joints:
                    lo, hi = limits.get(n, (-1.0, 1.0))
                    joints[n] = {"type": "LR", "q_locked": float(rng.uniform(lo, hi))}
            robot = load_urdf(path, root=root, joints=joints)
            model = ft.build_model(robot)
            locked = {n: v["q_locked"] for n, v in joints.items() if v["type"] == "LR"}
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
    assert worst[0] <= RTOL and worst[1] <= RTOL, worst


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
    assert max(worst_p, worst_R, worst_c) <= RTOL, (worst_p, worst_R, worst_c)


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
    robot = ft.load_problem(ROOT / "problems" / "halfstep13.toml").robot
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
    assert worst <= 1e-12, worst
