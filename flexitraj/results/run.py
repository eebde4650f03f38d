"""A run: what :func:`save` writes and :func:`load` returns.

Owns the :class:`Run` bundle (reference, simulation, figures, metrics, timings,
info, problem), :func:`save` (the bundle into an atomic run folder, with the
metrics and provenance of ``meta.json``), :class:`RunRecord` and :func:`load`.
"""
from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import os
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from flexitraj.results import store
from flexitraj.results.provenance import (SavedProblemRecord, record_problem,
    problem_from_record, versions)
from flexitraj.results.saved import SavedSimulation, SavedWalk, load_reference
from flexitraj.results.schema import (REFERENCE_SCHEMA, SIMULATION_SCHEMA, WALK_SCHEMA,
    file_entry, reference_arrays, simulation_arrays, walk_arrays)
from flexitraj.results.store import (FORMAT, FORMAT_VERSION, IncompleteRunError, LOCK,
    dumps, fsync_dir, publish, read_npz, write_figure, write_text, figure_name)

# =========================================================================== bundle
@dataclass
class Run:
    """What :func:`save` writes: any subset of a reference, a simulation, figures.

    Attributes
    ----------
    reference : Reference, optional
    simulation : Simulation-like, optional
        Anything with the attributes of :class:`flexitraj.simulation.simulator.Simulation`.
    figures : dict name -> matplotlib Figure, PNG bytes or path of a PNG file
    metrics : dict, optional
        Stored in ``meta.json``; when empty, :func:`save` computes
        ``tracking`` (reference + simulation) and ``reference`` (reference + problem)
        metrics with :mod:`flexitraj.analysis.metrics`.
    timings : dict, optional
        Wall times [s]; solver and simulator timings are added automatically.
    info : dict, optional
        Free JSON data (e.g. the command line that made the run).
    problem : Problem, optional
    """

    reference: Any = None
    simulation: Any = None
    figures: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    problem: Any = None


def _is_reference(obj) -> bool:
    return (hasattr(obj, "sample") and hasattr(obj, "intervals") and hasattr(obj, "scheme")) \
        or _is_walk(obj)


def _is_walk(obj) -> bool:
    """A walk reference (synthesized or loaded): phases and a 1 ms grid."""
    return hasattr(obj, "phase_table") and hasattr(obj, "grid")


def _is_simulation(obj) -> bool:
    return (not _is_reference(obj)) and all(hasattr(obj, a) for a in ("t", "q", "zmp"))


def _as_run(obj, problem) -> Run:
    if isinstance(obj, Run):
        run = dataclasses.replace(obj)
    elif isinstance(obj, RunRecord):
        run = Run(reference=obj.reference, simulation=obj.simulation,
                  figures={k: Path(v) for k, v in obj.figures.items()},
                  metrics=dict(obj.meta.get("metrics") or {}),
                  timings=dict(obj.meta.get("timings") or {}),
                  info=dict(obj.meta.get("info") or {}))
        if obj.meta.get("problem") and problem is None:
            run.problem = SavedProblemRecord(obj.meta["problem"])
    elif isinstance(obj, Mapping):
        unknown = set(obj) - {f.name for f in dataclasses.fields(Run)}
        if unknown:
            raise TypeError(f"save: unknown keys {sorted(unknown)}; expected "
                            f"{[f.name for f in dataclasses.fields(Run)]}")
        run = Run(**obj)
    elif _is_reference(obj):
        run = Run(reference=obj)
    elif _is_simulation(obj):
        run = Run(simulation=obj)
    else:
        raise TypeError(f"save: cannot save a {type(obj).__name__}; expected a Reference, "
                        "a Simulation, a Run (or a dict with its fields) or a RunRecord")
    if problem is not None:
        run.problem = problem
    if run.problem is None and getattr(run.reference, "problem_record", None):
        run.problem = SavedProblemRecord(run.reference.problem_record)
    return run


