"""A free robot walking on the MuJoCo floor (``plant = "mujoco-floor"`` for a walk).

The robot's MJCF on a floor (:func:`flexitraj.export.mjcf.to_mjcf` with ``floor=True``):
the sole it is rooted at is a free body, and both soles are boxes of the foot's size that
touch the floor plane through explicit contact pairs. Nothing is welded: the feet make
and break contact as MuJoCo computes it. The run starts from the closed loop's static
equilibrium on both feet (flexitraj's, :func:`flexitraj.simulation.walking.phase_setup`),
put on the floor and settled under ``pd`` as the half step's floor run is
(:mod:`flexitraj.simulation.mujoco_loop`). The controller reads the joint state (the
free base is not measured); its per-phase data are those of flexitraj's walk simulator
(the phase of the *plan* at each instant: the law does not detect contacts).

Measured per run: both feet's contact wrench, CoP, tilt and slip, the touch-down and
lift-off times against the plan, whether and when the robot fell (its centre of mass
:data:`~flexitraj.simulation.mujoco_loop.FALL_DROP` below the reference's, or a loaded
foot tilted beyond :data:`~flexitraj.simulation.mujoco_loop.FALL_TILT`; the centre of
mass is compared with the reference's, whose height changes as it walks) and the trunk's
final position error against the reference. A run that falls stops there.
"""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from flexitraj.control.controller import sampling_margin
from flexitraj.control.laws import law as get_law
from flexitraj.description.types import Problem
from flexitraj.model.cache import cached_model
from flexitraj.model.dynamics import total_wrench, zmp_from_wrench
from flexitraj.simulation.mujoco_loop import FALL_DROP, FALL_TILT, _settle
from flexitraj.simulation.mujoco_plant import MujocoPlant
from flexitraj.simulation.result import WalkSimulation, frozen
from flexitraj.simulation.setup import diverged, starting_state, substeps_for
from flexitraj.simulation.walking import phase_setup, walk_run_setup

#: A foot is on the floor where its normal force is at least this fraction of the weight.
CONTACT = 0.01

WELD_SUBSTEPS = 8
"""The fewest MuJoCo steps per control period with the soles held (``plant="mujoco"``)."""

WELD_TIME = 4
"""The holding constraints' time constant in MuJoCo steps (``solref``; MuJoCo asks for at
least 2): stiff constraints, solved with the rest of the dynamics (soft, as MuJoCo's are)."""


