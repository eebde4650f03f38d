"""Parameter studies: many cases of one problem, on Dask distributed, resumable.

A *sweep file* (TOML) names a base problem and the fields to vary::

    base = "../problems/halfstep13.toml"      # relative to the sweep file (else to the cwd)
    description = "optional text"

    [axes]                                    # Cartesian product of these lists
    "joints.r_knee.stiffness" = [1.0e4, 2.0e4] # any problem field (a TOML literal each)
    "reference.elasticity_estimate" = [0.8, 1.0]
    reference = ["rigid", "elastic"]          # special: the reference kind
    stiffness_scale = [0.5, 1.0, 2.0]         # special: x the TRUE stiffness of every AE/LE joint
    damping_scale = [1.0]                     # special: x the TRUE damping of every AE/LE joint
    push = ["none", { point = "pelvis", force = [40.0, 0.0, 0.0], start = 0.2, stop = 0.3 }]
                                              # special: an external push (N, N m, s)

    [random]                                  # optional: uniform samples (crossed with [axes])
    n = 20
    seed = 1
    [random.ranges]
    "reference.elasticity_estimate" = [0.6, 1.4]   # floats; two integers sample integers

    [options]
    intervals = 25                            # transcription.intervals of every case
    scheme = "hermite-simpson"                # optional
    reference = "elastic"                     # the kind when there is no `reference` axis
    max_iter = 1000                           # IPOPT iterations

Every case has a stable id, a hash of its values (:func:`case_id`). A case loads the
base problem with its overrides, synthesizes its reference, simulates the true elastic
robot and computes :func:`flexitraj.analysis.tracking_metrics`. Failures (invalid
overrides, IPOPT, a diverged simulation, a lost worker) are recorded with their status
and never stop the sweep.

**Reuse.** The rigid reference depends on neither the stiffness, damping or elasticity
estimate nor the controller (:func:`rigid_key`), so cases that differ only in those
share one rigid solve, which is also the warm start of their elastic references (what
:func:`flexitraj.synthesize` would solve first anyway). Nothing else is chained from
case to case: a case's result never depends on which cases finished before it, so a
sweep gives the same numbers on 1 or 16 workers and when one case is re-run alone
(:func:`evaluate_case`). Successful rigid references are kept in ``FOLDER/rigid/``
(npz, no pickle), so a resumed sweep does not solve them again. Each worker process
builds a model once per robot configuration and reuses it (:func:`cached_model`).

**Execution.** :func:`run_sweep` runs the cases on Dask distributed: an embedded
``LocalCluster`` (one single-threaded worker process per core) or, with
``scheduler=ADDRESS``, an existing cluster (its workers must see the problem files at
the same paths and import the same flexitraj). ``workers=0`` runs them one after the
other in this process (no Dask needed).

**Results.** ``FOLDER/results.csv``: a row per finished case, appended and flushed as
each case finishes (the header once). Running the sweep again on the same folder
computes only the missing case ids (``retry_failed=True`` also recomputes failed
ones); a longer grid adds its new cases. ``FOLDER/sweep.json`` records the base
problem's hash and the options: a folder computed for another base problem or other
options is refused. ``FOLDER/figures/``: :func:`summary_figures`.
"""
from __future__ import annotations

import csv
import hashlib
import itertools
import json
import math
import os
import socket
import sys
import time
import tomllib
from collections import OrderedDict
from dataclasses import dataclass, field, fields, is_dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from .errors import ProblemError, SolverError, printable

EXIT_OK, EXIT_INPUT, EXIT_FAILED, EXIT_INTERRUPTED = 0, 2, 3, 130

KINDS = ("rigid", "elastic")
#: special axes: the reference kind, and factors on the TRUE spring parameters
SCALE_AXES = {"stiffness_scale": "stiffness", "damping_scale": "damping"}
SPECIAL_AXES = ("reference", "push", *SCALE_AXES)
#: keys of a ``push`` axis value (a table; or the string "none")
PUSH_KEYS = ("point", "force", "moment", "start", "stop")
RESULTS_FILE = "results.csv"
CONTEXT_FILE = "sweep.json"

#: scalar tracking metrics recorded per case (see flexitraj.analysis.tracking_metrics)
METRICS = ("zmp_error_max", "zmp_error_rms", "zmp_excursion_max", "q_error_max",
           "q_error_rms", "theta_error_max", "theta_error_rms", "time_outside",
           "fraction_outside", "first_exit_time", "xi_max", "u_peak", "t_end")
#: leading and trailing columns of results.csv (axis columns go in between)
HEAD_COLUMNS = ("case_id", "ok", "stage", "status", "message", "reference")
TAIL_COLUMNS = (*METRICS, "ref_iterations", "ref_objective", "rigid_iterations",
                "rigid_key", "time_rigid", "time_reference", "time_simulate", "time_case",
                "worker", "finished")

