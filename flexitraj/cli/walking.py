"""The commands on a walk (``[task] kind = "walk"``): ``optimize`` and ``compare`` plan
its references (:func:`flexitraj.ocp.walking.synthesize_walk`) and save them with their
phases, metrics and figures; the closed loop of a walk is not in flexitraj yet."""
from __future__ import annotations

import shutil
import sys
import time
import zipfile

from flexitraj.cli.folders import (_both_references, _check_free, _check_results_root, _command,
                                   _comparison_folders, _publish_staged, _run_folder,
                                   _save_failed, _say, _stage, _write_view)
from flexitraj.description.validate import check_elastic_reference
from flexitraj.model.cache import cached_model
from flexitraj.errors import EXIT_FAILED, EXIT_OK, ProblemError, SolverError

#: the walk metrics a summary prints, with their units and scale
_LINES = (("cop_excursion_max", "max CoP° outside its sole (foot loaded >= 5 %)", 1e3, "mm"),
          ("cop_moment_excess_max", "max sole moment beyond its edge, per weight", 1e3, "mm"),
          ("zmp_outside_support_max", "max ZMP° outside the support polygon", 1e3, "mm"),
          ("closure_residual_max", "max closed-chain residual (double support)", 1e3, "mm"),
          ("sole_tilt_max", "max loaded-sole tilt", 1e3, "mrad"),
          ("sole_yaw_slip_max", "max turn of the other sole in double support", 1e3, "mrad"),
          ("min_normal_force", "least load of a foot in double support", 1.0, "N"),
          ("switch_jump_q", "max jump of q° at a switch", 1.0, "rad"),
          ("switch_jump_u", "max jump of u° at a switch", 1.0, "V"),
          ("periodic_residual_q", "periodic relabelling residual of q°", 1.0, "rad"),
          ("periodic_residual_u", "periodic relabelling residual of u°", 1.0, "V"))


def is_walk(problem) -> bool:
    """Whether ``problem``'s task is a walk."""
    return problem.task is not None and problem.task.walk is not None


def _check_scheme(args, problem) -> None:
    """Refuse (exit 2) the options a walk does not take."""
    scheme = getattr(args, "scheme", None)
    if scheme and scheme != "hermite-simpson":
        raise ProblemError(f"a walk is transcribed with hermite-simpson, not {scheme!r}",
                           file=problem.file, field="--scheme")
    if getattr(args, "end_refinement", None) is not None:
        raise ProblemError("a walk's grids are set per phase ([transcription] "
                           "end_refinement applies to its double supports at rest)",
                           file=problem.file, field="--end-refinement")


def _synthesize_walk(problem, args, kind, warm=None):
    from flexitraj.ocp.walking import synthesize_walk
    return synthesize_walk(problem, reference=kind, intervals=args.intervals,
                           verbose=not args.quiet, warm_start=warm,
                           progress=lambda line: _say(args, line))


def walk_summary(ref, metrics: dict) -> str:
    """A walk reference's solve and headline numbers, for the terminal."""
    st = ref.stats or {}
    lines = [ref.summary(),
             f"  IPOPT {ref.status}: {st.get('iterations')} iterations, solve "
             f"{st.get('solve_time', float('nan')):.2f} s, build "
             f"{st.get('nlp_build_time', float('nan')):.2f} s, {st.get('variables')} "
             f"variables, objective {st.get('objective', float('nan')):.6g}"]
    for key, label, scale, unit in _LINES:
        if key in metrics:
            lines.append(f"  {label}: {scale * metrics[key]:.4g} {unit}")
    return "\n".join(lines)


def _save_walk(folder, problem, args, ref, metrics):
    from flexitraj import plots
    from flexitraj.results.run import Run, save
    figs = plots.walk_figures(ref, foot=problem.robot.foot)
    run = Run(reference=ref, figures=figs, metrics={"reference": metrics},
              info={"command": _command(args)}, problem=problem)
    return save(run, folder, problem=problem, force=args.force)


