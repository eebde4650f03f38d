"""Reading a URDF file: the document as written, checked, before any re-rooting.

Owns ``package://`` resolution (:func:`resolve_uri`, :func:`package_path`), the parsed
URDF (:class:`Urdf`, :class:`UrdfLink`, :class:`UrdfJoint`) and :func:`parse_urdf`, which
checks the XML element by element: names (present, unique), the links a joint joins,
numbers (well formed, finite), masses and inertias (those of a body), axes and limits.

Inertias are checked up to round-off: a tensor whose principal moments are negative, or
break the triangle inequality ``A + B >= C``, by at most :data:`INERTIA_ROUNDOFF` of the
link's scale (its largest moment, or ``mass × L²`` with ``L`` the distance of its CoM
from the link origin, at least :data:`INERTIA_LENGTH`) is projected onto the nearest
physical one (moments clipped at 0, the largest lowered to the sum of the others): a
link written with a zero inertia and round-off off-diagonal terms is a point mass.
Beyond round-off the URDF is refused, unless ``balance_inertia``: then, after MuJoCo's
``<compiler balanceinertia="true">``, the three principal moments are replaced by their
mean (the trace is kept: ``I' = tr(I)/3 · 1``; MuJoCo refuses negative moments, flexitraj
balances them too when their sum is positive), and a massless link's inertia by zero,
each repair reported in :attr:`Urdf.notes` (link, before -> after).

``package://PKG/rest`` resolves the ROS way: the folders of ``FLEXITRAJ_PACKAGE_PATH``,
then ``ROS_PACKAGE_PATH`` (``os.pathsep``-separated), are searched for ``PKG`` (a folder
``D/PKG``, or ``D`` itself when it is named ``PKG``), then the robot folder of the
installed ``example-robot-data`` distribution.

Every error is a :class:`flexitraj.ProblemError` naming the URDF file and the element
(``joint[NAME].origin.xyz``, ``link[NAME].inertial``).
"""
from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np

from flexitraj.errors import ProblemError
from flexitraj.description.tables import _hint, _read_text
from flexitraj.description.fields import rot_rpy

MOVING_TYPES = ("revolute", "continuous", "prismatic")
"""URDF joint types with one coordinate, an angle or a distance (the others are ``fixed``
or refused)."""
INERTIA_ROUNDOFF = 1e-9
"""Relative tolerance of the inertia checks (of the link's scale, see the module
docstring): below it a non-physical inertia is round-off and projected silently."""
INERTIA_LENGTH = 1e-3
"""m: the smallest length of a link's inertia scale ``mass × L²``."""
BALANCE_HINT = ("set balance_inertia = true in [robot] to replace the principal moments "
                "by their mean (MuJoCo's balanceinertia)")
"""How a refused inertia names the option that repairs it."""


# --------------------------------------------------------------------------- packages
def _erd_robots() -> list[Path]:
    """Folders of the installed example-robot-data distribution (robots, share)."""
    try:
        from importlib import metadata
        dist = metadata.distribution("example-robot-data")
    except Exception:                   # not installed (or unreadable metadata)
        return []
    share = Path(dist.locate_file("cmeel.prefix/share/example-robot-data"))
    return [share / "robots", share.parent] if share.is_dir() else []


def package_path() -> list[Path]:
    """The folders searched for ``package://PKG``, in order (see the module docstring)."""
    out: list[Path] = []
    for var in ("FLEXITRAJ_PACKAGE_PATH", "ROS_PACKAGE_PATH"):
        out += [Path(p) for p in os.environ.get(var, "").split(os.pathsep) if p]
    return out + _erd_robots()


def resolve_uri(uri: str, *, base: Path) -> Path:
    """The file named by ``uri``: ``package://PKG/rest``, ``file://PATH`` or a path
    (relative to the folder ``base``).

    Raises
    ------
    ProblemError
        (without a file: the caller names it) when the package is not found.
    """
    if uri.startswith("package://"):
        rest = uri[len("package://"):]
        pkg, _, sub = rest.partition("/")
        if not pkg or not sub:
            raise ProblemError(f"expected package://PACKAGE/PATH, got {uri!r}")
        search = package_path()
        for d in search:
            for cand in (d / pkg, d if d.name == pkg else None):
                if cand is not None and cand.is_dir():
                    return cand / sub
        where = ", ".join(str(d) for d in search) or "(empty)"
        raise ProblemError(f"package {pkg!r} not found in FLEXITRAJ_PACKAGE_PATH, "
                           f"ROS_PACKAGE_PATH or example-robot-data (searched: {where})")
    if uri.startswith("file://"):
        return Path(uri[len("file://"):])
    p = Path(uri)
    return p if p.is_absolute() else base / p


