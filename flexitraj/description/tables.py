"""Reading TOML description files: checked tables and ``--set`` overrides.

Owns the reading half of a description (DESIGN §2): the file's text and its TOML
(a ProblemError naming the file when either cannot be read), :class:`_Table` (a
table whose every access checks the type and range of a field and reports the
file, table and field of an error, and which refuses unknown keys), the message
helpers (a short value, a "did you mean" hint) and the dotted ``KEY=VALUE``
overrides of ``--set``. What the fields mean is :mod:`flexitraj.description.validate`'s.
"""
from __future__ import annotations

import difflib
import math
import re
import tomllib
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from flexitraj.errors import ProblemError


def _frozen_array(values, shape=None) -> np.ndarray:
    a = np.array(values, dtype=float)
    if shape is not None:
        a = a.reshape(shape)
    a.setflags(write=False)
    return a


def _show(v: Any, limit: int = 120) -> str:
    """A short one-value repr for messages: plain numbers (never numpy reprs),
    long values shortened, integers too long to print summarized."""
    if isinstance(v, np.ndarray):
        v = v.tolist()
    elif isinstance(v, np.generic):
        v = v.item()
    try:
        s = repr(v)
    except ValueError:              # an int beyond sys.get_int_max_str_digits()
        return f"an integer of {_int_digits(v)} digits"
    if len(s) > limit:
        s = f"{s[:limit - 20]}...{s[-12:]} ({len(s)} characters)"
    return s


def _int_digits(v: int) -> str:
    """The number of decimal digits of ``v`` (estimated beyond Python's digit limit)."""
    try:
        return str(len(str(abs(v))))
    except ValueError:
        return f"about {int(abs(v).bit_length() * math.log10(2)) + 1}"


def _hint(word: Any, candidates) -> str:
    """`` (did you mean 'X'?)`` for the closest candidate, ignoring case; else ""."""
    if not isinstance(word, str):
        return ""
    by_lower: dict[str, str] = {}
    for c in candidates:
        if isinstance(c, str):
            by_lower.setdefault(c.lower(), c)
    match = difflib.get_close_matches(word.lower(), list(by_lower), n=1)
    return f" (did you mean {by_lower[match[0]]!r}?)" if match else ""


def _freeze(v: Any) -> Any:
    """An immutable copy of a TOML-like value: lists -> tuples, tables -> tuples of pairs."""
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if isinstance(v, Mapping):
        return tuple((k, _freeze(x)) for k, x in v.items())
    if isinstance(v, (list, tuple)):
        return tuple(_freeze(x) for x in v)
    if isinstance(v, (set, frozenset)):
        return frozenset(_freeze(x) for x in v)
    return v


class _Table:
    """A TOML table with checked access: every error names file, table, field."""

    def __init__(self, data: Any, file: str, name: str):
        if not isinstance(data, dict):
            raise ProblemError(f"expected a table, got {type(data).__name__}",
                               file=file, table=name)
        self.data = data
        self.file = file
        self.name = name
        self.used: set[str] = set()

    def err(self, field: str | None, message: str) -> ProblemError:
        return ProblemError(message, file=self.file, table=self.name, field=field)

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = None) -> Any:
        self.used.add(key)
        return self.data.get(key, default)

    def sub(self, key: str, *, required: bool = False) -> "_Table | None":
        self.used.add(key)
        if key not in self.data:
            if required:
                raise self.err(key, "missing table")
            return None
        name = f"{self.name}.{key}" if self.name else key
        return _Table(self.data[key], self.file, name)

    def str(self, key: str, default: Any = ..., choices: Sequence[str] | None = None) -> str:
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                raise self.err(key, "missing field (expected a string)")
            return default
        v = self.data[key]
        if not isinstance(v, str):
            raise self.err(key, f"expected a string, got {_show(v)}")
        if choices is not None and v not in choices:
            raise self.err(key, f"expected one of {', '.join(choices)}, got {_show(v)}"
                                f"{_hint(v, choices)}")
        return v

    def num(self, key: str, default: Any = ..., *, lo: float | None = None,
            hi: float | None = None, lo_open: bool = False, integer: bool = False) -> float:
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                raise self.err(key, "missing field (expected a number)")
            return default
        v = self.data[key]
        return _check_number(v, self.err, key, lo=lo, hi=hi, lo_open=lo_open, integer=integer)

    def vec(self, key: str, n: int | None, default: Any = ..., *,
            lo: float | None = None) -> np.ndarray | None:
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                raise self.err(key, f"missing field (expected a list of {n} numbers)")
            return None if default is None else _frozen_array(default)
        v = self.data[key]
        if not isinstance(v, list):
            raise self.err(key, f"expected a list of {n if n else ''} numbers, got {_show(v)}".replace("of  ", "of "))
        if n is not None and len(v) != n:
            raise self.err(key, f"expected a list of {n} numbers, got {len(v)}")
        vals = [_check_number(x, self.err, f"{key}[{i}]", lo=lo) for i, x in enumerate(v)]
        return _frozen_array(vals)

    def finish(self) -> None:
        unknown = [k for k in self.data if k not in self.used]
        if unknown:
            k = unknown[0]
            extra = _hint(k, sorted(self.used))
            allowed = ", ".join(sorted(self.used))
            raise self.err(k, f"unknown key{extra}; allowed: {allowed}")


