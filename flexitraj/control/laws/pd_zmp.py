"""``pd+zmp``: ``pd`` with the stance-ankle motor references corrected by the measured
ZMP error (a force plate or the stance foot's force/torque sensor).

``theta°_a <- theta°_a + G (zmp - zmp°)``, ``G = -k pinv(S)``, ``S = d zmp / d theta°_a``
at the reference's start posture (:func:`flexitraj.control.controller.zmp_gain_matrix`),
``k = [control] zmp_gain``. The ZMP is read at each control instant under the input held
over the previous period, so the compiled step carries that input.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from flexitraj.control.controller import motor_state, stance_ankles, zmp_gain_matrix
from flexitraj.control.laws.base import ControlLaw


@dataclass
class ZMPData:
    """``zmp_ref`` (K + 1, 2) [m]: ZMP° at the control instants; ``G`` (nu, 2) [rad/m],
    nonzero on the corrected motors' rows; ``u_prev`` (nu,) [V]: the input held before
    ``t_0`` (set by :meth:`PDZMP.start`)."""

    zmp_ref: np.ndarray
    G: np.ndarray
    u_prev: np.ndarray | None = None


class PDZMP(ControlLaw):
    """Motor PD with a ZMP correction of the stance-ankle references."""

    name = "pd+zmp"
    sensors = "motor encoders and the ground reaction"
    carries_input = True
    measures_zmp = True

    def data(self, problem, reference, model, controller, s, dtheta_ref, t, K):
        c = problem.control
        joints = tuple(c.zmp_joints) or stance_ankles(model)
        G = zmp_gain_matrix(model, s.q[0], joints, c.zmp_gain, controller.kp)
        return ZMPData(zmp_ref=np.asarray(s.zmp, float), G=G)

    def start(self, data, u_prev):
        data.u_prev = np.asarray(u_prev, float)

    def symbols(self, model):
        return [("zmp_ref", ca.MX.sym("zmp_ref", 2)), ("G", ca.MX.sym("G", model.nu * 2))]

    def expression(self, ctx, extra):
        G = ca.reshape(extra["G"], ctx.model.nu, 2)
        return ctx.pd(ctx.theta_ref + ca.mtimes(G, ctx.zmp(ctx.u_prev) - extra["zmp_ref"]))

    def inputs(self, data, K):
        return [data.zmp_ref[:K], np.asarray(data.G, float).T.reshape(-1)]

    def output(self, data, controller, model, k, x, s, dtheta_ref, zmp=None):
        th, dth = motor_state(model, x)
        theta_ref = s.theta[k] + data.G @ (np.asarray(zmp, float) - data.zmp_ref[k])
        return controller(s.u[k], theta_ref, dtheta_ref[k], th, dth)
