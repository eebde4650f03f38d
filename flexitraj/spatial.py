"""Spatial (6D) vector algebra in Featherstone's convention, for CasADi SX and numpy.

Motion vectors are ``[omega; v]`` and force vectors ``[n; f]``, both expressed in
a body frame at its origin. ``X = xlt(R, p)`` is the Plücker transform of motion
vectors from a parent frame to a child frame whose orientation and origin in
parent coordinates are ``R`` (3×3) and ``p`` (3,). Forces map back with ``X.T``.
"""
from __future__ import annotations

import casadi as ca
import numpy as np


def skew(v):
    """The 3×3 cross-product matrix of a 3-vector (SX or DM)."""
    return ca.vertcat(ca.horzcat(0, -v[2], v[1]),
                      ca.horzcat(v[2], 0, -v[0]),
                      ca.horzcat(-v[1], v[0], 0))


def xlt(R, p):
    """Plücker motion transform parent -> child, (6, 6)."""
    E = R.T
    Z = ca.DM.zeros(3, 3) if isinstance(E, ca.DM) else ca.SX.zeros(3, 3)
    return ca.vertcat(ca.horzcat(E, Z), ca.horzcat(-E @ skew(p), E))


def crm(v):
    """Motion cross product operator ``v×`` (6, 6)."""
    w, u = skew(v[0:3]), skew(v[3:6])
    Z = ca.SX.zeros(3, 3)
    return ca.vertcat(ca.horzcat(w, Z), ca.horzcat(u, w))


def crf(v):
    """Force cross product operator ``v×*`` = ``-crm(v).T`` (6, 6)."""
    return -crm(v).T


def inertia(mass: float, com: np.ndarray, inertia_com: np.ndarray) -> np.ndarray:
    """Spatial inertia (6, 6) about a frame origin from mass, CoM and CoM inertia."""
    c = np.asarray(com, dtype=float)
    cx = np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
    out = np.zeros((6, 6))
    out[:3, :3] = inertia_com + mass * cx @ cx.T
    out[:3, 3:] = mass * cx
    out[3:, :3] = mass * cx.T
    out[3:, 3:] = mass * np.eye(3)
    return out


def force_to_body(R, p, force_world, moment_world_about_origin):
    """A wrench given in the ground frame (moment about the ground origin) expressed as
    a spatial force in a body frame whose world pose is ``(R, p)``."""
    n_b = R.T @ (moment_world_about_origin - ca.cross(p, force_world))
    f_b = R.T @ force_world
    return ca.vertcat(n_b, f_b)
