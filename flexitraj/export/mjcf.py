"""Export a problem's elastic robot as MuJoCo MJCF (XML).

The MJCF reproduces DESIGN §1 exactly: the kinematics of the joint contract
``T = T_parent_link · origin · Rz(q + theta0) · link`` (from ``Joint.origin``,
``dh.theta0``, ``Joint.link``, mass, com, inertia) and the elastic dynamics, seed eqs.
(14)–(17), per joint type:

``AR`` joint ``J``
    one hinge ``J`` about z of ``T_parent_link · origin · Rz(theta0)``, armature ``I/S``,
    damping ``B/S``; a motor actuator ``J`` of gear ``1/S`` whose control is the voltage
    ``u``. MuJoCo's equation of the hinge is ``(I/S) ddq + (B/S) dq + P = u/S``, i.e.
    ``u = I ddq + B dq + S P``: the AR row of DESIGN §1.
``AE`` joint ``J``
    a rotor body ``J_rotor`` (mass :data:`MIN_MASS`, at the axis) on a hinge ``J_theta``
    with armature ``I/S``, damping ``B/S`` and the motor actuator ``J`` (gear ``1/S``);
    on the same axis, a child body ``J`` (the link) on a hinge ``J_xi`` with stiffness
    ``C`` and damping ``Bxi`` (spring reference 0). The link angle is
    ``q = theta + xi``. With the generalized coordinates ``(theta, xi)`` the kinetic
    energy is ``T_link(q, dq) + ½ (I/S) dtheta²`` (armature: the rotor's own spin only,
    Spong's model of DESIGN §1), so Lagrange's equations read

    - on ``xi``:    ``∂T/∂q-terms = P``, so ``P + C xi + Bxi dxi = 0``           — eq. (15)
    - on ``theta``: ``P + (I/S) ddtheta + (B/S) dtheta = u/S``

    and subtracting the first from the second gives
    ``u = I ddtheta + B dtheta - S (C xi + Bxi dxi)`` — eq. (16). (``P = H ddq + h`` is
    the same link-side load in both rows because the link moves with ``q = theta + xi``
    whichever hinge turns.)
``LE`` joint ``J``
    one hinge ``J``, stiffness ``C``, damping ``Bxi``, ``springref = q_rest``:
    ``0 = P + C (q - q_rest) + Bxi dq``.
``LR`` joint ``J``
    a body ``J`` without a joint at ``origin · Rz(q_locked + theta0)``: welded to
    (merged into) its parent.

Every link body ``J`` carries the link's inertial (mass, CoM and inertia of the link
frame, given in the body frame through ``Joint.link``) and a site ``J`` at the link
frame; each named point of the robot is a site of the same name. Massless moving bodies
get :data:`MIN_MASS` and :data:`MIN_INERTIA` (MuJoCo rejects a moving body below
``mjMINVAL``); that changes ``H`` by about ``1e-10 kg × (lever arm)²`` per such body.

``floor=False``: the root ``ground`` is MuJoCo's world, the stance sole welded to it.
``floor=True``: the root is a free body ``stance_sole`` (the stance foot, holding every
body that hangs from ``ground``) with a box sole of the problem's foot size, whose
underside is the sole plane ``z = 0`` of the ground frame; the swing foot (the link of
``task.swing_point``) gets the same box under its sole point; both boxes touch a floor
plane ``floor`` at ``z = 0`` through explicit contact pairs (no other collisions). See
:data:`FLOOR_SOLREF` and :data:`FLOOR_SOLIMP` for the contact model.

``visuals=True`` (the default): every link body gets visual geoms of class ``visual``
(group :data:`VISUAL_GROUP`, ``contype = conaffinity = 0``, ``mass = 0``; with
``inertiafromgeom="false"`` the bodies' ``<inertial>`` alone gives their mass and
inertia, so the geoms change neither the dynamics nor the contacts): a capsule from the
body's origin (on its joint axis) to each child body's origin and to each named point
(a leaf's, a hand or a head, out to twice its CoM), coloured by the joint's type, and
boxes of the foot's size on the stance sole and at the swing point (with ``floor``, the
contact boxes themselves).
URDF meshes are not exported.

Integrator ``RK4`` and timestep ``dt / substeps`` (:func:`to_mjcf` argument; the MuJoCo
plant sets it from the same spectral-radius rule as flexitraj's own simulator).

A moving platform (``problem.platform.moving``, :mod:`flexitraj.model.platform`) is a
body ``platform`` between the world and the robot, on six joints (:data:`PLATFORM_JOINTS`,
in this order): slides ``platform_surge``, ``platform_sway``, ``platform_heave`` along the
world's x, y, z, then hinges ``platform_yaw``, ``platform_pitch``, ``platform_roll`` about
z, y, x, anchored at the platform's ``pivot`` ``c``. MuJoCo composes the joints of a
body in order, each about the axes as turned by the previous ones and each hinge about
its anchor, so at the coordinates ``(s, roll, pitch, yaw)`` the body's frame has the
orientation ``R = Rz(yaw) Ry(pitch) Rx(roll)`` and the origin ``s + c - R c``: exactly
:meth:`~flexitraj.model.platform.PlatformMotion.pose` (the chain world → slides → to the
pivot → hinges → back from the pivot, in one body). Each platform joint has the armature
:data:`PLATFORM_ARMATURE`, which makes the platform's inertia dwarf the robot's: the
MuJoCo plant drives it along the prescribed motion by ``qfrc_applied``
(:mod:`flexitraj.simulation.mujoco_platform`). Welded, the robot hangs from the
platform body (its stance sole fixed in the platform frame, which is the ground frame);
on the floor the floor is a box :data:`FLOOR_BOX` of the platform body whose top face is
the platform's plane ``z = 0`` (MuJoCo allows planes in static bodies only), and the free
stance foot stands on it. MuJoCo's constraint solver stops when its cost improvement,
divided by the sum of the diagonal of the mass matrix over the constraint island, falls
below ``option/tolerance`` (1e-8 by default): the platform's armature (6e12 in that sum,
against 735 for halfstep13's robot on the floor) would stop it before its first
iteration, the floor's contacts pushing with no force. The MJCF of a moving platform
therefore scales the tolerance by the ratio of those sums (:func:`solver_tolerance`), so
that the solver's test is that of the fixed floor in absolute terms. On a fixed floor the
MJCF is that of the immobile world, as before.
"""
from __future__ import annotations

