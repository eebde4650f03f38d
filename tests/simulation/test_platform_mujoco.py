"""The MuJoCo plants on a moving platform (flexitraj.export.mjcf's platform body,
flexitraj.simulation.mujoco_platform's drive, the measurements relative to the platform).

Checked against flexitraj's own closed loop on the platform (an independent plant: the
robot's equations in the platform frame with the platform's base input), on
problems/halfstep13_deck.toml at 12 intervals.
"""
from __future__ import annotations

import dataclasses
import hashlib

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

import flexitraj as ft                                            # noqa: E402
from flexitraj.description.types import PLATFORM_AXES, Platform  # noqa: E402
from flexitraj.export.mjcf import PLATFORM_JOINTS, to_mjcf       # noqa: E402
from flexitraj.model.platform import platform_motion            # noqa: E402

from paths import PROBLEMS                                       # noqa: E402

DECK = PROBLEMS / "halfstep13_deck.toml"


@pytest.fixture(scope="module")
def deck():
    """halfstep13_deck at 12 intervals (the aware plan)."""
    return ft.load_problem(DECK, overrides=["transcription.intervals=12"])


@pytest.fixture(scope="module")
def deck_rigid(deck):
    return ft.synthesize(deck, reference="rigid")


@pytest.fixture(scope="module")
def deck_elastic(deck, deck_rigid):
    return ft.synthesize(deck, reference="elastic", warm_start=deck_rigid)


def _without_comments(xml: str) -> str:
    return "\n".join(line for line in xml.splitlines() if "<!--" not in line)


@pytest.mark.parametrize("floor, digest", [
    (False, "5ab38150ab00e5e8f0788bda7bbd67df529c77a2515e1e80d88e6fec1456e2c5"),
    (True, "6e2a78b877d8889e3f729fb738613d9b262671b3aa7cff6378d04e269a51fca9")],
    ids=["welded", "floor"])
def test_fixed_floor_mjcf_is_unchanged(floor, digest):
    """On a fixed floor the MJCF is that of the immobile world, byte for byte (the
    digest of halfstep13's MJCF before the platform existed; the header comment names
    the problem file's path, which depends on the checkout, and is left out); the deck
    problem with a fixed platform gives the same robot without a platform body."""
    xml = to_mjcf(ft.load_problem(PROBLEMS / "halfstep13.toml"), floor=floor)
    assert hashlib.sha256(_without_comments(xml).encode()).hexdigest() == digest
    deck = ft.load_problem(DECK)
    fixed = to_mjcf(dataclasses.replace(deck, platform=Platform()), floor=floor)
    assert _without_comments(fixed) == _without_comments(xml)
    assert "platform" not in fixed


