"""The half-step task: constraints and objective of the seed's half step as a
:class:`~flexitraj.ocp.nlp.MechanicalOCP` over an :class:`~flexitraj.ElasticModel`.

Single support on the stance foot (the model's root). The swing point moves from
``task.start`` (A) to ``task.end`` (B) in ``task.duration`` seconds, starting and
ending at rest in a static posture, clearing the ground by ``task.clearance`` at
mid swing and never going below it. The swing foot lifts off: the four corners of its
sole (a foot-sized rectangle under the swing point) stay above
``swing_lift * clearance * sin⁶(π t / T)`` (:func:`lift_profile`), so that it never
slides along the floor. The ZMP stays inside the foot rectangle
(shrunk by ``task.zmp_margin``) at every collocation point and between them.

Objective (weights ``task.weights``)::

    zmp * ∫|ZMP - zmp_target|² + torque * ∫|P_motors|² + velocity * ∫|v|²
    + acceleration * ∫|a|²

Additions that make the task well-posed (DESIGN §9): a swing-foot lane
(``swing y >= lane_y_min``), a nearly flat swing foot (tilt <= ``swing_tilt_max``)
and the velocity/acceleration regularisation. A human-like swing: the swing point stays
within ``lane_half_width`` of the straight line A -> B in the ground's x-y plane
(:func:`lane_axes`), at every collocation point and between them (without it
halfstep13's swing foot went 18 cm outwards at mid swing; docs/swing-lane.md).
Static ends (v = a = 0 and zero jerk at t0 and T) let an elastic robot start from
equilibrium (DESIGN §10). On LE joints only q and v are fixed at the ends
(``MechanicalOCP.driven``): their rows then give a = 0 there, since the end postures
are static equilibria; their zero-jerk rows are kept where the end interval resolves
the spring's mode.

LE joints (passive springs) are coordinates of the model, and their rows of the
dynamics ``0 = P + C xi + Bxi dxi`` are path constraints: the NLP supplies the
link motion, LE joints included. AE and AR joints are actuated, so their rows
only define the required torque (see ``flexitraj.model.spring_inverse``).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from flexitraj.analysis.metrics import lane_normals
from flexitraj.description.types import Foot, Task
from flexitraj.model.dynamics import ElasticModel, zmp_from_wrench
from flexitraj.model.platform import fixed_base
from flexitraj.errors import SolverError
from flexitraj.ocp.motor_rows import MotorSide
from flexitraj.ocp.nlp import MechanicalOCP
from flexitraj.ocp.points import NodeParameters


def _up(model: ElasticModel, q, frame: str):
    """The z axis of the standing pose (q = 0) of ``frame``, moved with the frame to
    ``q`` (SX), in the ground frame: (0, 0, 1) when the frame is not tilted."""
    kj = model.frame_names.index(frame)
    R = model.casadi["frames"](q)[2 * kj]
    R0 = model.frame(np.zeros(model.n), frame)[:3, :3]
    return R @ ca.DM(R0.T @ np.array([0.0, 0.0, 1.0]))


def _sole_corner_heights(model: ElasticModel, q, task: Task, foot: Foot, swing, par):
    """Heights (4,) [m] of the corners of the swing sole (SX): a rectangle of the foot's
    size centred on the swing point, aligned with the ground axes at the standing pose
    (q = 0) and moved with the swing foot (the swing box of the MuJoCo floor,
    :mod:`flexitraj.export.mjcf`); the sole's half sizes are runtime inputs (``par``)."""
    frame = model.robot.point(task.swing_point).joint
    kj = model.frame_names.index(frame)
    R = model.casadi["frames"](q)[2 * kj]
    R0 = model.frame(np.zeros(model.n), frame)[:3, :3]
    row = (R @ ca.DM(R0.T))[2, :]                 # z row of the rotation from standing
    sx, sy = par(float(foot.size[0]) / 2), par(float(foot.size[1]) / 2)
    return [swing[2] + row[0] * cx + row[1] * cy
            for cx in (-sx, sx) for cy in (-sy, sy)]


def lane_axes(task: Task) -> np.ndarray:
    """The horizontal unit vectors (k, 2) along which the swing point's offset from A is
    bounded by ``task.lane_half_width``: the normal of the line A -> B in the ground's x-y
    plane, or x and y when A and B coincide horizontally (within 1 mm). Empty (0, 2)
    without a lane (``lane_half_width = None``)."""
    if task.lane_half_width is None:
        return np.zeros((0, 2))
    return lane_normals(task.start, task.end)


