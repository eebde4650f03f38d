"""Output error: the springs that make the simulated motion fit the encoders.

The model (eqs. 14–17, :attr:`flexitraj.ElasticModel.parametric`'s
``state_derivative``) is driven by the recorded voltages, held over each control
period exactly as the robot held them (no half-sample shift is needed), and
integrated by RK4 with the substeps of flexitraj's spectral-radius rule. The unknowns
are ``C`` and ``Bxi`` of every elastic joint (and, optionally, one factor ``s`` on every
link mass and inertia) and the state at the start of each shooting interval
(multiple shooting: the open-loop motors drift, and short intervals keep every
prediction near the data). The cost is the squared encoder residuals of ``q`` and of
the AE motor angles over the noise, and continuity joins the intervals::

    min  sum_k |y(x_k) - y_k|² / σ²      s.t.  s_{i+1} = Φ_M(s_i; C, Bxi, s)

solved by Gauss–Newton: each step is the equality-constrained linear least squares of
the linearized residuals (the sparse KKT system, solved by LU), shortened so that no
parameter changes by more than :data:`MAX_STEP` of itself and stays positive, then
halved until the merit ``cost + ρ |continuity|₁`` decreases. The sensitivities are the RK4
variational equations of the CasADi Jacobian of the dynamics (compiled to C, evaluated
on every interval at once), with the Jacobian of each substep's start held over the substep (one
Jacobian and four rates per substep): the Gauss–Newton direction is then off by the
Jacobian's change over a substep, and the fixed point's normal equations by that change
times residuals at the noise level. The covariance of the parameters is the
KKT inverse's block times the residual variance.

A common mass factor ``s`` is exact through the runtime parameters: scaling every
mass and inertia by ``s`` is the model with ``C/s, Bxi/s`` (LE, AE) and ``s S``
(every motor), since ``s (H ddq + h) = tau`` is ``H ddq + h = tau / s``; the motor
equation, which does not scale, fixes ``C`` and so ``s``.
"""
from __future__ import annotations

import time

import casadi as ca
import numpy as np

from flexitraj.identification.result import JointEstimate, well_determined
from flexitraj.identification.signals import derivatives, encoder_noise, lowpass

#: default shooting interval [s]
INTERVAL = 0.05
#: the largest relative change of a parameter in one Gauss–Newton step
MAX_STEP = 0.5
#: default length of the data fitted [s] (the middle of the run): the sensitivities
#: cost one Jacobian of the dynamics per RK4 stage and sample. 3 s of a 4 s run
#: (docs/identification.md, MuJoCo, noise 1e-5 rad): Bxi within 0.56 % on halfstep13
#: (2.65 % on 1.5 s), within 1 % on halfstep13_soft (6.0 %), in 1.4-2.8 times the time
WINDOW = 3.0
#: Gauss–Newton stops when no parameter moves by more than this many of its standard
#: deviations (and the intervals join to 10 % of the noise)
STEP_TOLERANCE = 1e-2


