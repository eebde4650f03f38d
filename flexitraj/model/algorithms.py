"""Free algorithms over the fixed-base tree (Featherstone): RNEA, CRBA, ABA.

Symbolic (casadi SX) recursions over the bodies of a :class:`Bodies` tree rooted at the
ground (the stance-foot platform), in the body frames ``B_k`` of
:mod:`flexitraj.model.kinematics`. They know nothing of joint types: :mod:`flexitraj.model.dynamics`
assembles the elastic model (seed eqs. 14–17) from them.

**The reduced tree.** :func:`rigid_bodies` folds the locked (LR) joints out (numpy, at
build time): its bodies are the moving joints, each carrying the composite constant
inertia of the locked links rigidly attached to it, and each joint transform is the
constant chain of the locked joints above it times the joint's rotation. The links
fixed to the ground through locked joints only are one constant inertia
:attr:`Bodies.ground_inertia`, whose gravity wrench enters the ground reaction of
:func:`rnea`. ``reduce=False`` keeps one body per joint (locked ones with a constant
transform): the same equations over the full tree, for checks.

**The arithmetic** is Plücker-structured: a joint transform is a constant rotation and
translation followed by the rotation about the joint's z axis (:class:`JointTransform`),
applied with 3×3 blocks (never as a dense 6×6 product); inertias are transformed as
symmetric block matrices; the ABA takes one reciprocal of each joint's ``D``.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from flexitraj.model import spatial
from flexitraj.description.types import Robot
from flexitraj.model.kinematics import Tree, clean_constant
from flexitraj.model.spatial import (PACKED, cross_force, force, joint_velocity_product,
    motion, pack, packed, slide_velocity_product, transform_inertia, unpack, with_axis,
    with_slide)


# ------------------------------------------------------------------ the tree of bodies
@dataclass(frozen=True)
class Bodies:
    """The rigid bodies the recursions run over (numpy constants, built by
    :func:`rigid_bodies`), in an order where parents precede children.

    Attributes
    ----------
    parent : tuple of int
        Body index of each body's parent, ``-1`` for the ground.
    dof : tuple of int
        Position of the body's joint in ``q``; ``-1`` for a locked body (only in the
        unreduced tree).
    joint : tuple of int
        File index (``robot.joints``) of each body's joint.
    rotation, offset : tuple of ndarray
        Constant part of the joint transform: orientation (3, 3) and origin (3,) [m] of
        the joint's frame before its rotation, in the parent body's frame (for a
        locked body of the unreduced tree, its whole constant transform).
    theta0 : tuple of float
        Angle offset of each moving joint [rad] (0 for a locked body).
    inertia : tuple of ndarray
        Spatial inertia (6, 6) about the body frame's origin, in the body frame: the
        body's link plus every locked link rigidly attached to it.
    host : tuple of int
        Per file joint: the body that carries its link (``-1``: the ground).
    ground_inertia : ndarray
        Composite spatial inertia (6, 6) of the links fixed to the ground, in the ground
        frame about its origin.
    slide : tuple of bool
        Per body: its joint is prismatic (it slides along z, :attr:`axis` 5).
    """

    parent: tuple[int, ...]
    dof: tuple[int, ...]
    joint: tuple[int, ...]
    rotation: tuple[np.ndarray, ...]
    offset: tuple[np.ndarray, ...]
    theta0: tuple[float, ...]
    inertia: tuple[np.ndarray, ...]
    host: tuple[int, ...]
    ground_inertia: np.ndarray
    slide: tuple[bool, ...] = ()

    @property
    def n(self) -> int:
        """Number of joint coordinates."""
        return sum(1 for d in self.dof if d >= 0)

    def axis(self, k: int) -> int:
        """The component of body ``k``'s motion subspace in a spatial vector: 2 (the
        angular z of a revolute joint) or 5 (the linear z of a prismatic one)."""
        return 5 if self.slide and self.slide[k] else 2


def _link_inertia(joint) -> np.ndarray:
    """Spatial inertia (6, 6) of a joint's link in its body frame ``B_k``."""
    L = joint.link
    RL, pL = L[:3, :3], L[:3, 3]
    return spatial.inertia(joint.mass, RL @ joint.com + pL, RL @ joint.inertia @ RL.T)