_SWEEP_KEYS = ("base", "description", "axes", "random", "options")
_RANDOM_KEYS = ("n", "seed", "ranges")
_OPTION_KEYS = ("intervals", "scheme", "reference", "max_iter")


# =========================================================================== sweep file
@dataclass(frozen=True)
class Case:
    """One case of a sweep.

    Attributes
    ----------
    id : str
        :func:`case_id` of ``values``.
    values : dict
        ``{axis: value}``: problem fields (dotted keys), ``reference`` (the kind) and
        the scale axes, as given in the sweep file (or sampled).
    """

    id: str
    values: Mapping[str, Any]

    @property
    def kind(self) -> str:
        return self.values["reference"]

    @property
    def overrides(self) -> dict:
        """The problem-field overrides (the special axes removed)."""
        return {k: v for k, v in self.values.items() if k not in SPECIAL_AXES}

    @property
    def push(self):
        """The ``push`` axis value: ``None`` or a table (see :func:`push_of`)."""
        v = self.values.get("push")
        return None if v in (None, "none") else v

    @property
    def scales(self) -> dict:
        """``{"stiffness": factor, "damping": factor}`` for the scale axes present."""
        return {SCALE_AXES[k]: v for k, v in self.values.items() if k in SCALE_AXES}


@dataclass(frozen=True)
class Sweep:
    """A validated sweep file (:func:`load_sweep`).

    ``axes`` and ``ranges`` keep the file's order; ``cases`` is the Cartesian product of
    the axes (first axis outermost), crossed with the random samples when there are
    any; ``base_overrides`` are the options applied to every case
    (``transcription.intervals``, ``transcription.scheme``).
    """

    file: str
    base: Path
    axes: tuple[tuple[str, tuple], ...]
    random_n: int
    random_seed: int
    ranges: tuple[tuple[str, Any, Any], ...]
    options: Mapping[str, Any]
    cases: tuple[Case, ...]
    description: str = ""
    text: str = ""

    @property
    def base_overrides(self) -> dict:
        out = {}
        if self.options.get("intervals") is not None:
            out["transcription.intervals"] = self.options["intervals"]
        if self.options.get("scheme") is not None:
            out["transcription.scheme"] = self.options["scheme"]
        return out

    @property
    def fields(self) -> tuple[str, ...]:
        """Every varied name: the axes, then the random fields (``reference`` included
        only when it is an axis)."""
        return tuple(k for k, _ in self.axes) + tuple(k for k, _, _ in self.ranges)

    @property
    def numeric_fields(self) -> tuple[str, ...]:
        """Varied names whose values are all real numbers (for plots)."""
        out = []
        for k, vals in self.axes:
            if k != "reference" and all(_is_number(v) for v in vals):
                out.append(k)
        out.extend(k for k, _, _ in self.ranges)
        return tuple(out)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _canonical(value: Any) -> Any:
    """JSON-ready, order-independent form of a TOML value (tables sorted)."""
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in sorted(value.items())}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if hasattr(value, "isoformat"):                 # TOML dates and times
        return value.isoformat()
    return value


def _digest(obj: Any, n: int = 12) -> str:
    text = json.dumps(_canonical(obj), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:n]


def case_id(values: Mapping[str, Any]) -> str:
    """The stable id of a case: 12 hex digits of the SHA-256 of its sorted values.

    ``1e4`` and ``10000.0`` give one id; an integer ``10000`` another (TOML types are kept).
    """
    return _digest(sorted(_canonical(dict(values)).items()))


def _flatten(table: Mapping, prefix: str = "") -> dict:
    """``{"joints": {"r_knee": {"stiffness": [..]}}}`` -> ``{"joints.r_knee.stiffness": [..]}``
    (so that unquoted dotted keys work as well as quoted ones); leaves are non-tables."""
    out = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _resolve_base(raw: str, sweep_path: Path) -> Path | None:
    p = Path(raw).expanduser()
    if p.is_absolute():
        return p if p.is_file() else None
    for root in (sweep_path.parent, Path.cwd()):
        if (root / p).is_file():
            return (root / p).resolve()
    return None


