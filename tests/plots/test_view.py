"""The 3D view (:mod:`flexitraj.plots.view`): the page's scene is the robot's kinematics,
and a headless Chromium shows the robot there.

* the bone transform carries the unit cylinder onto its segment (closed form, any
  direction, the two degenerate ones included);
* the page's meshcat commands, decoded, put every node of the 13-DOF humanoid at every key
  frame where the model's forward kinematics puts it, and every bone between its nodes;
* in headless Chromium (three.js's animation mixer), the nodes are there at a key frame to
  float precision and between key frames within the linear interpolation's bound
  ``h^2 / 8 max |p''|``; the screenshot shows the robot.

The browser tests skip without a Chromium, unless ``FLEXITRAJ_REQUIRE_BROWSER=1``, which
``.ci/run`` sets only when it found a runnable browser (after trying to install one):
there a missing or failing browser fails them.
"""
from __future__ import annotations

import base64
import json
import os
import re

import numpy as np
import pytest

from flexitraj.analysis.metrics import model_positions
from flexitraj.plots import view

T, FPS = 0.6, 50.0


def _browser():
    exe = view.find_browser()
    if exe is None:
        if os.environ.get("FLEXITRAJ_REQUIRE_BROWSER") == "1":
            pytest.fail("FLEXITRAJ_REQUIRE_BROWSER=1 but no Chromium found")
        pytest.skip("no headless Chromium found: the 3D view's browser tests are skipped "
                    "(apt-get install chromium, or set FLEXITRAJ_BROWSER)")
    return exe


# ------------------------------------------------------------------------------ geometry
def test_bone_transforms_carry_the_unit_cylinder_onto_the_segment():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(300, 3))
    b = a + rng.normal(size=(300, 3))
    b[0] = a[0] + [0.0, 2.0, 0.0]            # along +y: no rotation
    b[1] = a[1] + [0.0, -3.0, 0.0]           # along -y: half a turn
    b[2] = a[2]                              # zero length
    pos, quat, scale = view.bone_transforms(a, b)
    np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0, atol=1e-14)
    for end, sign in ((a, -0.5), (b, 0.5)):
        got = pos + view.rotate(quat, scale * [0.0, sign, 0.0])
        np.testing.assert_allclose(got, end, atol=1e-12)
    # the cylinder's radius directions stay unit vectors perpendicular to the segment
    d = (b - a)[3:]
    for e in ([1.0, 0.0, 0.0], [0.0, 0.0, 1.0]):
        r = view.rotate(quat, scale * e)[3:]
        np.testing.assert_allclose(np.linalg.norm(r, axis=1), 1.0, atol=1e-12)
        np.testing.assert_allclose(np.sum(r * d, axis=1), 0.0, atol=1e-12)
    np.testing.assert_allclose(quat[0], [0, 0, 0, 1], atol=1e-15)
    assert scale[2, 1] == 0.0


def test_a_skeleton_refuses_inconsistent_arrays():
    t = np.array([0.0, 0.5, 1.0])
    ok = dict(label="x", t=t, nodes=np.zeros((3, 2, 3)), node_names=("a", "b"),
              segments=np.array([[0, 1]]), joints=2)
    view.Skeleton(**ok)
    for bad, match in ((dict(nodes=np.zeros((3, 3, 3))), "shape"),
                       (dict(t=t[::-1]), "increasing"),
                       (dict(segments=np.array([[0, 2]])), "outside"),
                       (dict(nodes=np.full((3, 2, 3), np.nan)), "finite"),
                       (dict(zmp=np.zeros((2, 2))), "zmp")):
        with pytest.raises(ValueError, match=match):
            view.Skeleton(**{**ok, **bad})
    with pytest.raises(ValueError, match="nothing to view"):
        view.view_html([])