def simulate_walk_mujoco(problem: Problem, reference, *, floor: bool = True,
                         initial_state=None, gains=None, substeps: int | None = None,
                         integrator: str = "RK4", verbose: bool = False,
                         progress=None) -> WalkSimulation:
    """Simulate a walk's ``reference`` tracked by the robot in MuJoCo: free on the floor,
    or (``floor=False``, ``plant="mujoco"``) with its soles held phase by phase.

    Parameters are those of :func:`flexitraj.simulation.walking.simulate_walk`;
    ``integrator`` is MuJoCo's, with ``substeps`` steps per control period (default:
    from the spectral radius of the first phase's closed loop; at least
    :data:`WELD_SUBSTEPS` held).

    ``floor=False`` is flexitraj's plant in MuJoCo: no contacts; the stance sole held by
    three point constraints (MuJoCo ``connect``, :data:`WELD_TIME`), the second sole in
    double support by two (its yaw free) or three, as flexitraj's closed chain holds it,
    each switched on where its sole stands.

    Returns
    -------
    WalkSimulation
        With ``plant="mujoco-floor"``; ``extra`` holds ``fell``, ``fall_time``, per side
        ``tilt`` (m,) [rad], ``slip_max`` [m] (the largest horizontal travel of a foot
        while on the floor), ``contacts`` (each foot's measured touch-downs and
        lift-offs against the plan's), ``trunk_error`` [m] (the trunk's final position
        against the reference's), ``settle_time``.
    """
    from flexitraj.ocp.tasks.walk import other_side, sole_name
    wall0 = time.perf_counter()
    task = problem.task
    say = progress or (print if verbose else (lambda line: None))
    controller, law, initial_state, est, stances = walk_run_setup(
        problem, reference, gains=gains, initial_state=initial_state)
    dt = controller.dt
    root = stances[0].root
    soles = {side: sole_name(task, side) for side in ("left", "right")}
    g = reference.grid(dt)
    t = np.asarray(g["t"], float)
    table = reference.phase_table()
    M = t.size
    model0 = cached_model(problem.robot)
    weight = float(model0.total_mass * np.linalg.norm(problem.robot.gravity))

    def setup(i, x):
        return phase_setup(problem, reference, i, stances=stances, grid=g, x=x, law=law,
                           controller=controller, estimate=est)

    cur = setup(0, None)
    sampling_margin(cur["model"], controller)
    s0, d0 = cur["sample"], cur["dtheta"]
    affine = None if cur["law_data"] is None else law.affine(cur["law_data"], cur["model"],
                                                             controller, s0, d0)
    x0, label = starting_state(cur["model"], controller, initial_state, s0, d0[0], None, None,
                               np.zeros(6), affine=affine)
    ns, rho = substeps_for(cur["model"], dt, cur["K"], x0, s0, substeps)
    if not floor and substeps is None:
        ns = max(ns, WELD_SUBSTEPS)
    # the swing box on the other sole: the floor MJCF's "swing point"
    prob_m = replace(problem, task=replace(task, swing_point=soles[other_side(root)]))
    plant = MujocoPlant(prob_m, model0, floor=True, timestep=dt / ns, integrator=integrator)
    geoms = {root: plant.sole_geom, other_side(root): plant.swing_geom}
    welds = None if floor else _welded(plant, geoms, dt / ns)
    site = {side: _sole_locator(plant, problem.robot, soles[side]) for side in soles}
    mj, m, d = plant.mj, plant.m, plant.d
    plant.set_state(x0)
    hold_law = law if law.holds_itself else get_law("pd")

    def hold(x):
        return hold_law.output(cur["law_data"], controller, cur["model"], 0, x, s0, d0)
    if floor:
        settle_time, _, _ = _settle(plant, hold, dt, ns)
    else:
        settle_time = 0.0
        mj.mj_forward(m, d)
        _hold_soles(plant, welds, _held_sides(table, 0, cur["model"]), site, geoms)
    com0 = float(d.subtree_com[plant.sole_body][2])
    com_ref = _reference_com_height(reference, g, stances[0], dt)
    com_ref = com_ref - com_ref[0] + com0          # from where it settled
    n, e = model0.n, model0.n_theta
    X = np.full((M, model0.nx), np.nan)
    U = np.zeros((M, model0.nu))
    zmp = np.full((M, 2), np.nan)
    feet = {side: {"wrench": np.zeros((M, 6)), "cop": np.full((M, 2), np.nan),
                   "sole": np.full((M, 3), np.nan), "loaded": np.zeros(M, bool),
                   "tilt": np.zeros(M)} for side in soles}
    com_drop = np.zeros(M)
    phase_of = np.asarray(g["phase"], int)
    status, t_fail, m_good, message = "ok", None, M, ""
    i_cur = 0
    d.ctrl[plant.act] = hold(plant.get_state())
    zmp_held = s0.zmp[0] + np.asarray(table[0]["root_at"], float)
    u_prev = np.array(d.ctrl[plant.act], float)
    if law.carries_input:
        law.start(cur["law_data"], u_prev)
    for k in range(M):
        i = int(phase_of[k])
        x = plant.get_state()
        if i != i_cur:
            cur = setup(i, x)
            i_cur = i
            if welds is not None:
                _hold_soles(plant, welds, _held_sides(table, i, cur["model"]), site, geoms)
            if law.carries_input:
                law.start(cur["law_data"], u_prev)
        if diverged(x, n, e)[0]:
            status, t_fail, m_good = "diverged", float(t[k]), k
            message = f"diverged at t = {t[k]:.4g} s"
            break
        mj.mj_forward(m, d)
        mj.mj_rnePostConstraint(m, d)
        if welds is None:
            _record_feet(plant, feet, geoms, site, k)
            w = plant.wrench_on_world()
        else:
            _record_welds(plant, feet, welds, site, k)
            w = sum(total_wrench(np.zeros(6), feet[side]["wrench"][k], feet[side]["sole"][k])
                    for side in soles)
        with np.errstate(divide="ignore", invalid="ignore"):
            z = zmp_from_wrench(w)
        if np.all(np.isfinite(z)):
            zmp_held = z
        origin = np.asarray(table[i]["root_at"], float)
        kl = k - int(cur["rows"][0])
        u = law.output(cur["law_data"], controller, cur["model"], kl, x, cur["sample"],
                       cur["dtheta"], zmp_held - origin if law.measures_zmp else None)
        d.ctrl[plant.act] = u
        X[k], U[k], zmp[k] = x, u, z
        com_drop[k] = com_ref[k] - float(d.subtree_com[plant.sole_body][2])
        if floor and (com_drop[k] > FALL_DROP or any(
                -feet[sd]["wrench"][k, 2] >= CONTACT * weight and feet[sd]["tilt"][k] > FALL_TILT
                for sd in soles)):
            m_good = k + 1                  # fallen: the run stops here
            break
        if k == M - 1:
            break
        for _ in range(ns):
            mj.mj_step(m, d)
        u_prev = np.asarray(u, float)
        warn = plant.warnings()
        if warn:
            status, t_fail, m_good = "mujoco_warning", float(t[k + 1]), k + 1
            message = f"MuJoCo warning {', '.join(warn)} at t = {t[k + 1]:.4g} s"
            break
    sl = slice(0, m_good)
    loaded = {side: -feet[side]["wrench"][sl, 2] >= CONTACT * weight for side in soles}
    tilted = np.zeros(m_good, bool)
    for side in soles:
        tilted |= loaded[side] & (feet[side]["tilt"][sl] > FALL_TILT)
    fallen = np.flatnonzero((com_drop[sl] > FALL_DROP) | tilted) if floor else np.zeros(0, int)
    fell = bool(fallen.size)
    success = status == "ok" and not fell
    if status == "ok":
        status = "fell" if fell else "ok"
        message = (f"fell at t = {t[fallen[0]]:.4g} s" if fell else
                   f"walked {t[-1]:.4g} s {'on the MuJoCo floor' if floor else 'in MuJoCo, the soles held'} ({len(table)} phases, "
                   f"{ns} steps of {dt / ns * 1e6:.4g} µs per period) under the {law.name} law")
    contacts = {side: _contact_events(t[sl], loaded[side],
                                      -np.asarray(g[f"{side}_wrench"])[sl, 2] >= CONTACT * weight)
                for side in soles}
    slip = {side: _slip(feet[side]["sole"][sl], loaded[side]) for side in soles}
    trunk_error = _trunk_error(problem, reference, plant, g, stances) if m_good == M else None
    q, dq, th_ae, dth_ae = model0.split_state(X[sl])
    wall = time.perf_counter() - wall0
    sim = WalkSimulation(
        t=frozen(t[sl]), phase=phase_of[sl], q=frozen(q), dq=frozen(dq),
        theta=frozen(model0.motor_angles(q, th_ae)),
        dtheta=frozen(model0.motor_angles(dq, dth_ae)), xi=frozen(model0.deflection(q, th_ae)),
        u=frozen(U[sl]), load=frozen(np.full((m_good, n), np.nan)), zmp=frozen(zmp[sl]),
        closure_residual=frozen(np.full(m_good, np.nan)),
        feet={side: {kk: (np.asarray(v[sl]) if v.dtype == bool else frozen(v[sl]))
                     for kk, v in f.items() if kk != "tilt"} for side, f in feet.items()},
        q_ref=frozen(g["q"][sl]), theta_ref=frozen(g["theta"][sl]), u_ref=frozen(g["u"][sl]),
        zmp_ref=frozen(g["zmp"][sl]),
        feet_ref={side: {kk: np.asarray(g[f"{side}_{kk}"])[sl] for kk in
                         ("wrench", "cop", "at", "loaded", "sole") if f"{side}_{kk}" in g}
                  for side in soles},
        events=[], phases=[{"kind": p["kind"], "stance": p["stance"], "t0": p["t0"],
                            "t1": p["t1"], "substeps": ns, "rows": []} for p in table],
        success=success, status=status, message=message,
        t_fail=float(t[fallen[0]]) if fell else t_fail,
        joint_names=tuple(reference.joint_names), motor_names=tuple(reference.motor_names),
        kind=str(reference.kind), law=law.name, dt=dt, substeps=ns,
        spectral_radius=float(rho) if np.isfinite(rho) else 0.0,
        initial_state=f"{label} (settled on the floor)" if floor else label, wall_time=wall,
        plant="mujoco-floor" if floor else "mujoco",
        extra={"fell": fell, "fall_time": float(t[fallen[0]]) if fell else None,
               "tilt": {side: frozen(feet[side]["tilt"][sl]) for side in soles},
               "slip_max": slip, "contacts": contacts, "trunk_error": trunk_error,
               "com_drop_max": float(np.max(com_drop[sl])) if m_good else 0.0,
               "settle_time": settle_time})
    say(f"[walk in MuJoCo] {message} ({wall:.1f} s)")
    return sim


