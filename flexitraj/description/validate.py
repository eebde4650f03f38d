"""Validating a description: checked TOML tables -> :class:`Robot`, :class:`Problem`.

Owns the meaning of every field of a robot and a problem file (DESIGN §2): joints
and their overrides, motors, inertias, limits, points, the foot, the task, the
transcription, the reference and simulation options; and the two entry points
:func:`load_robot` and :func:`load_problem` (``ft.load_robot``, ``ft.load_problem``). Reading the files is :mod:`flexitraj.description.tables`'s;
the dataclasses are :mod:`flexitraj.description.types`'s.
"""
from __future__ import annotations

import copy
import dataclasses
import hashlib
import warnings
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from flexitraj.description.types import (Walk, CONTROL_LAWS, DEFAULT_GRAVITY, DEFAULT_MOTOR, Control, Motor, Point, Problem, ReferenceOptions, Robot,
    SimulationOptions, INITIAL_GUESSES, SOLVER_NAMES, SolverOptions, Task, Transcription, Weights)
from flexitraj.description.tables import _frozen_array
from flexitraj.errors import ProblemError, ProblemWarning
from flexitraj.description.fields import (_foot, _motor, _JointOverride, _joint, read_points)
from flexitraj.description.tables import (_Table, _check_number, _check_override_key, _freeze,
    _from_override, _hint, _identifier, parse_override, _parse_toml, _read_text, _read_toml,
    _set_dotted, _show)



#: the fields of ``[[robot.joints]]`` that a problem's ``[joints.NAME]`` cannot override
ROBOT_ONLY_FIELDS = ("name", "parent", "dh", "origin", "mass", "com", "inertia")


def _apply_joint_overrides(joints_raw: list, overrides: _Table,
                           robot_file: str) -> tuple[list, dict[int, _JointOverride]]:
    """Merge ``[joints.NAME]`` tables of a problem file into the robot's joint dicts.

    Returns the joint dicts and, per index of an overridden joint, which of its
    fields the problem file set (so that their errors are reported there).
    """
    allowed = ("type", "stiffness", "damping", "motor", "q_locked", "limits")
    by_name: dict[str, int] = {}
    for i, j in enumerate(joints_raw):
        if isinstance(j, dict) and isinstance(j.get("name"), str):
            by_name[j["name"]] = i
    blamed: dict[int, _JointOverride] = {}
    for name in list(overrides.data):
        overrides.used.add(name)
        if name not in by_name:
            raise overrides.err(name, f"override of an unknown joint{_hint(name, by_name)} "
                                      f"of robot {robot_file}")
        sub = overrides.sub(name)
        target = joints_raw[by_name[name]]
        set_fields: dict[str, frozenset | None] = {}
        for key in sub.data:
            if key in ROBOT_ONLY_FIELDS:    # a field of the joint, not of a problem
                raise sub.err(key, f"cannot override this field: it is the robot's (set it "
                                   f"in [[robot.joints]]); a problem sets only "
                                   f"{', '.join(allowed)}")
            if key not in allowed:          # a typo: said as for a file's unknown key
                raise sub.err(key, f"unknown key{_hint(key, allowed)}; allowed: "
                                   f"{', '.join(allowed)}")
            val = sub.data[key]
            if isinstance(val, dict) and isinstance(target.get(key), dict):
                merged = dict(target[key])
                merged.update(val)
                set_fields[key] = frozenset(val)
                val = merged
            else:
                set_fields[key] = None
            target[key] = val
        blamed[by_name[name]] = _JointOverride(file=overrides.file, name=name, fields=set_fields)
    return joints_raw, blamed


