"""MuJoCo plants benchmark (see benchmarks/README.md, "bench_mujoco.py").

    python benchmarks/bench_mujoco.py [--quick] [--laws] [--problem problems/halfstep13.toml]

One 0.75 s closed-loop run of the problem's elastic reference (synthesized first, with
``synthesize(problem, reference="rigid")`` then ``"elastic"``), measured in the same run
on:

* flexitraj's plant (``simulate``, RK4, 8 substeps per ms, compiled loop): the whole
  warm call and its integration alone;
* ``plant="mujoco"`` (the MJCF of ``to_mjcf``, sole welded, MuJoCo RK4 at the same
  125 µs, the controller in Python every 1 ms): the whole call and its stepping loop;
  then MuJoCo's first-order integrators (``implicitfast``, ``Euler``) at 8 and 32 steps
  per ms, with their error against flexitraj's plant at 64 substeps (a converged
  solution: RK4 at 8 substeps is within 1e-11 rad of it);
* ``plant="mujoco-floor"`` (free stance foot on the floor): the whole call (including
  the settling of the initial state) and the stepping loop of the 0.75 s;
* with ``--laws``, every control law (``pd+torque``, ``tvlqr``, ``pd+zmp``) on the three
  plants: the whole call (the tvlqr design included) and the stepping loop, and the
  welded plant's max |q - q_flexitraj| under the same law.

Every figure is the best of ``--repeat`` runs (``time.perf_counter``); the ratios of
whole calls are against flexitraj's whole warm call, those of stepping loops against
flexitraj's integration alone, measured in the same run. (A whole call also finds the
closed-loop equilibrium, samples the reference and chooses the substeps, the same for
every plant.)
"""
from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import flexitraj as ft  # noqa: E402
from benchmarks.common import best_of  # noqa: E402
from flexitraj.simulation.mujoco_loop import simulate_mujoco  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problem", default=str(ROOT / "problems" / "halfstep13.toml"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="one repeat, no integrator study")
    ap.add_argument("--laws", action="store_true",
                    help="also time pd+torque, tvlqr and pd+zmp on the three plants")
    args = ap.parse_args(argv)
    repeat = 1 if args.quick else args.repeat
    import casadi
    import mujoco
    print(f"flexitraj {ft.__version__}, casadi {casadi.__version__}, mujoco {mujoco.__version__}, "
          f"numpy {np.__version__}, Python {platform.python_version()}, "
          f"{platform.processor() or platform.machine()}")
    problem = ft.load_problem(args.problem)
    t0 = time.perf_counter()
    rigid = ft.synthesize(problem, reference="rigid")
    ref = ft.synthesize(problem, reference="elastic", warm_start=rigid)
    print(f"{problem.name}: references synthesized in {time.perf_counter() - t0:.1f} s "
          f"({rigid.status}, {ref.status}); timing the elastic reference over "
          f"{ref.duration:g} s, best of {repeat}")
    ft.simulate(problem, ref)                                  # build / compile once
    t_ft, a = best_of(lambda: ft.simulate(problem, ref), repeat)
    converged = ft.simulate(problem, ref, substeps=64)

    rows = []

    t_loop = a.timings["integrate"]

    def show(what, seconds, note="", loop=False):
        """Whole calls against flexitraj's whole call, loops against its integration."""
        rows.append((what, seconds))
        base = t_loop if loop else t_ft
        print(f"  {what:<58} {seconds * 1e3:10.1f} ms  {seconds / base:7.1f}x  {note}", flush=True)

    show("flexitraj simulate (warm call)", t_ft)
    show("  of which integration (compiled mapaccum)", t_loop, loop=True)
    t_mj, b = best_of(lambda: ft.simulate(problem, ref, plant="mujoco"), repeat)
    err = np.max(np.abs(b.q - converged.q))
    zerr = np.max(np.abs(b.zmp - converged.zmp))
    show("mujoco, welded, RK4 x 8 (whole call)", t_mj,
         f"max|q - q_64| {err:.1e} rad, max|ZMP - ZMP_64| {zerr * 1e3:.1e} mm")
    show("  of which the stepping loop", b.timings["integrate"], loop=True)
    if not args.quick:
        for integ in ("implicitfast", "Euler"):
            for ns in (8, 32):
                t, c = best_of(lambda: simulate_mujoco(problem, ref, integrator=integ,
                                                       substeps=ns), 1)
                err = np.max(np.abs(c.q - converged.q))
                zerr = np.max(np.abs(c.zmp - converged.zmp))
                show(f"mujoco, welded, {integ} x {ns} (whole call)", t,
                     f"max|q - q_64| {err:.1e} rad, max|ZMP - ZMP_64| {zerr * 1e3:.3g} mm")
    t_fl, f = best_of(lambda: ft.simulate(problem, ref, plant="mujoco-floor"), repeat)
    show("mujoco-floor, RK4 x 8 (whole call, settling included)", t_fl,
         f"settled in {f.settle_time:.3g} s of simulated time; max tilt "
         f"{np.max(f.foot_tilt) * 1e3:.3g} mrad, lift-off {f.liftoff_time}")
    show("  of which the stepping loop of the 0.75 s", f.timings["integrate"], loop=True)
    if args.laws:
        import dataclasses
        for law in ("pd+torque", "tvlqr", "pd+zmp"):
            p = dataclasses.replace(problem, control=dataclasses.replace(problem.control,
                                                                         law=law))
            ft.simulate(p, ref)                                # compile the law's step once
            t, a = best_of(lambda: ft.simulate(p, ref), repeat)
            show(f"{law}: flexitraj (whole call)", t)
            show(f"{law}:   of which integration", a.timings["integrate"], loop=True)
            t, b = best_of(lambda: ft.simulate(p, ref, plant="mujoco"), repeat)
            show(f"{law}: mujoco, welded (whole call)", t,
                 f"max|q - q_flexitraj| {np.max(np.abs(b.q - a.q)):.1e} rad")
            show(f"{law}:   of which the stepping loop", b.timings["integrate"], loop=True)
            t, c = best_of(lambda: ft.simulate(p, ref, plant="mujoco-floor"), repeat)
            show(f"{law}: mujoco-floor (whole call, settling included)", t,
                 f"{c.status}; max tilt {np.max(c.foot_tilt) * 1e3:.3g} mrad, "
                 f"lift-off {c.liftoff_time}")
            show(f"{law}:   of which the stepping loop", c.timings["integrate"], loop=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
