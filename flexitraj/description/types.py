"""Robot and problem description files (TOML) -> validated, immutable dataclasses.

The format is specified in DESIGN §2. Every error names the file, the table and
the field, and says what was expected (:class:`flexitraj.ProblemError`).
Nothing is computed from an invalid description.
"""
from __future__ import annotations

from collections import abc
from dataclasses import dataclass, field, fields, replace
from typing import Any, Iterator, Mapping, Sequence

import numpy as np

from flexitraj.description.tables import _frozen_array

JOINT_TYPES = ("AE", "LE", "AR", "LR")
#: the kinds of reference flexitraj synthesizes: elasticity ignored, or known (estimated)
REFERENCE_KINDS = ("rigid", "elastic")
DEFAULT_MOTOR = {"I": 0.0229, "B": 0.0328, "S": 0.0022}
DEFAULT_GRAVITY = (0.0, 0.0, -9.81)


def rz4(angle: float) -> np.ndarray:
    """Homogeneous transform (4, 4) of a rotation by ``angle`` [rad] about z: a revolute
    joint's motion in its frame (used wherever a joint is placed at a given angle)."""
    c, s = np.cos(angle), np.sin(angle)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def tz4(distance: float) -> np.ndarray:
    """Homogeneous transform (4, 4) of a translation by ``distance`` [m] along z: a
    prismatic joint's motion in its frame."""
    T = np.eye(4)
    T[2, 3] = distance
    return T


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
        :mod:`flexitraj.description.urdf_robot`); ``None`` (DH joints): ``Tz(d) Tx(l) Rx(alpha)``.
    urdf_link : str
        The URDF link whose frame is this joint's link frame ("" for DH joints).
    prismatic : bool
        The joint slides by ``q`` [m] along the z axis of its frame (a URDF ``prismatic``
        joint) instead of turning about it: its body frame is ``T_parent · origin ·
        Rz(theta0) · Tz(q)``, its stiffness in N/m, its limits in m and m/s.
    support : str
        ``""`` for a joint of the robot. A coordinate of an elastic platform
        (``[platform] kind = "elastic"``): one of :data:`PLATFORM_AXES`, a translation [m]
        or a rotation [rad] of the deck (the support frame ``P``) in the world, held by
        this joint's spring (an LE joint; ``stiffness`` in N/m or N m/rad). Such a joint
        is not in the robot's tree: :func:`flexitraj.model.dynamics.build_model` moves the
        robot's ground frame by it. Its ``origin`` translation is the deck's pivot
        (where the rotations turn, in ``P``); its ``mass``, ``com`` and ``inertia`` are part
        of the deck's body, given in ``P``.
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
    support: str = ""
    prismatic: bool = False

    def motion(self, q: float) -> np.ndarray:
        """The joint's motion (4, 4) at the coordinate ``q`` [rad or m]: from its frame
        (``T_parent · origin``) to its body frame, ``Rz(q + theta0)`` or, prismatic,
        ``Rz(theta0) Tz(q)``."""
        if self.prismatic:
            return rz4(self.dh.theta0) @ tz4(q)
        return rz4(q + self.dh.theta0)

    @property
    def link(self) -> np.ndarray:
        """Constant transform from the joint's body frame to its link frame, (4, 4).

        The body frame is ``T_parent · origin · motion(q)`` (:meth:`motion`); the link frame (where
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
        """The robot's mass [kg] (an elastic platform's deck not counted)."""
        return float(sum(j.mass for j in self.joints if not j.support))

    @property
    def support_joints(self) -> tuple[Joint, ...]:
        """The coordinates of an elastic platform (:attr:`Joint.support`), in
        :data:`PLATFORM_AXES` order; empty on a floor."""
        return tuple(j for j in self.joints if j.support)

    def without_support(self) -> "Robot":
        """The robot alone: a copy without the elastic platform's joints."""
        if not self.support_joints:
            return self
        return self.with_joints([j for j in self.joints if not j.support])

    def locked_support(self) -> "Robot":
        """A copy whose elastic platform is held at its springs' rest (its joints LR at
        ``q_locked``): the fixed floor a platform-blind reference is planned on."""
        return self.with_joints([replace(j, type="LR") if j.support else j
                                 for j in self.joints])

    def with_joints(self, joints: Sequence[Joint]) -> "Robot":
        """A copy with other joints (e.g. every elastic element made rigid)."""
        return replace(self, joints=tuple(joints))

    def rigid(self) -> "Robot":
        """The rigid robot of the same configuration (DESIGN §1, References).

        Every elastic element of the robot is taken as rigid: AE becomes AR, LE becomes LR
        at its rest angle. An elastic platform's springs (:attr:`Joint.support`) are not
        the robot's: they stay as they are.
        """
        rigid = {"AE": "AR", "LE": "LR"}
        return self.with_joints([replace(j, type=rigid[j.type])
                                 if j.type in rigid and not j.support else j
                                 for j in self.joints])

    def with_springs(self, values: Mapping[str, tuple[float, float]]) -> "Robot":
        """A copy whose named joints have these springs: ``{joint: (C [N m/rad],
        Bxi [N m s/rad])}`` (the other joints as they are).

        Raises
        ------
        KeyError
            A name that is not a joint of the robot.
        """
        names = {j.name for j in self.joints}
        unknown = [n for n in values if n not in names]
        if unknown:
            raise KeyError(unknown[0])
        return self.with_joints([
            replace(j, stiffness=float(values[j.name][0]), damping=float(values[j.name][1]))
            if j.name in values else j for j in self.joints])

    def scaled_elasticity(self, factor: float) -> "Robot":
        """A copy whose elastic elements have ``C`` and ``Bxi`` times ``factor``."""
        return self.with_joints([
            replace(j, stiffness=j.stiffness * factor, damping=j.damping * factor)
            if j.elastic and not j.support else j for j in self.joints])