def load_sweep(path: str | os.PathLike) -> Sweep:
    """Read and validate a sweep file.

    Every axis field is checked by loading the base problem with each of its values in
    turn (so a misspelt field or an invalid value is reported before anything runs);
    combinations are checked when their case runs.

    Raises
    ------
    ProblemError
        Naming the sweep file, the table and the field.
    """
    path = Path(path)
    file = str(path)

    def err(table, fld, msg):
        return ProblemError(msg, file=file, table=table, field=fld)

    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ProblemError("no such sweep file", file=file) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ProblemError(f"cannot read the sweep file: {exc}", file=file) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProblemError(f"invalid TOML: {exc}", file=file) from None
    for k in data:
        if k not in _SWEEP_KEYS:
            raise err(None, k, f"unknown key; allowed: {', '.join(_SWEEP_KEYS)}")
    raw_base = data.get("base")
    if not isinstance(raw_base, str) or not raw_base:
        raise err(None, "base", "expected the base problem file as a string, "
                                "e.g. base = \"problems/halfstep13.toml\"")
    base = _resolve_base(raw_base, path)
    if base is None:
        raise err(None, "base", f"no such problem file {raw_base!r} (looked next to the sweep "
                                "file and in the current folder)")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise err(None, "description", "expected a string")

    # ---- options
    opts_raw = data.get("options", {})
    if not isinstance(opts_raw, Mapping):
        raise err(None, "options", "expected a table")
    options: dict[str, Any] = {"intervals": None, "scheme": None, "reference": "elastic",
                               "max_iter": 1000}
    for k, v in opts_raw.items():
        if k not in _OPTION_KEYS:
            raise err("options", k, f"unknown key; allowed: {', '.join(_OPTION_KEYS)}")
        if k in ("intervals", "max_iter"):
            if not isinstance(v, int) or isinstance(v, bool) or v < (2 if k == "intervals" else 1):
                raise err("options", k, f"expected an integer >= {2 if k == 'intervals' else 1}, "
                                        f"got {v!r}")
        elif k == "scheme":
            if v not in ("hermite-simpson", "trapezoidal"):
                raise err("options", k, f"expected 'hermite-simpson' or 'trapezoidal', got {v!r}")
        elif k == "reference" and v not in KINDS:
            raise err("options", k, f"expected 'rigid' or 'elastic', got {v!r}")
        options[k] = v

    # ---- axes
    axes_raw = data.get("axes", {})
    if not isinstance(axes_raw, Mapping):
        raise err(None, "axes", "expected a table of lists")
    axes = []
    for k, vals in _flatten(axes_raw).items():
        if not isinstance(vals, list) or not vals:
            raise err("axes", _quote(k), f"expected a non-empty list of values, got {vals!r}")
        canon = [json.dumps(_canonical(v), sort_keys=True) for v in vals]
        if len(set(canon)) != len(canon):
            raise err("axes", _quote(k), "a value is listed twice")
        if k == "reference":
            bad = [v for v in vals if v not in KINDS]
            if bad:
                raise err("axes", _quote(k), f"expected 'rigid' and/or 'elastic', got {bad[0]!r}")
        elif k == "push":
            for v in vals:
                try:
                    push_of(v)
                except (ValueError, TypeError) as exc:
                    raise err("axes", k, str(exc)) from None
        elif k in SCALE_AXES:
            bad = [v for v in vals if not _is_number(v) or v <= 0]
            if bad:
                raise err("axes", _quote(k), f"expected numbers > 0, got {bad[0]!r}")
        axes.append((k, tuple(vals)))

    # ---- random samples
    rnd = data.get("random")
    n, seed, ranges = 0, 0, []
    if rnd is not None:
        if not isinstance(rnd, Mapping):
            raise err(None, "random", "expected a table with n, seed and [random.ranges]")
        for k in rnd:
            if k not in _RANDOM_KEYS:
                raise err("random", k, f"unknown key; allowed: {', '.join(_RANDOM_KEYS)}")
        n = rnd.get("n")
        if not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise err("random", "n", f"expected the number of samples, an integer >= 1, got {n!r}")
        seed = rnd.get("seed", 0)
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise err("random", "seed", f"expected an integer >= 0, got {seed!r}")
        rr = rnd.get("ranges")
        if not isinstance(rr, Mapping) or not rr:
            raise err("random", "ranges", "expected a table of [lo, hi] pairs, "
                                          "e.g. \"reference.elasticity_estimate\" = [0.6, 1.4]")
        axis_names = {k for k, _ in axes}
        for k, lohi in _flatten(rr).items():
            where = "random.ranges"
            if k == "reference":
                raise err(where, _quote(k), "the reference kind is not a number: make it an [axes] list")
            if k in axis_names:
                raise err(where, _quote(k), "is also an axis; vary a field in one place only")
            if (not isinstance(lohi, list) or len(lohi) != 2
                    or not all(_is_number(v) for v in lohi) or lohi[0] > lohi[1]):
                raise err(where, _quote(k), f"expected [lo, hi] with finite numbers lo <= hi, got {lohi!r}")
            if k in SCALE_AXES and lohi[0] <= 0:
                raise err(where, _quote(k), f"expected a factor > 0, got {lohi[0]!r}")
            ranges.append((k, lohi[0], lohi[1]))
    if not axes and not ranges:
        raise err(None, "axes", "the sweep varies nothing: give an [axes] table or [random] samples")

    sweep = Sweep(file=file, base=base, axes=tuple(axes), random_n=int(n), random_seed=int(seed),
                  ranges=tuple(ranges), options=options, cases=(), description=description,
                  text=text)
    _check_fields(sweep)
    return _with_cases(sweep)