import dataclasses
import math
from xml.sax.saxutils import escape, quoteattr

import numpy as np

from flexitraj.description.platform import deck_body
from flexitraj.description.types import Platform, Problem
from flexitraj.errors import ProblemError
from flexitraj.export.urdf import xml_number

MIN_MASS = 1.0e-10
"""kg: the mass given to massless moving bodies (rotors and massless link frames)."""
MIN_INERTIA = 1.0e-12
"""kg m²: their isotropic inertia."""
SOLE_THICKNESS = 0.01
"""m: height of the box soles (their underside is the sole plane)."""
FLOOR_SOLREF = (0.002, 1.0)
"""Contact ``solref = (timeconst, dampratio)``: a critically damped contact of time
constant 2 ms, 16 timesteps of 125 µs (MuJoCo asks for at least 2), stiff enough that
the 70 kg robot standing on it sinks 2.5 µm (measured on halfstep13; the reference
acceleration ``g · timeconst²`` bounds it by 0.04 mm, the impedance of
:data:`FLOOR_SOLIMP` takes most of that away), yet resolved by the integrator."""
FLOOR_SOLIMP = (0.99, 0.999, 0.001, 0.5, 2.0)
"""Contact ``solimp``: impedance 0.99 → 0.999 over 1 mm of penetration (MuJoCo's default
is 0.9 → 0.95), so that nearly all of the constraint force is the stiff reference
dynamics of :data:`FLOOR_SOLREF` rather than constraint softness."""
STANCE_SOLE_MASS = 0.1
"""kg: the mass of the free stance-sole plate on the floor when no mass is welded to
the ground through LR joints (e.g. elastic LE sole joints): flexitraj's sole plate is
the massless ground, but a free body between the floor contact and the sole springs
needs a mass (a plate of a few mm of rubber); with LR sole joints the plate is the
foot itself and nothing is added."""


PLATFORM_JOINTS = (("surge", "slide", "1 0 0"), ("sway", "slide", "0 1 0"),
                   ("heave", "slide", "0 0 1"), ("yaw", "hinge", "0 0 1"),
                   ("pitch", "hinge", "0 1 0"), ("roll", "hinge", "1 0 0"))