def _robot(data: dict, file: str, table: str = "robot",
           overrides: _Table | None = None, robot_file_for_msgs: str | None = None,
           notes: list | None = None) -> Robot:
    """Validate a ``[robot]`` table of ``file``.

    ``overrides`` is the ``[joints]`` table of a problem file: its
    ``[joints.NAME]`` tables are merged into the joints first, and errors in the
    fields they set are reported in the problem file (``overrides.file``). ``notes``
    receives the joints' notes (see :func:`~flexitraj.description.fields._joint`).
    """
    t = _Table(data, file, table)
    name = _identifier(t, "name")
    description = t.str("description", "")
    gravity = t.vec("gravity", 3, default=DEFAULT_GRAVITY)
    mt = t.sub("motor")
    default_motor = _motor(mt, Motor(**DEFAULT_MOTOR))
    joints_raw = t.raw("joints")
    if not isinstance(joints_raw, list) or not joints_raw:
        raise t.err("joints", "expected a non-empty array of tables [[robot.joints]]")
    blamed: dict[int, _JointOverride] = {}
    if overrides is not None:
        joints_raw, blamed = _apply_joint_overrides(joints_raw, overrides,
                                                    robot_file_for_msgs or file)
    joints = []
    seen: dict[str, int] = {}
    for i, jd in enumerate(joints_raw):
        jt = _Table(jd, file, f"{table}.joints[{i}]")
        j = _joint(jt, default_motor, blamed.get(i), notes)
        if j.name == "ground":
            raise jt.err("name", "'ground' is reserved for the immobile platform")
        if j.name in seen:
            raise jt.err("name", f"duplicate joint name {j.name!r} (also joints[{seen[j.name]}])")
        seen[j.name] = i
        joints.append(j)
    names = set(seen)
    for i, j in enumerate(joints):
        if j.parent != "ground" and j.parent not in names:
            extra = _hint(j.parent, sorted(names | {"ground"}))
            raise ProblemError(f"unknown parent {j.parent!r}{extra}", file=file,
                               table=f"{table}.joints[{i}]", field="parent")
    parent_of = {j.name: j.parent for j in joints}
    for i, j in enumerate(joints):
        chain, cur = [j.name], j.parent
        while cur != "ground":
            if cur in chain:
                raise ProblemError(f"the joint tree has a cycle: {' -> '.join(chain + [cur])}",
                                   file=file, table=f"{table}.joints[{i}]", field="parent")
            chain.append(cur)
            cur = parent_of[cur]
    points = [Point(name=pname, joint=pj, xyz=xyz)
              for pname, pj, xyz in read_points(t.raw("points", []), t, table, "joint", names)]
    foot = _foot(t.sub("foot"))
    t.finish()
    if sum(j.mass for j in joints) <= 0.0:
        raise t.err("joints", "the robot has no mass")
    return Robot(name=name, gravity=gravity, joints=tuple(joints), points=tuple(points),
                 foot=foot, description=description, file=file)


def load_robot(path: str | Path) -> Robot:
    """Load and validate a robot file (a TOML file with a ``[robot]`` table).

    A ``[robot]`` table with ``urdf = ...`` reads that URDF (:mod:`flexitraj.description.urdf_robot`;
    its joints then take their types from ``default_type``: a problem file's ``[joints]``
    table sets them per joint).
    """
    path = Path(path)
    data, _ = _read_toml(path)
    t = _Table(data, str(path), "")
    rt = t.raw("robot")
    if rt is None:
        raise ProblemError("missing table [robot]", file=str(path), table="robot")
    t.finish()
    if isinstance(rt, dict) and "urdf" in rt:          # a URDF robot (flexitraj.description.urdf_robot)
        from flexitraj.description.urdf_robot import robot_from_table
        return robot_from_table(rt, str(path), joints=None)[0]
    return _robot(rt, str(path))



def load_problem(path: str | Path, *, overrides: Sequence[str] | Mapping[str, Any] = ()) -> Problem:
    """Load and validate a problem file.

    Parameters
    ----------
    path : str or Path
        A TOML problem file: it holds a ``[robot]`` table or names a robot file
        with ``robot = "robots/NAME.toml"`` (relative to the problem file). A
        ``[robot]`` table with ``urdf = ...`` reads a URDF (:mod:`flexitraj.description.urdf_robot`);
        ``[joints.NAME]`` then names URDF joints.
    overrides : sequence of "key=value" strings, or mapping, optional
        Field overrides applied before validation, e.g.
        ``["reference.elasticity_estimate=0.8", "joints.r_knee.stiffness=1e4"]``.
        Values are TOML literals (never evaluated as code).

    Returns
    -------
    Problem
        Frozen, validated.

    Raises
    ------
    ProblemError
        Naming the file, table and field of the first problem found. Errors of
        an override name the problem file and the override (``--set KEY``).
    """
    path = Path(path)
    file = str(path)
    data, text = _read_toml(path)
    if isinstance(overrides, Mapping):
        label = "override"
        items = [(_check_override_key(k, file, label), copy.deepcopy(v))
                 for k, v in overrides.items()]
    else:
        label = "--set"
        if isinstance(overrides, str):          # a single "key=value"
            overrides = [overrides]
        items = [parse_override(s, file) for s in overrides]
    data = copy.deepcopy(data)
    for k, v in items:
        _set_dotted(data, k, v, file, label)
    keys = [k for k, _ in items]
    notes: list = []
    try:
        problem = _problem(path, data, text, items, notes)
    except ProblemError as exc:
        raise _from_override(exc, file, keys, label) from None
    undamped = []
    for kind, name, err in notes:
        err = _from_override(err, file, keys, label)
        if kind == "unused":
            warnings.warn(str(err), ProblemWarning, stacklevel=2)
        else:
            undamped.append((name, err.reason, err.file, err.table, err.field))
    if undamped:
        problem = dataclasses.replace(problem, undamped=tuple(undamped))
    return problem


