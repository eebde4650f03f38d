"""The compiled closed loop: plant + sampled controller over one control period.

Owns :class:`ClosedLoop` (one casadi Function for a control period -- the controller,
then ``substeps`` RK4 steps of the plant's ``state_derivative`` -- generated as C,
compiled once and run over all periods by ``Function.mapaccum``), its bounded cache
(:func:`closed_loop`), the linearization tools that choose the substeps
(:func:`spectral_radius`, :func:`choose_substeps`) and the closed-loop static
:func:`equilibrium`. :func:`flexitraj.simulation.simulator.simulate` drives it.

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
"""
from __future__ import annotations

import time

import casadi as ca
import numpy as np

from flexitraj.common.cache import LRUCache, content_hash, memoized, per_model
from flexitraj.common.compiled import FAST_FLAGS, compile_functions
from flexitraj.control.controller import Controller, motor_state
from flexitraj.control.laws import ControlLaw, LawContext, law as get_law
from flexitraj.model.dynamics import ElasticModel, bind_parameters, zmp_from_wrench
from flexitraj.model.platform import fixed_base
from flexitraj.errors import SolverError

#: Substeps are chosen so that ``rho * h <= RHO_H``. RK4 is stable up to 2.79 on the
#: negative real axis; 1.5 is for accuracy (see the module docstring).
RHO_H = 1.5


