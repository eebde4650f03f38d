"""An interactive 3D view of references and runs: one self-contained HTML file.

The robot is drawn in solids moving over time -- a capsule along every link (a cylinder
between spheres at the joint frames' origins and named points), each foot a box of the
sole's size, the elastic joints coloured by their spring deflection -- over the floor,
with the support polygon (the footsteps of a walk), the ZMP and each foot's CoP as
markers with trails. Several robots share one scene: a reference and the robot simulated
under it, or the rigid and the elastic runs of a comparison. :func:`view` (``ft.view``)
makes the page of a run, a reference or a comparison.

The page is meshcat's viewer (three.js, bundled with the ``meshcat`` package: the
``view`` extra) with the scene written into it as meshcat commands: no server, no
network, any browser with WebGL. Its controls play, pause, set the speed and the time;
drag to turn, scroll to zoom, right-drag to pan; under *Open Controls*, the *Scene*
panel hides or shows each robot. ``view.html#t=0.75`` opens paused at 0.75 s.

After loading, the page writes into its ``<pre id="flexitraj-probe">`` element (hidden)
the world position of every node, of both ends of every bone, of each foot's box and
marker at the instant shown, and where each node is drawn on the screen, as JSON:
:func:`probe` reads it through a headless Chromium (the tests compare it with the
model's kinematics); :func:`screenshot` renders the page to a PNG, :func:`snapshot`
both in one browser run.

Units: metres and seconds, the ground frame of flexitraj (z up; a half step's stance sole
at the origin, a walk's first root sole there).
"""
from __future__ import annotations

import base64
import html as _html
import json
import os
import re
import shutil
import subprocess
import tempfile
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from flexitraj.analysis.metrics import foot_of, model_positions, skeleton, uniform_grid
from flexitraj.description.types import PLATFORM_AXES, PLATFORM_JOINT_NAMES

#: colours of the kinds of reference (matplotlib's C0 and C1, as in the figures)
KIND_COLOR = {"rigid": 0x1F77B4, "elastic": 0xFF7F0E}
#: the other colours, in turn
COLORS = (0x2CA02C, 0xD62728, 0x9467BD, 0x8C564B, 0xE377C2, 0x7F7F7F)
#: colours of the walk's feet (as in :mod:`flexitraj.plots.walk`: C0 left, C3 right)
SIDE_COLOR = {"left": 0x1F77B4, "right": 0xD62728}
#: opacity of a reference drawn beside the robot simulated under it
GHOST_OPACITY = 0.35
#: the page's background, a vertical gradient (RGB in 0..1): light grey
BACKGROUND = {"top_color": (1.0, 1.0, 1.0), "bottom_color": (0.80, 0.82, 0.84)}
#: [frames/s] default key frames of the animation
FPS = 50.0
#: id of the page's element that holds the probe's JSON
PROBE_ID = "flexitraj-probe"
#: [m] a segment shorter than this at every instant is not drawn (coincident frames)
MIN_BONE = 1.0e-3

_NAMESPACE = uuid.UUID("6f1d0a52-6b7e-4c55-9d0e-3e0c1b9b1f00")


# ------------------------------------------------------------------------------ the data
@dataclass(frozen=True, eq=False)
class Skeleton:
    """A stick robot over time: nodes joined by segments.

    Attributes
    ----------
    label : str
        Its name in the scene and the legend (e.g. ``"elastic reference"``).
    t : ndarray, shape (m,) [s]
        Increasing instants, from 0.
    nodes : ndarray, shape (m, k, 3) [m]
        World positions of the nodes (joint frames' origins, then named points).
    node_names : tuple of str, length k
    segments : ndarray of int, shape (s, 2)
        Index pairs ``(parent, child)`` into the nodes.
    joints : int
        The first ``joints`` nodes are joint frames (drawn larger), the rest named points.
    color : int
        ``0xRRGGBB``.
    opacity : float
        1 opaque; a reference beside its simulation is drawn see-through.
    zmp : ndarray, shape (m, 2) [m], optional
        The ZMP (the measured one of a simulation, ZMP° of a reference); NaN where there
        is none (a floor run's CoP while its sole carries nothing): the path leaves those
        instants out, the disc stays where it was.
    note : str
        What the legend says about it besides its label (may be empty).
    soles : tuple of Sole
        The feet, each drawn as a box of the sole's size moving with it.
    xi : ndarray, shape (m, e) [rad], optional
        The spring deflections of the elastic joints ``elastic``: their spheres are
        coloured by it (:func:`deflection_colors`).
    elastic : tuple of int, length e
        Node indices (joint frames) of the elastic joints (AE, LE).
    cops : tuple of (str, ndarray (m, 2) [m])
        Each foot's centre of pressure, NaN while it carries nothing (a walk's feet; a
        half step's stance foot's CoP is its ZMP, ``zmp``).
    """

    label: str
    t: np.ndarray
    nodes: np.ndarray
    node_names: tuple
    segments: np.ndarray
    joints: int
    color: int = COLORS[0]
    opacity: float = 1.0
    zmp: np.ndarray | None = None
    note: str = ""
    soles: tuple = ()
    xi: np.ndarray | None = None
    elastic: tuple = ()
    cops: tuple = ()

    def __post_init__(self):
        t = np.asarray(self.t, float)
        P = np.asarray(self.nodes, float)
        seg = np.asarray(self.segments, int).reshape(-1, 2)
        k = len(self.node_names)
        if t.ndim != 1 or t.size < 1 or np.any(np.diff(t) <= 0) or not np.isfinite(t).all():
            raise ValueError(f"{self.label}: t must be finite and increasing, shape (m,)")
        if P.shape != (t.size, k, 3):
            raise ValueError(f"{self.label}: nodes must have shape {(t.size, k, 3)}, "
                             f"got {P.shape}")
        if not np.isfinite(P).all():
            raise ValueError(f"{self.label}: nodes are not finite")
        if seg.size and (seg.min() < 0 or seg.max() >= k):
            raise ValueError(f"{self.label}: a segment names a node outside 0..{k - 1}")
        if not 0 <= self.joints <= k:
            raise ValueError(f"{self.label}: joints must be in 0..{k}, got {self.joints}")
        if self.zmp is not None and np.asarray(self.zmp).shape != (t.size, 2):
            raise ValueError(f"{self.label}: zmp must have shape {(t.size, 2)}")
        soles = tuple(self.soles)
        for sole in soles:
            if sole.center.shape != (t.size, 3) or sole.quaternion.shape != (t.size, 4):
                raise ValueError(f"{self.label}: sole {sole.name} must have {t.size} poses")
        elastic = tuple(int(i) for i in self.elastic)
        if any(not 0 <= i < self.joints for i in elastic):
            raise ValueError(f"{self.label}: an elastic joint is not a joint node")
        xi = None
        if self.xi is not None:
            xi = np.asarray(self.xi, float).reshape(t.size, -1)
            if xi.shape != (t.size, len(elastic)) or not np.isfinite(xi).all():
                raise ValueError(f"{self.label}: xi must be finite, shape "
                                 f"{(t.size, len(elastic))}")
        cops = tuple((str(n), np.asarray(c, float)) for n, c in self.cops)
        if any(c.shape != (t.size, 2) for _, c in cops):
            raise ValueError(f"{self.label}: each cop must have shape {(t.size, 2)}")
        object.__setattr__(self, "soles", soles)
        object.__setattr__(self, "elastic", elastic)
        object.__setattr__(self, "xi", xi)
        object.__setattr__(self, "cops", cops)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "nodes", P)
        object.__setattr__(self, "segments", seg)
        object.__setattr__(self, "node_names", tuple(self.node_names))
        if self.zmp is not None:
            object.__setattr__(self, "zmp", np.asarray(self.zmp, float))

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def at(self, t) -> np.ndarray:
        """The nodes (len(t), k, 3) [m] at instants ``t`` [s], linearly interpolated
        (clamped to ``[t_0, t_end]``)."""
        return _interp(self.t, self.nodes, np.atleast_1d(np.asarray(t, float)))


