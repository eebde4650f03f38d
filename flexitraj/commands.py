"""The work behind each command-line command (the CLI module only parses)."""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from .description import load_problem
from .dynamics import build_model
from .errors import ProblemError, SolverError

EXIT_OK, EXIT_FAILED = 0, 3


def _problem(args):
    return load_problem(args.problem, overrides=args.overrides)


def model(args) -> int:
    from .report import structure_markdown, structure_text
    problem = _problem(args)
    m = build_model(problem.robot)
    if args.markdown or args.latex:
        print(structure_markdown(m, latex=args.latex))
    else:
        print(structure_text(m))
    return EXIT_OK


def export_urdf(args) -> int:
    from .urdf import to_urdf
    problem = _problem(args)
    text = to_urdf(problem.robot, mujoco=args.mujoco)
    if args.output:
        out = Path(args.output)
        tmp = out.with_name(out.name + ".tmp")
        tmp.write_text(text)
        tmp.replace(out)
        print(f"wrote {out}")
    else:
        sys.stdout.write(text)
    return EXIT_OK


def _run_folder(args, problem, kind):
    from .io import new_run_name, run_folder
    name = args.run or new_run_name(kind)
    return run_folder(problem.name, name, root=args.results)


def _reference_summary(ref, problem) -> str:
    from .analysis import reference_metrics
    met = reference_metrics(ref, problem)
    st = ref.stats
    return "\n".join([
        f"{ref.kind} reference: {ref.status}, {st.get('iterations')} iterations, "
        f"NLP build {st.get('nlp_build_time', 0):.2f} s, solve {st.get('solve_time', 0):.2f} s, "
        f"objective {st.get('objective', float('nan')):.6g}",
        f"  max ZMP excursion from the foot {1e3 * met['zmp_excursion_max']:.3f} mm, "
        f"swing point error at A / B {1e3 * met.get('swing_error_A', 0):.3f} / "
        f"{1e3 * met.get('swing_error_B', 0):.3f} mm, "
        f"max residual of eqs. 14-17 {met['residual_max']:.2e} of the peak load torque"])


def _synthesize(problem, args, kind, warm=None):
    from .ocp import synthesize
    return synthesize(problem, reference=kind, intervals=args.intervals, scheme=args.scheme,
                      verbose=not args.quiet, warm_start=warm)


def _save_failed(exc: SolverError, args, problem, kind):
    """Keep the diagnostics of a failed solve (the last iterate) in a folder marked failed."""
    from .io import Run, save
    if exc.result is None:
        return
    folder = _run_folder(args, problem, f"{kind}-failed")
    try:
        save(Run(reference=exc.result, info={"error": str(exc)}, problem=problem), folder,
             problem=problem, force=args.force)
        print(f"diagnostics (last iterate, marked failed) in {folder}", file=sys.stderr)
    except Exception as err:  # never hide the solver failure behind a saving problem
        print(f"could not save diagnostics: {err}", file=sys.stderr)


def _save_run(folder, problem, args, *, reference=None, simulation=None, figures=None,
              metrics=None, info=None):
    from . import plots
    from .io import Run, save
    figs = figures if figures is not None else plots.standard_figures(
        reference, simulation, problem=problem)
    run = Run(reference=reference, simulation=simulation, figures=figs, metrics=metrics or {},
              info=dict(info or {}, command=" ".join(sys.argv)), problem=problem)
    path = save(run, folder, problem=problem, force=args.force)
    return path


def optimize(args) -> int:
    from .io import load
    problem = _problem(args)
    warm = load(args.warm_start).reference if args.warm_start else None
    folder = _run_folder(args, problem, args.reference)
    try:
        ref = _synthesize(problem, args, args.reference, warm)
    except SolverError as exc:
        _save_failed(exc, args, problem, args.reference)
        raise
    print(_reference_summary(ref, problem))
    print(f"saved {_save_run(folder, problem, args, reference=ref)}")
    return EXIT_OK


def _simulate(problem, ref, args):
    from .simulate import simulate as run_sim
    sim = run_sim(problem, ref, verbose=not args.quiet)
    return sim


def _sim_failure(sim) -> str:
    return f"simulation {sim.status} at t = {sim.t_fail:.4f} s: {sim.message}"


def simulate(args) -> int:
    from .analysis import comparison_table, to_markdown, tracking_metrics
    from .io import load
    problem = _problem(args)
    if args.reference_result:
        ref = load(args.reference_result).reference
    else:
        try:
            ref = _synthesize(problem, args, args.reference)
        except SolverError as exc:
            _save_failed(exc, args, problem, args.reference)
            raise
        print(_reference_summary(ref, problem))
    sim = _simulate(problem, ref, args)
    met = tracking_metrics(ref, sim, foot=problem.robot.foot)
    folder = _run_folder(args, problem, f"simulate-{ref.kind}")
    print(to_markdown(comparison_table({ref.kind: met})))
    print(f"saved {_save_run(folder, problem, args, reference=ref, simulation=sim)}")
    if not sim.success:
        print(f"flexitraj: failed: {_sim_failure(sim)}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def compare(args) -> int:
    """Both references, both simulated on the true elastic robot; figures and a table."""
    from . import plots
    from .analysis import comparison_table, to_csv, to_markdown, tracking_metrics
    problem = _problem(args)
    t0 = time.perf_counter()
    refs = {}
    try:
        refs["rigid"] = _synthesize(problem, args, "rigid")
        refs["elastic"] = _synthesize(problem, args, "elastic", refs["rigid"])
    except SolverError as exc:
        _save_failed(exc, args, problem, "compare")
        raise
    for ref in refs.values():
        print(_reference_summary(ref, problem))
    name = args.run or _run_folder(args, problem, "compare").name
    sims, metrics, runs = {}, {}, {}
    for kind, ref in refs.items():
        sims[kind] = _simulate(problem, ref, args)
        metrics[kind] = tracking_metrics(ref, sims[kind], foot=problem.robot.foot)
        from .io import run_folder
        runs[kind] = _save_run(run_folder(problem.name, f"{name}-{kind}", root=args.results),
                               problem, args, reference=ref, simulation=sims[kind])
    rows = comparison_table(metrics)
    table = to_markdown(rows)
    overlay = plots.plot_zmp_paths({f"{k} reference": s for k, s in sims.items()},
                                   foot=problem.robot.foot,
                                   title=f"{problem.name}: ZMP of the elastic robot")
    from .io import run_folder
    folder = run_folder(problem.name, name, root=args.results)
    path = _save_run(folder, problem, args, figures={"zmp_overlay": overlay},
                     metrics=metrics, info={"runs": {k: str(v) for k, v in runs.items()},
                                            "table_markdown": table})
    to_csv(rows, path / "metrics.csv")
    (path / "metrics.md").write_text(table + "\n")
    print(table)
    print(f"compare finished in {time.perf_counter() - t0:.1f} s; saved {path} "
          f"(and {', '.join(str(v) for v in runs.values())})")
    failed = [k for k, s in sims.items() if not s.success]
    if failed:
        for k in failed:
            print(f"flexitraj: failed: {k} reference: {_sim_failure(sims[k])}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def plot(args) -> int:
    from . import plots
    from .io import load, save
    rec = load(args.result)
    run = rec.to_run()
    if run.reference is not None:
        run.figures.update(plots.standard_figures(run.reference, run.simulation,
                                                  problem=rec.problem))
    save(run, args.result, problem=rec.problem, force=True)
    print(f"wrote {len(run.figures)} figures to {Path(args.result) / 'figures'}")
    return EXIT_OK