"""The platform body's joints ``platform_<axis>`` in the MJCF's order: (axis of
:data:`~flexitraj.description.types.PLATFORM_AXES`, MuJoCo joint type, joint axis)."""
PLATFORM_ARMATURE = 1.0e12
"""Armature of every platform joint, kg (slides) or kg m² (hinges): with the drive's
force ``armature × (prescribed acceleration + PD)`` the platform's acceleration differs
from the prescribed one by the robot's reaction on the joint (≲ 1e3 N or N m) over the
armature, ≲ 1e-9 m/s² (the robot's 70 kg and ~10 kg m² are 1e-11 of it). Larger values
leave MuJoCo's factorization of the mass matrix intact too (the platform's rows are
eliminated last), but gain nothing that the drive's PD does not already correct."""
FLOOR_BOX = (5.0, 5.0, 0.05)
"""m: half sizes of the floor box of a moving platform (its top face the platform's
plane z = 0)."""
DECK_RGBA = "0.55 0.6 0.65 1"
"""Colour of the moving platform's floor box (and of its visual deck when welded)."""


VISUAL_GROUP = 2
"""MuJoCo geom group of the visual geoms (shown by the viewer, never in contact)."""
VISUAL_RGBA = {"AE": "0.85 0.55 0.25 1", "AR": "0.45 0.55 0.75 1",
               "LE": "0.45 0.7 0.45 1", "LR": "0.7 0.7 0.7 1"}
"""Colour of a link body's visual geoms, by the type of its joint."""
FOOT_RGBA = "0.8 0.4 0.3 0.6"
"""Colour of the visual foot boxes (welded: no contact boxes)."""


def visual_radius(length: float) -> float:
    """[m] radius of the capsule of a link segment of ``length`` [m]: a tenth of it,
    between 5 mm and 30 mm."""
    return min(0.03, max(0.005, 0.1 * float(length)))


def _vec(v) -> str:
    return " ".join(xml_number(x) for x in np.ravel(v))


def _quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    R = np.asarray(R, float)
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    return q / np.linalg.norm(q)


def _pose(M: np.ndarray) -> str:
    return f'pos="{_vec(M[:3, 3])}" quat="{_vec(_quat(M[:3, :3]))}"'


def _inertial(mass: float, com, inertia, link: np.ndarray, moving: bool) -> str | None:
    """The ``<inertial>`` of a link given in the link frame, expressed in the body frame."""
    if mass <= 0.0:
        if not moving:
            return None
        return (f'<inertial pos="0 0 0" mass="{xml_number(MIN_MASS)}" '
                f'diaginertia="{_vec([MIN_INERTIA] * 3)}"/>')
    R = link[:3, :3]
    c = R @ np.asarray(com, float) + link[:3, 3]
    I = R @ np.asarray(inertia, float) @ R.T
    I = 0.5 * (I + I.T)
    if moving and np.min(np.linalg.eigvalsh(I)) < MIN_INERTIA:
        I = I + MIN_INERTIA * np.eye(3)
    full = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]
    return f'<inertial pos="{_vec(c)}" mass="{xml_number(mass)}" fullinertia="{_vec(full)}"/>'


def swing_link(problem: Problem) -> str | None:
    """The joint whose link is the swing foot (``task.swing_point``'s joint), or None."""
    task = problem.task
    if task is None:
        return None
    try:
        return problem.robot.point(task.swing_point).joint
    except KeyError:
        return task.swing_point if task.swing_point in {j.name for j in problem.robot.joints} \
            else None


def _children(robot) -> dict:
    """``{joint or "ground": [child joints, file order]}`` (joints may come in any order)."""
    children: dict[str, list] = {"ground": []}
    for j in robot.joints:
        children.setdefault(j.name, [])
    for j in robot.joints:
        if j.parent not in children:
            raise ProblemError(f"joint {j.name!r}: unknown parent {j.parent!r}",
                               file=robot.file, table="robot.joints", field="parent")
        children[j.parent].append(j.name)
    return children


def _standing_frames(problem: Problem) -> dict:
    """World pose (4×4) of every link frame at ``q = q_locked`` (LR and LE rest angles,
    0 elsewhere)."""
    robot = problem.robot.without_support()
    joints = {j.name: j for j in robot.joints}
    children = _children(robot)
    out = {"ground": np.eye(4)}
    stack = ["ground"]
    while stack:
        parent = stack.pop()
        for c in children[parent]:
            j = joints[c]
            q = j.q_locked if j.type in ("LR", "LE") else 0.0
            out[c] = out[parent] @ np.asarray(j.origin, float) @ j.motion(q) @ j.link
            stack.append(c)
    return out


