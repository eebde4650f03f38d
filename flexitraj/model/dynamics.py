"""The elastic joint model of DESIGN §1 -> ElasticModel (the tree recursions are in
:mod:`flexitraj.model.algorithms`).

The link side is a fixed-base tree whose root is the ground (the stance-foot
platform). Joint typing (seed eqs. 14–17)::

    P = H(q) ddq + h(q, dq) + J^T F                      (load torque)
    LE: 0   = P_i + C_i xi_i + Bxi_i dxi_i,  xi_i = q_i - q_rest_i
    AE: 0   = P_i + C_i xi_i + Bxi_i dxi_i,  xi_i = q_i - theta_i
        u_i = I_i ddtheta_i + B_i dtheta_i - S_i (C_i xi_i + Bxi_i dxi_i)
    AR: u_i = I_i ddq_i + B_i dq_i + S_i P_i

so the forward dynamics is the ABA of the tree with joint torques
``-(C xi + Bxi dxi)`` (LE, AE) and ``(u - B dq)/S`` (AR), and an armature
``I/S`` on AR joints.

``F`` (6,) is the wrench (force, moment; ground frame, moment about the point)
that the robot exerts on the environment at the model's ``force_point``.
"""
from __future__ import annotations

import time
import types
from dataclasses import dataclass
from collections.abc import Mapping

import casadi as ca
import numpy as np

from flexitraj.description.types import Robot
from flexitraj.common.cache import LRUCache
from flexitraj.model.keys import structure_key
from flexitraj.model.algorithms import (_wrench_on_platform, aba, crba, joint_transforms,
    push_on_bodies, rigid_bodies, rnea)
from flexitraj.model.kinematics import Tree, body_frames, point_jacobian
from flexitraj.model.platform import fixed_base
from flexitraj.model.support import Deck


def zmp_from_wrench(w):
    """The zero-moment point on the sole plane z = 0 from the platform wrench: the one
    home of the formula ``zmp = (-My / Fz, Mx / Fz)``.

    Parameters
    ----------
    w : casadi expression (6,) or ndarray (..., 6)
        ``(Fx, Fy, Fz, Mx, My, Mz)`` [N, N m], ground frame, moment about the origin.

    Returns
    -------
    casadi column (2,) or ndarray (..., 2) [m]
    """
    if isinstance(w, (ca.SX, ca.MX, ca.DM)):
        return ca.vertcat(-w[4] / w[2], w[3] / w[2])
    w = np.asarray(w, float)
    return np.stack([-w[..., 4] / w[..., 2], w[..., 3] / w[..., 2]], axis=-1)


def total_wrench(w_root, F, point):
    """The wrench of two contacts on the ground, moments about the origin: ``w_root``
    (about the origin) plus ``F`` (6,: force, moment about ``point`` (3,), world)
    moved to the origin (``m + point × f``). The one home of that transfer.

    Parameters
    ----------
    w_root, F : casadi expression (6,) or ndarray (..., 6)
    point : array_like (3,), or (..., 3) with numpy arrays

    Returns
    -------
    casadi column (6,) or ndarray (..., 6)
    """
    if isinstance(w_root, (ca.SX, ca.MX, ca.DM)):
        p = point if isinstance(point, (ca.SX, ca.MX)) else ca.DM(np.asarray(point, float))
        return ca.vertcat(w_root[0:3] + F[0:3], w_root[3:6] + F[3:6] + ca.cross(p, F[0:3]))
    w = np.array(w_root, float, copy=True)
    F = np.asarray(F, float)
    w[..., 0:3] += F[..., 0:3]
    w[..., 3:6] += F[..., 3:6] + np.cross(np.asarray(point, float), F[..., 0:3])
    return w


def armature(model: "ElasticModel") -> np.ndarray:
    """The rigid motors' reflected inertia ``I / S`` on their joints (n,) [kg m²]: what
    the forward dynamics add to the link inertia ``H`` on AR joints."""
    arm = np.zeros(model.n)
    for k, nm in enumerate(model.motor_names):
        if not model.motor_is_AE[k]:
            arm[model.joint_names.index(nm)] = model.motor_I[k] / model.motor_S[k]
    return arm


def bind_parameters(f: ca.Function, p, sym=ca.MX.sym) -> ca.Function:
    """``f`` with its last input (a parameter vector such as
    :attr:`ElasticModel.parameters`) fixed to the numbers ``p``: by default an MX
    wrapper around ``f`` (no symbolic work, so binding costs microseconds; ``f`` may be
    compiled); with ``sym=ca.SX.sym`` an SX function of the same expressions with the
    numbers as constants (``f`` an SX function). The name loses a trailing ``_p``."""
    ins = [sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in() - 1)]
    return ca.Function(f.name().removesuffix("_p"), ins, f.call(ins + [ca.DM(p)]),
                       f.name_in()[:-1], f.name_out())