def optimize_walk(args, problem) -> int:
    """``flexitraj optimize`` on a walk: its reference, saved with figures and metrics."""
    from flexitraj.analysis.walk import walk_metrics
    _check_scheme(args, problem)
    _check_results_root(args)
    if args.reference == "elastic":
        check_elastic_reference(problem)
    if getattr(args, "warm_start", None):
        raise ProblemError("a walk warm-starts from its own rigid walk (--warm-start takes "
                           "half-step runs)", file=problem.file, field="--warm-start")
    folder = _run_folder(args, problem, args.reference)
    if args.run and not args.force:
        _check_free(folder)
    try:
        ref = _synthesize_walk(problem, args, args.reference)
    except SolverError as exc:
        _save_failed(exc, args, problem, args.reference)
        raise
    met = walk_metrics(ref, foot=problem.robot.foot)
    print(walk_summary(ref, met))
    print(f"saved {_save_walk(folder, problem, args, ref, met)}")
    return EXIT_OK


def walk_table(metrics: dict) -> str:
    """A markdown table of walk metrics, one column per reference."""
    kinds = list(metrics)
    rows = [("solve time [s]", "solve_time", 1.0), ("IPOPT iterations", "iterations", 1.0)]
    rows += [(f"{label} [{unit}]", key, scale) for key, label, scale, unit in _LINES]
    out = ["| metric | " + " | ".join(kinds) + " |", "|---|" + "---:|" * len(kinds)]
    for label, key, scale in rows:
        if not any(key in metrics[k] for k in kinds):
            continue
        cells = []
        for k in kinds:
            v = metrics[k].get(key)
            cells.append("" if v is None else (f"{int(v)}" if key == "iterations"
                                               else f"{scale * float(v):.4g}"))
        out.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(out)


_TRACKING = (("zmp_error_max", "max ZMP error", 1e3, "mm"),
             ("zmp_error_rms", "RMS ZMP error", 1e3, "mm"),
             ("left_cop_error_max", "max left CoP error", 1e3, "mm"),
             ("right_cop_error_max", "max right CoP error", 1e3, "mm"),
             ("left_cop_edge_time", "left CoP on its sole's edge", 1.0, "s"),
             ("right_cop_edge_time", "right CoP on its sole's edge", 1.0, "s"),
             ("link_error_max", "max link error", 1e3, "mrad"),
             ("motor_error_max", "max motor error", 1e3, "mrad"),
             ("slip_max", "max foot slip", 1e3, "mm"),
             ("fall_time", "fell at", 1.0, "s"))


def closed_loop_walk(problem, ref, args):
    """``(sim, metrics)``: the walk ``ref`` tracked on ``args.plant`` (default flexitraj's)
    under the problem's law, and its tracking metrics
    (:func:`flexitraj.analysis.walk.walk_tracking_metrics`, on the floor also ``fell``,
    ``fall_time``, ``slip_max``)."""
    from flexitraj.analysis.walk import walk_tracking_metrics
    from flexitraj.simulation.simulator import simulate
    plant = getattr(args, "plant", None) or "flexitraj"
    dt = float(problem.control.dt)
    for row in ref.phase_table():
        for t in (row["t0"], row["t1"]):
            if abs(round(t / dt) * dt - t) > 1e-9:
                raise ProblemError(f"the walk's phases switch at {t:g} s, not on the control "
                                   f"grid of {dt:g} s", file=problem.file, table="control",
                                   field="dt")
    _say(args, f"simulating the {ref.kind} walk on the {plant} plant under the "
               f"{problem.control.law} law")
    try:
        sim = simulate(problem, ref, plant=plant, verbose=not args.quiet)
    except ValueError as exc:
        if str(exc).startswith("plant"):
            raise ProblemError(str(exc), field="--plant") from None
        raise ProblemError(f"the walk does not fit this problem ({exc})", file=problem.file,
                           field="--reference-result") from None
    met = walk_tracking_metrics(sim, foot=problem.robot.foot, root=ref.stats["root_side"],
                                weight=ref.weight)
    met["success"] = bool(sim.success)
    met["status"] = sim.status
    if sim.plant == "mujoco-floor":
        met["fell"] = bool(sim.extra["fell"])
        met["fall_time"] = sim.extra["fall_time"]
        met["slip_max"] = max(sim.extra["slip_max"].values())
        met["contacts"] = sim.extra["contacts"]
    return sim, met


