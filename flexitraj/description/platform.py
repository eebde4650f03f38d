"""The ``[platform]`` table of a problem file -> :class:`~flexitraj.description.types.Platform`.

::

    [platform]
    kind = "prescribed"          # "fixed" (default) or "prescribed"
    reference = "aware"          # or "blind": planned as if the floor were fixed
    pivot = [0.0, 0.0, -1.5]     # m, platform frame: the point the rotations turn about
    heave = { amplitude = 0.03, frequency = 0.3 }            # m, Hz (phase 0 rad)
    roll = [{ amplitude = 0.05, frequency = 0.25, phase = 0.0 },
            { amplitude = 0.01, frequency = 0.6 }]          # rad: a sum of sines
    # or, instead of sines: samples = "deck.csv"  (columns t, surge, ..., yaw; s, m, rad)

Every error names the file, the table and the field (exit 2 on the command line).
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from flexitraj.description.tables import _Table, _frozen_array
from flexitraj.description.types import (PLATFORM_AXES, PLATFORM_KINDS, PLATFORM_REFERENCES,
    Platform, Sine)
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
