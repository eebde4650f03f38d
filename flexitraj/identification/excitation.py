"""Excitation: a motion about a standing posture that makes the springs deflect.

The excitation is a sum of sines (a multisine) in each motor's reference angle
``theta°``, about the static posture ``q0`` (the half step's start posture with the
swing sole lifted, or the zero posture of a problem without a task), faded in and out
with a ``sin²`` window so that the motion starts and ends at rest::

    theta°_k(t) = theta0_k + w(t) sum_i a_ki sin(2 pi f_i t + phi_ki)

Every motor gets its own harmonics of the base frequency ``1 / period`` inside the
band (interleaved: the motors' signals are orthogonal over a period), Schroeder
phases (a low crest factor) and amplitudes ``a ∝ f^-1.5`` (between a flat velocity and a
flat acceleration spectrum).
The feed-forward voltage is the static one that holds ``q0`` plus the motor's own
inertia and viscous terms, ``u° = u0 + I ddtheta° + B dtheta°``; the controller of the
problem (``[control]``) tracks ``theta°``, and the links answer through the springs.

The amplitude is checked on flexitraj's own plant with the problem's nominal model
before the run (:func:`excite`): scaled down until the ZMP stays inside the foot (its
rectangle shrunk by ``zmp_margin``) and every joint inside its limits.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexitraj.description.types import Problem
from flexitraj.errors import ProblemError, SolverError
from flexitraj.model.cache import cached_model
from flexitraj.model.dynamics import ElasticModel
from flexitraj.reference.trajectory import ReferenceSample

#: how far the swing sole is lifted above the half step's start A in the standing
#: posture [m] (so that the swinging foot never reaches the floor)
SWING_LIFT = 0.05
#: trials of an amplitude on flexitraj's own plant before :func:`design` gives up
MAX_SCALINGS = 12
#: the amplitude factor of the small run that balances the motors' shares of the ZMP
PROBE_SCALE = 1e-3


def standing_posture(problem: Problem, model: ElasticModel | None = None) -> np.ndarray:
    """The static posture ``q0`` (n,) [rad] over ``joint_names`` the excitation is about.

    With a half-step ``[task]``: the static posture (centre of mass over the ZMP target,
    swing foot flat, LE springs in equilibrium) with the swing point :data:`SWING_LIFT`
    above the task's start A (:func:`flexitraj.ocp.tasks.halfstep.static_pose`). Without a
    task: zero, moved inside any limit it touches.
    """
    from flexitraj.ocp.tasks.halfstep import default_guess, static_pose
    model = model or cached_model(problem.robot)
    task = problem.task
    if task is None or getattr(task, "kind", "halfstep") != "halfstep":
        return default_guess(model)
    target = np.asarray(task.start, float) + np.array([0.0, 0.0, SWING_LIFT])
    return static_pose(model, task, target=target, q_guess=default_guess(model))


def spring_frequencies(model: ElasticModel, q0: np.ndarray) -> np.ndarray:
    """Each elastic joint's own natural frequency [Hz] at ``q0``: ``sqrt(C / H_jj) / 2 pi``
    (its link swinging on its spring, the other joints held), over ``joint_names``
    (NaN on AR joints)."""
    H = model.mass_matrix(q0)
    f = np.full(model.n, np.nan)
    for i, ty in enumerate(model.types):
        if ty in ("AE", "LE"):
            f[i] = np.sqrt(model.stiffness[i] / H[i, i]) / (2 * np.pi)
    return f


@dataclass(frozen=True, eq=False)
class Excitation:
    """A multisine excitation of the motor references about a static posture.

    It has what :func:`flexitraj.simulate` reads of a reference (``sample``, ``duration``,
    ``kind``, ``model``, ``joint_names``, ``motor_names``).

    Attributes
    ----------
    model : ElasticModel
        The nominal model the posture and the feed-forward come from.
    q0 : (n,) [rad]
        The static posture over ``joint_names``.
    theta0, u0 : (nu,) [rad, V]
        Its motor angles and static voltages over ``motor_names``.
    frequencies : (nu, h) [Hz]
        Each motor's harmonics (NaN pads motors with fewer).
    amplitudes, phases : (nu, h) [rad, rad]
    duration : float [s]
    period : float [s]
        The base period: every frequency is a multiple of ``1 / period``.
    ramp : float [s]
        Length of the ``sin²`` fade-in and fade-out.
    """

    model: ElasticModel
    q0: np.ndarray
    theta0: np.ndarray
    u0: np.ndarray
    frequencies: np.ndarray
    amplitudes: np.ndarray
    phases: np.ndarray
    duration: float
    ramp: float
    period: float
    kind: str = "excitation"

    @property
    def joint_names(self) -> tuple:
        return tuple(self.model.joint_names)

    @property
    def motor_names(self) -> tuple:
        return tuple(self.model.motor_names)

    def scaled(self, factor: float) -> "Excitation":
        """The same excitation with every amplitude times ``factor``."""
        return Excitation(self.model, self.q0, self.theta0, self.u0, self.frequencies,
                          self.amplitudes * factor, self.phases, self.duration, self.ramp,
                          self.period)

    def peaks(self) -> np.ndarray:
        """Each motor's peak deviation (nu,) [rad] from ``theta0`` over one period."""
        t = self.ramp + np.arange(int(round(self.period / 1e-3))) * 1e-3
        return np.max(np.abs(self.motion(t)[0] - self.theta0), axis=0)

    def capped(self, max_amplitude: float) -> "Excitation":
        """The same excitation with each motor's peak deviation at most ``max_amplitude``."""
        g = np.minimum(1.0, max_amplitude / np.maximum(self.peaks(), 1e-300))
        return Excitation(self.model, self.q0, self.theta0, self.u0, self.frequencies,
                          self.amplitudes * g[:, None], self.phases, self.duration, self.ramp,
                          self.period)

    def _window(self, t):
        r = self.ramp
        T = self.duration
        s = np.clip(np.minimum(t, T - t) / r, 0.0, 1.0) if r > 0 else np.ones_like(t)
        w = np.sin(0.5 * np.pi * s) ** 2
        ds = np.where((t > 0) & (t < r), 1.0 / r, 0.0) - np.where((t > T - r) & (t < T), 1.0 / r, 0.0)
        dw = np.pi * np.sin(0.5 * np.pi * s) * np.cos(0.5 * np.pi * s) * ds
        d2w = 0.5 * np.pi ** 2 * np.cos(np.pi * s) * ds ** 2
        return w, dw, d2w

    def motion(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``theta°, dtheta°, ddtheta°`` (m, nu) [rad, rad/s, rad/s²] at times ``t`` (m,)."""
        t = np.atleast_1d(np.asarray(t, float))
        f = np.nan_to_num(self.frequencies)
        a = np.where(np.isfinite(self.frequencies), self.amplitudes, 0.0)
        om = 2 * np.pi * f                                        # (nu, h)
        arg = om[None] * t[:, None, None] + self.phases[None]     # (m, nu, h)
        s = np.sum(a * np.sin(arg), axis=2)
        ds = np.sum(a * om * np.cos(arg), axis=2)
        d2s = -np.sum(a * om ** 2 * np.sin(arg), axis=2)
        w, dw, d2w = (x[:, None] for x in self._window(t))
        return (self.theta0 + w * s, dw * s + w * ds, d2w * s + 2 * dw * ds + w * d2s)

    def sample(self, t) -> ReferenceSample:
        """The excitation at times ``t`` as a :class:`~flexitraj.ReferenceSample`: the motor
        side planned (``theta°, dtheta°, u°``), the link side that of the static posture
        moved with its motors (the springs' static deflection kept)."""
        t = np.atleast_1d(np.asarray(t, float))
        m, model = len(t), self.model
        th, dth, ddth = self.motion(t)
        u = self.u0 + model.motor_I * ddth + model.motor_B * dth
        q = np.tile(self.q0, (m, 1))
        dq = np.zeros_like(q)
        ddq = np.zeros_like(q)
        q[:, model.index_motor] += th - self.theta0
        dq[:, model.index_motor] = dth
        ddq[:, model.index_motor] = ddth
        x0 = model.static_state(self.q0)
        xi0 = model.deflection(self.q0, model.split_state(x0)[2])
        P0 = model.bias(self.q0, np.zeros(model.n))
        w0 = model.ground_wrench(self.q0, np.zeros(model.n), np.zeros(model.n)) \
            if model.force_point is None else model.ground_wrench(
                self.q0, np.zeros(model.n), np.zeros(model.n), np.zeros(6))
        z0 = np.array([-w0[4] / w0[2], w0[3] / w0[2]]) if abs(w0[2]) > 0 else np.zeros(2)
        return ReferenceSample(t=t, q=q, dq=dq, ddq=ddq, xi=np.tile(xi0, (m, 1)), theta=th,
                               dtheta=dth, ddtheta=ddth, u=u, load=np.tile(P0, (m, 1)),
                               wrench=np.tile(w0, (m, 1)), zmp=np.tile(z0, (m, 1)))


def multisine(problem: Problem, *, duration: float = 4.0, band=(0.5, 40.0),
              period: float | None = None, amplitude: float = 0.01, slope: float = 1.5,
              ramp: float = 0.3,
              seed: int = 0, model: ElasticModel | None = None,
              q0: np.ndarray | None = None) -> Excitation:
    """A multisine excitation of every motor of ``problem`` about its standing posture.

    Parameters
    ----------
    problem : Problem
    duration : float
        Length of the run [s], fades included.
    band : (float, float)
        Lowest and highest frequency [Hz]; the harmonics of ``1 / period`` inside it are
        dealt out to the motors in turn.
    period : float, optional
        Base period [s] (default: ``duration - 2 ramp``, at least 1 s).
    amplitude : float
        Peak of each motor's multisine [rad] before the window.
    slope : float
        The harmonics' amplitudes fall as ``f ** -slope`` (1: a flat velocity spectrum,
        2: a flat acceleration spectrum).
    ramp : float
        Fade-in and fade-out [s].
    seed : int
        Seeds the random offset of the Schroeder phases of each motor.
    model : ElasticModel, optional
        The nominal model (default: ``problem.robot``'s).
    q0 : ndarray (n,), optional
        The posture (default: :func:`standing_posture`).

    Returns
    -------
    Excitation

    Raises
    ------
    ProblemError
        A band, duration or amplitude that cannot make an excitation.
    """
    model = model or cached_model(problem.robot)
    lo, hi = (float(b) for b in band)
    if not (np.isfinite(duration) and duration > 2 * ramp >= 0):
        raise ProblemError(f"expected a duration longer than twice the ramp ({2 * ramp:g} s), "
                           f"got {duration!r}", field="duration")
    if not (0 < lo < hi):
        raise ProblemError(f"expected 0 < low < high [Hz], got {band!r}", field="band")
    nyquist = 0.5 / problem.control.dt
    if hi >= nyquist:
        raise ProblemError(f"the band's top {hi:g} Hz is not below the control rate's "
                           f"Nyquist frequency {nyquist:g} Hz", field="band")
    if not (np.isfinite(amplitude) and amplitude > 0):
        raise ProblemError(f"expected a positive amplitude [rad], got {amplitude!r}",
                           field="amplitude")
    if model.nu == 0:
        raise ProblemError("the robot has no motor to excite", field="joints")
    period = max(1.0, duration - 2 * ramp) if period is None else float(period)
    f0 = 1.0 / period
    harmonics = np.arange(max(1, int(np.ceil(lo / f0 - 1e-9))), int(np.floor(hi / f0 + 1e-9)) + 1)
    nu = model.nu
    if harmonics.size < nu:
        raise ProblemError(f"the band {lo:g}-{hi:g} Hz holds {harmonics.size} harmonics of "
                           f"1/{period:g} s, fewer than the {nu} motors: widen it or "
                           "lengthen the period", field="band")
    h = int(np.ceil(harmonics.size / nu))
    F = np.full((nu, h), np.nan)
    for k in range(nu):
        fk = harmonics[k::nu] * f0
        F[k, :fk.size] = fk
    rng = np.random.default_rng(seed)
    A = np.zeros((nu, h))
    Ph = np.zeros((nu, h))
    for k in range(nu):
        ok = np.isfinite(F[k])
        nk = int(ok.sum())
        i = np.arange(1, nk + 1)
        Ph[k, :nk] = -np.pi * i * (i - 1) / nk + rng.uniform(0, 2 * np.pi)   # Schroeder
        a = F[k, ok] ** -float(slope)
        tt = np.linspace(0, period, 4000, endpoint=False)
        peak = np.max(np.abs(np.sin(2 * np.pi * F[k, ok][None] * tt[:, None] + Ph[k, ok]) @ a))
        A[k, :nk] = a * amplitude / peak
    q0 = standing_posture(problem, model) if q0 is None else np.asarray(q0, float)
    x0 = model.static_state(q0)
    qs, _, th_ae, _ = model.split_state(x0)
    theta0 = model.motor_angles(qs, th_ae)
    P0 = model.bias(qs, np.zeros(model.n))
    u0 = model.motor_S * P0[model.index_motor]
    return Excitation(model, qs, theta0, u0, F, A, Ph, float(duration), float(ramp), period)


def zmp_room(problem: Problem, z0, zmp_margin: float) -> np.ndarray:
    """How far (2,) [m] the ZMP may move from ``z0`` in x and y and stay inside the foot
    shrunk by ``zmp_margin`` [m]."""
    foot = problem.robot.foot
    half = 0.5 * np.asarray(foot.size, float) - zmp_margin
    if np.any(half <= 0):
        raise ProblemError(f"zmp_margin {zmp_margin:g} m leaves no foot", field="zmp_margin")
    room = half - np.abs(np.asarray(z0, float) - np.asarray(foot.center, float))
    if np.any(room <= 0):
        raise ProblemError("the standing posture's ZMP is outside the foot", field="posture")
    return room


def check_excitation(problem: Problem, sim, *, q0: np.ndarray, zmp_margin: float = 0.03,
                     limit_margin: float = 0.05) -> tuple[float, str]:
    """How far the excitation run ``sim`` may be scaled: the largest factor (≤ 1 when it
    breaks a bound) that keeps its ZMP inside the foot shrunk by ``zmp_margin`` [m] and
    every joint ``limit_margin`` [rad] inside its limits, by linear scaling of the
    deviations from the standing posture ``q0``; and what bounds it. A problem without
    a task stands on no foot: its ZMP is not checked."""
    factors = {}
    if problem.task is not None:
        z0 = sim.zmp[0]
        dz = np.abs(sim.zmp - z0)
        room = zmp_room(problem, z0, zmp_margin)
        factors["the ZMP"] = float(np.min(room / np.maximum(dz.max(axis=0), 1e-12)))
    joints = {j.name: j for j in problem.robot.joints}
    for i, nm in enumerate(sim.joint_names):
        lim = joints[nm].limits.q
        if not lim:
            continue
        dq = sim.q[:, i] - q0[i]
        up, dn = lim[1] - limit_margin - q0[i], q0[i] - lim[0] - limit_margin
        if dq.max() > 0:
            factors[f"{nm}'s upper limit"] = up / dq.max()
        if dq.min() < 0:
            factors[f"{nm}'s lower limit"] = dn / -dq.min()
    if not factors:
        return float("inf"), "nothing"
    what = min(factors, key=factors.get)
    return float(factors[what]), what


def balanced(exc: Excitation, sim, room, *, max_amplitude: float = 0.1) -> Excitation:
    """``exc`` with each motor's amplitude rescaled from the small run ``sim`` (of ``exc``,
    where the ZMP is linear in the motion): every motor gets an equal share of the ZMP's
    ``room`` (2,) [m] (the sum of the motors' peak ZMP deviations fills it), and a motor
    capped at ``max_amplitude`` [rad] peak leaves its unused share to the others
    (water-filling). The motors' harmonics are disjoint, so each motor's part of the
    ZMP is its own frequencies' (a Fourier transform over one period after the fade-in)."""
    dt = sim.dt
    k0 = int(round(exc.ramp / dt))
    base = 1.0 / exc.period
    m = int(round(exc.period / dt))
    z = sim.zmp[k0:k0 + m] - np.mean(sim.zmp[k0:k0 + m], axis=0)
    if len(z) < m:
        return exc
    Z = np.fft.rfft(z, axis=0)
    freqs = np.fft.rfftfreq(m, dt)
    nu = exc.amplitudes.shape[0]
    p = np.zeros(nu)                       # each motor's peak ZMP deviation / room
    for k in range(nu):
        fk = exc.frequencies[k][np.isfinite(exc.frequencies[k])]
        Zk = np.zeros_like(Z)
        bins = np.searchsorted(freqs, fk - 0.25 * base)
        Zk[bins] = Z[bins]
        p[k] = np.max(np.abs(np.fft.irfft(Zk, n=m, axis=0)) / np.asarray(room))
    peak = np.max(np.abs(exc.motion(np.arange(k0, k0 + m) * dt)[0] - exc.theta0), axis=0)
    cap = max_amplitude / np.maximum(peak, 1e-300)
    p = np.maximum(p, 1e-300)
    # water-filling: g_k = min(cap_k, lam / p_k) with sum g_k p_k = 1
    order = np.argsort(cap * p)
    left, free = 1.0, nu
    gain = np.empty(nu)
    for k in order:
        lam = left / free
        gain[k] = min(cap[k], lam / p[k])
        left -= gain[k] * p[k]
        free -= 1
    return Excitation(exc.model, exc.q0, exc.theta0, exc.u0, exc.frequencies,
                      exc.amplitudes * gain[:, None], exc.phases, exc.duration, exc.ramp,
                      exc.period)


def design(problem: Problem, *, model: ElasticModel | None = None, zmp_margin: float = 0.03,
           max_amplitude: float = 0.1, **options) -> tuple[Excitation, float, str]:
    """:func:`multisine` scaled on flexitraj's own plant (the problem's nominal robot)
    so that the ZMP stays inside the foot shrunk by ``zmp_margin`` and the joints inside
    their limits (:func:`check_excitation`, with 10 % to spare). Returns the excitation,
    the factor applied (1: none needed) and what bounds it."""
    from flexitraj.simulation.simulator import simulate
    model = model or cached_model(problem.robot)
    exc = multisine(problem, model=model, **options)
    applied = 1.0
    if problem.task is not None:      # balanced on a small run (where the ZMP is linear)
        small = exc.scaled(PROBE_SCALE)
        sim = simulate(problem, small, initial_state="equilibrium")
        if sim.success:
            exc = balanced(small, sim, zmp_room(problem, sim.zmp[0], zmp_margin),
                           max_amplitude=max_amplitude)
    good = None
    for _ in range(MAX_SCALINGS):
        sim = simulate(problem, exc, initial_state="equilibrium")
        if not sim.success:
            factor, what = 0.0, f"divergence ({sim.message})"
        else:
            factor, what = check_excitation(problem, sim, q0=exc.q0, zmp_margin=zmp_margin)
        if factor >= 1.0:
            good = (exc, applied, what)
            capped = np.all(exc.peaks() >= 0.999 * max_amplitude)
            if factor < 1.25 or capped:
                return good
            step = 0.9 * factor          # room to spare: scaled up, each motor capped
        else:
            # the ZMP is not linear in the motion where the vertical force nears zero: at
            # most a tenfold reduction per trial, then the linear estimate, 10 % to spare
            step = min(max(0.9 * factor, 0.1), 0.9)
        exc = exc.scaled(step).capped(max_amplitude)
        applied *= step
    if good is not None:
        return good
    raise SolverError(f"no amplitude of the excitation keeps {what} within bounds "
                      f"(scaled by {applied:.3g} in {MAX_SCALINGS} trials)", status="excitation")
