"""What each control law needs per control period, and its output at one instant.

Shared by both kinds of plant: flexitraj's compiled closed loop takes the per-period
data (:func:`_law_data`) as inputs of its ``mapaccum``; the MuJoCo plants
(:mod:`flexitraj.simulation.mujoco_loop`) apply :func:`law_input`, the numpy form of the same law,
at every control instant. The laws themselves are :mod:`flexitraj.control.controller`'s; a tvlqr
design (:func:`flexitraj.control.lqr.tvlqr`) is kept per reference content, robot and
``[control]`` (:data:`_DESIGNS`).
"""
from __future__ import annotations

import json

import numpy as np

from flexitraj.common.cache import LRUCache, content_hash, memoized
from flexitraj.model.keys import fingerprint
from flexitraj.model.keys import robot_key
from flexitraj.control.controller import (motor_state, spring_torque, stance_ankles,
    torque_sampling_margin, zmp_gain_matrix)
from flexitraj.model.dynamics import zmp_from_wrench
from flexitraj.reference.trajectory import content_key


def _affine_law(law, d, model, controller, s, dtheta_ref):
    """``(u0, Kx)`` with ``u = u0 - Kx x`` of ``law`` at ``t_0`` (for the equilibrium
    start), or None for ``pd`` and ``pd+zmp`` (started from the ``pd`` equilibrium)."""
    if law == "tvlqr":
        K0 = d["K_all"][0]
        return s.u[0] + K0 @ d["x_ref_all"][0], K0
    if law == "pd+torque" and np.any(d["kt"] != 0):     # Kt = 0: pd, started as pd
        eye = np.eye(model.nx)
        Th, Tdh = (a.T for a in motor_state(model, eye))        # (nu, nx) each
        Ts = spring_torque(model, eye).T
        kp, kv, kt = controller.kp, controller.kv, d["kt"]
        u0 = s.u[0] + kp * s.theta[0] + kv * dtheta_ref[0] + kt * d["tau_ref_all"][0]
        return u0, kp[:, None] * Th + kv[:, None] * Tdh + kt[:, None] * Ts
    return None


#: tvlqr designs by the content of what they depend on (:func:`_tvlqr_design`): bounded
_DESIGNS = LRUCache(8)


def _tvlqr_design(problem, reference):
    """``tvlqr(problem, reference)``, kept for a :class:`~flexitraj.reference.trajectory.Reference`
    under a hash of its content, the robot, ``[control]`` and ``[reference]`` (the design
    -- 751 linearizations, matrix exponentials, the Riccati recursion -- takes about 2 s
    on halfstep13; a warm call of the same case reuses it)."""
    from flexitraj.control.lqr import tvlqr
    content = content_key(reference)
    if content is None:
        return tvlqr(problem, reference)
    key = content_hash("tvlqr", content, robot_key(problem.robot),
                       json.dumps(fingerprint([problem.control, problem.reference]),
                                  sort_keys=True))
    return memoized(_DESIGNS, key, lambda: tvlqr(problem, reference))


def _law_data(law, problem, reference, model, controller, s, dtheta_ref, t, K):
    """The per-period data of ``law`` for :meth:`ClosedLoop.run` (None for ``pd``)."""
    if law == "pd":
        return None
    c = problem.control
    if law == "pd+torque":
        kt = np.zeros(model.nu) if c.kt is None else np.asarray(c.kt, float)
        torque_sampling_margin(model, controller, kt)
        tau_ref = np.zeros((K + 1, model.nu))
        ae = model.motor_is_AE
        tau_ref[:, ae] = -np.asarray(s.load, float)[:, model.index_motor][:, ae]
        return {"tau_ref": tau_ref[:K], "kt": kt, "tau_ref_all": tau_ref}
    if law == "tvlqr":
        lq = _tvlqr_design(problem, reference)
        # tvlqr.reference_states, from the sample at hand (dq and dtheta 0 beyond T)
        dq = np.where((t > float(reference.duration) + 1e-12)[:, None], 0.0, s.dq)
        ae = model.motor_is_AE
        x_ref = model.join_state(s.q, dq, s.theta[:, ae], dtheta_ref[:, ae])
        return {"x_ref": x_ref[:K], "K": lq.gains_at(np.arange(K)), "x_ref_all": x_ref,
                "K_all": lq.gains_at(np.arange(K + 1)), "design": lq}
    # pd+zmp
    joints = tuple(c.zmp_joints) or stance_ankles(model)
    G = zmp_gain_matrix(model, s.q[0], joints, c.zmp_gain, controller.kp)
    return {"zmp_ref": np.asarray(s.zmp, float)[:K], "G": G, "u_prev": None,
            "zmp_ref_all": np.asarray(s.zmp, float), "joints": joints}


def law_input(law, d, controller, model, k, x, s, dtheta_ref, zmp=None) -> np.ndarray:
    """What ``law`` outputs at the control instant ``t_k`` from the plant state ``x``
    (nx,): the numpy form of the compiled step's law (the laws of :mod:`flexitraj.control.controller`).

    ``d`` is the law's data (:func:`_law_data`; None for ``pd``), ``s`` and
    ``dtheta_ref`` the reference at the control instants; ``zmp`` (2,) [m] is the ZMP
    measured at ``t_k`` under the input held over the previous period (``pd+zmp`` only).
    Used for the last sample of :func:`flexitraj.simulation.simulator.simulate` and at every instant of the MuJoCo
    plants (:mod:`flexitraj.simulation.mujoco_loop`). Returns ``u`` (nu,) [V].
    """
    if law == "tvlqr":
        return s.u[k] - d["K_all"][k] @ (x - d["x_ref_all"][k])
    th, dth = motor_state(model, x)
    theta_ref = s.theta[k]
    if law == "pd+zmp":
        theta_ref = theta_ref + d["G"] @ (np.asarray(zmp, float) - d["zmp_ref_all"][k])
    u = controller(s.u[k], theta_ref, dtheta_ref[k], th, dth)
    if law == "pd+torque":
        return u + d["kt"] * (d["tau_ref_all"][k] - spring_torque(model, x))
    return u


def _last_input(law, d, cl, model, controller, s, dtheta_ref, X, U, K, F_K):
    """What ``law`` would output at the last sample ``t_K`` (numpy)."""
    zmp = None
    if law == "pd+zmp":
        u_prev = U[K - 1] if K > 0 else d["u_prev"]
        _, _, w = cl.evaluate_post(X[K][None, :], u_prev[None, :],
                                   None if F_K is None else F_K[None, :],
                                   parameters=model.parameters)
        zmp = zmp_from_wrench(w[0])
    return law_input(law, d, controller, model, K, X[K], s, dtheta_ref, zmp)
