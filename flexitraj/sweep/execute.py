"""Running a sweep: the embedded or given Dask cluster, resumption, the command.

Owns :func:`run_sweep` (the cases on Dask distributed, or in this process with
``workers=0``; only missing case ids are computed; rigid references reused through
``FOLDER/rigid/``; ``FOLDER/sweep.json`` guards against mixing sweeps),
:func:`local_cluster` (every socket, dashboard included, on 127.0.0.1),
:class:`SweepResult` and :func:`run`, the ``flexitraj sweep`` command (its
arguments are parsed in :mod:`flexitraj.cli.parser`).
"""
from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from collections import OrderedDict
from datetime import datetime, timezone
from typing import Iterable, Mapping

import numpy as np

from flexitraj.common.compiled import cores
from flexitraj.errors import ProblemError, SolverError
from flexitraj.sweep.cases import (_one_line, case_spec, finish_case, rigid_key, rigid_spec,
    solve_rigid)
from flexitraj.sweep.spec import (_OPTION_KEYS, CONTEXT_FILE, RESULTS_FILE, Case,
    Sweep, load_sweep)
from flexitraj.sweep.table import Progress, ResultsTable, columns_for, read_results



# =========================================================================== run
@dataclass
class SweepResult:
    """What :func:`run_sweep` did.

    ``rows``: the parsed rows of the sweep's cases (case order; other cases a folder may
    hold are left out); ``computed``: ids run this time; ``skipped``: ids already in
    the table; ``failed``: ids of failed cases (of all the sweep's rows); ``figures``:
    the PNGs written; ``wall_time`` [s] (cluster start included), ``cluster_time`` [s]
    (start of the cluster alone); ``rigid_solves``: rigid references solved this time
    (the others came from ``FOLDER/rigid/``).
    """

    folder: Path
    rows: list[dict]
    computed: list[str]
    skipped: list[str]
    failed: list[str]
    figures: list[Path] = field(default_factory=list)
    wall_time: float = 0.0
    cluster_time: float = 0.0
    workers: int = 0
    scheduler: str = ""
    rigid_solves: int = 0

    @property
    def all_failed(self) -> bool:
        return bool(self.rows) and len(self.failed) == len(self.rows)


def _context(sweep: Sweep) -> dict:
    from flexitraj.description.validate import load_problem
    problem = load_problem(sweep.base, overrides=sweep.base_overrides)
    return {"base": str(sweep.base), "base_sha256": problem.sha256,
            "options": {k: sweep.options.get(k) for k in _OPTION_KEYS}}


def _check_context(folder: Path, sweep: Sweep) -> None:
    path = folder / CONTEXT_FILE
    ctx = _context(sweep)
    if path.exists():
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ProblemError(f"unreadable sweep record: {exc}", file=str(path)) from None
        diff = []
        if old.get("base_sha256") != ctx["base_sha256"]:
            diff.append("base")
        for k, v in ctx["options"].items():
            if (old.get("options") or {}).get(k) != v:
                diff.append(f"options.{k}")
        if diff and ((folder / RESULTS_FILE).exists() or (folder / "rigid").exists()):
            raise ProblemError(
                f"the folder {folder} holds results of a sweep with another {', '.join(diff)} "
                f"(base problem {old.get('base')}, options {old.get('options')}); "
                "use another --out folder", file=sweep.file, table=None, field=diff[0])
    record = {**ctx, "sweep_file": str(Path(sweep.file).resolve()), "sweep_text": sweep.text,
              "cases": len(sweep.cases), "updated": datetime.now(timezone.utc).isoformat()}
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(record, indent=1) + "\n", encoding="utf-8")
    os.replace(tmp, path)


# ---- rigid references kept on disk (npz, no pickle)
def _rigid_path(folder: Path, key: str) -> Path:
    return folder / "rigid" / f"rigid-{key}.npz"


