"""Writing a problem file: a problem file's TOML with changed fields, as a new file.

:func:`write_problem` writes the problem file ``source`` (its fields, with overrides
applied exactly as ``--set`` applies them, e.g. identified ``joints.NAME.stiffness``
values) into another file: its relative paths (``robot = "..."``, ``[robot] urdf``,
``[robot] srdf``) re-rooted at the new file's folder, written atomically (a hidden
temporary in the same folder, loaded with :func:`~flexitraj.description.validate.load_problem`
and only then renamed into place: nothing half-written, nothing invalid). The
original's comments are not kept (:func:`toml_text` writes the parsed tables).
"""
from __future__ import annotations

import copy
import datetime
import json
import math
import os
import re
from pathlib import Path
from typing import Any, Mapping, Sequence

from flexitraj.description.tables import (_check_override_key, _read_toml, _set_dotted,
                                          parse_override)
from flexitraj.errors import ProblemError

_BARE = re.compile(r"[A-Za-z0-9_-]+")


def _key(k: str) -> str:
    return k if _BARE.fullmatch(k) else _string(k)


def _string(s: str) -> str:
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def _value(v: Any) -> str:
    """One TOML value written inline."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return repr(v) if math.isfinite(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, (datetime.datetime, datetime.date, datetime.time)):
        return v.isoformat()
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{_key(str(k))} = {_value(x)}" for k, x in v.items()) + " }" \
            if v else "{}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} {v!r} as TOML")


def _is_table_array(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, Mapping) for x in v)


def toml_text(data: Mapping[str, Any]) -> str:
    """``data`` (parsed TOML: tables, arrays, strings, numbers, booleans, dates) as TOML
    text that :mod:`tomllib` reads back to ``data``: a table's plain keys first, then its
    sub-tables ``[a.b]``, then its arrays of tables ``[[a.c]]``."""
    out: list[str] = []

    def inline(v: Any, path: list[str]) -> bool:
        """A small table of plain values inside a table (``r_knee = { type = "AE" }``)."""
        return (bool(path) and isinstance(v, Mapping) and bool(v)
                and not any(isinstance(x, Mapping) or _is_table_array(x) for x in v.values())
                and len(_value(v)) <= 100)

    def table(t: Mapping, path: list[str]) -> None:
        for k, v in t.items():
            if (not isinstance(v, Mapping) and not _is_table_array(v)) or inline(v, path):
                out.append(f"{_key(str(k))} = {_value(v)}")
        for k, v in t.items():
            if isinstance(v, Mapping) and not inline(v, path):
                sub = [*path, _key(str(k))]
                out.append("")
                out.append(f"[{'.'.join(sub)}]")
                table(v, sub)
        for k, v in t.items():
            if _is_table_array(v):
                sub = [*path, _key(str(k))]
                for item in v:
                    out.append("")
                    out.append(f"[[{'.'.join(sub)}]]")
                    table(item, sub)

    table(data, [])
    return "\n".join(out).lstrip("\n") + "\n"


def _thaw(v: Any) -> Any:
    """A :attr:`Problem.overrides` value as TOML data again (its tables were frozen to
    tuples of ``(key, value)`` pairs, its lists to tuples)."""
    if isinstance(v, tuple):
        if v and all(isinstance(x, tuple) and len(x) == 2 and isinstance(x[0], str) for x in v):
            return {k: _thaw(x) for k, x in v}
        return [_thaw(x) for x in v]
    if isinstance(v, frozenset):
        return [_thaw(x) for x in v]
    return v


def _items(overrides, file: str) -> list[tuple[str, Any]]:
    if isinstance(overrides, Mapping):
        return [(_check_override_key(k, file, "override"), copy.deepcopy(v))
                for k, v in overrides.items()]
    if isinstance(overrides, str):
        overrides = [overrides]
    return [parse_override(s, file) for s in overrides]


def _rerooted(ref: str, src_dir: Path, out_dir: Path) -> str:
    """A path written relative to ``src_dir``, relative to ``out_dir`` (absolute when
    the two share no root); ``package://``, ``file://`` and absolute paths as they are."""
    if ref.startswith(("package://", "file://")) or Path(ref).expanduser().is_absolute():
        return ref
    target = (src_dir / ref).resolve()
    base = out_dir.resolve()
    try:
        if Path(os.path.commonpath([target, base])) == Path(target.anchor):
            return str(target)          # nothing in common but the root: absolute
        return Path(os.path.relpath(target, base)).as_posix()
    except ValueError:                  # another drive
        return str(target)


