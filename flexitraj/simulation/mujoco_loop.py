"""The true robot in MuJoCo: an independent plant for :func:`flexitraj.simulate`.

``plant="mujoco"``
    The MJCF of :func:`flexitraj.export.mjcf.to_mjcf` with the stance sole welded to the world:
    the same physics as flexitraj's own simulator in another engine. The ZMP is computed
    from MuJoCo's own quantities — the interaction forces ``cfrc_int`` that the world
    gives the bodies hanging from it (``mj_rnePostConstraint``), moved to the ground
    origin — never from flexitraj's model.
``plant="mujoco-floor"``
    The stance foot is a free body with a box sole resting on a floor plane (unilateral,
    frictional contact; the swing foot has a box sole too). The initial state is the
    SETTLED static equilibrium: flexitraj's welded closed-loop equilibrium put on the
    floor (its lowest sole corner at z = 0), then held at ``t = 0`` by the law whose
    equilibrium it is (``pd`` at ``u°(0), theta°(0)``, or ``tvlqr`` / ``pd+torque``
    themselves), first with a viscous drag on the free foot
    (:data:`SETTLE_DRAG`), then without, each phase until every speed is below
    :data:`SETTLE_SPEED` (at most :data:`SETTLE_TIME`); the time is reset to 0 there.
    The result also holds ``cop``, ``foot_tilt``, ``foot_slip``,
    ``liftoff_time`` and ``fell`` (:class:`FloorSimulation`).

Both use the same sampled controller as flexitraj's simulator (ZOH at ``dt``), under
every control law of ``[control] law`` (``pd``, ``pd+torque``, ``tvlqr``, ``pd+zmp``):
the law's per-period data are :meth:`ControlLaw.data`'s, its output at each
control instant :meth:`ControlLaw.output`'s (the numpy form of the compiled
step's law), its initial state that of flexitraj's plant (the static equilibrium under
the law itself for ``tvlqr`` and ``pd+torque``, under ``pd`` for ``pd`` and ``pd+zmp``;
on the floor the settling holds the robot under that same law). The ``pd+zmp`` law reads
the ZMP of MuJoCo's own wrench (the weld's, or the floor's contact forces) at ``t_k``
under the input held over the previous period, as flexitraj's plant reads its own; at an
instant when the floor carries no load (no contact: no ZMP) it keeps the last reading,
and the run's message says how often. MuJoCo's ``RK4`` integrator runs with the timestep
``dt / substeps`` of flexitraj's spectral-radius rule (8 × 125 µs on the seed's robot);
the result is a :class:`flexitraj.simulation.simulator.Simulation`.

On a moving platform (``problem.platform.moving``) the MJCF's platform body carries the
weld or the floor (:mod:`flexitraj.export.mjcf`) and follows the prescribed motion at
every RK4 stage (:class:`~flexitraj.simulation.mujoco_platform.PlatformDrive`); the run's
time is the motion's (``t = 0`` at the first sample), the initial state is flexitraj's
equilibrium at rest relative to the platform at ``t = 0`` placed on the platform in its
pose there, and the wrench, the ZMP (``pd+zmp``'s reading too), the CoP and the sole's
pose, tilt and slip are relative to the platform (its frame, about its origin), as on
flexitraj's own plant. On the floor the robot settles with the platform held still at
its pose at ``t = 0``; at ``t = 0`` the platform starts with its velocity there and the
whole robot is given the platform's rigid velocity, so that it starts at rest relative
to the platform (the platform's acceleration at ``t = 0``, nothing on the problems'
sines that start at phase 0, is not part of the settling). The result's
``platform_error`` is the platform's tracking error at each sample.

The compiled MuJoCo model, its state maps and its measurements are
:class:`flexitraj.simulation.mujoco_plant.MujocoPlant`'s (importable from here too); this module
owns the time loop, the settling and the :class:`FloorSimulation` result.

A MuJoCo warning (bad accelerations, too many contacts or constraints...) or a diverged
state is a failed simulation: ``success=False``, ``status="mujoco_warning"`` or
``"diverged"``, and the result stops at the last good sample.
"""
from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass

import numpy as np

