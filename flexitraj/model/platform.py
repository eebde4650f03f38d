"""The motion of the support frame: :class:`PlatformMotion`, the numbers the model's
``base`` input takes.

The model's ground frame is the platform's frame ``P``: the stance sole stands on it,
and the recursions run in it (:mod:`flexitraj.model.algorithms`). A platform that moves
enters them through the base input (12,) of a model built with ``platform=True``::

    base = (omega, v, alpha_w, alpha_v)      # in P's coordinates
    omega    angular velocity of P [rad/s]
    v        velocity of P's origin [m/s]
    alpha    spatial acceleration of P minus gravity: (d omega/dt, dv/dt - R^T g)

with ``R`` the orientation of ``P`` in the world and ``dv/dt`` the derivative of the
P-coordinates ``v = R^T do/dt`` (``o`` the origin's world position): the body-coordinate
twist and its derivative, Featherstone's spatial quantities of a moving base, with
gravity as a fictitious uniform acceleration. The fixed floor is
:func:`fixed_base` ``= (0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 9.81)`` under standard gravity.

A prescribed motion is given by six coordinates (:data:`PLATFORM_AXES`): translations
``s = (surge, sway, heave)`` of the pivot and rotations ``R = Rz(yaw) Ry(pitch)
Rx(roll)`` about the pivot ``c`` (a point of P), so that a point ``x`` of P is at
``s + c + R (x - c)`` in the world.
"""
from __future__ import annotations

import numpy as np

from flexitraj.description.types import DEFAULT_GRAVITY, PLATFORM_AXES, Platform

def fixed_base(gravity=DEFAULT_GRAVITY) -> np.ndarray:
    """The base input (12,) of an immobile floor: zero twist, acceleration ``-g`` (the
    one home of the floor at rest as a base input)."""
    return np.r_[np.zeros(9), -np.asarray(gravity, float)]


def _rot(a, axis: int):
    """Rotations (..., 3, 3) by the angles ``a`` (...) about the coordinate axis ``axis``
    (0: x, 1: y, 2: z)."""
    c, s = np.cos(a), np.sin(a)
    i, k = [n for n in range(3) if n != axis]          # the plane turned, right-handed
    if axis == 1:
        i, k = k, i
    R = np.zeros(np.shape(a) + (3, 3))
    R[..., axis, axis] = 1.0
    R[..., i, i], R[..., i, k], R[..., k, i], R[..., k, k] = c, -s, s, c
    return R


def _rx(a):
    return _rot(a, 0)


def _ry(a):
    return _rot(a, 1)


def _rz(a):
    return _rot(a, 2)


def _hat(w):
    W = np.zeros(np.shape(w)[:-1] + (3, 3))
    W[..., 0, 1], W[..., 0, 2] = -w[..., 2], w[..., 1]
    W[..., 1, 0], W[..., 1, 2] = w[..., 2], -w[..., 0]
    W[..., 2, 0], W[..., 2, 1] = -w[..., 1], w[..., 0]
    return W


def _mv(R, x):
    return np.einsum("...ij,...j->...i", R, x)


def _mtv(R, x):
    return np.einsum("...ji,...j->...i", R, x)


