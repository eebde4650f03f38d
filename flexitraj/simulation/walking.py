"""Closed-loop simulation of a walk on flexitraj's own plant, phase by phase.

The true elastic robot (``problem.robot``) tracks a walk's reference
(:class:`~flexitraj.reference.walk.WalkReference`, or a saved one) under the problem's
control law, in the same compiled closed loop as the half step
(:mod:`flexitraj.simulation.closed_loop`), one phase after the other:

* a **single support** is the robot rooted at its stance sole, the sole held (welded);
* a **double support** is the robot rooted at the same sole with its other sole held by
  the ground (:class:`~flexitraj.model.closed_chain.ClosedChainModel`: the second sole's
  wrench solved in the forward dynamics, along the directions the walk's NLP held,
  :func:`flexitraj.ocp.tasks.walk.closure_rows`);
* **where a sole is put down** it is held flat on the floor where it touched (its x, y and
  yaw as it came down): the posture is brought onto the floor by the smallest change in
  the kinetic-energy metric (:meth:`~flexitraj.model.closed_chain.ClosedChainModel.put_down`;
  the sole's height and tilt errors before it are reported in
  :attr:`~flexitraj.simulation.result.WalkSimulation.events`), then a perfectly inelastic
  impact (:meth:`~flexitraj.model.closed_chain.ClosedChainModel.impact`);
* **where the root sole lifts off**, the robot is rooted at the other sole: the link
  coordinates, motor angles and springs are the same quantities in both trees
  (:func:`flexitraj.model.stance.reroot`), so the state passes over unchanged and only the
  root's place in the world moves, to where the other sole is held.

The controller is the problem's ``[control] law`` on every phase, its data (the tvlqr gains,
the ZMP correction) made per phase on that phase's model. ``tvlqr`` is designed on the
estimated robot rooted at the stance sole with its other sole free, in double support too:
designed on the closed chain, its gains act along the directions the model holds, and on
a plant whose contact gives (MuJoCo's soft welds, the floor) the robot diverged within
0.2 s (design.md §9.2). A law that carries its input carries it over the switches.
The world frame is the reference's (the walk's first root sole at the origin).
"""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from flexitraj.control.controller import Controller, motor_state, sampling_margin
from flexitraj.control.laws import law as get_law
from flexitraj.description.types import Problem
from flexitraj.model.cache import cached_model
from flexitraj.model.closed_chain import ROWS, ClosedChainModel, held_values
from flexitraj.model.dynamics import total_wrench, zmp_from_wrench
from flexitraj.reference.trajectory import ReferenceSample
from flexitraj.simulation.closed_loop import closed_loop
from flexitraj.simulation.result import WalkSimulation, frozen
from flexitraj.simulation.setup import first_bad, starting_state, substeps_for


class PhaseReference:
    """One phase of a walk's reference, as a law's data and the tvlqr design read it:
    ``kind``, ``duration`` [s], ``sample(t)`` (a
    :class:`~flexitraj.reference.trajectory.ReferenceSample` at the phase's local times,
    its ZMP° in the phase's frame), ``elasticity_estimate`` and ``design_model`` (the
    estimated robot's model of the phase, rooted at its stance sole: the controller's
    design model)."""

    def __init__(self, kind, duration, sample: ReferenceSample, estimate, design_model):
        self.kind = kind
        self.duration = float(duration)
        self._s = sample
        self.elasticity_estimate = float(estimate)
        self.design_model = design_model

    def sample(self, t) -> ReferenceSample:
        t = np.atleast_1d(np.asarray(t, float))
        k = np.clip(np.rint((t - self._s.t[0]) / max(self._s.t[1] - self._s.t[0], 1e-300)),
                    0, self._s.t.size - 1).astype(int)
        return ReferenceSample(**{f: getattr(self._s, f)[k] for f in vars(self._s)})


def _phase_sample(g: dict, rows: np.ndarray, t0: float, origin) -> ReferenceSample:
    """The walk's grid ``g`` on ``rows`` as a sample of local time ``t - t0``, its ZMP° in
    the frame of a root at ``origin`` (2,) (world)."""
    t = g["t"][rows] - t0
    dth = g["dtheta"][rows]
    ddth = np.gradient(dth, t, axis=0) if t.size > 1 else np.zeros_like(dth)
    return ReferenceSample(t=t, q=g["q"][rows], dq=g["dq"][rows], ddq=g["ddq"][rows],
                           xi=g["xi"][rows], theta=g["theta"][rows], dtheta=dth,
                           ddtheta=ddth, u=g["u"][rows], load=g["load"][rows],
                           wrench=np.full((t.size, 6), np.nan),
                           zmp=g["zmp"][rows] - np.asarray(origin, float)[:2])


