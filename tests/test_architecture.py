"""The layout of flexitraj: one class per concept, one home per formula, import layers.

docs/ARCHITECTURE.md describes what these tests hold true.
"""
from __future__ import annotations

import ast
import warnings
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import quad

import flexitraj as ft
from flexitraj import results as io
from flexitraj.common.cache import LRUCache
from flexitraj.model.dynamics import zmp_from_wrench
from flexitraj.common.hermite import basis, hermite, hermite_integral, integral_basis
from flexitraj.ocp.transcription import Collocation, minimum_jerk
from flexitraj.reference.trajectory import SAMPLE_SCHEMA, Reference

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "flexitraj"
KEYS = [k for k in SAMPLE_SCHEMA if k != "t"]


# --------------------------------------------------------------------------- one Reference
@pytest.fixture(scope="module")
def arm():
    problem = ft.load_problem(ROOT / "problems" / "arm2.toml", overrides=['joints.elbow.type="AE"'])
    return problem, ft.build_model(problem.robot)


def _reference(model, T=0.4, N=8):
    c = Collocation(scheme="hermite-simpson", intervals=N, duration=T)
    q, v, a = minimum_jerk(c, [-0.5, 0.4], [0.1, -0.1])
    ref = Reference(kind="elastic", status="Solve_Succeeded", success=True, duration=T,
                    scheme="hermite-simpson", intervals=N, model=model, q=q, v=v, a=a,
                    stats={"iterations": 3})
    ref.compute_motor_side()
    return ref


def test_loaded_reference_is_the_same_class_and_samples_identically(tmp_path, arm):
    """ft.load gives a Reference, not a look-alike; sample agrees to 1e-15 on the saved
    1 ms grid (bit for bit) and between its points (the model rebuilt from the copy)."""
    problem, model = arm
    ref = _reference(model)
    loaded = ft.load(ft.save(ref, tmp_path / "run", problem=problem)).reference
    assert type(loaded) is Reference and io.SavedReference is Reference
    assert loaded.loaded and not ref.loaded
    on_grid = np.arange(401) * 1e-3
    off_grid = np.linspace(0.0, 0.399, 53) + 0.00037
    a, b = ref.sample(on_grid), loaded.sample(on_grid)
    for k in KEYS:
        np.testing.assert_array_equal(getattr(b, k), getattr(a, k), err_msg=k)
    a, b = ref.sample(off_grid), loaded.sample(off_grid)
    for k in KEYS:
        x, y = getattr(a, k), getattr(b, k)
        assert np.max(np.abs(x - y)) <= 1e-15 * max(1.0, np.max(np.abs(x))), k
    # the same public surface: names, model, frames, table view
    assert loaded.joint_names == ref.joint_names and loaded.motor_names == ref.motor_names
    np.testing.assert_array_equal(loaded.model.stiffness, ref.model.stiffness)
    np.testing.assert_allclose(loaded.frame_positions(on_grid[::50]),
                               ref.frame_positions(on_grid[::50]), rtol=0, atol=1e-15)
    assert set(loaded.to_dict()) == set(ref.to_dict())


def test_loaded_reference_without_problem_copy_interpolates(tmp_path, arm):
    _, model = arm
    ref = _reference(model)
    loaded = ft.load(ft.save(ref, tmp_path / "run")).reference
    assert not loaded.can_rebuild
    t = np.array([0.1234])
    with pytest.warns(RuntimeWarning, match="linearly interpolated"):
        s = loaded.sample(t)
    np.testing.assert_allclose(s.q, ref.sample(t).q, rtol=0, atol=1e-13)   # link side exact
    with warnings.catch_warnings():
        warnings.simplefilter("error")                     # the grid itself needs no warning
        loaded.sample(np.arange(0, 401, 7) * 1e-3)


