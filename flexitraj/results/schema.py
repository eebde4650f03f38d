"""The array schemas of ``reference.npz`` and ``simulation.npz``.

Owns what a saved reference and a saved simulation consist of: the name, unit and
meaning of every array (:data:`REFERENCE_SCHEMA`, :data:`SIMULATION_SCHEMA`, the
1 ms resampling :data:`SAMPLE_SCHEMA`), and the conversion of a reference or a
simulation into those arrays plus the JSON summary of ``meta.json``
(:func:`reference_arrays`, :func:`simulation_arrays`). Arrays are time-first.
"""
from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Mapping

import numpy as np

from flexitraj.analysis.metrics import model_positions, uniform_grid
from flexitraj.reference.trajectory import SAMPLE_SCHEMA
from flexitraj.results.store import SAFE_NAME, dumps, str_array

GRID_DT = 1.0e-3
"""Spacing [s] of the resampling stored with every reference."""

REFERENCE_SCHEMA: dict[str, tuple[str, str]] = {
    "kind": ("", "'rigid' or 'elastic'"),
    "status": ("", "IPOPT return status"),
    "success": ("", "whether the solver converged"),
    "duration": ("s", "T"),
    "scheme": ("", "collocation scheme"),
    "intervals": ("", "number of collocation intervals N"),
    "elasticity_estimate": ("", "factor on C, Bxi the reference was built with (inf: rigid)"),
    "stats_json": ("", "solver statistics (JSON text)"),
    "colloc_t": ("s", "collocation grid (n_points,)"),
    "colloc_q": ("rad", "collocation values of q, (n, n_points)"),
    "colloc_v": ("rad/s", "collocation values of dq, (n, n_points)"),
    "colloc_a": ("rad/s^2", "collocation values of ddq, (n, n_points)"),
    "fine_t": ("s", "motor-side grid of the AE deflections (elastic kind), (m_fine,)"),
    "fine_xi": ("rad", "AE deflections on fine_t, (m_fine, n_AE)"),
    **{k: (u, f"1 ms resampling: {d}") for k, (u, d) in SAMPLE_SCHEMA.items()},
    "frames_p": ("m", "1 ms resampling: origin of every joint frame T_i, (m, n_frames, 3), "
                 "over frame_names, ground frame"),
    "points_p": ("m", "1 ms resampling: named points, (m, n_points, 3), over point_names"),
    "joint_names": ("", "non-LR joints (order of q, xi, load)"),
    "motor_names": ("", "AE and AR joints (order of theta, u)"),
    "joint_types": ("", "AE/LE/AR of each of joint_names"),
    "frame_names": ("", "every joint of the robot, file order (LR included)"),
    "frame_parents": ("", "index in frame_names of each frame's parent (-1: ground)"),
    "frame_types": ("", "AE/LE/AR/LR of each of frame_names in the reference's model"),
    "frame_q_locked": ("rad", "q_locked of each of frame_names in the reference's model"),
    "point_names": ("", "named points"),
    "point_joints": ("", "index in frame_names of each point's joint"),
    "model_stiffness": ("N m/rad", "C over joint_names (the reference's model)"),
    "model_damping": ("N m s/rad", "Bxi over joint_names"),
    "model_q_rest": ("rad", "rest angle (q_locked) over joint_names"),
    "model_motor_I": ("V s^2/rad", "motor I over motor_names"),
    "model_motor_B": ("V s/rad", "motor B over motor_names"),
    "model_motor_S": ("V/(N m)", "motor S over motor_names"),
    "model_force_point": ("", "the model's force point ('' if none)"),
    "gravity": ("m/s^2", "gravity vector"),
    "total_mass": ("kg", "robot mass"),
    "foot_center": ("m", "support rectangle centre (x, y)"),
    "foot_size": ("m", "support rectangle size (x, y)"),
}

_SIDE = {"wrench": ("N, N m", "the foot's wrench on the ground, moment about its sole point "
                    "(0 in the air), (m, 6)"),
         "cop": ("m", "centre of pressure, world (NaN unloaded), (m, 2)"),
         "at": ("m", "sole point on the ground, world (NaN in the air), (m, 2)"),
         "loaded": ("", "pressing on the ground, (m,)"),
         "sole": ("m", "sole point, world, (m, 3)"),
         "tilt": ("rad", "angle of the sole from flat, (m,)"),
         "yaw": ("rad", "angle of the sole about the vertical, from the standing pose's, (m,)")}

