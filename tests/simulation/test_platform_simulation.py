"""References and flexitraj's closed loop on a moving platform (``halfstep13_deck``):
the zero-motion identity end to end, RK4 against an independent integrator with the
platform's motion read at every stage, the aware reference's ZMP° in the foot relative
to the deck, and what the platform-aware plan saves over a blind one."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import flexitraj as ft
from flexitraj.description.types import Platform, Sine
from flexitraj.model.dynamics import zmp_from_wrench
from flexitraj.model.platform import platform_motion

from paths import PROBLEMS

N = 12


def _deck(**over):
    p = ft.load_problem(PROBLEMS / "halfstep13_deck.toml",
                        overrides=[f"transcription.intervals={N}"])
    return dataclasses.replace(p, platform=dataclasses.replace(p.platform, **over)) if over else p


@pytest.fixture(scope="module")
def deck():
    p = _deck()
    rigid = ft.synthesize(p, reference="rigid")
    elastic = ft.synthesize(p, reference="elastic", warm_start=rigid)
    blind = ft.synthesize(_deck(reference="blind"), reference="elastic")
    return p, rigid, elastic, blind


def test_zero_motion_reproduces_the_fixed_floor():
    """A prescribed motion of zero amplitude: the same reference and closed loop as the
    same problem on the fixed floor (the platform's input carries the floor at rest)."""
    still = _deck(sines=(("heave", (Sine(0.0, 0.3),)),))
    floor = dataclasses.replace(still, platform=Platform())
    r0, rf = ft.synthesize(still, reference="rigid"), ft.synthesize(floor, reference="rigid")
    assert r0.model.platform and not rf.model.platform
    assert np.abs(r0.q - rf.q).max() < 1e-10
    s0, sf = ft.simulate(still, r0), ft.simulate(floor, rf)
    assert np.abs(s0.q - sf.q).max() < 1e-10
    assert np.abs(s0.zmp - sf.zmp).max() < 1e-10


def test_aware_reference_keeps_its_zmp_in_the_foot(deck):
    p, rigid, elastic, _ = deck
    lo, hi = p.robot.foot.bounds(p.task.zmp_margin)
    for ref in (rigid, elastic):
        assert ref.platform is not None and ref.model.platform
        s = ref.sample(np.linspace(0.0, p.task.duration, 301))
        assert np.all(s.zmp >= lo - 1e-3) and np.all(s.zmp <= hi + 1e-3)
    # ZMP° is relative to the deck: it is not the fixed floor's plan
    floor = dataclasses.replace(p, platform=dataclasses.replace(p.platform, reference="blind"))
    plan = ft.synthesize(floor, reference="rigid")
    t = np.linspace(0.1, p.task.duration - 0.1, 50)
    assert np.abs(rigid.sample(t).zmp - plan.sample(t).zmp).max() > 0.01


def test_rk4_follows_the_platform_at_every_stage(deck):
    """The closed loop's states against DOP853 (rtol 1e-11) of the plant with the inputs
    the loop held, the platform's base input evaluated at every instant; the same
    integration with the base held over each period is measurably off (what reading it
    only at the samples would cost)."""
    p, _, elastic, _ = deck
    sim = ft.simulate(p, elastic)
    model = ft.build_model(p.robot, platform=True)
    f = model.casadi["state_derivative"]           # (x, u, base), compiled numbers bound
    motion = platform_motion(p.platform, p.robot.gravity)
    dt, K, n = sim.dt, 60, model.n

    def run(held):
        def rhs(t, x, k):
            tb = k * dt if held else t
            return np.array(f(x, sim.u[k], motion.base(np.array([tb]))[0])).ravel()
        x = sim.x[0]
        for k in range(K):
            x = solve_ivp(rhs, (k * dt, (k + 1) * dt), x, method="DOP853", rtol=1e-11,
                          atol=1e-12, args=(k,)).y[:, -1]
        return x[:n]
    err = np.abs(run(False) - sim.x[K, :n]).max()
    stale = np.abs(run(True) - sim.x[K, :n]).max()
    assert err < 1e-9
    assert stale > 10 * err


def test_aware_plan_saves_what_a_blind_one_loses(deck):
    """The elastic reference planned with the deck's motion tracks its ZMP° within a few
    millimetres; planned on a fixed floor it is off by centimetres (pd, flexitraj's plant)."""
    p, _, elastic, blind = deck
    assert blind.platform is None and not blind.model.platform
    err = {}
    for name, ref in (("aware", elastic), ("blind", blind)):
        sim = ft.simulate(p, ref)
        assert sim.success
        err[name] = np.linalg.norm(sim.zmp - sim.zmp_ref, axis=1).max()
    assert err["aware"] < 5e-3
    assert err["blind"] > 10 * err["aware"]


def test_saved_aware_reference_keeps_its_platform(deck, tmp_path):
    """A saved aware reference comes back with the platform model and the deck's motion:
    its rebuilt model gives the saved ZMP° again."""
    p, _, elastic, blind = deck
    assert elastic.stats["platform"] == "aware" and blind.stats["platform"] == "blind"
    ft.save(elastic, tmp_path / "aware", problem=p)
    back = ft.load(tmp_path / "aware").reference.exact()
    assert back.model.platform and back.platform is not None
    t = np.linspace(0.0, p.task.duration, 41)
    q, dq, ddq, _ = back.link_motion(t)
    w = back.model.evaluate("load_and_wrench", q, dq, ddq, back.platform.base(t))[1]
    assert np.abs(zmp_from_wrench(w) - elastic.sample(t).zmp).max() < 1e-6


def test_identification_refuses_a_moving_platform():
    """Excitation and identification stand on the floor at rest: a deck would bias the
    springs' estimates, so a platform problem is refused with a one-line error."""
    from flexitraj.identification import excite
    with pytest.raises(ft.ProblemError, match="platform.kind"):
        excite(_deck(), duration=0.1)
