"""Robot and problem description files (DESIGN §2, §3): validation and immutability.

(a) ``tests/data/bad/*.toml`` is a corpus of malformed files; ``EXPECTED.toml`` says,
    per file, which message fragment and which field the :class:`ft.ProblemError` must
    carry. Every file must raise a ProblemError (and nothing else), on one line,
    formatted ``FILE: table.field: reason``.
(b) The valid problem files in ``problems/`` load; joint attributes, immutability,
    ``--set``-style overrides (TOML literals, never code) and ``[joints.NAME]``
    overrides behave as documented.
(c) A hypothesis fuzz test mutates a valid robot + problem pair: every outcome is a
    loaded Problem or a ProblemError, never another exception.
"""
from __future__ import annotations

import copy
import dataclasses
import json
import math
import os
import tomllib
import warnings
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import flexitraj as ft
from flexitraj.description.validate import check_elastic_reference
from flexitraj.errors import printable

from paths import BAD, PROBLEMS, ROOT
HALFSTEP13 = PROBLEMS / "halfstep13.toml"
ROBOT_OK = BAD / "_robot_ok.toml"
PROBLEM_OK = BAD / "_problem_ok.toml"

EXPECTED = tomllib.loads((BAD / "EXPECTED.toml").read_text(encoding="utf-8"))
PROBLEM_TABLES = {"control", "task", "transcription", "reference", "simulation", "joints"}


def _corpus() -> list[str]:
    return sorted(p.name for p in BAD.glob("*.toml")
                  if not p.name.startswith("_") and p.name != "EXPECTED.toml")


def _location(err: ft.ProblemError) -> str:
    return ".".join(x for x in (err.table, err.field) if x)


def _loader_for(path: Path, entry: dict):
    """load_robot for a robot file (a [robot] table and nothing of a problem), else
    load_problem; EXPECTED's ``loader`` decides for files that do not parse."""
    kind = entry.get("loader")
    if kind is None:
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except Exception:                      # unparsable: the name says what it is
            kind = "robot" if path.name.startswith("robot") else "problem"
        else:
            is_robot = isinstance(data.get("robot"), dict) and not (PROBLEM_TABLES & set(data))
            kind = "robot" if is_robot else "problem"
    return {"robot": ft.load_robot, "problem": ft.load_problem}[kind]


def _check_format(err: ft.ProblemError) -> str:
    msg = str(err)
    assert len(msg.splitlines()) == 1, f"message is not one line: {msg!r}"
    assert msg.isprintable(), f"message has non-printable characters: {msg!r}"
    assert type(err) is ft.ProblemError
    loc = _location(err)
    parts = [p for p in (err.file, loc) if p]
    # the attributes are kept as given; the message shows them with non-printables escaped
    assert msg == ": ".join(printable(p) for p in parts + [err.reason]), msg
    return msg


# ============================================================================ (a) corpus
def test_corpus_is_complete():
    files = _corpus()
    assert len(files) >= 45
    assert set(files) == set(EXPECTED), (
        f"files without an EXPECTED entry: {sorted(set(files) - set(EXPECTED))}; "
        f"entries without a file: {sorted(set(EXPECTED) - set(files))}")
    for name, entry in EXPECTED.items():
        assert set(entry) <= {"fragment", "field", "loader", "file", "check", "warning"}, name
        assert entry["fragment"], name
        assert entry.get("check", "elastic_reference") == "elastic_reference", name


def test_corpus_helpers_are_valid():
    ft.load_robot(ROBOT_OK)
    ft.load_problem(PROBLEM_OK)


def _warning_of(path: Path, entry: dict) -> str:
    """A file that loads with a ProblemWarning: its one message."""
    load = _loader_for(path, entry)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        load(path)
    msgs = [str(w.message) for w in caught if issubclass(w.category, ft.ProblemWarning)]
    assert len(msgs) == 1, msgs
    assert len(msgs[0].splitlines()) == 1 and msgs[0].isprintable(), msgs
    return msgs[0]


@pytest.mark.parametrize("name", _corpus())
def test_bad_file(name):
    entry = EXPECTED[name]
    path = BAD / name
    load = _loader_for(path, entry)
    if entry.get("warning"):
        msg = _warning_of(path, entry)
        assert entry.get("file", name) in msg and entry["field"] in msg, msg
        assert entry["fragment"] in msg, f"{entry['fragment']!r} not in {msg!r}"
        return
    if entry.get("check"):          # loads; refused for an elastic reference
        problem = load(path)
        with pytest.raises(ft.ProblemError) as info:
            check_elastic_reference(problem)
    else:
        with pytest.raises(ft.ProblemError) as info:
            load(path)
    err = info.value
    msg = _check_format(err)
    want_file = entry.get("file", name)
    assert err.file is not None and Path(err.file).name == want_file, msg
    assert want_file in msg
    if entry["field"]:
        assert entry["field"] in _location(err), f"field {entry['field']!r} not in {msg!r}"
        assert entry["field"] in msg
    else:
        assert err.field is None, msg
    assert entry["fragment"] in msg, f"{entry['fragment']!r} not in {msg!r}"


