"""Metrics of a walk reference: pure functions of its phases and its 1 ms grid.

The input is a :class:`flexitraj.reference.walk.WalkReference` or a loaded
:class:`flexitraj.results.saved.SavedWalk` (``grid()``, ``phase_table()``, ``stats``);
the jumps through the switches and the periodic relabelling residual need the synthesized
one (its phases' splines). Lengths in m, angles in rad; plain dicts of floats.
"""
from __future__ import annotations

import numpy as np

SIDES = ("left", "right")

LOADED = 0.05
"""A foot's CoP is judged where the foot carries at least this fraction of the robot's
weight (near a lift-off or a touch-down the CoP, a moment over a vanishing load, is
judged by the moment it asks of the sole: ``cop_moment_excess_max``)."""


EDGE = 1.0e-3
"""[m] A loaded foot's CoP this close to its sole's border, or beyond it, puts the foot
on an edge (``walk_tracking_metrics``): on the floor it rolls there, held it would."""


def foot_rectangle(center, size, side: str, root: str) -> tuple[np.ndarray, np.ndarray]:
    """``(lo, hi)`` (2,) of the ``side`` sole's support rectangle about its sole point:
    the root sole's ``center``, ``size``, mirrored in y on the other side."""
    c = np.array(center, float)
    if side != root:
        c[1] = -c[1]
    half = np.asarray(size, float) / 2
    return c - half, c + half


def _outside_rectangle(p, lo, hi) -> np.ndarray:
    """Distance (m,) of the points ``p`` (m, 2) outside the rectangle ``lo..hi`` (0 inside)."""
    d = np.maximum(np.maximum(lo - p, p - hi), 0.0)
    return np.linalg.norm(d, axis=1)


def _outside_hull(p, corners) -> float:
    """Distance of ``p`` (2,) outside the convex hull of ``corners`` (k, 2) (0 inside):
    the largest of its signed distances to the hull's edges (a lower bound of the
    distance, exact but for the corners' regions)."""
    from scipy.spatial import ConvexHull
    hull = ConvexHull(corners)
    eq = hull.equations                       # n . x + b <= 0 inside
    return float(max(0.0, np.max(eq[:, :2] @ p + eq[:, 2])))