@dataclass(frozen=True)
class Footprint:
    """A rectangle on the floor: the support rectangle of a sole, or a footstep.

    ``lo``, ``hi`` (2,) [m] its corners (x, y); ``color`` ``0xRRGGBB``; ``label`` its
    name in the scene."""

    lo: np.ndarray
    hi: np.ndarray
    color: int = 0x555555
    label: str = "foot"


@dataclass(frozen=True, eq=False)
class Sole:
    """A foot, drawn as a box of its sole's size lying on the sole and moving with it.

    Attributes
    ----------
    name : str
        Its name in the scene (e.g. ``"stance"``, ``"left"``).
    center : ndarray, shape (m, 3) [m]
        World position of the sole rectangle's centre, at the skeleton's instants.
    quaternion : ndarray, shape (m, 4)
        The sole's rotation from the ground axes, ``(x, y, z, w)``.
    size : ndarray, shape (2,) [m]
        Length (along the sole's x) and width (y): the problem's foot rectangle.
    """

    name: str
    center: np.ndarray
    quaternion: np.ndarray
    size: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "center", np.atleast_2d(np.asarray(self.center, float)))
        object.__setattr__(self, "quaternion",
                           np.atleast_2d(np.asarray(self.quaternion, float)))
        object.__setattr__(self, "size", np.asarray(self.size, float).reshape(2))


# ------------------------------------------------------------------- from flexitraj objects
def _kind_color(obj, default: int) -> int:
    return KIND_COLOR.get(str(getattr(obj, "kind", "")), default)


def reference_skeleton(reference, *, label: str | None = None, color: int | None = None,
                       opacity: float = 1.0, dt: float = 1.0e-3, foot=None,
                       swing_point: str | None = None) -> Skeleton:
    """The robot of a half-step :class:`~flexitraj.Reference` (synthesized or loaded).

    Sampled every ``dt`` [s] from 0 to T: the joint frames' origins and the named points
    (:meth:`Reference.frame_positions`, :meth:`Reference.point_positions`), each frame
    joined to its parent's (a root to the stance sole's origin, the ground origin), each
    point to its joint; ``zmp`` is ZMP° (the stance foot's CoP). With ``foot`` (a
    :class:`flexitraj.Foot`) the stance foot is a box of the sole's size on the floor
    and, with ``swing_point`` (the task's), the swing foot one under that point, turning
    with its link; ``xi`` are the deflections of the elastic joints (ξ°)."""
    t = uniform_grid(float(reference.duration), dt)
    sk = skeleton(reference)
    frames = np.asarray(reference.frame_positions(t), float)
    points = np.asarray(reference.point_positions(t), float) if sk["point_names"] else \
        np.zeros((t.size, 0, 3))
    s = reference.sample(t)
    zmp = np.asarray(s.zmp, float)
    kind = getattr(reference, "kind", "")
    soles = _halfstep_soles(reference, s.q, foot, swing_point)
    elastic, xi = _deflections(s.xi, reference.joint_names, sk["frame_names"])
    return _tree_skeleton(label or f"{kind} reference".strip(), t, frames, points, sk,
                          color if color is not None else _kind_color(reference, COLORS[0]),
                          opacity, zmp, soles=soles, xi=xi, elastic=elastic)


def simulation_skeleton(simulation, reference, *, label: str | None = None,
                        color: int | None = None, opacity: float = 1.0, foot=None,
                        swing_point: str | None = None) -> Skeleton:
    """The robot of a closed-loop :class:`~flexitraj.Simulation` (or a loaded one),
    at its control instants; ``zmp`` is the measured ZMP (the stance foot's CoP), ``xi``
    the plant's spring deflections.

    Welded runs (``plant="flexitraj"``, ``"mujoco"``) are drawn from their link angles
    ``q`` through the reference's model (the stance sole at the origin). A floor run
    (``plant="mujoco-floor"``, in memory or loaded) is drawn where MuJoCo put its links
    (``link_positions``, each joined to its parent's, a root to ``sole_position``),
    the free base, the foot's tilt and lift-off included: its stance foot's box is
    where MuJoCo put the sole (``sole_position``, ``sole_rotation``), the swing foot's
    moves with it, and its ZMP is the measured centre of pressure ``cop``; a floor run
    without link positions is drawn from ``q`` on its sole at the origin (the legend
    says so). ``foot`` and ``swing_point``: as in :func:`reference_skeleton`."""
    t = np.asarray(simulation.t, float)
    kind = getattr(simulation, "kind", "")
    label = label or f"robot under the {kind} reference".replace("  ", " ")
    color = color if color is not None else _kind_color(simulation, COLORS[1])
    zmp = np.asarray(simulation.zmp, float)
    q = _columns(np.asarray(simulation.q, float), simulation.joint_names,
                 reference.joint_names)
    sk = skeleton(reference)
    elastic, xi = _deflections(simulation.xi, simulation.joint_names, sk["frame_names"])
    links = getattr(simulation, "link_positions", None)
    if links is not None:                      # a floor run: MuJoCo's world positions
        P = np.asarray(links, float)
        par = [int(p) for p in getattr(simulation, "link_parents", sk["frame_parents"])]
        names = tuple(sk["frame_names"]) if len(par) == len(sk["frame_names"]) else \
            tuple(f"link{i}" for i in range(len(par)))
        if names != tuple(sk["frame_names"]):
            elastic, xi = (), None
        base = getattr(simulation, "sole_rotation", None)
        base = None if base is None else (np.asarray(simulation.sole_position, float),
                                          np.asarray(base, float))
        soles = _halfstep_soles(reference, q, foot, swing_point, base=base) \
            if base is not None else ()
        sole = np.asarray(simulation.sole_position, float)[:, None, :]
        nodes = np.concatenate([P, sole], axis=1)
        k = len(par)
        seg = [(k if p < 0 else p, i) for i, p in enumerate(par)]
        cop = getattr(simulation, "cop", None)
        return Skeleton(label, t, nodes, names + ("stance sole",), np.array(seg, int), k,
                        color, opacity, zmp if cop is None else np.asarray(cop, float),
                        soles=soles, xi=xi, elastic=elastic)
    frames, points = model_positions(reference.model, q)
    if not sk["point_names"]:
        points = np.zeros((t.size, 0, 3))
    note = ""
    if getattr(simulation, "plant", "") == "mujoco-floor":
        note = "floor run drawn from its joint angles, sole at the origin"     # no links kept
    soles = _halfstep_soles(reference, q, foot, swing_point)
    return _tree_skeleton(label, t, frames, points, sk, color, opacity, zmp, note,
                          soles=soles, xi=xi, elastic=elastic)


def _quaternions(R) -> np.ndarray:
    """``(x, y, z, w)`` (m, 4) of the rotation matrices ``R`` (m, 3, 3) (Shepperd: from
    the largest of the four squared components, to full precision)."""
    R = np.asarray(R, float).reshape(-1, 3, 3)
    d = np.stack([R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]], axis=1)
    tr = d.sum(axis=1)
    q = np.empty((len(R), 4))
    pick = np.argmax(np.column_stack([d, tr]), axis=1)       # 0..2: x, y, z; 3: w
    for k in range(4):
        sel = pick == k
        if not sel.any():
            continue
        M = R[sel]
        if k == 3:
            w = np.sqrt(1.0 + tr[sel]) / 2
            v = [(M[:, 2, 1] - M[:, 1, 2]), (M[:, 0, 2] - M[:, 2, 0]),
                 (M[:, 1, 0] - M[:, 0, 1])]
            q[sel] = np.column_stack([v[0] / (4 * w), v[1] / (4 * w), v[2] / (4 * w), w])
            continue
        i, j, l = k, (k + 1) % 3, (k + 2) % 3
        c = np.sqrt(np.maximum(1.0 + 2 * M[:, i, i] - tr[sel], 0.0)) / 2
        out = np.empty((int(sel.sum()), 4))
        out[:, i] = c
        out[:, j] = (M[:, j, i] + M[:, i, j]) / (4 * c)
        out[:, l] = (M[:, l, i] + M[:, i, l]) / (4 * c)
        out[:, 3] = (M[:, l, j] - M[:, j, l]) / (4 * c)
        q[sel] = out
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _halfstep_soles(reference, q, foot, swing_point, *, base=None) -> tuple:
    """The feet of a half step at link angles ``q`` (m, n): the stance sole (the foot
    rectangle at the ground origin) and, with ``swing_point``, the swing sole (centred
    on that point, aligned with the ground axes at the standing pose q = 0 and turning
    with its link: the swing box of the OCP and the MuJoCo floor). ``base``: the stance
    sole's world pose over time ``(position (m, 3), rotation (m, 3, 3))`` (a floor run)."""
    if foot is None:
        return ()
    q = np.atleast_2d(np.asarray(q, float))
    m = q.shape[0]
    out = [("stance", np.tile(np.append(np.asarray(foot.center, float), 0.0), (m, 1)),
            np.tile(np.eye(3), (m, 1, 1)))]
    if swing_point is not None:
        try:
            model = reference.model
            frame = model.robot.point(swing_point).joint
            kj = model.frame_names.index(frame)
            R = np.asarray(model.evaluate("frames", q)[2 * kj], float).reshape(m, 3, 3)
            R0 = model.frame(np.zeros(model.n), frame)[:3, :3]
            p = np.asarray(model.point(q, swing_point), float).reshape(m, 3)
            out.append(("swing", p, R @ R0.T))
        except (AttributeError, KeyError, ValueError):    # no model, no such point
            pass
    if base is not None:
        P0, R0 = base
        out = [(n, P0 + np.einsum("mij,mj->mi", R0, c), R0 @ R) for n, c, R in out]
    return tuple(Sole(n, c, _quaternions(R), foot.size) for n, c, R in out)


