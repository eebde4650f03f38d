"""Reference trajectories ``q°, theta°, xi°, u°`` and their sampling at any time.

A :class:`Reference` holds the collocation solution (link side) and, for an
elastic reference, the motor side from :mod:`flexitraj.motor` on a fine grid.
:meth:`Reference.sample` evaluates everything at arbitrary times, consistently
with the collocation polynomials (cubic Hermite states for Hermite–Simpson).

Arrays follow the *problem's* configuration: ``q`` over ``joint_names`` (the
non-LR joints of the problem's robot) and ``u``, ``theta`` over ``motor_names``.
For a rigid reference, LE joints stay at their rest angle and ``xi° = 0``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .dynamics import ElasticModel
from .motor import integrate_deflection, load_rate_function
from .ocp.transcription import Collocation, _hermite


@dataclass(frozen=True)
class ReferenceSample:
    """A reference evaluated at ``m`` times; every array is time-first.

    Attributes
    ----------
    t : (m,) [s]
    q, dq, ddq : (m, n) [rad, rad/s, rad/s²] over ``joint_names``
    xi : (m, n) [rad] deflection (0 on AR joints)
    theta, dtheta, ddtheta : (m, nu) motor angles over ``motor_names`` (theta = q on AR)
    u : (m, nu) [V] feed-forward input ``u°``
    load : (m, n) [N m] load torque ``P°``
    wrench : (m, 6) [N, N m] on the platform (force, moment about the ground origin)
    zmp : (m, 2) [m]
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    xi: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    ddtheta: np.ndarray
    u: np.ndarray
    load: np.ndarray
    wrench: np.ndarray
    zmp: np.ndarray


