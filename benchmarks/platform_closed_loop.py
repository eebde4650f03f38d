"""Blind against platform-aware references on a moving platform, tracked in closed loop
(README, "On a moving platform"; docs/platform.md).

    python benchmarks/platform_closed_loop.py [--problem halfstep13_deck | halfstep13_elastic_floor]
        [--intervals N]
        [--laws pd pd+torque tvlqr pd+zmp] [--plants flexitraj mujoco mujoco-floor]
        [--out FILE.json] [--markdown] [--figures DIR]

Four references of the problem: rigid and elastic (the seed's two kinds), each planned
with the platform's motion (``[platform] reference = "aware"``; on an elastic platform,
with the deck on its springs) or as if the floor stood still (``"blind"``: the seed's
rigid-reference logic one level up). Each is tracked on
the moving platform by every (plant, law): the max and RMS error of the ZMP relative to
the platform against the reference's ZMP°, the time the ZMP spends outside the foot, the
largest excursion beyond it, the max link error and, on the floor, the stance foot's
tilt, slip and whether the robot fell. ``--figures`` writes the platform's motion and the
ZMP relative to the foot of the four references under pd on flexitraj's plant.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
import flexitraj as ft  # noqa: E402
from flexitraj.analysis.metrics import floor_metrics, tracking_metrics  # noqa: E402

from common import cpu_name, load_average  # noqa: E402

LAWS = ("pd", "pd+torque", "tvlqr", "pd+zmp")
PLANTS = ("flexitraj", "mujoco", "mujoco-floor")
PLANS = ("aware", "blind")


def references(problem) -> dict:
    """``{(plan, kind): Reference}``: rigid, then elastic warm-started from it, per plan."""
    out = {}
    for plan in PLANS:
        p = replace(problem, platform=replace(problem.platform, reference=plan))
        for kind in ("rigid", "elastic"):
            t0 = time.perf_counter()
            ref = ft.synthesize(p, reference=kind,
                                warm_start=out.get((plan, "rigid")) if kind == "elastic" else None)
            ref.stats["wall"] = time.perf_counter() - t0
            print(f"  {plan} {kind}: {ref.status}, {ref.stats['iterations']} iterations, "
                  f"{ref.stats['solve_time']:.1f} s", flush=True)
            out[plan, kind] = ref
    return out


def run(problem, ref, plant: str, law: str) -> tuple[dict, object]:
    p = replace(problem, control=replace(problem.control, law=law))
    t0 = time.perf_counter()
    try:
        sim = ft.simulate(p, ref, plant=plant)
    except ft.SolverError as exc:          # e.g. a floor run that cannot settle
        nan = float("nan")
        return (dict(zmp_error_max=nan, zmp_error_rms=nan, time_outside=nan,
                     zmp_excursion_max=nan, q_error_max=nan, status=str(exc.status),
                     wall=time.perf_counter() - t0, t_end=0.0, fell=True, fall_time=0.0,
                     foot_tilt_max=nan, foot_slip_max=nan), None)
    met = tracking_metrics(ref, sim, foot=problem.robot.foot)
    out = {k: met[k] for k in ("zmp_error_max", "zmp_error_rms", "time_outside",
                               "zmp_excursion_max", "q_error_max")}
    out.update(status=sim.status, wall=time.perf_counter() - t0, t_end=float(sim.t[-1]))
    if plant == "mujoco-floor":
        fm = floor_metrics(ref, sim)
        out.update(fell=bool(fm["fell"]), fall_time=fm["fall_time"],
                   foot_tilt_max=fm["foot_tilt_max"], foot_slip_max=fm["foot_slip_max"])
    return out, sim


def markdown(rows: list[dict]) -> str:
    head = ("| plant | law | plan | reference | max ZMP error [mm] | RMS [mm] | ZMP outside "
            "the foot [s] | beyond it by [mm] | max link error [mrad] | foot tilt [deg] | "
            "fell at [s] |")
    out = [head, "|---|---|---|---|" + "---:|" * 7]
    for r in rows:
        floor = r["plant"] == "mujoco-floor"
        tilt = f"{r['foot_tilt_max'] * 57.29578:.2f}" if floor else ""
        fell = (f"{r['fall_time']:.2f}" if r.get("fell") else "no") if floor else ""
        out.append(f"| {r['plant']} | {r['law']} | {r['plan']} | {r['reference']} | "
                   f"{r['zmp_error_max'] * 1e3:.2f} | {r['zmp_error_rms'] * 1e3:.2f} | "
                   f"{r['time_outside']:.3f} | {r['zmp_excursion_max'] * 1e3:.2f} | "
                   f"{r['q_error_max'] * 1e3:.2f} | {tilt} | {fell} |")
    return "\n".join(out)


def figures(problem, refs: dict, sims: dict, folder: Path) -> list[str]:
    from flexitraj.plots import plot_platform, save_figures
    runs = {f"{plan} {kind}": sims[plan, kind] for plan, kind in refs}
    return save_figures({f"{problem.name}_platform": plot_platform(
        problem, runs, foot=problem.robot.foot)}, folder)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problem", default="halfstep13_deck")
    ap.add_argument("--intervals", type=int, default=None,
                    help="collocation intervals (default: the problem's)")
    ap.add_argument("--laws", nargs="+", default=list(LAWS), choices=LAWS)
    ap.add_argument("--plants", nargs="+", default=list(PLANTS), choices=PLANTS)
    ap.add_argument("--out", type=Path, default=None, help="write the rows as JSON")
    ap.add_argument("--markdown", action="store_true", help="print the Markdown table")
    ap.add_argument("--figures", type=Path, default=None)
    args = ap.parse_args(argv)
    over = [] if args.intervals is None else [f"transcription.intervals={args.intervals}"]
    problem = ft.load_problem(ROOT / "problems" / f"{args.problem}.toml", overrides=over)
    if not (problem.platform.moving or problem.platform.elastic):
        print(f"{args.problem}: the platform does not move", file=sys.stderr)
        return 2
    print(f"{args.problem} on {problem.transcription.intervals} intervals; {cpu_name()}, "
          f"load {load_average()}", flush=True)
    refs = references(problem)
    rows, sims = [], {}
    for plant in args.plants:
        for law in args.laws:
            for (plan, kind), ref in refs.items():
                met, sim = run(problem, ref, plant, law)
                if plant == "flexitraj" and law == "pd" and sim is not None:
                    sims[plan, kind] = sim
                rows.append(dict(plant=plant, law=law, plan=plan, reference=kind, **met))
                print(f"  {plant:12s} {law:9s} {plan:5s} {kind:7s} {met['status']:8s} "
                      f"max {met['zmp_error_max'] * 1e3:7.2f} mm, RMS "
                      f"{met['zmp_error_rms'] * 1e3:6.2f} mm, outside "
                      f"{met['time_outside']:.3f} s"
                      + (f", fell at {met['fall_time']:.2f} s" if met.get("fell") else ""),
                      flush=True)
    solves = {f"{plan} {kind}": {"iterations": r.stats["iterations"],
                                 "solve_time": r.stats["solve_time"],
                                 "objective": r.stats["objective"]}
              for (plan, kind), r in refs.items()}
    if args.out:
        args.out.write_text(json.dumps({"problem": args.problem, "intervals":
                                        problem.transcription.intervals, "solves": solves,
                                        "rows": rows}, indent=1, default=float))
    if args.markdown:
        print(markdown(rows))
    if args.figures and sims:
        for f in figures(problem, refs, sims, args.figures):
            print(f"wrote {f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