WALK_SCHEMA: dict[str, tuple[str, str]] = {
    "kind": ("", "'rigid' or 'elastic'"),
    "status": ("", "IPOPT return status"),
    "success": ("", "whether the solver converged"),
    "duration": ("s", "the walk's duration"),
    "elasticity_estimate": ("", "factor on C, Bxi the reference was built with (inf: rigid)"),
    "stats_json": ("", "solver statistics (JSON text)"),
    "joint_names": ("", "non-LR joints (order of q, xi, load)"),
    "motor_names": ("", "AE and AR joints (order of theta, u)"),
    "phase_kind": ("", "'single' or 'double' support, per phase (P,)"),
    "phase_stance": ("", "the sole a phase is rooted at, 'left' or 'right', (P,)"),
    "phase_t0": ("s", "start of each phase (P,)"), "phase_t1": ("s", "end of each phase (P,)"),
    "phase_root_at": ("m", "world position of the root sole, (P, 2)"),
    "phase_other_from": ("m", "the other sole at the phase's start, world, (P, 2)"),
    "phase_other_to": ("m", "the other sole at the phase's end, world, (P, 2)"),
    "phase_intervals": ("", "collocation intervals of each phase (P,)"),
    "colloc_phase": ("", "phase of each collocation point (K,)"),
    "colloc_t": ("s", "walk time of each collocation point (K,)"),
    "colloc_q": ("rad", "collocation values of q, (n, K)"),
    "colloc_v": ("rad/s", "collocation values of dq, (n, K)"),
    "colloc_a": ("rad/s^2", "collocation values of ddq, (n, K)"),
    "t": ("s", "1 ms resampling: time (m,)"),
    "phase": ("", "1 ms resampling: phase of each instant (the later one at a switch)"),
    **{k: (u, f"1 ms resampling: {d}") for k, (u, d) in SAMPLE_SCHEMA.items()
       if k in ("q", "dq", "ddq", "xi", "load", "theta", "dtheta", "u", "zmp")},
    **{f"{side}_{k}": (u, f"1 ms resampling, the {side} foot: {d}")
       for side in ("left", "right") for k, (u, d) in _SIDE.items()},
    "stick_names": ("", "nodes of the stick figure: movable joints' frames, then points"),
    "stick_segments": ("", "lines of the stick figure, index pairs into stick_names (k, 2)"),
    "stick_p": ("m", "1 ms resampling: the stick nodes, world, (m, n_nodes, 3)"),
    "colloc_e": ("", "collocation values of each phase's extra variables (ZMP° [m]; in "
                 "double support the other sole's wrench [N, N m]; the motor side), rows "
                 "padded with NaN to the longest phase's, (rows, K); kept, not read back"),
    "weight": ("N", "the robot's weight m |g|"),
    "soles": ("", "the left and right sole points' names"),
    "foot_center": ("m", "the root sole's support rectangle centre (x, y)"),
    "foot_size": ("m", "support rectangle size (x, y)"),
    "root_side": ("", "the side of the robot's root sole as described (its foot rectangle; "
                  "the other side's is mirrored in y)"),
}
"""The arrays of ``walk.npz``: a walk reference (:class:`flexitraj.reference.walk.WalkReference`),
its phases and its 1 ms resampling in the world frame."""


def _padded(blocks) -> np.ndarray:
    """Blocks (rows_i, K_i) side by side, the short ones padded with NaN rows."""
    rows = max(int(np.shape(b)[0]) for b in blocks)
    out = [np.vstack([np.asarray(b, float), np.full((rows - np.shape(b)[0], np.shape(b)[1]),
                                                    np.nan)]) for b in blocks]
    return np.concatenate(out, axis=1)


