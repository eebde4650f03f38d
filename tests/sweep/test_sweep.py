"""Parameter sweeps (flexitraj.sweep) on Dask distributed.

1. a 4-case sweep (r_knee stiffness x reference kind, 10 intervals) on a LocalCluster of
   2 workers gives the same metrics as the cases run one by one in this process
   (``evaluate_case``: the same code, without Dask and without sharing the rigid
   reference), and as the public API (synthesize -> simulate -> tracking_metrics);
   the workers build each model once and reuse it;
2. an interrupted sweep (rows lost, a half-written last line) resumes with only the
   missing case ids, leaves the finished rows untouched and reuses the rigid reference
   kept on disk;
3. an infeasible case (the swing foot's target out of reach) is recorded as failed with
   its status while the others finish; a sweep where every case fails exits 3;
4. invalid sweep files are refused with one line naming the file and the field (exit 2);
   case ids are stable; the summary figures.

The tests that run the optimizer on a cluster are marked ``slow`` (about 2 min on 2
cores); ``-m "not slow"`` keeps the quick ones (a few seconds).
"""
from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("dask")
distributed = pytest.importorskip("distributed")

import flexitraj as ft                                   # noqa: E402
from flexitraj import sweep as sw  # noqa: E402
from flexitraj.sweep import execute as sw_execute  # noqa: E402
from flexitraj.cli import commands as cli_commands  # noqa: E402
from flexitraj.cli.parser import add_sweep_parser  # noqa: E402
from flexitraj.model import cache as caches  # noqa: E402
from flexitraj.analysis.metrics import tracking_metrics  # noqa: E402
from flexitraj.simulation.simulator import simulate  # noqa: E402

from paths import PROBLEMS, ROOT
BASE = PROBLEMS / "halfstep13.toml"

FOUR = f"""
base = "{BASE}"
description = "test: r_knee stiffness x reference"
[axes]
"joints.r_knee.stiffness" = [1.0e4, 2.0e4]
reference = ["rigid", "elastic"]
[options]
intervals = 10
"""

COMPARED = ("zmp_error_max", "zmp_error_rms", "zmp_excursion_max", "q_error_max", "q_error_rms",
            "theta_error_max", "time_outside", "xi_max", "u_peak", "ref_objective")


def _clear_model_caches() -> None:
    """Forget this process's built models and model structures (flexitraj.common.cache)."""
    from flexitraj.model import cache as caches
    caches.MODELS.clear()
    caches.STRUCTURES.clear()