# --------------------------------------------------------------------------- parsing
@dataclass(frozen=True)
class UrdfLink:
    """A URDF link: mass [kg], CoM (3,) [m] and inertia (3, 3) [kg m^2] about the CoM,
    both in the link frame (``has_inertial``: whether it has an ``<inertial>``)."""

    name: str
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    has_inertial: bool


@dataclass(frozen=True)
class UrdfJoint:
    """A URDF joint: ``origin`` (4, 4) parent link -> joint frame, unit ``axis`` (3,)
    in the joint frame, ``limits`` ``(lower, upper)`` [rad] or None, ``velocity`` [rad/s]
    or None."""

    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    limits: tuple[float, float] | None
    velocity: float | None
    mimic: tuple[str, float, float] | None = None
    """``(master joint, multiplier, offset)`` of a ``<mimic>`` element."""


@dataclass(frozen=True)
class Urdf:
    """A parsed URDF (links and joints in document order)."""

    name: str
    file: str
    links: dict[str, UrdfLink]
    joints: tuple[UrdfJoint, ...]
    text: str
    notes: tuple[str, ...] = ()
    """One line per repair of ``balance_inertia`` (file, link, before -> after)."""


def _floats(text: str | None, n: int, default: Sequence[float] | None, err) -> np.ndarray:
    if text is None:
        if default is None:
            raise err("missing attribute")
        return np.array(default, dtype=float)
    parts = text.split()
    what = "a number" if n == 1 else f"{n} numbers"
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise err(f"expected {what}, got {text!r}") from None
    if len(vals) != n:
        raise err(f"expected {what}, got {text!r}")
    if not all(math.isfinite(v) for v in vals):
        raise err(f"expected finite numbers, got {text!r}")
    return np.array(vals, dtype=float)


def _origin(el, err_for) -> np.ndarray:
    M = np.eye(4)
    o = el.find("origin")
    if o is not None:
        xyz = _floats(o.get("xyz"), 3, (0.0, 0.0, 0.0), err_for("origin.xyz"))
        rpy = _floats(o.get("rpy"), 3, (0.0, 0.0, 0.0), err_for("origin.rpy"))
        M[:3, :3] = rot_rpy(*rpy)
        M[:3, 3] = xyz
    return M


def _named(root, tag: str, file: str) -> Iterator[tuple[str, ET.Element]]:
    """``(name, element)`` of every ``<tag>`` child of ``root``: the name present and
    not used by an earlier ``<tag>``."""
    seen: set[str] = set()
    for i, el in enumerate(root.findall(tag)):
        name = el.get("name")
        if not name:
            raise ProblemError("missing attribute name", file=file, table=f"{tag} #{i + 1}")
        if name in seen:
            raise ProblemError(f"duplicate {tag} name", file=file, table=f"{tag}[{name}]")
        seen.add(name)
        yield name, el


def _read_xml(path) -> tuple[str, str, ET.Element]:
    """``(file, text, root)`` of an XML file; ProblemError naming the file when it is
    malformed."""
    file = str(Path(path))
    text = _read_text(Path(path))
    try:
        return file, text, ET.fromstring(text)
    except ET.ParseError as exc:
        raise ProblemError(f"malformed XML ({exc})", file=file) from None


