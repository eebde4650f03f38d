"""Results folders (DESIGN §5): round trip, no pickle, atomicity, no silent overwrite."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import flexitraj as ft
from flexitraj import results as io
from flexitraj.results import provenance
from flexitraj.ocp.transcription import Collocation, graded_knots, minimum_jerk
from flexitraj.reference.trajectory import Reference

from paths import PROBLEMS, ROOT
PROBLEM = PROBLEMS / "arm2.toml"
OVERRIDES = ['joints.elbow.type="AE"']
SAMPLE_KEYS = ("q", "dq", "ddq", "xi", "theta", "dtheta", "ddtheta", "u", "load", "wrench", "zmp")


# --------------------------------------------------------------------------- fixtures
def _motion(T, N, scheme="hermite-simpson", knots=None):
    """Minimum-jerk motion between two postures (at rest at both ends, like a
    reference with static ends), at the collocation points."""
    c = Collocation(scheme=scheme, intervals=N, duration=T, knots=knots)
    return minimum_jerk(c, [-0.5, 0.4], [0.1, -0.1])


@pytest.fixture(scope="module")
def problem(arm):
    """ft.load_problem(PROBLEM, overrides=OVERRIDES), shared (tests/conftest.py: arm)."""
    return arm[0]


@pytest.fixture(scope="module")
def model(arm):
    """ft.build_model(problem.robot), shared (tests/conftest.py: arm)."""
    return arm[1]


def make_reference(model, kind="elastic", success=True, motor_side=True, T=0.4, N=8,
                   knots=None):
    q, v, a = _motion(T, N, knots=knots)
    ref = Reference(knots=knots, kind=kind, status="Solve_Succeeded" if success else "Infeasible_Problem_Detected",
                    success=success, duration=T, scheme="hermite-simpson", intervals=N,
                    model=model, q=q, v=v, a=a,
                    stats={"iterations": 7, "objective": 1.25, "solve_time": 0.5,
                           "message": "ok", "max_violation": float("nan")},
                    elasticity_estimate=1.0 if kind == "elastic" else np.inf)
    if kind == "elastic" and motor_side:
        ref.compute_motor_side()
    return ref


def make_simulation(ref, *, success=True, m=None):
    t = np.arange(0, int(round(ref.duration / 1e-3)) + 1) * 1e-3 if m is None else \
        np.linspace(0, ref.duration, m)
    s = ref.sample(t)
    bump = np.sin(np.pi * t / ref.duration)[:, None]
    return SimpleNamespace(
        t=t, q=s.q + 1e-3 * bump, dq=s.dq, xi=s.xi, load=s.load, theta=s.theta + 1e-4 * bump,
        dtheta=s.dtheta, u=s.u, wrench=s.wrench, zmp=np.zeros((t.size, 2)) + [0.01, 0.0],
        success=success, status="ok" if success else "diverged",
        message="" if success else "state blew up", t_fail=None if success else 0.2,
        zmp_exit_time=None, fraction_outside=0.0, joint_names=ref.joint_names,
        motor_names=ref.motor_names, kind=ref.kind, wall_time=0.125)


@pytest.fixture(scope="module")
def ref(model):
    return make_reference(model)


def _png_bytes():
    # a valid 1x1 PNG without matplotlib
    import struct
    import zlib

    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + \
            struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)
    raw = b"\x00\xff\x00\x00"
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 1, 1, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


# --------------------------------------------------------------------------- round trip
def test_round_trip_reference(tmp_path, problem, ref):
    folder = io.save(ref, tmp_path / "arm2" / "r1", problem=problem)
    assert folder == tmp_path / "arm2" / "r1"
    assert {p.name for p in folder.iterdir()} == {"meta.json", "reference.npz"}
    assert io.is_complete(folder)
    rec = io.load(folder)
    assert rec.status == "complete" and rec.complete
    sr = rec.reference
    assert isinstance(sr, io.SavedReference)
    for k in ("kind", "status", "success", "duration", "scheme", "intervals",
              "elasticity_estimate", "joint_names", "motor_names"):
        assert getattr(sr, k) == getattr(ref, k), k
    assert sr.stats["iterations"] == 7 and np.isnan(sr.stats["max_violation"])
    np.testing.assert_array_equal(sr.q, ref.q)
    np.testing.assert_array_equal(sr.xi_fine, ref.xi_fine)
    # on the 1 ms grid everything is exact
    tg = np.arange(0, 401) * 1e-3
    a, b = ref.sample(tg), sr.sample(tg)
    for k in SAMPLE_KEYS:
        np.testing.assert_allclose(getattr(b, k), getattr(a, k), rtol=0, atol=1e-12, err_msg=k)
    # between grid points: the saved problem copy rebuilds the reference (exact)
    tt = np.linspace(0.0, ref.duration - 1e-3, 57) + 0.00037
    a, b = ref.sample(tt), sr.sample(tt)
    for k in SAMPLE_KEYS:
        np.testing.assert_allclose(getattr(b, k), getattr(a, k), rtol=1e-12, atol=1e-12,
                                   err_msg=k)
    ex = sr.exact()
    assert isinstance(ex, Reference) and sr.sample(tt).u is not None
    # without the rebuild: the link side exact, the rest close (linear interpolation;
    # worst near the start, where the spring's fast mode, Bxi/C = 5 ms, is excited)
    b = sr.sample(tt, exact=False)
    for k in ("q", "dq", "ddq"):
        np.testing.assert_allclose(getattr(b, k), getattr(a, k), rtol=0, atol=1e-13, err_msg=k)
    for k in ("theta", "u", "load", "xi", "wrench"):
        x, y = getattr(a, k), getattr(b, k)
        assert np.max(np.abs(x - y)) <= 5e-3 * np.max(np.abs(x)), k
    np.testing.assert_array_equal(ex.model.stiffness, ref.model.stiffness)
    assert ex.model.types == ref.model.types


def test_round_trip_graded_grid(tmp_path, problem, model):
    """A reference on a grid refined towards the ends keeps its knots."""
    knots = graded_knots(8, 0.4, 5.0)
    r = make_reference(model, knots=knots)
    for exact in (False, True):
        sr = io.load(io.save(r, tmp_path / f"r{exact}", problem=problem), exact=exact).reference
        np.testing.assert_allclose(sr.colloc.knot_times, knots, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(sr.t, r.t)
        tt = np.linspace(0.0, r.duration, 77)
        a, b = r.sample(tt), sr.sample(tt)
        for k in ("q", "dq", "ddq", "u", "xi"):
            np.testing.assert_allclose(getattr(b, k), getattr(a, k), rtol=1e-12, atol=1e-12,
                                       err_msg=k)


def test_saved_without_problem(tmp_path, ref):
    sr = io.load(io.save(ref, tmp_path / "r")).reference
    assert not sr.can_rebuild
    tg = np.arange(0, 401) * 1e-3
    np.testing.assert_allclose(sr.sample(tg).u, ref.sample(tg).u, rtol=0, atol=1e-12)
    with pytest.warns(RuntimeWarning, match="linearly interpolated"):
        s = sr.sample(np.array([0.1234]))
    np.testing.assert_allclose(s.q, ref.sample(0.1234).q, atol=1e-13)
    with pytest.raises(ValueError, match="no copy of the problem"):
        sr.exact()


def test_exact_rebuild_keeps_estimated_elasticity(tmp_path, problem):
    """The reference's model (e.g. C_est = 0.8 C) is rebuilt, not the problem's."""
    m08 = ft.build_model(problem.robot.scaled_elasticity(0.8))
    r = make_reference(m08)
    rec = io.load(io.save(r, tmp_path / "r", problem=problem), exact=True)
    assert isinstance(rec.reference, Reference)
    np.testing.assert_allclose(rec.reference.model.stiffness, m08.stiffness)
    t = np.linspace(0, r.duration, 31)
    np.testing.assert_allclose(rec.reference.sample(t).u, r.sample(t).u, rtol=1e-12, atol=1e-12)


def test_rigid_reference_and_simulation_bundle(tmp_path, problem, model):
    r = make_reference(model, kind="rigid")
    sim = make_simulation(r)
    figs = {"fig07 theta": _png_bytes()}
    folder = io.save(io.Run(reference=r, simulation=sim, figures=figs, info={"cmd": "test"}),
                     io.run_folder("arm2", io.new_run_name("rigid"), root=tmp_path),
                     problem=problem)
    rec = io.load(folder)
    assert rec.complete
    assert list(rec.figures) == ["fig07_theta"]
    assert rec.figures["fig07_theta"].read_bytes() == _png_bytes()
    s = rec.simulation
    for k in ("t", "q", "dq", "xi", "load", "theta", "dtheta", "u", "wrench", "zmp"):
        np.testing.assert_array_equal(getattr(s, k), getattr(sim, k), err_msg=k)
    assert s.joint_names == sim.joint_names and s.motor_names == sim.motor_names
    assert s.success is True and s.status == "ok" and s.t_fail is None
    assert s.wall_time == 0.125 and s.kind == "rigid"
    meta = rec.meta
    assert meta["reference"]["elasticity_estimate"] == "Infinity"
    assert rec.reference.elasticity_estimate == np.inf
    assert meta["timings"]["simulation_wall_time"] == 0.125
    assert meta["timings"]["reference_solve_time"] == 0.5
    tr = meta["metrics"]["tracking"]
    assert tr["q_error_max"] == pytest.approx(1e-3, rel=1e-6)
    assert tr["theta_error_max"] == pytest.approx(1e-4, rel=1e-6)
    assert meta["metrics"]["reference"]["residual_AR"] < 1e-12
    assert meta["info"] == {"cmd": "test"}
    assert meta["problem"]["sha256"] == problem.sha256
    assert meta["problem"]["text"] == problem.text
    assert meta["versions"]["casadi"] and meta["versions"]["flexitraj"] == ft.__version__
    assert meta["files"]["reference.npz"]["arrays"]["u"]["unit"] == "V"
    assert meta["files"]["simulation.npz"]["arrays"]["zmp"]["unit"] == "m"
    # adding a figure to a saved run and replacing it
    run = rec.to_run()
    run.figures["extra"] = _png_bytes()
    io.save(run, folder, force=True)
    assert set(io.load(folder).figures) == {"fig07_theta", "extra"}
    # re-saving a loaded record copies it
    copy = io.save(rec, tmp_path / "arm2" / "copy")
    rec2 = io.load(copy)
    np.testing.assert_array_equal(rec2.reference.grid["u"], rec.reference.grid["u"])
    assert rec2.meta["problem"]["sha256"] == problem.sha256
    assert rec2.reference.exact().kind == "rigid"


def test_arrays_load_without_pickle(tmp_path, problem, ref):
    folder = io.save(io.Run(reference=ref, simulation=make_simulation(ref)), tmp_path / "r",
                     problem=problem)
    for name in ("reference.npz", "simulation.npz"):
        with np.load(folder / name, allow_pickle=False) as z:
            assert z.files
            for k in z.files:
                a = z[k]          # raises if an array needed pickle
                assert a.dtype.kind != "O", (name, k)
            schema = z["schema"]
            assert schema.shape[1] == 3 and "t" in schema[:, 0]
            units = dict(zip(schema[:, 0], schema[:, 1]))
            assert units["t"] == "s" and units["q"] == "rad"
        with zipfile.ZipFile(folder / name) as zf:
            assert all(n.endswith(".npy") for n in zf.namelist())

    def no_constants(c):
        raise ValueError(f"non-standard JSON constant {c}")
    json.loads((folder / "meta.json").read_text(), parse_constant=no_constants)


def test_failed_run_is_marked(tmp_path, problem, model):
    bad = make_reference(model, success=False, motor_side=False)   # elastic, no motor side
    folder = io.save(bad, tmp_path / "bad", problem=problem)
    assert (folder / "FAILED").is_file()
    assert "Infeasible" in (folder / "FAILED").read_text()
    assert not io.is_complete(folder)
    rec = io.load(folder)
    assert rec.status == "failed" and not rec.complete
    assert rec.meta["solver_status"]["reference"] == "Infeasible_Problem_Detected"
    assert "resample_error" in rec.meta["reference"]
    np.testing.assert_array_equal(rec.reference.q, bad.q)
    with pytest.raises(ValueError, match="no 1 ms resampling"):
        rec.reference.sample(0.1)
    # a failed simulation with a good reference fails the run too
    good = make_reference(model)
    folder = io.save(io.Run(reference=good, simulation=make_simulation(good, success=False)),
                     tmp_path / "badsim")
    assert (folder / "FAILED").is_file() and not io.is_complete(folder)
    assert io.load(folder).meta["status"] == "failed"


def test_no_overwrite_without_force(tmp_path, model):
    r1 = make_reference(model, kind="rigid")
    r2 = make_reference(model, kind="elastic")
    folder = io.save(r1, tmp_path / "p" / "run")
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    with pytest.raises(FileExistsError):
        io.save(r2, folder)
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
    io.save(r2, folder, force=True)
    assert io.load(folder).reference.kind == "elastic"
    assert sorted(p.name for p in (tmp_path / "p").iterdir()) == ["run"]   # no leftovers


CHILD = textwrap.dedent("""
    import sys, time
    import flexitraj.ocp.synthesis
    from flexitraj import results as io
    from flexitraj.results import store
    src, dst, force = sys.argv[1], sys.argv[2], sys.argv[3] == "1"
    original = store.write_npz
    def slow(path, arrays, schema):
        original(path, arrays, schema)
        print("WRITING", path, flush=True)
        time.sleep(120)
    store.write_npz = slow
    io.save(io.load(src), dst, force=force)
    print("DONE", flush=True)
