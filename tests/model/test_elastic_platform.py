"""The model on an elastic platform (``[platform] kind = "elastic"``: the deck's coordinates
as LE joints, the robot's ground moved by them) against independent routes:

* the deck's base input (casadi's derivatives of its pose) against the closed form of a
  prescribed motion (:meth:`PlatformMotion.base`), all six coordinates about an
  off-origin pivot;
* the static sink ``(m_robot + m_deck) g / k`` and the first vertical mode
  ``sqrt(k / (m_deck + m_robot))`` of a heave spring under a robot held rigid;
* a deck whose coordinates follow a motion gives the prescribed platform's wrench and
  load torques (the robot does not know what moves its ground);
* the energy of robot and deck is conserved without damping or input (finite
  differences of the energy along the dynamics), every coordinate sprung;
* the problem file: the deck's joints, the rigid robot keeps them, the blind plan locks
  them, bad fields.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import flexitraj as ft
from flexitraj.description.platform import with_support
from flexitraj.description.types import PLATFORM_AXES, Platform, Sine
from flexitraj.errors import ProblemError
from flexitraj.model.dynamics import build_model
from flexitraj.model.platform import PlatformMotion

from paths import PROBLEMS

DECK = PROBLEMS / "halfstep13_elastic_floor.toml"


def _deck(springs, *, mass=60.0, com=(0.03, -0.02, -0.08), pivot=(0.05, 0.1, -0.3),
          inertia=(5.0, 6.0, 9.0)):
    return Platform(kind="elastic", mass=mass, com=np.array(com, float),
                    pivot=np.array(pivot, float), inertia=np.diag(inertia),
                    springs=tuple(springs))


@pytest.fixture(scope="module")
def robot():
    return ft.load_problem(PROBLEMS / "halfstep13.toml").robot


def _locked(robot):
    """The robot held rigid: every joint of the robot LR, the deck's as they are."""
    return robot.with_joints([j if j.support else dataclasses.replace(j, type="LR")
                              for j in robot.joints])


def test_deck_base_matches_the_prescribed_closed_form():
    """``deck_base`` (AD of the pose) vs ``PlatformMotion.base`` (closed form)."""
    import casadi as ca
    from flexitraj.model.support import deck_base
    motion = Platform(kind="prescribed", pivot=np.array([0.1, -0.2, -1.5]), sines=tuple(
        (a, (Sine(0.05 + 0.01 * k, 0.3 + 0.1 * k, 0.2 * k),)) for k, a in enumerate(PLATFORM_AXES)))
    pm = PlatformMotion(motion)
    c, dc, ddc = (ca.SX.sym(n, 6) for n in ("c", "dc", "ddc"))
    base, J = deck_base(c, dc, ddc, motion.pivot, (0.0, 0.0, -9.81))
    f = ca.Function("f", [c, dc, ddc], [base, J])
    for t in (0.0, 0.37, 1.3):
        co = [pm.coordinates(t, k)[0] for k in range(3)]
        b, Jn = (np.array(v) for v in f(*co))
        assert np.abs(b.ravel() - pm.base(t)[0]).max() < 1e-12
        assert np.abs(Jn @ co[1] - b.ravel()[:6]).max() < 1e-12      # the twist is J dc


def test_static_sink_and_first_vertical_mode(robot):
    """A heave spring under the robot held rigid: static sink ``M g / k`` and the mode
    ``s = -c / 2M ± i sqrt(k / M - (c / 2M)²)``, ``M = m_deck + m_robot``."""
    k, c = 2.0e5, 2.0e3
    rob = _locked(with_support(robot, _deck([("heave", k, c)])))
    m = build_model(rob)
    assert m.joint_names == ("platform_heave",) and m.support == ("heave",)
    M = 60.0 + robot.total_mass
    x = m.static_state(np.zeros(1))
    assert x[0] == pytest.approx(-M * 9.81 / k, rel=1e-12)
    h = 1e-6
    J = np.column_stack([(m.state_derivative(x + h * e, np.zeros(0))
                          - m.state_derivative(x - h * e, np.zeros(0))) / (2 * h)
                         for e in np.eye(2)])
    ev = np.linalg.eigvals(J)
    wd = np.sqrt(k / M - (c / (2 * M)) ** 2)
    assert np.abs(ev.imag).max() == pytest.approx(wd, rel=1e-7)
    assert ev.real == pytest.approx([-c / (2 * M)] * 2, rel=1e-7)