@dataclass(eq=False)
class Reference:
    """A synthesized reference (result of :func:`flexitraj.synthesize`).

    Attributes
    ----------
    kind : {"rigid", "elastic"}
    status : str
        IPOPT's return status.
    success : bool
    duration : float
        T [s].
    t : ndarray
        The collocation grid (knots and, for Hermite–Simpson, midpoints).
    scheme : str
    joint_names, motor_names : tuple of str
    model : ElasticModel
        The model the reference's motor side was computed with (for an elastic
        reference: the *estimated* elasticity).
    q, v, a : ndarray, shape (n, n_points)
        Collocation values of the link motion.
    knots : ndarray, shape (N + 1,), optional
        Interval boundaries [s] (default: uniform).
    t_fine, xi_fine : ndarray
        Motor-side grid of the AE deflections (elastic kind), shape (m,), (m, n_AE).
    stats : dict
        Solver figures: iterations, objective, build/solve times, max violation.
    """

    kind: str
    status: str
    success: bool
    duration: float
    scheme: str
    intervals: int
    model: ElasticModel
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    t_fine: np.ndarray = field(default_factory=lambda: np.zeros(0))
    xi_fine: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    stats: dict = field(default_factory=dict)
    elasticity_estimate: float = 1.0
    knots: np.ndarray | None = None

    def __post_init__(self):
        self.colloc = Collocation(scheme=self.scheme, intervals=self.intervals,
                                  duration=self.duration, knots=self.knots)
        self.knots = self.colloc.knot_times
        self._dP = None

    @property
    def t(self) -> np.ndarray:
        return self.colloc.t

    @property
    def joint_names(self):
        return self.model.joint_names

    @property
    def motor_names(self):
        return self.model.motor_names

    def link_motion(self, t):
        """``q, dq, ddq, jerk`` at times ``t``, each (m, n)."""
        return self.colloc.sample(self.q, self.v, self.a, np.atleast_1d(np.asarray(t, float)))

    def sample(self, t) -> ReferenceSample:
        """Evaluate the reference at times ``t`` (scalar or (m,) array) [s]."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        m = self.model
        tc = np.clip(t, 0.0, self.duration)   # the reference holds its end state beyond [0, T]
        q, dq, ddq, jerk = self.link_motion(tc)
        P, w = m.evaluate("load_and_wrench", q, dq, ddq) if m.force_point is None else \
            m.evaluate("load_and_wrench", q, dq, ddq, np.zeros(6))
        P, w = np.atleast_2d(P), np.atleast_2d(w)
        xi = np.zeros_like(q)
        xi[:, m.index_LE] = q[:, m.index_LE] - m.q_rest[m.index_LE]
        dxi = np.zeros_like(q)
        dxi[:, m.index_LE] = dq[:, m.index_LE]
        ddxi = np.zeros_like(q)
        ddxi[:, m.index_LE] = ddq[:, m.index_LE]
        ae = m.index_AE
        if self.kind == "elastic" and ae.size:
            if self.t_fine.size < 2:
                raise ValueError("the motor side of this elastic reference was not computed "
                                 "(the partial result of a failed solve?): call "
                                 "compute_motor_side() first, or sample link_motion(t) only")
            C, B = m.stiffness[ae], m.damping[ae]
            x_ae, dx_ae, ddx_ae = self._deflection(tc, q, dq, ddq, jerk, P, C, B)
            xi[:, ae], dxi[:, ae], ddxi[:, ae] = x_ae, dx_ae, ddx_ae
        mot = m.index_motor
        theta = q[:, mot] - xi[:, mot]
        dtheta = dq[:, mot] - dxi[:, mot]
        ddtheta = ddq[:, mot] - ddxi[:, mot]
        u = m.motor_I * ddtheta + m.motor_B * dtheta + m.motor_S * P[:, mot]
        zmp = np.stack([-w[:, 4] / w[:, 2], w[:, 3] / w[:, 2]], axis=1)
        return ReferenceSample(t=t, q=q, dq=dq, ddq=ddq, xi=xi, theta=theta, dtheta=dtheta,
                               ddtheta=ddtheta, u=u, load=P, wrench=w, zmp=zmp)

    def _deflection(self, t, q, dq, ddq, jerk, P, C, B):
        m = self.model
        ae = m.index_AE
        if self._dP is None:
            self._dP = load_rate_function(m)
        dP = np.atleast_2d(m.evaluate(self._dP, q, dq, ddq, jerk))[:, ae]
        tf, xf = self.t_fine, self.xi_fine
        # cubic Hermite on the fine grid, slopes from the ODE itself
        i = np.clip(np.searchsorted(tf, t, side="right") - 1, 0, len(tf) - 2)
        h = tf[i + 1] - tf[i]
        s = ((t - tf[i]) / h)[:, None]
        Pf = self._P_fine
        d0 = (-Pf[i] - C * xf[i]) / B
        d1 = (-Pf[i + 1] - C * xf[i + 1]) / B
        xi = _hermite(xf[i], d0, xf[i + 1], d1, h[:, None], s)
        dxi = (-P[:, ae] - C * xi) / B
        ddxi = (-dP - C * dxi) / B
        return xi, dxi, ddxi

    def compute_motor_side(self, *, dt_fine: float = 1.0e-4) -> None:
        """Integrate the AE deflections ``Bxi dxi + C xi = -P°`` on a fine grid."""
        m = self.model
        ae = m.index_AE
        steps = max(int(np.ceil(self.duration / dt_fine)), 2)
        tf = np.linspace(0.0, self.duration, steps + 1)
        # the knots too (the jerk of q° jumps there); no step shorter than dt_fine / 100
        knots = self.colloc.knot_times
        near = np.abs(tf[:, None] - knots[None, :]).min(axis=1) < 1e-2 * (tf[1] - tf[0])
        tf = np.union1d(tf[~near], knots)
        q, dq, ddq, _ = self.link_motion(tf)
        P = np.atleast_2d(m.evaluate("load_torque", q, dq, ddq))
        C, B = m.stiffness[ae], m.damping[ae]
        if np.any(B <= 0):
            bad = [m.joint_names[i] for i in ae[B <= 0]]
            raise ValueError(f"the elastic reference needs damping > 0 on AE joints: {bad}")
        xi0 = -P[0, ae] / C
        self.t_fine = tf
        self.xi_fine = integrate_deflection(P[:, ae], tf, C, B, xi0)
        self._P_fine = P[:, ae]

    @property
    def _P_fine(self):
        if getattr(self, "_P_fine_cache", None) is None:
            m = self.model
            q, dq, ddq, _ = self.link_motion(self.t_fine)
            self._P_fine_cache = np.atleast_2d(m.evaluate("load_torque", q, dq, ddq))[:, m.index_AE]
        return self._P_fine_cache

    @_P_fine.setter
    def _P_fine(self, value):
        self._P_fine_cache = value