def _link_visuals(j, link: np.ndarray, child_pos: list, point_pos: list) -> list[str]:
    """The visual geoms (XML) of the link body of joint ``j`` in its body frame: capsules
    from the body's origin to ``child_pos`` and ``point_pos`` (positions (3,) in the body
    frame), or a sphere at the CoM."""
    rgba = VISUAL_RGBA.get(j.type, VISUAL_RGBA["LR"])
    out = []
    for p in list(child_pos) + list(point_pos):
        p = np.asarray(p, float)
        length = float(np.linalg.norm(p))
        if length < 1e-3:
            continue
        out.append(f'<geom class="visual" type="capsule" fromto="0 0 0 {_vec(p)}" '
                   f'size="{xml_number(visual_radius(length))}" rgba="{rgba}"/>')
    if not out:         # a leaf (a hand, a head): out to twice its CoM, or a ball there
        c = link[:3, :3] @ np.asarray(j.com, float) + link[:3, 3]
        length = 2.0 * float(np.linalg.norm(c))
        if length >= 1e-3:
            out.append(f'<geom class="visual" type="capsule" fromto="0 0 0 {_vec(2.0 * c)}" '
                       f'size="{xml_number(visual_radius(length))}" rgba="{rgba}"/>')
        else:
            out.append(f'<geom class="visual" type="sphere" pos="{_vec(c)}" '
                       f'size="{xml_number(visual_radius(0.1))}" rgba="{rgba}"/>')
    return out


def platform_head(pivot, indent: str, springs=None) -> list[str]:
    """The opening lines (XML) of the platform body: ``<body name="platform">``, its
    inertial and its joints, the hinges anchored at ``pivot`` (3,) [m] of the platform
    frame (see the module docstring).

    A prescribed platform (``springs`` None): a negligible inertial and the six joints
    :data:`PLATFORM_JOINTS`, each with the armature :data:`PLATFORM_ARMATURE`. An
    elastic one: ``springs`` its support joints (:attr:`Robot.support_joints`), the deck's
    inertial and a joint per sprung coordinate with their stiffness, damping and
    ``springref`` (the LE law ``C (q - q_rest) + Bxi dq``), in the same order.
    """
    if springs is None:
        arm = xml_number(PLATFORM_ARMATURE)
        out = [f'{indent}<body name="platform" pos="0 0 0">',
               f'{indent}  <inertial pos="0 0 0" mass="{xml_number(MIN_MASS)}" '
               f'diaginertia="{_vec([MIN_INERTIA] * 3)}"/>']
        for axis, kind, direction in PLATFORM_JOINTS:
            anchor = f' pos="{_vec(pivot)}"' if kind == "hinge" else ""
            out.append(f'{indent}  <joint name="platform_{axis}" type="{kind}" axis="{direction}"'
                       f'{anchor} armature="{arm}"/>')
        return out
    by_axis = {j.support: j for j in springs}
    mass, com, inertia, _ = deck_body(springs)
    out = [f'{indent}<body name="platform" pos="0 0 0">',
           f'{indent}  <inertial pos="{_vec(com)}" mass="{xml_number(mass)}" '
           f'fullinertia="{_vec(inertia[[0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2]])}"/>']
    for axis, kind, direction in PLATFORM_JOINTS:
        j = by_axis.get(axis)
        if j is None or j.type == "LR":     # a held coordinate: no joint (at its rest, 0)
            if j is not None and j.q_locked != 0.0:
                raise ValueError(f"{j.name}: a held deck coordinate must be at 0, not "
                                 f"{j.q_locked}")
            continue
        anchor = f' pos="{_vec(pivot)}"' if kind == "hinge" else ""
        out.append(f'{indent}  <joint name="{j.name}" type="{kind}" axis="{direction}"'
                   f'{anchor} stiffness="{xml_number(j.stiffness)}" '
                   f'damping="{xml_number(j.damping)}" springref="{xml_number(j.q_locked)}"/>')
    return out


SOLVER_TOLERANCE = 1.0e-8
"""MuJoCo's default ``option/tolerance`` (of the fixed floor's MJCF, which states none)."""


