"""Wall time of an 8-case sweep on Dask: 1 worker against 2 workers, in the same run.

    python benchmarks/bench_sweep.py                 # about 2 min on the 2-core machine
    python benchmarks/bench_sweep.py --intervals 25  # the problem's own grid (slower)
    python benchmarks/bench_sweep.py --repeat 2      # 1, 2, then 2, 1 workers again

The sweep: the 13-DOF half step (problems/halfstep13.toml), task.duration in {0.70, 0.75}
x reference.elasticity_estimate in {0.8, 0.9, 1.0, 1.2}, elastic references: 8 cases
needing 2 rigid solves (one per duration; shared by the four estimates), 8 elastic
solves warm-started from them and 8 closed-loop simulations.

First a warm-up run in this process (workers=0, no Dask) fills the on-disk compile cache,
so that neither timed run pays the one-off C compilation; its time is printed too. Then
each timed run starts its own LocalCluster (threads_per_worker=1, processes=True) and
writes a fresh folder; the wall time includes starting the cluster and its worker
processes (shown separately). All runs must give identical metrics.

Each row also gives the cores the sweep obtained (CPU seconds of this process and its
worker processes per wall second) and the cores busy on the whole machine (/proc/stat)
during the run: on a shared machine the speed-up is bounded by the cores left free.
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from benchmarks.common import cpu_name, load_average  # noqa: E402

SWEEP = """
base = "{base}"
description = "bench: task duration x elasticity estimate (elastic references)"
[axes]
"task.duration" = [0.70, 0.75]
"reference.elasticity_estimate" = [0.8, 0.9, 1.0, 1.2]
reference = ["elastic"]
[options]
intervals = {intervals}
"""


def _stat():
    """(busy, total) CPU jiffies of the whole machine, from /proc/stat (None elsewhere)."""
    try:
        v = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except (OSError, ValueError):
        return None
    idle = v[3] + (v[4] if len(v) > 4 else 0)
    return sum(v) - idle, sum(v)


def _own_cpu() -> float:
    """CPU seconds of this process and its reaped children (the worker processes, once
    their cluster is closed)."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--intervals", type=int, default=10, help="collocation intervals [10]")
    ap.add_argument("--repeat", type=int, default=1, help="timed rounds [1]")
    ap.add_argument("--no-warmup", action="store_true", help="skip the in-process warm-up")
    args = ap.parse_args(argv)

    import casadi
    import dask
    import distributed
    import numpy as np

    import flexitraj
    from flexitraj import sweep as sw

    print(f"flexitraj {flexitraj.__version__}, casadi {casadi.__version__}, dask {dask.__version__}, "
          f"distributed {distributed.__version__}, numpy {np.__version__}, "
          f"Python {platform.python_version()}")
    print(f"CPU: {cpu_name()}, {os.cpu_count()} cpus; load average {load_average(2)}")

    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp:
        tmp = Path(tmp)
        f = tmp / "bench.toml"
        f.write_text(SWEEP.format(base=ROOT / "problems" / "halfstep13.toml",
                                  intervals=args.intervals))
        sweep = sw.load_sweep(f)
        print(f"sweep: {len(sweep.cases)} cases, {args.intervals} intervals, "
              f"{len({sw.rigid_key(sw.case_spec(sweep, c)) for c in sweep.cases})} rigid solves")

        runs = []

        def run(workers: int, label: str):
            out = tmp / f"out-{len(runs)}"
            s0, c0, t0 = _stat(), _own_cpu(), time.perf_counter()
            res = sw.run_sweep(sweep, out, workers=workers, progress=False, log=False,
                               figures=False)
            wall = time.perf_counter() - t0
            s1, c1 = _stat(), _own_cpu()
            ncpu = os.cpu_count() or 1
            own = (c1 - c0) / wall                      # cores this sweep obtained
            busy = ((s1[0] - s0[0]) / (s1[1] - s0[1]) * ncpu) if s0 and s1 else float("nan")
            if res.failed or len(res.rows) != len(sweep.cases):
                print(f"  {label}: {len(res.failed)} cases failed: "
                      f"{[(r['status'], r['message']) for r in res.rows if not r['ok']]}")
            cases = sum(r["time_case"] or 0.0 for r in res.rows)
            rig = {r["rigid_key"]: r["time_rigid"] or 0.0 for r in res.rows}
            print(f"  {label:<26s} wall {wall:6.1f} s  (cluster start {res.cluster_time:4.1f} s; "
                  f"in tasks {cases + sum(rig.values()):6.1f} s; cores used by the sweep "
                  f"{own:4.2f}, by everything {busy:4.2f} of {ncpu})")
            runs.append((label, workers, wall, res))
            return wall, own

        if not args.no_warmup:
            print("warm-up (fills the compile cache):")
            run(0, "in-process, no Dask")
        print("timed:")
        walls = {1: [], 2: []}
        for k in range(args.repeat):
            for n in ((1, 2) if k % 2 == 0 else (2, 1)):
                walls[n].append(run(n, f"LocalCluster, {n} worker{'s' if n > 1 else ''}"))

        # same numbers whatever the executor
        ref = {r["case_id"]: r for r in runs[-1][3].rows}
        worst = 0.0
        for _, _, _, res in runs:
            for r in res.rows:
                a, b = r["zmp_error_max"], ref[r["case_id"]]["zmp_error_max"]
                if a is not None and b is not None:
                    worst = max(worst, abs(a - b) / max(abs(b), 1e-300))
        print(f"max relative difference of zmp_error_max between runs: {worst:.1e}")
        (t1, c1), (t2, c2) = min(walls[1]), min(walls[2])
        print(f"speed-up, 2 workers over 1 worker (best wall times): {t1 / t2:.2f}x "
              f"({t1:.1f} s -> {t2:.1f} s); the 2 workers obtained {c2 / c1:.2f}x the cores "
              f"of the 1 ({c1:.2f} -> {c2:.2f})")
    return 0


if __name__ == "__main__":         # (LocalCluster starts worker processes by spawning)
    sys.exit(main())
