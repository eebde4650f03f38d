"""Where the time of a solve goes, per shipped problem and against the grid (see
benchmarks/README.md, ``bench_solver.py``).

    python benchmarks/bench_solver.py [--problems halfstep13 talos_halfstep ...]
                                      [--intervals N] [--guesses blend coarse]
                                      [--solvers ipopt fatrop] [--grids 25 50 100 200 400 800]
                                      [--grid-solvers ipopt fatrop] [--max-solve 300]
                                      [--out FILE.json] [--markdown]

Part 1, per problem (every ``problems/*.toml`` with a half-step ``[task]`` by default) at its own
``[transcription] intervals`` (or ``--intervals``): ``synthesize`` the rigid reference
from each initial guess (``[solver] initial_guess``: ``blend``, the rest blend
of the static postures through the mid-swing one; ``coarse``, the same reference on a
quarter of the intervals first), then the elastic one warm-started from it, with each
solver. Per solve: wall time, iterations, time per iteration, and its split between

* the KKT solves (IPOPT: ``PDSystemSolverTotal`` of its timing statistics, which it
  writes to a temporary file; FATROP: its ``compute_sd_time``),
* the function and derivative evaluations (casadi's ``t_wall_nlp_*``),
* the rest of the solver's work (line search, filter, bookkeeping);

with a coarse guess, the coarse solve's iterations and time are reported beside the fine
solve's (``solve_time`` and the time per iteration are the fine solve's).

Part 2, the rigid half step of ``problems/halfstep13.toml`` against the grid (``--grids``):
time per iteration of each solver (``--grid-solvers``), from the coarse guess, and the
ratio to the first solver's on the same grid. A grid whose previous one took longer than
``--max-solve`` seconds is skipped.

Every figure comes from this run on this machine (the header prints it and the load).
"""
from __future__ import annotations

import argparse
import json
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
import flexitraj as ft  # noqa: E402
from benchmarks.common import cpu_name, load_average  # noqa: E402
from flexitraj.errors import SolverError  # noqa: E402
from flexitraj.model.cache import cached_model  # noqa: E402

_WALL = re.compile(r"^\s*(\w+)\.+:\s+[\d.]+ \(sys:\s+[\d.]+ wall:\s+([\d.]+)\)")


def _ipopt_timing(path: Path) -> dict:
    """IPOPT's timing statistics (wall seconds by name) from its output file."""
    out = {}
    if path.exists():
        for line in path.read_text(errors="replace").splitlines():
            m = _WALL.match(line)
            if m:
                out[m.group(1)] = out.get(m.group(1), 0.0) + float(m.group(2))
    return out


def solve(problem, *, kind: str, solver: str, guess: str, warm=None) -> dict:
    """One ``synthesize`` with the timing split; the reference under ``"ref"``."""
    prob = ft.load_problem(problem.file, overrides={**dict(problem.overrides),
                                                    "solver.name": solver,
                                                    "solver.initial_guess": guess})
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "ipopt.txt"
        opts = {"ipopt.print_timing_statistics": "yes", "ipopt.output_file": str(log),
                "ipopt.file_print_level": 3}
        t0 = time.perf_counter()
        try:
            ref = ft.synthesize(prob, reference=kind, warm_start=warm, solver_options=opts)
            status = ref.status
        except SolverError as exc:
            ref, status = exc.result, f"failed: {exc.status}"
        wall = time.perf_counter() - t0
        ip = _ipopt_timing(log)
    st = ref.stats if ref is not None else {}
    tm = dict(st.get("timing", {}))
    if solver == "ipopt" and "PDSystemSolverTotal" in ip:
        # each IPOPT solve rewrites the file: it holds the last (the fine) solve
        tm["linear"] = ip["PDSystemSolverTotal"]
        tm["solver"] = max(tm.get("solver", 0.0) - tm["linear"], 0.0)
    it = int(st.get("iterations", -1))
    row = {"kind": kind, "solver": solver, "guess": guess, "status": status,
           "iterations": it, "solve_time": float(st.get("solve_time", np.nan)),
           "wall": wall, "objective": float(st.get("objective", np.nan)),
           "coarse_iterations": st.get("coarse_iterations"),
           "coarse_solve_time": st.get("coarse_solve_time"),
           "variables": st.get("variables"), "constraints": st.get("constraints"), **{
               f"t_{k}": float(v) for k, v in tm.items()}, "ref": ref}
    row["per_iteration"] = row["solve_time"] / max(it, 1)
    return row