def check_elastic_reference(problem: Problem) -> None:
    """Refuse an elastic reference of ``problem`` when an AE joint has no damping.

    The model, a rigid reference and the simulation are defined for an undamped spring
    (``Bxi = 0``); an elastic reference is not: its motor side integrates
    ``Bxi dxi + C xi = -P°``. Called by :func:`flexitraj.synthesize` (and the command
    line, before any work) for ``reference="elastic"``.

    Raises
    ------
    ProblemError
        Naming the file and the field where the joint's damping (or type) is set.
    """
    from flexitraj.description.fields import UNDAMPED_REASON
    bad = [j for j in problem.robot.joints if j.type == "AE" and not j.damping > 0.0]
    if not bad:
        return
    where = {row[0]: row[1:] for row in problem.undamped}
    j = bad[0]
    if j.name in where:
        reason, file, table, field = where[j.name]
        raise ProblemError(reason, file=file, table=table, field=field)
    raise ProblemError(UNDAMPED_REASON.format(damping=repr(j.damping)),
                       file=problem.file or None, table=f"joints.{j.name}", field="damping")


#: at most this many control periods over a task (a simulation stores every sample)
MAX_CONTROL_PERIODS = 1.0e6


def _control_law(ct: "_Table", robot, dt: float, gains: dict) -> Control:
    """The law fields of ``[control]`` (``law``, ``kt``, ``lqr_q``, ``lqr_r``,
    ``zmp_gain``, ``zmp_joints``); see :class:`Control` for units and defaults."""
    n_motors = len(robot.motor_names)
    law = ct.str("law", "pd", choices=CONTROL_LAWS)
    v = ct.raw("kt", -0.2)
    if isinstance(v, list):
        kt = np.array(ct.vec("kt", n_motors), float)
    else:
        kt = np.full(n_motors, _check_number(v, ct.err, "kt"))
    types = {j.name: j.type for j in robot.joints}
    kt[[types[nm] != "AE" for nm in robot.motor_names]] = 0.0     # no spring, no torque
    lqr_q = ct.vec("lqr_q", 4, default=(3.0e4, 1.0e-2, 1.0e5, 0.1), lo=0.0)
    lqr_r = ct.num("lqr_r", 1.0, lo=0.0, lo_open=True)
    lqr_zmp = ct.num("lqr_zmp", 1.0e3, lo=0.0)
    zmp_gain = ct.num("zmp_gain", 0.1, lo=0.0)
    zj = ct.raw("zmp_joints", None)
    if zj is None:
        zmp_joints = ()
    else:
        if not (isinstance(zj, list) and all(isinstance(x, str) for x in zj) and zj):
            raise ct.err("zmp_joints", f"expected a list of motor joint names, got {_show(zj)}")
        for nm in zj:
            if nm not in robot.motor_names:
                raise ct.err("zmp_joints", f"{nm!r} is not a motor joint (AE or AR)"
                                           f"{_hint(nm, robot.motor_names)}")
        zmp_joints = tuple(zj)
    return Control(dt=dt, kp=gains["kp"], kv=gains["kv"], law=law, kt=_frozen_array(kt),
                   lqr_q=tuple(float(x) for x in lqr_q), lqr_r=float(lqr_r),
                   lqr_zmp=float(lqr_zmp),
                   zmp_gain=float(zmp_gain), zmp_joints=zmp_joints)


