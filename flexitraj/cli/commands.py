"""The work behind each command-line command (the CLI module only parses)."""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
import zipfile
from pathlib import Path

from flexitraj.description.validate import check_elastic_reference, load_problem
from flexitraj.model.dynamics import build_model
from flexitraj.errors import (EXIT_FAILED, EXIT_INPUT, EXIT_INTERRUPTED, EXIT_OK, ProblemError,
                              SolverError)
from flexitraj.cli.folders import (_both_references, _check_free, _check_results_root,
                                   _command, _comparison_folders, _mark_failed,
                                   _publish_staged, _run_folder, _save_failed, _say, _stage,
                                   _write_view)
from flexitraj.cli.identify import excite, identify   # noqa: F401  (the commands)


def _problem(args):
    return load_problem(args.problem, overrides=args.overrides)


def model(args) -> int:
    from flexitraj.model.report import structure_markdown, structure_text
    problem = _problem(args)
    m = build_model(problem.robot)
    if args.markdown or args.latex:
        print(structure_markdown(m, latex=args.latex))
    else:
        print(structure_text(m))
    return EXIT_OK


def export_urdf(args) -> int:
    from flexitraj.export.urdf import to_urdf
    problem = _problem(args)
    return _write_output(to_urdf(problem.robot, mujoco=args.mujoco), args.output, "URDF")


def export_mjcf(args) -> int:
    from flexitraj.export.mjcf import to_mjcf
    problem = _problem(args)
    return _write_output(to_mjcf(problem, floor=args.floor), args.output, "MJCF")


def _write_output(text: str, output: str | None, what: str) -> int:
    """``text`` into the file ``output`` (atomically: a hidden temporary renamed into
    place), or to stdout without one; a path that cannot be written is the user's error
    (exit 2)."""
    if output:
        out = Path(output)
        tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
        try:
            tmp.write_text(text)
            tmp.replace(out)
        except OSError as exc:   # e.g. a missing folder: the user's path, exit 2
            tmp.unlink(missing_ok=True)
            raise ProblemError(f"cannot write the {what}: {exc.strerror or exc}",
                               file=str(out), field="--output") from None
        print(f"wrote {out}")
    else:
        sys.stdout.write(text)
    return EXIT_OK


def _metrics(ref, sim, problem) -> dict:
    """Tracking metrics, and the floor's (foot tilt, lift-off, slip, fall, CoP error)."""
    from flexitraj.analysis.metrics import floor_metrics, tracking_metrics
    return {**tracking_metrics(ref, sim, foot=problem.robot.foot), **floor_metrics(ref, sim)}


def _load_run(path, option, *, need_reference=True):
    """A saved run given on the command line; a missing, unfinished or foreign folder is
    the user's error (exit 2), not a traceback."""
    from flexitraj.results.run import load
    try:
        rec = load(path)
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
        raise ProblemError(f"cannot load the run: {exc}", field=option) from None
    if need_reference and rec.reference is None:
        raise ProblemError(f"{path} holds no reference", field=option)
    if need_reference and hasattr(rec.reference, "phase_table"):
        raise ProblemError(f"{path} holds a walk, not a half-step reference", field=option)
    return rec


def _reference_summary(ref, problem) -> str:
    from flexitraj.analysis.metrics import reference_metrics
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


def _no_walk(problem) -> None:
    """``compare --laws`` is the half step's (:func:`flexitraj.cli.walking.no_closed_loop`)."""
    from flexitraj.cli.walking import no_closed_loop
    no_closed_loop(problem)


def _synthesize(problem, args, kind, warm=None):
    from flexitraj.ocp.synthesis import synthesize
    return synthesize(problem, reference=kind, intervals=args.intervals, scheme=args.scheme,
                      end_refinement=getattr(args, "end_refinement", None),
                      verbose=not args.quiet, warm_start=warm,
                      progress=lambda line: _say(args, line))


