"""A mechanical trajectory optimization problem, its NLP and the IPOPT solve.

:class:`MechanicalOCP` is the *problem*: coordinates ``q`` with velocities and
accelerations, a running cost and path constraints as functions of ``(q, v, a)``,
bounds, fixed boundary values. :meth:`MechanicalOCP.transcribe` applies a
:class:`~flexitraj.ocp.transcription.Collocation` and returns an :class:`NLP`
(the flat decision vector, its :class:`Layout`, constraint vector and bounds);
:func:`solve_nlp` runs IPOPT (MUMPS, exact Hessian) and returns an
:class:`NLPResult` with IPOPT's status, never hiding a failure.

Per-point functions are built once as SX functions and ``map``-ped over the grid.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .transcription import Collocation, Layout


@dataclass(frozen=True)
class PathConstraint:
    """``lb <= fn(q, v, a) <= ub`` at every collocation point (and, if ``interior``,
    also at the scheme's interior points between them)."""

    name: str
    fn: ca.Function
    lb: np.ndarray
    ub: np.ndarray
    interior: bool = False


@dataclass(frozen=True)
class PointConstraint:
    """``lb <= fn(q, v, a) <= ub`` at one collocation point ``index``."""

    name: str
    index: int
    fn: ca.Function
    lb: np.ndarray
    ub: np.ndarray


def _fuse(cost: ca.Function, cons: list, n: int):
    """One SX function per point: (q, v, a) -> (L, g_all) sharing subexpressions,
    and one for the interior points: (q, v, a) -> g_interior."""
    q, v, a = ca.SX.sym("q", n), ca.SX.sym("v", n), ca.SX.sym("a", n)
    L = cost(q, v, a)
    g = [c.fn(q, v, a) for c in cons]
    gi = [c.fn(q, v, a) for c in cons if c.interior]
    node = ca.Function("node", [q, v, a], [L, ca.vertcat(*g) if g else ca.SX.zeros(0)])
    inner = ca.Function("inner", [q, v, a], [ca.vertcat(*gi) if gi else ca.SX.zeros(0)])
    return node, inner


@dataclass
class MechanicalOCP:
    """A trajectory optimization problem in implicit (inverse-dynamics) form.

    Parameters
    ----------
    n : int
        Number of coordinates.
    cost : casadi.Function
        Running cost ``L(q, v, a)`` (scalar), integrated over [0, T].
    constraints : list of PathConstraint
    point_constraints : list of PointConstraint
    q_bounds, v_bounds, a_bounds : (lb, ub) pairs of (n,) arrays, optional
    fixed : dict
        ``{("q" | "v" | "a", "start" | "end"): (n,) values}``.
    static_ends : bool
        Also require zero jerk at both ends (Hermite–Simpson only): the
        acceleration interpolant starts and ends with zero slope.

    Notes
    -----
    The cost and all path constraints are fused into one SX function per point
    (one inverse-dynamics evaluation shared by all of them), ``map``-ped over the
    grid, so the NLP's derivative code contains each per-point derivative once.
    """

    n: int
    cost: ca.Function
    constraints: list = field(default_factory=list)
    point_constraints: list = field(default_factory=list)
    q_bounds: tuple | None = None
    v_bounds: tuple | None = None
    a_bounds: tuple | None = None
    fixed: dict = field(default_factory=dict)
    static_ends: bool = False
    names: tuple = ()

    def transcribe(self, colloc: Collocation) -> "NLP":
        n, K = self.n, colloc.n_points
        layout = Layout.of({"q": (n, K), "v": (n, K), "a": (n, K)})
        z = ca.MX.sym("z", layout.size)
        Z = layout.unpack(z)
        q, v, a = Z["q"], Z["v"], Z["a"]
        g, lbg, ubg, gnames = [], [], [], []

        def add(expr, lb, ub, names):
            expr = ca.vec(expr)
            m = expr.shape[0]
            g.append(expr)
            lbg.append(np.broadcast_to(lb, (m,)) if np.ndim(lb) == 0 else np.asarray(lb, float).ravel())
            ubg.append(np.broadcast_to(ub, (m,)) if np.ndim(ub) == 0 else np.asarray(ub, float).ravel())
            gnames.extend([names] * m if isinstance(names, str) else list(names))

        add(colloc.defects(q, v, a), 0.0, 0.0, "collocation")
        node, inner = _fuse(self.cost, self.constraints, n)
        L, G = node.map(K)(q, v, a)
        if self.constraints:
            lb = np.concatenate([c.lb for c in self.constraints])
            ub = np.concatenate([c.ub for c in self.constraints])
            rows = [c.name for c in self.constraints for _ in range(len(c.lb))]
            add(G, np.tile(lb, K), np.tile(ub, K), rows * K)
        interior = [c for c in self.constraints if c.interior]
        if interior:
            lb = np.concatenate([c.lb for c in interior])
            ub = np.concatenate([c.ub for c in interior])
            rows = [c.name + " (between points)" for c in interior for _ in range(len(c.lb))]
            fmap = inner.map(colloc.N)
            for frac in colloc.interior_fractions():
                qi, vi, ai = colloc.interior(q, v, a, float(frac))
                add(fmap(qi, vi, ai), np.tile(lb, colloc.N), np.tile(ub, colloc.N),
                    rows * colloc.N)
        for pc in self.point_constraints:
            i = pc.index
            add(pc.fn(q[:, i], v[:, i], a[:, i]), pc.lb, pc.ub, pc.name)
        if self.static_ends and colloc.hs:
            add(a[:, 1] - a[:, 2] / 4, 0.0, 0.0, "static start (zero jerk)")
            add(a[:, -2] - a[:, -3] / 4, 0.0, 0.0, "static end (zero jerk)")
        J = ca.dot(ca.vec(L), ca.DM(colloc.weights))
        lb = {}
        ub = {}
        for key, bnd in (("q", self.q_bounds), ("v", self.v_bounds), ("a", self.a_bounds)):
            lo = np.full((n, K), -np.inf)
            hi = np.full((n, K), np.inf)
            if bnd is not None:
                lo[:] = np.asarray(bnd[0], float)[:, None]
                hi[:] = np.asarray(bnd[1], float)[:, None]
            for (name, end), val in self.fixed.items():
                if name == key:
                    col = 0 if end == "start" else K - 1
                    lo[:, col] = val
                    hi[:, col] = val
            lb[key], ub[key] = lo, hi
        return NLP(z=z, f=J, g=ca.vertcat(*g), lbz=layout.pack(lb), ubz=layout.pack(ub),
                   lbg=np.concatenate(lbg), ubg=np.concatenate(ubg), layout=layout,
                   colloc=colloc, gnames=tuple(gnames))


@dataclass
class NLP:
    """The transcribed nonlinear program ``min f(z) s.t. lbg <= g(z) <= ubg, lbz <= z <= ubz``."""

    z: ca.MX
    f: ca.MX
    g: ca.MX
    lbz: np.ndarray
    ubz: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    layout: Layout
    colloc: Collocation
    gnames: tuple

    def violation(self, zval) -> tuple[float, str]:
        """Largest constraint violation at ``zval`` and the name of its constraint."""
        gf = ca.Function("g", [self.z], [self.g])
        gv = np.array(gf(zval)).ravel()
        viol = np.maximum(self.lbg - gv, 0) + np.maximum(gv - self.ubg, 0)
        zv = np.maximum(self.lbz - zval, 0) + np.maximum(zval - self.ubz, 0)
        if viol.size and viol.max() >= (zv.max() if zv.size else 0):
            i = int(np.argmax(viol))
            return float(viol[i]), self.gnames[i]
        return (float(zv.max()) if zv.size else 0.0), "variable bounds"


@dataclass
class NLPResult:
    """Outcome of :func:`solve_nlp` (like scipy's OptimizeResult)."""

    success: bool
    status: str
    message: str
    z: np.ndarray
    values: dict
    objective: float
    iterations: int
    solve_time: float
    build_time: float
    max_violation: float
    worst_constraint: str


def solve_nlp(nlp: NLP, *, guess: np.ndarray, verbose: bool = True,
              max_iter: int = 1000, tol: float = 1e-8, expand: bool = True,
              options: dict | None = None, label: str = "") -> NLPResult:
    """Solve an :class:`NLP` with IPOPT (MUMPS, exact Hessian).

    Progress (one line per IPOPT iteration) is printed when ``verbose``.
    """
    t0 = time.perf_counter()
    opts = {"ipopt.linear_solver": "mumps", "ipopt.max_iter": int(max_iter), "ipopt.tol": tol,
            "ipopt.print_level": 5 if verbose else 0, "ipopt.sb": "yes", "print_time": False,
            "ipopt.print_frequency_iter": 1, "ipopt.mu_strategy": "adaptive",
            "expand": expand}
    if options:
        opts.update(options)
    solver = ca.nlpsol("solver", "ipopt", {"x": nlp.z, "f": nlp.f, "g": nlp.g}, opts)
    build = time.perf_counter() - t0
    if verbose:
        print(f"{label}NLP: {nlp.layout.size} variables, {nlp.g.shape[0]} constraints, "
              f"built in {build:.2f} s", flush=True)
    t1 = time.perf_counter()
    sol = solver(x0=guess, lbx=nlp.lbz, ubx=nlp.ubz, lbg=nlp.lbg, ubg=nlp.ubg)
    solve_time = time.perf_counter() - t1
    sys.stdout.flush()
    stats = solver.stats()
    z = np.array(sol["x"]).ravel()
    status = stats.get("return_status", "unknown")
    success = bool(stats.get("success", False))
    viol, worst = nlp.violation(z)
    return NLPResult(success=success, status=status,
                     message=f"IPOPT: {status} after {stats.get('iter_count', -1)} iterations",
                     z=z, values=nlp.layout.unpack(z), objective=float(sol["f"]),
                     iterations=int(stats.get("iter_count", -1)), solve_time=solve_time,
                     build_time=build, max_violation=viol, worst_constraint=worst)
