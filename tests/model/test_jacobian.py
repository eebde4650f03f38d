"""Geometric Jacobians vs central finite differences of the forward kinematics.

For every named point (and every joint frame origin) of the 13-DOF humanoid
(problems/halfstep13.toml), the 25-DOF humanoid (all 25 joints free) and the toy
tree: ``J[:3] @ dq`` equals ``(p(q + h dq) - p(q - h dq)) / 2h`` and ``J[3:] @ dq``
equals ``log(R(q + h dq) R(q - h dq)^T) / 2h`` (world-frame angular velocity of the
link the point is fixed to), to 1e-6 relative.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import flexitraj as ft

from paths import PROBLEMS, ROOT
H_FD = 1e-6
REL = 1e-6


def _robot(label):
    if label == "halfstep13":
        return ft.load_problem(PROBLEMS / "halfstep13.toml").robot
    if label == "humanoid25":
        r = ft.load_robot(PROBLEMS / "robots" / "humanoid25.toml")
        # free every joint (the file locks the sole joints): 25 DOF
        return r.with_joints([dataclasses.replace(j, type="AR") if j.type == "LR" else j
                              for j in r.joints])
    if label in ("toytree", "arm2", "pendulum1"):
        return ft.load_robot(PROBLEMS / "robots" / f"{label}.toml")
    raise KeyError(label)


_CACHE = {}


def _model(label):
    if label not in _CACHE:
        _CACHE[label] = ft.build_model(_robot(label))
    return _CACHE[label]


def _log_rate(Rp, Rm, h):
    return Rotation.from_matrix(Rp @ Rm.T).as_rotvec() / (2.0 * h)


def _samples(model, seed, count=4):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        q = rng.uniform(-1.0, 1.0, model.n)
        dq = rng.normal(size=model.n)
        out.append((q, dq / np.linalg.norm(dq)))
    return out


def _check(err, ref, what):
    tol = REL * np.linalg.norm(ref) + 1e-10
    assert np.linalg.norm(err) <= tol, f"{what}: |err| = {np.linalg.norm(err):.3e}, " \
                                       f"|ref| = {np.linalg.norm(ref):.3e}"


@pytest.mark.parametrize("label", ["halfstep13", "humanoid25", "toytree", "arm2", "pendulum1"])
def test_point_jacobians(label):
    model = _model(label)
    robot = model.robot
    if label == "humanoid25":
        assert model.n == 25
    assert len(robot.points) > 0
    worst = 0.0
    moving = 0
    for s, (q, dq) in enumerate(_samples(model, seed=sum(map(ord, label)))):
        for p in robot.points:
            J = np.asarray(model.jacobian(q, p.name)).reshape(6, model.n)
            v = J[:3] @ dq
            w = J[3:] @ dq
            assert np.shape(model.point(q, p.name)) == (3,), \
                f"{label}: point({p.name!r}) has shape {np.shape(model.point(q, p.name))}"
            fd_v = (model.point(q + H_FD * dq, p.name) - model.point(q - H_FD * dq, p.name)) \
                / (2 * H_FD)
            _check(v - fd_v, fd_v, f"{label} point {p.name} linear, sample {s}")
            if p.joint == "ground":
                np.testing.assert_array_equal(J, 0.0)
                continue
            Rp = model.frame(q + H_FD * dq, p.joint)[:3, :3]
            Rm = model.frame(q - H_FD * dq, p.joint)[:3, :3]
            fd_w = _log_rate(Rp, Rm, H_FD)
            _check(w - fd_w, fd_w, f"{label} point {p.name} angular, sample {s}")
            worst = max(worst, np.linalg.norm(v - fd_v) / (np.linalg.norm(fd_v) + 1e-12))
            moving += np.linalg.norm(fd_v) > 1e-3
    assert moving > 0          # the check saw real motion


@pytest.mark.parametrize("label", ["halfstep13", "humanoid25", "toytree"])
def test_joint_frame_jacobians(label):
    """Jacobian of each joint's link-frame origin and its angular velocity."""
    model = _model(label)
    for s, (q, dq) in enumerate(_samples(model, seed=7, count=2)):
        for name in model.frame_names:
            J = np.asarray(model.jacobian(q, name)).reshape(6, model.n)
            Tp, Tm = model.frame(q + H_FD * dq, name), model.frame(q - H_FD * dq, name)
            fd_v = (Tp[:3, 3] - Tm[:3, 3]) / (2 * H_FD)
            fd_w = _log_rate(Tp[:3, :3], Tm[:3, :3], H_FD)
            _check(J[:3] @ dq - fd_v, fd_v, f"{label} frame {name} linear, sample {s}")
            _check(J[3:] @ dq - fd_w, fd_w, f"{label} frame {name} angular, sample {s}")


def test_jacobian_columns_of_locked_joints_absent():
    """LR joints are removed: the 13-DOF model's Jacobians have 13 columns and a
    point's column for a joint that is not its ancestor is zero."""
    model = _model("halfstep13")
    q = np.full(model.n, 0.1)
    J = np.asarray(model.jacobian(q, "l_sole")).reshape(6, model.n)
    assert J.shape == (6, model.n)
    Jr = np.asarray(model.jacobian(q, "r_ankle")).reshape(6, model.n)
    # the right ankle point sits below every left-leg joint in the tree
    left = [i for i, nm in enumerate(model.joint_names) if nm.startswith("l_")]
    assert left
    np.testing.assert_array_equal(Jr[:, left], 0.0)
