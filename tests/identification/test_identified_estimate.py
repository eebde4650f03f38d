"""Identified springs used downstream: ``identify --write-problem`` (a whole problem file
with the identified C and Bxi), ``[reference] estimate_joints`` (the estimate given joint
by joint) and ``compare --laws --identified FILE`` (the laws table's "identified" rows).

The true springs are set away from the problem file's (``--set``); the identification
is given the problem as written, so an identified value cannot come from the file.
"""
from __future__ import annotations

import csv
import json
import shutil
import tomllib

import pytest

import flexitraj as ft
from flexitraj.cli import parser as cli
from flexitraj.description.write import toml_text, write_problem
from flexitraj.identification import identify
from flexitraj.identification.experiment import excite
from flexitraj.model.keys import fingerprint
from flexitraj.sweep.law_comparison import read_identified
from flexitraj.sweep.spec import load_sweep

from paths import PROBLEMS

HALFSTEP13 = PROBLEMS / "halfstep13.toml"
PENDULUM = PROBLEMS / "pendulum1.toml"
#: the true knee spring of the end-to-end run (the file's: 2e4 N m/rad, 30 N m s/rad)
TRUE_SETS = ["--set", "joints.r_knee.stiffness=22000", "--set", "joints.r_knee.damping=36"]


def _same(a, b) -> bool:
    return json.dumps(fingerprint(a), sort_keys=True, default=str) == \
        json.dumps(fingerprint(b), sort_keys=True, default=str)


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.startswith("flexitraj: error: ") and "\n" not in err and "Traceback" not in err
    return err


def test_identify_writes_a_problem_and_compare_takes_the_identified_values(tmp_path, capsys):
    """excite (1.5 s, flexitraj's plant) -> identify --write-problem -> compare --laws
    --identified: the written problem loads with the identified values (everything else
    as in the file), and the laws table has "identified" rows for both references whose
    elastic reference, planned with values near the truth, tracks like the exact
    estimate's and better than the 20 % soft one's."""
    run, written = tmp_path / "run", tmp_path / "out" / "identified.toml"
    written.parent.mkdir()
    assert cli.main(["excite", str(HALFSTEP13), "--out", str(run), "--duration", "1.5",
                     "--noise", "1e-6", "--quiet", *TRUE_SETS]) == 0
    assert cli.main(["identify", str(HALFSTEP13), "--data", str(run), "--method", "ls-motor",
                     "--no-figures", "--quiet", "--write-problem", str(written)]) == 0
    capsys.readouterr()
    snippet = tomllib.loads((run / "identified-ls-motor.toml").read_text())["joints"]
    original, loaded = ft.load_problem(HALFSTEP13), ft.load_problem(written)
    assert not list(written.parent.glob(".*"))                 # no temporary left
    joints = {j.name: j for j in loaded.robot.joints}
    assert set(snippet) >= {"r_knee", "r_hip_y"}
    for name, vals in snippet.items():
        assert joints[name].stiffness == pytest.approx(vals["stiffness"], rel=1e-5)
        assert joints[name].damping == pytest.approx(vals["damping"], rel=1e-5)
    assert joints["r_knee"].stiffness == pytest.approx(22000, rel=0.01)   # the truth,
    assert joints["r_knee"].damping == pytest.approx(36, rel=0.05)        # not the file's
    for j, o in zip(loaded.robot.joints, original.robot.joints):
        if j.name not in snippet:
            assert _same(j, o), j.name
    for part in ("control", "task", "transcription", "reference", "simulation", "solver"):
        assert _same(getattr(loaded, part), getattr(original, part)), part
    # the whole problem file is also an identified-values file
    whole = read_identified(written, robot=original.robot)["joints"]
    assert list(whole) == list(snippet)
    for name, vals in snippet.items():
        assert whole[name] == pytest.approx(vals, rel=1e-5)

    out = tmp_path / "laws"
    assert cli.main(["compare", str(HALFSTEP13), *TRUE_SETS, "--laws", "pd", "--estimates",
                     "0.8,1.0", "--identified", str(run / "identified-ls-motor.toml"),
                     "--intervals", "8", "--workers", "0", "--quiet", "--out", str(out)]) == 0
    stdout = capsys.readouterr().out
    assert "@ identified" in stdout
    rows = list(csv.DictReader(open(out / "laws.csv")))
    assert [(r["reference"], r["estimate"]) for r in rows] == [
        ("rigid", "0.8"), ("rigid", "1.0"), ("rigid", "identified"),
        ("elastic", "0.8"), ("elastic", "1.0"), ("elastic", "identified")]
    assert all(r["success"] == "True" for r in rows)
    err = {(r["reference"], r["estimate"]): float(r["max_zmp_error_m"]) for r in rows}
    assert err["elastic", "identified"] == pytest.approx(err["elastic", "1.0"], rel=0.2)
    assert err["elastic", "identified"] < 0.5 * err["elastic", "0.8"]
    # pd on the rigid reference does not read the estimate
    assert err["rigid", "identified"] == pytest.approx(err["rigid", "1.0"], rel=1e-9)
    assert "@ identified" in (out / "laws.md").read_text()
    assert (out / "figures" / "laws.png").read_bytes()[:4] == b"\x89PNG"
    # the folder is read back (plot), its identified estimate included
    assert cli.main(["plot", str(out)]) == 0
    capsys.readouterr()