def push_of(value):
    """A :class:`flexitraj.Push` from a ``push`` axis value: ``"none"`` (None) or a table
    ``{point, force = [fx, fy, fz] (N), moment = [mx, my, mz] (N m, optional), start,
    stop (s)}`` (the wrench the environment applies, ground frame). Raises ValueError."""
    from .simulate import Push
    if value in (None, "none"):
        return None
    if not isinstance(value, Mapping):
        raise ValueError(f"expected \"none\" or a table {{point, force, moment, start, "
                         f"stop}}, got {value!r}")
    unknown = [k for k in value if k not in PUSH_KEYS]
    if unknown:
        raise ValueError(f"unknown key {unknown[0]!r}; allowed: {', '.join(PUSH_KEYS)}")
    point = value.get("point")
    if not isinstance(point, str) or not point:
        raise ValueError("point: expected the name of a point or joint")
    vec = lambda k: [float(x) for x in value.get(k, [0.0, 0.0, 0.0])]   # noqa: E731
    force, moment = vec("force"), vec("moment")
    if len(force) != 3 or len(moment) != 3:
        raise ValueError("force, moment: expected 3 numbers each")
    if "start" not in value or "stop" not in value:
        raise ValueError("start, stop: expected the times [s] the push is on")
    return Push(point=point, wrench=np.r_[force, moment], start=float(value["start"]),
                stop=float(value["stop"]))


def _check_fields(sweep: Sweep) -> None:
    """Load the base problem with each axis value (and each range end) alone."""
    from .description import load_problem
    base = sweep.base_overrides
    try:
        load_problem(sweep.base, overrides=base)
    except ProblemError as exc:
        given = [k for k in ("intervals", "scheme") if sweep.options.get(k) is not None]
        raise ProblemError(f"the base problem {sweep.base.name} is invalid with these options: "
                           f"{exc.reason}", file=sweep.file, table="options" if given else None,
                           field=given[0] if given else "base") from None
    checks = [("axes", k, v) for k, vals in sweep.axes if k not in SPECIAL_AXES for v in vals]
    checks += [("random.ranges", k, v) for k, lo, hi in sweep.ranges if k not in SPECIAL_AXES
               for v in (lo, hi)]
    for table, k, v in checks:
        try:
            load_problem(sweep.base, overrides={**base, k: v})
        except ProblemError as exc:
            reason = exc.reason
            if exc.table or exc.field:
                reason = f"{'.'.join(x for x in (exc.table, exc.field) if x)}: {reason}"
            raise ProblemError(f"value {_show(v)} of {sweep.base.name}: {reason}",
                               file=sweep.file, table=table, field=_quote(k)) from None


def _quote(key: str) -> str:
    return f'"{key}"' if "." in key else key


def _show(v: Any) -> str:
    s = json.dumps(_canonical(v)) if not isinstance(v, str) else repr(v)
    return s if len(s) < 60 else s[:57] + "..."


def _samples(sweep: Sweep) -> list[dict]:
    if not sweep.ranges:
        return [{}]
    rng = np.random.default_rng(sweep.random_seed)
    out = []
    for _ in range(sweep.random_n):
        s = {}
        for k, lo, hi in sweep.ranges:
            if isinstance(lo, int) and isinstance(hi, int):
                s[k] = int(rng.integers(lo, hi + 1))
            else:
                s[k] = float(rng.uniform(lo, hi))
        out.append(s)
    return out


def _with_cases(sweep: Sweep) -> Sweep:
    names = [k for k, _ in sweep.axes]
    grids = [vals for _, vals in sweep.axes]
    cases, seen = [], set()
    for combo in itertools.product(*grids):
        for sample in _samples(sweep):
            values = dict(zip(names, combo))
            values.update(sample)
            values.setdefault("reference", sweep.options["reference"])
            cid = case_id(values)
            if cid in seen:
                continue
            seen.add(cid)
            cases.append(Case(id=cid, values=values))
    return Sweep(**{f.name: getattr(sweep, f.name) for f in fields(sweep) if f.name != "cases"},
                 cases=tuple(cases))


# =========================================================================== one case
def rigid_relevant(key: str) -> bool:
    """Whether an override can change the RIGID reference.

    The rigid reference is the optimum for the rigid robot (AE as AR, LE as LR): it
    does not depend on the stiffness or damping of any joint, on the elasticity
    estimate, the reference kind, the controller or the simulation options.
    """
    if key in SPECIAL_AXES:
        return False
    parts = key.split(".")
    if parts[0] in ("control", "simulation", "reference"):
        return False
    if parts[0] == "joints" and len(parts) == 3 and parts[2] in ("stiffness", "damping"):
        return False
    return True