def _save_run(folder, problem, args, *, reference=None, simulation=None, figures=None,
              metrics=None, info=None):
    from flexitraj import plots
    from flexitraj.results.run import Run, save
    figs = figures if figures is not None else plots.standard_figures(
        reference, simulation, problem=problem)
    run = Run(reference=reference, simulation=simulation, figures=figs, metrics=metrics or {},
              info=dict(info or {}, command=_command(args)), problem=problem)
    path = save(run, folder, problem=problem, force=args.force)
    return path


def optimize(args) -> int:
    problem = _problem(args)
    if problem.task is not None and problem.task.walk is not None:
        from flexitraj.cli.walking import optimize_walk
        return optimize_walk(args, problem)
    _check_results_root(args)
    if args.reference == "elastic":
        check_elastic_reference(problem)
    warm = _load_run(args.warm_start, "--warm-start").reference if args.warm_start else None
    folder = _run_folder(args, problem, args.reference)
    if args.run and not args.force:
        _check_free(folder)
    try:
        ref = _synthesize(problem, args, args.reference, warm)
    except SolverError as exc:
        _save_failed(exc, args, problem, args.reference)
        raise
    print(_reference_summary(ref, problem))
    print(f"saved {_save_run(folder, problem, args, reference=ref)}")
    return EXIT_OK


def _simulate(problem, ref, args):
    """Simulate; a failure before the first step (e.g. no closed-loop equilibrium) keeps
    the reference as diagnostics in a folder marked failed."""
    from flexitraj.simulation.simulator import simulate as run_sim
    plant = getattr(args, "plant", None) or "flexitraj"
    _say(args, f"simulating the {ref.kind} reference on the {plant} plant under the "
               f"{problem.control.law} law")
    try:
        return run_sim(problem, ref, verbose=not args.quiet, plant=plant)
    except SolverError as exc:
        _save_failed(SolverError(f"simulation: {exc}", status=exc.status, result=ref), args,
                     problem, f"simulate-{ref.kind}")
        raise
    except ValueError as exc:       # a reference of another configuration
        raise ProblemError(f"the reference does not fit this problem ({exc})",
                           file=problem.file, field="--reference-result") from None


def _sim_failure(sim) -> str:
    head = f"simulation {sim.status}"
    if sim.t_fail is not None:
        head += f" at t = {sim.t_fail:.4f} s"
    detail = str(sim.message or "")
    # the simulator's message usually starts with the status and the time again
    m = re.match(rf"{re.escape(str(sim.status))} at t = [0-9.eE+-]+ s\s*", detail)
    if m:
        detail = detail[m.end():]
    if not detail:
        return head
    return f"{head} {detail}" if detail.startswith("(") else f"{head}: {detail}"


