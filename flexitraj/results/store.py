"""The atomic run-folder store: names, pickle-free files, publication by rename.

Owns how a run folder reaches the disk, whatever it holds: the plain folder names
(:func:`run_folder`, :func:`new_run_name`), the JSON of ``meta.json`` (non-finite
numbers as strings), npz/text/PNG writers that fsync, the publication of a hidden
``.<run>.tmp-<pid>`` folder by one rename (or an atomic exchange with ``force``),
:func:`is_complete` and :func:`clean_stale`. It knows nothing of references or
simulations (:mod:`flexitraj.results.schema` does).

Atomicity. Everything is written into a hidden sibling ``.<run>.tmp-<pid>`` and
renamed into place at the end (``meta.json`` is the last file written). A save that
fails or is killed leaves at most that hidden folder (without ``meta.json`` if it was
killed early), never a folder that looks complete; :func:`clean_stale` removes such
leftovers. An existing run folder is not overwritten unless ``force=True``; then it
is swapped atomically with the new one (``renameat2(RENAME_EXCHANGE)`` on Linux;
elsewhere two renames, the old folder being parked as ``.<run>.old-<pid>`` in between).
"""
from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import dataclasses
import datetime as _dt
import hashlib
import json
import math
import os
import re
import secrets
import shutil
import sys
import threading
from pathlib import Path
from typing import Any, Mapping

import numpy as np

FORMAT = "flexitraj-run"
FORMAT_VERSION = 2
"""The newest format read and written: 2, a folder with a walk (``walk.npz``,
``WALK_SCHEMA``); a folder without one is still written as version 1, its format."""

LOCK = threading.Lock()
_COUNTER_LOCK = threading.Lock()
_COUNTER = [0]


class IncompleteRunError(FileNotFoundError):
    """The folder is not a (complete or failed) saved run: no ``meta.json``, or a
    temporary folder left by an interrupted save."""


# =========================================================================== JSON
def jsonable(x: Any) -> Any:
    """Plain JSON data: numpy to Python, non-finite floats to strings."""
    if isinstance(x, Mapping):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, np.generic):
        return jsonable(x.item())
    if isinstance(x, bool) or x is None or isinstance(x, (int, str)):
        return x
    if isinstance(x, float):
        if math.isnan(x):
            return "NaN"
        if math.isinf(x):
            return "Infinity" if x > 0 else "-Infinity"
        return x
    if isinstance(x, Path):
        return str(x)
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return jsonable({f.name: getattr(x, f.name) for f in dataclasses.fields(x)})
    return str(x)


def num(x: Any) -> float | None:
    """Inverse of :func:`jsonable` for one number (``None`` stays ``None``)."""
    if x is None:
        return None
    if isinstance(x, str):
        return {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}.get(x, math.nan)
    return float(x)


_SPECIAL = {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}


def unjson(x: Any) -> Any:
    """Undo :func:`jsonable` on numbers: ``"NaN"``, ``"Infinity"``, ``"-Infinity"``
    become floats again (recursively)."""
    if isinstance(x, dict):
        return {k: unjson(v) for k, v in x.items()}
    if isinstance(x, list):
        return [unjson(v) for v in x]
    if isinstance(x, str) and x in _SPECIAL:
        return _SPECIAL[x]
    return x


def dumps(data: Mapping) -> str:
    """``data`` as the JSON text of ``meta.json`` (non-finite numbers as strings, no NaN)."""
    return json.dumps(jsonable(data), indent=1, allow_nan=False, ensure_ascii=False) + "\n"


# =========================================================================== names
SAFE_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.+=-]*$")


def _check_component(name: str, what: str) -> str:
    name = str(name)
    if not SAFE_NAME.match(name) or name in (".", "..") or len(name) > 200:
        raise ValueError(f"{what} must be a plain folder name (letters, digits, _ . + = -, "
                         f"not starting with '.' or '-'), got {name!r}")
    return name


def run_folder(problem_name: str, run_name: str, root: str | os.PathLike = "results") -> Path:
    """``root/<problem_name>/<run_name>`` (both names checked to be plain folder names)."""
    return Path(root) / _check_component(problem_name, "problem name") / \
        _check_component(run_name, "run name")


def new_run_name(prefix: str = "run") -> str:
    """A fresh, unique run name ``<prefix>-YYYYmmdd-HHMMSS-<6 hex>``.

    The timestamp (local time) makes names sort chronologically; the hash of the
    time in ns, the process id, a counter and random bits makes them unique even
    when several are drawn in the same second by several processes.
    """
    prefix = re.sub(r"[^A-Za-z0-9_.+=-]", "_", str(prefix)).lstrip(".-")
    now = _dt.datetime.now()
    with _COUNTER_LOCK:
        _COUNTER[0] += 1
        count = _COUNTER[0]
    h = hashlib.sha1(f"{now.timestamp()!r}-{os.getpid()}-{count}-{secrets.token_hex(8)}"
                     .encode()).hexdigest()[:6]
    stamp = now.strftime("%Y%m%d-%H%M%S")
    return f"{prefix}-{stamp}-{h}" if prefix else f"{stamp}-{h}"


