"""What every command shares: run folders (their names, refusing an existing one, staging
and publishing), a failed solve's diagnostics, the command line and the progress lines."""
from __future__ import annotations

import json
import os
import shutil
import sys
import time
from pathlib import Path

from flexitraj.errors import ProblemError, SolverError


def _check_results_root(args) -> None:
    """Refuse (exit 2) before any work a ``--results`` folder that cannot be made or
    written (under a file, or without permission); nothing is created here."""
    root = Path(args.results)
    p = root
    while not p.exists() and p != p.parent:
        p = p.parent
    if p.exists() and not p.is_dir():
        raise ProblemError(f"cannot make the results folder: {str(p)!r} is a file",
                           file=str(root), field="--results")
    if p.exists() and not os.access(p, os.W_OK | os.X_OK):
        raise ProblemError(f"cannot write in {str(p)!r} (permission denied)",
                           file=str(root), field="--results")


def _run_folder(args, problem, kind, suffix=""):
    from flexitraj.results.store import new_run_name, run_folder
    name = (args.run + suffix) if args.run else new_run_name(kind)
    try:
        return run_folder(problem.name, name, root=args.results)
    except ValueError as exc:   # e.g. --run ../x
        raise ProblemError(str(exc), field="--run") from None


def _check_free(*folders):
    """Refuse (exit 2) *before* any work when a run folder exists and --force is not given."""
    for folder in folders:
        if folder.exists():
            raise ProblemError("run folder exists; use --force to replace it (or another --run)",
                               file=str(folder))


def _stage(folder: Path) -> Path:
    """A hidden staging folder next to ``folder`` (``.<run>.stage.tmp-<pid>``: refused by
    ``results.load``, removed by ``results.clean_stale`` when this process is dead)."""
    stage = folder.parent / f".{folder.name}.stage.tmp-{os.getpid()}"
    if stage.exists():
        shutil.rmtree(stage)
    stage.mkdir(parents=True)
    return stage


def _mark_failed(path: Path, notes) -> None:
    """Mark a (staged, unpublished) run folder failed: ``notes`` added to its failures,
    ``FAILED`` written, ``meta.json`` (status failed) rewritten last."""
    from flexitraj.results.store import dumps, write_text
    meta = json.loads((path / "meta.json").read_text(encoding="utf-8"))
    failures = list(meta.get("failures") or [])
    failures += [n for n in notes if n not in failures]
    meta.update(status="failed", failures=failures)
    write_text(path / "FAILED", "\n".join(failures) + "\n")
    write_text(path / "meta.json", dumps(meta))


def _save_failure_note(exc: SolverError, folder: Path, problem, args, kind):
    """A failure without a partial result (e.g. no static posture reaches A or B): a run
    folder holding only ``meta.json`` (status failed, IPOPT's status, the error, the
    problem copy, versions) and the ``FAILED`` marker."""
    import datetime as dt
    from flexitraj.results import store
    from flexitraj.results.provenance import record_problem, versions
    if folder.exists() and not args.force:
        raise FileExistsError(f"run folder exists: {folder}")
    failures = [f"{kind} reference: {exc}"]
    meta = {"format": store.FORMAT, "format_version": store.FORMAT_VERSION, "status": "failed",
            "run": folder.name,
            "created": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
            "problem": record_problem(problem), "versions": versions(),
            "failures": failures, "solver_status": {"reference": exc.status},
            "timings": {}, "metrics": {}, "files": {}, "figures": [],
            "info": {"error": str(exc), "status": exc.status, "command": _command(args)}}
    stage = _stage(folder)
    try:
        inner = stage / folder.name
        inner.mkdir()
        store.write_text(inner / "FAILED", "\n".join(failures) + "\n")
        store.write_text(inner / "meta.json", store.dumps(meta))
        store.fsync_dir(inner)
        store.publish(inner, folder, args.force)
        store.fsync_dir(folder.parent)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _command(args) -> str:
    return " ".join(getattr(args, "argv", None) or sys.argv)


