"""Closed-loop simulation of the true elastic plant under the sampled controller.

The plant is the problem's robot with its TRUE parameters (``build_model(problem.robot)``),
the controller that of DESIGN §1 (:mod:`flexitraj.control`): every ``dt`` it reads the
motor angles and velocities and computes ``u = u° + Kp (theta° - theta) + Kv (dtheta° -
dtheta)``, held constant (zero-order hold) until the next sample. The reference
``theta°, dtheta°, u°`` is sampled at the control instants ``t_k = k dt``.
``[control] law`` selects another law (``pd+torque``, ``tvlqr``, ``pd+zmp``, see
:mod:`flexitraj.control`); each has its own compiled step (the ``pd`` step, its library
and its results are unchanged), whose time-varying data (spring-torque references,
tvlqr gains, ZMP references) are per-period inputs of the same ``mapaccum``. With
``initial_state = "equilibrium"`` the laws that are affine in the state (``tvlqr``,
``pd+torque`` with ``Kt != 0``) start from the static equilibrium under themselves,
``pd`` and ``pd+zmp`` from that of ``pd``.

Integration
-----------
Between two samples the plant is integrated by ``substeps`` fixed steps of the classical
Runge–Kutta scheme (RK4), ``u`` held. The springs of the AE joints (``C = 2e4``,
``Bxi = 30``) on light links make the plant stiff: on ``problems/halfstep13.toml`` the
linearization has real eigenvalues down to ``-1.18e4 1/s`` (the swing foot relaxing on
its ankle springs), then ``-2.9e3``, ``-870``, ``-710``, and lightly damped spring modes
up to ``|lambda| = 145 1/s``. RK4 is stable for ``|lambda h| < 2.79`` on the negative
real axis; the number of substeps is chosen from the spectral radius ``rho`` of the
linearization (at the initial state and along the reference) so that ``rho h <=``
:data:`RHO_H` ``= 1.5``: 8 substeps of 125 µs for the seed's robot at 1 ms.
Measured against scipy's Radau (``rtol 1e-10``, ``atol 1e-12``, restarted at every
sample with the held ``u``) over the first 0.1 s of the synthesized half step, the worst
component (always the swing foot's ``dq``) is off by 4.8e-7 rad/s with 8 substeps
(angles: 2e-10 rad); 6 substeps: 1.7e-6; 12: 8.6e-8; 5 (``rho h = 2.4``, still stable):
2.2e-5; 4 (``rho h = 2.95``) diverge. Steps of the input (the ZOH itself, or a push)
excite the stiff modes: a 36 N push gives 5e-6 rad/s at 8 substeps, 1e-6 needs 16.
An implicit scheme (Radau IIA or implicit midpoint by a casadi rootfinder, or cvodes)
would lift the stability bound, but every step needs the 32×32 Jacobian (about 18
evaluations of the dynamics' cost by casadi's AD) and a factorization, and the 1e-6
accuracy wanted here keeps the steps small anyway for the 145 1/s spring modes: RK4 at
32 evaluations per millisecond was the cheapest accurate choice.

The whole stepping loop runs in compiled code: one casadi Function for a control period
(the controller, then the RK4 substeps, each calling the model's ``state_derivative``)
is generated as C, compiled once with the system C compiler and cached on disk (keyed by
a hash of the generated source, so a second run of the same configuration starts at
once), then ``Function.mapaccum`` runs it over all control periods. Without a C
compiler the same Function runs in casadi's virtual machine (about 30× slower; a warning
says so).

External push
-------------
:class:`Push` is the wrench the ENVIRONMENT applies to the robot at a named point.
The model's ``F`` input is the wrench the robot exerts on the environment, so the plant
is built with ``force_point=push.point`` and fed ``F = -push.wrench`` while the push is
on. Inside a control period the push is applied per substep, weighted by the fraction
of the substep it covers (exact when ``start`` and ``stop`` lie on the substep grid).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .caches import LRUCache
from .compiled import FAST_FLAGS, compile_functions
from .control import (Controller, motor_state, sampling_margin, spring_torque, stance_ankles,
                      torque_sampling_margin, zmp_gain_matrix)
from .description import Problem
from .analysis import outside_foot
from .dynamics import ElasticModel, build_model, zmp_from_wrench
from .errors import ProblemError, SolverError

#: Substeps are chosen so that ``rho * h <= RHO_H``. RK4 is stable up to 2.79 on the
#: negative real axis; 1.5 is for accuracy (see the module docstring).
RHO_H = 1.5
#: the control laws (``[control] law``), see :mod:`flexitraj.control`
LAWS = ("pd", "pd+torque", "tvlqr", "pd+zmp")
#: Divergence thresholds: |angle| [rad] and |velocity| [rad/s].
MAX_ANGLE = 10.0
MAX_VELOCITY = 1.0e3
#: The plants :func:`simulate` can run (``plant=``).
PLANTS = ("flexitraj", "mujoco", "mujoco-floor")
#: C compiler flags for the generated closed-loop code (the first set that compiles is
#: used; ``-march=native`` gained about 10 %, and the cache key names the CPU).


# ----------------------------------------------------------------------------- data
@dataclass(frozen=True)
class Push:
    """An external push: the wrench the environment applies to the robot.

    Attributes
    ----------
    point : str
        Named point (``[[robot.points]]``) or joint frame where it acts.
    wrench : ndarray, shape (6,)
        Force [N] and moment [N m], ground frame, moment about the point.
    start, stop : float
        The push is on for ``start <= t < stop`` [s].
    """

    point: str
    wrench: np.ndarray
    start: float
    stop: float

    def __post_init__(self):
        w = np.array(self.wrench, dtype=float).ravel()
        if w.shape != (6,) or not np.all(np.isfinite(w)):
            raise ValueError(f"Push.wrench: expected 6 finite numbers (force, moment), "
                             f"got {self.wrench!r}")
        w.setflags(write=False)
        object.__setattr__(self, "wrench", w)
        if not (np.isfinite(self.start) and np.isfinite(self.stop) and self.stop >= self.start):
            raise ValueError(f"Push: expected finite start <= stop, got {self.start!r}, {self.stop!r}")
        object.__setattr__(self, "start", float(self.start))
        object.__setattr__(self, "stop", float(self.stop))

    def active(self, t) -> np.ndarray:
        """Whether the push is on at times ``t`` (right-continuous)."""
        t = np.asarray(t, float)
        return (t >= self.start) & (t < self.stop)

    def coverage(self, a, b) -> np.ndarray:
        """Fraction of each interval ``[a, b)`` during which the push is on."""
        a, b = np.asarray(a, float), np.asarray(b, float)
        overlap = np.clip(np.minimum(b, self.stop) - np.maximum(a, self.start), 0.0, None)
        return overlap / (b - a)


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Simulation:
    """Result of :func:`simulate`; arrays are time-first, one row per control instant.

    Attributes
    ----------
    t : (m,) [s]
        Control instants ``t_k = k dt`` (k = 0..K, or up to the last good sample).
    q, dq : (m, n) [rad, rad/s] over ``joint_names``
    theta, dtheta : (m, nu) [rad, rad/s] motor angles over ``motor_names`` (theta = q on AR)
    xi : (m, n) [rad] deflection (``q - theta`` AE, ``q - q_rest`` LE, 0 AR)
    u : (m, nu) [V] the input applied from ``t_k`` to ``t_{k+1}`` (at the last sample:
        what the controller would output)
    load : (m, n) [N m] load torque ``P = H ddq + h (+ J^T F)`` at ``t_k`` under ``u_k``
    wrench : (m, 6) [N, N m] on the platform (force, moment about the ground origin)
    zmp : (m, 2) [m]
    x : (m, nx) the full plant state ``(q, dq, theta_AE, dtheta_AE)``
    q_ref, theta_ref, dtheta_ref, u_ref, zmp_ref : the reference at the same instants
    success : bool
        False when the simulation diverged.
    status : {"ok", "diverged"}
    message : str
    t_fail : float or None
        First control instant with a NaN, ``|q| > 10 rad`` or ``|dq| > 1e3 rad/s``.
    zmp_exit_time : float or None
        First instant at which the ZMP is outside ``problem.robot.foot``.
    fraction_outside : float
        Fraction of the time with the ZMP outside the foot (time-weighted, the one
        definition: :func:`flexitraj.analysis.outside_foot`).
    joint_names, motor_names : tuple of str
    kind : str
        The reference's kind ("rigid" / "elastic").
    dt : float
    substeps : int
        RK4 substeps per control period.
    spectral_radius : float
        ``rho`` [1/s] of the plant's linearization used to choose ``substeps``
        (NaN when ``substeps`` was given).
    initial_state : str
        "equilibrium", "reference" or "given".
    push : Push or None
    wall_time : float [s]
        Whole :func:`simulate` call; ``timings`` splits it.
    plant : {"flexitraj", "mujoco", "mujoco-floor"}
        The plant that produced the run (:mod:`flexitraj.mujoco_plant`; floor runs are a
        :class:`~flexitraj.mujoco_plant.FloorSimulation` with ``cop``, ``foot_tilt``,
        ``foot_slip``, ``liftoff_time``, ``fell``).
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    xi: np.ndarray
    u: np.ndarray
    load: np.ndarray
    wrench: np.ndarray
    zmp: np.ndarray
    x: np.ndarray
    q_ref: np.ndarray
    theta_ref: np.ndarray
    dtheta_ref: np.ndarray
    u_ref: np.ndarray
    zmp_ref: np.ndarray
    success: bool
    status: str
    message: str
    t_fail: float | None
    zmp_exit_time: float | None
    fraction_outside: float
    joint_names: tuple
    motor_names: tuple
    kind: str
    dt: float
    substeps: int
    spectral_radius: float
    initial_state: str
    push: Push | None
    wall_time: float
    timings: dict = field(default_factory=dict)
    plant: str = "flexitraj"

    def __repr__(self) -> str:
        return (f"Simulation({self.kind} reference, {self.status}, {len(self.t)} samples, "
                f"t = 0..{self.t[-1] if len(self.t) else float('nan'):.4g} s, "
                f"zmp_exit_time={self.zmp_exit_time}, wall_time={self.wall_time:.3g} s)")


