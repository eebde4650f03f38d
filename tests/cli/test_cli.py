"""The command line end to end (DESIGN §4-§5): every command through
``flexitraj.cli.parser.main([...])`` (and the installed ``flexitraj`` script), exit codes
0 / 2 / 3, the layout and the atomicity of the results folders, determinism, and
a run killed with SIGKILL.

Coarse grids everywhere (``--intervals 10``-``12``); the expensive runs are made
once per module (fixtures) and reused. The optimizer's compiled derivative
functions are cached (``~/.cache/flexitraj``): the first run ever of the file
compiles them (about 30 s per configuration).
"""
from __future__ import annotations

import functools
import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from flexitraj.cli import parser as cli
from flexitraj import results as io
from flexitraj.errors import ProblemError

from paths import BAD, PROBLEMS, ROOT
P13 = PROBLEMS / "halfstep13.toml"
P13_SOFT = PROBLEMS / "halfstep13_soft.toml"
N = "12"                       # collocation intervals of the good runs
N_FAIL = "10"                  # ... of the runs made to fail
NAME = "halfstep13"            # problem.name -> results/<problem>/<run>
# wall-time keys of a reference's stats (they differ between two identical solves)
TIME_KEYS = {"nlp_build_time", "solve_time", "model_build_time", "timing", "coarse_solve_time"}
FIGURES_OF_A_REFERENCE = {"fig07_motor_angles.png", "fig13_zmp_path.png", "stick_figure.png"}


# --------------------------------------------------------------------------- helpers
def run_cli(capsys, *argv) -> tuple[int, str, str]:
    """``cli.main(argv)`` in this process: (exit code, stdout, stderr)."""
    rc = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def script() -> list[str]:
    exe = shutil.which("flexitraj")
    if exe is None:
        pytest.skip("the flexitraj console script is not installed (pip install -e .)")
    return [exe]


def env() -> dict:
    return dict(os.environ, PYTHONUNBUFFERED="1", MPLBACKEND="Agg")


def run_script(*argv, timeout=300) -> subprocess.CompletedProcess:
    return subprocess.run(script() + [str(a) for a in argv], capture_output=True, text=True,
                          timeout=timeout, env=env())


def one_error_line(err: str) -> str:
    """The single non-warning line of stderr (Python warnings may precede it)."""
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert "Traceback" not in err, err
    assert len(lines) == 1, f"expected one line on stderr, got:\n{err}"
    return lines[0]