from flexitraj.control.controller import Controller, sampling_margin
from flexitraj.description.types import Problem
from flexitraj.model.dynamics import ElasticModel, zmp_from_wrench
from flexitraj.errors import SolverError
from flexitraj.simulation.mujoco_plant import INTEGRATORS, MujocoPlant, _mujoco  # noqa: F401  (re-exported)
from flexitraj.simulation.mujoco_platform import PlatformDrive
from flexitraj.model.platform import platform_motion
from flexitraj.control.laws import law as get_law
from flexitraj.simulation.result import Simulation, frozen
from flexitraj.simulation.setup import (MAX_ANGLE, MAX_VELOCITY, control_grid, diverged,
                                        plant_model, starting_state,
                                        substeps_for, zmp_outside)

#: Settling of the floor plant's initial state [s] (at most) and its rest test:
#: every joint speed below SETTLE_SPEED [rad/s or m/s].
SETTLE_TIME = 1.0
SETTLE_SPEED = 1.0e-5
#: Viscous drag on the free stance foot during the first phase of settling: linear
#: [N s/m] and angular [N m s/rad] (removed before the second phase and t = 0).
SETTLE_DRAG = (2.0e3, 2.0e2)
#: A sole corner has left the floor when it is higher than this [m]: 10 µm, four times
#: the settled penetration of the 70 kg robot (2.5 µm; see ``mjcf.FLOOR_SOLREF``).
LIFTOFF_HEIGHT = 1.0e-5
#: ``fell``: the stance foot tilts more than FALL_TILT [rad] or the robot's centre of
#: mass drops more than FALL_DROP [m] below its settled height.
FALL_TILT = 0.2
FALL_DROP = 0.1


@dataclass(frozen=True, eq=False)
class FloorSimulation(Simulation):
    """A :class:`~flexitraj.simulation.simulator.Simulation` on the floor (``plant="mujoco-floor"``).

    On a moving platform every position, orientation, height and the CoP are in the
    platform's frame (relative to the platform: "the world" below reads "the platform",
    "vertical" its normal, "the floor" its plane ``z = 0``; ``platform_error`` holds how
    well the platform followed its motion).

    Attributes (besides those of Simulation)
    ----------------------------------------
    cop : (m, 2) [m]
        Centre of pressure of the stance sole's contact forces on the floor (the measured
        ZMP); NaN while the stance sole carries no load.
    foot_tilt : (m,) [rad]
        Angle between the stance sole's normal and the vertical.
    foot_slip : (m,) [m]
        Horizontal displacement of the stance sole's origin from where it was put on the
        floor (the ground origin, before settling).
    sole_position : (m, 3) [m]
        World position of the stance sole's origin (the ground frame of flexitraj).
    sole_rotation : (m, 3, 3)
        Its orientation (columns: the sole's axes in the world).
    foot_yaw : (m,) [rad]
        Rotation of the stance sole about the vertical (its x axis' heading).
    corner_height : (m,) [m]
        Height of the highest bottom corner of the stance sole above the floor.
    link_positions : (m, nj, 3) [m]
        World position of every joint's link frame (``problem.robot.joints`` order),
        for stick figures of the run (:func:`flexitraj.plots.plot_floor_stick`).
    link_parents : tuple of int
        Index of each joint's parent in that order (-1: the stance sole's origin).
    sole_corner_positions : (m, 4, 3) [m]
        World positions of the stance sole's bottom corners.
    com_drop : (m,) [m]
        Drop of the robot's centre of mass below its settled height.
    liftoff_time : float or None
        First control instant at which a corner of the stance sole is higher than
        :data:`LIFTOFF_HEIGHT` above the floor.
    fell : bool
        ``foot_tilt > FALL_TILT`` or ``com_drop > FALL_DROP`` at some sample.
    fall_time : float or None
        The first such sample.
    settle_time, settle_residual : float
        [s] time the initial state took to settle, and its max ``|qvel|`` then
        (above :data:`SETTLE_SPEED` when it did not come to rest).
    put_down_lift : float
        [m] how far the welded equilibrium was lifted so that no sole starts inside the
        floor (the depth of its lowest sole corner below the stance sole plane; 0 when
        the stance sole is the lowest).
    """

    cop: np.ndarray | None = None
    foot_tilt: np.ndarray | None = None
    foot_slip: np.ndarray | None = None
    sole_position: np.ndarray | None = None
    sole_rotation: np.ndarray | None = None
    foot_yaw: np.ndarray | None = None
    corner_height: np.ndarray | None = None
    link_positions: np.ndarray | None = None
    link_parents: tuple = ()
    sole_corner_positions: np.ndarray | None = None
    com_drop: np.ndarray | None = None
    liftoff_time: float | None = None
    fell: bool = False
    fall_time: float | None = None
    settle_time: float = 0.0
    settle_residual: float = 0.0
    put_down_lift: float = 0.0