#: the control laws of ``[control] law`` (see :mod:`flexitraj.control.controller`)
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
        The control law (:mod:`flexitraj.control.controller`); ``"pd"`` is seed eqs. 18–19.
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
        (see :mod:`flexitraj.control.lqr`).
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
    crackle: float = 1.0e-10
    """Σ (Δsnap)² / h at the interior knots [rad² / s⁹]: a continuous snap in the limit
    (the AE motor voltage follows the link's snap over the spring's time constant). Not
    at the ends: there the snap may jump from rest (a penalty on that jump grows as 1/h
    and forced a snap layer one or two intervals wide at every grid)."""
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
class Walk:
    """The walk of ``[task] kind = "walk"`` (see ``flexitraj.ocp.tasks.walk``).

    Footsteps are the soles' positions on the ground [m], in the frame of the robot's root
    sole at the start (its ground frame). The walk starts and ends at rest in double
    support; step ``k`` is a single support on one foot while the other swings to its
    footstep, then a double support on both.
    """

    steps: int = 4
    step_length: float = 0.3
    """[m]: each swing foot lands this far ahead of the stance foot."""
    step_width: float | None = None
    """Lateral distance [m] between the soles; ``None``: the standing pose's (q = 0)."""
    footsteps: np.ndarray | None = None
    """(steps, 2) [m]: where each step's swing sole lands (overrides the two above)."""
    first_swing: str = "left"
    single_support: float = 0.7
    """[s] per step."""
    double_support: float = 0.15
    """[s] between two steps; 0 (one step only): no double support at all, the half step."""
    start_double_support: float = 0.6
    """[s] before the first step: the weight shift onto the first stance foot."""
    end_double_support: float = 0.6
    """[s] after the last step, coming to rest."""
    left_sole: str = "l_sole"
    right_sole: str = "r_sole"
    """Points of the robot at the soles' centres (the root's sole is one of them)."""
    friction: float = 0.7
    """Coefficient of the friction pyramid of each foot in double support."""
    min_normal_force: float = 0.05
    """Fraction of the weight each foot presses with in double support, away from its
    lift-off or touch-down (where its wrench goes to zero)."""
    wrench_rate: float = 1.0e-6
    """Weight of ∫|dF/dt|² of the second foot's wrench in double support [1/N² s]."""
    periodic: bool = False
    """One step and its double support whose end is its start relabelled left <-> right
    (``pairs``, ``flip``) and advanced by one step."""
    pairs: tuple = ()
    """``((left joint, right joint), ...)``: the relabelling of a periodic gait."""
    flip: tuple | None = None
    """Joints whose angle changes sign under the relabelling; ``None``: found from the
    robot's geometry when the gait is planned (:func:`flexitraj.model.stance.mirror_signs`),
    and a list given here is checked against it."""