def rigid_bodies(robot: Robot, tree: Tree, *, reduce: bool = True) -> Bodies:
    """The tree of rigid bodies of ``robot`` for the recursions.

    Parameters
    ----------
    robot : Robot
    tree : Tree
        ``Tree.of(robot)``.
    reduce : bool
        Fold the locked joints into their moving ancestors (default); ``False`` keeps
        one body per joint.

    Returns
    -------
    Bodies
    """
    nj = len(robot.joints)
    host, pose = [-1] * nj, [np.eye(4)] * nj
    parent, dof, joint, rot, off, th0, inertia, slide = [], [], [], [], [], [], [], []
    ground = np.zeros((6, 6))
    for k in tree.order:
        j, p = robot.joints[k], tree.parent[k]
        hp, Gp = (-1, np.eye(4)) if p < 0 else (host[p], pose[p])
        Lp = np.eye(4) if p < 0 else robot.joints[p].link
        C = Gp @ Lp @ j.origin                    # joint frame (before Rz) in the host's frame
        locked = tree.dof[k] < 0
        if locked and reduce:
            host[k], pose[k] = hp, C @ j.motion(j.q_locked)
        else:
            if locked:
                C = C @ j.motion(j.q_locked)
            elif j.prismatic:                     # Rz(theta0) is constant: folded in
                C = C @ j.motion(0.0)
            host[k], pose[k] = len(parent), np.eye(4)
            parent.append(hp)
            dof.append(tree.dof[k])
            joint.append(k)
            slide.append(bool(j.prismatic and not locked))
            rot.append(clean_constant(C[:3, :3]))
            off.append(clean_constant(C[:3, 3]))
            th0.append(0.0 if locked or j.prismatic else float(j.dh.theta0))
            inertia.append(np.zeros((6, 6)))
        X = spatial.xlt_pose(pose[k])
        Ik = X.T @ _link_inertia(j) @ X
        if host[k] < 0:
            ground += Ik
        else:
            inertia[host[k]] = inertia[host[k]] + Ik
    inertia = [clean_constant(0.5 * (I + I.T)) for I in inertia]
    return Bodies(parent=tuple(parent), dof=tuple(dof), joint=tuple(joint), rotation=tuple(rot),
                  offset=tuple(off), theta0=tuple(th0), inertia=tuple(inertia),
                  host=tuple(host), ground_inertia=ground, slide=tuple(slide))


# --------------------------------------------------------- Plücker-structured algebra
# Written once as small SX templates (casadi Functions) and called on the bodies'
# numbers: calling an SX Function on SX arguments rebuilds its expression with the
# arguments' constants folded in (0 and ±1 of R and r vanish), in one call from Python
# instead of one per scalar operation (what keeps build_model fast).
_TEMPLATES: dict[str, ca.Function] = {}