class ClosedLoop:
    """The compiled closed-loop step of one plant model and one substep count.

    ``step(x, theta_ref, dtheta_ref, u_ref, kp, kv, F, act, p) -> (x_next, u)``: the
    controller at the sample, then ``substeps`` RK4 steps of the plant with ``u`` held
    (and the environment wrench ``F`` weighted per substep by ``act`` (substeps,)).
    ``post(x, u, F, p) -> (ddq, P, wrench)``: accelerations and loads at a sample.
    ``p`` is the plant's :attr:`~flexitraj.ElasticModel.parameters` (stiffness,
    damping, rest angles, motor constants): one compiled closed loop serves every
    model of the same structure (:attr:`~flexitraj.ElasticModel.structure_key`);
    :meth:`run` and :meth:`evaluate_post` take the parameters of the plant they run.
    """

    def __init__(self, model: ElasticModel, dt: float, substeps: int, *, compile: bool = True,
                 law: str | ControlLaw = "pd"):
        law = get_law(law)
        self.model = model
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.law = law
        self.build_time = 0.0
        self.compiled = False
        t0 = time.perf_counter()
        step, post = self._symbolic()
        own_step = not law.uses_pd_step     # pd: the plain step above
        if own_step:
            step = self._law_step()
        funcs = None
        if compile:
            stem = f"flexitraj_closed_loop_{model.robot.name}"
            if model.platform:
                stem += "_platform"
            if own_step:          # pd keeps its library (and its cache entry) as it was
                stem += "_" + law.name.replace("+", "_")
            funcs = compile_functions([step, post], stem, flags=FAST_FLAGS, folder="simulate")
        if funcs is not None:
            self.step, self.post = funcs[step.name()], funcs[post.name()]
            self.compiled = True
        else:
            self.step, self.post = step.expand(), post.expand()
        self.build_time = time.perf_counter() - t0
        self._acc = LRUCache(4)          # mapaccum per number of periods: bounded
        self._post_map = LRUCache(4)     # map per number of samples: bounded

    def _rk4(self):
        """``x, u, F`` (symbols), one RK4 substep ``rk4(x, u, F, b, p)`` of the plant and
        its right-hand side ``rhs(x, u, F, b)`` (``F`` ignored without a force point;
        ``b`` the platform's base input (12,) at the substep's start, middle and end, 36
        values, or none without a platform), and the parameter symbol ``p``."""
        m = self.model
        f = m.parametric["state_derivative"]
        has_F = m.force_point is not None
        h = self.dt / self.substeps
        x = ca.MX.sym("x", m.nx)
        u = ca.MX.sym("u", m.nu)
        F = ca.MX.sym("F", 6)
        p = ca.MX.sym("p", m.parameters.size)
        nb = self.n_base
        b = ca.MX.sym("b", 3 * nb)

        def rhs(xx, uu, FF, bb=None):
            env = ([FF] if has_F else []) + ([bb] if nb else [])
            return f(xx, uu, *env, p)

        b0, bh, b1 = (b[i * nb:(i + 1) * nb] for i in range(3)) if nb else (None,) * 3
        k1 = rhs(x, u, F, b0)
        k2 = rhs(x + (h / 2) * k1, u, F, bh)
        k3 = rhs(x + (h / 2) * k2, u, F, bh)
        k4 = rhs(x + h * k3, u, F, b1)
        rk4 = ca.Function("flexitraj_rk4", [x, u, F, b, p],
                          [x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)])
        return x, u, F, p, rk4, rhs

    @property
    def n_base(self) -> int:
        """Length of the platform's base input (12; 0 on a fixed floor)."""
        return 12 if self.model.platform else 0

    def _base_symbol(self):
        """The step's platform input: the base at the ``2 substeps + 1`` RK4 stage times
        of a period (``t_k + i dt / (2 substeps)``), 12 values each; and its inputs list."""
        nb = self.n_base
        base = ca.MX.sym("base", nb * (2 * self.substeps + 1))
        return base, ([base] if nb else []), (["base"] if nb else [])

    def _substep_base(self, base, j):
        nb = self.n_base
        return base[2 * j * nb:(2 * j + 3) * nb] if nb else ca.MX(0, 1)

    def _symbolic(self):
        m = self.model
        nu, ns = m.nu, self.substeps
        x, u, F, p, rk4, rhs = self._rk4()
        thr, dthr, ur = (ca.MX.sym(s, nu) for s in ("theta_ref", "dtheta_ref", "u_ref"))
        kp, kv = ca.MX.sym("kp", nu), ca.MX.sym("kv", nu)
        act = ca.MX.sym("act", ns)
        base, b_in, b_names = self._base_symbol()
        th, dth = motor_state(m, x)
        uc = Controller.expression(ur, thr, dthr, th, dth, kp, kv)
        xn = x
        for j in range(ns):
            xn = rk4(xn, uc, act[j] * F, self._substep_base(base, j), p)
        step = ca.Function("flexitraj_cl_step", [x, thr, dthr, ur, kp, kv, F, act, *b_in, p],
                           [xn, uc], ["x", "theta_ref", "dtheta_ref", "u_ref", "kp", "kv", "F",
                                      "act", *b_names, "p"], ["x_next", "u"])
        b1 = ca.MX.sym("base", self.n_base)
        ddq, P, w = m.post_expression(x, u, F, p, b1 if self.n_base else None)
        b1_in = [b1] if self.n_base else []
        post = ca.Function("flexitraj_cl_post", [x, u, F, *b1_in, p], [ddq, P, w],
                           ["x", "u", "F", *b_names, "p"], ["ddq", "P", "wrench"])
        return step, post

    def _law_step(self) -> ca.Function:
        """The step of a law with its own inputs: those of the ``pd`` step (the first one,
        the accumulated state, augmented by the held input for a law that
        ``carries_input``), then the law's :meth:`~ControlLaw.symbols`, then ``p``;
        outputs ``x_next, u``."""
        m, law = self.model, self.law
        nx, nu, ns = m.nx, m.nu, self.substeps
        x, u, F, p, rk4, rhs = self._rk4()
        thr, dthr, ur = (ca.MX.sym(nm, nu) for nm in ("theta_ref", "dtheta_ref", "u_ref"))
        kp, kv = ca.MX.sym("kp", nu), ca.MX.sym("kv", nu)
        act = ca.MX.sym("act", ns)
        base, b_in, b_names = self._base_symbol()
        head = [thr, dthr, ur, kp, kv, F, act, *b_in]
        head_names = ["theta_ref", "dtheta_ref", "u_ref", "kp", "kv", "F", "act", *b_names]
        if law.carries_input:
            z = ca.MX.sym("z", nx + nu)
            x, u_prev = z[:nx], z[nx:]
        else:
            z = ca.MX.sym("x", nx)
            x, u_prev = z, None

        def zmp(u_held):
            """The ZMP at the sample under ``u_held`` (the first substep's push)."""
            b0 = base[0:self.n_base] if self.n_base else None
            return zmp_from_wrench(m.post_expression(x, u_held, act[0] * F, p, b0)[2])

        own = law.symbols(m)
        ctx = LawContext(model=m, x=x, theta_ref=thr, dtheta_ref=dthr, u_ref=ur, kp=kp, kv=kv,
                         p=p, u_prev=u_prev, zmp=zmp if law.measures_zmp else None)
        uc = law.expression(ctx, dict(own))
        xn = x
        for j in range(ns):
            xn = rk4(xn, uc, act[j] * F, self._substep_base(base, j), p)
        if law.carries_input:
            xn = ca.vertcat(xn, uc)
        name = "flexitraj_cl_step_" + law.name.replace("+", "_")
        return ca.Function(name, [z, *head, *(sym for _, sym in own), p], [xn, uc],
                           ["x", *head_names, *(nm for nm, _ in own), "p"], ["x_next", "u"])

    def run(self, x0, theta_ref, dtheta_ref, u_ref, kp, kv, F=None, act=None, *, law_data=None,
            parameters, base=None):
        """Run ``K = len(theta_ref)`` control periods from ``x0``.

        ``theta_ref, dtheta_ref, u_ref``: (K, nu) at ``t_0 .. t_{K-1}``; ``kp, kv``:
        (nu,); ``F``: (K, 6) robot-on-environment wrench per period (or None);
        ``act``: (K, substeps) its weight per substep. Returns ``x`` (K+1, nx) at
        ``t_0 .. t_K`` and ``u`` (K, nu) held over each period.

        ``law_data`` is the law's per-period data (:meth:`ControlLaw.data`; None for
        ``pd``), turned into the step's inputs by :meth:`ControlLaw.inputs`; a law that
        ``carries_input`` starts from the input held before ``t_0`` (its data's
        ``u_prev``).

        ``parameters`` (np,): the plant's :attr:`~flexitraj.ElasticModel.parameters`
        (required: the loop is shared by every model of its structure).

        ``base`` (K, 12 (2 substeps + 1)): on a platform plant, its base input at the RK4
        stage times of each period (:func:`base_samples`; the floor at rest by default).
        """
        p = np.asarray(parameters, float)
        K = int(np.shape(theta_ref)[0])
        if K == 0:
            return np.asarray(x0, float)[None, :], np.zeros((0, self.model.nu))
        if K not in self._acc:
            self._acc[K] = self.step.mapaccum("flexitraj_cl_run", K)
        if F is None:
            F = np.zeros((K, 6))
            act = np.zeros((K, self.substeps))
        z0 = np.asarray(x0, float)
        extra = self.law.inputs(law_data, K) if law_data is not None else []
        if self.law.carries_input:
            z0 = np.r_[z0, np.asarray(law_data.u_prev, float)]
        b_in = []
        if self.n_base:
            b_in = [self._fixed_base(K, 2 * self.substeps + 1) if base is None else base]
        X, U = call_buffered(self._acc[K], [z0, theta_ref, dtheta_ref, u_ref, kp, kv, F, act,
                                            *b_in, *extra, p])
        return np.vstack([z0[None, :], X])[:, :self.model.nx], U

    def evaluate_post(self, X, U, F=None, *, parameters, base=None):
        """``ddq, P, wrench`` at each row of ``X`` (m, nx) under ``U`` (m, nu), for the
        plant ``parameters`` (np,) (required: the loop is shared by its structure) and,
        on a platform plant, its ``base`` (m, 12) (the floor at rest by default)."""
        p = np.asarray(parameters, float)
        N = X.shape[0]
        if N not in self._post_map:
            self._post_map[N] = self.post.map(N, "serial")
        if F is None:
            F = np.zeros((N, 6))
        b_in = []
        if self.n_base:
            b_in = [self._fixed_base(N, 1) if base is None else base]
        ddq, P, w = call_buffered(self._post_map[N], [X, U, F, *b_in, p])
        return ddq, P, w

    def _fixed_base(self, rows: int, times: int) -> np.ndarray:
        """The floor at rest as the base input, (rows, 12 times)."""
        return np.tile(fixed_base(self.model.robot.gravity), (rows, times))


