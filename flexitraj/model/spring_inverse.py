"""Inverse dynamics through the springs: the motor side of an elastic reference.

Given the link motion ``q°(t)`` (with velocity, acceleration and jerk), the load
torque ``P°(t) = H a + h`` is known. On every AE joint the spring must carry it
(seed eq. 15)::

    Bxi dxi + C xi = -P°(t)

a stable first-order linear ODE per joint (time constant ``Bxi/C``), integrated
here *exactly* for a piecewise-linear ``P°`` on a fine grid (an exponential
integrator; the only error is the piecewise-linear representation of ``P°``,
O(dt_fine²)). Starting from the static deflection ``xi(0) = -P°(0)/C``. Then
``theta° = q° - xi``, ``ddxi = (-dP° - C dxi)/Bxi`` (needs the jerk of q°) and the
motor equation (eq. 16) gives ``u° = I ddtheta + B dtheta + S P°``.
(DESIGN §10: this pass makes the elastic reference ~50× more accurate than
collocating the motor side.)
"""
from __future__ import annotations

import casadi as ca
import numpy as np


def load_rate_function(model, held=()) -> ca.Function:
    """casadi Function ``(q, v, a, jerk) -> dP/dt`` (n,) of the model's load torque (on a
    platform model ``(q, v, a, jerk, base, dbase)``, the platform's base input and its
    time derivative, :mod:`flexitraj.model.platform`).

    On a model with LE joints the ``jerk`` rows of the LE coordinates are not used:
    their jerk is the one the LE dynamics imply at ``(q, v, a)`` and the other
    coordinates' jerk. Differentiating eq. 14, ``P_L + Bxi v_L + C (q_L - q_rest) = 0``,
    along the motion gives ``dP_L/dt + Bxi a_L + C v_L = 0``, linear in the LE jerk
    through ``dP/da = H``::

        j_L = -H_LL^-1 (dP_L/dt|_{j_L = 0} + Bxi a_L + C v_L)

    An LE coordinate is driven by its own dynamics rows, which the Hermite–Simpson
    motion satisfies at the collocation points only: the derivative of its quadratic
    acceleration jumps at every knot (by O(h²)), and through ``H`` so would ``dP/dt`` of
    every motor joint, hence ``u°``. The jerk the dynamics imply is continuous
    wherever ``q, v, a`` and the other coordinates' jerk are (the C³ link motion of
    :attr:`~flexitraj.ocp.nlp.MechanicalOCP.jerk_continuous`), and it is the derivative
    of the LE motion wherever that motion satisfies eq. 14 (README, "Convergence").

    ``held``: positions in ``q`` of LE coordinates that the reference holds instead (a
    platform-blind plan's elastic deck, at its springs' rest): their jerk is the given
    one.
    """
    n = model.n
    q, v, a, j = (ca.SX.sym(s, n) for s in ("q", "v", "a", "j"))
    env = [ca.DM.zeros(6)] if model.force_point is not None else []
    b, db = ca.SX.sym("base", 12), ca.SX.sym("dbase", 12)
    if model.platform:
        env.append(b)
    P = model.casadi["load_torque"](q, v, a, *env)
    le = [int(i) for i in np.asarray(model.index_LE, int) if int(i) not in set(held)]
    keep = ca.DM.ones(n)
    keep[le] = 0
    j0 = j * keep                                            # the LE jerk set to zero
    dP = ca.jtimes(P, q, v) + ca.jtimes(P, v, a) + ca.jtimes(P, a, j0)
    if model.platform:                       # the platform's motion in time
        dP = dP + ca.jtimes(P, b, db)
    if le:
        H_L = ca.jacobian(P, a)[:, le]                      # dP/da on the LE columns (n, nL)
        C = ca.DM(np.asarray(model.stiffness, float)[le])
        Bxi = ca.DM(np.asarray(model.damping, float)[le])
        jL = -ca.solve(H_L[le, :], dP[le] + Bxi * a[le] + C * v[le])
        dP = dP + ca.mtimes(H_L, jL)
    if model.platform:
        return ca.Function("load_rate", [q, v, a, j, b, db], [dP],
                           ["q", "v", "a", "jerk", "base", "dbase"], ["dP"])
    return ca.Function("load_rate", [q, v, a, j], [dP], ["q", "v", "a", "jerk"], ["dP"])


def integrate_deflection(P: np.ndarray, t: np.ndarray, C: np.ndarray, Bxi: np.ndarray,
                         xi0: np.ndarray) -> np.ndarray:
    """Exact solution of ``Bxi dxi + C xi = -P(t)`` for piecewise-linear ``P``.

    Parameters
    ----------
    P : ndarray, shape (m, k)
        Load torque [N m] at the grid times, for k joints.
    t : ndarray, shape (m,)
    C, Bxi : ndarray, shape (k,)
        Stiffness [N m/rad] and damping [N m s/rad] (Bxi > 0).
    xi0 : ndarray, shape (k,)

    Returns
    -------
    xi : ndarray, shape (m, k) [rad]
    """
    lam = C / Bxi
    xi = np.empty_like(P)
    xi[0] = xi0
    h = np.diff(t)
    for i in range(len(h)):
        E = np.exp(-lam * h[i])
        phi1 = -np.expm1(-lam * h[i]) / lam
        m = (P[i + 1] - P[i]) / h[i]
        xi[i + 1] = E * xi[i] - (P[i] * phi1 + m * (h[i] - phi1) / lam) / Bxi
    return xi