def test_deck_following_a_motion_gives_the_prescribed_platform(robot):
    """Robot and deck moving: the elastic-deck model's robot loads and wrench equal the
    prescribed-platform model's under the same motion of its ground."""
    springs = [(a, 1e4 * (k + 1), 10.0) for k, a in enumerate(PLATFORM_AXES)]
    deck = _deck(springs)
    rd = with_support(robot, deck)
    md, mp = build_model(rd), build_model(robot, platform=True)
    pm = PlatformMotion(Platform(kind="prescribed", pivot=deck.pivot, sines=tuple(
        (a, (Sine(0.04 + 0.01 * k, 0.5 + 0.2 * k, 0.3 * k),)) for k, a in enumerate(PLATFORM_AXES))))
    rng = np.random.default_rng(3)
    n = mp.n
    for t in (0.2, 0.9):
        q, dq, ddq = (rng.normal(size=n) * s for s in (0.3, 1.0, 3.0))
        c = [pm.coordinates(t, k)[0] for k in range(3)]
        args = [np.r_[a, b] for a, b in zip((q, dq, ddq), c)]
        P, w = md.evaluate("load_and_wrench", *args)
        P0, w0 = mp.evaluate("load_and_wrench", q, dq, ddq, pm.base(t)[0])
        assert np.abs(P[:n] - P0).max() < 1e-9 * max(1.0, np.abs(P0).max())
        assert np.abs(w - w0).max() < 1e-9 * np.abs(w0).max()


def test_energy_is_conserved_without_damping(robot):
    """Every deck coordinate sprung, no damping, no input: ``dE/dt = 0`` along the
    coupled forward dynamics (central differences of ``E`` along ``dx``)."""
    springs = [(a, 2e4 * (k + 1), 0.0) for k, a in enumerate(PLATFORM_AXES)]
    m = build_model(with_support(robot, _deck(springs)))
    p = m.parameters.copy()
    n, nu = m.n, m.nu
    p[n:2 * n] = 0.0                           # spring damping
    p[3 * n + nu:3 * n + 2 * nu] = 0.0         # the motors' viscous term
    f, E = m.parametric["state_derivative"], m.parametric["energy"]

    def energy(y):
        return sum(float(v) for v in E(y, p))

    rng = np.random.default_rng(0)
    for _ in range(3):
        x = rng.normal(size=m.nx) * 0.2
        dx = np.array(f(x, np.zeros(nu), p)).ravel()
        h = 1e-6
        dE = (energy(x + h * dx) - energy(x - h * dx)) / (2 * h)
        # the power of each force alone is |dx| x |force| ~ 1e5-1e7 W here
        assert abs(dE) < 1e-8 * np.abs(dx).max() * max(1.0, energy(x))
    # with the deck's damping on, energy decreases
    p[n:2 * n] = m.damping
    x = rng.normal(size=m.nx) * 0.2
    dx = np.array(f(x, np.zeros(nu), p)).ravel()
    assert (energy(x + 1e-6 * dx) - energy(x - 1e-6 * dx)) / 2e-6 < 0


def test_problem_file_and_plans():
    """The problem's deck joints; ``rigid()`` keeps them elastic, the blind plan locks
    them; the robot's mass excludes the deck's."""
    pb = ft.load_problem(DECK)
    r = pb.robot
    assert [j.name for j in r.support_joints] == ["platform_heave", "platform_roll",
                                                  "platform_pitch"]
    assert r.total_mass == pytest.approx(ft.load_problem(PROBLEMS / "halfstep13.toml")
                                         .robot.total_mass)
    assert all(j.type == "LE" for j in r.rigid().support_joints)
    assert all(j.type == "LR" for j in r.locked_support().support_joints)
    assert r.scaled_elasticity(10.0).support_joints == r.support_joints
    m = build_model(r.locked_support())
    assert m.support == () and m.joint_names == build_model(r.without_support()).joint_names


@pytest.mark.parametrize("text, field", [
    ('kind = "elastic"\nmass = 60.0\ninertia = [1, 1, 1]', "kind"),
    ('kind = "elastic"\ninertia = [1, 1, 1]\nheave = { stiffness = 1e5 }', "mass"),
    ('kind = "elastic"\nmass = 60.0\ninertia = [1, 1, 3]\nheave = { stiffness = 1e5 }',
     "inertia"),
    ('kind = "elastic"\nmass = 60.0\ninertia = [1, 1, 1]\nheave = { stiffness = -1.0 }',
     "stiffness"),
    ('kind = "elastic"\nmass = 60.0\ninertia = [1, 1, 1]\n'
     'heave = { amplitude = 0.1, frequency = 1.0 }', "stiffness"),
    ('kind = "elastic"\nmass = 60.0\ninertia = [1, 1, 1]\nheave = { stiffness = 1e5 }\n'
     'samples = "deck.csv"', "samples"),
])
def test_bad_elastic_platform_fields(tmp_path, text, field):
    src = (PROBLEMS / "halfstep13.toml").read_text()
    src = src.replace('robot = "robots/', f'robot = "{PROBLEMS}/robots/')
    f = tmp_path / "bad.toml"
    f.write_text(src + "\n[platform]\n" + text + "\n")
    with pytest.raises(ProblemError) as e:
        ft.load_problem(f)
    assert str(f) in str(e.value) and field in str(e.value)
