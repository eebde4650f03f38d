"""Saving and loading results (DESIGN §5): pickle-free, atomic run folders.

Layout of a run folder ``results/<problem>/<run>/``::

    meta.json          JSON: status, problem (hash, name, a copy of its text),
                       versions (flexitraj, casadi, IPOPT, numpy, python), solver
                       status, timings, metrics, and the schema of every array
    reference.npz      the reference (see REFERENCE_SCHEMA)
    simulation.npz     the closed-loop simulation (see SIMULATION_SCHEMA)
    figures/*.png
    FAILED             present only when a part of the run failed (text: why)

Safety. Arrays are written with :func:`numpy.savez` and read with
``allow_pickle=False`` (string arrays are fixed-width unicode, never objects);
metadata is JSON written with ``allow_nan=False`` (non-finite numbers are stored
as the strings ``"NaN"``, ``"Infinity"``, ``"-Infinity"``). Opening a results folder
from someone else never executes code.

Atomicity. Everything is written into a hidden sibling ``.<run>.tmp-<pid>`` and
renamed into place at the end (``meta.json`` is the last file written). A save that
fails or is killed leaves at most that hidden folder (without ``meta.json`` if it was
killed early), never a folder that looks complete; :func:`clean_stale` removes such
leftovers. An existing run folder is not overwritten unless ``force=True``; then it
is swapped atomically with the new one (``renameat2(RENAME_EXCHANGE)`` on Linux;
elsewhere two renames, the old folder being parked as ``.<run>.old-<pid>`` in between).

A run is *complete* when ``meta.json`` says ``"status": "complete"`` and there is no
``FAILED`` marker (:func:`is_complete`). A failed run (any part with
``success == False``) is saved with ``"status": "failed"`` and a ``FAILED`` file.

Loaded references. :func:`load` returns a :class:`RunRecord` whose ``reference`` is
a :class:`SavedReference` (no casadi work on load). What is exact:

* the collocation arrays (``q, v, a``, and ``t_fine, xi_fine`` of the motor side)
  are stored bit for bit, and the link side ``q, dq, ddq`` is evaluated at any time
  through the scheme's own interpolants
  (:meth:`flexitraj.ocp.transcription.Collocation.sample`);
* ``sample(t)`` at times of the saved 1 ms grid returns the stored values of the
  original reference (all quantities; a 1 ms closed-loop simulation samples
  exactly there);
* ``sample(t)`` at other times, when the problem text was saved
  (``save(..., problem=...)``), rebuilds the original
  :class:`flexitraj.reference.Reference` once (:meth:`SavedReference.exact`: the
  problem re-loaded from its copy, its robot given the reference model's saved
  types, C, Bxi, rest angles and motors, the model generated again) and evaluates
  it: equal to the original at any time. ``load(folder, exact=True)`` returns that
  Reference directly;
* without a problem copy, off-grid motor-side values are linear interpolations of
  the grid (approximate: the motor side of an elastic reference has kinks at the
  collocation knots), with a RuntimeWarning. Frame and point positions
  (``frame_positions``, ``point_positions``) are always interpolated (smooth).
"""
from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import dataclasses
import datetime as _dt
import glob
import hashlib
import json
import math
import os
import platform
import re
import secrets
import shutil
import sys
import tempfile
import threading
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .analysis import model_positions, uniform_grid

FORMAT = "flexitraj-run"
FORMAT_VERSION = 1
GRID_DT = 1.0e-3
"""Spacing [s] of the resampling stored with every reference."""

# name -> (unit, description); arrays are time-first
SAMPLE_SCHEMA: dict[str, tuple[str, str]] = {
    "t": ("s", "time"),
    "q": ("rad", "link angles over joint_names"),
    "dq": ("rad/s", "link velocities over joint_names"),
    "ddq": ("rad/s^2", "link accelerations over joint_names"),
    "xi": ("rad", "deflections over joint_names (0 on AR joints)"),
    "theta": ("rad", "motor angles over motor_names (theta = q on AR joints)"),
    "dtheta": ("rad/s", "motor velocities over motor_names"),
    "ddtheta": ("rad/s^2", "motor accelerations over motor_names"),
    "u": ("V", "motor input over motor_names"),
    "load": ("N m", "load torque P over joint_names"),
    "wrench": ("N, N m", "wrench on the platform (Fx, Fy, Fz, Mx, My, Mz), ground frame, "
               "about the ground origin"),
    "zmp": ("m", "zero-moment point (x, y) on the sole plane"),
}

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

SIMULATION_SCHEMA: dict[str, tuple[str, str]] = {
    "t": ("s", "time"),
    "q": ("rad", "link angles over joint_names"),
    "dq": ("rad/s", "link velocities over joint_names"),
    "xi": ("rad", "deflections over joint_names"),
    "load": ("N m", "load torque P over joint_names"),
    "theta": ("rad", "motor angles over motor_names"),
    "dtheta": ("rad/s", "motor velocities over motor_names"),
    "u": ("V", "motor input over motor_names"),
    "wrench": ("N, N m", "wrench on the platform (Fx, Fy, Fz, Mx, My, Mz)"),
    "zmp": ("m", "zero-moment point (x, y)"),
    "x": ("rad, rad/s", "full plant state (q, dq, theta_AE, dtheta_AE)"),
    "q_ref": ("rad", "reference q° at the same instants"),
    "theta_ref": ("rad", "reference theta° at the same instants"),
    "dtheta_ref": ("rad/s", "reference dtheta° at the same instants"),
    "u_ref": ("V", "reference u° at the same instants"),
    "zmp_ref": ("m", "reference ZMP° at the same instants"),
    "joint_names": ("", "order of q, dq, xi, load"),
    "motor_names": ("", "order of theta, dtheta, u"),
    "info_json": ("", "scalar results (JSON text): success, status, message, t_fail, "
                  "zmp_exit_time, fraction_outside, kind, wall_time, dt, substeps, "
                  "spectral_radius, initial_state, push, timings"),
}
SIMULATION_ARRAYS = ("t", "q", "dq", "xi", "load", "theta", "dtheta", "u", "wrench", "zmp")
SIMULATION_SCALARS = ("success", "status", "message", "t_fail", "zmp_exit_time",
                      "fraction_outside", "kind", "wall_time", "dt", "substeps",
                      "spectral_radius", "initial_state", "push", "timings",
                      # the MuJoCo plants (flexitraj.mujoco_plant)
                      "plant", "liftoff_time", "fell", "fall_time", "settle_time", "settle_residual",
                      "put_down_lift")

