"""Spatial (6D) vector algebra in Featherstone's convention, for CasADi SX and numpy.

Motion vectors are ``[omega; v]`` and force vectors ``[n; f]``, both expressed in
a body frame at its origin. ``xlt(R, p)`` is the Plücker transform of motion vectors
from a parent frame to a child frame whose orientation and origin in parent coordinates
are ``R`` (3×3) and ``p`` (3,); forces map back with its transpose.

A joint's transform is ``X = rot_z(theta) · xlt(R, r)`` with constant ``R``, ``r``
(:func:`motion`, :func:`force`, :func:`transform_inertia` apply it on 3×3 blocks,
never as a dense 6×6 product; ``cs = (cos theta, sin theta)`` or ``None`` for a
constant transform). Symmetric 6×6 inertias travel packed as their 21 upper-triangle
entries (:func:`pack`, :func:`unpack`, :func:`packed`).
"""
from __future__ import annotations

import casadi as ca
import numpy as np


UPPER = [(i, k) for i in range(6) for k in range(i, 6)]
#: position in the packed 21-vector of each entry (i, k) of a symmetric 6×6 matrix
PACKED = {**{(i, k): m for m, (i, k) in enumerate(UPPER)},
           **{(k, i): m for m, (i, k) in enumerate(UPPER)}}


def pack(I) -> np.ndarray:
    """The 21 upper-triangle entries (row by row) of a symmetric 6×6 ``I`` (numpy)."""
    return np.array([I[i, k] for i, k in UPPER], float)


def unpack(v):
    """The symmetric 6×6 SX matrix of a packed 21-vector ``v``."""
    return ca.vertcat(*[ca.horzcat(*[v[PACKED[i, k]] for k in range(6)]) for i in range(6)])


def packed(M):
    """The packed 21-vector (SX) of the upper triangle of a 6×6 ``M``."""
    return ca.vertcat(*[M[i, k] for i, k in UPPER])


def skew(r):
    """The 3×3 cross-product matrix of a 3-vector (SX or DM)."""
    return ca.vertcat(ca.horzcat(0, -r[2], r[1]), ca.horzcat(r[2], 0, -r[0]),
                      ca.horzcat(-r[1], r[0], 0))


def rz_t(c, s, x):
    """``Rz.T x`` (3,) for the rotation about z of cosine ``c`` and sine ``s``."""
    return ca.vertcat(c * x[0] + s * x[1], c * x[1] - s * x[0], x[2])


def rz(c, s, x):
    """``Rz x`` (3,) for the rotation about z of cosine ``c`` and sine ``s``."""
    return ca.vertcat(c * x[0] - s * x[1], s * x[0] + c * x[1], x[2])


def rz_block(c, s, c2, s2, B, symmetric: bool):
    """``Rz B Rz.T`` for a 3×3 block: its xy part as a mean, a symmetric traceless part
    that turns by the double angle (cosine ``c2``, sine ``s2``) and an antisymmetric
    part that does not."""
    m = 0.5 * (B[0, 0] + B[1, 1])
    d = 0.5 * (B[0, 0] - B[1, 1])
    o = B[0, 1] if symmetric else 0.5 * (B[0, 1] + B[1, 0])
    t = c2 * d - s2 * o
    u = s2 * d + c2 * o
    z = rz(c, s, B[:, 2])
    zr = z if symmetric else rz(c, s, B[2, :].T)
    w = 0 if symmetric else 0.5 * (B[0, 1] - B[1, 0])
    return ca.vertcat(ca.horzcat(m + t, u + w, z[0]), ca.horzcat(u - w, m - t, z[1]),
                      ca.horzcat(zr[0], zr[1], B[2, 2]))


def motion(R, r, cs, m):
    """``X m`` (6,) for ``X = rot_z · xlt(R, r)`` (``cs``: cosine and sine, or None)."""
    w, v = m[0:3], m[3:6]
    w1, v1 = R.T @ w, R.T @ (v - ca.cross(r, w))
    if cs is not None:
        w1, v1 = rz_t(*cs, w1), rz_t(*cs, v1)
    return ca.vertcat(w1, v1)


def force(R, r, cs, f):
    """``X.T f`` (6,): a force of the body frame in the parent frame."""
    n, fl = f[0:3], f[3:6]
    if cs is not None:
        n, fl = rz(*cs, n), rz(*cs, fl)
    f0 = R @ fl
    return ca.vertcat(R @ n + ca.cross(r, f0), f0)


def transform_inertia(R, r, cs, I):
    """``X.T I X`` (6, 6) for a symmetric ``I`` (6, 6)."""
    A, B, M = I[0:3, 0:3], I[0:3, 3:6], I[3:6, 3:6]
    if cs is not None:
        c, s = cs
        cs2 = (c, s, c * c - s * s, 2 * c * s)
        A, B, M = rz_block(*cs2, A, True), rz_block(*cs2, B, False), rz_block(*cs2, M, True)
    A, B, M = sym3(R @ A @ R.T), R @ B @ R.T, sym3(R @ M @ R.T)
    rx = skew(r)
    P = B @ rx
    rM = rx @ M
    A = A - P - P.T - rM @ rx
    return ca.vertcat(ca.horzcat(A, B + rM), ca.horzcat((B + rM).T, M))


def sym3(M):
    """The symmetric 3×3 matrix of the upper triangle of ``M`` (the lower entries'
    expressions, equal in value, are not built into what follows)."""
    return ca.vertcat(ca.horzcat(M[0, 0], M[0, 1], M[0, 2]), ca.horzcat(M[0, 1], M[1, 1], M[1, 2]),
                      ca.horzcat(M[0, 2], M[1, 2], M[2, 2]))


def with_axis(m, x):
    """``m + S x`` for the joint axis ``S = e_z`` (angular)."""
    return ca.vertcat(m[0], m[1], m[2] + x, m[3], m[4], m[5])


def joint_velocity_product(v, dq):
    """``v × (S dq)`` (6,) for the joint axis ``S = e_z`` (angular)."""
    return ca.vertcat(v[1] * dq, -v[0] * dq, 0, v[4] * dq, -v[3] * dq, 0)


def with_slide(m, x):
    """``m + S x`` for a prismatic joint's axis ``S = e_z`` (linear)."""
    return ca.vertcat(m[0], m[1], m[2], m[3], m[4], m[5] + x)


def slide_velocity_product(v, dq):
    """``v × (S dq)`` (6,) for a prismatic joint's axis ``S = e_z`` (linear):
    ``[omega; v] × [0; e_z dq] = [0; omega × e_z dq]``."""
    return ca.vertcat(0, 0, 0, v[1] * dq, -v[0] * dq, 0)


def cross_force(v, h):
    """``v ×* h`` (6,): the force cross product of a motion ``v`` and a force ``h``."""
    return ca.vertcat(ca.cross(v[0:3], h[0:3]) + ca.cross(v[3:6], h[3:6]),
                      ca.cross(v[0:3], h[3:6]))


def xlt_pose(T: np.ndarray) -> np.ndarray:
    """Plücker motion transform (6, 6) from a frame to the frame of pose ``T`` (4, 4) in it."""
    E, p = T[:3, :3].T, T[:3, 3]
    px = np.array([[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]])
    X = np.zeros((6, 6))
    X[:3, :3] = E
    X[3:, 3:] = E
    X[3:, :3] = -E @ px
    return X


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
