"""The model on a moving platform (``build_model(robot, platform=True)``) against
independent routes: the fixed floor (zero motion), rotated gravity (a static tilt), the
closed form of the ZMP on a translating platform, and Newton–Euler of every link mass in
the world frame by finite differences along a motion of robot and platform (every one of
the six platform coordinates moving, about an off-origin pivot). The platform's base
input itself is checked against finite differences of its world pose."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import flexitraj as ft
from flexitraj.description.types import Platform, Sine
from flexitraj.model.dynamics import build_model
from flexitraj.model.platform import PlatformMotion, fixed_base

from paths import PROBLEMS

#: every coordinate moves, about a pivot off the origin (amplitudes m, rad; Hz; rad)
MOTION = Platform(kind="prescribed", pivot=np.array([0.1, -0.2, -1.5]), sines=(
    ("surge", (Sine(0.1, 0.4),)), ("sway", (Sine(0.07, 0.3, 0.5),)),
    ("heave", (Sine(0.05, 0.7), Sine(0.01, 1.3, 0.2))), ("roll", (Sine(0.1, 0.5, 0.3),)),
    ("pitch", (Sine(0.08, 0.6, 1.0),)), ("yaw", (Sine(0.05, 0.5, 0.2),))))


@pytest.fixture(scope="module")
def models():
    robot = ft.load_problem(PROBLEMS / "halfstep13.toml").robot
    return robot, build_model(robot), build_model(robot, platform=True)


def _motion(n, seed=0):
    rng = np.random.default_rng(seed)
    A, W = rng.normal(size=n) * 0.2, rng.uniform(1.0, 3.0, size=n)
    return (lambda t: A * np.sin(W * t), lambda t: A * W * np.cos(W * t),
            lambda t: -A * W ** 2 * np.sin(W * t))


def test_base_input_is_the_derivative_of_the_pose():
    """Twist and acceleration of the base input vs central differences of ``pose(t)``."""
    pm = PlatformMotion(MOTION)
    t, h = np.array([0.3, 0.71, 1.9]), 1e-5
    R, o = pm.pose(t)
    (Rp, op), (Rm, om) = pm.pose(t + h), pm.pose(t - h)
    W = np.swapaxes(R, -1, -2) @ ((Rp - Rm) / (2 * h))
    w = np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], axis=1)
    v = np.einsum("kji,kj->ki", R, (op - om) / (2 * h))
    b, bp, bm = pm.base(t), pm.base(t + h), pm.base(t - h)
    g = np.einsum("kji,j->ki", R, [0.0, 0.0, -9.81])
    assert np.abs(b[:, 0:3] - w).max() < 1e-8
    assert np.abs(b[:, 3:6] - v).max() < 1e-8
    assert np.abs((bp[:, 0:6] - bm[:, 0:6]) / (2 * h) - (b[:, 6:12] + np.c_[0 * g, g])).max() < 1e-7
    # the pivot stays where it is in the world, up to the translations
    c = np.asarray(MOTION.pivot)
    s = pm.coordinates(t)[:, 0:3]
    assert np.allclose(o + np.einsum("kij,j->ki", R, c), s + c, atol=1e-14)


def test_zero_motion_is_the_fixed_floor(models):
    robot, m0, m1 = models
    rng = np.random.default_rng(1)
    q, dq, ddq = rng.normal(size=m0.n) * 0.3, rng.normal(size=m0.n), rng.normal(size=m0.n)
    b = fixed_base(robot.gravity)
    assert np.array_equal(m0.ground_wrench(q, dq, ddq), m1.ground_wrench(q, dq, ddq, base=b))
    assert np.array_equal(m0.load_torque(q, dq, ddq), m1.load_torque(q, dq, ddq, base=b))
    x, u = m0.static_state(q), rng.normal(size=m0.nu)
    assert np.array_equal(m0.state_derivative(x, u), m1.state_derivative(x, u, base=b))
    # the platform model's default base is the floor at rest
    assert np.array_equal(m1.zmp(q, dq, ddq), m0.zmp(q, dq, ddq))


def test_static_tilt_is_rotated_gravity(models):
    """A platform tilted by roll and pitch, at rest: the model of a robot whose gravity is
    the world's seen from the platform, ``R^T g``."""
    robot, _, m1 = models
    roll, pitch = 0.07, -0.05
    tilt = Platform(kind="prescribed", sines=(("roll", (Sine(roll, 0.0, np.pi / 2),)),
                                              ("pitch", (Sine(pitch, 0.0, np.pi / 2),))))
    pm = PlatformMotion(tilt, robot.gravity)
    b = pm.base(np.array([0.3]))[0]
    assert np.abs(b[:9]).max() < 1e-15                 # at rest: only gravity
    R = pm.pose(np.array([0.3]))[0][0]
    tilted = build_model(dataclasses.replace(robot, gravity=tuple(R.T @ np.asarray(robot.gravity))))
    rng = np.random.default_rng(2)
    q, dq, ddq = rng.normal(size=m1.n) * 0.3, rng.normal(size=m1.n), rng.normal(size=m1.n)
    assert np.allclose(m1.ground_wrench(q, dq, ddq, base=b), tilted.ground_wrench(q, dq, ddq),
                       rtol=1e-12, atol=1e-9)
    x, u = tilted.static_state(q), rng.normal(size=m1.nu)
    assert np.allclose(m1.state_derivative(x, u, base=b), tilted.state_derivative(x, u),
                       rtol=1e-12, atol=1e-8)


def _links(model, robot, q):
    """Centres of mass (k, 3) and orientations (k, 3, 3) of the links in the platform frame."""
    fr = model.evaluate("frames", q)
    cs, Rs = [], []
    for k, j in enumerate(robot.joints):
        Rk, pk = np.array(fr[2 * k]), np.array(fr[2 * k + 1]).ravel()
        cs.append(pk + Rk @ np.asarray(j.com))
        Rs.append(Rk)
    return np.array(cs), np.array(Rs)


def test_translating_platform_closed_form(models):
    """Surge, sway and heave only: ``x_zmp = (sum m_i [(z_i'' + g + a_z) x_i - (x_i'' + a_x)
    z_i] - sum dL_iy/dt) / sum m_i (z_i'' + g + a_z)`` (and y alike), the link motion's
    accelerations by finite differences."""
    robot, m0, m1 = models
    trans = Platform(kind="prescribed", sines=(
        ("surge", (Sine(0.1, 0.8),)), ("sway", (Sine(0.05, 0.6, 0.4),)),
        ("heave", (Sine(0.04, 1.1, 0.9),))))
    pm = PlatformMotion(trans, robot.gravity)
    qf, dqf, ddqf = _motion(m1.n, seed=3)
    t, h = 0.41, 1e-4
    a_p = pm.coordinates(np.array([t]), 2)[0, 0:3]
    zmp = m1.zmp(qf(t), dqf(t), ddqf(t), base=pm.base(np.array([t]))[0])
    c0, R0 = _links(m0, robot, qf(t))
    cp, Rp = _links(m0, robot, qf(t + h))
    cm, Rm = _links(m0, robot, qf(t - h))
    acc = (cp - 2 * c0 + cm) / h ** 2
    g = 9.81
    num_x = num_y = den = 0.0
    for k, j in enumerate(robot.joints):
        if j.mass == 0.0:
            continue
        def L(tt):
            c, R = _links(m0, robot, qf(tt))
            _, Ra = _links(m0, robot, qf(tt + h))
            _, Rb = _links(m0, robot, qf(tt - h))
            W = ((Ra[k] - Rb[k]) / (2 * h)) @ R[k].T
            w = np.array([W[2, 1], W[0, 2], W[1, 0]])
            return R[k] @ np.asarray(j.inertia) @ R[k].T @ w
        dL = (L(t + h) - L(t - h)) / (2 * h)
        x, y, z = c0[k]
        fz = j.mass * (acc[k, 2] + g + a_p[2])
        num_x += fz * x - j.mass * (acc[k, 0] + a_p[0]) * z - dL[1]
        num_y += fz * y - j.mass * (acc[k, 1] + a_p[1]) * z + dL[0]
        den += fz
    assert np.abs(zmp - [num_x / den, num_y / den]).max() < 2e-6


def test_moving_platform_against_world_newton_euler(models):
    """Every coordinate moving about an off-origin pivot, the robot moving: the model's
    wrench on the platform equals the momentum rates of every link mass computed in the
    world frame (finite differences of world positions and orientations) minus gravity,
    expressed in the platform frame."""
    robot, m0, m1 = models
    pm = PlatformMotion(MOTION, robot.gravity)
    qf, dqf, ddqf = _motion(m1.n, seed=0)
    t, h = 0.37, 1e-4

    def world(tt):
        R, o = pm.pose(np.array([tt]))
        c, Rs = _links(m0, robot, qf(tt))
        return o[0] + c @ R[0].T, R[0] @ Rs, R[0], o[0]

    c0, _, R, o = world(t)
    acc = (world(t + h)[0] - 2 * c0 + world(t - h)[0]) / h ** 2
    gvec = np.asarray(robot.gravity, float)
    F, M = np.zeros(3), np.zeros(3)
    for k, j in enumerate(robot.joints):
        if j.mass == 0.0:
            continue

        def L(tt):
            Rs = world(tt)[1][k]
            W = ((world(tt + h)[1][k] - world(tt - h)[1][k]) / (2 * h)) @ Rs.T
            return Rs @ np.asarray(j.inertia) @ Rs.T @ np.array([W[2, 1], W[0, 2], W[1, 0]])
        fi = j.mass * (gvec - acc[k])
        F += fi
        M += np.cross(c0[k], fi) - (L(t + h) - L(t - h)) / (2 * h)
    expected = np.r_[R.T @ F, R.T @ (M - np.cross(o, F))]
    got = m1.ground_wrench(qf(t), dqf(t), ddqf(t), base=pm.base(np.array([t]))[0])
    assert np.abs(got - expected).max() < 2e-5 * np.abs(expected).max()


def test_samples_interpolate_the_motion(tmp_path):
    """A CSV of samples of the sines gives their motion back (C² cubic spline, 2 ms)."""
    pm = PlatformMotion(MOTION)
    t = np.arange(0.0, 2.0 + 1e-9, 0.002)
    cols = ("t", "surge", "sway", "heave", "roll", "pitch", "yaw")
    csv = tmp_path / "deck.csv"
    csv.write_text(",".join(cols) + "\n" + "\n".join(
        ",".join(f"{v:.17g}" for v in row) for row in np.c_[t, pm.coordinates(t)]) + "\n")
    from flexitraj.description.platform import read_samples
    sampled = PlatformMotion(Platform(kind="prescribed", samples=read_samples(str(csv), 1.0),
                                      pivot=MOTION.pivot))
    tt = np.linspace(0.1, 1.9, 37)
    b0, b1 = pm.base(tt), sampled.base(tt)
    assert np.abs(b1 - b0).max() < 1e-5 * np.abs(b0).max()