def _vector_outputs(f: ca.Function) -> list[bool]:
    """Which outputs of ``f`` are vectors (returned as 1-D arrays): column outputs of
    functions that are not matrix-valued by nature (H, Jacobians, points, frames)."""
    name = f.name()
    matrix = name in ("mass_matrix", "points", "gravity_jacobian", "frames") or \
        name.startswith("jacobian_")
    return [(not matrix) and f.size2_out(i) == 1 for i in range(f.n_out())]


class _BoundFunctions(Mapping):
    """Read-only mapping of a model's casadi functions: the parameter-free ones as they
    are, the parametric ones with the numeric ``p`` bound (an SX function built at its
    first access: the same expressions, with the same constants, as a function that
    had the numbers built in)."""

    def __init__(self, plain: Mapping[str, ca.Function], parametric: Mapping[str, ca.Function],
                 p: np.ndarray):
        self._plain, self._par, self._p = plain, parametric, p
        self._bound: dict[str, ca.Function] = {}

    def __getitem__(self, name: str) -> ca.Function:
        if name in self._plain:
            return self._plain[name]
        if name not in self._par:
            raise KeyError(name)
        if name not in self._bound:
            self._bound[name] = bind_parameters(self._par[name], self._p, ca.SX.sym)
        return self._bound[name]

    def __iter__(self):
        yield from self._plain
        yield from self._par

    def __len__(self) -> int:
        return len(self._plain) + len(self._par)


# ------------------------------------------------------------------------ the model
@dataclass(frozen=True)
class ModelStructure:
    """Counts and layout of a generated elastic model (what ``flexitraj model`` prints)."""

    joint_names: tuple[str, ...]
    motor_names: tuple[str, ...]
    types: tuple[str, ...]
    locked: tuple[str, ...]
    ne: int   # LE
    eo: int   # AE
    nr: int   # AR
    nc: int   # LR

    @property
    def n(self) -> int:
        return len(self.joint_names)

    @property
    def nx(self) -> int:
        return 2 * self.n + 2 * self.eo

    @property
    def nu(self) -> int:
        return len(self.motor_names)