def _sole_locator(plant, robot, sole: str):
    """Where to read a sole point in MuJoCo: its site, or, for a point on the ground of the
    robot as described (the root sole: no body carries it in the MJCF), the free root body
    and the point's coordinates in it."""
    mj = plant.mj
    sid = mj.mj_name2id(plant.m, mj.mjtObj.mjOBJ_SITE, sole)
    if sid >= 0:
        return ("site", sid)
    return ("root", np.asarray(robot.point(sole).xyz, float))


def _sole_point(plant, where) -> np.ndarray:
    """World position (3,) of a sole point located by :func:`_sole_locator`."""
    d = plant.d
    if where[0] == "site":
        return np.array(d.site_xpos[where[1]])
    b = plant.sole_body
    return np.array(d.xpos[b]) + np.array(d.xmat[b]).reshape(3, 3) @ where[1]


def _held_sides(table, i, model) -> dict:
    """The soles phase ``i`` holds and how: ``{side: 6 or 5}``, the stance sole fully, the
    other in double support along the rows of its closed chain (``model``'s; 5 where
    its yaw is free)."""
    ph = table[i]
    if ph["kind"] == "single":
        return {ph["stance"]: 6}
    other = "left" if ph["stance"] == "right" else "right"
    return {ph["stance"]: 6, other: 6 if "yaw" in model.rows else 5}