def _save_rigid(folder: Path, key: str, payload: Mapping) -> None:
    if not payload.get("ok"):
        return
    path = _rigid_path(folder, key)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {k: payload[k] for k in ("status", "duration", "scheme", "intervals",
                                    "joint_names", "stats", "time")}
    meta["compile_time"] = float(payload.get("compile_time") or 0.0)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez(f, q=payload["q"], v=payload["v"], a=payload["a"], knots=payload["knots"],
                 meta=np.array(json.dumps(meta)))
    os.replace(tmp, path)


def _load_rigid(folder: Path, key: str) -> dict | None:
    path = _rigid_path(folder, key)
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            return {"ok": True, **meta, "q": z["q"], "v": z["v"], "a": z["a"],
                    "knots": z["knots"]}
    except Exception:                      # a damaged (or older, knot-less) file: solve again
        return None


LOOPBACK = "127.0.0.1"
"""The only interface an embedded cluster listens on (scheduler, workers, nannies and
dashboard): a sweep on a laptop or a shared machine exposes nothing to the network."""


def local_cluster(n: int, *, dashboard: bool = True):
    """Start the embedded Dask cluster of a sweep, every socket on loopback.

    Parameters
    ----------
    n : int
        Worker processes (one thread each: the solves are CPU bound).
    dashboard : bool
        Serve Dask's dashboard (needs bokeh) on ``127.0.0.1`` at a free port.

    Returns
    -------
    distributed.LocalCluster
    """
    from distributed import LocalCluster
    return LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host=LOOPBACK,
                        dashboard_address=f"{LOOPBACK}:0" if dashboard else None)


def _default_workers() -> int:
    return cores()


def run_sweep(sweep: Sweep | str | os.PathLike, out: str | os.PathLike, *,
              scheduler: str | None = None, workers: int | None = None,
              retry_failed: bool = False, progress: bool = True, figures: bool = True,
              only: Iterable[str] | None = None, client=None, log=None) -> SweepResult:
    """Run (or resume) a sweep into the folder ``out``.

    Parameters
    ----------
    sweep : Sweep or path of a sweep file
    out : folder
        Created if needed; ``results.csv``, ``sweep.json``, ``rigid/``, ``figures/``.
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:8786``); default: an
        embedded ``LocalCluster``.
    workers : int, optional
        LocalCluster worker processes (one thread each); default one per core.
        ``0`` runs the cases in this process, one after the other, without Dask.
    retry_failed : bool
        Recompute the cases recorded as failed.
    progress : bool
        Show a progress bar.
    figures : bool
        Write :func:`summary_figures` into ``out/figures`` at the end.
    only : iterable of case ids, optional
        Run only these (a subset; the others stay missing).
    client : distributed.Client, optional
        Use this client (left open) instead of ``scheduler`` / ``workers``.
    log : callable, optional
        Gets one-line messages (default: print to stderr; ``False`` silences).

    From a script, call it under ``if __name__ == "__main__":``: the LocalCluster's
    workers are spawned processes, which import the main module.

    Raises
    ------
    ProblemError
        Invalid sweep file, or a folder holding another sweep's results.
    SolverError
        The LocalCluster did not start (status ``"cluster-failed"``).
    KeyboardInterrupt
        After cancelling what was running; the finished rows are kept.
    """
    t_start = time.perf_counter()
    if not isinstance(sweep, Sweep):
        sweep = load_sweep(sweep)
    say = (lambda m: print(m, file=sys.stderr, flush=True)) if log is None else (log or (lambda m: None))
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    _check_context(folder, sweep)
    table = ResultsTable(folder, columns_for(sweep))
    ids = {c.id for c in sweep.cases}
    try:
        if retry_failed:
            table.drop({r["case_id"] for r in table.rows
                        if r["case_id"] in ids and r.get("ok") != "true"})
        done = table.done_ids()
        wanted = set(only) if only is not None else None
        pending = [c for c in sweep.cases if c.id not in done
                   and (wanted is None or c.id in wanted)]
        skipped = [c.id for c in sweep.cases if c.id in done]
        groups: "OrderedDict[str, list]" = OrderedDict()
        specs = {}
        for c in pending:
            spec = case_spec(sweep, c)
            specs[c.id] = spec
            groups.setdefault(rigid_key(spec), []).append(c)
        saved = {k: _load_rigid(folder, k) for k in groups}
        n_rigid = sum(1 for v in saved.values() if v is None)
        say(f"sweep {sweep.file}: {len(sweep.cases)} cases, {len(skipped)} already in "
            f"{table.path}, {len(pending)} to run ({n_rigid} rigid solves)")
        bar = Progress(len(pending), enabled=progress)
        result = SweepResult(folder=folder, rows=[], computed=[], skipped=skipped, failed=[])

        def record(case: Case, row: Mapping) -> None:
            full = dict(row)
            full.update({k: v for k, v in case.values.items() if k != "reference"})
            full["reference"] = case.kind
            if "types" in case.values:
                full["types"] = sweep.types_label(case.values["types"])
            table.append(full)
            result.computed.append(case.id)
            bar.update(bool(row.get("ok")))

        try:
            if not pending:
                pass
            elif workers == 0 and client is None:
                result.scheduler, result.workers = "in-process", 0
                for key, cases in groups.items():
                    payload = saved[key]
                    if payload is None:
                        payload = solve_rigid(rigid_spec(specs[cases[0].id]))
                        result.rigid_solves += 1
                        _save_rigid(folder, key, payload)
                    for c in cases:
                        record(c, finish_case(specs[c.id], payload))
            else:
                _run_distributed(groups, saved, specs, record, folder, result,
                                 scheduler=scheduler, workers=workers, client=client, say=say)
        finally:
            bar.close()
    finally:
        table.close()
    rows = [r for r in read_results(folder) if r["case_id"] in ids]
    order = {c.id: i for i, c in enumerate(sweep.cases)}
    rows.sort(key=lambda r: order[r["case_id"]])
    result.rows = rows
    result.failed = [r["case_id"] for r in rows if not r.get("ok")]
    if figures and rows:
        from flexitraj.plots import save_figures, sweep_summary_figures
        figs = sweep_summary_figures(rows, sweep)
        result.figures = save_figures(figs, folder / "figures")
    result.wall_time = time.perf_counter() - t_start
    return result


