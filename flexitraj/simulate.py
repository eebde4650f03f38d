"""Closed-loop simulation of the true elastic plant under the sampled controller.

The plant is the problem's robot with its TRUE parameters (``build_model(problem.robot)``),
the controller that of DESIGN §1 (:mod:`flexitraj.control`): every ``dt`` it reads the
motor angles and velocities and computes ``u = u° + Kp (theta° - theta) + Kv (dtheta° -
dtheta)``, held constant (zero-order hold) until the next sample. The reference
``theta°, dtheta°, u°`` is sampled at the control instants ``t_k = k dt``.
``[control] law`` selects another law (``pd+torque``, ``tvlqr``, ``pd+zmp``, see
:mod:`flexitraj.control`); each has its own compiled step (the ``pd`` step, its library
and its results are unchanged), whose time-varying data (spring-torque references,
tvlqr gains, ZMP references) are per-period inputs of the same ``mapaccum``. With
``initial_state = "equilibrium"`` the laws that are affine in the state (``tvlqr``,
``pd+torque`` with ``Kt != 0``) start from the static equilibrium under themselves,
``pd`` and ``pd+zmp`` from that of ``pd``.

The compiled closed loop (the RK4 substeps, the stiffness, the generated C) is
:mod:`flexitraj.closed_loop`'s.

A warm call rebuilds nothing: the plant comes from :func:`flexitraj.caches.cached_model`
(by the robot's content; a robot with other stiffness, damping or motor numbers rebinds
the same functions), a :class:`~flexitraj.reference.Reference` is sampled once per
control grid (:data:`_SAMPLES`, by a hash of its content), the equilibrium and the
substeps are memoized on their inputs, the compiled closed loop is the structure's
(the plant's parameters are its input) and a tvlqr design is kept per case
(:data:`_DESIGNS`).

External push
-------------
:class:`Push` is the wrench the ENVIRONMENT applies to the robot at a named point.
The model's ``F`` input is the wrench the robot exerts on the environment, so the plant
is built with ``force_point=push.point`` and fed ``F = -push.wrench`` while the push is
on. Inside a control period the push is applied per substep, weighted by the fraction
of the substep it covers (exact when ``start`` and ``stop`` lie on the substep grid).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .analysis import outside_foot
from .caches import LRUCache, cached_model
from .closed_loop import (LAWS, RHO_H, ClosedLoop, _CLOSED_LOOPS, _LIN,  # noqa: F401
                          _linearization, choose_substeps, closed_loop, equilibrium,
                          spectral_radius)
from .control import Controller, motor_state, sampling_margin
from .description import Problem
from .dynamics import ElasticModel, zmp_from_wrench
from .law_data import (_DESIGNS, _affine_law, _last_input, _law_data,  # noqa: F401
                       _tvlqr_design, law_input)
from .reference import content_key

#: Divergence thresholds: |angle| [rad] and |velocity| [rad/s].
MAX_ANGLE = 10.0
MAX_VELOCITY = 1.0e3
#: The plants :func:`simulate` can run (``plant=``).
PLANTS = ("flexitraj", "mujoco", "mujoco-floor")

# ----------------------------------------------------------------------------- data
@dataclass(frozen=True)
class Push:
    """An external push: the wrench the environment applies to the robot.

    Attributes
    ----------
    point : str
        Named point (``[[robot.points]]``) or joint frame where it acts.
    wrench : ndarray, shape (6,)
        Force [N] and moment [N m], ground frame, moment about the point.
    start, stop : float
        The push is on for ``start <= t < stop`` [s].
    """

    point: str
    wrench: np.ndarray
    start: float
    stop: float

    def __post_init__(self):
        w = np.array(self.wrench, dtype=float).ravel()
        if w.shape != (6,) or not np.all(np.isfinite(w)):
            raise ValueError(f"Push.wrench: expected 6 finite numbers (force, moment), "
                             f"got {self.wrench!r}")
        w.setflags(write=False)
        object.__setattr__(self, "wrench", w)
        if not (np.isfinite(self.start) and np.isfinite(self.stop) and self.stop >= self.start):
            raise ValueError(f"Push: expected finite start <= stop, got {self.start!r}, {self.stop!r}")
        object.__setattr__(self, "start", float(self.start))
        object.__setattr__(self, "stop", float(self.stop))

    def active(self, t) -> np.ndarray:
        """Whether the push is on at times ``t`` (right-continuous)."""
        t = np.asarray(t, float)
        return (t >= self.start) & (t < self.stop)

    def coverage(self, a, b) -> np.ndarray:
        """Fraction of each interval ``[a, b)`` during which the push is on."""
        a, b = np.asarray(a, float), np.asarray(b, float)
        overlap = np.clip(np.minimum(b, self.stop) - np.maximum(a, self.start), 0.0, None)
        return overlap / (b - a)


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Simulation:
    """Result of :func:`simulate`; arrays are time-first, one row per control instant.

    Attributes
    ----------
    t : (m,) [s]
        Control instants ``t_k = k dt`` (k = 0..K, or up to the last good sample).
    q, dq : (m, n) [rad, rad/s] over ``joint_names``
    theta, dtheta : (m, nu) [rad, rad/s] motor angles over ``motor_names`` (theta = q on AR)
    xi : (m, n) [rad] deflection (``q - theta`` AE, ``q - q_rest`` LE, 0 AR)
    u : (m, nu) [V] the input applied from ``t_k`` to ``t_{k+1}`` (at the last sample:
        what the controller would output)
    load : (m, n) [N m] load torque ``P = H ddq + h (+ J^T F)`` at ``t_k`` under ``u_k``
    wrench : (m, 6) [N, N m] on the platform (force, moment about the ground origin)
    zmp : (m, 2) [m]
    x : (m, nx) the full plant state ``(q, dq, theta_AE, dtheta_AE)``
    q_ref, theta_ref, dtheta_ref, u_ref, zmp_ref : the reference at the same instants
    success : bool
        False when the simulation diverged (or, on a MuJoCo plant, MuJoCo warned).
    status : {"ok", "diverged", "mujoco_warning"}
    message : str
    t_fail : float or None
        First control instant with a NaN, ``|q| > 10 rad`` or ``|dq| > 1e3 rad/s``.
    zmp_exit_time : float or None
        First instant at which the ZMP is outside ``problem.robot.foot``.
    fraction_outside : float
        Fraction of the time with the ZMP outside the foot (time-weighted, the one
        definition: :func:`flexitraj.analysis.outside_foot`).
    joint_names, motor_names : tuple of str
    kind : str
        The reference's kind ("rigid" / "elastic").
    dt : float
    substeps : int
        RK4 substeps per control period (MuJoCo steps on the MuJoCo plants).
    spectral_radius : float
        ``rho`` [1/s] of the plant's linearization used to choose ``substeps``
        (NaN when ``substeps`` was given).
    initial_state : str
        "equilibrium", "reference" or "given".
    push : Push or None
    wall_time : float [s]
        Whole :func:`simulate` call; ``timings`` splits it.
    plant : {"flexitraj", "mujoco", "mujoco-floor"}
        The plant that produced the run (:mod:`flexitraj.mujoco_plant`; floor runs are a
        :class:`~flexitraj.mujoco_plant.FloorSimulation` with ``cop``, ``foot_tilt``,
        ``foot_slip``, ``liftoff_time``, ``fell``).
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    xi: np.ndarray
    u: np.ndarray
    load: np.ndarray
    wrench: np.ndarray
    zmp: np.ndarray
    x: np.ndarray
    q_ref: np.ndarray
    theta_ref: np.ndarray
    dtheta_ref: np.ndarray
    u_ref: np.ndarray
    zmp_ref: np.ndarray
    success: bool
    status: str
    message: str
    t_fail: float | None
    zmp_exit_time: float | None
    fraction_outside: float
    joint_names: tuple
    motor_names: tuple
    kind: str
    dt: float
    substeps: int
    spectral_radius: float
    initial_state: str
    push: Push | None
    wall_time: float
    timings: dict = field(default_factory=dict)
    plant: str = "flexitraj"

    def __repr__(self) -> str:
        return (f"Simulation({self.kind} reference, {self.status}, {len(self.t)} samples, "
                f"t = 0..{self.t[-1] if len(self.t) else float('nan'):.4g} s, "
                f"zmp_exit_time={self.zmp_exit_time}, wall_time={self.wall_time:.3g} s)")


