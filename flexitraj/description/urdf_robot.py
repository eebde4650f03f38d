"""The flexitraj robot of a parsed URDF, re-rooted at a link (the stance sole).

A URDF describes a tree of links joined by joints, rooted at one link (usually the
pelvis). flexitraj's robots are rooted at the immobile ground, which is the frame of the
stance sole. :func:`load_urdf` reads the URDF and re-roots its tree at the link ``root``:

* The **internal joint** is frame + axis: it rotates about the z axis of its body frame
  ``B = T_parent · origin · Rz(q)`` (``theta0 = 0``), and its link frame is ``B · link``
  (:attr:`flexitraj.Joint.link`, stored in ``Joint.body_to_link``). A URDF joint with
  origin ``O`` (parent link -> joint frame) and unit axis ``a`` moves its child link to
  ``T_child = T_parent · O · Rot(a, q)``. With ``R_a`` a rotation taking z onto ``a``,
  ``Rot(a, q) = R_a Rz(q) R_a^T``, so the internal joint has ``origin = O · R_a`` and
  ``link = R_a^T``: its link frame is exactly the URDF child link's frame.
* **Re-rooting.** The joints on the path from ``root`` to the URDF's root link are
  traversed backwards: the new parent is the URDF child ``c``, the new child the URDF
  parent ``p``, and ``T_p = T_c · (O · Rot(a, q))^-1 = T_c · Rot(-a, q) · O^-1``: the
  internal joint has ``origin = R_-a`` and ``link = R_-a^T · O^-1``. The angle is the
  URDF's own, ``q_flexitraj = q_urdf`` (signs and zeros included) whatever the root; its
  limits stay those of the URDF.
* **Fixed joints** weld links into rigid bodies (in either direction). A rigid body's
  frame is the frame of the link its moving joint moves; the masses, centres of mass and
  inertias of the welded links are combined there (parallel-axis theorem). The rigid body
  that holds ``root`` is the ground: when it has mass, it becomes an LR joint named after
  the root link, fixed to the ground at the identity (its weight acts on the sole, so it
  enters the ground wrench, the total mass and the CoM, never ``H`` or ``h``).
* **Link frames**: the flexitraj frame of joint ``J`` (``ElasticModel.frame(q, J)``) is
  the frame of the URDF link that ``J`` moves in the re-rooted tree (``Joint.urdf_link``):
  the URDF child for a forward joint, the URDF parent for a reversed one.
* Inertials: ``<inertial><origin xyz rpy>`` gives the CoM and the axes of the inertia
  tensor in the link frame; the tensor is rotated into the link frame (``R I R^T``).

Supported joint types: ``revolute`` and ``continuous`` (one angle), ``prismatic`` (one
distance along the axis, :attr:`~flexitraj.description.types.Joint.prismatic`) and
``fixed``. ``floating`` and ``planar`` joints are refused with a message naming the
joint. A ``<mimic>`` joint must be LR, as must the joint it mimics: its locked angle is
then ``multiplier * q_locked(master) + offset`` (a gripper's fingers); a moving mimic
joint is refused. ``<mimic>`` on a fixed joint is ignored (the
joint does not move).

**Locked angles.** An LR joint is locked at its ``[joints.NAME] q_locked``, else at the
angle of the ``[robot] posture`` (a table ``{joint = angle}``, or the name of a
``<group_state>`` of the SRDF ``[robot] srdf``, e.g. example-robot-data's
``half_sitting``; LE joints take their rest angle from it too), else at 0. An angle that
did not come from the user (0, an SRDF's) outside the joint's limits is moved to the
nearest limit, with a warning; ``[robot] balance_inertia = true`` repairs non-physical
URDF inertias, also with a warning (:mod:`flexitraj.description.urdf_parse`).

Owns the joint types flexitraj accepts, the tree and its traversal from the root, the
rigid bodies of fixed joints and their inertials, the ``[joints.NAME]`` fields of a URDF
joint (:data:`JOINT_FIELDS`), the named points, :func:`load_urdf` and the problem file's
``[robot] urdf = ...`` table (:func:`robot_from_table`).

Every error is a :class:`flexitraj.ProblemError` naming the URDF file and the element,
or the problem file and field.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from flexitraj.description.types import (DEFAULT_GRAVITY, DEFAULT_MOTOR, DH, JOINT_TYPES,
    Joint, Limits, Motor, Point, Robot)
from flexitraj.description.tables import _frozen_array
from flexitraj.errors import ProblemError, ProblemWarning
from flexitraj.description.tables import _IDENTIFIER, _Table, _hint, _read_text, _show
from flexitraj.description.fields import _foot, _joint, _motor, read_points
from flexitraj.description.urdf_parse import (MOVING_TYPES, Urdf, UrdfJoint, parse_urdf,
    resolve_uri, srdf_group_state)

REFUSED_TYPES = {
    "floating": "floating joints are not supported (the robot is rooted at its stance "
                "sole, see [robot] root; remove the floating base joint)",
    "planar": "planar joints are not supported",
}
JOINT_FIELDS = ("type", "stiffness", "damping", "motor", "q_locked", "limits")
"""Fields of a problem file's ``[joints.NAME]`` table for a URDF robot."""
ROBOT_FIELDS = ("urdf", "root", "name", "description", "default_type", "gravity", "foot",
                "motor", "points", "balance_inertia", "posture", "srdf")
