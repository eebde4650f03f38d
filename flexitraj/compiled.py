"""Compile casadi SX functions to C once; cache the shared library on disk.

Used for the optimizer's per-point derivative functions and the simulator's
closed-loop step. The library is keyed by a hash of the generated C source, the
compiler, the flags, the CPU (for ``-march=native``) and the casadi version, so a
second run of the same configuration starts at once. Libraries are written
atomically (a half-written one is never loaded).

Cache folder: ``$FLEXITRAJ_CACHE``, else ``$XDG_CACHE_HOME/flexitraj``, else
``~/.cache/flexitraj``. Without a working C compiler (or with
``FLEXITRAJ_NO_COMPILE=1``) callers fall back to casadi's virtual machine.
"""
from __future__ import annotations

import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
import time
import warnings
from pathlib import Path

import casadi as ca

from .caches import LRUCache

FAST_FLAGS = (("-O3", "-march=native", "-fPIC", "-shared"), ("-O2", "-fPIC", "-shared"))
"""Flag sets tried in turn for small, hot functions (the simulator's step)."""
LARGE_FLAGS = (("-O1", "-fPIC", "-shared"),)
"""For large generated functions (Hessians): -O1 compiles several times faster."""

#: loaded libraries by source hash: bounded (flexitraj.caches)
_LIBRARIES: LRUCache = LRUCache(32)


def _compiler() -> str | None:
    cc = os.environ.get("CC")
    if cc and shutil.which(cc):
        return shutil.which(cc)
    for name in ("gcc", "cc", "clang"):
        path = shutil.which(name)
        if path:
            return path
    return None


def cache_dir() -> Path:
    """The folder holding compiled libraries."""
    env = os.environ.get("FLEXITRAJ_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "flexitraj"


def _cpu_id() -> str:
    """A string naming this CPU (for the cache key of ``-march=native`` code)."""
    info = platform.processor() or ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            for line in fh:
                if line.startswith(("model name", "flags", "Features", "CPU part")):
                    info += line
                if line.strip() == "":
                    break
    except OSError:
        pass
    return platform.machine() + hashlib.sha256(info.encode()).hexdigest()[:16]


def compile_functions(functions: list[ca.Function], stem: str, *, flags=FAST_FLAGS,
                      folder: str = "", verbose: bool = False) -> dict[str, ca.Function] | None:
    """Generate C for ``functions``, compile (cached) and load them with ``ca.external``.

    Parameters
    ----------
    functions : list of casadi.Function
        SX functions with distinct names.
    stem : str
        Base name of the generated file.
    flags : sequence of flag tuples
        Tried in turn until one compiles.
    folder : str
        Sub-folder of the cache.
    verbose : bool
        Say when a library is compiled (large ones take tens of seconds, once).

    Returns
    -------
    dict name -> casadi.Function, or None when compiling is disabled or fails
    (a warning says why; the caller uses the functions as they are).
    """
    if os.environ.get("FLEXITRAJ_NO_COMPILE"):
        return None
    cc = _compiler()
    if cc is None:
        warnings.warn("no C compiler found (gcc, cc, clang or $CC): generated functions run "
                      "in casadi's virtual machine (several times slower)", RuntimeWarning,
                      stacklevel=2)
        return None
    cg = ca.CodeGenerator(f"{stem}.c", {"with_header": False})
    for f in functions:
        cg.add(f)
    src = cg.dump()
    where = cache_dir() / folder if folder else cache_dir()
    errors = []
    for fl in flags:
        key = hashlib.sha256("\n".join([src, cc, " ".join(fl), _cpu_id(),
                                        ca.__version__]).encode()).hexdigest()[:24]
        if key in _LIBRARIES:
            return _LIBRARIES[key]
        lib = where / f"{stem}_{key}.so"
        if not lib.exists():
            t0 = time.perf_counter()
            if verbose:
                print(f"compiling {stem} to C (once; cached in {where})", flush=True)
            try:
                where.mkdir(parents=True, exist_ok=True)
                with tempfile.TemporaryDirectory(dir=where) as tmp:
                    c_file = Path(tmp) / f"{stem}.c"
                    c_file.write_text(src)
                    out = Path(tmp) / "lib.so"
                    subprocess.run([cc, *fl, str(c_file), "-o", str(out), "-lm"],
                                   check=True, capture_output=True, timeout=1200)
                    os.replace(out, lib)          # atomic: never a half-written library
            except (OSError, subprocess.SubprocessError) as exc:
                errors.append(f"{' '.join(fl)}: {exc}")
                continue
            if verbose:
                print(f"compiled in {time.perf_counter() - t0:.1f} s", flush=True)
        try:
            funcs = {f.name(): ca.external(f.name(), str(lib)) for f in functions}
        except RuntimeError as exc:           # e.g. a corrupt cache entry
            errors.append(f"loading {lib}: {exc}")
            continue
        _LIBRARIES[key] = funcs
        return funcs
    warnings.warn("compiling generated functions failed (" + "; ".join(errors) + "); they run "
                  "in casadi's virtual machine instead", RuntimeWarning, stacklevel=2)
    return None
