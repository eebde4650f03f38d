"""The initial guess of a rigid reference (``[solver] initial_guess``).

The coarse guess (the same reference on a quarter of the intervals first) reaches the
blend's optimum -- same objective to IPOPT's tolerance, same motion on a 1 ms grid --
in fewer fine-grid iterations, and records the coarse solve in the stats. Measured on
halfstep13_deck (N = 50): 41 iterations from the blend, 31 (+ 34 on 12 intervals) from
the coarse guess. A solve from the blend starts IPOPT's bound multipliers mu-based
(:data:`~flexitraj.ocp.nlp.START_OPTIONS`), a solve from a reference at IPOPT's constant.

The blend itself (:func:`~flexitraj.ocp.transcription.rest_blend`) is at rest with zero
jerk at both ends and passes through the static mid-swing posture
(:func:`~flexitraj.ocp.tasks.halfstep.mid_swing_pose`); an elastic reference started
from a rigid one that meets its every row starts with a barrier of 1e-8
(:func:`~flexitraj.ocp.nlp.warm_start_options`) and reaches the same optimum as from
the general warm start.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

import flexitraj as ft
from flexitraj.ocp.synthesis import coarse_intervals

from paths import PROBLEMS


def test_coarse_intervals():
    assert coarse_intervals(25) == 8 and coarse_intervals(50) == 12
    assert coarse_intervals(200) == 50 and coarse_intervals(9) == 8


@pytest.fixture(scope="module")
def both():
    out = {}
    for guess in ("blend", "coarse"):
        p = ft.load_problem(PROBLEMS / "halfstep13_deck.toml",
                            overrides={"solver.initial_guess": guess})
        out[guess] = ft.synthesize(p, reference="rigid")
    return out


def test_coarse_guess_same_optimum_fewer_iterations(both):
    b, c = both["blend"], both["coarse"]
    assert b.success and c.success
    assert "coarse_iterations" not in b.stats
    assert c.stats["coarse_intervals"] == coarse_intervals(c.intervals)
    assert c.stats["coarse_iterations"] > 0
    assert abs(c.stats["objective"] - b.stats["objective"]) <= 1e-6 * b.stats["objective"]
    assert c.stats["iterations"] < b.stats["iterations"], (c.stats["iterations"],
                                                           b.stats["iterations"])
    t = np.linspace(0.0, b.duration, int(round(b.duration / 1e-3)) + 1)
    dq = np.abs(b.sample(t).q - c.sample(t).q).max()
    assert dq < 1e-4, dq


def test_solver_timing_recorded(both):
    tm = both["coarse"].stats["timing"]
    assert set(tm) >= {"functions", "solver"}
    assert 0 < tm["functions"] < both["coarse"].stats["solve_time"]


def test_rest_blend_rest_zero_jerk_and_via():
    """q, v, a of the blend against finite differences of q; the ends at rest with zero
    jerk (the static-end rows); q(T/2) the via posture."""
    from flexitraj.ocp.transcription import Collocation, rest_blend
    T = 0.8
    c = Collocation(scheme="hermite-simpson", intervals=400, duration=T)
    q0, q1, via = np.array([0.3, -0.2]), np.array([-0.1, 0.5]), np.array([0.9, 0.4])
    q, v, a = rest_blend(c, q0, q1, via=via)
    t = c.t
    assert np.allclose(q[:, 0], q0, atol=1e-14) and np.allclose(q[:, -1], q1, atol=1e-14)
    mid = int(np.argmin(np.abs(t - T / 2)))
    assert abs(t[mid] - T / 2) < 1e-12 and np.allclose(q[:, mid], via, atol=1e-12)
    # derivatives: second-order finite differences on the uniform points (h = 1 ms)
    h = t[1] - t[0]
    assert np.allclose(np.gradient(q, h, axis=1, edge_order=2), v, atol=2e-4 * np.abs(v).max())
    assert np.allclose(np.gradient(v, h, axis=1, edge_order=2), a, atol=2e-4 * np.abs(a).max())
    for k in (0, -1):
        assert np.allclose(v[:, k], 0.0, atol=1e-12) and np.allclose(a[:, k], 0.0, atol=1e-12)
    # zero jerk at the ends: a grows as t^2 there (the quintic minimum-jerk blend: as t)
    jerk = np.gradient(a, h, axis=1, edge_order=2)
    assert np.abs(jerk[:, [0, -1]]).max() < 1e-3 * np.abs(jerk).max()
    from flexitraj.ocp.transcription import minimum_jerk
    _, _, a5 = minimum_jerk(c, q0, q1)
    j5 = np.gradient(a5, h, axis=1, edge_order=2)
    assert np.abs(j5[:, 0]).max() > 0.5 * np.abs(j5).max()
    # without a via: the straight blend, q(T/2) the mean of the ends
    qs, _, _ = rest_blend(c, q0, q1)
    assert np.allclose(qs[:, mid], 0.5 * (q0 + q1), atol=1e-12)


def test_mid_swing_pose_static_and_lifted():
    """The mid-swing posture: swing point midway and task.clearance up (the model's
    kinematics), and static over the ZMP target: the ground wrench of the posture at
    rest by Pinocchio's RNEA (an independent model built from the joints) has its ZMP
    there."""
    import pinocchio_ref as pr
    from flexitraj.model.cache import cached_model
    from flexitraj.ocp.tasks.halfstep import default_guess, mid_swing_pose, static_pose
    p = ft.load_problem(PROBLEMS / "halfstep13.toml")
    rigid = p.robot.rigid()
    m = cached_model(rigid)
    task = p.task
    A = static_pose(m, task, target=task.start, q_guess=default_guess(m))
    B = static_pose(m, task, target=task.end, q_guess=default_guess(m))
    M = mid_swing_pose(m, task, q_start=A, q_end=B)
    pts = np.array(m.casadi["points"](M))
    sw = pts[:, m.point_names.index(task.swing_point)]
    target = 0.5 * (np.asarray(task.start) + np.asarray(task.end)) + [0, 0, task.clearance]
    assert np.allclose(sw, target, atol=1e-8), (sw, target)
    ref = pr.build(rigid)
    assert tuple(ref.joint_names) == tuple(m.joint_names)
    z = np.zeros(m.n)
    W = ref.ground_wrench(M, z, z)                     # (F, M about the ground origin)
    zmp = np.array([-W[4], W[3]]) / W[2]
    assert np.allclose(zmp, task.zmp_target, atol=1e-7), (zmp, task.zmp_target)
    assert np.abs(M - 0.5 * (A + B)).max() < 1.0   # near the ends' mean, not another branch


def test_warm_start_options_by_feasibility():
    """The barrier of 1e-8 only where the start meets every row."""
    from flexitraj.ocp.nlp import (FEASIBLE_START_OPTIONS, FEASIBLE_START_TOL,
                                   WARM_START_OPTIONS, warm_start_options)

    def nlp(viol):
        return SimpleNamespace(violation=lambda z: (viol, "row"))

    assert warm_start_options(nlp(0.0), None) == FEASIBLE_START_OPTIONS
    assert warm_start_options(nlp(FEASIBLE_START_TOL), None) == FEASIBLE_START_OPTIONS
    assert warm_start_options(nlp(10 * FEASIBLE_START_TOL), None) == WARM_START_OPTIONS
    assert FEASIBLE_START_OPTIONS["ipopt.mu_init"] < WARM_START_OPTIONS["ipopt.mu_init"]


def test_feasible_warm_start_same_optimum():
    """halfstep13_compliant (N = 25): the rigid reference meets every row of the elastic
    NLP (the motor side evaluated on it); from it, the feasible-start options reach the
    optimum of the general warm start (mu = 1e-4, IPOPT's bound push) in fewer
    iterations (measured: 6 against 14)."""
    from flexitraj.ocp.nlp import WARM_START_OPTIONS
    p = ft.load_problem(PROBLEMS / "halfstep13_compliant.toml")
    r = ft.synthesize(p, reference="rigid")
    fast = ft.synthesize(p, reference="elastic", warm_start=r)
    general = {**WARM_START_OPTIONS, "ipopt.bound_push": 1e-2, "ipopt.bound_frac": 1e-2,
               "ipopt.slack_bound_push": 1e-2, "ipopt.slack_bound_frac": 1e-2}
    slow = ft.synthesize(p, reference="elastic", warm_start=r, solver_options=general)
    t = _fewer_iterations_same_optimum(fast, slow)
    assert np.abs(fast.sample(t).u - slow.sample(t).u).max() < 1e-3 * np.abs(slow.sample(t).u).max()


def _fewer_iterations_same_optimum(fast, slow):
    """Both solved, ``fast`` in fewer iterations, the same objective (1e-7 relative) and
    link motion (1e-4 rad on a 1 ms grid); returns that grid [s]."""
    assert fast.success and slow.success
    assert fast.stats["iterations"] < slow.stats["iterations"], (
        fast.stats["iterations"], slow.stats["iterations"])
    jf, js = fast.stats["objective"], slow.stats["objective"]
    assert abs(jf - js) <= 1e-7 * abs(js), (jf, js)
    t = np.linspace(0.0, slow.duration, int(round(slow.duration / 1e-3)) + 1)
    assert np.abs(fast.sample(t).q - slow.sample(t).q).max() < 1e-4
    return t


def test_mu_based_bound_multipliers_same_optimum_fewer_iterations():
    """A solve from the blend starts its bound multipliers at ``mu_init / slack``
    (:data:`~flexitraj.ocp.nlp.START_OPTIONS`) instead of IPOPT's constant 1: on
    halfstep13_elastic_floor's rigid half step on 12 intervals (its coarse solve) it
    reaches the same optimum in fewer iterations (measured: 22 against 46)."""
    p = ft.load_problem(PROBLEMS / "halfstep13_elastic_floor.toml",
                        overrides={"solver.initial_guess": "blend"})
    mu = ft.synthesize(p, reference="rigid", intervals=12)
    const = ft.synthesize(p, reference="rigid", intervals=12,
                          solver_options={"ipopt.bound_mult_init_method": "constant"})
    _fewer_iterations_same_optimum(mu, const)


def test_mu_based_start_only_from_the_blend(monkeypatch):
    """The coarse solve (from the blend) is the only one started mu-based: the fine solve
    from the coarse reference and the elastic warm start keep IPOPT's constant (mu-based,
    halfstep13's fine solve at N = 200 took 42 iterations against 17)."""
    import flexitraj.ocp.synthesis as synthesis
    from flexitraj.ocp.nlp import START_OPTIONS
    seen = []
    solve = synthesis.solve_nlp

    def spy(nlp, **kw):
        seen.append((nlp.colloc.N, dict(kw.get("options") or {})))
        return solve(nlp, **kw)

    monkeypatch.setattr(synthesis, "solve_nlp", spy)
    p = ft.load_problem(PROBLEMS / "halfstep13_compliant.toml")
    ft.synthesize(p, reference="elastic")
    key = "ipopt.bound_mult_init_method"
    assert [N for N, _ in seen] == [coarse_intervals(25), 25, 25], seen
    (_, coarse), (_, fine), (_, elastic) = seen
    assert coarse[key] == START_OPTIONS[key] == "mu-based"
    assert key not in fine and key not in elastic, (fine, elastic)
    assert elastic["ipopt.mu_init"] <= 1e-4          # the warm start's own options