def _problem(path: Path, data: dict, text: str, items: list[tuple[str, Any]],
             notes: list | None = None) -> Problem:
    file = str(path)
    t = _Table(data, file, "")
    robot_ref = t.raw("robot")
    joint_ovr = t.sub("joints")
    robot_text = ""
    robot_hashed = ""               # the URDF of a [robot] urdf = ... table (hash only)
    if isinstance(robot_ref, str):
        rpath = (path.parent / robot_ref)
        try:
            robot_text = _read_text(rpath)
        except ProblemError as exc:         # reported where the file is named
            raise t.err("robot", f"cannot load robot file {robot_ref!r}: {exc.reason}") from None
        rdata = _parse_toml(robot_text, rpath)   # syntax errors: in the robot file
        rt = _Table(rdata, str(rpath), "")
        inner = rt.raw("robot")
        if inner is None:
            raise ProblemError("missing table [robot]", file=str(rpath), table="robot")
        rt.finish()
        # robot-level overrides from --set robot.xxx are not supported when the robot is a file
        if isinstance(inner, dict) and "urdf" in inner:
            from flexitraj.description.urdf_robot import robot_from_table
            robot, robot_hashed = robot_from_table(inner, str(rpath), joints=joint_ovr)
        else:
            robot = _robot(copy.deepcopy(inner), str(rpath), overrides=joint_ovr,
                           robot_file_for_msgs=str(rpath), notes=notes)
            if joint_ovr is not None:
                joint_ovr.finish()
    elif isinstance(robot_ref, dict) and "urdf" in robot_ref:
        from flexitraj.description.urdf_robot import robot_from_table  # the URDF reader imports this module
        robot, urdf_text = robot_from_table(robot_ref, file, joints=joint_ovr)
        robot_hashed = urdf_text
    elif isinstance(robot_ref, dict):
        robot = _robot(robot_ref, file, overrides=joint_ovr, notes=notes)
        if joint_ovr is not None:
            joint_ovr.finish()
    elif robot_ref is None:
        raise t.err("robot", "missing: a [robot] table or robot = \"robots/NAME.toml\"")
    else:
        raise t.err("robot", f"expected a table or a file name, got {_show(robot_ref)}")
    description = t.str("description", "")
    n_motors = len(robot.motor_names)

    ct = t.sub("control")
    ct = ct if ct is not None else _Table({}, file, "control")
    dt = ct.num("dt", 0.001, lo=0.0, lo_open=True)
    gains = {}
    for key, default in (("kp", 300.0), ("kv", 35.0)):
        v = ct.raw(key, default)
        if isinstance(v, list):
            arr = ct.vec(key, n_motors, lo=0.0)
        else:
            arr = _frozen_array(np.full(n_motors, _check_number(v, ct.err, key, lo=0.0)))
        gains[key] = arr
    control = _control_law(ct, robot, dt, gains)
    ct.finish()

    task = None
    tt = t.sub("task")
    if tt is not None:
        task = _task(tt, robot)
        if dt >= task.duration:
            raise ProblemError(f"control period dt = {dt} must be shorter than the task duration "
                               f"{task.duration}", file=file, table="control", field="dt")
        if task.duration / dt > MAX_CONTROL_PERIODS:     # the simulation holds every sample
            raise ProblemError(
                f"control period dt = {dt:g} s gives {task.duration / dt:.3g} control periods "
                f"over the {task.duration:g} s task; at most {MAX_CONTROL_PERIODS:.0e} "
                f"(dt >= {task.duration / MAX_CONTROL_PERIODS:.3g} s)",
                file=file, table="control", field="dt")

    tr = t.sub("transcription")
    tr = tr if tr is not None else _Table({}, file, "transcription")
    transcription = Transcription(
        scheme=tr.str("scheme", "hermite-simpson", choices=("hermite-simpson", "trapezoidal")),
        intervals=int(tr.num("intervals", 25, lo=2, integer=True)),
        end_refinement=tr.num("end_refinement", 1.0, lo=1.0, hi=100.0))
    tr.finish()

    sv = t.sub("solver")
    sv = sv if sv is not None else _Table({}, file, "solver")
    solver = SolverOptions(name=sv.str("name", "ipopt", choices=SOLVER_NAMES),
                           initial_guess=sv.str("initial_guess", "coarse",
                                                choices=INITIAL_GUESSES))
    sv.finish()
    if solver.name == "fatrop" and transcription.scheme != "hermite-simpson":
        raise ProblemError("FATROP needs the stage-wise transcription, which exists for the "
                           "hermite-simpson scheme only", file=file, table="solver", field="name")

    rf = t.sub("reference")
    rf = rf if rf is not None else _Table({}, file, "reference")
    reference = ReferenceOptions(
        elasticity_estimate=rf.num("elasticity_estimate", 1.0, lo=0.0, lo_open=True),
        estimate_joints=_estimate_joints(rf, robot))
    rf.finish()

    from flexitraj.description.platform import read_platform
    platform = read_platform(t.sub("platform"), path.parent,
                             task.duration if task is not None else None)
    on_deck = platform.moving or platform.elastic
    if on_deck and (task is None or task.kind != "halfstep"):
        raise ProblemError(f"{'an' if platform.elastic else 'a'} {platform.kind} platform is "
                           "supported for a half step only",
                           file=file, table="platform", field="kind")
    if on_deck and solver.name != "ipopt":
        raise ProblemError(f"{'an' if platform.elastic else 'a'} {platform.kind} platform is "
                           "solved with IPOPT only", file=file,
                           table="solver", field="name")
    if platform.elastic:        # (no robot joint is named platform_<axis>: reserved)
        from flexitraj.description.platform import with_support
        robot = with_support(robot, platform)

    st = t.sub("simulation")
    st = st if st is not None else _Table({}, file, "simulation")
    simulation = SimulationOptions(
        initial_state=st.str("initial_state", "equilibrium", choices=("equilibrium", "reference")),
        dtheta0=st.vec("dtheta0", n_motors, default=None),
        ddtheta0=st.vec("ddtheta0", n_motors, default=None),
        friction=st.num("friction", 1.0, lo=0.0))
    st.finish()
    t.finish()

    h = hashlib.sha256(text.encode())
    h.update(robot_text.encode())
    if robot_hashed:
        h.update(robot_hashed.encode())
    h.update(repr(items).encode())
    if platform.samples is not None:
        h.update(np.ascontiguousarray(platform.samples).tobytes())
    return Problem(name=path.stem, file=file, robot=robot, control=control, task=task,
                   transcription=transcription, reference=reference, simulation=simulation,
                   description=description, text=text + ("\n" + robot_text if robot_text else ""),
                   sha256=h.hexdigest(), overrides=_freeze(items), solver=solver,
                   platform=platform)