def case_spec(sweep: Sweep, case: Case) -> dict:
    """What a worker needs to run ``case`` (plain data, small)."""
    return {"id": case.id, "base": str(sweep.base), "base_overrides": sweep.base_overrides,
            "overrides": case.overrides, "scales": case.scales, "kind": case.kind,
            "push": case.push,
            "max_iter": int(sweep.options.get("max_iter") or 1000)}


def rigid_spec(spec: Mapping) -> dict:
    """The part of a case spec its rigid reference depends on."""
    return {"base": spec["base"], "base_overrides": dict(spec["base_overrides"]),
            "overrides": {k: v for k, v in spec["overrides"].items() if rigid_relevant(k)},
            "max_iter": spec["max_iter"]}


def rigid_key(spec: Mapping) -> str:
    """Cases with one rigid key share their rigid reference."""
    return _digest(rigid_spec(spec), 16)


# ---- per-process model cache (each Dask worker process has its own)
_MODEL_CACHE: "OrderedDict[str, Any]" = OrderedDict()
_MODEL_CACHE_SIZE = 16
MODEL_STATS = {"built": 0, "reused": 0}


def _fingerprint(obj: Any) -> Any:
    if is_dataclass(obj) and not isinstance(obj, type):
        skip = {"description", "file"}
        if getattr(obj, "type", None) in ("AR", "LR") and hasattr(obj, "stiffness"):
            skip |= {"stiffness", "damping"}          # a rigid joint's spring is unused
        return {f.name: _fingerprint(getattr(obj, f.name)) for f in fields(obj)
                if f.name not in skip}
    if isinstance(obj, np.ndarray):
        return [list(obj.shape), obj.astype(float).ravel().tolist()]
    if isinstance(obj, (list, tuple)):
        return [_fingerprint(v) for v in obj]
    if isinstance(obj, Mapping):
        return {str(k): _fingerprint(v) for k, v in sorted(obj.items())}
    if isinstance(obj, float) and not math.isfinite(obj):
        return repr(obj)
    if isinstance(obj, np.generic):
        return _fingerprint(obj.item())
    return obj


def robot_key(robot) -> str:
    """A hash of everything in a :class:`flexitraj.Robot` that the model depends on."""
    return _digest(_fingerprint(robot), 24)


def cached_model(robot, force_point=None):
    """``build_model(robot, force_point=...)``, built once per process for each robot
    configuration (:func:`robot_key`) and force point; the last 16 are kept."""
    from .dynamics import build_model
    key = robot_key(robot) + ("" if force_point is None else f"@{force_point}")
    hit = _MODEL_CACHE.get(key)
    if hit is not None:
        _MODEL_CACHE.move_to_end(key)
        MODEL_STATS["reused"] += 1
        return hit
    model = build_model(robot, force_point=force_point)
    MODEL_STATS["built"] += 1
    _MODEL_CACHE[key] = model
    while len(_MODEL_CACHE) > _MODEL_CACHE_SIZE:
        _MODEL_CACHE.popitem(last=False)
    return model


def _load_case_problem(spec: Mapping):
    from .description import load_problem
    overrides = {**spec["base_overrides"], **spec["overrides"]}
    problem = load_problem(spec["base"], overrides=overrides)
    scales = spec.get("scales") or {}
    if scales:
        extra = {}
        for j in problem.robot.joints:
            if j.type in ("AE", "LE"):
                for attr, factor in scales.items():
                    extra[f"joints.{j.name}.{attr}"] = float(getattr(j, attr)) * float(factor)
        problem = load_problem(spec["base"], overrides={**overrides, **extra})
    return problem


def _worker_name() -> str:
    try:
        from distributed import get_worker
        return str(get_worker().name)
    except Exception:                 # not in a Dask worker (or no Dask)
        return f"{socket.gethostname()}:{os.getpid()}"


def _one_line(exc: BaseException, limit: int = 300) -> str:
    s = printable(str(exc) or type(exc).__name__)
    return s if len(s) <= limit else s[:limit - 3] + "..."


def _failure(stage: str, exc: BaseException) -> dict:
    if isinstance(exc, SolverError):
        status = str(exc.status)
    elif isinstance(exc, ProblemError):
        status = "invalid"
    else:
        status = f"error: {type(exc).__name__}"
    return {"ok": False, "stage": stage, "status": status, "message": _one_line(exc)}