""")


def _kill_mid_write(src, dst, force):
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(src), str(dst), "1" if force else "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=str(ROOT))
    try:
        line = proc.stdout.readline()
        assert line.startswith("WRITING"), (line, proc.stderr.read() if proc.poll() else "")
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    return proc.pid


def test_killed_save_leaves_nothing_complete(tmp_path, problem, ref):
    parent = tmp_path / "arm2"
    earlier = io.save(io.Run(reference=ref, simulation=make_simulation(ref)), parent / "earlier",
                      problem=problem)
    snapshot = {p.name: p.read_bytes() for p in earlier.iterdir()}
    # 1. a new run killed mid-write
    pid = _kill_mid_write(earlier, parent / "new", force=False)
    assert not (parent / "new").exists()
    tmp = parent / f".new.tmp-{pid}"
    assert tmp.is_dir() and not (tmp / "meta.json").exists()
    assert not io.is_complete(tmp)
    with pytest.raises(io.IncompleteRunError):
        io.load(tmp)
    assert {p.name: p.read_bytes() for p in earlier.iterdir()} == snapshot
    # 2. a forced replacement killed mid-write keeps the earlier run intact
    pid2 = _kill_mid_write(earlier, earlier, force=True)
    assert {p.name: p.read_bytes() for p in earlier.iterdir()} == snapshot
    assert io.is_complete(earlier)
    rec = io.load(earlier)
    np.testing.assert_array_equal(rec.reference.q, ref.q)
    # only the earlier run looks like a run; leftovers are hidden and removable
    visible = [p.name for p in parent.iterdir() if not p.name.startswith(".")]
    assert visible == ["earlier"]
    removed = io.clean_stale(parent)
    assert {p.name for p in removed} == {f".new.tmp-{pid}", f".earlier.tmp-{pid2}"}
    assert [p.name for p in parent.iterdir()] == ["earlier"]


def test_clean_stale_restores_parked_run(tmp_path, model):
    """A non-atomic forced swap killed between its two renames leaves the old run
    parked as .<run>.old-<pid>; clean_stale puts it back."""
    folder = io.save(make_reference(model, kind="rigid"), tmp_path / "run")
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    parked = tmp_path / f".run.old-{dead.pid}"
    os.rename(folder, parked)
    io.clean_stale(tmp_path)
    assert io.is_complete(tmp_path / "run") and not parked.exists()


def test_load_refuses_non_runs(tmp_path):
    with pytest.raises(io.IncompleteRunError):
        io.load(tmp_path)
    (tmp_path / "meta.json").write_text('{"format": "something else"}')
    with pytest.raises(ValueError, match="not a flexitraj run"):
        io.load(tmp_path)


def test_names():
    names = {io.new_run_name("compare") for _ in range(500)}
    assert len(names) == 500
    n = next(iter(names))
    assert n.startswith("compare-") and len(n.split("-")) == 4
    assert io.run_folder("halfstep13", n) == Path("results") / "halfstep13" / n
    assert io.run_folder("p", "r", root="/x") == Path("/x/p/r")
    for bad in ("../x", "a/b", ".hidden", "", ".."):
        with pytest.raises(ValueError):
            io.run_folder("p", bad)
        with pytest.raises(ValueError):
            io.run_folder(bad, "r")
    assert io.figure_name("fig 07/θ") == "fig_07__.png"


def test_problem_copy_rebuilds(problem):
    rec = provenance.record_problem(problem)
    assert rec["robot_file"] == "robots/arm2.toml"
    assert rec["problem_text"] + "\n" + rec["robot_text"] == problem.text
    p2 = io.problem_from_record(json.loads(json.dumps(rec)))
    assert p2.sha256 == problem.sha256
    assert p2.robot.joint("elbow").type == "AE"
    inline = ft.load_problem(PROBLEMS / "toytree.toml")
    rec = provenance.record_problem(inline)
    assert io.problem_from_record(rec).sha256 == inline.sha256


def test_versions_and_frames(tmp_path, ref):
    v = io.versions()
    assert v["ipopt"] == "unknown" or v["ipopt"].count(".") == 2
    rec = io.load(io.save(io.Run(reference=ref, simulation=make_simulation(ref)), tmp_path / "r"))
    cols = rec.reference.to_dict()
    assert {"t", "q.shoulder", "u.elbow", "zmp.x", "wrench.Fz"} <= set(cols)
    cols = rec.simulation.to_dict()
    assert {"t", "theta.shoulder", "xi.elbow", "zmp.y"} <= set(cols)
    assert all(c.shape == rec.simulation.t.shape for c in cols.values())
    try:
        import pandas  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="pandas"):
            rec.to_frame()
    else:
        df = rec.to_frame()
        assert len(df) == rec.simulation.t.size and df.attrs["units"]["t"] == "s"