"""Fields of a problem file's ``[robot]`` table that names a URDF."""


# --------------------------------------------------------------------------- geometry
def _inv(M: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = M[:3, :3].T
    out[:3, 3] = -M[:3, :3].T @ M[:3, 3]
    return out


def z_to(axis: np.ndarray) -> np.ndarray:
    """A rotation (4, 4 homogeneous) taking z onto the unit vector ``axis``.

    Exact (entries 0 and ±1) for the six coordinate axes: ``+z`` -> identity, ``-z`` ->
    a half turn about x.
    """
    a = np.asarray(axis, dtype=float)
    z = np.array([0.0, 0.0, 1.0])
    M = np.eye(4)
    c = float(a @ z)
    if c > 1.0 - 1e-15:
        return M
    if c < -1.0 + 1e-15:
        M[:3, :3] = np.diag([1.0, -1.0, -1.0])
        return M
    # the columns: x' ⟂ a, y' = a × x', z' = a (an orthonormal, right-handed frame)
    x = np.cross(np.array([0.0, 1.0, 0.0]) if abs(a[1]) < 0.9 else np.array([1.0, 0.0, 0.0]),
                 a)
    x /= np.linalg.norm(x)
    y = np.cross(a, x)
    M[:3, :3] = np.column_stack([x, y, a])
    return M


def _combine(parts: list[tuple[float, np.ndarray, np.ndarray]]):
    """Mass, CoM (3,) and inertia about the CoM (3, 3) of rigidly joined parts, each
    ``(mass, com, inertia about its com)`` in one frame."""
    m = sum(p[0] for p in parts)
    if m <= 0.0:
        return 0.0, np.zeros(3), sum((p[2] for p in parts), np.zeros((3, 3)))
    c = sum(p[0] * p[1] for p in parts) / m
    I = np.zeros((3, 3))
    for mi, ci, Ii in parts:
        d = ci - c
        I += Ii + mi * (float(d @ d) * np.eye(3) - np.outer(d, d))
    return m, c, 0.5 * (I + I.T)


# --------------------------------------------------------------------------- building
@dataclass(frozen=True)
class _Edge:
    joint: UrdfJoint
    other: str
    forward: bool           # True: traversed parent -> child as in the URDF


def _identifier_or_fail(name: str, file: str, table: str) -> None:
    if not _IDENTIFIER.fullmatch(name):
        raise ProblemError(f"flexitraj needs names of letters, digits and '_' (not starting "
                           f"with a digit), got {name!r}", file=file, table=table,
                           field="name")


def load_urdf(path: str | Path, *, root: str, default_type: str = "LR",
              joints: Mapping[str, Mapping[str, Any]] | None = None,
              foot: Mapping[str, Any] | None = None,
              motor: Mapping[str, float] | None = None,
              gravity: Sequence[float] = DEFAULT_GRAVITY,
              points: Sequence[Mapping[str, Any]] = (),
              name: str | None = None, description: str = "",
              balance_inertia: bool = False,
              posture: Mapping[str, float] | str | None = None,
              srdf: str | Path | None = None) -> Robot:
    """A :class:`flexitraj.Robot` from a URDF file, re-rooted at the link ``root``.

    Parameters
    ----------
    path : str or Path
        The URDF file, or a ``package://`` or ``file://`` URI (:func:`resolve_uri`).
    root : str
        The link whose frame becomes the ground frame (the stance sole).
    default_type : {"LR", "AR", "AE", "LE"}
        Type of the moving URDF joints not named in ``joints``.
    joints : mapping, optional
        ``{URDF joint name: {type, stiffness, damping, motor, q_locked, limits}}``
        (the fields of ``[[robot.joints]]``, DESIGN §2). ``limits.q`` defaults to the
        URDF's ``<limit lower upper>`` of a revolute joint, ``limits.dq`` to
        ``±velocity``.
    foot : mapping, optional
        ``{center: [x, y], size: [lx, ly]}`` [m], the sole box in the root frame
        (default 0.30 × 0.15 m centred).
    motor : mapping, optional
        ``{I, B, S}``: the default motor of the actuated joints (DESIGN §1).
    gravity : sequence of 3 floats
        [m/s^2] in the root (ground) frame.
    points : sequence of mappings
        ``{name, link, xyz}``: named points fixed to URDF links (``xyz`` [m] in the
        link's frame), e.g. the swing sole for ``[task] swing_point``.
    name : str, optional
        The robot's name (default: the URDF's ``<robot name>``).
    description : str
    balance_inertia : bool
        Repair the non-physical inertias of the URDF (principal moments breaking the
        triangle inequality: replaced by their mean, MuJoCo's ``balanceinertia``; a
        massless link's inertia: dropped) instead of refusing them; each repair is a
        warning (:class:`~flexitraj.ProblemWarning`) naming the link, before -> after.
    posture : mapping or str, optional
        The default angles [rad] of the LR joints (locked angle) and LE joints (rest
        angle) that ``joints`` gives no ``q_locked``: ``{URDF joint name: angle}``, or the
        name of a ``<group_state>`` of ``srdf`` (e.g. ``"half_sitting"``). A joint it
        leaves out is locked at 0, or at the nearest limit when 0 is outside its limits
        (a warning says so); so is an SRDF angle outside the URDF's limits.
    srdf : str or Path, optional
        An SRDF file (or ``package://`` URI) whose group state ``posture`` names.

    Returns
    -------
    Robot
        ``joint_names`` are the URDF names of the moving (non-LR) joints, in URDF order.

    Raises
    ------
    ProblemError
        Naming the URDF file and element, or the field of the arguments.
    """
    t = _Table({"urdf": str(path), "root": root, "default_type": default_type,
                "gravity": list(gravity), "points": [dict(p) for p in points],
                "description": description, "balance_inertia": balance_inertia,
                **({"foot": dict(foot)} if foot is not None else {}),
                **({"motor": dict(motor)} if motor is not None else {}),
                **({"name": name} if name is not None else {}),
                **({"posture": posture if isinstance(posture, str) else dict(posture)}
                   if posture is not None else {}),
                **({"srdf": str(srdf)} if srdf is not None else {})}, "", "robot")
    jt = _Table({k: dict(v) for k, v in (joints or {}).items()}, "", "joints")
    if isinstance(path, str) and path.startswith(("package://", "file://")):
        try:
            path = resolve_uri(path, base=Path.cwd())
        except ProblemError as exc:
            raise ProblemError(exc.reason, table="urdf") from None
    balance = _flag(t, "balance_inertia")
    return _build(parse_urdf(path, balance_inertia=balance), t, jt, Path.cwd())[0]


def robot_from_table(data: Mapping[str, Any], file: str, *,
                     joints: _Table | None) -> tuple[Robot, str]:
    """The robot of a problem file's ``[robot]`` table that has ``urdf = ...``.

    Parameters
    ----------
    data : mapping
        The ``[robot]`` table (fields :data:`ROBOT_FIELDS`).
    file : str
        The problem file (relative URDF paths are relative to its folder).
    joints : _Table or None
        The problem's ``[joints]`` table: ``[joints.NAME]`` per URDF joint.

    Returns
    -------
    (Robot, str)
        The robot and the URDF's text, followed by the SRDF's if one is named (for the
        problem's hash).
    """
    t = _Table(dict(data), file, "robot")
    uri = t.str("urdf")
    try:
        upath = resolve_uri(uri, base=Path(file).parent)
    except ProblemError as exc:
        raise t.err("urdf", exc.reason) from None
    if not upath.is_file():
        raise t.err("urdf", f"URDF file not found: {str(upath)!r}")
    urdf = parse_urdf(upath, balance_inertia=_flag(t, "balance_inertia"))
    jt = joints if joints is not None else _Table({}, file, "joints")
    robot, srdf_text = _build(urdf, t, jt, Path(file).parent)
    return robot, urdf.text + srdf_text


def _flag(t: _Table, key: str) -> bool:
    """The boolean field ``key`` of ``t`` (default false)."""
    v = t.raw(key, False)
    if not isinstance(v, bool):
        raise t.err(key, f"expected true or false, got {_show(v)}")
    return v


def _posture(t: _Table, urdf: Urdf, base: Path) -> tuple[dict[str, float], str, str]:
    """The ``posture`` (and ``srdf``) fields: ``({joint: angle}, source, SRDF text)``;
    ``source`` is ``"table"``, the SRDF file or ``""`` (no posture)."""
    raw = t.raw("posture", None)
    srdf = t.str("srdf", None)
    moving = {j.name: j for j in urdf.joints if j.type in MOVING_TYPES}
    if raw is None:
        if srdf is not None:
            raise t.err("srdf", "an SRDF needs posture = \"NAME\", the name of one of its "
                                "group states (e.g. \"half_sitting\")")
        return {}, "", ""
    if isinstance(raw, dict):
        if srdf is not None:
            raise t.err("srdf", "posture is a table of angles: an SRDF is not read (give "
                                "posture = \"NAME\" of a group state, or no srdf)")
        pt = _Table(raw, t.file, f"{t.name}.posture")
        out = {}
        for nm in raw:
            if nm not in moving:
                kind = next((j.type for j in urdf.joints if j.name == nm), None)
                why = (f"{nm!r} is a {kind} joint of {urdf.file}" if kind else
                       f"no moving joint of this name in {urdf.file}"
                       f"{_hint(nm, sorted(moving))}")
                raise pt.err(nm, why)
            if moving[nm].mimic is not None:
                raise pt.err(nm, f"the angle of a mimic joint follows {moving[nm].mimic[0]!r}: "
                                 "set it there")
            out[nm] = float(pt.num(nm))
        return out, "table", ""
    if not isinstance(raw, str):
        raise t.err("posture", "expected a table {joint = angle} or the name of an SRDF "
                               f"group state, got {_show(raw)}")
    if srdf is None:
        raise t.err("posture", f"posture = {raw!r} names a group state: give the SRDF "
                               "file in srdf = \"...\"")
    try:
        spath = resolve_uri(srdf, base=base)
    except ProblemError as exc:
        raise t.err("srdf", exc.reason) from None
    if not spath.is_file():
        raise t.err("srdf", f"SRDF file not found: {str(spath)!r}")
    text = _read_text(spath)
    angles = srdf_group_state(spath, raw)
    out = {nm: q for nm, q in angles.items() if nm in moving and moving[nm].mimic is None}
    if not out:
        raise t.err("posture", f"group state {raw!r} of {str(spath)} sets no moving joint "
                               f"of {urdf.file}")
    return out, str(spath), text


def _locked_angles(urdf: Urdf, t: _Table, jt: _Table, default_type: str,
                   posture: dict[str, float], source: str, notes: list[str]) -> dict:
    """The default ``q_locked`` of every moving URDF joint without a ``<mimic>``: its
    own ``[joints.NAME] q_locked``, else (LR and LE joints) the posture's angle, else 0;
    an LR joint's default outside its limits is moved to the nearest limit (noted), or
    refused when the posture table gave it."""
    out: dict[str, float] = {}
    for uj in urdf.joints:
        if uj.type not in MOVING_TYPES or uj.mimic is not None:
            continue
        user = jt.data.get(uj.name)
        user = user if isinstance(user, dict) else {}
        q = user.get("q_locked")
        if q is not None:
            ok = isinstance(q, (int, float)) and not isinstance(q, bool) and math.isfinite(q)
            out[uj.name] = float(q) if ok else 0.0    # (_joint reports a bad value)
            continue
        jtype = user.get("type", default_type)
        q = posture.get(uj.name, 0.0) if jtype in ("LR", "LE") else 0.0
        lims = uj.limits
        ulim = user.get("limits")
        if isinstance(ulim, dict) and isinstance(ulim.get("q"), list) and len(ulim["q"]) == 2 \
                and all(isinstance(x, (int, float)) for x in ulim["q"]):
            lims = (float(ulim["q"][0]), float(ulim["q"][1]))
        if jtype == "LR" and lims is not None and not lims[0] <= q <= lims[1]:
            if uj.name in posture and source == "table":
                raise ProblemError(f"posture angle {q} outside the limits "
                                   f"[{lims[0]:.6g}, {lims[1]:.6g}] of joint {uj.name!r}",
                                   file=t.file, table=f"{t.name}.posture", field=uj.name)
            clipped = min(max(q, lims[0]), lims[1])
            if uj.name in posture:
                where = f"{source}: posture {t.raw('posture')!r}, joint {uj.name}"
            else:
                where = f"{urdf.file}: joint[{uj.name}]"
            notes.append(f"{where}: locked at {clipped:.6g} rad, its nearest limit "
                         f"({q:.6g} rad is outside its limits [{lims[0]:.6g}, {lims[1]:.6g}]; "
                         f"set q_locked in [joints.{uj.name}] or an angle in [robot] posture)")
            q = clipped
        out[uj.name] = float(q)
    return out


def _build(urdf: Urdf, t: _Table, jt: _Table, base: Path) -> tuple[Robot, str]:
    """The robot of the parsed ``urdf`` and the fields of ``t`` (``[robot]``) and ``jt``
    (``[joints]``); relative SRDF paths are relative to ``base``. Returns the robot and
    the SRDF's text ("" without one). Emits a warning per repair (inertias balanced,
    locked angles moved into their limits)."""
    file = urdf.file
    root = t.str("root")
    default_type = t.str("default_type", "LR", choices=JOINT_TYPES)
    gravity = t.vec("gravity", 3, default=DEFAULT_GRAVITY)
    description = t.str("description", "")
    rname = t.str("name", None)
    default_motor = _motor(t.sub("motor"), Motor(**DEFAULT_MOTOR))
    foot = _foot(t.sub("foot"))
    pts_raw = t.raw("points", [])
    t.raw("urdf")
    _flag(t, "balance_inertia")
    posture, source, srdf_text = _posture(t, urdf, base)
    t.finish()
    if rname is None:
        rname = urdf.name if _IDENTIFIER.fullmatch(urdf.name or "") else "robot"
    elif not _IDENTIFIER.fullmatch(rname):
        raise t.err("name", f"expected a name of letters, digits and '_', got {rname!r}")

    _check_types(urdf)
    jnames = {j.name for j in urdf.joints}
    if root not in urdf.links:
        if root in jnames:
            raise t.err("root", f"{root!r} is a joint of {file}, not a link: the root must be "
                                "a link (the stance sole)")
        raise t.err("root", f"unknown link {root!r} in {file}{_hint(root, urdf.links)}")

    adj = _tree(urdf)
    _check_joint_table(jt, urdf)
    notes = list(urdf.notes)
    locked = _locked_angles(urdf, t, jt, default_type, posture, source, notes)
    body_of, X, made = _traverse(urdf, root, adj)
    inertials = _inertials(urdf, body_of, X)
    out = _joints(urdf, t, jt, root, made, inertials, default_type, default_motor, locked)
    _check_masses(out, file)
    points = _points(pts_raw, t, urdf, body_of, X, made)
    for note in notes:
        warnings.warn(note, ProblemWarning, stacklevel=3)
    return Robot(name=rname, gravity=gravity, joints=tuple(out), points=tuple(points),
                 foot=foot, description=description, file=file), srdf_text


def _check_types(urdf: Urdf) -> None:
    """Refuse joint types flexitraj has not, and mimic joints of no moving master."""
    file = urdf.file
    for j in urdf.joints:
        if j.type in REFUSED_TYPES:
            raise ProblemError(REFUSED_TYPES[j.type], file=file, table=f"joint[{j.name}]",
                               field="type")
        if j.type not in MOVING_TYPES + ("fixed",):
            raise ProblemError(f"unknown joint type {j.type!r} (expected revolute, "
                               "continuous, prismatic or fixed)", file=file,
                               table=f"joint[{j.name}]",
                               field="type")
    by_name = {j.name: j for j in urdf.joints}
    for j in urdf.joints:
        if j.mimic is not None and j.type != "fixed":
            master = by_name.get(j.mimic[0])
            if master is None or master.type not in MOVING_TYPES or master.mimic is not None:
                raise ProblemError(f"mimic of {j.mimic[0]!r}, which is not a moving joint "
                                   "without <mimic>", file=file, table=f"joint[{j.name}]",
                                   field="mimic")


def _tree(urdf: Urdf) -> dict[str, list[_Edge]]:
    """The undirected tree: the edges at every link; refuses loops."""
    file = urdf.file
    child_of: dict[str, str] = {}
    adj: dict[str, list[_Edge]] = {n: [] for n in urdf.links}
    for j in urdf.joints:
        if j.child in child_of:
            raise ProblemError(f"link {j.child!r} is the child of joints {child_of[j.child]!r} "
                               f"and {j.name!r}: a kinematic loop (URDF describes trees only)",
                               file=file, table=f"joint[{j.name}]", field="child")
        if j.child == j.parent:
            raise ProblemError(f"joint joins link {j.child!r} to itself (a loop)",
                               file=file, table=f"joint[{j.name}]", field="child")
        child_of[j.child] = j.name
        adj[j.parent].append(_Edge(j, j.child, True))
        adj[j.child].append(_Edge(j, j.parent, False))
    return adj


def _check_joint_table(jt: _Table, urdf: Urdf) -> None:
    """Every ``[joints.NAME]`` names a moving URDF joint and sets only JOINT_FIELDS."""
    file = urdf.file
    jnames = {j.name for j in urdf.joints}
    for nm in list(jt.data):
        jt.used.add(nm)
        if nm not in jnames:
            raise jt.err(nm, f"no joint of this name in {file}{_hint(nm, sorted(jnames))}")
        uj = next(j for j in urdf.joints if j.name == nm)
        if uj.type not in MOVING_TYPES:
            raise jt.err(nm, f"{nm!r} is a {uj.type} joint of {file}: only moving "
                             "(revolute, continuous, prismatic) joints take a type")
        sub = jt.sub(nm)
        for key in sub.data:
            if key in ("name", "parent", "dh", "origin", "mass", "com", "inertia"):
                raise sub.err(key, f"cannot set this field for a URDF joint (the URDF gives "
                                   f"it); allowed: {', '.join(JOINT_FIELDS)}")
            if key not in JOINT_FIELDS:     # a typo: said as for a file's unknown key
                raise sub.err(key, f"unknown key{_hint(key, JOINT_FIELDS)}; allowed: "
                                   f"{', '.join(JOINT_FIELDS)}")


def _traverse(urdf: Urdf, root: str, adj: dict[str, list[_Edge]]):
    """From ``root``, breadth first: ``body_of`` (link -> index of its internal joint in
    ``made``, -1 for the ground), ``X`` (link -> its frame in its rigid body's frame,
    (4, 4)) and ``made`` (the internal joints, in traversal order: ``urdf`` joint,
    ``parent`` index, ``origin``, ``link`` (4, 4) and ``child_link``)."""
    file = urdf.file
    body_of: dict[str, int] = {root: -1}           # link -> internal joint index (-1 ground)
    X: dict[str, np.ndarray] = {root: np.eye(4)}   # body frame -> link frame
    made: list[dict] = []                          # internal joints (in traversal order)
    reached_by: dict[str, str] = {}                # link -> the joint it was reached by
    stack = [root]
    while stack:
        a = stack.pop(0)
        for e in adj[a]:
            b = e.other
            if b in body_of:
                if reached_by.get(a) == e.joint.name:      # the edge a was reached by
                    continue
                raise ProblemError(f"joint closes a kinematic loop (link {b!r} is reached "
                                   "twice; URDF describes trees only)", file=file,
                                   table=f"joint[{e.joint.name}]")
            j = e.joint
            if j.type == "fixed":
                T = j.origin if e.forward else _inv(j.origin)
                body_of[b] = body_of[a]
                X[b] = X[a] @ T
            else:                                   # revolute, continuous
                if e.forward:
                    Ra = z_to(j.axis)
                    origin = X[a] @ j.origin @ Ra
                    link = Ra.T
                else:
                    Ra = z_to(-j.axis)
                    origin = X[a] @ Ra
                    link = Ra.T @ _inv(j.origin)
                made.append({"urdf": j, "parent": body_of[a], "origin": origin,
                             "link": link, "child_link": b})
                body_of[b] = len(made) - 1
                X[b] = np.eye(4)
            reached_by[b] = j.name
            stack.append(b)
    for ln in urdf.links:
        if ln not in body_of:
            raise ProblemError(f"link is not connected to the root link {root!r}", file=file,
                               table=f"link[{ln}]")
    return body_of, X, made


def _inertials(urdf: Urdf, body_of: dict, X: dict) -> dict:
    """Mass, CoM and inertia of every rigid body (index of ``made``; -1: the ground)."""
    parts: dict[int, list] = {}
    for ln, L in urdf.links.items():
        if L.mass == 0.0 and not np.any(L.inertia):
            continue
        M = X[ln]
        R = M[:3, :3]
        parts.setdefault(body_of[ln], []).append(
            (L.mass, M[:3, :3] @ L.com + M[:3, 3], R @ L.inertia @ R.T))
    return {k: _combine(v) for k, v in parts.items()}


def _joints(urdf: Urdf, t: _Table, jt: _Table, root: str, made: list, inertials: dict,
            default_type: str, default_motor: Motor, locked: dict) -> list[Joint]:
    """The flexitraj joints: the root body's LR joint (when it has mass), then the
    internal joints in URDF order with their ``[joints.NAME]`` fields (``locked``: the
    default ``q_locked`` of each, :func:`_locked_angles`)."""
    file = urdf.file
    jnames = {j.name for j in urdf.joints}
    urdf_index = {j.name: i for i, j in enumerate(urdf.joints)}
    ordered = sorted(range(len(made)), key=lambda k: urdf_index[made[k]["urdf"].name])
    out: list[Joint] = []
    root_mass = inertials.get(-1, (0.0, None, None))[0]
    if root_mass > 0.0:
        _identifier_or_fail(root, file, f"link[{root}]")
        if root in jnames:
            raise ProblemError(f"the root body's LR joint would be named {root!r}, which is "
                               "also a joint name", file=file, table=f"link[{root}]")
        m, c, I = inertials[-1]
        out.append(Joint(name=root, parent="ground", type="LR", dh=DH(),
                         origin=_frozen_array(np.eye(4)), stiffness=0.0, damping=0.0,
                         q_locked=0.0, motor=default_motor, limits=Limits(),
                         mass=float(m), com=_frozen_array(c), inertia=_frozen_array(I),
                         body_to_link=_frozen_array(np.eye(4)), urdf_link=root))

    def parent_name(k: int) -> str:
        return "ground" if k < 0 else made[k]["urdf"].name

    for k in ordered:
        d = made[k]
        uj: UrdfJoint = d["urdf"]
        _identifier_or_fail(uj.name, file, f"joint[{uj.name}]")
        raw: dict[str, Any] = {"name": uj.name, "parent": "ground", "type": default_type}
        if uj.type == "prismatic":          # it slides along its axis [m]
            raw["motion"] = "prismatic"
        if uj.limits is not None:
            raw["limits"] = {"q": list(uj.limits)}
        if uj.velocity is not None:
            raw.setdefault("limits", {})["dq"] = [-uj.velocity, uj.velocity]
        user = jt.data.get(uj.name)
        if uj.mimic is not None:
            _mimic_locked(uj, user, jt, default_type, file, raw, locked)
        elif uj.name in locked:
            raw["q_locked"] = locked[uj.name]
        if user is not None:
            for key, val in user.items():
                if key == "limits" and isinstance(val, dict):
                    merged = dict(raw.get("limits", {}))
                    merged.update(val)
                    val = merged
                raw[key] = val
        where = f"joints.{uj.name}" if user is not None else f"joint[{uj.name}]"
        wfile = jt.file if user is not None else file
        try:
            base = _joint(_Table(raw, wfile, where), default_motor)
        except ProblemError as exc:
            if user is None and exc.field == "stiffness":
                raise t.err("default_type", f"{exc.reason} (joint {uj.name!r} of {file} is not "
                                            "in [joints])") from None
            if user is None and exc.field == "q_locked":
                raise ProblemError(f"{exc.reason}: set q_locked in [joints.{uj.name}]",
                                   file=jt.file or t.file, table=f"joints.{uj.name}",
                                   field="q_locked") from None
            raise
        m, c, I = inertials.get(k, (0.0, np.zeros(3), np.zeros((3, 3))))
        out.append(replace(base, parent=parent_name(d["parent"]), origin=_frozen_array(
            d["origin"]), mass=float(m), com=_frozen_array(c), inertia=_frozen_array(I),
            body_to_link=_frozen_array(d["link"]), urdf_link=d["child_link"]))
    jt.finish()
    return out


def _check_masses(out: Sequence[Joint], file: str) -> None:
    """A moving body must carry mass (else H is singular), and so must the robot."""
    sub_mass = {j.name: j.mass for j in out}
    for j in reversed(_topo(out)):
        if j.parent != "ground" and j.parent in sub_mass:
            sub_mass[j.parent] += sub_mass[j.name]
    for j in out:
        if j.type != "LR" and sub_mass[j.name] <= 0.0:
            raise ProblemError(f"link moved by joint {j.name!r} has no <inertial> and carries "
                               f"no mass: its joint would have zero inertia (singular H); lock it "
                               f"([joints.{j.name}] type = \"LR\")",
                               file=file, table=f"link[{j.urdf_link}]", field="inertial")
    if sum(j.mass for j in out) <= 0.0:
        raise ProblemError("the robot has no mass", file=file)


def _points(pts_raw, t: _Table, urdf: Urdf, body_of: dict, X: dict, made: list) -> list[Point]:
    """The ``[[robot.points]]``: named points fixed to URDF links, moved to the frame of
    the joint that carries their link."""
    points = []
    for pname, link, xyz in read_points(pts_raw, t, "robot", "link", urdf.links):
        kb = body_of[link]
        M = X[link]
        p = M[:3, :3] @ np.asarray(xyz) + M[:3, 3]
        if kb < 0:
            owner = "ground"
        else:
            owner = made[kb]["urdf"].name
        points.append(Point(name=pname, joint=owner, xyz=_frozen_array(p)))
    return points


def _mimic_locked(uj: UrdfJoint, user, jt: _Table, default_type: str, file: str,
                  raw: dict, locked: dict) -> None:
    """Set ``raw["q_locked"]`` of the mimic joint ``uj`` from its master's locked angle
    (``locked[master]``); refuse a moving mimic joint, a moving master, or a q_locked of
    its own."""
    master, mult, off = uj.mimic
    mine = (user or {}).get("type", default_type)
    theirs = jt.data.get(master, {}) if isinstance(jt.data.get(master), dict) else {}
    if mine != "LR" or theirs.get("type", default_type) != "LR":
        raise ProblemError(f"mimic joints are supported locked only: {uj.name!r} (mimic of "
                           f"{master!r}) and {master!r} must both be LR", file=file,
                           table=f"joint[{uj.name}]", field="mimic")
    if user is not None and "q_locked" in user:
        raise ProblemError(f"the locked angle of a mimic joint follows {master!r} "
                           f"(multiplier {mult}, offset {off}): set q_locked there",
                           file=jt.file, table=f"joints.{uj.name}", field="q_locked")
    raw["q_locked"] = mult * float(locked.get(master, 0.0)) + off


def _topo(joints: Sequence[Joint]) -> list[Joint]:
    """Joints with parents before children."""
    placed: set[str] = {"ground"}
    out: list[Joint] = []
    rest = list(joints)
    while rest:
        nxt = [j for j in rest if j.parent in placed]
        for j in nxt:
            placed.add(j.name)
            out.append(j)
        rest = [j for j in rest if j.name not in placed]
        if not nxt:
            break
    return out