@dataclass(frozen=True)
class Task:
    """The half-step task (see ``flexitraj.ocp.synthesis``).

    ``weights`` is a :class:`Weights` (a mapping given here is converted to one).
    """

    kind: str = "halfstep"
    duration: float = 0.75
    swing_point: str = "l_sole"
    start: np.ndarray = field(default_factory=lambda: _frozen_array([-0.25, 0.2, 0.0]))
    end: np.ndarray = field(default_factory=lambda: _frozen_array([0.25, 0.2, 0.0]))
    clearance: float = 0.04
    lane_y_min: float | None = 0.15
    """Lower bound [m] on the swing point's y (keeps the swing foot off the stance
    foot), ``None``: unbounded."""
    lane_half_width: float | None = 0.03
    """Half width [m] of the swing foot's lane: the swing point stays within this
    horizontal distance of the straight line through ``start`` (A) and ``end`` (B), at
    every collocation point and between them (about A when A and B coincide
    horizontally: ``|x - x_A|``, ``|y - y_A|`` each). ``None`` (``false`` in a problem
    file): unbounded. The default, 3 cm, is the few centimetres a person's swing foot
    strays from its line; halfstep13 without it swung the foot 18 cm outwards at mid
    swing, a circumduction that costs a person some 50 % more metabolic energy, with the
    cost growing as the square of the amplitude (Shorter, Wu & Kuo, Gait & Posture, 2017;
    see docs/swing-lane.md)."""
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
    walk: Walk | None = None
    """The walk (``kind = "walk"``); ``None`` for a half step."""
    swing_lift: float = 1.0
    """Lift-off of the swing foot: every corner of its sole (a box of the foot's size
    under the swing point, as on the MuJoCo floor) stays above
    ``swing_lift * clearance * sin⁶(π t / duration)``, zero at the start and the end and
    ``swing_lift * clearance`` at mid swing (0: the sole only above the floor)."""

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


SOLVER_NAMES = ("ipopt", "fatrop")
"""The NLP solvers of ``[solver] name``."""

INITIAL_GUESSES = ("coarse", "blend")
"""The initial guesses of a rigid reference, ``[solver] initial_guess``."""


@dataclass(frozen=True)
class SolverOptions:
    """Which NLP solver synthesizes the references (``[solver]``)."""

    name: str = "ipopt"
    """``"ipopt"`` (IPOPT with MUMPS on the flat transcription) or ``"fatrop"`` (FATROP
    on the stage-wise transcription, :mod:`flexitraj.ocp.stagewise`; Hermite–Simpson
    only)."""
    initial_guess: str = "coarse"
    """``"coarse"``: a rigid reference starts from the same reference solved on a quarter
    of the intervals (at least 8, itself from the blend), interpolated; on fewer than 16
    intervals, and with ``"blend"``, from the blend of the static postures at A and B
    through the static mid-swing posture, at rest with zero jerk at both ends
    (:func:`~flexitraj.ocp.transcription.rest_blend`)."""


@dataclass(frozen=True)
class ReferenceOptions:
    """How the elastic reference is built: the *estimate* of the springs it is planned
    with (and ``tvlqr`` designed on), the plant keeping the robot's true values.

    Attributes
    ----------
    elasticity_estimate : float
        Factor on every elastic joint's ``C`` and ``Bxi`` (after ``estimate_joints``).
    estimate_joints : tuple of (str, float, float)
        ``(joint, C [N m/rad], Bxi [N m s/rad])`` of elastic joints whose estimate is
        given by value (e.g. identified, :mod:`flexitraj.identification`), in the file's
        order; the other joints' estimate is their true value. Empty: none.
    """

    elasticity_estimate: float = 1.0
    estimate_joints: tuple[tuple[str, float, float], ...] = ()

    def estimate_robot(self, robot: "Robot", factor: float | None = None) -> "Robot":
        """The robot the elastic reference is planned with: ``robot`` with the
        ``estimate_joints`` values, then every elastic joint's ``C``, ``Bxi`` times
        ``factor`` (default ``elasticity_estimate``)."""
        if self.estimate_joints:
            robot = robot.with_springs({n: (c, b) for n, c, b in self.estimate_joints})
        return robot.scaled_elasticity(self.elasticity_estimate if factor is None
                                       else float(factor))


@dataclass(frozen=True)
class SimulationOptions:
    """Closed-loop simulation options."""

    initial_state: str = "equilibrium"
    dtheta0: np.ndarray | None = None
    ddtheta0: np.ndarray | None = None
    friction: float = 1.0
    """Sliding friction coefficient of the soles on the floor (``plant="mujoco-floor"``)."""