def lane_offsets(task: Task, swing, par: NodeParameters):
    """The swing point's signed horizontal offsets from the line A -> B (SX, with the
    axes of :func:`lane_axes`), and their row names; the axes and A are runtime inputs
    (``par``) of the compiled node."""
    a = np.asarray(task.start, float)[:2]
    out = []
    for k, nrm in enumerate(lane_axes(task)):
        c = par(np.array([nrm[0], nrm[1], float(nrm @ a)]))
        out.append((c[0] * swing[0] + c[1] * swing[1] - c[2],
                    f"swing-foot lane: offset {k} from the line A-B"))
    return out


def lift_profile(task: Task, t) -> np.ndarray:
    """Lower bound [m] on the swing sole's corners at times ``t`` [s]:
    ``swing_lift * clearance * sin⁶(π t / duration)``. At the static ends (v = a = jerk
    = 0) a height grows as ``snap · t⁴ / 24``: a profile of order ``t⁴`` would bind there
    and impose a snap layer at both ends (measured on halfstep13: the largest ``|Δu°|``
    per ms of the elastic reference 0.0194 -> 0.0162 V at N = 50 -> 100 with ``sin⁴``,
    0.0182 -> 0.0178 V with ``sin⁶``)."""
    s = np.sin(np.pi * np.asarray(t, float) / task.duration)
    return task.swing_lift * task.clearance * s ** 6


def _node_pieces(model: ElasticModel, task: Task, base=None):
    """SX expressions at one point: load torque P, wrench, swing point, foot up-z,
    trunk up-z (``None`` without a trunk bound). On a platform model, ``base`` (SX or
    numbers, 12) is the platform's base input at the point (the floor at rest when
    ``None``)."""
    n = model.n
    q, v, a = ca.SX.sym("q", n), ca.SX.sym("v", n), ca.SX.sym("a", n)
    if model.platform:
        if base is None:
            base = ca.DM(fixed_base(model.robot.gravity))
        P, w = model.casadi["load_and_wrench"](q, v, a, base)
    else:
        P, w = model.casadi["load_and_wrench"](q, v, a)
    pts = model.casadi["points"](q)
    k = model.point_names.index(task.swing_point)
    swing = pts[:, k]
    up = _up(model, q, model.robot.point(task.swing_point).joint)
    trunk = (_up(model, q, task.trunk_frame)
             if task.trunk_tilt_max is not None and task.trunk_frame is not None else None)
    return q, v, a, P, w, swing, up, trunk


