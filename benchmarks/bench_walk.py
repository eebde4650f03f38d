"""The cost of a walk against its number of steps (see benchmarks/README.md,
``bench_walk.py``).

    python benchmarks/bench_walk.py [--problem problems/walk13.toml] [--steps 1 2 4 8]
                                    [--intervals N] [--references rigid elastic]
                                    [--grid 24 48] [--out FILE.json] [--markdown]

For each number of steps (``--set task.steps=S``): the rigid walk, then the elastic walk
warm-started from it (``synthesize_walk``), each compiled (the compile is reported apart:
the per-point functions are shared by every walk of a robot, so a second run finds them
cached). Per solve: IPOPT's iterations, solve time, the NLP's size and the solve time per
step; the baseline is the one-step walk of the same run: ``per step / one step`` near 1
is a cost per step about constant.

With ``--grid N 2N``: the grid study instead, the problem's walk at N and 2N intervals
per single support, its headline metrics and its distance from the finest grid's.

Every figure comes from this run on this machine (the header prints it and the load).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
import flexitraj as ft  # noqa: E402
from benchmarks.common import cpu_name, load_average  # noqa: E402
from flexitraj.ocp.walking import synthesize_walk  # noqa: E402


def run(problem_file: str, steps, intervals, references) -> list[dict]:
    rows = []
    for S in steps:
        over = [f"task.steps={S}"]
        if intervals:
            over.append(f"transcription.intervals={intervals}")
        problem = ft.load_problem(problem_file, overrides=over)
        rigid = None
        for kind in references:
            t0 = time.perf_counter()
            ref = synthesize_walk(problem, reference=kind,
                                  warm_start=rigid if kind == "elastic" else None,
                                  progress=lambda line: print(f"  {line}", file=sys.stderr,
                                                              flush=True))
            wall = time.perf_counter() - t0
            if kind == "rigid":
                rigid = ref
            st = ref.stats
            rows.append({"steps": S, "reference": kind, "status": ref.status,
                         "iterations": st["iterations"], "solve_time": st["solve_time"],
                         "wall_time": wall, "variables": st["variables"],
                         "constraints": st["constraints"], "intervals": sum(st["intervals"]),
                         "per_step": st["solve_time"] / S})
            print(f"{S} steps, {kind}: {st['iterations']} iterations, solve "
                  f"{st['solve_time']:.1f} s ({st['solve_time'] / S:.1f} s per step), "
                  f"{st['variables']} variables", flush=True)
    for kind in references:
        base = [r for r in rows if r["reference"] == kind and r["steps"] == min(steps)]
        for r in rows:
            if r["reference"] == kind and base:
                r["per_step_ratio"] = r["per_step"] / (base[0]["per_step"] or float("nan"))
    return rows


def grid_study(problem_file: str, grids, references) -> list[dict]:
    """The walk at each number of intervals per single support in ``grids`` (N, 2N, ...):
    its headline metrics, and how far its ZMP°, q° and u° (1 ms samples) are from those of
    the finest grid."""
    import numpy as np

    from flexitraj.analysis.walk import walk_metrics
    rows, refs = [], {}
    for N in grids:
        problem = ft.load_problem(problem_file, overrides=[f"transcription.intervals={N}"])
        rigid = None
        for kind in references:
            ref = synthesize_walk(problem, reference=kind,
                                  warm_start=rigid if kind == "elastic" else None)
            rigid = ref if kind == "rigid" else rigid
            refs[(N, kind)] = ref
            m = walk_metrics(ref, foot=problem.robot.foot)
            g = ref.grid()
            rows.append({"intervals": N, "reference": kind, "iterations": m["iterations"],
                         "solve_time": m["solve_time"], "objective": ref.stats["objective"],
                         "cop_excursion_max": m["cop_excursion_max"],
                         "cop_moment_excess_max": m["cop_moment_excess_max"],
                         "closure_residual_max": m["closure_residual_max"],
                         "zmp_outside_support_max": m["zmp_outside_support_max"],
                         "peak_u": float(np.abs(g["u"]).max()),
                         "peak_xi": float(np.abs(g["xi"]).max())})
            print(f"N = {N}, {kind}: {m['iterations']} iterations, {m['solve_time']:.1f} s",
                  flush=True)
    fine = max(grids)
    for r in rows:
        a, b = refs[(r["intervals"], r["reference"])].grid(), refs[(fine, r["reference"])].grid()
        r["zmp_vs_finest"] = float(np.abs(a["zmp"] - b["zmp"]).max())
        r["q_vs_finest"] = float(np.abs(a["q"] - b["q"]).max())
        r["u_vs_finest"] = float(np.abs(a["u"] - b["u"]).max())
    return rows


def grid_markdown(rows) -> str:
    out = ["| N | reference | iterations | solve [s] | objective | max CoP out [mm] | "
           "max closure [mm] | peak u [V] | max |ZMP° - ZMP°_fine| [mm] | "
           "max |q° - q°_fine| [mrad] | max |u° - u°_fine| [V] |",
           "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        out.append(f"| {r['intervals']} | {r['reference']} | {r['iterations']} | "
                   f"{r['solve_time']:.1f} | {r['objective']:.5g} | "
                   f"{1e3 * r['cop_excursion_max']:.2g} | {1e3 * r['closure_residual_max']:.3g} | "
                   f"{r['peak_u']:.4g} | {1e3 * r['zmp_vs_finest']:.3g} | "
                   f"{1e3 * r['q_vs_finest']:.3g} | {r['u_vs_finest']:.3g} |")
    return "\n".join(out)


def markdown(rows) -> str:
    out = ["| steps | reference | iterations | solve [s] | per step [s] | per step / 1 step | "
           "variables | intervals |", "|---:|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        out.append(f"| {r['steps']} | {r['reference']} | {r['iterations']} | "
                   f"{r['solve_time']:.1f} | {r['per_step']:.1f} | "
                   f"{r.get('per_step_ratio', float('nan')):.2f} | {r['variables']} | "
                   f"{r['intervals']} |")
    return "\n".join(out)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--problem", default=str(ROOT / "problems" / "walk13.toml"))
    p.add_argument("--steps", type=int, nargs="+", default=[1, 2, 4, 8])
    p.add_argument("--intervals", type=int, default=None)
    p.add_argument("--references", nargs="+", default=["rigid", "elastic"],
                   choices=["rigid", "elastic"])
    p.add_argument("--grid", type=int, nargs="+", default=None, metavar="N",
                   help="instead: the grid study at these intervals per single support "
                        "(e.g. 24 48), the problem's own steps")
    p.add_argument("--out", default=None)
    p.add_argument("--markdown", action="store_true")
    a = p.parse_args(argv)
    print(f"# bench_walk: flexitraj {ft.__version__}, {cpu_name()}, load {load_average()}",
          flush=True)
    if a.grid:
        rows = grid_study(a.problem, a.grid, a.references)
        table = grid_markdown(rows)
    else:
        rows = run(a.problem, a.steps, a.intervals, a.references)
        table = markdown(rows)
    if a.out:
        Path(a.out).write_text(json.dumps(rows, indent=1))
    print(table if a.markdown else json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
