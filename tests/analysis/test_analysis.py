"""Metrics on hand-made arrays with known answers."""
from __future__ import annotations

import csv
from types import SimpleNamespace

import numpy as np
import pytest

import flexitraj as ft
from flexitraj.analysis import metrics as an
from flexitraj.description.types import Foot
from flexitraj.reference.trajectory import Reference, ReferenceSample

from paths import PROBLEMS, ROOT
FOOT = Foot(center=np.array([0.0, 0.0]), size=np.array([0.30, 0.15]))


class FakeReference:
    """theta° = (sin t, cos t), q° = (t, 2t, -t), ZMP° = 0; everything else 0."""

    kind = "elastic"
    status = "Solve_Succeeded"
    success = True
    duration = 1.0
    joint_names = ("a", "b", "c")
    motor_names = ("a", "c")
    foot = FOOT

    def sample(self, t):
        t = np.atleast_1d(np.asarray(t, float))
        m = t.size
        z3, z2 = np.zeros((m, 3)), np.zeros((m, 2))
        q = np.stack([t, 2 * t, -t], axis=1)
        th = np.stack([np.sin(t), np.cos(t)], axis=1)
        return ReferenceSample(t=t, q=q, dq=z3, ddq=z3, xi=z3, theta=th, dtheta=z2,
                               ddtheta=z2, u=z2, load=z3, wrench=np.zeros((m, 6)), zmp=z2)


