"""Reference trajectories ``q°, theta°, xi°, u°`` and their sampling at any time.

A :class:`Reference` holds the collocation solution (link side) and, for an
elastic reference, the motor side from :mod:`flexitraj.model.spring_inverse` on a fine grid.
:meth:`Reference.sample` evaluates everything at arbitrary times, consistently
with the collocation polynomials (cubic Hermite states for Hermite–Simpson).

One class whether synthesized or loaded. :func:`flexitraj.synthesize` makes a
Reference from its model; :func:`flexitraj.load` makes one from the arrays of a
run folder (:meth:`Reference.from_saved`, no casadi work): its ``sample`` returns
the saved values on the saved 1 ms grid (bit for bit those of the original) and,
elsewhere, the values of the model rebuilt once from the saved problem copy
(equal to the original's), or, without a copy, linear interpolations of the grid
(with a RuntimeWarning).

Arrays follow the *problem's* configuration: ``q`` over ``joint_names`` (the
non-LR joints of the problem's robot) and ``u``, ``theta`` over ``motor_names``.
For a rigid reference, LE joints stay at their rest angle and ``xi° = 0``.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from flexitraj.common.cache import content_hash
from flexitraj.model.dynamics import ElasticModel, zmp_from_wrench
from flexitraj.model.platform import fixed_base
from flexitraj.common.hermite import hermite
from flexitraj.model.spring_inverse import integrate_deflection, load_rate_function
from flexitraj.ocp.transcription import Collocation

#: the arrays of a :class:`ReferenceSample`: name -> (unit, description); time-first
SAMPLE_SCHEMA: dict[str, tuple[str, str]] = {
    "t": ("s", "time"),
    "q": ("rad", "link angles over joint_names"),
    "dq": ("rad/s", "link velocities over joint_names"),
    "ddq": ("rad/s^2", "link accelerations over joint_names"),
    "xi": ("rad", "deflections over joint_names (0 on AR joints)"),
    "theta": ("rad", "motor angles over motor_names (theta = q on AR joints)"),
    "dtheta": ("rad/s", "motor velocities over motor_names"),
    "ddtheta": ("rad/s^2", "motor accelerations over motor_names"),
    "u": ("V", "motor input over motor_names"),
    "load": ("N m", "load torque P over joint_names"),
    "wrench": ("N, N m", "wrench on the platform (Fx, Fy, Fz, Mx, My, Mz), ground frame, "
               "about the ground origin"),
    "zmp": ("m", "zero-moment point (x, y) on the sole plane"),
}


@dataclass(frozen=True)
class ReferenceSample:
    """A reference evaluated at ``m`` times; every array is time-first.

    Attributes
    ----------
    t : (m,) [s]
    q, dq, ddq : (m, n) [rad, rad/s, rad/s²] over ``joint_names``
    xi : (m, n) [rad] deflection (0 on AR joints)
    theta, dtheta, ddtheta : (m, nu) motor angles over ``motor_names`` (theta = q on AR)
    u : (m, nu) [V] feed-forward input ``u°``
    load : (m, n) [N m] load torque ``P°``
    wrench : (m, 6) [N, N m] on the platform (force, moment about the ground origin)
    zmp : (m, 2) [m]
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    xi: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    ddtheta: np.ndarray
    u: np.ndarray
    load: np.ndarray
    wrench: np.ndarray
    zmp: np.ndarray


class Frames:
    """``to_dict`` / ``to_frame`` over time-first arrays with column names."""

    _schema: Mapping[str, tuple[str, str]] = SAMPLE_SCHEMA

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
    """The model data a loaded reference carries without casadi (duck-compatible
    with the attributes of :class:`flexitraj.ElasticModel` that
    :mod:`flexitraj.analysis.metrics` uses)."""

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
    def deck_joints(self) -> tuple:
        """An elastic platform's coordinates among :attr:`joint_names` (their names are
        reserved: ``platform_<axis>``, LE)."""
        from flexitraj.description.types import PLATFORM_JOINT_NAMES
        return tuple(nm for nm, t in zip(self.joint_names, self.types)
                     if nm in PLATFORM_JOINT_NAMES and t == "LE")

    @property
    def n(self) -> int:
        return len(self.joint_names)

    @property
    def nu(self) -> int:
        return len(self.motor_names)

    @property
    def elastic_motor_names(self) -> tuple:
        return tuple(self.joint_names[i] for i in self.index_AE)


def decode_names(a) -> tuple:
    return tuple(str(x) for x in np.atleast_1d(a)) if a is not None and np.size(a) else ()


