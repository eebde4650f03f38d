"""Readers of the fields a robot file and a URDF robot share: the foot, limits, motors,
inertias and one joint (with its ``[joints.NAME]`` override), each from a checked table
(:class:`~flexitraj.description.tables.Table`) to a dataclass of
:mod:`~flexitraj.description.types`. Used by :mod:`~flexitraj.description.validate`
and :mod:`~flexitraj.description.urdf_robot`."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from flexitraj.description.types import (DH,
    JOINT_TYPES, PLATFORM_JOINT_NAMES, Foot, Joint, Limits, Motor)
from flexitraj.description.tables import _frozen_array
from flexitraj.errors import ProblemError
from flexitraj.description.tables import (_Table, _hint, _identifier)




def rot_rpy(r: float, p: float, y: float) -> np.ndarray:
    """R = Rz(y) Ry(p) Rx(r): roll-pitch-yaw about fixed axes X, then Y, then Z."""
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def _foot(t: _Table | None) -> Foot:
    """The ``[robot.foot]`` rectangle (default: centre (0, 0), size 0.30 x 0.15 m)."""
    if t is None:
        return Foot(center=_frozen_array([0.0, 0.0]), size=_frozen_array([0.30, 0.15]))
    center = t.vec("center", 2, default=[0.0, 0.0])
    size = t.vec("size", 2, default=[0.30, 0.15])
    if np.any(size <= 0.0):
        raise t.err("size", f"expected a positive foot size, got {size.tolist()}")
    t.finish()
    return Foot(center=center, size=size)


def _limits(t: _Table | None) -> Limits:
    if t is None:
        return Limits()
    out = {}
    for key in ("q", "dq", "u"):
        v = t.vec(key, 2, default=None)
        if v is not None:
            if not v[0] < v[1]:
                raise t.err(key, f"expected [lo, hi] with lo < hi, got {v.tolist()}")
            out[key] = (float(v[0]), float(v[1]))
    t.finish()
    return Limits(**out)


def _motor(t: _Table | None, default: Motor) -> Motor:
    if t is None:
        return default
    m = Motor(I=t.num("I", default.I, lo=0.0, lo_open=True),
              B=t.num("B", default.B, lo=0.0),
              S=t.num("S", default.S, lo=0.0, lo_open=True))
    t.finish()
    return m


def _inertia(t: _Table, mass: float) -> np.ndarray:
    v = t.vec("inertia", 6, default=[0.0] * 6)
    ixx, iyy, izz, ixy, ixz, iyz = v
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    eig = np.linalg.eigvalsh(inertia)
    scale = max(1e-12, float(np.max(np.abs(eig))))
    if mass == 0.0:
        if np.any(np.abs(v) > 0):
            raise t.err("inertia", "a massless link must have zero inertia")
        return _frozen_array(inertia)
    if eig[0] <= 1e-12 * scale:
        raise t.err("inertia", f"expected a positive definite inertia, eigenvalues {[round(float(e), 12) for e in eig]}")
    a, b, c = eig
    if a + b < c * (1 - 1e-9):
        raise t.err("inertia", "principal moments violate the triangle inequality "
                    f"({a:.6g} + {b:.6g} < {c:.6g}): not a physical body")
    return _frozen_array(inertia)


def _path_base(name: str | None) -> str | None:
    """``"q[1]"`` -> ``"q"`` (the element of a list field belongs to the field)."""
    return name.split("[", 1)[0] if name else name


@dataclass(frozen=True)
class _JointOverride:
    """Which fields of one joint a problem's ``[joints.NAME]`` table overrides.

    ``fields`` maps a joint field to ``None`` (the value was replaced) or to the
    keys merged into the robot's own table (``motor``, ``limits``).
    """

    file: str
    name: str
    fields: Mapping[str, frozenset | None]

    def covers(self, path: str) -> bool:
        """Whether the problem file set ``path`` (``"stiffness"``, ``"limits.q"``)."""
        top, _, sub = path.partition(".")
        if top not in self.fields:
            return False
        keys = self.fields[top]
        return keys is None or (bool(sub) and sub in keys)

    def blame(self, exc: ProblemError, joint_table: str, also: Sequence[str] = ()) -> ProblemError:
        """``exc`` moved to the problem file, table ``joints.NAME``, if it concerns an
        overridden field (or one of ``also``, the other fields of a cross-field check)."""
        table = exc.table or ""
        if table == joint_table:
            rest, path = "", _path_base(exc.field) or ""
        elif table.startswith(joint_table + "."):
            rest = table[len(joint_table) + 1:]
            path = rest if exc.field is None else f"{rest}.{_path_base(exc.field)}"
        else:
            return exc
        if not (self.covers(path) or any(self.covers(a) for a in also)):
            return exc
        where = f"joints.{self.name}" + (f".{rest}" if rest else "")
        return ProblemError(exc.reason, file=self.file, table=where, field=exc.field)


#: why an AE joint without damping is accepted by the model but not by an elastic reference
UNDAMPED_REASON = ("an elastic reference needs damping > 0 on every AE joint (its motor side "
                   "integrates Bxi dxi + C xi = -P°), got {damping}; the model, a rigid "
                   "reference and the simulation accept an undamped spring")


def _joint(t: _Table, default_motor: Motor, override: _JointOverride | None = None,
           notes: list | None = None) -> Joint:
    """Validate one ``[[robot.joints]]`` table (already merged with its override).

    Errors in fields that ``override`` says come from the problem's
    ``[joints.NAME]`` table are reported there; the others in the robot file.
    ``notes`` (a list) receives ``("undamped", name, error)`` for an AE joint without
    damping (an error only for an elastic reference) and ``("unused", name, error)`` for a
    stiffness or
    damping that ``override`` gives to a rigid (AR, LR) joint (a warning), both located
    like the errors.
    """
    def fail(exc: ProblemError, also: Sequence[str] = ()) -> ProblemError:
        return exc if override is None else override.blame(exc, t.name, also)

    try:
        name = _identifier(t, "name")
        if name in PLATFORM_JOINT_NAMES:
            raise t.err("name", f"{name!r} is reserved for a platform's coordinate "
                                "([platform]; the MJCF's platform joints)")
        parent = t.str("parent")
        jtype = t.str("type", choices=JOINT_TYPES)
        # the joint turns about its frame's z axis, or slides along it [m]
        prismatic = t.str("motion", "revolute", choices=("revolute", "prismatic")) == "prismatic"
        dh_t = t.sub("dh")
        if dh_t is None:
            dh = DH()
        else:
            dh = DH(alpha=dh_t.num("alpha", 0.0), l=dh_t.num("l", 0.0),
                    d=dh_t.num("d", 0.0), theta0=dh_t.num("theta0", 0.0))
            dh_t.finish()
        o_t = t.sub("origin")
        origin = np.eye(4)
        if o_t is not None:
            xyz = o_t.vec("xyz", 3, default=[0.0, 0.0, 0.0])
            rpy = o_t.vec("rpy", 3, default=[0.0, 0.0, 0.0])
            o_t.finish()
            origin[:3, :3] = rot_rpy(*rpy)
            origin[:3, 3] = xyz
        stiffness = t.num("stiffness", None, lo=0.0)
        damping = t.num("damping", 0.0, lo=0.0)
        q_locked = t.num("q_locked", 0.0)
        motor = _motor(t.sub("motor"), default_motor)
        limits = _limits(t.sub("limits"))
        mass = t.num("mass", 0.0, lo=0.0)
        com = t.vec("com", 3, default=[0.0, 0.0, 0.0])
        inertia = _inertia(t, mass)
        t.finish()
    except ProblemError as exc:
        raise fail(exc) from None
    if jtype in ("AE", "LE"):
        if stiffness is None:
            raise fail(t.err("stiffness", f"an {jtype} joint needs a stiffness (N m/rad)"),
                       also=("type",))
        if stiffness <= 0.0:
            raise fail(t.err("stiffness", f"an {jtype} joint needs a positive stiffness, "
                                          f"got {stiffness!r}"), also=("type",))
    if notes is not None and jtype == "AE" and not damping > 0.0:
        given = repr(damping) if t.has("damping") else "none (0 by default)"
        notes.append(("undamped", name, fail(t.err("damping", UNDAMPED_REASON.format(
            damping=given)), also=("type",))))
    if notes is not None and override is not None and jtype in ("AR", "LR"):
        for key in ("stiffness", "damping"):
            if override.covers(key):
                notes.append(("unused", name, override.blame(t.err(
                    key, f"unused: {name!r} is an {jtype} (rigid) joint, which has no spring "
                         "(make it AE or LE to use it)"), t.name)))
    if limits.q is not None and jtype == "LR" and not (limits.q[0] <= q_locked <= limits.q[1]):
        raise fail(t.err("q_locked", f"locked angle {q_locked} outside limits.q {list(limits.q)}"),
                   also=("type", "limits.q"))
    return Joint(name=name, parent=parent, type=jtype, dh=dh, origin=_frozen_array(origin),
                 stiffness=float(stiffness or 0.0), damping=damping, q_locked=q_locked,
                 motor=motor, limits=limits, mass=mass, com=com, inertia=inertia,
                 prismatic=prismatic)


def read_points(pts, t: _Table, table: str, where: str, known) -> list[tuple[str, str, np.ndarray]]:
    """The ``[[robot.points]]`` tables as ``(name, place, xyz)``: a unique identifier, the
    ``where`` field (``"joint"`` in a robot file, ``"link"`` for a URDF robot) naming one
    of ``known`` (or ``"ground"`` for a joint), and ``xyz`` (3,) [m] (default 0)."""
    if not isinstance(pts, list):
        raise t.err("points", f"expected an array of tables {{name, {where}, xyz}}")
    out, seen = [], set()
    for i, pd in enumerate(pts):
        pt = _Table(pd, t.file, f"{table}.points[{i}]")
        name = _identifier(pt, "name")
        place = pt.str(where)
        xyz = pt.vec("xyz", 3, default=[0.0, 0.0, 0.0])
        pt.finish()
        if place not in known and not (where == "joint" and place == "ground"):
            raise pt.err(where, f"point on an unknown {where} {place!r}{_hint(place, sorted(known))}")
        if name in seen:
            raise pt.err("name", f"duplicate point name {name!r}")
        seen.add(name)
        out.append((name, place, xyz))
    return out