@pytest.mark.filterwarnings("ignore::flexitraj.errors.ProblemWarning")
def test_messages_print_plain_numbers():
    bad = []
    for name in _corpus():
        try:
            _loader_for(BAD / name, EXPECTED[name])(BAD / name)
        except ft.ProblemError as err:
            if "np.float64" in str(err) or "array(" in str(err):
                bad.append(str(err))
        except Exception:
            pass                        # other exceptions are test_bad_file's business
    assert not bad, bad


def test_problem_error_is_a_value_error():
    with pytest.raises(ValueError):
        ft.load_robot(BAD / "robot_negative_mass.toml")


def test_missing_file_is_a_problem_error(tmp_path):
    with pytest.raises(ft.ProblemError, match="not found"):
        ft.load_problem(tmp_path / "nope.toml")
    with pytest.raises(ft.ProblemError, match="not found"):
        ft.load_robot(tmp_path / "nope.toml")


# ============================================================================ (b) valid files
def _problem_files() -> list[str]:
    return sorted(p.name for p in PROBLEMS.glob("*.toml"))


def _robot_files() -> list[str]:
    return sorted(p.name for p in (PROBLEMS / "robots").glob("*.toml"))


@pytest.fixture(scope="module")
def halfstep13():
    if not HALFSTEP13.exists():
        pytest.skip("problems/halfstep13.toml is absent")
    return ft.load_problem(HALFSTEP13)


def _check_robot(robot: ft.Robot):
    names = [j.name for j in robot.joints]
    assert len(set(names)) == len(names)
    assert isinstance(robot.joints, tuple) and isinstance(robot.points, tuple)
    assert robot.gravity.shape == (3,)
    assert robot.total_mass > 0.0
    for j in robot.joints:
        assert isinstance(j, ft.Joint)
        assert j.parent == "ground" or j.parent in names
        assert j.type in ("AE", "LE", "AR", "LR")
        for v in (j.dh.alpha, j.dh.l, j.dh.d, j.dh.theta0, j.stiffness, j.damping,
                  j.q_locked, j.motor.I, j.motor.B, j.motor.S, j.mass):
            assert isinstance(v, float) and math.isfinite(v)
        assert j.origin.shape == (4, 4)
        np.testing.assert_allclose(j.origin[3], [0, 0, 0, 1])
        R = j.origin[:3, :3]
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        assert j.com.shape == (3,)
        assert j.inertia.shape == (3, 3)
        np.testing.assert_array_equal(j.inertia, j.inertia.T)
        if j.mass > 0:
            assert np.all(np.linalg.eigvalsh(j.inertia) > 0)
        else:
            assert not np.any(j.inertia)
        assert j.motor.I > 0 and j.motor.B >= 0 and j.motor.S > 0
        assert j.mass >= 0
        if j.elastic:
            assert j.stiffness > 0 and j.damping >= 0
        for lim in (j.limits.q, j.limits.dq, j.limits.u):
            assert lim is None or (isinstance(lim, tuple) and lim[0] < lim[1])
        for a in (j.origin, j.com, j.inertia):
            assert not a.flags.writeable
    assert robot.joint_names == tuple(j.name for j in robot.joints if j.type != "LR")
    assert robot.motor_names == tuple(j.name for j in robot.joints if j.type in ("AE", "AR"))
    for p in robot.points:
        assert p.joint == "ground" or p.joint in names
        assert p.xyz.shape == (3,)
    assert robot.foot.size.shape == (2,) and np.all(robot.foot.size > 0)


@pytest.mark.parametrize("name", _robot_files() or ["<none>"])
def test_robot_files_load(name):
    if name == "<none>":
        pytest.skip("no robot file in problems/robots")
    _check_robot(ft.load_robot(PROBLEMS / "robots" / name))


@pytest.mark.parametrize("name", _problem_files() or ["<none>"])
def test_problem_files_load(name):
    if name == "<none>":
        pytest.skip("no problem file in problems/")
    p = ft.load_problem(PROBLEMS / name)
    assert isinstance(p, ft.Problem)
    assert p.name == Path(name).stem
    assert len(p.sha256) == 64
    _check_robot(p.robot)
    n_motors = len(p.robot.motor_names)
    assert p.control.dt > 0
    assert p.control.kp.shape == (n_motors,) and p.control.kv.shape == (n_motors,)
    if p.task is not None:
        assert p.control.dt < p.task.duration
        assert p.task.swing_point in {pt.name for pt in p.robot.points}
    _check_joint_overrides(PROBLEMS / name, p)