def _settle(plant: MujocoPlant, hold, dt: float, ns: int,
            drive: PlatformDrive | None = None) -> tuple[float, float, float]:
    """Put the robot of ``plant`` (its welded state set) on the floor and let it settle
    under the control ``hold(x)`` (held over each period ``dt`` of ``ns`` steps): first
    with :data:`SETTLE_DRAG` on the free stance foot, then without, each phase until every
    speed is below :data:`SETTLE_SPEED` (at most :data:`SETTLE_TIME`); the time is then
    reset to 0. Returns the settling time [s], the max ``|qvel|`` at its end and how far
    the state was lifted [m] so that no sole starts inside the floor.

    On a moving platform (``drive``) the platform is held still at its pose at ``t = 0``
    while the robot, put on it in that pose, settles; at ``t = 0`` the platform starts
    with its velocity at ``t = 0`` and the whole robot is given the platform's rigid
    velocity there (:func:`_move_with_platform`): it starts at rest relative to the
    platform."""
    mj, m, d = plant.mj, plant.m, plant.d
    if drive is not None:
        drive.held = True
        drive.place(0.0)
        mj.mj_kinematics(m, d)
        R0, o0 = plant.support_pose()
        d.qpos[plant.free_pos:plant.free_pos + 3] = o0
        quat = np.zeros(4)
        mj.mju_mat2Quat(quat, R0.ravel())
        d.qpos[plant.free_pos + 3:plant.free_pos + 7] = quat
    mj.mj_forward(m, d)
    # the lowest sole corner at z = 0: no sole starts inside the floor (the welded
    # equilibrium of a rigid reference sags the swing sole below the stance sole)
    put_down_lift = -plant.lowest_sole_point()
    if drive is None:
        d.qpos[plant.free_pos + 2] += put_down_lift
    else:               # along the platform's normal
        d.qpos[plant.free_pos:plant.free_pos + 3] += R0[:, 2] * put_down_lift
    mj.mj_forward(m, d)
    nsettle = int(round(SETTLE_TIME / dt))
    free = slice(plant.free_vel, plant.free_vel + 6)
    damping0 = np.array(m.dof_damping[free])
    steps, settle_res = 0, 0.0
    # first with a viscous drag on the free stance foot (a gentle put-down), then free
    for drag in (SETTLE_DRAG, None):
        m.dof_damping[free] = damping0 if drag is None else np.repeat(drag, 3)
        for _ in range(nsettle):
            d.ctrl[plant.act] = hold(plant.get_state())
            for _ in range(ns):
                mj.mj_step(m, d)
            steps += 1
            settle_res = float(np.max(np.abs(d.qvel)))
            if plant.warnings():
                m.dof_damping[free] = damping0
                raise SolverError(f"the floor plant did not settle: MuJoCo warning "
                                  f"{', '.join(plant.warnings())}", status="mujoco_warning")
            if settle_res < SETTLE_SPEED:
                break
    m.dof_damping[free] = damping0
    d.time = 0.0
    if drive is not None:
        _move_with_platform(plant, drive)
    mj.mj_forward(m, d)
    return steps * dt, settle_res, put_down_lift


def _move_with_platform(plant: MujocoPlant, drive: PlatformDrive) -> None:
    """Release the platform held still by the settling (``drive.held``) at ``t = 0``: its
    joints get their velocities at ``t = 0`` and the free stance foot (and so the whole
    robot, whose joints are relative) the platform's rigid velocity at ``t = 0`` added to
    its own (MuJoCo's free joint: the body origin's world velocity, then the angular
    velocity in the body's frame)."""
    d = plant.d
    drive.held = False
    drive.place(0.0)
    v0, w = drive.velocity_field(0.0)
    a = plant.free_vel
    p = np.array(d.qpos[plant.free_pos:plant.free_pos + 3])
    Rb = np.array(d.xmat[plant.sole_body]).reshape(3, 3)
    d.qvel[a:a + 3] += v0 + np.cross(w, p)
    d.qvel[a + 3:a + 6] += Rb.T @ w


