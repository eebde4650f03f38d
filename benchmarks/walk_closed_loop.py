"""The seed's comparison on a walk: rigid against elastic reference, tracked in closed loop
on every plant under every law (README, "Walking in closed loop"; design.md §9.2).

    python benchmarks/walk_closed_loop.py [--problems walk13 walk13_compliant]
        [--intervals 24] [--laws pd pd+torque tvlqr pd+zmp]
        [--plants flexitraj mujoco mujoco-floor] [--references DIR] [--out FILE.json]
        [--markdown] [--figures DIR]

For each problem: the rigid walk, then the elastic one warm-started from it (both on
``--intervals`` per single support; kept in ``--references`` as run folders and read
back from there by a later call), then every (plant, law, reference) run of
``ft.simulate``: the max and RMS ZMP error, each foot's max CoP error, the time a loaded
foot's CoP is on its sole's edge (within 1 mm, or beyond), the max link error, and on the floor whether and when the
robot fell and the largest slip of a foot. ``--figures`` writes, per problem, the ZMP and
the feet's normal forces over time of both references under pd on the floor, and the top
view of the elastic reference's floor run. Uses only the public API.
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
from flexitraj.analysis.walk import walk_tracking_metrics  # noqa: E402
from flexitraj.ocp.walking import synthesize_walk  # noqa: E402

from common import cpu_name, load_average  # noqa: E402

LAWS = ("pd", "pd+torque", "tvlqr", "pd+zmp")
PLANTS = ("flexitraj", "mujoco", "mujoco-floor")


def references(problem, name: str, N: int, folder: Path | None) -> dict:
    """The rigid and elastic walks of ``problem`` on ``N`` intervals (read from, or saved
    to, ``folder/<name>_<kind>_<N>``)."""
    out = {}
    for kind in ("rigid", "elastic"):
        path = None if folder is None else folder / f"{name}_{kind}_{N}"
        if path is not None and (path / "meta.json").exists():
            out[kind] = ft.load(path).reference
            continue
        t0 = time.perf_counter()
        ref = synthesize_walk(problem, reference=kind, intervals=N,
                              warm_start=out.get("rigid") if kind == "elastic" else None)
        print(f"  {name} {kind}: {ref.status}, {ref.stats['iterations']} iterations, "
              f"{time.perf_counter() - t0:.1f} s", flush=True)
        if path is not None:
            ft.save(ref, path, problem=problem)
        out[kind] = ref
    return out


def run(problem, ref, plant: str, law: str) -> tuple[dict, object]:
    p = replace(problem, control=replace(problem.control, law=law))
    t0 = time.perf_counter()
    sim = ft.simulate(p, ref, plant=plant)
    met = walk_tracking_metrics(sim, foot=problem.robot.foot, root=ref.stats["root_side"],
                                weight=ref.weight)
    met.pop("phases")
    met.update(status=sim.status, wall=time.perf_counter() - t0, t_end=float(sim.t[-1]))
    if plant == "mujoco-floor":
        met.update(fell=bool(sim.extra["fell"]), fall_time=sim.extra["fall_time"],
                   slip_max=max(sim.extra["slip_max"].values()),
                   trunk_error=sim.extra["trunk_error"])
    return met, sim


def markdown(rows: list[dict]) -> str:
    head = ("| problem | plant | law | reference | status | max ZMP error [mm] | RMS [mm] | "
            "max CoP error L / R [mm] | CoP on an edge L / R [s] | max link error [mrad] "
            "| held sole pulls [s] | fell at [s] | max slip [mm] |")
    out = [head, "|" + "---|" * 4 + "---|" + "---:|" * 8]
    for r in rows:
        fell = r.get("fall_time")
        slip = "" if "slip_max" not in r else f"{1e3 * r['slip_max']:.3g}"
        pull = r["left_pull_time"] + r["right_pull_time"]
        out.append(
            f"| {r['problem']} | {r['plant']} | {r['law']} | {r['reference']} | {r['status']} | "
            f"{1e3 * r['zmp_error_max']:.3g} | {1e3 * r['zmp_error_rms']:.3g} | "
            f"{1e3 * r['left_cop_error_max']:.3g} / {1e3 * r['right_cop_error_max']:.3g} | "
            f"{r['left_cop_edge_time']:.3g} / {r['right_cop_edge_time']:.3g} | "
            f"{1e3 * r['link_error_max']:.3g} | "
            f"{'' if r['plant'] == 'mujoco-floor' else f'{pull:.3g}'} | "
            f"{'' if fell is None else f'{fell:.3g}'} | "
            f"{slip} |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", nargs="+", default=["walk13", "walk13_compliant"])
    ap.add_argument("--intervals", type=int, default=24)
    ap.add_argument("--laws", nargs="+", default=list(LAWS))
    ap.add_argument("--plants", nargs="+", default=list(PLANTS))
    ap.add_argument("--references", type=Path, help="keep and reuse the references here")
    ap.add_argument("--out", type=Path)
    ap.add_argument("--figures", type=Path)
    ap.add_argument("--markdown", action="store_true")
    a = ap.parse_args(argv)
    print(f"machine: {cpu_name()}, load {load_average()}", flush=True)
    rows = []
    for name in a.problems:
        problem = ft.load_problem(ROOT / "problems" / f"{name}.toml")
        refs = references(problem, name, a.intervals, a.references)
        floor_pd = {}
        for plant in a.plants:
            for law in a.laws:
                for kind, ref in refs.items():
                    met, sim = run(problem, ref, plant, law)
                    met.update(problem=name, plant=plant, law=law, reference=kind,
                               intervals=a.intervals)
                    rows.append(met)
                    print(f"  {name} {plant} {law} {kind}: {met['status']}, max ZMP error "
                          f"{1e3 * met['zmp_error_max']:.3g} mm ({met['wall']:.1f} s)",
                          flush=True)
                    if plant == "mujoco-floor" and law == "pd":
                        floor_pd[kind] = sim
        if a.figures and floor_pd:
            from flexitraj import plots
            a.figures.mkdir(parents=True, exist_ok=True)
            fig = plots.plot_walk_tracking({f"{k} reference": s for k, s in floor_pd.items()},
                                           title=f"{name} on the MuJoCo floor under pd "
                                                 f"({a.intervals} intervals per single support)")
            fig.savefig(a.figures / f"{name}_floor_tracking.png", dpi=110)
            if "elastic" in floor_pd:
                plots.plot_walk_top(refs["elastic"], foot=problem.robot.foot,
                                    run=floor_pd["elastic"],
                                    title=f"{name}: the elastic reference and its run on the "
                                          "MuJoCo floor under pd, from above").savefig(
                    a.figures / f"{name}_floor_top.png", dpi=110)
    if a.out:
        a.out.write_text(json.dumps({"machine": cpu_name(), "rows": rows}, indent=1,
                                    default=str))
    if a.markdown:
        print(markdown(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
