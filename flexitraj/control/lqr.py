"""Time-varying LQR along a reference (``[control] law = "tvlqr"``).

Design model
    The reference's *estimated* elastic model: the problem's robot with ``C`` and
    ``Bxi`` times the reference's ``elasticity_estimate`` (for a rigid reference, which
    has none, the problem's ``[reference] elasticity_estimate``; the joints of
    ``[reference] estimate_joints`` at those values first), i.e. the plant the
    controller believes in. Its state is ``x = (q, dq, theta_AE, dtheta_AE)`` (link and
    motor encoders), its input ``u`` [V] over ``motor_names``.
Linearization
    At every control instant ``t_k = k dt`` (k = 0..K, ``K = floor(T / dt)``), about the
    reference ``x°_k = (q°, dq°, theta°_AE, dtheta°_AE)(t_k)``, ``u°_k``:
    ``A_k = df/dx``, ``B_k = df/du`` (exact, by casadi's AD). A rigid reference
    (``xi° = 0``) is linearized about its own states.
Discretization
    Exact for the zero-order hold: ``expm([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]]``
    (:func:`expm_stack`, checked against scipy's ``expm``).
Cost
    ``sum_k (dx_kᵀ Q dx_k + du_kᵀ R du_k + w_z |dzmp_k|²)``, ``Q = diag(w_q, w_dq,
    w_theta, w_dtheta)`` per block and ``R = r I`` from ``[control] lqr_q`` and
    ``lqr_r``; ``dzmp_k = Cz_k dx_k + Dz_k du_k`` is the sampled ZMP error, linearized
    like the dynamics (``w_z = [control] lqr_zmp``; it adds ``w_z Czᵀ Cz`` to Q,
    ``w_z Dzᵀ Dz`` to R and the cross weight ``N = w_z Czᵀ Dz``). Defaults
    ``lqr_q = [3e4, 1e-2, 1e5, 0.1]`` [1/rad², s²/rad², 1/rad², s²/rad²],
    ``lqr_r = 1`` [1/V²], ``lqr_zmp = 1e3`` [1/m²]: chosen on halfstep13 (N = 25) among
    a dozen settings as the one whose max ZMP error is below pd's at every estimate
    0.6–1.4 with the widest margin (README, "Control laws for elastic joints"). Without
    the ZMP term (``lqr_zmp = 0``) none of 8 settings tried beat pd at the exact
    estimate (3.4–14.5 mm against 2.6 mm of ZOH error): state weights alone do not see
    the ZMP, which the AR motors' input moves at once; with a large ZMP weight (1e6–1e8) tvlqr reaches
    0.03–0.1 mm at the exact estimate but drives the plant unstable at estimate 0.6.
Riccati
    The terminal cost is the solution ``P_inf`` of the discrete algebraic Riccati
    equation (DARE) at the final reference state (the static end posture), solved by
    the structure-preserving doubling algorithm (:func:`dare`); the backward recursion
    ``K_k = (R + Bdᵀ P_{k+1} Bd)⁻¹ Bdᵀ P_{k+1} Ad``,
    ``P_k = Q + Adᵀ P_{k+1} (Ad - Bd K_k)`` runs from there, and ``K_K`` (the gain at and
    past the end of the horizon) is the infinite-horizon LQR gain of the final posture.
Law
    ``u_k = u°_k - K_k (x_k - x°_k)``; the gains enter the compiled closed loop as a
    per-period input of ``mapaccum`` (:mod:`flexitraj.simulation.closed_loop`).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from flexitraj.common.cache import LRUCache, per_model
from flexitraj.model.dynamics import ElasticModel, bind_parameters, zmp_from_wrench
from flexitraj.model.platform import fixed_base
from flexitraj.errors import SolverError


@dataclass(frozen=True, eq=False)
class TVLQR:
    """Time-varying LQR gains along a reference (result of :func:`tvlqr`).

    Attributes
    ----------
    t : ndarray, shape (m,)
        Control instants ``t_k = k dt`` [s], k = 0..K.
    K : ndarray, shape (m, nu, nx)
        Gains [V/rad, V s/rad] for ``u_k = u°_k - K_k (x_k - x°_k)``; ``K[-1]`` is the
        infinite-horizon gain of the final posture (used past the horizon).
    Q : ndarray, shape (nx, nx)
    R : ndarray, shape (nu, nu)
    x_ref : ndarray, shape (m, nx)
        Linearization states ``(q°, dq°, theta°_AE, dtheta°_AE)``.
    u_ref : ndarray, shape (m, nu)
    P_terminal : ndarray, shape (nx, nx)
        The DARE solution at the final state (terminal cost).
    A_final, B_final : ndarray
        ``Ad`` (nx, nx), ``Bd`` (nx, nu) of the final state.
    dt : float
    estimate : float
        The design model's elasticity factor.
    timings : dict
        ``linearize``, ``discretize``, ``riccati`` [s].
    """

    t: np.ndarray
    K: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    x_ref: np.ndarray
    u_ref: np.ndarray
    P_terminal: np.ndarray
    A_final: np.ndarray
    B_final: np.ndarray
    dt: float
    estimate: float
    timings: dict = field(default_factory=dict)

    def gains_at(self, k: np.ndarray) -> np.ndarray:
        """``K`` at control periods ``k`` (past the horizon: ``K[-1]``), (len(k), nu, nx)."""
        k = np.minimum(np.asarray(k, int), self.K.shape[0] - 1)
        return self.K[k]


def default_weights(model: ElasticModel, control) -> tuple[np.ndarray, np.ndarray]:
    """``Q`` (nx, nx), ``R`` (nu, nu) from ``control.lqr_q`` (weights of the q, dq,
    theta_AE, dtheta_AE blocks) and ``control.lqr_r``."""
    wq, wdq, wth, wdth = (float(w) for w in control.lqr_q)
    n, e = model.n, model.n_theta
    Q = np.diag(np.r_[np.full(n, wq), np.full(n, wdq), np.full(e, wth), np.full(e, wdth)])
    R = float(control.lqr_r) * np.eye(model.nu)
    return Q, R


def discretize(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretization by the matrix exponential of
    ``[[A, B], [0, 0]] dt`` (exact for a held input); ``A`` (..., nx, nx) and ``B``
    (..., nx, nu) may be stacks (one exponential per leading index)."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    nx, nu = B.shape[-2:]
    M = np.zeros(A.shape[:-2] + (nx + nu, nx + nu))
    M[..., :nx, :nx] = A
    M[..., :nx, nx:] = B
    E = expm_stack(M * dt)
    return E[..., :nx, :nx], E[..., :nx, nx:]


def expm_stack(M: np.ndarray) -> np.ndarray:
    """``expm`` of each matrix of a stack (..., n, n): scaling and squaring with a
    degree-13 Taylor polynomial (Moler & Van Loan, "Nineteen dubious ways...", SIAM
    Review 2003, method 3), the scaling ``2^s`` per matrix so that its 1-norm is <= 1/2
    (truncation error below 0.5^14/14! ~ 7e-16 relative), matrices with the same ``s``
    batched. On halfstep13's 751 ZOH blocks (42 × 42, 1-norms up to 8.5e3) it agrees
    with ``scipy.linalg.expm`` to 5e-12 relative in 0.5 s instead of 2–9 s."""
    M = np.asarray(M, float)
    shape = M.shape
    M = M.reshape((-1,) + shape[-2:])
    nrm = np.abs(M).sum(axis=-2).max(axis=-1)
    if not np.all(np.isfinite(nrm)):
        raise ValueError("expm_stack: the matrices are not finite")
    s = np.maximum(0, np.ceil(np.log2(np.maximum(nrm, 1e-300) / 0.5))).astype(int)
    out = np.empty_like(M)
    eye = np.eye(shape[-1])
    for si in np.unique(s):
        idx = np.flatnonzero(s == si)
        X = M[idx] / 2.0 ** si
        E = eye + X
        term = X
        for k in range(2, 14):
            term = term @ X / k
            E = E + term
        for _ in range(si):
            E = E @ E
        out[idx] = E
    return out.reshape(shape)


def dare(A, B, Q, R, *, tol: float = 1e-13, max_iter: int = 100) -> np.ndarray:
    """Stabilizing solution of ``P = Q + Aᵀ P A - Aᵀ P B (R + Bᵀ P B)⁻¹ Bᵀ P A`` by the
    structure-preserving doubling algorithm (Chu, Fan, Lin & Wang, J. Phys. A 2004):
    ``A_{j+1} = A_j W⁻¹ A_j``, ``G_{j+1} = G_j + A_j W⁻¹ G_j A_jᵀ``,
    ``H_{j+1} = H_j + A_jᵀ H_j W⁻¹ A_j``, ``W = I + G_j H_j``, from ``A, B R⁻¹ Bᵀ, Q``;
    ``H_j -> P`` quadratically.

    Raises
    ------
    SolverError
        No convergence in ``max_iter`` doublings (the pair not stabilizable, or the
        weights not detectable).
    """
    A = np.asarray(A, float)
    nx = A.shape[0]
    G = B @ np.linalg.solve(R, B.T)
    H = np.asarray(Q, float).copy()
    I = np.eye(nx)
    for _ in range(max_iter):
        W = I + G @ H
        WA = np.linalg.solve(W, A)
        WG = np.linalg.solve(W, G)
        H_new = H + A.T @ H @ WA
        G = G + A @ WG @ A.T
        A = A @ WA
        G = 0.5 * (G + G.T)
        H_new = 0.5 * (H_new + H_new.T)
        if not np.all(np.isfinite(H_new)):
            break
        done = np.max(np.abs(H_new - H)) <= tol * max(1.0, np.max(np.abs(H_new)))
        H = H_new
        if done:
            return H
    raise SolverError("the discrete algebraic Riccati equation of the final posture did "
                      "not converge (is the linearization stabilizable?)", status="dare_failed")


def lqr_gain(A, B, P, R, N=None) -> np.ndarray:
    """``(R + Bᵀ P B)⁻¹ (Bᵀ P A + Nᵀ)`` (``N``: the cross weight ``2 dxᵀ N du``)."""
    rhs = B.T @ P @ A if N is None else B.T @ P @ A + N.T
    return np.linalg.solve(R + B.T @ P @ B, rhs)


def dare_cross(A, B, Q, R, N=None) -> np.ndarray:
    """DARE of the cost ``dxᵀ Q dx + duᵀ R du + 2 dxᵀ N du``: :func:`dare` of
    ``A - B R⁻¹ Nᵀ``, ``Q - N R⁻¹ Nᵀ``."""
    if N is None:
        return dare(A, B, Q, R)
    RiNt = np.linalg.solve(R, N.T)
    Qb = Q - N @ RiNt
    return dare(A - B @ RiNt, B, 0.5 * (Qb + Qb.T), R)


def design_model(problem, reference) -> tuple[ElasticModel, float]:
    """The estimated elastic model the controller is designed on, and its factor: the
    reference's ``design_model`` where it names one (a walk's phase,
    :class:`flexitraj.simulation.walking.PhaseReference`), else the elastic reference's
    own model, else the problem's robot with the estimate."""
    est = float(getattr(reference, "elasticity_estimate", np.inf))
    if not np.isfinite(est):
        est = float(problem.reference.elasticity_estimate)
    dm = getattr(reference, "design_model", None)
    if dm is not None:                       # a reference that names it (a walk's phase)
        return dm, est
    rm = getattr(reference, "model", None)
    if rm is not None and getattr(reference, "kind", "") == "elastic":
        return rm, est                       # the model its motor side was computed with
    from flexitraj.model.cache import cached_model
    return cached_model(problem.reference.estimate_robot(problem.robot, est)), est


