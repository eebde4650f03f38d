"""Saved objects: a reference and a simulation as loaded from a run folder.

Owns :class:`SavedReference` (the loaded reference: exact on the 1 ms grid, exact
elsewhere through the rebuilt model when the problem copy is there),
:class:`SavedSimulation`, :class:`ModelParameters` (the model data a loaded
reference carries without casadi) and the table views (``to_dict``, ``to_frame``).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from .provenance import problem_from_record
from .schema import SAMPLE_SCHEMA, SIMULATION_SCALARS, SIMULATION_SCHEMA
from .store import _num, _unjson

class _Frames:
    """``to_dict`` / ``to_frame`` over time-first arrays with column names."""

    def to_dict(self) -> dict[str, np.ndarray]:
        """Flat columns ``{"t": ..., "q.r_knee": ..., "zmp.x": ...}`` (1-D arrays)."""
        raise NotImplementedError

    def to_frame(self):
        """A pandas DataFrame of :meth:`to_dict` (units in ``df.attrs["units"]``).

        pandas is optional: raises ImportError with a hint when it is missing.
        """
        try:
            import pandas as pd
        except ImportError:   # pragma: no cover - depends on the environment
            raise ImportError("to_frame() needs pandas (pip install pandas); "
                              "to_dict() gives the same columns as numpy arrays") from None
        cols = self.to_dict()
        df = pd.DataFrame(cols)
        df.attrs["units"] = self._units(cols)
        return df

    @staticmethod
    def _columns(arrays: Mapping, schema: Mapping, names: Mapping[str, tuple]) -> dict:
        out = {"t": np.asarray(arrays["t"])}
        wrench = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
        for k in schema:
            if k == "t" or k not in arrays:
                continue
            a = np.asarray(arrays[k])
            if a.ndim != 2 or a.shape[0] != out["t"].shape[0] or a.dtype.kind not in "biuf":
                continue
            labels = (wrench if k == "wrench" else ("x", "y") if k == "zmp"
                      else names.get(k, tuple(str(i) for i in range(a.shape[1]))))
            if len(labels) != a.shape[1]:
                labels = tuple(str(i) for i in range(a.shape[1]))
            for i, lab in enumerate(labels):
                out[f"{k}.{lab}"] = a[:, i]
        return out

    def _units(self, cols) -> dict:
        schema = self._schema
        out = {}
        for c in cols:
            k = c.split(".", 1)[0]
            unit = schema.get(k, ("", ""))[0]
            if k == "wrench":
                unit = "N" if c.split(".", 1)[1].startswith("F") else "N m"
            out[c] = unit
        return out


@dataclass(frozen=True, eq=False)
class ModelParameters:
    """The model data of a saved reference (duck-compatible with the attributes of
    :class:`flexitraj.ElasticModel` that :mod:`flexitraj.analysis` uses)."""

    joint_names: tuple
    motor_names: tuple
    types: tuple
    stiffness: np.ndarray
    damping: np.ndarray
    q_rest: np.ndarray
    motor_I: np.ndarray
    motor_B: np.ndarray
    motor_S: np.ndarray
    index_AE: np.ndarray
    index_LE: np.ndarray
    index_AR: np.ndarray
    index_motor: np.ndarray
    motor_is_AE: np.ndarray
    frame_names: tuple
    frame_parents: np.ndarray
    point_names: tuple
    point_joints: np.ndarray
    force_point: str | None = None

    @property
    def n(self) -> int:
        return len(self.joint_names)

    @property
    def nu(self) -> int:
        return len(self.motor_names)

    @property
    def elastic_motor_names(self) -> tuple:
        return tuple(self.joint_names[i] for i in self.index_AE)


def _reference_module():
    """``flexitraj.reference`` (imported after ``flexitraj.ocp``, which it needs)."""
    from .. import ocp  # noqa: F401 -- reference <-> ocp import order
    from .. import reference
    return reference


def _names(a) -> tuple:
    return tuple(str(x) for x in np.atleast_1d(a)) if a is not None and np.size(a) else ()


class SavedReference(_Frames):
    """A reference loaded from ``reference.npz`` (see the module docstring for what
    is exact).

    Attributes mirror :class:`flexitraj.reference.Reference`: ``kind, status,
    success, duration, scheme, intervals, elasticity_estimate, stats, q, v, a``
    (collocation, n × n_points), ``t`` (collocation grid), ``t_fine, xi_fine``,
    ``joint_names, motor_names``; plus ``grid`` (the 1 ms resampling, a dict of the
    :data:`SAMPLE_SCHEMA` arrays), ``parameters`` (:class:`ModelParameters`),
    ``foot`` (:class:`flexitraj.Foot`) and ``arrays`` (everything in the file).
    """

    _schema = SAMPLE_SCHEMA

    def __init__(self, arrays: Mapping[str, np.ndarray], *, problem_record: Mapping | None = None,
                 summary: Mapping | None = None):
        from ..description import Foot
        from ..ocp.transcription import Collocation
        self.arrays = dict(arrays)
        a = self.arrays
        self.kind = str(a["kind"])
        self.status = str(a["status"])
        self.success = bool(a["success"])
        self.duration = float(a["duration"])
        self.scheme = str(a["scheme"])
        self.intervals = int(a["intervals"])
        self.elasticity_estimate = float(a["elasticity_estimate"])
        self.stats = _unjson(json.loads(str(a["stats_json"]))) if "stats_json" in a else {}
        self.q, self.v, self.a = a["colloc_q"], a["colloc_v"], a["colloc_a"]
        self.t_fine = a.get("fine_t", np.zeros(0))
        self.xi_fine = a.get("fine_xi", np.zeros((0, 0)))
        stride = 2 if self.scheme == "hermite-simpson" else 1
        self.colloc = Collocation(scheme=self.scheme, intervals=self.intervals,
                                  duration=self.duration,
                                  knots=np.asarray(a["colloc_t"], float)[::stride])
        self.joint_names = _names(a["joint_names"])
        self.motor_names = _names(a["motor_names"])
        types = _names(a["joint_types"])
        idx = {nm: i for i, nm in enumerate(self.joint_names)}
        self.parameters = ModelParameters(
            joint_names=self.joint_names, motor_names=self.motor_names, types=types,
            stiffness=a["model_stiffness"], damping=a["model_damping"], q_rest=a["model_q_rest"],
            motor_I=a["model_motor_I"], motor_B=a["model_motor_B"], motor_S=a["model_motor_S"],
            index_AE=np.array([i for i, t in enumerate(types) if t == "AE"], int),
            index_LE=np.array([i for i, t in enumerate(types) if t == "LE"], int),
            index_AR=np.array([i for i, t in enumerate(types) if t == "AR"], int),
            index_motor=np.array([idx[nm] for nm in self.motor_names], int),
            motor_is_AE=np.array([types[idx[nm]] == "AE" for nm in self.motor_names], bool),
            frame_names=_names(a["frame_names"]), frame_parents=np.asarray(a["frame_parents"]),
            point_names=_names(a["point_names"]), point_joints=np.asarray(a["point_joints"]),
            force_point=str(a.get("model_force_point", "")) or None)
        self.foot = Foot(center=np.asarray(a["foot_center"], float),
                         size=np.asarray(a["foot_size"], float))
        self.grid = {k: a[k] for k in SAMPLE_SCHEMA if k in a}
        self.problem_record = dict(problem_record) if problem_record else None
        self._summary = dict(summary or {})
        self._exact = None
        self._warned = False

    # ---------------------------------------------------------------- interface
    @property
    def t(self) -> np.ndarray:
        return self.colloc.t

    @property
    def frame_names(self) -> tuple:
        return self.parameters.frame_names

    @property
    def point_names(self) -> tuple:
        return self.parameters.point_names

    def summary(self) -> dict:
        out = dict(self._summary)
        out.update({"kind": self.kind, "status": self.status, "success": self.success,
                    "duration": self.duration, "scheme": self.scheme,
                    "intervals": self.intervals, "elasticity_estimate": self.elasticity_estimate,
                    "stats": self.stats, "joint_names": list(self.joint_names),
                    "motor_names": list(self.motor_names)})
        return out

    def link_motion(self, t):
        """``q, dq, ddq, jerk`` at times ``t`` (exact: the collocation interpolants)."""
        return self.colloc.sample(self.q, self.v, self.a, np.atleast_1d(np.asarray(t, float)))

    def _interp(self, key: str, t: np.ndarray) -> np.ndarray:
        tg = self.grid["t"]
        y = np.asarray(self.arrays[key], float)
        flat = y.reshape(y.shape[0], -1)
        tc = np.clip(t, tg[0], tg[-1])
        out = np.empty((t.size, flat.shape[1]))
        for j in range(flat.shape[1]):
            out[:, j] = np.interp(tc, tg, flat[:, j])
        return out.reshape((t.size,) + y.shape[1:])

    @property
    def can_rebuild(self) -> bool:
        """Whether the saved problem copy allows :meth:`exact`."""
        return bool(self.problem_record and self.problem_record.get("problem_text"))

    def _grid_index(self, t: np.ndarray) -> np.ndarray | None:
        """Indices of ``t`` in the 1 ms grid, or None unless every time is on it."""
        tg = self.grid["t"]
        k = np.clip(np.searchsorted(tg, t), 1, len(tg) - 1)
        k = np.where(np.abs(tg[k - 1] - t) <= np.abs(tg[k] - t), k - 1, k)
        ok = np.abs(tg[k] - t) <= 1e-9
        return k if ok.all() else None

    def sample(self, t, *, exact: bool | None = None):
        """Evaluate at times ``t`` [s]: a :class:`flexitraj.reference.ReferenceSample`.

        * Times on the saved 1 ms grid (within 1 ns): the saved values, which are
          those of the original reference.
        * Other times: the original reference's values computed again by the
          rebuilt reference (:meth:`exact`, built once, needs the problem copy);
          without a problem copy, or with ``exact=False``: ``q, dq, ddq`` exact
          (collocation interpolants) and the rest linearly interpolated on the grid
          (a RuntimeWarning says so: the motor side of an elastic reference has
          kinks at the collocation knots, so that is only approximate).

        Raises ``ValueError`` if the file holds no resampling (a reference whose
        sampling failed when it was saved, e.g. a failed elastic solve without its
        motor side).
        """
        ReferenceSample = _reference_module().ReferenceSample
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if "t" not in self.grid:
            raise ValueError("this saved reference has no 1 ms resampling "
                             f"({self._summary.get('resample_error', 'not saved')}); "
                             "exact() rebuilds the Reference from the problem copy")
        k = self._grid_index(t) if exact is not True else None
        if k is not None:
            return ReferenceSample(t=t, **{n: np.array(self.grid[n][k])
                                           for n in SAMPLE_SCHEMA if n != "t"})
        if exact is not False and self.can_rebuild:
            return self.exact().sample(t)
        if exact is None and not self._warned:
            import warnings
            warnings.warn("SavedReference.sample between the 1 ms grid points without a "
                          "problem copy: the motor side is linearly interpolated "
                          "(approximate)", RuntimeWarning, stacklevel=2)
            self._warned = True
        q, dq, ddq, _ = self.link_motion(t)
        rest = {n: self._interp(n, t) for n in SAMPLE_SCHEMA if n not in ("t", "q", "dq", "ddq")}
        return ReferenceSample(t=t, q=q, dq=dq, ddq=ddq, **rest)

    def frame_positions(self, t) -> np.ndarray:
        """Frame origins (m, n_frames, 3) [m] at times ``t`` (interpolated, 1 ms grid)."""
        return self._interp("frames_p", np.atleast_1d(np.asarray(t, float)))

    def point_positions(self, t) -> np.ndarray:
        """Named points (m, n_points, 3) [m] at times ``t`` (interpolated, 1 ms grid)."""
        return self._interp("points_p", np.atleast_1d(np.asarray(t, float)))

    def to_dict(self) -> dict[str, np.ndarray]:
        """The 1 ms resampling as flat columns (``q.<joint>``, ``u.<motor>``, ``zmp.x``...)."""
        names = {k: self.joint_names for k in ("q", "dq", "ddq", "xi", "load")}
        names.update({k: self.motor_names for k in ("theta", "dtheta", "ddtheta", "u")})
        return self._columns(self.grid, SAMPLE_SCHEMA, names)

    # ---------------------------------------------------------------- exact rebuild
    @property
    def problem(self):
        """The :class:`flexitraj.Problem` re-loaded from the saved copy of its text."""
        return problem_from_record(self.problem_record or {})

    def exact(self):
        """The :class:`flexitraj.reference.Reference` rebuilt exactly (cached).

        The robot of the saved problem text gets the saved model parameters (joint
        types, C, Bxi, rest angles, motors: the reference's model, e.g. the
        *estimated* elasticity) and the model is generated again; the reference is
        constructed from the saved collocation and motor-side arrays. Needs the
        problem copy (saved with ``save(..., problem=...)``); building the model
        takes as long as :func:`flexitraj.build_model`.
        """
        if self._exact is None:
            from dataclasses import replace as _replace
            from ..description import Motor
            from ..dynamics import build_model
            Reference = _reference_module().Reference
            robot = self.problem.robot
            a = self.arrays
            p = self.parameters
            frames = list(p.frame_names)
            if [j.name for j in robot.joints] != frames:
                raise ValueError("the saved problem's robot has other joints than the reference")
            ftypes = _names(a["frame_types"])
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
                    kw["motor"] = Motor(I=float(p.motor_I[i]), B=float(p.motor_B[i]),
                                        S=float(p.motor_S[i]))
                joints.append(_replace(j, **kw))
            model = build_model(robot.with_joints(joints), force_point=p.force_point)
            if tuple(model.joint_names) != p.joint_names or tuple(model.motor_names) != p.motor_names:
                raise ValueError("the rebuilt model's joints differ from the saved reference's")
            ref = Reference(kind=self.kind, status=self.status, success=self.success,
                            duration=self.duration, scheme=self.scheme,
                            intervals=self.intervals, model=model, q=np.array(self.q),
                            v=np.array(self.v), a=np.array(self.a),
                            t_fine=np.array(self.t_fine), xi_fine=np.array(self.xi_fine),
                            stats=dict(self.stats), elasticity_estimate=self.elasticity_estimate,
                            knots=self.colloc.knot_times)
            self._exact = ref
        return self._exact

    @property
    def model(self):
        """The reference's :class:`flexitraj.ElasticModel`, rebuilt (see :meth:`exact`)."""
        return self.exact().model

    def __repr__(self) -> str:
        return (f"SavedReference({self.kind!r}, status={self.status!r}, T={self.duration}, "
                f"{self.scheme} N={self.intervals}, n={len(self.joint_names)}, "
                f"nu={len(self.motor_names)})")


class SavedSimulation(_Frames):
    """A simulation loaded from ``simulation.npz``: the attributes of
    :class:`flexitraj.simulate.Simulation` (time-first arrays ``t, q, dq, xi, load``
    over ``joint_names``, ``theta, dtheta, u`` over ``motor_names``, ``wrench``,
    ``zmp``; scalars ``success, status, message, t_fail, zmp_exit_time,
    fraction_outside, kind, wall_time``) and ``arrays`` (everything in the file)."""

    _schema = SIMULATION_SCHEMA

    def __init__(self, arrays: Mapping[str, np.ndarray]):
        self.arrays = dict(arrays)
        a = self.arrays
        info = json.loads(str(a["info_json"])) if "info_json" in a else {}
        for k in ("t_fail", "zmp_exit_time", "fraction_outside", "wall_time"):
            if isinstance(info.get(k), str):
                info[k] = _num(info[k])
        self.info = info = _unjson(info)
        for k in SIMULATION_SCALARS:
            setattr(self, k, info.get(k))
        for k, v in a.items():
            if k in ("info_json", "schema", "joint_names", "motor_names"):
                continue
            setattr(self, k, v)
        self.joint_names = _names(a.get("joint_names"))
        self.motor_names = _names(a.get("motor_names"))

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
