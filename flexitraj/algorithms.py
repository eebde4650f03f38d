"""Free algorithms over the fixed-base tree (Featherstone): RNEA, CRBA, ABA.

Symbolic (casadi SX) recursions over the bodies of a :class:`Bodies` tree rooted at the
ground (the stance-foot platform), in the body frames ``B_k`` of
:mod:`flexitraj.kinematics`. They know nothing of joint types: :mod:`flexitraj.dynamics`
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

from .description import Robot
from .kinematics import Tree, clean_constant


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
    host_pose : tuple of ndarray
        Per file joint: the constant pose (4, 4) of its body frame ``B_k`` in its host's
        body frame (the identity for a joint that is itself a body).
    ground_inertia : ndarray
        Composite spatial inertia (6, 6) of the links fixed to the ground, in the ground
        frame about its origin.
    """

    parent: tuple[int, ...]
    dof: tuple[int, ...]
    joint: tuple[int, ...]
    rotation: tuple[np.ndarray, ...]
    offset: tuple[np.ndarray, ...]
    theta0: tuple[float, ...]
    inertia: tuple[np.ndarray, ...]
    host: tuple[int, ...]
    host_pose: tuple[np.ndarray, ...]
    ground_inertia: np.ndarray

    @property
    def n(self) -> int:
        """Number of joint coordinates."""
        return sum(1 for d in self.dof if d >= 0)


def _rz4(th: float) -> np.ndarray:
    c, s = np.cos(th), np.sin(th)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def _xlt_np(T: np.ndarray) -> np.ndarray:
    """Plücker motion transform (6, 6) from a frame to the frame of pose ``T`` (4, 4) in it."""
    E, p = T[:3, :3].T, T[:3, 3]
    px = np.array([[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]])
    X = np.zeros((6, 6))
    X[:3, :3] = E
    X[3:, 3:] = E
    X[3:, :3] = -E @ px
    return X


def _link_inertia(joint) -> np.ndarray:
    """Spatial inertia (6, 6) of a joint's link in its body frame ``B_k``."""
    from .spatial import inertia
    L = joint.link
    RL, pL = L[:3, :3], L[:3, 3]
    return inertia(joint.mass, RL @ joint.com + pL, RL @ joint.inertia @ RL.T)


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
    parent, dof, joint, rot, off, th0, inertia = [], [], [], [], [], [], []
    ground = np.zeros((6, 6))
    for k in tree.order:
        j, p = robot.joints[k], tree.parent[k]
        hp, Gp = (-1, np.eye(4)) if p < 0 else (host[p], pose[p])
        Lp = np.eye(4) if p < 0 else robot.joints[p].link
        C = Gp @ Lp @ j.origin                    # joint frame (before Rz) in the host's frame
        locked = tree.dof[k] < 0
        if locked and reduce:
            host[k], pose[k] = hp, C @ _rz4(j.q_locked + j.dh.theta0)
        else:
            if locked:
                C = C @ _rz4(j.q_locked + j.dh.theta0)
            host[k], pose[k] = len(parent), np.eye(4)
            parent.append(hp)
            dof.append(tree.dof[k])
            joint.append(k)
            rot.append(clean_constant(C[:3, :3]))
            off.append(clean_constant(C[:3, 3]))
            th0.append(0.0 if locked else float(j.dh.theta0))
            inertia.append(np.zeros((6, 6)))
        X = _xlt_np(pose[k])
        Ik = X.T @ _link_inertia(j) @ X
        if host[k] < 0:
            ground += Ik
        else:
            inertia[host[k]] = inertia[host[k]] + Ik
    inertia = [clean_constant(0.5 * (I + I.T)) for I in inertia]
    return Bodies(parent=tuple(parent), dof=tuple(dof), joint=tuple(joint), rotation=tuple(rot),
                  offset=tuple(off), theta0=tuple(th0), inertia=tuple(inertia),
                  host=tuple(host), host_pose=tuple(pose), ground_inertia=ground)