def walk_metrics(walk, *, foot=None) -> dict:
    """The headline numbers of a walk reference.

    Parameters
    ----------
    walk : WalkReference or SavedWalk
    foot : Foot, optional
        The root sole's support rectangle (default: the one saved with the walk).

    Returns
    -------
    dict
        ``cop_excursion_max`` [m] (a foot's CoP outside its sole, worst sample where it
        carries at least :data:`LOADED` of the weight), ``cop_moment_excess_max`` [m]
        (over every loaded sample, the distance outside times the foot's load, per
        weight: the moment the sole cannot carry, in weight × metres),
        ``zmp_outside_support_max`` [m] (ZMP° outside the support polygon: the convex
        hull of the loaded soles), ``closure_residual_max`` [m] (in double support, the
        other sole's distance from its footstep), ``sole_tilt_max`` [rad] (a loaded sole's
        angle from flat), ``sole_yaw_slip_max`` [rad] (in double support, the other sole's
        turn about the vertical since the phase began), ``min_normal_force`` [N] (the least
        load of a foot over the middle 60 % of each double support),
        ``swing_clearance_max`` [m], with the
        synthesized walk also ``switch_jump_<q|v|a|xi|theta|u>`` (largest jump through
        a switch) and, for a periodic gait, ``periodic_residual_<q|v|a|xi|theta|u>``; the
        solver's ``iterations``, ``solve_time`` [s], ``max_violation``.
    """
    g = walk.grid()
    table = walk.phase_table()
    st = walk.stats or {}
    root = st.get("root_side", "right")
    if foot is not None:
        center, size = foot.center, foot.size
    else:
        arr = getattr(walk, "arrays", {}) or {}
        if "foot_center" not in arr:
            raise ValueError("walk_metrics needs the foot rectangle (foot=)")
        center, size = arr["foot_center"], arr["foot_size"]
    t = np.asarray(g["t"], float)
    rect = {s: foot_rectangle(center, size, s, root) for s in SIDES}
    fz = {s: -np.asarray(g[f"{s}_wrench"], float)[:, 2] for s in SIDES}
    weight = float(walk.weight)
    loaded = {s: fz[s] > 1e-6 * weight for s in SIDES}
    cop_exc, excess = 0.0, 0.0
    for s in SIDES:
        sel = loaded[s]
        if np.any(sel):
            cop = np.asarray(g[f"{s}_cop"], float)[sel] - np.asarray(g[f"{s}_at"], float)[sel]
            d = _outside_rectangle(cop, *rect[s])
            excess = max(excess, float(np.max(d * fz[s][sel])) / weight)
            heavy = fz[s][sel] >= LOADED * weight
            if np.any(heavy):
                cop_exc = max(cop_exc, float(np.max(d[heavy])))
    zmp = np.asarray(g["zmp"], float)
    zmp_out = 0.0
    for k in range(t.size):
        corners = []
        for s in SIDES:
            if loaded[s][k]:
                lo, hi = rect[s]
                at = np.asarray(g[f"{s}_at"], float)[k]
                corners += [at + [x, y] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])]
        if corners:
            zmp_out = max(zmp_out, _outside_hull(zmp[k], np.array(corners)))
    phase = np.asarray(g["phase"], int)
    closure, fmin, tilt, clearance, slip = 0.0, np.inf, 0.0, 0.0, 0.0
    for i, row in enumerate(table):
        sel = phase == i
        other = "left" if row["stance"] == "right" else "right"
        sole = np.asarray(g[f"{other}_sole"], float)[sel]
        if row["kind"] == "double":
            target = np.append(np.asarray(row["other_to"], float), 0.0)
            closure = max(closure, float(np.max(np.linalg.norm(sole - target, axis=1))))
            # away from the switch instants, where a foot's load goes to zero
            tt = t[sel]
            T0, T1 = row["t0"], row["t1"]
            mid = (tt > T0 + 0.2 * (T1 - T0)) & (tt < T1 - 0.2 * (T1 - T0))
            if np.any(mid):
                fmin = min(fmin, float(np.min(fz[other][sel][mid])),
                           float(np.min(fz[row["stance"]][sel][mid])))
            for s in SIDES:
                tilt = max(tilt, float(np.max(np.asarray(g[f"{s}_tilt"], float)[sel])))
            if "left_yaw" in g and np.any(sel):      # the standing sole's slip about z
                yw = np.asarray(g[f"{other}_yaw"], float)[sel]
                slip = max(slip, float(np.max(np.abs(yw - yw[0]))))
        else:
            tilt = max(tilt, float(np.max(np.asarray(g[f"{row['stance']}_tilt"], float)[sel])))
            if sole.size:
                clearance = max(clearance, float(np.max(sole[:, 2])))
    out = {"cop_excursion_max": cop_exc, "cop_moment_excess_max": excess,
           "zmp_outside_support_max": zmp_out,
           "closure_residual_max": closure, "sole_tilt_max": tilt, "sole_yaw_slip_max": slip,
           "min_normal_force": float(fmin) if np.isfinite(fmin) else float("nan"),
           "swing_clearance_max": clearance, "duration": float(walk.duration),
           "phases": len(table), "steps": int(sum(r["kind"] == "single" for r in table))}
    if hasattr(walk, "switch_jumps"):
        for k, v in walk.switch_jumps().items():
            if k in ("q", "v", "a", "xi", "theta", "u", "load"):
                out[f"switch_jump_{k}"] = float(v)
    if hasattr(walk, "periodic_residual") and st.get("relabel") is not None:
        for k, v in walk.periodic_residual().items():
            out[f"periodic_residual_{k}"] = float(v)
    for k in ("iterations", "solve_time", "max_violation"):
        if k in st:
            out[k] = st[k]
    return out


__all__ = ["foot_rectangle", "walk_metrics", "walk_tracking_metrics"]