def test_a_zmp_with_gaps_is_drawn_where_it_is():
    """A NaN ZMP (a CoP while nothing is carried) leaves the path; the disc holds."""
    pytest.importorskip("meshcat")
    t = np.linspace(0.0, 1.0, 11)
    nodes = np.zeros((11, 2, 3))
    nodes[:, 1] = [0.0, 0.0, 1.0]
    zmp = np.column_stack([t, 0 * t])
    zmp[4:7] = np.nan
    sk = view.Skeleton("x", t, nodes, ("a", "b"), np.array([[0, 1]]), 2, zmp=zmp)
    cmds = _commands(view.view_html([sk], fps=10.0))
    (line,) = [c for c in cmds if c["type"] == "set_object" and c["path"].endswith("zmp path")]
    assert b"nan" not in repr(line).encode().lower()
    (anim,) = [c for c in cmds if c["type"] == "set_animation"]
    (disc,) = [a["clip"] for a in anim["animations"] if a["path"].endswith("/zmp")]
    x = [k["value"][0] for k in disc["tracks"][0]["keys"]]
    np.testing.assert_allclose(x, [0, 0.1, 0.2, 0.3, 0.3, 0.3, 0.3, 0.7, 0.8, 0.9, 1.0],
                               atol=1e-12)


# --------------------------------------------------------------------- the humanoid's page
@pytest.fixture(scope="module")
def humanoid(halfstep13_problem, halfstep13_model):
    """A rigid reference of the 13-DOF humanoid: a smooth step (the cubic
    ``3 s^2 - 2 s^3``, which Hermite-Simpson holds exactly) from its zero posture to a
    posture 0.3 rad away in every joint (the view draws kinematics; no optimal control
    needed), its skeleton and its page."""
    pytest.importorskip("meshcat")
    from flexitraj.ocp.transcription import Collocation
    from flexitraj.reference.trajectory import Reference
    model = halfstep13_model
    n = len(model.joint_names)
    c = Collocation(scheme="hermite-simpson", intervals=6, duration=T)
    d = 0.3 * np.where(np.arange(n) % 2, 1.0, -1.0)[:, None]
    s = c.t / T
    q, v, a = d * (3 * s**2 - 2 * s**3), d * (6 * s - 6 * s**2) / T, d * (6 - 12 * s) / T**2
    ref = Reference(kind="rigid", status="Solve_Succeeded", success=True, duration=T,
                    scheme="hermite-simpson", intervals=6, model=model, q=q, v=v, a=a)
    skel, feet = view.run_scene(ref, problem=halfstep13_problem)
    page = view.view_html(skel, footprints=feet, title="halfstep13", fps=FPS)
    return ref, model, skel[0], feet, page


def _commands(page: str) -> list[dict]:
    import umsgpack
    block = re.search(r"var COMMANDS = \[(.*?)\];", page, re.S).group(1)
    return [umsgpack.unpackb(base64.b64decode(s)) for s in re.findall(r'"([^"]+)"', block)]


def _kinematics(ref, model, t):
    """Frame origins and points of the reference at ``t``, straight from the model."""
    frames, points = model_positions(model, ref.sample(np.atleast_1d(t)).q)
    return np.concatenate([frames, points, np.zeros((frames.shape[0], 1, 3))], axis=1)


