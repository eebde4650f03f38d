"""URDF export (``flexitraj.export.urdf.to_urdf``) read back by Pinocchio and MuJoCo.

Both readers parse the XML themselves, so this checks the exported kinematics and
inertials against flexitraj's own model: mass matrix (1e-9 relative), bias forces,
link frames and total mass, at seeded random configurations, with the q order mapped
by joint name.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

import flexitraj as ft
from flexitraj.export import urdf
from flexitraj.description.fields import rot_rpy

try:
    from . import pinocchio_ref as pr
except ImportError:
    import pinocchio_ref as pr

pin = pytest.importorskip("pinocchio")
mujoco = pytest.importorskip("mujoco")

RTOL = 1e-9
N_STATES = 50


@pytest.fixture(scope="module")
def cases():
    cache = {}

    def get(name):
        if name not in cache:
            r = pr.load(name)
            cache[name] = (r, ft.build_model(r))
        return cache[name]

    return get


def rel(a, ref):
    return float(np.linalg.norm(np.asarray(a) - np.asarray(ref)) / np.linalg.norm(ref))


def configurations(n, seed, count=N_STATES):
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-np.pi, np.pi, n), rng.uniform(-3.0, 3.0, n)) for _ in range(count)]


# ------------------------------------------------------------------------ the XML itself
@pytest.mark.parametrize("name", pr.ROBOTS)
def test_structure(name, cases):
    robot, model = cases(name)
    text = urdf.to_urdf(robot)
    root = ET.fromstring(text)
    joints = {j.get("name"): j for j in root.findall("joint")}
    links = {ln.get("name"): ln for ln in root.findall("link")}
    assert "ground" in links
    for j in robot.joints:
        e = joints[j.name]
        assert e.get("type") == ("fixed" if j.type == "LR" else
                                 "prismatic" if j.prismatic else "revolute")
        assert e.find("parent").get("link") == j.parent
        assert joints[j.name + urdf.DH_SUFFIX].get("type") == "fixed"
        inertial = links[j.name].find("inertial")
        assert (inertial is None) == (j.mass == 0.0)      # massless: exactly no mass
        if j.type != "LR":
            lim = e.find("limit")
            lo, hi = j.limits.q if j.limits.q is not None else (-urdf.WIDE_LIMIT, urdf.WIDE_LIMIT)
            assert (float(lim.get("lower")), float(lim.get("upper"))) == (lo, hi)
    assert root.find("mujoco") is None
    assert ET.fromstring(urdf.to_urdf(robot, mujoco=True)).find("mujoco") is not None
    if hasattr(model, "to_urdf"):
        assert model.to_urdf() == text


def test_rpy_round_trip():
    rng = np.random.default_rng(0)
    angles = [rng.uniform(-np.pi, np.pi, 3) for _ in range(200)]
    angles += [np.array([r, s * np.pi / 2, y]) for r, y in rng.uniform(-3, 3, (20, 2))
               for s in (-1, 1)]
    angles += [np.array([-np.pi, -np.pi / 2, 0.0]), np.zeros(3), np.array([np.pi, 0, np.pi])]
    for a in angles:
        R = rot_rpy(*a)
        assert np.abs(rot_rpy(*urdf.rpy_from_matrix(R)) - R).max() < 1e-14


# ------------------------------------------------------------------------ Pinocchio
@pytest.fixture(scope="module")
def pin_models(cases):
    cache = {}

    def get(name):
        if name not in cache:
            robot, model = cases(name)
            pm = pin.buildModelFromXML(urdf.to_urdf(robot))
            pm.gravity = pin.Motion(np.array(robot.gravity, float), np.zeros(3))
            iq = np.array([pm.idx_vs[pm.getJointId(nm)] for nm in model.joint_names])
            cache[name] = (pm, pm.createData(), iq)
        return cache[name]

    return get


@pytest.mark.parametrize("name", pr.ROBOTS)
def test_pinocchio_loads(name, cases, pin_models):
    robot, model = cases(name)
    pm, pd, iq = pin_models(name)
    assert pm.nq == pm.nv == model.n                    # one coordinate per non-LR joint
    assert sorted(pm.names[i] for i in range(1, pm.njoints)) == sorted(model.joint_names)
    kinds = {j.name: "JointModelPZ" if j.prismatic else "JointModelRZ" for j in robot.joints}
    assert all(pm.joints[i].shortname() == kinds[pm.names[i]] for i in range(1, pm.njoints))
    assert sum(Y.mass for Y in pm.inertias) == pytest.approx(robot.total_mass, rel=1e-14)


@pytest.mark.parametrize("name", pr.ROBOTS)
def test_pinocchio_mass_matrix_and_bias(name, cases, pin_models):
    robot, model = cases(name)
    pm, pd, iq = pin_models(name)
    worst_H = worst_h = 0.0
    for q, dq in configurations(model.n, 11):
        qp = np.zeros(pm.nq)
        qp[iq] = q
        vp = np.zeros(pm.nv)
        vp[iq] = dq
        M = np.array(pin.crba(pm, pd, qp))
        M = np.triu(M) + np.triu(M, 1).T
        worst_H = max(worst_H, rel(model.mass_matrix(q), M[np.ix_(iq, iq)]))
        h = pin.rnea(pm, pd, qp, vp, np.zeros(pm.nv))[iq]
        worst_h = max(worst_h, rel(model.bias(q, dq), h))
    assert worst_H < RTOL, f"{name}: URDF/Pinocchio H, max relative error {worst_H:.2e}"
    assert worst_h < RTOL, f"{name}: URDF/Pinocchio h, max relative error {worst_h:.2e}"


@pytest.mark.parametrize("name", pr.ROBOTS)
def test_pinocchio_frames(name, cases, pin_models):
    """The link ``NAME`` of the URDF is flexitraj's frame ``T_i`` of joint ``NAME``."""
    robot, model = cases(name)
    pm, pd, iq = pin_models(name)
    for q, _ in configurations(model.n, 12, count=5):
        qp = np.zeros(pm.nq)
        qp[iq] = q
        pin.framesForwardKinematics(pm, pd, qp)
        for j in robot.joints:
            fid = pm.getFrameId(j.name, pin.FrameType.BODY)
            T = model.frame(q, j.name)
            np.testing.assert_allclose(pd.oMf[fid].homogeneous, T, rtol=0, atol=1e-12)