@pytest.mark.parametrize("content, field", [
    (None, "--identified"),                                       # no such file
    ("[joints\n", "--identified"),                                # invalid TOML
    ("[control]\nkp = 1.0\n", "joints"),                          # no [joints]
    ("[joints]\nr_kne.stiffness = 2e4\nr_kne.damping = 30.0\n", "joints.r_kne"),
    ("[joints]\nl_knee.stiffness = 2e4\nl_knee.damping = 30.0\n", "joints.l_knee"),   # AR
    ("[joints]\nr_knee.stiffness = -2e4\nr_knee.damping = 30.0\n", "joints.r_knee.stiffness"),
    ("[joints]\nr_knee.stiffness = 2e4\n", "joints.r_knee.damping"),
])
def test_bad_identified_file_exits_2_naming_the_file_and_field(tmp_path, capsys, content,
                                                               field):
    path = tmp_path / "identified.toml"
    if content is not None:
        path.write_text(content)
    rc = cli.main(["compare", str(HALFSTEP13), "--laws", "pd", "--identified", str(path),
                   "--workers", "0", "--out", str(tmp_path / "laws")])
    assert rc == 2
    err = _one_line_error(capsys)
    assert f"{path}: {field}:" in err, err
    assert not (tmp_path / "laws").exists()                       # nothing ran


def test_identified_needs_the_laws_table(tmp_path, capsys):
    assert cli.main(["compare", str(HALFSTEP13), "--identified", str(tmp_path / "x.toml")]) == 2
    assert "--identified" in _one_line_error(capsys)