def test_the_page_holds_the_robot_at_every_key_frame(humanoid):
    ref, model, sk, feet, page = humanoid
    cmds = _commands(page)
    (anim,) = [c for c in cmds if c["type"] == "set_animation"]
    clips = {a["path"]: a["clip"] for a in anim["animations"]}
    label = "rigid reference"
    tk = np.arange(int(T * FPS) + 1) / FPS
    truth = _kinematics(ref, model, tk)
    assert sk.node_names[-1] == "ground origin" and len(sk.node_names) == truth.shape[1]
    for i, name in enumerate(sk.node_names):
        clip = clips[f"/flexitraj/{label}/nodes/{name}"]
        (track,) = clip["tracks"]
        times = np.array([k["time"] for k in track["keys"]]) / clip["fps"]
        np.testing.assert_allclose(times, tk, atol=1e-12)
        p = np.array([k["value"] for k in track["keys"]])
        np.testing.assert_allclose(p, truth[:, i], atol=1e-9, err_msg=name)
    bones = [p for p in clips if "/bones/" in p]
    assert len(bones) >= 12                      # the humanoid's links, coincident frames aside
    names = list(sk.node_names)
    for path in bones:
        a, b = (names.index(n) for n in path.rsplit("/", 1)[1].split("-"))
        tr = {x["name"]: np.array([k["value"] for k in x["keys"]])
              for x in clips[path]["tracks"]}
        for end, sign in ((a, -0.5), (b, 0.5)):
            got = tr[".position"] + view.rotate(tr[".quaternion"],
                                                tr[".scale"] * [0.0, sign, 0.0])
            np.testing.assert_allclose(got, truth[:, end], atol=1e-9, err_msg=path)
    zmp = np.array([k["value"] for k in clips[f"/flexitraj/{label}/zmp"]["tracks"][0]["keys"]])
    np.testing.assert_allclose(zmp[:, :2], ref.sample(tk).zmp, atol=1e-9)
    (box,) = [c for c in cmds if c["type"] == "set_object" and "/floor/" in c["path"]
              and not c["path"].endswith("ground")]
    geo = box["object"]["geometries"][0]
    np.testing.assert_allclose([geo["width"], geo["height"]], feet[0].hi - feet[0].lo)
    # self-contained and reproducible
    assert not re.search(r"<script[^>]+src=|<link[^>]+href=", page)
    assert view.view_html([sk], footprints=feet, title="halfstep13", fps=FPS) == page


def test_the_feet_are_boxes_of_the_sole_on_the_soles(humanoid, halfstep13_problem):
    """The stance foot: the foot rectangle at the origin; the swing foot: a box of the
    sole's size centred under the swing point, turning with its link (at the standing
    pose aligned with the ground)."""
    ref, model, sk, feet, page = humanoid
    foot, swing = halfstep13_problem.robot.foot, halfstep13_problem.task.swing_point
    assert [s.name for s in sk.soles] == ["stance", "swing"]
    cmds = _commands(page)
    (anim,) = [c for c in cmds if c["type"] == "set_animation"]
    clips = {a["path"]: a["clip"] for a in anim["animations"]}
    tk = np.arange(int(T * FPS) + 1) / FPS
    q = ref.sample(tk).q
    for name, truth in (("stance", np.tile(np.append(foot.center, 0.0), (tk.size, 1))),
                        ("swing", model.point(q, swing).reshape(-1, 3))):
        tr = {x["name"]: np.array([k["value"] for k in x["keys"]])
              for x in clips[f"/flexitraj/rigid reference/soles/{name}"]["tracks"]}
        np.testing.assert_allclose(tr[".position"], truth, atol=1e-9, err_msg=name)
        (box,) = [c for c in cmds if c["type"] == "set_object"
                  and c["path"] == f"/flexitraj/rigid reference/soles/{name}/box"]
        geo = box["object"]["geometries"][0]
        np.testing.assert_allclose([geo["width"], geo["height"]], foot.size)
    # the swing box's rotation: the link's rotation from the standing pose
    frame = model.robot.point(swing).joint
    R0 = model.frame(np.zeros(model.n), frame)[:3, :3]
    tr = {x["name"]: np.array([k["value"] for k in x["keys"]])
          for x in clips["/flexitraj/rigid reference/soles/swing"]["tracks"]}
    for k in (0, 10, 30):
        R = model.frame(q[k], frame)[:3, :3] @ R0.T
        got = view.rotate(np.tile(tr[".quaternion"][k], (3, 1)), np.eye(3))   # R e_i
        np.testing.assert_allclose(got, R.T, atol=1e-9)
    # the standing pose is flat: q = 0 gives the identity
    np.testing.assert_allclose(view._quaternions(np.eye(3)[None]), [[0, 0, 0, 1]])