def _deflections(xi, names, frame_names) -> tuple[tuple, np.ndarray | None]:
    """``(node indices, xi (m, e))`` of the elastic joints: those of ``names`` (the
    columns of ``xi`` (m, n) [rad]) among the joint frames whose deflection is not 0 at
    every instant (AE and LE joints; an AR joint has none; an elastic platform's deck,
    whose frames are the deck's, is not one of the robot's); ``((), None)`` if none."""
    if xi is None:
        return (), None
    xi = np.asarray(xi, float)
    pos = {n: i for i, n in enumerate(frame_names) if n not in PLATFORM_JOINT_NAMES}
    idx, cols = [], []
    for j, n in enumerate(names):
        if n in pos and np.any(np.abs(xi[:, j]) > 0) and np.isfinite(xi[:, j]).all():
            idx.append(pos[n])
            cols.append(j)
    return (tuple(idx), xi[:, cols]) if idx else ((), None)


def walk_skeleton(walk, *, label: str | None = None, color: int | None = None,
                  opacity: float = 1.0, foot=None) -> Skeleton:
    """The robot of a walk (:class:`~flexitraj.reference.walk.WalkReference` or a
    loaded :class:`~flexitraj.results.saved.SavedWalk`): its 1 ms world grid
    (``grid()["stick_p"]``) and ``stick_nodes()``; ``zmp`` is ZMP°, ``cops`` each
    foot's centre of pressure (NaN while it carries nothing), ``soles`` each foot as a
    box of the sole's size at its sole point, turned by its yaw (``foot``, a
    :class:`flexitraj.Foot`, for a walk that does not keep its rectangle)."""
    from flexitraj.analysis.walk import foot_rectangle
    from flexitraj.plots.walk import _foot_params
    g = walk.grid()
    names, seg = walk.stick_nodes()
    nj = len(walk.joint_names)
    kind = getattr(walk, "kind", "")
    t = np.asarray(g["t"], float)
    cops, soles = [], []
    for side in ("left", "right"):
        c = np.array(g[f"{side}_cop"], float)
        c[~np.asarray(g[f"{side}_loaded"], bool)] = np.nan
        cops.append((side, c))
    try:
        center, size = _foot_params(walk, foot)
    except ValueError:
        center = None
    if center is not None:
        root = (walk.stats or {}).get("root_side", "right")
        for side in ("left", "right"):
            lo, hi = foot_rectangle(center, size, side, root)
            yaw = np.asarray(g[f"{side}_yaw"], float)
            cz, sz = np.cos(yaw), np.sin(yaw)
            off = (lo + hi) / 2
            p = np.asarray(g[f"{side}_sole"], float) + np.column_stack(
                [cz * off[0] - sz * off[1], sz * off[0] + cz * off[1], 0 * yaw])
            quat = np.column_stack([0 * yaw, 0 * yaw, np.sin(yaw / 2), np.cos(yaw / 2)])
            soles.append(Sole(side, p, quat, size))
    elastic, xi = _deflections(g["xi"], walk.joint_names, tuple(names)[:nj])
    return Skeleton(label or f"{kind} walk".strip(), t,
                    np.asarray(g["stick_p"], float), tuple(names), np.asarray(seg, int), nj,
                    color if color is not None else _kind_color(walk, COLORS[0]), opacity,
                    np.asarray(g["zmp"], float), soles=tuple(soles), xi=xi,
                    elastic=elastic, cops=tuple(cops))


def foot_footprints(foot) -> list[Footprint]:
    """The stance sole's support rectangle (a :class:`flexitraj.Foot`) on the floor."""
    lo, hi = foot.bounds()
    return [Footprint(np.asarray(lo, float), np.asarray(hi, float), 0x555555, "foot")]


def walk_footprints(walk, *, foot=None) -> list[Footprint]:
    """Every footstep of a walk: its sole's support rectangle where it stands, coloured
    by side (:data:`SIDE_COLOR`). ``foot`` (a :class:`flexitraj.Foot`) is needed for a
    walk that does not keep its rectangle (a synthesized one)."""
    from flexitraj.analysis.walk import foot_rectangle
    from flexitraj.plots.walk import _foot_params, _footsteps
    center, size = _foot_params(walk, foot)
    root = (walk.stats or {}).get("root_side", "right")
    out = []
    for n, (side, p) in enumerate(_footsteps(walk)):
        lo, hi = foot_rectangle(center, size, side, root)
        out.append(Footprint(p + lo, p + hi, SIDE_COLOR[side], f"{side} {n}"))
    return out


def run_scene(reference=None, simulation=None, *, problem=None) -> tuple[list, list]:
    """``(skeletons, footprints)`` of one run: a reference (see-through when its
    simulation is drawn too) and the robot simulated under it, or a walk. ``problem``
    (a :class:`flexitraj.Problem`) gives the foot rectangle and the swing point."""
    foot = problem.robot.foot if problem is not None else None
    if reference is not None and hasattr(reference, "phase_table"):
        return [walk_skeleton(reference, foot=foot)], walk_footprints(reference, foot=foot)
    if foot is None:
        foot = _foot(reference, simulation)
    swing = _swing_point(problem, reference)
    skel = []
    if reference is not None:
        skel.append(reference_skeleton(reference, opacity=1.0 if simulation is None
                                       else GHOST_OPACITY, foot=foot, swing_point=swing))
    if simulation is not None:
        if reference is None:
            raise ValueError("a simulation is drawn through its reference's model: "
                             "pass reference=")
        skel.append(simulation_skeleton(simulation, reference, foot=foot,
                                        swing_point=swing))
    return skel, (foot_footprints(foot) if foot is not None else [])


def comparison_scene(runs, *, problem=None) -> tuple[list, list]:
    """``(skeletons, footprints)`` of several runs in one scene: ``runs`` maps a label
    (a reference's kind: ``"rigid"``, ``"elastic"``) to ``(reference, simulation)``
    (simulation may be None), or to anything with ``reference`` and ``simulation``
    attributes (a loaded run). Each reference is drawn see-through over the robot
    simulated under it, in its kind's colour: the references ghosted one over the
    other, the difference seen; a walk as its walk."""
    skel, feet = [], []
    for kind, r in runs.items():
        ref, sim = (r.reference, r.simulation) if hasattr(r, "reference") else r
        s, f = run_scene(ref, sim, problem=problem)
        if hasattr(ref, "phase_table"):
            foot = problem.robot.foot if problem is not None else None
            s = [walk_skeleton(ref, label=f"{kind} walk", foot=foot)]
        skel += s
        feet = feet or f
    if not skel:
        raise ValueError("nothing to view: no run")
    return skel, feet