# ------------------------------------------------------------------------- simulate
def _reference_at(reference, t: np.ndarray):
    """The reference at ``t``; beyond its duration it is held at its end, at rest."""
    T = float(reference.duration)
    s = reference.sample(np.minimum(t, T))
    beyond = t > T + 1e-12
    dtheta = np.array(s.dtheta, dtype=float)
    if np.any(beyond):
        dtheta[beyond] = 0.0
    return s, dtheta


#: references sampled on a control grid (:func:`_control_grid`): bounded
_SAMPLES = LRUCache(8)


def _control_grid(reference, controller, duration, timings: dict):
    """``dt, T, K, t, s, dtheta_ref``: the control period [s], the duration [s], the
    number of periods, the control instants ``t_k = k dt`` (K + 1,) [s] and the
    reference sampled there
    (:func:`_reference_at`; its time goes to ``timings["reference"]``).

    A :class:`~flexitraj.reference.Reference` is sampled once per control grid: the
    sample (read-only arrays) is kept in :data:`_SAMPLES` under the reference's
    content hash (:func:`flexitraj.reference.content_key`, under 1 ms), ``dt`` and ``T``."""
    dt = controller.dt
    T = float(reference.duration if duration is None else duration)
    K = int(np.floor(T / dt + 1e-9))
    t = np.arange(K + 1) * dt
    t1 = time.perf_counter()
    content = content_key(reference)
    key = None if content is None else (id(reference), content, float(dt), K)
    hit = None if key is None else _SAMPLES.get(key)
    if hit is not None and hit[0] is reference:
        s, dtheta_ref = hit[1]
    else:
        s, dtheta_ref = _reference_at(reference, t)
        if key is not None:
            for a in (*vars(s).values(), dtheta_ref):
                if isinstance(a, np.ndarray):
                    a.setflags(write=False)
            _SAMPLES[key] = (reference, (s, dtheta_ref))
    timings["reference"] = time.perf_counter() - t1
    return dt, T, K, t, s, dtheta_ref


