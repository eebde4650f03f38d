"""Compile casadi SX functions to C once; cache the shared library on disk.

Used for the optimizer's per-point derivative functions and the simulator's
closed-loop step. The library is keyed by a hash of the generated C source, the
compiler, the flags, the CPU (for ``-march=native``) and the casadi version, so a
second run of the same configuration starts at once, and a library is loaded only
when it was compiled from exactly this source with these flags. Libraries are
written atomically (a half-written one is never loaded).

**Parallel translation units.** Each function is generated into its own C file
(translation unit) and the files are compiled at once, one compiler process per
core, then linked into one library.

**Quick first runs** (large functions, :data:`LARGE_FLAGS`). gcc's time on the
per-point Hessian of a 13-DOF robot grows steeply with the optimization level, its
run time much less (measured on the rigid halfstep13 node functions, 2 cores, see
``benchmarks/bench_compile.py``): -O0 compiles the Hessian about 3x faster than -O1,
the Tiny C Compiler (``tcc``, when installed) some 30x faster, and the solve on either
library is 1.2-2.4x slower than on the -O1 one. So when no optimized library is
cached, the functions are compiled at once by :func:`quick_builds` (tcc, else the C
compiler at -O0; ``FLEXITRAJ_QUICK_CC`` names another) and the caller runs on that
library; when the process exits, the optimized library (:data:`LARGE_FLAGS`) is
compiled by one detached, low-priority background process (``nice``; started at exit
so that it never competes with this process's solves), and the next process that asks
for the same functions loads it instead; a process keeps the build it loaded first (one
build of a function per process: its results do not move at round-off level from one
call to the next). One background compile at a time per cache folder (a lock file), so a
test suite or a sweep never piles them up.
``FLEXITRAJ_QUICK_COMPILE=0`` turns this off (the optimized library is compiled in the
foreground, as for small functions). casadi's virtual machine,
the third option, was measured 2.4-4.8x slower than the -O1 library over a whole
solve (N = 25, 50), slower than a quick build and its solve.

Cache folder: ``$FLEXITRAJ_CACHE``, else ``$XDG_CACHE_HOME/flexitraj``, else
``~/.cache/flexitraj``. Without a working C compiler (or with
``FLEXITRAJ_NO_COMPILE=1``) callers fall back to casadi's virtual machine.
"""
from __future__ import annotations

import atexit
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
import time
import warnings
from collections import deque
from pathlib import Path

import casadi as ca

from flexitraj.common.cache import LRUCache

FAST_FLAGS = (("-O3", "-march=native", "-fPIC", "-shared"), ("-O2", "-fPIC", "-shared"))
"""Flag sets tried in turn for small, hot functions (the simulator's step)."""
LARGE_FLAGS = (("-O1", "-fPIC", "-shared"),)
"""For large generated functions (Hessians): -O1 compiles several times faster than -O2
and runs as fast (measured; ``benchmarks/bench_compile.py``)."""
QUICK_FLAGS = ("-O0", "-fPIC", "-shared")
"""The first library of large functions (with the C compiler), while the optimized one is
compiled in the background (see the module docstring)."""
TCC_FLAGS = ("-fPIC", "-shared")
"""The first library with the Tiny C Compiler, when installed (:func:`quick_builds`)."""

#: loaded libraries by source hash: bounded (flexitraj.common.cache)
_LIBRARIES: LRUCache = LRUCache(32)
#: a background compile holding the lock longer than this [s] is taken as dead
BACKGROUND_STALE = 1800.0
LOCK_FILE = ".background-compile.lock"

#: optimized libraries to compile in the background when this process exits
_PENDING: list[tuple[list, Path, str, tuple]] = []

#: the last calls of :func:`compile_functions` in this process: (stem, flags, seconds,
#: outcome) with outcome "cached" (loaded), "quick" (-O0 now, -O1 deferred), "built",
#: "failed"; and (library, flags, 0.0, "background") for a background build started
COMPILE_LOG: deque = deque(maxlen=256)
_TOTAL = [0.0]


def compile_seconds() -> float:
    """Wall time [s] this process has spent in :func:`compile_functions` (C generation,
    hashing, gcc, loading): the difference over a piece of work is its compile time."""
    return _TOTAL[0]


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