def walk_arrays(ref, foot=None) -> tuple[dict, dict]:
    """The arrays of ``walk.npz`` and a JSON summary for ``meta.json``; ``foot`` the
    problem's support rectangle (of the root sole)."""
    if getattr(ref, "arrays", None) is not None:      # a loaded walk: as it was saved
        return dict(ref.arrays), ref.summary_json()
    g = ref.grid(GRID_DT)
    table = ref.phase_table()
    K = [ps.colloc.n_points for ps in ref.phases]
    names, seg = ref.stick_nodes()
    arrays = {
        "kind": np.array(str(ref.kind)), "status": np.array(str(ref.status)),
        "success": np.array(bool(ref.success)), "duration": np.array(float(ref.duration)),
        "elasticity_estimate": np.array(float(ref.elasticity_estimate)),
        "stats_json": np.array(dumps(ref.stats or {})),
        "joint_names": str_array(ref.joint_names), "motor_names": str_array(ref.motor_names),
        "phase_kind": str_array([r["kind"] for r in table]),
        "phase_stance": str_array([r["stance"] for r in table]),
        "phase_t0": np.array([r["t0"] for r in table], float),
        "phase_t1": np.array([r["t1"] for r in table], float),
        "phase_root_at": np.array([r["root_at"] for r in table], float).reshape(-1, 2),
        "phase_other_from": np.array([r["other_from"] for r in table], float).reshape(-1, 2),
        "phase_other_to": np.array([r["other_to"] for r in table], float).reshape(-1, 2),
        "phase_intervals": np.array([r["intervals"] for r in table], np.int64),
        "colloc_phase": np.repeat(np.arange(len(K)), K),
        "colloc_t": np.concatenate([ps.phase.t0 + ps.colloc.t for ps in ref.phases]),
        **{f"colloc_{k}": np.concatenate([ps.values[k] for ps in ref.phases], axis=1)
           for k in ("q", "v", "a")},
        **{k: np.asarray(v) for k, v in g.items()},
        "colloc_e": _padded([ps.values["e"] for ps in ref.phases]),
        "weight": np.array(float(ref.weight)),
        "stick_names": str_array(names), "stick_segments": np.asarray(seg, np.int64),
        "soles": str_array([ref.stats["soles"]["left"], ref.stats["soles"]["right"]]),
        "root_side": np.array(str(ref.stats.get("root_side", "right"))),
    }
    if foot is not None:
        arrays["foot_center"] = np.asarray(foot.center, float)
        arrays["foot_size"] = np.asarray(foot.size, float)
    return arrays, ref.summary_json()


#: the time-first arrays of a simulation (their units and meaning: SAMPLE_SCHEMA's)
SIMULATION_ARRAYS = ("t", "q", "dq", "xi", "load", "theta", "dtheta", "u", "wrench", "zmp")
SIMULATION_SCALARS = ("success", "status", "message", "t_fail", "zmp_exit_time",
                      "fraction_outside", "kind", "wall_time", "dt", "substeps",
                      "spectral_radius", "initial_state", "push", "timings",
                      # the MuJoCo plants (flexitraj.simulation.mujoco_loop)
                      "plant", "liftoff_time", "fell", "fall_time", "settle_time", "settle_residual",
                      "put_down_lift")
SIMULATION_SCHEMA: dict[str, tuple[str, str]] = {
    **{k: SAMPLE_SCHEMA[k] for k in SIMULATION_ARRAYS},
    "x": ("rad, rad/s", "full plant state (q, dq, theta_AE, dtheta_AE)"),
    **{f"{k}_ref": (SAMPLE_SCHEMA[k][0], f"the reference's {k} at the same instants")
       for k in ("q", "theta", "dtheta", "u", "zmp")},
    "joint_names": ("", "order of q, dq, xi, load"),
    "motor_names": ("", "order of theta, dtheta, u"),
    "info_json": ("", "scalar results (JSON text): " + ", ".join(SIMULATION_SCALARS)),
}


# =========================================================================== arrays
def _frame_geometry(robot) -> dict:
    names = [j.name for j in robot.joints]
    pos = {nm: i for i, nm in enumerate(names)}
    parents = np.array([pos.get(j.parent, -1) for j in robot.joints], dtype=np.int64)
    pnames = [p.name for p in robot.points]
    pjoints = np.array([pos[p.joint] for p in robot.points], dtype=np.int64)
    return {"frame_names": str_array(names), "frame_parents": parents,
            "point_names": str_array(pnames), "point_joints": pjoints}


