"""The layout of flexitraj: one class per concept, one home per formula, import layers.

docs/ARCHITECTURE.md describes what these tests hold true.
"""
from __future__ import annotations

import ast
import textwrap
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

from paths import PROBLEMS, ROOT
PACKAGE = ROOT / "flexitraj"
KEYS = [k for k in SAMPLE_SCHEMA if k != "t"]


# --------------------------------------------------------------------------- one Reference
# arm: (arm2 with an AE elbow, its model), shared (tests/conftest.py)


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
    caches, compiled, closed, lqr, tvlqr_law = (importlib.import_module(f"flexitraj.{m}") for m in (
        "model.cache", "common.compiled", "simulation.closed_loop", "control.lqr",
        "control.laws.tvlqr"))
    for cache in (caches.MODELS, caches.STRUCTURES, compiled._LIBRARIES, closed._CLOSED_LOOPS,
                  closed._LIN, lqr._LIN, tvlqr_law.DESIGNS):
        assert isinstance(cache, LRUCache) and cache.maxsize <= 32


# --------------------------------------------------------------------------- import graph
def _module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph(root: Path, package: str = "flexitraj") -> dict[str, set[str]]:
    """Module -> the modules of ``package`` it imports, found from the code: every import
    statement (at module level, inside functions, under ``if``), relative or absolute.
    ``from P import x`` imports ``P`` and, when ``x`` is a module, ``P.x``; importing
    ``P.Q.m`` from outside ``P.Q`` also runs ``P.Q``'s ``__init__`` (an edge to it; not to
    the root package, which every import runs first)."""
    mods = {_module_name(p, root): p for p in (root / package).rglob("*.py")}
    graph = {}
    for m, path in mods.items():
        is_pkg = path.name == "__init__.py"
        edges = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = m.split(".") if is_pkg else m.split(".")[:-1]
                    base = base[:len(base) - (node.level - 1)]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                subs = [f"{mod}.{a.name}" for a in node.names]
                own = m == mod or m.startswith(mod + ".")       # a package m is in
                targets = subs if own and all(t in mods for t in subs) else [mod, *subs]
            else:
                continue
            for t in targets:
                if t not in mods:
                    continue
                edges.add(t)
                parts = t.split(".")
                for i in range(2, len(parts)):                # the packages it runs
                    parent = ".".join(parts[:i])
                    if not (m == parent or m.startswith(parent + ".")):
                        edges.add(parent)
        edges.discard(m)
        graph[m] = edges
    return graph


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycle():
    graph = import_graph(ROOT)
    # the parser sees imports inside functions and through __init__ (so that it can fail)
    assert "flexitraj.simulation.mujoco_loop" in graph["flexitraj.simulation.simulator"]
    assert "flexitraj.model.dynamics" in graph["flexitraj.model.cache"]
    assert import_cycles(graph) == []


def _plant(tmp_path, files):
    for rel, text in files.items():
        f = tmp_path / "pkg" / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(textwrap.dedent(text))
    return import_graph(tmp_path, "pkg")


def test_import_cycle_finder_finds_planted_cycles(tmp_path):
    # through an import inside a function
    g = _plant(tmp_path / "a", {"__init__.py": "", "x.py": "from pkg.y import f\n",
                                "y.py": "def f():\n    from pkg import x\n"})
    assert import_cycles(g) == [["pkg.x", "pkg.y"]]
    # through a package __init__ (relative imports)
    g = _plant(tmp_path / "b", {"__init__.py": "", "ocp/__init__.py": "from .solve import s\n",
                                "ocp/solve.py": "from ..ref import R\n",
                                "ocp/scheme.py": "S = 1\n",
                                "ref.py": "from .ocp.scheme import S\n"})
    assert import_cycles(g) == [["pkg.ocp", "pkg.ocp.solve", "pkg.ref"]]
    # none
    g = _plant(tmp_path / "c", {"__init__.py": "from .x import a\n", "x.py": "a = 1\n",
                                "y.py": "from . import x\n"})
    assert import_cycles(g) == []


def _imported_names(path: Path):
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("flexitraj"):
            for a in node.names:
                yield node.module, a.name