def solver_tolerance(fixed_xml: str) -> float | None:
    """The ``option/tolerance`` of a moving platform's MJCF whose fixed-floor MJCF is
    ``fixed_xml``: :data:`SOLVER_TOLERANCE` × ``S / (S + 6 PLATFORM_ARMATURE)``, ``S`` the
    sum of the diagonal of the fixed-floor model's mass matrix at ``qpos0`` (MuJoCo's
    ``nv × stat.meaninertia``; the platform's joints, the robot's ancestors, leave the
    robot's diagonal unchanged); None without the mujoco package."""
    try:
        import mujoco
    except ImportError:     # pragma: no cover - depends on the installation
        return None
    m = mujoco.MjModel.from_xml_string(fixed_xml)
    S = float(m.stat.meaninertia) * max(1, m.nv)
    return SOLVER_TOLERANCE * S / (S + len(PLATFORM_JOINTS) * PLATFORM_ARMATURE)


def to_mjcf(problem: Problem, *, floor: bool = False, timestep: float | None = None,
            friction: float | None = None, visuals: bool = True) -> str:
    """The MJCF (XML text) of ``problem``'s elastic robot.

    Parameters
    ----------
    problem : Problem
        Its robot (true parameters), gravity, foot (floor) and swing point (floor).
    floor : bool
        False: the stance sole welded to the world. True: the stance foot is a free body
        with a box sole on a floor plane (see the module docstring).
    timestep : float, optional
        [s] MuJoCo's step; default ``problem.control.dt / 8`` (the substep of
        flexitraj's simulator on the seed's robot).
    friction : float, optional
        Sliding friction coefficient of the sole–floor contacts; default
        ``problem.simulation.friction``.
    visuals : bool
        Visual geoms for every link body and the feet (see the module docstring): they
        change neither masses, inertias nor contacts.

    Returns
    -------
    str
        Hinges ``J`` (AR, LE), ``J_theta`` and ``J_xi`` (AE); actuators named after their
        joints (AE and AR, ``motor_names`` order); sites at every link frame and named
        point; with ``floor``: the free joint ``stance_sole``, geoms ``stance_sole``,
        ``swing_sole``, ``floor``. On a moving platform also the body ``platform`` and its
        joints ``platform_<axis>`` (:data:`PLATFORM_JOINTS`).
    """
    robot = problem.robot
    springs = robot.support_joints       # an elastic platform's: the platform body's joints
    robot = robot.without_support()
    joints = {j.name: j for j in robot.joints}
    children = _children(robot)
    points: dict[str, list] = {}
    for p in robot.points:
        points.setdefault(p.joint, []).append(p)
    dt = float(problem.control.dt)
    h = dt / 8 if timestep is None else float(timestep)
    mu = float(getattr(problem.simulation, "friction", 1.0) if friction is None else friction)
    swing = swing_link(problem) if (floor or visuals) else None
    frames = _standing_frames(problem) if swing is not None else None
    foot = robot.foot
    hz = SOLE_THICKNESS / 2
    platform = getattr(problem, "platform", None)
    driven = platform is not None and platform.moving
    moving = driven or bool(springs)         # the robot stands on a platform body

    tolerance = ""
    if driven:          # the solver's test of the fixed floor (module docstring)
        tol = solver_tolerance(to_mjcf(dataclasses.replace(problem, platform=Platform()),
                                       floor=floor, timestep=timestep, friction=friction,
                                       visuals=False))
        tolerance = "" if tol is None else f' tolerance="{xml_number(tol)}"'
    out = ['<?xml version="1.0"?>',
           f"<mujoco model={quoteattr(robot.name)}>",
           f"  <!-- generated by flexitraj.export.mjcf from {escape(problem.file or robot.name)}: "
           f"elastic robot, {'free stance foot on a floor' if floor else 'stance sole welded'}"
           f"{', on a moving platform' if moving else ''} -->",
           '  <compiler angle="radian" autolimits="true" inertiafromgeom="false" '
           'balanceinertia="false" boundmass="0" boundinertia="0"/>',
           f'  <option timestep="{xml_number(h)}" integrator="RK4" gravity="{_vec(robot.gravity)}" '
           f'cone="elliptic"{tolerance}/>',
           '  <size memory="8M"/>',
           '  <default>',
           '    <geom contype="0" conaffinity="0"/>',
           f'    <default class="visual"><geom contype="0" conaffinity="0" '
           f'group="{VISUAL_GROUP}" mass="0"/></default>',
           '  </default>',
           "  <worldbody>"]
    top = "    "            # the indent of what stands on the support
    if moving:
        out.extend(platform_head(platform.pivot if driven else
                                 np.asarray(springs[0].origin, float)[:3, 3], "    ",
                                 None if driven else springs))
        top = "      "
        if floor:
            fb = FLOOR_BOX
            out.append(f'{top}<geom name="floor" type="box" pos="0 0 {xml_number(-fb[2])}" '
                       f'size="{_vec(fb)}" rgba="{DECK_RGBA}"/>')
        elif visuals:
            out.append(f'{top}<geom name="deck_visual" class="visual" type="box" '
                       f'pos="0 0 {xml_number(-hz)}" size="{_vec([1.0, 1.0, hz])}" '
                       f'rgba="{DECK_RGBA}"/>')
    if floor and not moving:
        out.append('    <geom name="floor" type="plane" size="0 0 1" pos="0 0 0"/>')
    elif not floor and visuals:   # the stance sole, welded: a visual box on the sole plane
        out.append(f'{top}<geom name="stance_sole_visual" class="visual" type="box" '
                   f'pos="{_vec([foot.center[0], foot.center[1], hz])}" '
                   f'size="{_vec([foot.size[0] / 2, foot.size[1] / 2, hz])}" '
                   f'rgba="{FOOT_RGBA}"/>')

    def emit(name: str, parent_link: np.ndarray, indent: str):
        j = joints[name]
        origin = np.asarray(j.origin, float)
        link = np.asarray(j.link, float)
        if j.type == "LR":
            M = parent_link @ origin @ j.motion(j.q_locked)
            out.append(f"{indent}<body name={quoteattr(name)} {_pose(M)}>")
            inner = indent + "  "
        else:
            M = parent_link @ origin @ j.motion(0.0)
            I_arm = j.motor.I / j.motor.S
            kind = "slide" if j.prismatic else "hinge"
            B_m = j.motor.B / j.motor.S
            if j.type == "AE":
                out.append(f"{indent}<body name={quoteattr(name + '_rotor')} {_pose(M)}>")
                out.append(f'{indent}  <inertial pos="0 0 0" mass="{xml_number(MIN_MASS)}" '
                           f'diaginertia="{_vec([MIN_INERTIA] * 3)}"/>')
                out.append(f'{indent}  <joint name={quoteattr(name + "_theta")} type="{kind}" '
                           f'axis="0 0 1" armature="{xml_number(I_arm)}" damping="{xml_number(B_m)}"/>')
                out.append(f"{indent}  <body name={quoteattr(name)} pos=\"0 0 0\">")
                out.append(f'{indent}    <joint name={quoteattr(name + "_xi")} type="{kind}" '
                           f'axis="0 0 1" stiffness="{xml_number(j.stiffness)}" '
                           f'damping="{xml_number(j.damping)}"/>')
                inner = indent + "    "
            else:
                out.append(f"{indent}<body name={quoteattr(name)} {_pose(M)}>")
                if j.type == "AR":
                    out.append(f'{indent}  <joint name={quoteattr(name)} type="{kind}" '
                               f'axis="0 0 1" armature="{xml_number(I_arm)}" damping="{xml_number(B_m)}"/>')
                else:   # LE
                    out.append(f'{indent}  <joint name={quoteattr(name)} type="{kind}" '
                               f'axis="0 0 1" stiffness="{xml_number(j.stiffness)}" '
                               f'damping="{xml_number(j.damping)}" springref="{xml_number(j.q_locked)}" '
                               f'ref="0"/>')
                inner = indent + "  "
        iner = _inertial(j.mass, j.com, j.inertia, link, moving=True)
        if iner is not None:
            out.append(inner + iner)
        out.append(f'{inner}<site name={quoteattr(name)} {_pose(link)} size="0.005"/>')
        for p in points.get(name, ()):
            xyz = link[:3, :3] @ np.asarray(p.xyz, float) + link[:3, 3]
            out.append(f'{inner}<site name={quoteattr(p.name)} pos="{_vec(xyz)}" size="0.005"/>')
        if name == swing:
            # box under the swing sole point, world-aligned at the standing pose
            pt = next((p for p in points.get(name, ()) if p.name == problem.task.swing_point),
                      None)
            xyz = np.zeros(3) if pt is None else np.asarray(pt.xyz, float)
            Wl = frames[name]                      # link frame in the world, standing
            Rl = Wl[:3, :3]
            c_world = Wl[:3, :3] @ xyz + Wl[:3, 3] + np.array([0.0, 0.0, hz])
            c_link = Rl.T @ (c_world - Wl[:3, 3])
            Mb = np.eye(4)
            Mb[:3, :3] = Rl.T
            Mb[:3, 3] = c_link
            B = link @ Mb
            size = f'size="{_vec([foot.size[0] / 2, foot.size[1] / 2, hz])}"'
            if floor:
                out.append(f'{inner}<geom name="swing_sole" type="box" {_pose(B)} {size} '
                           f'rgba="0.3 0.5 0.8 1"/>')
            else:
                out.append(f'{inner}<geom name="swing_sole_visual" class="visual" type="box" '
                           f'{_pose(B)} {size} rgba="{FOOT_RGBA}"/>')
        if visuals:
            kids = [(link @ np.asarray(joints[c].origin, float))[:3, 3] for c in children[name]]
            pts = [link[:3, :3] @ np.asarray(p.xyz, float) + link[:3, 3]
                   for p in points.get(name, ())]
            out.extend(inner + g for g in _link_visuals(j, link, kids, pts))
        for c in children[name]:
            emit(c, link, inner)
        if j.type == "AE":
            out.append(f"{indent}  </body>")
        out.append(f"{indent}</body>")

    if floor:
        if moving:      # the free robot is not the platform's child: it stands on its box
            out.append("    </body>")
        plate = _static_mass(children, joints) <= 0.0
        out.append('    <body name="stance_sole" pos="0 0 0">')
        out.append('      <freejoint name="stance_sole"/>')
        if plate:
            m = STANCE_SOLE_MASS
            a, b, c = foot.size[0], foot.size[1], SOLE_THICKNESS
            box = [m * (b * b + c * c) / 12, m * (a * a + c * c) / 12, m * (a * a + b * b) / 12]
            out.append(f'      <inertial pos="{_vec([foot.center[0], foot.center[1], hz])}" '
                       f'mass="{xml_number(m)}" diaginertia="{_vec(box)}"/>')
        out.append(f'      <geom name="stance_sole" type="box" '
                   f'pos="{_vec([foot.center[0], foot.center[1], hz])}" '
                   f'size="{_vec([foot.size[0] / 2, foot.size[1] / 2, hz])}" '
                   'rgba="0.8 0.4 0.3 1"/>')
        for c in children["ground"]:
            emit(c, np.eye(4), "      ")
        out.append("    </body>")
    else:
        for c in children["ground"]:
            emit(c, np.eye(4), top)
        if moving:
            out.append("    </body>")
    out.append("  </worldbody>")
    if floor:
        sr = f'solref="{_vec(FLOOR_SOLREF)}" solimp="{_vec(FLOOR_SOLIMP)}"'
        out.append("  <contact>")
        pair_geoms = ["stance_sole"] + (["swing_sole"] if swing is not None else [])
        for g in pair_geoms:
            out.append(f'    <pair name="{g}_floor" geom1="floor" geom2="{g}" condim="3" '
                       f'friction="{xml_number(mu)} {xml_number(mu)} 0.005 0.0001 0.0001" {sr}/>')
        out.append("  </contact>")
    out.append("  <actuator>")
    for j in robot.joints:
        if j.type in ("AE", "AR"):
            target = j.name + "_theta" if j.type == "AE" else j.name
            out.append(f'    <motor name={quoteattr(j.name)} joint={quoteattr(target)} '
                       f'gear="{xml_number(1.0 / j.motor.S)}"/>')
    out.append("  </actuator>")
    out.append("</mujoco>")
    return "\n".join(out) + "\n"


def _static_mass(children: dict, joints: dict) -> float:
    """[kg] of the links welded to ``ground`` through LR joints only (the rigid part of
    the stance foot)."""
    m, stack = 0.0, list(children["ground"])
    while stack:
        j = joints[stack.pop()]
        if j.type == "LR":
            m += j.mass
            stack.extend(children[j.name])
    return m
