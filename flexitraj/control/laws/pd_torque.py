"""``pd+torque``: ``pd`` plus feedback of the series elastic element's torque.

``u = pd + Kt (tau_s° - tau_s)``, ``tau_s = C xi + Bxi dxi`` on AE motors (0 on AR),
measured with the plant's true ``C``, ``Bxi`` (an ideal torque sensor), and
``tau_s° = -P°`` the spring torque the reference needs (eq. 15). See
:mod:`flexitraj.control.controller` for the sign and the sampling limit
``dt < 2 I / (Kv + B - Kt Bxi)``. ``Kt = 0`` gives ``pd`` bitwise (the term is added
last).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from flexitraj.control.controller import motor_state, spring_torque, torque_sampling_margin
from flexitraj.control.laws.base import ControlLaw


@dataclass
class TorqueData:
    """``tau_ref`` (K + 1, nu) [N m]: ``tau_s°`` at the control instants; ``kt`` (nu,)
    [V/(N m)]."""

    tau_ref: np.ndarray
    kt: np.ndarray


class PDTorque(ControlLaw):
    """Motor PD with spring-torque feedback (series elastic actuators)."""

    name = "pd+torque"
    sensors = "motor encoders and the spring torque"
    holds_itself = True

    def data(self, problem, reference, model, controller, s, dtheta_ref, t, K):
        c = problem.control
        kt = np.zeros(model.nu) if c.kt is None else np.asarray(c.kt, float)
        torque_sampling_margin(model, controller, kt)
        tau_ref = np.zeros((K + 1, model.nu))
        ae = model.motor_is_AE
        tau_ref[:, ae] = -np.asarray(s.load, float)[:, model.index_motor][:, ae]
        return TorqueData(tau_ref=tau_ref, kt=kt)

    def affine(self, data, model, controller, s, dtheta_ref):
        if not np.any(data.kt != 0):          # Kt = 0: pd, started as pd
            return None
        eye = np.eye(model.nx)
        Th, Tdh = (a.T for a in motor_state(model, eye))        # (nu, nx) each
        Ts = spring_torque(model, eye).T
        kp, kv, kt = controller.kp, controller.kv, data.kt
        u0 = s.u[0] + kp * s.theta[0] + kv * dtheta_ref[0] + kt * data.tau_ref[0]
        return u0, kp[:, None] * Th + kv[:, None] * Tdh + kt[:, None] * Ts

    def symbols(self, model):
        return [("tau_ref", ca.MX.sym("tau_ref", model.nu)), ("kt", ca.MX.sym("kt", model.nu))]

    def expression(self, ctx, extra):
        n = ctx.model.n
        tau_s = spring_torque(ctx.model, ctx.x, stiffness=ctx.p[0:n], damping=ctx.p[n:2 * n])
        return ctx.pd() + extra["kt"] * (extra["tau_ref"] - tau_s)

    def inputs(self, data, K):
        return [data.tau_ref[:K], data.kt]

    def output(self, data, controller, model, k, x, s, dtheta_ref, zmp=None):
        u = super().output(data, controller, model, k, x, s, dtheta_ref)
        return u + data.kt * (data.tau_ref[k] - spring_torque(model, x))