#: [m] the offsets of the second and third held points of a sole: along its normal and
#: along its x axis
HOLD_ARM = 0.15


def _welded(plant, geoms, h) -> dict:
    """The plant rebuilt with no contacts and, on each sole's body, three point
    constraints (MuJoCo ``connect``; all off): the sole point, a point above it on the
    sole's normal and one ahead of it along the sole's x axis (the sole box's axes), ``{side: (equality ids, body id)}``. The first two hold
    the sole but its yaw; the third holds the yaw too."""
    mj = plant.mj
    bodies = {side: int(plant.m.geom_bodyid[g]) for side, g in geoms.items()}
    tc = WELD_TIME * h
    eq = "".join(f'<connect name="hold_{side}_{k}" '
                 f'body1="{mj.mj_id2name(plant.m, mj.mjtObj.mjOBJ_BODY, b)}" anchor="0 0 0" '
                 f'solref="{tc:.6g} 1" active="false"/>'
                 for side, b in bodies.items() for k in range(3))
    xml = plant.xml.replace("</mujoco>", f"  <equality>{eq}</equality>\n</mujoco>")
    integrator = plant.m.opt.integrator
    plant.xml = xml
    plant.m = mj.MjModel.from_xml_string(xml)
    plant.m.opt.integrator = integrator
    plant.m.opt.disableflags |= int(mj.mjtDisableBit.mjDSBL_CONTACT)
    plant.d = mj.MjData(plant.m)
    return {side: ([mj.mj_name2id(plant.m, mj.mjtObj.mjOBJ_EQUALITY, f"hold_{side}_{k}")
                    for k in range(3)], b) for side, b in bodies.items()}


def _hold_soles(plant, welds, held, sites, geoms) -> None:
    """Hold the soles of ``held`` (``{side: 6 or 5}``, :func:`_held_sides`) and release
    the others; a point constraint switched on holds its point where it is now (one
    already on stays as it is)."""
    d = plant.d
    for side, (eids, b) in welds.items():
        count = held.get(side, 0)
        on = 3 if count == 6 else 2 if count == 5 else 0
        p = _sole_point(plant, sites[side])
        R = np.array(d.xmat[b]).reshape(3, 3)
        xb = np.array(d.xpos[b])
        S = np.array(d.geom_xmat[geoms[side]]).reshape(3, 3)   # the sole box: its normal
        for k, eid in enumerate(eids):
            if k < on and not d.eq_active[eid]:
                pw = p + HOLD_ARM * (S[:, 2] if k == 1 else S[:, 0] if k == 2 else 0.0)
                plant.m.eq_data[eid, 0:3] = R.T @ (pw - xb)    # on the sole's body
                plant.m.eq_data[eid, 3:6] = pw                  # in the world
            d.eq_active[eid] = k < on