def test_halfstep13_joint_attributes(halfstep13):
    robot = halfstep13.robot
    _check_robot(robot)
    # DESIGN §8: the seed's example types of the 13 joints that remain (1-3 LR)
    by_type = {t: {j.name for j in robot.joints if j.type == t} for t in ("AE", "LE", "AR", "LR")}
    assert by_type["AE"] == {"r_knee", "r_hip_y", "r_hip_x", "l_hip_x", "l_ankle_y", "l_ankle_x"}
    assert by_type["AR"] == {"r_ankle_x", "r_ankle_y", "l_hip_y", "l_knee"}
    assert {"sole_z", "sole_x", "sole_y"} <= by_type["LR"]
    assert len(robot.joint_names) == 10 and len(robot.motor_names) == 10
    for j in robot.joints:
        if j.type == "AE":
            assert j.stiffness > 0 and j.damping > 0
    assert halfstep13.control.dt == pytest.approx(1e-3)
    assert halfstep13.task is not None and halfstep13.task.duration == pytest.approx(0.75)


def test_halfstep13_immutable(halfstep13):
    p = halfstep13
    j = p.robot.joints[0]
    for obj, attr, value in ((p, "robot", None), (p.robot, "joints", ()), (j, "mass", 1.0),
                             (j, "type", "AR"), (j.dh, "l", 1.0), (j.motor, "I", 1.0),
                             (p.control, "dt", 0.1), (p.reference, "elasticity_estimate", 2.0),
                             (p.transcription, "intervals", 3), (p.robot.foot, "size", None)):
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(obj, attr, value)
    arrays = [j.origin, j.com, j.inertia, p.robot.gravity, p.robot.foot.center,
              p.robot.foot.size, p.control.kp, p.control.kv]
    arrays += [pt.xyz for pt in p.robot.points]
    if p.task is not None:
        arrays += [p.task.start, p.task.end, p.task.zmp_target]
    for a in arrays:
        assert not a.flags.writeable
        with pytest.raises(ValueError):
            a.flat[0] = 123.0
    assert isinstance(p.robot.joints, tuple)


def test_task_weights_immutable():
    p = ft.load_problem(PROBLEM_OK)
    with pytest.raises(TypeError):
        p.task.weights["zmp"] = 0.0


def test_halfstep13_overrides(halfstep13):
    ovr = ["joints.r_knee.stiffness=1e4", "reference.elasticity_estimate=0.8"]
    p = ft.load_problem(HALFSTEP13, overrides=ovr)
    assert p.robot.joint("r_knee").stiffness == 1e4
    assert p.reference.elasticity_estimate == 0.8
    assert halfstep13.robot.joint("r_knee").stiffness != 1e4
    assert p.sha256 != halfstep13.sha256
    assert ft.load_problem(HALFSTEP13, overrides=ovr).sha256 == p.sha256
    assert ft.load_problem(HALFSTEP13).sha256 == halfstep13.sha256
    other = ft.load_problem(HALFSTEP13, overrides=["reference.elasticity_estimate=0.9"])
    assert other.sha256 not in (p.sha256, halfstep13.sha256)
    # other joints untouched
    for a, b in zip(p.robot.joints, halfstep13.robot.joints):
        if a.name != "r_knee":
            assert (a.type, a.stiffness, a.damping) == (b.type, b.stiffness, b.damping)


def test_overrides_on_corpus_problem():
    base = ft.load_problem(PROBLEM_OK)
    p = ft.load_problem(PROBLEM_OK, overrides=[
        "joints.hip.stiffness=5e3", "joints.toe.type=\"AR\"", "transcription.intervals=30",
        "transcription.scheme=trapezoidal", "control.kp=[100.0, 200.0, 300.0]",
        "control.kv=30",
        "task.duration=0.8", "joints.knee.motor={ I = 0.05 }"])
    assert p.robot.joint("hip").stiffness == 5e3
    assert p.robot.joint("toe").type == "AR"
    assert p.transcription.intervals == 30 and isinstance(p.transcription.intervals, int)
    assert p.transcription.scheme == "trapezoidal"          # a bare word is a string
    assert p.control.kp.tolist() == [100.0, 200.0, 300.0]   # 3 motors now (toe is AR)
    assert p.control.kv.tolist() == [30.0, 30.0, 30.0]
    assert p.task.duration == 0.8
    assert p.robot.joint("knee").motor.I == 0.05
    assert p.robot.joint("knee").motor.B == base.robot.joint("knee").motor.B   # merged
    assert p.sha256 != base.sha256
    # the mapping form is equivalent
    q = ft.load_problem(PROBLEM_OK, overrides={"joints.hip.stiffness": 5e3})
    assert q.robot.joint("hip").stiffness == 5e3 and q.sha256 != base.sha256


def test_override_errors_are_problem_errors():
    with pytest.raises(ft.ProblemError, match="stiffness"):
        ft.load_problem(PROBLEM_OK, overrides=["joints.hip.stiffness=-1"])
    with pytest.raises(ft.ProblemError, match="unknown joint"):
        ft.load_problem(PROBLEM_OK, overrides=["joints.nope.stiffness=1"])
    with pytest.raises(ft.ProblemError, match="key=value"):
        ft.load_problem(PROBLEM_OK, overrides=["transcription.intervals"])
    with pytest.raises(ft.ProblemError, match="dotted key"):
        ft.load_problem(PROBLEM_OK, overrides=["task..duration=1"])
    with pytest.raises(ft.ProblemError, match="intervals"):
        ft.load_problem(PROBLEM_OK, overrides=["transcription.intervals=2.5"])
    with pytest.raises(ft.ProblemError, match="finite"):
        ft.load_problem(PROBLEM_OK, overrides=["task.duration=nan"])