def halfstep_ocp(model: ElasticModel, task: Task, foot: Foot, *, q_start: np.ndarray | None,
                 q_end: np.ndarray | None, mid_index: int, compile: bool = True,
                 motor_side: bool = False, colloc=None, side: float = 1.0,
                 postures: tuple = (), platform=None) -> MechanicalOCP:
    """Build the half-step problem for ``model`` (rigid or elastic configuration).

    Parameters
    ----------
    model : ElasticModel
        LE joints, if any, get their spring dynamics as path constraints.
    task : Task
    foot : Foot
        Support rectangle of the stance foot.
    q_start, q_end : ndarray, shape (n,), or None
        Static postures at t0 and T (see :func:`static_pose`). ``None``: that end is free
        and not at rest (a single-support phase of a walk, joined to its neighbours by
        :mod:`flexitraj.ocp.tasks.walk`); the lane then holds there too (the lift profile
        and the swing point's height are left to the double support that holds the sole
        on the ground there).
    mid_index : int
        Collocation point at mid swing (clearance constraint).
    compile : bool
        Compile the per-point derivative functions to C (cached).
    motor_side : bool
        The elastic reference's NLP: the AE deflections' second derivatives, the motor
        load torques and their rates are extra variables at the points, tied to the
        link motion, with the exact deflection steps, ``∫|u°|²``, ``∫|du°/dt|²`` and ``|u°| <=
        task.voltage_limit`` (:mod:`flexitraj.ocp.motor_rows`). Needs ``colloc``.
    colloc : Collocation, optional
        The grid (for the motor side's exact steps).
    side : {1.0, -1.0}
        The swing foot's side: ``lane_y_min`` bounds ``side * y`` of the swing point
        (-1: a right foot swinging beside a left stance foot).
    postures : tuple of ndarray
        Postures for the LE joints' natural frequencies when an end is free (default
        the given ends).
    platform : PlatformMotion, optional
        The support's prescribed motion, for a model built with ``platform=True``: its
        base input (12,) at each point is appended to the extra variables ``e`` and fixed
        there by their bounds (between the points it is interpolated linearly).

    The link motion is a C³ spline (``MechanicalOCP.jerk_continuous``) in both cases,
    except on LE joints (``driven``): their rows, at every collocation point, determine
    their Hermite–Simpson motion (two degrees of freedom per interval), as before.
    """
    n = model.n
    if model.platform and platform is None:
        raise ValueError("a platform model needs the platform's motion (platform=)")
    ms = MotorSide(model, offset=2) if motor_side else None
    n_base = 12 if model.platform else 0
    e = ca.SX.sym("e", 2 + (ms.size if ms else 0) + n_base)
    base = e[e.shape[0] - n_base:] if n_base else None
    q, v, a, P, w, swing, up, trunk = _node_pieces(model, task, base)
    j = ca.SX.sym("j", n)
    W = task.weights
    mot = model.index_motor
    Fz, Mx, My = w[2], w[3], w[4]
    zmp = zmp_from_wrench(w)
    par = NodeParameters()          # the numbers in the node: runtime inputs of its compiled C
    target = par(task.zmp_target)
    L = (par(W["zmp"]) * ca.sumsqr(zmp - target) + par(W["torque"]) * ca.sumsqr(P[mot])
         + par(W["velocity"]) * ca.sumsqr(v) + par(W["acceleration"]) * ca.sumsqr(a))
    lo, hi = (par(b) for b in foot.bounds(task.zmp_margin))
    mg = model.total_mass * float(np.linalg.norm(model.robot.gravity))
    inf = np.inf
    # rows: (expression, lb, ub, enforced between points, name)
    rows = [
        # ZMP in the box, linear in the wrench (Fz < 0 while the robot presses on the platform)
        (-My - lo[0] * Fz, -inf, 0.0, True, "ZMP x >= foot min"),
        (-My - hi[0] * Fz, 0.0, inf, True, "ZMP x <= foot max"),
        (Mx - lo[1] * Fz, -inf, 0.0, True, "ZMP y >= foot min"),
        (Mx - hi[1] * Fz, 0.0, inf, True, "ZMP y <= foot max"),
        (Fz, -inf, -0.05 * mg, True, "foot pressing on the ground"),
        (swing[2], 0.0, inf, True, "swing point above the ground"),
    ]
    ground_row = len(rows) - 1
    # lift-off: the swing sole's corners above a profile in time (set in bounds())
    corner_rows = range(len(rows), len(rows) + 4)
    for k_, z in enumerate(_sole_corner_heights(model, q, task, foot, swing, par)):
        rows.append((z, 0.0, inf, True, f"swing-sole corner {k_} above the lift profile"))
    if task.lane_y_min is not None:
        rows.append((side * swing[1], task.lane_y_min, inf, True, "swing-foot lane"))
    lane_rows = range(len(rows), len(rows) + len(lane_offsets(task, swing, par)))
    for off, name in lane_offsets(task, swing, par):
        rows.append((off, -task.lane_half_width, task.lane_half_width, True, name))
    if task.swing_tilt_max is not None:
        rows.append((up[2], float(np.cos(task.swing_tilt_max)), inf, True, "swing-foot tilt"))
    if trunk is not None:
        st = float(np.sin(task.trunk_tilt_max))
        rows.append((trunk[0], -st, st, True, "trunk pitch"))
        rows.append((trunk[1], -st, st, True, "trunk roll"))
    tl = task.torque_limit
    le = model.index_LE
    rows += joint_rows(model, q, v, P, par, tl)
    clear_row = len(rows)
    rows.append((swing[2], -inf, inf, False, "mid-swing clearance"))
    if colloc is None:
        raise ValueError("halfstep_ocp needs the grid (colloc)")
    # extra variables at the points: the ZMP (its rate is a quadratic term over the
    # points: no second derivatives of a ZMP rate in the node), then the motor side
    rows += zmp_and_motor_rows(model, e, w, P, par, tl, mg, ms)
    node = ca.Function("halfstep_node", [q, v, a, j, e, par.symbol],
                       [L, ca.vertcat(*[r[0] for r in rows])])
    lb, ub, between = row_bounds(rows)

    def bounds(colloc):
        K = colloc.n_points
        nb = colloc.N * len(colloc.interior_fractions())
        lp = np.repeat(lb[:, None], K, axis=1)
        up_ = np.repeat(ub[:, None], K, axis=1)
        lp[clear_row, mid_index] = task.clearance
        lbt = np.where(between[:, None], lb[:, None], -inf) * np.ones((1, nb))
        ubt = np.where(between[:, None], ub[:, None], inf) * np.ones((1, nb))
        # the lift profile at the points (free at both ends, where q is fixed) and at the
        # interior points (ordered fraction by fraction, interval by interval)
        tk = colloc.knot_times
        t_btw = np.concatenate([tk[:-1] + f * colloc.widths for f in colloc.interior_fractions()])
        prof = lift_profile(task, colloc.t)
        # free at both ends: where q is fixed, or where a double support holds the sole
        # on the ground (the rows would repeat its closed chain)
        prof[[0, -1]] = -inf
        for c_ in free_cols:
            lp[ground_row, c_] = -inf
        for r in corner_rows:
            lp[r] = prof
            lbt[r] = lift_profile(task, t_btw)
        for r in lane_rows:          # free where q is fixed (a given posture may be off it)
            lp[r, fixed_cols] = -inf
            up_[r, fixed_cols] = inf
        return lp, up_, lbt, ubt

    qlo, qhi = joint_bounds(model)
    fixed, static = rest_ends(n, q_start, q_end)
    fixed_cols = [c for c, qe in ((0, q_start), (-1, q_end)) if qe is not None]
    free_cols = [c for c, qe in ((0, q_start), (-1, q_end)) if qe is None]
    dt_inv = ca.DM(1.0 / np.diff(colloc.t)).T
    zr = W["zmp_rate"]
    ms_squares = (ms.squares(colloc.t, colloc.weights, W["voltage"], W["voltage_rate"])
                  if ms is not None else None)

    def squares(c, Z):
        dz = Z["e"][0:2, 1:] - Z["e"][0:2, :-1]          # ∫|dZMP/dt|² over the points
        out = [(dz, zr * ca.repmat(dt_inv, 2, 1))]
        return out + ms_squares(c, Z) if ms_squares is not None else out

    extra = dict(extra=int(e.shape[0]), squares=squares, motor_side=ms)
    if n_base:              # the platform's base input at the points: fixed variables
        b_pts = platform.base(colloc.t).T                    # (12, K)
        lo_e = np.full((int(e.shape[0]), colloc.n_points), -np.inf)
        hi_e = np.full_like(lo_e, np.inf)
        lo_e[-n_base:], hi_e[-n_base:] = b_pts, b_pts
        extra["e_bounds"] = (lo_e, hi_e)
    if ms is not None:
        extra["linear"] = ms.linear_rows(colloc.t, tl, task.voltage_limit, static=static,
                                         end_rates=_platform_end_rates(
                                             model, platform, q_start, q_end, colloc.T)
                                         if n_base else None)
    return MechanicalOCP(n=n, node=node, row_names=tuple(r[4] for r in rows), bounds=bounds,
                         q_bounds=(qlo, qhi), fixed=fixed, static_ends=static,
                         names=model.joint_names, compile=compile,
                         jerk_weight=W.get("jerk", 0.0), driven=tuple(int(i) for i in le),
                         driven_frequency=tuple(_le_frequencies(
                             model, *(postures or [x for x in (q_start, q_end)
                                                   if x is not None]))),
                         jerk_continuous=True, snap_weight=W["snap"],
                         crackle_weight=W["crackle"], crackle_ends=False,
                         parameters=par.values, **extra)