@pytest.mark.parametrize("floor", [False, True])
def test_platform_body_frame_is_the_motion_pose(floor):
    """At the coordinates c(t) of its joints the platform body's frame is
    PlatformMotion.pose(t) (also at large, arbitrary coordinates); welded, the robot
    hangs from it; on the floor the floor box is its geom and the robot is free."""
    problem = ft.load_problem(DECK)
    m = mujoco.MjModel.from_xml_string(to_mjcf(problem, floor=floor))
    d = mujoco.MjData(m)
    b = m.body("platform").id
    names = [f"platform_{axis}" for axis, _, _ in PLATFORM_JOINTS]
    assert [m.joint(i).name for i in range(6)] == names          # the chain's order
    assert np.all(m.dof_armature[:6] >= 1e11)
    motion = platform_motion(problem.platform, problem.robot.gravity)
    rng = np.random.default_rng(3)
    for t in rng.uniform(0.0, 10.0, 4):
        c = motion.coordinates(t)[0] + 0.5 * rng.standard_normal(6)
        for k, axis in enumerate(PLATFORM_AXES):
            d.qpos[m.joint(f"platform_{axis}").qposadr[0]] = c[k]
        mujoco.mj_kinematics(m, d)
        # the pose of those coordinates: s + c + R (x - c), R = Rz Ry Rx
        cz, sz = np.cos(c[5]), np.sin(c[5])
        cy, sy = np.cos(c[4]), np.sin(c[4])
        cx, sx = np.cos(c[3]), np.sin(c[3])
        R = (np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
             @ np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
             @ np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]]))
        piv = np.asarray(problem.platform.pivot, float)
        np.testing.assert_allclose(d.xmat[b].reshape(3, 3), R, rtol=0, atol=1e-14)
        np.testing.assert_allclose(d.xpos[b], c[:3] + piv - R @ piv, rtol=0, atol=1e-14)
    # and on the motion itself: PlatformMotion.pose
    t = 1.3
    d.qpos[:6] = [motion.coordinates(t)[0][PLATFORM_AXES.index(n.split("_")[1])]
                  for n in names]
    mujoco.mj_kinematics(m, d)
    R, o = motion.pose(t)
    np.testing.assert_allclose(d.xmat[b].reshape(3, 3), R[0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(d.xpos[b], o[0], rtol=0, atol=1e-15)
    if floor:
        assert m.geom("floor").bodyid[0] == b
        assert m.body("stance_sole").parentid[0] == 0
    else:
        robot = [i for i in range(m.nbody) if m.body_parentid[i] == b]
        assert robot and all(m.body_dofnum[i] == 0 for i in robot)    # welded to it


def test_welded_mujoco_agrees_on_the_deck(deck, deck_rigid):
    """The welded MuJoCo run on the moving deck agrees with flexitraj's own plant on the
    link angles (round-off: both are RK4 at the same step, MuJoCo on the platform's six
    driven joints, flexitraj with the platform's base input at the same stage times) and
    on the ZMP relative to the platform; the platform follows its motion to round-off."""
    a = ft.simulate(deck, deck_rigid)
    b = ft.simulate(deck, deck_rigid, plant="mujoco")
    assert a.success and b.success, (a.message, b.message)
    assert a.substeps == b.substeps and len(a.t) == len(b.t)
    assert a.t[-1] == pytest.approx(0.75)
    # round-off (the issue asks 1e-6 rad and 1 mm): a drive read at the steps' starts only
    # would be off by far more
    assert np.max(np.abs(a.q - b.q)) <= 1e-10                 # measured 2.7e-13 rad
    assert np.max(np.abs(a.zmp - b.zmp)) <= 1e-8              # measured 5.9e-11 m
    assert b.platform_error is not None and b.platform_error.shape == (len(b.t), 2)
    assert np.max(b.platform_error) <= 1e-12                  # measured 6e-14 m, rad
    assert "the platform followed its motion" in b.message
    # the deck moved: the same reference on a fixed floor is another run
    c = ft.simulate(dataclasses.replace(deck, platform=Platform()), deck_rigid,
                    plant="mujoco", duration=0.3)
    assert c.platform_error is None
    assert np.max(np.abs(c.zmp - b.zmp[:len(c.t)])) > 1e-3


def test_welded_mujoco_agrees_on_the_deck_with_a_push(deck, deck_rigid):
    """A push (its wrench in the ground frame, the platform's) agrees as well."""
    push = ft.Push(point="pelvis", wrench=[30.0, 10.0, 0.0, 0.0, 0.0, 2.0], start=0.03,
                   stop=0.07)
    a = ft.simulate(deck, deck_rigid, push=push, duration=0.1)
    b = ft.simulate(deck, deck_rigid, push=push, duration=0.1, plant="mujoco")
    assert a.success and b.success
    assert np.max(np.abs(a.q - b.q)) <= 1e-8                  # measured 8.2e-10 rad
    assert np.max(np.abs(a.zmp - b.zmp)) <= 1e-6


def test_floor_run_on_the_deck_stands(deck, deck_elastic):
    """The free robot on the moving deck's floor, the aware elastic reference under pd:
    the run completes, the robot does not fall, and what it reports is relative to the
    platform (the deck moves by centimetres; the foot slips by less than a millimetre on
    it)."""
    sim = ft.simulate(deck, deck_elastic, plant="mujoco-floor")
    assert sim.success, sim.message
    assert sim.plant == "mujoco-floor" and not sim.fell
    assert sim.t[-1] == pytest.approx(0.75)
    assert np.max(sim.platform_error) <= 1e-12                # measured 6e-14 m, rad
    assert np.max(sim.foot_tilt) < 5e-3                       # measured 0.32 mrad
    assert np.max(sim.foot_slip) < 2e-3                       # measured 0.36 mm
    cop = sim.cop[np.all(np.isfinite(sim.cop), axis=1)]
    foot = deck.robot.foot
    assert len(cop) > 0.9 * len(sim.t)
    # in the sole's rectangle on the platform (the sole slipped by less than 2 mm on it)
    assert np.all(np.abs(cop - np.asarray(foot.center)) <= np.asarray(foot.size) / 2 + 2e-3)
    # the deck itself moved by centimetres in the world over the run
    motion = platform_motion(deck.platform, deck.robot.gravity)
    _, o = motion.pose(sim.t)
    assert np.max(np.linalg.norm(o - o[0], axis=1)) > 0.01