class ClosedLoop:
    """The compiled closed-loop step of one plant model and one substep count.

    ``step(x, theta_ref, dtheta_ref, u_ref, kp, kv, F, act) -> (x_next, u)``: the
    controller at the sample, then ``substeps`` RK4 steps of the plant with ``u`` held
    (and the environment wrench ``F`` weighted per substep by ``act`` (substeps,)).
    ``post(x, u, F) -> (ddq, P, wrench)``: accelerations and loads at a sample.
    """

    def __init__(self, model: ElasticModel, dt: float, substeps: int, *, compile: bool = True,
                 law: str = "pd"):
        if law not in LAWS:
            raise ValueError(f"law: expected one of {', '.join(LAWS)}, got {law!r}")
        self.model = model
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.law = law
        self.build_time = 0.0
        self.compiled = False
        t0 = time.perf_counter()
        step, post = self._symbolic()
        if law != "pd":
            step = self._law_step()
        funcs = None
        if compile:
            stem = f"flexitraj_closed_loop_{model.robot.name}"
            if law != "pd":       # pd keeps its library (and its cache entry) as it was
                stem += "_" + law.replace("+", "_")
            funcs = compile_functions([step, post], stem, flags=FAST_FLAGS, folder="simulate")
        if funcs is not None:
            self.step, self.post = funcs[step.name()], funcs[post.name()]
            self.compiled = True
        else:
            self.step, self.post = step.expand(), post.expand()
        self.build_time = time.perf_counter() - t0
        self._acc: dict[int, ca.Function] = {}
        self._post_map: dict[int, ca.Function] = {}

    def _symbolic(self):
        m = self.model
        f = m.casadi["state_derivative"]
        has_F = m.force_point is not None
        nx, nu, ns = m.nx, m.nu, self.substeps
        h = self.dt / ns
        x = ca.MX.sym("x", nx)
        u = ca.MX.sym("u", nu)
        F = ca.MX.sym("F", 6)

        def rhs(xx, uu, FF):
            return f(xx, uu, FF) if has_F else f(xx, uu)

        k1 = rhs(x, u, F)
        k2 = rhs(x + (h / 2) * k1, u, F)
        k3 = rhs(x + (h / 2) * k2, u, F)
        k4 = rhs(x + h * k3, u, F)
        rk4 = ca.Function("flexitraj_rk4", [x, u, F], [x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)])
        thr, dthr, ur = (ca.MX.sym(s, nu) for s in ("theta_ref", "dtheta_ref", "u_ref"))
        kp, kv = ca.MX.sym("kp", nu), ca.MX.sym("kv", nu)
        act = ca.MX.sym("act", ns)
        th, dth = motor_state(m, x)
        uc = Controller.expression(ur, thr, dthr, th, dth, kp, kv)
        xn = x
        for j in range(ns):
            xn = rk4(xn, uc, act[j] * F)
        step = ca.Function("flexitraj_cl_step", [x, thr, dthr, ur, kp, kv, F, act], [xn, uc],
                           ["x", "theta_ref", "dtheta_ref", "u_ref", "kp", "kv", "F", "act"],
                           ["x_next", "u"])
        n = m.n
        dx = rhs(x, u, F)
        ddq = dx[n:2 * n]
        lw = m.casadi["load_and_wrench"]
        P, w = lw(x[:n], x[n:2 * n], ddq, F) if has_F else lw(x[:n], x[n:2 * n], ddq)
        post = ca.Function("flexitraj_cl_post", [x, u, F], [ddq, P, w],
                           ["x", "u", "F"], ["ddq", "P", "wrench"])
        return step, post

    def _law_step(self) -> ca.Function:
        """The step of a law other than ``pd``: inputs those of the ``pd`` step (the
        first one, the accumulated state, augmented by the held input for ``pd+zmp``),
        then the law's data (see :meth:`run`); outputs ``x_next, u``."""
        m = self.model
        nx, nu, n, ns = m.nx, m.nu, m.n, self.substeps
        f = m.casadi["state_derivative"]
        has_F = m.force_point is not None
        h = self.dt / ns

        def rhs(xx, uu, FF):
            return f(xx, uu, FF) if has_F else f(xx, uu)

        x = ca.MX.sym("x", nx)
        u = ca.MX.sym("u", nu)
        F = ca.MX.sym("F", 6)
        k1 = rhs(x, u, F)
        k2 = rhs(x + (h / 2) * k1, u, F)
        k3 = rhs(x + (h / 2) * k2, u, F)
        k4 = rhs(x + h * k3, u, F)
        rk4 = ca.Function("flexitraj_rk4", [x, u, F], [x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)])
        thr, dthr, ur = (ca.MX.sym(nm, nu) for nm in ("theta_ref", "dtheta_ref", "u_ref"))
        kp, kv = ca.MX.sym("kp", nu), ca.MX.sym("kv", nu)
        act = ca.MX.sym("act", ns)
        head = [thr, dthr, ur, kp, kv, F, act]
        head_names = ["theta_ref", "dtheta_ref", "u_ref", "kp", "kv", "F", "act"]
        if self.law == "pd+zmp":
            z = ca.MX.sym("z", nx + nu)
            x, u_prev = z[:nx], z[nx:]
        else:
            z = ca.MX.sym("x", nx)
            x = z
        th, dth = motor_state(m, x)
        if self.law == "pd+torque":
            tau_ref, kt = ca.MX.sym("tau_ref", nu), ca.MX.sym("kt", nu)
            u_pd = Controller.expression(ur, thr, dthr, th, dth, kp, kv)
            uc = Controller.torque_expression(u_pd, tau_ref, spring_torque(m, x), kt)
            extra, extra_names = [tau_ref, kt], ["tau_ref", "kt"]
        elif self.law == "tvlqr":
            x_ref, Kf = ca.MX.sym("x_ref", nx), ca.MX.sym("K", nu * nx)
            uc = Controller.lqr_expression(ur, x_ref, x, ca.reshape(Kf, nu, nx))
            extra, extra_names = [x_ref, Kf], ["x_ref", "K"]
        else:                                                  # pd+zmp
            zmp_ref, Gf = ca.MX.sym("zmp_ref", 2), ca.MX.sym("G", nu * 2)
            Fm = act[0] * F
            dx = rhs(x, u_prev, Fm)
            lw = m.casadi["load_and_wrench"]
            _, w = lw(x[:n], x[n:2 * n], dx[n:2 * n], Fm) if has_F else \
                lw(x[:n], x[n:2 * n], dx[n:2 * n])
            zmp = ca.vertcat(-w[4] / w[2], w[3] / w[2])
            thr_c = thr + ca.mtimes(ca.reshape(Gf, nu, 2), zmp - zmp_ref)
            uc = Controller.expression(ur, thr_c, dthr, th, dth, kp, kv)
            extra, extra_names = [zmp_ref, Gf], ["zmp_ref", "G"]
        xn = x
        for j in range(ns):
            xn = rk4(xn, uc, act[j] * F)
        if self.law == "pd+zmp":
            xn = ca.vertcat(xn, uc)
        name = "flexitraj_cl_step_" + self.law.replace("+", "_")
        return ca.Function(name, [z, *head, *extra], [xn, uc],
                           ["x", *head_names, *extra_names], ["x_next", "u"])

    def run(self, x0, theta_ref, dtheta_ref, u_ref, kp, kv, F=None, act=None, *, law_data=None):
        """Run ``K = len(theta_ref)`` control periods from ``x0``.

        ``theta_ref, dtheta_ref, u_ref``: (K, nu) at ``t_0 .. t_{K-1}``; ``kp, kv``:
        (nu,); ``F``: (K, 6) robot-on-environment wrench per period (or None);
        ``act``: (K, substeps) its weight per substep. Returns ``x`` (K+1, nx) at
        ``t_0 .. t_K`` and ``u`` (K, nu) held over each period.

        ``law_data`` (dict) carries the per-period data of the laws other than ``pd``:
        ``pd+torque``: ``tau_ref`` (K, nu) [N m], ``kt`` (nu,) [V/(N m)];
        ``tvlqr``: ``x_ref`` (K, nx), ``K`` (K, nu, nx);
        ``pd+zmp``: ``zmp_ref`` (K, 2) [m], ``G`` (nu, 2) [rad/m], ``u_prev`` (nu,) [V]
        (the input held before ``t_0``, for the first ZMP reading).
        """
        K = int(np.shape(theta_ref)[0])
        if K == 0:
            return np.asarray(x0, float)[None, :], np.zeros((0, self.model.nu))
        if K not in self._acc:
            self._acc[K] = self.step.mapaccum("flexitraj_cl_run", K)
        if F is None:
            F = np.zeros((K, 6))
            act = np.zeros((K, self.substeps))
        if self.law == "pd":
            X, U = self._acc[K](np.asarray(x0, float), np.asarray(theta_ref, float).T,
                                np.asarray(dtheta_ref, float).T, np.asarray(u_ref, float).T,
                                np.asarray(kp, float), np.asarray(kv, float),
                                np.asarray(F, float).T, np.asarray(act, float).T)
            X = np.vstack([np.asarray(x0, float)[None, :], np.array(X).T])
            return X, np.array(U).T
        d = law_data or {}
        z0 = np.asarray(x0, float)
        if self.law == "pd+torque":
            extra = [np.asarray(d["tau_ref"], float).T, np.asarray(d["kt"], float)]
        elif self.law == "tvlqr":
            Kg = np.asarray(d["K"], float)
            # column-major flattening of each (nu, nx) gain, as casadi's reshape reads it
            extra = [np.asarray(d["x_ref"], float).T, Kg.transpose(0, 2, 1).reshape(K, -1).T]
        else:                                                  # pd+zmp
            extra = [np.asarray(d["zmp_ref"], float).T,
                     np.asarray(d["G"], float).T.reshape(-1)]
            z0 = np.r_[z0, np.asarray(d["u_prev"], float)]
        X, U = self._acc[K](z0, np.asarray(theta_ref, float).T,
                            np.asarray(dtheta_ref, float).T, np.asarray(u_ref, float).T,
                            np.asarray(kp, float), np.asarray(kv, float),
                            np.asarray(F, float).T, np.asarray(act, float).T, *extra)
        X = np.vstack([z0[None, :], np.array(X).T])[:, :self.model.nx]
        return X, np.array(U).T

    def evaluate_post(self, X, U, F=None):
        """``ddq, P, wrench`` at each row of ``X`` (m, nx) under ``U`` (m, nu)."""
        N = X.shape[0]
        if N not in self._post_map:
            self._post_map[N] = self.post.map(N, "serial")
        if F is None:
            F = np.zeros((N, 6))
        ddq, P, w = self._post_map[N](X.T, U.T, np.asarray(F, float).T)
        return np.array(ddq).T, np.array(P).T, np.array(w).T