# =========================================================================== files
def str_array(values) -> np.ndarray:
    values = [str(v) for v in values]
    return np.array(values, dtype=f"<U{max([1] + [len(v) for v in values])}")


def _schema_array(schema: Mapping[str, tuple[str, str]], keys) -> np.ndarray:
    rows = [[k, schema.get(k, ("", "extra array"))[0], schema.get(k, ("", "extra array"))[1]]
            for k in keys]
    return str_array(np.ravel(rows)).reshape(-1, 3) if rows else np.zeros((0, 3), "<U1")


def write_npz(path: Path, arrays: Mapping[str, np.ndarray], schema: Mapping) -> None:
    data = {k: np.asarray(v) for k, v in arrays.items() if k != "schema"}
    for k, v in data.items():
        if v.dtype.kind == "O":
            raise TypeError(f"{path.name}: array {k!r} has dtype object (would need pickle)")
    data["schema"] = _schema_array(schema, list(data))
    with open(path, "wb") as fh:
        np.savez(fh, **data)
        fh.flush()
        os.fsync(fh.fileno())


def write_text(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` and fsync it."""
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())


def write_figure(path: Path, fig) -> None:
    if isinstance(fig, (bytes, bytearray)):
        data = bytes(fig)
        with open(path, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    elif isinstance(fig, (str, os.PathLike)):
        shutil.copyfile(fig, path)
    elif hasattr(fig, "savefig"):
        with open(path, "wb") as fh:
            fig.savefig(fh, format="png", dpi=getattr(fig, "dpi", 100))
            fh.flush()
            os.fsync(fh.fileno())
    else:
        raise TypeError(f"figure {path.stem!r}: expected a Figure, PNG bytes or a path, "
                        f"got {type(fig).__name__}")


def fsync_dir(path: Path) -> None:
    """Flush the folder ``path`` itself (its entries) to disk, where the system allows."""
    with contextlib.suppress(OSError, AttributeError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def figure_name(name: str) -> str:
    """A safe PNG file name for a figure key (``"fig07 theta"`` -> ``"fig07_theta.png"``)."""
    stem = re.sub(r"[^A-Za-z0-9_.+=-]", "_", str(name)).lstrip(".-") or "figure"
    return stem if stem.lower().endswith(".png") else stem + ".png"


# =========================================================================== swap
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Atomically exchange two paths (Linux ``renameat2``); False if unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    rc = fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    return rc == 0


def publish(tmp: Path, folder: Path, force: bool) -> None:
    """Move the staged run ``tmp`` into place as ``folder`` by rename: at once if there is
    none, else (``force``) by an atomic exchange where the system has one; FileExistsError
    without ``force``."""
    if not folder.exists():
        try:
            os.rename(tmp, folder)   # fails if someone else published a non-empty folder
            return
        except OSError:
            if not force:
                raise FileExistsError(f"run folder exists: {folder} (use force=True)") from None
    if not force:
        raise FileExistsError(f"run folder exists: {folder} (use force=True to replace it)")
    if _exchange(tmp, folder):
        shutil.rmtree(tmp, ignore_errors=True)   # tmp now holds the old run
        return
    old = folder.parent / f".{folder.name}.old-{os.getpid()}"
    if old.exists():
        shutil.rmtree(old)
    os.rename(folder, old)
    os.rename(tmp, folder)
    shutil.rmtree(old, ignore_errors=True)


# =========================================================================== load
def read_npz(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}



def is_complete(folder: str | os.PathLike) -> bool:
    """Whether ``folder`` is a complete run: visible name, ``meta.json`` with
    ``"status": "complete"``, no ``FAILED`` marker."""
    folder = Path(folder)
    if folder.name.startswith(".") or (folder / "FAILED").exists():
        return False
    try:
        meta = json.loads((folder / "meta.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return meta.get("format") == FORMAT and meta.get("status") == "complete"


def clean_stale(parent: str | os.PathLike) -> list[Path]:
    """Tidy up after interrupted saves in ``parent`` whose process is no longer alive.

    ``.<run>.tmp-<pid>`` folders (unfinished writes) are removed. A
    ``.<run>.old-<pid>`` folder (a replaced run parked during a non-atomic
    ``force=True`` swap) is renamed back to ``<run>`` when that folder is missing,
    else removed. Returns the paths removed or restored."""
    removed = []
    parent = Path(parent)
    if not parent.is_dir():
        return removed
    for p in parent.iterdir():
        m = re.match(r"^\..*\.(tmp|old)-(\d+)$", p.name)
        if not m or not p.is_dir():
            continue
        pid = int(m.group(2))
        if pid == os.getpid():
            continue
        try:
            os.kill(pid, 0)
            alive = True
        except ProcessLookupError:
            alive = False
        except PermissionError:
            alive = True
        if alive:
            continue
        target = parent / re.sub(r"\.(tmp|old)-\d+$", "", p.name)[1:]
        if m.group(1) == "old" and not target.exists():
            os.rename(p, target)
        else:
            shutil.rmtree(p, ignore_errors=True)
        removed.append(p)
    return removed