def base_samples(motion, t: np.ndarray, dt: float, substeps: int) -> np.ndarray:
    """The platform's base input (K, 12 (2 substeps + 1)) at the RK4 stage times
    ``t_k + i dt / (2 substeps)``, i = 0 … 2 substeps, of the periods starting at ``t``
    (K,) [s] (:meth:`ClosedLoop.run`); ``motion`` a
    :class:`~flexitraj.model.platform.PlatformMotion`."""
    t = np.asarray(t, float)
    frac = np.arange(2 * substeps + 1) / (2 * substeps)
    tt = (t[:, None] + dt * frac[None, :]).ravel()
    return motion.base(tt).reshape(t.size, -1)


def call_buffered(f: ca.Function, args) -> list[np.ndarray]:
    """Evaluate the dense casadi Function ``f`` on numpy arrays without converting them to
    DM (``Function.buffer``: casadi reads and writes the arrays' memory).

    Each argument is given *time first*: a C-ordered ``(c, r)`` array is casadi's ``(r,
    c)`` matrix (the same bytes, column-major); an argument of ``r`` values where ``f``
    expects ``(r, c)`` is repeated over the ``c`` columns (the inputs a ``map`` or
    ``mapaccum`` holds constant). Returns the outputs the same way, ``(c, r)`` arrays. On the closed loop of halfstep13 this saves about a fifth of
    the call (the DM conversions of 750 × 42 states, the references and the inputs).
    """
    buf, trigger = f.buffer()
    keep = []
    for i, a in enumerate(args):
        r, c = f.size1_in(i), f.size2_in(i)
        a = np.asarray(a, float)
        if a.size == r and c > 1:
            a = np.tile(a.ravel(), (c, 1))
        a = np.ascontiguousarray(a)
        if a.size != r * c:
            raise ValueError(f"{f.name()}: input {f.name_in(i)} expects {r} x {c} values, "
                             f"got shape {a.shape}")
        keep.append(a)
        buf.set_arg(i, memoryview(a.reshape(-1)))
    out = []
    for i in range(f.n_out()):
        r, c = f.size1_out(i), f.size2_out(i)
        o = np.empty((c, r))
        buf.set_res(i, memoryview(o.reshape(-1)))
        out.append(o)
    trigger()
    if buf.ret():
        raise RuntimeError(f"{f.name()}: evaluation failed (casadi status {buf.ret()})")
    return out