_LIN = LRUCache(8)          # linearizations per structure (flexitraj.common.cache)
_LIN_BOUND = LRUCache(8)    # ... bound to a model's parameters


def _jacobians(model: ElasticModel) -> ca.Function:
    """``(x, u) -> (df/dx, df/du, dzmp/dx, dzmp/du)``: built once per structure
    (:attr:`~flexitraj.ElasticModel.structure_key`, the parameters an input), bound to
    ``model``'s parameters."""
    f = _LIN.get(model.structure_key)
    if f is None:
        f = _LIN[model.structure_key] = _build_jacobians(model)
    return per_model(_LIN_BOUND, model, lambda: bind_parameters(f, model.parameters))


def _build_jacobians(model: ElasticModel) -> ca.Function:
    f = model.parametric["state_derivative"]
    x, u = ca.SX.sym("x", model.nx), ca.SX.sym("u", model.nu)
    p = ca.SX.sym("p", model.parameters.size)
    # a platform model is linearized on the floor at rest: the gains are designed there
    base = ca.DM(fixed_base(model.robot.gravity))
    env = ([ca.DM.zeros(6)] if model.force_point is not None else []) + \
        ([base] if model.platform else [])
    dx = f(x, u, *env, p)
    zmp = zmp_from_wrench(model.post_expression(x, u, ca.DM.zeros(6), p,
                                                base if model.platform else None)[2])
    return ca.Function("flexitraj_lqr_lin_p", [x, u, p],
                       [ca.jacobian(dx, x), ca.jacobian(dx, u),
                        ca.jacobian(zmp, x), ca.jacobian(zmp, u)])