#: compiled closed loops per (model, dt, substeps, law): bounded (flexitraj.caches)
_CLOSED_LOOPS = LRUCache(8)


def closed_loop(model: ElasticModel, dt: float, substeps: int, *, compile: bool = True,
                law: str = "pd") -> ClosedLoop:
    """The (cached) :class:`ClosedLoop` of ``model`` for ``dt``, ``substeps`` and ``law``."""
    key = (id(model), float(dt), int(substeps), bool(compile))
    if law != "pd":
        key = key + (law,)
    hit = _CLOSED_LOOPS.get(key)
    if hit is not None and hit.model is model:
        return hit
    cl = ClosedLoop(model, dt, substeps, compile=compile, law=law)
    _CLOSED_LOOPS[key] = cl
    return cl


# --------------------------------------------------------------- linearization tools
_LIN = LRUCache(8)          # linearizations per model (flexitraj.caches)


def _linearization(model: ElasticModel) -> ca.Function:
    """``(x, u, F) -> (f, df/dx, df/du)`` (SX virtual machine; ~0.4 ms per call)."""
    hit = _LIN.get(id(model))
    if hit is not None and hit[0] is model:
        return hit[1]
    f = model.casadi["state_derivative"]
    x, u, F = ca.SX.sym("x", model.nx), ca.SX.sym("u", model.nu), ca.SX.sym("F", 6)
    dx = f(x, u, F) if model.force_point is not None else f(x, u)
    lin = ca.Function("lin", [x, u, F], [dx, ca.jacobian(dx, x), ca.jacobian(dx, u)])
    _LIN[id(model)] = (model, lin)
    return lin