#: compiled closed loops per (structure, dt, substeps, law): bounded (flexitraj.common.cache)
_CLOSED_LOOPS = LRUCache(8)
#: how many :class:`ClosedLoop` objects :func:`closed_loop` built (this process)
CLOSED_LOOP_STATS = {"built": 0, "reused": 0}


def closed_loop(model: ElasticModel, dt: float, substeps: int, *, compile: bool = True,
                law: str | ControlLaw = "pd") -> ClosedLoop:
    """The (cached) :class:`ClosedLoop` of ``model``'s structure for ``dt``, ``substeps``
    and ``law``: a model with other parameters (stiffness, damping, motor constants)
    but the same :attr:`~flexitraj.ElasticModel.structure_key` gets the same loop
    (pass its ``parameters`` to :meth:`ClosedLoop.run`)."""
    law = get_law(law)
    key = (model.structure_key, float(dt), int(substeps), bool(compile), law.name)
    hit = _CLOSED_LOOPS.get(key)
    if hit is not None:
        CLOSED_LOOP_STATS["reused"] += 1
        return hit
    cl = ClosedLoop(model, dt, substeps, compile=compile, law=law)
    CLOSED_LOOP_STATS["built"] += 1
    _CLOSED_LOOPS[key] = cl
    return cl


# --------------------------------------------------------------- linearization tools
_LIN = LRUCache(8)          # linearizations per structure (flexitraj.common.cache)
_LIN_BOUND = LRUCache(8)    # ... bound to a model's parameters


def _linearization(model: ElasticModel) -> ca.Function:
    """``(x, u, F[, base]) -> (f, df/dx, df/du)`` (SX virtual machine; ~0.4 ms per call):
    the linearization of the model's structure (:data:`_LIN`, built once per structure
    with ``p`` an input) bound to its parameters; ``base`` (12,) on a platform model."""
    lin = _LIN.get(model.structure_key)
    if lin is None:
        f = model.parametric["state_derivative"]
        x, u, F = ca.SX.sym("x", model.nx), ca.SX.sym("u", model.nu), ca.SX.sym("F", 6)
        p = ca.SX.sym("p", model.parameters.size)
        b = [ca.SX.sym("base", 12)] if model.platform else []
        env = ([F] if model.force_point is not None else []) + b
        dx = f(x, u, *env, p)
        lin = ca.Function("lin_p", [x, u, F, *b, p],
                          [dx, ca.jacobian(dx, x), ca.jacobian(dx, u)])
        _LIN[model.structure_key] = lin
    return per_model(_LIN_BOUND, model, lambda: bind_parameters(lin, model.parameters))


#: results of spectral_radius and equilibrium by a hash of all their inputs (pure
#: functions of them): a warm simulate() of the same case does not redo them
_RESULTS = LRUCache(32)


def spectral_radius(model: ElasticModel, states, inputs, F=None) -> float:
    """Largest ``|lambda|`` [1/s] of ``df/dx`` over the rows of ``states`` (m, nx)
    (inputs (m, nu), held), i.e. of the plant's linearization."""
    key = content_hash("rho", model.structure_key, model.parameters, states, inputs, F)
    return memoized(_RESULTS, key, lambda: _spectral_radius(model, states, inputs, F))


