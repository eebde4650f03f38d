"""Grid convergence of the rigid and the elastic reference (docs/optimal-control.md, ``## Convergence``).

    python benchmarks/convergence.py [--problems halfstep13 halfstep13_soft]
                                     [--grids 25 50 100] [--out FILE.json] [--markdown]

The table of docs/optimal-control.md: ``--problems halfstep13 --grids 25 50 100 --out c.json``, then
``--problems halfstep13_soft --grids 25 50 100 40 --out c.json --markdown``.

For each problem and grid: ``synthesize`` the rigid reference, then the elastic one
(warm-started from it, same grid), simulate both on the true elastic plant
(``simulate``, the problem's controller and initial state) and report, per reference,
the objective, the peak ``|u°|`` and the largest ``|Δu°|`` per millisecond of the
reference (resampled at 1 ms), the closed-loop max and RMS ZMP error, the time with the
ZMP outside the foot, the max link error ``|q° − q|``, the build and solve times, and in
the JSON also the IPOPT iterations and ``stats["motor_side_gap"]`` (elastic).
The grid is the problem's (scheme, ``end_refinement``) with ``intervals`` replaced.
Uses only the public API, so the same script measures any version of flexitraj.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
import flexitraj as ft  # noqa: E402
from flexitraj.analysis.metrics import tracking_metrics  # noqa: E402
from flexitraj.model.dynamics import build_model  # noqa: E402

COLUMNS = ("objective", "u_ref_peak", "du_ref_max_per_ms", "zmp_error_max", "zmp_error_rms",
           "time_outside", "q_error_max", "u_sim_peak", "build_time", "solve_time")


def reference_figures(ref, *, dt: float = 1.0e-3) -> dict:
    """Peak ``|u°|`` [V] and max ``|u°(t + dt) − u°(t)|`` [V per dt] on a ``dt`` grid."""
    t = np.linspace(0.0, ref.duration, int(round(ref.duration / dt)) + 1)
    u = np.asarray(ref.sample(t).u, float)
    return {"u_ref_peak": float(np.abs(u).max()),
            "du_ref_max_per_ms": float(np.abs(np.diff(u, axis=0)).max())}


def measure(problem, N: int, *, models: dict, save: Path | None = None) -> dict:
    """Both references of ``problem`` on ``N`` intervals, simulated; a dict per kind
    (``save``: also save each reference as the run folder ``save/<problem>_<kind>_<N>``)."""
    out = {}
    t0 = time.perf_counter()
    rigid = ft.synthesize(problem, reference="rigid", intervals=N, plant_model=models["true"],
                          rigid_model=models["rigid"])
    t_rigid = time.perf_counter() - t0
    t0 = time.perf_counter()
    elastic = ft.synthesize(problem, reference="elastic", intervals=N, warm_start=rigid,
                            estimate_model=models["estimate"], rigid_model=models["rigid"])
    t_elastic = time.perf_counter() - t0
    for kind, ref, wall in (("rigid", rigid, t_rigid), ("elastic", elastic, t_elastic)):
        if save is not None:
            ft.save(ref, save / f"{problem.name}_{kind}_{N}", problem=problem, force=True)
        run = ft.simulate(problem, ref, model=models["true"])
        m = tracking_metrics(ref, run)
        row = {"N": N, "objective": float(ref.stats.get("objective", np.nan)),
               **reference_figures(ref),
               "zmp_error_max": m["zmp_error_max"], "zmp_error_rms": m["zmp_error_rms"],
               "time_outside": m["time_outside"], "q_error_max": m["q_error_max"],
               "u_sim_peak": m["u_peak"],
               "build_time": float(ref.stats.get("nlp_build_time", np.nan)),
               "solve_time": float(ref.stats.get("solve_time", np.nan)),
               "iterations": int(ref.stats.get("iterations", -1)), "wall_time": wall,
               "motor_side_gap": float(ref.stats.get("motor_side_gap", np.nan))}
        out[kind] = row
    return out


def markdown(results: dict) -> str:
    """The convergence table (one row per problem, grid and reference)."""
    head = ("| problem | N | reference | objective | peak \\|u°\\| [V] | max \\|Δu°\\| per ms [V] "
            "| max / RMS ZMP error [mm] | time outside [ms] | max \\|q° − q\\| [mrad] "
            "| build / solve [s] |")
    lines = [head, "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|"]
    for name, grids in results.items():
        for N, kinds in sorted(grids.items(), key=lambda kv: int(kv[0])):
            for kind, r in kinds.items():
                lines.append(
                    f"| {name} | {N} | {kind} | {r['objective']:.5g} | {r['u_ref_peak']:.3f} "
                    f"| {r['du_ref_max_per_ms']:.3g} | {1e3 * r['zmp_error_max']:.3g} / "
                    f"{1e3 * r['zmp_error_rms']:.3g} | {1e3 * r['time_outside']:.0f} "
                    f"| {1e3 * r['q_error_max']:.3g} | {r['build_time']:.1f} / "
                    f"{r['solve_time']:.1f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", nargs="+", default=["halfstep13", "halfstep13_soft"])
    ap.add_argument("--grids", nargs="*", type=int, default=[25, 50, 100],
                    help="intervals (none: only print the table of --out)")
    ap.add_argument("--out", type=Path, default=None, help="write the figures as JSON")
    ap.add_argument("--markdown", action="store_true", help="print the Markdown table")
    ap.add_argument("--problem-dir", type=Path, default=ROOT / "problems")
    ap.add_argument("--save", type=Path, default=None,
                    help="also save every reference as a run folder in this directory")
    args = ap.parse_args(argv)
    results: dict = {}
    if args.out is not None and args.out.exists():
        results = json.loads(args.out.read_text())
    for name in args.problems:
        problem = ft.load_problem(args.problem_dir / f"{name}.toml")
        est = problem.reference.elasticity_estimate
        models = {"true": build_model(problem.robot), "rigid": build_model(problem.robot.rigid()),
                  "estimate": build_model(problem.robot.scaled_elasticity(est))}
        for N in args.grids:
            print(f"{name}, N = {N} ...", flush=True)
            res = measure(problem, N, models=models, save=args.save)
            results.setdefault(name, {})[str(N)] = res
            for kind, r in res.items():
                print(f"  {kind}: " + ", ".join(f"{k} {r[k]:.4g}" for k in COLUMNS), flush=True)
            if args.out is not None:
                args.out.write_text(json.dumps(results, indent=1))
    if args.markdown:
        print(markdown(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
