"""The walking task: several steps, stance switching and double support, as phases.

A walk of ``S`` steps is the sequence of phases

    DS_0, SS_1, DS_1, SS_2, ..., SS_S, DS_S

(``DS``: double support, ``SS``: single support; with ``double_support = 0`` a single step
is ``SS_1`` alone, the half step). Each phase is a :class:`~flexitraj.ocp.nlp.MechanicalOCP`
on its own grid, over the robot rooted at that phase's stance sole
(:func:`flexitraj.model.stance.reroot`): the joint angles are the same quantities under
either root, so the phases share ``q, v, a`` (and the jerk, the AE deflections and the load
rates of the motor side) at their common instants, the links of
:func:`walk_links`. Every phase works in its root sole's frame: the world frame moved to
that sole's footstep (straight walking on flat ground: a translation).

* **Single support** (``SS_k``): :func:`~flexitraj.ocp.tasks.halfstep.halfstep_ocp` with
  the swing foot going from its footstep to the next one in the stance sole's frame, the
  ends free (not at rest) except where the walk starts or ends.
* **Double support** (:func:`double_support_ocp`): rooted at the sole that stood in the
  previous step (for ``DS_0``: that stands in the first), the chain is closed by the other
  sole: its position and flatness (and yaw, where the joints can change it) at every knot,
  its velocity at both ends (touch-down and lift-off at rest), and where the root lifts
  off, the other sole's acceleration too (the next single support, rooted at it, takes it
  for fixed). Its wrench ``F`` (the robot
  on the ground: force [N], moment about the sole point [N m]) is a variable at every point
  (the model's environment wrench, ``cached_model(robot, force_point=sole)``), so the load
  torques are ``P = H a + h + J^T F`` and the root wrench is the rest. Each foot's centre of
  pressure stays in its own sole, within a friction pyramid, pressing with at least
  ``min_normal_force`` of the weight away from its switch instants; the foot that has just
  landed starts with ``F = 0`` and the root, when it lifts at the end, ends with a zero
  wrench: the wrenches (hence ZMP°) go continuously through every switch.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import casadi as ca
import numpy as np
import scipy.sparse as sp

from flexitraj.description.types import Foot, Task
from flexitraj.errors import ProblemError, SolverError
from flexitraj.model.dynamics import ElasticModel, total_wrench
from flexitraj.ocp.motor_rows import MotorSide
from flexitraj.ocp.nlp import MechanicalOCP
from flexitraj.ocp.phases import Link, PhasedLayout
from flexitraj.ocp.points import NodeParameters
from flexitraj.ocp.tasks.halfstep import (_le_frequencies, _up, default_guess, joint_bounds,
                                          joint_rows, rest_ends, row_bounds,
                                          zmp_and_motor_rows)

SIDES = ("left", "right")


def other_side(side: str) -> str:
    return "right" if side == "left" else "left"


@dataclass(frozen=True)
class Phase:
    """One phase of a walk.

    Attributes
    ----------
    kind : {"single", "double"}
    stance : {"left", "right"}
        The sole the phase's model is rooted at.
    t0, duration : float
        [s] in the walk's time.
    root_at : ndarray, shape (2,)
        World position [m] of the root sole (the phase's frame origin).
    other_from, other_to : ndarray, shape (2,)
        World positions [m] of the other sole at the start and the end (equal in double
        support).
    landed : bool
        Double support: the other sole touched down at the start (its wrench starts at 0).
    lifts : str or None
        Double support: the sole that lifts off at the end (``"root"`` or ``"other"``; its
        wrench ends at 0), ``None`` where the walk ends.
    static_start, static_end : bool
        At rest there (where the walk starts or ends).
    """

    kind: str
    stance: str
    t0: float
    duration: float
    root_at: np.ndarray
    other_from: np.ndarray
    other_to: np.ndarray
    landed: bool = False
    lifts: str | None = None
    static_start: bool = False
    static_end: bool = False

    @property
    def other(self) -> str:
        return other_side(self.stance)

    @property
    def t1(self) -> float:
        return self.t0 + self.duration


def foot_of(foot: Foot, side: str, root: str) -> Foot:
    """The support rectangle of the ``side`` sole, ``foot`` being the one of the robot's
    root sole (side ``root``): the same, mirrored in y for the other side."""
    if side == root:
        return foot
    return Foot(center=np.array([foot.center[0], -foot.center[1]], float),
                size=np.asarray(foot.size, float).copy())


def sole_name(task: Task, side: str) -> str:
    return task.walk.left_sole if side == "left" else task.walk.right_sole


def root_side(model: ElasticModel, task: Task) -> str:
    """The side of the sole the robot as described is rooted at: the sole point at the
    ground origin at ``q = 0``."""
    q0 = np.zeros(model.n)
    d = {s: float(np.linalg.norm(model.point(q0, sole_name(task, s))[:2])) for s in SIDES}
    side = min(d, key=d.get)
    if d[side] > 1e-6:
        raise ProblemError(f"neither sole point ({task.walk.left_sole!r}, "
                           f"{task.walk.right_sole!r}) is at the robot's root (the ground "
                           "origin at q = 0): name the root's sole in left_sole or right_sole",
                           table="task", field="right_sole")
    return side


def plan(task: Task, start: dict[str, np.ndarray]) -> list[Phase]:
    """The phases of ``task.walk`` from the soles' start positions ``start``
    (``{"left": (2,), "right": (2,)}``, world)."""
    w = task.walk
    pos = {s: np.asarray(start[s], float).copy() for s in SIDES}
    ss, ds = w.single_support, w.double_support
    swing = w.first_swing
    out, t = [], 0.0
    periodic = w.periodic
    if periodic:          # the swing foot starts one step behind the stance foot
        pos[swing][0] = pos[other_side(swing)][0] - w.step_length
    if ds > 0 and not periodic:
        ds0 = w.start_double_support
        out.append(Phase("double", other_side(swing), t, ds0, pos[other_side(swing)].copy(),
                         pos[swing].copy(), pos[swing].copy(), landed=False, lifts="other",
                         static_start=True))
        t += ds0
    for k in range(w.steps):
        stance = other_side(swing)
        if w.footsteps is not None:
            to = np.asarray(w.footsteps[k], float)
        else:
            to = np.array([pos[stance][0] + w.step_length, pos[swing][1]])
        last = k == w.steps - 1
        out.append(Phase("single", stance, t, ss, pos[stance].copy(), pos[swing].copy(),
                         to.copy(), static_start=(ds == 0 and k == 0 and not periodic),
                         static_end=(ds == 0 and last and not periodic)))
        t += ss
        pos[swing] = to
        if ds > 0:
            dk = w.end_double_support if (last and not periodic) else ds
            out.append(Phase("double", stance, t, dk, pos[stance].copy(), to.copy(), to.copy(),
                             landed=True, lifts=("root" if (not last or periodic) else None),
                             static_end=(last and not periodic)))
            t += dk
        swing = stance
    return out


def phase_task(task: Task, phase: Phase) -> Task:
    """The half-step :class:`Task` of a single-support phase, in its stance sole's frame."""
    o = np.append(phase.root_at, 0.0)
    return replace(task, kind="halfstep", duration=phase.duration,
                   swing_point=sole_name(task, phase.other),
                   start=np.append(phase.other_from, 0.0) - o,
                   end=np.append(phase.other_to, 0.0) - o, q_start=None, q_end=None)


def _aligned(model: ElasticModel, q, frame: str):
    """Rotation (3 × 3, SX) of ``frame`` composed with its rotation at q = 0 undone: the
    identity while the frame is as at the standing pose."""
    kj = model.frame_names.index(frame)
    R = model.casadi["frames"](q)[2 * kj]
    R0 = model.frame(np.zeros(model.n), frame)[:3, :3]
    return R @ ca.DM(R0.T)


INDEPENDENT = 1.0e-2
"""The closed chain's yaw row is kept where it is independent of the rows kept before it:
the smallest singular value of their (row-normalized) Jacobian above this fraction of the
largest (the other rows: unless exactly dependent, 1e-7). On the 13-DOF humanoid (hips z locked) the yaw row's is 2e-4 of the largest at
the switch postures of walk13 (the others' 0.07 and more): a yaw that pitch and roll
joints make only at second order; kept, IPOPT's multipliers diverged (dual
infeasibility 1e12)."""


def closure_rows(model: ElasticModel, q, sole: str, at: np.ndarray, postures=(),
                 full: bool = False):
    """The closed chain of double support (SX): the sole point at ``at`` (3,), the sole flat
    and not yawed; only the rows independent at the closed postures ``postures`` (default
    the standing pose q = 0): a yaw the joints cannot produce at first order while both
    soles are flat (the 13-DOF humanoid's hips z are locked) is no constraint there, and
    its row would make the Jacobian rank-deficient. Returns ``(rows, names, J)``: the rows,
    their names and their Jacobian (for the velocity rows ``J v``); with ``full`` also the
    names and the Jacobian of all six (the sole's acceleration where the root lifts off
    and a single support rooted at that sole takes the motion over: its yaw too)."""
    frame = model.robot.point(sole).joint
    k = model.point_names.index(sole)
    p = model.casadi["points"](q)[:, k]
    R = _aligned(model, q, frame)
    cand = [(p[0] - at[0], "x"), (p[1] - at[1], "y"), (p[2] - at[2], "z"),
            (R[0, 2], "pitch (flat)"), (R[1, 2], "roll (flat)"), (R[1, 0], "yaw")]
    J = ca.Function("J", [q], [ca.jacobian(ca.vertcat(*[c[0] for c in cand]), q)])
    keep = list(range(6))
    for qp in (list(postures) or [np.zeros(model.n)]):
        Js = np.array(J(np.asarray(qp, float)))
        Js = Js / np.maximum(np.abs(Js).max(axis=1, keepdims=True), 1e-300)
        basis, kept = np.zeros((0, model.n)), []
        for i in keep:
            trial = np.vstack([basis, Js[i]])
            sv = np.linalg.svd(trial, compute_uv=False)
            # the yaw row goes where it is weakly independent; any other only where it is
            # exactly dependent (a singular posture: the chain keeps its other rows)
            tol = INDEPENDENT if cand[i][1] == "yaw" else 1e-7
            if np.abs(Js[i]).max() > 1e-9 and sv[-1] > tol * sv[0]:
                basis = trial
                kept.append(i)
        keep = kept
    rows = [cand[i][0] for i in keep]
    names = [f"closed chain: {sole} {cand[i][1]}" for i in keep]
    Jk = ca.jacobian(ca.vertcat(*rows), q)
    if full:
        return rows, names, Jk, [f"closed chain: {sole} {c[1]}" for c in cand], J(q)
    return rows, names, Jk


def double_support_ocp(model: ElasticModel, task: Task, foot: Foot, phase: Phase, *,
                       sole: str, colloc, q_start=None, q_end=None, compile: bool = True,
                       motor_side: bool = False, postures: tuple = (),
                       other_foot: Foot | None = None) -> MechanicalOCP:
    """A double-support phase (see the module docstring) over ``model``, rooted at the
    phase's stance sole, with the environment wrench at the other sole ``sole``
    (``model.force_point``). ``foot`` is the root sole's support rectangle, ``other_foot``
    the other sole's (default the same; :func:`foot_of` mirrors it)."""
    n = model.n
    w_ = task.walk
    q, v, a = ca.SX.sym("q", n), ca.SX.sym("v", n), ca.SX.sym("a", n)
    j = ca.SX.sym("j", n)
    ms = MotorSide(model, offset=8) if motor_side else None
    e = ca.SX.sym("e", 8 + (ms.size if ms else 0))
    Fb = e[2:8]
    P, wa = model.casadi["load_and_wrench"](q, v, a, Fb)
    at = np.append(phase.other_to - phase.root_at, 0.0)
    wt = total_wrench(wa, Fb, at)        # both feet, moments about the root's origin
    par = NodeParameters()
    W = task.weights
    mot = model.index_motor
    L = (par(W["torque"]) * ca.sumsqr(P[mot]) + par(W["velocity"]) * ca.sumsqr(v)
         + par(W["acceleration"]) * ca.sumsqr(a))
    mg = model.total_mass * float(np.linalg.norm(model.robot.gravity))
    inf = np.inf
    bounds_of = {"root foot": foot.bounds(task.zmp_margin),
                 "other foot": (other_foot or foot).bounds(task.zmp_margin)}
    mu = par(w_.friction)
    rows = []          # (expr, lb, ub, between, name)

    def foot_rows(wr, label, btw):
        Fx, Fy, Fz, Mx, My = wr[0], wr[1], wr[2], wr[3], wr[4]
        lo, hi = (par(b) for b in bounds_of[label])
        # in units of the weight (m and 1), as the pressing rows
        return [((-My - lo[0] * Fz) / mg, -inf, 0.0, btw, f"{label} CoP x >= sole min"),
                ((-My - hi[0] * Fz) / mg, 0.0, inf, btw, f"{label} CoP x <= sole max"),
                ((Mx - lo[1] * Fz) / mg, -inf, 0.0, btw, f"{label} CoP y >= sole min"),
                ((Mx - hi[1] * Fz) / mg, 0.0, inf, btw, f"{label} CoP y <= sole max"),
                ((Fx + mu * Fz) / mg, -inf, 0.0, btw, f"{label} friction +x"),
                ((-Fx + mu * Fz) / mg, -inf, 0.0, btw, f"{label} friction -x"),
                ((Fy + mu * Fz) / mg, -inf, 0.0, btw, f"{label} friction +y"),
                ((-Fy + mu * Fz) / mg, -inf, 0.0, btw, f"{label} friction -y")]
    press, foot_range = {}, {}
    # the other foot's rows are linear in its wrench, which is interpolated linearly
    # between the points: they hold there where they hold at the points (the CoP of two
    # wrenches pressing alike lies between theirs), so they are not repeated there
    for label, wr, btw in (("root foot", wa, True), ("other foot", Fb, False)):
        start_ = len(rows)
        rows += foot_rows(wr, label, btw)
        press[label] = len(rows)
        foot_range[label] = range(start_, len(rows) + 1)
        rows.append((wr[2] / mg, -inf, 0.0, btw, f"{label} pressing on the ground"))
    zero_rows = {}
    for label, wr in (("root foot", wa), ("other foot", Fb)):
        zero_rows[label] = range(len(rows), len(rows) + 6)
        for i in range(6):
            rows.append((wr[i] / mg, -inf, inf, False, f"{label} wrench at its switch"))
    # the chain closed by the other sole, and its velocity at the ends
    crow, cnames, Jc, enames, Je = closure_rows(model, q, sole, at, postures, full=True)
    closure = range(len(rows), len(rows) + len(crow))
    for r, nm in zip(crow, cnames):
        rows.append((r, -inf, inf, False, nm))
    vel = range(len(rows), len(rows) + len(enames))
    Jv = ca.mtimes(Je, v)
    for r, nm in zip(ca.vertsplit(Jv), enames):
        rows.append((r, -inf, inf, False, nm + " (velocity)"))
    # and, where the root lifts off and the next single support is rooted at the other
    # sole, that sole's acceleration: the next phase's model takes it for fixed, and its
    # acceleration would change every load torque P across the switch (measured on
    # walk13, 8 intervals per step: a jump of 3 N m without these rows, 0.12 N m without
    # the yaw acceleration's, 0.02 N m with them: the rest is the yaw rate's, which the
    # 13-DOF humanoid's joints make only at second order; its row there too took the
    # jump to 1e-13 on two steps but sent IPOPT into its restoration phase on four)
    acc = range(len(rows), len(rows) + len(enames))
    for r, nm in zip(ca.vertsplit(ca.mtimes(Je, a) + ca.jtimes(Jv, q, v)), enames):
        rows.append((r, -inf, inf, False, nm + " (acceleration)"))
    # trunk and torques, LE dynamics, as in single support
    if task.trunk_tilt_max is not None and task.trunk_frame is not None:
        trunk = _up(model, q, task.trunk_frame)
        st = float(np.sin(task.trunk_tilt_max))
        rows.append((trunk[0], -st, st, True, "trunk pitch"))
        rows.append((trunk[1], -st, st, True, "trunk roll"))
    tl = task.torque_limit
    rows += joint_rows(model, q, v, P, par, tl)
    rows += zmp_and_motor_rows(model, e, wt, P, par, tl, mg, ms)
    node = ca.Function("double_support_node", [q, v, a, j, e, par.symbol],
                       [L, ca.vertcat(*[r[0] for r in rows])])
    lb, ub, between = row_bounds(rows)
    fmin = w_.min_normal_force
    fixed_cols = [c for c, qe in ((0, q_start), (-1, q_end)) if qe is not None]

    def bounds(c):
        K = c.n_points
        nb = c.N * len(c.interior_fractions())
        lp = np.repeat(lb[:, None], K, axis=1)
        up_ = np.repeat(ub[:, None], K, axis=1)
        lbt = np.where(between[:, None], lb[:, None], -inf) * np.ones((1, nb))
        ubt = np.where(between[:, None], ub[:, None], inf) * np.ones((1, nb))
        tk = c.knot_times
        t_btw = np.concatenate([tk[:-1] + f * c.widths for f in c.interior_fractions()])
        T = c.T
        # each foot presses with fmin of the weight, but for its switch instants
        ramp_in = lambda t: np.sin(0.5 * np.pi * np.asarray(t) / T) ** 2   # noqa: E731
        ramp_out = lambda t: np.cos(0.5 * np.pi * np.asarray(t) / T) ** 2  # noqa: E731
        prof = {"root foot": (ramp_out if phase.lifts == "root" else (lambda t: 1.0 + 0 * t)),
                "other foot": (ramp_in if phase.landed else
                               (ramp_out if phase.lifts == "other" else (lambda t: 1.0 + 0 * t)))}
        if phase.landed and phase.lifts == "other":      # pragma: no cover - not planned
            prof["other foot"] = lambda t: np.sin(np.pi * np.asarray(t) / T) ** 2
        for label, r in press.items():
            up_[r] = -fmin * prof[label](c.t)
            ubt[r] = -fmin * prof[label](t_btw)
        # the switches: the landed foot starts, the lifting one ends, with a zero wrench
        # (there its CoP, friction and pressing rows, implied, are left out)
        switch = []
        if phase.landed:
            switch.append(("other foot", 0))
        if phase.lifts is not None:
            switch.append(("root foot" if phase.lifts == "root" else "other foot", -1))
        for label, col in switch:
            for r in zero_rows[label]:
                lp[r, col] = up_[r, col] = 0.0
            for r in foot_range[label]:
                lp[r, col], up_[r, col] = -inf, inf
        # the closed chain at the knots; its velocity at both ends
        for r in closure:
            lp[r, ::c.stride] = up_[r, ::c.stride] = 0.0
        kept = [enames.index(nm) for nm in cnames]
        for r in (vel[i] for i in kept):
            lp[r, [0, -1]] = up_[r, [0, -1]] = 0.0
        if phase.lifts == "root":
            for r in acc:
                lp[r, -1] = up_[r, -1] = 0.0
        for r in list(closure) + list(vel) + list(acc):   # implied where q is given
            lp[r, fixed_cols] = -inf
            up_[r, fixed_cols] = inf
        return lp, up_, lbt, ubt

    qlo, qhi = joint_bounds(model)
    fixed, static = rest_ends(n, q_start, q_end)
    dt_inv = ca.DM(1.0 / np.diff(colloc.t)).T
    zr, wr_ = W["zmp_rate"], w_.wrench_rate
    ms_squares = (ms.squares(colloc.t, colloc.weights, W["voltage"], W["voltage_rate"])
                  if ms is not None else None)

    def squares(c, Z):
        dz = Z["e"][0:8, 1:] - Z["e"][0:8, :-1]        # ∫|dZMP/dt|², ∫|dF/dt|²
        wts = ca.repmat(dt_inv, 8, 1) * ca.DM([zr, zr] + [wr_] * 6)
        out = [(dz, np.array(wts))]
        return out + ms_squares(c, Z) if ms_squares is not None else out

    extra = dict(extra=int(e.shape[0]), squares=squares, motor_side=ms)
    if ms is not None:
        extra["linear"] = ms.linear_rows(colloc.t, tl, task.voltage_limit, static=static)
    # The link motion of a double support is C² (no jerk continuity at its knots; the
    # jerk stays continuous through the switches, walk_links). A C³ quartic spline has
    # N + 4 coefficients per joint: the closed chain at its N + 1 knots and a rest end
    # (q, v, a, jerk given) over-determine it (three rows per closure direction,
    # measured: a left null space of dimension 15 on a 24-interval weight shift), and
    # even without a rest end its values at the knots have an alternating mode (an
    # even-degree spline interpolating at its knots): IPOPT crawled (alpha ~4e-3 over
    # tens of iterations; 852 iterations for one step). C²: 29 and 56 iterations.
    le = model.index_LE
    return MechanicalOCP(n=n, node=node, row_names=tuple(r[4] for r in rows), bounds=bounds,
                         q_bounds=(qlo, qhi), fixed=fixed, static_ends=static,
                         names=model.joint_names, compile=compile,
                         jerk_weight=W.get("jerk", 0.0), driven=tuple(int(i) for i in le),
                         driven_frequency=tuple(_le_frequencies(model, *postures)),
                         jerk_continuous=False, snap_weight=W["snap"],
                         crackle_weight=W["crackle"], crackle_ends=False,
                         parameters=par.values, **extra)


def double_support_pose(model: ElasticModel, task: Task, *, sole: str, at: np.ndarray,
                        com: np.ndarray, q_guess: np.ndarray | None = None) -> np.ndarray:
    """A static posture in double support: rooted at the model's sole, the other ``sole``
    flat at ``at`` (3,), the centre of mass above ``com`` (2,), the trunk within its tilt,
    LE springs in equilibrium (with the other sole's static wrench), joint limits.

    Raises
    ------
    SolverError
        When no such posture exists.
    """
    n = model.n
    lo, hi = joint_bounds(model)
    q_guess = default_guess(model) if q_guess is None else q_guess
    q = ca.SX.sym("q", n)
    F = ca.SX.sym("F", 6)
    z = ca.SX.zeros(n)
    rows, _, _ = closure_rows(model, q, sole, at, [q_guess])
    g = [ca.vertcat(*rows), model.casadi["com"](q)[0:2] - ca.DM(com)]
    glo, ghi = [0.0] * (len(rows) + 2), [0.0] * (len(rows) + 2)
    f = ca.sumsqr(q - ca.DM(q_guess))
    if task.trunk_tilt_max is not None and task.trunk_frame is not None:
        tr = _up(model, q, task.trunk_frame)
        st = float(np.sin(task.trunk_tilt_max))
        g.append(tr[0:2])
        glo += [-st, -st]
        ghi += [st, st]
        f = f + task.weights["posture"] * ca.sumsqr(tr[0:2])
    le = model.index_LE
    x = q
    if le.size:
        P, _ = model.casadi["load_and_wrench"](q, z, z, F)
        g.append(P[le] + ca.DM(model.stiffness[le]) * (q[le] - ca.DM(model.q_rest[le])))
        glo += [0.0] * le.size
        ghi += [0.0] * le.size
        x = ca.vertcat(q, F)
        f = f + 1e-8 * ca.sumsqr(F)
    g = ca.vertcat(*g)
    solver = ca.nlpsol("ds_pose", "ipopt", {"x": x, "f": f, "g": g},
                       {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
                        "ipopt.tol": 1e-12})
    big = 1e19
    lbx = np.concatenate([np.where(np.isfinite(lo), lo, -big), np.full(x.shape[0] - n, -big)])
    ubx = np.concatenate([np.where(np.isfinite(hi), hi, big), np.full(x.shape[0] - n, big)])
    x0 = np.concatenate([np.clip(q_guess, lbx[:n], ubx[:n]), np.zeros(x.shape[0] - n)])
    sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=glo, ubg=ghi)
    xv = np.array(sol["x"]).ravel()
    gv = np.array(ca.Function("g", [x], [g])(xv)).ravel()
    gv = np.maximum(gv - np.array(ghi), 0) + np.minimum(gv - np.array(glo), 0)
    if not solver.stats()["success"] or np.max(np.abs(gv)) > 1e-8:
        raise SolverError(f"no double-support posture puts {sole} at "
                          f"{np.round(at, 4).tolist()} with the centre of mass over "
                          f"{np.round(com, 4).tolist()} (residual {np.max(np.abs(gv)):.2e})",
                          status=solver.stats()["return_status"])
    return xv[:n]