def _check_number(v, err, key, *, lo=None, hi=None, lo_open=False, integer=False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise err(key, f"expected a number, got {_show(v)}")
    if integer and not isinstance(v, int):
        raise err(key, f"expected an integer, got {_show(v)}")
    if isinstance(v, int):
        # TOML integers are unbounded: math.isfinite (and float()) overflow beyond ~1.8e308
        try:
            float(v)
        except OverflowError:
            sign = "-" if v < 0 else ""
            raise err(key, f"expected a finite number, got {sign}an integer of {_int_digits(v)} "
                           "digits (beyond the float range)") from None
    elif not math.isfinite(v):
        raise err(key, f"expected a finite number, got {_show(v)}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        rel = ">" if lo_open else ">="
        raise err(key, f"expected a number {rel} {lo:g}, got {_show(v)}")
    if hi is not None and v > hi:
        raise err(key, f"expected a number <= {hi:g}, got {_show(v)}")
    return int(v) if integer else float(v)


_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def _identifier(t: "_Table", key: str) -> str:
    """A name that is used in generated function and file names: letters, digits, '_'."""
    v = t.str(key)
    if not _IDENTIFIER.fullmatch(v):
        raise t.err(key, f"expected a name of letters, digits and '_' (not starting with a "
                         f"digit), got {v!r}")
    return v


def _value_error_text(exc: ValueError) -> str:
    """The message of a plain ValueError of tomllib (Python's int digit limit),
    without the advice to call sys.set_int_max_str_digits()."""
    return str(exc).split("; use sys.set_int_max_str_digits()")[0]


def _read_text(path: Path) -> str:
    """The text of ``path``; a ProblemError naming the file if it cannot be read."""
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ProblemError("file not found", file=str(path)) from None
    except UnicodeDecodeError as exc:
        raise ProblemError(f"cannot read file (not UTF-8: {exc})", file=str(path)) from None
    except OSError as exc:
        raise ProblemError(f"cannot read file ({exc.strerror or exc})", file=str(path)) from None
    except ValueError as exc:           # e.g. "embedded null byte" in the path
        raise ProblemError(f"cannot read file (invalid path: {exc})", file=str(path)) from None


def _parse_toml(text: str, path: Path) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProblemError(f"invalid TOML ({exc})", file=str(path)) from None
    except ValueError as exc:           # an integer beyond Python's 4300-digit limit
        raise ProblemError(f"invalid TOML ({_value_error_text(exc)})", file=str(path)) from None


def _read_toml(path: Path) -> tuple[dict, str]:
    text = _read_text(path)
    return _parse_toml(text, path), text


# --------------------------------------------------------------------------- overrides
def parse_override(item: Any, file: str) -> tuple[str, Any]:
    """``"key=value"`` -> ``(key, value)``; the value is a TOML literal, or else a
    bare string (``transcription.scheme=trapezoidal``). Never evaluated as code."""
    if not isinstance(item, str) or "=" not in item:
        raise ProblemError(f"expected key=value, got {_show(item)}", file=file, table="--set")
    key, value = item.split("=", 1)
    key = _check_override_key(key.strip(), file, "--set")
    value = value.strip()
    try:
        doc = tomllib.loads(f"v = {value}")
    except tomllib.TOMLDecodeError:
        # bare words are strings: --set transcription.scheme=trapezoidal
        return key, value
    except ValueError as exc:           # an integer beyond Python's 4300-digit limit
        raise ProblemError(f"invalid value ({_value_error_text(exc)})", file=file,
                           table=f"--set {key}") from None
    if set(doc) != {"v"}:               # e.g. "1\nother = 2": one value only
        raise ProblemError(f"expected a single TOML value, got {_show(value)}", file=file,
                           table=f"--set {key}")
    return key, doc["v"]


def _check_override_key(key: Any, file: str, label: str) -> str:
    if not isinstance(key, str) or not key or any(not part for part in key.split(".")):
        raise ProblemError(f"expected a dotted key (e.g. task.duration), got {_show(key)}",
                           file=file, table=label)
    return key


def _set_dotted(data: dict, key: str, value: Any, file: str, label: str = "--set") -> None:
    parts = key.split(".")
    cur = data
    for i, p in enumerate(parts[:-1]):
        nxt = cur.get(p)
        if nxt is None:
            nxt = cur[p] = {}
        if not isinstance(nxt, dict):
            if i == 0 and p == "robot" and isinstance(nxt, str):
                reason = (f"'robot' names the robot file {nxt!r}, not a table; "
                          "override its joints with joints.NAME.FIELD")
            else:
                reason = f"{'.'.join(parts[:i + 1])!r} is not a table (got {_show(nxt)})"
            raise ProblemError(reason, file=file, table=f"{label} {key}")
        cur = nxt
    cur[parts[-1]] = value


def _from_override(exc: ProblemError, file: str, keys: Sequence[str], label: str) -> ProblemError:
    """Say so when an error of the problem file is in a value set by an override."""
    loc = ".".join(x for x in (exc.table, exc.field) if x)
    if exc.file != file or not loc or (exc.table or "").startswith(label):
        return exc
    for key in reversed(keys):                  # the last override of a key wins
        if loc == key:
            return ProblemError(f"{exc.reason} (value from {label})", file=exc.file,
                                table=exc.table, field=exc.field)
        if loc.startswith((key + ".", key + "[")):
            return ProblemError(f"{exc.reason} (value from {label} {key})", file=exc.file,
                                table=exc.table, field=exc.field)
    return exc


