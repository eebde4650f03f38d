"""Compile benchmark: cold and warm first runs of ``flexitraj optimize`` (issue 15, item 2).

    python benchmarks/bench_compile.py [--intervals 25 50] [--baseline CHECKOUT]
                                       [--levels tcc O0 O1 [O2]] [--vm] [--gcc-quick]

Measures, in one run on this machine, one process at a time:

* **cold and warm CLI runs**: ``flexitraj optimize problems/halfstep13.toml --reference
  rigid --intervals N`` in a child process, wall time, (a) *cold*: ``FLEXITRAJ_CACHE``
  an empty temporary folder -- flexitraj compiles the per-point functions with a quick
  build (the Tiny C Compiler when installed, else gcc -O0; one translation unit per
  function, in parallel) and leaves the gcc -O1 build to a background process started
  at exit; with ``--gcc-quick`` also with the gcc -O0 quick build where tcc is installed; (b) *warm*: the same command again once that background
  build has finished (the optimized library cached). The ratio cold / warm is the
  target of issue 15 (<= 2). With ``--baseline CHECKOUT`` the same two runs with
  another flexitraj checkout on ``PYTHONPATH`` (e.g. the former single-unit -O1
  compile) in the same run;
* with ``--levels``: gcc's time on the per-point Jacobian and Hessian functions of the
  rigid halfstep13 NLP at each optimization level (one unit each, serially, and the two
  units at once), and the ``synthesize`` solve time (IPOPT) on each library; with
  ``--vm`` the same solve in casadi's virtual machine (no compile).

Each child's own report gives the split into NLP build (model, C generation, gcc) and
IPOPT solve; the rest of a CLI run is Python start-up, the checks and the saved figures.
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from benchmarks.common import wait_for_background  # noqa: E402

PROBLEM = ROOT / "problems" / "halfstep13.toml"
_REPORT = re.compile(r"NLP build ([0-9.]+) s, solve ([0-9.]+) s")


def cli_run(pythonpath: str, cache: str, n: int, results: str, *, env_extra=None) -> dict:
    """One ``flexitraj optimize`` in a child process: wall time [s], NLP build and solve."""
    env = dict(os.environ, PYTHONPATH=pythonpath, FLEXITRAJ_CACHE=cache, **(env_extra or {}))
    env.pop("FLEXITRAJ_NO_COMPILE", None)
    cmd = [sys.executable, "-m", "flexitraj.cli", "optimize", str(PROBLEM), "--reference",
           "rigid", "--intervals", str(n), "--quiet", "--results", results, "--force",
           "--run", "bench"]
    t0 = time.perf_counter()
    # cwd: the checkout itself (`python -m` puts the cwd first on sys.path)
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=pythonpath)
    wall = time.perf_counter() - t0
    if proc.returncode:
        raise SystemExit(f"optimize failed ({proc.returncode}): {proc.stderr[-500:]}")
    m = _REPORT.search(proc.stdout)
    return {"wall": wall, "build": float(m.group(1)) if m else float("nan"),
            "solve": float(m.group(2)) if m else float("nan")}


def cold_warm(label: str, pythonpath: str, n: int, env_extra=None) -> tuple[dict, dict]:
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as res:
        cold = cli_run(pythonpath, cache, n, res, env_extra=env_extra)
        waited = wait_for_background(cache)
        warm = cli_run(pythonpath, cache, n, res, env_extra=env_extra)
        wait_for_background(cache)
    print(f"  {label:<30s} N = {n:3d}: cold {cold['wall']:6.1f} s (NLP build {cold['build']:5.1f}, "
          f"solve {cold['solve']:5.1f}), warm {warm['wall']:6.1f} s (build {warm['build']:4.1f}, "
          f"solve {warm['solve']:5.1f}); cold / warm = {cold['wall'] / warm['wall']:.2f}"
          f"   [background build waited {waited:.0f} s]", flush=True)
    return cold, warm


def levels(args) -> None:
    """gcc time per level on the node functions; the solve on each library; the VM."""
    import casadi as ca
    import flexitraj as ft
    import flexitraj.ocp.nlp as nlpmod
    from flexitraj.common.compiled import TCC_FLAGS, _compiler, build_library, generate_sources
    problem = ft.load_problem(PROBLEM)
    captured = {}
    real = nlpmod.compile_functions

    def capture(functions, stem, **kw):
        captured["functions"], captured["stem"] = functions, stem
        return captured.get("lib")

    nlpmod.compile_functions = capture
    try:
        cc = _compiler()
        ft.synthesize(problem, reference="rigid", intervals=args.intervals[0])  # VM, captures
        funcs = captured["functions"]
        print(f"\nper-point functions: " + ", ".join(
            f"{f.name()} {f.n_instructions()} SX instructions" for f in funcs))
        sources = generate_sources(funcs, "bench")
        with tempfile.TemporaryDirectory() as tmp:
            for lev in args.levels:
                if lev == "tcc":
                    comp, flags = shutil.which("tcc"), TCC_FLAGS
                    if comp is None:
                        print("  tcc: not installed")
                        continue
                else:
                    comp, flags = cc, (f"-{lev.lstrip('-')}", "-fPIC", "-shared")
                each = []
                for (name, src), f in zip(sources, funcs):
                    each.append(build_library([(name, src)], Path(tmp) / f"{f.name()}{lev}.so",
                                              cc=comp, flags=flags, jobs=1))
                lib = Path(tmp) / f"all{lev}.so"
                both = build_library(sources, lib, cc=comp, flags=flags)
                captured["lib"] = {f.name(): ca.external(f.name(), str(lib)) for f in funcs}
                solves = [ft.synthesize(problem, reference="rigid", intervals=n).stats["solve_time"]
                          for n in args.intervals]
                print(f"  {lev}: " + ", ".join(f"{f.name()} {t:.1f} s" for f, t in zip(funcs, each))
                      + f"; both units at once {both:.1f} s; solve "
                      + ", ".join(f"N = {n} {s:.2f} s" for n, s in zip(args.intervals, solves)),
                      flush=True)
            if args.vm:
                captured["lib"] = None
                solves = [ft.synthesize(problem, reference="rigid", intervals=n).stats["solve_time"]
                          for n in args.intervals]
                print("  casadi VM: no compile; solve "
                      + ", ".join(f"N = {n} {s:.2f} s" for n, s in zip(args.intervals, solves)))
    finally:
        nlpmod.compile_functions = real


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--intervals", type=int, nargs="+", default=[25, 50])
    ap.add_argument("--baseline", help="another flexitraj checkout, run the same way")
    ap.add_argument("--levels", nargs="*", default=[],
                    help="gcc levels to time (O0 O1 O2) and tcc (the Tiny C Compiler)")
    ap.add_argument("--vm", action="store_true", help="also solve in casadi's VM")
    ap.add_argument("--no-cli", action="store_true", help="skip the cold / warm CLI runs")
    ap.add_argument("--gcc-quick", action="store_true",
                    help="also with the quick build by gcc -O0 (FLEXITRAJ_QUICK_CC=gcc)")
    args = ap.parse_args(argv)
    load = os.getloadavg()
    print(f"compile benchmark, {os.cpu_count()} cores, load average {load[0]:.2f} at the "
          f"start; problem {PROBLEM.name}, rigid reference")
    if not args.no_cli:
        print("\ncold (empty compile cache) and warm `flexitraj optimize` runs, wall time:")
        rows = {}
        for n in args.intervals:
            rows[("now", n)] = cold_warm("flexitraj (this checkout)", str(ROOT), n)
            if args.gcc_quick and shutil.which("tcc"):
                cold_warm("  quick build gcc -O0, no tcc", str(ROOT), n,
                          env_extra={"FLEXITRAJ_QUICK_CC": "gcc"})
            if args.baseline:
                rows[("base", n)] = cold_warm(f"baseline {Path(args.baseline).name}",
                                              str(Path(args.baseline).resolve()), n)
        if args.baseline:
            for n in args.intervals:
                c0, w0 = rows[("base", n)]
                c1, w1 = rows[("now", n)]
                print(f"  N = {n}: cold run {c0['wall']:.1f} -> {c1['wall']:.1f} s "
                      f"(x {c0['wall'] / c1['wall']:.2f} faster); warm {w0['wall']:.1f} -> "
                      f"{w1['wall']:.1f} s")
    if args.levels or args.vm:
        levels(args)
    print(f"load average at the end {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
