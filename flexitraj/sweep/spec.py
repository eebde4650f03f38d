"""The sweep file and its cases: format, validation, case ids.

Owns the vocabulary of a sweep (the special axes -- ``reference``, ``push``, the
scales, ``plant`` -- the metric, floor-metric and timing column names of the results
table), :class:`Case` and :class:`Sweep`, :func:`load_sweep` (the TOML sweep file
validated: one line naming the file and the field on error), the stable case ids
(:func:`case_id`, a hash of the case's values) and the Cartesian product / random
samples / random joint-type assignments (:func:`type_assignments`) of the cases.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from flexitraj.analysis.metrics import is_number
from flexitraj.description.types import JOINT_TYPES, REFERENCE_KINDS
from flexitraj.errors import ProblemError


#: the joint types ``[random_types]`` draws from when a table gives none, in the order
#: its seeded draws index (kept: the same seed gives the same assignments)
DRAW_ORDER = ("AE", "AR", "LE", "LR")
KINDS = REFERENCE_KINDS
#: special axes: the reference kind, and factors on the TRUE spring parameters
SCALE_AXES = {"stiffness_scale": "stiffness", "damping_scale": "damping"}
#: ``plant``: the simulated plant (flexitraj.simulation.simulator.PLANTS); ``types``: a joint-type
#: assignment ``{joint: type}`` drawn by ``[random_types]``
SPECIAL_AXES = ("reference", "push", *SCALE_AXES, "plant", "types")
#: keys of a ``push`` axis value (a table; or the string "none")
PUSH_KEYS = ("point", "force", "moment", "start", "stop")
#: the estimate axis: a value is a factor on C, Bxi (the problem field) or a table of
#: :data:`ESTIMATE_KEYS` -- the estimate given joint by joint (:func:`estimate_overrides`)
ESTIMATE_AXIS = "reference.elasticity_estimate"
ESTIMATE_KEYS = ("label", "joints", "source")
RESULTS_FILE = "results.csv"
CONTEXT_FILE = "sweep.json"

#: scalar tracking metrics recorded per case (see flexitraj.analysis.metrics.tracking_metrics)
METRICS = ("zmp_error_max", "zmp_error_rms", "zmp_excursion_max", "q_error_max",
           "q_error_rms", "theta_error_max", "theta_error_rms", "time_outside",
           "fraction_outside", "first_exit_time", "xi_max", "u_peak", "t_end")
#: what a run on the floor (plant "mujoco-floor") did with the stance foot
#: (flexitraj.analysis.metrics.floor_metrics): columns of sweeps with a floor plant
FLOOR_METRICS = ("foot_tilt_max", "liftoff_time", "foot_slip_max", "fell", "fall_time",
                 "cop_error_max", "cop_error_rms")
#: a case's wall time [s] split: compile (C generation + gcc, flexitraj.common.compiled), solve
#: (IPOPT, rigid + elastic), simulate (closed loop + metrics, its compile excluded) and
#: other (problem and model builds, NLP assembly, the motor-side pass); they sum to
#: time_total = time_rigid + time_case (a rigid solve shared by several cases counts in
#: each of them; time_rigid_compile is its compile part)
TIMING_COLUMNS = ("time_compile", "time_solve", "time_simulate", "time_other", "time_total")
#: leading and trailing columns of results.csv (axis columns go in between)
HEAD_COLUMNS = ("case_id", "ok", "stage", "status", "message", "reference")
TAIL_COLUMNS = (*METRICS, "ref_iterations", "ref_objective", "rigid_iterations",
                "rigid_key", "time_rigid", "time_rigid_compile", "time_reference", "time_case",
                *TIMING_COLUMNS, "worker", "finished")

_SWEEP_KEYS = ("base", "description", "axes", "random", "random_types", "options")
_RANDOM_KEYS = ("n", "seed", "ranges")
_TYPES_KEYS = ("n", "seed", "joints", "types")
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
        """The problem-field overrides (the special axes removed; a ``types`` assignment
        becomes ``joints.NAME.type`` overrides; an estimate table, those of
        :func:`estimate_overrides`)."""
        out = {}
        for k, v in self.values.items():
            if k == ESTIMATE_AXIS:
                out.update(estimate_overrides(v))
            elif k not in SPECIAL_AXES:
                out[k] = v
        for joint, kind in (self.values.get("types") or {}).items():
            out[f"joints.{joint}.type"] = kind
        return out

    @property
    def plant(self) -> str:
        """The simulated plant (the ``plant`` axis; default ``"flexitraj"``)."""
        return self.values.get("plant", "flexitraj")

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
    types_n: int = 0
    """``[random_types]``: the number of joint-type assignments drawn (0: none)."""
    types_seed: int = 0
    types_joints: tuple[str, ...] = ()
    """The joints whose types are drawn, in the file's order."""
    types_choices: tuple[tuple[str, ...], ...] = ()
    """The types each of ``types_joints`` is drawn from."""

    @property
    def plants(self) -> tuple[str, ...]:
        """The plants the cases simulate."""
        for k, vals in self.axes:
            if k == "plant":
                return tuple(vals)
        return ("flexitraj",)

    def types_label(self, types: Mapping[str, str] | None) -> str:
        """A joint-type assignment as one short string: the types in the order of
        ``types_joints`` (e.g. ``"LR LR AE AR ..."``)."""
        if not types:
            return ""
        return " ".join(types[j] for j in self.types_joints)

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
        """Every varied name: the axes, then the random fields, then ``types`` when
        joint types are drawn (``reference`` included only when it is an axis)."""
        return (tuple(k for k, _ in self.axes) + tuple(k for k, _, _ in self.ranges)
                + (("types",) if self.types_n else ()))

    @property
    def numeric_fields(self) -> tuple[str, ...]:
        """Varied names whose values are all real numbers (for plots)."""
        out = []
        for k, vals in self.axes:
            if k not in ("reference", "plant") and all(is_number(v) for v in vals):
                out.append(k)
        out.extend(k for k, _, _ in self.ranges)
        return tuple(out)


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
        elif k == ESTIMATE_AXIS and any(isinstance(v, Mapping) for v in vals):
            labels = []
            for v in vals:
                if isinstance(v, Mapping):
                    try:
                        labels.append(estimate_table(v)["label"])
                    except ValueError as exc:
                        raise err("axes", _quote(k), str(exc)) from None
            if len(set(labels)) != len(labels):
                raise err("axes", _quote(k), "two estimate tables have one label")
        elif k in SCALE_AXES:
            bad = [v for v in vals if not is_number(v) or v <= 0]
            if bad:
                raise err("axes", _quote(k), f"expected numbers > 0, got {bad[0]!r}")
        elif k == "plant":
            from flexitraj.simulation.simulator import PLANTS
            bad = [v for v in vals if v not in PLANTS]
            if bad:
                raise err("axes", k, f"expected plants among {', '.join(PLANTS)}, got {bad[0]!r}")
        elif k == "types":
            raise err("axes", k, "joint types are drawn by a [random_types] table "
                                 "(n, seed, joints, types), or set one field "
                                 "\"joints.NAME.type\" = [...] per joint")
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
                    or not all(is_number(v) for v in lohi) or lohi[0] > lohi[1]):
                raise err(where, _quote(k), f"expected [lo, hi] with finite numbers lo <= hi, got {lohi!r}")
            if k in SCALE_AXES and lohi[0] <= 0:
                raise err(where, _quote(k), f"expected a factor > 0, got {lohi[0]!r}")
            ranges.append((k, lohi[0], lohi[1]))
    types = _random_types(data.get("random_types"), err, axes, ranges)
    if not axes and not ranges and not types.get("types_n"):
        raise err(None, "axes", "the sweep varies nothing: give an [axes] table, [random] "
                                "samples or [random_types]")

    sweep = Sweep(file=file, base=base, axes=tuple(axes), random_n=int(n), random_seed=int(seed),
                  ranges=tuple(ranges), options=options, cases=(), description=description,
                  text=text, **types)
    _check_fields(sweep)
    return _with_cases(sweep)