def solve_rigid(spec: Mapping) -> dict:
    """Solve the rigid reference of a case (a rigid spec, :func:`rigid_spec`, or a case
    spec); never raises. Returns a plain payload: ``ok``, ``status``, the collocation
    values ``q, v, a`` over ``joint_names``, ``duration``, ``scheme``, ``intervals``,
    ``stats`` and ``time`` [s]; or ``ok=False`` with ``stage``, ``status``, ``message``."""
    from .ocp import synthesize
    spec = rigid_spec(spec) if "kind" in spec else spec
    t0 = time.perf_counter()
    try:
        problem = _load_case_problem(spec)
    except Exception as exc:
        return {**_failure("load", exc), "time": time.perf_counter() - t0}
    try:
        plant = cached_model(problem.robot)
        rigid = cached_model(problem.robot.rigid())
        ref = synthesize(problem, reference="rigid", model=plant, rigid_model=rigid,
                         max_iter=spec["max_iter"], verbose=False)
    except Exception as exc:
        return {**_failure("rigid", exc), "time": time.perf_counter() - t0}
    st = ref.stats
    return {"ok": True, "status": ref.status, "q": np.asarray(ref.q), "v": np.asarray(ref.v),
            "a": np.asarray(ref.a), "duration": float(ref.duration), "scheme": ref.scheme,
            "intervals": int(ref.intervals), "knots": np.asarray(ref.colloc.knot_times),
            "joint_names": list(ref.joint_names),
            "stats": {"iterations": int(st.get("iterations") or 0),
                      "objective": float(st.get("objective", math.nan)),
                      "solve_time": float(st.get("solve_time", math.nan)),
                      "nlp_build_time": float(st.get("nlp_build_time", math.nan)),
                      "message": str(st.get("message", ""))},
            "time": time.perf_counter() - t0}


def _rigid_reference(payload: Mapping, model):
    from .reference import Reference
    if tuple(payload["joint_names"]) != tuple(model.joint_names):
        raise ValueError(f"the shared rigid reference is over {payload['joint_names']}, "
                         f"the case's robot over {list(model.joint_names)}")
    return Reference(kind="rigid", status=payload["status"], success=True,
                     duration=float(payload["duration"]), scheme=payload["scheme"],
                     intervals=int(payload["intervals"]), model=model,
                     q=np.array(payload["q"], float), v=np.array(payload["v"], float),
                     a=np.array(payload["a"], float), stats=dict(payload["stats"]),
                     elasticity_estimate=np.inf, knots=np.array(payload["knots"], float))


def finish_case(spec: Mapping, rigid: Mapping) -> dict:
    """Run one case given its rigid reference's payload (:func:`solve_rigid`); never
    raises. Returns the case's result row (plain values, see :data:`TAIL_COLUMNS`)."""
    from .analysis import tracking_metrics
    from .ocp import synthesize
    from .simulate import simulate
    t0 = time.perf_counter()
    row: dict[str, Any] = {"case_id": spec["id"], "reference": spec["kind"],
                           "rigid_iterations": (rigid.get("stats") or {}).get("iterations"),
                           "time_rigid": rigid.get("time"), "rigid_key": rigid_key(spec),
                           "worker": _worker_name()}

    def done(**kw):
        row.update(kw)
        row["time_case"] = time.perf_counter() - t0
        row["finished"] = datetime.now(timezone.utc).isoformat(timespec="microseconds")
        return row

    try:
        problem = _load_case_problem(spec)
    except Exception as exc:
        return done(**_failure("load", exc))
    if not rigid.get("ok"):
        fail = {k: rigid[k] for k in ("stage", "status", "message")}
        fail["message"] = f"rigid reference: {fail['message']}"
        if fail["stage"] == "load":
            fail["stage"] = "rigid"
        return done(ok=False, **fail)
    stage = "rigid"
    try:
        plant = cached_model(problem.robot)
        ref = _rigid_reference(rigid, plant)
        if spec["kind"] == "elastic":
            stage = "elastic"
            t1 = time.perf_counter()
            est = cached_model(problem.robot.scaled_elasticity(
                problem.reference.elasticity_estimate))
            ref = synthesize(problem, reference="elastic", warm_start=ref, model=est,
                             max_iter=spec["max_iter"], verbose=False)
            row["time_reference"] = time.perf_counter() - t1
        else:
            row["time_reference"] = 0.0
        row["ref_iterations"] = ref.stats.get("iterations")
        row["ref_objective"] = ref.stats.get("objective")
        stage = "simulate"
        t2 = time.perf_counter()
        push = push_of(spec.get("push"))
        if push is None:
            sim = simulate(problem, ref, model=plant)
        else:
            sim = simulate(problem, ref, push=push,
                           model=cached_model(problem.robot, force_point=push.point))
        met = tracking_metrics(ref, sim, foot=problem.robot.foot)
        row["time_simulate"] = time.perf_counter() - t2
    except Exception as exc:
        return done(**_failure(stage, exc))
    row.update({k: met.get(k) for k in METRICS})
    if not sim.success:
        t_fail = getattr(sim, "t_fail", None)
        at = f" at t = {t_fail:.4f} s" if t_fail is not None else ""
        return done(ok=False, stage="simulate", status=str(sim.status),
                    message=_one_line(f"simulation {sim.status}{at}: {sim.message}"))
    return done(ok=True, stage="done", status="ok", message="")