def _estimate_joints(rf: _Table, robot: Robot) -> tuple[tuple[str, float, float], ...]:
    """``[reference] estimate_joints = { NAME = { stiffness = C, damping = Bxi } }``: the
    estimate of these elastic joints' springs, by value."""
    et = rf.sub("estimate_joints")
    if et is None:
        return ()
    types = {j.name: j.type for j in robot.joints}
    out = []
    for name in list(et.data):
        if name not in types:
            raise et.err(name, f"unknown joint{_hint(name, types)}")
        if types[name] not in ("AE", "LE"):
            raise et.err(name, f"not an elastic joint (type {types[name]}): only AE and LE "
                               "joints have a spring to estimate")
        jt = et.sub(name)
        if jt is None:
            raise et.err(name, "expected a table { stiffness = C, damping = Bxi }")
        C = jt.num("stiffness", lo=0.0, lo_open=True)
        B = jt.num("damping", lo=0.0)
        jt.finish()
        out.append((name, float(C), float(B)))
    return tuple(out)


TRUNK_FRAME = "trunk_x"
"""Default ``[task] trunk_frame`` (the reference humanoid's trunk body)."""


TASK_KINDS = ("halfstep", "walk")


def _point_name(tt: _Table, robot: Robot, key: str, default: str) -> str:
    name = tt.str(key, default)
    names = [p.name for p in robot.points]
    if name not in names:
        raise tt.err(key, f"unknown point {name!r}{_hint(name, names)}")
    return name


_SIDES = (("l_", "r_"), ("left_", "right_"), ("_left_", "_right_"), ("_l_", "_r_"))


def derived_pairs(names: Sequence[str]) -> tuple[tuple[str, str], ...]:
    """Left/right joint pairs by name: ``l_X``/``r_X``, ``left_X``/``right_X`` or
    ``X_left_Y``/``X_right_Y``."""
    out, have = [], set(names)
    for nm in names:
        for lft, rgt in _SIDES:
            infix = lft.startswith("_")
            if (infix and lft in nm) or nm.startswith(lft):
                other = nm.replace(lft, rgt, 1)
                if other in have:
                    out.append((nm, other))
                    break
    return tuple(out)