def _run_distributed(groups, saved, specs, record, folder, result, *, scheduler, workers,
                     client, say):
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ProblemError("Dask distributed is not installed: pip install "
                           "'flexitraj[sweep]' (or run with workers=0 / --workers 0)",
                           field="workers") from None
    import uuid
    t0 = time.perf_counter()
    cluster, dashboard, own = None, None, client is None
    if client is not None:
        result.scheduler = f"client {client.scheduler.address}"
    elif scheduler:
        client = Client(scheduler)
        result.scheduler = str(scheduler)
    else:
        n = int(workers) if workers else _default_workers()
        try:                  # the dashboard's pages need bokeh; a free port either way
            import bokeh  # noqa: F401
            dashboard = True
        except ImportError:
            dashboard = False
        try:
            cluster = local_cluster(n, dashboard=dashboard)
        except Exception as exc:
            raise SolverError(
                f"could not start a LocalCluster of {n} workers ({_one_line(exc)}); from a "
                "script, call run_sweep under `if __name__ == \"__main__\":` (the workers "
                "are spawned processes), or use workers=0", status="cluster-failed") from exc
        client = Client(cluster)
        result.scheduler = f"LocalCluster({n} workers)"
    result.cluster_time = time.perf_counter() - t0
    result.workers = len(client.scheduler_info().get("workers", {}))
    link = None
    if scheduler or dashboard or not own:
        try:
            link = client.dashboard_link
        except Exception:
            link = None
    say(f"running on {result.scheduler} at {client.scheduler.address}"
        + (f", dashboard {link}" if link else ""))
    tag = uuid.uuid4().hex[:6]
    futures = {}
    try:
        for key, cases in groups.items():
            payload = saved[key]
            if payload is None:
                rf = client.submit(solve_rigid, rigid_spec(specs[cases[0].id]),
                                   key=f"rigid-{key}-{tag}", pure=False, priority=10)
                futures[rf] = ("rigid", key)
                result.rigid_solves += 1
            else:
                rf = payload
            for c in cases:
                cf = client.submit(finish_case, specs[c.id], rf, key=f"case-{c.id}-{tag}",
                                   pure=False)
                futures[cf] = ("case", c)
        for fut in as_completed(list(futures)):
            what, obj = futures[fut]
            try:
                res = fut.result()
            except Exception as exc:          # a lost worker (KilledWorker), ...
                if what == "rigid":
                    continue                  # its cases report the error themselves
                res = {"case_id": obj.id, "reference": obj.kind, "ok": False,
                       "stage": "worker", "status": f"error: {type(exc).__name__}",
                       "message": _one_line(exc),
                       "finished": datetime.now(timezone.utc).isoformat(timespec="microseconds")}
            if what == "rigid":
                _save_rigid(folder, obj, res)
            else:
                record(obj, res)
            fut.release()
    except BaseException:
        if cluster is None:              # an external cluster: stop what we submitted
            try:
                client.cancel(list(futures))
            except Exception:
                pass
        raise                            # (our own LocalCluster is closed below)
    finally:
        if own:
            client.close()
        if cluster is not None:
            cluster.close()