class _Restricted:
    """A reference seen over fewer joints (``model``'s): its samples' ``q``, ``dq``, ``ddq``
    restricted to them."""

    def __init__(self, reference, model: ElasticModel):
        self._ref = reference
        self.model = model
        names = list(reference.model.joint_names)
        self._cols = [names.index(nm) for nm in model.joint_names]
        self.duration = reference.duration
        self.kind = reference.kind
        self.elasticity_estimate = getattr(reference, "elasticity_estimate", np.inf)

    def sample(self, t):
        s = self._ref.sample(t)
        c = self._cols
        return replace(s, q=s.q[:, c], dq=s.dq[:, c], ddq=s.ddq[:, c])


def _held_design(problem, reference, *, duration, R, zmp_weight) -> "TVLQR":
    """The gains of a reference that holds coordinates its model moves (a blind plan on
    an elastic deck, :attr:`~flexitraj.Reference.held_coordinates`): designed on the model
    with the deck held (its plan's), then zero on the held coordinates' rows and columns
    of the plant's state -- a blind controller does not feed the deck back. (An explicit
    ``Q`` or ``model`` given to :func:`tvlqr` is the caller's design, used as given.)"""
    from flexitraj.model.cache import cached_model
    full, est = design_model(problem, reference)
    held = cached_model(full.robot.locked_support())
    out = tvlqr(problem, _Restricted(reference, held), R=R, model=held, duration=duration,
                zmp_weight=zmp_weight)
    n, nf = held.n, full.n
    cols = [list(full.joint_names).index(nm) for nm in held.joint_names]
    idx = np.r_[cols, [nf + c for c in cols], 2 * nf + np.arange(held.nx - 2 * n)]

    def grow(a, axes):
        z = np.zeros([full.nx if i in axes else a.shape[i] for i in range(a.ndim)])
        z[np.ix_(*[idx if i in axes else np.arange(a.shape[i]) for i in range(a.ndim)])] = a
        z.setflags(write=False)
        return z

    x_ref, _ = reference_states(full, reference, out.t)
    x_ref.setflags(write=False)
    return replace(out, K=grow(out.K, (2,)), Q=grow(out.Q, (0, 1)), x_ref=x_ref,
                               P_terminal=grow(out.P_terminal, (0, 1)),
                               A_final=grow(out.A_final, (0, 1)),
                               B_final=grow(out.B_final, (0,)), estimate=est)