_LOCK = threading.Lock()
_COUNTER_LOCK = threading.Lock()
_COUNTER = [0]


class IncompleteRunError(FileNotFoundError):
    """The folder is not a (complete or failed) saved run: no ``meta.json``, or a
    temporary folder left by an interrupted save."""


# =========================================================================== JSON
def _jsonable(x: Any) -> Any:
    """Plain JSON data: numpy to Python, non-finite floats to strings."""
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        return _jsonable(x.item())
    if isinstance(x, bool) or x is None or isinstance(x, (int, str)):
        return x
    if isinstance(x, float):
        if math.isnan(x):
            return "NaN"
        if math.isinf(x):
            return "Infinity" if x > 0 else "-Infinity"
        return x
    if isinstance(x, Path):
        return str(x)
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return _jsonable({f.name: getattr(x, f.name) for f in dataclasses.fields(x)})
    return str(x)


def _num(x: Any) -> float | None:
    """Inverse of :func:`_jsonable` for one number (``None`` stays ``None``)."""
    if x is None:
        return None
    if isinstance(x, str):
        return {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}.get(x, math.nan)
    return float(x)


_SPECIAL = {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}


def _unjson(x: Any) -> Any:
    """Undo :func:`_jsonable` on numbers: ``"NaN"``, ``"Infinity"``, ``"-Infinity"``
    become floats again (recursively)."""
    if isinstance(x, dict):
        return {k: _unjson(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_unjson(v) for v in x]
    if isinstance(x, str) and x in _SPECIAL:
        return _SPECIAL[x]
    return x


def _dumps(data: Mapping) -> str:
    return json.dumps(_jsonable(data), indent=1, allow_nan=False, ensure_ascii=False) + "\n"


# =========================================================================== versions
_IPOPT_VERSION: list[str] = []


def ipopt_version() -> str:
    """Version of the IPOPT bundled with casadi, e.g. ``"3.14.19"``.

    casadi exposes none through its API: read it from the name of the bundled
    shared library (``libipopt.so.3.14.19``) or, failing that, from the banner
    string compiled into it (``"This is Ipopt version 3.14.19"``).
    Returns ``"unknown"`` when neither is found.
    """
    if _IPOPT_VERSION:
        return _IPOPT_VERSION[0]
    version = "unknown"
    try:
        import casadi
        libdir = Path(casadi.__file__).parent
        libs = sorted(glob.glob(str(libdir / "*ipopt*")))
        for lib in libs:
            m = re.search(r"ipopt[^/\\]*?\.(\d+\.\d+\.\d+)", Path(lib).name)
            if m and "casadi" not in Path(lib).name and "sipopt" not in Path(lib).name:
                version = m.group(1)
                break
        if version == "unknown":
            for lib in libs:
                name = Path(lib).name
                if "casadi" in name or "sipopt" in name or not re.search(r"\.(so|dylib|dll)", name):
                    continue
                data = Path(lib).read_bytes()
                m = re.search(rb"Ipopt version (\d+\.\d+\.\d+)", data)
                if m:
                    version = m.group(1).decode()
                    break
    except Exception:   # noqa: BLE001 -- a version string must never break a save
        pass
    _IPOPT_VERSION.append(version)
    return version


def versions() -> dict:
    """Versions of flexitraj, casadi, IPOPT, numpy, Python and the platform."""
    from . import __version__
    try:
        import casadi
        casadi_version = casadi.__version__
    except Exception:   # noqa: BLE001
        casadi_version = "unavailable"
    return {"flexitraj": __version__, "casadi": casadi_version,
            "ipopt": ipopt_version(), "ipopt_linear_solver": "mumps",
            "numpy": np.__version__, "python": platform.python_version(),
            "platform": platform.platform()}


# =========================================================================== names
_SAFE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.+=-]*$")


def _check_component(name: str, what: str) -> str:
    name = str(name)
    if not _SAFE.match(name) or name in (".", "..") or len(name) > 200:
        raise ValueError(f"{what} must be a plain folder name (letters, digits, _ . + = -, "
                         f"not starting with '.' or '-'), got {name!r}")
    return name


def run_folder(problem_name: str, run_name: str, root: str | os.PathLike = "results") -> Path:
    """``root/<problem_name>/<run_name>`` (both names checked to be plain folder names)."""
    return Path(root) / _check_component(problem_name, "problem name") / \
        _check_component(run_name, "run name")


def new_run_name(prefix: str = "run") -> str:
    """A fresh, unique run name ``<prefix>-YYYYmmdd-HHMMSS-<6 hex>``.

    The timestamp (local time) makes names sort chronologically; the hash of the
    time in ns, the process id, a counter and random bits makes them unique even
    when several are drawn in the same second by several processes.
    """
    prefix = re.sub(r"[^A-Za-z0-9_.+=-]", "_", str(prefix)).lstrip(".-")
    now = _dt.datetime.now()
    with _COUNTER_LOCK:
        _COUNTER[0] += 1
        count = _COUNTER[0]
    h = hashlib.sha1(f"{now.timestamp()!r}-{os.getpid()}-{count}-{secrets.token_hex(8)}"
                     .encode()).hexdigest()[:6]
    stamp = now.strftime("%Y%m%d-%H%M%S")
    return f"{prefix}-{stamp}-{h}" if prefix else f"{stamp}-{h}"


# =========================================================================== bundle
@dataclass
class Run:
    """What :func:`save` writes: any subset of a reference, a simulation, figures.

    Attributes
    ----------
    reference : Reference or SavedReference, optional
    simulation : Simulation-like, optional
        Anything with the attributes of :class:`flexitraj.simulate.Simulation`.
    figures : dict name -> matplotlib Figure, PNG bytes or path of a PNG file
    metrics : dict, optional
        Stored in ``meta.json``; when empty, :func:`save` computes
        ``tracking`` (reference + simulation) and ``reference`` (reference + problem)
        metrics with :mod:`flexitraj.analysis`.
    timings : dict, optional
        Wall times [s]; solver and simulator timings are added automatically.
    info : dict, optional
        Free JSON data (e.g. the command line that made the run).
    problem : Problem, optional
    """

    reference: Any = None
    simulation: Any = None
    figures: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    problem: Any = None


def _is_reference(obj) -> bool:
    return hasattr(obj, "sample") and hasattr(obj, "intervals") and hasattr(obj, "scheme")


def _is_simulation(obj) -> bool:
    return (not _is_reference(obj)) and all(hasattr(obj, a) for a in ("t", "q", "zmp"))


