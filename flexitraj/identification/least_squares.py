"""Least-squares identification of the springs, one elastic joint at a time.

In flexitraj's equations (DESIGN §1.3, ``xi = q - theta`` on AE joints, ``q - q_rest``
on LE joints)::

    joint equation  (14), (15):  C xi + Bxi dxi = -P,        P = H(q) ddq + h(q, dq)
    motor equation  (16):        C xi + Bxi dxi = -(u - I ddtheta - B dtheta) / S

Both are linear in ``(C, Bxi)`` and decoupled per joint: the rows ``[xi, dxi]`` of the
filtered signals (:mod:`flexitraj.identification.signals`) regress the right-hand side.

* ``ls-joint`` takes ``P`` from the inverse dynamics of the link encoders (the model's
  masses and inertias: a mass error biases ``C`` and ``Bxi`` by the same factor);
* ``ls-motor`` takes it from the voltages and the motor encoders (the motor constants
  ``I, B, S``; no link model). It needs a motor, so LE joints are identified from the
  joint equation in either method.

The standard deviations are the textbook ones, ``s² (ΦᵀΦ)⁻¹`` with
``s² = |r|² / (rows - 2)``, on rows decimated to the filter's Nyquist rate.
"""
from __future__ import annotations

import numpy as np

from flexitraj.errors import ProblemError
from flexitraj.identification.result import JointEstimate, well_determined
from flexitraj.identification.signals import Signals

#: a joint whose filtered deflection's standard deviation is below this many times its
#: noise is not identified (the noise in the regressor biases C by about 1 / ratio²)
MIN_SIGNAL_TO_NOISE = 10.0
#: a spring whose deflection [rad] or deflection rate [rad/s] varies (standard
#: deviation) by less than this does not move: the data are refused
STILL = (1e-10, 1e-8)


def regress(phi: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least squares ``phi x ≈ y``: ``(x, std, residual)``, the standard deviations
    ``sqrt(diag(s² (ΦᵀΦ)⁻¹))`` with ``s² = |r|² / (rows - columns)``."""
    x, *_ = np.linalg.lstsq(phi, y, rcond=None)
    r = y - phi @ x
    dof = max(1, phi.shape[0] - phi.shape[1])
    cov = (r @ r / dof) * np.linalg.pinv(phi.T @ phi)
    return x, np.sqrt(np.maximum(np.diag(cov), 0.0)), r


def deflections(model, s: Signals) -> tuple[np.ndarray, np.ndarray]:
    """``xi, dxi`` (r, n) [rad, rad/s] of the filtered signals over ``joint_names``:
    ``q - theta`` on AE, ``q - q_rest`` on LE, 0 on AR."""
    th_ae = s.theta[:, model.motor_is_AE]
    dth_ae = s.dtheta[:, model.motor_is_AE]
    xi = model.deflection(s.q, th_ae)
    dxi = model.deflection(s.dq, dth_ae)
    dxi[:, model.index_LE] = s.dq[:, model.index_LE]
    return xi, dxi


def motor_load(model, s: Signals) -> np.ndarray:
    """``P`` (r, n) [N m] from the motor equation, ``(u - I ddtheta - B dtheta) / S``, on
    the AE joints (NaN elsewhere)."""
    P = np.full(s.q.shape, np.nan)
    for k, i in enumerate(model.index_motor):
        if model.motor_is_AE[k]:
            P[:, i] = (s.u[:, k] - model.motor_I[k] * s.ddtheta[:, k]
                       - model.motor_B[k] * s.dtheta[:, k]) / model.motor_S[k]
    return P


def link_load(model, s: Signals) -> np.ndarray:
    """``P = H(q) ddq + h(q, dq)`` (r, n) [N m] from the filtered link encoders."""
    if model.force_point is None:
        return np.atleast_2d(model.evaluate("load_torque", s.q, s.dq, s.ddq))
    return np.atleast_2d(model.evaluate("load_torque", s.q, s.dq, s.ddq,
                                        np.zeros((len(s.t), 6))))


def estimate_joint(name: str, jtype: str, equation: str, xi, dxi, P, C0: float, B0: float,
                   *, noise: float = 0.0, decimation: int = 1) -> tuple[JointEstimate, tuple]:
    """One joint's ``C, Bxi`` from ``C xi + Bxi dxi = -P`` (rows (r,) each); raises a
    :class:`~flexitraj.ProblemError` naming the joint when the data do not move its
    spring at all. ``noise`` [rad] is the standard deviation of the filtered deflection's
    noise: a joint whose deflection varies by less than :data:`MIN_SIGNAL_TO_NOISE`
    times it is not identified. The regression takes every ``decimation``-th row.
    Returns the estimate and ``(measured, predicted)`` spring torques on every row."""
    y_all = -np.asarray(P, float)
    phi_all = np.column_stack([xi, dxi])
    y, phi = y_all[::decimation], phi_all[::decimation]
    scale = np.std(phi, axis=0)
    if scale[0] < STILL[0] or scale[1] < STILL[1]:
        raise ProblemError(f"the data do not excite joint {name}: its deflection does not "
                           f"change (std {np.std(xi):.2g} rad, rate {np.std(dxi):.2g} rad/s)",
                           field=name)
    x, sd, r = regress(phi / scale, y)
    x, sd = x / scale, sd / scale
    C, Bxi = float(x[0]), float(x[1])
    den = float(np.sum((y - y.mean()) ** 2))
    fit = 1.0 - float(r @ r) / den if den > 0 else float("nan")
    # errors in the regressor bias C towards zero by about (noise / signal)² of xi
    snr = np.std(phi[:, 0]) / noise if noise > 0 else np.inf
    ok = well_determined(C, sd[0], Bxi, sd[1]) and snr >= MIN_SIGNAL_TO_NOISE
    est = JointEstimate(joint=name, type=jtype, equation=equation, stiffness=C, damping=Bxi,
                        stiffness_std=float(sd[0]), damping_std=float(sd[1]),
                        nominal_stiffness=float(C0), nominal_damping=float(B0),
                        residual_rms=float(np.sqrt(np.mean(r ** 2))), fit_ratio=fit,
                        rows=len(y), identified=bool(ok))
    return est, (y_all, phi_all @ x)


def least_squares(model, s: Signals, *, method: str = "ls-joint"):
    """Every elastic joint's estimate by ``method`` ("ls-joint" or "ls-motor"; LE joints
    from the joint equation in both). Returns ``(estimates, fits)``, the second
    ``{joint: (t, measured, predicted)}`` of the spring torque [N m]."""
    xi, dxi = deflections(model, s)
    P_link = link_load(model, s) if (method == "ls-joint" or model.index_LE.size) else None
    P_motor = motor_load(model, s) if method == "ls-motor" else None
    out, fits = [], {}
    for i, (nm, ty) in enumerate(zip(model.joint_names, model.types)):
        if ty not in ("AE", "LE"):
            continue
        if method == "ls-motor" and ty == "AE":
            P, eq = P_motor[:, i], "motor"
        else:
            P, eq = P_link[:, i], "joint"
        est, (y, yhat) = estimate_joint(nm, ty, eq, xi[:, i], dxi[:, i], P,
                                        model.stiffness[i], model.damping[i],
                                        noise=np.sqrt(2) * s.noise if ty == "AE" else s.noise,
                                        decimation=s.decimation)
        out.append(est)
        fits[nm] = (np.asarray(s.t), y, yhat)
    return out, fits