def _platform_end_rates(model: ElasticModel, platform, q_start, q_end, T: float) -> dict:
    """The AE load rates (nA,) [N m/s] at the ends at rest relative to a moving platform:
    ``dP/dt = dP/dbase · dbase/dt`` at the end postures (the ends given, ``None`` free)."""
    from flexitraj.model.spring_inverse import load_rate_function
    f = load_rate_function(model)
    z = np.zeros(model.n)
    out = {}
    for end, qe, te in (("start", q_start, 0.0), ("end", q_end, T)):
        if qe is not None:
            t = np.array([te])
            dP = np.array(f(qe, z, z, z, platform.base(t)[0], platform.base_rate(t)[0])).ravel()
            out[end] = dP[model.index_AE]
    return out


def joint_rows(model: ElasticModel, q, v, P, par: NodeParameters, torque_limit: float) -> list:
    """Node rows ``(expr, lb, ub, between, name)`` of every support phase: the motor
    joints' torque limits and the LE joints' dynamics (eq. 14 divided by C: a deflection
    balance [rad], well scaled for any stiffness)."""
    tl = torque_limit
    rows = [(P[i], -tl, tl, False, f"torque limit {model.joint_names[i]}")
            for i in model.index_motor]
    for i in model.index_LE:
        C, Bxi, q_rest = (par(x[i]) for x in (model.stiffness, model.damping, model.q_rest))
        rows.append(((P[i] + Bxi * v[i]) / C + (q[i] - q_rest),
                     0.0, 0.0, False, f"LE dynamics (eq. 14, / C) {model.joint_names[i]}"))
    return rows


