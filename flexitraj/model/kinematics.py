"""Tree kinematics: DH + origin transforms, frames, points, Jacobians (symbolic, CasADi SX).

Convention (DESIGN §1, seed eq. 5)::

    T_i = T_parent · T_origin_i · Rz(q_i + theta0_i) · Tz(d_i) · Tx(l_i) · Rx(alpha_i)

Joint ``i`` rotates about the z axis of ``T_parent · T_origin_i``; a prismatic joint
(:attr:`~flexitraj.description.types.Joint.prismatic`) slides along it instead, its body
frame ``T_parent · T_origin_i · Rz(theta0_i) · Tz(q_i)`` and its motion subspace
``[0, 0, 0, 0, 0, 1]``. For the
dynamics every joint gets a *body frame* ``B_i = T_parent · T_origin_i · Rz(q_i + theta0_i)``,
in which the joint's motion subspace is the constant ``[0, 0, 1, 0, 0, 0]``;
the link frame ``T_i`` (where the inertial data are given) is ``B_i · L_i`` with
the constant ``L_i = Joint.link``: ``Tz(d_i) · Tx(l_i) · Rx(alpha_i)`` for a DH joint.

The same form holds any joint given as frame + axis (a URDF joint, see
:mod:`flexitraj.description.urdf_robot`): its axis is folded into ``T_origin_i`` (which takes z onto
the axis) and ``L_i`` (which takes the body frame to the child link's frame), with
``theta0_i = 0``; the DH tables are one input form of this tree.

LR joints are frozen at ``q_locked``: their angle is a constant in every expression.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from flexitraj.description.types import Robot


def rot_z(c, s):
    """Rotation about z by the angle whose cosine/sine are ``c``/``s`` (SX or float)."""
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def clean_constant(a, tol: float = 1e-14) -> np.ndarray:
    """``a`` (any shape) with entries within ``tol`` of 0 or ±1 set to exactly 0 or ±1:
    the round-off of ``cos(pi/2)`` and the like, which would otherwise turn every product
    with a structural zero of a constant transform into an SX instruction."""
    a = np.array(a, dtype=float)
    a[np.abs(a) < tol] = 0.0
    for one in (1.0, -1.0):
        a[np.abs(a - one) < tol] = one
    return a


@dataclass(frozen=True)
class Tree:
    """Topology of a robot tree, in an order where parents precede children.

    Attributes
    ----------
    order : tuple of int
        Indices into ``robot.joints`` (file order), topologically sorted
        (stable: file order wherever the file already lists parents first).
    parent : tuple of int
        ``parent[i]`` is the file index of joint ``i``'s parent, ``-1`` for ground.
    dof : tuple of int
        ``dof[i]`` is the position of joint ``i`` in ``q`` or ``-1`` for LR joints.
    """

    order: tuple[int, ...]
    parent: tuple[int, ...]
    dof: tuple[int, ...]

    @staticmethod
    def of(robot: Robot) -> "Tree":
        index = {j.name: k for k, j in enumerate(robot.joints)}
        parent = tuple(-1 if j.parent == "ground" else index[j.parent] for j in robot.joints)
        order, placed = [], set()
        while len(order) < len(parent):
            for k, p in enumerate(parent):
                if k not in placed and (p == -1 or p in placed):
                    order.append(k)
                    placed.add(k)
        dof, n = [], 0
        for j in robot.joints:
            if j.type == "LR":
                dof.append(-1)
            else:
                dof.append(n)
                n += 1
        return Tree(order=tuple(order), parent=parent, dof=tuple(dof))

    def ancestors(self, k: int) -> list[int]:
        """File indices of ``k`` and its ancestors, from ``k`` up to the root."""
        out = []
        while k != -1:
            out.append(k)
            k = self.parent[k]
        return out


def joint_angles(robot: Robot, tree: Tree, q) -> list:
    """Per file-order joint: its angle ``q_i`` (symbol or LR constant)."""
    return [j.q_locked if tree.dof[k] < 0 else q[tree.dof[k]] for k, j in enumerate(robot.joints)]


def body_frames(robot: Robot, tree: Tree, q) -> tuple[list, list]:
    """World poses of the body frames ``B_i`` and link frames ``T_i``.

    Returns
    -------
    B, T : list of (R (3×3), p (3×1)) pairs, indexed in file order.
    """
    angles = joint_angles(robot, tree, q)
    B = [None] * len(robot.joints)
    T = [None] * len(robot.joints)
    for k in tree.order:
        j = robot.joints[k]
        th = j.dh.theta0 if j.prismatic else angles[k] + j.dh.theta0
        R_rot = rot_z(ca.cos(th), ca.sin(th))
        Ro, po = ca.DM(clean_constant(j.origin[:3, :3])), ca.DM(clean_constant(j.origin[:3, 3]))
        if tree.parent[k] < 0:
            Rp, pp = ca.DM.eye(3), ca.DM.zeros(3)
        else:
            Rp, pp = T[tree.parent[k]]
        Rb = Rp @ Ro @ R_rot
        pb = pp + Rp @ po
        if j.prismatic:                 # the slide along the joint frame's z axis
            pb = pb + (Rp @ Ro)[:, 2] * angles[k]
        L = clean_constant(j.link)
        B[k] = (Rb, pb)
        T[k] = (Rb @ ca.DM(L[:3, :3]), pb + Rb @ ca.DM(L[:3, 3]))
    return B, T


def point_jacobian(robot: Robot, tree: Tree, B: list, k: int, p, n: int):
    """Geometric Jacobian (6×n, rows ``[linear; angular]`` in the ground frame) of a
    point ``p`` (3×1, world coordinates) rigidly attached to joint ``k``'s link
    (``k = -1`` for the ground)."""
    J = ca.SX.zeros(6, n)
    if k < 0:
        return J
    for a in tree.ancestors(k):
        i = tree.dof[a]
        if i < 0:
            continue
        Rb, pb = B[a]
        z = Rb[:, 2]
        if robot.joints[a].prismatic:
            J[0:3, i] = z
        else:
            J[0:3, i] = ca.cross(z, p - pb)
            J[3:6, i] = z
    return J