def _simulation(ref, t):
    s = ref.sample(t)
    m = t.size
    th = s.theta.copy()
    th[:, 0] += 0.01                                   # constant error 0.01 rad
    th[:, 1] += 0.02 * np.where(np.arange(m) % 2, 1.0, -1.0)   # +-0.02 rad
    q = s.q.copy()
    q[m // 2, 1] += 0.003                              # one-sample spike
    zmp = np.zeros((m, 2)) + [0.01, 0.0]
    out = (t >= 0.2 - 1e-12) & (t < 0.4 - 1e-12)
    zmp[out] = [0.2, 0.0]                              # 0.05 m beyond x = 0.15
    xi = np.zeros((m, 3))
    xi[:, 2] = -0.004 * np.sin(np.pi * t)
    u = np.zeros((m, 2))
    u[:, 1] = 3.0 * np.cos(2 * np.pi * t)
    return SimpleNamespace(t=t, q=q, dq=s.dq, xi=xi, load=s.load, theta=th, dtheta=s.dtheta,
                           u=u, wrench=s.wrench, zmp=zmp, joint_names=ref.joint_names,
                           motor_names=ref.motor_names, success=True, kind="elastic")


def test_tracking_metrics_known_answers():
    ref = FakeReference()
    t = np.arange(1001) * 1e-3
    m = an.tracking_metrics(ref, _simulation(ref, t))
    assert m["per_motor"]["a"]["theta_error_max"] == pytest.approx(0.01, abs=1e-12)
    assert m["per_motor"]["a"]["theta_error_rms"] == pytest.approx(0.01, abs=1e-12)
    assert m["per_motor"]["c"]["theta_error_max"] == pytest.approx(0.02, abs=1e-12)
    assert m["per_motor"]["c"]["theta_error_rms"] == pytest.approx(0.02, abs=1e-12)
    assert m["theta_error_max"] == pytest.approx(0.02) and m["theta_error_rms"] == pytest.approx(0.02)
    assert m["q_error_max"] == pytest.approx(0.003, abs=1e-12)
    assert m["per_joint"]["b"]["q_error_max"] == pytest.approx(0.003, abs=1e-12)
    assert m["per_joint"]["b"]["q_error_rms"] == pytest.approx(0.003 / np.sqrt(1001), rel=1e-9)
    assert m["per_joint"]["a"]["q_error_max"] == 0.0
    assert m["zmp_error_max"] == pytest.approx(0.2, abs=1e-12)
    assert m["zmp_excursion_max"] == pytest.approx(0.05, abs=1e-12)
    assert m["time_outside"] == pytest.approx(0.2, abs=1e-9)
    assert m["fraction_outside"] == pytest.approx(0.2, abs=1e-9)
    assert m["first_exit_time"] == pytest.approx(0.2, abs=1e-12)
    assert m["xi_max"] == pytest.approx(0.004, abs=1e-12)
    assert m["per_joint"]["c"]["xi_max"] == pytest.approx(0.004, abs=1e-12)
    assert m["u_peak"] == pytest.approx(3.0) and m["per_motor"]["a"]["u_peak"] == 0.0
    assert m["samples"] == 1001 and m["t_end"] == 1.0 and m["success"] is True


def test_tracking_metrics_match_columns_by_name():
    ref = FakeReference()
    t = np.arange(101) * 1e-2
    sim = _simulation(ref, t)
    sim.theta = sim.theta[:, ::-1]
    sim.motor_names = ("c", "a")
    sim.q = sim.q[:, ::-1]
    sim.joint_names = ("c", "b", "a")
    m = an.tracking_metrics(ref, sim)
    assert m["per_motor"]["a"]["theta_error_max"] == pytest.approx(0.01, abs=1e-12)
    assert m["per_motor"]["c"]["theta_error_max"] == pytest.approx(0.02, abs=1e-12)
    assert m["q_error_max"] == pytest.approx(0.003, abs=1e-12)
    sim.motor_names = ("x", "a")
    with pytest.raises(ValueError, match="no motors"):
        an.tracking_metrics(ref, sim)


def test_zmp_helpers():
    z = np.array([[0.0, 0.0], [0.15, 0.075], [0.18, 0.0], [0.18, 0.115], [np.nan, 0.0]])
    d = an.zmp_excursion(z, FOOT)
    np.testing.assert_allclose(d[:4], [0.0, 0.0, 0.03, 0.05], atol=1e-12)
    o = an.outside_foot(np.arange(5.0), z, FOOT)    # samples 2, 3, 4 outside (NaN counts)
    assert o["time_outside"] == pytest.approx(2.5) and o["fraction_outside"] == pytest.approx(2.5 / 4)
    assert o["first_exit_time"] == 2.0
    assert an.outside_foot(np.arange(3.0), np.zeros((3, 2)), FOOT) == \
        {"time_outside": 0.0, "fraction_outside": 0.0, "first_exit_time": None}
    np.testing.assert_allclose(an.sample_weights(np.array([0.0, 1.0, 3.0])), [0.5, 1.5, 1.0])
    t = an.uniform_grid(0.75)
    assert t.size == 751 and t[-1] == 0.75
    t = an.uniform_grid(0.0105)
    assert t[-1] == 0.0105 and t[-2] == pytest.approx(0.010)


def _params(types, motors):
    jn = tuple(f"j{i}" for i in range(len(types)))
    idx = {nm: i for i, nm in enumerate(jn)}
    mn = tuple(jn[i] for i in motors)
    return SimpleNamespace(
        joint_names=jn, motor_names=mn, types=tuple(types),
        stiffness=np.array([100.0, 200.0, 300.0]), damping=np.array([1.0, 2.0, 3.0]),
        q_rest=np.zeros(3), motor_I=np.array([0.5, 0.25]), motor_B=np.array([0.1, 0.2]),
        motor_S=np.array([0.01, 0.02]),
        index_AE=np.array([i for i, t in enumerate(types) if t == "AE"]),
        index_LE=np.array([i for i, t in enumerate(types) if t == "LE"]),
        index_AR=np.array([i for i, t in enumerate(types) if t == "AR"]),
        index_motor=np.array([idx[nm] for nm in mn]),
        motor_is_AE=np.array([types[idx[nm]] == "AE" for nm in mn]))


def test_dynamics_residuals_hand_made():
    """Joints: j0 LE, j1 AE, j2 AR; motors j1 (AE), j2 (AR). Build a sample that
    satisfies every equation, then break each block by a known amount."""
    p = _params(("LE", "AE", "AR"), motors=[1, 2])
    ref = SimpleNamespace(kind="elastic", parameters=p)
    m = 4
    rng = np.random.default_rng(1)
    q, dq, ddq = (rng.normal(size=(m, 3)) for _ in range(3))
    xi = np.zeros((m, 3))
    xi[:, 0] = q[:, 0]
    xi[:, 1] = rng.normal(size=m) * 1e-2
    dth = np.stack([dq[:, 1] - rng.normal(size=m) * 1e-2, dq[:, 2]], axis=1)
    ddth = np.stack([rng.normal(size=m), ddq[:, 2]], axis=1)
    dxi1 = dq[:, 1] - dth[:, 0]
    spring1 = 200.0 * xi[:, 1] + 2.0 * dxi1
    P = np.zeros((m, 3))
    P[:, 0] = -(100.0 * xi[:, 0] + 1.0 * dq[:, 0])
    P[:, 1] = -spring1
    P[:, 2] = rng.normal(size=m) * 10
    u = np.stack([0.5 * ddth[:, 0] + 0.1 * dth[:, 0] - 0.01 * spring1,
                  0.25 * ddq[:, 2] + 0.2 * dq[:, 2] + 0.02 * P[:, 2]], axis=1)
    s = SimpleNamespace(q=q, dq=dq, ddq=ddq, xi=xi, theta=None, dtheta=dth, ddtheta=ddth,
                        u=u, load=P)
    r = an.dynamics_residuals(ref, s)
    for k in ("LE", "AE", "AR", "AE_motor"):
        assert np.max(np.abs(r[k])) < 1e-12, k
    s.load = P + np.array([0.5, 0.0, 0.0])                    # LE row off by 0.5 N m
    r = an.dynamics_residuals(ref, s)
    np.testing.assert_allclose(r["LE"], 0.5, atol=1e-12)
    assert np.max(np.abs(r["AE"])) < 1e-12
    s.load = P
    s.u = u + np.array([0.0, 0.03])                           # AR motor off by 0.03 V
    r = an.dynamics_residuals(ref, s)
    np.testing.assert_allclose(r["AR"], 0.03, atol=1e-12)
    assert np.max(np.abs(r["AE_motor"])) < 1e-12
    s.u = u + np.array([-0.07, 0.0])                          # AE motor off by -0.07 V
    r = an.dynamics_residuals(ref, s)
    np.testing.assert_allclose(r["AE_motor"], -0.07, atol=1e-12)
    # a rigid reference: every motor an AR row, no elastic rows
    rig = SimpleNamespace(kind="rigid", parameters=p)
    s.u = np.stack([0.5 * ddq[:, 1] + 0.1 * dq[:, 1] + 0.01 * P[:, 1], u[:, 1]], axis=1)
    r = an.dynamics_residuals(rig, s)
    assert r["AR"].shape == (m, 2) and np.max(np.abs(r["AR"])) < 1e-12
    assert r["LE"].shape == (m, 0) and r["AE_motor"].shape == (m, 0)


# arm: (arm2 with an AE elbow, its model), shared (tests/conftest.py)


def _reference(model, kind):
    from flexitraj.ocp.transcription import Collocation, minimum_jerk
    T, N = 0.4, 8
    c = Collocation(scheme="hermite-simpson", intervals=N, duration=T)
    q, v, a = minimum_jerk(c, [-0.5, 0.4], [0.1, -0.1])
    ref = Reference(kind=kind, status="Solve_Succeeded", success=True, duration=T,
                    scheme="hermite-simpson", intervals=N, model=model,
                    q=q, v=v, a=a)
    if kind == "elastic":
        ref.compute_motor_side()
    return ref


def test_reference_metrics_on_a_real_reference(arm):
    problem, model = arm
    for kind in ("elastic", "rigid"):
        ref = _reference(model, kind)
        T = ref.duration
        A = model.point(ref.sample(0.0).q[0], "tip") + [0.01, 0.0, 0.0]
        B = model.point(ref.sample(T).q[0], "tip") + [0.0, 0.0, -0.02]
        task = SimpleNamespace(swing_point="tip", start=A, end=B)
        # the arm's "ZMP" is far away: use a huge foot, then one with a known gap
        big = Foot(center=np.zeros(2), size=np.array([1e3, 1e3]))
        prob = SimpleNamespace(robot=SimpleNamespace(foot=big), task=task)
        m = an.reference_metrics(ref, prob)
        assert m["swing_error_A"] == pytest.approx(0.01, abs=1e-12)
        assert m["swing_error_B"] == pytest.approx(0.02, abs=1e-12)
        assert m["zmp_excursion_max"] == 0.0
        assert m["residual_max"] < 1e-12, m
        assert m["load_peak"] > 1.0
        if kind == "elastic":
            assert m["residual_AE"] is not None and m["residual_LE"] is None
        else:
            assert m["residual_AE"] is None and m["xi_max"] == 0.0
        z = ref.sample(an.uniform_grid(T)).zmp
        expected = np.max(an.zmp_excursion(z, problem.robot.foot))
        prob.robot.foot = problem.robot.foot
        assert an.reference_metrics(ref, prob)["zmp_excursion_max"] == pytest.approx(expected)


def test_swing_path_metrics_known_path():
    """A swing point that goes from A to B on a half sine outwards (amplitude 0.05 m
    across the line) and up (0.04 m), on a line A -> B at 45 degrees: the lateral max,
    the height max and the time above AIR_HEIGHT (1 mm) are those of the formulas."""
    T, dt = 0.8, 1.0e-3
    t = an.uniform_grid(T, dt)
    s = t / T
    A, B = np.array([0.1, 0.2, 0.0]), np.array([0.4, 0.5, 0.0])
    along = (B - A)[:2] / np.linalg.norm((B - A)[:2])
    normal = np.array([-along[1], along[0]])
    p = np.zeros((t.size, 3))
    p[:, :2] = A[:2] + np.outer(s, (B - A)[:2]) + np.outer(0.05 * np.sin(np.pi * s), normal)
    p[:, 2] = 0.04 * np.sin(np.pi * s) ** 2
    m = an.swing_path_metrics(t, p, A, B)
    assert m["swing_lateral_max_m"] == pytest.approx(0.05, abs=1e-9)
    assert m["swing_clearance_max_m"] == pytest.approx(0.04, abs=1e-9)
    # z > 1 mm while sin²(pi s) > 1/40
    s0 = np.arcsin(np.sqrt(an.AIR_HEIGHT / 0.04)) / np.pi
    assert m["swing_air_time_s"] == pytest.approx(T * (1 - 2 * s0), abs=2 * dt)
    # on the other side of the line: the same distance; A = B: the distance from A
    q = p.copy()
    q[:, :2] = A[:2] - np.outer(0.05 * np.sin(np.pi * s), normal) + np.outer(s, (B - A)[:2])
    assert an.lateral_offset(q, A, B).max() == pytest.approx(0.05, abs=1e-9)
    # A = B: the larger of |x - x_A|, |y - y_A|, the square the lane bound keeps it in
    assert an.lateral_offset(q, A, A).max() == pytest.approx(np.abs(q[:, :2] - A[:2]).max())


def test_reference_metrics_see_a_broken_motor_side(arm):
    problem, model = arm
    ref = _reference(model, "elastic")

    class Broken:
        def __getattr__(self, k):
            return getattr(ref, k)

        def sample(self, t):
            s = ref.sample(t)
            u = s.u.copy()
            u[:, 0] += 0.011                    # the AR shoulder's input off by 0.011 V
            return ReferenceSample(**{**s.__dict__, "u": u})

    m = an.reference_metrics(Broken(), SimpleNamespace(robot=problem.robot, task=None))
    S = model.motor_S[0]
    assert m["residual_AR"] == pytest.approx(0.011 / S / m["load_peak"], rel=1e-6)
    assert m["residual_max"] == m["residual_AR"]
    assert "swing_error_A" not in m


def test_positions_and_skeleton(arm):
    _, model = arm
    ref = _reference(model, "rigid")
    t = np.array([0.0, 0.1, 0.4])
    O = an.frame_positions(ref, t)
    Pp = an.point_positions(ref, t)
    assert O.shape == (3, 2, 3) and Pp.shape == (3, 1, 3)
    q = ref.sample(t).q
    for i in range(3):
        np.testing.assert_allclose(O[i, 1], model.frame(q[i], "elbow")[:3, 3], atol=1e-14)
        np.testing.assert_allclose(Pp[i, 0], model.evaluate("points", q[i])[:, 0], atol=1e-14)
    sk = an.skeleton(ref)
    assert sk["frame_names"] == ("shoulder", "elbow")
    assert list(sk["frame_parents"]) == [-1, 0] and list(sk["point_joints"]) == [1]


def test_comparison_table_markdown_csv(tmp_path):
    results = {"rigid": {"q_error_max": 6.4e-3, "zmp_error_max": 0.15, "first_exit_time": None,
                         "success": True, "per_motor": {"a": {"u_peak": 1.0}}},
               "elastic": {"q_error_max": 2.0e-4, "zmp_error_max": 0.003, "first_exit_time": None,
                           "success": True, "extra": 7}}
    rows = an.comparison_table(results)
    keys = [r["metric"] for r in rows]
    assert keys[:2] == ["q_error_max", "zmp_error_max"] and keys[-1] == "extra"
    assert "per_motor.a.u_peak" not in keys
    row = rows[0]
    assert row["rigid"] == 6.4e-3 and row["elastic"] == 2.0e-4 and row["unit"] == "rad"
    assert rows[-1]["rigid"] is None and rows[-1]["elastic"] == 7
    md = an.to_markdown(rows)
    lines = md.strip().splitlines()
    assert lines[0] == "| metric | unit | rigid | elastic |"
    assert len(lines) == 2 + len(rows)
    assert "| max \\|q° − q\\| | rad | 0.0064 | 0.0002 |" in md
    assert "–" in md and "yes" in md
    path = an.to_csv(rows, tmp_path / "table.csv")
    with open(path, newline="", encoding="utf-8") as fh:
        back = list(csv.DictReader(fh))
    assert len(back) == len(rows) and float(back[0]["rigid"]) == 6.4e-3
    assert back[-1]["rigid"] == ""
    nested = an.comparison_table({"x": {"tracking": {"q_error_max": 1.0},
                                        "reference": {"residual_max": 2.0}}})
    assert [r["metric"] for r in nested] == ["reference.residual_max", "tracking.q_error_max"]
    assert nested[1]["label"].endswith("(tracking)")
    picked = an.comparison_table(results, metrics=["zmp_error_max"])
    assert len(picked) == 1 and picked[0]["elastic"] == 0.003


def test_success_row_says_it_is_not_a_zmp_or_fall_check():
    """A floor run may have the ZMP outside the foot, or fall, and still 'succeed' (the
    simulation ran to the end): the table says what its success row means."""
    rows = an.comparison_table({"rigid": {"time_outside": 0.37, "fell": True, "success": True}})
    label = next(r["label"] for r in rows if r["metric"] == "success")
    assert label != "success" and "diverge" in label
    md = an.to_markdown(rows)
    assert "| success |" not in md and "| ran to the end (did not diverge) |  | yes |" in md
    nested = an.comparison_table({"x": {"reference": {"success": True}}})
    assert "converged" in nested[0]["label"] and "diverge" not in nested[0]["label"]