def spectral_radius(model: ElasticModel, states, inputs, F=None) -> float:
    """Largest ``|lambda|`` [1/s] of ``df/dx`` over the rows of ``states`` (m, nx)
    (inputs (m, nu), held), i.e. of the plant's linearization."""
    lin = _linearization(model)
    states = np.atleast_2d(states)
    inputs = np.atleast_2d(inputs)
    F = np.zeros((states.shape[0], 6)) if F is None else np.atleast_2d(F)
    rho = 0.0
    for x, u, w in zip(states, inputs, F):
        A = np.array(lin(x, u, w)[1])
        if not np.all(np.isfinite(A)):
            continue
        rho = max(rho, float(np.max(np.abs(np.linalg.eigvals(A)))))
    return rho


def choose_substeps(rho: float, dt: float, rho_h: float = RHO_H) -> int:
    """RK4 substeps per control period so that ``rho * dt / substeps <= rho_h``."""
    return max(1, int(np.ceil(rho * dt / rho_h - 1e-9)))


def equilibrium(model: ElasticModel, controller: Controller, u_ref, theta_ref, dtheta_ref=None,
                *, F=None, q_guess=None, tol: float = 1e-10, max_iter: int = 50,
                affine=None) -> np.ndarray:
    """Static equilibrium of the CLOSED loop: the state ``x = (q, 0, theta, 0)`` at which
    the plant, under ``u = u° + Kp (theta° - theta) + Kv (dtheta° - 0)``, has zero
    accelerations (``ddq = 0``, ``ddtheta = 0``): the springs carry the gravity load
    (and the robot-on-environment wrench ``F``), the motors hold them.

    Solved by Newton's method on ``(q, theta_AE)`` from ``q_guess`` (default: the
    reference's motor angles on motor joints, rest angles on LE joints).

    ``affine = (u0, Kx)`` replaces the law by ``u = u0 - Kx x`` (``u0`` (nu,), ``Kx``
    (nu, nx)): the static equilibrium under another law that is affine in the state
    (``tvlqr``, ``pd+torque``).

    Raises
    ------
    SolverError
        Newton did not converge.
    """
    m = model
    n, e, nu = m.n, m.n_theta, m.nu
    u_ref = np.asarray(u_ref, float)
    theta_ref = np.asarray(theta_ref, float)
    dtheta_ref = np.zeros(nu) if dtheta_ref is None else np.asarray(dtheta_ref, float)
    F = np.zeros(6) if F is None else np.asarray(F, float)
    lin = _linearization(m)
    if q_guess is None:
        q = np.array(m.q_rest, dtype=float)
        q[m.index_motor] = theta_ref
    else:
        q = np.array(q_guess, dtype=float)
    theta = theta_ref[m.motor_is_AE].copy()
    # d(theta_motor)/dz, z = (q, theta_AE)
    Tm = np.zeros((nu, n + e))
    ia = 0
    for k, is_ae in enumerate(m.motor_is_AE):
        if is_ae:
            Tm[k, n + ia] = 1.0
            ia += 1
        else:
            Tm[k, m.index_motor[k]] = 1.0
    rows = np.r_[np.arange(n, 2 * n), np.arange(2 * n + e, 2 * n + 2 * e)]
    cols = np.r_[np.arange(n), np.arange(2 * n, 2 * n + e)]
    z = np.r_[q, theta]
    kp, kv = controller.kp, controller.kv
    res_norm = np.inf

    def residual(zz):
        xx = np.zeros(m.nx)
        xx[cols] = zz
        if affine is not None:
            return xx, affine[0] - affine[1] @ xx
        uu = u_ref + kp * (theta_ref - Tm @ zz) + kv * dtheta_ref
        return xx, uu

    for _ in range(max_iter):
        x, u = residual(z)
        dx, A, B = (np.array(v) for v in lin(x, u, F))
        r = dx.ravel()[rows]
        res_norm = float(np.max(np.abs(r)))
        if not np.isfinite(res_norm):
            break
        if res_norm < tol:
            return x
        if affine is not None:
            J = A[np.ix_(rows, cols)] - B[rows] @ np.asarray(affine[1], float)[:, cols]
        else:
            J = A[np.ix_(rows, cols)] - B[rows] @ (kp[:, None] * Tm)
        step = np.linalg.solve(J, r)
        # damped Newton: halve the step until the residual decreases
        lam, improved = 1.0, False
        for _ in range(30):
            rt = np.array(lin(*residual(z - lam * step), F)[0]).ravel()[rows]
            if np.all(np.isfinite(rt)) and np.max(np.abs(rt)) < res_norm:
                improved = True
                break
            lam /= 2
        if not improved:
            if res_norm < 1e2 * tol:     # stagnating at round-off
                return x
            break
        z = z - lam * step
    raise SolverError(f"no static equilibrium of the closed loop found "
                      f"(residual {res_norm:.3g} rad/s² after {max_iter} Newton steps)",
                      status="equilibrium_failed")