@pytest.mark.parametrize("digits", [400, 5000])
def test_set_huge_integer_is_a_problem_error(digits):
    with pytest.raises(ft.ProblemError) as info:
        ft.load_problem(PROBLEM_OK, overrides=["transcription.intervals=" + "9" * digits])
    msg = _check_format(info.value)
    assert Path(info.value.file).name == PROBLEM_OK.name
    assert "transcription.intervals" in msg and "digits" in msg
    assert len(msg) < 300                       # the number itself is not printed


def test_huge_integers_in_numeric_fields(tmp_path):
    for value in ("1" + "0" * 400, "-1" + "0" * 400):
        (tmp_path / "r.toml").write_text(
            ROBOT_OK.read_text(encoding="utf-8").replace("mass = 3.0", f"mass = {value}"))
        with pytest.raises(ft.ProblemError, match="finite") as info:
            ft.load_robot(tmp_path / "r.toml")
        assert _location(info.value) == "robot.joints[0].mass"
    # the mapping form accepts any Python int, also beyond the 4300-digit limit of str()
    for key in ("task.weights.zmp", "description", "joints.hip.stiffness"):
        with pytest.raises(ft.ProblemError) as info:
            ft.load_problem(PROBLEM_OK, overrides={key: 10 ** 5000})
        assert key in _check_format(info.value)


def test_set_errors_name_the_problem_file():
    cases = {"robot.name=x": "--set robot.name: ", "transcription": "--set: ",
             "task..duration=1": "--set: ", "control.dt.x=1": "--set control.dt.x: ",
             "task.duration=1\nother = 2": "--set task.duration: "}
    for item, loc in cases.items():
        with pytest.raises(ft.ProblemError) as info:
            ft.load_problem(PROBLEM_OK, overrides=[item])
        msg = _check_format(info.value)
        assert msg.startswith(f"{PROBLEM_OK}: {loc}"), msg
        assert msg.count("--set") == 1, msg                 # no "--set.x: --set x: ..."
    # an invalid value set by --set is reported at its field, and says where it came from
    with pytest.raises(ft.ProblemError) as info:
        ft.load_problem(PROBLEM_OK, overrides=["joints.knee.motor={ I = -1.0 }"])
    assert str(info.value) == (f"{PROBLEM_OK}: joints.knee.motor.I: expected a number > 0, "
                               "got -1.0 (value from --set joints.knee.motor)")


def test_problem_overrides_are_immutable():
    p = ft.load_problem(PROBLEM_OK, overrides=[
        "control.kp=[100.0, 200.0]", "joints.knee.motor={ I = 0.05, B = 0.03 }",
        "joints.knee.limits={ q = [-1.0, 1.0] }",
        "task.duration=0.8"])
    assert p.overrides == (("control.kp", (100.0, 200.0)),
                           ("joints.knee.motor", (("I", 0.05), ("B", 0.03))),
                           ("joints.knee.limits", (("q", (-1.0, 1.0)),)),
                           ("task.duration", 0.8))
    hash(p.overrides)                                       # hashable: nothing mutable inside
    q = ft.load_problem(PROBLEM_OK, overrides={"control.kp": [100.0, 200.0]})
    assert q.overrides == (("control.kp", (100.0, 200.0)),)


def test_task_weights_mapping_copy_replace():
    p = ft.load_problem(PROBLEM_OK)
    w = p.task.weights
    assert w["zmp"] == 1.0e3 and w["torque"] == 1.0e-4          # from the file
    assert w["velocity"] == 1.0e-3 and w["acceleration"] == 1.0e-4   # defaults
    assert dict(w) == {"zmp": 1.0e3, "torque": 1.0e-4, "velocity": 1.0e-3,
                       "acceleration": 1.0e-4, "jerk": 1.0e-6, "snap": 1.0e-9,
                       "crackle": 1.0e-10, "zmp_rate": 1.0, "voltage": 1.0e-3,
                       "voltage_rate": 1.0e-6, "posture": 10.0}
    with pytest.raises(KeyError):
        w["nope"]
    with pytest.raises(dataclasses.FrozenInstanceError):
        w.zmp = 0.0
    t2 = copy.deepcopy(p.task)
    assert t2.weights == w
    t3 = dataclasses.replace(p.task, weights={**w, "zmp": 5.0})
    assert t3.weights["zmp"] == 5.0 and p.task.weights["zmp"] == 1.0e3
    with pytest.raises(TypeError):
        t3.weights["zmp"] = 0.0
    assert ft.Task().weights["zmp"] == 1.0e3