def tree_digest(folder: Path) -> dict:
    """sha256 of every file under ``folder`` (relative path -> digest)."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def npz(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def meta(folder: Path) -> dict:
    return json.loads((Path(folder) / "meta.json").read_text(encoding="utf-8"))


def assert_complete_run(folder: Path, *, simulation: bool = False):
    """The DESIGN §5 layout of a good run folder."""
    folder = Path(folder)
    assert folder.is_dir(), folder
    assert not (folder / "FAILED").exists()
    m = meta(folder)
    assert m["status"] == "complete" and m["failures"] == []
    assert io.is_complete(folder)
    # the problem file: its hash and a copy of its text
    assert m["problem"]["name"] == NAME
    assert re.fullmatch(r"[0-9a-f]{64}", m["problem"]["sha256"])
    assert Path(m["problem"]["file"]).name == f"{NAME}.toml"
    assert m["problem"]["problem_text"] == P13.read_text(encoding="utf-8")
    # versions of flexitraj, casadi, IPOPT
    for k in ("flexitraj", "casadi", "ipopt"):
        assert m["versions"].get(k), (k, m["versions"])
    # solver status and timings
    assert m["solver_status"]["reference"] == "Solve_Succeeded"
    assert m["timings"]["reference_solve_time"] > 0
    assert m["timings"]["reference_nlp_build_time"] >= 0
    # arrays: no pickle needed
    ref = npz(folder / "reference.npz")
    assert str(ref["status"]) == "Solve_Succeeded" and bool(ref["success"])
    assert all(v.dtype.kind != "O" for v in ref.values())
    assert ref["q"].shape[0] == ref["t"].shape[0] and np.all(np.isfinite(ref["q"]))
    if simulation:
        sim = npz(folder / "simulation.npz")
        assert all(v.dtype.kind != "O" for v in sim.values())
        assert m["solver_status"]["simulation"] == m["simulation"]["status"] == "ok"
        assert m["simulation"]["success"] is True
    else:
        assert not (folder / "simulation.npz").exists()
    figs = {p.name for p in (folder / "figures").glob("*.png")}
    assert FIGURES_OF_A_REFERENCE <= figs, figs
    assert set(m["figures"]) == figs
    for p in (folder / "figures").glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    return m


def assert_failed_run(folder: Path) -> dict:
    """A folder marked failed: FAILED marker, meta status failed, never complete."""
    folder = Path(folder)
    assert folder.is_dir(), folder
    assert (folder / "FAILED").is_file() and (folder / "FAILED").read_text().strip()
    m = meta(folder)
    assert m["status"] == "failed" and m["failures"]
    assert not io.is_complete(folder)
    assert not io.load(folder).complete
    return m


def no_leftovers(parent: Path):
    hidden = [p.name for p in Path(parent).iterdir() if p.name.startswith(".")]
    assert hidden == [], hidden


def parse_bad_expectations() -> dict:
    import tomllib
    return tomllib.loads((BAD / "EXPECTED.toml").read_text(encoding="utf-8"))


# --------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def results(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("results")


def _main(*argv) -> int:
    return cli.main([str(a) for a in argv])


@pytest.fixture(scope="module")
def rigid_run(results) -> Path:
    rc = _main("optimize", P13, "--reference", "rigid", "--intervals", N, "--quiet",
               "--results", results, "--run", "rigid")
    assert rc == 0
    return results / NAME / "rigid"


@pytest.fixture(scope="module")
def elastic_run(results) -> Path:
    rc = _main("optimize", P13, "--reference", "elastic", "--intervals", N, "--quiet",
               "--results", results, "--run", "elastic")
    assert rc == 0
    return results / NAME / "elastic"


@pytest.fixture(scope="module")
def simulate_run(results, elastic_run) -> Path:
    rc = _main("simulate", P13, "--reference-result", elastic_run, "--quiet",
               "--results", results, "--run", "sim")
    assert rc == 0
    return results / NAME / "sim"


@pytest.fixture(scope="module")
def compare_run(results) -> Path:
    rc = _main("compare", P13, "--intervals", N, "--quiet", "--results", results,
               "--run", "cmp")
    assert rc == 0
    return results / NAME / "cmp"


# =========================================================================== 1. every command
@pytest.mark.parametrize("problem", [P13, P13_SOFT], ids=["halfstep13", "halfstep13_soft"])
def test_model_text_markdown_latex(capsys, problem):
    import flexitraj as ft
    m = ft.build_model(ft.load_problem(problem).robot)
    rc, out, err = run_cli(capsys, "model", problem)
    assert rc == 0 and err == ""
    counts = {t: len(getattr(m, f"index_{t}")) for t in ("AE", "LE", "AR")}
    assert re.search(rf"eo\s*=\s*{counts['AE']}\b", out), out
    assert re.search(rf"ne\s*=\s*{counts['LE']}\b", out), out
    assert re.search(rf"nr\s*=\s*{counts['AR']}\b", out), out
    assert f"nx = 2*{m.n}" in out and "(14)" in out and "(17)" in out
    rc, md, _ = run_cli(capsys, "model", problem, "--markdown")
    assert rc == 0 and "| block |" in md and "(15) AE" in md
    rc, tex, _ = run_cli(capsys, "model", problem, "--latex")
    assert rc == 0 and r"\begin{align}" in tex and r"\end{align}" in tex


def test_model_set_changes_structure(capsys):
    rc, out, _ = run_cli(capsys, "model", P13, "--set", 'joints.l_knee.type="AE"')
    assert rc == 0 and re.search(r"eo\s*=\s*7\b", out), out


@pytest.mark.parametrize("problem", [P13, P13_SOFT], ids=["halfstep13", "halfstep13_soft"])
@pytest.mark.parametrize("mujoco_flag", [False, True], ids=["urdf", "mujoco"])
def test_export_urdf_loads_in_pinocchio(capsys, tmp_path, problem, mujoco_flag):
    pin = pytest.importorskip("pinocchio")
    import flexitraj as ft
    out = tmp_path / "robot.urdf"
    argv = ["export-urdf", problem, "-o", out] + (["--mujoco"] if mujoco_flag else [])
    rc, stdout, err = run_cli(capsys, *argv)
    assert rc == 0 and f"wrote {out}" in stdout
    assert [p.name for p in tmp_path.iterdir()] == ["robot.urdf"]      # no temp file left
    text = out.read_text()
    model = pin.buildModelFromXML(text)
    fm = ft.build_model(ft.load_problem(problem).robot)
    n = fm.n
    assert model.nq == model.nv == n           # LR joints fixed, every other one revolute
    if not mujoco_flag:
        data = model.createData()
        total = sum(model.inertias[i].mass for i in range(model.njoints))
        assert total == pytest.approx(fm.total_mass, rel=1e-9)
        H = pin.crba(model, data, pin.neutral(model))
        assert np.all(np.linalg.eigvalsh((H + H.T) / 2) > 0)
    else:
        mujoco = pytest.importorskip("mujoco")
        mj = mujoco.MjModel.from_xml_string(text)
        assert mj.nq == n
    # stdout variant: the same text
    rc, stdout, _ = run_cli(capsys, *[a for a in argv if a not in ("-o", out)])
    assert rc == 0 and stdout == text


def test_optimize_rigid_layout(rigid_run):
    m = assert_complete_run(rigid_run)
    assert m["reference"]["kind"] == "rigid"
    ref = npz(rigid_run / "reference.npz")
    assert int(ref["intervals"]) == int(N) and str(ref["scheme"]) == "hermite-simpson"
    # rigid: theta° = q° on the motors, xi° = 0
    assert np.all(ref["xi"] == 0)
    # the problem copy is the file's text
    assert "halfstep13" in m["problem"]["name"]
    assert m["info"]["command"].startswith("flexitraj optimize")
    no_leftovers(rigid_run.parent)


def test_optimize_end_refinement_reaches_the_grid(results):
    """``--end-refinement`` grades the saved grid (narrow end intervals)."""
    rc = _main("optimize", P13, "--reference", "rigid", "--intervals", N, "--quiet",
               "--end-refinement", "4", "--results", results, "--run", "graded")
    assert rc == 0
    ref = npz(results / NAME / "graded" / "reference.npz")
    knots = np.asarray(ref["colloc_t"])[::2]
    h = np.diff(knots)
    assert knots.size == int(N) + 1 and h.max() / h.min() > 3.0, h


def test_optimize_elastic_layout(elastic_run):
    m = assert_complete_run(elastic_run)
    assert m["reference"]["kind"] == "elastic"
    ref = npz(elastic_run / "reference.npz")
    assert np.max(np.abs(ref["xi"])) > 1e-4          # the springs deflect
    assert np.all(np.isfinite(ref["u"]))
    rec = io.load(elastic_run)
    assert rec.complete and rec.reference.kind == "elastic"


def test_optimize_warm_start_and_force_replace(capsys, results, rigid_run):
    """--warm-start from a saved rigid run; the target folder exists (a copy of the rigid
    run) and --force replaces it atomically."""
    target = results / NAME / "ws"
    shutil.copytree(rigid_run, target)
    before = tree_digest(target)
    rc, out, err = run_cli(capsys, "optimize", P13, "--reference", "elastic", "--warm-start",
                           rigid_run, "--intervals", N, "--quiet", "--results", results,
                           "--run", "ws")
    assert rc == 2 and "--force" in one_error_line(err) and str(target) in err
    assert tree_digest(target) == before              # untouched without --force
    rc, out, err = run_cli(capsys, "optimize", P13, "--reference", "elastic", "--warm-start",
                           rigid_run, "--intervals", N, "--quiet", "--results", results,
                           "--run", "ws", "--force")
    assert rc == 0, err
    m = assert_complete_run(target)
    assert m["reference"]["kind"] == "elastic"           # replaced
    assert "--warm-start" in m["info"]["command"]
    no_leftovers(target.parent)


def test_simulate_reference_result(simulate_run, elastic_run):
    m = assert_complete_run(simulate_run, simulation=True)
    sim = npz(simulate_run / "simulation.npz")
    assert sim["t"][-1] == pytest.approx(0.75, abs=2e-3)
    assert np.all(np.isfinite(sim["q"])) and np.all(np.isfinite(sim["zmp"]))
    # the reference of the simulated run is the saved one, bit for bit
    a, b = npz(elastic_run / "reference.npz"), npz(simulate_run / "reference.npz")
    for k in ("colloc_q", "colloc_v", "colloc_a", "q", "u", "theta"):
        assert np.array_equal(a[k], b[k]), k
    assert m["metrics"]["tracking"]


def test_compare_folders(compare_run):
    parent = compare_run.parent
    for kind in ("rigid", "elastic"):
        m = assert_complete_run(parent / f"cmp-{kind}", simulation=True)
        assert m["reference"]["kind"] == kind
    m = meta(compare_run)
    assert m["status"] == "complete" and io.is_complete(compare_run)
    assert set(m["info"]["runs"]) == {"rigid", "elastic"}
    assert (compare_run / "figures" / "zmp_overlay.png").read_bytes()[:4] == b"\x89PNG"
    csv = (compare_run / "metrics.csv").read_text().splitlines()
    assert len(csv) > 5 and "rigid" in csv[0] and "elastic" in csv[0]
    md = (compare_run / "metrics.md").read_text()
    assert md.startswith("| metric |") and "| rigid | elastic |" in md
    # the seed's result: the rigid reference throws the ZMP of the elastic robot far from
    # ZMP°, the elastic one keeps it close -- at this coarse grid too. (Since the half step
    # bounds the trunk tilt and the ZMP° rate, the rigid reference's ZMP no longer leaves
    # the foot of this robot; the elastic one's never does.)
    track = m["metrics"]
    assert track["rigid"]["zmp_error_max"] > 0.02                     # m
    assert track["elastic"]["zmp_excursion_max"] == 0.0
    assert track["elastic"]["zmp_error_max"] < track["rigid"]["zmp_error_max"] / 20
    no_leftovers(parent)


def test_compare_tables_written_before_publishing(capsys, tmp_path, monkeypatch, compare_run):
    """metrics.csv / metrics.md are part of the comparison folder when it appears: a failure
    while writing them leaves no comparison folder that looks complete, and none of its two
    run folders either (published together). (The solves and simulations are replaced by
    the saved ones of the compare fixture.)"""
    from flexitraj.analysis import metrics as analysis
    from flexitraj.cli import commands
    parent = compare_run.parent
    refs = {k: io.load(parent / f"cmp-{k}", exact=True).reference for k in ("rigid", "elastic")}
    sims = {k: io.load(parent / f"cmp-{k}").simulation for k in ("rigid", "elastic")}
    monkeypatch.setattr(commands, "_synthesize", lambda problem, args, kind, warm=None: refs[kind])
    monkeypatch.setattr(commands, "_simulate", lambda problem, ref, args: sims[ref.kind])

    def disk_full(rows, path):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(analysis, "to_csv", disk_full)
    with pytest.raises(OSError):
        cli.main(["compare", str(P13), "--quiet", "--results", str(tmp_path), "--run", "c"])
    capsys.readouterr()
    folder = tmp_path / NAME
    # the three folders are published together, at the end: none of them appeared
    assert not folder.exists() or sorted(p.name for p in folder.iterdir()) == []


def test_plot_redraws_atomically(capsys, tmp_path, rigid_run, compare_run):
    # a copy: the other tests keep reading the original
    folder = tmp_path / NAME / "plotme"
    shutil.copytree(rigid_run, folder)
    for p in (folder / "figures").glob("*.png"):
        p.unlink()
    (folder / "figures" / "stale.png").write_bytes(b"\x89PNG\r\n\x1a\nstale")
    ref_before = (folder / "reference.npz").read_bytes()
    rc, out, err = run_cli(capsys, "plot", folder)
    assert rc == 0, err
    figs = {p.name for p in (folder / "figures").glob("*.png")}
    assert FIGURES_OF_A_REFERENCE <= figs
    assert (folder / "reference.npz").read_bytes() == ref_before
    assert io.is_complete(folder)
    assert meta(folder)["problem"] == meta(rigid_run)["problem"]     # the record as saved
    no_leftovers(folder.parent)
    # a comparison folder keeps its tables
    cmp_copy = tmp_path / NAME / "cmp"
    shutil.copytree(compare_run, cmp_copy)
    tables = {n: (cmp_copy / n).read_bytes() for n in ("metrics.csv", "metrics.md")}
    rc, out, err = run_cli(capsys, "plot", cmp_copy)
    assert rc == 0, err
    for n, data in tables.items():
        assert (cmp_copy / n).read_bytes() == data, n
    assert (cmp_copy / "figures" / "zmp_overlay.png").is_file()
    no_leftovers(cmp_copy.parent)


def _files_and_figures(folder: Path) -> tuple[set, list]:
    return ({str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()},
            list(meta(folder).get("figures") or []))


def test_plot_keeps_every_file_of_every_kind(capsys, tmp_path, rigid_run, elastic_run,
                                             simulate_run, compare_run):
    """``plot`` on each kind of run folder (optimize rigid / elastic, simulate, compare and
    its two runs, a failure note) removes no file and no ``meta.json`` figure entry, and
    draws again what that kind makes: a comparison's GIF too."""
    parent = tmp_path / NAME
    parent.mkdir()
    kinds = {"rigid": rigid_run, "elastic": elastic_run, "sim": simulate_run,
             "cmp": compare_run, "cmp-rigid": compare_run.parent / "cmp-rigid",
             "cmp-elastic": compare_run.parent / "cmp-elastic"}
    for name, src in kinds.items():
        shutil.copytree(src, parent / name)
    # the copied comparison names its own runs (info.runs: the fixture's folders)
    assert (compare_run / "figures" / "halfstep.gif").is_file()
    assert "halfstep.gif" in meta(compare_run)["figures"]
    # a failure note: meta.json and FAILED only
    note = parent / "note"
    note.mkdir()
    (note / "FAILED").write_text("rigid reference: out of reach\n")
    m = dict(meta(rigid_run), status="failed", failures=["rigid reference: out of reach"],
             figures=[], files={})
    m.pop("reference", None)
    (note / "meta.json").write_text(json.dumps(m))
    made = {"rigid": FIGURES_OF_A_REFERENCE, "elastic": FIGURES_OF_A_REFERENCE,
            "sim": FIGURES_OF_A_REFERENCE | {"fig08_motor_error.png", "link_error.png"},
            "cmp-rigid": FIGURES_OF_A_REFERENCE, "cmp-elastic": FIGURES_OF_A_REFERENCE,
            "cmp": {"zmp_overlay.png", "halfstep.gif"}, "note": set()}
    for name, figures in made.items():
        folder = parent / name
        # something plot did not make is kept too
        (folder / "figures").mkdir(exist_ok=True)
        (folder / "figures" / "mine.png").write_bytes(b"\x89PNG\r\n\x1a\nmine")
        (folder / "notes.txt").write_text("my notes")
        m = meta(folder)
        m["figures"] = list(m.get("figures") or []) + ["mine.png"]
        (folder / "meta.json").write_text(json.dumps(m))
        for f in figures:                   # drawn again: a stale copy is replaced
            (folder / "figures" / f).write_bytes(b"stale")
        files, entries = _files_and_figures(folder)
        rc, out, err = run_cli(capsys, "plot", folder)
        assert rc == 0, (name, err)
        assert "Traceback" not in err
        files_after, entries_after = _files_and_figures(folder)
        assert files <= files_after, (name, files - files_after)
        assert entries_after[:len(entries)] == entries, name
        assert figures <= set(entries_after), (name, entries_after)
        for f in figures:
            data = (folder / "figures" / f).read_bytes()
            assert data != b"stale", (name, f)
            assert data[:4] in (b"\x89PNG", b"GIF8"), (name, f)
        assert (folder / "figures" / "mine.png").read_bytes().endswith(b"mine")
        assert (folder / "notes.txt").read_text() == "my notes"
        assert meta(folder)["status"] == meta(kinds.get(name, note))["status"]
    no_leftovers(parent)