def _template(name: str) -> ca.Function:
    """The SX template ``name`` (built at its first use). ``R`` (3, 3), ``r`` (3,), ``c``,
    ``s``: a joint transform; ``I``: a packed symmetric inertia (21,)."""
    if name in _TEMPLATES:
        return _TEMPLATES[name]
    sym = ca.SX.sym
    R, r, c, s = sym("R", 3, 3), sym("r", 3), sym("c"), sym("s")
    rot = name.endswith("_rot")
    slide = name.endswith("_slide")             # a prismatic joint: its axis the linear z
    cs, Xin = ((c, s), [R, r, c, s]) if rot else (None, [R, r])
    moving = rot or slide
    axis_in = with_slide if slide else with_axis
    vel_product = slide_velocity_product if slide else joint_velocity_product
    ax = 5 if slide else 2
    m6, f6, I, Ib = sym("m", 6), sym("f", 6), sym("I", 21), sym("Ib", 21)
    vp, ap, cj, U = sym("vp", 6), sym("ap", 6), sym("cj", 6), sym("U", 6)
    dq, ddq, tau, arm, uu, Dinv = (sym(nm) for nm in ("dq", "ddq", "tau", "arm", "uu", "Dinv"))
    base = name.removesuffix("_rot").removesuffix("_const").removesuffix("_slide")
    if base == "motion":
        ins, outs = Xin + [m6], [motion(R, r, cs, m6)]
    elif base == "force":
        ins, outs = Xin + [f6], [force(R, r, cs, f6)]
    elif base == "inertia":
        ins, outs = Xin + [I], [packed(transform_inertia(R, r, cs, unpack(I)))]
    elif base == "rnea":          # one body of the Newton–Euler forward pass: v, a, f
        Ibm = unpack(Ib)
        v, a = motion(R, r, cs, vp), motion(R, r, cs, ap)
        if moving:
            v = axis_in(v, dq)
            a = axis_in(a + vel_product(v, dq), ddq)
        ins = Xin + [vp, ap, Ib] + ([dq, ddq] if moving else [])
        outs = [v, a, Ibm @ a + cross_force(v, Ibm @ v)]
    elif base == "velocity":      # one body of the ABA's first pass: v, c, pA
        Ibm = unpack(Ib)
        v = motion(R, r, cs, vp)
        if moving:
            v = axis_in(v, dq)
        cv = vel_product(v, dq) if moving else ca.SX.zeros(6)
        ins = Xin + [vp, Ib] + ([dq] if moving else [])
        outs = [v, cv, cross_force(v, Ibm @ v)]
    elif base in ("articulate", "articulate0"):   # the ABA's second pass at a joint
        IA = unpack(I)
        Uc = IA[:, ax]
        D = Uc[ax] + (arm if base == "articulate" else 0)
        Di = 2 / (D + D)                           # (1 / D would be folded into x / D)
        u_ = tau - f6[ax]
        W = Uc * Di
        Ia = IA - W @ Uc.T
        if base == "articulate0":                  # no armature: Ia S = U - U D / D = 0
            Ia = ca.vertcat(*[ca.horzcat(*[0 if ax in (i, k) else Ia[i, k] for k in range(6)])
                              for i in range(6)])
        Ia = unpack(packed(Ia))
        ins = [I, f6, cj, tau] + ([arm] if base == "articulate" else [])
        outs = [Uc, Di, u_, packed(Ia), f6 + Ia @ cj + W * u_]
    elif base == "accel":         # one body of the ABA's last pass: a, ddq
        a = motion(R, r, cs, ap) + cj
        qdd = (uu - ca.dot(U, a)) * Dinv
        ins, outs = Xin + [ap, cj, U, uu, Dinv], [axis_in(a, qdd), qdd]
    else:
        raise KeyError(name)
    _TEMPLATES[name] = f = ca.Function(name, ins, outs)
    return f


class JointTransform:
    """The Plücker transform ``X`` (parent body frame -> body frame) of one body:
    ``X = rot_z(theta) · xlt(R, r)``, the constant ``R`` (3, 3), ``r`` (3,) and, for a
    moving joint, the rotation by ``theta`` about z (its cosine and sine, SX).

    ``motion(m) = X m``, ``force(f) = X.T f`` and ``inertia(I) = X.T I X`` (``I``
    symmetric, packed (21,)) work on 3×3 blocks, inertias turning about z by the double
    angle; constants 0 and ±1 of ``R`` and ``r`` vanish from the expressions.
    """

    __slots__ = ("R", "r", "c", "s", "kind", "args")

    def __init__(self, R: np.ndarray, r, c=None, s=None, *, slide: bool = False):
        self.R = ca.DM(R)
        self.r = r if isinstance(r, ca.SX) else ca.DM(r)
        self.c, self.s = c, s
        self.kind = "_slide" if slide else ("_const" if c is None else "_rot")
        self.args = [self.R, self.r] + ([] if c is None else [c, s])

    def call(self, name: str, *args):
        """The template ``name`` of this transform's kind on ``args`` (a prismatic
        joint's transform is a translation, ``r`` its coordinate's: the constant
        transform's templates, but for the recursions' own steps)."""
        kind = self.kind
        if kind == "_slide" and name in ("motion", "force", "inertia"):
            kind = "_const"
        return _template(name + kind)(*self.args, *args)

    def motion(self, m):
        """``X m`` for a motion vector ``m = [w; v]`` (6,) of the parent frame."""
        return self.call("motion", m)

    def force(self, f):
        """``X.T f`` for a force ``f = [n; f]`` (6,) of the body frame (-> parent frame)."""
        return self.call("force", f)

    def inertia(self, I):
        """``X.T I X`` for a symmetric spatial inertia, packed (21,), of the body frame."""
        return self.call("inertia", I)