def zmp_and_motor_rows(model: ElasticModel, e, w, P, par: NodeParameters,
                       torque_limit: float, mg: float, ms: MotorSide | None) -> list:
    """Node rows tying the extra variables at a point to the motion: ``e[0:2]`` the ZMP
    of the wrench ``w`` on the ground (moments about the origin), and with the motor side
    ``ms`` its load torques ``p`` (at ``e[ms.offset + nA:]``) to ``P``."""
    Fz, Mx, My = w[2], w[3], w[4]
    rows = [((e[0] * Fz + My) / mg, 0.0, 0.0, False, "ZMP x variable"),
            ((e[1] * Fz - Mx) / mg, 0.0, 0.0, False, "ZMP y variable")]
    if ms is not None:
        o = ms.offset + ms.nA
        ep = e[o:o + ms.nu]
        tl_p = par(torque_limit)
        for k_, i in enumerate(model.index_motor):
            rows.append(((ep[k_] - P[i]) / tl_p, 0.0, 0.0, False,
                         f"motor load torque {model.joint_names[i]}"))
    return rows


def rest_ends(n: int, q_start, q_end) -> tuple[dict, tuple]:
    """``MechanicalOCP.fixed`` and ``static_ends`` of a phase at rest at the ends whose
    posture is given (``None``: a free end)."""
    fixed = {}
    for end, qe in (("start", q_start), ("end", q_end)):
        if qe is not None:
            fixed.update({("q", end): qe, ("v", end): np.zeros(n), ("a", end): np.zeros(n)})
    return fixed, tuple(end for end, qe in (("start", q_start), ("end", q_end))
                        if qe is not None)


def row_bounds(rows) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(lb, ub, between)`` arrays of node rows ``(expr, lb, ub, between, name)``."""
    return (np.array([r[1] for r in rows], float), np.array([r[2] for r in rows], float),
            np.array([r[3] for r in rows], bool))


def _le_frequencies(model: ElasticModel, *postures: np.ndarray) -> np.ndarray:
    """Natural angular frequency [rad/s] of each LE joint, every other joint held (the
    coupling between LE joints ignored): the highest over the postures of
    ``sqrt(|C + dg/dq| / H)`` (diagonal entries; g the gravity torque; the modulus gives
    the rate of a gravity-unstable spring too)."""
    le = model.index_LE
    out = np.zeros(le.size)
    for q in postures:
        H = np.array(model.casadi["mass_matrix"](q))
        G = np.array(model.casadi["gravity_jacobian"](q))
        k = model.stiffness[le] + np.diag(G)[le]
        out = np.maximum(out, np.sqrt(np.abs(k) / np.diag(H)[le]))
    return out


def joint_bounds(model: ElasticModel) -> tuple[np.ndarray, np.ndarray]:
    """Position limits (n,) of the model's joints (±inf where none is given)."""
    joints = {j.name: j for j in model.robot.joints}
    lo = np.array([joints[nm].limits.q[0] if joints[nm].limits.q else -np.inf
                   for nm in model.joint_names])
    hi = np.array([joints[nm].limits.q[1] if joints[nm].limits.q else np.inf
                   for nm in model.joint_names])
    return lo, hi