def _view_page(path: Path) -> tuple[dict, dict]:
    """The scene summary and the animation clips ``{path: clip}`` of a view page."""
    import base64
    import umsgpack
    page = path.read_text(encoding="utf-8")
    scene = json.loads(re.search(r"var SCENE = (.*?);\n", page).group(1))
    block = re.search(r"var COMMANDS = \[(.*?)\];", page, re.S).group(1)
    cmds = [umsgpack.unpackb(base64.b64decode(c)) for c in re.findall(r'"([^"]+)"', block)]
    (anim,) = [c for c in cmds if c["type"] == "set_animation"]
    return scene, {a["path"]: a["clip"] for a in anim["animations"]}


def test_view_of_every_kind_of_run(capsys, tmp_path, rigid_run, simulate_run, compare_run):
    pytest.importorskip("meshcat")
    from flexitraj.analysis.metrics import model_positions
    robots = {rigid_run: ["rigid reference"],
              simulate_run: ["elastic reference", "robot under the elastic reference"],
              compare_run: ["rigid reference", "robot under the rigid reference",
                            "elastic reference", "robot under the elastic reference"]}
    pages = {}
    for folder, labels in robots.items():
        out = tmp_path / f"{folder.name}.html"
        rc, o, err = run_cli(capsys, "view", folder, "-o", out, "--fps", "25")
        assert rc == 0, err
        assert f"wrote {out} ({len(labels)} robot" in o
        scene, pages[folder] = _view_page(out)
        assert [r["label"] for r in scene["robots"]] == labels
    # the simulated robot stands where the model puts it with the simulation's own q
    rec = io.load(simulate_run)
    sim, model = rec.simulation, rec.reference.model
    clips = pages[simulate_run]
    frames = model_positions(model, np.asarray(sim.q))[0]
    for i, joint in enumerate(model.robot.joints):
        clip = clips[f"/flexitraj/robot under the elastic reference/nodes/{joint.name}"]
        keys = clip["tracks"][0]["keys"]
        k = np.rint(np.array([x["time"] for x in keys]) / clip["fps"] / 1e-3).astype(int)
        np.testing.assert_allclose([x["value"] for x in keys], frames[k, i], atol=1e-9)
    # compare and simulate wrote theirs beside their figures: the same scene
    for folder in (simulate_run, compare_run):
        scene, _ = _view_page(folder / "view.html")
        assert [r["label"] for r in scene["robots"]] == robots[folder], folder
        assert 1.0e6 < (folder / "view.html").stat().st_size < 4.0e6
        assert io.load(folder) is not None
    # by default the page goes into the run folder, which stays a loadable run
    copy = tmp_path / NAME / "viewme"
    shutil.copytree(rigid_run, copy)
    rc, o, err = run_cli(capsys, "view", copy)
    assert rc == 0, err
    assert (copy / "view.html").is_file() and io.load(copy).reference is not None
    no_leftovers(copy)