def reference_states(model: ElasticModel, reference, t: np.ndarray):
    """``x°`` (m, nx) and ``u°`` (m, nu) of ``reference`` at ``t`` (held at its end,
    at rest, beyond its duration)."""
    T = float(reference.duration)
    s = reference.sample(np.minimum(t, T))
    ae = model.motor_is_AE
    dq = np.array(s.dq, float)
    dth = np.array(s.dtheta, float)
    beyond = t > T + 1e-12
    dq[beyond] = 0.0
    dth[beyond] = 0.0
    x = model.join_state(s.q, dq, s.theta[:, ae], dth[:, ae])
    return x, np.array(s.u, float)


def tvlqr(problem, reference, *, Q=None, R=None, model: ElasticModel | None = None,
          duration: float | None = None, zmp_weight: float | None = None) -> TVLQR:
    """Time-varying LQR gains along ``reference`` (see the module docstring).

    Parameters
    ----------
    problem : Problem
        ``problem.control`` gives ``dt`` and the default weights (``lqr_q``,
        ``lqr_r``); ``problem.robot`` the design model's structure.
    reference : Reference
        Anything with ``sample(t)``, ``duration``, ``kind`` (and ``model``,
        ``elasticity_estimate`` for an elastic reference).
    Q : array (nx, nx), optional
        State weight (default from ``[control] lqr_q``).
    R : array (nu, nu), optional
        Input weight (default ``lqr_r I``).
    model : ElasticModel, optional
        The design model (default: the estimated elastic model, :func:`design_model`).
    duration : float, optional
        Horizon [s] (default: the reference's duration).
    zmp_weight : float, optional
        ``w_z`` [1/m²] of the extra cost ``w_z |dzmp_k|²`` on the sampled ZMP error,
        ``dzmp = Cz dx + Dz du`` linearized like the dynamics (default
        ``[control] lqr_zmp``).

    Returns
    -------
    TVLQR
        ``K`` (m, nu, nx) at ``t_k = k dt``, k = 0..floor(T/dt).
    """
    held = tuple(getattr(reference, "held_coordinates", ()) or ())
    if held and model is None and Q is None:
        return _held_design(problem, reference, duration=duration, R=R,
                            zmp_weight=zmp_weight)
    timings = {}
    t0 = time.perf_counter()
    if model is None:
        model, est = design_model(problem, reference)
    else:
        est = float(getattr(reference, "elasticity_estimate", np.nan))
    nx, nu = model.nx, model.nu
    Qd, Rd = default_weights(model, problem.control)
    Q = Qd if Q is None else np.array(Q, dtype=float)
    R = Rd if R is None else np.array(R, dtype=float)
    if Q.shape != (nx, nx) or R.shape != (nu, nu):
        raise ValueError(f"tvlqr: expected Q ({nx}, {nx}) and R ({nu}, {nu}), got "
                         f"{Q.shape} and {R.shape}")
    if np.any(np.linalg.eigvalsh(0.5 * (R + R.T)) <= 0):
        raise ValueError("tvlqr: R must be positive definite")
    if np.any(np.linalg.eigvalsh(0.5 * (Q + Q.T)) < -1e-12 * max(1.0, np.abs(Q).max())):
        raise ValueError("tvlqr: Q must be positive semi-definite")
    dt = float(problem.control.dt)
    T = float(reference.duration if duration is None else duration)
    Kn = int(np.floor(T / dt + 1e-9))
    t = np.arange(Kn + 1) * dt
    xr, ur = reference_states(model, reference, t)
    jac = _jacobians(model)
    m = Kn + 1
    Ac, Bc, Cz, Dz = jac.map(m)(xr.T, ur.T)
    Ac = np.array(Ac).reshape(nx, m, nx).transpose(1, 0, 2)     # (m, nx, nx)
    Bc = np.array(Bc).reshape(nx, m, nu).transpose(1, 0, 2)     # (m, nx, nu)
    Cz = np.array(Cz).reshape(2, m, nx).transpose(1, 0, 2)      # (m, 2, nx)
    Dz = np.array(Dz).reshape(2, m, nu).transpose(1, 0, 2)      # (m, 2, nu)
    if not (np.all(np.isfinite(Ac)) and np.all(np.isfinite(Bc))):
        raise SolverError("tvlqr: the linearization along the reference is not finite",
                          status="tvlqr_failed")
    timings["linearize"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    Ad, Bd = discretize(Ac, Bc, dt)
    timings["discretize"] = time.perf_counter() - t1
    t1 = time.perf_counter()
    wz = float(zmp_weight if zmp_weight is not None else getattr(problem.control, "lqr_zmp", 0.0))
    if wz > 0:      # + wz |Cz dx + Dz du|²: the sampled ZMP error
        Qk = Q[None] + wz * np.einsum("kij,kil->kjl", Cz, Cz)
        Rk = R[None] + wz * np.einsum("kij,kil->kjl", Dz, Dz)
        Nk = wz * np.einsum("kij,kil->kjl", Cz, Dz)
    else:
        Qk, Rk, Nk = np.broadcast_to(Q, (m, nx, nx)), np.broadcast_to(R, (m, nu, nu)), None
    N_end = None if Nk is None else Nk[-1]
    P = dare_cross(Ad[-1], Bd[-1], Qk[-1], Rk[-1], N_end)
    K = np.empty((m, nu, nx))
    K[-1] = lqr_gain(Ad[-1], Bd[-1], P, Rk[-1], N_end)
    Pk = P
    for k in range(m - 2, -1, -1):
        Nkk = None if Nk is None else Nk[k]
        Kk = lqr_gain(Ad[k], Bd[k], Pk, Rk[k], Nkk)
        # P_k = Q + Aᵀ P A - (Aᵀ P B + N) K   (N = 0: Q + Aᵀ P (A - B K))
        Pk = Qk[k] + Ad[k].T @ Pk @ Ad[k] - (Ad[k].T @ Pk @ Bd[k] + (0 if Nkk is None else Nkk)) @ Kk
        Pk = 0.5 * (Pk + Pk.T)
        K[k] = Kk
    if not np.all(np.isfinite(K)):
        raise SolverError("tvlqr: the Riccati recursion diverged", status="tvlqr_failed")
    timings["riccati"] = time.perf_counter() - t1
    A_f, B_f = Ad[-1].copy(), Bd[-1].copy()
    for a in (t, K, Q, R, xr, ur, P, A_f, B_f):
        a.setflags(write=False)
    return TVLQR(t=t, K=K, Q=Q, R=R, x_ref=xr, u_ref=ur, P_terminal=P, A_final=A_f,
                 B_final=B_f, dt=dt, estimate=est, timings=timings)
