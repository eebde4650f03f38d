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

from flexitraj.description.types import Foot, Robot, rz4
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
        T = T @ np.asarray(j.origin, float) @ rz4(ang + j.dh.theta0) @ j.link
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


__all__ = ["reroot", "carrier", "sole_joints", "SOLE_LINK", "FRAME_POINT"]