def test_task_trunk_and_voltage_fields(tmp_path):
    """trunk_frame defaults to the humanoid's trunk (and to no bound on a robot without
    one); an unknown frame and a negative bound are errors naming the field."""
    p = ft.load_problem(PROBLEMS / "halfstep13.toml")
    assert p.task.trunk_frame == "trunk_x" and p.task.trunk_tilt_max == 0.1
    assert p.task.voltage_limit is None
    ok = ft.load_problem(PROBLEM_OK)                     # a robot without trunk_x
    assert ok.task.trunk_frame is None and ok.task.trunk_tilt_max is None
    q = ft.load_problem(PROBLEMS / "halfstep13.toml",
                        overrides=["task.trunk_tilt_max=false", "task.voltage_limit=3.0"])
    assert q.task.trunk_tilt_max is None and q.task.voltage_limit == 3.0
    for ovr, field in (('task.trunk_frame="torso"', "trunk_frame"),
                       ("task.trunk_tilt_max=-0.1", "trunk_tilt_max"),
                       ("task.voltage_limit=-1.0", "voltage_limit")):
        with pytest.raises(ft.ProblemError) as info:
            ft.load_problem(PROBLEMS / "halfstep13.toml", overrides=[ovr])
        assert info.value.field == field, (ovr, str(info.value))


def test_task_lane_half_width(tmp_path):
    """[task] lane_half_width defaults to 0.03 m for every problem file that does not set
    it; false switches it off; zero, a negative number, a string or true is an error
    naming the file and the field."""
    assert ft.Task().lane_half_width == 0.03
    for name in ("halfstep13", "halfstep13_rigid", "halfstep13_soft",
                 "halfstep13_compliant", "talos_halfstep"):
        assert ft.load_problem(PROBLEMS / f"{name}.toml").task.lane_half_width == 0.03, name
    p13 = PROBLEMS / "halfstep13.toml"
    off = ft.load_problem(p13, overrides=["task.lane_half_width=false"])
    assert off.task.lane_half_width is None
    assert ft.load_problem(p13, overrides=["task.lane_half_width=1"]).task.lane_half_width == 1.0
    for value in ("0", "-0.01", '"wide"', "true", "inf"):
        with pytest.raises(ft.ProblemError) as info:
            ft.load_problem(p13, overrides=[f"task.lane_half_width={value}"])
        msg = str(info.value)
        assert info.value.field == "lane_half_width", (value, msg)
        assert "halfstep13.toml" in msg and "task.lane_half_width" in msg and "\n" not in msg


def test_override_errors_blame_the_right_file(tmp_path):
    """[joints.NAME] errors are in the problem file; the robot's own errors stay there."""
    robot = ROBOT_OK.read_text(encoding="utf-8").replace(
        "motor = { I = 0.03 }", "motor = { I = 0.03, S = -1.0 }")
    (tmp_path / "r.toml").write_text(robot, encoding="utf-8")
    problem = PROBLEM_OK.read_text(encoding="utf-8").replace('"_robot_ok.toml"', '"r.toml"')
    (tmp_path / "p.toml").write_text(problem, encoding="utf-8")
    # knee's motor.S is wrong in the robot file; the problem only overrides motor.I
    with pytest.raises(ft.ProblemError) as info:
        ft.load_problem(tmp_path / "p.toml", overrides=["joints.knee.motor={ I = 0.05 }"])
    assert (Path(info.value.file).name, _location(info.value)) == ("r.toml",
                                                                   "robot.joints[1].motor.S")
    # an override of motor.S is blamed on the problem file
    with pytest.raises(ft.ProblemError) as info:
        ft.load_problem(PROBLEM_OK, overrides=["joints.knee.motor={ S = -1.0 }"])
    assert (info.value.file, _location(info.value)) == (str(PROBLEM_OK), "joints.knee.motor.S")
    # a locked angle outside overridden limits: the problem file
    with pytest.raises(ft.ProblemError, match="outside limits.q") as info:
        ft.load_problem(PROBLEM_OK, overrides=["joints.toe.limits={ q = [0.2, 0.3] }"])
    assert (info.value.file, _location(info.value)) == (str(PROBLEM_OK), "joints.toe.q_locked")
    # the same joint with a non-overridden bad field: still the robot file
    (tmp_path / "r.toml").write_text(robot.replace("motor = { I = 0.03, S = -1.0 }",
                                                   "motor = { I = 0.03 }\nmass_ = 1.0"))
    with pytest.raises(ft.ProblemError, match="unknown key") as info:
        ft.load_problem(tmp_path / "p.toml")
    assert Path(info.value.file).name == "r.toml"
    assert _location(info.value) == "robot.joints[1].mass_"
    # a syntax error inside the robot file is reported in the robot file
    (tmp_path / "r.toml").write_text("[robot\n", encoding="utf-8")
    with pytest.raises(ft.ProblemError, match="invalid TOML") as info:
        ft.load_problem(tmp_path / "p.toml")
    assert Path(info.value.file).name == "r.toml"


def test_inline_robot_override_errors(tmp_path):
    """With an inline [robot] the file is the same, the table is joints.NAME."""
    data = tomllib.loads(PROBLEM_OK.read_text(encoding="utf-8"))
    data["robot"] = BASE_ROBOT["robot"]
    (tmp_path / "p.toml").write_text(_dump(data), encoding="utf-8")
    assert ft.load_problem(tmp_path / "p.toml").robot.joint("knee").type == "AE"
    with pytest.raises(ft.ProblemError) as info:
        ft.load_problem(tmp_path / "p.toml", overrides=["joints.knee.damping=-2"])
    assert _location(info.value) == "joints.knee.damping"