def label_fields(rows) -> list[str]:
    """The varied columns worth showing in the timing table (``types``, ``plant``)."""
    return [k for k in ("types", "plant") if any(r.get(k) not in (None, "") for r in rows)]


def compile_share(rows: Iterable[Mapping]) -> tuple[float, float]:
    """``(compile seconds, total seconds)`` over ``rows`` (results.csv rows), each rigid
    solve counted once: a rigid reference shared by several cases (one ``rigid_key``)
    enters the total and the compile time of the first of them only."""
    comp = total = 0.0
    seen = set()
    for r in rows:
        c, t = r.get("time_compile"), r.get("time_total")
        if c is None or t is None:
            continue
        if r.get("rigid_key") in seen:          # its rigid part already counted
            comp += float(c) - float(r.get("time_rigid_compile") or 0.0)
            total += float(t) - float(r.get("time_rigid") or 0.0)
        else:
            seen.add(r.get("rigid_key"))
            comp += float(c)
            total += float(t)
    return comp, total


def timing_table(rows: Iterable[Mapping], *, sweep_fields: Iterable[str] = ()) -> str:
    """The per-case wall time split (compile, solve, simulate, other, total [s]) as a
    text table, and the compile share of the whole."""
    rows = list(rows)
    fields = list(sweep_fields)
    head = ["case", *fields, "status", "compile", "solve", "simulate", "other", "total"]
    lines = []
    for r in rows:
        cells = [str(r.get("case_id", ""))[:8], *(str(r.get(f, "") or "") for f in fields),
                 str(r.get("status", ""))[:24]]
        for k in ("time_compile", "time_solve", "time_simulate", "time_other", "time_total"):
            v = r.get(k)
            cells.append("" if v is None else f"{float(v):.1f}")
        lines.append(cells)
    widths = [max(len(h), *(len(c[i]) for c in lines)) if lines else len(h)
              for i, h in enumerate(head)]
    fmt = lambda cells: "  ".join(c.ljust(w) if i <= len(fields) + 1 else c.rjust(w)  # noqa: E731
                                  for i, (c, w) in enumerate(zip(cells, widths)))
    out = ["wall time per case [s] (compile = C generation + gcc; solve = IPOPT):",
           "  " + fmt(head)] + ["  " + fmt(c) for c in lines]
    comp, total = compile_share(rows)
    if total > 0:
        out.append(f"  compile {comp:.1f} s of {total:.1f} s in all: {100 * comp / total:.0f} % "
                   "(each shared rigid solve counted once)")
    return "\n".join(out)
