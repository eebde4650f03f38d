"""Regenerate the figures and tables of docs/mujoco.md, "The true robot in MuJoCo".

    python docs/make_floor_figures.py [--problem problems/halfstep13.toml ...]
                                      [--out docs/figures] [--results FOLDER]

For each problem, runs ``flexitraj compare PROBLEM --plant mujoco-floor`` (both
references, tracked by the robot standing on a floor in MuJoCo; ≈ 1 min) into a
temporary results folder (or ``--results``, to keep it), copies the floor figure
(``plots.plot_floor``: stance-foot tilt and centre of pressure over time for both
references) to ``--out/floor_<problem>.png`` and the stick figures of the runs
(``plots.plot_floor_stick``) to ``--out/floor_stick_<problem>.png``, and prints the
metrics table (Markdown).
Default problems: halfstep13 and halfstep13_compliant (the standing-or-falling case).

Then (unless ``--no-agreement``) the agreement of the welded MuJoCo plant with
flexitraj's simulator: for halfstep13 and halfstep13_soft, both references, 0.75 s,
max |q - q_mujoco| and max |ZMP - ZMP_mujoco| (ZMP from MuJoCo's cfrc_int), as a
Markdown table.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from make_figures import MAX_BYTES, compact_png  # noqa: E402

DEFAULT = ("problems/halfstep13.toml", "problems/halfstep13_compliant.toml")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--problem", action="append", help="problem file (repeatable)")
    p.add_argument("--out", default=str(ROOT / "docs" / "figures"))
    p.add_argument("--results", help="keep the compare runs in this results root")
    p.add_argument("--no-agreement", action="store_true",
                   help="skip the welded agreement table")
    args = p.parse_args(argv)

    from flexitraj.cli import parser as cli
    from flexitraj import load_problem

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rc_all = 0
    with tempfile.TemporaryDirectory(prefix="flexitraj-floor-") as tmp:
        results = Path(args.results) if args.results else Path(tmp)
        for prob in args.problem or DEFAULT:
            problem = Path(prob)
            if not problem.is_absolute() and not problem.exists():
                problem = ROOT / problem
            name = load_problem(problem).name
            run = f"floor-{time.strftime('%Y%m%d-%H%M%S')}"
            cmd = ["compare", str(problem), "--plant", "mujoco-floor", "--results",
                   str(results), "--run", run, "--quiet"]
            print("flexitraj " + " ".join(cmd), flush=True)
            rc = cli.main(cmd)
            folder = results / name / run
            if not (folder / "metrics.md").exists():
                print(f"make_floor_figures: flexitraj compare failed (exit {rc}); "
                      f"figures of {name} not updated", file=sys.stderr)
                rc_all = rc_all or rc or 1
                continue
            if rc != 0:      # a simulation failed (e.g. MuJoCo gave up on a fall): shown
                print(f"make_floor_figures: compare exit {rc} (see the table)", file=sys.stderr)
            for fig, stem in (("floor", f"floor_{name}"), ("floor_stick", f"floor_stick_{name}")):
                dst = out / f"{stem}.png"
                size = compact_png(folder / "figures" / f"{fig}.png", dst)
                print(f"  {dst}: {size / 1e3:.0f} kB")
                if size > MAX_BYTES:
                    print(f"make_floor_figures: {dst} larger than {MAX_BYTES // 1000} kB",
                          file=sys.stderr)
                    rc_all = 1
            print(f"\nmetrics of {name} on the floor (for the README):\n")
            print((folder / "metrics.md").read_text(encoding="utf-8"))
    if not args.no_agreement:
        print(agreement_table())
    return rc_all


def agreement_table(names=("halfstep13", "halfstep13_soft")) -> str:
    """Markdown table: flexitraj's simulator against the welded MuJoCo plant."""
    import numpy as np

    import flexitraj as ft
    lines = ["| problem | reference | max \\|q − q_mujoco\\| [rad] | "
             "max \\|ZMP − ZMP_mujoco\\| [mm] | flexitraj / MuJoCo wall time [s] |",
             "|---|---|---:|---:|---:|"]
    for name in names:
        problem = ft.load_problem(ROOT / "problems" / f"{name}.toml")
        rigid = ft.synthesize(problem, reference="rigid")
        refs = {"rigid": rigid,
                "elastic": ft.synthesize(problem, reference="elastic", warm_start=rigid)}
        for kind, ref in refs.items():
            a = ft.simulate(problem, ref)
            b = ft.simulate(problem, ref, plant="mujoco")
            if not (a.success and b.success):
                lines.append(f"| {name} | {kind} | failed: {a.status} / {b.status} | | |")
                continue
            lines.append(f"| {name} | {kind} | {np.max(np.abs(a.q - b.q)):.1e} | "
                         f"{1e3 * np.max(np.abs(a.zmp - b.zmp)):.1e} | "
                         f"{a.wall_time:.2f} / {b.wall_time:.2f} |")
    return "\nwelded agreement (0.75 s, 1 ms ZOH, RK4 8 x 125 µs in both):\n\n" + "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
