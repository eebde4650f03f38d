"""Export a robot description as a URDF of its rigid-body tree.

The URDF reproduces DESIGN §1's kinematics exactly::

    T_i = T_parent · T_origin_i · Rz(q_i + theta0_i) · Tz(d_i) · Tx(l_i) · Rx(alpha_i)

Each flexitraj joint ``NAME`` becomes two URDF joints and two links:

``joint NAME``
    ``revolute`` about ``z`` (the axis of ``T_parent · T_origin_i``), from the parent's
    link (``ground`` or the parent joint's link ``PARENT``) to the link ``NAME__rz``,
    with origin ``T_origin_i · Rz(theta0_i)``; so the frame of ``NAME__rz`` is
    ``T_parent · T_origin_i · Rz(q_i + theta0_i)`` and the URDF joint angle is ``q_i``.
    An LR joint is a ``fixed`` joint of origin ``T_origin_i · Rz(q_locked_i + theta0_i)``.
``joint NAME__dh``
    ``fixed``, from ``NAME__rz`` to the link ``NAME`` with the constant
    ``Tz(d_i) · Tx(l_i) · Rx(alpha_i)``: the frame of link ``NAME`` is ``T_i``
    (``ElasticModel.frame(q, NAME)``), and it carries the link's inertial data
    (mass, CoM, inertia about the CoM, axes of ``T_i``).

The root link is ``ground``, the immobile platform. Massless links get no
``<inertial>`` element: exact zero mass, which Pinocchio accepts. MuJoCo does not
("mass and inertia of moving bodies must be larger than mjMINVAL", even when the
body's subtree has mass): with ``mujoco=True`` the massless link of every non-LR joint
gets ``MUJOCO_MIN_MASS`` (1e-10 kg) and ``MUJOCO_MIN_INERTIA`` (1e-12 kg m^2,
isotropic) at its origin, which changes ``H`` by about ``1e-10 kg × (lever arm)^2``
per such link (:func:`mujoco_robot` is the robot that URDF describes exactly).

Joint elasticity, motors and joint types other than LR are not representable in URDF
and are not exported: the URDF is the link-side rigid tree with every non-LR joint free (``H``, ``h`` and the RNEA of
flexitraj are those of this tree). Gravity is not part of URDF either.

Revolute joints get ``limits.q`` when the description has them, else ``±1e4`` rad
(URDF's ``continuous`` type would make Pinocchio use a 2-coordinate unbounded joint);
``velocity`` is ``limits.dq`` (else 1e6 rad/s); ``effort`` is the torque of the voltage
bound at stall, ``max|limits.u| / S`` (else 1e6 N m).
"""
from __future__ import annotations

import math
from dataclasses import replace
from xml.sax.saxutils import escape, quoteattr

import numpy as np

from flexitraj.description.fields import rot_rpy
from flexitraj.description.types import Robot

BODY_SUFFIX = "__rz"
DH_SUFFIX = "__dh"
WIDE_LIMIT = 1.0e4
WIDE_RATE = 1.0e6
MUJOCO_MIN_MASS = 1.0e-10
"""kg: with ``mujoco=True``, the mass given to massless moving links (MuJoCo rejects a
moving body whose mass or inertia is below ``mjMINVAL``)."""
MUJOCO_MIN_INERTIA = 1.0e-12
"""kg m^2: with ``mujoco=True``, the (isotropic, about the link origin) inertia given to
massless moving links."""


def xml_number(x: float) -> str:
    """A number as URDF and MJCF attributes write it: exact (``repr``), ``0`` for zero."""
    x = float(x)
    return "0" if x == 0.0 else repr(x)


def _vec(v) -> str:
    return " ".join(xml_number(x) for x in v)


def rpy_from_matrix(R: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw (fixed axes X, Y, Z) with ``R = Rz(y) Ry(p) Rx(r)``.

    Robust at gimbal lock (pitch ±pi/2): the candidate that reproduces ``R`` best is
    returned.
    """
    R = np.asarray(R, dtype=float)
    p = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    candidates = [
        (math.atan2(R[2, 1], R[2, 2]), p, math.atan2(R[1, 0], R[0, 0])),
        # gimbal lock, yaw folded into roll: R row 1 = [0, cos r, -sin r] for p = ±pi/2
        (math.atan2(-R[1, 2], R[1, 1]), p, 0.0),
    ]
    errs = [np.abs(rot_rpy(*c) - R).max() for c in candidates]
    return candidates[int(np.argmin(errs))]


def _origin(M: np.ndarray) -> str:
    r, p, y = rpy_from_matrix(M[:3, :3])
    return f'<origin xyz="{_vec(M[:3, 3])}" rpy="{_vec((r, p, y))}"/>'


def mujoco_robot(robot: Robot) -> Robot:
    """The robot that ``to_urdf(robot, mujoco=True)`` describes exactly: ``robot`` with
    the tiny inertial of MuJoCo's massless moving links (see the module docstring)."""
    out = []
    for j in robot.joints:
        if j.type != "LR" and j.mass == 0.0:
            com = np.zeros(3)
            inertia = MUJOCO_MIN_INERTIA * np.eye(3)
            com.setflags(write=False)
            inertia.setflags(write=False)
            j = replace(j, mass=MUJOCO_MIN_MASS, com=com, inertia=inertia)
        out.append(j)
    return robot.with_joints(out)


def to_urdf(robot: Robot, *, mujoco: bool = False, name: str | None = None) -> str:
    """The URDF (XML text) of ``robot``'s rigid-body tree.

    Parameters
    ----------
    robot : Robot
    mujoco : bool, optional
        For MuJoCo: give massless moving links a tiny inertial (see the module
        docstring and :func:`mujoco_robot`) and add a ``<mujoco><compiler .../></mujoco>``
        extension element (ignored by other URDF readers) that keeps every link as its
        own body (``fusestatic="false"``: the links welded to the ground keep their
        mass, and every flexitraj frame is a MuJoCo body of the same name) and the
        inertias as given (no rebalancing, none derived from geometry; radians).
    name : str, optional
        The ``<robot name>``; default ``robot.name``.

    Returns
    -------
    str
        See the module docstring for the link and joint layout. An elastic platform's
        deck (:attr:`~flexitraj.description.types.Joint.support`) is not part of the
        robot's tree: the URDF is the robot's, on its ground frame (the MJCF has the
        deck, :mod:`flexitraj.export.mjcf`).
    """
    robot = robot.without_support()
    if mujoco:
        robot = mujoco_robot(robot)
    out = ['<?xml version="1.0"?>',
           f"<robot name={quoteattr(name or robot.name)}>"]
    out.append(f"  <!-- generated by flexitraj.export.urdf from {escape(robot.file or robot.name)}: "
               "rigid-body tree only (no elasticity, motors or gravity); "
               "LR joints fixed at q_locked -->")
    if mujoco:
        out.append('  <mujoco><compiler fusestatic="false" balanceinertia="false" '
                   'inertiafromgeom="false" angle="radian"/></mujoco>')
    out.append('  <link name="ground"/>')
    for j in robot.joints:
        parent_link = "ground" if j.parent == "ground" else j.parent
        body = j.name + BODY_SUFFIX
        origin = np.asarray(j.origin, float)
        jn = quoteattr(j.name)
        if j.type == "LR":
            M = origin @ j.motion(j.q_locked)
            out.append(f'  <joint name={jn} type="fixed">')
            out.append(f"    {_origin(M)}")
        else:
            M = origin @ j.motion(0.0)
            out.append(f'  <joint name={jn} type="{"prismatic" if j.prismatic else "revolute"}">')
            out.append(f"    {_origin(M)}")
            out.append('    <axis xyz="0 0 1"/>')
            lo, hi = j.limits.q if j.limits.q is not None else (-WIDE_LIMIT, WIDE_LIMIT)
            vel = max(abs(v) for v in j.limits.dq) if j.limits.dq is not None else WIDE_RATE
            eff = (max(abs(v) for v in j.limits.u) / j.motor.S if j.limits.u is not None
                   else WIDE_RATE)
            out.append(f'    <limit lower="{xml_number(lo)}" upper="{xml_number(hi)}" '
                       f'effort="{xml_number(eff)}" velocity="{xml_number(vel)}"/>')
        out.append(f"    <parent link={quoteattr(parent_link)}/>")
        out.append(f"    <child link={quoteattr(body)}/>")
        out.append("  </joint>")
        out.append(f"  <link name={quoteattr(body)}/>")
        L = j.link
        out.append(f'  <joint name={quoteattr(j.name + DH_SUFFIX)} type="fixed">')
        out.append(f"    {_origin(L)}")
        out.append(f"    <parent link={quoteattr(body)}/>")
        out.append(f"    <child link={jn}/>")
        out.append("  </joint>")
        if j.mass > 0.0:
            I = np.asarray(j.inertia, float)
            out.append(f"  <link name={jn}>")
            out.append("    <inertial>")
            out.append(f'      <origin xyz="{_vec(j.com)}" rpy="0 0 0"/>')
            out.append(f'      <mass value="{xml_number(j.mass)}"/>')
            out.append(f'      <inertia ixx="{xml_number(I[0, 0])}" ixy="{xml_number(I[0, 1])}" '
                       f'ixz="{xml_number(I[0, 2])}" iyy="{xml_number(I[1, 1])}" iyz="{xml_number(I[1, 2])}" '
                       f'izz="{xml_number(I[2, 2])}"/>')
            out.append("    </inertial>")
            out.append("  </link>")
        else:
            out.append(f"  <link name={jn}/>")
    out.append("</robot>")
    return "\n".join(out) + "\n"