def cores() -> int:
    """The cores this process may run on (its CPU affinity on Linux)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:                 # not on Linux
        return max(1, os.cpu_count() or 1)


def quick_builds(cc: str) -> list[tuple[str, tuple]]:
    """The (compiler, flags) pairs tried in turn for a quick library: ``$FLEXITRAJ_QUICK_CC``
    if set (``tcc`` flags for a compiler named tcc*, else -O0), else the Tiny C Compiler
    when it is on the PATH, then ``cc`` at -O0."""
    out = []
    env = os.environ.get("FLEXITRAJ_QUICK_CC", "").strip()
    first = shutil.which(env) if env else shutil.which("tcc")
    if first:
        out.append((first, TCC_FLAGS if Path(first).name.startswith("tcc") else QUICK_FLAGS))
    if not first or Path(first).name.startswith("tcc"):
        out.append((cc, QUICK_FLAGS))
    return out


def quick_enabled() -> bool:
    """Whether large functions get a quick (-O0) library first (``FLEXITRAJ_QUICK_COMPILE``,
    default on)."""
    return os.environ.get("FLEXITRAJ_QUICK_COMPILE", "1").strip().lower() not in (
        "0", "no", "false", "off")


def generate_sources(functions: list[ca.Function], stem: str) -> list[tuple[str, str]]:
    """One C translation unit per function.

    Returns
    -------
    list of (file name, C source)
        ``{stem}_{function name}.c``; casadi prefixes every internal symbol with the
        file's stem, so the units link into one library without clashes.
    """
    out = []
    for f in functions:
        name = f"{stem}_{f.name()}"
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        cg.add(f)
        out.append((f"{name}.c", cg.dump()))
    return out


def library_key(sources: list[tuple[str, str]], cc: str, flags) -> str:
    """The cache key of a library: a hash of every source, the compiler, the flags, the
    CPU and the casadi version."""
    h = hashlib.sha256()
    for name, src in sources:
        h.update(name.encode() + b"\0" + src.encode() + b"\0")
    h.update("\n".join([cc, " ".join(flags), _cpu_id(), ca.__version__]).encode())
    return h.hexdigest()[:24]


def build_library(sources: list[tuple[str, str]], lib: Path, *, cc: str, flags,
                  jobs: int | None = None) -> float:
    """Compile ``sources`` (one object per unit, ``jobs`` compiler processes at once,
    default one per core), link them into ``lib`` atomically. Returns the wall time [s].

    Raises
    ------
    OSError, subprocess.SubprocessError
        The compiler failed (its message in the exception).
    """
    t0 = time.perf_counter()
    jobs = max(1, int(jobs or cores()))
    compile_flags = [f for f in flags if f != "-shared"]
    lib.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
        objs, pending, running = [], [], []
        for name, src in sources:
            c_file = Path(tmp) / name
            c_file.write_text(src)
            obj = c_file.with_suffix(".o")
            objs.append(obj)
            pending.append([cc, *compile_flags, "-c", str(c_file), "-o", str(obj)])
        deadline = time.monotonic() + 1200
        try:
            while pending or running:
                while pending and len(running) < jobs:
                    cmd = pending.pop(0)
                    running.append((cmd, subprocess.Popen(cmd, stdout=subprocess.DEVNULL,
                                                          stderr=subprocess.PIPE)))
                cmd, proc = running.pop(0)
                _, err = proc.communicate(timeout=max(1.0, deadline - time.monotonic()))
                if proc.returncode:
                    raise subprocess.CalledProcessError(proc.returncode, cmd, stderr=err)
        finally:
            for _, proc in running:
                proc.kill()
                proc.wait()
        out = Path(tmp) / "lib.so"
        subprocess.run([cc, *flags, *map(str, objs), "-o", str(out), "-lm"], check=True,
                       capture_output=True, timeout=600)
        os.replace(out, lib)                  # atomic: never a half-written library
    return time.perf_counter() - t0


#: the background job: compile every unit, link, rename into place; the lock goes last
_BACKGROUND_SCRIPT = r'''
lock="$1"; lib="$2"; tmp="$3"; shift 3
trap 'rm -rf "$tmp"; rm -f "$lock"' EXIT
trap 'exit 1' HUP INT TERM
cd "$tmp" || exit 1
nice -n 19 "$@" -o lib.so -lm && mv -f lib.so "$lib"
'''


def _launch_background(sources, lib: Path, *, cc: str, flags) -> bool:
    """Start one detached, low-priority process that compiles ``lib``; False when another
    background compile holds this cache folder's lock (a later call starts it)."""
    lock = lib.parent / LOCK_FILE
    try:
        if lock.exists() and time.time() - lock.stat().st_mtime > BACKGROUND_STALE:
            lock.unlink()
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return False
    except OSError:
        return False
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(f"{lib.name}\n")
        tmp = Path(tempfile.mkdtemp(dir=lib.parent, prefix=".bg-"))
        for name, src in sources:
            (tmp / name).write_text(src)
        sh = shutil.which("sh") or "/bin/sh"
        nice_ok = shutil.which("nice") is not None
        script = _BACKGROUND_SCRIPT if nice_ok else _BACKGROUND_SCRIPT.replace("nice -n 19 ", "")
        subprocess.Popen([sh, "-c", script, "sh", str(lock), str(lib), str(tmp), cc, *flags,
                          *(name for name, _ in sources)],
                         stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, start_new_session=True, close_fds=True)
    except OSError:
        lock.unlink(missing_ok=True)
        return False
    return True