def walk_run_setup(problem: Problem, reference, *, gains=None, initial_state=None):
    """What every plant's walk run starts from: ``(controller, law, initial_state,
    estimate, (the true robot's, the estimate's) Stances)``.

    Raises
    ------
    ValueError
        The problem's task is not a walk.
    """
    from flexitraj.ocp.walking import Stances
    task = problem.task
    if task is None or task.walk is None:
        raise ValueError("the problem's task is not a walk")
    controller = Controller.from_control(problem.control, gains)
    law = get_law(getattr(problem.control, "law", "pd"))
    if initial_state is None:
        initial_state = problem.simulation.initial_state
    est = float(getattr(reference, "elasticity_estimate", np.inf))
    if not np.isfinite(est):
        est = float(problem.reference.elasticity_estimate)
    stances = (Stances(problem.robot, task), Stances(problem.reference.estimate_robot(problem.robot, est), task))
    return controller, law, initial_state, est, stances


def phase_reference(problem: Problem, reference, i: int):
    """A walk's single support ``i`` alone as a half-step-like case: ``(problem_i,
    reference_i)``, the problem with its robot (true parameters) rooted at the phase's
    stance sole and the phase's :class:`PhaseReference` (local time, its frame), for
    :func:`flexitraj.simulate` on any plant (the welded MuJoCo check of a walk)."""
    from flexitraj.ocp.walking import Stances
    table = reference.phase_table()
    ph = table[i]
    if ph["kind"] != "single":
        raise ValueError(f"phase {i} is a double support: only a single support stands alone")
    dt = float(problem.control.dt)
    g = reference.grid(dt)
    rows = np.arange(int(round(ph["t0"] / dt)), int(round(ph["t1"] / dt)) + 1)
    s = _phase_sample(g, rows, ph["t0"], np.append(ph["root_at"], 0.0))
    robot = Stances(problem.robot, problem.task).robots[ph["stance"]]
    est = float(getattr(reference, "elasticity_estimate", np.inf))
    if not np.isfinite(est):
        est = float(problem.reference.elasticity_estimate)
    design = cached_model(Stances(problem.reference.estimate_robot(problem.robot, est),
                                  problem.task).robots[ph["stance"]])
    return replace(problem, robot=robot), PhaseReference(reference.kind, ph["t1"] - ph["t0"],
                                                         s, est, design)


def phase_setup(problem: Problem, reference, i: int, *, stances, grid: dict, x, law,
                controller, estimate: float) -> dict:
    """What a run needs to enter phase ``i`` of a walk: ``{"sample"`` (the phase's
    reference at its control instants, local time, ZMP° in its frame), ``"dtheta"``,
    ``"model"`` (the plant: the stance-rooted robot, or its
    :class:`~flexitraj.model.closed_chain.ClosedChainModel` with the second sole held
    where the state ``x`` has it, or where the reference has it when ``x`` is None),
    ``"design"`` (the estimated robot rooted at the stance sole, its other sole free: the
    controller's design model), ``"law_data"``, ``"K"``, ``"rows"``
    (grid indices)}``. ``stances`` = (the true robot's, the estimate's)
    :class:`~flexitraj.ocp.walking.Stances`."""
    from flexitraj.ocp.tasks.walk import other_side
    plant_st, design_st = stances
    dt = controller.dt
    ph = reference.phase_table()[i]
    k0, k1 = int(round(ph["t0"] / dt)), int(round(ph["t1"] / dt))
    if abs(k0 * dt - ph["t0"]) > 1e-9 or abs(k1 * dt - ph["t1"]) > 1e-9:
        raise ValueError(f"phase {i} ({ph['t0']:g} - {ph['t1']:g} s) does not start and end "
                         f"on the control grid of {dt:g} s")
    rows = np.arange(k0, k1 + 1)
    K = k1 - k0
    task = problem.task
    soles = {"left": task.walk.left_sole, "right": task.walk.right_sole}
    stance, other = ph["stance"], other_side(ph["stance"])
    s = _phase_sample(grid, rows, ph["t0"], np.append(np.asarray(ph["root_at"], float), 0.0))
    dth_ref = np.array(s.dtheta, float)
    if ph["kind"] == "single":
        model = cached_model(plant_st.robots[stance])
        design = cached_model(design_st.robots[stance])
    else:
        base = cached_model(plant_st.robots[stance], force_point=soles[other])
        held = held_rows(base, s.q[0], s.q[-1], soles[other])
        target = held_values(base, s.q[0] if x is None else x[:base.n], soles[other])
        target[[2, 3, 4]] = 0.0                        # on the floor and flat
        model = ClosedChainModel(base, sole=soles[other], rows=held, target=target)
        # the controller's design model: the open chain (module docstring)
        design = cached_model(design_st.robots[stance], force_point=soles[other])
    if controller.nu != model.nu:
        raise ValueError(f"the controller has {controller.nu} channels, the plant "
                         f"{model.nu} motors")
    pref = PhaseReference(reference.kind, ph["t1"] - ph["t0"], s, estimate, design)
    law_data = law.data(problem, pref, model, controller, s, dth_ref, s.t, K)
    return {"sample": s, "dtheta": dth_ref, "model": model, "design": design,
            "law_data": law_data, "K": K, "rows": rows}