def test_simulate_no_view(capsys, results, elastic_run):
    """``--no-view``: the run without its page (a half step's simulate)."""
    rc, out, err = run_cli(capsys, "simulate", P13, "--reference-result", elastic_run,
                           "--quiet", "--results", results, "--run", "sim-noview",
                           "--no-view")
    assert rc == 0, err
    folder = results / NAME / "sim-noview"
    assert io.load(folder).simulation is not None and not (folder / "view.html").exists()


def test_view_refuses_bad_input(capsys, tmp_path, rigid_run):
    pytest.importorskip("meshcat")
    rc, out, err = run_cli(capsys, "view", tmp_path / "nothing")
    assert rc == 2 and "RESULT" in err and len(err.strip().splitlines()) == 1, err
    target = tmp_path / "no" / "such" / "view.html"
    rc, out, err = run_cli(capsys, "view", rigid_run, "-o", target)
    assert rc == 2 and "--output" in err and str(target) in err, err
    assert not target.parent.exists()
    for option, value in (("--fps", "0"), ("--fps", "-5"), ("--fps", "x"), ("--fps", "2000"),
                          ("--time", "-1"), ("--time", "nan")):
        with pytest.raises(SystemExit) as exc:
            cli.main(["view", str(rigid_run), option, value])
        assert exc.value.code == 2
    capsys.readouterr()


def test_plot_laws_and_sweep_folders(capsys, tmp_path):
    """``plot`` on a control-law comparison (``compare --laws --out``) and on its sweep
    folder: the figures drawn again from the tables, no file removed."""
    out = tmp_path / "laws"
    rc, _, err = run_cli(capsys, "compare", P13, "--laws", "pd", "--estimates", "1.0",
                         "--workers", "0", "--intervals", "8", "--quiet", "--out", out)
    assert rc == 0, err
    laws_png = out / "figures" / "laws.png"
    laws_png.write_bytes(b"stale")
    for folder in (out, out / "sweep"):
        before = {str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()}
        rc, stdout, err = run_cli(capsys, "plot", folder)
        assert rc == 0, err
        assert "Traceback" not in err and "redrew" in stdout
        after = {str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()}
        assert before <= after, before - after
    assert laws_png.read_bytes()[:4] == b"\x89PNG"
    assert list((out / "sweep" / "figures").glob("*.png"))
    assert not [p for p in out.rglob(".*")]


def test_console_script(tmp_path):
    """The installed ``flexitraj`` script: success, and exit 2 with one line."""
    r = run_script("model", P13, timeout=120)
    assert r.returncode == 0 and "AE (active, elastic)" in r.stdout, r.stderr
    out = tmp_path / "h.urdf"
    r = run_script("export-urdf", P13, "-o", out, timeout=120)
    assert r.returncode == 0 and out.is_file()
    r = run_script("model", P13, "--set", "task.duration=-1", timeout=120)
    assert r.returncode == 2
    line = one_error_line(r.stderr)
    assert "halfstep13.toml" in line and "task.duration" in line


# =========================================================================== 2. exit codes
BAD_FILES = ["problem_duration_negative.toml", "problem_unknown_swing_point.toml",
             "problem_syntax_error.toml", "problem_missing_robot_file.toml",
             "problem_override_unknown_joint.toml", "robot_cycle.toml",
             "robot_negative_mass.toml", "robot_unknown_type_Ae.toml",
             "problem_urdf_loop.toml", "problem_urdf_unknown_root.toml"]


