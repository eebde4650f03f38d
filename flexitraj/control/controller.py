"""The sampled joint controller of DESIGN §1 (seed eqs. 18–19).

Every ``dt`` the controller reads the motor angles and velocities and computes, per
motor (``motor_names`` order)::

    u = u° + Kp (theta° - theta) + Kv (dtheta° - dtheta)        [V]

where ``theta`` is the motor angle of an AE joint and the link angle ``q`` of an AR
joint; ``u`` is then held constant until the next sample (zero-order hold).

The same law is available on numpy arrays (:meth:`Controller.__call__`) and as a casadi
expression (:meth:`Controller.expression`, used inside the compiled closed-loop step of
:mod:`flexitraj.simulation.closed_loop`, where the gains are inputs so one compiled step serves every
gain setting).

:func:`sampling_margin` checks DESIGN §10's stability limit of the discrete velocity
loop, ``dt < 2 I / (Kv + B)``.

Control laws (``[control] law``)
--------------------------------
Every law is sampled every ``dt`` with zero-order hold and runs inside the compiled
closed-loop step of :mod:`flexitraj.simulation.closed_loop` (its time-varying data enter as
per-period inputs of ``mapaccum``: no Python per step); the MuJoCo plants apply the same
law once per period in numpy (:meth:`flexitraj.control.laws.base.ControlLaw.output`).

``pd`` (default; seed eqs. 18–19; sensors: motor encoders)
    ``u = u° + Kp (theta° - theta) + Kv (dtheta° - dtheta)``.
``pd+torque`` (sensors: motor encoders and the spring's torque, i.e. its deflection)
    ``u = u° + Kp (theta° - theta) + Kv (dtheta° - dtheta) + Kt (tau_s° - tau_s)`` with
    ``tau_s = C xi + Bxi dxi`` the torque of the series elastic element on AE motors
    (0 on AR motors), measured with the plant's true ``C``, ``Bxi`` (an ideal torque
    sensor), and ``tau_s° = -P°`` the spring torque the reference needs (eq. 15). This
    is the torque loop of series-elastic actuators (Pratt & Williamson, "Series elastic
    actuators", IROS 1995) combined with motor-position PD as in the DLR arms'
    joint-torque feedback (Albu-Schäffer, Ott & Hirzinger, "A unified passivity-based
    control framework for position, torque and impedance control of flexible joint
    robots", IJRR 26(1), 2007). With the sign of eq. 16 (``u = I ddtheta + B dtheta -
    S tau_s``) a positive ``Kt`` removes part of the spring's load from the motor
    (``Kt = S`` removes all of it: the motor then sees ``tau_s°`` instead of
    ``tau_s``), a negative ``Kt`` is the torque-tracking feedback of Pratt & Williamson
    and the inertia-reducing torque feedback of Albu-Schäffer et al. (a spring torque
    above ``tau_s°`` drives the motor to relieve it). ``Kt = 0`` gives exactly ``pd``
    (bitwise: the term is added last). Through ``Bxi dxi`` the term adds ``-Kt Bxi`` to
    the motor's velocity gain, so the sampling limit of DESIGN §10 becomes
    ``dt < 2 I / (Kv + B - Kt Bxi)`` (:func:`torque_sampling_margin`): with the seed's
    numbers ``Kt > -0.36 V/(N m)`` at 1 ms; measured on halfstep13: -0.3 runs, -0.5
    diverges. Default ``Kt = -0.2`` (90 % of the limit).
``tvlqr`` (sensors: motor and link encoders, full state)
    ``u_k = u°_k - K_k (x_k - x°_k)``, ``x = (q, dq, theta_AE, dtheta_AE)``, with the
    time-varying LQR gains of :func:`flexitraj.control.lqr.tvlqr` (design model: the
    reference's estimated elastic model; ZOH-exact discretization; backward Riccati
    from the DARE of the final posture).
``pd+zmp`` (sensors: motor encoders and the ground reaction, i.e. a force plate or the stance foot's force/torque sensor)
    ``pd`` with the stance-ankle motor references corrected in proportion to the
    measured ZMP error: ``theta°_a <- theta°_a + G (zmp - zmp°)``, with
    ``G = -k pinv(S)``, ``S = d zmp / d theta°_a`` the instantaneous sensitivity of the
    ZMP to the stance-ankle motor references at the reference's start posture (through
    the ankle torque: :func:`zmp_sensitivity`), and ``k = zmp_gain``: the correction
    moves the ZMP back by the fraction ``k`` of the measured error (the sign follows
    from the model, not from the joint axes' conventions). The *static* sensitivity
    (the CoM's ground projection moving with the ankle angle) is about 200 times smaller
    and of the opposite sign on halfstep13: a law built on it pushes the ZMP the wrong
    way at once and diverged at every gain tried (0.02 to 1). This is the ankle strategy of humanoid ZMP stabilizers (Kajita et al.,
    "Biped walking stabilization based on linear inverted pendulum tracking", IROS
    2010; Nagasaka's ZMP damping control). The ZMP is measured at ``t_k`` from the
    state and the input held over the previous period (the reading just before the
    sample: no algebraic loop).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import casadi as ca
import numpy as np

from flexitraj.description.types import Control
from flexitraj.model.dynamics import armature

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


def spring_torque(model, x, *, stiffness=None, damping=None):
    """``tau_s = C xi + Bxi dxi`` [N m] of the series elastic element of each motor
    (``motor_names`` order; 0 on AR motors) with ``model``'s ``C``, ``Bxi``.

    ``x`` may be a casadi expression (returns a casadi column) or a numpy array
    (..., nx) (returns (..., nu)). ``stiffness``, ``damping`` (n,) over
    ``joint_names`` replace the model's (casadi symbols too, e.g. the slices of the
    parameter input ``p`` of a compiled closed loop).
    """
    n, e = model.n, model.n_theta
    ae = [int(i) for i in model.index_AE]
    C = np.asarray(model.stiffness, float)[ae] if stiffness is None else stiffness[ae]
    Bx = np.asarray(model.damping, float)[ae] if damping is None else damping[ae]
    if isinstance(x, (ca.SX, ca.MX, ca.DM)):
        out, ia = [], 0
        for is_ae in model.motor_is_AE:
            if is_ae:
                i = ae[ia]
                out.append(C[ia] * (x[i] - x[2 * n + ia])
                           + Bx[ia] * (x[n + i] - x[2 * n + e + ia]))
                ia += 1
            else:
                out.append(ca.DM(0.0) * x[0])
        return ca.vertcat(*out) if out else x[0:0]
    x = np.asarray(x, float)
    q, dq, th, dth = model.split_state(x)
    tau = np.zeros(x.shape[:-1] + (model.nu,))
    tau[..., model.motor_is_AE] = C * (q[..., ae] - th) + Bx * (dq[..., ae] - dth)
    return tau


def stance_ankles(model) -> tuple[str, ...]:
    """The default ``zmp_joints``: the motor joints with fewer than two motor joints
    between them and the ground (on a leg standing on its sole: the ankle roll and
    pitch)."""
    parent = {j.name: j.parent for j in model.robot.joints}
    motors = set(model.motor_names)
    out = []
    for nm in model.motor_names:
        count, p = 0, parent.get(nm)
        while p is not None and p != "ground":
            count += p in motors
            p = parent.get(p)
        if count < 2:
            out.append(nm)
    return tuple(out)


def zmp_sensitivity(model, q, joints, kp) -> np.ndarray:
    """``S = d zmp / d theta°_a`` (2, n_a) [m/rad]: the instantaneous change of the ZMP
    when the motor references of ``joints`` change, at the static posture ``q``.

    A reference change ``d`` changes the joint torque by ``k_a d``, with ``k_a`` the
    stiffness of the position servo ``Kp/S`` [N m/rad] (AR), in series with the spring
    ``C`` (AE); the torque accelerates the robot, ``ddq = H_eff⁻¹ e_a k_a d`` (``H`` plus
    the AR motors' armature ``I/S``), and the ground wrench, hence the ZMP, follows
    (central differences in ``ddq``, step 1e-3 rad/s²). LE joints (a compliant sole)
    are held still (their rows removed from ``H_eff``): through a free spring hinge
    an internal torque reaches the ground only as the spring deflects, so the
    rigid-sole sensitivity is the one the correction acts through."""
    q = np.asarray(q, float)
    jn, mn = list(model.joint_names), list(model.motor_names)
    ar = np.asarray(model.index_AR, int)
    H = np.array(model.mass_matrix(q), float) + np.diag(armature(model))
    # LE joints (a compliant sole) are held: through a free hinge an internal torque
    # cannot reach the ground at once, the spring passes it on over its own mode
    free = np.setdiff1d(np.arange(model.n), np.asarray(model.index_LE, int))
    z = np.zeros(model.n)
    S = np.zeros((2, len(joints)))
    for c, nm in enumerate(joints):
        i, k = jn.index(nm), mn.index(nm)
        servo = float(kp[k]) / float(model.motor_S[k])
        ka = servo if i in ar else 1.0 / (1.0 / servo + 1.0 / float(model.stiffness[i]))
        e = np.zeros(model.n)
        e[i] = 1.0
        a = np.zeros(model.n)                     # ddq per rad of reference change,
        a[free] = np.linalg.solve(H[np.ix_(free, free)], e[free]) * ka   # LE held
        h = 1e-3 / max(np.max(np.abs(a)), 1e-300)
        zp = np.ravel(model.zmp(q, z, a * h))
        zm = np.ravel(model.zmp(q, z, -a * h))
        S[:, c] = (zp - zm) / (2 * h)
    return S


def zmp_gain_matrix(model, q, joints, gain: float, kp) -> np.ndarray:
    """``G`` (nu, 2) [rad/m] of ``pd+zmp``: ``-gain pinv(S)`` on the rows of ``joints``
    (:func:`zmp_sensitivity` at posture ``q``), 0 elsewhere: the correction
    ``G (zmp - zmp°)`` moves the ZMP back by the fraction ``gain`` of its error."""
    S = zmp_sensitivity(model, q, joints, kp)
    G = np.zeros((model.nu, 2))
    rows = [list(model.motor_names).index(nm) for nm in joints]
    G[rows] = -float(gain) * np.linalg.pinv(S)
    return G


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


def torque_sampling_margin(model, control, kt, *, warn: bool = True) -> np.ndarray:
    """``dt (Kv + B - Kt Bxi) / (2 I)`` per motor: :func:`sampling_margin` of the
    ``pd+torque`` law, whose spring-torque term adds ``-Kt Bxi`` to the velocity gain
    of each AE motor. Warns above :data:`MARGIN_WARNING`."""
    c = control if isinstance(control, Controller) else Controller.from_control(control)
    extra = np.zeros(model.nu)
    ae = np.asarray(model.index_AE, int)
    extra[model.motor_is_AE] = -np.asarray(kt, float)[model.motor_is_AE] * model.damping[ae]
    denom = c.kv + np.asarray(model.motor_B, float) + extra
    margin = c.dt * denom / (2.0 * np.asarray(model.motor_I, float))
    if warn and margin.size and np.max(margin) > MARGIN_WARNING:
        bad = [f"{nm} ({r:.2f})" for nm, r in zip(model.motor_names, margin)
               if r > MARGIN_WARNING]
        warnings.warn(
            f"pd+torque: control period dt = {c.dt * 1e3:.4g} ms is above "
            f"{MARGIN_WARNING:.0%} of the stability limit 2 I/(Kv + B - Kt Bxi) on: "
            f"{', '.join(bad)}; the closed loop may diverge", RuntimeWarning, stacklevel=2)
    return margin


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