def launch_pending() -> int:
    """Start the background compile of the first optimized library this process deferred
    (one at a time per cache folder; the others wait for a later process). Called when
    the process exits; returns the number of background compiles started."""
    started = 0
    while _PENDING:
        sources, lib, cc, flags = _PENDING.pop(0)
        if lib.exists() or not lib.parent.is_dir():   # built, or its cache folder is gone
            continue
        if _launch_background(sources, lib, cc=cc, flags=flags):
            COMPILE_LOG.append((lib.name, " ".join(flags), 0.0, "background"))
            started += 1
        break
    _PENDING.clear()
    return started


atexit.register(launch_pending)


def background_pending(folder: str = "") -> bool:
    """Whether a background compile is running for the cache folder ``folder``."""
    where = cache_dir() / folder if folder else cache_dir()
    return (where / LOCK_FILE).exists()


def wait_background(folder: str = "", *, timeout: float = 600.0) -> bool:
    """Wait until no background compile runs in ``folder`` (True) or ``timeout`` [s]
    passed (False)."""
    end = time.monotonic() + timeout
    while background_pending(folder):
        if time.monotonic() > end:
            return False
        time.sleep(0.2)
    return True


def _load(functions, lib: Path, key: str, errors: list) -> dict | None:
    try:
        funcs = {f.name(): ca.external(f.name(), str(lib)) for f in functions}
    except RuntimeError as exc:           # e.g. a corrupt cache entry
        errors.append(f"loading {lib}: {exc}")
        return None
    _LIBRARIES[key] = funcs
    return funcs


def compile_functions(functions: list[ca.Function], stem: str, *, flags=FAST_FLAGS,
                      folder: str = "", verbose: bool = False,
                      quick: bool | None = None) -> dict[str, ca.Function] | None:
    """Generate C for ``functions``, compile (cached) and load them with ``ca.external``.

    Parameters
    ----------
    functions : list of casadi.Function
        SX functions with distinct names.
    stem : str
        Base name of the generated files.
    flags : sequence of flag tuples
        Tried in turn until one compiles.
    folder : str
        Sub-folder of the cache.
    verbose : bool
        Say when a library is compiled.
    quick : bool, optional
        Without an optimized library in the cache, compile a quick one
        (:func:`quick_builds`) now and the optimized one (``flags[0]``) in the background
        (module docstring). Default: for ``flags=LARGE_FLAGS``, unless
        ``FLEXITRAJ_QUICK_COMPILE=0``.

    Returns
    -------
    dict name -> casadi.Function, or None when compiling is disabled or fails
    (a warning says why; the caller uses the functions as they are).
    """
    if os.environ.get("FLEXITRAJ_NO_COMPILE"):
        return None
    t0 = time.perf_counter()
    try:
        funcs, flags_used, outcome = _compile(functions, stem, flags=flags, folder=folder,
                                              verbose=verbose, quick=quick)
    finally:
        spent = time.perf_counter() - t0
        _TOTAL[0] += spent
    COMPILE_LOG.append((stem, " ".join(flags_used), spent, outcome))
    return funcs


