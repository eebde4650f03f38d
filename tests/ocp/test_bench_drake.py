"""The Drake program of benchmarks/bench_drake.py states flexitraj's half step.

Skipped without pydrake (``pip install drake``). Checks, at a few seconds' cost, that
Drake's plant of flexitraj's URDF export has flexitraj's dynamics and platform wrench,
and that the Drake program's knot rows (forward dynamics, ZMP, vertical force, swing
point, lane, tilt, swing-sole corners) equal flexitraj's own node rows on flexitraj's initial guess.
"""
from __future__ import annotations

import importlib.util

import numpy as np
import pytest

pytest.importorskip("pydrake")

import flexitraj as ft  # noqa: E402
from flexitraj.ocp.tasks.halfstep import halfstep_ocp  # noqa: E402
from flexitraj.ocp.transcription import minimum_jerk  # noqa: E402

from paths import PROBLEMS, ROOT


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_drake",
                                                  ROOT / "benchmarks" / "bench_drake.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def drake_program(bench):
    problem = ft.load_problem(PROBLEMS / "halfstep13_rigid.toml")
    return problem, bench.DrakeHalfStep(problem, 4)


def test_plant_of_the_urdf_has_flexitraj_dynamics_and_wrench(drake_program):
    _, d = drake_program
    dP, dw = d.check(np.random.default_rng(1))
    assert dP < 1e-9      # N m: Drake's forward dynamics inverted by flexitraj's RNEA
    assert dw < 1e-9      # N, N m: the weld reaction is flexitraj's platform wrench


def test_knot_rows_equal_flexitraj_node_rows(drake_program):
    problem, d = drake_program
    m, n, colloc = d.m, d.n, d.colloc
    task = problem.task
    qg, vg, ag = minimum_jerk(colloc, d.q0, d.q1)
    ocp = halfstep_ocp(m, task, problem.robot.foot, q_start=d.q0, q_end=d.q1,
                       mid_index=colloc.n_points // 2, compile=False, colloc=colloc)
    names = list(ocp.row_names)
    for j in (colloc.knots[1], colloc.knots[2]):
        q, v, a = qg[:, j], vg[:, j], ag[:, j]
        P, w = (np.asarray(x).ravel() for x in m.casadi["load_and_wrench"](q, v, a))
        zmp = np.array([-w[4] / w[2], w[3] / w[2]])
        x = np.zeros(2 * n)
        x[d.perm], x[n + d.perm] = q, v
        ad = np.zeros(n)
        ad[d.perm] = a
        rows = d._knot_rows(np.concatenate([x, P[d.motor_index], ad, zmp]))
        _, G = ocp.node(q, v, a, np.zeros(n), zmp, ocp.parameters)  # jerk unused; e = ZMP
        G = np.asarray(G).ravel()
        assert np.abs(rows[:n]).max() < 1e-8          # a = FD(x, RNEA(q, v, a))
        assert np.abs(rows[n:n + 2]).max() < 1e-10    # the same ZMP
        np.testing.assert_allclose(rows[n + 2], G[names.index("foot pressing on the ground")],
                                   rtol=1e-10)
        corners = [G[names.index(f"swing-sole corner {c} above the lift profile")]
                   for c in range(4)]
        np.testing.assert_allclose(rows[n + 3:], [G[names.index("swing point above the ground")],
                                                  G[names.index("swing-foot lane")],
                                                  G[names.index("swing-foot tilt")], *corners],
                                   rtol=1e-10, atol=1e-12)