def _write(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def client():
    cluster = sw.local_cluster(2)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def four(tmp_path_factory, client):
    """The 4-case sweep, run once on the 2-worker cluster."""
    tmp = tmp_path_factory.mktemp("four")
    path = _write(tmp, FOUR)
    sweep = sw.load_sweep(path)
    res = sw.run_sweep(sweep, tmp / "out", client=client, progress=False, log=False)
    return sweep, res, tmp / "out"


# ----------------------------------------------------------------------------- 1
@pytest.mark.slow
def test_distributed_equals_one_by_one(four, client):
    sweep, res, out = four
    assert len(sweep.cases) == 4 and len(res.computed) == 4 and not res.failed
    assert res.workers == 2
    rows = {r["case_id"]: r for r in res.rows}
    # the rows were computed on both workers, all four from one rigid solve
    assert {r["worker"] for r in rows.values()} <= {0, 1, "0", "1"}
    assert len({r["rigid_key"] for r in rows.values()}) == 1
    assert res.rigid_solves == 1
    # per-worker model cache: models were reused, not rebuilt per case
    stats = client.run(lambda: dict(__import__("flexitraj.model.cache").model.cache.MODEL_STATS))
    assert sum(s["reused"] for s in stats.values()) >= 2
    # one by one, without the sweep (each case solves its own rigid reference), on the
    # worker that computed it: a process keeps the library it loaded for a structure, and
    # two processes may hold different builds of the same generated code (the quick one
    # or the optimized one, flexitraj.common.compiled), equal only to round-off, which IPOPT
    # carries to ~1e-8 relative in a closed-loop metric
    address = {str(w["name"]): a for a, w in client.scheduler_info()["workers"].items()}
    for case in sweep.cases:
        got = rows[case.id]
        # the models built anew (not the sweep's cached ones); the loaded libraries kept
        client.run(_clear_model_caches, workers=[address[str(got["worker"])]])
        alone = client.submit(sw.evaluate_case, sweep, case, workers=[address[str(got["worker"])]],
                              allow_other_workers=False, pure=False).result()
        assert alone["ok"], alone
        for k in COMPARED:
            np.testing.assert_allclose(got[k], alone[k], rtol=1e-9, atol=1e-12, err_msg=k)
    # and the public API, for a rigid case of the softer knee: the shared rigid reference
    # (solved for the representative case) is the one this problem's own solve gives
    case = next(c for c in sweep.cases if c.kind == "rigid"
                and c.values["joints.r_knee.stiffness"] == 1.0e4)
    problem = ft.load_problem(BASE, overrides=["joints.r_knee.stiffness=1.0e4"])
    ref = ft.synthesize(problem, reference="rigid", intervals=10)
    met = tracking_metrics(ref, simulate(problem, ref), foot=problem.robot.foot)
    for k in ("zmp_error_max", "q_error_max", "theta_error_max"):
        np.testing.assert_allclose(rows[case.id][k], met[k], rtol=1e-9, err_msg=k)
    # the seed's finding, through the sweep: the elastic reference tracks far better
    for stiff in (1.0e4, 2.0e4):
        by = {r["reference"]: r for r in rows.values()
              if r["joints.r_knee.stiffness"] == stiff}
        assert by["elastic"]["zmp_error_max"] < 0.1 * by["rigid"]["zmp_error_max"]
    assert [p.name for p in res.figures] == ["zmp_error_max_vs_joints_r_knee_stiffness.png"]
    assert (out / "sweep.json").is_file() and list((out / "rigid").glob("rigid-*.npz"))


# ----------------------------------------------------------------------------- 2
@pytest.mark.slow
def test_resume_computes_only_missing(four, tmp_path):
    sweep, first, out0 = four
    out = tmp_path / "out"
    shutil.copytree(out0, out)
    csv_path = out / "results.csv"
    lines = csv_path.read_text().splitlines(keepends=True)
    header, rows = lines[0], lines[1:]
    assert len(rows) == 4
    kept, lost = rows[:2], rows[2:]
    # "killed": the last two rows lost, the second of them half written
    csv_path.write_text(header + "".join(kept) + lost[1][: len(lost[1]) // 2])
    kept_ids = [r.split(",")[0] for r in kept]
    lost_ids = [r.split(",")[0] for r in lost]
    res = sw.run_sweep(sweep.file, out, workers=2, progress=False, log=False)
    assert sorted(res.computed) == sorted(lost_ids)
    assert sorted(res.skipped) == sorted(kept_ids)
    assert res.rigid_solves == 0                     # the rigid reference came from disk
    text = csv_path.read_text().splitlines(keepends=True)
    assert text[0] == header and text[1:3] == kept   # finished rows untouched
    assert len(text) == 5
    old = {r["case_id"]: r for r in first.rows}
    for r in res.rows:
        for k in COMPARED:
            np.testing.assert_allclose(r[k], old[r["case_id"]][k], rtol=1e-9, atol=1e-12)
        if r["case_id"] in lost_ids:
            assert r["finished"] > max(old[i]["finished"] for i in old)
    # a third run has nothing left to do
    again = sw.run_sweep(sweep.file, out, workers=2, progress=False, log=False)
    assert again.computed == [] and len(again.rows) == 4


@pytest.mark.slow
def test_subset_then_rest_serial(tmp_path):
    """``only=`` runs a subset (an interruption by design); the rest follows; the
    in-process executor (workers=0) writes the same table."""
    path = _write(tmp_path, FOUR.replace('reference = ["rigid", "elastic"]',
                                         'reference = ["rigid"]'))
    sweep = sw.load_sweep(path)
    ids = [c.id for c in sweep.cases]
    a = sw.run_sweep(sweep, tmp_path / "out", workers=0, only=ids[:1], progress=False, log=False)
    assert a.computed == ids[:1] and len(a.rows) == 1
    b = sw.run_sweep(sweep, tmp_path / "out", workers=0, progress=False, log=False)
    assert b.computed == ids[1:] and b.skipped == ids[:1] and b.rigid_solves == 0
    assert len(b.rows) == 2 and not b.failed


# ----------------------------------------------------------------------------- 3
@pytest.mark.slow
def test_infeasible_case_is_recorded(tmp_path, client):
    path = _write(tmp_path, f"""
base = "{BASE}"
[axes]
"task.end" = [[0.25, 0.2, 0.0], [3.0, 0.2, 0.0]]     # the second one is out of reach
reference = ["rigid", "elastic"]
[options]
intervals = 10
""")
    res = sw.run_sweep(path, tmp_path / "out", client=client, progress=False, log=False)
    assert len(res.rows) == 4 and res.rigid_solves == 2
    by = {(tuple(r["task.end"]), r["reference"]): r for r in res.rows}
    for kind in ("rigid", "elastic"):
        good = by[((0.25, 0.2, 0.0), kind)]
        assert good["ok"] and good["status"] == "ok" and good["zmp_error_max"] > 0
        far = by[((3.0, 0.2, 0.0), kind)]
        assert not far["ok"] and far["stage"] == "rigid"
        assert far["status"] == "Infeasible_Problem_Detected" and "reach" in far["message"]
        assert far["zmp_error_max"] is None
    assert sorted(res.failed) == sorted(r["case_id"] for r in res.rows if not r["ok"])
    assert not res.all_failed


def test_case_errors_are_recorded_not_raised():
    """Whatever goes wrong inside a case comes back as a failed row."""
    spec = {"id": "x", "base": str(BASE), "base_overrides": {"transcription.intervals": 10},
            "overrides": {"control.kp": -1.0}, "scales": {}, "kind": "elastic", "max_iter": 5}
    rigid = sw.solve_rigid(spec)                 # kp does not enter the rigid reference...
    assert not rigid["ok"] and rigid["stage"] == "rigid"          # ...but 5 iterations do not do
    assert rigid["status"] == "Maximum_Iterations_Exceeded"
    row = sw.finish_case(spec, rigid)
    assert not row["ok"] and row["stage"] == "load" and row["status"] == "invalid"
    assert "control.kp" in row["message"]
    row = sw.finish_case(dict(spec, overrides={}), rigid)
    assert not row["ok"] and row["stage"] == "rigid" and row["message"].startswith("rigid reference")
    broken = {"ok": True, "joint_names": ["a"], "stats": {}, "time": 0.0}
    row = sw.finish_case(dict(spec, overrides={}), broken)
    assert not row["ok"] and row["status"] == "error: ValueError"


def test_rigid_payload_keeps_a_graded_grid(tmp_path):
    """A shared rigid reference on a grid refined towards the ends keeps its knots through
    the payload, its npz on disk and the rebuilt Reference; a knot-less file is stale."""
    spec = {"id": "g", "base": str(BASE), "overrides": {}, "scales": {}, "kind": "rigid",
            "base_overrides": {"transcription.intervals": 10, "transcription.end_refinement": 4.0},
            "max_iter": 1000}
    rigid = sw.solve_rigid(spec)
    assert rigid["ok"], rigid
    h = np.diff(rigid["knots"])
    assert h.max() / h.min() > 3.0
    sw_execute._save_rigid(tmp_path, "k", rigid)
    back = sw_execute._load_rigid(tmp_path, "k")
    np.testing.assert_array_equal(back["knots"], rigid["knots"])
    model = ft.build_model(ft.load_problem(BASE).robot)
    ref = sw.rigid_reference(back, model)
    np.testing.assert_array_equal(ref.colloc.knot_times, rigid["knots"])
    t = np.linspace(0.0, ref.duration, 31)
    assert np.isfinite(ref.sample(t).q).all()
    path = sw_execute._rigid_path(tmp_path, "old")
    with np.load(sw_execute._rigid_path(tmp_path, "k")) as z:
        np.savez(path, q=z["q"], v=z["v"], a=z["a"], meta=z["meta"])
    assert sw_execute._load_rigid(tmp_path, "old") is None


def _args(sweep_file, out, workers=0):
    return argparse.Namespace(sweep_file=str(sweep_file), out=str(out), scheduler=None,
                              workers=workers, retry_failed=False, no_progress=True, debug=False)


def test_all_failed_exits_3(tmp_path, capsys):
    path = _write(tmp_path, f"""
base = "{BASE}"
[axes]
"task.end" = [[3.0, 0.2, 0.0], [0.25, 3.0, 0.0]]
[options]
intervals = 10
reference = "rigid"
""")
    assert cli_commands.sweep(_args(path, tmp_path / "out")) == 3
    err = capsys.readouterr().err
    assert "every case of the sweep failed" in err and "Infeasible_Problem_Detected" in err
    # recorded, so a second run computes nothing (and still reports the failure)
    assert cli_commands.sweep(_args(path, tmp_path / "out")) == 3
    res = sw.run_sweep(path, tmp_path / "out", workers=0, progress=False, log=False)
    assert res.computed == [] and res.all_failed
    # --retry-failed computes them again
    res = sw.run_sweep(path, tmp_path / "out", workers=0, retry_failed=True, progress=False,
                       log=False)
    assert len(res.computed) == 2


@pytest.mark.slow
def test_timing_columns_sum(four):
    """Every row's wall time splits into compile, solve, simulate and other, which sum to
    its total; the compile share counts a shared rigid solve once."""
    sweep, res, _ = four
    cols = set(sw.columns_for(sweep))
    assert set(sw.TIMING_COLUMNS) <= cols
    for r in res.rows:
        parts = [r[k] for k in ("time_compile", "time_solve", "time_simulate", "time_other")]
        assert all(p is not None and p >= 0 for p in parts), r
        assert sum(parts) == pytest.approx(r["time_total"], rel=1e-9)
        assert r["time_total"] == pytest.approx(r["time_rigid"] + r["time_case"], rel=1e-9)
        assert r["time_solve"] > 0 and r["time_simulate"] > 0
        # the rigid solve's IPOPT time is within its stage, the elastic one within the case
        assert r["time_solve"] <= r["time_total"]
    comp, total = sw.compile_share(res.rows)
    rigid = res.rows[0]["time_rigid"]           # one rigid solve shared by the four
    assert total == pytest.approx(sum(r["time_total"] for r in res.rows) - 3 * rigid, rel=1e-9)
    assert 0 <= comp <= total
    text = sw.timing_table(res.rows)
    assert "compile" in text and f"{100 * comp / total:.0f} %" in text
    assert len(text.splitlines()) == 2 + len(res.rows) + 1


def test_random_types_reproducible_and_valid(tmp_path):
    """sweeps/configurations.toml: 32 distinct assignments of the 13 joints, the same on
    every load (seeded), each a valid problem whose joints have the drawn types; each
    type about as often as a uniform draw gives."""
    path = ROOT / "sweeps" / "configurations.toml"
    a, b = sw.load_sweep(path), sw.load_sweep(path)
    assert len(a.cases) == 32 and [c.id for c in a.cases] == [c.id for c in b.cases]
    assert len(a.types_joints) == 13
    assert a.types_choices[:3] == (("LE", "LR"),) * 3
    assert a.types_choices[3:] == (("AE", "AR"),) * 10
    base = ft.load_problem(BASE)
    names = [j.name for j in base.robot.joints]
    assert set(a.types_joints) <= set(names)
    draws = [c.values["types"] for c in a.cases]
    assert len({tuple(d.values()) for d in draws}) == 32
    for j, ch in zip(a.types_joints, a.types_choices):
        got = [d[j] for d in draws]
        assert set(got) <= set(ch)
        assert 6 <= got.count(ch[0]) <= 26, (j, got)       # binomial(32, 1/2): 16 +- 2.8
    for case in a.cases[:4]:
        problem = sw.load_case_problem(sw.case_spec(a, case))
        got = {j.name: j.type for j in problem.robot.joints}
        assert {j: got[j] for j in a.types_joints} == case.values["types"]
        assert got["trunk_z"] == "LR"                               # the locked ones stay
    assert a.types_label(draws[0]) == " ".join(draws[0][j] for j in a.types_joints)
    assert "types" in sw.columns_for(a)
    # another seed, other assignments; one list of types for every joint works too
    other = _write(tmp_path, f"""
base = "{BASE}"
[random_types]
n = 5
seed = 16
joints = ["r_knee", "l_knee", "r_hip_y"]
types = ["AE", "AR"]
""", "other.toml")
    o = sw.load_sweep(other)
    assert len(o.cases) == 5 and o.types_choices == (("AE", "AR"),) * 3
    assert {c.id for c in o.cases}.isdisjoint({c.id for c in a.cases})
    assert sw.type_assignments(o) == [c.values["types"] for c in o.cases]


@pytest.mark.slow
def test_plant_axis_floor_columns(four, tmp_path):
    """``plant`` as an axis: the welded MuJoCo plant and the floor, on the rigid reference
    the 4-case sweep keeps on disk (no new solve); the floor metrics become columns and
    agree with flexitraj.analysis.metrics.floor_metrics on the same run."""
    pytest.importorskip("mujoco")
    from flexitraj.analysis.metrics import floor_metrics
    _, _, out0 = four
    out = tmp_path / "out"
    shutil.copytree(out0, out)
    path = _write(tmp_path, f"""
base = "{BASE}"
[axes]
"joints.r_knee.stiffness" = [2.0e4]
reference = ["rigid"]
plant = ["mujoco", "mujoco-floor"]
[options]
intervals = 10
""")
    sweep = sw.load_sweep(path)
    assert sweep.plants == ("mujoco", "mujoco-floor")
    cols = sw.columns_for(sweep)
    assert "plant" in cols and set(sw.FLOOR_METRICS) <= set(cols)
    res = sw.run_sweep(sweep, out, workers=0, progress=False, log=False, figures=False)
    assert res.rigid_solves == 0 and len(res.rows) == 2
    by = {r["plant"]: r for r in res.rows}
    assert by["mujoco"]["ok"], by["mujoco"]
    assert all(by["mujoco"].get(k) is None for k in sw.FLOOR_METRICS)
    floor = by["mujoco-floor"]
    assert floor["stage"] in ("done", "simulate"), floor
    assert floor["foot_tilt_max"] is not None and floor["fell"] in (True, False)
    # the same run through the public API gives the same floor metrics
    problem = ft.load_problem(BASE, overrides={"transcription.intervals": 10})
    rigid = sw_execute._load_rigid(out, floor["rigid_key"])
    ref = sw.rigid_reference(rigid, caches.cached_model(problem.robot))
    met = floor_metrics(ref, simulate(problem, ref, plant="mujoco-floor"))
    for k in ("foot_tilt_max", "foot_slip_max", "cop_error_max"):
        np.testing.assert_allclose(floor[k], met[k], rtol=1e-9, err_msg=k)
    assert floor["fell"] == met["fell"]


# ----------------------------------------------------------------------------- 4
BAD = [
    ('base = "nowhere.toml"\n[axes]\nreference = ["rigid"]', "base"),
    (f'base = "{BASE}"\n[axes]\n"joints.r_kne.stiffness" = [1e4]', '"joints.r_kne.stiffness"'),
    (f'base = "{BASE}"\n[axes]\n"task.foo" = [1.0]', '"task.foo"'),
    (f'base = "{BASE}"\n[axes]\n"reference.elasticity_estimate" = [0.8, -1.0]',
     '"reference.elasticity_estimate"'),
    (f'base = "{BASE}"\n[axes]\nreference = ["rigid", "flexible"]', "axes.reference"),
    (f'base = "{BASE}"\n[axes]\n"control.kp" = [300.0, -1.0]', '"control.kp"'),
    (f'base = "{BASE}"\n[axes]\nstiffness_scale = [0.0]', "axes.stiffness_scale"),
    (f'base = "{BASE}"\n[axes]\n"task.duration" = []', '"task.duration"'),
    (f'base = "{BASE}"\n[axes]\n"task.duration" = [0.7, 0.7]', '"task.duration"'),
    (f'base = "{BASE}"\n[axes]\nreference = ["rigid"]\n[options]\nintervals = 0',
     "options.intervals"),
    (f'base = "{BASE}"\n[axes]\nreference = ["rigid"]\n[options]\nworkers = 2', "options.workers"),
    (f'base = "{BASE}"\n[random]\nn = 3\n[random.ranges]\n"task.duration" = [0.8, 0.7]',
     '"task.duration"'),
    (f'base = "{BASE}"\n[random]\nn = 0\n[random.ranges]\n"task.duration" = [0.7, 0.8]',
     "random.n"),
    (f'base = "{BASE}"\n', "axes"),
    (f'base = "{BASE}"\n[axes]\nplant = ["flexitraj", "bullet"]', "axes.plant"),
    (f'base = "{BASE}"\n[axes]\ntypes = ["AE"]', "axes.types"),
    (f'base = "{BASE}"\n[random_types]\nn = 2\njoints = ["r_kne"]', "random_types"),
    (f'base = "{BASE}"\n[random_types]\nn = 2\njoints = ["r_knee", "r_knee"]',
     "random_types.joints"),
    (f'base = "{BASE}"\n[random_types]\nn = 2\njoints = ["r_knee"]\ntypes = ["AE", "XX"]',
     "random_types.types"),
    (f'base = "{BASE}"\n[random_types]\nn = 5\njoints = ["r_knee"]', "random_types.n"),
    (f'base = "{BASE}"\n[random_types]\nn = 2\n[random_types.joints]\nr_knee = ["AE", "QQ"]',
     "random_types.joints.r_knee"),
    (f'base = "{BASE}"\n[random_types]\nn = 2\ntypes = ["AE"]\n[random_types.joints]\n'
     'r_knee = ["AE", "AR"]', "random_types.types"),
    (f'base = "{BASE}"\n[random_types]\nn = 2\nseed = -1\njoints = ["r_knee"]',
     "random_types.seed"),
    (f'base = "{BASE}"\n[random_types]\nn = 2\njoints = ["r_knee"]\nmode = 1',
     "random_types.mode"),
    (f'base = "{BASE}"\n[axes]\n"joints.r_knee.type" = ["AE"]\n[random_types]\nn = 2\n'
     'joints = ["r_knee"]', "random_types.joints"),
    (f'base = "{BASE}"\n[axes\n', "invalid TOML"),
]


@pytest.mark.parametrize("text,where", BAD)
def test_invalid_sweep_file(tmp_path, capsys, text, where):
    path = _write(tmp_path, text, "bad.toml")
    with pytest.raises(ft.ProblemError) as info:
        sw.load_sweep(path)
    assert str(path) in str(info.value) and where in str(info.value)
    assert cli_commands.sweep(_args(path, tmp_path / "out")) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("flexitraj: error: ") and where in err
    assert not (tmp_path / "out" / "results.csv").exists()


@pytest.mark.slow
def test_folder_of_another_sweep_is_refused(four, tmp_path, capsys):
    sweep, _, out0 = four
    out = tmp_path / "out"
    shutil.copytree(out0, out)
    other = _write(tmp_path, FOUR.replace("intervals = 10", "intervals = 12"))
    assert cli_commands.sweep(_args(other, out)) == 2
    err = capsys.readouterr().err
    assert "options.intervals" in err and "another --out" in err


def test_cases_and_ids(tmp_path):
    a = sw.load_sweep(_write(tmp_path, f"""
base = "{BASE}"
[axes]
reference = ["rigid", "elastic"]
joints.r_knee.stiffness = [1e4, 2e4, 4e4]      # unquoted dotted keys work too
stiffness_scale = [1.0, 2.0]
""", "a.toml"))
    assert len(a.cases) == 12 and len({c.id for c in a.cases}) == 12
    b = sw.load_sweep(_write(tmp_path, f"""
base = "{BASE}"
[axes]
stiffness_scale = [2.0, 1.0]
"joints.r_knee.stiffness" = [10000.0, 40000.0]
reference = ["elastic", "rigid"]
[options]
intervals = 10
""", "b.toml"))
    # the id is a hash of the case's values: independent of axis order and number spelling
    assert {c.id for c in b.cases} < {c.id for c in a.cases}
    c = next(c for c in b.cases if c.values["stiffness_scale"] == 2.0 and c.kind == "elastic"
             and c.values["joints.r_knee.stiffness"] == 1e4)
    assert c.overrides == {"joints.r_knee.stiffness": 1e4} and c.scales == {"stiffness": 2.0}
    # a case shares its rigid reference with those differing only in springs / kind
    keys = {sw.rigid_key(sw.case_spec(b, x)) for x in b.cases}
    assert len(keys) == 1
    # the stiffness scale multiplies the TRUE stiffness of every elastic joint
    p = sw.load_case_problem(sw.case_spec(b, c))
    p0 = ft.load_problem(BASE)
    for j, j0 in zip(p.robot.joints, p0.robot.joints):
        want = j0.stiffness * (2.0 if j0.type in ("AE", "LE") else 1.0)
        if j.name == "r_knee":
            want = 2.0e4
        assert j.stiffness == pytest.approx(want), j.name
    # random samples: reproducible with the seed, crossed with the axes, inside the ranges
    text = f"""
base = "{BASE}"
[axes]
reference = ["rigid", "elastic"]
[random]
n = 5
seed = 3
[random.ranges]
"reference.elasticity_estimate" = [0.6, 1.4]
"transcription.intervals" = [8, 12]
"""
    r1 = sw.load_sweep(_write(tmp_path, text, "r1.toml"))
    r2 = sw.load_sweep(_write(tmp_path, text, "r2.toml"))
    assert [c.id for c in r1.cases] == [c.id for c in r2.cases] and len(r1.cases) == 10
    for c in r1.cases:
        assert 0.6 <= c.values["reference.elasticity_estimate"] <= 1.4
        assert c.values["transcription.intervals"] in range(8, 13)
    r3 = sw.load_sweep(_write(tmp_path, text.replace("seed = 3", "seed = 4"), "r3.toml"))
    assert {c.id for c in r3.cases}.isdisjoint({c.id for c in r1.cases})


def test_summary_figures(tmp_path):
    sweep = sw.load_sweep(_write(tmp_path, f"""
base = "{BASE}"
[axes]
stiffness_scale = [0.5, 1.0, 2.0]
"reference.elasticity_estimate" = [0.8, 1.0]
reference = ["rigid", "elastic"]
"""))
    rows = []
    for i, c in enumerate(sweep.cases):
        rows.append({**c.values, "case_id": c.id, "ok": i != 3,
                     "zmp_error_max": (0.2 if c.kind == "rigid" else 0.004)
                     / c.values["stiffness_scale"]})
    figs = sw.summary_figures(rows, sweep)
    assert set(figs) == {"zmp_error_max_vs_stiffness_scale", "zmp_error_max_heatmap"}
    from matplotlib.figure import Figure
    assert all(isinstance(f, Figure) for f in figs.values())
    assert len(figs["zmp_error_max_heatmap"].axes) == 4          # 2 panels + 2 colour bars
    from flexitraj.plots import save_figures
    assert all(p.stat().st_size > 0 for p in save_figures(figs, tmp_path / "fig"))


def test_cli_parser():
    p = argparse.ArgumentParser(prog="flexitraj")
    sub = p.add_subparsers(dest="command")
    add_sweep_parser(sub)
    a = p.parse_args(["sweep", "sweeps/example.toml", "--out", "o", "--workers", "3"])
    assert a.command == "sweep" and a.workers == 3 and a.scheduler is None
    assert callable(getattr(cli_commands, a.command))           # what the CLI dispatches to
    a = p.parse_args(["sweep", "x.toml", "--out", "o", "--scheduler", "tcp://h:8786"])
    assert a.scheduler == "tcp://h:8786" and a.workers is None
    ex = sw.load_sweep(ROOT / "sweeps" / "example.toml")
    assert len(ex.cases) == 6 and ex.options["intervals"] == 25


def test_progress(monkeypatch):
    import io
    import sys
    import types
    monkeypatch.setitem(sys.modules, "tqdm", None)          # not installed: a plain line
    out = io.StringIO()
    bar = sw.Progress(3, stream=out)
    bar.update(True)
    bar.update(False)
    bar.close()
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("sweep: 1/3 done, 0 failed")
    assert lines[1].startswith("sweep: 2/3 done, 1 failed") and lines[1].endswith("left")
    calls = []

    class FakeBar:
        def __init__(self, **kw):
            calls.append(("init", kw["total"]))

        def update(self, n):
            calls.append(("update", n))

        def set_postfix(self, **kw):
            calls.append(("postfix", kw["failed"]))

        def close(self):
            calls.append(("close",))

    monkeypatch.setitem(sys.modules, "tqdm", types.SimpleNamespace(tqdm=FakeBar))
    bar = sw.Progress(2, stream=io.StringIO())
    bar.update(False)
    bar.close()
    assert calls == [("init", 2), ("postfix", 0), ("update", 1), ("postfix", 1), ("close",)]


def test_embedded_cluster_listens_on_loopback_only():
    """Every listening socket of the embedded cluster (scheduler, nanny, worker and, when
    bokeh is installed, the dashboard) is bound to 127.0.0.1, never to all interfaces."""
    psutil = pytest.importorskip("psutil")
    me = psutil.Process()
    before = {c.laddr for c in me.net_connections(kind="inet") if c.status == psutil.CONN_LISTEN}
    cluster = sw.local_cluster(1, dashboard=True)
    try:
        procs = [me] + me.children(recursive=True)
        listening = []
        for p in procs:
            try:
                conns = p.net_connections(kind="inet")
            except (psutil.NoSuchProcess, psutil.AccessDenied):
                continue
            listening += [c.laddr for c in conns
                          if c.status == psutil.CONN_LISTEN and c.laddr not in before]
        ports = {int(a.rsplit(":", 1)[1]) for a in
                 [cluster.scheduler_address] + list(cluster.workers and
                  [w.worker_address for w in cluster.workers.values()])}
    finally:
        cluster.close()
    assert listening, "the cluster opened no listening socket"
    assert {a.ip for a in listening} == {"127.0.0.1"}, listening
    assert ports <= {a.port for a in listening}     # scheduler and worker among them


def test_random_type_draws_are_pinned(tmp_path):
    """The seeded draws of ``[random_types]`` without ``types`` index DRAW_ORDER: the
    same seed gives the same assignments on every machine and after every release."""
    path = _write(tmp_path, f"""
base = "{BASE}"
[random_types]
n = 3
seed = 0
joints = ["r_knee", "l_knee", "r_hip_y", "l_hip_y", "r_ankle_y", "l_ankle_y"]
""", "draws.toml")
    s = sw.load_sweep(path)
    assert s.types_choices[0] == ("AE", "AR", "LE", "LR")
    # the draws of the release before the package layout moved (seed 0)
    assert sw.type_assignments(s)[0] == {"r_knee": "LR", "l_knee": "LE", "r_hip_y": "LE",
                                         "l_hip_y": "AR", "r_ankle_y": "AR", "l_ankle_y": "AE"}