def simulate_mujoco(problem: Problem, reference, *, floor: bool = False,
                    model: ElasticModel | None = None, initial_state=None, dtheta0=None,
                    ddtheta0=None, push=None, gains=None, duration: float | None = None,
                    substeps: int | None = None, integrator: str = "RK4",
                    verbose: bool = False):
    """Simulate ``reference`` tracked on the MuJoCo plant (see the module docstring).

    Parameters are those of :func:`flexitraj.simulate`; ``floor`` selects
    ``mujoco-floor``; a ``push`` is applied through ``xfrc_applied`` on the body of its
    point (moved to the body's centre of mass at the start of every step, weighted by
    the fraction of the step it covers, as in flexitraj's plant); ``integrator`` is
    MuJoCo's (:data:`INTEGRATORS`), with ``substeps`` steps per control period.

    Returns
    -------
    Simulation
        With ``plant`` = "mujoco" or "mujoco-floor"; on the floor also ``cop`` (m, 2),
        ``foot_tilt`` (m,), ``foot_slip`` (m,), ``liftoff_time``, ``fell``,
        ``settle_time`` and ``settle_residual`` (see :class:`FloorSimulation`).

    Raises
    ------
    SolverError
        No static equilibrium, or the floor plant did not settle (MuJoCo warning).
    """
    _mujoco()           # the mujoco package, or an ImportError saying how to install it
    wall0 = time.perf_counter()
    timings = {}
    model = plant_model(problem, reference, model, push)
    timings["model"] = time.perf_counter() - wall0
    controller = Controller.from_control(problem.control, gains)
    sampling_margin(model, controller)
    opts = problem.simulation
    initial_state = opts.initial_state if initial_state is None else initial_state
    dtheta0 = opts.dtheta0 if dtheta0 is None else dtheta0
    ddtheta0 = opts.ddtheta0 if ddtheta0 is None else ddtheta0
    dt, T, K, t, s, dtheta_ref = control_grid(reference, controller, duration, timings)
    law = get_law(getattr(problem.control, "law", "pd"))
    t1 = time.perf_counter()
    law_data = law.data(problem, reference, model, controller, s, dtheta_ref, t, K)
    if law_data is not None:
        timings["law_design"] = time.perf_counter() - t1
    t1 = time.perf_counter()
    F0 = None
    if model.force_point is not None:
        F0 = -push.wrench * float(push.active(0.0)) if push is not None else np.zeros(6)
    motion = platform_motion(problem.platform, problem.robot.gravity)
    x0, label = starting_state(model, controller, initial_state, s, dtheta_ref[0], dtheta0,
                               ddtheta0, F0, affine=None if law_data is None else
                               law.affine(law_data, model, controller, s, dtheta_ref),
                               base0=None if motion is None else motion.base(t[0])[0])
    # the law that holds the robot before t0 (and settles it on the floor): the law
    # itself where the initial state is its own equilibrium, else pd
    hold_law = law if law.holds_itself else get_law("pd")

    def hold(x):
        return hold_law.output(law_data, controller, model, 0, x, s, dtheta_ref)
    timings["initial_state"] = time.perf_counter() - t1
    t1 = time.perf_counter()
    ns, rho = substeps_for(model, controller.dt, K, x0, s, substeps)
    timings["substeps"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    plant = MujocoPlant(problem, model, floor=floor, timestep=dt / ns, integrator=integrator)
    drive = None if motion is None else PlatformDrive(plant, motion, timestep=dt / ns,
                                                        duration=T + dt)
    timings["build"] = time.perf_counter() - t1
    with contextlib.nullcontext() if drive is None else drive:
        return _run(problem, reference, plant, drive, model, law, law_data, controller, hold,
                    x0, label, s, dtheta_ref, t, dt, T, K, ns, rho, push, floor, integrator,
                    timings, wall0, verbose)


def _run(problem, reference, plant, drive, model, law, law_data, controller, hold, x0,
         label, s, dtheta_ref, t, dt, T, K, ns, rho, push, floor, integrator, timings,
         wall0, verbose):
    """The time loop of :func:`simulate_mujoco` on the built ``plant`` (its platform driven
    by ``drive``, None on a fixed floor), from the initial state ``x0``; returns the
    :class:`~flexitraj.simulation.result.Simulation` (or :class:`FloorSimulation`)."""
    mj = plant.mj
    d, m = plant.d, plant.m
    n, e, nu = model.n, model.n_theta, model.nu
    motor_B = np.asarray(model.motor_B, float)
    motor_I = np.asarray(model.motor_I, float)
    motor_S = np.asarray(model.motor_S, float)
    types = np.array(model.types)

    t1 = time.perf_counter()
    plant.set_state(x0)
    if drive is not None:
        drive.place(0.0)
    settle_time, settle_res, put_down_lift = 0.0, 0.0, 0.0
    z_com0 = None
    if floor:
        settle_time, settle_res, put_down_lift = _settle(plant, hold, dt, ns, drive)
        z_com0 = float(plant.to_support(d.subtree_com[plant.sole_body])[2])
        x0 = plant.get_state()
        label = label + " (settled on the floor)"
    timings["settle"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    X = np.zeros((K + 1, model.nx))
    U = np.zeros((K + 1, nu))
    W = np.zeros((K + 1, 6))
    ddq_all = np.zeros((K + 1, n))
    cop = np.full((K + 1, 2), np.nan)
    tilt = np.zeros(K + 1)
    slip = np.zeros(K + 1)
    corner_h = np.zeros(K + 1)
    com_drop = np.zeros(K + 1)
    p_sole0 = np.zeros(3)           # where the sole was put (the ground origin)
    sole_p = np.zeros((K + 1, 3))
    sole_R = np.zeros((K + 1, 3, 3))
    corner_p = np.zeros((K + 1, 4, 3))
    link_p = np.zeros((K + 1, len(problem.robot.joints), 3))
    platform_err = np.zeros((K + 1, 2))
    status, message, t_fail, m_good = "ok", "", None, K + 1
    dof_q = plant.q_vel
    d.ctrl[plant.act] = hold(x0)        # the input held before t0 (pd+zmp's first reading)
    zmp_held, no_reading = s.zmp[0], 0   # pd+zmp: the last finite ZMP reading [m]
    for k in range(K + 1):
        x = plant.get_state()
        if diverged(x, n, e)[0]:
            status, t_fail, m_good = "diverged", float(t[k]), k
            message = (f"diverged at t = {t[k]:.4g} s (NaN, |angle| > {MAX_ANGLE:g} rad or "
                       f"|velocity| > {MAX_VELOCITY:g} rad/s)")
            break
        if push is not None:
            plant.apply_push(push, t[k], None)
        zmp_k = None
        if law.measures_zmp:    # the reading at t_k under the input of the last period
            mj.mj_forward(m, d)
            mj.mj_rnePostConstraint(m, d)
            with np.errstate(divide="ignore", invalid="ignore"):
                zmp_k = zmp_from_wrench(plant.wrench_on_support())
            if np.all(np.isfinite(zmp_k)):
                zmp_held = zmp_k
            else:               # no load on the floor: no ZMP, the last reading is kept
                zmp_k, no_reading = zmp_held, no_reading + 1
        u = law.output(law_data, controller, model, k, x, s, dtheta_ref, zmp_k)
        d.ctrl[plant.act] = u
        mj.mj_forward(m, d)
        mj.mj_rnePostConstraint(m, d)
        X[k], U[k] = x, u
        W[k] = plant.wrench_on_support()
        ddq_all[k] = [sum(d.qacc[a] for a in va) for va in dof_q]
        if drive is not None:
            platform_err[k] = drive.error()
        if floor:
            cop[k] = plant.cop()[0]
            p, R = plant.sole_pose()
            tilt[k] = float(np.arccos(np.clip(R[2, 2], -1.0, 1.0)))
            slip[k] = float(np.hypot(*(p[:2] - p_sole0[:2])))
            sole_p[k], sole_R[k] = p, R
            corners = plant.sole_corners()
            corner_h[k] = float(np.max(corners[:, 2]))
            corner_p[k] = corners
            link_p[k] = plant.to_support(d.site_xpos[plant.link_sites])
            com_drop[k] = z_com0 - float(plant.to_support(d.subtree_com[plant.sole_body])[2])
        if k == K:
            break
        for j in range(ns):
            if push is not None:
                plant.apply_push(push, t[k] + j * dt / ns, dt / ns)
            mj.mj_step(m, d)
        warn = plant.warnings()
        if warn:
            status, t_fail, m_good = "mujoco_warning", float(t[k + 1]), k + 1
            message = (f"MuJoCo warning {', '.join(warn)} between t = {t[k]:.4g} and "
                       f"{t[k + 1]:.4g} s; result kept up to t = {t[k]:.4g} s")
            break
    timings["integrate"] = time.perf_counter() - t1
    success = status == "ok"
    if success:
        message = (f"simulated {T:.4g} s in {K} control periods of {dt * 1e3:.4g} ms "
                   f"(MuJoCo {mj.__version__}, {integrator}, {ns} steps of {dt / ns * 1e6:.4g} µs)")
        if law_data is not None:
            message += f" under the {law.name} law"
        if no_reading:
            message += (f"; the floor carried no load at {no_reading} control instants "
                        "(no ZMP reading: the last one was kept)")
        if drive is not None:
            message += (f"; the platform followed its motion within "
                        f"{np.max(platform_err[:m_good, 0]):.2g} m and "
                        f"{np.max(platform_err[:m_good, 1]):.2g} rad")

    t1 = time.perf_counter()
    sl = slice(0, m_good)
    X, U, W, ddq_all = X[sl], U[sl], W[sl], ddq_all[sl]
    q, dq, th_ae, dth_ae = model.split_state(X)
    theta = model.motor_angles(q, th_ae)
    dtheta = model.motor_angles(dq, dth_ae)
    xi = model.deflection(q, th_ae)
    dxi = model.deflection(dq, dth_ae)
    dxi[:, model.index_LE] = dq[:, model.index_LE]
    # the load P from MuJoCo's motion: springs (AE, LE), the motor row (AR)
    P = -(np.asarray(model.stiffness) * xi + np.asarray(model.damping) * dxi)
    for k_m, i in enumerate(model.index_motor):
        if types[i] == "AR":
            P[:, i] = (U[:, k_m] - motor_I[k_m] * ddq_all[:, i]
                       - motor_B[k_m] * dq[:, i]) / motor_S[k_m]
    zmp, zmp_exit, frac = zmp_outside(W, t, problem.robot.foot)
    timings["post"] = time.perf_counter() - t1
    wall = time.perf_counter() - wall0
    extra = {}
    if floor:
        lifted = np.flatnonzero(corner_h[sl] > LIFTOFF_HEIGHT)
        fallen = np.flatnonzero((tilt[sl] > FALL_TILT) | (com_drop[sl] > FALL_DROP))
        extra = dict(cop=frozen(cop[sl]), foot_tilt=frozen(tilt[sl]),
                     foot_slip=frozen(slip[sl]), sole_position=frozen(sole_p[sl]),
                     sole_rotation=frozen(sole_R[sl]),
                     foot_yaw=frozen(np.arctan2(sole_R[sl, 1, 0], sole_R[sl, 0, 0])),
                     corner_height=frozen(corner_h[sl]),
                     link_positions=frozen(link_p[sl]), link_parents=plant.link_parents,
                     sole_corner_positions=frozen(corner_p[sl]),
                     com_drop=frozen(com_drop[sl]),
                     liftoff_time=float(t[lifted[0]]) if lifted.size else None,
                     fell=bool(fallen.size), fall_time=float(t[fallen[0]]) if fallen.size else None,
                     settle_time=settle_time, settle_residual=settle_res,
                     put_down_lift=put_down_lift)
    sim = (FloorSimulation if floor else Simulation)(
        t=frozen(t[sl]), q=frozen(q), dq=frozen(dq), theta=frozen(theta),
        dtheta=frozen(dtheta), xi=frozen(xi), u=frozen(U), load=frozen(P),
        wrench=frozen(W), zmp=frozen(zmp), x=frozen(X),
        q_ref=frozen(s.q[sl]), theta_ref=frozen(s.theta[sl]),
        dtheta_ref=frozen(dtheta_ref[sl]), u_ref=frozen(s.u[sl]),
        zmp_ref=frozen(s.zmp[sl]), success=success, status=status, message=message,
        t_fail=t_fail, zmp_exit_time=zmp_exit, fraction_outside=frac,
        joint_names=tuple(model.joint_names), motor_names=tuple(model.motor_names),
        kind=str(getattr(reference, "kind", "")), dt=dt, substeps=ns, spectral_radius=rho,
        initial_state=label, push=push, wall_time=wall, timings=timings,
        plant="mujoco-floor" if floor else "mujoco",
        platform_error=None if drive is None else frozen(platform_err[sl]), **extra)
    if verbose:
        print(f"simulate: {sim.kind} reference on the {sim.plant} plant, {K} periods of "
              f"{dt * 1e3:.4g} ms, MuJoCo {integrator} x {ns} steps; {status}; "
              f"integration {timings['integrate'] * 1e3:.1f} ms, total {wall * 1e3:.1f} ms")
        print(f"  {message}")
        if floor:
            print(f"  settled in {settle_time:.3g} s (max |qvel| {settle_res:.2g}); "
                  f"max foot tilt {np.max(sim.foot_tilt):.3g} rad, "
                  f"lift-off {sim.liftoff_time}, max slip {np.max(sim.foot_slip) * 1e3:.3g} mm, "
                  f"fell {sim.fell}")
    return sim