class ElasticModel:
    """The generated elastic multibody model of one robot configuration.

    Immutable: solvers and simulators take it as an argument and never change it.
    Numeric methods take and return numpy arrays; the CasADi functions are in
    :attr:`casadi`. Coordinates follow :attr:`joint_names` (``q, dq, ddq``, load
    torque ``P``) and :attr:`motor_names` (``u``); ``theta`` follows
    :attr:`elastic_motor_names` (the AE joints) inside the state
    ``x = (q, dq, theta, dtheta)``.

    Build with :func:`build_model`.
    """

    def __init__(self, robot: Robot, functions: Mapping[str, ca.Function],
                 structure: ModelStructure, force_point: str | None, build_time: float, *,
                 parametric: Mapping[str, ca.Function], key: str = "",
                 platform: bool = False):
        self.robot = robot
        self.structure = structure
        self.force_point = force_point
        self.platform = bool(platform)
        """The ground frame may move: the dynamics take a ``base`` input (12,)
        (:mod:`flexitraj.model.platform`; ``build_model(..., platform=True)``)."""
        self.support = tuple(j.support for j in robot.support_joints if j.type != "LR")
        """The coordinates of an elastic platform among :attr:`joint_names` (their axes,
        :data:`~flexitraj.description.types.PLATFORM_AXES`; empty on a floor): the
        model's points, frames, wrench and ZMP are then relative to the deck."""
        self.deck_joints = tuple(j.name for j in robot.support_joints if j.type != "LR")
        """The names of those coordinates among :attr:`joint_names`."""
        self.build_time = build_time
        self.structure_key = key
        """Hash of what the casadi expressions depend on (:func:`flexitraj.model.keys.structure_key`):
        models with the same key share their :attr:`parametric` functions and their
        compiled code."""
        self.parametric = types.MappingProxyType(dict(parametric))
        """The functions that depend on the numbers of :attr:`parameters`, with ``p``
        (np,) as their last input: ``state_derivative(x, u[, F], p) -> dx`` and
        ``energy(x, p) -> (kinetic, potential)``."""
        self._rigid = dict(functions)
        s = structure
        self.joint_names = s.joint_names
        self.motor_names = s.motor_names
        self.types = s.types
        self.elastic_motor_names = tuple(nm for nm, t in zip(s.joint_names, s.types) if t == "AE")
        idx = {nm: i for i, nm in enumerate(s.joint_names)}
        self.index_AE = np.array([idx[nm] for nm, t in zip(s.joint_names, s.types) if t == "AE"], int)
        self.index_LE = np.array([idx[nm] for nm, t in zip(s.joint_names, s.types) if t == "LE"], int)
        self.index_AR = np.array([idx[nm] for nm, t in zip(s.joint_names, s.types) if t == "AR"], int)
        self.index_motor = np.array([idx[nm] for nm in s.motor_names], int)
        """Position in ``q`` of each motor (``motor_names`` order)."""
        mtypes = [s.types[idx[nm]] for nm in s.motor_names]
        self.motor_is_AE = np.array([t == "AE" for t in mtypes], bool)
        joints = {j.name: j for j in robot.joints}
        self.stiffness = np.array([joints[nm].stiffness for nm in s.joint_names])
        self.damping = np.array([joints[nm].damping for nm in s.joint_names])
        self.q_rest = np.array([joints[nm].q_locked for nm in s.joint_names])
        self.motor_I = np.array([joints[nm].motor.I for nm in s.motor_names])
        self.motor_B = np.array([joints[nm].motor.B for nm in s.motor_names])
        self.motor_S = np.array([joints[nm].motor.S for nm in s.motor_names])
        self.parameters = np.concatenate([self.stiffness, self.damping, self.q_rest,
                                          self.motor_I, self.motor_B, self.motor_S])
        """The runtime input ``p`` (np,) of the :attr:`parametric` functions, blocks in
        this order: ``stiffness`` C [N m/rad], ``damping`` Bxi [N m s/rad], ``q_rest``
        [rad] over :attr:`joint_names` (n each; read on AE/LE, resp. LE rows only), then
        ``motor_I`` [V s²/rad], ``motor_B`` [V s/rad], ``motor_S`` [V/(N m)] over
        :attr:`motor_names` (nu each): np = 3 n + 3 nu. :attr:`parameter_names` names
        each entry (``"stiffness:r_knee"``)."""
        self.parameter_names = tuple(
            f"{blk}:{nm}" for blk, names in (("stiffness", s.joint_names),
                                              ("damping", s.joint_names),
                                              ("q_rest", s.joint_names),
                                              ("motor_I", s.motor_names),
                                              ("motor_B", s.motor_names),
                                              ("motor_S", s.motor_names)) for nm in names)
        for a in (self.stiffness, self.damping, self.q_rest, self.motor_I, self.motor_B,
                  self.motor_S, self.index_AE, self.index_LE, self.index_AR, self.index_motor,
                  self.motor_is_AE, self.parameters):
            a.setflags(write=False)
        self.casadi = _BoundFunctions(self._rigid, self.parametric, self.parameters)
        """Every casadi Function of the model, by name (read-only): the parameter-free
        ones (kinematics, RNEA, CRBA, ZMP, ...) and the :attr:`parametric` ones with
        this model's :attr:`parameters` bound (``state_derivative(x, u[, F])``,
        ``energy(x)``; SX, built at the first access)."""
        self.frame_names = tuple(j.name for j in robot.joints)
        self.point_names = tuple(p.name for p in robot.points)
        self._mapped = LRUCache(16)      # Function.map per (function, batch size): bounded

    # ----------------------------------------------------------------- sizes
    @property
    def n(self) -> int:
        """Number of link coordinates (non-LR joints)."""
        return self.structure.n

    @property
    def nx(self) -> int:
        return self.structure.nx

    @property
    def nu(self) -> int:
        return self.structure.nu

    @property
    def n_theta(self) -> int:
        return self.structure.eo

    @property
    def total_mass(self) -> float:
        return self.robot.total_mass

    def split_state(self, x):
        """``x`` (..., nx) -> ``q, dq, theta, dtheta``."""
        x = np.asarray(x, dtype=float)
        n, e = self.n, self.n_theta
        return x[..., :n], x[..., n:2 * n], x[..., 2 * n:2 * n + e], x[..., 2 * n + e:]

    def join_state(self, q, dq, theta, dtheta) -> np.ndarray:
        """Inverse of :meth:`split_state`."""
        return np.concatenate([np.asarray(a, float) for a in (q, dq, theta, dtheta)], axis=-1)

    def deflection(self, q, theta):
        """``xi`` over ``joint_names``: ``q - theta`` (AE), ``q - q_rest`` (LE), 0 (AR)."""
        q = np.asarray(q, float)
        xi = np.zeros_like(q)
        xi[..., self.index_AE] = q[..., self.index_AE] - np.asarray(theta, float)
        xi[..., self.index_LE] = q[..., self.index_LE] - self.q_rest[self.index_LE]
        return xi

    def motor_angles(self, q, theta):
        """Motor angles over ``motor_names``: ``theta`` for AE, ``q`` for AR."""
        q = np.asarray(q, float)
        out = np.array(q[..., self.index_motor], copy=True)
        out[..., self.motor_is_AE] = theta
        return out

    # ----------------------------------------------------------------- numerics
    def evaluate(self, fn, *args):
        """Evaluate a casadi Function (or the name of one in :attr:`casadi`) on numpy
        arguments; 2-D arguments (N, k) are batched over rows with ``Function.map``
        and outputs come back as (N, ...) arrays."""
        f = self.casadi[fn] if isinstance(fn, str) else fn
        arrs = [np.asarray(a, dtype=float) for a in args]
        batch = max((a.ndim for a in arrs), default=1) >= 2
        if not batch:
            out = f(*[ca.DM(a) for a in arrs])
            if not isinstance(out, (list, tuple)):
                out = [out]
            res = [np.array(o) for o in out]
            vec = _vector_outputs(f)
            res = [r.ravel() if v else r for r, v in zip(res, vec)]
            return res[0] if len(res) == 1 else tuple(res)
        N = max(a.shape[0] for a in arrs if a.ndim >= 2)
        key = (id(f), N)
        if key not in self._mapped:
            self._mapped[key] = (f, f.map(N, "serial"))
        fm = self._mapped[key][1]
        ins = [np.broadcast_to(a, (N, a.shape[-1])).T if a.ndim == 1 else a.T for a in arrs]
        out = fm(*[ca.DM(np.ascontiguousarray(a)) for a in ins])
        if not isinstance(out, (list, tuple)):
            out = [out]
        vec = _vector_outputs(f)
        res = [np.array(o).T if v else
               np.array(o).reshape(f.size1_out(i), N, f.size2_out(i)).transpose(1, 0, 2)
               for i, (o, v) in enumerate(zip(out, vec))]
        return res[0] if len(res) == 1 else tuple(res)

    def _with_force(self, name, args, F, base=None):
        if F is None:
            if self.force_point is not None:
                args = args + (np.zeros(6),)
        elif self.force_point is None:
            raise ValueError("this model was built without a force_point; "
                             "use build_model(robot, force_point=NAME)")
        else:
            args = args + (F,)
        return self.evaluate(name, *self._with_base(args, base))

    def _with_base(self, args, base):
        """``args`` and, on a platform model, its ``base`` (the fixed floor's by default)."""
        if not self.platform:
            if base is not None:
                raise ValueError("this model was built without a platform; "
                                 "use build_model(robot, platform=True)")
            return args
        if base is None:
            base = fixed_base(self.robot.gravity)
        return args + (base,)

    def mass_matrix(self, q) -> np.ndarray:
        """Link-side inertia matrix ``H(q)``, (n, n) [kg m^2]."""
        return self.evaluate("mass_matrix", q)

    def bias(self, q, dq, *, base=None) -> np.ndarray:
        """Centrifugal, Coriolis and gravity torques ``h(q, dq)``, (n,) [N m] (on a
        platform model, for the platform's ``base`` (12,), at rest by default)."""
        return self.evaluate("bias", *self._with_base((q, dq), base))

    def load_torque(self, q, dq, ddq, F=None, *, base=None) -> np.ndarray:
        """Load (reduced) torque ``P = H ddq + h (+ J^T F)``, (n,) [N m] (RNEA)."""
        return self._with_force("load_torque", (q, dq, ddq), F, base)

    def ground_wrench(self, q, dq, ddq, F=None, *, base=None) -> np.ndarray:
        """Wrench the robot exerts on the platform, (6,): force [N] and moment about
        the ground origin [N m], ground (platform) frame."""
        return self._with_force("ground_wrench", (q, dq, ddq), F, base)

    def zmp(self, q, dq, ddq, F=None, *, base=None) -> np.ndarray:
        """Zero-Moment Point (2,) [m] on the sole plane, from the ground wrench
        (relative to the platform on a platform model)."""
        return self._with_force("zmp", (q, dq, ddq), F, base)

    def zmp_from_masses(self, q, dq, ddq) -> np.ndarray:
        """ZMP (2,) from the motion of all link masses (Vukobratović–Borovac), on the
        floor at rest (a platform model refuses: the masses' route knows no platform)."""
        self._at_rest_only("zmp_from_masses")
        return self.evaluate("zmp_masses", q, dq, ddq)

    def wrench_from_masses(self, q, dq, ddq) -> np.ndarray:
        """Platform wrench (6,) from the link masses' momentum rates (no F), on the floor
        at rest (a platform model refuses)."""
        self._at_rest_only("wrench_from_masses")
        return self.evaluate("wrench_masses", q, dq, ddq)

    def _at_rest_only(self, name: str) -> None:
        if self.robot.support_joints:
            raise ValueError(f"{name} is the floor at rest's: a model on an elastic platform "
                             "has the robot's wrench on the deck (ground_wrench)")
        if self.platform:
            raise ValueError(f"{name} is the floor at rest's: on a platform model use "
                             "ground_wrench(..., base=...) or a model without platform=True")

    def frame(self, q, name: str) -> np.ndarray:
        """World pose (4, 4) of joint ``name``'s link frame ``T_i``."""
        k = self.frame_names.index(name)
        R, p = self.evaluate("frames", q)[2 * k:2 * k + 2]
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = np.ravel(p)
        return T

    def point(self, q, name: str) -> np.ndarray:
        """World position (3,) [m] of the named point ((N, 3) for (N, n) ``q``)."""
        return self.evaluate("points", q)[..., self.point_names.index(name)]

    def points(self, q) -> np.ndarray:
        """World positions (3, n_points) of all named points."""
        return self.evaluate("points", q)

    def com(self, q) -> np.ndarray:
        """Centre of mass (3,) [m]."""
        return self.evaluate("com", q)

    def jacobian(self, q, name: str) -> np.ndarray:
        """Geometric Jacobian (6, n) of a named point or joint frame origin:
        rows ``[linear; angular]`` in the ground frame."""
        return self.evaluate(f"jacobian:{name}", q)

    def state_derivative(self, x, u, F=None, *, base=None) -> np.ndarray:
        """``dx/dt`` (nx,) of the full elastic dynamics (eqs. 14–17); batched over
        leading rows when ``x`` is (N, nx)."""
        return self._with_force("state_derivative", (x, u), F, base)

    def post_expression(self, x, u, F, p, base=None):
        """``ddq, P, wrench`` as casadi expressions of the state ``x`` (nx,), the input
        ``u`` (nu,), the force-point wrench ``F`` (6,; ignored without a force point),
        the platform's ``base`` (12,; ignored without a platform) and the parameters
        ``p`` (np,): the accelerations of the forward dynamics, the load torques and the
        wrench on the ground (moments about the origin). The closed loop's outputs at a
        sample and the ZMP a law measures."""
        n = self.n
        f = self.parametric["state_derivative"]
        env = ([F] if self.force_point is not None else []) + ([base] if self.platform else [])
        ddq = f(x, u, *env, p)[n:2 * n]
        P, w = self.casadi["load_and_wrench"](x[:n], x[n:2 * n], ddq, *env)
        return ddq, P, w

    def energy(self, x) -> tuple[float, float]:
        """Kinetic (links + rotors) and potential (gravity + springs) energy [J]."""
        return self.evaluate("energy", x)

    def spring_torque(self, q, dq, theta, dtheta) -> np.ndarray:
        """``C xi + Bxi dxi`` over ``joint_names`` (0 on AR rows)."""
        xi = self.deflection(q, theta)
        dxi = np.array(dq, dtype=float)
        dxi[..., self.index_AR] = 0.0
        dxi[..., self.index_AE] -= np.asarray(dtheta, float)
        return self.stiffness * xi + self.damping * dxi

    def static_state(self, q, *, tol: float = 1e-12, max_iter: int = 50,
                     base=None) -> np.ndarray:
        """The static equilibrium state ``x`` (dq = 0, dtheta = 0) whose link angles equal
        ``q`` on AE/AR joints; LE joints settle where their springs hold the load.

        Motor angles follow from ``C (q - theta) = -P`` on AE joints (``P`` the
        gravity load; on a platform model, the load under its ``base`` (12,), the floor
        at rest by default). Returns ``x`` (nx,).
        """
        q = np.array(q, dtype=float)
        zero = np.zeros(self.n)
        le = self.index_LE
        for _ in range(max_iter):
            if le.size == 0:
                break
            P = self.bias(q, zero, base=base)
            r = P[le] + self.stiffness[le] * (q[le] - self.q_rest[le])
            if np.max(np.abs(r)) < tol * max(1.0, np.max(np.abs(P))):
                break
            Jg = self.evaluate("gravity_jacobian", q)[np.ix_(le, le)] + np.diag(self.stiffness[le])
            q[le] -= np.linalg.solve(Jg, r)
        P = self.bias(q, zero, base=base)
        ae = self.index_AE
        theta = q[ae] + P[ae] / self.stiffness[ae]
        return self.join_state(q, zero, theta, np.zeros(ae.size))

    def to_urdf(self, **kwargs) -> str:
        """URDF of the rigid-body tree (LR joints fixed); see :func:`flexitraj.export.urdf.to_urdf`."""
        from flexitraj.export.urdf import to_urdf
        return to_urdf(self.robot, **kwargs)

    def with_robot(self, robot: Robot) -> "ElasticModel":
        """The model of ``robot``, which must have this model's structure (the same
        :attr:`structure_key`: tree, masses, geometry, joint types; any stiffness,
        damping, rest angle and motor constants): it shares every casadi function and
        binds ``robot``'s :attr:`parameters`, with no symbolic work (about 1 ms instead
        of a build).

        Raises
        ------
        ValueError
            ``robot`` has another structure.
        """
        if structure_key(robot, self.force_point) + (":platform" if self.platform else "") \
                != self.structure_key:
            raise ValueError(f"robot {robot.name!r} does not have the structure of this model "
                             "(tree, masses, geometry or joint types differ): build_model it")
        return self._rebind(robot)

    def _rebind(self, robot: Robot) -> "ElasticModel":
        """:meth:`with_robot` for a robot whose structure key the caller checked."""
        return ElasticModel(robot, self._rigid, self.structure, self.force_point, 0.0,
                            parametric=self.parametric, key=self.structure_key,
                            platform=self.platform)

    def __repr__(self) -> str:
        s = self.structure
        return (f"ElasticModel({self.robot.name!r}: n={s.n} (AE {s.eo}, LE {s.ne}, AR {s.nr}; "
                f"LR {s.nc} locked), nx={s.nx}, nu={s.nu})")