# ------------------------------------------------------------------------ MuJoCo
@pytest.fixture(scope="module")
def mj_models(cases):
    cache = {}

    def get(name):
        if name not in cache:
            robot, model = cases(name)
            mm = mujoco.MjModel.from_xml_string(urdf.to_urdf(robot, mujoco=True))
            ids = [mujoco.mj_name2id(mm, mujoco.mjtObj.mjOBJ_JOINT, nm) for nm in model.joint_names]
            assert min(ids) >= 0
            qadr = np.array([mm.jnt_qposadr[i] for i in ids])
            dadr = np.array([mm.jnt_dofadr[i] for i in ids])
            exact = ft.build_model(urdf.mujoco_robot(robot))
            cache[name] = (mm, mujoco.MjData(mm), qadr, dadr, exact)
        return cache[name]

    return get


@pytest.mark.parametrize("name", pr.ROBOTS)
def test_mujoco_loads(name, cases, mj_models):
    robot, model = cases(name)
    mm, md, qadr, dadr, exact = mj_models(name)
    assert mm.nq == mm.nv == model.n
    assert np.all(mm.dof_armature == 0.0)
    n_eps = sum(1 for j in robot.joints if j.type != "LR" and j.mass == 0.0)
    assert mujoco.mj_getTotalmass(mm) == pytest.approx(
        robot.total_mass + n_eps * urdf.MUJOCO_MIN_MASS, rel=1e-14)
    assert mujoco.mj_getTotalmass(mm) == pytest.approx(robot.total_mass, rel=1e-9)
    # the plain export stays exact: MuJoCo refuses its massless moving links
    if n_eps:
        with pytest.raises(ValueError, match="mjMINVAL"):
            mujoco.MjModel.from_xml_string(urdf.to_urdf(robot))


@pytest.mark.parametrize("name", pr.ROBOTS)
def test_mujoco_mass_matrix_and_bias(name, cases, mj_models):
    """MuJoCo's H (``mj_fullM`` after ``mj_forward``) and bias ``qfrc_bias``: exact
    (1e-9) against the robot the MuJoCo URDF describes (``urdf.mujoco_robot``: 1e-10 kg
    on massless moving links), and within 1e-9 of the robot itself."""
    robot, model = cases(name)
    mm, md, qadr, dadr, exact = mj_models(name)
    mm.opt.gravity[:] = robot.gravity
    worst = dict(H=0.0, H_eps=0.0, h=0.0)
    for q, dq in configurations(model.n, 13):
        md.qpos[:] = 0.0
        md.qvel[:] = 0.0
        md.qpos[qadr] = q
        md.qvel[dadr] = dq
        mujoco.mj_forward(mm, md)
        F = np.zeros((mm.nv, mm.nv))
        mujoco.mj_fullM(mm, md, F)
        F = F[np.ix_(dadr, dadr)]
        worst["H"] = max(worst["H"], rel(exact.mass_matrix(q), F))
        worst["H_eps"] = max(worst["H_eps"], rel(model.mass_matrix(q), F))
        worst["h"] = max(worst["h"], rel(exact.bias(q, dq), md.qfrc_bias[dadr]))
    assert max(worst.values()) < RTOL, f"{name}: URDF/MuJoCo max relative errors {worst}"


@pytest.mark.parametrize("name", ["halfstep13", "humanoid25_AR", "randomtree"])
def test_mujoco_frames(name, cases, mj_models):
    robot, model = cases(name)
    mm, md, qadr, dadr, exact = mj_models(name)
    for q, _ in configurations(model.n, 14, count=5):
        md.qpos[qadr] = q
        mujoco.mj_kinematics(mm, md)
        for j in robot.joints:
            b = mujoco.mj_name2id(mm, mujoco.mjtObj.mjOBJ_BODY, j.name)
            T = model.frame(q, j.name)
            np.testing.assert_allclose(md.xpos[b], T[:3, 3], rtol=0, atol=1e-12)
            np.testing.assert_allclose(md.xmat[b].reshape(3, 3), T[:3, :3], rtol=0, atol=1e-12)