def _random_types(rt, err, axes, ranges) -> dict:
    """The ``[random_types]`` table, checked: ``n`` assignments (distinct), ``seed``, the
    ``joints`` whose types are drawn and the ``types`` drawn from (uniformly)."""
    if rt is None:
        return {}
    where = "random_types"
    if not isinstance(rt, Mapping):
        raise err(None, where, "expected a table with n, seed, joints and types")
    for k in rt:
        if k not in _TYPES_KEYS:
            raise err(where, k, f"unknown key; allowed: {', '.join(_TYPES_KEYS)}")
    n = rt.get("n")
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise err(where, "n", f"expected the number of assignments, an integer >= 1, got {n!r}")
    seed = rt.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise err(where, "seed", f"expected an integer >= 0, got {seed!r}")
    joints = rt.get("joints")
    if isinstance(joints, Mapping):           # a table: joint -> the types it draws from
        if "types" in rt:
            raise err(where, "types", "give the types per joint in [random_types.joints] "
                                      "or one list for every joint, not both")
        if not joints:
            raise err(where, "joints", "expected at least one joint")
        per = []
        for j, ch in joints.items():
            if (not isinstance(ch, list) or not ch or len(set(map(str, ch))) != len(ch)
                    or any(t not in JOINT_TYPES for t in ch)):
                raise err(where, f"joints.{j}", f"expected distinct types among "
                                                f"{', '.join(JOINT_TYPES)}, got {ch!r}")
            per.append(tuple(ch))
        joints = list(joints)
    else:
        if (not isinstance(joints, list) or not joints
                or not all(isinstance(j, str) and j for j in joints)):
            raise err(where, "joints", "expected a list of joint names (with types = [...]) "
                                       "or a table joint = [types]")
        if len(set(joints)) != len(joints):
            raise err(where, "joints", "a joint is listed twice")
        choices = rt.get("types", list(DRAW_ORDER))
        if (not isinstance(choices, list) or not choices
                or any(t not in JOINT_TYPES for t in choices)
                or len(set(choices)) != len(choices)):
            raise err(where, "types", f"expected distinct types among "
                                      f"{', '.join(JOINT_TYPES)}, got {choices!r}")
        per = [tuple(choices)] * len(joints)
    possible = math.prod(len(ch) for ch in per)
    if n > possible:
        raise err(where, "n", f"only {possible} distinct assignments of these joints exist, "
                              f"asked for {n}")
    varied = {k for k, _ in axes} | {k for k, _, _ in ranges}
    for j in joints:
        if f"joints.{j}.type" in varied:
            raise err(where, "joints", f"the type of {j} is also an axis or a random range")
    return {"types_n": int(n), "types_seed": int(seed), "types_joints": tuple(joints),
            "types_choices": tuple(per)}