# --------------------------------------------------------------------------- one formula
def test_hermite_basis_against_its_definition():
    s = np.linspace(0.0, 1.0, 11)
    h00, h10, h01, h11 = basis(s)
    np.testing.assert_allclose(h00 + h01, 1.0, atol=1e-15)          # partition of unity
    assert basis(0.0) == (1.0, 0.0, 0.0, 0.0) and basis(1.0) == (0.0, 0.0, 1.0, 0.0)
    # end slopes by finite differences: h10'(0) = 1, h11'(1) = 1, the others 0
    e = 1e-7
    d0 = (np.array(basis(e)) - np.array(basis(0.0))) / e
    d1 = (np.array(basis(1.0)) - np.array(basis(1.0 - e))) / e
    np.testing.assert_allclose(d0, [0, 1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(d1, [0, 0, 0, 1], atol=1e-6)
    # the integral basis is the integral of the basis (scipy quad)
    for x in (0.3, 0.7, 1.0):
        for i in range(4):
            ref, _ = quad(lambda u: basis(u)[i], 0.0, x)
            assert integral_basis(x)[i] == pytest.approx(ref, abs=1e-14)
    # hermite / hermite_integral against a cubic they must reproduce exactly
    cubic = lambda t: 2 - t + 3 * t ** 2 - 0.5 * t ** 3          # noqa: E731
    dcubic = lambda t: -1 + 6 * t - 1.5 * t ** 2                 # noqa: E731
    h = 0.8
    for x in (0.0, 0.25, 0.9):
        assert hermite(cubic(0), dcubic(0), cubic(h), dcubic(h), h, x) == pytest.approx(cubic(x * h))
        assert hermite_integral(cubic(0), dcubic(0), cubic(h), dcubic(h), h, x) == \
            pytest.approx(quad(cubic, 0.0, x * h)[0], abs=1e-14)
    # casadi expressions take the same code path
    sym = ca.SX.sym("s")
    f = ca.Function("h", [sym], [hermite(1.0, 2.0, 3.0, 4.0, h, sym)])
    assert float(f(0.4)) == pytest.approx(hermite(1.0, 2.0, 3.0, 4.0, h, 0.4), abs=1e-15)


def test_zmp_formula_one_home(arm):
    """The numpy and casadi branches of zmp_from_wrench and the model's own zmp agree."""
    _, model = arm
    rng = np.random.default_rng(3)
    q, dq, ddq = (rng.normal(size=(5, model.n)) for _ in range(3))
    _, w = model.evaluate("load_and_wrench", q, dq, ddq)
    zmp = zmp_from_wrench(np.atleast_2d(w))
    W = ca.SX.sym("w", 6)
    f = ca.Function("zmp", [W], [zmp_from_wrench(W)])
    for k in range(5):
        np.testing.assert_allclose(zmp[k], np.array(f(np.atleast_2d(w)[k])).ravel(), rtol=1e-15, atol=1e-15)
        np.testing.assert_allclose(zmp[k], model.zmp(q[k], dq[k], ddq[k]), rtol=1e-12, atol=1e-14)


# --------------------------------------------------------------------------- bounded caches
def test_lru_cache_is_bounded_and_keeps_the_recent():
    c = LRUCache(3)
    for k in "abc":
        c[k] = k.upper()
    assert c.get("a") == "A"                 # a use: "b" is now the oldest
    c["d"] = "D"
    assert list(c) == ["c", "a", "d"] and len(c) == 3
    c.update({"e": 1, "f": 2})
    assert list(c) == ["d", "e", "f"]
    assert c.get("missing", 0) == 0
    with pytest.raises(ValueError):
        LRUCache(0)


def test_module_caches_are_bounded():
    import importlib
    caches, compiled, simulate, tvlqr = (importlib.import_module(f"flexitraj.{m}")
                                         for m in ("caches", "compiled", "simulate", "tvlqr"))
    for cache in (caches.MODELS, compiled._LIBRARIES, simulate._CLOSED_LOOPS, simulate._LIN,
                  tvlqr._LIN):
        assert isinstance(cache, LRUCache) and cache.maxsize <= 32


# --------------------------------------------------------------------------- import layers
#: docs/ARCHITECTURE.md: a module imports (at module level) only from its own layer or lower
LAYERS = [
    {"errors", "toml_tables", "description", "validate", "urdf_import", "urdf", "mjcf"},
    {"spatial", "kinematics", "algorithms", "dynamics", "motor", "hermite", "caches",
     "compiled"},
    {"ocp", "reference", "analysis"},
    {"control", "tvlqr", "closed_loop", "law_data", "simulate", "mujoco_model", "mujoco_plant"},
    {"results", "io"},
    {"plots", "sweep", "laws", "report", "commands", "cli", "__init__"},
]
LAYER = {m: k for k, layer in enumerate(LAYERS) for m in layer}


def _module_level_imports(path: Path) -> set[str]:
    """flexitraj submodules imported at the top of a file (first name after the package)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = list(path.relative_to(PACKAGE).parts[:-1])     # the package holding the file
    out = set()
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.level:
            up = node.level - 1
            base = package[:len(package) - up] if up <= len(package) else []
            target = base + (node.module.split(".") if node.module else [])
            if target:
                out.add(target[0])
            else:                               # from . import x, y
                out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("flexitraj."):
            out.add(node.module.split(".")[1])
        elif isinstance(node, ast.Import):
            out.update(a.name.split(".")[1] for a in node.names
                       if a.name.startswith("flexitraj."))
    return out


def test_every_module_has_a_layer():
    tops = {p.relative_to(PACKAGE).parts[0].removesuffix(".py") for p in PACKAGE.rglob("*.py")}
    assert tops - set(LAYER) == set()


def test_lower_layers_do_not_import_upper_ones():
    # the parser sees the imports (so that this test can fail)
    assert {"closed_loop", "analysis", "dynamics"} <= _module_level_imports(PACKAGE / "simulate.py")
    assert {"results", "analysis", "reference"} <= _module_level_imports(
        PACKAGE / "results" / "schema.py")
    bad = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE)
        top = rel.parts[0].removesuffix(".py")
        for m in sorted(_module_level_imports(path) - {top}):
            if LAYER.get(m, -1) > LAYER[top]:
                bad.append(f"{rel} (layer {LAYER[top] + 1}) imports {m} (layer {LAYER[m] + 1})")
    assert bad == []


def test_only_plots_imports_matplotlib():
    users = []
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            if any(n.split(".")[0] == "matplotlib" for n in names):
                users.append(str(path.relative_to(PACKAGE)))
    assert users and {Path(u).parts[0] for u in users} == {"plots"}     # the plots/ package


def test_old_import_paths_keep_working():
    from flexitraj import sweep
    from flexitraj.description.validate import load_problem, load_robot  # noqa: F401
    from flexitraj.results.run import Run, RunRecord, load, save  # noqa: F401
    from flexitraj.results.store import run_folder
    from flexitraj.sweep import Sweep, load_sweep, read_results, run_sweep  # noqa: F401
    assert sweep.summary_figures.__module__ == "flexitraj.sweep"
    assert io.save is ft.save and io.load is ft.load


def test_synthesize_model_argument_is_deprecated(arm):
    """``model=`` meant the plant for a rigid reference and the estimate for an elastic
    one: it still works, with a DeprecationWarning (here before the missing task stops
    the call)."""
    from dataclasses import replace
    problem, model = arm
    with pytest.warns(DeprecationWarning, match="plant_model"):
        with pytest.raises(ft.ProblemError, match="task"):
            ft.synthesize(replace(problem, task=None), reference="rigid", model=model)
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        with pytest.raises(ft.ProblemError, match="task"):
            ft.synthesize(replace(problem, task=None), reference="rigid", plant_model=model)