def _spectral_radius(model: ElasticModel, states, inputs, F=None) -> float:
    lin = _linearization(model)
    states = np.atleast_2d(states)
    inputs = np.atleast_2d(inputs)
    F = np.zeros((states.shape[0], 6)) if F is None else np.atleast_2d(F)
    rho = 0.0
    B = _floor_base(model)
    for x, u, w in zip(states, inputs, F):
        A = np.array(lin(x, u, w, *B)[1])
        if not np.all(np.isfinite(A)):
            continue
        rho = max(rho, float(np.max(np.abs(np.linalg.eigvals(A)))))
    return rho


def _floor_base(model: ElasticModel, base=None) -> list:
    """The base input of a platform model's linearization (``base``, or the floor at
    rest); nothing for a fixed-floor model."""
    if not model.platform:
        return []
    if base is None:
        return [fixed_base(model.robot.gravity)]
    return [np.asarray(base, float)]


def choose_substeps(rho: float, dt: float, rho_h: float = RHO_H) -> int:
    """RK4 substeps per control period so that ``rho * dt / substeps <= rho_h``."""
    return max(1, int(np.ceil(rho * dt / rho_h - 1e-9)))


def equilibrium(model: ElasticModel, controller: Controller, u_ref, theta_ref, dtheta_ref=None,
                *, F=None, q_guess=None, tol: float = 1e-10, max_iter: int = 50,
                affine=None, base=None) -> np.ndarray:
    """Static equilibrium of the CLOSED loop: the state ``x = (q, 0, theta, 0)`` at which
    the plant, under ``u = u° + Kp (theta° - theta) + Kv (dtheta° - 0)``, has zero
    accelerations (``ddq = 0``, ``ddtheta = 0``): the springs carry the gravity load
    (and the robot-on-environment wrench ``F``), the motors hold them.

    Solved by Newton's method on ``(q, theta_AE)`` from ``q_guess`` (default: the
    reference's motor angles on motor joints, rest angles on LE joints).

    ``affine = (u0, Kx)`` replaces the law by ``u = u0 - Kx x`` (``u0`` (nu,), ``Kx``
    (nu, nx)): the static equilibrium under another law that is affine in the state
    (``tvlqr``, ``pd+torque``). ``base`` (12,): a platform plant's base input at the
    instant (the floor at rest by default): at rest relative to the platform.

    Raises
    ------
    SolverError
        Newton did not converge.
    """
    key = content_hash("equilibrium", model.structure_key, model.parameters, controller.kp,
                       controller.kv, u_ref, theta_ref, dtheta_ref, F, q_guess, tol, max_iter,
                       None if affine is None else affine[0],
                       None if affine is None else affine[1], base)
    return memoized(_RESULTS, key, lambda: _equilibrium(
        model, controller, u_ref, theta_ref, dtheta_ref, F=F, q_guess=q_guess, tol=tol,
        max_iter=max_iter, affine=affine, base=base))


def _equilibrium(model, controller, u_ref, theta_ref, dtheta_ref=None, *, F=None,
                 q_guess=None, tol=1e-10, max_iter=50, affine=None, base=None) -> np.ndarray:
    m = model
    n, e, nu = m.n, m.n_theta, m.nu
    u_ref = np.asarray(u_ref, float)
    theta_ref = np.asarray(theta_ref, float)
    dtheta_ref = np.zeros(nu) if dtheta_ref is None else np.asarray(dtheta_ref, float)
    F = np.zeros(6) if F is None else np.asarray(F, float)
    lin = _linearization(m)
    B = _floor_base(m, base)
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
        dx, A, Bu = (np.array(v) for v in lin(x, u, F, *B))
        r = dx.ravel()[rows]
        res_norm = float(np.max(np.abs(r)))
        if not np.isfinite(res_norm):
            break
        if res_norm < tol:
            return x
        if affine is not None:
            J = A[np.ix_(rows, cols)] - Bu[rows] @ np.asarray(affine[1], float)[:, cols]
        else:
            J = A[np.ix_(rows, cols)] - Bu[rows] @ (kp[:, None] * Tm)
        step = np.linalg.solve(J, r)
        # damped Newton: halve the step until the residual decreases
        lam, improved = 1.0, False
        for _ in range(30):
            rt = np.array(lin(*residual(z - lam * step), F, *B)[0]).ravel()[rows]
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