def simulate(args) -> int:
    from flexitraj.analysis.metrics import comparison_table, to_markdown
    problem = _problem(args)
    if problem.task is not None and problem.task.walk is not None:
        from flexitraj.cli.walking import simulate_walk_command
        return simulate_walk_command(args, problem)
    _check_results_root(args)
    if args.run and not args.force:
        _check_free(_run_folder(args, problem, "simulate"))
    if args.reference_result:
        ref = _load_run(args.reference_result, "--reference-result").reference
    else:
        if args.reference == "elastic":
            check_elastic_reference(problem)
        _say(args, f"no --reference-result: solving the {args.reference} reference first "
                   f"(as optimize --reference {args.reference} does)")
        try:
            ref = _synthesize(problem, args, args.reference)
        except SolverError as exc:
            _save_failed(exc, args, problem, args.reference)
            raise
        print(_reference_summary(ref, problem))
    sim = _simulate(problem, ref, args)
    met = _metrics(ref, sim, problem)
    folder = _run_folder(args, problem, f"simulate-{ref.kind}")
    print(to_markdown(comparison_table({ref.kind: met})))
    path = _save_run(folder, problem, args, reference=ref, simulation=sim)
    _write_view(path, args, problem, reference=ref, simulation=sim)
    print(f"saved {path}" + ("" if sim.success else " (marked failed)"))
    if not sim.success:
        print(f"flexitraj: failed: {_sim_failure(sim)}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def compare(args) -> int:
    """Both references, both simulated on the true elastic robot; figures and a table.
    With ``--laws``: the control-law comparison of :mod:`flexitraj.sweep.law_comparison`."""
    if getattr(args, "laws", None) is not None:
        _no_walk(_problem(args))
        return laws(args)
    if getattr(args, "identified", None):
        raise ProblemError("--identified is an estimate of the laws table: give --laws "
                           "(and --out)", field="--identified")
    problem = _problem(args)
    if problem.task is not None and problem.task.walk is not None:
        from flexitraj.cli.walking import compare_walk
        return compare_walk(args, problem)
    check_elastic_reference(problem)
    _check_results_root(args)
    t0 = time.perf_counter()
    refs = _both_references(args, problem, _synthesize)
    for ref in refs.values():
        print(_reference_summary(ref, problem))
    folder, runs = _comparison_folders(args, problem, refs)
    # the three folders are staged together and published together, the comparison's own
    # folder last (its presence marks a finished comparison; its meta.json lists the runs)
    stage = _stage(folder)
    try:
        return _compare_staged(args, problem, refs, stage, folder, runs, t0)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


#: the stick-figure animation of a comparison's elastic reference (``figures/``)
COMPARE_GIF = "halfstep.gif"


def _compare_figures(name: str, foot, sims: dict) -> dict:
    """The figures of a comparison folder from its simulations (``{kind: simulation}``):
    the ZMP overlay and, for floor runs (with a centre of pressure), the floor figures."""
    from flexitraj import plots
    runs = {f"{k} reference": s for k, s in sims.items()}
    figures = {"zmp_overlay": plots.plot_zmp_paths(
        runs, foot=foot, title=f"{name}: ZMP of the elastic robot")}
    if sims and all(getattr(s, "cop", None) is not None for s in sims.values()):
        figures["floor"] = plots.plot_floor(
            runs, foot=foot,
            title=f"{name} on the floor: stance-foot tilt and centre of pressure")
        figures["floor_stick"] = plots.plot_floor_stick(
            runs, title=f"{name} on the floor, seen from the front (later: darker)")
    return figures


def _stick_gif(reference, path: Path, problem) -> None:
    """The animated stick figure of ``reference`` (the swing point traced)."""
    from flexitraj import plots
    task = getattr(problem, "task", None)
    trace = (task.swing_point,) if task is not None else ()
    foot = problem.robot.foot if problem is not None else None
    plots.animate_stick_figure(reference, path, trace=trace, foot=foot)


def _add_figure_entries(path: Path, names) -> None:
    """Add ``names`` (files of ``path/figures``) to the ``figures`` of ``path/meta.json``
    (those it lists are kept, in their order)."""
    from flexitraj.results.store import dumps, write_text
    meta = json.loads((path / "meta.json").read_text(encoding="utf-8"))
    listed = list(meta.get("figures") or [])
    meta["figures"] = listed + [n for n in names if n not in listed]
    write_text(path / "meta.json", dumps(meta))


def _compare_staged(args, problem, refs, stage, folder, runs, t0) -> int:
    """The simulations, tables and figures of :func:`compare`, written into ``stage``
    and published at the end."""
    from flexitraj.results.run import save
    from flexitraj.analysis.metrics import comparison_table, to_csv, to_markdown
    from flexitraj.results.run import Run
    from flexitraj.results.store import write_text
    sims, metrics = {}, {}
    for kind, ref in refs.items():
        sims[kind] = _simulate(problem, ref, args)
        metrics[kind] = _metrics(ref, sims[kind], problem)
        _save_run(stage / runs[kind].name, problem, args, reference=ref, simulation=sims[kind])
    rows = comparison_table(metrics)
    table = to_markdown(rows)
    figures = _compare_figures(problem.name, problem.robot.foot, sims)
    failed = [k for k, s in sims.items() if not s.success]
    notes = [f"{k} reference: {_sim_failure(sims[k])}" for k in failed]
    run = Run(figures=figures, metrics=metrics, problem=problem,
              info={"runs": {k: str(v) for k, v in runs.items()}, "table_markdown": table,
                    "command": _command(args)})

    def tables(path):   # written before the folder is published, never after
        to_csv(rows, path / "metrics.csv")
        write_text(path / "metrics.md", table + "\n")
        (path / "figures").mkdir(exist_ok=True)
        _stick_gif(refs["elastic"], path / "figures" / COMPARE_GIF, problem)
        _add_figure_entries(path, [COMPARE_GIF])
        _write_view(path, args, problem, runs={k: (refs[k], sims[k]) for k in refs},
                    title=f"{problem.name}: {' vs '.join(refs)} ({folder.name})")
        if notes:   # a comparison of a failed simulation is not a complete result either
            _mark_failed(path, notes)

    inner = save(run, stage / folder.name, problem=problem)
    tables(inner)
    for kind in refs:
        _publish_staged(stage / runs[kind].name, runs[kind], args.force)
    _publish_staged(inner, folder, args.force)
    path = folder
    print(table)
    print(f"compare finished in {time.perf_counter() - t0:.1f} s; saved {path} "
          f"(and {', '.join(str(v) for v in runs.values())})"
          + (f"; marked failed: {', '.join(failed)} simulation" if failed else ""))
    if failed:
        for note in notes:
            print(f"flexitraj: failed: {note}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def _saved_problem(rec):
    """The problem re-loaded from a run's saved copy (None without a usable copy); its
    warnings were the run's, not this command's."""
    import warnings
    from flexitraj.errors import ProblemWarning
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ProblemWarning)
            return rec.problem
    except ValueError:
        return None


def _compare_runs(rec) -> dict:
    """``{kind: RunRecord}`` of the runs a comparison folder lists (``info.runs``); a run
    not found where it was saved is looked up next to the comparison (the folders moved
    together); one that cannot be loaded is left out."""
    from flexitraj.results.run import load
    out = {}
    for kind, where in (rec.meta.get("info") or {}).get("runs", {}).items():
        for cand in (Path(where), rec.folder.parent / Path(where).name):
            try:
                out[kind] = load(cand)
                break
            except (OSError, ValueError, KeyError, zipfile.BadZipFile):
                continue
    return out


def _foot_of(runs: dict):
    """The foot of the first of ``runs`` (RunRecords) whose reference or simulation knows
    it, else None."""
    from flexitraj.analysis.metrics import foot_of
    for r in runs.values():
        try:
            return foot_of(r.reference, r.simulation)
        except (ValueError, AttributeError):
            continue
    return None


def _redraw(rec) -> tuple[dict, dict, list[str]]:
    """What the kind of run ``rec`` is made with, drawn again: ``(figures, files, notes)``
    with ``figures`` {key: Figure} (PNGs), ``files`` {file name: writer(path)} (the GIF of
    a comparison) and ``notes`` on what could not be redrawn (its files are kept)."""
    from flexitraj import plots
    problem = _saved_problem(rec)
    figures, files, notes = {}, {}, []
    if rec.reference is not None and hasattr(rec.reference, "phase_table"):       # a walk
        foot = problem.robot.foot if problem is not None else None
        figures.update(plots.walk_figures(rec.reference, foot=foot))
    elif (rec.meta.get("info") or {}).get("walk") and "runs" in rec.meta["info"]:
        from flexitraj.cli.walking import compare_figures
        runs = _compare_runs(rec)
        refs = {k: r.reference for k, r in runs.items() if r.reference is not None}
        if len(refs) == len(rec.meta["info"]["runs"]):
            foot = problem.robot.foot if problem is not None else None
            figures.update(compare_figures(refs, foot))
        else:
            notes.append("a run of the comparison is missing: its figures are kept as they were")
    elif rec.reference is not None:       # optimize, simulate, a failed solve's last iterate
        figures.update(plots.standard_figures(rec.reference, rec.simulation,
                                              problem=problem))
    elif "runs" in (rec.meta.get("info") or {}):                          # compare
        runs = _compare_runs(rec)
        missing = sorted(set(rec.meta["info"]["runs"]) - set(runs))
        if missing:
            notes.append(f"run(s) {', '.join(missing)} of the comparison not found: "
                         "the figures made from them are kept as they were")
        sims = {k: r.simulation for k, r in runs.items() if r.simulation is not None}
        if not missing and len(sims) == len(runs):
            foot = problem.robot.foot if problem is not None else _foot_of(runs)
            if foot is not None:
                name = (rec.meta.get("problem") or {}).get("name") or rec.folder.parent.name
                figures.update(_compare_figures(name, foot, sims))
        elastic = runs.get("elastic")
        if elastic is not None and elastic.reference is not None:
            files[COMPARE_GIF] = lambda path, ref=elastic.reference: _stick_gif(ref, path,
                                                                                problem)
    return figures, files, notes


def plot(args) -> int:
    """Draw again the figures of a run folder: those its kind makes (the standard figures of
    a reference and its simulation; a comparison's ZMP overlay, floor figures and GIF).
    Nothing else of the folder changes: every file and every ``meta.json`` entry is kept
    (a figure that cannot be drawn again stays as it was); the folder is replaced at once."""
    from flexitraj.results.store import figure_name, publish, fsync_dir, write_figure
    folder = Path(args.result)
    if not (folder / "meta.json").exists() and (
            (folder / "laws_sweep.toml").is_file() or (folder / "sweep.json").is_file()):
        return _plot_table_folder(folder)
    rec = _load_run(folder, "RESULT", need_reference=False)
    figures, files, notes = _redraw(rec)
    stage = _stage(folder)
    try:
        inner = stage / folder.name
        shutil.copytree(folder, inner, symlinks=True)
        (inner / "figures").mkdir(exist_ok=True)
        drawn = []
        for key, fig in figures.items():
            name = figure_name(key)
            write_figure(inner / "figures" / name, fig)
            drawn.append(name)
        for name, write in files.items():
            write(inner / "figures" / name)
            drawn.append(name)
        _add_figure_entries(inner, drawn)     # meta.json last
        fsync_dir(inner / "figures")
        fsync_dir(inner)
        publish(inner, folder, True)
        fsync_dir(folder.parent)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    for note in notes:
        print(f"flexitraj: note: {note}", file=sys.stderr)
    print(f"redrew {len(drawn)} figures in {folder / 'figures'}")
    return EXIT_OK


def _view_scene(rec) -> tuple[list, list, str, object]:
    """``(skeletons, footprints, title, platform)`` of a run folder for :func:`view`
    (``platform``: the moving platform's motion, or None): a run's
    reference (and the robot simulated under it), a walk, or a comparison's runs (each
    kind's reference and robot; a walk comparison's two walks)."""
    from flexitraj.plots import view as v
    problem = _saved_problem(rec)
    name = (rec.meta.get("problem") or {}).get("name") or rec.folder.parent.name
    info = rec.meta.get("info") or {}
    if rec.reference is not None:
        skel, feet = v.run_scene(rec.reference, rec.simulation, problem=problem)
        one = rec.simulation if rec.simulation is not None else rec.reference
        return skel, feet, f"{name}: {rec.folder.name}", v.platform_of(problem, one)
    if "runs" not in info:
        raise ProblemError(f"{rec.folder} holds no reference and lists no runs: nothing to "
                           "view", field="RESULT")
    runs = _compare_runs(rec)
    missing = sorted(set(info["runs"]) - set(runs))
    if missing or not runs:
        raise ProblemError(f"run(s) {', '.join(missing) or 'of the comparison'} not found "
                           f"beside {rec.folder}", field="RESULT")
    skel, feet = v.comparison_scene(runs, problem=problem)
    return (skel, feet, f"{name}: {' vs '.join(runs)} ({rec.folder.name})",
            v.platform_of(problem))


def view(args) -> int:
    """``flexitraj view RESULT [-o FILE] [--fps F] [--png FILE --time T]``: the 3D view of
    a saved run as one HTML page (:mod:`flexitraj.plots.view`), written at once; a missing
    meshcat, an unusable folder or an unwritable output is the user's error (exit 2)."""
    try:
        from flexitraj.plots import view as v
        v.require()
    except ImportError as exc:
        raise ProblemError(str(exc), field="view") from None
    folder = Path(args.result)
    rec = _load_run(folder, "RESULT", need_reference=False)
    skel, feet, title, platform = _view_scene(rec)
    out = Path(args.output) if args.output else folder / "view.html"
    if not out.parent.is_dir():
        raise ProblemError(f"no folder {out.parent}", file=str(out), field="--output")
    try:
        v.write_view(out, skel, footprints=feet, title=title, fps=args.fps,
                     platform=platform)
    except OSError as exc:
        raise ProblemError(f"cannot write the page: {exc.strerror or exc}", file=str(out),
                           field="--output") from None
    print(f"wrote {out} ({len(skel)} robot{'s' * (len(skel) != 1)}, "
          f"{max(s.duration for s in skel):.3f} s)")
    if args.png:
        if v.find_browser() is None:
            raise ProblemError("no Chromium found for --png (apt-get install chromium, or "
                               "set FLEXITRAJ_BROWSER)", field="--png")
        try:
            png = v.screenshot(out, args.png, t=args.time)
        except (RuntimeError, OSError, subprocess.TimeoutExpired) as exc:
            raise ProblemError(f"cannot render the page: {exc}", file=str(args.png),
                               field="--png") from None
        print(f"wrote {png}")
    return EXIT_OK


def _plot_table_folder(folder: Path) -> int:
    """``plot`` on the folder of a control-law comparison (``compare --laws --out``: its
    ``figures/laws*.png``) or of a sweep (``sweep --out``: its summary figures), drawn
    again from the results table; other files are left as they are."""
    if (folder / "laws_sweep.toml").is_file():
        from flexitraj.sweep.law_comparison import laws_figures, read_comparison
        c = read_comparison(folder)
        figs = laws_figures(c["rows"], c["laws"], c["estimates"], c["pushes"],
                            name=c["name"]) if c["rows"] else {}
    else:
        from flexitraj.plots import sweep_summary_figures
        from flexitraj.sweep import load_sweep, read_results
        path = folder / "sweep.json"
        try:
            sweep_file = json.loads(path.read_text(encoding="utf-8"))["sweep_file"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ProblemError(f"unreadable sweep record ({exc})", file=str(path)) from None
        sweep = load_sweep(sweep_file)
        order = {c.id: i for i, c in enumerate(sweep.cases)}
        rows = sorted((r for r in read_results(folder) if r["case_id"] in order),
                      key=lambda r: order[r["case_id"]])
        figs = sweep_summary_figures(rows, sweep) if rows else {}
    figdir = folder / "figures"
    figdir.mkdir(exist_ok=True)
    for key, fig in figs.items():       # each file replaced at once
        out = figdir / f"{key}.png"
        tmp = figdir / f".{key}.png.tmp-{os.getpid()}"
        try:
            fig.savefig(tmp, dpi=120, format="png")
            tmp.replace(out)
        finally:
            tmp.unlink(missing_ok=True)
    print(f"redrew {len(figs)} figures in {figdir}")
    return EXIT_OK


def laws(args) -> int:
    """``flexitraj compare P --laws ... [--estimates ...] [--push ...] --out DIR``: exit 0
    when every
    case ran (a diverged law is a finding, recorded with ``success = False``), 2 for
    invalid input, 3 when every case failed."""
    from flexitraj.sweep.law_comparison import (parse_estimates, parse_laws, parse_push,
                                                read_identified, run_laws)
    from flexitraj.description.tables import parse_override
    t0 = time.perf_counter()
    laws = parse_laws(args.laws)
    estimates = parse_estimates(args.estimates or "1.0")
    if not args.out:
        raise ProblemError("compare --laws needs --out DIR", field="--out")
    problem = load_problem(args.problem, overrides=args.overrides)   # validates file, --set
    check_elastic_reference(problem)           # every law runs on an elastic reference too
    pushes = [parse_push(p, problem.robot) for p in (getattr(args, "push", None) or [])]
    identified = (read_identified(args.identified, robot=problem.robot)
                  if getattr(args, "identified", None) else None)
    overrides = dict(parse_override(s, args.problem) for s in args.overrides)
    res = run_laws(args.problem, laws, estimates, args.out, overrides=overrides,
                   intervals=args.intervals, scheme=args.scheme,
                   workers=getattr(args, "workers", None),
                   progress=not getattr(args, "quiet", False), pushes=pushes,
                   identified=identified)
    print(res["markdown"])
    n = len(res["rows"])
    nf = sum(not r["success"] for r in res["rows"])
    print(f"{n} cases ({nf} failed) in {time.perf_counter() - t0:.1f} s; "
          f"{Path(args.out) / 'laws.csv'}, {Path(args.out) / 'laws.md'}, {res['figure']}")
    if n and nf == n:
        print("flexitraj: failed: every case of the comparison failed", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def sweep(args) -> int:
    """``flexitraj sweep``: 0 when done (some cases may have failed), 2 for an invalid
    sweep file (one line naming the file and field), 3 if every case failed, 130 when
    interrupted (finished rows kept)."""
    from flexitraj.sweep.execute import label_fields, run_sweep, timing_table
    from flexitraj.sweep.spec import KINDS, RESULTS_FILE
    debug = bool(getattr(args, "debug", False))
    if args.workers is not None and args.workers < 0:
        print("flexitraj: error: --workers: expected an integer >= 0", file=sys.stderr)
        return EXIT_INPUT
    try:
        res = run_sweep(args.sweep_file, args.out, scheduler=args.scheduler,
                        workers=args.workers, retry_failed=getattr(args, "retry_failed", False),
                        progress=not getattr(args, "no_progress", False))
    except ProblemError as exc:
        if debug:
            raise
        print(f"flexitraj: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except SolverError as exc:                 # the cluster did not start
        if debug:
            raise
        print(f"flexitraj: failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print(f"flexitraj: interrupted; finished cases are kept in "
              f"{Path(args.out) / RESULTS_FILE}", file=sys.stderr)
        return EXIT_INTERRUPTED
    n, nf = len(res.rows), len(res.failed)
    print(f"{n} cases: {n - nf} ok, {nf} failed ({len(res.computed)} computed now, "
          f"{len(res.skipped)} already done) in {res.wall_time:.1f} s; "
          f"results in {res.folder / RESULTS_FILE}")
    for kind in KINDS:
        vals = [r["zmp_error_max"] for r in res.rows
                if r.get("ok") and r.get("reference") == kind and r.get("zmp_error_max") is not None]
        if vals:
            print(f"  {kind} reference: max |ZMP - ZMP°| {1e3 * min(vals):.2f} .. "
                  f"{1e3 * max(vals):.2f} mm over {len(vals)} cases")
    print(timing_table(res.rows, sweep_fields=label_fields(res.rows)))
    for r in res.rows:
        if not r.get("ok"):
            print(f"  failed {r['case_id']} ({r.get('stage')}, {r.get('status')}): "
                  f"{r.get('message')}", file=sys.stderr)
    if res.figures:
        print(f"figures in {res.folder / 'figures'}")
    if res.all_failed:
        print("flexitraj: failed: every case of the sweep failed", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK
