"""The robot standing on another sole: its description re-rooted at a named point.

A flexitraj robot is rooted at its stance sole (the ground frame). A walk changes the
stance foot, so it needs the same robot rooted at the other sole. :func:`reroot` builds it
for any robot, Denavit–Hartenberg or URDF: the robot's rigid tree is written as a URDF
(:func:`flexitraj.export.urdf.to_urdf`, whose joint angles are flexitraj's), a link is
added at the sole point, aligned with the ground at the standing pose ``q = 0``, and the
URDF is read back rooted at that link (:func:`flexitraj.description.urdf_robot.load_urdf`,
which keeps every joint angle's meaning, signs and zeros included). Each moving joint then
takes back its type, stiffness, damping, motor, rest or locked angle and limits from the
original, by name: the link coordinates, motor angles and springs of the two robots are
the same quantities, so a motion can pass from one to the other.

LR joints are fixed at their locked angles in the re-rooted tree: a joint between the
ground and the old root's sole (``humanoid25``'s sole joints) has to be LR, since it
models the contact of the foot that stands (:func:`reroot` refuses it otherwise).
"""
from __future__ import annotations

import os
import tempfile
from dataclasses import replace

import numpy as np

from flexitraj.description.types import Foot, Robot
from flexitraj.description.urdf_robot import load_urdf
from flexitraj.errors import ProblemError
from flexitraj.export.urdf import rpy_from_matrix, to_urdf

SOLE_LINK = "flexitraj_sole"
"""Name of the link added at the new root's sole."""

FRAME_POINT = "frame_of_"
"""Prefix of the points :func:`reroot` adds at the frames it keeps track of."""


def carrier(robot: Robot, frame: str) -> str:
    """The joint frame of ``robot`` that carries ``frame``: itself, or the one of the point
    ``"frame_of_<frame>"`` of a re-rooted robot."""
    names = {j.name for j in robot.joints}
    pts = {p.name: p.joint for p in robot.points}
    if FRAME_POINT + frame in pts:
        return pts[FRAME_POINT + frame]
    if frame in names:
        return frame
    raise KeyError(frame)


def _frame0(robot: Robot, joint: str) -> np.ndarray:
    """World transform (4, 4) of ``joint``'s link frame at ``q = 0`` (locked joints at
    their angles)."""
    by = {j.name: j for j in robot.joints}
    chain = []
    name = joint
    while name != "ground":
        chain.append(by[name])
        name = by[name].parent
    T = np.eye(4)
    for j in reversed(chain):
        ang = j.q_locked if j.type == "LR" else 0.0
        T = T @ np.asarray(j.origin, float) @ j.motion(ang) @ j.link
    return T


def sole_joints(robot: Robot, root_sole: str) -> tuple[str, ...]:
    """The joints between the ground and the link of the point ``root_sole`` (the root's
    sole): they model the stance foot's contact (``humanoid25``'s sole z, x, y)."""
    by = {j.name: j for j in robot.joints}
    out = []
    name = robot.point(root_sole).joint
    while name != "ground":
        out.append(name)
        name = by[name].parent
    return tuple(reversed(out))


def reroot(robot: Robot, *, sole: str, root_sole: str | None = None,
           foot: Foot | None = None, name: str | None = None, frames: tuple = ()) -> Robot:
    """``robot`` rooted at its point ``sole`` (see the module docstring).

    Parameters
    ----------
    robot : Robot
    sole : str
        A point of ``robot`` (``[[robot.points]]``): the sole that becomes the ground frame,
        with the orientation the ground has at the standing pose ``q = 0``.
    root_sole : str, optional
        The point of the current root's sole: the joints between it and the ground must be
        LR (:func:`sole_joints`).
    foot : Foot, optional
        The support rectangle of that sole in its own frame (default: the robot's own foot,
        which fits a left-right symmetric robot).
    name : str, optional
        The new robot's name (default ``robot.name``).
    frames : tuple of str
        Joint frames of ``robot`` to keep track of: each gets a point ``"frame_of_NAME"`` at
        its origin, on the joint frame of the new robot that carries it (a locked joint's
        frame is merged into its moving neighbour's body).

    Returns
    -------
    Robot
        The same moving joints (names, order, types, springs, motors, limits), points and
        gravity; rooted at ``sole``.

    Raises
    ------
    ProblemError
        ``sole`` is not a point of the robot, or a non-LR joint sits between the ground
        and the old root's first massive link.
    """
    names = [p.name for p in robot.points]
    if sole not in names:
        raise ProblemError(f"unknown point {sole!r} (the robot has {names})", file=robot.file,
                           field="sole")
    contact = ([j for j in sole_joints(robot, root_sole) if robot.joint(j).type != "LR"]
               if root_sole is not None else [])
    if contact:
        raise ProblemError(f"the joints {contact} model the contact of the root's foot: "
                           "they must be LR for the robot to stand on another sole",
                           file=robot.file, table="joints", field=f"{contact[0]}.type")
    pt = robot.point(sole)
    if pt.joint == "ground":
        raise ProblemError(f"the point {sole!r} is on the ground, not on a foot", field="sole")
    T = _frame0(robot, pt.joint)
    # the sole link: at the point, aligned with the ground at q = 0
    M = np.eye(4)
    M[:3, :3] = T[:3, :3].T
    M[:3, 3] = np.asarray(pt.xyz, float)
    rpy = rpy_from_matrix(M[:3, :3])
    text = to_urdf(robot).replace("</robot>", "\n".join([
        f'  <link name="{SOLE_LINK}"/>',
        f'  <joint name="{SOLE_LINK}__joint" type="fixed">',
        f'    <origin xyz="{" ".join(repr(float(x)) for x in M[:3, 3])}" '
        f'rpy="{" ".join(repr(float(x)) for x in rpy)}"/>',
        f'    <parent link="{pt.joint}"/>',
        f'    <child link="{SOLE_LINK}"/>',
        "  </joint>", "</robot>"]))
    points = [{"name": p.name, "link": "ground" if p.joint == "ground" else p.joint,
               "xyz": [float(x) for x in p.xyz]} for p in robot.points]
    points += [{"name": FRAME_POINT + f, "link": f, "xyz": [0.0, 0.0, 0.0]} for f in frames]
    fd, path = tempfile.mkstemp(suffix=".urdf")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        new = load_urdf(path, root=SOLE_LINK, default_type="AR", points=points,
                        gravity=[float(g) for g in robot.gravity],
                        name=name or robot.name, description=robot.description,
                        foot={"center": [float(x) for x in (foot or robot.foot).center],
                              "size": [float(x) for x in (foot or robot.foot).size]})
    finally:
        os.unlink(path)
    orig = {j.name: j for j in robot.joints}
    joints = []
    for j in new.joints:
        o = orig.get(j.name)
        if o is not None and o.type != "LR":
            j = replace(j, type=o.type, stiffness=o.stiffness, damping=o.damping,
                        q_locked=o.q_locked, motor=o.motor, limits=o.limits)
        elif j.type != "LR":               # pragma: no cover - the export fixes LR joints
            raise ProblemError(f"re-rooting made {j.name!r} move", field="joints")
        joints.append(j)
    out = replace(new, joints=tuple(joints), file=robot.file)
    if out.joint_names != robot.joint_names:   # pragma: no cover - load_urdf keeps the order
        raise ProblemError("re-rooting changed the joints' order", field="joints")
    return out