def build_model(robot: Robot, *, force_point: str | None = None, reduce: bool = True,
                platform: bool = False) -> ElasticModel:
    """Generate the symbolic elastic model of ``robot`` for its joint types.

    Parameters
    ----------
    robot : Robot
        A validated description (``problem.robot``).
    force_point : str, optional
        Named point (or joint frame) where an environment wrench ``F`` (6,) acts;
        when given, the load/wrench/dynamics functions take ``F`` as an extra input.
    platform : bool
        The ground frame moves (a platform, :mod:`flexitraj.model.platform`): the bias,
        load, wrench, ZMP and forward-dynamics functions take its ``base`` (12,) as an
        input after ``F`` (``bias(q, dq, base)``, ``state_derivative(x, u[, F], base,
        p)``); the wrench and the ZMP are then relative to the platform. The fixed
        floor's functions are those of ``platform=False``, unchanged.
    reduce : bool
        Recursions over the reduced tree (:func:`flexitraj.model.algorithms.rigid_bodies`) or every
        body (``False``: the same dynamics to round-off, for checks).

    Returns
    -------
    ElasticModel
    """
    t0 = time.perf_counter()
    support = robot.support_joints
    core = robot.without_support()       # the robot's tree; an elastic deck moves its ground
    if support:
        if platform:
            raise ValueError("an elastic platform's model takes no base input (platform=True)")
        if robot.joints[len(core.joints):] != support:
            raise ValueError("an elastic platform's joints must follow every joint of the robot")
    tree = Tree.of(core)
    types_all = [j.type for j in robot.joints]
    names = tuple(j.name for j in robot.joints if j.type != "LR")
    types = tuple(j.type for j in robot.joints if j.type != "LR")
    motors = tuple(j.name for j in robot.joints if j.type in ("AE", "AR"))
    structure = ModelStructure(
        joint_names=names, motor_names=motors, types=types,
        locked=tuple(j.name for j in robot.joints if j.type == "LR"),
        ne=types_all.count("LE"), eo=types_all.count("AE"),
        nr=types_all.count("AR"), nc=types_all.count("LR"))
    n = structure.n
    q = ca.SX.sym("q", n)
    dq = ca.SX.sym("dq", n)
    ddq = ca.SX.sym("ddq", n)
    nc_ = sum(1 for j in core.joints if j.type != "LR")      # the robot's coordinates
    qc, dqc, ddqc = q[:nc_], dq[:nc_], ddq[:nc_]
    bodies = rigid_bodies(core, tree, reduce=reduce)
    X = joint_transforms(bodies, qc)
    B, T = body_frames(core, tree, qc)
    # an elastic deck's joints are not in the tree: their frames are the deck's, P
    T = T + [(ca.DM.eye(3), ca.DM.zeros(3))] * len(support)

    # named points & frames
    pts, pt_joint = [], []
    for p in robot.points:
        k = -1 if p.joint == "ground" else [j.name for j in core.joints].index(p.joint)
        if k < 0:
            pts.append(ca.DM(p.xyz))
        else:
            R, o = T[k]
            pts.append(o + R @ ca.DM(p.xyz))
        pt_joint.append(k)
    fns: dict[str, ca.Function] = {}
    frames_out = []
    for k in range(len(robot.joints)):
        frames_out += [T[k][0], T[k][1]]
    fns["frames"] = ca.Function("frames", [q], frames_out, ["q"],
                                [f"{a}_{j.name}" for j in robot.joints for a in ("R", "p")])
    P_all = ca.horzcat(*pts) if pts else ca.SX.zeros(3, 0)
    fns["points"] = ca.Function("points", [q], [P_all], ["q"], ["points"])
    m_tot = robot.total_mass
    coms = []
    for k, j in enumerate(core.joints):
        R, o = T[k]
        coms.append(o + R @ ca.DM(j.com))
    com = sum((j.mass * c for j, c in zip(core.joints, coms)), ca.SX.zeros(3)) / m_tot
    fns["com"] = ca.Function("com", [q], [com], ["q"], ["com"])
    for p, k, pw in zip(robot.points, pt_joint, pts):
        fns[f"jacobian:{p.name}"] = ca.Function(
            f"jacobian_{p.name}", [q], [point_jacobian(core, tree, B, k, pw, n)], ["q"], ["J"])
    for k, j in enumerate(robot.joints):
        if f"jacobian:{j.name}" not in fns:
            J = (point_jacobian(core, tree, B, k, T[k][1], n) if not j.support
                 else ca.SX.zeros(6, n))          # the deck's frame, relative to the deck
            fns[f"jacobian:{j.name}"] = ca.Function(f"jacobian_{j.name}", [q], [J], ["q"], ["J"])

    # external wrench
    F = ca.SX.sym("F", 6) if force_point is not None else None
    fext = fext_ground = None
    if F is not None:
        if force_point in [p.name for p in robot.points]:
            i = [p.name for p in robot.points].index(force_point)
            kf, pf = pt_joint[i], pts[i]
        else:
            if force_point not in [j.name for j in core.joints]:
                raise ValueError(f"force point {force_point!r}: not a point or a joint of the "
                                 "robot (an elastic platform's deck takes no push)")
            kf = [j.name for j in core.joints].index(force_point)
            pf = T[kf][1]
        fext, fext_ground = push_on_bodies(bodies, B, kf, pf, F)
    base = ca.SX.sym("base", 12) if platform else None
    bin_, bnames = ([base], ["base"]) if platform else ([], [])
    fin = ([F] if F is not None else []) + bin_
    fnames = (["F"] if F is not None else []) + bnames

    if support:           # the deck's motion is the robot's base; its load, the deck's
        deck = Deck(robot, q[nc_:], dq[nc_:], ddq[nc_:])
        tau, wrench = deck.loads(bodies, X, qc, dqc, ddqc, fext, fext_ground)
        H = ca.jacobian(tau, ddq)
        # the bias (and the gravity load below): no acceleration, no push
        rest = ca.vertcat(ddq, F) if F is not None else ddq
        h_tau = ca.substitute(tau, rest, ca.SX.zeros(rest.shape[0]))
    else:
        tau, f_root = rnea(robot, bodies, X, q, dq, ddq, fext, fext_ground, base=base)
        wrench = _wrench_on_platform(f_root)
        H = crba(robot, bodies, X)
        h_tau, _ = rnea(robot, bodies, X, q, dq, ca.SX.zeros(n), base=base)
    fns["mass_matrix"] = ca.Function("mass_matrix", [q], [H], ["q"], ["H"])
    fns["bias"] = ca.Function("bias", [q, dq] + bin_, [h_tau], ["q", "dq"] + bnames, ["h"])
    fns["load_torque"] = ca.Function("load_torque", [q, dq, ddq] + fin, [tau],
                                     ["q", "dq", "ddq"] + fnames, ["P"])
    fns["ground_wrench"] = ca.Function("ground_wrench", [q, dq, ddq] + fin, [wrench],
                                       ["q", "dq", "ddq"] + fnames, ["wrench"])
    fns["zmp"] = ca.Function("zmp", [q, dq, ddq] + fin, [zmp_from_wrench(wrench)],
                             ["q", "dq", "ddq"] + fnames, ["zmp"])
    fns["load_and_wrench"] = ca.Function("load_and_wrench", [q, dq, ddq] + fin, [tau, wrench],
                                         ["q", "dq", "ddq"] + fnames, ["P", "wrench"])
    g_tau = (ca.substitute(h_tau, dq, ca.SX.zeros(n)) if support else
             rnea(robot, bodies, X, q, ca.SX.zeros(n), ca.SX.zeros(n))[0])
    fns["gravity_jacobian"] = ca.Function("gravity_jacobian", [q], [ca.jacobian(g_tau, q)],
                                          ["q"], ["dg"])

    # ZMP from mass motion (independent route: AD of the CoM kinematics)
    g = ca.DM(robot.gravity)
    Fm = ca.SX.zeros(3)
    Mm = ca.SX.zeros(3)
    for k, j in enumerate(core.joints):
        if j.mass == 0.0:
            continue
        c = coms[k]
        vc = ca.jtimes(c, q, dq)
        ac = ca.jtimes(vc, q, dq) + ca.jtimes(vc, dq, ddq)
        Rk = T[k][0]
        # angular velocity from dR/dt R^T
        dR = ca.reshape(ca.jtimes(ca.reshape(Rk, 9, 1), q, dq), 3, 3)
        W = dR @ Rk.T
        w = ca.vertcat(W[2, 1], W[0, 2], W[1, 0])
        dw = ca.jtimes(w, q, dq) + ca.jtimes(w, dq, ddq)
        Iw = Rk @ ca.DM(j.inertia) @ Rk.T
        Ldot = Iw @ dw + ca.cross(w, Iw @ w)
        fi = j.mass * (g - ac)
        Fm = Fm + fi
        Mm = Mm + ca.cross(c, fi) - Ldot
    wm = ca.vertcat(Fm, Mm)
    fns["wrench_masses"] = ca.Function("wrench_masses", [q, dq, ddq], [wm],
                                       ["q", "dq", "ddq"], ["wrench"])
    fns["zmp_masses"] = ca.Function("zmp_masses", [q, dq, ddq], [zmp_from_wrench(wm)],
                                    ["q", "dq", "ddq"], ["zmp"])

    # elastic forward dynamics and energy: the numbers of the springs and motors are the
    # runtime input p (ElasticModel.parameters), so that one compiled function serves
    # every stiffness, damping, rest angle and motor constant
    ne_ = structure.eo
    nu = structure.nu
    p = ca.SX.sym("p", 3 * n + 3 * nu)
    Cp, Bxp, qr = p[0:n], p[n:2 * n], p[2 * n:3 * n]
    Ip, Bp, Sp = p[3 * n:3 * n + nu], p[3 * n + nu:3 * n + 2 * nu], p[3 * n + 2 * nu:]
    th = ca.SX.sym("theta", ne_)
    dth = ca.SX.sym("dtheta", ne_)
    u = ca.SX.sym("u", nu)
    x = ca.vertcat(q, dq, th, dth)
    tau_j = [None] * n
    arm = [0.0] * n
    ddth = [None] * ne_
    ae_i = 0
    mot = {nm: i for i, nm in enumerate(motors)}
    for i, ty in enumerate(types):
        if ty == "LE":
            tau_j[i] = -(Cp[i] * (q[i] - qr[i]) + Bxp[i] * dq[i])
        elif ty == "AE":
            k = mot[names[i]]
            spring = Cp[i] * (q[i] - th[ae_i]) + Bxp[i] * (dq[i] - dth[ae_i])
            tau_j[i] = -spring
            ddth[ae_i] = (u[k] - Bp[k] * dth[ae_i] + Sp[k] * spring) / Ip[k]
            ae_i += 1
        else:  # AR
            k = mot[names[i]]
            tau_j[i] = (u[k] - Bp[k] * dq[i]) / Sp[k]
            arm[i] = Ip[k] / Sp[k]
    if support:
        ddq_fd = deck.forward(bodies, X, qc, dqc, ca.vertcat(*tau_j), arm, fext, fext_ground)
    else:
        ddq_fd = aba(robot, bodies, X, q, dq, ca.vertcat(*tau_j), arm, fext, base=base)
    dx = ca.vertcat(dq, ddq_fd, dth, ca.vertcat(*ddth) if ne_ else ca.SX.zeros(0))
    par: dict[str, ca.Function] = {}
    par["state_derivative"] = ca.Function("state_derivative_p", [x, u] + fin + [p], [dx],
                                          ["x", "u"] + fnames + ["p"], ["dx"])

    # energy (for conservation checks)
    kin = 0.5 * ca.dot(dq, H @ dq)
    if support:           # gravity in the world: the links and the deck where it stands
        pot = deck.potential(core, coms)
    else:
        pot = -sum((j.mass * ca.dot(g, c) for j, c in zip(robot.joints, coms)), ca.SX(0))
    ae_i = 0
    for i, ty in enumerate(types):
        if ty == "LE":
            pot += 0.5 * Cp[i] * (q[i] - qr[i]) ** 2
        elif ty == "AE":
            k = mot[names[i]]
            pot += 0.5 * Cp[i] * (q[i] - th[ae_i]) ** 2
            kin += 0.5 * Ip[k] / Sp[k] * dth[ae_i] ** 2
            ae_i += 1
        else:
            k = mot[names[i]]
            kin += 0.5 * Ip[k] / Sp[k] * dq[i] ** 2
    par["energy"] = ca.Function("energy_p", [x, p], [kin, pot], ["x", "p"],
                                ["kinetic", "potential"])
    if support:           # the masses' route knows no moving deck
        del fns["wrench_masses"], fns["zmp_masses"]
    return ElasticModel(robot, fns, structure, force_point, time.perf_counter() - t0,
                        parametric=par, platform=platform,
                        key=structure_key(robot, force_point) + ("" if reduce else ":full")
                        + (":platform" if platform else ""))
