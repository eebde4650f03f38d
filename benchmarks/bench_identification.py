"""Accuracy of the spring identification (docs/identification.md), measured.

For each problem: the true robot is the problem's with every elastic joint's C times
``--truth C B``'s first factor and Bxi times its second (the problem file's values are
then a nominal guess, wrong by that much: a joint not identified keeps its wrong
nominal value). An excitation run on MuJoCo (welded), encoder noise of each given
level; then every method, with the model's masses as written and, for
``--mass-error E``, times ``1 + E`` (the model's link masses and inertias wrong by E;
output error then also fits the mass factor). Per case: how many elastic joints were
identified, the largest error of C and Bxi over them, the time. With ``--loop``: the
elastic references built with the true values, with the identified ones (output error,
the first noise level) and with the nominal ones, each tracked by the true robot on
MuJoCo: the closed-loop max |ZMP - ZMP°|.

    python benchmarks/bench_identification.py --problems halfstep13 halfstep13_soft \\
        --noise 1e-5 1e-4 --mass-error 0.05 --loop --markdown
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks.common import cpu_name, load_average   # noqa: E402


def scaled_masses(robot, factor: float):
    """``robot`` with every link mass and inertia times ``factor``."""
    return robot.with_joints([dataclasses.replace(j, mass=j.mass * factor,
                                                  inertia=np.asarray(j.inertia) * factor)
                              for j in robot.joints])


def true_robot(robot, c: float, b: float):
    """``robot`` with every elastic joint's C times ``c`` and Bxi times ``b``."""
    return robot.with_joints([dataclasses.replace(j, stiffness=j.stiffness * c,
                                                  damping=j.damping * b) if j.elastic else j
                              for j in robot.joints])


def errors(res, true_robot):
    """``(identified, of, max |dC/C|, max |dB/B|, not identified)`` against the truth."""
    truth = {j.name: j for j in true_robot.joints}
    ok = [j for j in res.joints if j.identified]
    dc = max((abs(j.stiffness / truth[j.joint].stiffness - 1) for j in ok), default=np.nan)
    db = max((abs(j.damping / truth[j.joint].damping - 1) for j in ok), default=np.nan)
    return len(ok), len(res.joints), dc, db, [j.joint for j in res.joints if not j.identified]


def joint_rows(name, method, res, true_robot) -> list[str]:
    """One Markdown row per elastic joint: its errors and standard deviations."""
    truth = {j.name: j for j in true_robot.joints}
    out = []
    for j in res.joints:
        C, B = truth[j.joint].stiffness, truth[j.joint].damping
        out.append(f"| {name} | {method} | {j.joint} | {j.stiffness / C - 1:+.2%} | "
                   f"{j.stiffness_std / C:.2%} | {j.damping / B - 1:+.2%} | "
                   f"{j.damping_std / B:.2%} | {'yes' if j.identified else 'no'} |")
    return out