def problem_data(source, *, overrides: Sequence[str] | Mapping[str, Any] = (),
                 out: str | os.PathLike | None = None) -> dict:
    """The TOML tables of a problem file with overrides applied (as :func:`load_problem`
    applies them) and, for ``out``, its relative paths re-rooted at ``out``'s folder.

    Parameters
    ----------
    source : Problem or str or Path
        A problem file, or a loaded :class:`~flexitraj.description.types.Problem` (its
        ``file`` and its own ``overrides`` first).
    overrides : sequence of "key=value" strings, or mapping
        Applied after the problem's own.
    out : path, optional
        The file the tables are for.
    """
    if hasattr(source, "robot") and hasattr(source, "overrides"):
        if not source.file:
            raise ProblemError("the problem was built in memory: it has no file to write "
                               "from", field="file")
        file = str(source.file)
        items = [(k, _thaw(v)) for k, v in source.overrides] + _items(overrides, file)
    else:
        file = str(source)
        items = _items(overrides, file)
    path = Path(file)
    data, _ = _read_toml(path)
    data = copy.deepcopy(data)
    for k, v in items:
        _set_dotted(data, k, v, file, "--set")
    if out is not None:
        src_dir, out_dir = path.parent, Path(out).parent
        if isinstance(data.get("robot"), str):
            data["robot"] = _rerooted(data["robot"], src_dir, out_dir)
        elif isinstance(data.get("robot"), dict):
            for key in ("urdf", "srdf"):
                if isinstance(data["robot"].get(key), str):
                    data["robot"][key] = _rerooted(data["robot"][key], src_dir, out_dir)
    return data


def write_problem(out: str | os.PathLike, *, source,
                  overrides: Sequence[str] | Mapping[str, Any] = (), header: str = "",
                  option: str = "--write-problem") -> Path:
    """Write a problem file ``out``: ``source`` with ``overrides`` (see
    :func:`problem_data`), checked by loading it before it is put in place.

    Parameters
    ----------
    out : str or Path
        The file to write (replaced if it exists; its folder must exist).
    source : Problem or str or Path
        The problem file (or loaded problem) written.
    overrides : sequence of "key=value" strings, or mapping
        E.g. ``{"joints.r_knee.stiffness": 2.2e4, "joints.r_knee.damping": 36.0}``.
    header : str
        Comment lines put first (each prefixed with ``# ``).
    option : str
        The option named in an error about ``out``.

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    ProblemError
        ``source`` or an override is invalid, the written file would not load (naming
        it), or ``out`` cannot be written; ``out`` is then left as it was.
    """
    from flexitraj.description.validate import load_problem
    out = Path(out)
    data = problem_data(source, overrides=overrides, out=out)
    lines = [f"# {line}".rstrip() for line in header.splitlines()] if header else []
    text = "\n".join(lines) + ("\n\n" if lines else "") + toml_text(data)
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
    try:
        tmp.write_text(text, encoding="utf-8")
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise ProblemError(f"cannot write: {exc.strerror or exc}", file=str(out),
                           field=option) from None
    try:
        load_problem(tmp)
        tmp.replace(out)
    except ProblemError as exc:
        tmp.unlink(missing_ok=True)
        where = ".".join(x for x in (exc.table, exc.field) if x)
        raise ProblemError(f"the problem written would not load ({where + ': ' if where else ''}"
                           f"{exc.reason}); nothing written", file=str(out),
                           field=option) from None
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise ProblemError(f"cannot write: {exc.strerror or exc}", file=str(out),
                           field=option) from None
    return out
