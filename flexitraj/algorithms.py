"""Free algorithms over the fixed-base tree (Featherstone): RNEA, CRBA, ABA.

Symbolic (casadi SX) recursions over the bodies of a :class:`~flexitraj.kinematics.Tree`
rooted at the ground (the stance-foot platform), in the body frames ``B_k`` of
:func:`_joint_transforms`. They know nothing of joint types: :mod:`flexitraj.dynamics`
assembles the elastic model (seed eqs. 14–17) from them.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from . import spatial
from .description import Robot
from .kinematics import Tree, joint_angles, rot_z

# ------------------------------------------------------------------ symbolic tree pieces
def _parent_link(robot: Robot, tree: Tree, k: int):
    p = tree.parent[k]
    if p < 0:
        return np.eye(4)
    jp = robot.joints[p]
    return jp.link


def _joint_transforms(robot: Robot, tree: Tree, q) -> list:
    """Plücker transforms parent body frame -> body frame ``B_k`` (file order)."""
    angles = joint_angles(robot, tree, q)
    X = [None] * len(robot.joints)
    for k, j in enumerate(robot.joints):
        Lp = _parent_link(robot, tree, k)
        C = Lp @ j.origin
        th = angles[k] + j.dh.theta0
        if tree.dof[k] < 0:
            c, s = np.cos(th), np.sin(th)
            R = C[:3, :3] @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            X[k] = ca.SX(spatial.xlt(ca.DM(R), ca.DM(C[:3, 3])))
        else:
            R = ca.DM(C[:3, :3]) @ rot_z(ca.cos(th), ca.sin(th))
            X[k] = spatial.xlt(R, ca.DM(C[:3, 3]))
    return X


def _body_inertias(robot: Robot) -> list:
    """Spatial inertia of each link in its body frame ``B_k`` (numpy, 6×6)."""
    out = []
    for j in robot.joints:
        L = j.link
        RL, pL = L[:3, :3], L[:3, 3]
        out.append(spatial.inertia(j.mass, RL @ j.com + pL, RL @ j.inertia @ RL.T))
    return out


_S = ca.DM([0, 0, 1, 0, 0, 0])


def _ground_accel(robot: Robot):
    return ca.vertcat(ca.DM.zeros(3), -ca.DM(robot.gravity))


def rnea(robot: Robot, tree: Tree, X, Ib, q, dq, ddq, fext=None):
    """Recursive Newton–Euler: joint torques (n,) and the spatial force that the
    ground transmits to the robot, ``[n; f]`` in the ground frame about its origin."""
    nb = len(robot.joints)
    v, a, f = [None] * nb, [None] * nb, [None] * nb
    a0 = _ground_accel(robot)
    for k in tree.order:
        p = tree.parent[k]
        vp = ca.SX.zeros(6) if p < 0 else v[p]
        ap = a0 if p < 0 else a[p]
        i = tree.dof[k]
        if i < 0:
            v[k] = X[k] @ vp
            a[k] = X[k] @ ap
        else:
            vj = _S * dq[i]
            v[k] = X[k] @ vp + vj
            a[k] = X[k] @ ap + _S * ddq[i] + spatial.crm(v[k]) @ vj
        I = ca.DM(Ib[k])
        f[k] = I @ a[k] + spatial.crf(v[k]) @ (I @ v[k])
        if fext is not None and fext[k] is not None:
            f[k] = f[k] - fext[k]
    n = sum(1 for d in tree.dof if d >= 0)
    tau = [None] * n
    f_root = ca.SX.zeros(6)
    for k in reversed(tree.order):
        i = tree.dof[k]
        if i >= 0:
            tau[i] = f[k][2]
        p = tree.parent[k]
        if p < 0:
            f_root = f_root + X[k].T @ f[k]
        else:
            f[p] = f[p] + X[k].T @ f[k]
    return ca.vertcat(*tau), f_root


def crba(robot: Robot, tree: Tree, X, Ib):
    """Composite-rigid-body algorithm: the joint-space inertia matrix H (n×n)."""
    n = sum(1 for d in tree.dof if d >= 0)
    Ic = [ca.SX(ca.DM(I)) for I in Ib]
    for k in reversed(tree.order):
        p = tree.parent[k]
        if p >= 0:
            Ic[p] = Ic[p] + X[k].T @ Ic[k] @ X[k]
    H = ca.SX.zeros(n, n)
    for k in tree.order:
        i = tree.dof[k]
        if i < 0:
            continue
        F = Ic[k][:, 2]
        H[i, i] = F[2]
        j = k
        while tree.parent[j] >= 0:
            F = X[j].T @ F
            j = tree.parent[j]
            jj = tree.dof[j]
            if jj >= 0:
                H[i, jj] = F[2]
                H[jj, i] = F[2]
    return H


def aba(robot: Robot, tree: Tree, X, Ib, q, dq, tau, armature, fext=None):
    """Articulated-body algorithm: ddq (n,) for joint torques ``tau`` with ``armature``."""
    nb = len(robot.joints)
    n = sum(1 for d in tree.dof if d >= 0)
    v, c, IA, pA = [None] * nb, [None] * nb, [None] * nb, [None] * nb
    for k in tree.order:
        p = tree.parent[k]
        vp = ca.SX.zeros(6) if p < 0 else v[p]
        i = tree.dof[k]
        if i < 0:
            v[k] = X[k] @ vp
            c[k] = ca.SX.zeros(6)
        else:
            vj = _S * dq[i]
            v[k] = X[k] @ vp + vj
            c[k] = spatial.crm(v[k]) @ vj
        I = ca.SX(ca.DM(Ib[k]))
        IA[k] = I
        pA[k] = spatial.crf(v[k]) @ (I @ v[k])
        if fext is not None and fext[k] is not None:
            pA[k] = pA[k] - fext[k]
    U, D, uu = [None] * nb, [None] * nb, [None] * nb
    for k in reversed(tree.order):
        i = tree.dof[k]
        if i >= 0:
            U[k] = IA[k][:, 2]
            D[k] = U[k][2] + armature[i]
            uu[k] = tau[i] - pA[k][2]
            Ia = IA[k] - (U[k] @ U[k].T) / D[k]
            pa = pA[k] + Ia @ c[k] + U[k] * (uu[k] / D[k])
        else:
            Ia = IA[k]
            pa = pA[k]
        p = tree.parent[k]
        if p >= 0:
            IA[p] = IA[p] + X[k].T @ Ia @ X[k]
            pA[p] = pA[p] + X[k].T @ pa
    a = [None] * nb
    ddq = [None] * n
    a0 = _ground_accel(robot)
    for k in tree.order:
        p = tree.parent[k]
        ap = a0 if p < 0 else a[p]
        a[k] = X[k] @ ap + c[k]
        i = tree.dof[k]
        if i >= 0:
            ddq[i] = (uu[k] - U[k].T @ a[k]) / D[k]
            a[k] = a[k] + _S * ddq[i]
    return ca.vertcat(*ddq)


def _wrench_on_platform(f_root):
    """(F, M) on the platform from the spatial force ``[n; f]`` the ground gives the robot."""
    return ca.vertcat(-f_root[3:6], -f_root[0:3])