# =========================================================================== save
def save(obj, folder: str | os.PathLike, *, problem=None, force: bool = False) -> Path:
    """Save a reference, a simulation, or a :class:`Run` bundle as a run folder.

    Parameters
    ----------
    obj : Reference (synthesized or loaded), Simulation-like, Run, dict of Run fields, or RunRecord
    folder : path
        The run folder, e.g. ``run_folder(problem.name, new_run_name("compare"))``.
    problem : Problem, optional
        Recorded in ``meta.json`` (name, file, hash, a copy of the text) so that the
        reference can be rebuilt exactly on load.
    force : bool
        Replace an existing run folder (atomically). Without it an existing folder
        raises ``FileExistsError`` and is left untouched.

    Returns
    -------
    Path
        The run folder. Its ``meta.json`` has ``"status": "failed"`` (and a
        ``FAILED`` file exists) when any part of the run has ``success == False``.
    """
    folder = Path(folder)
    run = _as_run(obj, problem)
    name = folder.name
    if not name or name.startswith(".") or name in ("..",):
        raise ValueError(f"invalid run folder name {name!r}")
    if folder.exists() and not force:
        raise FileExistsError(f"run folder exists: {folder} (use force=True to replace it)")
    parent = folder.parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = parent / f".{name}.tmp-{os.getpid()}"
    with LOCK:
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir()
        try:
            meta = _write_run(run, tmp, name)
            fsync_dir(tmp)
            publish(tmp, folder, force)
            fsync_dir(parent)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    return folder


_PARTS = {"reference": (reference_arrays, REFERENCE_SCHEMA),
          "simulation": (simulation_arrays, SIMULATION_SCHEMA),
          "walk": (walk_arrays, WALK_SCHEMA)}


def _write_part(tmp: Path, part: str, obj, files: dict, **kw) -> dict:
    """``<part>.npz`` of a reference, a walk or a simulation into ``tmp``, its entry in
    ``files``; returns its JSON summary."""
    to_arrays, schema = _PARTS[part]
    arrays, summary = to_arrays(obj, **kw)
    path = tmp / f"{part}.npz"
    store.write_npz(path, arrays, schema)
    files[path.name] = file_entry(path, arrays, schema)
    return summary


def _write_run(run: Run, tmp: Path, name: str) -> dict:
    from flexitraj.analysis.metrics import reference_metrics, tracking_metrics
    failures: list[str] = []
    meta: dict[str, Any] = {"format": FORMAT, "format_version": FORMAT_VERSION,
                            "status": "failed", "run": name,
                            "created": _dt.datetime.now(_dt.timezone.utc).isoformat(
                                timespec="seconds"),
                            "problem": record_problem(run.problem), "versions": versions()}
    files: dict[str, Any] = {}
    timings = dict(run.timings or {})
    solver: dict[str, Any] = {}
    walk = run.reference is not None and _is_walk(run.reference)
    if not walk:            # the format of a folder without a walk is version 1's
        meta["format_version"] = 1
    if walk:
        foot = getattr(getattr(run.problem, "robot", None), "foot", None)
        summary = meta["reference"] = _write_part(tmp, "walk", run.reference, files,
                                                  foot=foot)
    elif run.reference is not None:
        summary = meta["reference"] = _write_part(tmp, "reference", run.reference, files)
    if run.reference is not None:
        solver["reference"] = summary.get("status")
        stats = summary.get("stats") or {}
        for k in ("model_build_time", "nlp_build_time", "solve_time"):
            if k in stats:
                timings.setdefault(f"reference_{k}", stats[k])
        if not summary.get("success", False):
            failures.append(f"reference: solver status {summary.get('status')!r}")
    if run.simulation is not None:
        summary = meta["simulation"] = _write_part(tmp, "simulation", run.simulation, files)
        solver["simulation"] = summary.get("status")
        if summary.get("wall_time") is not None:
            timings.setdefault("simulation_wall_time", summary["wall_time"])
        if summary.get("success") is False:
            failures.append(f"simulation: {summary.get('status')!r} {summary.get('message') or ''}"
                            .strip())
    metrics = dict(run.metrics or {})
    if not metrics:
        metric_errors = {}
        if walk and run.simulation is None:
            try:
                from flexitraj.analysis.walk import walk_metrics
                metrics["reference"] = walk_metrics(run.reference, foot=foot)
            except Exception as exc:   # noqa: BLE001 -- recorded, never fatal for a save
                metric_errors["reference"] = f"{type(exc).__name__}: {exc}"
        elif run.reference is not None and run.simulation is not None:
            try:
                metrics["tracking"] = tracking_metrics(run.reference, run.simulation)
            except Exception as exc:   # noqa: BLE001 -- recorded, never fatal for a save
                metric_errors["tracking"] = f"{type(exc).__name__}: {exc}"
        problem = run.problem
        if run.reference is not None and problem is not None and not walk and \
                not isinstance(problem, SavedProblemRecord):
            try:
                metrics["reference"] = reference_metrics(run.reference, problem)
            except Exception as exc:   # noqa: BLE001
                metric_errors["reference"] = f"{type(exc).__name__}: {exc}"
        if metric_errors:
            metrics["errors"] = metric_errors
    figures = []
    if run.figures:
        (tmp / "figures").mkdir()
        for key, fig in run.figures.items():
            fname = figure_name(key)
            write_figure(tmp / "figures" / fname, fig)
            figures.append(fname)
    status = "failed" if failures else "complete"
    meta.update({"status": status, "failures": failures, "solver_status": solver,
                 "timings": timings, "metrics": metrics, "files": files,
                 "figures": figures, "info": run.info or {}})
    if failures:
        write_text(tmp / "FAILED", "\n".join(failures) + "\n")
    write_text(tmp / "meta.json", dumps(meta))   # last: its presence marks a finished write
    return meta