def parse_urdf(path: str | Path, *, balance_inertia: bool = False) -> Urdf:
    """Read and check a URDF file (structure only: no re-rooting).

    ``balance_inertia``: repair non-physical inertias (see the module docstring) instead
    of refusing them; each repair is a line of :attr:`Urdf.notes`.

    Raises
    ------
    ProblemError
        Naming the file and the element: malformed XML, a missing or duplicate name, a
        joint whose parent or child link does not exist, a non-finite or malformed number,
        a non-physical inertia (naming ``balance_inertia``).
    """
    file, text, root = _read_xml(path)
    if root.tag != "robot":
        raise ProblemError(f"expected a <robot> root element, got <{root.tag}>", file=file)

    def err_at(table: str):
        def make(field: str | None):
            return lambda msg: ProblemError(msg, file=file, table=table, field=field)
        return make

    notes: list[str] = []

    def note(table: str, msg: str) -> None:
        notes.append(f"{file}: {table}: {msg}")

    links = {name: _link(name, el, err_at(f"link[{name}]"),
                         (lambda msg, t=f"link[{name}].inertial.inertia": note(t, msg))
                         if balance_inertia else None)
             for name, el in _named(root, "link", file)}
    joints = tuple(_joint(name, el, err_at(f"joint[{name}]"), links)
                   for name, el in _named(root, "joint", file))
    return Urdf(name=root.get("name") or Path(path).stem, file=file, links=links, joints=joints,
                text=text, notes=tuple(notes))


def _moments(v) -> str:
    return "[" + ", ".join(f"{float(x):.6g}" for x in v) + "]"


def _physical_inertia(I: np.ndarray, mass: float, com: np.ndarray, e, balance) -> np.ndarray:
    """``I`` (3, 3) about the CoM checked (and projected or repaired) as the inertia of a
    body of ``mass``; ``e(field)(message)`` makes the errors, ``balance(message)`` (or
    None: refuse) reports a repair."""
    eig, V = np.linalg.eigh(I)
    big = float(np.max(np.abs(eig)))
    if mass == 0.0:
        if big == 0.0:
            return I
        if balance is None:
            raise e("inertia")(f"a link of zero mass must have zero inertia, got principal "
                               f"moments {_moments(eig)}; {BALANCE_HINT} (a massless "
                               "link's inertia is then dropped)")
        balance(f"massless link: inertia dropped, principal moments {_moments(eig)} -> "
                "[0, 0, 0] kg m^2")
        return np.zeros((3, 3))
    length = max(float(np.linalg.norm(com)), INERTIA_LENGTH)
    tol = INERTIA_ROUNDOFF * max(big, mass * length * length)
    a, b, c = (float(x) for x in eig)
    if a >= 0.0 and a + b >= c:
        return I
    if a >= -tol and a + b >= c - tol:          # round-off: the nearest physical tensor
        p = np.clip(eig, 0.0, None)
        p[2] = min(p[2], p[0] + p[1])
        return (V * p) @ V.T
    if balance is None or a + b + c < 0.0:
        raise e("inertia")(
            f"not the inertia of a body: principal moments {_moments(eig)} kg m^2 must be "
            f">= 0 and satisfy the triangle inequality A + B >= C"
            + (f"; {BALANCE_HINT}" if a + b + c >= 0.0 else ""))
    mean = (a + b + c) / 3.0
    balance(f"balanced (balance_inertia): principal moments {_moments(eig)} -> "
            f"{_moments([mean] * 3)} kg m^2")
    return mean * np.eye(3)


def _link(name: str, el, e, balance=None) -> UrdfLink:
    """The ``<link>`` element ``el``; ``e(field)(message)`` makes its errors; ``balance``
    (a function of a message, or None) repairs non-physical inertias and reports it."""
    inert = el.find("inertial")
    if inert is None:
        return UrdfLink(name, 0.0, np.zeros(3), np.zeros((3, 3)), False)
    Mi = _origin(inert, lambda f: e(f"inertial.{f}"))
    m_el = inert.find("mass")
    if m_el is None:
        raise e("inertial.mass")("missing <mass>")
    mass = float(_floats(m_el.get("value"), 1, None, e("inertial.mass.value"))[0])
    if mass < 0.0:
        raise e("inertial.mass.value")(f"expected a mass >= 0, got {mass!r}")
    i_el = inert.find("inertia")
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    if i_el is None:
        vals = dict.fromkeys(keys, 0.0)
    else:
        vals = {k: float(_floats(i_el.get(k), 1, (0.0,), e(f"inertial.inertia.{k}"))[0])
                for k in keys}
    I = np.array([[vals["ixx"], vals["ixy"], vals["ixz"]],
                  [vals["ixy"], vals["iyy"], vals["iyz"]],
                  [vals["ixz"], vals["iyz"], vals["izz"]]])
    I = _physical_inertia(I, mass, Mi[:3, 3], lambda f: e(f"inertial.{f}"), balance)
    R = Mi[:3, :3]
    return UrdfLink(name, mass, Mi[:3, 3].copy(), R @ I @ R.T, True)