def evaluate_case(sweep: Sweep, case: Case) -> dict:
    """One case alone, in this process: its own rigid solve, then :func:`finish_case`
    (the code a sweep's workers run, without Dask and without sharing)."""
    spec = case_spec(sweep, case)
    return finish_case(spec, solve_rigid(rigid_spec(spec)))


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
    if column in ("case_id", "stage", "status", "message", "reference", "worker", "finished"):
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
    """The columns of ``results.csv`` for ``sweep``."""
    varied = [k for k in sweep.fields if k != "reference"]
    return [*HEAD_COLUMNS, *varied, *TAIL_COLUMNS]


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
        if dirty or merged != header:
            tmp = self.path.with_name(self.path.name + ".tmp")
            with open(tmp, "w", newline="", encoding="utf-8") as f:
                w = csv.DictWriter(f, fieldnames=merged, lineterminator="\n")
                w.writeheader()
                w.writerows(rows)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
        self.columns = merged
        self.rows = rows
        self._f = open(self.path, "a", newline="", encoding="utf-8")
        self._w = csv.DictWriter(self._f, fieldnames=merged, lineterminator="\n",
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
        tmp = self.path.with_name(self.path.name + ".tmp")
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=self.columns, lineterminator="\n")
            w.writeheader()
            w.writerows(keep)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)
        self.rows = keep
        self._f = open(self.path, "a", newline="", encoding="utf-8")
        self._w = csv.DictWriter(self._f, fieldnames=self.columns, lineterminator="\n",
                                 extrasaction="ignore")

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
    from .description import load_problem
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
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:                 # not on Linux
        return max(1, os.cpu_count() or 1)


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
        from .plots import save_figures
        figs = summary_figures(rows, sweep)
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


# =========================================================================== figures
def _label(key: str) -> str:
    return key.replace("joints.", "").replace("reference.", "")


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return json.dumps(v) if not isinstance(v, str) else v