def type_assignments(sweep: Sweep) -> list[dict]:
    """The ``[random_types]`` assignments: ``types_n`` distinct ``{joint: type}`` tables,
    each joint's type drawn uniformly from its ``types_choices`` with
    ``numpy.random.default_rng(seed)`` (the same file gives the same assignments on every
    machine; a repeated draw is drawn again); ``[{}]`` without them."""
    if not sweep.types_n:
        return [{}]
    rng = np.random.default_rng(sweep.types_seed)
    out, seen = [], set()
    while len(out) < sweep.types_n:
        draw = tuple(ch[int(rng.integers(0, len(ch)))] for ch in sweep.types_choices)
        if draw in seen:
            continue
        seen.add(draw)
        out.append(dict(zip(sweep.types_joints, draw)))
    return out


def estimate_table(value) -> dict:
    """An estimate axis table, checked: ``{label = "identified", joints = {NAME = {
    stiffness = C, damping = Bxi}}, source = "..."}`` (``source``, optional: where the
    values come from, for the record). Returns ``{"label", "joints", "source"}``.

    Raises
    ------
    ValueError
        A missing or unknown key, an empty label or joints table (the joints' values are
        checked by the problem, ``[reference] estimate_joints``).
    """
    if not isinstance(value, Mapping):
        raise ValueError(f"expected a number or a table {{label, joints}}, got {value!r}")
    unknown = [k for k in value if k not in ESTIMATE_KEYS]
    if unknown:
        raise ValueError(f"unknown key {unknown[0]!r}; allowed: {', '.join(ESTIMATE_KEYS)}")
    label = value.get("label")
    if not isinstance(label, str) or not label.strip():
        raise ValueError("label: expected a non-empty string, e.g. \"identified\"")
    joints = value.get("joints")
    if not isinstance(joints, Mapping) or not joints:
        raise ValueError("joints: expected a table {NAME = {stiffness = C, damping = Bxi}}")
    source = value.get("source", "")
    if not isinstance(source, str):
        raise ValueError("source: expected a string")
    return {"label": label.strip(), "joints": {str(k): dict(v) if isinstance(v, Mapping) else v
                                               for k, v in joints.items()}, "source": source}


def estimate_overrides(value) -> dict:
    """The problem overrides of an estimate axis value: a number ``f`` ->
    ``{"reference.elasticity_estimate": f}``; a table (:func:`estimate_table`) -> the
    factor 1 and ``reference.estimate_joints`` = its joints (applied to the elastic
    reference's model and tvlqr's design model only; the plant keeps the true values)."""
    if isinstance(value, Mapping):
        return {ESTIMATE_AXIS: 1.0, "reference.estimate_joints": estimate_table(value)["joints"]}
    return {ESTIMATE_AXIS: value}


def estimate_label(value):
    """What a row of an estimate axis is called: the factor (a float), or a table's label."""
    if isinstance(value, Mapping):
        return str(value.get("label", "table"))
    return value


def push_of(value):
    """A :class:`flexitraj.Push` from a ``push`` axis value: ``"none"`` (None) or a table
    ``{point, force = [fx, fy, fz] (N), moment = [mx, my, mz] (N m, optional), start,
    stop (s)}`` (the wrench the environment applies, ground frame). Raises ValueError."""
    from flexitraj.simulation.simulator import Push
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
    from flexitraj.description.validate import load_problem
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
    checks += [("random_types", f"joints.{j}.type", t)
               for j, ch in zip(sweep.types_joints, sweep.types_choices) for t in ch]
    for table, k, v in checks:
        try:
            load_problem(sweep.base, overrides={**base, **(
                estimate_overrides(v) if k == ESTIMATE_AXIS else {k: v})})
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
    assignments = type_assignments(sweep)
    for combo, sample, types in itertools.product(itertools.product(*grids), _samples(sweep),
                                                  assignments):
        values = dict(zip(names, combo))
        values.update(sample)
        if types:
            values["types"] = types
        values.setdefault("reference", sweep.options["reference"])
        cid = case_id(values)
        if cid in seen:
            continue
        seen.add(cid)
        cases.append(Case(id=cid, values=values))
    return Sweep(**{f.name: getattr(sweep, f.name) for f in fields(sweep) if f.name != "cases"},
                 cases=tuple(cases))
