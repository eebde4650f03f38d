"""The results table of a sweep and its progress display.

Owns ``results.csv``: its columns (:func:`columns_for`), the text of a cell and its
parsing back, :class:`ResultsTable` (a row appended and flushed per finished case,
the header once) and :func:`read_results`; and :class:`Progress` (tqdm when
installed, else a plain line).
"""
from __future__ import annotations

import csv
import json
import math
import os
import sys
import time


from pathlib import Path
from typing import Any, Mapping, Sequence

from flexitraj.errors import printable
from flexitraj.sweep.spec import (FLOOR_METRICS, HEAD_COLUMNS, RESULTS_FILE, TAIL_COLUMNS,
    Sweep, _canonical)


# =========================================================================== results table
def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (int, str)):
        return str(v) if not isinstance(v, str) else printable(v)
    return json.dumps(_canonical(v))


def _parse_cell(column: str, text: str) -> Any:
    if text == "":
        return None
    if column in ("case_id", "stage", "status", "message", "reference", "worker", "finished",
                  "types", "plant"):
        return text
    if text in ("true", "false"):
        return text == "true"
    try:
        return json.loads(text)
    except ValueError:
        if text in ("nan", "inf", "-inf"):
            return float(text)
        return text


def columns_for(sweep: Sweep) -> list[str]:
    """The columns of ``results.csv`` for ``sweep`` (the floor metrics when a case runs
    on the ``mujoco-floor`` plant)."""
    varied = [k for k in sweep.fields if k != "reference"]
    floor = list(FLOOR_METRICS) if "mujoco-floor" in sweep.plants else []
    return [*HEAD_COLUMNS, *varied, *TAIL_COLUMNS[:-2], *floor, *TAIL_COLUMNS[-2:]]


def read_results(folder: str | os.PathLike) -> list[dict]:
    """The rows of ``FOLDER/results.csv`` (parsed: numbers, booleans, lists), in file
    order; an unfinished last line (a sweep killed while writing) is ignored."""
    rows, _, _ = _read_table(Path(folder) / RESULTS_FILE)
    return [{k: _parse_cell(k, v) for k, v in r.items()} for r in rows]


def _read_table(path: Path) -> tuple[list[dict], list[str], bool]:
    """Rows (raw strings), header, and whether the file needs rewriting (a torn last
    line or malformed rows were dropped)."""
    if not path.exists():
        return [], [], False
    data = path.read_text(encoding="utf-8")
    dirty = False
    if data and not data.endswith("\n"):
        data = data[:data.rfind("\n") + 1]        # drop a half-written last row
        dirty = True
    lines = list(csv.reader(data.splitlines()))
    if not lines:
        return [], [], dirty or bool(data)
    header, rows = lines[0], []
    for rec in lines[1:]:
        if len(rec) != len(header) or not rec or not rec[0]:
            dirty = True
            continue
        rows.append(dict(zip(header, rec)))
    return rows, header, dirty


class ResultsTable:
    """``results.csv``: append a row per finished case, flushed and fsynced; the header
    once. Opening it repairs a torn last line and widens the header when a sweep gains
    columns (new axes), rewriting the file atomically."""

    def __init__(self, folder: Path, columns: Sequence[str]):
        self.path = Path(folder) / RESULTS_FILE
        rows, header, dirty = _read_table(self.path)
        merged = list(header) + [c for c in columns if c not in header]
        if not header:
            merged = list(columns)
        self.columns = merged
        if dirty or merged != header:
            self._rewrite(rows)
        self.rows = rows
        self._open()

    def _rewrite(self, rows: list[dict]) -> None:
        """Replace the file by ``rows`` under :attr:`columns`, atomically."""
        tmp = self.path.with_name(self.path.name + ".tmp")
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=self.columns, lineterminator="\n")
            w.writeheader()
            w.writerows(rows)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)

    def _open(self) -> None:
        self._f = open(self.path, "a", newline="", encoding="utf-8")
        self._w = csv.DictWriter(self._f, fieldnames=self.columns, lineterminator="\n",
                                 extrasaction="ignore")

    def done_ids(self, *, include_failed: bool = True) -> set[str]:
        return {r["case_id"] for r in self.rows
                if include_failed or r.get("ok") == "true"}

    def drop(self, ids: set[str]) -> None:
        """Remove the rows of ``ids`` (to recompute them), rewriting the file atomically."""
        if not ids:
            return
        self._f.close()
        keep = [r for r in self.rows if r["case_id"] not in ids]
        self._rewrite(keep)
        self.rows = keep
        self._open()

    def append(self, row: Mapping[str, Any]) -> None:
        rec = {c: _cell(row.get(c)) for c in self.columns}
        self._w.writerow(rec)
        self._f.flush()
        os.fsync(self._f.fileno())
        self.rows.append(rec)

    def close(self) -> None:
        self._f.close()


# =========================================================================== progress
class Progress:
    """Cases done, failed and the estimated time left: tqdm if installed, else a plain
    line on stderr (rewritten in place on a terminal, one line per case otherwise)."""

    def __init__(self, total: int, *, enabled: bool = True, stream=None):
        self.total, self.done, self.failed = total, 0, 0
        self.enabled = enabled and total > 0
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()
        self._bar = None
        if self.enabled:
            try:
                from tqdm import tqdm
                self._bar = tqdm(total=total, desc="sweep", unit="case", file=self.stream,
                                 dynamic_ncols=True)
                self._bar.set_postfix(failed=0)
            except ImportError:
                self._bar = None
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def update(self, ok: bool) -> None:
        self.done += 1
        self.failed += 0 if ok else 1
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.update(1)
            self._bar.set_postfix(failed=self.failed)
            return
        print(("\r" if self._tty else "") + self.line(), end="" if self._tty else "\n",
              file=self.stream, flush=True)

    def line(self) -> str:
        el = time.perf_counter() - self.t0
        left = el / self.done * (self.total - self.done) if self.done else math.nan
        return (f"sweep: {self.done}/{self.total} done, {self.failed} failed, "
                f"{_duration(el)} elapsed, ~{_duration(left)} left")

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
        elif self.enabled and self._tty and self.done:
            print(file=self.stream, flush=True)


def _duration(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else \
        f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s"