@dataclass
class RunRecord:
    """A loaded run folder.

    Attributes
    ----------
    folder : Path
    meta : dict
        ``meta.json``.
    reference : Reference or None
    simulation : SavedSimulation or None
    figures : dict name -> Path of the PNG
    """

    folder: Path
    meta: dict
    reference: Any = None
    simulation: Any = None
    figures: dict = field(default_factory=dict)

    @property
    def status(self) -> str:
        return self.meta.get("status", "unknown")

    @property
    def complete(self) -> bool:
        return self.status == "complete" and not (self.folder / "FAILED").exists()

    @property
    def metrics(self) -> dict:
        return self.meta.get("metrics") or {}

    @property
    def problem(self):
        """The problem re-loaded from the saved copy of its text."""
        return problem_from_record(self.meta.get("problem") or {})

    def to_run(self) -> Run:
        """A :class:`Run` with this record's parts (figures as paths, metrics, timings,
        info, problem copy), e.g. to add figures and save it again::

            run = rec.to_run(); run.figures.update(new_figs); save(run, folder, force=True)
        """
        return _as_run(self, None)

    def to_frame(self, which: str = "simulation"):
        """pandas DataFrame of the simulation (default) or of the reference's 1 ms
        resampling (``which="reference"``); needs pandas."""
        obj = {"simulation": self.simulation, "reference": self.reference}[which]
        if obj is None:
            raise ValueError(f"this run has no {which}")
        if not hasattr(obj, "to_frame"):
            raise TypeError(f"the {which} has no to_frame()")
        return obj.to_frame()


def load(folder: str | os.PathLike, *, exact: bool = False) -> RunRecord:
    """Load a run folder written by :func:`save`.

    Parameters
    ----------
    folder : path
    exact : bool
        Rebuild the reference's model now (needs the problem copy; takes as long as
        :func:`flexitraj.build_model`). Either way the reference is a
        :class:`flexitraj.Reference` (:meth:`flexitraj.Reference.from_saved`); without
        ``exact`` its model is rebuilt only when a time off the saved grid needs it.

    Raises
    ------
    IncompleteRunError
        No ``meta.json`` (an interrupted save) or a temporary folder.
    ValueError
        ``meta.json`` is not a flexitraj run.
    """
    folder = Path(folder)
    if re.match(r"^\..*\.(tmp|old)-\d+$", folder.name):
        raise IncompleteRunError(f"{folder} is the temporary folder of an unfinished save")
    meta_path = folder / "meta.json"
    if not meta_path.is_file():
        raise IncompleteRunError(f"{folder} is not a finished run (no meta.json)")
    meta = json.loads(meta_path.read_text(encoding="utf-8"))
    if meta.get("format") != FORMAT:
        raise ValueError(f"{meta_path} is not a flexitraj run (format {meta.get('format')!r})")
    if int(meta.get("format_version", 0)) > FORMAT_VERSION:
        raise ValueError(f"{meta_path}: format version {meta.get('format_version')} is newer "
                         f"than this flexitraj reads ({FORMAT_VERSION})")
    rec = RunRecord(folder=folder, meta=meta)
    if (folder / "reference.npz").is_file():
        rec.reference = load_reference(read_npz(folder / "reference.npz"),
                                       problem_record=meta.get("problem"),
                                       summary=meta.get("reference"))
        if exact:
            rec.reference = rec.reference.exact()
    if (folder / "walk.npz").is_file():
        rec.reference = SavedWalk(read_npz(folder / "walk.npz"))
    if (folder / "simulation.npz").is_file():
        rec.simulation = SavedSimulation(read_npz(folder / "simulation.npz"))
    figdir = folder / "figures"
    if figdir.is_dir():
        rec.figures = {p.stem: p for p in sorted(figdir.glob("*.png"))}
    return rec