def joint_transforms(bodies: Bodies, q) -> list[JointTransform]:
    """The transform of every body (body order) at the coordinates ``q`` (SX)."""
    out = []
    for k, i in enumerate(bodies.dof):
        if i < 0:
            out.append(JointTransform(bodies.rotation[k], bodies.offset[k]))
        elif bodies.axis(k) == 5:       # prismatic: the frame slides along its z axis
            R = bodies.rotation[k]
            out.append(JointTransform(R, ca.DM(bodies.offset[k]) + ca.DM(R[:, 2]) * q[i],
                                      slide=True))
        else:
            th = q[i] + bodies.theta0[k] if bodies.theta0[k] else q[i]
            out.append(JointTransform(bodies.rotation[k], bodies.offset[k],
                                      ca.cos(th), ca.sin(th)))
    return out


def push_on_bodies(bodies: Bodies, B: list, k: int, point, F):
    """The environment's push for :func:`rnea` and :func:`aba`: ``(fext, fext_ground)``.

    The robot exerts the wrench ``F`` (6,: force [N], moment about ``point`` [N m];
    ground frame) on the environment at ``point`` (3, world coordinates) of joint ``k``'s
    link (``-1``: the ground); the environment's ``-F`` is a spatial force on the body
    that carries that link, in its body frame (``B``: the world poses of the body frames
    ``B_k`` by file index, :func:`flexitraj.model.kinematics.body_frames`), or on the links
    fixed to the ground (``fext_ground``, ground frame).
    """
    host = bodies.host[k] if k >= 0 else -1
    Rb, pb = (ca.DM.eye(3), ca.DM.zeros(3)) if host < 0 else B[bodies.joint[host]]
    f = spatial.force_to_body(Rb, pb, -F[0:3], -F[3:6] + ca.cross(point, -F[0:3]))
    fext = [None] * len(bodies.parent)
    if host < 0:
        return fext, f
    fext[host] = f
    return fext, None


def _is_zero(x) -> bool:
    """``x`` is the number 0 (not an expression)."""
    return isinstance(x, (int, float)) and x == 0


def _ground_motion(robot: Robot, base=None):
    """The ground frame's spatial velocity and acceleration (minus gravity), (6,) each:
    at rest under the robot's gravity, or ``base`` (12,) of a moving platform
    (:mod:`flexitraj.model.platform`)."""
    if base is None:
        return ca.DM.zeros(6), ca.vertcat(ca.DM.zeros(3), -ca.DM(robot.gravity))
    return base[0:6], base[6:12]


def rnea(robot: Robot, bodies: Bodies, X, q, dq, ddq, fext=None, fext_ground=None, base=None):
    """Recursive Newton–Euler: joint torques (n,) and the spatial force that the
    ground transmits to the robot, ``[n; f]`` in the ground frame about its origin.

    ``fext`` (per body, or ``None``): the environment's spatial force on each body, in
    its body frame; ``fext_ground``: the one on the links fixed to the ground, in the
    ground frame; ``base`` (12,): the ground frame's twist and acceleration minus
    gravity when it moves (``None``: at rest).
    """
    nb = len(bodies.parent)
    v, a, f = [None] * nb, [None] * nb, [None] * nb
    v0, a0 = _ground_motion(robot, base)
    for k in range(nb):
        p, i = bodies.parent[k], bodies.dof[k]
        vp = v0 if p < 0 else v[p]
        ap = a0 if p < 0 else a[p]
        Ib = ca.DM(pack(bodies.inertia[k]))
        extra = [] if i < 0 else [dq[i], ddq[i]]
        v[k], a[k], f[k] = X[k].call("rnea", vp, ap, Ib, *extra)
        if fext is not None and fext[k] is not None:
            f[k] = f[k] - fext[k]
    tau = [None] * bodies.n
    Ig = ca.DM(bodies.ground_inertia)
    f_root = ca.SX(Ig @ a0)
    if base is not None:
        f_root = f_root + cross_force(v0, Ig @ v0)
    if fext_ground is not None:
        f_root = f_root - fext_ground
    for k in reversed(range(nb)):
        i, p = bodies.dof[k], bodies.parent[k]
        if i >= 0:
            tau[i] = f[k][bodies.axis(k)]
        if p < 0:
            f_root = f_root + X[k].force(f[k])
        else:
            f[p] = f[p] + X[k].force(f[k])
    return ca.vertcat(*tau), f_root


