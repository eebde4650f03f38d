"""Numbers are parameters, structure is code (issue 15, items 1 and 3).

1. a model rebound to other stiffness, damping and motor numbers (``cached_model``,
   ``ElasticModel.with_robot``) equals a freshly built one, and differs from the first;
2. two ``synthesize`` calls that differ only in an LE stiffness compile once: the second
   generates no per-point C and runs no compiler, yet the new stiffness reaches the
   compiled functions (same warm start, different iterates);
3. two ``simulate`` calls with different stiffness build one closed loop, and the second
   run equals that of a freshly built plant in casadi's virtual machine;
4. the reference sample is reused only for the same content.
"""
from __future__ import annotations

import importlib

import numpy as np
import pytest

import flexitraj as ft
import flexitraj.common.compiled as fc
import flexitraj.ocp.points as points
from flexitraj.model import cache as caches
from flexitraj.simulation.closed_loop import CLOSED_LOOP_STATS
from flexitraj.errors import SolverError
from flexitraj.ocp.synthesis import synthesize

from paths import PROBLEMS

SOFT = PROBLEMS / "halfstep13_soft.toml"


def _problem(**stiffness):
    return ft.load_problem(SOFT, overrides=[f"joints.{k}.stiffness={v}"
                                            for k, v in stiffness.items()])


def test_rebound_model_equals_fresh_build():
    a = _problem()
    b = ft.load_problem(SOFT, overrides=["joints.sole_x.stiffness=3.0e4",
                                         "joints.r_knee.stiffness=1.2e4",
                                         "joints.r_knee.damping=20.0",
                                         "joints.l_knee.motor={ I = 0.03, B = 0.04, S = 0.003 }"])
    ma = caches.cached_model(a.robot)
    before = dict(caches.MODEL_STATS)
    mb = caches.cached_model(b.robot)
    assert caches.MODEL_STATS["built"] == before["built"]          # not built again ...
    assert caches.MODEL_STATS["rebound"] == before["rebound"] + 1  # ... but rebound
    assert mb.structure_key == ma.structure_key
    assert mb.parametric["state_derivative"] is ma.parametric["state_derivative"]
    fresh = ft.build_model(b.robot)
    np.testing.assert_array_equal(mb.parameters, fresh.parameters)
    k = mb.parameter_names.index("stiffness:sole_x")
    assert mb.parameters[k] == 3.0e4 and ma.parameters[k] == 2.0e4
    rng = np.random.default_rng(1)
    X = rng.normal(size=(12, mb.nx)) * 0.2
    U = rng.normal(size=(12, mb.nu))
    dx = mb.state_derivative(X, U)
    np.testing.assert_allclose(dx, fresh.state_derivative(X, U), rtol=1e-12, atol=1e-12)
    assert np.abs(dx - ma.state_derivative(X, U)).max() > 1.0      # the numbers matter
    for x in X[:3]:
        np.testing.assert_allclose(mb.energy(x), fresh.energy(x), rtol=1e-12)
    # the LE sole settles where its spring holds the gravity load: about C_a / C_b as far
    sa, sb = ma.static_state(np.zeros(ma.n)), mb.static_state(np.zeros(mb.n))
    np.testing.assert_allclose(sb, fresh.static_state(np.zeros(mb.n)), rtol=1e-12, atol=1e-15)
    i = list(ma.joint_names).index("sole_x")
    assert sb[i] / sa[i] == pytest.approx(2.0 / 3.0, rel=0.05)
    with pytest.raises(ValueError, match="structure"):
        ma.with_robot(a.robot.rigid())


@pytest.fixture(scope="module")
def rigid_soft():
    return synthesize(_problem(), reference="rigid", intervals=8)


def test_two_synthesize_calls_differing_in_an_LE_stiffness_compile_once(rigid_soft,
                                                                         monkeypatch):
    compiles, generated = [], []
    run, compile_functions = fc.subprocess.run, points.compile_functions

    def counting_run(cmd, *a, **k):
        if isinstance(cmd, list) and "-o" in cmd:
            compiles.append(cmd)
        return run(cmd, *a, **k)

    def counting_compile(functions, *a, **k):
        generated.append([f.name() for f in functions])
        return compile_functions(functions, *a, **k)

    monkeypatch.setattr(fc.subprocess, "run", counting_run)
    monkeypatch.setattr(points, "compile_functions", counting_compile)
    partial = []
    for stiffness in (2.0e4, 3.0e4):
        n_run, n_gen = len(compiles), len(generated)
        # a few IPOPT iterations are enough to see which numbers the compiled code used
        with pytest.raises(SolverError) as err:
            synthesize(_problem(sole_x=stiffness), reference="elastic", intervals=8,
                       warm_start=rigid_soft, max_iter=3)
        assert err.value.status == "Maximum_Iterations_Exceeded"
        partial.append(err.value.result)
    # the second call: no C generated, no compiler run
    assert len(generated) == n_gen and len(compiles) == n_run
    # the same warm start and options: only the stiffness parameter tells them apart
    assert np.abs(partial[0].q - partial[1].q).max() > 1e-9


def test_two_simulate_calls_with_different_stiffness_build_one_closed_loop(rigid_soft):
    a, b = _problem(), _problem(r_knee=1.0e4, sole_x=3.0e4)
    ft.simulate(a, rigid_soft, duration=0.2)
    built = CLOSED_LOOP_STATS["built"]
    run = ft.simulate(b, rigid_soft, duration=0.2)
    assert CLOSED_LOOP_STATS["built"] == built                    # the same closed loop
    first = ft.simulate(a, rigid_soft, duration=0.2)
    assert np.abs(run.q - first.q).max() > 1e-5                   # the stiffness matters
    vm = ft.simulate(b, rigid_soft, duration=0.2, model=ft.build_model(b.robot), compile=False)
    np.testing.assert_allclose(run.x, vm.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(run.zmp, vm.zmp, rtol=0, atol=1e-9)


def test_reference_sample_reused_only_for_the_same_content(rigid_soft):
    sim_mod = importlib.import_module("flexitraj.reference.trajectory")
    key = sim_mod.content_key(rigid_soft)
    assert key == sim_mod.content_key(rigid_soft)
    q = rigid_soft.q
    try:
        rigid_soft.q = q + 1e-6
        assert sim_mod.content_key(rigid_soft) != key
    finally:
        rigid_soft.q = q
    assert sim_mod.content_key(object()) is None                    # other classes: not cached


def test_tvlqr_design_reused_by_a_warm_call(rigid_soft):
    import dataclasses
    tv_mod = importlib.import_module("flexitraj.control.laws.tvlqr")
    a = _problem()
    p = dataclasses.replace(a, control=dataclasses.replace(a.control, law="tvlqr"))
    first = ft.simulate(p, rigid_soft, duration=0.1)
    n = len(tv_mod.DESIGNS)
    again = ft.simulate(p, rigid_soft, duration=0.1)
    assert len(tv_mod.DESIGNS) == n                              # no second design
    np.testing.assert_array_equal(first.x, again.x)
    # another gain weight is another design
    q = dataclasses.replace(p, control=dataclasses.replace(p.control, lqr_r=2.0))
    other = ft.simulate(q, rigid_soft, duration=0.1)
    assert len(tv_mod.DESIGNS) == min(n + 1, tv_mod.DESIGNS.maxsize)
    assert np.abs(other.u - first.u).max() > 1e-9
