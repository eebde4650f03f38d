"""Robot and problem description files (TOML) -> validated, immutable dataclasses.

The format is specified in DESIGN §2. Every error names the file, the table and
the field, and says what was expected (:class:`flexitraj.ProblemError`).
Nothing is computed from an invalid description.
"""
from __future__ import annotations

import copy
import difflib
import hashlib
import math
import re
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from collections import abc
from typing import Any, Iterator, Mapping, Sequence

import numpy as np

from .errors import ProblemError

JOINT_TYPES = ("AE", "LE", "AR", "LR")
DEFAULT_MOTOR = {"I": 0.0229, "B": 0.0328, "S": 0.0022}
DEFAULT_GRAVITY = (0.0, 0.0, -9.81)


def _frozen_array(values, shape=None) -> np.ndarray:
    a = np.array(values, dtype=float)
    if shape is not None:
        a = a.reshape(shape)
    a.setflags(write=False)
    return a


# --------------------------------------------------------------------------- data
@dataclass(frozen=True)
class Motor:
    """DC-motor model of DESIGN §1: ``u = I ddtheta + B dtheta + S * load``.

    Attributes
    ----------
    I : float
        Rotor inertia term [V s^2/rad].
    B : float
        Viscous term [V s/rad].
    S : float
        Torque-to-voltage factor [V/(N m)]; the reflected inertia is ``I/S``.
    """

    I: float
    B: float
    S: float


@dataclass(frozen=True)
class DH:
    """Denavit–Hartenberg parameters of one joint (rad, m, m, rad)."""

    alpha: float = 0.0
    l: float = 0.0
    d: float = 0.0
    theta0: float = 0.0


@dataclass(frozen=True)
class Limits:
    """Optional bounds; each is ``None`` or a ``(lo, hi)`` tuple."""

    q: tuple[float, float] | None = None
    dq: tuple[float, float] | None = None
    u: tuple[float, float] | None = None


@dataclass(frozen=True, eq=False)
class Joint:
    """One joint and the link it moves.

    Attributes
    ----------
    name, parent : str
        ``parent`` is a joint name or ``"ground"``.
    type : {"AE", "LE", "AR", "LR"}
    dh : DH
    origin : ndarray, shape (4, 4)
        Fixed transform from the parent frame to the joint's base frame.
    stiffness, damping : float
        ``C`` [N m/rad] and ``Bxi`` [N m s/rad] of the elastic element.
    q_locked : float
        LR: the constant angle; LE: the rest angle of the spring [rad].
    motor : Motor
    limits : Limits
    mass : float
        [kg] of the link this joint moves.
    com : ndarray, shape (3,)
        [m] in this joint's link frame (after the full DH transform, or the URDF
        link's frame).
    inertia : ndarray, shape (3, 3)
        [kg m^2] about the CoM, in this joint's link frame.
    body_to_link : ndarray, shape (4, 4), optional
        The constant transform :attr:`link` for a joint that is not a DH joint (a URDF
        joint: its axis and the fixed transform to the link it moves, see
        :mod:`flexitraj.urdf_import`); ``None`` (DH joints): ``Tz(d) Tx(l) Rx(alpha)``.
    urdf_link : str
        The URDF link whose frame is this joint's link frame ("" for DH joints).
    """

    name: str
    parent: str
    type: str
    dh: DH
    origin: np.ndarray
    stiffness: float
    damping: float
    q_locked: float
    motor: Motor
    limits: Limits
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    body_to_link: np.ndarray | None = None
    urdf_link: str = ""

    @property
    def link(self) -> np.ndarray:
        """Constant transform from the joint's body frame to its link frame, (4, 4).

        The body frame is ``T_parent · origin · Rz(q + theta0)``; the link frame (where
        ``com`` and ``inertia`` are given, and where children attach) is the body frame
        times this transform: ``Tz(d) · Tx(l) · Rx(alpha)`` for a DH joint, the stored
        :attr:`body_to_link` for a joint read from a URDF (frame + axis form).
        """
        if self.body_to_link is not None:
            return np.array(self.body_to_link, dtype=float)
        ca_, sa = np.cos(self.dh.alpha), np.sin(self.dh.alpha)
        return np.array([[1.0, 0.0, 0.0, self.dh.l],
                         [0.0, ca_, -sa, 0.0],
                         [0.0, sa, ca_, self.dh.d],
                         [0.0, 0.0, 0.0, 1.0]])

    @property
    def elastic(self) -> bool:
        return self.type in ("AE", "LE")

    @property
    def actuated(self) -> bool:
        return self.type in ("AE", "AR")


@dataclass(frozen=True)
class Point:
    """A named point fixed to a joint's frame (``xyz`` in that frame, m)."""

    name: str
    joint: str
    xyz: np.ndarray


