"""The motor side of an elastic reference as quantities of the NLP.

For every AE joint the deflection obeys the first-order equation (eq. 15)
``Bxi dxi + C xi = -P``, with the fast rate ``lambda = -C / Bxi`` (about -670 1/s for
C = 2e4, Bxi = 30): stiff on any grid a half step is solved on. The NLP carries, at
every collocation point, the extra variables ``e = (xi over AE, p over motors, pd over
AE)``: the AE deflections, the load torque ``p = P(q, v, a)`` of every motor joint (tied
to the link motion by node rows) and its rate ``pd`` on the AE joints: the slopes of the
C² cubic spline through ``p`` at the points (linear rows, clamped to 0 at the static
ends; no second derivatives of the load rate in the NLP, whose per-point Hessian would
otherwise triple in size). Between consecutive points the deflection equation is integrated
*exactly* for a load interpolated by the cubic Hermite polynomial of ``(P, dP/dt)``
(exponential time differencing: ``xi_1 = e^{lambda h} xi_0 + ∫ e^{lambda (h - s)} f(s) ds``,
``f = -P / Bxi``), which is 4th-order accurate and stable for any ``lambda h``; the rows
are linear in the decision variables. Then, exactly (eq. 16),

    dxi = -(p + C xi) / Bxi,    ddxi = -(pd + C dxi) / Bxi,
    u = I (a - ddxi) + B (v - dxi) + S p          (AE; theta = q - xi)
    u = I a + B v + S p                           (AR, eq. 17)

(``u°`` at the points is within O(h²) of the exact pass over the same ``q°``, which the
reference samples), so ``u°`` at the points is *linear* in the decision variables: ``∫|u°|²``, its rate and a
bound on ``|u°|`` are quadratic and linear terms of the NLP. The link motion must be C³
(``MechanicalOCP.jerk_continuous``) for ``pd``, hence ``u°``, to be continuous.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from flexitraj.common.hermite import basis

_GL_X, _GL_W = np.polynomial.legendre.leggauss(200)
_GL_X = (_GL_X + 1) / 2
_GL_W = _GL_W / 2


def etd_weights(lam: np.ndarray, h: float) -> np.ndarray:
    """Weights of one exact step of ``dxi/dt = lam xi + f(t)`` over ``[0, h]`` with ``f``
    the cubic Hermite interpolant of ``(f0, f0', f1, f1')``.

    Parameters
    ----------
    lam : ndarray, shape (k,)
        Rates [1/s] (any sign; here ``-C / Bxi``).
    h : float
        Step [s].

    Returns
    -------
    ndarray, shape (k, 5)
        ``(E, w0, w0', w1, w1')`` with ``xi(h) = E xi(0) + w0 f0 + w0' f0' + w1 f1 + w1' f1'``.
    """
    lam = np.atleast_1d(np.asarray(lam, float))
    s = _GL_X
    kern = np.exp(np.outer(lam * h, 1.0 - s))                 # e^{lam (h - sigma h)}
    h00, h10, h01, h11 = basis(s)
    H = np.stack([h00, h * h10, h01, h * h11])                 # (4, m)
    w = h * (kern * _GL_W) @ H.T                               # (k, 4)
    return np.column_stack([np.exp(lam * h), w])


class MotorSide:
    """Index bookkeeping and the linear maps of the motor side of ``model`` (see module).

    Attributes
    ----------
    nA, nu : int
        AE joints and motors (AE + AR).
    size : int
        Rows of the extra block ``e = (xi, p, pd)``: ``nA + nu + nA``.
    """

    def __init__(self, model, offset: int = 0):
        self.model = model
        self.offset = int(offset)
        """Row of ``e`` where the motor side's rows start."""
        self.mot = np.asarray(model.index_motor, int)
        self.ae = np.asarray(model.index_AE, int)
        self.nu, self.nA = self.mot.size, self.ae.size
        self.size = 2 * self.nA + self.nu
        self.ae_in_mot = np.array([list(self.mot).index(i) for i in self.ae], int)
        self.C = np.asarray(model.stiffness, float)[self.ae]
        self.Bxi = np.asarray(model.damping, float)[self.ae]
        if np.any(self.Bxi <= 0):
            bad = [model.joint_names[i] for i in self.ae[self.Bxi <= 0]]
            raise ValueError(f"the elastic reference needs damping > 0 on AE joints: {bad}")
        self.lam = -self.C / self.Bxi
        self.pd_scale = np.ones(self.nA)
        """Scale [N m/s] of the end rows of ``pd`` (set by the caller from a guess)."""
        self.I = np.asarray(model.motor_I, float)
        self.B = np.asarray(model.motor_B, float)
        self.S = np.asarray(model.motor_S, float)

    def split(self, E):
        """``e`` (size × K) -> ``xi`` (nA × K), ``p`` (nu × K), ``pd`` (nA × K)."""
        nA, nu, o = self.nA, self.nu, self.offset
        return E[o:o + nA, :], E[o + nA:o + nA + nu, :], E[o + nA + nu:o + 2 * nA + nu, :]

    @staticmethod
    def _mul(c, X):
        c = np.asarray(c, float)
        if isinstance(X, np.ndarray):
            return c[:, None] * X
        return ca.mtimes(ca.diag(ca.DM(c)), X)

    def voltage(self, E, v, a):
        """``u°`` (nu × K) [V] at the points from ``e`` and the link ``v, a`` (n × K);
        numpy or casadi."""
        xi, p, pd = self.split(E)
        mul = self._mul
        va, aa = v[self.mot.tolist(), :], a[self.mot.tolist(), :]
        pA = p[self.ae_in_mot.tolist(), :]
        dxi = -mul(1.0 / self.Bxi, pA + mul(self.C, xi))
        ddxi = -mul(1.0 / self.Bxi, pd + mul(self.C, dxi))
        # theta = q - xi on AE rows, q on AR rows
        sel = np.zeros((self.nu, self.nA))
        sel[self.ae_in_mot, np.arange(self.nA)] = 1.0
        if isinstance(E, np.ndarray):
            dth, ddth = va - sel @ dxi, aa - sel @ ddxi
        else:
            dth, ddth = va - ca.mtimes(ca.DM(sel), dxi), aa - ca.mtimes(ca.DM(sel), ddxi)
        return mul(self.I, ddth) + mul(self.B, dth) + mul(self.S, p)

    def linear_rows(self, t, torque_scale: float, voltage_limit: float | None = None,
                    static: tuple = ("start", "end"), end_rates: dict | None = None):
        """``linear(colloc, Z)`` rows for :class:`~flexitraj.ocp.nlp.MechanicalOCP`: the
        exact deflection steps between consecutive points ``t`` (K,), static deflections
        (``dxi = 0``) and a zero load rate at the ends named in ``static`` (a phase of a
        walk joins its neighbours at the others: the caller ties ``xi``, ``p`` and ``pd``
        across), and ``|u°| <= voltage_limit``.

        ``end_rates`` (``{"start": (nA,), "end": (nA,)}`` [N m/s]): on a moving platform
        the robot at rest relative to it still sees its load change, so the load rate at
        those ends is the given one, and the deflection at ``T`` lags its static value
        (no ``dxi = 0`` row there; at ``t0`` the run starts from the static deflection)."""
        rates = dict(end_rates or {})
        t = np.asarray(t, float)
        steps = np.array([etd_weights(self.lam, float(h)) for h in np.diff(t)])  # (K-1, nA, 5)
        coef = [ca.DM(steps[:, :, c].T) for c in range(5)]          # each nA × (K-1)
        Cs = self.C / torque_scale

        def rows(colloc, Z):
            xi, p, pd = self.split(Z["e"])
            pA = p[self.ae_in_mot.tolist(), :]
            f = -self._mul(1.0 / self.Bxi, pA)
            fd = -self._mul(1.0 / self.Bxi, pd)
            step = (xi[:, 1:] - coef[0] * xi[:, :-1] - coef[1] * f[:, :-1] - coef[2] * fd[:, :-1]
                    - coef[3] * f[:, 1:] - coef[4] * fd[:, 1:])
            # pd: the slopes of the C² cubic spline through the load p at the points,
            # clamped to 0 at the static ends
            out = []
            for end, col, name in (("start", 0, "AE load rate at t0"),
                                   ("end", -1, "AE load rate at T")):
                if end in static:
                    r = np.asarray(rates.get(end, np.zeros(self.nA)), float)
                    out.append((self._mul(1.0 / self.pd_scale, pd[:, col])
                                - ca.DM(r / self.pd_scale), 0.0, 0.0, name))
            if t.size > 2:
                h0 = ca.repmat(ca.DM(np.diff(t)[:-1]).T, self.nA, 1)
                h1 = ca.repmat(ca.DM(np.diff(t)[1:]).T, self.nA, 1)
                spline = (pd[:, :-2] / h0 + 2 * pd[:, 1:-1] * (1 / h0 + 1 / h1) + pd[:, 2:] / h1
                          - 3 * ((pA[:, 1:-1] - pA[:, :-2]) / (h0 * h0)
                                 + (pA[:, 2:] - pA[:, 1:-1]) / (h1 * h1)))
                out.append((spline * (float(np.diff(t).min()) / torque_scale), 0.0, 0.0,
                            "AE load rate (C² spline of the load)"))
            out.append((self._mul(Cs, step), 0.0, 0.0, "AE deflection step (eq. 15, exact)"))
            if "start" in static:
                out.append(((pA[:, 0] + self._mul(self.C, xi[:, 0])) / torque_scale, 0.0, 0.0,
                            "AE static start (dxi = 0)"))
            if "end" in static and "end" not in rates:
                out.append(((pA[:, -1] + self._mul(self.C, xi[:, -1])) / torque_scale, 0.0,
                            0.0, "AE static end (dxi = 0)"))
            if voltage_limit is not None:
                u = self.voltage(Z["e"], Z["v"], Z["a"])
                out.append((u, -voltage_limit, voltage_limit, "voltage limit |u°|"))
            return out
        return rows

    def squares(self, t, weights, voltage_weight: float, rate_weight: float):
        """``squares(colloc, Z)`` (``MechanicalOCP.squares``): ``voltage_weight ∫|u°|²``
        (quadrature ``weights``) and ``rate_weight Σ |Δu°|² / Δt`` (≈ ∫|du°/dt|²) over the
        points ``t``, as weighted squares of ``u°`` and of its steps."""
        w = np.asarray(weights, float)
        dt = 1.0 / np.diff(np.asarray(t, float))

        def sq(colloc, Z):
            u = self.voltage(Z["e"], Z["v"], Z["a"])
            return [(u, voltage_weight * np.tile(w, (self.nu, 1))),
                    (u[:, 1:] - u[:, :-1], rate_weight * np.tile(dt, (self.nu, 1)))]
        return sq

    @staticmethod
    def spline_slopes(t, y):
        """Slopes (k × K) of the C² cubic spline through ``y`` (k × K) at ``t`` (K,),
        clamped to 0 at both ends."""
        from scipy.interpolate import CubicSpline
        if y.shape[1] < 3:
            return np.zeros_like(y)
        cs = CubicSpline(np.asarray(t, float), y, axis=1, bc_type="clamped")
        return cs(t, 1)

    def guess(self, t, P):
        """``e`` rows of the motor side (2 nA + nu) × K from the load ``P`` at the points
        (K × n): the load rates from its clamped spline, the deflections by the same
        exact steps from the static start."""
        t = np.asarray(t, float)
        pA = P[:, self.ae].T
        pd = self.spline_slopes(t, pA)
        f, fd = -pA / self.Bxi[:, None], -pd / self.Bxi[:, None]
        xi = np.zeros_like(pA)
        xi[:, 0] = -pA[:, 0] / self.C
        for i, h in enumerate(np.diff(t)):
            E, w0, w0d, w1, w1d = etd_weights(self.lam, float(h)).T
            xi[:, i + 1] = (E * xi[:, i] + w0 * f[:, i] + w0d * fd[:, i] + w1 * f[:, i + 1]
                            + w1d * fd[:, i + 1])
        return np.vstack([xi, P[:, self.mot].T, pd])