def test_estimate_joints_field_and_the_sweep_axis_table(tmp_path):
    """``[reference] estimate_joints`` sets the estimate model's springs joint by joint
    (the factor on top, the plant untouched); in a sweep the estimate axis takes a table
    {label, joints} whose case runs at factor 1 with those joints; bad tables are one
    error naming the sweep file and the axis."""
    p = ft.load_problem(HALFSTEP13, overrides={
        "reference.estimate_joints": {"r_knee": {"stiffness": 2.1e4, "damping": 33.0}},
        "reference.elasticity_estimate": 0.5})
    est = {j.name: j for j in p.reference.estimate_robot(p.robot).joints}
    true = {j.name: j for j in p.robot.joints}
    assert (est["r_knee"].stiffness, est["r_knee"].damping) == (1.05e4, 16.5)
    assert (est["r_hip_y"].stiffness, true["r_knee"].stiffness) == (1e4, 2e4)
    for ov, field in (({"reference.estimate_joints.l_knee": {"stiffness": 1.0, "damping": 1.0}},
                       "reference.estimate_joints.l_knee"),
                      ({"reference.estimate_joints.r_knee": {"stiffness": 1.0}},
                       "reference.estimate_joints.r_knee.damping")):
        with pytest.raises(ft.ProblemError, match=f": {field}: "):
            ft.load_problem(HALFSTEP13, overrides=ov)
    table = '{ label = "identified", joints = { r_knee = { stiffness = 2.1e4, damping = 33.0 } } }'
    sweep = tmp_path / "s.toml"
    sweep.write_text(f'base = "{HALFSTEP13}"\n[axes]\nreference = ["elastic"]\n'
                     f'"reference.elasticity_estimate" = [0.8, {table}]\n')
    cases = load_sweep(sweep).cases
    assert [c.overrides for c in cases] == [
        {"reference.elasticity_estimate": 0.8},
        {"reference.elasticity_estimate": 1.0,
         "reference.estimate_joints": {"r_knee": {"stiffness": 2.1e4, "damping": 33.0}}}]
    for bad, says in (('{ label = "x", joints = { l_knee = { stiffness = 1.0, damping = 1.0 } } }',
                       "not an elastic joint"),
                      ('{ joints = { r_knee = { stiffness = 1.0, damping = 1.0 } } }', "label")):
        sweep.write_text(f'base = "{HALFSTEP13}"\n[axes]\n"reference.elasticity_estimate" = '
                         f'[1.0, {bad}]\n')
        with pytest.raises(ft.ProblemError, match=says) as exc:
            load_sweep(sweep)
        assert exc.value.file == str(sweep) and "elasticity_estimate" in exc.value.field


def test_write_problem_reroots_paths_and_writes_nothing_invalid(tmp_path):
    """A problem written into another folder: its robot file named relative to the new
    folder, every field read back equal (overrides applied); an invalid result leaves
    the target as it was and no temporary behind. The Python route writes the
    identified values of a result, at full precision."""
    src = tmp_path / "src"
    (src / "robots").mkdir(parents=True)
    shutil.copy(HALFSTEP13, src / "p.toml")
    shutil.copy(PROBLEMS / "robots" / "humanoid25.toml", src / "robots")
    out = tmp_path / "out" / "p2.toml"
    out.parent.mkdir()
    write_problem(out, source=src / "p.toml", overrides=["joints.r_knee.stiffness=2.5e4",
                                                   "control.kp=400.0"], header="a test")
    text = out.read_text()
    assert text.startswith("# a test\n")
    assert tomllib.loads(text)["robot"] == "../src/robots/humanoid25.toml"
    a = ft.load_problem(src / "p.toml", overrides=["joints.r_knee.stiffness=2.5e4",
                                                   "control.kp=400.0"])
    b = ft.load_problem(out)
    assert _same(a.robot, b.robot) and _same(a.control, b.control) and _same(a.task, b.task)
    before = out.read_bytes()
    with pytest.raises(ft.ProblemError, match="would not load") as exc:
        write_problem(out, source=src / "p.toml", overrides=["joints.r_knee.stiffness=-1.0"])
    assert exc.value.file == str(out)
    assert out.read_bytes() == before and not list(out.parent.glob(".*"))
    # TOML written for any table shape reads back equal
    data = {"a": 1, "b": {"c": [1.5, float("inf")], "d": {"e": "x\"y"}},
            "t": [{"n": 1}, {"n": 2, "s": {"k": True}}], "q.k": "dotted"}
    assert tomllib.loads(toml_text(data)) == data

    true = ft.load_problem(PENDULUM, overrides=["joints.hinge.stiffness=150.0",
                                                "joints.hinge.damping=1.5"])
    problem = ft.load_problem(PENDULUM, overrides=["control.kp=400.0"])
    res = identify(problem, excite(true, duration=2.0).measurements, method="ls-joint")
    path = res.write_problem(tmp_path / "out" / "pendulum.toml", problem=problem)
    hinge = ft.load_problem(path).robot.joints[0]
    assert (hinge.stiffness, hinge.damping) == (res.estimate("hinge").stiffness,
                                                res.estimate("hinge").damping)
    assert hinge.stiffness == pytest.approx(150.0, rel=1e-2)
    assert ft.load_problem(path).control.kp[0] == 400.0           # its overrides kept