def test_elastic_joints_are_coloured_by_their_deflection_and_each_foot_has_its_cop():
    pytest.importorskip("meshcat")
    t = np.linspace(0.0, 1.0, 11)
    nodes = np.zeros((11, 3, 3))
    nodes[:, 1] = [0.0, 0.0, 0.5]
    nodes[:, 2] = [0.0, 0.0, 1.0]
    xi = np.column_stack([0.01 * np.sin(np.pi * t), -0.02 * t])
    cop = np.column_stack([t, 0 * t])
    cop[:3] = np.nan                                   # the left foot in the air
    sk = view.Skeleton("x", t, nodes, ("a", "b", "c"), np.array([[0, 1], [1, 2]]), 3,
                       xi=xi, elastic=(1, 2), cops=(("left", cop), ("right", -cop)))
    page = view.view_html([sk], fps=10.0)
    scene = json.loads(re.search(r"var SCENE = (\{.*?\});\n", page).group(1))
    paint = {p["path"]: p["colors"] for p in scene["paint"]}
    assert set(paint) == {"flexitraj/x/nodes/b", "flexitraj/x/nodes/c"}
    rgb = lambda c: np.array([(np.asarray(c) >> s) & 255 for s in (16, 8, 0)])  # noqa: E731
    np.testing.assert_allclose(rgb(paint["flexitraj/x/nodes/c"]),
                               rgb(view.deflection_colors(xi[:, 1], 0.02)), atol=1)
    assert paint["flexitraj/x/nodes/c"][-1] == view.DEFLECTION_COLORS[0]   # -max: blue
    assert view.deflection_colors(0.0, 1.0) == view.DEFLECTION_COLORS[1]
    assert view.deflection_colors(5.0, 1.0) == view.DEFLECTION_COLORS[2]   # clipped
    assert scene["robots"][0]["cops"] == ["left", "right"]
    trails = {p["path"]: p["t"] for p in scene["trails"]}
    np.testing.assert_allclose(trails["flexitraj/x/cop left path"], t[3:])
    with pytest.raises(ValueError, match="xi"):
        view.Skeleton("x", t, nodes, ("a", "b", "c"), np.array([[0, 1]]), 3,
                      xi=xi[:, :1], elastic=(1, 2))


def test_ft_view_writes_the_page_and_a_notebook_shows_it(humanoid, halfstep13_problem,
                                                         tmp_path):
    import inspect
    import flexitraj as ft
    import socket
    ref, *_ = humanoid
    out = tmp_path / "v.html"
    binds = []
    real_bind = socket.socket.bind

    def bind(sock, address):                  # nothing may listen while the page is made
        binds.append(address)
        return real_bind(sock, address)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(socket.socket, "bind", bind)
        page = ft.view(ref, problem=halfstep13_problem, out=out, fps=FPS, title="halfstep13")
    assert binds == []
    assert page.path == out and out.read_text(encoding="utf-8") == page.html
    assert os.fspath(page) == str(out) and page.size == out.stat().st_size
    skel, feet = view.run_scene(ref, problem=halfstep13_problem)
    assert page.html == view.view_html(skel, footprints=feet, title="halfstep13", fps=FPS)
    frame = page._repr_html_()                 # a notebook: the page in an iframe
    assert frame.startswith('<iframe srcdoc="&lt;!DOCTYPE html&gt;') and '"' not in \
        frame[len('<iframe srcdoc="'):frame.index('" style=')]
    mem = ft.view(reference=ref, problem=halfstep13_problem, fps=FPS, title="halfstep13")
    assert mem.path is None and mem.html == page.html and "in memory" in repr(mem)
    params = inspect.signature(ft.view).parameters
    assert all(p.kind is p.KEYWORD_ONLY for n, p in params.items() if n != "source")
    with pytest.raises(ValueError, match="nothing to view"):
        ft.view()