def _as_run(obj, problem) -> Run:
    if isinstance(obj, Run):
        run = dataclasses.replace(obj)
    elif isinstance(obj, RunRecord):
        run = Run(reference=obj.reference, simulation=obj.simulation,
                  figures={k: Path(v) for k, v in obj.figures.items()},
                  metrics=dict(obj.meta.get("metrics") or {}),
                  timings=dict(obj.meta.get("timings") or {}),
                  info=dict(obj.meta.get("info") or {}))
        if obj.meta.get("problem") and problem is None:
            run.problem = _SavedProblemRecord(obj.meta["problem"])
    elif isinstance(obj, Mapping):
        unknown = set(obj) - {f.name for f in dataclasses.fields(Run)}
        if unknown:
            raise TypeError(f"save: unknown keys {sorted(unknown)}; expected "
                            f"{[f.name for f in dataclasses.fields(Run)]}")
        run = Run(**obj)
    elif _is_reference(obj):
        run = Run(reference=obj)
    elif _is_simulation(obj):
        run = Run(simulation=obj)
    else:
        raise TypeError(f"save: cannot save a {type(obj).__name__}; expected a Reference, "
                        "a Simulation, a Run (or a dict with its fields) or a RunRecord")
    if problem is not None:
        run.problem = problem
    if run.problem is None and isinstance(run.reference, SavedReference) and \
            run.reference.problem_record:
        run.problem = _SavedProblemRecord(run.reference.problem_record)
    return run


# =========================================================================== problem copy
@dataclass
class _SavedProblemRecord:
    """The ``meta["problem"]`` of a loaded run, passed on when re-saving it."""

    record: dict


def _split_problem_text(problem) -> tuple[str, str, str]:
    """``(problem file text, robot file reference, robot file text)``.

    ``Problem.text`` is the problem file's text followed, when the robot is a
    separate file, by a newline and the robot file's text. The split is taken from
    the robot file on disk when it is still the same, else from the first newline
    at which both halves parse as the expected TOML.
    """
    text = problem.text or ""
    try:
        head = tomllib.loads(text)
        if isinstance(head.get("robot"), dict):
            return text, "", ""
    except tomllib.TOMLDecodeError:
        pass
    rfile = getattr(problem.robot, "file", "") or ""
    with contextlib.suppress(OSError, UnicodeDecodeError):
        rtext = Path(rfile).read_text(encoding="utf-8")
        if rtext and text.endswith("\n" + rtext):
            ptext = text[:len(text) - len(rtext) - 1]
            ref = tomllib.loads(ptext).get("robot")
            if isinstance(ref, str):
                return ptext, ref, rtext
    for m in re.finditer("\n", text):
        ptext, rtext = text[:m.start()], text[m.end():]
        try:
            ref = tomllib.loads(ptext).get("robot")
            if isinstance(ref, str) and isinstance(tomllib.loads(rtext).get("robot"), dict):
                return ptext, ref, rtext
        except tomllib.TOMLDecodeError:
            continue
    return text, "", ""


def _problem_record(problem) -> dict | None:
    if problem is None:
        return None
    if isinstance(problem, _SavedProblemRecord):
        return problem.record
    ptext, ref, rtext = _split_problem_text(problem)
    return {"name": problem.name, "file": problem.file, "sha256": problem.sha256,
            "text": problem.text, "overrides": [[k, v] for k, v in problem.overrides],
            "description": getattr(problem, "description", ""),
            "problem_text": ptext, "robot_file": ref, "robot_text": rtext}


class _Overrides(Mapping):
    """The saved ``(key, value)`` overrides, in order and with repeats (a Mapping
    whose ``items()`` is the saved list, so that the problem hash is reproduced)."""

    def __init__(self, items):
        self._items = list(items)

    def __getitem__(self, key):
        for k, v in reversed(self._items):
            if k == key:
                return v
        raise KeyError(key)

    def __iter__(self):
        return iter(dict(self._items))

    def __len__(self):
        return len(dict(self._items))

    def items(self):
        return list(self._items)


def problem_from_record(record: Mapping):
    """Re-load the :class:`flexitraj.Problem` of a saved run from its copied text.

    The problem file (and its robot file) are written to a private temporary
    folder with the same relative layout and read back with
    :func:`flexitraj.load_problem` and the saved overrides. Raises ``ValueError``
    when the record cannot be rebuilt (no copy of the text, an absolute robot path,
    or a hash that differs from the saved one).
    """
    from .description import load_problem
    if not record or not record.get("problem_text"):
        raise ValueError("the run holds no copy of the problem file")
    name = str(record.get("name") or "problem")
    if not _SAFE.match(name):
        name = "problem"
    ref = record.get("robot_file") or ""
    with tempfile.TemporaryDirectory(prefix="flexitraj-problem-") as tmp:
        tmp = Path(tmp).resolve()
        base = tmp
        if ref:
            rp = Path(ref)
            if rp.is_absolute() or "\0" in ref:
                raise ValueError(f"cannot rebuild a problem whose robot path is absolute: {ref!r}")
            for _ in range(sum(part == ".." for part in rp.parts)):
                base = base / "d"
        base.mkdir(parents=True, exist_ok=True)
        pfile = base / f"{name}.toml"
        pfile.write_text(record["problem_text"], encoding="utf-8")
        if ref:
            rfile = (base / ref).resolve()
            if tmp not in rfile.parents:
                raise ValueError(f"robot path {ref!r} leaves the problem's folder")
            rfile.parent.mkdir(parents=True, exist_ok=True)
            rfile.write_text(record.get("robot_text") or "", encoding="utf-8")
        overrides = _Overrides([(k, v) for k, v in (record.get("overrides") or [])])
        problem = load_problem(pfile, overrides=overrides)
    if record.get("sha256") and problem.sha256 != record["sha256"]:
        raise ValueError("the rebuilt problem's hash differs from the saved one "
                         f"({problem.sha256[:12]} != {record['sha256'][:12]})")
    return problem


# =========================================================================== arrays
def _str_array(values) -> np.ndarray:
    values = [str(v) for v in values]
    return np.array(values, dtype=f"<U{max([1] + [len(v) for v in values])}")


def _schema_array(schema: Mapping[str, tuple[str, str]], keys) -> np.ndarray:
    rows = [[k, schema.get(k, ("", "extra array"))[0], schema.get(k, ("", "extra array"))[1]]
            for k in keys]
    return _str_array(np.ravel(rows)).reshape(-1, 3) if rows else np.zeros((0, 3), "<U1")