@dataclass(frozen=True)
class Foot:
    """Support rectangle of the stance foot on the ground (m)."""

    center: np.ndarray
    size: np.ndarray

    def bounds(self, margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(lo, hi)`` corners, each (2,), shrunk by ``margin``."""
        half = self.size / 2.0 - margin
        return self.center - half, self.center + half

    def contains(self, p, margin: float = 0.0, tol: float = 0.0) -> np.ndarray:
        """Whether points ``p`` (..., 2) lie inside the rectangle."""
        lo, hi = self.bounds(margin)
        p = np.asarray(p, dtype=float)
        return np.all((p >= lo - tol) & (p <= hi + tol), axis=-1)


@dataclass(frozen=True, eq=False)
class Robot:
    """A validated robot: joints in file order, points, foot, gravity."""

    name: str
    gravity: np.ndarray
    joints: tuple[Joint, ...]
    points: tuple[Point, ...]
    foot: Foot
    description: str = ""
    file: str = ""

    def joint(self, name: str) -> Joint:
        for j in self.joints:
            if j.name == name:
                return j
        raise KeyError(name)

    def point(self, name: str) -> Point:
        for p in self.points:
            if p.name == name:
                return p
        raise KeyError(name)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Non-LR joints (the model's ``q`` order)."""
        return tuple(j.name for j in self.joints if j.type != "LR")

    @property
    def motor_names(self) -> tuple[str, ...]:
        """AE and AR joints (the model's ``u`` order)."""
        return tuple(j.name for j in self.joints if j.actuated)

    @property
    def total_mass(self) -> float:
        return float(sum(j.mass for j in self.joints))

    def with_joints(self, joints: Sequence[Joint]) -> "Robot":
        """A copy with other joints (e.g. every elastic element made rigid)."""
        return replace(self, joints=tuple(joints))

    def rigid(self) -> "Robot":
        """The rigid robot of the same configuration (DESIGN §1, References).

        Every elastic element is taken as rigid: AE becomes AR, LE becomes LR at
        its rest angle.
        """
        out = []
        for j in self.joints:
            if j.type == "AE":
                j = replace(j, type="AR")
            elif j.type == "LE":
                j = replace(j, type="LR")
            out.append(j)
        return self.with_joints(out)

    def scaled_elasticity(self, factor: float) -> "Robot":
        """A copy whose elastic elements have ``C`` and ``Bxi`` times ``factor``."""
        return self.with_joints([
            replace(j, stiffness=j.stiffness * factor, damping=j.damping * factor)
            if j.elastic else j for j in self.joints])


#: the control laws of ``[control] law`` (see :mod:`flexitraj.control`)
CONTROL_LAWS = ("pd", "pd+torque", "tvlqr", "pd+zmp")


@dataclass(frozen=True)
class Control:
    """Sampled joint-level controller of DESIGN §1 (seed eqs. 18–19) and its variants.

    Attributes
    ----------
    dt : float
        Sampling period [s] (zero-order hold).
    kp, kv : ndarray, shape (nu,)
        Position [V/rad] and velocity [V s/rad] gains over ``motor_names``.
    law : {"pd", "pd+torque", "tvlqr", "pd+zmp"}
        The control law (:mod:`flexitraj.control`); ``"pd"`` is seed eqs. 18–19.
    kt : ndarray, shape (nu,)
        ``pd+torque``: spring-torque gain Kτ [V/(N m)] (0 on AR motors: no spring);
        default -0.2 (scalar or a list per motor).
    lqr_q : ndarray, shape (4,)
        ``tvlqr``: diagonal state weights on ``(q, dq, theta_AE, dtheta_AE)`` errors
        [1/rad², s²/rad², 1/rad², s²/rad²].
    lqr_r : float
        ``tvlqr``: input weight [1/V²] on every motor.
    lqr_zmp : float
        ``tvlqr``: weight [1/m²] on the sampled ZMP error (0: none).
        Defaults ``lqr_q = [3e4, 1e-2, 1e5, 0.1]``, ``lqr_r = 1``, ``lqr_zmp = 1e3``
        (see :mod:`flexitraj.tvlqr`).
    zmp_gain : float
        ``pd+zmp``: dimensionless fraction of the measured ZMP error that the held
        correction of the stance-ankle motor references removes quasi-statically.
    zmp_joints : tuple of str
        ``pd+zmp``: the stance-ankle motor joints (default: the two motors nearest the
        ground).
    """

    dt: float
    kp: np.ndarray
    kv: np.ndarray
    law: str = "pd"
    kt: np.ndarray | None = None
    lqr_q: tuple = (3.0e4, 1.0e-2, 1.0e5, 0.1)
    lqr_r: float = 1.0
    lqr_zmp: float = 1.0e3
    zmp_gain: float = 0.1
    zmp_joints: tuple = ()


@dataclass(frozen=True)
class Weights(abc.Mapping):
    """Objective weights of the half-step task (immutable).

    A frozen dataclass that is also a read-only mapping, so that
    ``task.weights["zmp"]``, ``dict(task.weights)`` and ``task.weights.zmp``
    all work, while ``task.weights["zmp"] = 0.0`` raises :class:`TypeError`.
    """

    zmp: float = 1.0e3
    torque: float = 1.0e-4
    velocity: float = 1.0e-3
    acceleration: float = 1.0e-4
    jerk: float = 1.0e-6
    snap: float = 1.0e-9
    """∫|snap|² of the C³ link motion [rad² / s⁷]: a smooth jerk, hence a smooth u°."""
    crackle: float = 1.0e-12
    """Σ (Δsnap)² / h at the knots [rad² / s⁹]: a continuous snap in the limit (the AE
    motor voltage follows the link's snap over the spring's time constant)."""
    zmp_rate: float = 1.0
    """∫|dZMP°/dt|² [m²/s]: no jump of ZMP° where the motion starts and stops."""
    voltage: float = 1.0e-3
    """∫|u°|² [V² s] over the motors (elastic reference: the motor side is in the NLP)."""
    voltage_rate: float = 1.0e-6
    """∫|du°/dt|² [V²/s] (elastic reference)."""
    posture: float = 10.0
    """Trunk tilt ``|up_xy|²`` in the objective of the static start and end postures."""

    def __getitem__(self, key: str) -> float:
        if key in self._names():
            return getattr(self, key)
        raise KeyError(key)

    def __iter__(self) -> Iterator[str]:
        return iter(self._names())

    def __len__(self) -> int:
        return len(self._names())

    @classmethod
    def _names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))