PLATFORM_KINDS = ("fixed", "prescribed", "elastic")
"""The kinds of support, ``[platform] kind``: an immobile floor, a support frame that
moves by a known motion, or a deck on springs that moves with the robot."""

PLATFORM_AXES = ("surge", "sway", "heave", "roll", "pitch", "yaw")
"""The coordinates of a prescribed platform motion: translations along the world's x, y,
z [m], then rotations about x, y, z [rad] (``R = Rz(yaw) Ry(pitch) Rx(roll)``, about the
platform's ``pivot``)."""

PLATFORM_JOINT_NAMES = tuple(f"platform_{a}" for a in PLATFORM_AXES)
"""The names ``platform_<axis>`` of a platform's coordinates (an elastic deck's joints,
the MJCF's platform joints): reserved, no robot joint takes one."""

PLATFORM_REFERENCES = ("aware", "blind")
"""How a reference is planned on a moving platform, ``[platform] reference``: with the
platform's motion (``"aware"``) or as if the floor were fixed (``"blind"``)."""


@dataclass(frozen=True)
class Sine:
    """One sine of a platform coordinate: ``amplitude * sin(2 pi frequency t + phase)``
    (``amplitude`` in m or rad, ``frequency`` in Hz, ``phase`` in rad)."""

    amplitude: float
    frequency: float
    phase: float = 0.0


@dataclass(frozen=True)
class Platform:
    """The support the stance foot stands on (``[platform]``).

    Attributes
    ----------
    kind : str
        ``"fixed"`` (the default: the immobile floor) or ``"prescribed"``.
    sines : tuple of (str, tuple of Sine)
        Per coordinate of :data:`PLATFORM_AXES`, the sines whose sum is its motion.
    samples : ndarray, shape (m, 7), or None
        Instead of sines, samples ``t, surge, sway, heave, roll, pitch, yaw`` (s, m, rad)
        read from ``[platform] samples`` (a CSV file), interpolated by a C² cubic spline.
    samples_file : str
        That file's path (for messages and records).
    pivot : ndarray, shape (3,)
        The point of the platform frame [m] about which the rotations turn (the ground
        origin by default; a ship's deck rolls about a point below it).
    reference : str
        ``"aware"`` or ``"blind"`` (:data:`PLATFORM_REFERENCES`).
    mass : float
        ``kind = "elastic"``: the deck's mass [kg].
    com : ndarray, shape (3,)
        ``kind = "elastic"``: the deck's centre of mass [m] in ``P``.
    inertia : ndarray, shape (3, 3)
        ``kind = "elastic"``: the deck's inertia [kg m²] about its centre of mass, ``P``'s
        axes.
    springs : tuple of (str, float, float)
        ``kind = "elastic"``: per sprung coordinate of :data:`PLATFORM_AXES`, its
        stiffness [N/m or N m/rad] and damping [N s/m or N m s/rad]; the other
        coordinates are held at 0.
    """

    kind: str = "fixed"
    sines: tuple = ()
    samples: np.ndarray | None = None
    samples_file: str = ""
    pivot: np.ndarray = field(default_factory=lambda: _frozen_array([0.0, 0.0, 0.0]))
    reference: str = "aware"
    mass: float = 0.0
    com: np.ndarray = field(default_factory=lambda: _frozen_array([0.0, 0.0, 0.0]))
    inertia: np.ndarray = field(default_factory=lambda: _frozen_array(np.zeros((3, 3))))
    springs: tuple = ()

    @property
    def moving(self) -> bool:
        """The support moves by a prescribed motion (``kind == "prescribed"``): the
        model takes it as its base input."""
        return self.kind == "prescribed"

    @property
    def elastic(self) -> bool:
        """The support is a deck on springs (``kind == "elastic"``): its coordinates are
        joints of the robot's description (:attr:`Joint.support`)."""
        return self.kind == "elastic"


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
    undamped : tuple of (str, str, str, str, str)
        ``(joint, reason, file, table, field)`` of each AE joint without damping, where
        its damping (or type) is set: valid for the model, a rigid reference and the
        simulation, refused for an elastic reference
        (:func:`flexitraj.description.validate.check_elastic_reference`).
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
    undamped: tuple[tuple[str, str, str | None, str | None, str | None], ...] = field(
        default=(), repr=False)
    solver: SolverOptions = field(default_factory=SolverOptions)
    platform: Platform = field(default_factory=Platform)