def _frame_geometry(robot) -> dict:
    names = [j.name for j in robot.joints]
    pos = {nm: i for i, nm in enumerate(names)}
    parents = np.array([pos.get(j.parent, -1) for j in robot.joints], dtype=np.int64)
    pnames = [p.name for p in robot.points]
    pjoints = np.array([pos[p.joint] for p in robot.points], dtype=np.int64)
    return {"frame_names": _str_array(names), "frame_parents": parents,
            "point_names": _str_array(pnames), "point_joints": pjoints}


def reference_arrays(ref) -> tuple[dict, dict]:
    """The arrays of ``reference.npz`` and a JSON summary for ``meta.json``."""
    if isinstance(ref, SavedReference):
        arrays = dict(ref.arrays)
        return arrays, ref.summary()
    model = ref.model
    robot = model.robot
    arrays: dict[str, np.ndarray] = {
        "kind": np.array(str(ref.kind)), "status": np.array(str(ref.status)),
        "success": np.array(bool(ref.success)), "duration": np.array(float(ref.duration)),
        "scheme": np.array(str(ref.scheme)), "intervals": np.array(int(ref.intervals)),
        "elasticity_estimate": np.array(float(ref.elasticity_estimate)),
        "stats_json": np.array(_dumps(ref.stats or {})),
        "colloc_t": np.asarray(ref.t, float),
        "colloc_q": np.asarray(ref.q, float), "colloc_v": np.asarray(ref.v, float),
        "colloc_a": np.asarray(ref.a, float),
        "fine_t": np.asarray(ref.t_fine, float), "fine_xi": np.asarray(ref.xi_fine, float),
        "joint_names": _str_array(model.joint_names), "motor_names": _str_array(model.motor_names),
        "joint_types": _str_array(model.types),
        **_frame_geometry(robot),
        "frame_types": _str_array(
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
    if isinstance(sim, SavedSimulation):
        return dict(sim.arrays), sim.summary()
    arrays: dict[str, np.ndarray] = {}
    for k in SIMULATION_ARRAYS:
        v = getattr(sim, k, None)
        if v is not None:
            arrays[k] = np.asarray(v, dtype=float)
    # other numeric array attributes (time-first), saved as "extra"
    attrs = vars(sim) if hasattr(sim, "__dict__") else {}
    for k, v in attrs.items():
        if (k not in arrays and not k.startswith("_") and isinstance(v, np.ndarray)
                and v.dtype.kind in "biuf" and _SAFE.match(k)):
            arrays[k] = np.asarray(v)
    for k in ("joint_names", "motor_names"):
        v = getattr(sim, k, None)
        if v is not None:
            arrays[k] = _str_array(v)
    info = {k: getattr(sim, k) for k in SIMULATION_SCALARS if hasattr(sim, k)}
    arrays["info_json"] = np.array(_dumps(info))
    summary = dict(info)
    if "t" in arrays and arrays["t"].size:
        summary["t_end"] = float(arrays["t"][-1])
        summary["samples"] = int(arrays["t"].size)
    return arrays, summary


def _write_npz(path: Path, arrays: Mapping[str, np.ndarray], schema: Mapping) -> None:
    data = {k: np.asarray(v) for k, v in arrays.items() if k != "schema"}
    for k, v in data.items():
        if v.dtype.kind == "O":
            raise TypeError(f"{path.name}: array {k!r} has dtype object (would need pickle)")
    data["schema"] = _schema_array(schema, list(data))
    with open(path, "wb") as fh:
        np.savez(fh, **data)
        fh.flush()
        os.fsync(fh.fileno())


def _write_text(path: Path, text: str) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())


def _write_figure(path: Path, fig) -> None:
    if isinstance(fig, (bytes, bytearray)):
        data = bytes(fig)
        with open(path, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    elif isinstance(fig, (str, os.PathLike)):
        shutil.copyfile(fig, path)
    elif hasattr(fig, "savefig"):
        with open(path, "wb") as fh:
            fig.savefig(fh, format="png", dpi=getattr(fig, "dpi", 100))
            fh.flush()
            os.fsync(fh.fileno())
    else:
        raise TypeError(f"figure {path.stem!r}: expected a Figure, PNG bytes or a path, "
                        f"got {type(fig).__name__}")


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError, AttributeError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def figure_name(name: str) -> str:
    """A safe PNG file name for a figure key (``"fig07 theta"`` -> ``"fig07_theta.png"``)."""
    stem = re.sub(r"[^A-Za-z0-9_.+=-]", "_", str(name)).lstrip(".-") or "figure"
    return stem if stem.lower().endswith(".png") else stem + ".png"


# =========================================================================== swap
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Atomically exchange two paths (Linux ``renameat2``); False if unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    rc = fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    return rc == 0


def _publish(tmp: Path, folder: Path, force: bool) -> None:
    if not folder.exists():
        try:
            os.rename(tmp, folder)   # fails if someone else published a non-empty folder
            return
        except OSError:
            if not force:
                raise FileExistsError(f"run folder exists: {folder} (use force=True)") from None
    if not force:
        raise FileExistsError(f"run folder exists: {folder} (use force=True to replace it)")
    if _exchange(tmp, folder):
        shutil.rmtree(tmp, ignore_errors=True)   # tmp now holds the old run
        return
    old = folder.parent / f".{folder.name}.old-{os.getpid()}"
    if old.exists():
        shutil.rmtree(old)
    os.rename(folder, old)
    os.rename(tmp, folder)
    shutil.rmtree(old, ignore_errors=True)


# =========================================================================== save
def save(obj, folder: str | os.PathLike, *, problem=None, force: bool = False) -> Path:
    """Save a reference, a simulation, or a :class:`Run` bundle as a run folder.

    Parameters
    ----------
    obj : Reference, SavedReference, Simulation-like, Run, dict of Run fields, or RunRecord
    folder : path
        The run folder, e.g. ``run_folder(problem.name, new_run_name("compare"))``.
    problem : Problem, optional
        Recorded in ``meta.json`` (name, file, hash, a copy of the text) so that the
        reference can be rebuilt exactly on load.
    force : bool
        Replace an existing run folder (atomically). Without it an existing folder
        raises ``FileExistsError`` and is left untouched.

    Returns
    -------
    Path
        The run folder. Its ``meta.json`` has ``"status": "failed"`` (and a
        ``FAILED`` file exists) when any part of the run has ``success == False``.
    """
    folder = Path(folder)
    run = _as_run(obj, problem)
    name = folder.name
    if not name or name.startswith(".") or name in ("..",):
        raise ValueError(f"invalid run folder name {name!r}")
    if folder.exists() and not force:
        raise FileExistsError(f"run folder exists: {folder} (use force=True to replace it)")
    parent = folder.parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = parent / f".{name}.tmp-{os.getpid()}"
    with _LOCK:
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir()
        try:
            meta = _write_run(run, tmp, name)
            _fsync_dir(tmp)
            _publish(tmp, folder, force)
            _fsync_dir(parent)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    return folder


def _write_run(run: Run, tmp: Path, name: str) -> dict:
    from .analysis import reference_metrics, tracking_metrics
    failures: list[str] = []
    meta: dict[str, Any] = {"format": FORMAT, "format_version": FORMAT_VERSION,
                            "status": "failed", "run": name,
                            "created": _dt.datetime.now(_dt.timezone.utc).isoformat(
                                timespec="seconds"),
                            "problem": _problem_record(run.problem), "versions": versions()}
    files: dict[str, Any] = {}
    timings = dict(run.timings or {})
    solver: dict[str, Any] = {}
    if run.reference is not None:
        arrays, summary = reference_arrays(run.reference)
        _write_npz(tmp / "reference.npz", arrays, REFERENCE_SCHEMA)
        files["reference.npz"] = _file_entry(tmp / "reference.npz", arrays, REFERENCE_SCHEMA)
        meta["reference"] = summary
        solver["reference"] = summary.get("status")
        stats = summary.get("stats") or {}
        for k in ("model_build_time", "nlp_build_time", "solve_time"):
            if k in stats:
                timings.setdefault(f"reference_{k}", stats[k])
        if not summary.get("success", False):
            failures.append(f"reference: solver status {summary.get('status')!r}")
    if run.simulation is not None:
        arrays, summary = simulation_arrays(run.simulation)
        _write_npz(tmp / "simulation.npz", arrays, SIMULATION_SCHEMA)
        files["simulation.npz"] = _file_entry(tmp / "simulation.npz", arrays, SIMULATION_SCHEMA)
        meta["simulation"] = summary
        solver["simulation"] = summary.get("status")
        if summary.get("wall_time") is not None:
            timings.setdefault("simulation_wall_time", summary["wall_time"])
        if summary.get("success") is False:
            failures.append(f"simulation: {summary.get('status')!r} {summary.get('message') or ''}"
                            .strip())
    metrics = dict(run.metrics or {})
    if not metrics:
        metric_errors = {}
        if run.reference is not None and run.simulation is not None:
            try:
                metrics["tracking"] = tracking_metrics(run.reference, run.simulation)
            except Exception as exc:   # noqa: BLE001 -- recorded, never fatal for a save
                metric_errors["tracking"] = f"{type(exc).__name__}: {exc}"
        problem = run.problem
        if run.reference is not None and problem is not None and \
                not isinstance(problem, _SavedProblemRecord):
            try:
                metrics["reference"] = reference_metrics(run.reference, problem)
            except Exception as exc:   # noqa: BLE001
                metric_errors["reference"] = f"{type(exc).__name__}: {exc}"
        if metric_errors:
            metrics["errors"] = metric_errors
    figures = []
    if run.figures:
        (tmp / "figures").mkdir()
        for key, fig in run.figures.items():
            fname = figure_name(key)
            _write_figure(tmp / "figures" / fname, fig)
            figures.append(fname)
    status = "failed" if failures else "complete"
    meta.update({"status": status, "failures": failures, "solver_status": solver,
                 "timings": timings, "metrics": metrics, "files": files,
                 "figures": figures, "info": run.info or {}})
    if failures:
        _write_text(tmp / "FAILED", "\n".join(failures) + "\n")
    _write_text(tmp / "meta.json", _dumps(meta))   # last: its presence marks a finished write
    return meta


def _file_entry(path: Path, arrays: Mapping, schema: Mapping) -> dict:
    h = hashlib.sha256(path.read_bytes()).hexdigest()
    out = {}
    for k, v in arrays.items():
        v = np.asarray(v)
        unit, desc = schema.get(k, ("", "extra array"))
        out[k] = {"shape": list(v.shape), "dtype": v.dtype.str, "unit": unit, "description": desc}
    return {"sha256": h, "arrays": out}


# =========================================================================== load
def _read_npz(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


class _Frames:
    """``to_dict`` / ``to_frame`` over time-first arrays with column names."""

    def to_dict(self) -> dict[str, np.ndarray]:
        """Flat columns ``{"t": ..., "q.r_knee": ..., "zmp.x": ...}`` (1-D arrays)."""
        raise NotImplementedError

    def to_frame(self):
        """A pandas DataFrame of :meth:`to_dict` (units in ``df.attrs["units"]``).

        pandas is optional: raises ImportError with a hint when it is missing.
        """
        try:
            import pandas as pd
        except ImportError:   # pragma: no cover - depends on the environment
            raise ImportError("to_frame() needs pandas (pip install pandas); "
                              "to_dict() gives the same columns as numpy arrays") from None
        cols = self.to_dict()
        df = pd.DataFrame(cols)
        df.attrs["units"] = self._units(cols)
        return df

    @staticmethod
    def _columns(arrays: Mapping, schema: Mapping, names: Mapping[str, tuple]) -> dict:
        out = {"t": np.asarray(arrays["t"])}
        wrench = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
        for k in schema:
            if k == "t" or k not in arrays:
                continue
            a = np.asarray(arrays[k])
            if a.ndim != 2 or a.shape[0] != out["t"].shape[0] or a.dtype.kind not in "biuf":
                continue
            labels = (wrench if k == "wrench" else ("x", "y") if k == "zmp"
                      else names.get(k, tuple(str(i) for i in range(a.shape[1]))))
            if len(labels) != a.shape[1]:
                labels = tuple(str(i) for i in range(a.shape[1]))
            for i, lab in enumerate(labels):
                out[f"{k}.{lab}"] = a[:, i]
        return out

    def _units(self, cols) -> dict:
        schema = self._schema
        out = {}
        for c in cols:
            k = c.split(".", 1)[0]
            unit = schema.get(k, ("", ""))[0]
            if k == "wrench":
                unit = "N" if c.split(".", 1)[1].startswith("F") else "N m"
            out[c] = unit
        return out


@dataclass(frozen=True, eq=False)
class ModelParameters:
    """The model data of a saved reference (duck-compatible with the attributes of
    :class:`flexitraj.ElasticModel` that :mod:`flexitraj.analysis` uses)."""

    joint_names: tuple
    motor_names: tuple
    types: tuple
    stiffness: np.ndarray
    damping: np.ndarray
    q_rest: np.ndarray
    motor_I: np.ndarray
    motor_B: np.ndarray
    motor_S: np.ndarray
    index_AE: np.ndarray
    index_LE: np.ndarray
    index_AR: np.ndarray
    index_motor: np.ndarray
    motor_is_AE: np.ndarray
    frame_names: tuple
    frame_parents: np.ndarray
    point_names: tuple
    point_joints: np.ndarray
    force_point: str | None = None

    @property
    def n(self) -> int:
        return len(self.joint_names)

    @property
    def nu(self) -> int:
        return len(self.motor_names)

    @property
    def elastic_motor_names(self) -> tuple:
        return tuple(self.joint_names[i] for i in self.index_AE)


def _reference_module():
    """``flexitraj.reference`` (imported after ``flexitraj.ocp``, which it needs)."""
    from . import ocp  # noqa: F401 -- reference <-> ocp import order
    from . import reference
    return reference


def _names(a) -> tuple:
    return tuple(str(x) for x in np.atleast_1d(a)) if a is not None and np.size(a) else ()


class SavedReference(_Frames):
    """A reference loaded from ``reference.npz`` (see the module docstring for what
    is exact).

    Attributes mirror :class:`flexitraj.reference.Reference`: ``kind, status,
    success, duration, scheme, intervals, elasticity_estimate, stats, q, v, a``
    (collocation, n × n_points), ``t`` (collocation grid), ``t_fine, xi_fine``,
    ``joint_names, motor_names``; plus ``grid`` (the 1 ms resampling, a dict of the
    :data:`SAMPLE_SCHEMA` arrays), ``parameters`` (:class:`ModelParameters`),
    ``foot`` (:class:`flexitraj.Foot`) and ``arrays`` (everything in the file).
    """

    _schema = SAMPLE_SCHEMA

    def __init__(self, arrays: Mapping[str, np.ndarray], *, problem_record: Mapping | None = None,
                 summary: Mapping | None = None):
        from .description import Foot
        from .ocp.transcription import Collocation
        self.arrays = dict(arrays)
        a = self.arrays
        self.kind = str(a["kind"])
        self.status = str(a["status"])
        self.success = bool(a["success"])
        self.duration = float(a["duration"])
        self.scheme = str(a["scheme"])
        self.intervals = int(a["intervals"])
        self.elasticity_estimate = float(a["elasticity_estimate"])
        self.stats = _unjson(json.loads(str(a["stats_json"]))) if "stats_json" in a else {}
        self.q, self.v, self.a = a["colloc_q"], a["colloc_v"], a["colloc_a"]
        self.t_fine = a.get("fine_t", np.zeros(0))
        self.xi_fine = a.get("fine_xi", np.zeros((0, 0)))
        stride = 2 if self.scheme == "hermite-simpson" else 1
        self.colloc = Collocation(scheme=self.scheme, intervals=self.intervals,
                                  duration=self.duration,
                                  knots=np.asarray(a["colloc_t"], float)[::stride])
        self.joint_names = _names(a["joint_names"])
        self.motor_names = _names(a["motor_names"])
        types = _names(a["joint_types"])
        idx = {nm: i for i, nm in enumerate(self.joint_names)}
        self.parameters = ModelParameters(
            joint_names=self.joint_names, motor_names=self.motor_names, types=types,
            stiffness=a["model_stiffness"], damping=a["model_damping"], q_rest=a["model_q_rest"],
            motor_I=a["model_motor_I"], motor_B=a["model_motor_B"], motor_S=a["model_motor_S"],
            index_AE=np.array([i for i, t in enumerate(types) if t == "AE"], int),
            index_LE=np.array([i for i, t in enumerate(types) if t == "LE"], int),
            index_AR=np.array([i for i, t in enumerate(types) if t == "AR"], int),
            index_motor=np.array([idx[nm] for nm in self.motor_names], int),
            motor_is_AE=np.array([types[idx[nm]] == "AE" for nm in self.motor_names], bool),
            frame_names=_names(a["frame_names"]), frame_parents=np.asarray(a["frame_parents"]),
            point_names=_names(a["point_names"]), point_joints=np.asarray(a["point_joints"]),
            force_point=str(a.get("model_force_point", "")) or None)
        self.foot = Foot(center=np.asarray(a["foot_center"], float),
                         size=np.asarray(a["foot_size"], float))
        self.grid = {k: a[k] for k in SAMPLE_SCHEMA if k in a}
        self.problem_record = dict(problem_record) if problem_record else None
        self._summary = dict(summary or {})
        self._exact = None
        self._warned = False

    # ---------------------------------------------------------------- interface
    @property
    def t(self) -> np.ndarray:
        return self.colloc.t

    @property
    def frame_names(self) -> tuple:
        return self.parameters.frame_names

    @property
    def point_names(self) -> tuple:
        return self.parameters.point_names

    def summary(self) -> dict:
        out = dict(self._summary)
        out.update({"kind": self.kind, "status": self.status, "success": self.success,
                    "duration": self.duration, "scheme": self.scheme,
                    "intervals": self.intervals, "elasticity_estimate": self.elasticity_estimate,
                    "stats": self.stats, "joint_names": list(self.joint_names),
                    "motor_names": list(self.motor_names)})
        return out

    def link_motion(self, t):
        """``q, dq, ddq, jerk`` at times ``t`` (exact: the collocation interpolants)."""
        return self.colloc.sample(self.q, self.v, self.a, np.atleast_1d(np.asarray(t, float)))

    def _interp(self, key: str, t: np.ndarray) -> np.ndarray:
        tg = self.grid["t"]
        y = np.asarray(self.arrays[key], float)
        flat = y.reshape(y.shape[0], -1)
        tc = np.clip(t, tg[0], tg[-1])
        out = np.empty((t.size, flat.shape[1]))
        for j in range(flat.shape[1]):
            out[:, j] = np.interp(tc, tg, flat[:, j])
        return out.reshape((t.size,) + y.shape[1:])

    @property
    def can_rebuild(self) -> bool:
        """Whether the saved problem copy allows :meth:`exact`."""
        return bool(self.problem_record and self.problem_record.get("problem_text"))

    def _grid_index(self, t: np.ndarray) -> np.ndarray | None:
        """Indices of ``t`` in the 1 ms grid, or None unless every time is on it."""
        tg = self.grid["t"]
        k = np.clip(np.searchsorted(tg, t), 1, len(tg) - 1)
        k = np.where(np.abs(tg[k - 1] - t) <= np.abs(tg[k] - t), k - 1, k)
        ok = np.abs(tg[k] - t) <= 1e-9
        return k if ok.all() else None

    def sample(self, t, *, exact: bool | None = None):
        """Evaluate at times ``t`` [s]: a :class:`flexitraj.reference.ReferenceSample`.

        * Times on the saved 1 ms grid (within 1 ns): the saved values, which are
          those of the original reference.
        * Other times: the original reference's values computed again by the
          rebuilt reference (:meth:`exact`, built once, needs the problem copy);
          without a problem copy, or with ``exact=False``: ``q, dq, ddq`` exact
          (collocation interpolants) and the rest linearly interpolated on the grid
          (a RuntimeWarning says so: the motor side of an elastic reference has
          kinks at the collocation knots, so that is only approximate).

        Raises ``ValueError`` if the file holds no resampling (a reference whose
        sampling failed when it was saved, e.g. a failed elastic solve without its
        motor side).
        """
        ReferenceSample = _reference_module().ReferenceSample
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if "t" not in self.grid:
            raise ValueError("this saved reference has no 1 ms resampling "
                             f"({self._summary.get('resample_error', 'not saved')}); "
                             "exact() rebuilds the Reference from the problem copy")
        k = self._grid_index(t) if exact is not True else None
        if k is not None:
            return ReferenceSample(t=t, **{n: np.array(self.grid[n][k])
                                           for n in SAMPLE_SCHEMA if n != "t"})
        if exact is not False and self.can_rebuild:
            return self.exact().sample(t)
        if exact is None and not self._warned:
            import warnings
            warnings.warn("SavedReference.sample between the 1 ms grid points without a "
                          "problem copy: the motor side is linearly interpolated "
                          "(approximate)", RuntimeWarning, stacklevel=2)
            self._warned = True
        q, dq, ddq, _ = self.link_motion(t)
        rest = {n: self._interp(n, t) for n in SAMPLE_SCHEMA if n not in ("t", "q", "dq", "ddq")}
        return ReferenceSample(t=t, q=q, dq=dq, ddq=ddq, **rest)

    def frame_positions(self, t) -> np.ndarray:
        """Frame origins (m, n_frames, 3) [m] at times ``t`` (interpolated, 1 ms grid)."""
        return self._interp("frames_p", np.atleast_1d(np.asarray(t, float)))

    def point_positions(self, t) -> np.ndarray:
        """Named points (m, n_points, 3) [m] at times ``t`` (interpolated, 1 ms grid)."""
        return self._interp("points_p", np.atleast_1d(np.asarray(t, float)))

    def to_dict(self) -> dict[str, np.ndarray]:
        """The 1 ms resampling as flat columns (``q.<joint>``, ``u.<motor>``, ``zmp.x``...)."""
        names = {k: self.joint_names for k in ("q", "dq", "ddq", "xi", "load")}
        names.update({k: self.motor_names for k in ("theta", "dtheta", "ddtheta", "u")})
        return self._columns(self.grid, SAMPLE_SCHEMA, names)

    # ---------------------------------------------------------------- exact rebuild
    @property
    def problem(self):
        """The :class:`flexitraj.Problem` re-loaded from the saved copy of its text."""
        return problem_from_record(self.problem_record or {})

    def exact(self):
        """The :class:`flexitraj.reference.Reference` rebuilt exactly (cached).

        The robot of the saved problem text gets the saved model parameters (joint
        types, C, Bxi, rest angles, motors: the reference's model, e.g. the
        *estimated* elasticity) and the model is generated again; the reference is
        constructed from the saved collocation and motor-side arrays. Needs the
        problem copy (saved with ``save(..., problem=...)``); building the model
        takes as long as :func:`flexitraj.build_model`.
        """
        if self._exact is None:
            from dataclasses import replace as _replace
            from .description import Motor
            from .dynamics import build_model
            Reference = _reference_module().Reference
            robot = self.problem.robot
            a = self.arrays
            p = self.parameters
            frames = list(p.frame_names)
            if [j.name for j in robot.joints] != frames:
                raise ValueError("the saved problem's robot has other joints than the reference")
            ftypes = _names(a["frame_types"])
            fq = np.asarray(a["frame_q_locked"], float)
            jpos = {nm: i for i, nm in enumerate(p.joint_names)}
            mpos = {nm: i for i, nm in enumerate(p.motor_names)}
            joints = []
            for k, j in enumerate(robot.joints):
                kw = {"type": ftypes[k], "q_locked": float(fq[k])}
                if j.name in jpos:
                    i = jpos[j.name]
                    kw.update(stiffness=float(p.stiffness[i]), damping=float(p.damping[i]))
                if j.name in mpos:
                    i = mpos[j.name]
                    kw["motor"] = Motor(I=float(p.motor_I[i]), B=float(p.motor_B[i]),
                                        S=float(p.motor_S[i]))
                joints.append(_replace(j, **kw))
            model = build_model(robot.with_joints(joints), force_point=p.force_point)
            if tuple(model.joint_names) != p.joint_names or tuple(model.motor_names) != p.motor_names:
                raise ValueError("the rebuilt model's joints differ from the saved reference's")
            ref = Reference(kind=self.kind, status=self.status, success=self.success,
                            duration=self.duration, scheme=self.scheme,
                            intervals=self.intervals, model=model, q=np.array(self.q),
                            v=np.array(self.v), a=np.array(self.a),
                            t_fine=np.array(self.t_fine), xi_fine=np.array(self.xi_fine),
                            stats=dict(self.stats), elasticity_estimate=self.elasticity_estimate,
                            knots=self.colloc.knot_times)
            self._exact = ref
        return self._exact

    @property
    def model(self):
        """The reference's :class:`flexitraj.ElasticModel`, rebuilt (see :meth:`exact`)."""
        return self.exact().model

    def __repr__(self) -> str:
        return (f"SavedReference({self.kind!r}, status={self.status!r}, T={self.duration}, "
                f"{self.scheme} N={self.intervals}, n={len(self.joint_names)}, "
                f"nu={len(self.motor_names)})")


class SavedSimulation(_Frames):
    """A simulation loaded from ``simulation.npz``: the attributes of
    :class:`flexitraj.simulate.Simulation` (time-first arrays ``t, q, dq, xi, load``
    over ``joint_names``, ``theta, dtheta, u`` over ``motor_names``, ``wrench``,
    ``zmp``; scalars ``success, status, message, t_fail, zmp_exit_time,
    fraction_outside, kind, wall_time``) and ``arrays`` (everything in the file)."""

    _schema = SIMULATION_SCHEMA

    def __init__(self, arrays: Mapping[str, np.ndarray]):
        self.arrays = dict(arrays)
        a = self.arrays
        info = json.loads(str(a["info_json"])) if "info_json" in a else {}
        for k in ("t_fail", "zmp_exit_time", "fraction_outside", "wall_time"):
            if isinstance(info.get(k), str):
                info[k] = _num(info[k])
        self.info = info = _unjson(info)
        for k in SIMULATION_SCALARS:
            setattr(self, k, info.get(k))
        for k, v in a.items():
            if k in ("info_json", "schema", "joint_names", "motor_names"):
                continue
            setattr(self, k, v)
        self.joint_names = _names(a.get("joint_names"))
        self.motor_names = _names(a.get("motor_names"))

    def summary(self) -> dict:
        out = dict(self.info)
        if getattr(self, "t", None) is not None and np.size(self.t):
            out["t_end"] = float(self.t[-1])
            out["samples"] = int(np.size(self.t))
        return out

    def to_dict(self) -> dict[str, np.ndarray]:
        """Flat columns (``q.<joint>``, ``theta.<motor>``, ``wrench.Fz``, ``zmp.x``...)."""
        names = {k: self.joint_names for k in ("q", "dq", "xi", "load")}
        names.update({k: self.motor_names for k in ("theta", "dtheta", "u")})
        return self._columns(self.arrays, SIMULATION_SCHEMA, names)

    def __repr__(self) -> str:
        n = np.size(getattr(self, "t", ()))
        return f"SavedSimulation({self.kind!r}, status={self.status!r}, samples={n})"


@dataclass
class RunRecord:
    """A loaded run folder.

    Attributes
    ----------
    folder : Path
    meta : dict
        ``meta.json``.
    reference : SavedReference or Reference or None
    simulation : SavedSimulation or None
    figures : dict name -> Path of the PNG
    """

    folder: Path
    meta: dict
    reference: Any = None
    simulation: Any = None
    figures: dict = field(default_factory=dict)

    @property
    def status(self) -> str:
        return self.meta.get("status", "unknown")

    @property
    def complete(self) -> bool:
        return self.status == "complete" and not (self.folder / "FAILED").exists()

    @property
    def metrics(self) -> dict:
        return self.meta.get("metrics") or {}

    @property
    def problem(self):
        """The problem re-loaded from the saved copy of its text."""
        return problem_from_record(self.meta.get("problem") or {})

    def to_run(self) -> Run:
        """A :class:`Run` with this record's parts (figures as paths, metrics, timings,
        info, problem copy), e.g. to add figures and save it again::

            run = rec.to_run(); run.figures.update(new_figs); save(run, folder, force=True)
        """
        return _as_run(self, None)

    def to_frame(self, which: str = "simulation"):
        """pandas DataFrame of the simulation (default) or of the reference's 1 ms
        resampling (``which="reference"``); needs pandas."""
        obj = {"simulation": self.simulation, "reference": self.reference}[which]
        if obj is None:
            raise ValueError(f"this run has no {which}")
        if not hasattr(obj, "to_frame"):
            raise TypeError(f"the {which} has no to_frame()")
        return obj.to_frame()


def is_complete(folder: str | os.PathLike) -> bool:
    """Whether ``folder`` is a complete run: visible name, ``meta.json`` with
    ``"status": "complete"``, no ``FAILED`` marker."""
    folder = Path(folder)
    if folder.name.startswith(".") or (folder / "FAILED").exists():
        return False
    try:
        meta = json.loads((folder / "meta.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return meta.get("format") == FORMAT and meta.get("status") == "complete"


def load(folder: str | os.PathLike, *, exact: bool = False) -> RunRecord:
    """Load a run folder written by :func:`save`.

    Parameters
    ----------
    folder : path
    exact : bool
        Rebuild the reference as a true :class:`flexitraj.reference.Reference`
        (needs the problem copy; builds the model). Default: a
        :class:`SavedReference` (no casadi work).

    Raises
    ------
    IncompleteRunError
        No ``meta.json`` (an interrupted save) or a temporary folder.
    ValueError
        ``meta.json`` is not a flexitraj run.
    """
    folder = Path(folder)
    if re.match(r"^\..*\.(tmp|old)-\d+$", folder.name):
        raise IncompleteRunError(f"{folder} is the temporary folder of an unfinished save")
    meta_path = folder / "meta.json"
    if not meta_path.is_file():
        raise IncompleteRunError(f"{folder} is not a finished run (no meta.json)")
    meta = json.loads(meta_path.read_text(encoding="utf-8"))
    if meta.get("format") != FORMAT:
        raise ValueError(f"{meta_path} is not a flexitraj run (format {meta.get('format')!r})")
    if int(meta.get("format_version", 0)) > FORMAT_VERSION:
        raise ValueError(f"{meta_path}: format version {meta.get('format_version')} is newer "
                         f"than this flexitraj reads ({FORMAT_VERSION})")
    rec = RunRecord(folder=folder, meta=meta)
    if (folder / "reference.npz").is_file():
        rec.reference = SavedReference(_read_npz(folder / "reference.npz"),
                                       problem_record=meta.get("problem"),
                                       summary=meta.get("reference"))
        if exact:
            rec.reference = rec.reference.exact()
    if (folder / "simulation.npz").is_file():
        rec.simulation = SavedSimulation(_read_npz(folder / "simulation.npz"))
    figdir = folder / "figures"
    if figdir.is_dir():
        rec.figures = {p.stem: p for p in sorted(figdir.glob("*.png"))}
    return rec


def clean_stale(parent: str | os.PathLike) -> list[Path]:
    """Tidy up after interrupted saves in ``parent`` whose process is no longer alive.

    ``.<run>.tmp-<pid>`` folders (unfinished writes) are removed. A
    ``.<run>.old-<pid>`` folder (a replaced run parked during a non-atomic
    ``force=True`` swap) is renamed back to ``<run>`` when that folder is missing,
    else removed. Returns the paths removed or restored."""
    removed = []
    parent = Path(parent)
    if not parent.is_dir():
        return removed
    for p in parent.iterdir():
        m = re.match(r"^\..*\.(tmp|old)-(\d+)$", p.name)
        if not m or not p.is_dir():
            continue
        pid = int(m.group(2))
        if pid == os.getpid():
            continue
        try:
            os.kill(pid, 0)
            alive = True
        except ProcessLookupError:
            alive = False
        except PermissionError:
            alive = True
        if alive:
            continue
        target = parent / re.sub(r"\.(tmp|old)-\d+$", "", p.name)[1:]
        if m.group(1) == "old" and not target.exists():
            os.rename(p, target)
        else:
            shutil.rmtree(p, ignore_errors=True)
        removed.append(p)
    return removed