# ------------------------------------------------------------------------- simulate
def _reference_at(reference, t: np.ndarray):
    """The reference at ``t``; beyond its duration it is held at its end, at rest."""
    T = float(reference.duration)
    s = reference.sample(np.minimum(t, T))
    beyond = t > T + 1e-12
    dtheta = np.array(s.dtheta, dtype=float)
    if np.any(beyond):
        dtheta[beyond] = 0.0
    return s, dtheta


def _initial_state(model, controller, option, sample0, dtheta_ref0, dtheta0, ddtheta0, F0,
                   affine=None):
    n, e = model.n, model.n_theta
    if isinstance(option, str):
        if option == "equilibrium":
            x = equilibrium(model, controller, sample0.u[0], sample0.theta[0], dtheta_ref0,
                            F=F0, q_guess=None if model.index_LE.size == 0 else sample0.q[0],
                            affine=affine)
            label = "equilibrium"
        elif option == "reference":
            ae = model.motor_is_AE
            x = model.join_state(sample0.q[0], sample0.dq[0], sample0.theta[0][ae],
                                 sample0.dtheta[0][ae])
            label = "reference"
        else:
            raise ValueError(f"initial_state: expected 'equilibrium', 'reference' or a state "
                             f"array, got {option!r}")
    else:
        x = np.array(option, dtype=float).ravel()
        if x.shape != (model.nx,):
            raise ValueError(f"initial_state: expected a state of {model.nx} values "
                             f"(q, dq, theta, dtheta), got shape {np.shape(option)}")
        label = "given"
    x = np.array(x, dtype=float)
    for offset, vec in ((0, dtheta0), (n, ddtheta0)):
        if vec is None:
            continue
        vec = np.asarray(vec, float).ravel()
        if vec.shape != (model.nu,):
            raise ValueError(f"expected {model.nu} values over motor_names, got {vec.shape}")
        ia = 0
        for k, is_ae in enumerate(model.motor_is_AE):
            if is_ae:
                x[2 * n + (0 if offset == 0 else e) + ia] += vec[k]
                ia += 1
            else:
                x[offset + model.index_motor[k]] += vec[k]
    return x, label


