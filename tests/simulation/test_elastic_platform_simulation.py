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