def _fmt(row: dict) -> str:
    c = ""
    if row.get("coarse_iterations") is not None:
        c = f" (+ coarse {row['coarse_iterations']} it, {row['coarse_solve_time']:.1f} s)"
    split = ""
    if "t_functions" in row:
        lin = row.get("t_linear")
        split = (f"; KKT {lin:.2f} s, " if lin is not None else "; ") + \
            f"functions {row['t_functions']:.2f} s, rest {row.get('t_solver', 0.0):.2f} s"
    return (f"{row['kind']:7s} {row['solver']:6s} {row['guess']:6s} {row['status']:>26s} "
            f"{row['iterations']:4d} it {row['solve_time']:7.2f} s "
            f"({1e3 * row['per_iteration']:6.1f} ms/it){c}{split}  J = {row['objective']:.10g}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--problems", nargs="*", default=None)
    ap.add_argument("--intervals", type=int, default=None)
    ap.add_argument("--guesses", nargs="*", default=["blend", "coarse"])
    ap.add_argument("--solvers", nargs="*", default=["ipopt"])
    ap.add_argument("--kinds", nargs="*", default=["rigid", "elastic"])
    ap.add_argument("--grids", nargs="*", type=int, default=[25, 50, 100, 200, 400, 800])
    ap.add_argument("--grid-solvers", nargs="*", default=["ipopt", "fatrop"])
    ap.add_argument("--max-solve", type=float, default=300.0)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--markdown", action="store_true")
    a = ap.parse_args(argv)
    import casadi as ca
    print(f"flexitraj {ft.__version__}, casadi {ca.__version__}, {cpu_name()}, "
          f"load {load_average()}", flush=True)
    names = a.problems
    if names is None:
        # the half steps: a walk is synthesize_walk's (benchmarks/bench_walk.py)
        names = sorted(p.stem for p in (ROOT / "problems").glob("*.toml")
                       if getattr(ft.load_problem(p).task, "kind", None) == "halfstep")
    results = {"problems": {}, "grid": {}}
    for name in names:
        base = ft.load_problem(ROOT / "problems" / f"{name}.toml")
        if a.intervals:
            base = ft.load_problem(base.file, overrides={"transcription.intervals": a.intervals})
        cached_model(base.robot)                      # models built outside the timings
        cached_model(base.robot.rigid())
        N = base.transcription.intervals
        print(f"\n## {name} (N = {N})", flush=True)
        rows = []
        for solver in a.solvers:
            for guess in a.guesses:
                rigid = solve(base, kind="rigid", solver=solver, guess=guess)
                print(_fmt(rigid), flush=True)
                rows.append(rigid)
                if "elastic" in a.kinds and rigid["ref"] is not None and rigid["ref"].success:
                    el = solve(base, kind="elastic", solver=solver, guess=guess,
                               warm=rigid["ref"])
                    print(_fmt(el), flush=True)
                    rows.append(el)
        results["problems"][name] = [{k: v for k, v in r.items() if k != "ref"} for r in rows]
    if a.grids:
        base = ft.load_problem(ROOT / "problems" / "halfstep13.toml")
        print("\n## halfstep13 rigid: time per iteration against N", flush=True)
        last = {s: 0.0 for s in a.grid_solvers}
        for N in a.grids:
            prob = ft.load_problem(base.file, overrides={"transcription.intervals": N})
            line = {}
            for solver in a.grid_solvers:
                if last[solver] > a.max_solve:
                    continue
                r = solve(prob, kind="rigid", solver=solver, guess="coarse")
                last[solver] = r["solve_time"]
                line[solver] = {k: v for k, v in r.items() if k != "ref"}
                print(f"N = {N:4d}: " + _fmt(r), flush=True)
            first = a.grid_solvers[0]
            for solver, r in line.items():
                if solver != first and first in line:
                    ratio = line[first]["per_iteration"] / r["per_iteration"]
                    print(f"         {first}/{solver} time per iteration: {ratio:.2f}", flush=True)
            results["grid"][N] = line
    if a.out:
        a.out.write_text(json.dumps(results, indent=1, default=float) + "\n")
    if a.markdown:
        print("\n| problem | kind | solver | guess | iterations | solve [s] | ms/it | KKT [s] "
              "| functions [s] | rest [s] |\n|---|---|---|---|---:|---:|---:|---:|---:|---:|")
        for name, rows in results["problems"].items():
            for r in rows:
                co = ("" if r.get("coarse_iterations") is None
                      else f" + {r['coarse_iterations']}")
                print(f"| {name} | {r['kind']} | {r['solver']} | {r['guess']} | "
                      f"{r['iterations']}{co} | {r['solve_time']:.2f} | "
                      f"{1e3 * r['per_iteration']:.0f} | {r.get('t_linear', float('nan')):.2f} | "
                      f"{r.get('t_functions', float('nan')):.2f} | "
                      f"{r.get('t_solver', float('nan')):.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