@dataclass(frozen=True)
class Task:
    """The half-step task (see ``flexitraj.ocp``).

    ``weights`` is a :class:`Weights` (a mapping given here is converted to one).
    """

    kind: str = "halfstep"
    duration: float = 0.75
    swing_point: str = "l_sole"
    start: np.ndarray = field(default_factory=lambda: _frozen_array([-0.25, 0.2, 0.0]))
    end: np.ndarray = field(default_factory=lambda: _frozen_array([0.25, 0.2, 0.0]))
    clearance: float = 0.04
    lane_y_min: float | None = 0.15
    swing_tilt_max: float | None = 0.05
    zmp_target: np.ndarray = field(default_factory=lambda: _frozen_array([0.0, 0.0]))
    zmp_margin: float = 0.0
    torque_limit: float = 300.0
    weights: Weights = field(default_factory=Weights)
    q_start: np.ndarray | None = None
    q_end: np.ndarray | None = None
    trunk_frame: str | None = None
    """Frame (a joint's name) whose tilt from its pose at q = 0 is bounded; in a problem
    file it defaults to ``"trunk_x"`` when the robot has that frame (else no bound)."""
    trunk_tilt_max: float | None = 0.1
    """Bound [rad] on the trunk's pitch and roll (each), ``None``: unbounded."""
    voltage_limit: float | None = None
    """Bound [V] on ``|u°|`` of every motor in the elastic NLP, ``None``: unbounded."""

    def __post_init__(self):
        if not isinstance(self.weights, Weights):
            object.__setattr__(self, "weights", Weights(**dict(self.weights)))


@dataclass(frozen=True)
class Transcription:
    """Collocation scheme and grid."""

    scheme: str = "hermite-simpson"
    intervals: int = 25
    end_refinement: float = 1.0
    """Width of the middle intervals over that of the first and last ones, for large N
    (1 = uniform grid); see :func:`flexitraj.ocp.transcription.graded_knots`."""


@dataclass(frozen=True)
class ReferenceOptions:
    """How the elastic reference is built (``elasticity_estimate`` scales C, Bxi)."""

    elasticity_estimate: float = 1.0


@dataclass(frozen=True)
class SimulationOptions:
    """Closed-loop simulation options."""

    initial_state: str = "equilibrium"
    dtheta0: np.ndarray | None = None
    ddtheta0: np.ndarray | None = None
    friction: float = 1.0
    """Sliding friction coefficient of the soles on the floor (``plant="mujoco-floor"``)."""


@dataclass(frozen=True, eq=False)
class Problem:
    """A validated problem: a robot plus control, task and solver options.

    Attributes
    ----------
    name : str
        The problem file's stem (used for result folders).
    file : str
        Path of the problem file ("" when built in memory).
    text : str
        The problem file's text (and the robot file's, if separate), for records.
    sha256 : str
        Hash of ``text`` and of the applied overrides.
    overrides : tuple of (str, object)
        The applied overrides ``(key, value)``, in order, for the record. Values
        are immutable: lists become tuples, tables tuples of ``(key, value)`` pairs.
    """

    name: str
    file: str
    robot: Robot
    control: Control
    task: Task | None
    transcription: Transcription
    reference: ReferenceOptions
    simulation: SimulationOptions
    description: str = ""
    text: str = ""
    sha256: str = ""
    overrides: tuple[tuple[str, Any], ...] = ()


# --------------------------------------------------------------------------- reader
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


def _rot_rpy(r: float, p: float, y: float) -> np.ndarray:
    """R = Rz(y) Ry(p) Rx(r): roll-pitch-yaw about fixed axes X, then Y, then Z."""
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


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


