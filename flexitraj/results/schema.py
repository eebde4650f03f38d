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