def reference_arrays(ref) -> tuple[dict, dict]:
    """The arrays of ``reference.npz`` and a JSON summary for ``meta.json``."""
    if getattr(ref, "arrays", None) is not None:      # a loaded reference: as it was saved
        return dict(ref.arrays), ref.summary()
    model = ref.model
    robot = model.robot
    arrays: dict[str, np.ndarray] = {
        "kind": np.array(str(ref.kind)), "status": np.array(str(ref.status)),
        "success": np.array(bool(ref.success)), "duration": np.array(float(ref.duration)),
        "scheme": np.array(str(ref.scheme)), "intervals": np.array(int(ref.intervals)),
        "elasticity_estimate": np.array(float(ref.elasticity_estimate)),
        "stats_json": np.array(dumps(ref.stats or {})),
        "colloc_t": np.asarray(ref.t, float),
        "colloc_q": np.asarray(ref.q, float), "colloc_v": np.asarray(ref.v, float),
        "colloc_a": np.asarray(ref.a, float),
        "fine_t": np.asarray(ref.t_fine, float), "fine_xi": np.asarray(ref.xi_fine, float),
        "joint_names": str_array(model.joint_names), "motor_names": str_array(model.motor_names),
        "joint_types": str_array(model.types),
        **_frame_geometry(robot),
        "frame_types": str_array(
            [j.type if j.name in model.joint_names else "LR" for j in robot.joints]),
        "frame_q_locked": np.array([j.q_locked for j in robot.joints], float),
        "model_stiffness": np.array(model.stiffness, float),
        "model_damping": np.array(model.damping, float),
        "model_q_rest": np.array(model.q_rest, float),
        "model_motor_I": np.array(model.motor_I, float),
        "model_motor_B": np.array(model.motor_B, float),
        "model_motor_S": np.array(model.motor_S, float),
        "model_force_point": np.array(model.force_point or ""),
        "gravity": np.array(robot.gravity, float), "total_mass": np.array(robot.total_mass),
        "foot_center": np.array(robot.foot.center, float),
        "foot_size": np.array(robot.foot.size, float),
    }
    summary = {"kind": ref.kind, "status": ref.status, "success": bool(ref.success),
               "duration": ref.duration, "scheme": ref.scheme, "intervals": ref.intervals,
               "elasticity_estimate": ref.elasticity_estimate, "stats": ref.stats or {},
               "robot": robot.name, "joint_names": list(model.joint_names),
               "motor_names": list(model.motor_names), "joint_types": list(model.types),
               "grid_dt": GRID_DT}
    try:
        t = uniform_grid(ref.duration, GRID_DT)
        s = ref.sample(t)
        for k in SAMPLE_SCHEMA:
            arrays[k] = np.asarray(getattr(s, k), float)
        arrays["frames_p"], arrays["points_p"] = model_positions(model, arrays["q"])
    except Exception as exc:   # noqa: BLE001 -- e.g. a failed elastic reference
        summary["resample_error"] = f"{type(exc).__name__}: {exc}"
    return arrays, summary


def simulation_arrays(sim) -> tuple[dict, dict]:
    """The arrays of ``simulation.npz`` and a JSON summary for ``meta.json``."""
    if hasattr(sim, "saved_arrays"):                  # a loaded simulation: as it was saved
        return sim.saved_arrays()
    arrays: dict[str, np.ndarray] = {}
    for k in SIMULATION_ARRAYS:
        v = getattr(sim, k, None)
        if v is not None:
            arrays[k] = np.asarray(v, dtype=float)
    # other numeric array attributes (time-first), saved as "extra"
    attrs = vars(sim) if hasattr(sim, "__dict__") else {}
    for k, v in attrs.items():
        if (k not in arrays and not k.startswith("_") and isinstance(v, np.ndarray)
                and v.dtype.kind in "biuf" and SAFE_NAME.match(k)):
            arrays[k] = np.asarray(v)
    for k in ("joint_names", "motor_names"):
        v = getattr(sim, k, None)
        if v is not None:
            arrays[k] = str_array(v)
    info = {k: getattr(sim, k) for k in SIMULATION_SCALARS if hasattr(sim, k)}
    arrays["info_json"] = np.array(dumps(info))
    summary = dict(info)
    if "t" in arrays and arrays["t"].size:
        summary["t_end"] = float(arrays["t"][-1])
        summary["samples"] = int(arrays["t"].size)
    return arrays, summary


def file_entry(path: Path, arrays: Mapping, schema: Mapping) -> dict:
    h = hashlib.sha256(path.read_bytes()).hexdigest()
    out = {}
    for k, v in arrays.items():
        v = np.asarray(v)
        unit, desc = schema.get(k, ("", "extra array"))
        out[k] = {"shape": list(v.shape), "dtype": v.dtype.str, "unit": unit, "description": desc}
    return {"sha256": h, "arrays": out}