def _walk(tt: _Table, robot: Robot) -> Walk:
    d = Walk()
    steps = tt.num("steps", d.steps, lo=1)
    if steps != int(steps):
        raise tt.err("steps", f"expected a whole number of steps, got {steps}")
    steps = int(steps)
    length = tt.num("step_length", d.step_length)
    width = tt.raw("step_width", None)
    if width is not None:
        width = _check_number(width, tt.err, "step_width", lo=0.0, lo_open=True)
    footsteps = tt.raw("footsteps", None)
    if footsteps is not None:
        ok = (isinstance(footsteps, list) and len(footsteps) == steps and all(
            isinstance(f, list) and len(f) == 2 and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in f)
            for f in footsteps))
        if not ok:
            raise tt.err("footsteps", f"expected {steps} footsteps [x, y] (one per step), "
                         f"got {_show(footsteps)}")
        footsteps = _frozen_array(np.array(footsteps, float))
    first = tt.str("first_swing", d.first_swing, choices=("left", "right"))
    ss = tt.num("single_support", d.single_support, lo=0.0, lo_open=True)
    ds = tt.num("double_support", d.double_support, lo=0.0)
    ds0 = tt.num("start_double_support", d.start_double_support, lo=0.0, lo_open=True)
    ds1 = tt.num("end_double_support", d.end_double_support, lo=0.0, lo_open=True)
    if ds == 0.0 and steps > 1:
        raise tt.err("double_support", "a walk of more than one step needs a double support "
                     "> 0 (the swing foot lands at rest on the ground)")
    left = _point_name(tt, robot, "left_sole", d.left_sole)
    right = _point_name(tt, robot, "right_sole", d.right_sole)
    if left == right:
        raise tt.err("right_sole", f"the two soles are the same point {left!r}")
    mu = tt.num("friction", d.friction, lo=0.0, lo_open=True)
    fmin = tt.num("min_normal_force", d.min_normal_force, lo=0.0, hi=0.5)
    wrate = tt.num("wrench_rate", d.wrench_rate, lo=0.0)
    periodic = tt.raw("periodic", d.periodic)
    if not isinstance(periodic, bool):
        raise tt.err("periodic", f"expected true or false, got {_show(periodic)}")
    moving = robot.joint_names
    pairs_raw = tt.raw("pairs", None)
    if pairs_raw is None:
        pairs = derived_pairs(moving)
    else:
        if not (isinstance(pairs_raw, list) and all(
                isinstance(pr, list) and len(pr) == 2 and all(isinstance(x, str) for x in pr)
                for pr in pairs_raw)):
            raise tt.err("pairs", f"expected [[left joint, right joint], ...], got "
                         f"{_show(pairs_raw)}")
        pairs = tuple((a, b) for a, b in pairs_raw)
    flip_raw = tt.raw("flip", None)
    if flip_raw is None:        # from the robot's geometry, when the gait is planned
        flip = None
    else:
        if not (isinstance(flip_raw, list) and all(isinstance(x, str) for x in flip_raw)):
            raise tt.err("flip", f"expected a list of joint names, got {_show(flip_raw)}")
        flip = tuple(flip_raw)
    if periodic:
        seen = set()
        for a, b in pairs:
            for nm in (a, b):
                if nm not in moving:
                    raise tt.err("pairs", f"{nm!r} is not a moving joint of the robot"
                                 f"{_hint(nm, moving)}")
                if nm in seen:
                    raise tt.err("pairs", f"{nm!r} is in two pairs")
                seen.add(nm)
            if a == b:
                raise tt.err("pairs", f"{a!r} is paired with itself")
        for nm in flip or ():
            if nm not in moving:
                raise tt.err("flip", f"{nm!r} is not a moving joint of the robot"
                             f"{_hint(nm, moving)}")
        for a, b in pairs if flip is not None else ():
            if (a in flip) != (b in flip):
                raise tt.err("flip", f"the pair ({a!r}, {b!r}) has one joint flipped and not "
                             "the other")
        if steps != 1:
            raise tt.err("steps", "a periodic gait is one step (and its double support): "
                         f"set steps = 1, got {steps}")
        if ds == 0.0:
            raise tt.err("double_support", "a periodic gait needs a double support > 0 (the "
                         "swing foot lands in it)")
    return Walk(steps=steps, step_length=length, step_width=width, footsteps=footsteps,
                first_swing=first, single_support=ss, double_support=ds,
                start_double_support=ds0, end_double_support=ds1, left_sole=left,
                right_sole=right, friction=mu, min_normal_force=fmin, wrench_rate=wrate,
                periodic=periodic, pairs=pairs, flip=flip)