def _compile(functions, stem, *, flags, folder, verbose, quick):
    """:func:`compile_functions`: (functions or None, the flags, the outcome)."""
    cc = _compiler()
    if cc is None:
        warnings.warn("no C compiler found (gcc, cc, clang or $CC): generated functions run "
                      "in casadi's virtual machine (several times slower)", RuntimeWarning,
                      stacklevel=3)
        return None, (), "failed"
    if quick is None:
        quick = tuple(map(tuple, flags)) == LARGE_FLAGS
    quick = bool(quick) and quick_enabled()
    sources = generate_sources(functions, stem)
    where = cache_dir() / folder if folder else cache_dir()
    errors: list[str] = []
    # an optimized library compiled from exactly these sources: load it
    keys = [(fl, library_key(sources, cc, fl)) for fl in flags]
    # a build of these sources this process already loaded, quick or optimized, before
    # anything on disk: one process runs one build of a function throughout (an optimized
    # library finished in the background meanwhile is for the next process), so that its
    # results do not change at round-off level from one call to the next
    qbuilds = [(qcc, qflags, library_key(sources, qcc, qflags))
               for qcc, qflags in quick_builds(cc)] if quick else []
    loaded = keys + [((Path(qcc).name, *qflags), qkey) for qcc, qflags, qkey in qbuilds]
    for fl, key in loaded:
        if key in _LIBRARIES:
            return _LIBRARIES[key], fl, "cached"
    unreadable = set()                   # cached files that do not load: built again
    for fl, key in keys:
        lib = where / f"{stem}_{key}.so"
        if lib.exists():
            funcs = _load(functions, lib, key, errors)
            if funcs is not None:
                return funcs, fl, "cached"
            unreadable.add(key)
    if quick:
        for qcc, qflags, qkey in qbuilds:
            qlib = where / f"{stem}_{qkey}.so"
            ok = qlib.exists()
            if not ok:
                if verbose:
                    print(f"compiling {stem} to C with {Path(qcc).name}, quick build (cached "
                          f"in {where}; the optimized build follows in the background)",
                          flush=True)
                try:
                    dt = build_library(sources, qlib, cc=qcc, flags=qflags)
                    ok = True
                    if verbose:
                        print(f"compiled in {dt:.1f} s", flush=True)
                except (OSError, subprocess.SubprocessError) as exc:
                    errors.append(f"{Path(qcc).name} {' '.join(qflags)}: {_reason(exc)}")
            if ok:
                funcs = _load(functions, qlib, qkey, errors)
                if funcs is not None:
                    fl, key = keys[0]
                    if len(_PENDING) < 4:          # bounded: only one starts at exit anyway
                        _PENDING.append((sources, where / f"{stem}_{key}.so", cc, tuple(fl)))
                    return funcs, (Path(qcc).name, *qflags), "quick"
    for fl, key in keys:
        lib = where / f"{stem}_{key}.so"
        if not lib.exists() or key in unreadable:
            if verbose:
                print(f"compiling {stem} to C (once; cached in {where})", flush=True)
            try:
                dt = build_library(sources, lib, cc=cc, flags=fl)
            except (OSError, subprocess.SubprocessError) as exc:
                errors.append(f"{' '.join(fl)}: {_reason(exc)}")
                continue
            if verbose:
                print(f"compiled in {dt:.1f} s", flush=True)
        funcs = _load(functions, lib, key, errors)
        if funcs is not None:
            return funcs, fl, "built"
    warnings.warn("compiling generated functions failed (" + "; ".join(errors) + "); they run "
                  "in casadi's virtual machine instead", RuntimeWarning, stacklevel=3)
    return None, (), "failed"


def _reason(exc: BaseException) -> str:
    err = getattr(exc, "stderr", None)
    if isinstance(err, bytes):
        err = err.decode(errors="replace")
    first = (err or "").strip().splitlines()[:1]
    return f"{exc}" + (f" ({first[0]})" if first else "")