class _Sensitivities:
    """The dynamics ``f(x, u, p_id)`` and its Jacobian in ``(x, p_id)``, mapped over the
    shooting intervals, with ``p_id`` the identified numbers (C, Bxi of the elastic
    joints, and the mass scale)."""

    def __init__(self, model, elastic: np.ndarray, mass_scale: bool, batch: int):
        nx, nu = model.nx, model.nu
        n = model.n
        ne = len(elastic)
        x = ca.SX.sym("x", nx)
        u = ca.SX.sym("u", nu)
        pid = ca.SX.sym("p", 2 * ne + int(mass_scale))
        p = ca.SX(ca.DM(np.asarray(model.parameters, float)))
        C = [p[i] for i in range(p.shape[0])]
        for k, i in enumerate(elastic):
            C[i] = pid[k]
            C[n + i] = pid[ne + k]
        if mass_scale:
            s = pid[2 * ne]
            for i, ty in enumerate(model.types):
                if ty in ("AE", "LE"):
                    C[i] = C[i] / s
                    C[n + i] = C[n + i] / s
            off = 3 * n + 2 * model.nu
            for k in range(model.nu):
                C[off + k] = C[off + k] * s
        pf = ca.vertcat(*C)
        sd = model.parametric["state_derivative"]
        args = [x, u] + ([ca.DM.zeros(6)] if model.force_point is not None else []) + [pf]
        f = sd(*args)
        J = ca.jacobian(f, ca.vertcat(x, pid))
        fun = ca.Function("oe_dynamics_jac", [x, u, pid], [f, J])
        only = ca.Function("oe_dynamics", [x, u, pid], [f])
        from flexitraj.common.compiled import LARGE_FLAGS, compile_functions
        lib = compile_functions([fun, only], f"oe_{model.structure_key[:16]}_{pid.shape[0]}",
                                flags=LARGE_FLAGS, folder="identification")
        if lib is not None:
            fun, only = lib["oe_dynamics_jac"], lib["oe_dynamics"]
        self.fj = fun.map(batch, "serial")
        self.f = only.map(batch, "serial")
        self.nx, self.np = nx, int(pid.shape[0])

    def __call__(self, X, U, p):
        """``f`` (B, nx) and ``J`` (B, nx, nx + np) at the rows of ``X`` (B, nx), ``U``."""
        f, J = self.fj(X.T, U.T, p)
        f = np.array(f).T
        J = np.array(J).reshape(self.nx, -1, self.nx + self.np)
        return f, np.transpose(J, (1, 0, 2))

    def rate(self, X, U, p):
        """``f`` (B, nx) alone."""
        return np.array(self.f(X.T, U.T, p)).T


def _simulate(sens, S0, U, p, ns, dt):
    """RK4 with ``ns`` substeps per period from every node ``S0`` (B, nx) over the inputs
    ``U`` (B, M, nu): the states (B, M + 1, nx) and their sensitivities to
    ``(s_i, p)`` (B, M + 1, nx, nx + np)."""
    B, M, _ = U.shape
    nx, npar = sens.nx, sens.np
    X = np.empty((B, M + 1, nx))
    D = np.empty((B, M + 1, nx, nx + npar))
    x = S0.copy()
    d = np.zeros((B, nx, nx + npar))
    d[:, :, :nx] = np.eye(nx)
    X[:, 0], D[:, 0] = x, d
    h = dt / ns
    E = np.zeros((nx + npar, nx + npar))
    E[nx:, nx:] = np.eye(npar)       # d(p)/d(s, p)
    dp = np.zeros((B, npar, nx + npar))
    dp[:, :, nx:] = np.eye(npar)
    for k in range(M):
        u = U[:, k]
        for _ in range(ns):
            # the states by RK4; their sensitivities by RK4 of the variational equation
            # with the Jacobian of the substep's start held over it
            k1, J1 = sens(x, u, p)
            Jx, Jp = J1[:, :, :nx], J1[:, :, nx:] @ dp
            g1 = Jx @ d + Jp
            k2 = sens.rate(x + 0.5 * h * k1, u, p)
            g2 = Jx @ (d + 0.5 * h * g1) + Jp
            k3 = sens.rate(x + 0.5 * h * k2, u, p)
            g3 = Jx @ (d + 0.5 * h * g2) + Jp
            k4 = sens.rate(x + h * k3, u, p)
            g4 = Jx @ (d + h * g3) + Jp
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            d = d + h / 6 * (g1 + 2 * g2 + 2 * g3 + g4)
        X[:, k + 1], D[:, k + 1] = x, d
    return X, D


def _parameter_std(lu, size, offset, npar, pref, R, nx) -> np.ndarray:
    """The parameters' standard deviations: the parameter block of the inverse of the
    (whitened) KKT matrix factored in ``lu``, times the residuals' variance
    ``|R|² / (residuals - nx - npar)`` (the free unknowns: one state and the
    parameters; continuity fixes the other nodes)."""
    dof = max(1, R.size - (nx + npar))
    E = np.zeros((size, npar))
    E[offset + np.arange(npar), np.arange(npar)] = 1.0
    cov = lu.solve(E)[offset:offset + npar] * np.outer(pref, pref) * (float(np.sum(R ** 2)) / dof)
    return np.sqrt(np.maximum(np.diag(cov), 0.0))


