"""The ``[platform]`` table of a problem file -> :class:`~flexitraj.description.types.Platform`.

::

    [platform]
    kind = "prescribed"          # "fixed" (default), "prescribed" or "elastic"
    reference = "aware"          # or "blind": planned as if the floor were fixed
    pivot = [0.0, 0.0, -1.5]     # m, platform frame: the point the rotations turn about
    heave = { amplitude = 0.03, frequency = 0.3 }            # m, Hz (phase 0 rad)
    roll = [{ amplitude = 0.05, frequency = 0.25, phase = 0.0 },
            { amplitude = 0.01, frequency = 0.6 }]          # rad: a sum of sines
    # or, instead of sines: samples = "deck.csv"  (columns t, surge, ..., yaw; s, m, rad)

    [platform]                   # a deck on springs, moved by the robot
    kind = "elastic"
    mass = 60.0                  # kg
    inertia = [5.0, 5.0, 9.0]    # kg m², principal moments about the com, deck axes
    com = [0.0, 0.0, -0.05]      # m, deck frame (default: the pivot)
    pivot = [0.0, 0.0, -0.05]    # m: where the roll and pitch springs turn the deck
    heave = { stiffness = 2.0e5, damping = 2.0e3 }   # N/m, N s/m
    roll = { stiffness = 4.0e4, damping = 300.0 }    # N m/rad, N m s/rad

Every error names the file, the table and the field (exit 2 on the command line).
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from flexitraj.description.tables import _Table, _frozen_array
from flexitraj.description.types import (DEFAULT_MOTOR, DH, PLATFORM_AXES, PLATFORM_KINDS,
    PLATFORM_REFERENCES, Joint, Limits, Motor, Platform, Robot, Sine)
from flexitraj.errors import ProblemError

#: the most samples a platform CSV may hold
MAX_SAMPLES = 1_000_000


def read_platform(table: _Table | None, folder: Path, duration: float | None) -> Platform:
    """The platform of a problem file.

    Parameters
    ----------
    table : _Table or None
        The ``[platform]`` table (``None``: the fixed floor).
    folder : Path
        The problem file's folder (a ``samples`` path is relative to it).
    duration : float or None
        The task's duration [s]: samples must cover ``[0, duration]``.

    Returns
    -------
    Platform

    Raises
    ------
    ProblemError
        A bad field (unknown axis, a negative frequency, a CSV that cannot be read,
        is not increasing in time or does not cover the task).
    """
    if table is None:
        return Platform()
    kind = table.str("kind", "fixed", choices=PLATFORM_KINDS)
    reference = table.str("reference", "aware", choices=PLATFORM_REFERENCES)
    pivot = table.vec("pivot", 3, default=[0.0, 0.0, 0.0])
    if kind == "elastic":
        return _elastic(table, reference, pivot)
    sines = []
    for axis in PLATFORM_AXES:
        if not table.has(axis):
            continue
        sines.append((axis, _sines(table, axis)))
    samples, samples_file = None, ""
    if table.has("samples"):
        name = table.str("samples")
        if sines:
            raise table.err("samples", f"give either samples or sines, not both (sines on "
                                       f"{', '.join(a for a, _ in sines)})")
        samples_file = str(folder / name)
        samples = read_samples(samples_file, duration)
    table.finish()
    if kind == "fixed" and (sines or samples is not None):
        raise table.err("kind", 'a motion is given, but kind = "fixed" (use kind = "prescribed")')
    if kind == "prescribed" and not sines and samples is None:
        raise table.err("kind", 'kind = "prescribed" needs a motion: sines on '
                                f"{', '.join(PLATFORM_AXES)}, or samples = \"FILE.csv\"")
    return Platform(kind=kind, sines=tuple(sines), samples=samples, samples_file=samples_file,
                    pivot=pivot, reference=reference)


def _elastic(table: _Table, reference: str, pivot) -> Platform:
    """``kind = "elastic"``: the deck's body and its springs, one table
    ``{stiffness, damping}`` per sprung coordinate."""
    mass = table.num("mass", lo=0.0, lo_open=True)
    com = table.vec("com", 3, default=list(pivot))
    moments = table.vec("inertia", 3, lo=0.0)
    springs = []
    for axis in PLATFORM_AXES:
        if not table.has(axis):
            continue
        raw = table.raw(axis)
        if not isinstance(raw, dict):
            raise table.err(axis, "expected a table {stiffness, damping} (kind = \"elastic\": "
                                  f"a spring, not a motion), got {type(raw).__name__}")
        t = _Table(raw, table.file, f"{table.name}.{axis}")
        k = t.num("stiffness", lo=0.0, lo_open=True)
        c = t.num("damping", 0.0, lo=0.0)
        t.finish()
        springs.append((axis, k, c))
    if table.has("samples"):
        raise table.err("samples", 'kind = "elastic": the deck moves with the robot, not by '
                                   'samples (use kind = "prescribed")')
    table.finish()
    if not springs:
        raise table.err("kind", 'kind = "elastic" needs at least one spring: '
                                f"{{stiffness, damping}} on one of {', '.join(PLATFORM_AXES)}")
    a, b, c = sorted(moments)
    if a == 0.0 or a + b < c * (1 - 1e-9):
        raise table.err("inertia", "expected three positive principal moments [kg m²] that "
                                   "satisfy the triangle inequality")
    return Platform(kind="elastic", pivot=pivot, reference=reference, mass=mass, com=com,
                    inertia=_frozen_array(np.diag(moments)), springs=tuple(springs))


def _sines(table: _Table, axis: str) -> tuple[Sine, ...]:
    raw = table.raw(axis)
    items = raw if isinstance(raw, list) else [raw]
    if not items:
        raise table.err(axis, "expected a table {amplitude, frequency[, phase]} or a list of them")
    out = []
    for i, item in enumerate(items):
        field = axis if not isinstance(raw, list) else f"{axis}[{i}]"
        if not isinstance(item, dict):
            raise table.err(field, "expected a table {amplitude, frequency[, phase]}, got "
                                   f"{type(item).__name__}")
        t = _Table(item, table.file, f"{table.name}.{field}")
        out.append(Sine(amplitude=t.num("amplitude"), frequency=t.num("frequency", lo=0.0),
                        phase=t.num("phase", 0.0)))
        t.finish()
    return tuple(out)


def read_samples(path: str, duration: float | None) -> np.ndarray:
    """The samples (m, 7) ``t, surge, sway, heave, roll, pitch, yaw`` of a platform CSV.

    The first row names the columns: ``t`` and any of :data:`PLATFORM_AXES` (a missing
    one is 0). At least 4 rows, ``t`` strictly increasing, every value finite.
    """
    p = Path(path)
    try:
        with open(p, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise ProblemError(f"cannot read: {exc.strerror or exc}", file=str(p),
                           field="samples") from None
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if not rows:
        raise ProblemError("empty file (expected a header t, surge, ..., yaw and rows)",
                           file=str(p), field="samples")
    head = [c.strip() for c in rows[0]]
    bad = [c for c in head if c != "t" and c not in PLATFORM_AXES]
    if "t" not in head or bad or len(set(head)) != len(head):
        raise ProblemError(f"header {','.join(head)!r}: expected t and any of "
                           f"{', '.join(PLATFORM_AXES)}, each once", file=str(p),
                           field="samples")
    body = rows[1:]
    if len(body) < 4 or len(body) > MAX_SAMPLES:
        raise ProblemError(f"{len(body)} rows: expected 4 to {MAX_SAMPLES}", file=str(p),
                           field="samples")
    out = np.zeros((len(body), 1 + len(PLATFORM_AXES)))
    cols = [0 if c == "t" else 1 + PLATFORM_AXES.index(c) for c in head]
    for i, r in enumerate(body):
        if len(r) != len(head):
            raise ProblemError(f"row {i + 2}: {len(r)} values, expected {len(head)}",
                               file=str(p), field="samples")
        for c, v in zip(cols, r):
            try:
                x = float(v)
            except ValueError:
                x = math.nan
            if not math.isfinite(x):
                raise ProblemError(f"row {i + 2}: {v.strip()!r} is not a finite number",
                                   file=str(p), field="samples")
            out[i, c] = x
    t = out[:, 0]
    if np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0))
        raise ProblemError(f"row {k + 3}: t = {t[k + 1]:g} s does not increase", file=str(p),
                           field="samples")
    if duration is not None and (t[0] > 0.0 or t[-1] < duration):
        raise ProblemError(f"the samples cover t = {t[0]:g} … {t[-1]:g} s, the task "
                           f"0 … {duration:g} s", file=str(p), field="samples")
    return _frozen_array(out)


def support_joint(axis: str, *, stiffness: float, damping: float, pivot, mass: float = 0.0,
                  com=(0.0, 0.0, 0.0), inertia=None, motor=None, limits=None) -> Joint:
    """The LE joint of one sprung deck coordinate ``platform_<axis>``."""
    origin = np.eye(4)
    origin[:3, 3] = np.asarray(pivot, float)
    return Joint(name=f"platform_{axis}", parent="ground", type="LE", dh=DH(),
                 origin=_frozen_array(origin), stiffness=float(stiffness),
                 damping=float(damping), q_locked=0.0,
                 motor=motor or Motor(**DEFAULT_MOTOR), limits=limits or Limits(),
                 mass=float(mass), com=_frozen_array(np.asarray(com, float)),
                 inertia=_frozen_array(np.zeros((3, 3)) if inertia is None
                                       else np.asarray(inertia, float)),
                 support=axis)


def with_support(robot: Robot, platform) -> Robot:
    """``robot`` standing on the elastic ``platform``
    (:class:`~flexitraj.description.types.Platform`, ``kind = "elastic"``): its sprung
    coordinates appended as LE joints ``platform_<axis>`` (:data:`PLATFORM_AXES` order),
    the deck's mass, centre of mass and inertia carried by the first."""
    springs = {a: (k, d) for a, k, d in platform.springs}
    joints = []
    for axis in PLATFORM_AXES:
        if axis not in springs:
            continue
        first = not joints
        joints.append(support_joint(
            axis, stiffness=springs[axis][0], damping=springs[axis][1], pivot=platform.pivot,
            mass=platform.mass if first else 0.0, com=platform.com if first else (0, 0, 0),
            inertia=platform.inertia if first else None))
    return robot.with_joints(tuple(robot.without_support().joints) + tuple(joints))


def deck_body(joints) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """``mass, com (3,), inertia (3, 3), pivot (3,)`` of an elastic deck from its joints
    (``robot.support_joints``): the sum of their links (each given in ``P``; the inertia
    about the deck's centre of mass), and the pivot (their origin's translation)."""
    joints = tuple(joints)
    m = float(sum(j.mass for j in joints))
    com = (sum((j.mass * np.asarray(j.com, float) for j in joints), np.zeros(3)) / m
           if m > 0 else np.zeros(3))
    I = np.zeros((3, 3))
    for j in joints:
        r = np.asarray(j.com, float) - com
        I += np.asarray(j.inertia, float) + j.mass * (r @ r * np.eye(3) - np.outer(r, r))
    pivot = np.asarray(joints[0].origin, float)[:3, 3] if joints else np.zeros(3)
    return m, com, I, pivot