def tracking_table(metrics: dict) -> str:
    """A markdown table of closed-loop walk metrics, one column per run."""
    kinds = list(metrics)
    out = ["| closed loop | " + " | ".join(kinds) + " |", "|---|" + "---:|" * len(kinds)]
    out.append("| status | " + " | ".join(str(metrics[k].get("status")) for k in kinds) + " |")
    for key, label, scale, unit in _TRACKING:
        if not any(metrics[k].get(key) is not None for k in kinds):
            continue
        cells = ["" if metrics[k].get(key) is None else f"{scale * float(metrics[k][key]):.4g}"
                 for k in kinds]
        out.append(f"| {label} [{unit}] | " + " | ".join(cells) + " |")
    return "\n".join(out)


def simulate_walk_command(args, problem) -> int:
    """``flexitraj simulate`` on a walk: the reference (``--reference-result`` of a saved
    walk, or solved), tracked on ``--plant``; the table, and a run folder with the
    reference, the tracking metrics and the figure of the ZMP and the feet over time."""
    from flexitraj import plots
    from flexitraj.analysis.walk import walk_metrics
    from flexitraj.results.run import Run, load, save
    _check_scheme(args, problem)
    _check_results_root(args)
    if args.run and not args.force:
        _check_free(_run_folder(args, problem, "simulate"))
    if args.reference_result:
        try:
            ref = load(args.reference_result).reference
        except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
            raise ProblemError(f"cannot load the run: {exc}", field="--reference-result") \
                from None
        if ref is None or not hasattr(ref, "phase_table"):
            raise ProblemError(f"{args.reference_result} holds no walk",
                               field="--reference-result")
        joints = tuple(cached_model(problem.robot).joint_names)
        if tuple(ref.joint_names) != joints:
            raise ProblemError(f"{args.reference_result} is a walk of other joints "
                               f"({len(ref.joint_names)}, not this robot's {len(joints)})",
                               file=problem.file, field="--reference-result")
    else:
        if args.reference == "elastic":
            check_elastic_reference(problem)
        ref = _synthesize_walk(problem, args, args.reference)
    sim, met = closed_loop_walk(problem, ref, args)
    table = tracking_table({f"{ref.kind} on {sim.plant}": met})
    print(table)
    folder = _run_folder(args, problem, f"simulate-{ref.kind}")
    figs = plots.walk_figures(ref, foot=problem.robot.foot)
    figs["walk_tracking"] = plots.plot_walk_tracking({f"{ref.kind} reference": sim})
    figs["walk_top_run"] = plots.plot_walk_top(ref, foot=problem.robot.foot, run=sim)
    run = Run(reference=ref, figures=figs,
              metrics={"reference": walk_metrics(ref, foot=problem.robot.foot),
                       "closed_loop": met},
              info={"command": _command(args), "plant": sim.plant, "law": sim.law,
                    "table_markdown": table}, problem=problem)
    path = save(run, folder, problem=problem, force=args.force)
    _walk_view(path, args, problem, {f"{ref.kind} walk": ref})
    print(f"saved {path}" + ("" if sim.success else " (closed loop failed)"))
    if not sim.success:
        print(f"flexitraj: failed: the walk's closed loop {sim.status}: {sim.message}",
              file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def compare_walk(args, problem) -> int:
    """``flexitraj compare`` on a walk: the rigid and the elastic reference (warm-started
    from the rigid one), each saved as a run, and a comparison folder with their table and
    figures (ZMP° of both from above, q° of both, u° of both)."""
    from flexitraj.analysis.walk import walk_metrics
    from flexitraj.results.run import Run, save
    from flexitraj.results.store import write_text
    _check_scheme(args, problem)
    check_elastic_reference(problem)
    _check_results_root(args)
    t0 = time.perf_counter()
    refs = _both_references(args, problem, _synthesize_walk)
    metrics = {k: walk_metrics(r, foot=problem.robot.foot) for k, r in refs.items()}
    for k, r in refs.items():
        print(walk_summary(r, metrics[k]))
    sims, loops = {}, {}
    for k, r in refs.items():          # a failed closed loop is a result of the comparison
        try:
            sims[k], loops[k] = closed_loop_walk(problem, r, args)
        except SolverError as exc:
            loops[k] = {"success": False, "status": exc.status, "message": str(exc)}
            print(f"flexitraj: the {k} walk's closed loop failed: {exc}", file=sys.stderr)
    folder, runs = _comparison_folders(args, problem, refs)
    stage = _stage(folder)
    try:
        for k, r in refs.items():
            _save_walk(stage / runs[k].name, problem, args, r, metrics[k])
        table = walk_table(metrics)
        if loops:
            table += "\n\n" + tracking_table({f"{k} reference": m for k, m in loops.items()})
            for k in loops:
                metrics[k] = dict(metrics[k], closed_loop=loops[k])
        figures = compare_figures(refs, problem.robot.foot)
        if sims:
            from flexitraj import plots
            figures["walk_tracking"] = plots.plot_walk_tracking(
                {f"{k} reference": sm for k, sm in sims.items()})
            for k, sm in sims.items():
                figures[f"walk_top_{k}_run"] = plots.plot_walk_top(
                    refs[k], foot=problem.robot.foot, run=sm)
        run = Run(figures=figures, metrics=metrics, problem=problem,
                  info={"runs": {k: str(v) for k, v in runs.items()}, "walk": True,
                        "table_markdown": table, "command": _command(args)})
        inner = save(run, stage / folder.name, problem=problem)
        write_text(inner / "metrics.md", table + "\n")
        for k in refs:
            _publish_staged(stage / runs[k].name, runs[k], args.force)
        _publish_staged(inner, folder, args.force)
        _walk_view(folder, args, problem, refs)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    print(table)
    print(f"compare finished in {time.perf_counter() - t0:.1f} s; saved {folder} "
          f"(and {', '.join(str(v) for v in runs.values())})")
    return EXIT_OK


def _walk_view(folder, args, problem, refs: dict) -> None:
    """The 3D view of the walks ``refs`` (``{label: walk}``, each on its footsteps) in
    ``folder/view.html``, as the half step's runs write theirs (``--no-view``: none)."""
    if len(refs) == 1:
        _write_view(folder, args, problem, reference=next(iter(refs.values())))
    else:
        _write_view(folder, args, problem, runs={k: (r, None) for k, r in refs.items()})


def compare_figures(refs: dict, foot) -> dict:
    """The figures of a walk comparison from its references (``{kind: walk}``)."""
    from flexitraj import plots
    labels = {f"{k} reference": r for k, r in refs.items()}
    figs = {"walk_zmp_overlay": plots.plot_walk_zmp_paths(labels, foot=foot),
            "walk_q_overlay": plots.plot_walk_joints({f"{k} q°": r for k, r in refs.items()},
                                                     key="q")}
    if "elastic" in refs:
        figs["walk_u_overlay"] = plots.plot_walk_joints(
            {f"{k} u°": r for k, r in refs.items()}, key="u",
            title="u° [V] of the walk: rigid (u = I a + B v + S P) and elastic references")
    return figs


def no_closed_loop(problem) -> None:
    """``compare --laws`` (the laws-and-estimates table) is the half step's."""
    if is_walk(problem):
        raise ProblemError("compare --laws is the half step's: a walk is compared under one "
                           "law at a time ([control] law, flexitraj compare)",
                           file=problem.file, table="task", field="kind")


__all__ = ["closed_loop_walk", "compare_walk", "is_walk", "no_closed_loop", "optimize_walk",
           "simulate_walk_command", "tracking_table", "walk_summary", "walk_table"]
