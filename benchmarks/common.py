"""What every benchmark script shares: the machine it ran on and the best-of timing.

Imported by the scripts as ``benchmarks.common`` (each puts the repository root on
``sys.path`` first).
"""
from __future__ import annotations

import os
import platform
import time
from pathlib import Path
from typing import Any, Callable


def cpu_name() -> str:
    """The CPU's model name (``/proc/cpuinfo``; elsewhere ``platform.processor()``)."""
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8").splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "?"


def load_average(digits: int = 1) -> str:
    """The 1, 5 and 15 minute load averages, e.g. ``"0.5 0.7 1.3"`` (``"?"`` where the
    system has none)."""
    try:
        return " ".join(f"{x:.{digits}f}" for x in os.getloadavg())
    except OSError:
        return "?"


def wait_for_background(cache, timeout: float = 900.0) -> float:
    """Wait until no background compile (:mod:`flexitraj.common.compiled`) holds a lock in the
    compile cache folder ``cache``; the time waited [s]. SystemExit after ``timeout``."""
    from flexitraj.common.compiled import LOCK_FILE
    t0 = time.perf_counter()
    while any(Path(cache).rglob(LOCK_FILE)):
        if time.perf_counter() - t0 > timeout:
            raise SystemExit("the background compile did not finish")
        time.sleep(0.5)
    return time.perf_counter() - t0


def best_of(fn: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    """``(seconds, result)``: the shortest wall time of ``repeat`` calls of ``fn`` and
    the last call's result."""
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out