def _first_bad(x: np.ndarray, model: ElasticModel) -> int | None:
    n, e = model.n, model.n_theta
    ang = np.abs(np.concatenate([x[:, :n], x[:, 2 * n:2 * n + e]], axis=1))
    vel = np.abs(np.concatenate([x[:, n:2 * n], x[:, 2 * n + e:]], axis=1))
    bad = ~np.all(np.isfinite(x), axis=1) | np.any(ang > MAX_ANGLE, axis=1) | \
        np.any(vel > MAX_VELOCITY, axis=1)
    idx = np.flatnonzero(bad)
    return int(idx[0]) if idx.size else None


def _affine_law(law, d, model, controller, s, dtheta_ref):
    """``(u0, Kx)`` with ``u = u0 - Kx x`` of ``law`` at ``t_0`` (for the equilibrium
    start), or None for ``pd`` and ``pd+zmp`` (started from the ``pd`` equilibrium)."""
    if law == "tvlqr":
        K0 = d["K_all"][0]
        return s.u[0] + K0 @ d["x_ref_all"][0], K0
    if law == "pd+torque" and np.any(d["kt"] != 0):     # Kt = 0: pd, started as pd
        eye = np.eye(model.nx)
        Th, Tdh = (a.T for a in motor_state(model, eye))        # (nu, nx) each
        Ts = spring_torque(model, eye).T
        kp, kv, kt = controller.kp, controller.kv, d["kt"]
        u0 = s.u[0] + kp * s.theta[0] + kv * dtheta_ref[0] + kt * d["tau_ref_all"][0]
        return u0, kp[:, None] * Th + kv[:, None] * Tdh + kt[:, None] * Ts
    return None


def _law_data(law, problem, reference, model, controller, s, dtheta_ref, t, K):
    """The per-period data of ``law`` for :meth:`ClosedLoop.run` (None for ``pd``)."""
    if law == "pd":
        return None
    c = problem.control
    if law == "pd+torque":
        kt = np.zeros(model.nu) if c.kt is None else np.asarray(c.kt, float)
        torque_sampling_margin(model, controller, kt)
        tau_ref = np.zeros((K + 1, model.nu))
        ae = model.motor_is_AE
        tau_ref[:, ae] = -np.asarray(s.load, float)[:, model.index_motor][:, ae]
        return {"tau_ref": tau_ref[:K], "kt": kt, "tau_ref_all": tau_ref}
    if law == "tvlqr":
        from .tvlqr import reference_states, tvlqr
        lq = tvlqr(problem, reference)
        x_ref, _ = reference_states(model, reference, t)
        return {"x_ref": x_ref[:K], "K": lq.gains_at(np.arange(K)), "x_ref_all": x_ref,
                "K_all": lq.gains_at(np.arange(K + 1)), "design": lq}
    # pd+zmp
    joints = tuple(c.zmp_joints) or stance_ankles(model)
    G = zmp_gain_matrix(model, s.q[0], joints, c.zmp_gain, controller.kp)
    return {"zmp_ref": np.asarray(s.zmp, float)[:K], "G": G, "u_prev": None,
            "zmp_ref_all": np.asarray(s.zmp, float), "joints": joints}


def _last_input(law, d, cl, model, controller, s, dtheta_ref, X, U, K, F_K):
    """What ``law`` would output at the last sample ``t_K`` (numpy)."""
    x = X[K]
    th, dth = motor_state(model, x)
    if law == "pd+torque":
        u = controller(s.u[K], s.theta[K], dtheta_ref[K], th, dth)
        return u + d["kt"] * (d["tau_ref_all"][K] - spring_torque(model, x))
    if law == "tvlqr":
        return s.u[K] - d["K_all"][K] @ (x - d["x_ref_all"][K])
    u_prev = U[K - 1] if K > 0 else d["u_prev"]
    _, _, w = cl.evaluate_post(x[None, :], u_prev[None, :], None if F_K is None else F_K[None, :])
    zmp = np.array([-w[0, 4] / w[0, 2], w[0, 3] / w[0, 2]])
    theta_ref = s.theta[K] + d["G"] @ (zmp - d["zmp_ref_all"][K])
    return controller(s.u[K], theta_ref, dtheta_ref[K], th, dth)