def output_error(problem, data, *, model, start, mass_scale: bool = False,
                 max_iterations: int = 20, interval: float = INTERVAL,
                 window: float | None = WINDOW, substeps: int | None = None,
                 verbose: bool = False) -> dict:
    """Output-error identification (module docstring); returns the fields of an
    :class:`~flexitraj.identification.result.IdentificationResult`.

    Parameters
    ----------
    problem : Problem
    data : Measurements
    model : ElasticModel
        The problem's model (masses, geometry, motors, rest angles).
    start : list of JointEstimate
        The first guess (least squares); a joint not identified there starts from the
        problem's values.
    mass_scale : bool
        Also fit one factor on every link mass and inertia.
    max_iterations : int
    interval : float
        Shooting interval [s].
    window : float, optional
        Fit the middle ``window`` seconds of the data only (default :data:`WINDOW`;
        None: all but 0.1 s at each end).
    substeps : int, optional
        RK4 substeps per control period (default: the spectral-radius rule on the
        model at the data's first state).
    verbose : bool
        A line per iteration.
    """
    from scipy.sparse import coo_matrix, csc_matrix
    from scipy.sparse.linalg import splu
    from flexitraj.simulation.closed_loop import choose_substeps, spectral_radius
    wall0 = time.perf_counter()
    dt = data.dt
    n, nx = model.n, model.nx
    ae = model.motor_is_AE
    elastic = np.array([i for i, t in enumerate(model.types) if t in ("AE", "LE")], int)
    ne = len(elastic)
    first = {j.joint: j for j in start}
    p0 = []
    for i in elastic:
        nm = model.joint_names[i]
        j = first.get(nm)
        good = j is not None and j.identified and j.damping > 0
        p0.append((j.stiffness, j.damping) if good else (model.stiffness[i], model.damping[i]))
    p = np.array([c for c, _ in p0] + [b for _, b in p0] + ([1.0] if mass_scale else []))
    pref = np.abs(p).copy()
    # the data: the fitted window, the measured outputs, the noise
    M_all = len(data.t)
    k_lo = int(round(0.1 / dt))
    k_hi = M_all - 1 - k_lo
    if window is not None:
        mid = (k_lo + k_hi) // 2
        half = int(round(0.5 * window / dt))
        k_lo, k_hi = max(k_lo, mid - half), min(k_hi, mid + half)
    Mi = max(1, int(round(interval / dt)))
    Ns = (k_hi - k_lo) // Mi
    if Ns < 2:
        from flexitraj.errors import ProblemError
        raise ProblemError(f"too short for output error: {M_all} samples leave fewer than "
                           f"two shooting intervals of {interval:g} s", field="t")
    k_hi = k_lo + Ns * Mi
    q_m = np.asarray(data.q, float)
    th_m = np.asarray(data.theta, float)[:, ae]
    Y = np.hstack([q_m, th_m])                         # (M_all, ny)
    sigma = data.noise if data.noise > 0 else encoder_noise(Y)
    sigma = max(sigma, 1e-9)
    U = np.asarray(data.u, float)
    # first guess of the nodes: the filtered encoders and their rates
    qf = lowpass(q_m, dt, 40.0)
    thf = lowpass(th_m, dt, 40.0)
    dqf, _ = derivatives(qf, dt)
    dthf, _ = derivatives(thf, dt)
    nodes = k_lo + Mi * np.arange(Ns)
    S = np.hstack([qf[nodes], dqf[nodes], thf[nodes], dthf[nodes]])
    Ub = np.stack([U[k:k + Mi] for k in nodes])        # (Ns, Mi, nu)
    Yb = np.stack([Y[k:k + Mi + 1] for k in nodes])    # (Ns, Mi + 1, ny)
    if substeps is None:
        rho = spectral_radius(model, S[:1], U[nodes[:1]])
        substeps = choose_substeps(rho, dt)
    sens = _Sensitivities(model, elastic, mass_scale, Ns)
    npar = sens.np
    ny = Y.shape[1]
    Cout = np.zeros((ny, nx))
    Cout[:n, :n] = np.eye(n)
    Cout[n:, 2 * n:2 * n + model.n_theta] = np.eye(model.n_theta)

    def evaluate(S, p):
        with np.errstate(over="ignore", invalid="ignore"):   # a diverging trial step
            X, D = _simulate(sens, S, Ub, p, substeps, dt)
        R = (X[:, :Mi] @ Cout.T - Yb[:, :Mi]) / sigma          # (Ns, Mi, ny)
        defect = X[:-1, Mi] - S[1:]                            # (Ns - 1, nx)
        return X, D, R, defect

    pos = np.r_[np.arange(n), 2 * n + np.arange(model.n_theta)]
    vel = np.setdiff1d(np.arange(nx), pos)

    def joined(defect) -> bool:
        """Whether the intervals join: the defects' effect on the next interval's angles
        (the angle defect plus the rate defect over an interval) below 10 % of the noise."""
        d = np.abs(defect)
        return float(np.max(d[:, pos]) + Mi * dt * np.max(d[:, vel])) < 0.1 * sigma

    def merit(R, defect, rho):
        return float(np.sum(R ** 2)), float(rho * np.sum(np.abs(defect)))

    X, D, R, defect = evaluate(S, p)
    rho_m = 1.0
    status, message, it = "failed", "", 0
    last_rel = np.inf
    for it in range(1, max_iterations + 1):
        # the linearized problem: min |R + Js ds_i + Jp dp|² s.t. A_i ds_i + B_i dp - ds_{i+1} = -d_i
        Jx = np.einsum("yx,bkxz->bkyz", Cout, D[:, :Mi]) / sigma   # (Ns, Mi, ny, nx + np)
        Jx[..., nx:] *= pref                                        # scaled parameters
        nz = Ns * nx + npar
        g = np.zeros(nz)
        rows, cols, vals = [], [], []
        Hpp = np.zeros((npar, npar))
        for i in range(Ns):
            Ji = Jx[i].reshape(Mi * ny, nx + npar)
            ri = R[i].reshape(-1)
            JtJ = Ji.T @ Ji
            sl = np.arange(i * nx, (i + 1) * nx)
            pl = np.arange(Ns * nx, nz)
            idx = np.concatenate([sl, pl])
            gi = Ji.T @ ri
            g[idx] += gi
            blk = JtJ.copy()
            blk[nx:, nx:] = 0.0
            Hpp += JtJ[nx:, nx:]
            ii, jj = np.meshgrid(idx, idx, indexing="ij")
            rows.append(ii.ravel())
            cols.append(jj.ravel())
            vals.append(blk.ravel())
        pl = np.arange(Ns * nx, nz)
        ii, jj = np.meshgrid(pl, pl, indexing="ij")
        rows.append(ii.ravel())
        cols.append(jj.ravel())
        vals.append(Hpp.ravel())
        nc = (Ns - 1) * nx
        for i in range(Ns - 1):
            A = D[i, Mi, :, :nx]
            Bp = D[i, Mi, :, nx:] * pref
            ci = nz + i * nx + np.arange(nx)
            for blk, c0 in ((A, i * nx), (-np.eye(nx), (i + 1) * nx)):
                a, b = np.meshgrid(ci, c0 + np.arange(nx), indexing="ij")
                rows += [a.ravel(), b.ravel()]
                cols += [b.ravel(), a.ravel()]
                vals += [blk.ravel(), blk.ravel()]
            a, b = np.meshgrid(ci, pl, indexing="ij")
            rows += [a.ravel(), b.ravel()]
            cols += [b.ravel(), a.ravel()]
            vals += [Bp.ravel(), Bp.ravel()]
        K = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(nz + nc, nz + nc))
        K = csc_matrix(K)
        # a tiny regularization of the nodes keeps the KKT matrix regular
        K = K + csc_matrix(coo_matrix((np.full(Ns * nx, 1e-10), (np.arange(Ns * nx),) * 2),
                                      shape=K.shape))
        rhs = np.concatenate([-g, -defect.reshape(-1)])
        lu = splu(K)
        z = lu.solve(rhs)
        dS = z[:Ns * nx].reshape(Ns, nx)
        dp = z[Ns * nx:nz] * pref
        lam = z[nz:]
        rho_m = max(rho_m, 2.0 * float(np.max(np.abs(lam))) if lam.size else 1.0)
        sd = _parameter_std(lu, K.shape[0], Ns * nx, npar, pref, R, nx)
        c0, v0 = merit(R, defect, rho_m)
        # a trust region: no parameter moves by more than MAX_STEP of itself at once
        step = min(1.0, MAX_STEP / max(float(np.max(np.abs(dp) / np.abs(p))), 1e-300))
        for _ in range(12):
            S1, p1 = S + step * dS, p + step * dp
            if np.all(p1 > 0):
                X1, D1, R1, d1 = evaluate(S1, p1)
                c1, v1 = merit(R1, d1, rho_m)
                if np.isfinite(c1 + v1) and c1 + v1 <= c0 + v0 + 1e-12 * (c0 + 1):
                    break
            step *= 0.5
        else:
            # at the noise floor the merit no longer decreases measurably: converged if
            # the last step was already statistically insignificant
            if last_rel < 10 * STEP_TOLERANCE and joined(defect):
                status = "ok"
                message = (f"converged in {it - 1} Gauss–Newton iterations (no further "
                           "decrease of the merit)")
            else:
                message = "no step decreased the merit function"
            break
        S, p, X, D, R, defect = S1, p1, X1, D1, R1, d1
        rel = float(np.max(np.abs(step * dp) / np.maximum(sd, 1e-300)))
        last_rel = rel
        if verbose:
            print(f"  output error {it:2d}: cost {c1:.6g}, continuity "
                  f"{np.max(np.abs(defect)):.2e}, step {step:g}, max |dp|/std {rel:.2e}")
        if rel < STEP_TOLERANCE and joined(defect):
            status = "ok"
            message = f"converged in {it} Gauss–Newton iterations"
            break
    else:
        message = f"not converged in {max_iterations} Gauss–Newton iterations"
    sd = _parameter_std(lu, K.shape[0], Ns * nx, npar, pref, R, nx)
    joints, fits = [], {}
    resid = R * sigma
    t_fit = np.concatenate([data.t[k:k + Mi] for k in nodes])
    pred = (X[:, :Mi] @ Cout.T).reshape(-1, ny)
    meas = Yb[:, :Mi].reshape(-1, ny)
    for k, i in enumerate(elastic):
        nm = model.joint_names[i]
        C, Bx = float(p[k]), float(p[ne + k])
        r = resid[:, :, i].reshape(-1)
        den = float(np.sum((meas[:, i] - meas[:, i].mean()) ** 2))
        ok = status == "ok" and well_determined(C, sd[k], Bx, sd[ne + k])
        joints.append(JointEstimate(
            joint=nm, type=model.types[i], equation="output-error", stiffness=C, damping=Bx,
            stiffness_std=float(sd[k]), damping_std=float(sd[ne + k]),
            nominal_stiffness=float(model.stiffness[i]), nominal_damping=float(model.damping[i]),
            residual_rms=float(np.sqrt(np.mean(r ** 2))),
            fit_ratio=1.0 - float(r @ r) / den if den > 0 else float("nan"),
            rows=int(r.size), identified=bool(ok)))
        fits[nm] = (t_fit, meas[:, i], pred[:, i])
    if status == "ok" and not all(j.identified for j in joints):
        status = "partial"
        message += "; not identified: " + ", ".join(j.joint for j in joints if not j.identified)
    message += (f" ({Ns} shooting intervals of {Mi * dt:g} s, RK4 x {substeps}, "
                f"noise {sigma:.3g} rad, {time.perf_counter() - wall0:.3g} s)")
    return dict(method="output-error", status=status, message=message, joints=tuple(joints),
                mass_scale=float(p[2 * ne]) if mass_scale else 1.0,
                mass_scale_std=float(sd[2 * ne]) if mass_scale else 0.0, fits=fits,
                iterations=it)