# --------------------------------------------------------- Plücker-structured algebra
def _cross(a, b):
    return ca.vertcat(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                      a[0] * b[1] - a[1] * b[0])


def _skew(r):
    return ca.vertcat(ca.horzcat(0, -r[2], r[1]), ca.horzcat(r[2], 0, -r[0]),
                      ca.horzcat(-r[1], r[0], 0))


def _sym(M):
    """``M`` (n, n) with its lower triangle taken from the upper one (only the upper
    entries' expressions enter a Function)."""
    n = M.shape[0]
    out = ca.SX(n, n)
    for i in range(n):
        for k in range(i, n):
            out[i, k] = M[i, k]
            if k != i:
                out[k, i] = M[i, k]
    return out


def _blocks(I):
    return I[0:3, 0:3], I[0:3, 3:6], I[3:6, 3:6]


def _join(A, B, M):
    return _sym(ca.vertcat(ca.horzcat(A, B), ca.horzcat(B.T, M)))


class JointTransform:
    """The Plücker transform ``X`` (parent body frame -> body frame) of one body:
    ``X = rot_z(theta) · xlt(R, r)``, the constant ``R`` (3, 3), ``r`` (3,) and, for a
    moving joint, the rotation by ``theta`` about z (its cosine and sine, SX).

    ``motion(m) = X m``, ``force(f) = X.T f`` and ``inertia(I) = X.T I X`` (``I``
    symmetric 6×6) work on 3×3 blocks; constants 0 and ±1 of ``R`` and ``r`` vanish
    from the expressions.
    """

    __slots__ = ("R", "r", "rx", "c", "s", "c2", "s2")

    def __init__(self, R: np.ndarray, r: np.ndarray, c=None, s=None):
        self.R, self.r = ca.DM(R), ca.DM(r)
        self.rx = _skew(self.r)
        self.c, self.s = c, s
        if c is not None:                        # the double angle, for inertias
            self.c2, self.s2 = c * c - s * s, 2 * c * s

    def _rz_t(self, x):                          # Rz.T x
        c, s = self.c, self.s
        return ca.vertcat(c * x[0] + s * x[1], c * x[1] - s * x[0], x[2])

    def _rz(self, x):                            # Rz x
        c, s = self.c, self.s
        return ca.vertcat(c * x[0] - s * x[1], s * x[0] + c * x[1], x[2])

    def _rz_block(self, B, symmetric: bool):
        """``Rz B Rz.T`` for a 3×3 block: its xy part as a mean, a symmetric traceless
        part that turns by the double angle and an antisymmetric part that does not."""
        c2, s2 = self.c2, self.s2
        m = 0.5 * (B[0, 0] + B[1, 1])
        d = 0.5 * (B[0, 0] - B[1, 1])
        o = B[0, 1] if symmetric else 0.5 * (B[0, 1] + B[1, 0])
        t = c2 * d - s2 * o
        u = s2 * d + c2 * o
        z = self._rz(B[:, 2])
        out = ca.SX(3, 3)
        out[0, 0], out[1, 1], out[2, 2] = m + t, m - t, B[2, 2]
        out[0, 2], out[1, 2] = z[0], z[1]
        if symmetric:
            out[0, 1] = out[1, 0] = u
            out[2, 0], out[2, 1] = z[0], z[1]
        else:
            w = 0.5 * (B[0, 1] - B[1, 0])
            out[0, 1], out[1, 0] = u + w, u - w
            zr = self._rz(B[2, :].T)
            out[2, 0], out[2, 1] = zr[0], zr[1]
        return out

    def motion(self, m):
        """``X m`` for a motion vector ``m = [w; v]`` (6,) of the parent frame."""
        w, v = m[0:3], m[3:6]
        Rt = self.R.T
        w1, v1 = Rt @ w, Rt @ (v - self.rx @ w)
        if self.c is not None:
            w1, v1 = self._rz_t(w1), self._rz_t(v1)
        return ca.vertcat(w1, v1)

    def force(self, f):
        """``X.T f`` for a force ``f = [n; f]`` (6,) of the body frame (-> parent frame)."""
        n, fl = f[0:3], f[3:6]
        if self.c is not None:
            n, fl = self._rz(n), self._rz(fl)
        f0 = self.R @ fl
        return ca.vertcat(self.R @ n + self.rx @ f0, f0)

    def inertia(self, I):
        """``X.T I X`` for a symmetric spatial inertia ``I`` (6, 6) of the body frame."""
        A, B, M = _blocks(I)
        if self.c is not None:
            A, B, M = self._rz_block(A, True), self._rz_block(B, False), self._rz_block(M, True)
        R = self.R
        A, B, M = _sym(R @ A @ R.T), R @ B @ R.T, _sym(R @ M @ R.T)
        rx = self.rx
        P = B @ rx
        rM = rx @ M
        return _join(A - P - P.T - rM @ rx, B + rM, M)