def _swing_point(problem, reference) -> str | None:
    """The half step's swing point: the problem's task's, else the saved problem's."""
    for source in (lambda: problem, lambda: reference.problem):
        try:
            task = getattr(source(), "task", None)
        except (ValueError, AttributeError, KeyError, OSError):
            continue
        if task is not None and getattr(task, "swing_point", None):
            return str(task.swing_point)
    return None


def _foot(reference, simulation):
    try:
        return foot_of(reference, simulation)
    except (ValueError, AttributeError):
        return None


def _tree_skeleton(label, t, frames, points, sk, color, opacity, zmp, note="",
                   **extra) -> Skeleton:
    """A skeleton over a robot's tree (:func:`flexitraj.analysis.metrics.skeleton`): the
    frames, the points, and the ground origin where a root frame hangs."""
    nf = frames.shape[1]
    par = [int(p) for p in sk["frame_parents"]]
    nodes = [frames, points]
    names = list(sk["frame_names"]) + list(sk["point_names"])
    ground = None
    if any(p < 0 for p in par):
        ground = len(names)
        nodes.append(np.zeros((t.size, 1, 3)))
        names.append("ground origin")
    seg = [(ground if p < 0 else p, i) for i, p in enumerate(par)]
    seg += [(int(j), nf + k) for k, j in enumerate(sk["point_joints"])]
    return Skeleton(label, t, np.concatenate(nodes, axis=1), tuple(names),
                    np.array(seg, int).reshape(-1, 2), nf, color, opacity, zmp, note,
                    **extra)


def _columns(values, src, names) -> np.ndarray:
    pos = {n: i for i, n in enumerate(tuple(src))}
    return values[:, [pos[n] for n in names]]


def _interp(t, y, tq) -> np.ndarray:
    """``y`` (m, ...) sampled at ``t`` (m,), linearly interpolated at ``tq`` (clamped)."""
    flat = y.reshape(y.shape[0], -1)
    tq = np.clip(tq, t[0], t[-1])
    if t.size == 1:
        return np.repeat(y[:1], tq.size, axis=0)
    k = np.clip(np.searchsorted(t, tq, side="right") - 1, 0, t.size - 2)
    w = ((tq - t[k]) / (t[k + 1] - t[k]))[:, None]
    out = flat[k] * (1.0 - w) + flat[k + 1] * w
    return out.reshape((tq.size,) + y.shape[1:])