def _limits(t: _Table | None) -> Limits:
    if t is None:
        return Limits()
    out = {}
    for key in ("q", "dq", "u"):
        v = t.vec(key, 2, default=None)
        if v is not None:
            if not v[0] < v[1]:
                raise t.err(key, f"expected [lo, hi] with lo < hi, got {v.tolist()}")
            out[key] = (float(v[0]), float(v[1]))
    t.finish()
    return Limits(**out)


def _motor(t: _Table | None, default: Motor) -> Motor:
    if t is None:
        return default
    m = Motor(I=t.num("I", default.I, lo=0.0, lo_open=True),
              B=t.num("B", default.B, lo=0.0),
              S=t.num("S", default.S, lo=0.0, lo_open=True))
    t.finish()
    return m


def _inertia(t: _Table, mass: float) -> np.ndarray:
    v = t.vec("inertia", 6, default=[0.0] * 6)
    ixx, iyy, izz, ixy, ixz, iyz = v
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    eig = np.linalg.eigvalsh(inertia)
    scale = max(1e-12, float(np.max(np.abs(eig))))
    if mass == 0.0:
        if np.any(np.abs(v) > 0):
            raise t.err("inertia", "a massless link must have zero inertia")
        return _frozen_array(inertia)
    if eig[0] <= 1e-12 * scale:
        raise t.err("inertia", f"expected a positive definite inertia, eigenvalues {[round(float(e), 12) for e in eig]}")
    a, b, c = eig
    if a + b < c * (1 - 1e-9):
        raise t.err("inertia", "principal moments violate the triangle inequality "
                    f"({a:.6g} + {b:.6g} < {c:.6g}): not a physical body")
    return _frozen_array(inertia)


def _path_base(name: str | None) -> str | None:
    """``"q[1]"`` -> ``"q"`` (the element of a list field belongs to the field)."""
    return name.split("[", 1)[0] if name else name


@dataclass(frozen=True)
class _JointOverride:
    """Which fields of one joint a problem's ``[joints.NAME]`` table overrides.

    ``fields`` maps a joint field to ``None`` (the value was replaced) or to the
    keys merged into the robot's own table (``motor``, ``limits``).
    """

    file: str
    name: str
    fields: Mapping[str, frozenset | None]

    def covers(self, path: str) -> bool:
        """Whether the problem file set ``path`` (``"stiffness"``, ``"limits.q"``)."""
        top, _, sub = path.partition(".")
        if top not in self.fields:
            return False
        keys = self.fields[top]
        return keys is None or (bool(sub) and sub in keys)

    def blame(self, exc: ProblemError, joint_table: str, also: Sequence[str] = ()) -> ProblemError:
        """``exc`` moved to the problem file, table ``joints.NAME``, if it concerns an
        overridden field (or one of ``also``, the other fields of a cross-field check)."""
        table = exc.table or ""
        if table == joint_table:
            rest, path = "", _path_base(exc.field) or ""
        elif table.startswith(joint_table + "."):
            rest = table[len(joint_table) + 1:]
            path = rest if exc.field is None else f"{rest}.{_path_base(exc.field)}"
        else:
            return exc
        if not (self.covers(path) or any(self.covers(a) for a in also)):
            return exc
        where = f"joints.{self.name}" + (f".{rest}" if rest else "")
        return ProblemError(exc.reason, file=self.file, table=where, field=exc.field)


def _joint(t: _Table, default_motor: Motor, override: _JointOverride | None = None) -> Joint:
    """Validate one ``[[robot.joints]]`` table (already merged with its override).

    Errors in fields that ``override`` says come from the problem's
    ``[joints.NAME]`` table are reported there; the others in the robot file.
    """
    def fail(exc: ProblemError, also: Sequence[str] = ()) -> ProblemError:
        return exc if override is None else override.blame(exc, t.name, also)

    try:
        name = _identifier(t, "name")
        parent = t.str("parent")
        jtype = t.str("type", choices=JOINT_TYPES)
        dh_t = t.sub("dh")
        if dh_t is None:
            dh = DH()
        else:
            dh = DH(alpha=dh_t.num("alpha", 0.0), l=dh_t.num("l", 0.0),
                    d=dh_t.num("d", 0.0), theta0=dh_t.num("theta0", 0.0))
            dh_t.finish()
        o_t = t.sub("origin")
        origin = np.eye(4)
        if o_t is not None:
            xyz = o_t.vec("xyz", 3, default=[0.0, 0.0, 0.0])
            rpy = o_t.vec("rpy", 3, default=[0.0, 0.0, 0.0])
            o_t.finish()
            origin[:3, :3] = _rot_rpy(*rpy)
            origin[:3, 3] = xyz
        stiffness = t.num("stiffness", None, lo=0.0)
        damping = t.num("damping", 0.0, lo=0.0)
        q_locked = t.num("q_locked", 0.0)
        motor = _motor(t.sub("motor"), default_motor)
        limits = _limits(t.sub("limits"))
        mass = t.num("mass", 0.0, lo=0.0)
        com = t.vec("com", 3, default=[0.0, 0.0, 0.0])
        inertia = _inertia(t, mass)
        t.finish()
    except ProblemError as exc:
        raise fail(exc) from None
    if jtype in ("AE", "LE"):
        if stiffness is None:
            raise fail(t.err("stiffness", f"an {jtype} joint needs a stiffness (N m/rad)"),
                       also=("type",))
        if stiffness <= 0.0:
            raise fail(t.err("stiffness", f"an {jtype} joint needs a positive stiffness, "
                                          f"got {stiffness!r}"), also=("type",))
    if limits.q is not None and jtype == "LR" and not (limits.q[0] <= q_locked <= limits.q[1]):
        raise fail(t.err("q_locked", f"locked angle {q_locked} outside limits.q {list(limits.q)}"),
                   also=("type", "limits.q"))
    return Joint(name=name, parent=parent, type=jtype, dh=dh, origin=_frozen_array(origin),
                 stiffness=float(stiffness or 0.0), damping=damping, q_locked=q_locked,
                 motor=motor, limits=limits, mass=mass, com=com, inertia=inertia)