def joint_transforms(bodies: Bodies, q) -> list[JointTransform]:
    """The transform of every body (body order) at the coordinates ``q`` (SX)."""
    out = []
    for k, i in enumerate(bodies.dof):
        if i < 0:
            out.append(JointTransform(bodies.rotation[k], bodies.offset[k]))
        else:
            th = q[i] + bodies.theta0[k] if bodies.theta0[k] else q[i]
            out.append(JointTransform(bodies.rotation[k], bodies.offset[k],
                                      ca.cos(th), ca.sin(th)))
    return out


def _is_zero(x) -> bool:
    """``x`` is the number 0 (not an expression)."""
    return isinstance(x, (int, float)) and x == 0


def _ground_accel(robot: Robot):
    return ca.vertcat(ca.DM.zeros(3), -ca.DM(robot.gravity))


def _joint_velocity_product(v, dq):
    """``v × (S dq)`` for the joint axis ``S = e_z`` of the angular part, (6,)."""
    return ca.vertcat(v[1] * dq, -v[0] * dq, 0, v[4] * dq, -v[3] * dq, 0)


def _cross_force(v, h):
    """``v ×* h`` (6,): the force cross product of a motion ``v`` and a force ``h``."""
    return ca.vertcat(_cross(v[0:3], h[0:3]) + _cross(v[3:6], h[3:6]), _cross(v[0:3], h[3:6]))


def _with_axis(m, x):
    """``m + S x`` for the joint axis ``S = e_z`` (angular)."""
    return ca.vertcat(m[0], m[1], m[2] + x, m[3], m[4], m[5])


def rnea(robot: Robot, bodies: Bodies, X, q, dq, ddq, fext=None, fext_ground=None):
    """Recursive Newton–Euler: joint torques (n,) and the spatial force that the
    ground transmits to the robot, ``[n; f]`` in the ground frame about its origin.

    ``fext`` (per body, or ``None``): the environment's spatial force on each body, in
    its body frame; ``fext_ground``: the one on the links fixed to the ground, in the
    ground frame.
    """
    nb = len(bodies.parent)
    v, a, f = [None] * nb, [None] * nb, [None] * nb
    a0 = _ground_accel(robot)
    for k in range(nb):
        p, i = bodies.parent[k], bodies.dof[k]
        vp = ca.SX.zeros(6) if p < 0 else v[p]
        ap = a0 if p < 0 else a[p]
        if i < 0:
            v[k], a[k] = X[k].motion(vp), X[k].motion(ap)
        else:
            v[k] = _with_axis(X[k].motion(vp), dq[i])
            a[k] = _with_axis(X[k].motion(ap) + _joint_velocity_product(v[k], dq[i]), ddq[i])
        I = ca.DM(bodies.inertia[k])
        f[k] = I @ a[k] + _cross_force(v[k], I @ v[k])
        if fext is not None and fext[k] is not None:
            f[k] = f[k] - fext[k]
    tau = [None] * bodies.n
    f_root = ca.SX(ca.DM(bodies.ground_inertia) @ a0)
    if fext_ground is not None:
        f_root = f_root - fext_ground
    for k in reversed(range(nb)):
        i, p = bodies.dof[k], bodies.parent[k]
        if i >= 0:
            tau[i] = f[k][2]
        if p < 0:
            f_root = f_root + X[k].force(f[k])
        else:
            f[p] = f[p] + X[k].force(f[k])
    return ca.vertcat(*tau), f_root


