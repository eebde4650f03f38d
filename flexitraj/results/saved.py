"""Saved objects: a reference and a simulation as loaded from a run folder.

Owns :func:`load_reference` (a :class:`flexitraj.Reference` from ``reference.npz``:
the same class as a synthesized one, see :meth:`flexitraj.Reference.from_saved`),
:func:`rebuild_model` (its model generated again from the problem copy) and
:class:`SavedSimulation` (the attributes of a :class:`flexitraj.Simulation`).
"""
from __future__ import annotations

import json
from typing import Mapping

import numpy as np

from flexitraj.reference.trajectory import ModelParameters, Reference, Frames, decode_names
from flexitraj.results.provenance import problem_from_record
from flexitraj.results.schema import SIMULATION_SCALARS, SIMULATION_SCHEMA
from flexitraj.results.store import num, unjson

__all__ = ["ModelParameters", "SavedReference", "SavedSimulation", "SavedWalk", "load_reference",
           "rebuild_model"]

#: the former name of a loaded reference: one class, :class:`flexitraj.Reference`
SavedReference = Reference


def rebuild_model(ref: Reference):
    """The :class:`flexitraj.ElasticModel` of a loaded reference, generated again.

    The robot of the saved problem text gets the saved model parameters (joint
    types, C, Bxi, rest angles, motors: the reference's model, e.g. the *estimated*
    elasticity). A reference planned on a moving platform (``stats["platform"] ==
    "aware"``) gets the platform model and its motion (``ref.platform``) back. Raises
    ValueError without a problem copy or when the joints differ.
    """
    from dataclasses import replace as _replace

    from flexitraj.description.types import Motor
    from flexitraj.model.dynamics import build_model
    robot = problem_from_record(ref.problem_record or {}).robot
    a = ref.arrays
    p = ref.parameters
    frames = list(p.frame_names)
    if [j.name for j in robot.joints] != frames:
        raise ValueError("the saved problem's robot has other joints than the reference")
    ftypes = decode_names(a["frame_types"])
    fq = np.asarray(a["frame_q_locked"], float)
    jpos = {nm: i for i, nm in enumerate(p.joint_names)}
    mpos = {nm: i for i, nm in enumerate(p.motor_names)}
    joints = []
    for k, j in enumerate(robot.joints):
        kw = {"type": ftypes[k], "q_locked": float(fq[k])}
        if j.name in jpos:
            i = jpos[j.name]
            kw.update(stiffness=float(p.stiffness[i]), damping=float(p.damping[i]))
        if j.name in mpos:
            i = mpos[j.name]
            kw["motor"] = Motor(I=float(p.motor_I[i]), B=float(p.motor_B[i]), S=float(p.motor_S[i]))
        joints.append(_replace(j, **kw))
    # planned with a prescribed motion (a model with the base input); an elastic deck's
    # plan has the deck among its joints instead
    aware = ((ref.stats or {}).get("platform") == "aware"
             and not any(j.support for j in robot.joints))
    model = build_model(robot.with_joints(joints), force_point=p.force_point, platform=aware)
    if aware:               # planned on a moving platform: its motion, from the saved problem
        from flexitraj.model.platform import platform_motion
        problem = problem_from_record(ref.problem_record or {})
        ref.platform = platform_motion(problem.platform, problem.robot.gravity)
    if tuple(model.joint_names) != p.joint_names or tuple(model.motor_names) != p.motor_names:
        raise ValueError("the rebuilt model's joints differ from the saved reference's")
    return model


def load_reference(arrays: Mapping[str, np.ndarray], *, problem_record: Mapping | None = None,
                   summary: Mapping | None = None) -> Reference:
    """The :class:`flexitraj.Reference` of the arrays of a ``reference.npz``
    (:meth:`flexitraj.Reference.from_saved`; its model is rebuilt on demand by
    :func:`rebuild_model`)."""
    stats = unjson(json.loads(str(arrays["stats_json"]))) if "stats_json" in arrays else {}
    return Reference.from_saved(arrays, stats=stats, problem_record=problem_record,
                                summary=summary, rebuild=rebuild_model,
                                load_problem=problem_from_record)