def static_pose(model: ElasticModel, task: Task, *, target: np.ndarray,
                q_guess: np.ndarray | None = None, base=None) -> np.ndarray:
    """Inverse kinematics of a static posture with the swing point at ``target``.

    Minimises ``|q - q_guess|²`` subject to: swing point at ``target``, swing foot
    flat, centre of mass above ``task.zmp_target`` (the static ZMP), LE springs
    in static equilibrium, joint limits. On a platform model, with ``base`` (12,) the
    platform's base input at that instant, the springs' load and the static ZMP (in
    place of the centre of mass) are those under it.

    Raises
    ------
    SolverError
        When no such posture exists (e.g. the target is out of reach).
    """
    n = model.n
    lo, hi = joint_bounds(model)
    if q_guess is None:
        q_guess = default_guess(model)
    q = ca.SX.sym("q", n)
    z = ca.SX.zeros(n)
    qs, vs, as_, Ps, ws, sws, ups, trs = _node_pieces(
        model, task, None if base is None else ca.DM(np.asarray(base, float)))
    trs = ca.DM.zeros(3) if trs is None else trs
    f_node = ca.Function("node", [qs, vs, as_], [Ps, sws, ups, trs, ws])
    Pq, sw, upq, trq, wq = f_node(q, z, z)
    if base is None:
        com = model.casadi["com"](q)
        balance = com[0:2] - ca.DM(task.zmp_target)
    else:       # on a moving platform: the static ZMP under the base's acceleration
        mg = model.total_mass * float(np.linalg.norm(model.robot.gravity))
        tx, ty = (float(x) for x in task.zmp_target)
        balance = ca.vertcat(-wq[4] - tx * wq[2], wq[3] - ty * wq[2]) / mg
    g = [sw - ca.DM(target), upq[0:2], balance]
    glo, ghi = [0.0] * 7, [0.0] * 7
    if task.trunk_tilt_max is not None and task.trunk_frame is not None:
        st = float(np.sin(task.trunk_tilt_max))
        g.append(trq[0:2])
        glo += [-st, -st]
        ghi += [st, st]
    le = model.index_LE
    if le.size:
        g.append(Pq[le] + ca.DM(model.stiffness[le]) * (q[le] - ca.DM(model.q_rest[le])))
        glo += [0.0] * le.size
        ghi += [0.0] * le.size
    g = ca.vertcat(*g)
    f = ca.sumsqr(q - ca.DM(q_guess)) + task.weights["posture"] * ca.sumsqr(trq[0:2])
    solver = ca.nlpsol("ik", "ipopt", {"x": q, "f": f, "g": g},
                       {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
                        "ipopt.linear_solver": "mumps", "ipopt.tol": 1e-12})
    lbx = np.where(np.isfinite(lo), lo, -1e19)
    ubx = np.where(np.isfinite(hi), hi, 1e19)
    glo, ghi = np.array(glo), np.array(ghi)
    sol = solver(x0=np.clip(q_guess, lbx, ubx), lbx=lbx, ubx=ubx, lbg=glo, ubg=ghi)
    st = solver.stats()
    qv = np.array(sol["x"]).ravel()
    gv = np.array(ca.Function("g", [q], [g])(qv)).ravel()
    gv = np.maximum(gv - ghi, 0) + np.minimum(gv - glo, 0)
    if not st["success"] or np.max(np.abs(gv)) > 1e-8:
        raise SolverError(f"no static posture puts {task.swing_point} at "
                          f"{np.round(target, 4).tolist()} with the centre of mass over "
                          f"{np.asarray(task.zmp_target).tolist()} "
                          f"(residual {np.max(np.abs(gv)):.2e}): out of reach?",
                          status=st["return_status"])
    return qv


def default_guess(model: ElasticModel) -> np.ndarray:
    """A posture guess: zero, moved 10 % inside any limit that zero touches."""
    lo, hi = joint_bounds(model)
    span = np.where(np.isfinite(hi - lo), hi - lo, 1.0)
    return np.clip(np.zeros(model.n), lo + 0.1 * span, hi - 0.1 * span)


def mid_swing_pose(model: ElasticModel, task: Task, *, q_start: np.ndarray,
                   q_end: np.ndarray, base=None) -> np.ndarray:
    """The static posture at mid swing, which the initial guess of a half step passes
    through (:func:`~flexitraj.ocp.transcription.rest_blend`): :func:`static_pose`
    with the swing point midway between ``task.start`` and ``task.end`` and
    ``task.clearance`` above them (the mid-swing clearance row), from the mean of the
    end postures ``q_start``, ``q_end`` (n,) [rad].

    IPOPT's iterations on the coarse grid of the default guess (docs/solvers.md; IPOPT's
    constant bound multipliers): on talos_halfstep (N = 12) 76 from the quintic blend
    (its end jerk breaks the static-end rows), 57 from the septic one straight from A to
    B, 47 through this posture (28 with :data:`~flexitraj.ocp.nlp.START_OPTIONS`); on
    halfstep13 43, 45 and 18 (15).

    Raises
    ------
    SolverError
        When no such posture exists.
    """
    target = 0.5 * (np.asarray(task.start, float) + np.asarray(task.end, float))
    target[2] += task.clearance
    return static_pose(model, task, target=target,
                       q_guess=0.5 * (np.asarray(q_start, float) + np.asarray(q_end, float)),
                       base=base)