def crba(robot: Robot, bodies: Bodies, X):
    """Composite-rigid-body algorithm: the joint-space inertia matrix H (n×n)."""
    n, nb = bodies.n, len(bodies.parent)
    Ic = [ca.SX(ca.DM(I)) for I in bodies.inertia]
    for k in reversed(range(nb)):
        p = bodies.parent[k]
        if p >= 0:
            Ic[p] = Ic[p] + X[k].inertia(Ic[k])
    H = ca.SX.zeros(n, n)
    for k in range(nb):
        i = bodies.dof[k]
        if i < 0:
            continue
        F = Ic[k][:, 2]
        H[i, i] = F[2]
        j = k
        while bodies.parent[j] >= 0:
            F = X[j].force(F)
            j = bodies.parent[j]
            jj = bodies.dof[j]
            if jj >= 0:
                H[i, jj] = F[2]
                H[jj, i] = F[2]
    return H


def aba(robot: Robot, bodies: Bodies, X, q, dq, tau, armature, fext=None):
    """Articulated-body algorithm: ddq (n,) for joint torques ``tau`` with ``armature``
    (``fext`` as in :func:`rnea`; forces on the ground-fixed links do not move it)."""
    nb, n = len(bodies.parent), bodies.n
    v, c, IA, pA = [None] * nb, [None] * nb, [None] * nb, [None] * nb
    for k in range(nb):
        p, i = bodies.parent[k], bodies.dof[k]
        vp = ca.SX.zeros(6) if p < 0 else v[p]
        if i < 0:
            v[k] = X[k].motion(vp)
            c[k] = ca.SX.zeros(6)
        else:
            v[k] = _with_axis(X[k].motion(vp), dq[i])
            c[k] = _joint_velocity_product(v[k], dq[i])
        I = ca.DM(bodies.inertia[k])
        IA[k] = ca.SX(I)
        pA[k] = _cross_force(v[k], I @ v[k])
        if fext is not None and fext[k] is not None:
            pA[k] = pA[k] - fext[k]
    U, Dinv, uu = [None] * nb, [None] * nb, [None] * nb
    for k in reversed(range(nb)):
        i = bodies.dof[k]
        if i >= 0:
            U[k] = IA[k][:, 2]
            D = U[k][2] + armature[i]
            Dinv[k] = 2 / (D + D)                # (1 / D would be folded into x / D)
            uu[k] = tau[i] - pA[k][2]
            W = U[k] * Dinv[k]
            Ia = _sym(IA[k] - W @ U[k].T)
            if _is_zero(armature[i]):            # then Ia S = U - U D / D = 0 exactly
                Ia[2, :] = 0
                Ia[:, 2] = 0
            pa = pA[k] + Ia @ c[k] + W * uu[k]
        else:
            Ia, pa = IA[k], pA[k]
        p = bodies.parent[k]
        if p >= 0:
            IA[p] = IA[p] + X[k].inertia(Ia)
            pA[p] = pA[p] + X[k].force(pa)
    a = [None] * nb
    ddq = [None] * n
    a0 = _ground_accel(robot)
    for k in range(nb):
        p = bodies.parent[k]
        ap = a0 if p < 0 else a[p]
        a[k] = X[k].motion(ap) + c[k]
        i = bodies.dof[k]
        if i >= 0:
            ddq[i] = (uu[k] - ca.dot(U[k], a[k])) * Dinv[k]
            a[k] = _with_axis(a[k], ddq[i])
    return ca.vertcat(*ddq)


def _wrench_on_platform(f_root):
    """(F, M) on the platform from the spatial force ``[n; f]`` the ground gives the robot."""
    return ca.vertcat(-f_root[3:6], -f_root[0:3])