def _apply_joint_overrides(joints_raw: list, overrides: _Table,
                           robot_file: str) -> tuple[list, dict[int, _JointOverride]]:
    """Merge ``[joints.NAME]`` tables of a problem file into the robot's joint dicts.

    Returns the joint dicts and, per index of an overridden joint, which of its
    fields the problem file set (so that their errors are reported there).
    """
    allowed = ("type", "stiffness", "damping", "motor", "q_locked", "limits")
    by_name: dict[str, int] = {}
    for i, j in enumerate(joints_raw):
        if isinstance(j, dict) and isinstance(j.get("name"), str):
            by_name[j["name"]] = i
    blamed: dict[int, _JointOverride] = {}
    for name in list(overrides.data):
        overrides.used.add(name)
        if name not in by_name:
            raise overrides.err(name, f"override of an unknown joint{_hint(name, by_name)} "
                                      f"of robot {robot_file}")
        sub = overrides.sub(name)
        target = joints_raw[by_name[name]]
        set_fields: dict[str, frozenset | None] = {}
        for key in sub.data:
            if key not in allowed:
                raise sub.err(key, f"cannot override this field{_hint(key, allowed)}; "
                                   f"allowed: {', '.join(allowed)}")
            val = sub.data[key]
            if isinstance(val, dict) and isinstance(target.get(key), dict):
                merged = dict(target[key])
                merged.update(val)
                set_fields[key] = frozenset(val)
                val = merged
            else:
                set_fields[key] = None
            target[key] = val
        blamed[by_name[name]] = _JointOverride(file=overrides.file, name=name, fields=set_fields)
    return joints_raw, blamed


def _robot(data: dict, file: str, table: str = "robot",
           overrides: _Table | None = None, robot_file_for_msgs: str | None = None) -> Robot:
    """Validate a ``[robot]`` table of ``file``.

    ``overrides`` is the ``[joints]`` table of a problem file: its
    ``[joints.NAME]`` tables are merged into the joints first, and errors in the
    fields they set are reported in the problem file (``overrides.file``).
    """
    t = _Table(data, file, table)
    name = _identifier(t, "name")
    description = t.str("description", "")
    gravity = t.vec("gravity", 3, default=DEFAULT_GRAVITY)
    mt = t.sub("motor")
    default_motor = _motor(mt, Motor(**DEFAULT_MOTOR))
    joints_raw = t.raw("joints")
    if not isinstance(joints_raw, list) or not joints_raw:
        raise t.err("joints", "expected a non-empty array of tables [[robot.joints]]")
    blamed: dict[int, _JointOverride] = {}
    if overrides is not None:
        joints_raw, blamed = _apply_joint_overrides(joints_raw, overrides,
                                                    robot_file_for_msgs or file)
    joints = []
    seen: dict[str, int] = {}
    for i, jd in enumerate(joints_raw):
        jt = _Table(jd, file, f"{table}.joints[{i}]")
        j = _joint(jt, default_motor, blamed.get(i))
        if j.name == "ground":
            raise jt.err("name", "'ground' is reserved for the immobile platform")
        if j.name in seen:
            raise jt.err("name", f"duplicate joint name {j.name!r} (also joints[{seen[j.name]}])")
        seen[j.name] = i
        joints.append(j)
    names = set(seen)
    for i, j in enumerate(joints):
        if j.parent != "ground" and j.parent not in names:
            extra = _hint(j.parent, sorted(names | {"ground"}))
            raise ProblemError(f"unknown parent {j.parent!r}{extra}", file=file,
                               table=f"{table}.joints[{i}]", field="parent")
    parent_of = {j.name: j.parent for j in joints}
    for i, j in enumerate(joints):
        chain, cur = [j.name], j.parent
        while cur != "ground":
            if cur in chain:
                raise ProblemError(f"the joint tree has a cycle: {' -> '.join(chain + [cur])}",
                                   file=file, table=f"{table}.joints[{i}]", field="parent")
            chain.append(cur)
            cur = parent_of[cur]
    points = []
    pts = t.raw("points", [])
    if not isinstance(pts, list):
        raise t.err("points", "expected an array of tables [[robot.points]]")
    pseen: set[str] = set()
    for i, pd in enumerate(pts):
        pt = _Table(pd, file, f"{table}.points[{i}]")
        pname = _identifier(pt, "name")
        pj = pt.str("joint")
        xyz = pt.vec("xyz", 3, default=[0.0, 0.0, 0.0])
        pt.finish()
        if pj != "ground" and pj not in names:
            raise pt.err("joint", f"point on an unknown joint {pj!r}{_hint(pj, sorted(names))}")
        if pname in pseen:
            raise pt.err("name", f"duplicate point name {pname!r}")
        pseen.add(pname)
        points.append(Point(name=pname, joint=pj, xyz=xyz))
    ft_ = t.sub("foot")
    if ft_ is None:
        foot = Foot(center=_frozen_array([0.0, 0.0]), size=_frozen_array([0.30, 0.15]))
    else:
        center = ft_.vec("center", 2, default=[0.0, 0.0])
        size = ft_.vec("size", 2, default=[0.30, 0.15])
        for k in range(2):
            if size[k] <= 0.0:
                raise ft_.err("size", f"expected a positive foot size, got {size.tolist()}")
        ft_.finish()
        foot = Foot(center=center, size=size)
    t.finish()
    if sum(j.mass for j in joints) <= 0.0:
        raise t.err("joints", "the robot has no mass")
    return Robot(name=name, gravity=gravity, joints=tuple(joints), points=tuple(points),
                 foot=foot, description=description, file=file)


