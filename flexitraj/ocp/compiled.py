"""Compile casadi SX functions to C once, cache the shared library on disk.

The per-point functions of an NLP (value, Jacobian, Hessian of the inverse
dynamics and kinematics) are generated as C with casadi's ``CodeGenerator``,
compiled with the system C compiler and loaded with ``casadi.external``. The
library is keyed by a hash of the functions' serialization, the casadi version
and the flags, so a second run of the same configuration starts at once.

Cache folder: ``$FLEXITRAJ_CACHE`` or ``~/.cache/flexitraj``. Without a C
compiler (or with ``FLEXITRAJ_NO_COMPILE=1``) the functions run in casadi's
virtual machine, several times slower, with a warning.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import time
import warnings
from pathlib import Path

import casadi as ca

FLAGS = ("-O1", "-fPIC", "-shared")


def cache_dir() -> Path:
    """The folder holding compiled libraries (created on demand)."""
    root = os.environ.get("FLEXITRAJ_CACHE") or os.path.join(
        os.path.expanduser("~"), ".cache", "flexitraj")
    path = Path(root) / f"casadi-{ca.__version__}"
    path.mkdir(parents=True, exist_ok=True)
    return path


def _compiler() -> str | None:
    for cc in (os.environ.get("CC"), "gcc", "cc", "clang"):
        if cc and shutil.which(cc):
            return cc
    return None


def compile_functions(functions: list, *, enabled: bool = True, verbose: bool = False) -> list:
    """Return compiled equivalents of ``functions`` (same names and signatures).

    Parameters
    ----------
    functions : list of casadi.Function
        SX functions with distinct names.
    enabled : bool
        When False, return the functions unchanged.
    verbose : bool
        Say when a library is compiled (it can take tens of seconds once).
    """
    if not enabled or os.environ.get("FLEXITRAJ_NO_COMPILE"):
        return list(functions)
    cc = _compiler()
    if cc is None:
        warnings.warn("no C compiler found: the optimizer's derivatives run in casadi's "
                      "virtual machine (slower); install gcc to speed it up", stacklevel=2)
        return list(functions)
    h = hashlib.sha256()
    h.update(ca.__version__.encode())
    h.update(" ".join(FLAGS).encode())
    for f in functions:
        h.update(f.name().encode())
        h.update(f.serialize().encode())
    key = h.hexdigest()[:24]
    lib = cache_dir() / f"nodes_{key}.so"
    if not lib.exists():
        t0 = time.perf_counter()
        if verbose:
            print(f"compiling the per-point derivative functions to C (once; cached in {lib.parent})",
                  flush=True)
        with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
            cg = ca.CodeGenerator(f"nodes_{key}.c", {"with_header": False})
            for f in functions:
                cg.add(f)
            cg.generate(tmp + os.sep)
            src = os.path.join(tmp, f"nodes_{key}.c")
            out = os.path.join(tmp, "lib.so")
            try:
                subprocess.run([cc, *FLAGS, src, "-o", out, "-lm"], check=True,
                               capture_output=True, text=True)
            except subprocess.CalledProcessError as exc:
                warnings.warn(f"C compilation failed ({exc.stderr.strip()[:200]}); "
                              "using casadi's virtual machine", stacklevel=2)
                return list(functions)
            os.replace(out, lib)
        if verbose:
            print(f"compiled in {time.perf_counter() - t0:.1f} s", flush=True)
    return [ca.external(f.name(), str(lib)) for f in functions]