@pytest.mark.parametrize("name", BAD_FILES)
def test_bad_file_exit_2_one_line(capsys, name):
    expected = parse_bad_expectations()[name]
    for command in ("model", "optimize"):
        argv = [command, BAD / name] + (["--quiet", "--results", "/nonexistent-never-written"]
                                        if command == "optimize" else [])
        rc, out, err = run_cli(capsys, *argv)
        assert rc == 2, (command, out, err)
        line = one_error_line(err)
        assert line.startswith("flexitraj: error: ")
        assert str(BAD / expected.get("file", name)) in line or expected.get("file", name) in line
        assert expected["fragment"] in line
        if expected["field"]:
            assert expected["field"] in line
    assert not Path("/nonexistent-never-written").exists()


@pytest.mark.parametrize("setting, field, fragment", [
    ("task.duration=-1", "task.duration", "> 0"),
    ("task.swing_point=nope", "task.swing_point", "nope"),        # not TOML: a bare word
    ('task.swing_point="nope"', "task.swing_point", "unknown point"),
    ("task.start=[1,2]", "task.start", "3"),
    ("task.bogus=1", "task.bogus", "unknown key"),
    ("task.duration=__import__('os')", "task.duration", "expected a number"),
])
def test_bad_set_exit_2(capsys, tmp_path, setting, field, fragment):
    rc, out, err = run_cli(capsys, "optimize", P13, "--set", setting, "--intervals", N,
                           "--quiet", "--results", tmp_path)
    assert rc == 2
    line = one_error_line(err)
    assert "halfstep13.toml" in line and field in line and fragment in line, line
    assert list(tmp_path.iterdir()) == []          # nothing written


@pytest.mark.parametrize("extra, field", [
    (["--set", "solver.name=snopt"], "solver.name"),
    (["--set", "solver.name=fatrop", "--scheme", "trapezoidal"], "solver.name"),
])
def test_bad_solver_exit_2(capsys, tmp_path, extra, field):
    """A solver the scheme cannot take is refused, also when --scheme asks for it."""
    rc, out, err = run_cli(capsys, "optimize", P13, *extra, "--intervals", N, "--quiet",
                           "--results", tmp_path)
    assert rc == 2
    line = one_error_line(err)
    assert "halfstep13.toml" in line and field in line, line
    assert list(tmp_path.iterdir()) == []          # nothing written


@pytest.mark.parametrize("argv", [["compare", "--laws", "pd"]])
def test_walk_laws_table_refused(capsys, tmp_path, argv):
    """The laws-and-estimates table is the half step's: on a walk it is refused with one
    line naming the file and the field, and nothing written."""
    rc, out, err = run_cli(capsys, argv[0], PROBLEMS / "walk13.toml", *argv[1:], "--quiet",
                           "--results", tmp_path)
    assert rc == 2
    line = one_error_line(err)
    assert "walk13.toml" in line and "task.kind" in line, line
    assert list(tmp_path.iterdir()) == []


def test_walk_bad_scheme_exit_2(capsys, tmp_path):
    rc, out, err = run_cli(capsys, "optimize", PROBLEMS / "walk13.toml", "--scheme",
                           "trapezoidal", "--quiet", "--results", tmp_path)
    assert rc == 2
    line = one_error_line(err)
    assert "walk13.toml" in line and "--scheme" in line, line
    assert list(tmp_path.iterdir()) == []


def test_optimize_and_plot_a_walk(capsys, tmp_path):
    """optimize on a walk (one step with its double supports, a coarse grid): exit 0, a
    run folder with walk.npz, its metrics and the walk's figures; plot draws them again."""
    rc, out, err = run_cli(capsys, "optimize", PROBLEMS / "walk13.toml", "--set",
                           "task.steps=1", "--intervals", "6", "--quiet", "--results",
                           tmp_path, "--run", "w")
    assert rc == 0, err
    folder = tmp_path / "walk13" / "w"
    assert (folder / "walk.npz").is_file()
    meta = json.loads((folder / "meta.json").read_text())
    assert meta["status"] == "complete" and meta["format_version"] == 2
    assert meta["reference"]["walk"] and len(meta["reference"]["phases"]) == 3
    assert meta["metrics"]["reference"]["zmp_outside_support_max"] == 0.0
    assert set(meta["figures"]) >= {"walk_top.png", "walk_stick.png", "walk_feet.png"}
    assert "max ZMP° outside the support polygon" in out
    before = (folder / "figures" / "walk_top.png").stat().st_mtime_ns
    rc, out, err = run_cli(capsys, "plot", folder)
    assert rc == 0, err
    assert (folder / "figures" / "walk_top.png").stat().st_mtime_ns != before
    # the saved walk in closed loop on flexitraj's plant: the tracking table and its figure
    rc, out, err = run_cli(capsys, "simulate", PROBLEMS / "walk13.toml", "--set",
                           "task.steps=1", "--reference-result", folder, "--quiet",
                           "--results", tmp_path, "--run", "s")
    assert rc == 0, err
    assert "max ZMP error [mm]" in out and "| status | ok |" in out
    meta = json.loads((tmp_path / "walk13" / "s" / "meta.json").read_text())
    loop = meta["metrics"]["closed_loop"]
    assert loop["success"] and loop["closure_residual_max"] < 1e-6
    assert loop["link_error_max"] < 0.05 and loop["touchdown_speed_max"] is not None
    assert "walk_tracking.png" in meta["figures"]
    assert (tmp_path / "walk13" / "s" / "view.html").stat().st_size > 1e5   # its 3D view


@pytest.mark.parametrize("argv", [
    ["frobnicate", str(P13)],
    ["model", str(P13), "--bogus"],
    ["optimize", str(P13), "--reference", "soft"],
    ["optimize", str(P13), "--intervals", "0"],       # 0 is not "the default"
    ["optimize", str(P13), "--intervals", "ten"],
    ["optimize", str(P13), "--scheme", "euler"],
    ["optimize", str(P13), "--end-refinement", "0.5"],
    ["optimize", str(P13), "--end-refinement", "fine"],
    ["compare", str(P13), "--laws", "pd", "--workers", "-1", "--out", "x"],
    ["sweep", "x.toml", "--out", "x", "--workers", "-2"],
    [],
])
def test_usage_errors_exit_2(capsys, argv):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "usage: flexitraj" in err and "Traceback" not in err


@pytest.mark.parametrize("argv, option", [
    (["plot", "{tmp}/nothere"], "RESULT"),
    (["optimize", str(P13), "--warm-start", "{tmp}/nothere", "--quiet"], "--warm-start"),
    (["simulate", str(P13), "--reference-result", "{tmp}/nothere", "--quiet"],
     "--reference-result"),
    (["optimize", str(P13), "--run", "../escape", "--quiet"], "--run"),
    (["export-urdf", str(P13), "-o", "{tmp}/no/such/dir/r.urdf"], "--output"),
])
def test_bad_paths_exit_2(capsys, tmp_path, argv, option):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    if argv[0] in ("optimize", "simulate"):
        argv += ["--results", str(tmp_path / "res")]
    rc, out, err = run_cli(capsys, *argv)
    assert rc == 2
    assert option in one_error_line(err)
    assert not (tmp_path / "res").exists() or not any((tmp_path / "res").rglob("meta.json"))