def test_no_private_name_crosses_a_package_boundary():
    """``_name`` is private to its subpackage (``flexitraj.X``): what another needs is public."""
    bad = []
    for path in sorted(PACKAGE.rglob("*.py")):
        here = ".".join(_module_name(path, ROOT).split(".")[:2])
        for module, name in _imported_names(path):
            if name.startswith("_") and not name.startswith("__") \
                    and ".".join(module.split(".")[:2]) != here:
                bad.append(f"{path.relative_to(ROOT)}: {module}.{name}")
    assert bad == []


def test_no_law_is_chosen_by_its_name_outside_the_registry():
    """Control laws are objects (flexitraj.control.laws): no module compares a law name."""
    from flexitraj.control.laws import REGISTRY
    names = set(REGISTRY)
    bad = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if path.parent.name == "laws":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Compare):
                consts = [c.value for c in [node.left, *node.comparators]
                          if isinstance(c, ast.Constant)]
                consts += [e.value for c in node.comparators if isinstance(c, (ast.Tuple, ast.List, ast.Set))
                           for e in c.elts if isinstance(e, ast.Constant)]
                if names & {c for c in consts if isinstance(c, str)}:
                    bad.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert bad == []


def test_the_registry_holds_every_law_a_problem_may_name():
    from flexitraj.control.laws import REGISTRY, ControlLaw, law
    from flexitraj.description.types import CONTROL_LAWS
    assert tuple(REGISTRY) == CONTROL_LAWS
    for name, cls in REGISTRY.items():
        assert issubclass(cls, ControlLaw) and cls.name == name
        assert law(name).name == name
    with pytest.raises(ValueError, match="expected one of"):
        law("pid")


def test_no_argparse_namespace_reaches_library_code():
    """Only the CLI parses arguments: no module outside flexitraj.cli imports argparse or
    reads ``args.``."""
    bad = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if path.parent.name == "cli":
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import) and any(a.name == "argparse" for a in node.names):
                bad.append(f"{path.relative_to(ROOT)}: import argparse")
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) \
                    and node.value.id == "args":
                bad.append(f"{path.relative_to(ROOT)}:{node.lineno}: args.{node.attr}")
    assert bad == []


def test_no_module_shadows_a_function_of_its_package():
    """``flexitraj.simulate`` is the function; no module is named like a name its package
    exports (the former ``flexitraj.simulate`` module was shadowed by the function)."""
    import importlib
    import pkgutil
    bad = []
    for info in pkgutil.walk_packages(ft.__path__, "flexitraj."):
        parent, _, leaf = info.name.rpartition(".")
        pkg = importlib.import_module(parent)
        value = getattr(pkg, leaf, None)
        if value is not None and not isinstance(value, type(ft)):
            bad.append(info.name)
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


# --------------------------------------------------------------------------- the design document
def _project_files():
    import subprocess
    out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True).stdout
    files = [ROOT / f for f in out.split()] if out else list(ROOT.rglob("*"))
    return [f for f in files if f.is_file() and f.suffix in (".py", ".md", ".toml", ".ipynb",
                                                               ".rst", ".txt", ".cfg")]


def test_every_design_reference_resolves_into_docs_design():
    import re
    design = (ROOT / "docs" / "design.md").read_text(encoding="utf-8")
    sections = set(re.findall(r"^##+ (\d+(?:\.\d+)?)[. ]", design, flags=re.M))
    assert {"1", "2", "5", "8", "9", "10"} <= sections
    refs, missing = 0, []
    for f in _project_files():
        for m in re.finditer(r"DESIGN §(\d+(?:\.\d+)?)", f.read_text(encoding="utf-8",
                                                                       errors="replace")):
            refs += 1
            if m.group(1).rstrip(".") not in sections:
                missing.append(f"{f.relative_to(ROOT)}: DESIGN §{m.group(1)}")
    assert refs > 50 and missing == []


def test_nothing_points_outside_the_repository():
    bad = [str(f.relative_to(ROOT)) for f in _project_files()
           if f.relative_to(ROOT).parts[0] != ".ci"
           and any(s in f.read_text(encoding="utf-8", errors="replace")
                   for s in ("../" + "shared", "shared/" + "DESIGN"))]
    assert bad == []