def test_messages_escape_non_printables(tmp_path):
    for name in ("a\nb.toml", "a\rb.toml", "a\u2028b.toml", "a\x00b.toml"):
        for load in (ft.load_robot, ft.load_problem):
            with pytest.raises(ft.ProblemError) as info:
                load(tmp_path / name)
            _check_format(info.value)
    err = ft.ProblemError("bad\nvalue", file="x\ny.toml", table="joints.a\tb", field="c")
    assert str(err) == "x\\ny.toml: joints.a\\tb.c: bad\\nvalue"
    assert err.file == "x\ny.toml" and err.reason == "bad\nvalue"   # kept as given
    # a joint name with a line break, in an override
    with pytest.raises(ft.ProblemError) as info:
        ft.load_problem(PROBLEM_OK, overrides=['joints."kn\nee".stiffness=1'])
    assert "did you mean 'knee'" in _check_format(info.value)


def test_suggestions_ignore_case():
    with pytest.raises(ft.ProblemError, match="did you mean 'trapezoidal'"):
        ft.load_problem(PROBLEM_OK, overrides=['transcription.scheme="TRAPEZOIDAL"'])
    with pytest.raises(ft.ProblemError, match="did you mean 'knee'"):
        ft.load_problem(PROBLEM_OK, overrides=["joints.KNEE.stiffness=1"])
    with pytest.raises(ft.ProblemError, match="did you mean 'duration'"):
        ft.load_problem(PROBLEM_OK, overrides=["task.Duration=1"])


CODE_VALUES = [
    "__import__('os')",
    "__import__('os').environ.__setitem__('FLEXITRAJ_EVALUATED', '1')",
    "exec(\"import os; os.environ['FLEXITRAJ_EVALUATED'] = '1'\")",
    "(lambda: __import__('os').environ.update(FLEXITRAJ_EVALUATED='1'))()",
]


@pytest.mark.parametrize("value", CODE_VALUES)
@pytest.mark.parametrize("key", ["description", "transcription.scheme", "task.swing_point",
                                 "task.duration", "joints.hip.stiffness"])
def test_set_values_are_toml_literals_not_code(key, value, monkeypatch):
    monkeypatch.delenv("FLEXITRAJ_EVALUATED", raising=False)
    try:
        p = ft.load_problem(PROBLEM_OK, overrides=[f"{key}={value}"])
    except ft.ProblemError as err:
        assert "\n" not in str(err)
    else:
        assert key == "description", f"{key}={value} was accepted"
        assert p.description == value                 # kept verbatim, as a string
    assert "FLEXITRAJ_EVALUATED" not in os.environ


def test_set_on_halfstep13_not_evaluated(halfstep13, monkeypatch):
    monkeypatch.delenv("FLEXITRAJ_EVALUATED", raising=False)
    for value in CODE_VALUES:
        try:
            p = ft.load_problem(HALFSTEP13, overrides=[f"description={value}"])
            assert p.description == value
        except ft.ProblemError:
            pass
    assert "FLEXITRAJ_EVALUATED" not in os.environ


def _check_joint_overrides(problem_path: Path, problem: ft.Problem):
    """Every [joints.NAME] field of a problem file is what the loaded robot carries."""
    data = tomllib.loads(problem_path.read_text(encoding="utf-8"))
    ovr = data.get("joints", {})
    if isinstance(data.get("robot"), str) and ovr:
        base = ft.load_robot(problem_path.parent / data["robot"])
        # an elastic platform's deck joints are added to the robot (Joint.support)
        assert {j.name for j in base.joints} == {j.name for j in problem.robot.joints
                                                 if not j.support}
    for name, fields in ovr.items():
        j = problem.robot.joint(name)
        for key, value in fields.items():
            got = getattr(j, key)
            if key == "motor":
                for k, v in value.items():
                    assert getattr(got, k) == pytest.approx(v), (name, key, k)
            elif key == "limits":
                for k, v in value.items():
                    assert getattr(got, k) == pytest.approx(tuple(v)), (name, key, k)
            elif isinstance(value, str):
                assert got == value, (name, key)
            else:
                assert got == pytest.approx(value), (name, key)


def test_joint_overrides_from_problem_file():
    robot = ft.load_robot(ROBOT_OK)
    p = ft.load_problem(PROBLEM_OK)
    assert robot.joint("knee").type == "AR" and p.robot.joint("knee").type == "AE"
    assert p.robot.joint("knee").stiffness == 1.0e4
    assert p.robot.joint("knee").damping == 20.0
    assert p.robot.joint("knee").motor.I == robot.joint("knee").motor.I     # not overridden
    assert p.robot.motor_names == ("hip", "knee")
    _check_joint_overrides(PROBLEM_OK, p)