def load_robot(path: str | Path) -> Robot:
    """Load and validate a robot file (a TOML file with a ``[robot]`` table).

    A ``[robot]`` table with ``urdf = ...`` reads that URDF (:mod:`flexitraj.urdf_import`;
    its joints then take their types from ``default_type``: a problem file's ``[joints]``
    table sets them per joint).
    """
    path = Path(path)
    data, _ = _read_toml(path)
    t = _Table(data, str(path), "")
    rt = t.raw("robot")
    if rt is None:
        raise ProblemError("missing table [robot]", file=str(path), table="robot")
    t.finish()
    if isinstance(rt, dict) and "urdf" in rt:          # a URDF robot (flexitraj.urdf_import)
        from .urdf_import import robot_from_table
        return robot_from_table(rt, str(path), joints=None)[0]
    return _robot(rt, str(path))


def _parse_override(item: Any, file: str) -> tuple[str, Any]:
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


def load_problem(path: str | Path, *, overrides: Sequence[str] | Mapping[str, Any] = ()) -> Problem:
    """Load and validate a problem file.

    Parameters
    ----------
    path : str or Path
        A TOML problem file: it holds a ``[robot]`` table or names a robot file
        with ``robot = "robots/NAME.toml"`` (relative to the problem file). A
        ``[robot]`` table with ``urdf = ...`` reads a URDF (:mod:`flexitraj.urdf_import`);
        ``[joints.NAME]`` then names URDF joints.
    overrides : sequence of "key=value" strings, or mapping, optional
        Field overrides applied before validation, e.g.
        ``["reference.elasticity_estimate=0.8", "joints.r_knee.stiffness=1e4"]``.
        Values are TOML literals (never evaluated as code).

    Returns
    -------
    Problem
        Frozen, validated.

    Raises
    ------
    ProblemError
        Naming the file, table and field of the first problem found. Errors of
        an override name the problem file and the override (``--set KEY``).
    """
    path = Path(path)
    file = str(path)
    data, text = _read_toml(path)
    if isinstance(overrides, Mapping):
        label = "override"
        items = [(_check_override_key(k, file, label), copy.deepcopy(v))
                 for k, v in overrides.items()]
    else:
        label = "--set"
        if isinstance(overrides, str):          # a single "key=value"
            overrides = [overrides]
        items = [_parse_override(s, file) for s in overrides]
    data = copy.deepcopy(data)
    for k, v in items:
        _set_dotted(data, k, v, file, label)
    try:
        return _problem(path, data, text, items)
    except ProblemError as exc:
        raise _from_override(exc, file, [k for k, _ in items], label) from None