def _joint(name: str, el, e, links) -> UrdfJoint:
    """The ``<joint>`` element ``el`` between two of ``links``."""
    jtype = el.get("type")
    if jtype is None:
        raise e("type")("missing attribute type")
    ends = {}
    for tag in ("parent", "child"):
        sub = el.find(tag)
        link = sub.get("link") if sub is not None else None
        if not link:
            raise e(tag)(f"missing <{tag} link=...>")
        if link not in links:
            raise e(tag)(f"unknown link {link!r}{_hint(link, links)}")
        ends[tag] = link
    origin = _origin(el, e)
    ax = el.find("axis")
    axis = _floats(ax.get("xyz") if ax is not None else None, 3, (1.0, 0.0, 0.0),
                   e("axis.xyz"))
    norm = float(np.linalg.norm(axis))
    if jtype in MOVING_TYPES and norm < 1e-12:
        raise e("axis.xyz")("the axis of a moving joint must be a non-zero vector")
    axis = axis / norm if norm > 0 else axis
    lim = el.find("limit")
    limits = velocity = None
    if lim is not None and jtype in ("revolute", "prismatic"):
        lo = float(_floats(lim.get("lower"), 1, (0.0,), e("limit.lower"))[0])
        hi = float(_floats(lim.get("upper"), 1, (0.0,), e("limit.upper"))[0])
        if lo < hi:
            limits = (lo, hi)
        elif lo > hi:
            raise e("limit")(f"lower {lo} > upper {hi}")
    if lim is not None and lim.get("velocity") is not None:
        v = float(_floats(lim.get("velocity"), 1, None, e("limit.velocity"))[0])
        velocity = v if v > 0.0 else None
    return UrdfJoint(name=name, type=jtype, parent=ends["parent"], child=ends["child"],
                     origin=origin, axis=axis, limits=limits, velocity=velocity,
                     mimic=_mimic(el.find("mimic"), e))


def _mimic(el, e) -> tuple[str, float, float] | None:
    if el is None:
        return None
    master = el.get("joint")
    if not master:
        raise e("mimic.joint")("missing attribute joint")
    mult = float(_floats(el.get("multiplier"), 1, (1.0,), e("mimic.multiplier"))[0])
    off = float(_floats(el.get("offset"), 1, (0.0,), e("mimic.offset"))[0])
    return master, mult, off


# --------------------------------------------------------------------------- SRDF
def srdf_group_state(path: str | Path, name: str) -> dict[str, float]:
    """The joint angles ``{joint: value}`` [rad] of the ``<group_state name=NAME>`` of an
    SRDF file (e.g. example-robot-data's ``half_sitting``). Entries of several values
    (a free-flyer ``root_joint``) are left out.

    Raises
    ------
    ProblemError
        Naming the SRDF file: malformed XML, no such group state (the known ones listed),
        a malformed value.
    """
    file, text, root = _read_xml(path)
    states = {el.get("name"): el for el in root.findall("group_state")}
    if name not in states:
        known = ", ".join(repr(k) for k in states if k) or "none"
        raise ProblemError(f"no group_state named {name!r}{_hint(name, list(states))} "
                           f"(group states: {known})", file=file, table="group_state")
    out: dict[str, float] = {}
    for i, el in enumerate(states[name].findall("joint")):
        jname = el.get("name")
        where = f"group_state[{name}].joint[{jname or i + 1}]"
        if not jname:
            raise ProblemError("missing attribute name", file=file, table=where)
        parts = (el.get("value") or "").split()
        if len(parts) != 1:
            continue                    # a multi-dof joint (the free flyer): not a URDF angle
        err = lambda msg: ProblemError(msg, file=file, table=where, field="value")  # noqa: E731
        out[jname] = float(_floats(parts[0], 1, None, err)[0])
    return out