def test_joint_overrides_from_halfstep13(halfstep13):
    data = tomllib.loads(HALFSTEP13.read_text(encoding="utf-8"))
    if not data.get("joints"):
        pytest.skip("halfstep13.toml has no [joints.NAME] overrides")
    _check_joint_overrides(HALFSTEP13, halfstep13)


def test_parents_after_children_are_valid(tmp_path):
    """The loader accepts any joint order (the model sorts the tree topologically)."""
    data = tomllib.loads(ROBOT_OK.read_text(encoding="utf-8"))
    data["robot"]["joints"].reverse()
    path = tmp_path / "reversed.toml"
    path.write_text(_dump(data))
    r = ft.load_robot(path)
    assert [j.name for j in r.joints] == ["toe", "ankle", "knee", "hip"]   # file order kept
    m = ft.build_model(r)
    assert set(m.joint_names) == {"hip", "knee", "ankle"}


# ============================================================================ (c) fuzz
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_toml_value(x)}"
                               for k, x in v.items()) + "}"
    raise TypeError(type(v))


def _dump(data: dict) -> str:
    """A minimal TOML writer (inline tables only), enough for the fuzz test."""
    return "".join(f"{json.dumps(str(k))} = {_toml_value(v)}\n" for k, v in data.items())


def _paths(obj, prefix=()):
    """All paths (tuples of keys / indices) into a nested dict/list."""
    out = []
    if isinstance(obj, dict):
        items = obj.items()
    elif isinstance(obj, list):
        items = enumerate(obj)
    else:
        return out
    for k, v in items:
        p = prefix + (k,)
        out.append(p)
        out.extend(_paths(v, p))
    return out


def _get(obj, path):
    for k in path:
        obj = obj[k]
    return obj


BASE_ROBOT = tomllib.loads(ROBOT_OK.read_text(encoding="utf-8"))
BASE_PROBLEM = tomllib.loads(PROBLEM_OK.read_text(encoding="utf-8"))
OVERRIDABLE = ("type", "stiffness", "damping", "motor", "q_locked", "limits")
KINDS = ("drop", "dup_joint", "retype", "perturb", "shuffle", "reparent", "rename",
         "override", "set", "robot_path")
# The fuzz also feeds the inputs of former loader bugs (see the corpus): integers beyond
# float range, robot paths containing NUL or a line break, text with line breaks.

bad_numbers = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, -1.0, 1e308, -1e308, 1e-308,
                     5e-324, 2.0 ** 63, 2 ** 63 - 1, -(2 ** 63), 0, 1, 2, -1,
                     10 ** 400, -(10 ** 400)]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2 ** 63), max_value=2 ** 63 - 1))
LINE_BREAKS = "\n\r\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029"
text = st.one_of(st.text(max_size=10),
                 st.text(st.sampled_from("ab.=\"[]{} \x00\t" + LINE_BREAKS), max_size=10))
retyped = st.one_of(
    text, st.booleans(), st.just([]), st.lists(st.floats(-10, 10), max_size=7),
    st.just({}), st.just({"x": 1.0}), st.sampled_from(["AE", "LE", "AR", "LR", "ground", "tip"]),
    bad_numbers)


