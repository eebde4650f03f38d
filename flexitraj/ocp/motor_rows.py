"""The motor side of an elastic reference as quantities of the NLP.

For every AE joint the deflection obeys the first-order equation (eq. 15)
``Bxi dxi + C xi = -P``, with the fast rate ``lambda = -C / Bxi`` (about -670 1/s for
C = 2e4, Bxi = 30): stiff on any grid a half step is solved on. The NLP carries, at
every collocation point, the extra variables ``e = (ddxi over AE, p over motors, pd over
AE)``: the AE deflections' second derivative, the load torque ``p = P(q, v, a)`` of every
motor joint (tied to the link motion by node rows) and its rate ``pd`` on the AE joints:
the slopes of the C² cubic spline through ``p`` at the points (linear rows, clamped to 0
at the static ends; no second derivatives of the load rate in the NLP, whose per-point
Hessian would otherwise triple in size).

Why ``ddxi`` and not ``xi``: differentiating eq. 15 twice, ``ddxi`` obeys the same
first-order equation, ``d(ddxi)/dt = lambda ddxi + f''`` with ``f = -P / Bxi``, and the
other two follow from it *algebraically* with small coefficients,

    dxi = -(Bxi ddxi + pd) / C,     xi = -(Bxi dxi + p) / C,

whereas from ``xi`` they need ``C / Bxi`` and its square: ``u°`` would depend on ``xi``
with a gain ``I C² / Bxi²`` (4.5e9 I at a hundred times halfstep13_soft's stiffness),
and the NLP's Newton systems with it. Both forms are the same solution: if ``ddxi``
solves its equation and ``dxi``, ``xi`` are defined as above, ``xi`` solves eq. 15 and
``d(xi)/dt = dxi``, ``d(dxi)/dt = ddxi``, from the static start ``dxi(0) = 0``.

Between consecutive points ``ddxi`` is integrated *exactly* for the load interpolated by
the cubic Hermite polynomial of ``(P, dP/dt)`` (exponential time differencing:
``y_1 = e^{lambda h} y_0 + ∫ e^{lambda (h - s)} f''(s) ds``, ``f''`` linear in ``s``;
the moments in closed form, :func:`etd_moments`), stable for any ``lambda h``; the rows
are linear in the decision variables. Then, exactly (eq. 16),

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

_GL_X, _GL_W = np.polynomial.legendre.leggauss(200)
_GL_X = (_GL_X + 1) / 2
_GL_W = _GL_W / 2
REST_RESOLUTION = 0.1
"""Largest ``|lambda| h`` of the last step at which an AE joint keeps its rest row at a
static end (:meth:`MotorSide.resolved_rest`)."""
_CLOSED_FORM = 4.0
"""``|lambda h|`` above which :func:`etd_moments` uses its recurrence (quadrature below)."""


def etd_moments(z: np.ndarray, degree: int = 3) -> np.ndarray:
    """``M_j(z) = ∫_0^1 e^{z (1 - x)} x^j dx`` for ``j = 0 .. degree``.

    For ``|z| > 4`` by the recurrence ``M_0 = (e^z - 1) / z``, ``M_j = (j M_{j-1} - 1) / z``
    (exact, and stable there: each step divides the error by ``|z| / j``); for smaller
    ``|z|`` by 200-point Gauss–Legendre quadrature of the smooth kernel (exact to
    round-off). A quadrature alone cannot resolve the kernel's layer of width ``1 / |z|``
    at ``x = 1`` once ``|z|`` is in the thousands (a hundred times halfstep13_soft's
    stiffness and more).

    Parameters
    ----------
    z : ndarray, shape (k,)
        ``lambda h`` (dimensionless).
    degree : int
        Highest power ``j``.

    Returns
    -------
    ndarray, shape (k, degree + 1)
    """
    z = np.atleast_1d(np.asarray(z, float))
    out = np.empty((z.size, degree + 1))
    big = np.abs(z) > _CLOSED_FORM
    if np.any(big):
        zb = z[big]
        m = np.expm1(zb) / zb
        out[big, 0] = m
        for j in range(1, degree + 1):
            m = (j * m - 1.0) / zb
            out[big, j] = m
    if np.any(~big):
        kern = np.exp(np.outer(z[~big], 1.0 - _GL_X)) * _GL_W        # (k, m)
        out[~big] = kern @ np.vander(_GL_X, degree + 1, increasing=True)
    return out


def etd_curvature_weights(lam: np.ndarray, h: float) -> np.ndarray:
    """Weights of one exact step of ``dy/dt = lam y + f''(t)`` over ``[0, h]``, with
    ``f''`` the second derivative (linear in ``t``) of the cubic Hermite interpolant of
    ``(f0, f0', f1, f1')``: the step of ``ddxi``.

    Parameters
    ----------
    lam : ndarray, shape (k,)
        Rates [1/s].
    h : float
        Step [s].

    Returns
    -------
    ndarray, shape (k, 5)
        ``(E, w0, w0', w1, w1')`` with ``y(h) = E y(0) + w0 f0 + w0' f0' + w1 f1 + w1' f1'``.
    """
    lam = np.atleast_1d(np.asarray(lam, float))
    M0, M1 = etd_moments(lam * h, 1).T
    # h² f'' = f0 (12x - 6) + h f0' (6x - 4) + f1 (6 - 12x) + h f1' (6x - 2)
    return np.column_stack([np.exp(lam * h), (12 * M1 - 6 * M0) / h, 6 * M1 - 4 * M0,
                            (6 * M0 - 12 * M1) / h, 6 * M1 - 2 * M0])


class MotorSide:
    """Index bookkeeping and the linear maps of the motor side of ``model`` (see module).

    Attributes
    ----------
    nA, nu : int
        AE joints and motors (AE + AR).
    size : int
        Rows of the extra block ``e = (ddxi, p, pd)``: ``nA + nu + nA``.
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
        """``e`` (size × K) -> ``ddxi`` (nA × K) [rad/s²], ``p`` (nu × K) [N m], ``pd``
        (nA × K) [N m/s]."""
        nA, nu, o = self.nA, self.nu, self.offset
        return E[o:o + nA, :], E[o + nA:o + nA + nu, :], E[o + nA + nu:o + 2 * nA + nu, :]

    @staticmethod
    def _mul(c, X):
        c = np.asarray(c, float)
        if isinstance(X, np.ndarray):
            return c[:, None] * X
        return ca.mtimes(ca.diag(ca.DM(c)), X)

    def deflections(self, E):
        """The AE deflections ``xi`` [rad], ``dxi`` [rad/s], ``ddxi`` [rad/s²] (each
        nA × K) at the points from ``e`` (module: ``dxi = -(Bxi ddxi + pd) / C``,
        ``xi = -(Bxi dxi + p) / C``); numpy or casadi."""
        dd, p, pd = self.split(E)
        mul = self._mul
        pA = p[self.ae_in_mot.tolist(), :]
        dxi = -mul(1.0 / self.C, mul(self.Bxi, dd) + pd)
        xi = -mul(1.0 / self.C, mul(self.Bxi, dxi) + pA)
        return xi, dxi, dd

    def voltage(self, E, v, a):
        """``u°`` (nu × K) [V] at the points from ``e`` and the link ``v, a`` (n × K);
        numpy or casadi."""
        _, p, _ = self.split(E)
        _, dxi, ddxi = self.deflections(E)
        mul = self._mul
        va, aa = v[self.mot.tolist(), :], a[self.mot.tolist(), :]
        # theta = q - xi on AE rows, q on AR rows
        sel = np.zeros((self.nu, self.nA))
        sel[self.ae_in_mot, np.arange(self.nA)] = 1.0
        if isinstance(E, np.ndarray):
            dth, ddth = va - sel @ dxi, aa - sel @ ddxi
        else:
            dth, ddth = va - ca.mtimes(ca.DM(sel), dxi), aa - ca.mtimes(ca.DM(sel), ddxi)
        return mul(self.I, ddth) + mul(self.B, dth) + mul(self.S, p)

    def resolved_rest(self, h: float) -> np.ndarray:
        """Which AE joints keep their rest row ``dxi(T) = 0`` with a last step of ``h``
        [s]: those whose deflection mode the step resolves, ``|lambda| h <= 0.1``
        (:data:`REST_RESOLUTION`), shape (nA,) bool.

        At a static end the continuous deflection comes to rest over a layer of duration
        about ``1 / |lambda|`` (1.5 ms at C/Bxi = 667 1/s). Steps not much shorter than that
        cannot resolve the layer, and the row would constrain the motion instead (in the
        stiff limit ``dxi(T) = 0`` becomes the load's second derivative vanishing at
        ``T``). Measured on halfstep13_soft, N = 40 (last step 2.7 ms: ``|lambda| h`` =
        0.54 and 1.8): its elastic objective 2.2513 with the row on every AE joint (32
        iterations), 2.0505 without (16; its AE joints made AR: 2.0505); with the AE
        stiffnesses x 100 and the row, 2.2199. Without the row the deflection's rate at ``T`` is
        what the exact steps leave there, and it decays at the rate ``lambda`` after
        ``T``."""
        return np.abs(self.lam) * float(h) <= REST_RESOLUTION

    def linear_rows(self, t, torque_scale: float, voltage_limit: float | None = None,
                    static: tuple = ("start", "end"), end_rates: dict | None = None):
        """``linear(colloc, Z)`` rows for :class:`~flexitraj.ocp.nlp.MechanicalOCP`: the
        exact steps of ``ddxi`` between consecutive points ``t`` (K,), static deflections
        (``dxi = 0``; at ``T`` where the last step resolves the deflection's mode,
        :meth:`resolved_rest`) and a zero load rate at the ends named in ``static`` (a phase of a
        walk joins its neighbours at the others: the caller ties ``xi`` and ``pd``
        across), and ``|u°| <= voltage_limit``.

        ``end_rates`` (``{"start": (nA,), "end": (nA,)}`` [N m/s]): on a moving platform
        the robot at rest relative to it still sees its load change, so the load rate at
        those ends is the given one, and the deflection at ``T`` lags its static value
        (no ``dxi = 0`` row there; at ``t0`` the run starts from the static deflection)."""
        rates = dict(end_rates or {})
        t = np.asarray(t, float)
        steps = np.array([etd_curvature_weights(self.lam, float(h))
                          for h in np.diff(t)])                     # (K-1, nA, 5)
        # each step row in units of the load: divided by its largest gain on p (that
        # gain falls like 1 / |lambda h| as the joint stiffens)
        gain = np.maximum(np.abs(steps[:, :, 1]), np.abs(steps[:, :, 3])) / self.Bxi  # (K-1, nA)
        steps = steps / (gain * torque_scale)[:, :, None]
        coef = [ca.DM(steps[:, :, c].T) for c in range(5)]          # each nA × (K-1)
        lead = ca.DM(1.0 / (gain * torque_scale).T)                 # on ddxi at the step's end
        # the rest rows in units of the load over the horizon: Bxi ddxi ~ pd ~ P / T
        horizon = float(t[-1] - t[0]) / torque_scale

        def rows(colloc, Z):
            dd, p, pd = self.split(Z["e"])
            pA = p[self.ae_in_mot.tolist(), :]
            f = -self._mul(1.0 / self.Bxi, pA)
            fd = -self._mul(1.0 / self.Bxi, pd)
            step = (lead * dd[:, 1:] - coef[0] * dd[:, :-1] - coef[1] * f[:, :-1] - coef[2] * fd[:, :-1]
                    - coef[3] * f[:, 1:] - coef[4] * fd[:, 1:])
            # dxi = 0 at a static end: Bxi ddxi + pd = 0 there
            rest = (self._mul(self.Bxi, dd) + pd) * horizon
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
            out.append((step, 0.0, 0.0,
                        "AE deflection acceleration step (eq. 15 twice differentiated, exact)"))
            if "start" in static:
                out.append((rest[:, 0], 0.0, 0.0, "AE static start (dxi = 0)"))
            if "end" in static and "end" not in rates:
                keep = self.resolved_rest(float(t[-1] - t[-2]))
                if keep.any():
                    out.append((rest[np.flatnonzero(keep).tolist(), -1], 0.0, 0.0,
                                "AE static end (dxi = 0)"))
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
        (K × n): the load rates from its clamped spline, ``ddxi`` by the same exact steps
        from the static start (``dxi = 0``: ``ddxi = -pd / Bxi``)."""
        t = np.asarray(t, float)
        pA = P[:, self.ae].T
        pd = self.spline_slopes(t, pA)
        return np.vstack([self.steps(t, pA, pd), P[:, self.mot].T, pd])

    def steps(self, t, pA, pd, xi0=None) -> np.ndarray:
        """``ddxi`` (nA × K) at the points ``t`` (K,) by the exact steps the NLP's rows
        take, for the AE loads ``pA`` [N m] and their rates ``pd`` [N m/s] (each
        nA × K), from the deflection ``xi0`` (nA,) [rad] at ``t[0]`` (``None``: the
        static start, ``dxi = 0``)."""
        f, fd = -pA / self.Bxi[:, None], -pd / self.Bxi[:, None]
        dd = np.zeros_like(pA, dtype=float)
        if xi0 is None:
            dd[:, 0] = fd[:, 0]
        else:                           # MotorSide.deflections read backwards
            dxi0 = -(self.C * xi0 + pA[:, 0]) / self.Bxi
            dd[:, 0] = -(self.C * dxi0 + pd[:, 0]) / self.Bxi
        for i, h in enumerate(np.diff(t)):
            E, w0, w0d, w1, w1d = etd_curvature_weights(self.lam, float(h)).T
            dd[:, i + 1] = (E * dd[:, i] + w0 * f[:, i] + w0d * fd[:, i] + w1 * f[:, i + 1]
                            + w1d * fd[:, i + 1])
        return dd

    def scales(self, E) -> np.ndarray:
        """Scales (size,) of the motor side's variables from their guess ``e`` (rows from
        :attr:`offset`): ``ddxi`` at least 1e-6 rad/s², ``p`` 1 N m, ``pd`` 10 N m/s;
        sets :attr:`pd_scale` (the end rows of ``pd``) to the last."""
        dd, p, pd = self.split(E)
        self.pd_scale = np.maximum(np.abs(pd).max(axis=1), 10.0)
        return np.concatenate([np.maximum(np.abs(dd).max(axis=1), 1e-6),
                               np.maximum(np.abs(p).max(axis=1), 1.0), self.pd_scale])


def chain_guess(sides: list, times: list, loads: list, *, closing=None) -> list:
    """Motor-side guesses of consecutive phases (a walk's) that meet the rows joining
    them (:func:`~flexitraj.ocp.tasks.walk.walk_links`) and each phase's own
    (:meth:`MotorSide.linear_rows`): one C² spline of the load through every phase and
    ``ddxi`` by the exact steps across the switches, the deflection continuous there.
    Not met: the rest row at the walk's end where it is kept (:meth:`MotorSide.resolved_rest`;
    no shipped walk's grid keeps it), as :meth:`MotorSide.guess` does not.

    At a switch the load may jump (the tree's root changes): the spline's row at the
    switch reads the next phase's load there, the row before it the ending phase's,
    as the NLP's rows do; ``pd`` is the same on both sides. The deflection ``xi`` is
    carried across; ``dxi`` and ``ddxi`` follow from it and the next phase's ``p``,
    ``pd`` (:meth:`MotorSide.deflections` read backwards). Without ``closing`` the walk
    starts and ends at rest: the spline clamped to 0 at the first and last points, the
    deflection static at the start. With it (a periodic gait), the last phase's end
    joins the first one's start relabelled: ``pd`` and ``xi`` at the start are
    ``closing`` times those at the end, and the closing switch's spline row holds.

    Parameters
    ----------
    sides : list of MotorSide
        One per phase, with the same AE joints in the same order.
    times : list of ndarray, each (K_i,)
        Each phase's points [s], from its own start.
    loads : list of ndarray, each (K_i, n)
        The load ``P`` at each phase's points [N m].
    closing : ndarray, shape (nA, nA), optional
        The relabelling of the AE joints from the end to the start (orthogonal: a
        signed permutation).

    Returns
    -------
    list of ndarray, each (2 nA + nu, K_i)
        The rows ``(ddxi, p, pd)`` of each phase, as :meth:`MotorSide.guess`.
    """
    import scipy.sparse as sps
    from scipy.sparse.linalg import spsolve
    nA = sides[0].nA
    times = [np.asarray(t, float) for t in times]
    pA = [np.asarray(P, float)[:, ms.ae].T for ms, P in zip(sides, loads)]
    K = [t.size for t in times]
    Kg = sum(K) - (len(K) - 1)                   # global knots, each switch once
    S = None if closing is None else np.asarray(closing, float)
    nk = Kg - 1 if S is not None else Kg         # periodic: the last knot is S^T (knot 0)
    rows, cols, vals = [], [], []
    rhs = np.zeros(nA * nk)

    def block(eq, j, M):
        """M @ pd[:, j] (M: nA × nA) in the rows ``eq`` (nA of them)."""
        r, c = np.nonzero(M)
        rows.extend(eq + r), cols.extend(nA * j + c), vals.extend(M[r, c])

    def put(eq, j, coef):
        """coef * pd[:, j] in the rows ``eq``."""
        if S is not None and j == Kg - 1:       # pd_end = S^T pd_0
            block(eq, 0, coef * S.T)
        else:
            block(eq, j, coef * np.eye(nA))

    def spline_row(j, pd_prev, h0, h1, p_prev, p_here, p_next):
        eq = nA * j
        put(eq, pd_prev, 1 / h0)
        put(eq, j, 2 * (1 / h0 + 1 / h1))
        put(eq, j + 1, 1 / h1)
        rhs[eq:eq + nA] = 3 * ((p_here - p_prev) / h0 ** 2 + (p_next - p_here) / h1 ** 2)

    j0 = 0
    for i, (t, p) in enumerate(zip(times, pA)):
        for ll in range(1, K[i] - 1):            # the phase's interior knots
            spline_row(j0 + ll, j0 + ll - 1, t[ll] - t[ll - 1], t[ll + 1] - t[ll],
                       p[:, ll - 1], p[:, ll], p[:, ll + 1])
        if i + 1 < len(times):                   # a switch: the next phase's load
            tn, pn = times[i + 1], pA[i + 1]
            j = j0 + K[i] - 1
            spline_row(j, j - 1, t[-1] - t[-2], tn[1] - tn[0], p[:, -2], pn[:, 0], pn[:, 1])
        j0 += K[i] - 1
    if S is None:                                # clamped at the first and last points
        for j in (0, Kg - 1):
            put(nA * j, j, 1.0)
    else:                                        # the closing switch, at knot 0
        t, p, t0, p0 = times[-1], pA[-1], times[0], pA[0]
        g0, g1 = t[-1] - t[-2], t0[1] - t0[0]
        eq = 0
        block(eq, Kg - 2, S / g0)                # (S pd_last[-2]) / g0
        put(eq, 0, 2 * (1 / g0 + 1 / g1))
        put(eq, 1, 1 / g1)
        rhs[0:nA] = 3 * ((p0[:, 0] - S @ p[:, -2]) / g0 ** 2 + (p0[:, 1] - p0[:, 0]) / g1 ** 2)
    A = sps.csr_matrix((vals, (rows, cols)), shape=(nA * nk, nA * nk))
    x = np.atleast_1d(spsolve(A.tocsc(), rhs)) if nk > 1 else np.zeros(nA * nk)
    pd_g = x.reshape(nk, nA).T
    if S is not None:
        pd_g = np.hstack([pd_g, S.T @ pd_g[:, :1]])
    pds, j0 = [], 0
    for i in range(len(times)):
        pds.append(pd_g[:, j0:j0 + K[i]])
        j0 += K[i] - 1

    def run(xi0):
        """ddxi of every phase from the deflection ``xi0`` at the start (None: static),
        ``xi`` carried across each switch; and ``xi`` at the end."""
        dds, xi = [], xi0
        for ms, t, p, pd in zip(sides, times, pA, pds):
            dd = ms.steps(t, p, pd, xi)
            dxi = -(ms.Bxi * dd[:, -1] + pd[:, -1]) / ms.C
            xi = -(ms.Bxi * dxi + p[:, -1]) / ms.C
            dds.append(dd)
        return dds, xi

    if S is None:
        dds, _ = run(None)
    else:                                        # xi_0 = S xi_end, xi_end affine in xi_0
        r0 = run(np.zeros(nA))[1]
        Phi = np.column_stack([run(e)[1] - r0 for e in np.eye(nA)])
        xi0 = np.linalg.solve(np.eye(nA) - S @ Phi, S @ r0)
        dds, _ = run(xi0)
    return [np.vstack([dd, np.asarray(P, float)[:, ms.mot].T, pd])
            for dd, ms, P, pd in zip(dds, sides, loads, pds)]