class SavedSimulation(Frames):
    """A simulation loaded from ``simulation.npz``: the attributes of
    :class:`flexitraj.simulation.simulator.Simulation` (time-first arrays ``t, q, dq, xi, load``
    over ``joint_names``, ``theta, dtheta, u`` over ``motor_names``, ``wrench``,
    ``zmp``; scalars ``success, status, message, t_fail, zmp_exit_time,
    fraction_outside, kind, wall_time``) and ``arrays`` (everything in the file)."""

    _schema = SIMULATION_SCHEMA

    def saved_arrays(self) -> tuple[dict, dict]:
        """The arrays of ``simulation.npz`` and the JSON summary, as they were loaded."""
        return dict(self.arrays), self.summary()

    def __init__(self, arrays: Mapping[str, np.ndarray]):
        self.arrays = dict(arrays)
        a = self.arrays
        info = json.loads(str(a["info_json"])) if "info_json" in a else {}
        for k in ("t_fail", "zmp_exit_time", "fraction_outside", "wall_time"):
            if isinstance(info.get(k), str):
                info[k] = num(info[k])
        self.info = info = unjson(info)
        for k in SIMULATION_SCALARS:
            setattr(self, k, info.get(k))
        for k, v in a.items():
            if k in ("info_json", "schema", "joint_names", "motor_names"):
                continue
            setattr(self, k, v)
        self.joint_names = decode_names(a.get("joint_names"))
        self.motor_names = decode_names(a.get("motor_names"))

    def summary(self) -> dict:
        out = dict(self.info)
        if getattr(self, "t", None) is not None and np.size(self.t):
            out["t_end"] = float(self.t[-1])
            out["samples"] = int(np.size(self.t))
        return out

    def to_dict(self) -> dict[str, np.ndarray]:
        """Flat columns (``q.<joint>``, ``theta.<motor>``, ``wrench.Fz``, ``zmp.x``...)."""
        names = {k: self.joint_names for k in ("q", "dq", "xi", "load")}
        names.update({k: self.motor_names for k in ("theta", "dtheta", "u")})
        return self._columns(self.arrays, SIMULATION_SCHEMA, names)

    def __repr__(self) -> str:
        n = np.size(getattr(self, "t", ()))
        return f"SavedSimulation({self.kind!r}, status={self.status!r}, samples={n})"


class SavedWalk:
    """A walk reference loaded from ``walk.npz`` (:data:`flexitraj.results.schema.WALK_SCHEMA`):
    what the figures, the metrics and the tables read of a
    :class:`flexitraj.reference.walk.WalkReference` (``kind``, ``status``, ``success``,
    ``duration``, ``stats``, ``joint_names``, ``motor_names``, :meth:`phase_table`,
    :meth:`grid`, :meth:`stick_nodes`, ``switches``, ``weight``) without its models: the
    arrays as saved, on their 1 ms grid. The collocation values (``colloc_*``) are kept in
    the file but not read back: a saved walk is not sampled off its grid, and the jumps
    through the switches and the periodic residual are in its metrics (``meta.json``)."""

    GRID_KEYS = ("t", "phase", "q", "dq", "ddq", "xi", "load", "theta", "dtheta", "u", "zmp",
                 "stick_p") + tuple(f"{side}_{k}" for side in ("left", "right")
                                    for k in ("wrench", "cop", "at", "loaded", "sole", "tilt",
                                              "yaw"))

    def __init__(self, arrays: Mapping[str, np.ndarray]):
        self.arrays = a = dict(arrays)
        self.kind = str(a["kind"])
        self.status = str(a["status"])
        self.success = bool(a["success"])
        self.duration = float(a["duration"])
        self.elasticity_estimate = float(a["elasticity_estimate"])
        self.stats = unjson(json.loads(str(a["stats_json"]))) if "stats_json" in a else {}
        self.joint_names = decode_names(a["joint_names"])
        self.motor_names = decode_names(a["motor_names"])

    @property
    def weight(self) -> float:
        """The robot's weight [N]."""
        return float(self.arrays["weight"])

    def phase_table(self) -> list[dict]:
        """Per phase: ``kind``, ``stance``, ``t0``, ``t1``, ``root_at``, ``other_from``,
        ``other_to``, ``intervals`` (as :meth:`WalkReference.phase_table`)."""
        a = self.arrays
        return [{"kind": str(k), "stance": str(s), "t0": float(t0), "t1": float(t1),
                 "root_at": [float(x) for x in r], "other_from": [float(x) for x in f],
                 "other_to": [float(x) for x in o], "intervals": int(n)}
                for k, s, t0, t1, r, f, o, n in zip(
                    decode_names(a["phase_kind"]), decode_names(a["phase_stance"]),
                    a["phase_t0"], a["phase_t1"], a["phase_root_at"], a["phase_other_from"],
                    a["phase_other_to"], a["phase_intervals"])]

    @property
    def switches(self) -> np.ndarray:
        return np.asarray(self.arrays["phase_t1"], float)[:-1]

    def grid(self, dt: float = 1.0e-3) -> dict:
        """The saved 1 ms resampling (``dt`` must be its spacing)."""
        t = np.asarray(self.arrays["t"], float)
        if t.size > 1 and abs((t[1] - t[0]) - dt) > 1e-9:
            raise ValueError(f"a saved walk is kept at {t[1] - t[0]:g} s, not {dt:g} s")
        return {k: self.arrays[k] for k in self.GRID_KEYS if k in self.arrays}

    def stick_nodes(self) -> tuple[tuple, np.ndarray]:
        """``(names, segments)`` of the stick figure (as :meth:`WalkReference.stick_nodes`)."""
        return decode_names(self.arrays["stick_names"]), np.asarray(self.arrays["stick_segments"])

    def summary_json(self) -> dict:
        """The JSON summary of ``meta.json``."""
        return {"kind": self.kind, "status": self.status, "success": self.success,
                "duration": self.duration, "walk": True, "phases": self.phase_table(),
                "stats": {k: self.stats[k] for k in ("iterations", "objective", "solve_time",
                                                     "nlp_build_time", "max_violation",
                                                     "worst_constraint", "variables",
                                                     "constraints", "intervals", "steps")
                          if k in self.stats}}

    def __repr__(self) -> str:
        return (f"SavedWalk({self.kind!r}, status={self.status!r}, "
                f"{len(self.phase_table())} phases, {self.duration:.3f} s)")