def mirror_signs(model_a, model_b, *, sole_b: str, pairs, delta: float = 1.0e-3) -> dict:
    """The sign of each joint's angle under the left <-> right relabelling, from the
    robot's geometry.

    ``model_a`` is rooted at one sole, ``model_b`` (the same robot, :func:`reroot`) at the
    other, ``sole_b``; at ``q = 0`` the robot stands symmetric about the vertical plane
    midway between the soles. The relabelled posture ``q'`` (``q'_j = s_j q_i`` for each
    pair ``(i, j)``, a joint outside every pair its own partner) is the mirror image of
    ``q`` when, in ``model_b``, every named point and the centre of mass sit where their
    mirror images sit in ``model_a``. Each joint is moved alone by ``delta`` [rad] and
    both signs tried.

    Returns
    -------
    dict
        ``{joint: +1 | -1 | 0}``: 0 where neither sign moves the points as the mirror
        (a joint that moves no point, or pairs that are not mirror images).
    """
    n = model_a.n
    names = list(model_a.joint_names)
    if list(model_b.joint_names) != names:
        raise ValueError("the two models' joints differ")
    partner = {nm: nm for nm in names}
    for a, b in pairs:
        partner[a], partner[b] = b, a
    q0 = np.zeros(n)
    pb0 = np.asarray(model_a.point(q0, sole_b), float)
    nrm = np.array([pb0[0], pb0[1], 0.0])
    nrm = nrm / max(np.linalg.norm(nrm), 1e-12)
    mid = pb0 / 2.0

    def reflect(P):                       # (k, 3)
        return P - 2.0 * np.outer((P - mid) @ nrm, nrm)

    common = [p for p in model_a.point_names if p in model_b.point_names]

    def cloud(model, q, shift):
        P = np.asarray(model.points(q), float).reshape(3, -1).T
        P = P[[model.point_names.index(p) for p in common]]
        com = np.asarray(model.com(q), float).reshape(1, 3)
        return np.vstack([P, com]) + shift

    A0 = reflect(cloud(model_a, q0, 0.0))
    B0 = cloud(model_b, q0, pb0)
    # the mirror partner of each point at the symmetric standing pose, one to one (the
    # centre of mass is its own; Talos's is 1 mm off the mid-plane)
    k = len(common)
    d = np.linalg.norm(A0[:k, None, :] - B0[None, :k, :], axis=2)
    order = np.argmin(d, axis=1)
    if len(set(order.tolist())) != k or (k and np.max(d[np.arange(k), order]) > 1e-6):
        raise ValueError("the robot's named points are not mirror images of each other at "
                         "its standing pose (or two share a place): no left <-> right pairing")
    order = np.append(order, k)
    out = {}
    for i, nm in enumerate(names):
        k = names.index(partner[nm])
        qa = np.zeros(n)
        qa[i] = delta
        # displacements from the standing pose (a robot whose masses are not exactly
        # symmetric, Talos's centre of mass 1 mm off the mid-plane, stays comparable)
        target = reflect(cloud(model_a, qa, 0.0)) - A0
        res = {}
        for sgn in (1.0, -1.0):
            qb = np.zeros(n)
            qb[k] = sgn * delta
            res[sgn] = float(np.max(np.abs((cloud(model_b, qb, pb0) - B0)[order] - target)))
        moved = float(np.max(np.abs(target)))
        best = min(res, key=res.get)
        # (5 %: the centre of mass of a robot whose masses are not quite symmetric)
        ok = moved > 1e-3 * delta and res[best] < 0.05 * moved and res[-best] > 0.5 * moved
        out[nm] = int(best) if ok else 0
    return out


__all__ = ["reroot", "carrier", "mirror_signs", "sole_joints", "SOLE_LINK", "FRAME_POINT"]
