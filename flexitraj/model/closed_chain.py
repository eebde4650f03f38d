"""The robot in double support: its elastic dynamics with the second sole held on the ground.

A double support is the robot rooted at one sole (the model built with its other sole as
the force point, :func:`flexitraj.model.dynamics.build_model`) whose other sole is held by
the ground. :class:`ClosedChainModel` is that plant: an :class:`~flexitraj.ElasticModel`
without the force input, whose forward dynamics solve for the other sole's wrench ``F``
that keeps the sole where the ground holds it.

The constraint
--------------
The held directions are ``rows``, a subset of the six of the closed chain of the walk's
NLP (:func:`flexitraj.ocp.tasks.walk.closure_rows`): the sole point's ``x, y, z`` and the
entries ``R[0, 2]`` (pitch), ``R[1, 2]`` (roll) and ``R[1, 0]`` (yaw) of the sole frame's
rotation relative to the standing pose, ``g(q) = c(q) - c*`` with the targets ``c*``
(where the sole was put down) the last six entries of :attr:`parameters`. The
forward dynamics are affine in ``F``: ``ddq = ddq_0 + A F`` (``A = dddq/dF``, the
articulated-body algorithm's own). The wrench acts along the held directions,
``F = T^T mu`` with ``T`` the map from the sole's twist (velocity of its point, angular
velocity; ground frame) to the rates of the rows, so that its generalized force is
``J_g^T mu`` (``J_g = T J_sole``, the rows' Jacobian). ``mu`` makes the rows' acceleration
that of a critically damped error (Baumgarte's stabilization):

    g'' = J_g ddq + (dJ_g/dt) dq = -2 omega g' - omega^2 g

a ``k x k`` linear system ``(J_g A T^T) mu = ...`` whose matrix is ``-J_g H^-1 J_g^T``
(``H`` the inertia with the rigid motors' armature), negative definite where the rows
are independent. ``omega`` (:data:`OMEGA`) only damps round-off and the error where a
sole is put down: on an exact start the rows stay at zero to the integrator's accuracy.

Outputs
-------
``parametric["state_derivative"](x, u, p)`` and ``parametric["closure_wrench"](x, u, p)``
(the other sole's ``F``: the robot's wrench on the ground there, force and moment about
the sole point, ground frame), and :meth:`ClosedChainModel.post_expression`, the symbolic
``ddq, P, wrench`` of the closed loop (the wrench of both feet, moments about the
origin: its ZMP is the robot's).

Its force point is the held sole, so that it has the signature of the base model
everywhere (the closed loop, the linearizations, the equilibrium): the ``F`` input of its
``state_derivative`` is ignored, the wrench there being the constraint's. The plain
functions it shares with the base (``zmp``, ``load_and_wrench``, ...) take ``F`` as an
input like the base's: given :meth:`closure_wrench`, they give the root sole's wrench.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from flexitraj.common.cache import LRUCache
from flexitraj.model.dynamics import ElasticModel, _BoundFunctions, armature, total_wrench

#: The six directions a closed chain may hold, in the order of the targets.
ROWS = ("x", "y", "z", "pitch (flat)", "roll (flat)", "yaw")

OMEGA = 200.0
"""Baumgarte's rate [1/s] of the held rows' error (critically damped): well below the
stiff modes of the springs (up to 1e4 1/s on walk13), so it does not change the substeps,
and fast against a double support (0.15 s)."""

#: the symbolic functions per (structure, sole, rows, omega): bounded
_FUNCTIONS = LRUCache(16)


def _skew(w):
    return ca.vertcat(ca.horzcat(0, -w[2], w[1]), ca.horzcat(w[2], 0, -w[0]),
                      ca.horzcat(-w[1], w[0], 0))


def held_values(model: ElasticModel, q, sole: str) -> np.ndarray:
    """The six candidate rows' values ``c(q)`` (6,) at the posture ``q`` (n,) ((m, 6) at
    postures (m, n)): the sole point [m] and the rotation entries of :data:`ROWS`."""
    key = ("held", model.structure_key, sole)
    f = _FUNCTIONS.get(key)
    if f is None:
        f = _FUNCTIONS[key] = _candidates(model, sole)
    return np.asarray(model.evaluate(f, np.asarray(q, float)), float)


def _candidate_expressions(model: ElasticModel, q, sole: str):
    frame = model.robot.point(sole).joint
    kj = model.frame_names.index(frame)
    R = model.casadi["frames"](q)[2 * kj]
    R0 = model.frame(np.zeros(model.n), frame)[:3, :3]
    R = R @ ca.DM(R0.T)
    p = model.casadi["points"](q)[:, model.point_names.index(sole)]
    return p, R, [p[0], p[1], p[2], R[0, 2], R[1, 2], R[1, 0]]


def _candidates(model: ElasticModel, sole: str) -> ca.Function:
    q = ca.SX.sym("q", model.n)
    _, _, c = _candidate_expressions(model, q, sole)
    return ca.Function("held", [q], [ca.vertcat(*c)])


def _functions(base: ElasticModel, sole: str, rows: tuple, omega: float) -> dict:
    key = (base.structure_key, sole, rows, float(omega))
    hit = _FUNCTIONS.get(key)
    if hit is not None:
        return hit
    n = base.n
    f = base.parametric["state_derivative"]
    x = ca.SX.sym("x", base.nx)
    u = ca.SX.sym("u", base.nu)
    p0 = ca.SX.sym("p0", base.parameters.size)
    tgt = ca.SX.sym("target", 6)
    F = ca.SX.sym("F", 6)
    q, dq = x[:n], x[n:2 * n]
    dx = f(x, u, F, p0)
    dx0 = ca.substitute(dx, F, ca.DM.zeros(6))
    A = ca.jacobian(dx[n:2 * n], F)                 # exact: the dynamics are affine in F
    pnt, R, cand = _candidate_expressions(base, q, sole)
    idx = [ROWS.index(r) for r in rows]
    g = ca.vertcat(*[cand[i] - tgt[i] for i in idx])
    Jg = ca.jacobian(g, q)
    gd = Jg @ dq
    bias = ca.jacobian(gd, q) @ dq                    # (dJ_g/dt) dq
    w = ca.SX.sym("w", 3)                             # the sole's angular velocity
    Rdot = _skew(w) @ R
    T = ca.SX.zeros(len(idx), 6)
    for r, i in enumerate(idx):
        if i < 3:
            T[r, i] = 1.0
        else:
            ij = {3: (0, 2), 4: (1, 2), 5: (1, 0)}[i]
            T[r, 3:6] = ca.jacobian(Rdot[ij[0], ij[1]], w)
    G = Jg @ A @ T.T
    target = -2.0 * omega * gd - omega ** 2 * g
    mu = ca.solve(G, target - Jg @ dx0[n:2 * n] - bias)
    Fc = T.T @ mu
    ddq = dx0[n:2 * n] + A @ Fc
    dxc = ca.vertcat(dx0[:n], ddq, dx0[2 * n:])
    pp = ca.vertcat(p0, tgt)
    P, w_root = base.casadi["load_and_wrench"](q, dq, ddq, Fc)
    out = {
        # F (a push) is an input only for the signature of a model with a force point:
        # the wrench at the held sole is the constraint's
        "state_derivative": ca.Function("state_derivative_p", [x, u, F, pp], [dxc],
                                        ["x", "u", "F", "p"], ["dx"]),
        "closure_wrench": ca.Function("closure_wrench_p", [x, u, pp], [Fc],
                                      ["x", "u", "p"], ["F"]),
        "closed_post": ca.Function("closed_post_p", [x, u, pp],
                                   [ddq, P, total_wrench(w_root, Fc, pnt), Fc],
                                   ["x", "u", "p"], ["ddq", "P", "wrench", "F"]),
        "held_jacobian": ca.Function("held_jacobian", [q], [ca.jacobian(
            ca.vertcat(*[cand[i] for i in idx]), q)], ["q"], ["J"]),
        "energy": ca.Function("energy_p", [x, pp],
                              list(base.parametric["energy"](x, p0)), ["x", "p"],
                              ["kinetic", "potential"]),
    }
    _FUNCTIONS[key] = out
    return out


class ClosedChainModel(ElasticModel):
    """The plant of a double support (see the module docstring).

    Parameters
    ----------
    base : ElasticModel
        The robot rooted at its stance sole, built with ``force_point=sole``.
    sole : str
        The other sole's point.
    rows : tuple of str
        The held directions (:data:`ROWS`), e.g. those the walk's NLP kept.
    target : array_like (6,)
        The candidate rows' values where the ground holds the sole (:func:`held_values`
        of the touch-down posture, its height and tilt set to the floor's: 0).
    omega : float
        Baumgarte's rate [1/s].

    Its :attr:`parameters` are the base's followed by ``target``; its structure key
    names the sole and rows, so every double support on the same stance sole shares one
    compiled closed loop.
    """

    def __init__(self, base: ElasticModel, *, sole: str, rows: tuple, target,
                 omega: float = OMEGA):
        if base.force_point != sole:
            raise ValueError(f"the base model's force point is {base.force_point!r}, "
                             f"not the held sole {sole!r}")
        rows = tuple(rows)
        bad = [r for r in rows if r not in ROWS]
        if bad or not rows:
            raise ValueError(f"rows: expected some of {ROWS}, got {rows}")
        target = np.asarray(target, float).ravel()
        if target.shape != (6,):
            raise ValueError(f"target: expected 6 values ({', '.join(ROWS)}), got {target.shape}")
        par = _functions(base, sole, rows, omega)
        super().__init__(base.robot, base._rigid, base.structure, sole, 0.0,
                         parametric={k: par[k] for k in ("state_derivative", "energy",
                                                         "closure_wrench")},
                         key=f"{base.structure_key}:closed:{sole}:{','.join(rows)}:{omega:g}")
        self.base = base
        self.sole = sole
        self.rows = rows
        self.omega = float(omega)
        self.target = target
        self.parameters = np.concatenate([base.parameters, target])
        self.parameters.setflags(write=False)
        self.parameter_names = base.parameter_names + tuple(f"target:{r}" for r in ROWS)
        self.casadi = _BoundFunctions(self._rigid, self.parametric, self.parameters)
        self._post = par["closed_post"]
        self._held_jacobian = par["held_jacobian"]

    def post_expression(self, x, u, F, p, base=None):
        """``ddq, P, wrench`` (casadi expressions): accelerations, load torques and the
        wrench of both feet (moments about the origin), at the state ``x`` under ``u``
        for the parameters ``p``; ``F`` is ignored (the other sole's wrench is the
        constraint's, :meth:`closure_wrench`), and so is ``base`` (a double support stands
        on the floor at rest)."""
        ddq, P, w, _ = self._post(x, u, p)
        return ddq, P, w

    def with_target(self, target) -> "ClosedChainModel":
        """The same plant with the sole held at ``target`` (6,)."""
        return ClosedChainModel(self.base, sole=self.sole, rows=self.rows, target=target,
                                omega=self.omega)

    def closure_wrench(self, x, u) -> np.ndarray:
        """The other sole's wrench ``F`` (6,) [N, N m] at the state ``x`` under ``u``."""
        return self.evaluate("closure_wrench", x, u)

    def held_jacobian(self, q) -> np.ndarray:
        """The held rows' Jacobian ``J_g`` (k, n) at the posture ``q`` (n,)."""
        return np.asarray(self._held_jacobian(np.asarray(q, float)), float)

    def impact(self, x) -> np.ndarray:
        """The state (nx,) just after the sole is put down at the state ``x`` (nx,): a
        perfectly inelastic impact, ``dq+ = dq - H^-1 J_g^T (J_g H^-1 J_g^T)^-1 J_g dq``
        (``H`` with the rigid motors' armature): the held rows' velocity brought to zero
        by the velocity change of least kinetic energy (Gauss); the motor rotors behind
        springs keep their velocity (a spring passes no impulse)."""
        x = np.array(x, float)
        n = self.n
        x[n:2 * n] = self._project(x[:n], x[n:2 * n], rate=True)
        return x

    def _project(self, q, v, *, rate: bool) -> np.ndarray:
        """``v - H^-1 J_g^T (J_g H^-1 J_g^T)^-1 r`` at the posture ``q``, ``r = J_g v``
        (``rate``: a velocity) or ``r = g(q)`` (``v = q``: a Newton step of the posture):
        the smallest change in the kinetic-energy metric that meets the held rows."""
        H = np.asarray(self.mass_matrix(q), float) + np.diag(armature(self))
        J = self.held_jacobian(q)
        HiJ = np.linalg.solve(H, J.T)
        r = J @ v if rate else self.residual(q)
        return v - HiJ @ np.linalg.solve(J @ HiJ, r)

    def put_down(self, x, *, tol: float = 1e-12, max_iter: int = 20) -> np.ndarray:
        """The state (nx,) with its posture brought onto the held rows (``g(q) = 0``) by the
        smallest change in the kinetic-energy metric, ``dq = -H^-1 J_g^T (J_g H^-1
        J_g^T)^-1 g`` repeated (Newton): a sole that touches down a little tilted or off
        the floor is put down flat. The motor angles behind springs are kept.

        Raises
        ------
        SolverError
            The rows cannot be met (a posture out of reach).
        """
        from flexitraj.errors import SolverError
        x = np.array(x, float)
        n = self.n
        for _ in range(max_iter):
            g = self.residual(x[:n])
            if np.max(np.abs(g)) < tol:
                return x
            x[:n] = self._project(x[:n], x[:n], rate=False)
        if np.max(np.abs(self.residual(x[:n]))) < 1e3 * tol:
            return x
        raise SolverError(f"the sole {self.sole!r} cannot be put down on its held rows "
                          f"(residual {np.max(np.abs(self.residual(x[:n]))):.3g})",
                          status="put_down_failed")

    def residual(self, q) -> np.ndarray:
        """The held rows' errors ``g(q)`` [m, 1]."""
        c = held_values(self.base, q, self.sole)
        idx = [ROWS.index(r) for r in self.rows]
        return np.asarray(c, float)[..., idx] - self.target[idx]

    def __repr__(self) -> str:
        return f"ClosedChainModel({self.robot.name!r}, {self.sole!r} held: {', '.join(self.rows)})"
