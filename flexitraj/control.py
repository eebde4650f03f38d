"""The sampled joint controller of DESIGN §1 (seed eqs. 18–19).

Every ``dt`` the controller reads the motor angles and velocities and computes, per
motor (``motor_names`` order)::

    u = u° + Kp (theta° - theta) + Kv (dtheta° - dtheta)        [V]

where ``theta`` is the motor angle of an AE joint and the link angle ``q`` of an AR
joint; ``u`` is then held constant until the next sample (zero-order hold).

The same law is available on numpy arrays (:meth:`Controller.__call__`) and as a casadi
expression (:meth:`Controller.expression`, used inside the compiled closed-loop step of
:mod:`flexitraj.simulate`, where the gains are inputs so one compiled step serves every
gain setting).

:func:`sampling_margin` checks DESIGN §10's stability limit of the discrete velocity
loop, ``dt < 2 I / (Kv + B)``.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .description import Control

#: ``sampling_margin`` warns when a motor runs above this fraction of the limit.
MARGIN_WARNING = 0.9


def _gain(value, nu: int, name: str) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = np.full(nu, float(a))
    a = np.array(a.ravel(), dtype=float)
    if a.shape != (nu,):
        raise ValueError(f"{name}: expected a scalar or {nu} values (one per motor), "
                         f"got shape {np.shape(value)}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: expected finite gains, got {a.tolist()}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Controller:
    """Sampled PD-plus-feed-forward controller, one channel per motor.

    Attributes
    ----------
    dt : float
        Sampling period [s] (zero-order hold on ``u``).
    kp : ndarray, shape (nu,)
        Position gain [V/rad] per motor (``motor_names`` order).
    kv : ndarray, shape (nu,)
        Velocity gain [V s/rad] per motor.
    """

    dt: float
    kp: np.ndarray
    kv: np.ndarray

    def __post_init__(self):
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt: expected a positive sampling period, got {self.dt!r}")
        kp = np.asarray(self.kp, float)
        nu = kp.size
        object.__setattr__(self, "dt", float(self.dt))
        object.__setattr__(self, "kp", _gain(self.kp, nu, "kp"))
        object.__setattr__(self, "kv", _gain(self.kv, nu, "kv"))

    # ------------------------------------------------------------------ builders
    @classmethod
    def from_control(cls, control, gains=None) -> "Controller":
        """Build from a :class:`flexitraj.Control` (or a :class:`flexitraj.Problem`,
        whose ``control`` is used).

        ``gains = (kp, kv)`` (scalars or per-motor arrays) overrides the gains,
        e.g. ``gains=(0, 0)`` for an open-loop run.
        """
        control = getattr(control, "control", control)
        if not isinstance(control, Control):
            raise TypeError(f"expected a Control or a Problem, got {type(control).__name__}")
        nu = np.asarray(control.kp).size
        if gains is None:
            kp, kv = control.kp, control.kv
        else:
            kp, kv = gains
        return cls(dt=control.dt, kp=_gain(kp, nu, "kp"), kv=_gain(kv, nu, "kv"))

    def with_gains(self, kp, kv) -> "Controller":
        """A copy with other gains (scalars or per-motor arrays)."""
        nu = self.nu
        return Controller(dt=self.dt, kp=_gain(kp, nu, "kp"), kv=_gain(kv, nu, "kv"))

    @property
    def nu(self) -> int:
        return int(self.kp.size)

    # ------------------------------------------------------------------ the law
    def __call__(self, u_ref, theta_ref, dtheta_ref, theta, dtheta) -> np.ndarray:
        """``u`` [V] (..., nu) from reference and measured motor angles/velocities
        (all over ``motor_names``; numpy, broadcast over leading axes)."""
        return (np.asarray(u_ref, float)
                + self.kp * (np.asarray(theta_ref, float) - np.asarray(theta, float))
                + self.kv * (np.asarray(dtheta_ref, float) - np.asarray(dtheta, float)))

    @staticmethod
    def expression(u_ref, theta_ref, dtheta_ref, theta, dtheta, kp, kv):
        """The control law as a casadi expression; ``kp``, ``kv`` may be symbols
        (inputs of a compiled function) or numbers."""
        return u_ref + kp * (theta_ref - theta) + kv * (dtheta_ref - dtheta)

    def casadi(self, u_ref, theta_ref, dtheta_ref, theta, dtheta):
        """The control law with this controller's gains, as a casadi expression."""
        return self.expression(u_ref, theta_ref, dtheta_ref, theta, dtheta,
                               ca.DM(self.kp), ca.DM(self.kv))


