"""Provenance of a saved run: software versions and the copy of the problem.

Owns what ``meta.json`` records about where a run came from: the versions of
flexitraj, casadi, IPOPT, numpy and Python (:func:`versions`), the problem record
(name, file, hash, the problem and robot file texts, the overrides) and the
re-loading of a :class:`flexitraj.Problem` from that copy
(:func:`problem_from_record`).
"""
from __future__ import annotations

import contextlib
import glob
import platform
import re
import tempfile
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

from flexitraj.results.store import SAFE_NAME

# =========================================================================== versions
_IPOPT_VERSION: list[str] = []


def ipopt_version() -> str:
    """Version of the IPOPT bundled with casadi, e.g. ``"3.14.19"``.

    casadi exposes none through its API: read it from the name of the bundled
    shared library (``libipopt.so.3.14.19``) or, failing that, from the banner
    string compiled into it (``"This is Ipopt version 3.14.19"``).
    Returns ``"unknown"`` when neither is found.
    """
    if _IPOPT_VERSION:
        return _IPOPT_VERSION[0]
    version = "unknown"
    try:
        import casadi
        libdir = Path(casadi.__file__).parent
        libs = sorted(glob.glob(str(libdir / "*ipopt*")))
        for lib in libs:
            m = re.search(r"ipopt[^/\\]*?\.(\d+\.\d+\.\d+)", Path(lib).name)
            if m and "casadi" not in Path(lib).name and "sipopt" not in Path(lib).name:
                version = m.group(1)
                break
        if version == "unknown":
            for lib in libs:
                name = Path(lib).name
                if "casadi" in name or "sipopt" in name or not re.search(r"\.(so|dylib|dll)", name):
                    continue
                data = Path(lib).read_bytes()
                m = re.search(rb"Ipopt version (\d+\.\d+\.\d+)", data)
                if m:
                    version = m.group(1).decode()
                    break
    except Exception:   # noqa: BLE001 -- a version string must never break a save
        pass
    _IPOPT_VERSION.append(version)
    return version


def versions() -> dict:
    """Versions of flexitraj, casadi, IPOPT, numpy, Python and the platform."""
    from flexitraj.version import __version__
    try:
        import casadi
        casadi_version = casadi.__version__
    except Exception:   # noqa: BLE001
        casadi_version = "unavailable"
    return {"flexitraj": __version__, "casadi": casadi_version,
            "ipopt": ipopt_version(), "ipopt_linear_solver": "mumps",
            "numpy": np.__version__, "python": platform.python_version(),
            "platform": platform.platform()}


# =========================================================================== problem copy
@dataclass
class SavedProblemRecord:
    """The ``meta["problem"]`` of a loaded run, passed on when re-saving it."""

    record: dict


def _split_problem_text(problem) -> tuple[str, str, str]:
    """``(problem file text, robot file reference, robot file text)``.

    ``Problem.text`` is the problem file's text followed, when the robot is a
    separate file, by a newline and the robot file's text. The split is taken from
    the robot file on disk when it is still the same, else from the first newline
    at which both halves parse as the expected TOML.
    """
    text = problem.text or ""
    try:
        head = tomllib.loads(text)
        if isinstance(head.get("robot"), dict):
            return text, "", ""
    except tomllib.TOMLDecodeError:
        pass
    rfile = getattr(problem.robot, "file", "") or ""
    with contextlib.suppress(OSError, UnicodeDecodeError):
        rtext = Path(rfile).read_text(encoding="utf-8")
        if rtext and text.endswith("\n" + rtext):
            ptext = text[:len(text) - len(rtext) - 1]
            ref = tomllib.loads(ptext).get("robot")
            if isinstance(ref, str):
                return ptext, ref, rtext
    for m in re.finditer("\n", text):
        ptext, rtext = text[:m.start()], text[m.end():]
        try:
            ref = tomllib.loads(ptext).get("robot")
            if isinstance(ref, str) and isinstance(tomllib.loads(rtext).get("robot"), dict):
                return ptext, ref, rtext
        except tomllib.TOMLDecodeError:
            continue
    return text, "", ""


def record_problem(problem) -> dict | None:
    """The copy of a problem that ``meta.json`` keeps (name, file, hash, text, overrides,
    and the problem and robot texts that rebuild it), or None."""
    if problem is None:
        return None
    if isinstance(problem, SavedProblemRecord):
        return problem.record
    ptext, ref, rtext = _split_problem_text(problem)
    return {"name": problem.name, "file": problem.file, "sha256": problem.sha256,
            "text": problem.text, "overrides": [[k, v] for k, v in problem.overrides],
            "description": getattr(problem, "description", ""),
            "problem_text": ptext, "robot_file": ref, "robot_text": rtext}


class _Overrides(Mapping):
    """The saved ``(key, value)`` overrides, in order and with repeats (a Mapping
    whose ``items()`` is the saved list, so that the problem hash is reproduced)."""

    def __init__(self, items):
        self._items = list(items)

    def __getitem__(self, key):
        for k, v in reversed(self._items):
            if k == key:
                return v
        raise KeyError(key)

    def __iter__(self):
        return iter(dict(self._items))

    def __len__(self):
        return len(dict(self._items))

    def items(self):
        return list(self._items)


def problem_from_record(record: Mapping):
    """Re-load the :class:`flexitraj.Problem` of a saved run from its copied text.

    The problem file (and its robot file) are written to a private temporary
    folder with the same relative layout and read back with
    :func:`flexitraj.load_problem` and the saved overrides. Raises ``ValueError``
    when the record cannot be rebuilt (no copy of the text, an absolute robot path,
    or a hash that differs from the saved one).
    """
    from flexitraj.description.validate import load_problem
    if not record or not record.get("problem_text"):
        raise ValueError("the run holds no copy of the problem file")
    name = str(record.get("name") or "problem")
    if not SAFE_NAME.match(name):
        name = "problem"
    ref = record.get("robot_file") or ""
    with tempfile.TemporaryDirectory(prefix="flexitraj-problem-") as tmp:
        tmp = Path(tmp).resolve()
        base = tmp
        if ref:
            rp = Path(ref)
            if rp.is_absolute() or "\0" in ref:
                raise ValueError(f"cannot rebuild a problem whose robot path is absolute: {ref!r}")
            for _ in range(sum(part == ".." for part in rp.parts)):
                base = base / "d"
        base.mkdir(parents=True, exist_ok=True)
        pfile = base / f"{name}.toml"
        pfile.write_text(record["problem_text"], encoding="utf-8")
        if ref:
            rfile = (base / ref).resolve()
            if tmp not in rfile.parents:
                raise ValueError(f"robot path {ref!r} leaves the problem's folder")
            rfile.parent.mkdir(parents=True, exist_ok=True)
            rfile.write_text(record.get("robot_text") or "", encoding="utf-8")
        overrides = _Overrides([(k, v) for k, v in (record.get("overrides") or [])])
        problem = load_problem(pfile, overrides=overrides)
    if record.get("sha256") and problem.sha256 != record["sha256"]:
        raise ValueError("the rebuilt problem's hash differs from the saved one "
                         f"({problem.sha256[:12]} != {record['sha256'][:12]})")
    return problem