# ------------------------------------------------------------------------------ geometry
def bone_transforms(a, b) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, quaternion and scale that carry a unit cylinder along y (three.js's
    ``CylinderGeometry`` of height 1, centred) onto the segments ``a -> b``.

    Parameters
    ----------
    a, b : ndarray, shape (m, 3) [m]

    Returns
    -------
    position : (m, 3) [m] the midpoints
    quaternion : (m, 4) ``(x, y, z, w)`` (three.js's order), the shortest rotation of
        ``e_y`` onto ``(b - a) / |b - a|`` (identity where ``|b - a|`` = 0)
    scale : (m, 3) ``(1, |b - a|, 1)``
    """
    a = np.atleast_2d(np.asarray(a, float))
    b = np.atleast_2d(np.asarray(b, float))
    d = b - a
    L = np.linalg.norm(d, axis=1)
    u = np.divide(d, L[:, None], out=np.tile([0.0, 1.0, 0.0], (len(d), 1)),
                  where=L[:, None] > 1e-12)
    # q = (e_y x u, 1 + e_y . u), normalized; e_y x u = (u_z, 0, -u_x)
    q = np.column_stack([u[:, 2], np.zeros(len(u)), -u[:, 0], 1.0 + u[:, 1]])
    flip = q[:, 3] < 1e-9                         # u = -e_y: half a turn about x
    q[flip] = [1.0, 0.0, 0.0, 0.0]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    scale = np.column_stack([np.ones(len(L)), L, np.ones(len(L))])
    return (a + b) / 2.0, q, scale


def rotate(quaternion, v) -> np.ndarray:
    """``v`` (m, 3) rotated by ``quaternion`` (m, 4) ``(x, y, z, w)``."""
    q = np.atleast_2d(np.asarray(quaternion, float))
    v = np.atleast_2d(np.asarray(v, float))
    w, r = q[:, 3:4], q[:, :3]
    t = 2.0 * np.cross(r, v)
    return v + w * t + np.cross(r, t)


# ------------------------------------------------------------------------------ the page
def _meshcat():
    """meshcat's geometry, commands and paths, and umsgpack (the ``view`` extra)."""
    import warnings
    try:
        with warnings.catch_warnings():     # meshcat's server module, imported with it
            warnings.simplefilter("ignore", DeprecationWarning)
            import umsgpack
            from meshcat import commands, geometry
            from meshcat.path import Path as MPath
    except ImportError:
        raise ImportError("the 3D view needs meshcat (pip install -e \".[view]\")") from None
    return geometry, commands, MPath, umsgpack


def require() -> None:
    """Raise ImportError, with the install command, unless meshcat (the ``view`` extra)
    can be imported."""
    _meshcat()


def _viewer_js() -> str:
    """meshcat's bundled viewer (three.js, dat.gui, msgpack): ``main.min.js``."""
    import meshcat
    path = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    return path.read_text(encoding="utf-8")


def _name(text: str) -> str:
    """A scene-path element: no ``/``, nothing a browser would misread."""
    return re.sub(r"[^A-Za-z0-9_.+ -]", "_", str(text)).strip() or "_"


class _Scene:
    """Meshcat commands (lowered dicts) with deterministic uuids."""

    def __init__(self):
        self.g, self.c, self.P, self.msgpack = _meshcat()
        self.commands: list[dict] = []
        self.clips: dict = {}

    def _uuid(self, *key) -> str:
        return str(uuid.uuid5(_NAMESPACE, "/".join(map(str, key))))

    def path(self, *parts):
        return self.P(tuple(_name(p) for p in parts))

    def add(self, parts, geometry, material, matrix=None):
        obj = self.g.Mesh(geometry, material) if not isinstance(geometry, self.g.Object) \
            else geometry
        for i, el in enumerate((obj, obj.geometry, obj.material)):
            el.uuid = self._uuid(*parts, i)
        self.commands.append(self.c.SetObject(obj, path=self.path(*parts)).lower())
        if matrix is not None:
            self.commands.append(self.c.SetTransform(matrix, self.path(*parts)).lower())

    def animate(self, parts, frames, fps, **tracks):
        """Key frames ``frames`` (frame numbers; time = frame / fps) of ``position``,
        ``quaternion``, ``scale`` (each (m, 3 or 4)) of the node at ``parts``."""
        jstype = {"position": "vector3", "quaternion": "quaternion", "scale": "vector3"}
        self.clips[self.path(*parts).lower()] = {
            "fps": fps, "name": "default",
            "tracks": [{"name": "." + key, "type": jstype[key],
                        "keys": [{"time": float(f), "value": [float(x) for x in v]}
                                 for f, v in zip(frames, values)]}
                       for key, values in tracks.items()]}

    def packed(self) -> list[bytes]:
        cmds = list(self.commands)
        for key, rgb in BACKGROUND.items():                # a plain, light background
            cmds.append(self.c.SetProperty(key, list(rgb), self.P(("Background",))).lower())
        if self.clips:
            cmds.append({"type": "set_animation", "path": "",
                         "options": {"play": True, "repetitions": 1},
                         "animations": [{"path": p, "clip": c} for p, c in self.clips.items()]})
        return [self.msgpack.packb(c) for c in cmds]


def _key_times(duration: float, fps: float) -> np.ndarray:
    n = int(np.floor(duration * fps + 1e-9))
    t = np.arange(n + 1) / fps
    return t if duration - t[-1] < 1e-9 else np.append(t, duration)


def _line(scene, parts, xyz, color, width=2.0):
    g = scene.g
    pts = np.asarray(xyz, np.float32).T                 # (3, m)
    obj = g.Line(g.PointsGeometry(pts), g.LineBasicMaterial(color=color, linewidth=width))
    scene.add(parts, obj, None)


def _material(scene, color, opacity):
    return scene.g.MeshLambertMaterial(color=int(color), opacity=float(opacity),
                                       transparent=opacity < 1.0, depthWrite=opacity >= 1.0)


#: colours of the spring deflection's scale, -max .. 0 .. +max (matplotlib's coolwarm ends)
DEFLECTION_COLORS = (0x3B4CC0, 0xDDDDDD, 0xB40426)


def deflection_colors(xi, scale: float) -> np.ndarray:
    """Colours ``0xRRGGBB`` (same shape as ``xi``) of spring deflections ``xi`` [rad] on
    the scale ``-scale .. scale`` [rad] (:data:`DEFLECTION_COLORS`: blue, grey, red;
    linear in RGB, clipped at the ends)."""
    x = np.clip(np.asarray(xi, float) / max(float(scale), 1e-12), -1.0, 1.0)
    rgb = np.array([[(c >> 16) & 255, (c >> 8) & 255, c & 255] for c in DEFLECTION_COLORS],
                   float)
    w = np.abs(x)[..., None]
    end = np.where((x < 0)[..., None], rgb[0], rgb[2])
    out = np.rint(rgb[1] * (1.0 - w) + end * w).astype(int)
    return (out[..., 0] << 16) | (out[..., 1] << 8) | out[..., 2]


def _dark(color: int, f: float = 0.5) -> int:
    """``color`` (0xRRGGBB) darkened by the factor ``f``: the ZMP's disc and trail, seen
    on the robot's own feet."""
    return sum(int(((color >> s) & 255) * f) << s for s in (16, 8, 0))


def _held(values, ok):
    """``values`` (m, 2) with the rows where ``ok`` is False replaced by the last good
    one (the first good one before it)."""
    last = np.maximum.accumulate(np.where(ok, np.arange(ok.size), -1))
    return values[np.where(last < 0, int(np.argmax(ok)), last)]


def _marker(scene, sk, name, key, xy, color, tk, fps, radius, lift, shape, trails):
    """A marker on the floor at ``xy`` (m, 2) [m] (NaN: none; the marker stays where it
    was), with its trail (the path so far) in ``trails``. Returns whether it is drawn."""
    ok = np.isfinite(xy).all(axis=1)
    if not ok.any():
        return False
    g = scene.g
    z = _interp(sk.t, _held(xy, ok), tk)
    line = ("flexitraj", name, f"{key} path")
    _line(scene, line, np.column_stack([xy[ok], np.full(int(ok.sum()), lift)]), color)
    trails.append({"path": "/".join(_name(p) for p in line),
                   "t": [round(float(x), 4) for x in sk.t[ok]]})
    M = np.eye(4)
    if shape == "disc":
        M[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]         # the cylinder's axis up
        geo = g.Cylinder(2.0e-3, 1.5 * radius)
    else:                                                    # a CoP: a small square
        geo = g.Box([1.8 * radius, 1.8 * radius, 3.0e-3])
    scene.add(("flexitraj", name, key, "marker"), geo, _material(scene, color, 1.0), M)
    scene.animate(("flexitraj", name, key), tk * fps, fps,
                  position=np.column_stack([z, np.full(len(z), lift)]))
    return True


def _draw_skeleton(scene, sk: Skeleton, fps: float, radius: float, xi_scale: float,
                   trails: list, paint: list) -> dict:
    """Draw ``sk``: a sphere at every node (the elastic joints' larger, coloured by
    their deflection: ``paint``), a cylinder along every link (with the spheres, a
    capsule), the feet as boxes, the ZMP and each foot's CoP as markers with trails."""
    g = scene.g
    name = _name(sk.label)
    tk = _key_times(sk.duration, fps)
    frames = tk * fps
    P = sk.at(tk)
    mat = _material(scene, sk.color, sk.opacity)
    elastic = dict(zip(sk.elastic, range(len(sk.elastic))))
    xi_k = _interp(sk.t, sk.xi, tk) if sk.xi is not None else None
    nodes = []
    for i, nm in enumerate(sk.node_names):
        parts = ("flexitraj", name, "nodes", nm)
        if i in elastic:
            colors = deflection_colors(xi_k[:, elastic[i]], xi_scale)
            scene.add(parts, g.Sphere(1.9 * radius), _material(scene, int(colors[0]),
                                                               max(sk.opacity, 0.6)))
            paint.append({"path": "/".join(_name(p) for p in parts),
                          "colors": [int(c) for c in colors]})
        else:
            scene.add(parts, g.Sphere(radius * (1.15 if i < sk.joints else 0.9)), mat)
        scene.animate(parts, frames, fps, position=P[:, i])
        nodes.append(nm)
    bones = []
    seen = set()
    for a, b in sk.segments:
        if np.max(np.linalg.norm(sk.nodes[:, b] - sk.nodes[:, a], axis=1)) < MIN_BONE:
            continue
        bn = f"{sk.node_names[a]}-{sk.node_names[b]}"
        if bn in seen:
            continue
        seen.add(bn)
        pos, quat, scale = bone_transforms(P[:, a], P[:, b])
        scene.add(("flexitraj", name, "bones", bn), g.Cylinder(1.0, radius), mat)
        scene.animate(("flexitraj", name, "bones", bn), frames, fps,
                      position=pos, quaternion=quat, scale=scale)
        bones.append(bn)
    soles = []
    for sole in sk.soles:
        thick = 0.6 * radius
        M = np.eye(4)
        M[2, 3] = thick / 2                              # the box lies on the sole
        scene.add(("flexitraj", name, "soles", sole.name, "box"),
                  g.Box([float(sole.size[0]), float(sole.size[1]), thick]),
                  _material(scene, SIDE_COLOR.get(sole.name, sk.color),
                            max(sk.opacity, 0.5) * 0.9), M)
        center = _interp(sk.t, sole.center, tk)
        quat = _interp(sk.t, sole.quaternion, tk)
        quat /= np.linalg.norm(quat, axis=1, keepdims=True)
        scene.animate(("flexitraj", name, "soles", sole.name), frames, fps,
                      position=center, quaternion=quat)
        soles.append(sole.name)
    # above the floor and the stance foot's box, one over another
    lift = 0.6 * radius + 1.0e-3 + 1.0e-4 * len(scene.clips)
    zmp = sk.zmp is not None and _marker(scene, sk, name, "zmp", sk.zmp, _dark(sk.color), tk,
                                         fps, radius, lift, "disc", trails)
    cops = []
    for side, c in sk.cops:
        if _marker(scene, sk, name, f"cop {side}", c, SIDE_COLOR.get(side, sk.color), tk,
                   fps, radius, lift + 5.0e-4, "square", trails):
            cops.append(side)
    return {"label": sk.label, "path": f"flexitraj/{name}", "color": f"#{sk.color:06x}",
            "opacity": sk.opacity, "note": sk.note, "duration": sk.duration,
            "nodes": nodes, "bones": bones, "soles": soles, "zmp": bool(zmp), "cops": cops,
            "elastic": [sk.node_names[i] for i in sk.elastic]}


def _camera(skeletons: Sequence[Skeleton]) -> dict:
    """Where the camera starts: ``{"target": (3,), "position": (3,)}`` [m], world frame
    (z up): looking at the middle of the robots' box from the front right, a little above,
    all of them in view."""
    allp = np.concatenate([s.nodes[::max(len(s.t) // 50, 1)].reshape(-1, 3)
                           for s in skeletons])
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    center = (lo + hi) / 2.0
    size = float(max(np.max(hi - lo), 0.1))
    d = 0.95 * size
    return {"target": [float(x) for x in center],
            "position": [float(x) for x in center + d * np.array([0.8, -0.8, 0.35])]}


_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; font-family: sans-serif; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#flexitraj-hud {{ position: absolute; left: 10px; top: 8px; font-size: 13px;
  background: rgba(255, 255, 255, 0.8); padding: 6px 9px; border-radius: 4px;
  max-width: 45vw; }}
#flexitraj-hud .title {{ font-weight: bold; margin-bottom: 3px; }}
#flexitraj-hud .sw {{ display: inline-block; width: 11px; height: 11px; margin-right: 5px;
  vertical-align: -1px; border: 1px solid #333; }}
#flexitraj-hud .hint {{ color: #555; font-size: 11px; margin-top: 4px; }}
#flexitraj-hud .bar {{ display: inline-block; width: 90px; height: 10px; vertical-align: -1px;
  margin: 0 4px; border: 1px solid #333; background: linear-gradient(to right, {xi_css}); }}
#flexitraj-controls {{ margin-top: 5px; }}
#flexitraj-controls input[type=range] {{ width: 260px; vertical-align: middle; }}
#{probe} {{ display: none; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="flexitraj-hud"><div class="title">{title}</div>{legend}
<div id="flexitraj-controls"><button id="flexitraj-play" type="button">pause</button>
speed <select id="flexitraj-speed"><option>0.1</option><option>0.25</option>
<option>0.5</option><option selected>1</option><option>2</option></select>
<input id="flexitraj-slider" type="range" min="0" max="{duration}" step="0.001" value="0">
<span id="flexitraj-time">t = 0.000 s</span></div>
<div class="hint">drag: turn, scroll: zoom, right-drag: pan; the slider: time (it pauses);
Open Controls, then Scene: show or hide a robot</div></div>
<pre id="{probe}"></pre>
<script>
{viewer}
</script>
<script>
(function () {{
  var SCENE = {scene};
  var COMMANDS = [
{commands}
  ];
  function bytes(s) {{
    var b = atob(s), a = new Uint8Array(b.length);
    for (var i = 0; i < b.length; i++) a[i] = b.charCodeAt(i);
    return a;
  }}
  var out = {{ok: false}};
  try {{
    var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
    window.viewer = viewer;
    COMMANDS.forEach(function (c) {{ viewer.handle_command_bytearray(bytes(c)); }});
    var THREE = MeshCat.THREE;
    // the camera: meshcat's scene is z up, three.js's world y up; the camera's parent
    // frame is three.js's world, where the orbit's target lives too
    viewer.scene.updateWorldMatrix(true, true);
    var cam = SCENE.camera, zup = function (p) {{
      return viewer.scene.localToWorld(new THREE.Vector3(p[0], p[1], p[2])); }};
    viewer.camera.position.copy(viewer.camera.parent.worldToLocal(zup(cam.position)));
    viewer.controls.target.copy(zup(cam.target));
    viewer.controls.update();
    viewer.set_dirty();
    var anim = viewer.animator;
    function node(path) {{ return viewer.scene_tree.find(path.split("/")).object; }}
    function meshes(path, f) {{
      node(path).traverse(function (o) {{ if (o.material || o.geometry) f(o); }}); }}
    function now() {{ return anim.actions.length ? anim.actions[0].time : 0; }}
    // what the key frames cannot carry: the elastic joints' colours, the trails so far
    var shown = null;
    function paint(t) {{
      var k = Math.max(0, Math.round(t * SCENE.fps));
      SCENE.paint.forEach(function (p) {{
        var c = p.colors[Math.min(k, p.colors.length - 1)];
        meshes(p.path, function (o) {{ if (o.material) o.material.color.setHex(c); }});
      }});
      SCENE.trails.forEach(function (p) {{
        var n = 0;
        while (n < p.t.length && p.t[n] <= t + 1e-9) n++;
        meshes(p.path, function (o) {{ if (o.geometry) o.geometry.setDrawRange(0, n); }});
      }});
      viewer.set_dirty();
      shown = t;
    }}
    function seek(t) {{
      t = Math.max(0, Math.min(anim.duration, t));
      anim.pause();
      anim.seek(t);
      anim.display_progress(t);
      paint(t);
    }}
    var m = /[#&]t=([0-9.eE+-]+)/.exec(window.location.hash);
    if (m) seek(parseFloat(m[1])); else paint(0);
    function world(path, local) {{
      var o = node(path);
      o.updateWorldMatrix(true, false);
      var p = local ? o.localToWorld(new THREE.Vector3(local[0], local[1], local[2]))
                    : o.getWorldPosition(new THREE.Vector3());
      var s = p.clone();
      viewer.camera.updateMatrixWorld(true);
      s.project(viewer.camera);                    // the pixel where it is drawn
      var el = viewer.renderer.domElement;
      screen[path] = [(s.x + 1) / 2 * el.clientWidth, (1 - s.y) / 2 * el.clientHeight];
      viewer.scene.updateWorldMatrix(true, false);
      p = viewer.scene.worldToLocal(p);            // meshcat's world: z up
      return [p.x, p.y, p.z];
    }}
    var screen = {{}};
    viewer.set_3d_pane_size();                     // the window's size, as it is drawn
    out.t = now();
    out.duration = anim.duration;
    out.webgl = !!viewer.renderer.getContext();
    out.size = [viewer.renderer.domElement.clientWidth,
                viewer.renderer.domElement.clientHeight];
    out.nodes = {{}}; out.bones = {{}}; out.zmp = {{}}; out.soles = {{}}; out.cops = {{}};
    out.colors = {{}}; out.screen = {{}};
    SCENE.robots.forEach(function (s) {{
      s.nodes.forEach(function (n) {{ var p = s.path + "/nodes/" + n;
        out.nodes[s.label + "/" + n] = world(p);
        out.screen[s.label + "/" + n] = screen[p]; }});
      s.bones.forEach(function (n) {{ var p = s.path + "/bones/" + n;
        out.bones[s.label + "/" + n] = [world(p, [0, -0.5, 0]), world(p, [0, 0.5, 0])]; }});
      s.soles.forEach(function (n) {{ var p = s.path + "/soles/" + n;
        out.soles[s.label + "/" + n] = world(p);
        out.screen[s.label + "/sole " + n] = screen[p]; }});
      if (s.zmp) out.zmp[s.label] = world(s.path + "/zmp");
      s.cops.forEach(function (n) {{ out.cops[s.label + "/" + n] = world(s.path + "/cop " + n); }});
    }});
    SCENE.paint.forEach(function (p) {{
      meshes(p.path, function (o) {{ if (o.material) out.colors[p.path] = o.material.color.getHex(); }});
    }});
    out.ok = true;
    var label = document.getElementById("flexitraj-time");
    var play = document.getElementById("flexitraj-play");
    var slider = document.getElementById("flexitraj-slider");
    play.onclick = function () {{
      if (anim.playing) {{ anim.pause(); return; }}
      if (now() >= anim.duration - 1e-6) anim.reset();
      anim.play();
    }};
    document.getElementById("flexitraj-speed").onchange = function () {{
      anim.mixer.timeScale = parseFloat(this.value); }};
    slider.oninput = function () {{ seek(parseFloat(this.value)); }};
    (function tick() {{
      var t = now();
      if (t !== shown) paint(t);
      label.textContent = "t = " + t.toFixed(3) + " s";
      if (document.activeElement !== slider) slider.value = t;
      play.textContent = anim.playing && t < anim.duration - 1e-6 ? "pause" : "play";
      window.requestAnimationFrame(tick);
    }})();
  }} catch (e) {{
    out.error = String(e);
  }}
  document.getElementById("{probe}").textContent = JSON.stringify(out);
}})();
</script>
</body>
</html>
"""


def view_html(skeletons: Iterable[Skeleton], *, footprints: Iterable[Footprint] = (),
              title: str = "flexitraj", fps: float = FPS, platform=None) -> str:
    """The self-contained HTML page of a 3D scene (see the module docstring).

    Parameters
    ----------
    skeletons : iterable of Skeleton
        The robots, each animated over its own ``t`` (all start at 0).
    footprints : iterable of Footprint
        Rectangles on the floor (the support rectangle, footsteps).
    title : str
        The page's title and the heading of its legend.
    fps : float
        Key frames per second of motion [1/s]; three.js interpolates between them
        (linearly: positions and lengths; spherically: rotations).
    platform : PlatformMotion, optional
        A moving platform (:mod:`flexitraj.model.platform`): the robots, their floor and
        markers are drawn in its frame, and that frame moves in the world by the
        platform's pose at every key frame (the camera stays in the world).

    Returns
    -------
    str
        The page: 0.86 MB of viewer, plus the scene (sizes measured in docs/cli.md).
    """
    skeletons = list(skeletons)
    if not skeletons:
        raise ValueError("nothing to view: no skeleton")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be positive, got {fps}")
    labels = [_name(s.label) for s in skeletons]
    if len(set(labels)) != len(labels):
        raise ValueError(f"two skeletons share a label: {labels}")
    scene = _Scene()
    first = np.concatenate([s.nodes[0] for s in skeletons])
    extent = np.ptp(first, axis=0).max()
    radius = float(np.clip(0.015 * extent, 3.0e-3, 0.03))
    xi_scale = max([float(np.max(np.abs(s.xi))) for s in skeletons if s.xi is not None]
                   or [0.0])
    trails, paint = [], []
    info = [_draw_skeleton(scene, s, float(fps), radius, xi_scale, trails, paint)
            for s in skeletons]
    # the floor: a slab under everything the robots reach
    allp = np.concatenate([s.nodes[::max(len(s.t) // 50, 1)].reshape(-1, 3)
                           for s in skeletons])
    lo, hi = allp[:, :2].min(axis=0), allp[:, :2].max(axis=0)
    for fp in footprints:
        lo, hi = np.minimum(lo, fp.lo), np.maximum(hi, fp.hi)
    pad = 0.25 * max(float(np.max(hi - lo)), 0.2)
    M = np.eye(4)
    M[:3, 3] = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, -6.0e-3]
    scene.add(("flexitraj", "floor", "ground"),
              scene.g.Box([float(hi[0] - lo[0]) + 2 * pad, float(hi[1] - lo[1]) + 2 * pad,
                           1.0e-2]), _material(scene, 0xF2F2EE, 1.0), M)
    for n, fp in enumerate(footprints):
        lo, hi = np.asarray(fp.lo, float), np.asarray(fp.hi, float)
        M = np.eye(4)
        M[:3, 3] = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, -1.0e-3]
        scene.add(("flexitraj", "floor", f"{n:02d} {fp.label}"),
                  scene.g.Box([hi[0] - lo[0], hi[1] - lo[1], 2.0e-3]),
                  _material(scene, fp.color, 0.5), M)
    legend = "".join(
        f'<div><span class="sw" style="background:{i["color"]};opacity:'
        f'{max(i["opacity"], 0.5)}"></span>{_html.escape(i["label"])}'
        + (f' <i>({_html.escape(i["note"])})</i>' if i["note"] else "") + "</div>"
        for i in info)
    marks = ["dark discs and their trails: the ZMP (a reference's ZMP°; the stance foot's "
             "CoP in a half step)"]
    if any(i["cops"] for i in info):
        marks.append("squares: each foot's CoP (blue left, red right)")
    if footprints:
        marks.append("grey: the support polygon" if len(list(footprints)) == 1 else
                     "on the floor: the footsteps")
    if platform is not None:
        # everything under "flexitraj" is in the platform's frame: that node moves
        tk = _key_times(max(s.duration for s in skeletons), fps)
        R, o = platform.pose(tk)
        scene.animate(("flexitraj",), tk * fps, fps, position=o,
                      quaternion=_quaternions(R))
        marks.append("the floor is the moving platform's, the robot on it")
    legend += "".join(f'<div class="hint">{_html.escape(m)}</div>' for m in marks)
    if paint:
        mrad = 1e3 * xi_scale
        legend += (f'<div class="hint">elastic joints, spring deflection: '
                   f'{-mrad:.1f}<span class="bar"></span>{mrad:+.1f} mrad</div>')
    xi_css = ", ".join(f"#{c:06x}" for c in DEFLECTION_COLORS)
    commands = ",\n".join(f'    "{base64.b64encode(b).decode("ascii")}"'
                          for b in scene.packed())
    scene_json = json.dumps({"camera": _camera(skeletons), "fps": float(fps),
                             "paint": paint, "trails": trails,
                             "robots": [{k: i[k] for k in ("label", "path", "nodes", "bones",
                                                           "soles", "zmp", "cops")}
                                        for i in info]},
                            separators=(",", ":")).replace("</", "<\\/")
    duration = max(s.duration for s in skeletons)
    return _PAGE.format(title=_html.escape(title), legend=legend, probe=PROBE_ID,
                        viewer=_viewer_js(), scene=scene_json, commands=commands,
                        xi_css=xi_css, duration=f"{duration:.6f}")


def write_view(path, skeletons: Iterable[Skeleton], **kwargs) -> Path:
    """Write :func:`view_html` to ``path`` (at once: a hidden temporary renamed into
    place); returns the path."""
    return _write_text(Path(path), view_html(skeletons, **kwargs))


def _write_text(path: Path, text: str) -> Path:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


class View:
    """The 3D view's page, in memory and (when written) on disk; a notebook shows it.

    Attributes
    ----------
    html : str
        The self-contained page (:func:`view_html`).
    path : Path or None
        Where it was written (None: only in memory).
    """

    def __init__(self, html: str, path: Path | None = None):
        self.html = html
        self.path = None if path is None else Path(path)

    @property
    def size(self) -> int:
        """[bytes] the page's size in UTF-8."""
        return len(self.html.encode("utf-8"))

    def save(self, path) -> Path:
        """Write the page to ``path`` (at once); returns the path and keeps it."""
        self.path = _write_text(Path(path), self.html)
        return self.path

    def _repr_html_(self) -> str:
        doc = _html.escape(self.html, quote=True)
        return (f'<iframe srcdoc="{doc}" style="width: 100%; height: 600px; border: 0" '
                'sandbox="allow-scripts"></iframe>')

    def __fspath__(self) -> str:
        if self.path is None:
            raise TypeError("this view was not written: call save(path)")
        return str(self.path)

    def __repr__(self) -> str:
        where = str(self.path) if self.path is not None else "in memory"
        return f"View({where}, {self.size / 1e6:.2f} MB)"


def view(source=None, *, reference=None, simulation=None, runs=None, problem=None,
         out=None, fps: float = FPS, title: str | None = None) -> View:
    """An interactive 3D view of a run, a reference, a simulation or a comparison: one
    self-contained HTML page (``flexitraj view`` on the command line).

    Parameters
    ----------
    source : str, Path, loaded run or reference, optional
        A run folder (or what :func:`flexitraj.load` returned for one): its reference
        and, if it has one, its simulation; a reference or walk: as ``reference``.
    reference : Reference or WalkReference, optional
        A half-step reference or a walk (synthesized or loaded).
    simulation : Simulation, optional
        The robot simulated under ``reference`` (welded or on the MuJoCo floor).
    runs : mapping, optional
        ``{label: (reference, simulation)}`` (or ``{label: loaded run}``) drawn together,
        e.g. a comparison's ``{"rigid": ..., "elastic": ...}`` (:func:`comparison_scene`).
    problem : Problem, optional
        Its foot rectangle and swing point (else the saved problem's, else the model's
        foot).
    out : str or Path, optional
        Write the page there (at once); None keeps it in memory.
    fps : float
        Key frames per second of motion [1/s].
    title : str, optional
        The page's title (default: the problem's name, or ``"flexitraj"``).

    Returns
    -------
    View
        ``html``, ``path`` (``out`` or None), ``size`` [bytes]; a notebook displays it in
        an iframe, ``save(path)`` writes it.

    Raises
    ------
    ImportError
        Without meshcat (the ``view`` extra).
    ValueError
        Nothing to view, or a simulation without its reference.
    """
    require()
    if source is not None and not isinstance(source, (str, os.PathLike)) \
            and not hasattr(source, "reference"):
        reference, source = source, None          # a reference given first
    if source is not None:
        rec = source
        if isinstance(source, (str, os.PathLike)):
            from flexitraj.results.run import load
            rec = load(source)
        reference = reference if reference is not None else rec.reference
        simulation = simulation if simulation is not None else rec.simulation
        if problem is None:
            try:
                problem = rec.problem
            except (ValueError, AttributeError):
                problem = None
    if runs:
        skel, feet = comparison_scene(runs, problem=problem)
    elif reference is not None or simulation is not None:
        skel, feet = run_scene(reference, simulation, problem=problem)
    else:
        raise ValueError("nothing to view: pass a run folder, reference= or runs=")
    if title is None:
        title = getattr(problem, "name", None) or "flexitraj"
    one = None if runs else (simulation if simulation is not None else reference)
    page = View(view_html(skel, footprints=feet, title=str(title), fps=fps,
                          platform=platform_of(problem, one)))
    if out is not None:
        page.save(out)
    return page


def platform_of(problem, run=None):
    """The :class:`~flexitraj.model.platform.PlatformMotion` a view of ``problem``'s runs
    moves with (``None``: no problem, or a fixed floor). On an elastic platform, the
    deck's motion in ``run`` (a simulation, or a reference), the deck's joints of its
    ``q`` interpolated as samples; ``None`` without a run (a comparison: each run moves
    its deck otherwise, by millimetres)."""
    if problem is None or not getattr(problem, "platform", None):
        return None
    from flexitraj.model.platform import PlatformMotion, platform_motion
    if not problem.platform.elastic:
        return platform_motion(problem.platform, problem.robot.gravity)
    if run is None:
        return None
    from dataclasses import replace as _replace
    if getattr(run, "t", None) is not None and getattr(run, "q", None) is not None \
            and np.ndim(run.q) == 2 and len(run.t) == len(run.q):
        t, q, names = np.asarray(run.t, float), np.asarray(run.q, float), run.joint_names
    else:                                   # a reference: its motion at 1 ms
        t = uniform_grid(float(run.duration), 1.0e-3)
        q, names = np.asarray(run.sample(t).q, float), run.joint_names
    names = list(names)
    samples = np.zeros((t.size, 1 + len(PLATFORM_AXES)))
    samples[:, 0] = t
    for j in problem.robot.support_joints:
        if j.name in names:
            samples[:, 1 + PLATFORM_AXES.index(j.support)] = q[:, names.index(j.name)]
    if t.size < 4:
        return None
    deck = _replace(problem.platform, kind="prescribed", samples=samples)
    return PlatformMotion(deck, problem.robot.gravity)


# --------------------------------------------------------------------- a headless browser
#: names of the browser's program looked up on PATH (after ``$FLEXITRAJ_BROWSER``)
BROWSERS = ("chromium", "chromium-headless-shell", "chromium-browser", "google-chrome",
            "google-chrome-stable")


def find_browser() -> str | None:
    """A Chromium to run headless: ``$FLEXITRAJ_BROWSER``, else the first of
    :data:`BROWSERS` on PATH, else None."""
    env = os.environ.get("FLEXITRAJ_BROWSER")
    if env:
        return shutil.which(env) or (env if Path(env).is_file() else None)
    for name in BROWSERS:
        found = shutil.which(name)
        if found:
            return found
    return None


def _headless(page: Path, t: float | None, extra: Sequence[str], *, browser: str | None,
              timeout: float) -> str:
    """Run the browser headless on ``page`` (at ``#t=``), return its standard output.
    No host name resolves (the page must work offline); the page is read from disk."""
    exe = browser or find_browser()
    if exe is None:
        raise FileNotFoundError("no Chromium found (apt-get install chromium, or set "
                                "FLEXITRAJ_BROWSER)")
    url = Path(page).resolve().as_uri() + (f"#t={float(t):.6f}" if t is not None else "")
    with tempfile.TemporaryDirectory(prefix="flexitraj-browser-") as profile:
        cmd = [exe, "--headless", "--disable-gpu", "--use-angle=swiftshader",
               "--enable-unsafe-swiftshader", "--no-first-run", "--disable-sync",
               "--disable-background-networking", "--disable-component-update",
               "--disable-extensions", f"--user-data-dir={profile}",
               "--host-resolver-rules=MAP * ~NOTFOUND",    # offline: no host resolves
               *extra, url]
        if hasattr(os, "geteuid") and os.geteuid() == 0:
            cmd.insert(1, "--no-sandbox")           # Chromium refuses to run as root without
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    if done.returncode != 0:
        raise RuntimeError(f"{Path(exe).name} exited with {done.returncode}: "
                           f"{done.stderr.strip()[-500:]}")
    return done.stdout


def probe(page, t: float | None = None, *, browser: str | None = None,
          timeout: float = 120.0) -> dict:
    """What the page shows at ``t`` [s] (None: at load), read through a headless Chromium.

    Returns
    -------
    dict
        ``ok`` (bool; else ``error``), ``t`` and ``duration`` [s], ``webgl`` (bool),
        ``nodes`` ``{"label/node": [x, y, z]}`` [m] world positions, ``bones``
        ``{"label/a-b": [[x, y, z], [x, y, z]]}`` both ends of each cylinder, ``zmp``
        ``{label: [x, y, z]}`` the disc's centre, ``soles`` ``{"label/name": [x, y, z]}``
        each foot's box, ``cops`` ``{"label/side": [x, y, z]}`` each foot's CoP marker,
        ``colors`` ``{path: 0xRRGGBB}`` the elastic joints' colours, ``screen`` and
        ``size``: where the nodes are drawn in the canvas [px] and its size (at load,
        before the browser sizes the window: :func:`snapshot` gives them in the picture).
    """
    dom = _headless(Path(page), t, ["--dump-dom"], browser=browser, timeout=timeout)
    m = re.search(rf'<pre id="{PROBE_ID}">(.*?)</pre>', dom, re.S)
    if m is None or not m.group(1).strip():
        raise RuntimeError("the page did not run its script (no probe in the page)")
    return json.loads(_html.unescape(m.group(1)))


def snapshot(page, png, *, t: float | None = None, size: tuple[int, int] = (1000, 700),
             browser: str | None = None, timeout: float = 120.0) -> dict:
    """The page at ``t`` [s], rendered to the PNG ``png`` (``size`` in pixels) and
    probed, in one headless Chromium run.

    Returns
    -------
    dict
        As :func:`probe`, with ``screen`` ``{"label/node": [x, y]}`` [px, from the top
        left] where each node (and ``"label/sole name"``, each foot's box) is drawn in
        the picture.
    """
    png = Path(png).resolve()
    dom = _headless(Path(page), t, ["--dump-dom", f"--screenshot={png}",
                                    f"--window-size={size[0]},{size[1]}",
                                    "--hide-scrollbars", "--virtual-time-budget=3000"],
                    browser=browser, timeout=timeout)
    if not png.is_file():
        raise RuntimeError(f"the browser wrote no screenshot to {png}")
    m = re.search(rf'<pre id="{PROBE_ID}">(.*?)</pre>', dom, re.S)
    if m is None or not m.group(1).strip():
        raise RuntimeError("the page did not run its script (no probe in the page)")
    out = json.loads(_html.unescape(m.group(1)))
    # the page is probed at load, in a canvas the browser then resizes to the picture:
    # a perspective projection scales about the centre with the height
    from PIL import Image
    with Image.open(png) as im:
        W, H = im.size
    w, h = out.get("size") or (W, H)
    k = H / h if h else 1.0
    out["screen"] = {n: [W / 2 + (p[0] - w / 2) * k, H / 2 + (p[1] - h / 2) * k]
                     for n, p in (out.get("screen") or {}).items()}
    out["size"] = [W, H]
    return out


def screenshot(page, png, *, t: float | None = None, size: tuple[int, int] = (1200, 800),
               browser: str | None = None, timeout: float = 120.0) -> Path:
    """Render the page at ``t`` [s] to the PNG ``png`` (``size`` in pixels) with a
    headless Chromium; returns the path."""
    png = Path(png).resolve()
    _headless(Path(page), t, [f"--screenshot={png}", f"--window-size={size[0]},{size[1]}",
                              "--hide-scrollbars", "--virtual-time-budget=3000"],
              browser=browser, timeout=timeout)
    if not png.is_file():
        raise RuntimeError(f"the browser wrote no screenshot to {png}")
    return png


__all__ = ["BROWSERS", "COLORS", "DEFLECTION_COLORS", "FPS", "Footprint", "GHOST_OPACITY",
           "KIND_COLOR", "Skeleton", "Sole", "View", "comparison_scene", "deflection_colors", "bone_transforms", "find_browser", "foot_footprints", "probe",
           "reference_skeleton", "require", "rotate", "run_scene", "screenshot",
           "simulation_skeleton", "snapshot", "view", "view_html", "walk_footprints", "walk_skeleton",
           "write_view"]
