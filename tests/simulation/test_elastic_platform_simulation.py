"""Closed loop on an elastic platform (``problems/halfstep13_elastic_floor.toml`` on a
coarse grid): flexitraj's plant against MuJoCo (the deck a body on a slide and two
hinges with MuJoCo's joint springs), the rigid limit of the deck (its stiffness and
damping × 10, 100, 1000 against the fixed floor's plant), and what an aware plan gains
over a blind one.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import flexitraj as ft
from flexitraj.analysis.metrics import tracking_metrics

from paths import PROBLEMS

pytest.importorskip("mujoco")

DECK = PROBLEMS / "halfstep13_elastic_floor.toml"
N = 12


def _problem(plan: str):
    return ft.load_problem(DECK, overrides=[f"transcription.intervals={N}",
                                            f"platform.reference={plan}"])


@pytest.fixture(scope="module")
def aware():
    pb = _problem("aware")
    rigid = ft.synthesize(pb, reference="rigid")
    return pb, rigid, ft.synthesize(pb, reference="elastic", warm_start=rigid)


@pytest.fixture(scope="module")
def blind():
    pb = _problem("blind")
    return pb, ft.synthesize(pb, reference="elastic")


def test_references_move_the_deck(aware, blind):
    """The aware plan moves the deck on its springs (it sinks under the robot's weight and
    rolls and pitches with the step); the blind one holds it at rest."""
    pb, rigid, elastic = aware
    n = len(pb.robot.without_support().joint_names)
    for ref in (rigid, elastic):
        deck = ref.sample(np.linspace(0, ref.duration, 50)).q[:, n:]
        mass = pb.robot.total_mass + pb.platform.mass
        assert deck[0, 0] == pytest.approx(-mass * 9.81 / 2.0e5, rel=1e-6)
        assert np.ptp(deck[:, 1:], axis=0).min() > 1e-5
    assert blind[1].stats["platform"] == "blind"
    assert np.abs(blind[1].sample(np.linspace(0, 0.75, 20)).q[:, n:]).max() == 0.0


@pytest.mark.parametrize("which", ["rigid", "elastic"])
def test_mujoco_welded_agrees_with_flexitraj(aware, which):
    """Robot and deck in MuJoCo (welded to the deck) and in flexitraj's plant: the same
    motion within 1e-6 rad (and m), the same ZMP relative to the deck within 1 mm."""
    pb, rigid, elastic = aware
    ref = rigid if which == "rigid" else elastic
    a = ft.simulate(pb, ref)
    b = ft.simulate(pb, ref, plant="mujoco")
    assert a.success and b.success
    assert np.abs(a.q - b.q).max() < 1e-6
    assert np.abs(a.zmp - b.zmp).max() < 1e-3
    # the deck moved: a non-trivial check
    assert np.ptp(a.q[:, -2:], axis=0).min() > 1e-5


def test_aware_plan_tracks_and_blind_plan_does_not(aware, blind):
    """Under pd on flexitraj's plant the aware elastic reference keeps the ZMP within
    5 mm of its ZMP° (2.0 mm on this coarse grid, 0.18 mm at N = 25); the blind one,
    planned on a rigid floor, is off by ten times more."""
    pb, _, elastic = aware
    ma = tracking_metrics(elastic, ft.simulate(pb, elastic))
    mb = tracking_metrics(blind[1], ft.simulate(blind[0], blind[1]))
    assert ma["zmp_error_max"] < 5e-3
    assert mb["zmp_error_max"] > 10 * ma["zmp_error_max"]


def test_rigid_limit_recovers_the_fixed_floor(blind):
    """The deck's stiffness and damping × f: the robot's motion under the blind reference
    tends to its motion on the fixed floor's plant, as 1/f. The ZMP converges until the
    deck's response to each sample's input step (its acceleration, ``ΔF / M``, which no
    stiffness removes) is what remains: 0.4 mm."""
    pb, ref = blind
    floor = ft.load_problem(PROBLEMS / "halfstep13.toml",
                            overrides=[f"transcription.intervals={N}"])
    ref_floor = ft.synthesize(floor, reference="elastic")
    assert ref_floor.stats["objective"] == pytest.approx(ref.stats["objective"], rel=1e-9)
    s_floor = ft.simulate(floor, ref_floor)
    n = s_floor.q.shape[1]
    dq, dz = [], []
    for f in (1.0, 10.0, 100.0, 1000.0):
        rob = pb.robot.with_springs({j.name: (j.stiffness * f, j.damping * f)
                                     for j in pb.robot.support_joints})
        s = ft.simulate(dataclasses.replace(pb, robot=rob), ref)
        assert s.success
        dq.append(np.abs(s.q[:, :n] - s_floor.q).max())
        dz.append(np.abs(s.zmp - s_floor.zmp).max())
    ratios = np.array(dq[:-1]) / np.array(dq[1:])
    # measured: 6.3e-4, 1.7e-4, 1.7e-5, 1.7e-6 rad (ratios 3.8, 9.7, 10.1): 1/f from f = 10
    assert np.all(ratios > 2.0) and np.all(ratios[1:] > 8.0), (dq, ratios)
    assert dq[-1] < 1e-5
    assert dz[-1] < 1e-3 and dz[-1] < dz[0] / 20


def test_mujoco_floor_run_stands(aware):
    """The free robot on the sprung deck in MuJoCo (the deck's box its floor): the aware
    elastic reference keeps the CoP relative to the deck within 5 mm of ZMP° and the
    stance foot flat."""
    pb, _, elastic = aware
    s = ft.simulate(pb, elastic, plant="mujoco-floor")
    assert s.success and not s.fell
    m = tracking_metrics(elastic, s)
    assert m["zmp_error_max"] < 5e-3
    assert np.degrees(np.max(s.foot_tilt)) < 0.1


def test_push_save_reload_and_view(aware, tmp_path):
    """A push on the robot standing on the deck (in the deck's frame); the run saved and
    loaded (the reference's model rebuilt with its deck, its metrics without rebuilding
    it); the 3D view moves the scene by the run's deck pose."""
    pb, _, elastic = aware
    push = ft.Push(point="r_hip_y", wrench=np.r_[30.0, 0.0, 0.0, 0.0, 0.0, 0.0], start=0.2,
                   stop=0.3)
    base = ft.simulate(pb, elastic)
    pushed = ft.simulate(pb, elastic, push=push)
    assert pushed.success
    assert np.abs(pushed.zmp - base.zmp).max() > 1e-3          # the push moved the ZMP
    folder = tmp_path / "run"
    ft.save({"reference": elastic, "simulation": base}, folder, problem=pb)
    run = ft.load(folder)
    m = tracking_metrics(run.reference, run.simulation)
    assert m["zmp_error_max"] == pytest.approx(
        tracking_metrics(elastic, base)["zmp_error_max"], rel=1e-9)
    assert run.reference.model.joint_names == elastic.model.joint_names
    assert run.reference.model.support == ("heave", "roll", "pitch")
    from flexitraj.plots.view import platform_of
    motion = platform_of(pb, base)
    t = np.array([0.1, 0.4])
    heave = np.interp(t, base.t, base.q[:, list(base.joint_names).index("platform_heave")])
    assert motion.pose(t)[1][:, 2] == pytest.approx(heave, abs=1e-6)


def test_scaled_springs_and_refusals(tmp_path):
    """``stiffness_scale`` sweeps scale the robot's springs, not the deck's; identification
    and walks refuse an elastic platform with one-line errors."""
    from flexitraj.sweep.cases import load_case_problem
    spec = {"base": str(DECK), "base_overrides": {}, "overrides": {},
            "scales": {"stiffness": 2.0}}
    pb = load_case_problem(spec)
    ref = ft.load_problem(DECK)
    for j, k in zip(pb.robot.joints, ref.robot.joints):
        assert j.stiffness == (k.stiffness if (j.support or j.type not in ("AE", "LE"))
                               else 2.0 * k.stiffness)
    from flexitraj.identification.measurements import refuse_platform
    with pytest.raises(ft.ProblemError, match="kind"):
        refuse_platform(ref)
    with pytest.raises(ft.ProblemError, match="an elastic platform"):
        ft.load_problem(PROBLEMS / "walk13.toml", overrides=[
            'platform.kind="elastic"', "platform.mass=60.0", "platform.inertia=[5, 5, 9]",
            "platform.heave={stiffness=2e5, damping=2e3}"])


def test_blind_tvlqr_does_not_feed_the_deck_back(blind):
    """``tvlqr`` of a blind plan is designed with the deck held: zero gains on the deck's
    state, the robot's gains those of the held model; it tracks without diverging."""
    from flexitraj.control.lqr import tvlqr
    pb, ref = blind
    pb = dataclasses.replace(pb, control=dataclasses.replace(pb.control, law="tvlqr"))
    lq = tvlqr(pb, ref)
    m = ref.model
    deck = [k for k, nm in enumerate(m.joint_names) if nm in m.deck_joints]
    cols = deck + [m.n + k for k in deck]
    assert lq.K.shape[2] == m.nx and np.abs(lq.K[:, :, cols]).max() == 0.0
    assert np.abs(lq.K).max() > 0.0
    s = ft.simulate(pb, ref)
    assert s.success
    assert tracking_metrics(ref, s)["zmp_error_max"] < 0.1
