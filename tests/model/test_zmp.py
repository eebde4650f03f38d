"""Ground wrench and ZMP: wrench route (RNEA through the root) vs mass-motion route,
at rest vs the CoM, vs finite differences of the CoM, and the cart-table relation."""
from __future__ import annotations

import math

import numpy as np
import pytest

import flexitraj as ft

from paths import PROBLEMS, ROOT
G = 9.81

_CACHE = {}


def _model(name):
    if name not in _CACHE:
        _CACHE[name] = ft.build_model(ft.load_problem(PROBLEMS / f"{name}.toml").robot)
    return _CACHE[name]


def _states(model, count, seed):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = rng.uniform(-0.4, 0.4, model.n)
        dq = rng.normal(scale=1.0, size=model.n)
        ddq = rng.normal(scale=2.0, size=model.n)
        yield q, dq, ddq


@pytest.mark.parametrize("name", ["halfstep13", "halfstep13_soft"])
def test_wrench_route_equals_mass_route(name):
    model = _model(name)
    worst_w = worst_z = 0.0
    for q, dq, ddq in _states(model, 50, seed=len(name)):
        w = model.ground_wrench(q, dq, ddq)
        wm = model.wrench_from_masses(q, dq, ddq)
        assert w.shape == (6,) and wm.shape == (6,)
        scale = np.linalg.norm(w)
        assert np.linalg.norm(w - wm) <= 1e-9 * scale, (w, wm)
        z = model.zmp(q, dq, ddq)
        zm = model.zmp_from_masses(q, dq, ddq)
        # the ZMP is the (M, F) ratio of the definition (DESIGN §1)
        np.testing.assert_allclose(z, [-w[4] / w[2], w[3] / w[2]], rtol=1e-12)
        assert np.linalg.norm(z - zm) <= 1e-9 * (np.linalg.norm(z) + 0.1), (z, zm)
        worst_w = max(worst_w, np.linalg.norm(w - wm) / scale)
        worst_z = max(worst_z, np.linalg.norm(z - zm) / (np.linalg.norm(z) + 0.1))


@pytest.mark.parametrize("name", ["halfstep13", "halfstep13_soft"])
def test_force_is_momentum_rate_of_com(name):
    """F = m g - m a_com, a_com from a second difference of com(q(t)) along
    q(t) = q + t dq + t^2 ddq / 2 (independent of the model's dynamics)."""
    model = _model(name)
    m = model.robot.total_mass
    g = np.asarray(model.robot.gravity)
    h = 1e-4
    for q, dq, ddq in _states(model, 10, seed=3):
        c = [model.com(q + t * dq + 0.5 * t * t * ddq) for t in (-h, 0.0, h)]
        a = (c[0] - 2 * c[1] + c[2]) / h ** 2
        F = model.ground_wrench(q, dq, ddq)[:3]
        ref = m * g - m * a
        assert np.linalg.norm(F - ref) <= 1e-6 * np.linalg.norm(ref), (F, ref)