def _zmp_outside(wrench: np.ndarray, t: np.ndarray, foot):
    """``zmp`` (m, 2) [m] of the platform wrenches (m, 6), the first time [s] it is
    outside ``foot`` (or None) and the fraction of the time it is
    (:func:`flexitraj.analysis.outside_foot`)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        zmp = zmp_from_wrench(wrench)
    out = outside_foot(t[:len(zmp)], zmp, foot)
    return zmp, out["first_exit_time"], out["fraction_outside"]


def _initial_state(model, controller, option, sample0, dtheta_ref0, dtheta0, ddtheta0, F0,
                   affine=None):
    n, e = model.n, model.n_theta
    if isinstance(option, str):
        if option == "equilibrium":
            x = equilibrium(model, controller, sample0.u[0], sample0.theta[0], dtheta_ref0,
                            F=F0, q_guess=None if model.index_LE.size == 0 else sample0.q[0],
                            affine=affine)
            label = "equilibrium"
        elif option == "reference":
            ae = model.motor_is_AE
            x = model.join_state(sample0.q[0], sample0.dq[0], sample0.theta[0][ae],
                                 sample0.dtheta[0][ae])
            label = "reference"
        else:
            raise ValueError(f"initial_state: expected 'equilibrium', 'reference' or a state "
                             f"array, got {option!r}")
    else:
        x = np.array(option, dtype=float).ravel()
        if x.shape != (model.nx,):
            raise ValueError(f"initial_state: expected a state of {model.nx} values "
                             f"(q, dq, theta, dtheta), got shape {np.shape(option)}")
        label = "given"
    x = np.array(x, dtype=float)
    for offset, vec in ((0, dtheta0), (n, ddtheta0)):
        if vec is None:
            continue
        vec = np.asarray(vec, float).ravel()
        if vec.shape != (model.nu,):
            raise ValueError(f"expected {model.nu} values over motor_names, got {vec.shape}")
        ia = 0
        for k, is_ae in enumerate(model.motor_is_AE):
            if is_ae:
                x[2 * n + (0 if offset == 0 else e) + ia] += vec[k]
                ia += 1
            else:
                x[offset + model.index_motor[k]] += vec[k]
    return x, label


def _first_bad(x: np.ndarray, model: ElasticModel) -> int | None:
    n, e = model.n, model.n_theta
    ang = np.abs(np.concatenate([x[:, :n], x[:, 2 * n:2 * n + e]], axis=1))
    vel = np.abs(np.concatenate([x[:, n:2 * n], x[:, 2 * n + e:]], axis=1))
    bad = ~np.all(np.isfinite(x), axis=1) | np.any(ang > MAX_ANGLE, axis=1) | \
        np.any(vel > MAX_VELOCITY, axis=1)
    idx = np.flatnonzero(bad)
    return int(idx[0]) if idx.size else None


def plant_model(problem: Problem, reference, model: ElasticModel | None, push) -> ElasticModel:
    """The plant's model: ``model``, or ``build_model(problem.robot)`` with the push's
    point as its force point (:func:`flexitraj.caches.cached_model`: built once per
    robot content, rebound for other stiffness or motor numbers); raises ValueError when it does not fit the push or the
    reference's joints (both plants, :func:`simulate` and
    :func:`flexitraj.mujoco_plant.simulate_mujoco`)."""
    if model is None:      # built once per robot content and force point (flexitraj.caches)
        model = cached_model(problem.robot, force_point=push.point if push is not None else None)
    elif push is not None and model.force_point != push.point:
        raise ValueError(f"the push acts at {push.point!r} but the model was built with "
                         f"force_point={model.force_point!r}; use "
                         f"build_model(problem.robot, force_point={push.point!r})")
    joints = tuple(getattr(reference, "joint_names", model.joint_names))
    motors = tuple(getattr(reference, "motor_names", model.motor_names))
    if joints != tuple(model.joint_names) or motors != tuple(model.motor_names):
        raise ValueError("the reference and the plant have different joints: "
                         f"{joints} / {model.joint_names}")
    return model


def simulate(problem: Problem, reference, *, model: ElasticModel | None = None,
             initial_state=None, dtheta0=None, ddtheta0=None, push: Push | None = None,
             gains=None, duration: float | None = None, substeps: int | None = None,
             compile: bool = True, verbose: bool = False,
             plant: str = "flexitraj") -> Simulation:
    """Simulate the true elastic plant under the sampled controller tracking ``reference``.

    Parameters
    ----------
    problem : Problem
        Its robot (TRUE parameters) is the plant; ``problem.control`` the controller
        (``law``, gains);
        ``problem.simulation`` the defaults of ``initial_state``, ``dtheta0``, ``ddtheta0``.
    reference : Reference
        Anything with ``sample(t)`` (a :class:`~flexitraj.reference.ReferenceSample`),
        ``model`` (same ``joint_names``/``motor_names`` as the plant), ``kind`` and
        ``duration``.
    model : ElasticModel, optional
        The plant, to reuse one: ``build_model(problem.robot)`` (with
        ``force_point=push.point`` when there is a push).
    initial_state : {"equilibrium", "reference"} or ndarray (nx,), optional
        "equilibrium": the static equilibrium of the closed loop at t0 (controller on
        with ``u°(0), theta°(0)``, springs loaded by gravity, at rest);
        "reference": exactly the reference state ``(q°, dq°, theta°_AE, dtheta°_AE)``.
    dtheta0, ddtheta0 : array (nu,), optional
        Added to the motor angles (``theta``; ``q`` on AR) and velocities at t0.
    push : Push, optional
        External wrench applied by the environment.
    gains : (kp, kv), optional
        Override ``problem.control``'s gains (scalars or per motor); ``(0, 0)`` opens
        the loop (then ``u = u°``).
    duration : float, optional
        Default: ``reference.duration``; beyond it the reference is held at its end
        with ``dtheta° = 0``.
    substeps : int, optional
        RK4 substeps per control period; default from the spectral radius (``rho h <= 1.5``).
    compile : bool
        Compile the closed-loop step to C (default); False runs casadi's VM.
    verbose : bool
        Print a summary.
    plant : {"flexitraj", "mujoco", "mujoco-floor"}
        "flexitraj": flexitraj's compiled RK4 plant (this module); "mujoco": the MJCF of
        :func:`flexitraj.mjcf.to_mjcf` in MuJoCo, stance sole welded; "mujoco-floor":
        the stance foot free on a floor (:mod:`flexitraj.mujoco_plant`). Every
        ``[control] law`` runs on every plant.

    Returns
    -------
    Simulation
        A diverged run (NaN, ``|q| > 10 rad`` or ``|dq| > 1e3 rad/s``) stops at the last
        good sample with ``success=False``, ``status="diverged"`` and ``t_fail`` set.
    """
    if plant != "flexitraj":
        if plant not in PLANTS:
            raise ValueError(f"plant: expected one of {', '.join(PLANTS)}, got {plant!r}")
        from .mujoco_plant import simulate_mujoco
        return simulate_mujoco(problem, reference, floor=plant == "mujoco-floor", model=model,
                               initial_state=initial_state, dtheta0=dtheta0, ddtheta0=ddtheta0,
                               push=push, gains=gains, duration=duration, substeps=substeps,
                               verbose=verbose)
    wall0 = time.perf_counter()
    timings = {}
    model = plant_model(problem, reference, model, push)
    timings["model"] = time.perf_counter() - wall0
    controller = Controller.from_control(problem.control, gains)
    if controller.nu != model.nu:
        raise ValueError(f"the controller has {controller.nu} channels, the plant {model.nu} motors")
    sampling_margin(model, controller)
    opts = problem.simulation
    if initial_state is None:
        initial_state = opts.initial_state
    if dtheta0 is None:
        dtheta0 = opts.dtheta0
    if ddtheta0 is None:
        ddtheta0 = opts.ddtheta0
    dt, T, K, t, s, dtheta_ref = _control_grid(reference, controller, duration, timings)

    # the environment wrench on the plant's F input (robot on environment = -push)
    F_samples = None
    if push is not None:
        F_samples = -np.outer(push.active(t), push.wrench)
    elif model.force_point is not None:
        F_samples = np.zeros((K + 1, 6))
    F0 = None if F_samples is None else F_samples[0]

    t1 = time.perf_counter()
    law = getattr(problem.control, "law", "pd")
    t1 = time.perf_counter()
    law_data = _law_data(law, problem, reference, model, controller, s, dtheta_ref, t, K)
    if law != "pd":
        timings["law_design"] = time.perf_counter() - t1
    x0, label = _initial_state(model, controller, initial_state, s, dtheta_ref[0], dtheta0,
                               ddtheta0, F0, affine=_affine_law(law, law_data, model,
                                                                controller, s, dtheta_ref))
    if law == "pd+zmp":     # the input that held the robot still before t0
        th0, dth0 = motor_state(model, x0)
        law_data["u_prev"] = controller(s.u[0], s.theta[0], dtheta_ref[0], th0, dth0)
    timings["initial_state"] = time.perf_counter() - t1

    # substeps from the spectral radius at the start and along the reference
    t1 = time.perf_counter()
    if substeps is None:
        ae = model.motor_is_AE
        probe = np.unique(np.linspace(0, K, min(K + 1, 5)).round().astype(int))
        xs = [x0] + [model.join_state(s.q[k], s.dq[k], s.theta[k][ae], s.dtheta[k][ae])
                     for k in probe]
        us = [s.u[0]] + [s.u[k] for k in probe]
        rho = spectral_radius(model, np.array(xs), np.array(us),
                              None if F_samples is None else np.vstack([F0, F_samples[probe]]))
        ns = choose_substeps(rho, dt)
    else:
        ns = int(substeps)
        if ns < 1:
            raise ValueError(f"substeps: expected a positive integer, got {substeps!r}")
        rho = float("nan")
    timings["substeps"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    cl = closed_loop(model, dt, ns, compile=compile, law=law)
    timings["build"] = time.perf_counter() - t1

    if push is not None:
        Fk = np.tile(-push.wrench, (K, 1))
        a = t[:K, None] + dt * np.arange(ns)[None, :] / ns
        act = push.coverage(a, a + dt / ns)
    else:
        Fk, act = None, None
    t1 = time.perf_counter()
    X, U = cl.run(x0, s.theta[:K], dtheta_ref[:K], s.u[:K], controller.kp, controller.kv,
                  Fk, act, law_data=law_data, parameters=model.parameters)
    timings["integrate"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    kb = _first_bad(X, model)
    if kb is None:
        m_good = K + 1
        status, success, t_fail = "ok", True, None
        message = f"simulated {T:.4g} s in {K} control periods of {dt * 1e3:.4g} ms"
        if law != "pd":
            message += f" under the {law} law"
    else:
        m_good = kb
        status, success, t_fail = "diverged", False, float(t[kb])
        message = (f"diverged at t = {t[kb]:.4g} s (NaN, |angle| > {MAX_ANGLE:g} rad or "
                   f"|velocity| > {MAX_VELOCITY:g} rad/s); result kept up to "
                   f"t = {t[max(kb - 1, 0)]:.4g} s")
    X = X[:m_good]
    q, dq, th_ae, dth_ae = model.split_state(X)
    theta = model.motor_angles(q, th_ae)
    dtheta = model.motor_angles(dq, dth_ae)
    Uall = np.zeros((m_good, model.nu))
    n_held = min(m_good, K)
    Uall[:n_held] = U[:n_held]
    if m_good == K + 1:
        Uall[K] = controller(s.u[K], s.theta[K], dtheta_ref[K], theta[K], dtheta[K])
        if law != "pd":
            Uall[K] = _last_input(law, law_data, cl, model, controller, s, dtheta_ref, X, U,
                                  K, None if F_samples is None else F_samples[K])
    if m_good:
        _, P, w = cl.evaluate_post(X, Uall, None if F_samples is None else F_samples[:m_good],
                                   parameters=model.parameters)
    else:
        P, w = np.zeros((0, model.n)), np.zeros((0, 6))
    zmp, zmp_exit, frac = _zmp_outside(w, t, problem.robot.foot)
    timings["post"] = time.perf_counter() - t1
    wall = time.perf_counter() - wall0
    sim = Simulation(
        t=_frozen(t[:m_good]), q=_frozen(q), dq=_frozen(dq), theta=_frozen(theta),
        dtheta=_frozen(dtheta), xi=_frozen(model.deflection(q, th_ae)), u=_frozen(Uall),
        load=_frozen(P), wrench=_frozen(w), zmp=_frozen(zmp), x=_frozen(X),
        q_ref=_frozen(s.q[:m_good]), theta_ref=_frozen(s.theta[:m_good]),
        dtheta_ref=_frozen(dtheta_ref[:m_good]), u_ref=_frozen(s.u[:m_good]),
        zmp_ref=_frozen(s.zmp[:m_good]), success=success, status=status, message=message,
        t_fail=t_fail, zmp_exit_time=zmp_exit, fraction_outside=frac,
        joint_names=tuple(model.joint_names), motor_names=tuple(model.motor_names),
        kind=str(getattr(reference, "kind", "")), dt=dt, substeps=ns, spectral_radius=rho,
        initial_state=label, push=push, wall_time=wall, timings=timings)
    if verbose:
        print(f"simulate: {sim.kind} reference, {K} periods of {dt * 1e3:.4g} ms, RK4 x {ns} "
              f"substeps (rho = {rho:.4g} 1/s, rho h = {rho * dt / ns:.3g}), "
              f"{'compiled' if cl.compiled else 'casadi VM'}; {status}; "
              f"integration {timings['integrate'] * 1e3:.1f} ms, total {wall * 1e3:.1f} ms")
        print(f"  {message}")
        if zmp_exit is not None:
            print(f"  ZMP leaves the foot at t = {zmp_exit:.4g} s "
                  f"({frac:.1%} of the time outside)")
    return sim