def walk_tracking_metrics(sim, *, foot, root: str, weight: float) -> dict:
    """How a walk's closed-loop run (:class:`flexitraj.simulation.result.WalkSimulation`)
    tracked its reference, over the walk and per phase.

    Parameters
    ----------
    sim : WalkSimulation
    foot : Foot
        The root sole's support rectangle (mirrored for the other sole).
    root : {"left", "right"}
        The side the robot as described is rooted at.
    weight : float
        The robot's weight [N] (a foot is judged loaded from :data:`LOADED` of it).

    Returns
    -------
    dict
        ``zmp_error_max``, ``zmp_error_rms`` [m] (the ZMP of both feet against ZMP°);
        ``link_error_max`` [rad] (``|q - q°|``), ``motor_error_max`` [rad]
        (``|theta - theta°|``); per side ``{side}_cop_error_max`` [m] (where the foot
        carries at least :data:`LOADED` of the weight in both the run and the
        reference), ``{side}_cop_edge_time`` [s] (loaded, its CoP within :data:`EDGE`
        of its sole's border or beyond: the foot rolls on an edge, or would),
        ``{side}_cop_outside_time`` [s] (loaded, its CoP strictly outside its sole: only a
        held sole can have it),
        ``{side}_pull_time`` [s] and ``{side}_pull_max`` [N] (the held sole pulling on
        the ground: a real foot would have lifted), ``closure_residual_max`` [m, 1];
        ``touchdown_speed_max`` [m/s, 1/s] (the landing sole's held rows just before
        the impact; both None on the MuJoCo plants) and ``phases``: per phase ``zmp_error_max``, ``link_error_max``.
    """
    t = np.asarray(sim.t, float)
    dt = float(sim.dt)
    e = np.linalg.norm(np.asarray(sim.zmp) - np.asarray(sim.zmp_ref), axis=1)
    out = {"zmp_error_max": float(np.nanmax(e)),
           "zmp_error_rms": float(np.sqrt(np.nanmean(e ** 2))),
           "link_error_max": float(np.nanmax(np.abs(np.asarray(sim.q) - sim.q_ref))),
           "motor_error_max": float(np.nanmax(np.abs(np.asarray(sim.theta) - sim.theta_ref)))}
    for side in SIDES:
        f, fr = sim.feet[side], sim.feet_ref[side]
        fz, fz_ref = -np.asarray(f["wrench"])[:, 2], -np.asarray(fr["wrench"])[:, 2]
        both = (fz >= LOADED * weight) & (fz_ref >= LOADED * weight)
        d = np.linalg.norm(np.asarray(f["cop"]) - fr["cop"], axis=1)
        out[f"{side}_cop_error_max"] = float(np.max(d[both])) if both.any() else 0.0
        lo, hi = foot_rectangle(foot.center, foot.size, side, root)
        loaded = fz >= LOADED * weight
        rel = np.asarray(f["cop"])[:, :2] - np.asarray(f["sole"])[:, :2]
        edge, outside = np.zeros(t.size, bool), np.zeros(t.size, bool)
        edge[loaded] = _outside_rectangle(rel[loaded], lo + EDGE, hi - EDGE) > 0.0
        outside[loaded] = _outside_rectangle(rel[loaded], lo, hi) > 0.0
        out[f"{side}_cop_edge_time"] = float(np.count_nonzero(edge) * dt)
        out[f"{side}_cop_outside_time"] = float(np.count_nonzero(outside) * dt)
        pull = fz < 0.0
        out[f"{side}_pull_time"] = float(np.count_nonzero(pull) * dt)
        out[f"{side}_pull_max"] = float(np.max(-fz[pull])) if pull.any() else 0.0
    res = np.asarray(sim.closure_residual, float)
    held = sim.plant == "flexitraj"           # MuJoCo: no closure rows, no impact map
    out["closure_residual_max"] = (float(np.nanmax(res)) if np.isfinite(res).any() else 0.0) \
        if held else None
    speeds = [float(np.max(np.abs(ev["velocity"]))) for ev in sim.events
              if ev["event"] == "touch-down"]
    out["touchdown_speed_max"] = max(speeds, default=0.0) if held else None
    ph = np.asarray(sim.phase)
    dq = np.abs(np.asarray(sim.q) - sim.q_ref)
    out["phases"] = [{"kind": p["kind"], "stance": p["stance"],
                      "zmp_error_max": float(np.nanmax(e[ph == i])) if (ph == i).any() else None,
                      "link_error_max": float(np.nanmax(dq[ph == i])) if (ph == i).any() else None}
                     for i, p in enumerate(sim.phases)]
    return out
