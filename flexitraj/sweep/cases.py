"""One case of a sweep, as a worker runs it.

Owns the plain-data spec of a case (:func:`case_spec`), the reuse key of its
rigid reference (:func:`rigid_key`), the per-process model cache
(:func:`cached_model`, least recently used, :data:`flexitraj.model.cache.MODELS`),
:func:`solve_rigid` and :func:`finish_case` (reference, closed-loop simulation,
tracking metrics; every failure becomes a row, never an exception) and
:func:`evaluate_case` (one case alone, in this process).
"""
from __future__ import annotations

import math
import os
import socket
import time

from datetime import datetime, timezone
from typing import Any, Mapping

import numpy as np

from flexitraj.model.cache import cached_model
from flexitraj.common.compiled import compile_seconds
from flexitraj.errors import ProblemError, SolverError, printable
from flexitraj.sweep.spec import (FLOOR_METRICS, METRICS, SPECIAL_AXES, Case, Sweep, _digest,
    push_of)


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
            "push": case.push, "plant": case.plant,
            "max_iter": int(sweep.options.get("max_iter") or 1000)}


def rigid_spec(spec: Mapping) -> dict:
    """The part of a case spec its rigid reference depends on."""
    return {"base": spec["base"], "base_overrides": dict(spec["base_overrides"]),
            "overrides": {k: v for k, v in spec["overrides"].items() if rigid_relevant(k)},
            "max_iter": spec["max_iter"]}


def rigid_key(spec: Mapping) -> str:
    """Cases with one rigid key share their rigid reference."""
    return _digest(rigid_spec(spec), 16)


def load_case_problem(spec: Mapping):
    from flexitraj.description.validate import load_problem
    overrides = {**spec["base_overrides"], **spec["overrides"]}
    problem = load_problem(spec["base"], overrides=overrides)
    scales = spec.get("scales") or {}
    if scales:
        extra = {}
        for j in problem.robot.joints:
            if j.type in ("AE", "LE") and not j.support:    # the robot's springs, not a deck's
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


def _solve_time(exc: BaseException) -> float:
    """IPOPT's time [s] in a failed synthesis (the partial reference's stats), else 0."""
    stats = getattr(getattr(exc, "result", None), "stats", None) or {}
    try:
        value = float(stats.get("solve_time", 0.0))
    except (TypeError, ValueError):
        return 0.0
    return value if math.isfinite(value) else 0.0


def solve_rigid(spec: Mapping) -> dict:
    """Solve the rigid reference of a case (a rigid spec, :func:`rigid_spec`, or a case
    spec); never raises. Returns a plain payload: ``ok``, ``status``, the collocation
    values ``q, v, a`` over ``joint_names``, ``duration``, ``scheme``, ``intervals``,
    ``stats`` and ``time`` [s]; or ``ok=False`` with ``stage``, ``status``, ``message``."""
    from flexitraj.ocp.synthesis import synthesize
    spec = rigid_spec(spec) if "kind" in spec else spec
    t0 = time.perf_counter()
    c0 = compile_seconds()
    try:
        problem = load_case_problem(spec)
    except Exception as exc:
        return {**_failure("load", exc), "time": time.perf_counter() - t0, "compile_time": 0.0}
    try:
        plant = cached_model(problem.robot)
        rigid = cached_model(problem.robot.rigid())
        ref = synthesize(problem, reference="rigid", plant_model=plant, rigid_model=rigid,
                         max_iter=spec["max_iter"], verbose=False)
    except Exception as exc:
        return {**_failure("rigid", exc), "time": time.perf_counter() - t0,
                "compile_time": compile_seconds() - c0,
                "stats": {"solve_time": _solve_time(exc)}}
    st = ref.stats
    return {"ok": True, "status": ref.status, "q": np.asarray(ref.q), "v": np.asarray(ref.v),
            "a": np.asarray(ref.a), "duration": float(ref.duration), "scheme": ref.scheme,
            "intervals": int(ref.intervals), "knots": np.asarray(ref.colloc.knot_times),
            "joint_names": list(ref.joint_names),
            "stats": {"iterations": int(st.get("iterations") or 0),
                      "objective": float(st.get("objective", math.nan)),
                      "solve_time": float(st.get("solve_time", math.nan)),
                      "nlp_build_time": float(st.get("nlp_build_time", math.nan)),
                      "message": str(st.get("message", "")),
                      # aware or blind on a platform (a blind plan holds an elastic deck)
                      "platform": st.get("platform")},
            "time": time.perf_counter() - t0, "compile_time": compile_seconds() - c0}


