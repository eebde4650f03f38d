"""Metrics over results: pure functions of references, simulations and problems.

Nothing here solves, simulates or plots. Inputs are duck-typed:

* a *reference* has ``sample(t)`` (a :class:`flexitraj.reference.trajectory.ReferenceSample`),
  ``duration``, ``kind``, ``joint_names``, ``motor_names`` and either a ``model``
  (:class:`flexitraj.ElasticModel`) or, for a loaded :class:`flexitraj.Reference`,
  ``parameters`` and the saved frame and point positions;
* a *simulation* has time-first arrays ``t`` (m,), ``q, xi`` (m, n) over
  ``joint_names``, ``theta, u`` (m, nu) over ``motor_names`` and ``zmp`` (m, 2).

Units: angles in rad, lengths in m, times in s, voltages in V, torques in N m.
Metrics come back as plain dicts of floats (JSON-ready).
"""
from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

# --------------------------------------------------------------------------- grids
def is_number(v) -> bool:
    """True for a finite int or float (not a bool)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def uniform_grid(duration: float, dt: float = 1.0e-3, start: float = 0.0) -> np.ndarray:
    """``start, start + dt, ...`` up to ``start + duration`` inclusive (the end is
    appended when ``duration`` is not a multiple of ``dt``)."""
    n = int(math.floor(duration / dt + 1e-9))
    t = start + np.arange(n + 1) * dt
    end = start + duration
    if end - t[-1] > 1e-9 * max(1.0, abs(end)):
        t = np.append(t, end)
    else:
        t[-1] = min(t[-1], end)
    return t


def sample_weights(t: np.ndarray) -> np.ndarray:
    """Time each sample stands for [s]: half of each neighbouring interval
    (midpoint rule; the weights sum to ``t[-1] - t[0]``)."""
    t = np.asarray(t, float)
    if t.size < 2:
        return np.zeros(t.size)
    d = np.diff(t)
    w = np.zeros(t.size)
    w[:-1] += d / 2
    w[1:] += d / 2
    return w


# --------------------------------------------------------------------------- helpers
def model_parameters(reference):
    """The model data of a reference: ``reference.parameters`` (saved) or its model."""
    p = getattr(reference, "parameters", None)
    return p if p is not None else reference.model


def deck_joints(reference) -> tuple[str, ...]:
    """An elastic platform's coordinates among a reference's joints (none on a floor):
    from its saved parameters or its model, without rebuilding one."""
    p = getattr(reference, "parameters", None)
    p = p if p is not None else getattr(reference, "model", None)
    return tuple(getattr(p, "deck_joints", ()) or ())


def foot_of(reference, simulation=None):
    """The support rectangle (:class:`flexitraj.Foot`) of a reference or simulation."""
    for obj in (simulation, reference):
        if obj is None:
            continue
        f = getattr(obj, "foot", None)
        if f is not None:
            return f
        m = getattr(obj, "model", None)
        if m is not None and getattr(m, "robot", None) is not None:
            return m.robot.foot
    raise ValueError("no foot rectangle: pass foot=problem.robot.foot")


def zmp_excursion(zmp, foot) -> np.ndarray:
    """Distance [m] of each ZMP (m, 2) outside the foot rectangle (0 inside)."""
    zmp = np.atleast_2d(np.asarray(zmp, float))
    lo, hi = foot.bounds()
    d = np.maximum(np.maximum(lo - zmp, zmp - hi), 0.0)
    return np.hypot(d[:, 0], d[:, 1])


def outside_foot(t, zmp, foot) -> dict:
    """Time the ZMP spends outside the foot.

    Returns ``{"time_outside" [s], "fraction_outside", "first_exit_time" [s] or None}``;
    each sample stands for half of each neighbouring interval (:func:`sample_weights`),
    the fraction is relative to ``t[-1] - t[0]``. A NaN ZMP counts as outside.
    """
    t = np.asarray(t, float)
    zmp = np.atleast_2d(np.asarray(zmp, float))
    inside = np.asarray(foot.contains(zmp), bool) & np.all(np.isfinite(zmp), axis=1)
    out = ~inside
    w = sample_weights(t)
    span = float(t[-1] - t[0]) if t.size > 1 else 0.0
    time_out = float(np.sum(w[out]))
    first = float(t[np.argmax(out)]) if out.any() else None
    return {"time_outside": time_out,
            "fraction_outside": time_out / span if span > 0 else float(out.any()),
            "first_exit_time": first}


def _reorder(values: np.ndarray, src: Sequence[str], dst: Sequence[str], what: str) -> np.ndarray:
    """Columns of ``values`` (over ``src``) in the order ``dst``."""
    src, dst = tuple(src), tuple(dst)
    if src == dst or not src or not dst:
        return values
    pos = {nm: i for i, nm in enumerate(src)}
    missing = [nm for nm in dst if nm not in pos]
    if missing:
        raise ValueError(f"the reference has no {what} {missing}")
    return values[:, [pos[nm] for nm in dst]]


def _rms(x: np.ndarray, axis=0) -> np.ndarray:
    return np.sqrt(np.mean(np.square(x), axis=axis))


def _f(x) -> float | None:
    return None if x is None else float(x)


# --------------------------------------------------------------------------- tracking
def tracking_metrics(reference, simulation, *, foot=None) -> dict:
    """How well a closed-loop simulation followed its reference.

    The reference is evaluated at the simulation's times (clamped to ``[0, T]``).

    Returns
    -------
    dict
        ``theta_error_max``, ``theta_error_rms`` [rad]: max over motors of the
        per-motor max / RMS over time of ``|theta° - theta|``;
        ``q_error_max``, ``q_error_rms`` [rad]: the same for ``|q° - q|`` over joints;
        (the robot's joints: an elastic platform's deck coordinates, in m and rad, are in
        ``per_joint`` only);
        ``zmp_error_max``, ``zmp_error_rms`` [m]: of ``|ZMP - ZMP°|`` (Euclidean, x–y);
        ``zmp_excursion_max`` [m]: largest distance of the ZMP beyond the foot;
        ``time_outside`` [s], ``fraction_outside``, ``first_exit_time`` [s or None];
        ``xi_max`` [rad]: max ``|xi|`` (simulated) over joints; ``u_peak`` [V]: max
        ``|u|`` over motors; ``per_motor`` {name: {theta_error_max, theta_error_rms,
        u_peak}}, ``per_joint`` {name: {q_error_max, q_error_rms, xi_max}};
        ``samples``, ``t_end`` [s], ``success`` (the simulation ran to the end without
        diverging: a ZMP outside the foot or a fall does not make it False).
    """
    sim = simulation
    t = np.asarray(sim.t, float)
    s = reference.sample(t)
    jn = tuple(getattr(sim, "joint_names", ()) or reference.joint_names)
    mn = tuple(getattr(sim, "motor_names", ()) or reference.motor_names)
    th_ref = _reorder(np.asarray(s.theta), reference.motor_names, mn, "motors")
    q_ref = _reorder(np.asarray(s.q), reference.joint_names, jn, "joints")
    th = np.asarray(sim.theta, float)
    q = np.asarray(sim.q, float)
    e_th = np.abs(th_ref - th)
    e_q = np.abs(q_ref - q)
    e_z = np.linalg.norm(np.asarray(s.zmp) - np.asarray(sim.zmp, float), axis=1)
    foot = foot if foot is not None else foot_of(reference, sim)
    out_ = outside_foot(t, sim.zmp, foot)
    xi = np.abs(np.asarray(sim.xi, float)) if getattr(sim, "xi", None) is not None \
        else np.zeros_like(q)
    u = np.abs(np.asarray(sim.u, float))
    th_max, th_rms = e_th.max(axis=0), _rms(e_th)
    q_max, q_rms = e_q.max(axis=0), _rms(e_q)
    xi_max, u_peak = xi.max(axis=0), u.max(axis=0)
    deck = set(deck_joints(reference))
    links = np.array([nm not in deck for nm in jn], bool)
    return {
        "theta_error_max": float(th_max.max()) if th_max.size else 0.0,
        "theta_error_rms": float(th_rms.max()) if th_rms.size else 0.0,
        "q_error_max": float(q_max[links].max()) if links.any() else 0.0,
        "q_error_rms": float(q_rms[links].max()) if links.any() else 0.0,
        "zmp_error_max": float(e_z.max()),
        "zmp_error_rms": float(_rms(e_z)),
        "zmp_excursion_max": float(zmp_excursion(sim.zmp, foot).max()),
        **out_,
        "xi_max": float(xi_max.max()) if xi_max.size else 0.0,
        "u_peak": float(u_peak.max()) if u_peak.size else 0.0,
        "per_motor": {nm: {"theta_error_max": float(th_max[k]),
                           "theta_error_rms": float(th_rms[k]), "u_peak": float(u_peak[k])}
                      for k, nm in enumerate(mn)},
        "per_joint": {nm: {"q_error_max": float(q_max[k]), "q_error_rms": float(q_rms[k]),
                           "xi_max": float(xi_max[k])}
                      for k, nm in enumerate(jn)},
        "samples": int(t.size),
        "t_end": float(t[-1]) if t.size else 0.0,
        "success": None if getattr(sim, "success", None) is None else bool(sim.success),
    }


# --------------------------------------------------------------------------- reference
def dynamics_residuals(reference, sample) -> dict[str, np.ndarray]:
    """Residuals of eqs. 14–17 along a reference sample, per block (m, rows).

    ``LE`` and ``AE`` [N m]: ``P + C xi + Bxi dxi``; ``AR`` [V]:
    ``u - (I ddq + B dq + S P)``; ``AE_motor`` [V]:
    ``u - (I ddtheta + B dtheta - S (C xi + Bxi dxi))``; with ``dxi = dq - dtheta``
    on AE joints and ``dxi = dq`` on LE joints, and the parameters of the
    reference's model. For a *rigid* reference the equations are those of the rigid
    robot it was built for (every motor an AR row; LE joints locked at rest, no row).
    Also ``S_AR``, ``S_AE_motor``: the motors' S, to convert volts to N m.
    """
    m = model_parameters(reference)
    P = np.asarray(sample.load, float)
    q_d, q_dd = np.asarray(sample.dq, float), np.asarray(sample.ddq, float)
    xi = np.asarray(sample.xi, float)
    dth, ddth, u = (np.asarray(getattr(sample, k), float) for k in ("dtheta", "ddtheta", "u"))
    C, Bx = np.asarray(m.stiffness, float), np.asarray(m.damping, float)
    I, B, S = (np.asarray(a, float) for a in (m.motor_I, m.motor_B, m.motor_S))
    imot = np.asarray(m.index_motor, int)
    is_ae = np.asarray(m.motor_is_AE, bool)
    out: dict[str, np.ndarray] = {}
    if reference.kind == "rigid":
        j = imot
        out["AR"] = u - (I * q_dd[:, j] + B * q_d[:, j] + S * P[:, j])
        out["S_AR"] = S
        for k in ("LE", "AE", "AE_motor"):
            out[k] = np.zeros((P.shape[0], 0))
        out["S_AE_motor"] = np.zeros(0)
        return out
    le = np.asarray(m.index_LE, int)
    out["LE"] = P[:, le] + C[le] * xi[:, le] + Bx[le] * q_d[:, le]
    ae_j = imot[is_ae]                      # AE joints in motor order
    dxi = q_d[:, ae_j] - dth[:, is_ae]
    spring = C[ae_j] * xi[:, ae_j] + Bx[ae_j] * dxi
    out["AE"] = P[:, ae_j] + spring
    out["AE_motor"] = u[:, is_ae] - (I[is_ae] * ddth[:, is_ae] + B[is_ae] * dth[:, is_ae]
                                     - S[is_ae] * spring)
    out["S_AE_motor"] = S[is_ae]
    ar = ~is_ae
    j = imot[ar]
    out["AR"] = u[:, ar] - (I[ar] * q_dd[:, j] + B[ar] * q_d[:, j] + S[ar] * P[:, j])
    out["S_AR"] = S[ar]
    return out


def _positions(reference, t, which: int) -> np.ndarray:
    """Frame origins (``which = 0``) or named points (1) of a reference at times ``t``:
    its own method when it has one, else from its model."""
    t = np.atleast_1d(np.asarray(t, float))
    own = getattr(reference, ("frame_positions", "point_positions")[which], None)
    if own is not None:
        return np.asarray(own(t))
    return model_positions(reference.model, reference.sample(t).q)[which]


def frame_positions(reference, t) -> np.ndarray:
    """Origins of every joint frame (m, n_frames, 3) [m] of a reference at times ``t``."""
    return _positions(reference, t, 0)


def point_positions(reference, t) -> np.ndarray:
    """Named points (m, n_points, 3) [m] of a reference at times ``t``."""
    return _positions(reference, t, 1)


def skeleton(reference) -> dict:
    """Names and tree of the frames and points: ``frame_names``, ``frame_parents``
    (index, -1 for the ground), ``point_names``, ``point_joints`` (index in frames)."""
    p = getattr(reference, "parameters", None)
    if p is not None and hasattr(p, "frame_parents"):
        return {"frame_names": tuple(p.frame_names), "frame_parents": np.asarray(p.frame_parents),
                "point_names": tuple(p.point_names), "point_joints": np.asarray(p.point_joints)}
    robot = reference.model.robot
    names = [j.name for j in robot.joints]
    pos = {nm: i for i, nm in enumerate(names)}
    return {"frame_names": tuple(names),
            "frame_parents": np.array([pos.get(j.parent, -1) for j in robot.joints], int),
            "point_names": tuple(p.name for p in robot.points),
            "point_joints": np.array([pos[p.joint] for p in robot.points], int)}


def model_positions(model, q) -> tuple[np.ndarray, np.ndarray]:
    """Frame origins (m, n_frames, 3) and named points (m, n_points, 3) [m] of an
    :class:`flexitraj.ElasticModel` for link angles ``q`` (m, n)."""
    q = np.atleast_2d(np.asarray(q, float))
    nf = len(model.robot.joints)
    fr = model.evaluate("frames", q)          # (m, 3, 3), (m, 3, 1) per joint
    origins = np.stack([fr[2 * k + 1][:, :, 0] for k in range(nf)], axis=1)
    if len(model.robot.points):
        pts = np.transpose(model.evaluate("points", q), (0, 2, 1))
    else:
        pts = np.zeros((q.shape[0], 0, 3))
    return origins, pts


AIR_HEIGHT = 1.0e-3
"""m: the swing point is in the air while it is higher than this above the ground
(:func:`swing_path_metrics`)."""


def lane_normals(start, end) -> np.ndarray:
    """The horizontal unit vectors (k, 2) across the lane from ``start`` (A) to ``end``
    (B): the normal of the line A -> B in the ground's x-y plane, or x and y when A and
    B coincide horizontally (within 1 mm). The half step bounds the swing point's offset
    along each (``[task] lane_half_width``); :func:`lateral_offset` measures it."""
    d = np.asarray(end, float)[:2] - np.asarray(start, float)[:2]
    L = float(np.linalg.norm(d))
    if L < 1e-3:
        return np.eye(2)
    return np.array([[-d[1] / L, d[0] / L]])


def lateral_offset(points, start, end) -> np.ndarray:
    """Offset [m] of points (m, 3) from the lane A -> B: the horizontal distance from the
    straight line through ``start`` (A) and ``end`` (B), or, when A and B coincide
    horizontally, the larger of ``|x - x_A|``, ``|y - y_A|`` (:func:`lane_normals`: what
    the lane bound limits)."""
    p = np.atleast_2d(np.asarray(points, float))[:, :2] - np.asarray(start, float)[:2]
    return np.max(np.abs(p @ lane_normals(start, end).T), axis=1)


def swing_path_metrics(t, points, start, end) -> dict:
    """The path of the swing point (samples ``points`` (m, 3) [m] at times ``t`` [s]).

    Returns
    -------
    dict
        ``swing_lateral_max_m`` [m]: largest horizontal distance from the straight line
        A -> B (:func:`lateral_offset`); ``swing_clearance_max_m`` [m]: largest height
        above the ground (z = 0); ``swing_air_time_s`` [s]: time with the swing point
        higher than :data:`AIR_HEIGHT` (each sample standing for half of each
        neighbouring interval, :func:`sample_weights`).
    """
    t = np.asarray(t, float)
    p = np.atleast_2d(np.asarray(points, float))
    air = p[:, 2] > AIR_HEIGHT
    return {"swing_lateral_max_m": float(lateral_offset(p, start, end).max()),
            "swing_clearance_max_m": float(p[:, 2].max()),
            "swing_air_time_s": float(np.sum(sample_weights(t)[air]))}


def reference_metrics(reference, problem, *, dt: float = 1.0e-3) -> dict:
    """Quality of a reference on a ``dt`` resampling of ``[0, T]``.

    Returns
    -------
    dict
        ``zmp_excursion_max`` [m]: largest distance of ``ZMP°`` beyond the foot (0 if
        inside); ``zmp_abs_max`` [m] (x, y); ``swing_error_A``, ``swing_error_B`` [m]:
        distance of the swing point from the task's A at 0 and B at T;
        ``swing_lateral_max_m``, ``swing_clearance_max_m`` [m], ``swing_air_time_s``
        [s]: the swing point's path (:func:`swing_path_metrics`);
        ``residual_max`` and ``residual_LE``, ``residual_AE``, ``residual_AR``,
        ``residual_AE_motor`` (None for an empty block): max ``|residual|`` of eqs.
        14–17 (:func:`dynamics_residuals`) relative to ``load_peak``, the peak
        ``|P°|`` [N m] over joints and time (motor rows, in volts, are divided by
        their motor's S first); ``u_peak`` [V], ``xi_max`` [rad]; ``kind``,
        ``status``, ``success``.
    """
    T = float(reference.duration)
    t = uniform_grid(T, dt)
    s = reference.sample(t)
    foot = problem.robot.foot
    out: dict[str, Any] = {"kind": reference.kind, "status": reference.status,
                           "success": bool(reference.success)}
    out["zmp_excursion_max"] = float(zmp_excursion(s.zmp, foot).max())
    out["zmp_abs_max"] = [float(v) for v in np.abs(s.zmp).max(axis=0)]
    task = getattr(problem, "task", None)
    if task is not None:
        sk = skeleton(reference)
        k = sk["point_names"].index(task.swing_point)
        pts = point_positions(reference, t)[:, k]
        out["swing_error_A"] = float(np.linalg.norm(pts[0] - np.asarray(task.start, float)))
        out["swing_error_B"] = float(np.linalg.norm(pts[-1] - np.asarray(task.end, float)))
        out.update(swing_path_metrics(t, pts, task.start, task.end))
    P = np.asarray(s.load, float)
    peak = float(np.max(np.abs(P))) if P.size else 0.0
    out["load_peak"] = peak
    res = dynamics_residuals(reference, s)
    scale = peak if peak > 0 else 1.0
    worst = 0.0
    for blk in ("LE", "AE", "AR", "AE_motor"):
        r = np.abs(res[blk])
        if blk in ("AR", "AE_motor"):
            r = r / np.asarray(res[f"S_{blk}"], float)
        if r.size == 0:
            out[f"residual_{blk}"] = None
            continue
        v = float(r.max()) / scale
        out[f"residual_{blk}"] = v
        worst = max(worst, v)
    out["residual_max"] = worst
    out["u_peak"] = float(np.max(np.abs(s.u))) if np.size(s.u) else 0.0
    out["xi_max"] = float(np.max(np.abs(s.xi))) if np.size(s.xi) else 0.0
    return out


# --------------------------------------------------------------------------- tables
METRIC_INFO: dict[str, tuple[str, str]] = {
    "q_error_max": ("max |q° − q|", "rad"),
    "q_error_rms": ("RMS |q° − q| (worst joint)", "rad"),
    "theta_error_max": ("max |θ° − θ|", "rad"),
    "theta_error_rms": ("RMS |θ° − θ| (worst motor)", "rad"),
    "zmp_error_max": ("max |ZMP − ZMP°|", "m"),
    "zmp_error_rms": ("RMS |ZMP − ZMP°|", "m"),
    "zmp_excursion_max": ("max ZMP distance outside the foot", "m"),
    "time_outside": ("time with the ZMP outside the foot", "s"),
    "fraction_outside": ("fraction of time outside the foot", ""),
    "first_exit_time": ("first exit of the ZMP from the foot", "s"),
    "xi_max": ("max |ξ|", "rad"),
    "u_peak": ("peak |u|", "V"),
    "swing_error_A": ("swing point error at A", "m"),
    "swing_error_B": ("swing point error at B", "m"),
    "swing_lateral_max_m": ("max swing point distance from the line A–B", "m"),
    "swing_clearance_max_m": ("max swing point height", "m"),
    "swing_air_time_s": (f"swing point time above {AIR_HEIGHT * 1e3:g} mm", "s"),
    "residual_max": ("max residual of eqs. 14–17 / peak |P°|", ""),
    "residual_LE": ("max residual LE rows / peak |P°|", ""),
    "residual_AE": ("max residual AE rows / peak |P°|", ""),
    "residual_AR": ("max residual AR rows / (S peak |P°|)", ""),
    "residual_AE_motor": ("max residual AE motor rows / (S peak |P°|)", ""),
    "load_peak": ("peak |P°|", "N m"),
    "foot_tilt_max": ("max stance-foot tilt (floor)", "rad"),
    "liftoff_time": ("first lift-off of a sole corner (floor)", "s"),
    "foot_slip_max": ("max stance-foot slip (floor)", "m"),
    "fell": ("fell (floor)", ""),
    "fall_time": ("time of the fall (floor)", "s"),
    "put_down_lift": ("lowest sole below the stance sole at the start (floor)", "m"),
    "settle_residual": ("max speed after settling (floor)", "rad/s, m/s"),
    "cop_error_max": ("max |CoP − ZMP°| (floor)", "m"),
    "cop_error_rms": ("RMS |CoP − ZMP°| (floor)", "m"),
    "t_end": ("simulated time", "s"),
    "samples": ("samples", ""),
    # the simulation's own success: it ran to the end without diverging (a ZMP outside
    # the foot or a fall on the floor is in the rows above, not here)
    "success": ("ran to the end (did not diverge)", ""),
    "status": ("status", ""),
    "kind": ("reference", ""),
}
_ORDER = list(METRIC_INFO)


def _flatten(d: Mapping, prefix: str = "", details: bool = False) -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            if k in ("per_motor", "per_joint", "errors") and not details:
                continue
            out.update(_flatten(v, key + ".", details))
        elif isinstance(v, (list, tuple, np.ndarray)):
            if details:
                out[key] = ", ".join(f"{x:.4g}" if isinstance(x, float) else str(x) for x in v)
        else:
            out[key] = v
    return out


def floor_metrics(reference, simulation) -> dict:
    """What a run on the floor (``plant="mujoco-floor"``) did with the stance foot.

    Returns
    -------
    dict
        ``foot_tilt_max`` [rad], ``liftoff_time`` [s or None], ``foot_slip_max`` [m],
        ``fell`` (bool), ``fall_time`` [s or None], ``put_down_lift`` [m] (how far
        below the stance sole the lowest sole corner was at the welded equilibrium),
        ``settle_residual`` (max speed after settling, rad/s or m/s), ``cop_error_max``, ``cop_error_rms`` [m]: of ``|CoP − ZMP°|``
        (the measured centre of pressure of the stance sole against the reference's
        ZMP; samples where the sole carries no load count as NaN and are skipped).
        Empty for a run that has no ``cop`` (another plant).
    """
    sim = simulation
    if getattr(sim, "cop", None) is None:
        return {}
    t = np.asarray(sim.t, float)
    s = reference.sample(np.minimum(t, float(reference.duration)))
    e = np.linalg.norm(np.asarray(sim.cop, float) - np.asarray(s.zmp, float), axis=1)
    e = e[np.isfinite(e)]
    return {
        "foot_tilt_max": float(np.max(sim.foot_tilt)) if t.size else 0.0,
        "liftoff_time": None if sim.liftoff_time is None else float(sim.liftoff_time),
        "foot_slip_max": float(np.max(sim.foot_slip)) if t.size else 0.0,
        "fell": bool(sim.fell),
        "fall_time": None if getattr(sim, "fall_time", None) is None else float(sim.fall_time),
        "put_down_lift": float(getattr(sim, "put_down_lift", 0.0) or 0.0),
        "settle_residual": float(getattr(sim, "settle_residual", 0.0) or 0.0),
        "cop_error_max": float(e.max()) if e.size else float("nan"),
        "cop_error_rms": float(_rms(e)) if e.size else float("nan"),
    }


def comparison_table(results: Mapping[str, Mapping], *, metrics: Iterable[str] | None = None,
                     details: bool = False) -> list[dict]:
    """Rows of a comparison of several runs (e.g. ``{"rigid": m1, "elastic": m2}``).

    Parameters
    ----------
    results : dict label -> metrics dict
        As returned by :func:`tracking_metrics` / :func:`reference_metrics`, or nested
        (``{"tracking": {...}, "reference": {...}}``: keys become ``tracking.q_error_max``).
    metrics : iterable of str, optional
        The (flattened) keys to show, in order. Default: every scalar metric, the
        known ones (:data:`METRIC_INFO`) first.
    details : bool
        Include ``per_motor`` / ``per_joint`` entries and list values.

    Returns
    -------
    list of dict
        One row per metric: ``{"metric": key, "label": ..., "unit": ..., <label>: value...}``.
    """
    flat = {lab: _flatten(m, details=details) for lab, m in results.items()}
    if metrics is None:
        keys: list[str] = []
        for f in flat.values():
            keys += [k for k in f if k not in keys]

        def rank(k):
            head, _, last = k.rpartition(".")
            return (head, _ORDER.index(last) if last in METRIC_INFO else len(_ORDER))
        keys = sorted(keys, key=rank)
    else:
        keys = list(metrics)
    rows = []
    for k in keys:
        head, _, last = k.rpartition(".")
        label, unit = METRIC_INFO.get(last, (last, ""))
        if last == "success" and head.rpartition(".")[2] == "reference":
            label = "IPOPT converged"        # reference_metrics: the solve's success
        if head:
            label = f"{label} ({head})"
        row = {"metric": k, "label": label, "unit": unit}
        for lab, f in flat.items():
            row[lab] = f.get(k)
        rows.append(row)
    return rows


def _cell(v, precision: int) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.{precision}g}"
    return str(v).replace("|", "\\|")


def to_markdown(rows: Sequence[Mapping], *, precision: int = 4, columns: Sequence[str] | None = None) -> str:
    """A Markdown table of :func:`comparison_table` rows (the ``metric`` key column is
    dropped when a ``label`` column is present)."""
    if not rows:
        return ""
    if columns is None:
        columns = []
        for r in rows:
            columns += [c for c in r if c not in columns]
        if "label" in columns and "metric" in columns:
            columns.remove("metric")
    head = {"label": "metric"}
    lines = ["| " + " | ".join(head.get(c, str(c)).replace("|", "\\|") for c in columns) + " |",
             "|" + "|".join("---" if i < 2 and c in ("label", "unit", "metric") else "---:"
                            for i, c in enumerate(columns)) + "|"]
    for r in rows:
        lines.append("| " + " | ".join(_cell(r.get(c), precision) if c not in ("label", "unit")
                                       else str(r.get(c, "")).replace("|", "\\|")
                                       for c in columns) + " |")
    return "\n".join(lines) + "\n"


def to_csv(rows: Sequence[Mapping], path) -> Path:
    """Write rows to a CSV file (full precision; None as empty cells). Returns the path."""
    path = Path(path)
    columns: list[str] = []
    for r in rows:
        columns += [c for c in r if c not in columns]
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=columns)
        w.writeheader()
        for r in rows:
            w.writerow({c: ("" if r.get(c) is None else
                            repr(float(r[c])) if isinstance(r.get(c), (float, np.floating))
                            else r.get(c)) for c in columns})
    return path