def relabel_matrix(names: tuple, pairs: tuple, flip: tuple) -> np.ndarray:
    """``S`` (n × n) with ``q' = S q`` the posture relabelled left <-> right: each joint of a
    pair takes the other's angle, negated for the joints in ``flip``."""
    idx = {nm: i for i, nm in enumerate(names)}
    S = np.eye(len(names))
    for a, b in pairs:
        i, k = idx[a], idx[b]
        S[i, i] = S[k, k] = 0.0
        S[i, k] = S[k, i] = 1.0
    for nm in flip:
        S[idx[nm]] *= -1.0
    return S


def walk_links(layout: PhasedLayout, phases: list[Phase], ocps: list[MechanicalOCP],
               collocs: list, *, n: int, relabel: np.ndarray | None = None,
               motor_side: bool = False, torque_scale: float = 300.0) -> list[Link]:
    """The rows that join consecutive phases: ``q, v, a`` and the jerk (off the LE joints)
    at their common instants; with the motor side, the AE deflections, the load rates and
    the C² spline of the load across the switch. With ``relabel`` (a periodic gait), the
    last phase's end joins the first one's start relabelled: ``x_0 = S x_end``."""
    total = layout.size
    out = []
    pairs = [(i, i + 1, None) for i in range(len(phases) - 1)]
    if relabel is not None:
        pairs.append((len(phases) - 1, 0, relabel))

    def row(entries):
        cols = [c for c, _ in entries]
        vals = [v for _, v in entries]
        return sp.csr_matrix((vals, ([0] * len(cols), cols)), shape=(1, total))

    for i, k, S in pairs:
        Sm = np.eye(n) if S is None else S
        rows = {"q, v, a continuity": [], "jerk continuity": []}
        for blk in ("q", "v", "a"):
            for r in range(n):
                ent = [(layout.offset(k, blk, r, 0), 1.0)]
                ent += [(layout.offset(i, blk, c, -1), -Sm[r, c]) for c in range(n)
                        if Sm[r, c] != 0.0]
                rows["q, v, a continuity"].append(row(ent))
        driven = set(int(d) for d in ocps[i].driven) | set(int(d) for d in ocps[k].driven)
        h0, h1 = collocs[i].widths[-1], collocs[k].widths[0]
        for r in range(n):
            if r in driven:
                continue
            # (a_m - 4 a_mid + 3 a_end)/h0 of i  =  S (-3 a_0 + 4 a_mid - a_1)/h1 of k
            ent = [(layout.offset(k, "a", r, 0), -3.0 / h1), (layout.offset(k, "a", r, 1), 4.0 / h1),
                   (layout.offset(k, "a", r, 2), -1.0 / h1)]
            for c in range(n):
                if Sm[r, c] != 0.0:
                    s_ = Sm[r, c]
                    ent += [(layout.offset(i, "a", c, -3), -s_ / h0),
                            (layout.offset(i, "a", c, -2), 4.0 * s_ / h0),
                            (layout.offset(i, "a", c, -1), -3.0 * s_ / h0)]
            rows["jerk continuity"].append(row(ent) * h1)
        for nm, rr in rows.items():
            if rr:
                out.append(Link(sp.vstack(rr), 0.0, 0.0, f"phase switch: {nm}"))
        if motor_side:
            mi, mk = ocps[i].motor_side, ocps[k].motor_side
            nA = mi.nA
            # the relabelling of the AE joints (the pairs' types agree: checked)
            SA = Sm[np.ix_(mi.ae, mi.ae)]
            ms_rows = []

            def c_xi(ph, ms, r, col):
                """``C xi`` of AE joint ``r`` at point ``col`` of phase ``ph``:
                ``(Bxi² / C) ddxi + (Bxi / C) pd - p`` (MotorSide.deflections)."""
                C, B = float(ms.C[r]), float(ms.Bxi[r])
                return [(layout.offset(ph, "e", ms.offset + r, col), B * B / C),
                        (layout.offset(ph, "e", ms.offset + nA + ms.nu + r, col), B / C),
                        (layout.offset(ph, "e", ms.offset + nA + int(ms.ae_in_mot[r]), col),
                         -1.0)]
            # the deflection (a state: continuous even where the load jumps a little as
            # the root changes, design.md §9.1), in N m
            for r in range(nA):
                ent = c_xi(k, mk, r, 0)
                for c in range(nA):
                    if SA[r, c] != 0.0:
                        f = -SA[r, c] * float(mk.C[r] / mi.C[c])
                        ent += [(col, f * v) for col, v in c_xi(i, mi, c, -1)]
                ms_rows.append(row(ent) / torque_scale)
            # the load rate
            for r in range(nA):
                ent = [(layout.offset(k, "e", mk.offset + nA + mk.nu + r, 0), 1.0)]
                ent += [(layout.offset(i, "e", mi.offset + nA + mi.nu + c, -1), -SA[r, c])
                        for c in range(nA) if SA[r, c] != 0.0]
                ms_rows.append(row(ent))
            out.append(Link(sp.vstack(ms_rows), 0.0, 0.0,
                            "phase switch: AE deflection and load rate continuity"))
            # the C² spline of the load through the switch (its slope pd at the switch)
            ti, tk_ = collocs[i].t, collocs[k].t
            g0, g1 = ti[-1] - ti[-2], tk_[1] - tk_[0]
            sp_rows = []
            pA_i = [mi.offset + nA + int(x) for x in mi.ae_in_mot]
            pA_k = [mk.offset + nA + int(x) for x in mk.ae_in_mot]
            pd_i = [mi.offset + nA + mi.nu + r for r in range(nA)]
            pd_k = [mk.offset + nA + mk.nu + r for r in range(nA)]
            scale = float(min(g0, g1))
            for r in range(nA):
                ent = [(layout.offset(k, "e", pd_k[r], 0), 2.0 * (1 / g0 + 1 / g1)),
                       (layout.offset(k, "e", pd_k[r], 1), 1.0 / g1),
                       (layout.offset(k, "e", pA_k[r], 0), 3.0 / g1 ** 2 - 3.0 / g0 ** 2),
                       (layout.offset(k, "e", pA_k[r], 1), -3.0 / g1 ** 2)]
                for c in range(nA):
                    if SA[r, c] != 0.0:
                        ent += [(layout.offset(i, "e", pd_i[c], -2), SA[r, c] / g0),
                                (layout.offset(i, "e", pA_i[c], -2), 3.0 * SA[r, c] / g0 ** 2)]
                sp_rows.append(row(ent) * (scale / torque_scale))
            out.append(Link(sp.vstack(sp_rows), 0.0, 0.0,
                            "phase switch: AE load rate (C² spline of the load)"))
    return out