def zmp_error(problem, ref, plant):
    import flexitraj as ft
    sim = ft.simulate(problem, ref, plant=plant)
    return float(np.max(np.linalg.norm(sim.zmp - sim.zmp_ref, axis=1))), sim.status


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", nargs="+", default=["halfstep13", "halfstep13_soft"])
    ap.add_argument("--noise", nargs="+", type=float, default=[1e-5, 1e-4])
    ap.add_argument("--mass-error", nargs="*", type=float, default=[0.05])
    ap.add_argument("--methods", nargs="+", default=["ls-joint", "ls-motor", "output-error"])
    ap.add_argument("--duration", type=float, default=4.0)
    ap.add_argument("--window", type=float, default=3.0, help="output error's window [s] [3]")
    ap.add_argument("--cutoff", type=float, default=12.0,
                    help="least squares' (and output error's start's) filter [Hz] [12]")
    ap.add_argument("--plant", default="mujoco")
    ap.add_argument("--truth", nargs=2, type=float, default=[1.1, 1.2], metavar=("C", "B"),
                    help="the true robot's C and Bxi over the problem file's [1.1 1.2]")
    ap.add_argument("--loop", action="store_true")
    ap.add_argument("--per-joint", action="store_true",
                    help="also each joint's errors (the first noise level, masses as written)")
    ap.add_argument("--markdown", action="store_true")
    args = ap.parse_args(argv)

    import flexitraj as ft
    from flexitraj.identification import identify
    from flexitraj.identification.measurements import from_simulation
    from flexitraj.identification.experiment import excite

    print(f"# {cpu_name()}, load {load_average()}; {args.plant}, {args.duration:g} s of "
          f"excitation at the control rate; least squares filtered at {args.cutoff:g} Hz; "
          f"output error on the middle {args.window:g} s")
    rows = ["| problem | noise [rad] | model masses | method | identified | max \\|ΔC/C\\| "
            "| max \\|ΔBξ/Bξ\\| | mass factor | time [s] | not identified |",
            "|---|---:|---|---|---:|---:|---:|---:|---:|---|"]
    loop_rows = ["| problem | reference built with | max \\|ZMP − ZMP°\\| [mm] | vs true |",
                 "|---|---|---:|---:|"]
    per_joint = []
    for name in args.problems:
        problem = ft.load_problem(ROOT / "problems" / f"{name}.toml")
        truth = dataclasses.replace(problem, robot=true_robot(problem.robot, *args.truth))
        t0 = time.perf_counter()
        run = excite(truth, plant=args.plant, duration=args.duration, noise=0.0)
        print(f"{name}: {run.message} ({time.perf_counter() - t0:.1f} s)", flush=True)
        best = None
        for noise in args.noise:
            data = from_simulation(run.simulation, noise=noise, seed=11)
            for mass in [0.0, *args.mass_error]:
                model_problem = problem if mass == 0 else dataclasses.replace(
                    problem, robot=scaled_masses(problem.robot, 1 + mass))
                for method in args.methods:
                    t1 = time.perf_counter()
                    res = identify(model_problem, data, method=method, window=args.window,
                                   cutoff=args.cutoff,
                                   mass_scale=(method == "output-error" and mass != 0))
                    dt = time.perf_counter() - t1
                    k, of, dc, db, missing = errors(res, truth.robot)
                    ms = f"{res.mass_scale:.4f}" if res.mass_scale != 1.0 else "–"
                    row = (f"| {name} | {noise:g} | {'as written' if mass == 0 else f'× {1 + mass:g}'} "
                           f"| {method} | {k}/{of} | {100 * dc:.2f} % | {100 * db:.2f} % | {ms} | "
                           f"{dt:.1f} | {', '.join(missing) or '–'} |")
                    rows.append(row)
                    print(row, f"[{res.status}]", flush=True)
                    if method == "output-error" and mass == 0 and best is None:
                        best = res
                    if args.per_joint and mass == 0 and noise == args.noise[0]:
                        per_joint.append(joint_rows(name, method, res, truth.robot))
        if args.loop:
            from flexitraj.model.cache import cached_model
            rigid = ft.synthesize(truth, reference="rigid")
            true_ref = ft.synthesize(truth, reference="elastic", warm_start=rigid)
            e_true, _ = zmp_error(truth, true_ref, args.plant)
            loop_rows.append(f"| {name} | the true values | {1e3 * e_true:.4f} | – |")
            cases = [("the nominal values (the problem file's)", problem.robot)]
            if best is not None:
                cases.insert(0, (f"the identified values (output error, noise "
                                 f"{args.noise[0]:g} rad)", best.robot(problem.robot)))
            for label, robot in cases:
                ref = ft.synthesize(truth, reference="elastic", warm_start=rigid,
                                    estimate_model=cached_model(robot))
                e, _ = zmp_error(truth, ref, args.plant)
                loop_rows.append(f"| {name} | {label} | {1e3 * e:.4f} | {e / e_true - 1:+.1%} |")
            print("\n".join(loop_rows[-len(cases) - 1:]), flush=True)
    print()
    print("\n".join(rows))
    if args.loop:
        print()
        print("\n".join(loop_rows))
    if per_joint:
        print()
        print("| problem | method | joint | ΔC/C | σ_C/C | ΔBξ/Bξ | σ_Bξ/Bξ | identified |")
        print("|---|---|---|---:|---:|---:|---:|---|")
        for rows_ in per_joint:
            print("\n".join(rows_))
    return 0


if __name__ == "__main__":
    sys.exit(main())