def _task(tt: _Table, robot: Robot) -> Task:
    d = Task()
    kind = tt.str("kind", "halfstep", choices=TASK_KINDS)
    walk = None
    if kind == "walk":
        walk = _walk(tt, robot)
        if walk.periodic:
            duration = walk.single_support + walk.double_support
        elif walk.double_support == 0.0:
            duration = walk.single_support
        else:
            duration = (walk.steps * walk.single_support + (walk.steps - 1) * walk.double_support
                        + walk.start_double_support + walk.end_double_support)
        swing_point, start, end = d.swing_point, d.start, d.end
    else:
        duration = tt.num("duration", d.duration, lo=0.0, lo_open=True)
        swing_point = _point_name(tt, robot, "swing_point", d.swing_point)
        start = tt.vec("start", 3, default=d.start)
        end = tt.vec("end", 3, default=d.end)
    clearance = tt.num("clearance", d.clearance, lo=0.0)
    lane = tt.raw("lane_y_min", d.lane_y_min)
    if lane is not None:
        lane = _check_number(lane, tt.err, "lane_y_min")
    half_width = tt.raw("lane_half_width", d.lane_half_width)
    if half_width is False:                   # TOML has no null: false switches it off
        half_width = None
    if half_width is not None:
        half_width = _check_number(half_width, tt.err, "lane_half_width", lo=0.0, lo_open=True)
    tilt = tt.raw("swing_tilt_max", d.swing_tilt_max)
    if tilt is not None:
        tilt = _check_number(tilt, tt.err, "swing_tilt_max", lo=0.0)
    zmp_target = tt.vec("zmp_target", 2, default=d.zmp_target)
    zmp_margin = tt.num("zmp_margin", d.zmp_margin, lo=0.0)
    lo, hi = robot.foot.bounds(zmp_margin)
    if np.any(hi - lo <= 0.0):
        raise tt.err("zmp_margin", f"margin {zmp_margin} leaves no support area in the "
                     f"{robot.foot.size.tolist()} m foot")
    torque_limit = tt.num("torque_limit", d.torque_limit, lo=0.0, lo_open=True)
    wt = tt.sub("weights")
    weights = dict(d.weights)
    if wt is not None:
        for k in list(weights):
            weights[k] = wt.num(k, weights[k], lo=0.0)
        wt.finish()
    weights = Weights(**weights)
    n = len(robot.joint_names)
    q_start = tt.vec("q_start", n, default=None)
    q_end = tt.vec("q_end", n, default=None)
    trunk_tilt = tt.raw("trunk_tilt_max", d.trunk_tilt_max)
    if trunk_tilt is False:                   # TOML has no null: false switches it off
        trunk_tilt = None
    if trunk_tilt is not None:
        trunk_tilt = _check_number(trunk_tilt, tt.err, "trunk_tilt_max", lo=0.0)
    frames = [j.name for j in robot.joints]
    if "trunk_frame" in tt.data:
        trunk_frame = tt.str("trunk_frame", "")
        if trunk_frame not in frames:
            raise tt.err("trunk_frame", f"unknown frame {trunk_frame!r}"
                         f"{_hint(trunk_frame, frames)}")
    else:                 # default: the humanoid's trunk, if the robot has one
        trunk_frame = TRUNK_FRAME if TRUNK_FRAME in frames else None
    if trunk_frame is None:
        trunk_tilt = None
    vlim = tt.raw("voltage_limit", d.voltage_limit)
    if vlim is not None:
        vlim = _check_number(vlim, tt.err, "voltage_limit", lo=0.0)
    swing_lift = tt.num("swing_lift", d.swing_lift, lo=0.0, hi=1.0)
    tt.finish()
    return Task(kind=kind, duration=duration, swing_point=swing_point, start=start, end=end,
                clearance=clearance, lane_y_min=lane, lane_half_width=half_width,
                swing_tilt_max=tilt,
                zmp_target=zmp_target, zmp_margin=zmp_margin, torque_limit=torque_limit,
                weights=weights, q_start=q_start, q_end=q_end, trunk_frame=trunk_frame,
                trunk_tilt_max=trunk_tilt, voltage_limit=vlim, swing_lift=swing_lift,
                walk=walk)

