"""The cost of a walk against its number of steps (see benchmarks/README.md,
``bench_walk.py``).

    python benchmarks/bench_walk.py [--problem problems/walk13.toml] [--steps 1 2 4 8]
                                    [--intervals N] [--references rigid elastic]
                                    [--out FILE.json] [--markdown]

For each number of steps (``--set task.steps=S``): the rigid walk, then the elastic walk
warm-started from it (``synthesize_walk``), each compiled (the compile is reported apart:
the per-point functions are shared by every walk of a robot, so a second run finds them
cached). Per solve: IPOPT's iterations, solve time, the NLP's size and the solve time per
step; the baseline is the one-step walk of the same run: ``per step / one step`` near 1
is a cost per step about constant.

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
    p.add_argument("--out", default=None)
    p.add_argument("--markdown", action="store_true")
    a = p.parse_args(argv)
    print(f"# bench_walk: flexitraj {ft.__version__}, {cpu_name()}, load {load_average()}",
          flush=True)
    rows = run(a.problem, a.steps, a.intervals, a.references)
    if a.out:
        Path(a.out).write_text(json.dumps(rows, indent=1))
    print(markdown(rows) if a.markdown else json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