def _control_law(ct: "_Table", robot, dt: float, gains: dict) -> Control:
    """The law fields of ``[control]`` (``law``, ``kt``, ``lqr_q``, ``lqr_r``,
    ``zmp_gain``, ``zmp_joints``); see :class:`Control` for units and defaults."""
    n_motors = len(robot.motor_names)
    law = ct.str("law", "pd", choices=CONTROL_LAWS)
    v = ct.raw("kt", -0.2)
    if isinstance(v, list):
        kt = np.array(ct.vec("kt", n_motors), float)
    else:
        kt = np.full(n_motors, _check_number(v, ct.err, "kt"))
    types = {j.name: j.type for j in robot.joints}
    kt[[types[nm] != "AE" for nm in robot.motor_names]] = 0.0     # no spring, no torque
    lqr_q = ct.vec("lqr_q", 4, default=(3.0e4, 1.0e-2, 1.0e5, 0.1), lo=0.0)
    lqr_r = ct.num("lqr_r", 1.0, lo=0.0, lo_open=True)
    lqr_zmp = ct.num("lqr_zmp", 1.0e3, lo=0.0)
    zmp_gain = ct.num("zmp_gain", 0.1, lo=0.0)
    zj = ct.raw("zmp_joints", None)
    if zj is None:
        zmp_joints = ()
    else:
        if not (isinstance(zj, list) and all(isinstance(x, str) for x in zj) and zj):
            raise ct.err("zmp_joints", f"expected a list of motor joint names, got {_show(zj)}")
        for nm in zj:
            if nm not in robot.motor_names:
                raise ct.err("zmp_joints", f"{nm!r} is not a motor joint (AE or AR)"
                                           f"{_hint(nm, robot.motor_names)}")
        zmp_joints = tuple(zj)
    return Control(dt=dt, kp=gains["kp"], kv=gains["kv"], law=law, kt=_frozen_array(kt),
                   lqr_q=tuple(float(x) for x in lqr_q), lqr_r=float(lqr_r),
                   lqr_zmp=float(lqr_zmp),
                   zmp_gain=float(zmp_gain), zmp_joints=zmp_joints)


def _problem(path: Path, data: dict, text: str, items: list[tuple[str, Any]]) -> Problem:
    file = str(path)
    t = _Table(data, file, "")
    robot_ref = t.raw("robot")
    joint_ovr = t.sub("joints")
    robot_text = ""
    robot_hashed = ""               # the URDF of a [robot] urdf = ... table (hash only)
    if isinstance(robot_ref, str):
        rpath = (path.parent / robot_ref)
        try:
            robot_text = _read_text(rpath)
        except ProblemError as exc:         # reported where the file is named
            raise t.err("robot", f"cannot load robot file {robot_ref!r}: {exc.reason}") from None
        rdata = _parse_toml(robot_text, rpath)   # syntax errors: in the robot file
        rt = _Table(rdata, str(rpath), "")
        inner = rt.raw("robot")
        if inner is None:
            raise ProblemError("missing table [robot]", file=str(rpath), table="robot")
        rt.finish()
        # robot-level overrides from --set robot.xxx are not supported when the robot is a file
        if isinstance(inner, dict) and "urdf" in inner:
            from .urdf_import import robot_from_table
            robot, robot_hashed = robot_from_table(inner, str(rpath), joints=joint_ovr)
        else:
            robot = _robot(copy.deepcopy(inner), str(rpath), overrides=joint_ovr,
                           robot_file_for_msgs=str(rpath))
            if joint_ovr is not None:
                joint_ovr.finish()
    elif isinstance(robot_ref, dict) and "urdf" in robot_ref:
        from .urdf_import import robot_from_table      # the URDF reader imports this module
        robot, urdf_text = robot_from_table(robot_ref, file, joints=joint_ovr)
        robot_hashed = urdf_text
    elif isinstance(robot_ref, dict):
        robot = _robot(robot_ref, file, overrides=joint_ovr)
        if joint_ovr is not None:
            joint_ovr.finish()
    elif robot_ref is None:
        raise t.err("robot", "missing: a [robot] table or robot = \"robots/NAME.toml\"")
    else:
        raise t.err("robot", f"expected a table or a file name, got {_show(robot_ref)}")
    description = t.str("description", "")
    n_motors = len(robot.motor_names)

    ct = t.sub("control")
    ct = ct if ct is not None else _Table({}, file, "control")
    dt = ct.num("dt", 0.001, lo=0.0, lo_open=True)
    gains = {}
    for key, default in (("kp", 300.0), ("kv", 35.0)):
        v = ct.raw(key, default)
        if isinstance(v, list):
            arr = ct.vec(key, n_motors, lo=0.0)
        else:
            arr = _frozen_array(np.full(n_motors, _check_number(v, ct.err, key, lo=0.0)))
        gains[key] = arr
    control = _control_law(ct, robot, dt, gains)
    ct.finish()

    task = None
    tt = t.sub("task")
    if tt is not None:
        task = _task(tt, robot)
        if dt >= task.duration:
            raise ProblemError(f"control period dt = {dt} must be shorter than the task duration "
                               f"{task.duration}", file=file, table="control", field="dt")

    tr = t.sub("transcription")
    tr = tr if tr is not None else _Table({}, file, "transcription")
    transcription = Transcription(
        scheme=tr.str("scheme", "hermite-simpson", choices=("hermite-simpson", "trapezoidal")),
        intervals=int(tr.num("intervals", 25, lo=2, integer=True)),
        end_refinement=tr.num("end_refinement", 1.0, lo=1.0, hi=100.0))
    tr.finish()

    rf = t.sub("reference")
    rf = rf if rf is not None else _Table({}, file, "reference")
    reference = ReferenceOptions(
        elasticity_estimate=rf.num("elasticity_estimate", 1.0, lo=0.0, lo_open=True))
    rf.finish()

    st = t.sub("simulation")
    st = st if st is not None else _Table({}, file, "simulation")
    simulation = SimulationOptions(
        initial_state=st.str("initial_state", "equilibrium", choices=("equilibrium", "reference")),
        dtheta0=st.vec("dtheta0", n_motors, default=None),
        ddtheta0=st.vec("ddtheta0", n_motors, default=None),
        friction=st.num("friction", 1.0, lo=0.0))
    st.finish()
    t.finish()

    h = hashlib.sha256(text.encode())
    h.update(robot_text.encode())
    if robot_hashed:
        h.update(robot_hashed.encode())
    h.update(repr(items).encode())
    return Problem(name=path.stem, file=file, robot=robot, control=control, task=task,
                   transcription=transcription, reference=reference, simulation=simulation,
                   description=description, text=text + ("\n" + robot_text if robot_text else ""),
                   sha256=h.hexdigest(), overrides=_freeze(items))