def test_chromium_shows_the_robot_where_the_model_puts_it(humanoid, tmp_path):
    browser = _browser()
    ref, model, sk, feet, page = humanoid
    path = tmp_path / "view.html"
    path.write_text(page, encoding="utf-8")
    label = "rigid reference"
    t_key = 0.30                                  # a key frame (15 / 50 s)
    t_mid = 0.31                                  # halfway between two
    h = 1.0 / FPS
    # the largest acceleration of a node near t_mid, by differences on a fine grid
    tf = np.linspace(t_mid - h, t_mid + h, 81)
    pf = _kinematics(ref, model, tf)
    acc = np.max(np.linalg.norm(np.diff(pf, 2, axis=0), axis=2)) / (tf[1] - tf[0]) ** 2
    bound = h ** 2 / 8.0 * acc
    for t, tol in ((t_key, 2e-6), (t_mid, bound + 2e-6)):
        got = view.probe(path, t, browser=browser)
        assert got["ok"] and got["webgl"], got.get("error")
        assert abs(got["t"] - t) < 1e-6 and abs(got["duration"] - T) < 1e-6
        truth = _kinematics(ref, model, t)[0]
        p = np.array([got["nodes"][f"{label}/{n}"] for n in sk.node_names])
        err = np.max(np.linalg.norm(p - truth, axis=1))
        assert err <= tol, (t, err, tol)
        if t == t_key:
            names = list(sk.node_names)
            for key, (e0, e1) in got["bones"].items():
                a, b = (names.index(n) for n in key.split("/", 1)[1].split("-"))
                np.testing.assert_allclose([e0, e1], truth[[a, b]], atol=2e-6, err_msg=key)
            np.testing.assert_allclose(got["zmp"][label][:2], ref.sample(t).zmp[0],
                                       atol=2e-6)
    assert bound < 2e-3                           # 50 key frames per second are enough


#: [s] the two instants of the half step the browser test renders (early, late swing)
INSTANTS = (0.2, 0.55)


def test_chromium_draws_the_half_step_and_its_swing_foot_moves(halfstep13_rigid_on,
                                                               halfstep13_problem, tmp_path):
    """halfstep13's rigid reference (N = 12) in headless Chromium at two instants: the
    robot is drawn where the page projects it (its colour's pixels in its screen box),
    and the two pictures differ where the swing foot moves, not in the background.
    ``FLEXITRAJ_VIEW_PNG=path`` keeps the second picture (the README's)."""
    browser = _browser()
    from PIL import Image
    import flexitraj as ft
    ref = halfstep13_rigid_on(12)
    page = ft.view(ref, problem=halfstep13_problem, out=tmp_path / "view.html",
                   title="halfstep13: rigid reference")
    label = "rigid reference"
    shots = []
    for n, t in enumerate(INSTANTS):
        png = tmp_path / f"view{n}.png"
        got = view.snapshot(page.path, png, t=t, size=(1000, 700), browser=browser)
        assert got["ok"] and got["webgl"] and abs(got["t"] - t) < 1e-6, got.get("error")
        with Image.open(png) as im:
            rgb = np.asarray(im.convert("RGB"), int)
        assert rgb.shape == (700, 1000, 3)
        # the robot's screen box: where its nodes are drawn, with a margin
        xy = np.array([p for k, p in got["screen"].items() if k.startswith(label + "/")])
        lo, hi = np.floor(xy.min(axis=0)) - 25, np.ceil(xy.max(axis=0)) + 25
        blue = np.abs(rgb - [0x1F, 0x77, 0xB4]).sum(axis=2) < 120    # its colour, lit
        inside = np.zeros_like(blue)
        inside[max(int(lo[1]), 0):int(hi[1]), max(int(lo[0]), 0):int(hi[0])] = True
        blue[:170, :480] = False                  # the legend (its swatch, the slider)
        assert (blue & inside).sum() > 2000, (t, (blue & inside).sum())
        assert (blue & ~inside).sum() < 0.02 * blue.sum()        # drawn where projected
        shots.append((rgb, np.array(got["screen"][f"{label}/sole swing"]),
                      np.array(got["screen"][f"{label}/sole stance"]), png))
    (a, pa, sa, _), (b, pb, sb, last) = shots
    assert np.linalg.norm(pb - pa) > 40                # the swing foot moved on screen
    np.testing.assert_allclose(sa, sb, atol=0.5)       # the stance foot did not
    diff = np.abs(a - b).sum(axis=2)

    def window(p, r=18):
        x, y = np.rint(p).astype(int)
        return diff[y - r:y + r, x - r:x + r]

    assert window(pa).mean() > 40 and window(pb).mean() > 40, \
        (window(pa).mean(), window(pb).mean())          # where the foot was, where it is
    assert window(sa).mean() < 20                       # the stance foot: (nearly) alike
    assert window(np.array([960.0, 660.0]), 30).max() == 0      # the background: alike
    keep = os.environ.get("FLEXITRAJ_VIEW_PNG")
    if keep:
        import shutil
        shutil.copyfile(last, keep)