def motor_state(model, x):
    """Motor angles and velocities over ``motor_names`` from the plant state
    ``x = (q, dq, theta, dtheta)``: AE joints read ``theta``, AR joints read ``q``.

    ``x`` may be a casadi expression (returns casadi column vectors) or a numpy array
    (..., nx) (returns numpy arrays (..., nu)).
    """
    n, e = model.n, model.n_theta
    if isinstance(x, (ca.SX, ca.MX, ca.DM)):
        q, dq = x[:n], x[n:2 * n]
        th, dth = x[2 * n:2 * n + e], x[2 * n + e:2 * n + 2 * e]
        ths, dths, ia = [], [], 0
        for k, is_ae in enumerate(model.motor_is_AE):
            if is_ae:
                ths.append(th[ia])
                dths.append(dth[ia])
                ia += 1
            else:
                i = int(model.index_motor[k])
                ths.append(q[i])
                dths.append(dq[i])
        if not ths:
            return x[0:0], x[0:0]
        return ca.vertcat(*ths), ca.vertcat(*dths)
    q, dq, th, dth = model.split_state(x)
    return model.motor_angles(q, th), model.motor_angles(dq, dth)


def sampling_limit(model, control) -> np.ndarray:
    """``2 I / (Kv + B)`` [s] per motor: the largest stable sampling period of the
    discrete velocity loop of each motor (DESIGN §10).

    ``control`` is a :class:`Controller`, a :class:`flexitraj.Control` or a Problem.
    The rotor alone is considered (``I``), which is exact for AE motors and
    conservative for AR motors, which also carry their link.
    """
    c = control if isinstance(control, Controller) else Controller.from_control(control)
    denom = c.kv + np.asarray(model.motor_B, float)
    with np.errstate(divide="ignore"):
        return np.where(denom > 0, 2.0 * np.asarray(model.motor_I, float) / denom, np.inf)


def sampling_margin(model, control, *, warn: bool = True) -> np.ndarray:
    """``dt / (2 I / (Kv + B))`` per motor (``motor_names`` order).

    Below 1 the discrete velocity loop is stable; DESIGN §10 measured 0.76 at the
    seed's 1 ms (limit 1.31 ms) and divergence at 1.35 ms. Warns
    (``warnings.warn``, :class:`RuntimeWarning`) when any motor is above
    :data:`MARGIN_WARNING` (0.9) of the limit; never raises.
    """
    c = control if isinstance(control, Controller) else Controller.from_control(control)
    margin = c.dt / sampling_limit(model, c)
    if warn and margin.size and np.max(margin) > MARGIN_WARNING:
        bad = [f"{nm} ({r:.2f})" for nm, r in zip(model.motor_names, margin)
               if r > MARGIN_WARNING]
        limit = float(np.min(sampling_limit(model, c)))
        warnings.warn(
            f"control period dt = {c.dt * 1e3:.4g} ms is above {MARGIN_WARNING:.0%} of the "
            f"stability limit 2 I/(Kv + B) of the discrete velocity loop "
            f"(smallest limit {limit * 1e3:.4g} ms) on: {', '.join(bad)}; "
            f"the closed loop may diverge (DESIGN §10)", RuntimeWarning, stacklevel=2)
    return margin
