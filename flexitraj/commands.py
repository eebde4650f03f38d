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
    lines = [f"{ref.kind} reference: {ref.status}, {st.get('iterations')} iterations, "
             f"NLP build {st.get('nlp_build_time', 0):.2f} s, solve {st.get('solve_time', 0):.2f} s",
             f"  objective {st.get('objective', float('nan')):.6g}",
             f"  max ZMP excursion from the foot {1e3 * met['zmp_excursion']:.3f} mm",
             f"  swing point error at A / B {1e3 * met['swing_error_start']:.3f} / "
             f"{1e3 * met['swing_error_end']:.3f} mm",
             f"  max dynamics residual (eqs. 14-17) {met['dynamics_residual']:.2e} of the peak load"]
    return "\n".join(lines)


def _synthesize(problem, args, kind, warm=None):
    from .ocp import synthesize
    return synthesize(problem, reference=kind, intervals=args.intervals, scheme=args.scheme,
                      verbose=not args.quiet, warm_start=warm)


def _save_failed(exc: SolverError, args, problem, kind):
    """Keep the diagnostics of a failed solve in a folder marked failed."""
    from .io import save
    if exc.result is None:
        return
    folder = _run_folder(args, problem, f"{kind}-failed")
    try:
        save(exc.result, folder, problem=problem, force=args.force)
        print(f"diagnostics (last iterate, marked failed) in {folder}", file=sys.stderr)
    except Exception as err:  # never hide the solver failure behind a saving problem
        print(f"could not save diagnostics: {err}", file=sys.stderr)


def optimize(args) -> int:
    from .io import load, save
    problem = _problem(args)
    warm = None
    if args.warm_start:
        warm = load(args.warm_start).reference
    folder = _run_folder(args, problem, args.reference)
    try:
        ref = _synthesize(problem, args, args.reference, warm)
    except SolverError as exc:
        _save_failed(exc, args, problem, args.reference)
        raise
    print(_reference_summary(ref, problem))
    save(ref, folder, problem=problem, force=args.force)
    print(f"saved {folder}")
    return EXIT_OK


def simulate(args) -> int:
    from .analysis import tracking_metrics
    from .io import load, save
    from .simulate import simulate as run_sim
    problem = _problem(args)
    if args.reference_result:
        ref = load(args.reference_result).reference
    else:
        try:
            ref = _synthesize(problem, args, args.reference)
        except SolverError as exc:
            _save_failed(exc, args, problem, args.reference)
            raise
    sim = run_sim(problem, ref, verbose=not args.quiet)
    folder = _run_folder(args, problem, f"simulate-{ref.kind}")
    save(sim, folder, problem=problem, force=args.force, reference=ref)
    met = tracking_metrics(ref, sim)
    _print_metrics({ref.kind: met})
    print(f"saved {folder}")
    if not sim.success:
        print(f"flexitraj: failed: simulation {sim.status} at t = {sim.t_fail:.4f} s: {sim.message}",
              file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def _print_metrics(results: dict) -> None:
    from .analysis import comparison_table, to_markdown
    print(to_markdown(comparison_table(results)))


def compare(args) -> int:
    from .analysis import comparison_table, to_csv, to_markdown, tracking_metrics
    from .io import save_comparison
    from .simulate import simulate as run_sim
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
    sims, metrics = {}, {}
    for kind, ref in refs.items():
        sims[kind] = run_sim(problem, ref, verbose=not args.quiet)
        metrics[kind] = tracking_metrics(ref, sims[kind])
    folder = _run_folder(args, problem, "compare")
    save_comparison(refs, sims, metrics, folder, problem=problem, force=args.force)
    print(to_markdown(comparison_table(metrics)))
    print(f"compare finished in {time.perf_counter() - t0:.1f} s; saved {folder}")
    failed = [k for k, s in sims.items() if not s.success]
    if failed:
        print(f"flexitraj: failed: the simulation of the {', '.join(failed)} reference diverged",
              file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def plot(args) -> int:
    from .io import load, redraw
    rec = load(args.result)
    out = redraw(rec, args.result)
    print(f"wrote {len(out)} figures to {Path(args.result) / 'figures'}")
    return EXIT_OK