# ---------------------------------------------------------------------- a moving platform
def _deck_motion():
    import flexitraj as ft
    from flexitraj.model.platform import platform_motion
    from paths import PROBLEMS
    deck = ft.load_problem(PROBLEMS / "halfstep13_deck.toml")
    return platform_motion(deck.platform, deck.robot.gravity)


def test_a_platform_carries_the_scene(humanoid):
    """On a moving platform the whole scene (robots, floor, markers: the ``flexitraj``
    node) moves by the platform's pose at every key frame; on a fixed floor it stands."""
    ref, model, sk, feet, page0 = humanoid
    motion = _deck_motion()
    page = view.view_html([sk], footprints=feet, title="halfstep13", fps=FPS, platform=motion)
    (anim,) = [c for c in _commands(page) if c["type"] == "set_animation"]
    (clip,) = [a["clip"] for a in anim["animations"] if a["path"].endswith("/flexitraj")]
    tracks = {tr["name"]: tr["keys"] for tr in clip["tracks"]}
    times = np.array([k["time"] for k in tracks[".position"]]) / FPS
    R, o = motion.pose(times)
    np.testing.assert_allclose([k["value"] for k in tracks[".position"]], o, atol=1e-12)
    v = np.array([0.3, -0.2, 1.1])
    turned = [view.rotate(np.array(k["value"]), v)[0] for k in tracks[".quaternion"]]
    np.testing.assert_allclose(turned, R @ v, atol=1e-12)
    assert np.ptp(o[:, 2]) > 0.01 and times[-1] == pytest.approx(T)     # the deck heaves
    (anim0,) = [c for c in _commands(page0) if c["type"] == "set_animation"]
    assert not [a for a in anim0["animations"] if a["path"].endswith("/flexitraj")]


def test_chromium_moves_the_robot_with_the_platform(humanoid, tmp_path):
    """In the browser the robot's nodes are where the platform's pose puts the model's
    kinematics: ``R(t) p + o(t)``, at a key frame."""
    browser = _browser()
    ref, model, sk, feet, _ = humanoid
    motion = _deck_motion()
    path = tmp_path / "view.html"
    path.write_text(view.view_html([sk], footprints=feet, fps=FPS, platform=motion),
                    encoding="utf-8")
    t = 0.30
    got = view.probe(path, t, browser=browser)
    assert got["ok"] and got["webgl"], got.get("error")
    R, o = motion.pose(np.array([t]))
    truth = _kinematics(ref, model, t)[0] @ R[0].T + o[0]
    p = np.array([got["nodes"][f"rigid reference/{n}"] for n in sk.node_names])
    assert np.max(np.linalg.norm(p - truth, axis=1)) <= 2e-6