TRUNK_FRAME = "trunk_x"
"""Default ``[task] trunk_frame`` (the reference humanoid's trunk body)."""


def _task(tt: _Table, robot: Robot) -> Task:
    d = Task()
    kind = tt.str("kind", "halfstep", choices=("halfstep",))
    duration = tt.num("duration", d.duration, lo=0.0, lo_open=True)
    swing_point = tt.str("swing_point", d.swing_point)
    if swing_point not in {p.name for p in robot.points}:
        names = [p.name for p in robot.points]
        raise tt.err("swing_point", f"unknown point {swing_point!r}{_hint(swing_point, names)}")
    start = tt.vec("start", 3, default=d.start)
    end = tt.vec("end", 3, default=d.end)
    clearance = tt.num("clearance", d.clearance, lo=0.0)
    lane = tt.raw("lane_y_min", d.lane_y_min)
    if lane is not None:
        lane = _check_number(lane, tt.err, "lane_y_min")
    tilt = tt.raw("swing_tilt_max", d.swing_tilt_max)
    if tilt is not None:
        tilt = _check_number(tilt, tt.err, "swing_tilt_max", lo=0.0)
    zmp_target = tt.vec("zmp_target", 2, default=d.zmp_target)
    zmp_margin = tt.num("zmp_margin", d.zmp_margin, lo=0.0)
    lo, hi = robot.foot.bounds(zmp_margin)
    if np.any(hi - lo <= 0.0):
        raise tt.err("zmp_margin", f"margin {zmp_margin} leaves no support area in the "
                     f"{robot.foot.size.tolist()} m foot")
    torque_limit = tt.num("torque_limit", d.torque_limit, lo=0.0, lo_open=True)
    wt = tt.sub("weights")
    weights = dict(d.weights)
    if wt is not None:
        for k in list(weights):
            weights[k] = wt.num(k, weights[k], lo=0.0)
        wt.finish()
    weights = Weights(**weights)
    n = len(robot.joint_names)
    q_start = tt.vec("q_start", n, default=None)
    q_end = tt.vec("q_end", n, default=None)
    trunk_tilt = tt.raw("trunk_tilt_max", d.trunk_tilt_max)
    if trunk_tilt is False:                   # TOML has no null: false switches it off
        trunk_tilt = None
    if trunk_tilt is not None:
        trunk_tilt = _check_number(trunk_tilt, tt.err, "trunk_tilt_max", lo=0.0)
    frames = [j.name for j in robot.joints]
    if "trunk_frame" in tt.data:
        trunk_frame = tt.str("trunk_frame", "")
        if trunk_frame not in frames:
            raise tt.err("trunk_frame", f"unknown frame {trunk_frame!r}"
                         f"{_hint(trunk_frame, frames)}")
    else:                 # default: the humanoid's trunk, if the robot has one
        trunk_frame = TRUNK_FRAME if TRUNK_FRAME in frames else None
    if trunk_frame is None:
        trunk_tilt = None
    vlim = tt.raw("voltage_limit", d.voltage_limit)
    if vlim is not None:
        vlim = _check_number(vlim, tt.err, "voltage_limit", lo=0.0)
    tt.finish()
    return Task(kind=kind, duration=duration, swing_point=swing_point, start=start, end=end,
                clearance=clearance, lane_y_min=lane, swing_tilt_max=tilt,
                zmp_target=zmp_target, zmp_margin=zmp_margin, torque_limit=torque_limit,
                weights=weights, q_start=q_start, q_end=q_end, trunk_frame=trunk_frame,
                trunk_tilt_max=trunk_tilt, voltage_limit=vlim)