def held_rows(model, q_start, q_end, sole: str) -> tuple:
    """The closed chain's directions the walk's NLP holds at the postures ``q_start``,
    ``q_end`` (:func:`flexitraj.ocp.tasks.walk.closure_rows`), by :data:`ROWS` name."""
    import casadi as ca

    from flexitraj.ocp.tasks.walk import closure_rows
    q = ca.SX.sym("q", model.n)
    _, names, _ = closure_rows(model, q, sole, np.zeros(3), postures=(q_start, q_end))
    return tuple(r for r in ROWS if any(nm.endswith(" " + r) for nm in names))


def _rz(psi: float) -> np.ndarray:
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def simulate_walk(problem: Problem, reference, *, initial_state=None, gains=None,
                  substeps: int | None = None, compile: bool = True, verbose: bool = False,
                  progress=None) -> WalkSimulation:
    """Simulate the true elastic robot tracking a walk's ``reference`` (module docstring).

    Parameters
    ----------
    problem : Problem
        A walk (``[task] kind = "walk"``): its robot (TRUE parameters) is the plant,
        ``[control]`` the controller, ``[simulation] initial_state`` the default start.
    reference : WalkReference or SavedWalk
        Read on its grid at the control period (``grid(dt)``, ``phase_table()``,
        ``stats``).
    initial_state : {"equilibrium", "reference"}, optional
        "equilibrium": the static equilibrium of the closed loop on both feet at t = 0;
        "reference": the reference's state.
    gains : (kp, kv), optional
        Override ``problem.control``'s gains.
    substeps : int, optional
        RK4 substeps per control period (default: from the spectral radius of each
        phase's closed loop, per phase; the largest is reported).
    compile : bool
        Compile the closed loops to C (one per stance sole and support, cached on disk).
    verbose : bool
        Print a line per phase.
    progress : callable, optional
        ``progress(line)`` per phase.

    Returns
    -------
    WalkSimulation
        ``success=False``, ``status="diverged"`` and ``t_fail`` where the state diverged
        (the result kept up to there).
    """
    from flexitraj.ocp.tasks.walk import other_side
    wall0 = time.perf_counter()
    task = problem.task
    say = progress or (print if verbose else (lambda line: None))
    controller, law, initial_state, est, (plant_st, design_st) = walk_run_setup(
        problem, reference, gains=gains, initial_state=initial_state)
    dt = controller.dt
    g = reference.grid(dt)
    t_all = np.asarray(g["t"], float)
    table = reference.phase_table()
    soles = {"left": task.walk.left_sole, "right": task.walk.right_sole}
    M = t_all.size
    n_j = len(reference.joint_names)
    X = None
    U = np.zeros((M, len(reference.motor_names)))
    rec = {k: np.full((M,) + shp, np.nan) for k, shp in (
        ("zmp", (2,)), ("load", (n_j,)), ("residual", ()))}
    feet = {side: {"wrench": np.zeros((M, 6)), "cop": np.full((M, 2), np.nan),
                   "sole": np.full((M, 3), np.nan), "loaded": np.zeros(M, bool)}
            for side in soles}
    phase_of = np.zeros(M, int)
    events, phases_out = [], []
    origin, psi = np.zeros(3), 0.0           # the current root sole's place in the world
    x = None
    u_prev = None
    status, success, t_fail, message = "ok", True, None, ""
    ns_used, rho_max = 0, 0.0
    m_good = M
    for i, ph in enumerate(table):
        t0, t1 = ph["t0"], ph["t1"]
        stance, other = ph["stance"], other_side(ph["stance"])
        single = ph["kind"] == "single"
        setup = phase_setup(problem, reference, i, stances=(plant_st, design_st), grid=g,
                            x=x, law=law, controller=controller, estimate=est)
        s, dth_ref, model, law_data = setup["sample"], setup["dtheta"], setup["model"], \
            setup["law_data"]
        rows, K = setup["rows"], setup["K"]
        rob_model = cached_model(plant_st.robots[stance])
        if i == 0:
            sampling_margin(model, controller)
        if x is None:
            affine = None if law_data is None else law.affine(law_data, model, controller, s,
                                                              dth_ref)
            F0 = np.zeros(6)
            x, label = starting_state(model, controller, initial_state, s, dth_ref[0],
                                      None, None, F0, affine=affine)
            th0, dth0 = motor_state(model, x)
            u_prev = controller(s.u[0], s.theta[0], dth_ref[0], th0, dth0)
        elif not single and table[i - 1]["kind"] == "single":     # the swing sole lands
            v_before = model.held_jacobian(x[:model.n]) @ x[model.n:2 * model.n]
            err = model.residual(x[:model.n])       # against the floor, before it is put down
            x = model.impact(model.put_down(x))
            events.append({"event": "touch-down", "side": other, "t": float(t0),
                           "velocity": v_before.tolist(), "position_error": err.tolist(),
                           "rows": list(model.rows)})
        if law.carries_input:
            law.start(law_data, u_prev)
        ns, rho = substeps_for(model, dt, K, x, s, substeps)
        ns_used, rho_max = max(ns_used, ns), max(rho_max, rho if np.isfinite(rho) else 0.0)
        cl = closed_loop(model, dt, ns, compile=compile, law=law)
        Xp, Up = cl.run(x, s.theta[:K], dth_ref[:K], s.u[:K], controller.kp, controller.kv,
                        law_data=law_data, parameters=model.parameters)
        kb = first_bad(Xp, model)
        good = Xp.shape[0] if kb is None else kb
        if X is None:
            X = np.full((M, Xp.shape[1]), np.nan)
        X[rows[:good]] = Xp[:good]
        U[rows[:min(good, K)]] = Up[:min(good, K)]
        phase_of[rows] = i
        # what the feet do (world frame); a switch instant is the later phase's
        for side in soles:
            feet[side]["wrench"][rows] = 0.0
            feet[side]["cop"][rows] = np.nan
            feet[side]["loaded"][rows] = False
        if good:
            Ug = np.vstack([Up, Up[-1:]])[:good]
            _, P, w = cl.evaluate_post(Xp[:good], Ug, parameters=model.parameters)
            rec["load"][rows[:good]] = P
            Rw = _rz(psi)
            zl = zmp_from_wrench(w)
            rec["zmp"][rows[:good]] = (np.c_[zl, np.zeros(good)] @ Rw.T + origin)[:, :2]
            q = Xp[:good, :model.n]
            if single:
                w_root = w
            else:
                Fo = np.asarray(model.evaluate("closure_wrench", Xp[:good], Ug), float)
                po = np.asarray(model.base.point(q, soles[other]), float).reshape(-1, 3)
                w_root = total_wrench(w, -Fo, po)         # both feet's, less the other's
                rec["residual"][rows[:good]] = np.max(np.abs(
                    np.atleast_2d(model.residual(q))), axis=1)
                _store_foot(feet[other], rows[:good], Fo, po, Rw, origin)
            _store_foot(feet[stance], rows[:good], w_root, np.zeros((good, 3)), Rw, origin)
            for side in soles:
                p_local = np.asarray(rob_model.point(q, soles[side]), float).reshape(-1, 3)
                feet[side]["sole"][rows[:good]] = p_local @ Rw.T + origin
        phases_out.append({"kind": ph["kind"], "stance": stance, "t0": t0, "t1": t1,
                           "substeps": ns, "rows": list(model.rows) if not single else []})
        say(f"[walk simulation] phase {i} ({ph['kind']} support on the {stance} sole, "
            f"{t0:.3f} - {t1:.3f} s): {'ok' if kb is None else 'diverged'}, RK4 x {ns}")
        if kb is not None:
            status, success = "diverged", False
            t_fail = float(t_all[rows[kb]])
            m_good = int(rows[kb])
            message = f"diverged at t = {t_fail:.4g} s in phase {i} ({ph['kind']} support)"
            break
        x = Xp[-1].copy()
        u_prev = Up[-1] if K else u_prev
        lifts_root = i + 1 < len(table) and table[i + 1]["stance"] != stance
        if not single and lifts_root:
            # rooted at the other sole from here on: the state is the same
            q = x[:model.n]
            p_o = np.asarray(model.base.point(q, soles[other]), float).ravel()
            yaw = held_values(model.base, q, soles[other])[5]
            origin = origin + _rz(psi) @ np.r_[p_o[:2], 0.0]
            psi = psi + float(np.arcsin(np.clip(yaw, -1.0, 1.0)))
            events.append({"event": "lift-off", "side": stance, "t": float(t1),
                           "new_root": other, "root_at": origin[:2].tolist(),
                           "root_yaw": psi})
        elif not single and i + 1 < len(table):
            events.append({"event": "lift-off", "side": other, "t": float(t1)})
    if success and M > 1:
        U[M - 1] = U[M - 2]                  # the input held at the last sample
    if success:
        message = (f"simulated {t_all[-1]:.4g} s of walk in {len(table)} phases, "
                   f"{M - 1} control periods of {dt * 1e3:.4g} ms under the {law.name} law")
    sl = slice(0, m_good)
    base0 = cached_model(plant_st.robots[table[0]["stance"]])
    q, dq, th_ae, dth_ae = base0.split_state(X[sl])
    theta, dtheta = base0.motor_angles(q, th_ae), base0.motor_angles(dq, dth_ae)
    wall = time.perf_counter() - wall0
    sim = WalkSimulation(
        t=frozen(t_all[sl]), phase=np.asarray(phase_of[sl]), q=frozen(q), dq=frozen(dq),
        theta=frozen(theta), dtheta=frozen(dtheta), xi=frozen(base0.deflection(q, th_ae)),
        u=frozen(U[sl]), load=frozen(rec["load"][sl]), zmp=frozen(rec["zmp"][sl]),
        closure_residual=frozen(rec["residual"][sl]),
        feet={side: {k: (frozen(v[sl]) if v.dtype != bool else np.asarray(v[sl]))
                     for k, v in d.items()} for side, d in feet.items()},
        q_ref=frozen(g["q"][sl]), theta_ref=frozen(g["theta"][sl]), u_ref=frozen(g["u"][sl]),
        zmp_ref=frozen(g["zmp"][sl]),
        feet_ref={side: {k: np.asarray(g[f"{side}_{k}"])[sl] for k in
                         ("wrench", "cop", "at", "loaded", "sole") if f"{side}_{k}" in g}
                  for side in soles},
        events=events, phases=phases_out, success=success, status=status, message=message,
        t_fail=t_fail, joint_names=tuple(reference.joint_names),
        motor_names=tuple(reference.motor_names), kind=str(reference.kind), law=law.name,
        dt=dt, substeps=ns_used, spectral_radius=rho_max, initial_state=str(initial_state),
        wall_time=wall)
    say(f"[walk simulation] {message} ({wall:.1f} s)")
    return sim


def _store_foot(rec: dict, rows, w, p_local, Rw, origin) -> None:
    """A foot's wrench (robot on ground, moment about the sole point ``p_local``, the
    root's frame) as world wrench, CoP and load flag on ``rows``."""
    wf = np.c_[w[:, 0:3] @ Rw.T, w[:, 3:6] @ Rw.T]
    rec["wrench"][rows] = wf
    loaded = wf[:, 2] < 0.0
    rec["loaded"][rows] = loaded
    with np.errstate(divide="ignore", invalid="ignore"):
        cop = zmp_from_wrench(wf)
    p_world = p_local @ Rw.T + origin
    rec["cop"][rows] = np.where(loaded[:, None], cop + p_world[:, :2], np.nan)
