"""``tvlqr``: the time-varying LQR along the reference, full state.

``u_k = u°_k - K_k (x_k - x°_k)``, ``x = (q, dq, theta_AE, dtheta_AE)``, with the gains
of :func:`flexitraj.control.lqr.tvlqr` (design model: the reference's estimated
elastic model). A design is kept per reference content, robot and ``[control]``
(:data:`DESIGNS`): about 2 s on halfstep13, reused by a warm call.
"""
from __future__ import annotations

import json
from dataclasses import dataclass

import casadi as ca
import numpy as np

from flexitraj.common.cache import LRUCache, content_hash, memoized
from flexitraj.control.laws.base import ControlLaw
from flexitraj.model.keys import fingerprint, robot_key
from flexitraj.reference.trajectory import content_key

#: tvlqr designs by the content of what they depend on (:func:`design`): bounded
DESIGNS = LRUCache(8)


def design(problem, reference):
    """``tvlqr(problem, reference)``, kept for a :class:`~flexitraj.Reference` under a
    hash of its content, the robot, ``[control]`` and ``[reference]`` (751
    linearizations, matrix exponentials and the Riccati recursion on halfstep13)."""
    from flexitraj.control.lqr import tvlqr
    content = content_key(reference)
    if content is None:
        return tvlqr(problem, reference)
    key = content_hash("tvlqr", content, robot_key(problem.robot),
                       json.dumps(fingerprint([problem.control, problem.reference]),
                                  sort_keys=True))
    return memoized(DESIGNS, key, lambda: tvlqr(problem, reference))


@dataclass
class LQRData:
    """``x_ref`` (K + 1, nx): the reference state at the control instants; ``gains``
    (K + 1, nu, nx)."""

    x_ref: np.ndarray
    gains: np.ndarray


class TVLQRLaw(ControlLaw):
    """Time-varying LQR on the full state (motor and link encoders)."""

    name = "tvlqr"
    sensors = "motor and link encoders (full state)"
    holds_itself = True

    def data(self, problem, reference, model, controller, s, dtheta_ref, t, K):
        lq = design(problem, reference)
        # flexitraj.control.lqr.reference_states, from the sample at hand (dq, dtheta 0 beyond T)
        dq = np.where((t > float(reference.duration) + 1e-12)[:, None], 0.0, s.dq)
        ae = model.motor_is_AE
        x_ref = model.join_state(s.q, dq, s.theta[:, ae], dtheta_ref[:, ae])
        return LQRData(x_ref=x_ref, gains=lq.gains_at(np.arange(K + 1)))

    def affine(self, data, model, controller, s, dtheta_ref):
        K0 = data.gains[0]
        return s.u[0] + K0 @ data.x_ref[0], K0

    def symbols(self, model):
        return [("x_ref", ca.MX.sym("x_ref", model.nx)),
                ("K", ca.MX.sym("K", model.nu * model.nx))]

    def expression(self, ctx, extra):
        m = ctx.model
        return ctx.u_ref - ca.mtimes(ca.reshape(extra["K"], m.nu, m.nx), ctx.x - extra["x_ref"])

    def inputs(self, data, K):
        # column-major flattening of each (nu, nx) gain, as casadi's reshape reads it
        return [data.x_ref[:K], np.asarray(data.gains[:K], float).transpose(0, 2, 1).reshape(K, -1)]

    def output(self, data, controller, model, k, x, s, dtheta_ref, zmp=None):
        return s.u[k] - data.gains[k] @ (x - data.x_ref[k])
