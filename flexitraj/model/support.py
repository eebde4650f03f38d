"""An elastic platform: a deck on springs that the robot stands on and moves.

``[platform] kind = "elastic"`` adds the deck's coordinates to the robot's description as
LE joints (:attr:`flexitraj.description.types.Joint.support`): each one of the six
coordinates of :data:`~flexitraj.description.types.PLATFORM_AXES` held by a spring,
``P + Bxi dq + C (q - q_rest) = 0`` as for any passive elastic joint. The coordinates
place the deck frame ``P`` in the world as a prescribed motion does
(:mod:`flexitraj.model.platform`): translations ``s`` and rotations
``R = Rz(yaw) Ry(pitch) Rx(roll)`` about the pivot ``c``, a point ``x`` of ``P`` at
``s + c + R (x - c)``.

The robot's recursions run in ``P`` with ``P``'s motion as their base input (12,): its
twist and its acceleration minus gravity, in ``P``'s coordinates, here functions of the
deck's coordinates, velocities and accelerations (:func:`deck_base`, by casadi's
derivatives of the pose, an independent route from the closed form of
:meth:`flexitraj.model.platform.PlatformMotion.base`). The deck's own generalized
forces (:func:`deck_load`) come from its Lagrangian: a rigid body of mass ``m``, centre
of mass ``com`` and inertia ``I`` (about the centre of mass, ``P``'s axes) under gravity,
and the robot's wrench on it, whose virtual work is ``W · J dc`` with ``J`` the
Jacobian of ``P``'s twist. :func:`flexitraj.model.dynamics.build_model` assembles them:
the load torques of the robot's joints and the deck's coordinates, and the forward
dynamics of both, coupled.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from flexitraj.description.platform import deck_body
from flexitraj.description.types import PLATFORM_AXES, Robot
from flexitraj.model.algorithms import _wrench_on_platform, aba, rnea


def _rx(a):
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s), ca.horzcat(0, s, c))


def _ry(a):
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, 0, s), ca.horzcat(0, 1, 0), ca.horzcat(-s, 0, c))


def _rz(a):
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def deck_pose(c, pivot):
    """``R`` (3, 3) and ``o`` (3,): the deck frame's orientation and origin in the world
    for the six coordinates ``c`` (6,; casadi) and the pivot (3,) [m]."""
    R = _rz(c[5]) @ _ry(c[4]) @ _rx(c[3])
    piv = ca.DM(np.asarray(pivot, float))
    return R, c[0:3] + piv - R @ piv


def deck_base(c, dc, ddc, pivot, gravity):
    """The base input (12,) of the robot's recursions and the twist Jacobian (6, 6).

    Parameters
    ----------
    c, dc, ddc : casadi (6,)
        The deck's coordinates (:data:`PLATFORM_AXES`) and their first and second time
        derivatives [m, rad, per s, per s²].
    pivot : array_like (3,)
        [m] in ``P``.
    gravity : array_like (3,)
        The world's gravity [m/s²].

    Returns
    -------
    base : casadi (12,)
        ``(omega, v, d omega/dt, dv/dt - R^T g)`` in ``P``'s coordinates
        (:mod:`flexitraj.model.platform`).
    J : casadi (6, 6)
        ``(omega, v) = J dc``.
    """
    if not all(ca.SX(v).is_symbolic() for v in (c, dc, ddc)):
        cs, dcs, ddcs = (ca.SX.sym(nm, 6) for nm in ("c", "dc", "ddc"))
        f = ca.Function("deck_base", [cs, dcs, ddcs], list(deck_base(cs, dcs, ddcs, pivot,
                                                                         gravity)))
        return tuple(f(c, dc, ddc))
    R, o = deck_pose(c, pivot)
    Rv = ca.reshape(R, 9, 1)
    dR = ca.reshape(ca.jtimes(Rv, c, dc), 3, 3)
    W = R.T @ dR                                   # body angular velocity, skew
    w = ca.vertcat(W[2, 1], W[0, 2], W[1, 0])
    v = R.T @ ca.jtimes(o, c, dc)
    tw = ca.vertcat(w, v)
    dtw = ca.jtimes(tw, c, dc) + ca.jtimes(tw, dc, ddc)
    g = R.T @ ca.DM(np.asarray(gravity, float))
    base = ca.vertcat(tw, dtw[0:3], dtw[3:6] - g)
    return base, ca.jacobian(tw, dc)


def deck_load(c, dc, ddc, *, pivot, gravity, mass, com, inertia, wrench):
    """The deck's generalized forces (6,): what its six coordinates need, beyond the
    robot's push, to move as ``c, dc, ddc``.

    ``M(c) ddc + (Coriolis) + dV/dc - J^T (M_r; F_r)``: Lagrange's equations of the
    deck (mass [kg], com (3,) [m] in ``P``, inertia (3, 3) [kg m²] about the com, ``P``'s
    axes) under ``gravity`` (3,), less the virtual work of the robot's ``wrench`` on the
    deck ``(F_r, M_r)`` (6,: force [N], moment about ``P``'s origin [N m], ``P``'s axes).
    """
    if not all(ca.SX(v).is_symbolic() for v in (c, dc, ddc, wrench)):
        cs, dcs, ddcs, ws = (ca.SX.sym(nm, 6) for nm in ("c", "dc", "ddc", "w"))
        f = ca.Function("deck_load", [cs, dcs, ddcs, ws], [deck_load(
            cs, dcs, ddcs, pivot=pivot, gravity=gravity, mass=mass, com=com, inertia=inertia,
            wrench=ws)])
        return f(c, dc, ddc, wrench)
    R, o = deck_pose(c, pivot)
    x = o + R @ ca.DM(np.asarray(com, float))
    vx = ca.jtimes(x, c, dc)
    base, J = deck_base(c, dc, ddc, pivot, gravity)
    w = base[0:3]
    T = 0.5 * mass * ca.dot(vx, vx) + 0.5 * ca.dot(w, ca.DM(np.asarray(inertia, float)) @ w)
    V = -mass * ca.dot(ca.DM(np.asarray(gravity, float)), x)
    dTdv = ca.gradient(T, dc)
    lag = (ca.jtimes(dTdv, dc, ddc) + ca.jtimes(dTdv, c, dc) - ca.gradient(T, c)
           + ca.gradient(V, c))
    return lag - J.T @ ca.vertcat(wrench[3:6], wrench[0:3])


def deck_coordinates(robot: Robot, q_support, *, rate: bool = False):
    """The deck's six coordinates (casadi (6,)) from the model's support coordinates
    ``q_support`` (the non-LR support joints, in order): an LR support joint at its
    ``q_locked``, an axis without a joint at 0; with ``rate``, their time derivatives
    (0 on both)."""
    out = [ca.SX(0.0)] * len(PLATFORM_AXES)
    i = 0
    for j in robot.support_joints:
        k = PLATFORM_AXES.index(j.support)
        if j.type == "LR":
            out[k] = ca.SX(0.0 if rate else float(j.q_locked))
        else:
            out[k] = q_support[i]
            i += 1
    return ca.vertcat(*out)


class Deck:
    """The elastic deck inside :func:`flexitraj.model.dynamics.build_model`: the base
    input of the robot's recursions from the deck's coordinates, the loads of both, the
    coupled forward dynamics and the potential energy in the world.

    ``qs, dqs, ddqs``: the model's support coordinates (SX, the non-LR support joints).
    """

    def __init__(self, robot: Robot, qs, dqs, ddqs):
        self.robot = robot
        self.core = robot.without_support()
        self.mass, self.com, self.inertia, self.pivot = deck_body(robot.support_joints)
        self.gravity = np.asarray(robot.gravity, float)
        self.free = [PLATFORM_AXES.index(j.support) for j in robot.support_joints
                     if j.type != "LR"]
        self.c = deck_coordinates(robot, qs)
        self.dc = deck_coordinates(robot, dqs, rate=True)
        self.ddc = deck_coordinates(robot, ddqs, rate=True)

    def base(self, ddc=None):
        """The robot's base input (12,) at the deck's accelerations ``ddc`` (6,; the
        model's by default)."""
        return deck_base(self.c, self.dc, self.ddc if ddc is None else ddc, self.pivot,
                         self.gravity)[0]

    def _load(self, ddc, wrench):
        Q = deck_load(self.c, self.dc, ddc, pivot=self.pivot, gravity=self.gravity,
                      mass=self.mass, com=self.com, inertia=self.inertia, wrench=wrench)
        return ca.vertcat(*[Q[k] for k in self.free])

    def loads(self, bodies, X, qc, dqc, ddqc, fext, fext_ground):
        """``(P, wrench)``: the load torques (n,) of the robot's coordinates then the
        deck's, and the robot's wrench on the deck (6,: force, moment about ``P``'s origin,
        ``P``'s axes)."""
        tau, f_root = rnea(self.core, bodies, X, qc, dqc, ddqc, fext, fext_ground,
                           base=self.base())
        w = _wrench_on_platform(f_root)
        return ca.vertcat(tau, self._load(self.ddc, w)), w

    def forward(self, bodies, X, qc, dqc, tau, armature, fext, fext_ground):
        """The accelerations (n,) of the robot's coordinates and the deck's under the
        joint torques ``tau`` (n,; the deck's springs on its rows).

        The robot's ABA on the deck's base and the robot's wrench are affine in the
        deck's accelerations ``a``: the deck's rows ``load(a) = tau_deck`` are solved for
        ``a`` exactly (their Jacobian in ``a``, a small dense system), then substituted.
        """
        nc = sum(1 for j in self.core.joints if j.type != "LR")
        a = ca.SX.sym("a_deck", len(self.free))
        ddc = [ca.SX(0.0)] * len(PLATFORM_AXES)
        for i, k in enumerate(self.free):
            ddc[k] = a[i]
        ddc = ca.vertcat(*ddc)
        base = self.base(ddc)
        ddqc = aba(self.core, bodies, X, qc, dqc, tau[:nc], list(armature[:nc]), fext,
                   base=base)
        _, f_root = rnea(self.core, bodies, X, qc, dqc, ddqc, fext, fext_ground, base=base)
        r = self._load(ddc, _wrench_on_platform(f_root)) - tau[nc:]
        A = ca.jacobian(r, a)
        r0 = ca.substitute(r, a, ca.SX.zeros(a.shape[0]))
        sol = -ca.solve(A, r0)
        return ca.substitute(ca.vertcat(ddqc, a), a, sol)

    def potential(self, core: Robot, coms) -> ca.SX:
        """Gravity's potential energy [J] of the robot's links (centres of mass ``coms``
        in ``P``, ``core``'s joints) and of the deck, in the world."""
        R, o = deck_pose(self.c, self.pivot)
        g = ca.DM(self.gravity)
        pot = -self.mass * ca.dot(g, o + R @ ca.DM(self.com))
        for j, c in zip(core.joints, coms):
            pot = pot - j.mass * ca.dot(g, o + R @ c)
        return pot