def test_results_folder_that_cannot_be_made_exit_2(capsys, tmp_path, monkeypatch):
    """``--results`` under a file: refused before any work, nothing created."""
    import flexitraj.ocp.synthesis as ocp
    monkeypatch.setattr(ocp, "synthesize", lambda *a, **k: pytest.fail("the optimizer ran"))
    (tmp_path / "afile").write_text("x")
    for command in ("optimize", "simulate", "compare"):
        rc, out, err = run_cli(capsys, command, P13, "--quiet", "--results",
                               tmp_path / "afile" / "res")
        assert rc == 2, (command, err)
        line = one_error_line(err)
        assert "--results" in line and "is a file" in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def test_warm_start_from_a_folder_without_reference(capsys, tmp_path, compare_run):
    rc, out, err = run_cli(capsys, "optimize", P13, "--warm-start", compare_run, "--quiet",
                           "--results", tmp_path)
    assert rc == 2 and "holds no reference" in one_error_line(err)


def test_debug_shows_traceback(capsys):
    bad = BAD / "problem_duration_negative.toml"
    with pytest.raises(ProblemError):
        cli.main(["--debug", "model", str(bad)])            # global flag, before the command
    with pytest.raises(ProblemError):
        cli.main(["model", str(bad), "--debug"])            # after the command
    r = run_script("--debug", "model", bad, timeout=120)
    assert r.returncode not in (0, 2) and "Traceback" in r.stderr
    assert "ProblemError" in r.stderr and "task.duration" in r.stderr
    r = run_script("model", bad, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr


def test_static_pose_out_of_reach_exit_3(capsys, results):
    """B far out of reach: no static posture -> exit 3, IPOPT's status printed, a folder
    marked failed holding the error."""
    rc, out, err = run_cli(capsys, "optimize", P13, "--set", "task.end=[3.0,0.2,0.0]",
                           "--intervals", N_FAIL, "--quiet", "--results", results,
                           "--run", "far")
    assert rc == 3
    assert "Traceback" not in err
    assert re.search(r"flexitraj: failed: no static posture puts l_sole at .*out of reach\? "
                     r"\(status: \w+\)", err), err
    status = re.search(r"\(status: (\w+)\)", err).group(1)
    assert status != "Solve_Succeeded"
    folder = results / NAME / "far"
    m = assert_failed_run(folder)
    assert m["solver_status"]["reference"] == status
    assert "out of reach" in m["info"]["error"]
    assert not (folder / "reference.npz").exists()       # nothing presented as a reference
    # plot on it: nothing to draw, and it stays failed
    rc, out, err = run_cli(capsys, "plot", folder)
    assert rc == 0, err
    assert assert_failed_run(folder)["failures"] == m["failures"]


def test_ipopt_infeasible_exit_3(capsys, results):
    """A torque limit of 0.01 N m cannot hold the robot up: IPOPT reports the problem
    infeasible -> exit 3, status printed, the last iterate kept in a folder marked failed."""
    rc, out, err = run_cli(capsys, "optimize", P13, "--set", "task.torque_limit=0.01",
                           "--intervals", N_FAIL, "--quiet", "--results", results,
                           "--run", "weak")
    assert rc == 3
    assert "Traceback" not in err
    m_err = re.search(r"flexitraj: failed: the rigid reference did not converge; most "
                      r"violated: (.+) \(status: (\w+)\)", err)
    assert m_err, err
    assert "torque limit" in m_err.group(1)
    status = m_err.group(2)
    assert status in ("Infeasible_Problem_Detected", "Restoration_Failed",
                      "Maximum_Iterations_Exceeded", "Local_Infeasibility")
    folder = results / NAME / "weak"
    m = assert_failed_run(folder)
    assert m["solver_status"]["reference"] == status
    ref = npz(folder / "reference.npz")                 # diagnostics: the last iterate
    assert not bool(ref["success"]) and str(ref["status"]) == status
    assert "Solve_Succeeded" not in out and "saved" not in out   # no summary, no "saved"


def test_ipopt_max_iter_exit_3(capsys, results, monkeypatch):
    """IPOPT stopped by its iteration limit: a failure, never a reference."""
    import flexitraj.ocp.synthesis as ocp
    monkeypatch.setattr(ocp, "synthesize", functools.partial(ocp.synthesize, max_iter=3))
    rc, out, err = run_cli(capsys, "optimize", P13, "--intervals", N_FAIL, "--quiet",
                           "--results", results, "--run", "maxiter")
    assert rc == 3
    assert "(status: Maximum_Iterations_Exceeded)" in err and "Traceback" not in err
    m = assert_failed_run(results / NAME / "maxiter")
    assert m["solver_status"]["reference"] == "Maximum_Iterations_Exceeded"
    assert "reference: solver status 'Maximum_Iterations_Exceeded'" in \
        (results / NAME / "maxiter" / "FAILED").read_text()


def test_simulation_diverges_exit_3(capsys, results, elastic_run):
    """A 2 ms control period is beyond the sampling limit 2 I/(Kv + B) = 1.31 ms of the
    velocity loop: the closed loop diverges -> exit 3 with the time of failure, the partial
    run saved and marked failed."""
    with pytest.warns(RuntimeWarning, match="stability limit"):
        rc, out, err = run_cli(capsys, "simulate", P13, "--reference-result", elastic_run,
                               "--set", "control.dt=0.002", "--quiet", "--results", results,
                               "--run", "diverge")
    assert rc == 3
    assert "Traceback" not in err
    m_err = re.search(r"flexitraj: failed: simulation diverged at t = ([0-9.]+) s \(NaN", err)
    assert m_err, err
    t_fail = float(m_err.group(1))
    assert 0 < t_fail < 0.75
    folder = results / NAME / "diverge"
    m = assert_failed_run(folder)
    assert m["simulation"]["success"] is False and m["simulation"]["status"] == "diverged"
    assert m["simulation"]["t_fail"] == pytest.approx(t_fail, abs=1e-4)
    sim = npz(folder / "simulation.npz")                # the partial run
    assert sim["t"][-1] <= t_fail + 1e-12 and len(sim["t"]) > 1
    assert np.all(np.isfinite(sim["q"]))
    # the reference in that folder is still the good one
    assert (npz(folder / "reference.npz")["colloc_q"] ==
            npz(elastic_run / "reference.npz")["colloc_q"]).all()


def test_compare_with_a_diverging_simulation_exit_3(capsys, tmp_path, monkeypatch,
                                                    compare_run):
    """compare whose simulations diverge (dt = 2 ms): exit 3, the time of failure printed,
    the two runs *and* the comparison folder marked failed. (The saved references of the
    compare fixture stand in for the solves.)"""
    from flexitraj.cli import commands
    parent = compare_run.parent
    refs = {k: io.load(parent / f"cmp-{k}", exact=True).reference for k in ("rigid", "elastic")}
    monkeypatch.setattr(commands, "_synthesize", lambda problem, args, kind, warm=None: refs[kind])
    with pytest.warns(RuntimeWarning, match="stability limit"):
        rc, out, err = run_cli(capsys, "compare", P13, "--set", "control.dt=0.002", "--quiet",
                               "--results", tmp_path, "--run", "c")
    assert rc == 3
    assert re.search(r"flexitraj: failed: rigid reference: simulation diverged at t = "
                     r"[0-9.]+ s", err), err
    assert "marked failed" in out
    folder = tmp_path / NAME
    for name in ("c", "c-rigid", "c-elastic"):
        assert_failed_run(folder / name)
    assert "diverged" in (folder / "c" / "FAILED").read_text()
    assert (folder / "c" / "metrics.csv").is_file()     # diagnostics kept
    failures = meta(folder / "c")["failures"]
    rc, out, err = run_cli(capsys, "plot", folder / "c")   # redrawn, still failed
    assert rc == 0, err
    assert assert_failed_run(folder / "c")["failures"] == failures
    no_leftovers(folder)


def test_undamped_ae_joint_refused_for_an_elastic_reference(capsys, tmp_path, monkeypatch):
    """``--set joints.r_knee.damping=0``: the model (and a rigid reference) accept the
    undamped spring; every command that solves an elastic reference refuses it at once,
    exit 2, one line naming the file and the field (no solve, nothing written)."""
    import flexitraj.ocp.synthesis as ocp

    def no_solve(*a, **k):
        raise AssertionError("the optimizer ran")

    monkeypatch.setattr(ocp, "synthesize", no_solve)
    rc, out, err = run_cli(capsys, "model", P13, "--set", "joints.r_knee.damping=0")
    assert rc == 0 and "Traceback" not in err, err
    for argv in (["optimize", P13, "--reference", "elastic"], ["simulate", P13],
                 ["compare", P13],
                 ["compare", P13, "--laws", "pd", "--workers", "0", "--out", tmp_path / "l"]):
        rc, out, err = run_cli(capsys, *argv, "--set", "joints.r_knee.damping=0",
                               "--quiet", "--results", tmp_path / "res")
        assert rc == 2, (argv, err)
        line = one_error_line(err)
        assert "halfstep13.toml: joints.r_knee.damping: an elastic reference needs damping " \
               "> 0" in line, line
        assert "undamped spring" in line        # why the model accepts it
    assert not (tmp_path / "res").exists() and not (tmp_path / "l").exists()


def test_spring_on_a_rigid_joint_is_a_warning(capsys):
    rc, out, err = run_cli(capsys, "model", P13, "--set", "joints.r_ankle_x.stiffness=5e3")
    assert rc == 0
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("flexitraj: warning: "), err
    assert "halfstep13.toml: joints.r_ankle_x.stiffness: unused: 'r_ankle_x' is an AR " \
           "(rigid) joint" in lines[0]
    # the robot file's own springs on its AR joints (kept for re-typing) warn of nothing
    rc, out, err = run_cli(capsys, "model", P13)
    assert rc == 0 and err.strip() == ""


def test_set_typo_says_did_you_mean(capsys):
    rc, out, err = run_cli(capsys, "model", P13, "--set", "joints.r_knee.dampin=3")
    assert rc == 2
    line = one_error_line(err)
    assert "joints.r_knee.dampin: unknown key (did you mean 'damping'?)" in line, line
    assert "cannot override" not in line


def test_set_with_a_space_gives_the_set_usage(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["model", str(P13), "--set", "task.duration", "0.8"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "usage: flexitraj model" in err and "Traceback" not in err
    assert "argument --set: expected KEY=VALUE" in err and "--set KEY=VALUE, e.g." in err


def test_closed_pipe_ends_quietly():
    """``flexitraj model P | head``: the reader goes away; no BrokenPipeError traceback."""
    code = "import sys; from flexitraj.cli.parser import main; sys.exit(main())"
    proc = subprocess.Popen([sys.executable, "-c", code, "model", str(P13), "--latex"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=dict(env(), PYTHONPATH=str(ROOT)))
    proc.stdout.close()                     # before anything is written
    err = proc.stderr.read().decode()
    proc.stderr.close()
    assert proc.wait(timeout=120) in (0, 141), err
    assert "Traceback" not in err and "BrokenPipe" not in err, err


def _options(parser):
    import argparse
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from ((f"{name} {o}", a) for o, a in _options(sub))
        elif action.help != argparse.SUPPRESS:
            yield "/".join(action.option_strings) or action.dest, action


def test_every_option_has_help_and_says_its_default():
    import argparse
    p = cli._parser()
    missing = [name for name, a in _options(p) if not a.help]
    assert missing == []
    subs = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction)).choices
    for name, sub in subs.items():
        assert sub.description, name
    assert "draw" in subs["plot"].description and "removed" in subs["plot"].description
    ref = {n: next(a for a in subs[n]._actions if "--reference" in a.option_strings)
           for n in ("optimize", "simulate")}
    assert ref["optimize"].default == "rigid" and "[rigid" in ref["optimize"].help
    assert ref["simulate"].default == "elastic" and "[elastic" in ref["simulate"].help
    assert "elastic" in ref["optimize"].help.split("[")[-1]     # says simulate's differs
    mjcf_set = next(a for a in subs["export-mjcf"]._actions if "--set" in a.option_strings)
    assert "elasticity_estimate" not in mjcf_set.help and "stiffness" in mjcf_set.help


def test_simulate_says_it_solves_the_reference(capsys, tmp_path, monkeypatch, compare_run):
    """simulate without --reference-result solves the reference itself, and says so on
    stderr (not with --quiet). (The saved compare runs stand in for the solve and the
    simulation.)"""
    from flexitraj.cli.parser import commands
    ref = io.load(compare_run.parent / "cmp-elastic", exact=True).reference
    sim = io.load(compare_run.parent / "cmp-elastic").simulation
    monkeypatch.setattr(commands, "_synthesize", lambda problem, args, kind, warm=None: ref)
    monkeypatch.setattr(commands, "_simulate", lambda problem, r, args: sim)
    for quiet in (False, True):
        rc, out, err = run_cli(capsys, "simulate", P13, *(["--quiet"] if quiet else []),
                               "--results", tmp_path, "--run", f"s{quiet}")
        assert rc == 0, err
        said = "no --reference-result: solving the elastic reference first" in err
        assert said is not quiet, err


def test_optimize_prints_progress(capsys, tmp_path):
    """Without --quiet: a line (on stderr) before the models, the NLP and its compiled
    functions, and IPOPT, and when the solve ends."""
    rc, out, err = run_cli(capsys, "optimize", P13, "--intervals", N, "--results", tmp_path,
                           "--run", "progress")
    assert rc == 0, err
    progress = [ln for ln in err.splitlines() if ln.startswith("flexitraj: ")]
    for stage in ("[rigid] models of humanoid25", "[rigid] static postures",
                  "[rigid] NLP on 12 intervals", "compiling", "[rigid] IPOPT: solving",
                  "[rigid] IPOPT: Solve_Succeeded"):
        assert any(stage in ln for ln in progress), (stage, progress)
    times = [float(re.match(r"flexitraj:\s+([0-9.]+) s", ln).group(1)) for ln in progress]
    assert times == sorted(times)


# =========================================================================== 3. no overwrite
def test_existing_run_not_overwritten(capsys, results, rigid_run, simulate_run, compare_run,
                                      elastic_run, monkeypatch):
    """An existing run folder: exit 2, one line, *before* any work; untouched."""
    import flexitraj.ocp.synthesis as ocp

    def no_solve(*a, **k):
        raise AssertionError("the optimizer ran although the run folder exists")

    monkeypatch.setattr(ocp, "synthesize", no_solve)
    digests = {f: tree_digest(f) for f in (rigid_run, simulate_run, compare_run)}
    cases = [
        ["optimize", P13, "--intervals", N, "--run", "rigid"],
        ["simulate", P13, "--reference-result", elastic_run, "--run", "sim"],
        ["compare", P13, "--intervals", N, "--run", "cmp"],
    ]
    for argv in cases:
        rc, out, err = run_cli(capsys, *argv, "--quiet", "--results", results)
        assert rc == 2, (argv, err)
        line = one_error_line(err)
        assert "run folder exists" in line and "--force" in line
    # compare also refuses when only one of its three folders exists
    (results / NAME / "cmp2-elastic").mkdir()
    rc, out, err = run_cli(capsys, "compare", P13, "--run", "cmp2", "--quiet",
                           "--results", results)
    assert rc == 2 and "cmp2-elastic" in one_error_line(err)
    (results / NAME / "cmp2-elastic").rmdir()
    for f, d in digests.items():
        assert tree_digest(f) == d


def test_file_exists_race_is_a_user_error(capsys, tmp_path, monkeypatch, rigid_run):
    """If the folder appears between the check and the save, still exit 2, one line."""
    import flexitraj.ocp.synthesis as ocp
    ref = io.load(rigid_run, exact=True).reference
    folder = tmp_path / NAME / "race"

    def solve_and_race(*a, **k):
        folder.mkdir(parents=True)
        (folder / "x").write_text("someone else's")
        return ref

    monkeypatch.setattr(ocp, "synthesize", solve_and_race)
    rc, out, err = run_cli(capsys, "optimize", P13, "--intervals", N, "--quiet",
                           "--results", tmp_path, "--run", "race")
    assert rc == 2 and "run folder exists" in one_error_line(err)
    assert [p.name for p in folder.iterdir()] == ["x"]
    no_leftovers(folder.parent)


# =========================================================================== 4. determinism
def test_two_processes_bitwise_identical(tmp_path):
    """The same problem file optimized by two separate processes gives bitwise identical
    reference arrays (the installed console script)."""
    argv = ["optimize", P13, "--reference", "rigid", "--intervals", N, "--quiet",
            "--results", tmp_path]
    procs = [subprocess.Popen(script() + [str(a) for a in argv] + ["--run", f"det{i}"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env=env()) for i in (1, 2)]
    for p in procs:
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    a, b = (npz(tmp_path / NAME / f"det{i}" / "reference.npz") for i in (1, 2))
    assert a.keys() == b.keys()
    for k in a:
        if k == "stats_json":
            sa, sb = json.loads(str(a[k])), json.loads(str(b[k]))
            for t in TIME_KEYS:
                sa.pop(t, None), sb.pop(t, None)
            assert sa == sb
            continue
        assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
        assert a[k].tobytes() == b[k].tobytes(), f"{k} differs between two runs"


# =========================================================================== 5. SIGKILL
def _start(argv) -> subprocess.Popen:
    return subprocess.Popen(script() + [str(a) for a in argv], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=env())


def _kill(proc):
    if proc.poll() is None:
        proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    proc.stdout.close()


@pytest.fixture()
def earlier(tmp_path, rigid_run):
    """A results root holding an earlier complete run."""
    parent = tmp_path / NAME
    parent.mkdir()
    shutil.copytree(rigid_run, parent / "earlier")
    return parent, tree_digest(parent / "earlier")


def _check_after_kill(parent: Path, earlier_digest: dict, killed: str):
    assert tree_digest(parent / "earlier") == earlier_digest
    assert io.load(parent / "earlier").complete
    visible = sorted(p.name for p in parent.iterdir() if not p.name.startswith("."))
    assert visible == ["earlier"], visible
    for p in parent.iterdir():
        if p.name.startswith("."):
            assert not io.is_complete(p)
            with pytest.raises(io.IncompleteRunError):
                io.load(p)
    io.clean_stale(parent)
    assert sorted(p.name for p in parent.iterdir()) == ["earlier"]
    assert not (parent / killed).exists()


def test_sigkill_mid_solve(earlier):
    parent, digest = earlier
    proc = _start(["optimize", P13, "--intervals", N, "--results", parent.parent,
                   "--run", "killed"])            # not --quiet: IPOPT's lines show progress
    try:
        deadline = time.monotonic() + 120
        for line in proc.stdout:                  # "[rigid] NLP: ... variables" then IPOPT
            if "NLP:" in line or time.monotonic() > deadline:
                break
        time.sleep(0.3)                           # inside IPOPT
        assert proc.poll() is None, "finished before it could be killed"
    finally:
        _kill(proc)
    assert proc.returncode == -signal.SIGKILL
    _check_after_kill(parent, digest, "killed")


@pytest.mark.parametrize("force", [False, True], ids=["new-run", "force-replace"])
def test_sigkill_while_writing(earlier, force):
    """Killed while the run folder is being written (its hidden temporary folder exists):
    no complete-looking folder; with --force the run being replaced stays intact."""
    parent, digest = earlier
    name = "earlier" if force else "killed"
    argv = ["optimize", P13, "--intervals", N, "--quiet", "--results", parent.parent,
            "--run", name] + (["--force"] if force else [])
    proc = _start(argv)
    caught = None
    try:
        deadline = time.monotonic() + 240
        while proc.poll() is None and time.monotonic() < deadline:
            tmp = [p for p in parent.iterdir() if p.name.startswith(f".{name}.")]
            if tmp:
                caught = tmp[0]
                proc.send_signal(signal.SIGKILL)
                break
            time.sleep(0.002)
    finally:
        _kill(proc)
    assert caught is not None, "the save was not caught in progress"
    assert proc.returncode == -signal.SIGKILL
    _check_after_kill(parent, digest, "killed")