def simulate(problem: Problem, reference, *, model: ElasticModel | None = None,
             initial_state=None, dtheta0=None, ddtheta0=None, push: Push | None = None,
             gains=None, duration: float | None = None, substeps: int | None = None,
             compile: bool = True, verbose: bool = False,
             plant: str = "flexitraj") -> Simulation:
    """Simulate the true elastic plant under the sampled controller tracking ``reference``.

    Parameters
    ----------
    problem : Problem
        Its robot (TRUE parameters) is the plant; ``problem.control`` the controller
        (``law``, gains);
        ``problem.simulation`` the defaults of ``initial_state``, ``dtheta0``, ``ddtheta0``.
    reference : Reference
        Anything with ``sample(t)`` (a :class:`~flexitraj.reference.ReferenceSample`),
        ``model`` (same ``joint_names``/``motor_names`` as the plant), ``kind`` and
        ``duration``.
    model : ElasticModel, optional
        The plant, to reuse one: ``build_model(problem.robot)`` (with
        ``force_point=push.point`` when there is a push).
    initial_state : {"equilibrium", "reference"} or ndarray (nx,), optional
        "equilibrium": the static equilibrium of the closed loop at t0 (controller on
        with ``u°(0), theta°(0)``, springs loaded by gravity, at rest);
        "reference": exactly the reference state ``(q°, dq°, theta°_AE, dtheta°_AE)``.
    dtheta0, ddtheta0 : array (nu,), optional
        Added to the motor angles (``theta``; ``q`` on AR) and velocities at t0.
    push : Push, optional
        External wrench applied by the environment.
    gains : (kp, kv), optional
        Override ``problem.control``'s gains (scalars or per motor); ``(0, 0)`` opens
        the loop (then ``u = u°``).
    duration : float, optional
        Default: ``reference.duration``; beyond it the reference is held at its end
        with ``dtheta° = 0``.
    substeps : int, optional
        RK4 substeps per control period; default from the spectral radius (``rho h <= 1.5``).
    compile : bool
        Compile the closed-loop step to C (default); False runs casadi's VM.
    verbose : bool
        Print a summary.
    plant : {"flexitraj", "mujoco", "mujoco-floor"}
        "flexitraj": flexitraj's compiled RK4 plant (this module); "mujoco": the MJCF of
        :func:`flexitraj.mjcf.to_mjcf` in MuJoCo, stance sole welded; "mujoco-floor":
        the stance foot free on a floor (:mod:`flexitraj.mujoco_plant`).

    Returns
    -------
    Simulation
        A diverged run (NaN, ``|q| > 10 rad`` or ``|dq| > 1e3 rad/s``) stops at the last
        good sample with ``success=False``, ``status="diverged"`` and ``t_fail`` set.
    """
    if plant != "flexitraj":
        if plant not in PLANTS:
            raise ValueError(f"plant: expected one of {', '.join(PLANTS)}, got {plant!r}")
        law = getattr(problem.control, "law", "pd")
        if law != "pd":
            raise ProblemError(f"the {plant} plant runs the pd law only, got {law!r} (use "
                               "plant='flexitraj' for the other laws)", file=problem.file,
                               table="control", field="law")
        from .mujoco_plant import simulate_mujoco
        return simulate_mujoco(problem, reference, floor=plant == "mujoco-floor", model=model,
                               initial_state=initial_state, dtheta0=dtheta0, ddtheta0=ddtheta0,
                               push=push, gains=gains, duration=duration, substeps=substeps,
                               verbose=verbose)
    wall0 = time.perf_counter()
    timings = {}
    if model is None:
        model = build_model(problem.robot, force_point=push.point if push is not None else None)
    elif push is not None and model.force_point != push.point:
        raise ValueError(f"the push acts at {push.point!r} but the model was built with "
                         f"force_point={model.force_point!r}; use "
                         f"build_model(problem.robot, force_point={push.point!r})")
    timings["model"] = time.perf_counter() - wall0
    rm = getattr(reference, "model", None)
    if rm is not None and (tuple(rm.joint_names) != tuple(model.joint_names)
                           or tuple(rm.motor_names) != tuple(model.motor_names)):
        raise ValueError("the reference and the plant have different joints: "
                         f"{rm.joint_names} / {model.joint_names}")
    controller = Controller.from_control(problem.control, gains)
    if controller.nu != model.nu:
        raise ValueError(f"the controller has {controller.nu} channels, the plant {model.nu} motors")
    sampling_margin(model, controller)
    opts = problem.simulation
    if initial_state is None:
        initial_state = opts.initial_state
    if dtheta0 is None:
        dtheta0 = opts.dtheta0
    if ddtheta0 is None:
        ddtheta0 = opts.ddtheta0
    dt = controller.dt
    T = float(reference.duration if duration is None else duration)
    K = int(np.floor(T / dt + 1e-9))
    t = np.arange(K + 1) * dt

    t1 = time.perf_counter()
    s, dtheta_ref = _reference_at(reference, t)
    timings["reference"] = time.perf_counter() - t1

    # the environment wrench on the plant's F input (robot on environment = -push)
    F_samples = None
    if push is not None:
        F_samples = -np.outer(push.active(t), push.wrench)
    elif model.force_point is not None:
        F_samples = np.zeros((K + 1, 6))
    F0 = None if F_samples is None else F_samples[0]

    t1 = time.perf_counter()
    law = getattr(problem.control, "law", "pd")
    t1 = time.perf_counter()
    law_data = _law_data(law, problem, reference, model, controller, s, dtheta_ref, t, K)
    if law != "pd":
        timings["law_design"] = time.perf_counter() - t1
    x0, label = _initial_state(model, controller, initial_state, s, dtheta_ref[0], dtheta0,
                               ddtheta0, F0, affine=_affine_law(law, law_data, model,
                                                                controller, s, dtheta_ref))
    if law == "pd+zmp":     # the input that held the robot still before t0
        th0, dth0 = motor_state(model, x0)
        law_data["u_prev"] = controller(s.u[0], s.theta[0], dtheta_ref[0], th0, dth0)
    timings["initial_state"] = time.perf_counter() - t1

    # substeps from the spectral radius at the start and along the reference
    t1 = time.perf_counter()
    if substeps is None:
        ae = model.motor_is_AE
        probe = np.unique(np.linspace(0, K, min(K + 1, 5)).round().astype(int))
        xs = [x0] + [model.join_state(s.q[k], s.dq[k], s.theta[k][ae], s.dtheta[k][ae])
                     for k in probe]
        us = [s.u[0]] + [s.u[k] for k in probe]
        rho = spectral_radius(model, np.array(xs), np.array(us),
                              None if F_samples is None else np.vstack([F0, F_samples[probe]]))
        ns = choose_substeps(rho, dt)
    else:
        ns = int(substeps)
        if ns < 1:
            raise ValueError(f"substeps: expected a positive integer, got {substeps!r}")
        rho = float("nan")
    timings["substeps"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    cl = closed_loop(model, dt, ns, compile=compile, law=law)
    timings["build"] = time.perf_counter() - t1

    if push is not None:
        Fk = np.tile(-push.wrench, (K, 1))
        a = t[:K, None] + dt * np.arange(ns)[None, :] / ns
        act = push.coverage(a, a + dt / ns)
    else:
        Fk, act = None, None
    t1 = time.perf_counter()
    X, U = cl.run(x0, s.theta[:K], dtheta_ref[:K], s.u[:K], controller.kp, controller.kv,
                  Fk, act, law_data=law_data)
    timings["integrate"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    kb = _first_bad(X, model)
    if kb is None:
        m_good = K + 1
        status, success, t_fail = "ok", True, None
        message = f"simulated {T:.4g} s in {K} control periods of {dt * 1e3:.4g} ms"
        if law != "pd":
            message += f" under the {law} law"
    else:
        m_good = kb
        status, success, t_fail = "diverged", False, float(t[kb])
        message = (f"diverged at t = {t[kb]:.4g} s (NaN, |angle| > {MAX_ANGLE:g} rad or "
                   f"|velocity| > {MAX_VELOCITY:g} rad/s); result kept up to "
                   f"t = {t[max(kb - 1, 0)]:.4g} s")
    X = X[:m_good]
    q, dq, th_ae, dth_ae = model.split_state(X)
    theta = model.motor_angles(q, th_ae)
    dtheta = model.motor_angles(dq, dth_ae)
    Uall = np.zeros((m_good, model.nu))
    n_held = min(m_good, K)
    Uall[:n_held] = U[:n_held]
    if m_good == K + 1:
        Uall[K] = controller(s.u[K], s.theta[K], dtheta_ref[K], theta[K], dtheta[K])
        if law != "pd":
            Uall[K] = _last_input(law, law_data, cl, model, controller, s, dtheta_ref, X, U,
                                  K, None if F_samples is None else F_samples[K])
    if m_good:
        _, P, w = cl.evaluate_post(X, Uall, None if F_samples is None else F_samples[:m_good])
    else:
        P, w = np.zeros((0, model.n)), np.zeros((0, 6))
    with np.errstate(divide="ignore", invalid="ignore"):
        zmp = zmp_from_wrench(w)
    out = outside_foot(t[:m_good], zmp, problem.robot.foot)
    zmp_exit, frac = out["first_exit_time"], out["fraction_outside"]
    timings["post"] = time.perf_counter() - t1
    wall = time.perf_counter() - wall0
    sim = Simulation(
        t=_frozen(t[:m_good]), q=_frozen(q), dq=_frozen(dq), theta=_frozen(theta),
        dtheta=_frozen(dtheta), xi=_frozen(model.deflection(q, th_ae)), u=_frozen(Uall),
        load=_frozen(P), wrench=_frozen(w), zmp=_frozen(zmp), x=_frozen(X),
        q_ref=_frozen(s.q[:m_good]), theta_ref=_frozen(s.theta[:m_good]),
        dtheta_ref=_frozen(dtheta_ref[:m_good]), u_ref=_frozen(s.u[:m_good]),
        zmp_ref=_frozen(s.zmp[:m_good]), success=success, status=status, message=message,
        t_fail=t_fail, zmp_exit_time=zmp_exit, fraction_outside=frac,
        joint_names=tuple(model.joint_names), motor_names=tuple(model.motor_names),
        kind=str(getattr(reference, "kind", "")), dt=dt, substeps=ns, spectral_radius=rho,
        initial_state=label, push=push, wall_time=wall, timings=timings)
    if verbose:
        print(f"simulate: {sim.kind} reference, {K} periods of {dt * 1e3:.4g} ms, RK4 x {ns} "
              f"substeps (rho = {rho:.4g} 1/s, rho h = {rho * dt / ns:.3g}), "
              f"{'compiled' if cl.compiled else 'casadi VM'}; {status}; "
              f"integration {timings['integrate'] * 1e3:.1f} ms, total {wall * 1e3:.1f} ms")
        print(f"  {message}")
        if zmp_exit is not None:
            print(f"  ZMP leaves the foot at t = {zmp_exit:.4g} s "
                  f"({frac:.1%} of the time outside)")
    return sim