_T0 = time.perf_counter()


def _say(args, line: str) -> None:
    """A progress line on stderr (the time since the command started), unless --quiet."""
    if not getattr(args, "quiet", False):
        t = time.perf_counter() - getattr(args, "t_start", _T0)
        print(f"flexitraj: {t:6.1f} s  {line}", file=sys.stderr, flush=True)


def _save_failed(exc: SolverError, args, problem, kind):
    """Keep the diagnostics of a failed solve (the last iterate) in a folder marked failed."""
    from flexitraj.results.run import Run, save
    try:
        folder = _run_folder(args, problem, f"{kind}-failed")
        if exc.result is None:
            _save_failure_note(exc, folder, problem, args, kind)
            print(f"diagnostics (error and status, marked failed) in {folder}", file=sys.stderr)
            return
        save(Run(reference=exc.result, info={"error": str(exc), "status": exc.status,
                                             "command": _command(args)}, problem=problem),
             folder, problem=problem, force=args.force)
        print(f"diagnostics (last iterate, marked failed) in {folder}", file=sys.stderr)
    except Exception as err:  # never hide the solver failure behind a saving problem
        print(f"could not save diagnostics: {err}", file=sys.stderr)


def _publish_staged(inner: Path, folder: Path, force: bool) -> None:
    """Rename a finished, staged run folder into place (swapped with an existing one on
    --force)."""
    from flexitraj.results import store
    store.fsync_dir(inner)
    store.publish(inner, folder, force)
    store.fsync_dir(folder.parent)


def _both_references(args, problem, synthesize) -> dict:
    """``compare``'s start: refuse (exit 2) existing folders of the comparison, then the
    rigid and the elastic reference (warm-started from the rigid one) by
    ``synthesize(problem, args, kind, warm)``; a failed solve keeps its diagnostics."""
    if args.run and not args.force:
        _check_free(*(_run_folder(args, problem, "compare", sfx)
                      for sfx in ("", "-rigid", "-elastic")))
    refs = {}
    try:
        refs["rigid"] = synthesize(problem, args, "rigid", None)
        refs["elastic"] = synthesize(problem, args, "elastic", refs["rigid"])
    except SolverError as exc:
        _save_failed(exc, args, problem, "compare")
        raise
    return refs


def _comparison_folders(args, problem, kinds) -> tuple:
    """``(folder, {kind: folder})`` of a comparison: its own and one per reference;
    ``FileExistsError`` where one exists and ``--force`` is not given."""
    from flexitraj.results.store import run_folder
    name = args.run or _run_folder(args, problem, "compare").name
    folder = run_folder(problem.name, name, root=args.results)
    runs = {k: run_folder(problem.name, f"{name}-{k}", root=args.results) for k in kinds}
    if not args.force:
        for f in (*runs.values(), folder):
            if f.exists():
                raise FileExistsError(f"run folder exists: {f} (use --force to replace it)")
    return folder, runs


#: the 3D view a run folder holds beside its figures (``--no-view``: none)
VIEW_FILE = "view.html"


def _write_view(folder: Path, args, problem, *, title: str | None = None, **scene) -> None:
    """The 3D view of a run (:func:`flexitraj.plots.view.view`: ``reference``,
    ``simulation`` or ``runs``) written to ``folder/view.html``, unless ``--no-view``;
    without meshcat a progress note instead: the run is complete without its view."""
    if not getattr(args, "view", True):
        return
    try:
        from flexitraj.plots import view as v
        page = v.view(problem=problem, out=Path(folder) / VIEW_FILE,
                      title=title or f"{problem.name}: {Path(folder).name}", **scene)
    except ImportError as exc:
        _say(args, f"no 3D view: {exc}")
        return
    _say(args, f"3D view: {page.path} ({page.size / 1e6:.1f} MB; --no-view: none)")