@pytest.mark.parametrize("name", ["halfstep13", "halfstep13_soft"])
def test_at_rest(name):
    """dq = ddq = 0: ZMP = ground projection of the CoM, F = (0, 0, -m g), Mz = 0."""
    model = _model(name)
    m = model.robot.total_mass
    assert m == pytest.approx(70.0, rel=1e-3)
    rng = np.random.default_rng(11)
    zero = np.zeros(model.n)
    for _ in range(20):
        q = rng.uniform(-0.4, 0.4, model.n)
        c = model.com(q)
        w = model.ground_wrench(q, zero, zero)
        np.testing.assert_allclose(w[:3], [0.0, 0.0, -m * G], rtol=1e-12, atol=1e-9)
        # moment of the weight about the origin: c x (0, 0, -m g)
        np.testing.assert_allclose(w[3:], np.cross(c, [0.0, 0.0, -m * G]),
                                   rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(model.zmp(q, zero, zero), c[:2], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(model.zmp_from_masses(q, zero, zero), c[:2],
                                   rtol=1e-10, atol=1e-12)


# ---------------------------------------------------------------- cart-table
# A planar 3R arm in the vertical x-z plane (first axis = world -y). Links 1 and 2
# are massless; link 3 (length 0) carries the only mass, its CoM at the end of
# link 2. Keeping q1 + q2 + q3 constant (dq3 = -(dq1 + dq2), ddq3 = -(ddq1 + ddq2))
# the massive link translates without rotating, so it is exactly a point mass (plus
# a body whose angular momentum stays zero) at p = l1 e(phi1) + l2 e(phi1 + q2),
# e(a) = (cos a, sin a) in (x, z), phi1 = q1 + theta0_1.
L1, L2, MC = 0.5, 0.5, 4.0
CART = f"""
[robot]
name = "cart_table"
gravity = [0.0, 0.0, -{G}]
[[robot.joints]]
name = "j1"
parent = "ground"
type = "AR"
origin = {{ rpy = [{math.pi / 2!r}, 0.0, 0.0] }}
dh = {{ l = {L1} }}
[[robot.joints]]
name = "j2"
parent = "j1"
type = "AR"
dh = {{ l = {L2} }}
[[robot.joints]]
name = "j3"
parent = "j2"
type = "AR"
mass = {MC}
com = [0.0, 0.0, 0.0]
inertia = [0.03, 0.05, 0.04, 0.0, 0.0, 0.0]
"""


def _planar(q1, q2):
    a, b = q1, q1 + q2
    p = np.array([L1 * math.cos(a) + L2 * math.cos(b), L1 * math.sin(a) + L2 * math.sin(b)])
    J = np.array([[-L1 * math.sin(a) - L2 * math.sin(b), -L2 * math.sin(b)],
                  [L1 * math.cos(a) + L2 * math.cos(b), L2 * math.cos(b)]])
    return p, J


def _cart_state(x, zc, vx, ax, elbow=1.0):
    """q, dq, ddq of the arm that puts the mass at (x, zc) with velocity (vx, 0) and
    acceleration (ax, 0)."""
    r2 = x * x + zc * zc
    c2 = (r2 - L1 ** 2 - L2 ** 2) / (2 * L1 * L2)
    q2 = elbow * math.acos(c2)
    q1 = math.atan2(zc, x) - math.atan2(L2 * math.sin(q2), L1 + L2 * math.cos(q2))
    p, J = _planar(q1, q2)
    np.testing.assert_allclose(p, [x, zc], atol=1e-14)
    dq = np.linalg.solve(J, [vx, 0.0])
    w1, w12 = dq[0], dq[0] + dq[1]
    a, b = q1, q1 + q2
    centripetal = np.array([-L1 * math.cos(a) * w1 ** 2 - L2 * math.cos(b) * w12 ** 2,
                            -L1 * math.sin(a) * w1 ** 2 - L2 * math.sin(b) * w12 ** 2])
    ddq = np.linalg.solve(J, np.array([ax, 0.0]) - centripetal)
    return (np.array([q1, q2, -(q1 + q2)]),
            np.array([dq[0], dq[1], -(dq[0] + dq[1])]),
            np.array([ddq[0], ddq[1], -(ddq[0] + ddq[1])]))


@pytest.fixture(scope="module")
def cart(tmp_path_factory):
    path = tmp_path_factory.mktemp("cart") / "cart_table.toml"
    path.write_text(CART)
    return ft.build_model(ft.load_robot(path))


@pytest.mark.parametrize("x, zc, vx, ax", [
    (0.1, 0.8, 0.0, 1.5), (-0.2, 0.7, 0.6, -2.0), (0.3, 0.5, -1.1, 3.0), (0.0, 0.9, 0.4, 0.0)])
def test_cart_table(cart, x, zc, vx, ax):
    """p_zmp = x - z_c xdd / g for a point mass at constant height (LIPM / cart-table)."""
    q, dq, ddq = _cart_state(x, zc, vx, ax)
    np.testing.assert_allclose(cart.com(q), [x, 0.0, zc], atol=1e-13)
    # the mass moves horizontally at this instant (checked by differencing the model)
    h = 1e-5
    c = [cart.com(q + t * dq + 0.5 * t * t * ddq) for t in (-h, 0.0, h)]
    np.testing.assert_allclose((c[2] - c[0]) / (2 * h), [vx, 0.0, 0.0], atol=1e-7)
    ref = np.array([x - zc * ax / G, 0.0])
    for z in (cart.zmp(q, dq, ddq), cart.zmp_from_masses(q, dq, ddq)):
        assert np.linalg.norm(z - ref) <= 1e-9 * max(1.0, np.linalg.norm(ref)), (z, ref)
    w = cart.ground_wrench(q, dq, ddq)
    np.testing.assert_allclose(w[:3], [-MC * ax, 0.0, -MC * G], rtol=1e-10, atol=1e-10)


def test_cart_table_rotating_body_shifts_zmp(cart):
    """Control: spinning the massive link (about world -y, inertia Izz = 0.04 about its
    CoM) adds its angular-momentum rate to the moment: the ZMP moves by
    Izz * alpha / (m g) along x, with alpha the link's angular acceleration about -y."""
    x, zc, ax = 0.1, 0.8, 1.5
    q, dq, ddq = _cart_state(x, zc, 0.0, ax)
    alpha = 2.0
    ddq = ddq + np.array([0.0, 0.0, alpha])
    z = cart.zmp(q, dq, ddq)
    # the y-moment on the platform changes by +Izz * alpha (axis -y); ZMP_x = -My/Fz
    ref = x - zc * ax / G + 0.04 * alpha / (MC * G)
    assert z[0] == pytest.approx(ref, rel=1e-9)
    assert abs(z[0] - (x - zc * ax / G)) > 1e-3