def crba(robot: Robot, bodies: Bodies, X):
    """Composite-rigid-body algorithm: the joint-space inertia matrix H (n×n)."""
    n, nb = bodies.n, len(bodies.parent)
    Ic = [ca.SX(ca.DM(pack(I))) for I in bodies.inertia]
    for k in reversed(range(nb)):
        p = bodies.parent[k]
        if p >= 0:
            Ic[p] = Ic[p] + X[k].inertia(Ic[k])
    entries = {}
    for k in range(nb):
        i = bodies.dof[k]
        if i < 0:
            continue
        ax = bodies.axis(k)
        F = Ic[k][[PACKED[r, ax] for r in range(6)]]
        entries[i, i] = F[ax]
        j = k
        while bodies.parent[j] >= 0:
            F = X[j].force(F)
            j = bodies.parent[j]
            jj = bodies.dof[j]
            if jj >= 0:
                entries[i, jj] = entries[jj, i] = F[bodies.axis(j)]
    zero = ca.SX(0)
    return ca.vertcat(*[ca.horzcat(*[entries.get((i, k), zero) for k in range(n)])
                        for i in range(n)])


def aba(robot: Robot, bodies: Bodies, X, q, dq, tau, armature, fext=None, base=None):
    """Articulated-body algorithm: ddq (n,) for joint torques ``tau`` with ``armature``
    (``fext`` and ``base`` as in :func:`rnea`; forces on the ground-fixed links do not
    move it)."""
    nb, n = len(bodies.parent), bodies.n
    v, c, IA, pA = [None] * nb, [None] * nb, [None] * nb, [None] * nb
    v0, a0 = _ground_motion(robot, base)
    for k in range(nb):
        p, i = bodies.parent[k], bodies.dof[k]
        vp = v0 if p < 0 else v[p]
        Ib = ca.DM(pack(bodies.inertia[k]))
        v[k], c[k], pA[k] = X[k].call("velocity", vp, Ib, *([] if i < 0 else [dq[i]]))
        IA[k] = ca.SX(Ib)
        if fext is not None and fext[k] is not None:
            pA[k] = pA[k] - fext[k]
    U, Dinv, uu = [None] * nb, [None] * nb, [None] * nb
    for k in reversed(range(nb)):
        i = bodies.dof[k]
        if i >= 0:
            sl = "_slide" if bodies.axis(k) == 5 else ""
            if _is_zero(armature[i]):
                U[k], Dinv[k], uu[k], Ia, pa = _template("articulate0" + sl)(
                    IA[k], pA[k], c[k], tau[i])
            else:
                U[k], Dinv[k], uu[k], Ia, pa = _template("articulate" + sl)(
                    IA[k], pA[k], c[k], tau[i], armature[i])
        else:
            Ia, pa = IA[k], pA[k]
        p = bodies.parent[k]
        if p >= 0:
            IA[p] = IA[p] + X[k].inertia(Ia)
            pA[p] = pA[p] + X[k].force(pa)
    a = [None] * nb
    ddq = [None] * n
    for k in range(nb):
        p, i = bodies.parent[k], bodies.dof[k]
        ap = a0 if p < 0 else a[p]
        if i >= 0:
            a[k], ddq[i] = X[k].call("accel", ap, c[k], U[k], uu[k], Dinv[k])
        else:
            a[k] = X[k].motion(ap) + c[k]
    return ca.vertcat(*ddq)


def _wrench_on_platform(f_root):
    """(F, M) on the platform from the spatial force ``[n; f]`` the ground gives the robot."""
    return ca.vertcat(-f_root[3:6], -f_root[0:3])