def _record_welds(plant, feet, welds, site, k) -> None:
    """Each held sole's wrench on the world (force, moment about its sole point) from the
    constraint forces on its body, and its CoP."""
    d = plant.d
    for side, (eids, b) in welds.items():
        p_sole = _sole_point(plant, site[side])
        rec = feet[side]
        rec["sole"][k] = p_sole
        if not d.eq_active[eids[0]]:
            continue
        c = np.array(d.subtree_com[plant.m.body_rootid[b]])
        tau, f = np.array(d.cfrc_ext[b, :3]), np.array(d.cfrc_ext[b, 3:])
        w = -np.r_[f, tau + np.cross(c - p_sole, f)]
        rec["wrench"][k] = w
        rec["loaded"][k] = w[2] < 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            rec["cop"][k] = zmp_from_wrench(w) + p_sole[:2] if w[2] < 0.0 else np.nan


def _reference_com_height(reference, g, stances, dt) -> np.ndarray:
    """The reference's centre-of-mass height (m,) [m] on its grid ``g`` (each phase's
    tree, rooted on the floor)."""
    z = np.zeros(len(g["t"]))
    for ph in reference.phase_table():
        rows = np.arange(int(round(ph["t0"] / dt)), int(round(ph["t1"] / dt)) + 1)
        model = cached_model(stances.robots[ph["stance"]])
        z[rows] = np.asarray(model.evaluate("com", np.asarray(g["q"])[rows]), float)[:, 2]
    return z


def _record_feet(plant, feet, geoms, site, k) -> None:
    """Each sole's contact wrench (the robot's on the floor, moment about its sole point),
    CoP, sole point and tilt at sample ``k``."""
    d = plant.d
    for side, gid in geoms.items():
        p_sole = _sole_point(plant, site[side])
        F, Mo, num, fz = np.zeros(3), np.zeros(3), np.zeros(2), 0.0
        for c in range(d.ncon):
            con = d.contact[c]
            if gid not in (con.geom1, con.geom2):
                continue
            f, p = plant.contact_force(c)          # the floor on the sole
            F += f
            Mo += np.cross(p - p_sole, f)
            num += p[:2] * f[2]
            fz += f[2]
        rec = feet[side]
        rec["wrench"][k] = -np.r_[F, Mo]
        rec["loaded"][k] = fz > 0.0
        rec["cop"][k] = num / fz if fz > 0.0 else np.nan
        rec["sole"][k] = p_sole
        R = np.array(d.geom_xmat[gid]).reshape(3, 3)
        rec["tilt"][k] = float(np.arccos(np.clip(R[2, 2], -1.0, 1.0)))


def _edges(flag) -> tuple[np.ndarray, np.ndarray]:
    f = np.asarray(flag, bool).astype(int)
    dfl = np.diff(f)
    return np.flatnonzero(dfl == 1) + 1, np.flatnonzero(dfl == -1) + 1


def _contact_events(t, measured, planned) -> list[dict]:
    """The plan's touch-downs and lift-offs of a foot, each with the measured one nearest
    to it (``t_plan``, ``t_run`` [s] or None)."""
    out = []
    for kind, pe, me in (("touch-down", *[_edges(planned)[0], _edges(measured)[0]]),
                         ("lift-off", *[_edges(planned)[1], _edges(measured)[1]])):
        for kp in pe:
            j = int(np.argmin(np.abs(me - kp))) if me.size else None
            out.append({"event": kind, "t_plan": float(t[kp]),
                        "t_run": None if j is None else float(t[me[j]])})
    return sorted(out, key=lambda ev: ev["t_plan"])


def _slip(p, on) -> float:
    """The largest horizontal travel [m] of a sole while it stays on the floor."""
    best, start = 0.0, None
    for k in range(len(on)):
        if on[k] and start is None:
            start = k
        elif not on[k]:
            start = None
        if start is not None:
            best = max(best, float(np.hypot(*(p[k, :2] - p[start, :2]))))
    return best


def _trunk_error(problem, reference, plant, g, stances) -> float | None:
    """The trunk frame's final position error [m] against the reference's (the frame's
    origin in the last phase's tree at the reference's last posture)."""
    from flexitraj.model.stance import FRAME_POINT
    tf = problem.task.trunk_frame
    mj = plant.mj
    sid = -1 if tf is None else mj.mj_name2id(plant.m, mj.mjtObj.mjOBJ_SITE, tf)
    if sid < 0:
        return None
    last = reference.phase_table()[-1]
    model = cached_model(stances[0].robots[last["stance"]])
    q = np.asarray(g["q"])[-1]
    if FRAME_POINT + tf in model.point_names:
        p = np.asarray(model.point(q, FRAME_POINT + tf), float)
    else:
        p = model.frame(q, tf)[:3, 3]
    p = p + np.append(np.asarray(last["root_at"], float), 0.0)
    return float(np.linalg.norm(np.array(plant.d.site_xpos[sid]) - p))