def summary_figures(rows: Sequence[Mapping], sweep: Sweep, *, metric: str = "zmp_error_max"
                    ) -> dict:
    """Figures of a sweep's rows (:func:`read_results`), :mod:`flexitraj.plots` style.

    * ``<metric>_vs_<field>``: the metric [mm for lengths] against the first numeric
      field, a curve per reference kind (and per value of the other fields, up to 12);
      failed cases are marked x on the axis;
    * ``<metric>_heatmap``: over the first two numeric axes (grid sweeps), a panel per
      reference kind, the worst value over any other axes; failed cells marked x.

    Returns ``{name: matplotlib.figure.Figure}`` (nothing is shown).
    """
    from .analysis import METRIC_INFO
    from .plots import new_figure
    figs = {}
    num = sweep.numeric_fields
    if not num or not rows:
        return figs
    label, unit = METRIC_INFO.get(metric, (metric, ""))
    scale, unit = (1e3, "mm") if unit == "m" else (1.0, unit)
    ylab = f"{label} [{unit}]" if unit else label
    x = num[0]
    others = [k for k in sweep.fields if k not in (x, "reference")]
    kinds = [k for k in KINDS if any(r.get("reference") == k for r in rows)]

    # ---- metric against the first numeric field
    fig = new_figure(7.5, 4.6)
    ax = fig.subplots()
    ax.grid(True, alpha=0.35)
    style = {"rigid": dict(ls="--", marker="s"), "elastic": dict(ls="-", marker="o")}
    randomized = x in {k for k, _, _ in sweep.ranges}
    series = OrderedDict()
    for r in rows:
        if r.get(x) is None:
            continue
        combo = tuple(_fmt(r.get(k)) for k in others) if not randomized else ()
        series.setdefault((r.get("reference"), combo), []).append(r)
    drawn = 0
    failed_x = []
    for (kind, combo), rs in series.items():
        rs = sorted(rs, key=lambda r: r[x])
        good = [r for r in rs if r.get("ok") and r.get(metric) is not None]
        failed_x += [r[x] for r in rs if not r.get("ok")]
        if not good or drawn >= 12:
            continue
        name = f"{kind} reference" + (", " + ", ".join(f"{_label(k)} = {v}"
                                                        for k, v in zip(others, combo))
                                      if combo else "")
        st = dict(style.get(kind, {}))
        if randomized:
            st["ls"] = "none"
        ax.plot([r[x] for r in good], [scale * r[metric] for r in good], ms=4, lw=1.3,
                label=name, **st)
        drawn += 1
    if failed_x:                      # on the x axis, whatever the y scale
        ax.plot(failed_x, [0.0] * len(failed_x), "x", color="tab:red", ms=8, mew=2,
                label=f"failed ({len(failed_x)})", clip_on=False,
                transform=ax.get_xaxis_transform())
    xs = [r[x] for r in rows if _is_number(r.get(x))]
    if xs and min(xs) > 0 and max(xs) / min(xs) >= 20:
        ax.set_xscale("log")
    ys = [scale * r[metric] for r in rows if r.get("ok") and _is_number(r.get(metric))]
    if ys and min(ys) > 0 and max(ys) / min(ys) >= 30:
        ax.set_yscale("log")          # e.g. rigid vs elastic references: decades apart
    elif ys:
        ax.set_ylim(bottom=0.0)
    ax.set_xlabel(_label(x))
    ax.set_ylabel(ylab)
    if drawn or failed_x:
        ax.legend(fontsize=8, loc="best")
    title = sweep.description or Path(sweep.file).stem
    fig.suptitle(f"{title}: {label} against {_label(x)}", fontsize=12)
    figs[f"{metric}_vs_{_safe(x)}"] = fig

    # ---- heat map over two axes
    grid_axes = [k for k, _ in sweep.axes if k in num]
    if len(grid_axes) >= 2 and kinds:
        a1, a2 = grid_axes[:2]
        v1 = list(dict(sweep.axes)[a1])
        v2 = list(dict(sweep.axes)[a2])
        rest = [k for k in sweep.fields if k not in (a1, a2, "reference")]
        fig = new_figure(4.6 * len(kinds) + 0.8, 4.2)
        axs = fig.subplots(1, len(kinds), squeeze=False).ravel()
        for ax, kind in zip(axs, kinds):
            Z = np.full((len(v2), len(v1)), np.nan)
            bad = np.zeros_like(Z, bool)
            for r in rows:
                if r.get("reference") != kind or r.get(a1) not in v1 or r.get(a2) not in v2:
                    continue
                i, j = v2.index(r[a2]), v1.index(r[a1])
                if not r.get("ok") or r.get(metric) is None:
                    bad[i, j] = True
                    continue
                val = scale * r[metric]
                Z[i, j] = val if np.isnan(Z[i, j]) else max(Z[i, j], val)
            im = ax.imshow(Z, origin="lower", aspect="auto", cmap="viridis")
            ax.set_xticks(range(len(v1)), [_fmt(v) for v in v1], fontsize=8)
            ax.set_yticks(range(len(v2)), [_fmt(v) for v in v2], fontsize=8)
            ax.set_xlabel(_label(a1))
            ax.set_ylabel(_label(a2))
            ax.set_title(f"{kind} reference", fontsize=10)
            finite = Z[np.isfinite(Z)]
            mid = (finite.min() + finite.max()) / 2 if finite.size else 0.0
            for i in range(len(v2)):
                for j in range(len(v1)):
                    if np.isfinite(Z[i, j]):   # "x": some case of the cell failed
                        ax.text(j, i, f"{Z[i, j]:.3g}" + (" x" if bad[i, j] else ""),
                                ha="center", va="center", fontsize=7,
                                color="white" if Z[i, j] < mid else "black")
                    elif bad[i, j]:
                        ax.text(j, i, "x", ha="center", va="center", fontsize=12,
                                color="tab:red", fontweight="bold")
            fig.colorbar(im, ax=ax, label=ylab)
        extra = f" (worst over {', '.join(_label(k) for k in rest)})" if rest else ""
        fig.suptitle(f"{title}: {label}{extra}; x = failed", fontsize=11)
        figs[f"{metric}_heatmap"] = fig
    return figs


def _safe(key: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in key).strip("_")


# =========================================================================== CLI glue
def add_parser(subparsers) -> Any:
    """Add ``flexitraj sweep SWEEP_FILE --out FOLDER [--scheduler ADDRESS] [--workers N]``."""
    import argparse
    help_ = "run a parameter study (a sweep file) on Dask, resumable"
    c = subparsers.add_parser("sweep", help=help_, description=help_ + ". " + (
        "Results stream into FOLDER/results.csv; running again on the same folder computes "
        "only the missing cases."))
    c.add_argument("sweep_file", help="sweep file (TOML: base, [axes], [random], [options])")
    c.add_argument("--out", required=True, metavar="FOLDER", help="sweep folder")
    c.add_argument("--scheduler", metavar="ADDRESS",
                   help="an existing Dask scheduler (default: an embedded LocalCluster)")
    c.add_argument("--workers", type=int, metavar="N",
                   help="LocalCluster worker processes (default: one per core; 0: in this "
                        "process, without Dask)")
    c.add_argument("--retry-failed", action="store_true", help="recompute failed cases")
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    c.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help=argparse.SUPPRESS)
    c.set_defaults(func=run)
    return c


def run(args) -> int:
    """``flexitraj sweep``: 0 when done (some cases may have failed), 2 for an invalid
    sweep file (one line naming the file and field), 3 if every case failed, 130 when
    interrupted (finished rows kept)."""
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