class PlatformMotion:
    """The prescribed motion of a :class:`~flexitraj.description.types.Platform`.

    Parameters
    ----------
    platform : Platform
        Sines per coordinate, or samples interpolated by a C² cubic spline (a time
        beyond the samples is refused with a ValueError).
    gravity : array_like (3,)
        The world's gravity [m/s²].
    """

    def __init__(self, platform: Platform, gravity=DEFAULT_GRAVITY):
        self.platform = platform
        self.gravity = np.asarray(gravity, float)
        self.pivot = np.asarray(platform.pivot, float)
        self._spline = None
        if platform.samples is not None:
            from scipy.interpolate import CubicSpline
            S = np.asarray(platform.samples, float)
            self._spline = CubicSpline(S[:, 0], S[:, 1:], axis=0, bc_type="not-a-knot")

    @property
    def moving(self) -> bool:
        """The support moves."""
        return self.platform.moving

    def coordinates(self, t, order: int = 0) -> np.ndarray:
        """The ``order``-th time derivative (0 … 3) of the six coordinates
        (:data:`PLATFORM_AXES`) at times ``t`` (m,) [s]: (m, 6) [m, rad per s^order]."""
        t = np.atleast_1d(np.asarray(t, float))
        out = np.zeros((t.size, len(PLATFORM_AXES)))
        if not self.moving:
            return out
        if self._spline is not None:
            t0, t1 = self._spline.x[0], self._spline.x[-1]
            if t.size and (t.min() < t0 - 1e-9 or t.max() > t1 + 1e-9):
                raise ValueError(f"the platform's samples ({self.platform.samples_file}) cover "
                                 f"t = {t0:g} … {t1:g} s, not t = {t.min():g} … {t.max():g} s")
            return self._spline(t, order) if order else self._spline(t)
        for axis, sines in self.platform.sines:
            k = PLATFORM_AXES.index(axis)
            for s in sines:
                w = 2 * np.pi * s.frequency
                ph = w * t + s.phase
                out[:, k] += s.amplitude * w ** order * (np.sin, np.cos, lambda x: -np.sin(x),
                                                         lambda x: -np.cos(x))[order](ph)
        return out

    def pose(self, t) -> tuple[np.ndarray, np.ndarray]:
        """``R`` (m, 3, 3) and ``o`` (m, 3): the orientation and the origin of the platform
        frame in the world at times ``t`` (m,) [s]."""
        c = self.coordinates(t)
        R = _rz(c[:, 5]) @ _ry(c[:, 4]) @ _rx(c[:, 3])
        o = c[:, 0:3] + self.pivot - _mv(R, np.broadcast_to(self.pivot, c[:, 0:3].shape))
        return R, o

    def base(self, t) -> np.ndarray:
        """The model's base input (m, 12) at times ``t`` (m,) [s] (module docstring)."""
        t = np.atleast_1d(np.asarray(t, float))
        if not self.moving:
            return np.tile(fixed_base(self.gravity), (t.size, 1))
        c, dc, ddc = (self.coordinates(t, k) for k in range(3))
        ex, ey, ez = np.eye(3)
        phi, th, psi = c[:, 3], c[:, 4], c[:, 5]
        dphi, dth, dpsi = dc[:, 3], dc[:, 4], dc[:, 5]
        Rx, Ry, Rz = _rx(phi), _ry(th), _rz(psi)
        R = Rz @ Ry @ Rx
        RxT = np.swapaxes(Rx, -1, -2)
        RxyT = RxT @ np.swapaxes(Ry, -1, -2)
        # body angular velocity: e_x dphi + Rx^T e_y dth + Rx^T Ry^T e_z dpsi
        w = (ex * dphi[:, None] + _mv(RxT, np.broadcast_to(ey, c[:, :3].shape)) * dth[:, None]
             + _mv(RxyT, np.broadcast_to(ez, c[:, :3].shape)) * dpsi[:, None])
        dRxT = -dphi[:, None, None] * (_hat(np.broadcast_to(ex, c[:, :3].shape)) @ RxT)
        dRxyT = dRxT @ np.swapaxes(Ry, -1, -2) - dth[:, None, None] * (
            RxT @ _hat(np.broadcast_to(ey, c[:, :3].shape)) @ np.swapaxes(Ry, -1, -2))
        ddphi, ddth, ddpsi = ddc[:, 3], ddc[:, 4], ddc[:, 5]
        E = (lambda A, e: _mv(A, np.broadcast_to(e, c[:, :3].shape)))
        dw = (ex * ddphi[:, None] + E(RxT, ey) * ddth[:, None] + E(dRxT, ey) * dth[:, None]
              + E(RxyT, ez) * ddpsi[:, None] + E(dRxyT, ez) * dpsi[:, None])
        piv = np.broadcast_to(self.pivot, w.shape)
        RTds = _mtv(R, dc[:, 0:3])
        v = RTds - np.cross(w, piv)
        dv = _mtv(R, ddc[:, 0:3]) - np.cross(w, RTds) - np.cross(dw, piv)
        g = _mtv(R, np.broadcast_to(self.gravity, w.shape))
        return np.hstack([w, v, dw, dv - g])

    def base_rate(self, t, h: float = 1e-5) -> np.ndarray:
        """The time derivative (m, 12) of :meth:`base` at ``t`` (m,) [s] (central
        differences of step ``h`` [s]; the motion is smooth)."""
        t = np.atleast_1d(np.asarray(t, float))
        if not self.moving:
            return np.zeros((t.size, 12))
        return (self.base(t + h) - self.base(t - h)) / (2 * h)


def platform_motion(platform: Platform | None, gravity=DEFAULT_GRAVITY) -> PlatformMotion | None:
    """The :class:`PlatformMotion` of a moving ``platform``; ``None`` for the fixed floor."""
    if platform is None or not platform.moving:
        return None
    return PlatformMotion(platform, gravity)