def rigid_reference(payload: Mapping, model, problem=None):
    """The shared rigid reference of ``payload`` over ``model``; when ``problem``'s plan
    is aware of a moving platform, it is given the platform's motion and the platform
    model of ``model``'s robot (decided from the problem, so that a payload saved before
    a resume needs no flag)."""
    from flexitraj.model.platform import platform_motion
    from flexitraj.reference.trajectory import Reference
    motion = None
    aware = (problem is not None and problem.platform.moving
             and problem.platform.reference == "aware")      # what the case's plan is
    if aware:
        motion = platform_motion(problem.platform, problem.robot.gravity)
        model = cached_model(model.robot, platform=True)
    if tuple(payload["joint_names"]) != tuple(model.joint_names):
        raise ValueError(f"the shared rigid reference is over {payload['joint_names']}, "
                         f"the case's robot over {list(model.joint_names)}")
    ref = Reference(kind="rigid", status=payload["status"], success=True,
                    duration=float(payload["duration"]), scheme=payload["scheme"],
                    intervals=int(payload["intervals"]), model=model,
                    q=np.array(payload["q"], float), v=np.array(payload["v"], float),
                    a=np.array(payload["a"], float), stats=dict(payload["stats"]),
                    elasticity_estimate=np.inf, knots=np.array(payload["knots"], float))
    ref.platform = motion
    return ref


def finish_case(spec: Mapping, rigid: Mapping) -> dict:
    """Run one case given its rigid reference's payload (:func:`solve_rigid`); never
    raises. Returns the case's result row (plain values, see :data:`TAIL_COLUMNS`)."""
    from flexitraj.analysis.metrics import floor_metrics, tracking_metrics
    from flexitraj.ocp.synthesis import synthesize
    from flexitraj.simulation.simulator import simulate
    t0 = time.perf_counter()
    c0 = compile_seconds()
    row: dict[str, Any] = {"case_id": spec["id"], "reference": spec["kind"],
                           "rigid_iterations": (rigid.get("stats") or {}).get("iterations"),
                           "time_rigid": rigid.get("time"), "rigid_key": rigid_key(spec),
                           "time_rigid_compile": rigid.get("compile_time"),
                           "worker": _worker_name()}
    # wall time split (spec.TIMING_COLUMNS): what this case spent, its rigid solve included
    split = {"solve": _number((rigid.get("stats") or {}).get("solve_time")),
             "simulate": 0.0, "simulate_compile": 0.0}

    def done(**kw):
        row.update(kw)
        row["time_case"] = time.perf_counter() - t0
        row["finished"] = datetime.now(timezone.utc).isoformat(timespec="microseconds")
        total = _number(rigid.get("time")) + row["time_case"]
        comp = _number(rigid.get("compile_time")) + compile_seconds() - c0
        sim = max(split["simulate"] - split["simulate_compile"], 0.0)
        row.update(time_compile=comp, time_solve=split["solve"], time_simulate=sim,
                   time_other=total - comp - split["solve"] - sim, time_total=total)
        return row

    try:
        problem = load_case_problem(spec)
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
        plant = cached_model(problem.robot, platform=problem.platform.moving)
        ref = rigid_reference(rigid, cached_model(problem.robot), problem)
        if spec["kind"] == "elastic":
            stage = "elastic"
            t1 = time.perf_counter()
            est = cached_model(problem.reference.estimate_robot(problem.robot))
            try:
                ref = synthesize(problem, reference="elastic", warm_start=ref,
                                 estimate_model=est, max_iter=spec["max_iter"], verbose=False)
            except Exception as exc:
                split["solve"] += _solve_time(exc)
                raise
            split["solve"] += _number(ref.stats.get("solve_time"))
            row["time_reference"] = time.perf_counter() - t1
        else:
            row["time_reference"] = 0.0
        row["ref_iterations"] = ref.stats.get("iterations")
        row["ref_objective"] = ref.stats.get("objective")
        stage = "simulate"
        t2, cs = time.perf_counter(), compile_seconds()
        push = push_of(spec.get("push"))
        which = spec.get("plant") or "flexitraj"
        try:
            if push is None:
                sim = simulate(problem, ref, model=plant, plant=which)
            else:
                sim = simulate(problem, ref, push=push, plant=which,
                               model=cached_model(problem.robot, force_point=push.point,
                                                  platform=problem.platform.moving))
            met = tracking_metrics(ref, sim, foot=problem.robot.foot)
            if which == "mujoco-floor":
                met.update(floor_metrics(ref, sim))
        finally:
            split["simulate"] = time.perf_counter() - t2
            split["simulate_compile"] = compile_seconds() - cs
    except Exception as exc:
        return done(**_failure(stage, exc))
    row.update({k: met.get(k) for k in METRICS})
    if which == "mujoco-floor":
        row.update({k: met.get(k) for k in FLOOR_METRICS})
    if not sim.success:
        t_fail = getattr(sim, "t_fail", None)
        at = f" at t = {t_fail:.4f} s" if t_fail is not None else ""
        return done(ok=False, stage="simulate", status=str(sim.status),
                    message=_one_line(f"simulation {sim.status}{at}: {sim.message}"))
    return done(ok=True, stage="done", status="ok", message="")


def _number(v) -> float:
    """A recorded time as a float (missing or not finite: 0)."""
    try:
        v = float(v)
    except (TypeError, ValueError):
        return 0.0
    return v if math.isfinite(v) else 0.0


def evaluate_case(sweep: Sweep, case: Case) -> dict:
    """One case alone, in this process: its own rigid solve, then :func:`finish_case`
    (the code a sweep's workers run, without Dask and without sharing)."""
    spec = case_spec(sweep, case)
    return finish_case(spec, solve_rigid(rigid_spec(spec)))