class Reference(Frames):
    """A reference trajectory, synthesized (:func:`flexitraj.synthesize`) or loaded
    (:func:`flexitraj.load`, :meth:`from_saved`).

    Parameters and attributes
    -------------------------
    kind : {"rigid", "elastic"}
    status : str
        IPOPT's return status.
    success : bool
    duration : float
        T [s].
    scheme : str
    intervals : int
    model : ElasticModel
        The model the reference's motor side was computed with (for an elastic
        reference: the *estimated* elasticity). A loaded reference rebuilds it on
        first use from the saved problem copy (:meth:`exact`).
    q, v, a : ndarray, shape (n, n_points)
        Collocation values of the link motion.
    t_fine, xi_fine : ndarray
        Motor-side grid of the AE deflections (elastic kind), shape (m,), (m, n_AE).
    stats : dict
        Solver figures: iterations, objective, build/solve times, max violation.
    elasticity_estimate : float
        Factor on C, Bxi the reference was built with (inf: rigid).
    knots : ndarray, shape (N + 1,), optional
        Interval boundaries [s] (default: uniform).

    A loaded reference also has ``arrays`` (everything in ``reference.npz``),
    ``grid`` (the 1 ms resampling, a dict of the :data:`SAMPLE_SCHEMA` arrays),
    ``parameters`` (:class:`ModelParameters`), ``foot`` and ``problem_record``; a
    synthesized one has ``arrays = grid = parameters = problem_record = None``.
    """

    def __init__(self, kind: str, status: str, success: bool, duration: float, scheme: str,
                 intervals: int, model: ElasticModel | None, q: np.ndarray, v: np.ndarray,
                 a: np.ndarray, t_fine: np.ndarray | None = None,
                 xi_fine: np.ndarray | None = None, stats: dict | None = None,
                 elasticity_estimate: float = 1.0, knots: np.ndarray | None = None):
        self.kind = kind
        self.status = status
        self.success = success
        self.duration = duration
        self.scheme = scheme
        self.intervals = intervals
        self._model = model
        self.q, self.v, self.a = q, v, a
        self.t_fine = np.zeros(0) if t_fine is None else t_fine
        self.xi_fine = np.zeros((0, 0)) if xi_fine is None else xi_fine
        self.stats = {} if stats is None else stats
        self.elasticity_estimate = elasticity_estimate
        self.colloc = Collocation(scheme=self.scheme, intervals=self.intervals,
                                  duration=self.duration, knots=knots)
        self.knots = self.colloc.knot_times
        self.platform = None
        """The :class:`~flexitraj.model.platform.PlatformMotion` the reference was planned
        on (``None``: a fixed floor, or a reference blind to the platform's motion)."""
        self._dP = None
        # a loaded reference (from_saved)
        self.arrays: dict | None = None
        self.grid: dict | None = None
        self.parameters: ModelParameters | None = None
        self.problem_record: dict | None = None
        self._summary: dict = {}
        self._rebuild: Callable[["Reference"], ElasticModel] | None = None
        self._load_problem: Callable[[Mapping], object] | None = None
        self._foot = None
        self._warned = False

    # ---------------------------------------------------------------- loaded
    @classmethod
    def from_saved(cls, arrays: Mapping[str, np.ndarray], *, stats: Mapping | None = None,
                   problem_record: Mapping | None = None, summary: Mapping | None = None,
                   rebuild: Callable[["Reference"], ElasticModel] | None = None,
                   load_problem: Callable[[Mapping], object] | None = None) -> "Reference":
        """A Reference from the arrays of ``reference.npz``
        (:data:`flexitraj.results.REFERENCE_SCHEMA`).

        Parameters
        ----------
        arrays : mapping name -> ndarray
        stats : mapping, optional
            The solver statistics (the decoded ``stats_json`` array).
        problem_record : mapping, optional
            ``meta.json``'s problem copy (needed to rebuild the model).
        summary : mapping, optional
            ``meta.json``'s summary of the reference.
        rebuild : callable, optional
            ``rebuild(reference) -> ElasticModel``: the model from the problem copy
            and the saved model parameters (:func:`flexitraj.results.saved.rebuild_model`).
        load_problem : callable, optional
            ``load_problem(problem_record) -> Problem``: the problem re-loaded from its
            saved copy (:func:`flexitraj.results.provenance.problem_from_record`), what
            :attr:`problem` returns.
        """
        from flexitraj.description.types import Foot
        a = dict(arrays)
        stride = 2 if str(a["scheme"]) == "hermite-simpson" else 1
        ref = cls(kind=str(a["kind"]), status=str(a["status"]), success=bool(a["success"]),
                  duration=float(a["duration"]), scheme=str(a["scheme"]),
                  intervals=int(a["intervals"]), model=None,
                  q=a["colloc_q"], v=a["colloc_v"], a=a["colloc_a"],
                  t_fine=a.get("fine_t", np.zeros(0)), xi_fine=a.get("fine_xi", np.zeros((0, 0))),
                  stats=dict(stats or {}), elasticity_estimate=float(a["elasticity_estimate"]),
                  knots=np.asarray(a["colloc_t"], float)[::stride])
        joint_names, motor_names = decode_names(a["joint_names"]), decode_names(a["motor_names"])
        types = decode_names(a["joint_types"])
        idx = {nm: i for i, nm in enumerate(joint_names)}
        ref.parameters = ModelParameters(
            joint_names=joint_names, motor_names=motor_names, types=types,
            stiffness=a["model_stiffness"], damping=a["model_damping"], q_rest=a["model_q_rest"],
            motor_I=a["model_motor_I"], motor_B=a["model_motor_B"], motor_S=a["model_motor_S"],
            index_AE=np.array([i for i, t in enumerate(types) if t == "AE"], int),
            index_LE=np.array([i for i, t in enumerate(types) if t == "LE"], int),
            index_AR=np.array([i for i, t in enumerate(types) if t == "AR"], int),
            index_motor=np.array([idx[nm] for nm in motor_names], int),
            motor_is_AE=np.array([types[idx[nm]] == "AE" for nm in motor_names], bool),
            frame_names=decode_names(a["frame_names"]), frame_parents=np.asarray(a["frame_parents"]),
            point_names=decode_names(a["point_names"]), point_joints=np.asarray(a["point_joints"]),
            force_point=str(a.get("model_force_point", "")) or None)
        ref._foot = Foot(center=np.asarray(a["foot_center"], float),
                         size=np.asarray(a["foot_size"], float))
        ref.arrays = a
        ref.grid = {k: a[k] for k in SAMPLE_SCHEMA if k in a}
        ref.problem_record = dict(problem_record) if problem_record else None
        ref._summary = dict(summary or {})
        ref._rebuild = rebuild
        ref._load_problem = load_problem
        return ref

    @property
    def loaded(self) -> bool:
        """Whether this reference was loaded from a run folder."""
        return self.arrays is not None

    @property
    def model(self) -> ElasticModel:
        """The reference's :class:`flexitraj.ElasticModel` (a loaded reference
        rebuilds it once, see :meth:`exact`)."""
        if self._model is None:
            self.exact()
        return self._model

    @model.setter
    def model(self, value: ElasticModel) -> None:
        self._model = value

    @property
    def can_rebuild(self) -> bool:
        """Whether the model is there or can be rebuilt from the saved problem copy."""
        return self._model is not None or bool(
            self.problem_record and self.problem_record.get("problem_text"))

    @property
    def problem(self):
        """The :class:`flexitraj.Problem` re-loaded from the saved copy of its text
        (loaded references)."""
        if self._load_problem is None:
            raise ValueError("this reference was not loaded from a run folder: it has no "
                             "saved problem copy")
        return self._load_problem(self.problem_record or {})

    def exact(self) -> "Reference":
        """This reference with its model (built once for a loaded reference).

        The robot of the saved problem text gets the saved model parameters (joint
        types, C, Bxi, rest angles, motors: the reference's model, e.g. the
        *estimated* elasticity) and the model is generated again. Needs the problem
        copy (saved with ``save(..., problem=...)``); raises ValueError without it.
        Returns ``self``.
        """
        if self._model is None:
            if self._rebuild is None:
                raise ValueError("this reference has no model and no way to rebuild it")
            self._model = self._rebuild(self)
        return self

    @property
    def _exact(self) -> "Reference | None":
        """The former cache of the rebuilt reference: ``None`` while a loaded
        reference's model has not been rebuilt, else this reference."""
        return None if self._model is None else self

    @property
    def foot(self):
        """The support rectangle (:class:`flexitraj.Foot`) of the reference's robot."""
        return self._foot if self._foot is not None else self.model.robot.foot

    @property
    def frame_names(self) -> tuple:
        if self.parameters is not None:
            return self.parameters.frame_names
        return tuple(j.name for j in self.model.robot.joints)

    @property
    def point_names(self) -> tuple:
        if self.parameters is not None:
            return self.parameters.point_names
        return tuple(p.name for p in self.model.robot.points)

    def summary(self) -> dict:
        """The JSON summary of ``meta.json`` (kind, status, solver figures, names)."""
        out = dict(self._summary)
        out.update({"kind": self.kind, "status": self.status, "success": self.success,
                    "duration": self.duration, "scheme": self.scheme,
                    "intervals": self.intervals, "elasticity_estimate": self.elasticity_estimate,
                    "stats": self.stats, "joint_names": list(self.joint_names),
                    "motor_names": list(self.motor_names)})
        return out

    def __repr__(self) -> str:
        return (f"Reference({self.kind!r}, status={self.status!r}, T={self.duration}, "
                f"{self.scheme} N={self.intervals}, n={len(self.joint_names)}, "
                f"nu={len(self.motor_names)}{', loaded' if self.loaded else ''})")

    @property
    def t(self) -> np.ndarray:
        return self.colloc.t

    @property
    def joint_names(self):
        return self.parameters.joint_names if self.parameters is not None else \
            self.model.joint_names

    @property
    def motor_names(self):
        return self.parameters.motor_names if self.parameters is not None else \
            self.model.motor_names

    def link_motion(self, t):
        """``q, dq, ddq, jerk`` at times ``t``, each (m, n)."""
        return self.colloc.sample(self.q, self.v, self.a, np.atleast_1d(np.asarray(t, float)))

    def sample(self, t, *, exact: bool | None = None) -> ReferenceSample:
        """Evaluate the reference at times ``t`` (scalar or (m,) array) [s].

        A synthesized reference evaluates its model. A loaded one returns, at times
        of its saved 1 ms grid (within 1 ns), the saved values (those of the original
        reference, bit for bit); at other times the values of its model (rebuilt
        once from the problem copy, :meth:`exact`: equal to the original's); without
        a problem copy, or with ``exact=False``, ``q, dq, ddq`` exact (collocation
        interpolants) and the rest linearly interpolated on the grid (approximate:
        the motor side of an elastic reference has kinks at the collocation knots;
        a RuntimeWarning says so). ``exact=True`` always evaluates the model.

        Raises ValueError for a loaded reference whose file holds no resampling (a
        reference whose sampling failed when it was saved) unless its model was
        built.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if not self.loaded or exact is True:
            return self._sample_model(t)
        if not self.grid and self._model is not None and exact is None:
            return self._sample_model(t)          # no saved resampling, but the model is built
        saved = self._sample_saved(t, exact)
        return self._sample_model(t) if saved is None else saved

    def _sample_saved(self, t: np.ndarray, exact: bool | None) -> ReferenceSample | None:
        """The saved values (on the grid), interpolations (``exact=False`` or no
        problem copy) or None (evaluate the model)."""
        if "t" not in self.grid:
            raise ValueError("this saved reference has no 1 ms resampling "
                             f"({self._summary.get('resample_error', 'not saved')}); "
                             "exact() rebuilds the Reference from the problem copy")
        k = self._grid_index(t)
        if k is not None:
            return ReferenceSample(t=t, **{n: np.array(self.grid[n][k])
                                           for n in SAMPLE_SCHEMA if n != "t"})
        if exact is not False and self.can_rebuild:
            return None
        if exact is None and not self._warned:
            warnings.warn("Reference.sample between the 1 ms grid points of a loaded reference "
                          "without a problem copy: the motor side is linearly interpolated "
                          "(approximate)", RuntimeWarning, stacklevel=3)
            self._warned = True
        q, dq, ddq, _ = self.link_motion(t)
        rest = {n: self._interp(n, t) for n in SAMPLE_SCHEMA if n not in ("t", "q", "dq", "ddq")}
        return ReferenceSample(t=t, q=q, dq=dq, ddq=ddq, **rest)

    def _grid_index(self, t: np.ndarray) -> np.ndarray | None:
        """Indices of ``t`` in the saved 1 ms grid, or None unless every time is on it."""
        tg = self.grid["t"]
        k = np.clip(np.searchsorted(tg, t), 1, len(tg) - 1)
        k = np.where(np.abs(tg[k - 1] - t) <= np.abs(tg[k] - t), k - 1, k)
        ok = np.abs(tg[k] - t) <= 1e-9
        return k if ok.all() else None

    def _interp(self, key: str, t: np.ndarray) -> np.ndarray:
        """Linear interpolation of a saved 1 ms array at times ``t`` (clamped)."""
        tg = self.grid["t"]
        y = np.asarray(self.arrays[key], float)
        flat = y.reshape(y.shape[0], -1)
        tc = np.clip(t, tg[0], tg[-1])
        out = np.empty((t.size, flat.shape[1]))
        for j in range(flat.shape[1]):
            out[:, j] = np.interp(tc, tg, flat[:, j])
        return out.reshape((t.size,) + y.shape[1:])

    def frame_positions(self, t) -> np.ndarray:
        """Origins of every joint frame (m, n_frames, 3) [m], ground frame, at times
        ``t`` (a loaded reference: interpolated on its 1 ms grid)."""
        t = np.atleast_1d(np.asarray(t, float))
        if self.loaded:
            return self._interp("frames_p", t)
        from flexitraj.analysis.metrics import model_positions
        return model_positions(self.model, self.sample(t).q)[0]

    def point_positions(self, t) -> np.ndarray:
        """Named points (m, n_points, 3) [m] at times ``t`` (a loaded reference:
        interpolated on its 1 ms grid)."""
        t = np.atleast_1d(np.asarray(t, float))
        if self.loaded:
            return self._interp("points_p", t)
        from flexitraj.analysis.metrics import model_positions
        return model_positions(self.model, self.sample(t).q)[1]

    def to_dict(self, dt: float = 1.0e-3) -> dict[str, np.ndarray]:
        """Flat columns (``q.<joint>``, ``u.<motor>``, ``zmp.x``...): a loaded
        reference's saved 1 ms resampling, else the reference sampled every ``dt`` [s]."""
        if self.loaded:
            arrays = self.grid
        else:
            from flexitraj.analysis.metrics import uniform_grid
            s = self.sample(uniform_grid(self.duration, dt))
            arrays = {k: getattr(s, k) for k in SAMPLE_SCHEMA}
        names = {k: self.joint_names for k in ("q", "dq", "ddq", "xi", "load")}
        names.update({k: self.motor_names for k in ("theta", "dtheta", "ddtheta", "u")})
        return self._columns(arrays, SAMPLE_SCHEMA, names)

    def _sample_model(self, t: np.ndarray) -> ReferenceSample:
        """The reference evaluated with its model at times ``t``."""
        m = self.model
        tc = np.clip(t, 0.0, self.duration)   # the reference holds its end state beyond [0, T]
        q, dq, ddq, jerk = self.link_motion(tc)
        P, w = m.evaluate("load_and_wrench", q, dq, ddq, *self._environment(m, tc))
        P, w = np.atleast_2d(P), np.atleast_2d(w)
        xi = np.zeros_like(q)
        xi[:, m.index_LE] = q[:, m.index_LE] - m.q_rest[m.index_LE]
        dxi = np.zeros_like(q)
        dxi[:, m.index_LE] = dq[:, m.index_LE]
        ddxi = np.zeros_like(q)
        ddxi[:, m.index_LE] = ddq[:, m.index_LE]
        ae = m.index_AE
        if self.kind == "elastic" and ae.size:
            if self.t_fine.size < 2:
                raise ValueError("the motor side of this elastic reference was not computed "
                                 "(the partial result of a failed solve?): call "
                                 "compute_motor_side() first, or sample link_motion(t) only")
            C, B = m.stiffness[ae], m.damping[ae]
            x_ae, dx_ae, ddx_ae = self._deflection(tc, q, dq, ddq, jerk, P, C, B)
            xi[:, ae], dxi[:, ae], ddxi[:, ae] = x_ae, dx_ae, ddx_ae
        mot = m.index_motor
        theta = q[:, mot] - xi[:, mot]
        dtheta = dq[:, mot] - dxi[:, mot]
        ddtheta = ddq[:, mot] - ddxi[:, mot]
        u = m.motor_I * ddtheta + m.motor_B * dtheta + m.motor_S * P[:, mot]
        zmp = zmp_from_wrench(w)
        return ReferenceSample(t=t, q=q, dq=dq, ddq=ddq, xi=xi, theta=theta, dtheta=dtheta,
                               ddtheta=ddtheta, u=u, load=P, wrench=w, zmp=zmp)

    def _deflection(self, t, q, dq, ddq, jerk, P, C, B):
        m = self.model
        ae = m.index_AE
        if self._dP is None:
            self._dP = load_rate_function(m, held=self.held_coordinates)
        rate = []
        if m.platform:              # the platform's motion in time (none: at rest)
            rate = [self.platform.base_rate(t) if self.platform is not None
                    else np.zeros((np.size(t), 12))]
        dP = np.atleast_2d(m.evaluate(self._dP, q, dq, ddq, jerk,
                                      *self._environment(m, t, force=False), *rate))[:, ae]
        tf, xf = self.t_fine, self.xi_fine
        # cubic Hermite on the fine grid, slopes from the ODE itself
        i = np.clip(np.searchsorted(tf, t, side="right") - 1, 0, len(tf) - 2)
        h = tf[i + 1] - tf[i]
        s = ((t - tf[i]) / h)[:, None]
        Pf = self._P_fine
        d0 = (-Pf[i] - C * xf[i]) / B
        d1 = (-Pf[i + 1] - C * xf[i + 1]) / B
        xi = hermite(xf[i], d0, xf[i + 1], d1, h[:, None], s)
        dxi = (-P[:, ae] - C * xi) / B
        ddxi = (-dP - C * dxi) / B
        return xi, dxi, ddxi

    @property
    def held_coordinates(self) -> tuple:
        """Positions in ``q`` of the LE coordinates this reference holds at rest instead
        of moving them by their springs: an elastic platform's deck under a plan blind to
        it (``stats["platform"] == "blind"``); empty otherwise."""
        if not getattr(self.model, "support", ()) or self.stats.get("platform") != "blind":
            return ()
        names = {j.name for j in self.model.robot.support_joints}
        return tuple(i for i, nm in enumerate(self.model.joint_names) if nm in names)

    def _environment(self, m: ElasticModel, t, *, force: bool = True) -> list:
        """The inputs of ``m``'s load functions after ``(q, dq, ddq)`` at times ``t``: no
        force-point wrench, and on a platform model the platform's base input (m, 12)
        (:attr:`platform`; the floor at rest without one)."""
        env = [np.zeros(6)] if (force and m.force_point is not None) else []
        if m.platform:
            t = np.atleast_1d(np.asarray(t, float))
            if self.platform is not None:
                env.append(self.platform.base(t))
            else:
                env.append(np.tile(fixed_base(m.robot.gravity), (t.size, 1)))
        return env

    def compute_motor_side(self, *, dt_fine: float = 1.0e-4) -> None:
        """Integrate the AE deflections ``Bxi dxi + C xi = -P°`` on a fine grid."""
        m = self.model
        ae = m.index_AE
        steps = max(int(np.ceil(self.duration / dt_fine)), 2)
        tf = np.linspace(0.0, self.duration, steps + 1)
        # the knots too (the jerk of q° jumps there); no step shorter than dt_fine / 100
        knots = self.colloc.knot_times
        near = np.abs(tf[:, None] - knots[None, :]).min(axis=1) < 1e-2 * (tf[1] - tf[0])
        tf = np.union1d(tf[~near], knots)
        q, dq, ddq, _ = self.link_motion(tf)
        P = np.atleast_2d(m.evaluate("load_torque", q, dq, ddq, *self._environment(m, tf)))
        C, B = m.stiffness[ae], m.damping[ae]
        if np.any(B <= 0):
            bad = [m.joint_names[i] for i in ae[B <= 0]]
            raise ValueError(f"the elastic reference needs damping > 0 on AE joints: {bad}")
        xi0 = -P[0, ae] / C
        self.t_fine = tf
        self.xi_fine = integrate_deflection(P[:, ae], tf, C, B, xi0)
        self._P_fine = P[:, ae]

    @property
    def _P_fine(self):
        if getattr(self, "_P_fine_cache", None) is None:
            m = self.model
            q, dq, ddq, _ = self.link_motion(self.t_fine)
            self._P_fine_cache = np.atleast_2d(m.evaluate(
                "load_torque", q, dq, ddq, *self._environment(m, self.t_fine)))[:, m.index_AE]
        return self._P_fine_cache

    @_P_fine.setter
    def _P_fine(self, value):
        self._P_fine_cache = value


def content_key(reference) -> str | None:
    """A hash of what :meth:`Reference.sample` reads (its arrays, kind, duration, model
    and saved grid), or None for a reference of another class (not cached)."""
    if not isinstance(reference, Reference):
        return None
    r = reference
    return content_hash("reference", r.kind, float(r.duration), r.scheme, r.intervals,
                        id(r._model), id(r.grid), r.loaded, r.elasticity_estimate,
                        *(np.asarray(a, float) if a is not None else None
                          for a in (r.q, r.v, r.a, r.knots, r.t_fine, r.xi_fine)))
