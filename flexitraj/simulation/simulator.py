"""Closed-loop simulation of the true elastic plant under the sampled controller.

The plant is the problem's robot with its TRUE parameters (``build_model(problem.robot)``),
the controller that of DESIGN §1 (:mod:`flexitraj.control.controller`): every ``dt`` it reads the
motor angles and velocities and computes ``u = u° + Kp (theta° - theta) + Kv (dtheta° -
dtheta)``, held constant (zero-order hold) until the next sample. The reference
``theta°, dtheta°, u°`` is sampled at the control instants ``t_k = k dt``.
``[control] law`` selects another law (``pd+torque``, ``tvlqr``, ``pd+zmp``, see
:mod:`flexitraj.control.controller`); each has its own compiled step (the ``pd`` step, its library
and its results are unchanged), whose time-varying data (spring-torque references,
tvlqr gains, ZMP references) are per-period inputs of the same ``mapaccum``. With
``initial_state = "equilibrium"`` the laws that are affine in the state (``tvlqr``,
``pd+torque`` with ``Kt != 0``) start from the static equilibrium under themselves,
``pd`` and ``pd+zmp`` from that of ``pd``.

The compiled closed loop (the RK4 substeps, the stiffness, the generated C) is
:mod:`flexitraj.simulation.closed_loop`'s.

A warm call rebuilds nothing: the plant comes from :func:`flexitraj.model.cache.cached_model`
(by the robot's content; a robot with other stiffness, damping or motor numbers rebinds
the same functions), a :class:`~flexitraj.reference.trajectory.Reference` is sampled once per
control grid (:data:`_SAMPLES`, by a hash of its content), the equilibrium and the
substeps are memoized on their inputs, the compiled closed loop is the structure's
(the plant's parameters are its input) and a tvlqr design is kept per case
(:data:`flexitraj.control.laws.tvlqr.DESIGNS`).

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

import numpy as np

from flexitraj.simulation.closed_loop import base_samples, closed_loop
from flexitraj.model.platform import platform_motion
from flexitraj.control.controller import Controller, motor_state, sampling_margin
from flexitraj.description.types import Problem
from flexitraj.model.dynamics import ElasticModel, zmp_from_wrench
from flexitraj.control.laws import law as get_law
from flexitraj.simulation.result import Push, Simulation, frozen
from flexitraj.simulation.setup import (MAX_ANGLE, MAX_VELOCITY, control_grid, first_bad,
                                        plant_model, starting_state,
                                        substeps_for, zmp_outside)

#: The plants :func:`simulate` can run (``plant=``).
PLANTS = ("flexitraj", "mujoco", "mujoco-floor")

def last_input(law, data, cl, model, controller, s, dtheta_ref, X, U, K, F_K,
               base_K=None) -> np.ndarray:
    """What ``law`` would output at the last sample ``t_K`` (numpy), reading the ZMP
    under the input held over the last period for a law that ``measures_zmp`` (on a
    platform plant under its base input ``base_K`` (12,) there)."""
    zmp = None
    if law.measures_zmp:
        u_prev = U[K - 1] if K > 0 else data.u_prev
        _, _, w = cl.evaluate_post(X[K][None, :], u_prev[None, :],
                                   None if F_K is None else F_K[None, :],
                                   parameters=model.parameters,
                                   base=None if base_K is None else base_K[None, :])
        zmp = zmp_from_wrench(w[0])
    return law.output(data, controller, model, K, X[K], s, dtheta_ref, zmp)


def _simulate_walk(problem, reference, *, plant, initial_state, gains, substeps, compile,
                   verbose, unsupported: dict):
    """:func:`simulate` of a walk's reference: flexitraj's plant phase by phase
    (:func:`flexitraj.simulation.walking.simulate_walk`) or in MuJoCo, its soles held
    phase by phase or free on the floor
    (:func:`flexitraj.simulation.mujoco_walk.simulate_walk_mujoco`)."""
    given = [k for k, v in unsupported.items() if v is not None]
    if given:
        raise ValueError(f"a walk is simulated without {', '.join(given)}")
    if plant == "flexitraj":
        from flexitraj.simulation.walking import simulate_walk
        return simulate_walk(problem, reference, initial_state=initial_state, gains=gains,
                             substeps=substeps, compile=compile, verbose=verbose)
    if plant in ("mujoco", "mujoco-floor"):
        from flexitraj.simulation.mujoco_walk import simulate_walk_mujoco
        return simulate_walk_mujoco(problem, reference, floor=plant == "mujoco-floor",
                                    initial_state=initial_state, gains=gains,
                                    substeps=substeps, verbose=verbose)
    raise ValueError(f"plant: expected one of {', '.join(PLANTS)}, got {plant!r}")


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
        Anything with ``sample(t)`` (a :class:`~flexitraj.reference.trajectory.ReferenceSample`),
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
        :func:`flexitraj.export.mjcf.to_mjcf` in MuJoCo, stance sole welded; "mujoco-floor":
        the stance foot free on a floor (:mod:`flexitraj.simulation.mujoco_loop`). Every
        ``[control] law`` runs on every plant.

    A walk's reference (``phase_table``) is simulated phase by phase
    (:func:`flexitraj.simulation.walking.simulate_walk`, or
    :func:`flexitraj.simulation.mujoco_walk.simulate_walk_mujoco` on ``"mujoco-floor"``)
    and returns a :class:`~flexitraj.simulation.result.WalkSimulation`.

    Returns
    -------
    Simulation
        A diverged run (NaN, ``|q| > 10 rad`` or ``|dq| > 1e3 rad/s``) stops at the last
        good sample with ``success=False``, ``status="diverged"`` and ``t_fail`` set.
    """
    if hasattr(reference, "phase_table"):          # a walk: phase by phase
        return _simulate_walk(problem, reference, plant=plant, initial_state=initial_state,
                              gains=gains, substeps=substeps, compile=compile,
                              verbose=verbose, unsupported=dict(
                                  model=model, dtheta0=dtheta0, ddtheta0=ddtheta0, push=push,
                                  duration=duration))
    if plant != "flexitraj":
        if plant not in PLANTS:
            raise ValueError(f"plant: expected one of {', '.join(PLANTS)}, got {plant!r}")
        from flexitraj.simulation.mujoco_loop import simulate_mujoco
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
    dt, T, K, t, s, dtheta_ref = control_grid(reference, controller, duration, timings)
    motion = platform_motion(problem.platform, problem.robot.gravity)
    base_t = None if motion is None else motion.base(t)      # (K + 1, 12) at the samples

    # the environment wrench on the plant's F input (robot on environment = -push)
    F_samples = None
    if push is not None:
        F_samples = -np.outer(push.active(t), push.wrench)
    elif model.force_point is not None:
        F_samples = np.zeros((K + 1, 6))
    F0 = None if F_samples is None else F_samples[0]

    law = get_law(getattr(problem.control, "law", "pd"))
    t1 = time.perf_counter()
    law_data = law.data(problem, reference, model, controller, s, dtheta_ref, t, K)
    if law_data is not None:
        timings["law_design"] = time.perf_counter() - t1
    affine = None if law_data is None else law.affine(law_data, model, controller, s, dtheta_ref)
    x0, label = starting_state(model, controller, initial_state, s, dtheta_ref[0], dtheta0,
                               ddtheta0, F0, affine=affine,
                               base0=None if base_t is None else base_t[0])
    if law.carries_input:     # the input that held the robot still before t0
        th0, dth0 = motor_state(model, x0)
        law.start(law_data, controller(s.u[0], s.theta[0], dtheta_ref[0], th0, dth0))
    timings["initial_state"] = time.perf_counter() - t1

    # substeps from the spectral radius at the start and along the reference
    t1 = time.perf_counter()
    ns, rho = substeps_for(model, dt, K, x0, s, substeps, F0, F_samples)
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
                  Fk, act, law_data=law_data, parameters=model.parameters,
                  base=None if motion is None else base_samples(motion, t[:K], dt, ns))
    timings["integrate"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    kb = first_bad(X, model)
    if kb is None:
        m_good = K + 1
        status, success, t_fail = "ok", True, None
        message = f"simulated {T:.4g} s in {K} control periods of {dt * 1e3:.4g} ms"
        if law_data is not None:
            message += f" under the {law.name} law"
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
        Uall[K] = last_input(law, law_data, cl, model, controller, s, dtheta_ref, X, U, K,
                             None if F_samples is None else F_samples[K],
                             None if base_t is None else base_t[K])
    if m_good:
        _, P, w = cl.evaluate_post(X, Uall, None if F_samples is None else F_samples[:m_good],
                                   parameters=model.parameters,
                                   base=None if base_t is None else base_t[:m_good])
    else:
        P, w = np.zeros((0, model.n)), np.zeros((0, 6))
    zmp, zmp_exit, frac = zmp_outside(w, t, problem.robot.foot)
    timings["post"] = time.perf_counter() - t1
    wall = time.perf_counter() - wall0
    sim = Simulation(
        t=frozen(t[:m_good]), q=frozen(q), dq=frozen(dq), theta=frozen(theta),
        dtheta=frozen(dtheta), xi=frozen(model.deflection(q, th_ae)), u=frozen(Uall),
        load=frozen(P), wrench=frozen(w), zmp=frozen(zmp), x=frozen(X),
        q_ref=frozen(s.q[:m_good]), theta_ref=frozen(s.theta[:m_good]),
        dtheta_ref=frozen(dtheta_ref[:m_good]), u_ref=frozen(s.u[:m_good]),
        zmp_ref=frozen(s.zmp[:m_good]), success=success, status=status, message=message,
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