def _mutate(draw, robot: dict, problem: dict, kind: str) -> str:
    rt = robot.get("robot")
    joints = rt.get("joints") if isinstance(rt, dict) else None
    joints = joints if isinstance(joints, list) else None
    names = [j.get("name") for j in (joints or []) if isinstance(j, dict)]
    names = [n for n in names if isinstance(n, str)]
    target = draw(st.sampled_from([robot, problem]))
    if kind == "drop":
        paths = _paths(target)
        if paths:
            path = draw(st.sampled_from(paths))
            del _get(target, path[:-1])[path[-1]]
    elif kind == "dup_joint" and joints:
        j = copy.deepcopy(draw(st.sampled_from(joints)))
        joints.insert(draw(st.integers(0, len(joints))), j)
    elif kind == "retype":
        paths = _paths(target)
        if paths:
            path = draw(st.sampled_from(paths))
            _get(target, path[:-1])[path[-1]] = draw(retyped)
    elif kind == "perturb":
        paths = [p for p in _paths(target)
                 if isinstance(_get(target, p), (int, float)) and not isinstance(_get(target, p), bool)]
        if paths:
            path = draw(st.sampled_from(paths))
            old = _get(target, path)
            if isinstance(old, int):                # unbounded: keep the arithmetic exact
                near = st.sampled_from([-old, old * 10 ** 6, old + 1, float(old) if
                                        abs(old) < 2 ** 1000 else old])
            else:
                near = st.sampled_from([-old, old * 1e6, old * (1 + 1e-9),
                                        int(old) if math.isfinite(old) else 0])
            new = draw(st.one_of(bad_numbers, near))
            _get(target, path[:-1])[path[-1]] = new
    elif kind == "shuffle" and joints:
        rt["joints"] = draw(st.permutations(joints))
    elif kind == "reparent" and joints:
        j = draw(st.sampled_from(joints))
        if isinstance(j, dict):
            j["parent"] = draw(st.sampled_from(names + ["ground", "nope", "Hip", ""]))
    elif kind == "rename" and joints:
        j = draw(st.sampled_from(joints))
        if isinstance(j, dict):
            j["name"] = draw(st.sampled_from(names + ["ground", "x", "", "tip"]))
    elif kind == "override":
        ovr = problem.setdefault("joints", {})
        if isinstance(ovr, dict):
            name = draw(st.sampled_from(names + ["nope"]))
            tab = ovr.setdefault(name, {})
            if isinstance(tab, dict):
                key = draw(st.sampled_from(OVERRIDABLE + ("mass", "parent", "dampin")))
                tab[key] = draw(st.one_of(retyped, st.sampled_from(["AE", "LE", "AR", "LR"]),
                                          st.fixed_dictionaries({"I": bad_numbers}),
                                          st.fixed_dictionaries({"q": st.lists(bad_numbers, max_size=3)})))
    elif kind == "robot_path":
        problem["robot"] = draw(st.sampled_from(
            ["", ".", "..", "nope.toml", "problem.toml", "_robot_ok.toml", "./_robot_ok.toml",
             "sub/_robot_ok.toml", "x" * 300, "_robot_ok.toml/", "~/_robot_ok.toml",
             "_robot\x00ok.toml", "robots/x\nnot_found.toml", "_robot_ok.toml\r"]))
    elif kind == "set":
        key = draw(st.sampled_from([
            "task.duration", "control.dt", "control.kp", "transcription.intervals",
            "joints.knee.stiffness", "joints.toe.type", "joints.hip.damping",
            "joints.toe.damping", "joints.knee.dampin", "reference.elasticity_estimate",
            "simulation.initial_state", "task.zmp_margin", "robot", "task.weights.zmp"]))
        value = draw(st.one_of(st.sampled_from(["1e4", "-1", "nan", "inf", "[1, 2]", "\"AE\"", "1e-12",
                                                "{ I = 0.1 }", "true", "__import__('os')", "",
                                                "'a'", "[", "0.0005", "3"]),
                               text))
        return f"{key}={value}"
    return ""


@settings(max_examples=300, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                 HealthCheck.filter_too_much, HealthCheck.data_too_large])
@given(data=st.data())
def _fuzz_once(data, tmp, outcomes):
    robot = copy.deepcopy(BASE_ROBOT)
    problem = copy.deepcopy(BASE_PROBLEM)
    kinds = data.draw(st.lists(st.sampled_from(KINDS), min_size=1, max_size=3))
    sets = []
    for kind in kinds:
        s = _mutate(data.draw, robot, problem, kind)
        if s:
            sets.append(s)
    (tmp / "_robot_ok.toml").write_text(_dump(robot), encoding="utf-8")
    (tmp / "problem.toml").write_text(_dump(problem), encoding="utf-8")
    for label, call in (("robot", lambda: ft.load_robot(tmp / "_robot_ok.toml")),
                        ("problem", lambda: ft.load_problem(tmp / "problem.toml", overrides=sets))):
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", ft.ProblemWarning)
                obj = call()
        except ft.ProblemError as err:
            _check_format(err)
            assert err.reason
            outcomes[f"{label}: ProblemError"] += 1
        else:
            for w in caught:
                if issubclass(w.category, ft.ProblemWarning):
                    msg = str(w.message)
                    assert len(msg.splitlines()) == 1 and msg.isprintable(), msg
                    outcomes[f"{label}: ProblemWarning"] += 1
            if label == "problem":      # an elastic reference: refused or accepted, cleanly
                try:
                    check_elastic_reference(obj)
                except ft.ProblemError as err:
                    _check_format(err)
                    outcomes["problem: no elastic reference"] += 1
                if obj.task is not None:
                    assert obj.task.duration / obj.control.dt <= 1e6
            rob = obj if label == "robot" else obj.robot
            for j in rob.joints:
                for a in (j.origin, j.com, j.inertia):
                    assert np.all(np.isfinite(a)) and not a.flags.writeable
                assert j.mass >= 0 and math.isfinite(j.mass)
            if label == "problem":
                assert 0 < obj.control.dt and obj.transcription.intervals >= 2
                assert obj.control.kp.shape == (len(rob.motor_names),)
            outcomes[f"{label}: loaded"] += 1
    for k in kinds:
        outcomes[f"mutation {k}"] += 1
    outcomes["cases"] += 1


def test_fuzz_mutations(tmp_path):
    """Mutated robot + problem pairs: a Problem (Robot) or a ProblemError, nothing else."""
    outcomes: Counter = Counter()
    _fuzz_once(tmp=tmp_path, outcomes=outcomes)
    summary = ", ".join(f"{k}: {v}" for k, v in sorted(outcomes.items()))
    print(f"\nfuzz: {summary}")
    assert outcomes["cases"] >= 250
    assert outcomes["problem: loaded"] > 0 and outcomes["problem: ProblemError"] > 0
    assert outcomes["robot: loaded"] > 0 and outcomes["robot: ProblemError"] > 0
