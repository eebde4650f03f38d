"""A mechanical trajectory optimization problem, its NLP and the IPOPT solve.

:class:`MechanicalOCP` is the *problem*: coordinates ``q`` with velocities and
accelerations, one per-point function ``node(q, v, a) -> (L, G)`` giving the
running cost and the path-constraint rows, the bounds of those rows at every
point, variable bounds and fixed boundary values.
:meth:`MechanicalOCP.transcribe` applies a
:class:`~flexitraj.ocp.transcription.Collocation` and returns an :class:`NLP`.

Derivatives are *structured*: every nonlinear term of the NLP is the node
function at some linear combination ``W_k = M_k z`` of the decision vector
(collocation points select ``(q, v, a)``; points between them interpolate), and
the collocation defects are linear. So the gradient, the constraint Jacobian
and the Hessian of the Lagrangian are assembled from the node's own gradient,
Jacobian and Hessian (``M^T blockdiag(∇²ℓ_k) M``), which are generated once as
SX, compiled to C (cached on disk by a hash of the expressions; see
:mod:`flexitraj.common.compiled`) and ``map``-ped over the points. IPOPT (MUMPS)
gets these exact derivatives through casadi's ``grad_f``/``jac_g``/``hess_lag``.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.sparse as sp

from flexitraj.ocp.points import node_map, point_functions
from flexitraj.ocp.transcription import Collocation, Layout


@dataclass
class MechanicalOCP:
    """A trajectory optimization problem in implicit (inverse-dynamics) form.

    Parameters
    ----------
    n : int
        Number of coordinates.
    node : casadi.Function
        SX function ``(q, v, a) -> (L, G)``: running cost (integrated over
        [0, T]) and constraint rows (ng,).
    row_names : tuple of str
        A name per row of ``G`` (for diagnostics).
    bounds : callable
        ``bounds(colloc) -> (lb, ub, lb_between, ub_between)``: row bounds at the
        collocation points (ng × n_points) and at the interior points between
        them (ng × N·n_interior); use ±inf for rows not enforced somewhere.
    q_bounds, v_bounds, a_bounds : (lb, ub) pairs of (n,) arrays, optional
    fixed : dict
        ``{("q" | "v" | "a", "start" | "end"): (n,) values}``.
    static_ends : bool or tuple of {"start", "end"}
        Also require zero jerk at both ends (``True``) or at the ends named
        (Hermite–Simpson only; a phase of a walk is static only where the walk starts or
        ends).
    jerk_weight : float
        Adds ``jerk_weight * ∫|jerk|²`` (jerk of the acceleration interpolant) to
        the objective: smooth accelerations make the motor side of an elastic
        reference (which needs the jerk) smooth.
    driven : tuple of int
        Coordinates driven by their own dynamics rows (passive springs, LE joints).
        At the ends their acceleration is not fixed: at a static end the row at the
        end point already gives ``a = 0``, and fixing it too adds a linearly dependent
        constraint (measured on halfstep13_soft with the sole stiffness x 10 and x 100:
        IPOPT stopped at its iteration limit; 18 iterations without it).
    snap_weight : float
        Hermite–Simpson only: adds ``snap_weight * ∫|snap|²`` (the snap is constant in
        each interval): with a C³ motion it makes the jerk itself smooth, so that the
        optimum of the refined grid has no layer in the jerk (hence in ``u°``) at the
        ends.
    crackle_weight : float
        Hermite–Simpson only: adds ``crackle_weight * Σ (Δsnap)² / h`` over the interior
        knots (≈ ∫ of the squared derivative of the snap). The voltage of an AE motor
        follows the link's *snap* over the spring's time constant ``Bxi / C``
        (``θ̈ ≈ q̈ - H q⁗ / C``): a snap that jumps at the knots gives ``u°`` a
        quasi-step there.
    crackle_ends : bool
        Also penalize the jumps of the snap from rest into the first and out of the last
        interval (``Collocation.crackle_quadratic(ends=...)``).
    jerk_continuous : bool
        Hermite–Simpson only: also require the jerk (the derivative of the quadratic
        acceleration of each interval) to be continuous at every interior knot, on every
        coordinate not in ``driven``. ``q`` is then a C³ piecewise quartic: a chain of
        integrators ``q, v, a, jerk`` driven by a piecewise-constant snap, integrated
        exactly over each interval (one degree of freedom per coordinate and interval).
        The motor side of an elastic joint needs the jerk of ``q°``: with it continuous,
        ``u°`` is continuous.
    extra : int
        Number of extra per-point variables ``e`` (block ``"e"``, extra × n_points): with
        ``extra > 0`` the node is ``node(q, v, a, jerk, e) -> (L, G)``. A node with four
        inputs is ``node(q, v, a, jerk)``; with three, ``node(q, v, a)``. ``jerk`` at a
        point is the derivative of the scheme's acceleration interpolant (at a knot, of
        the interval that starts there; at ``T``, of the last one).
    e_bounds : (lb, ub) pair of (extra,) arrays, optional
        Bounds of ``e`` at every point, or (extra, n_points) arrays point by point.
    linear : callable, optional
        ``linear(colloc, Z) -> [(rows, lb, ub, name), ...]`` with ``Z`` the unpacked
        (physical) decision blocks: extra constraint rows, linear (affine) in ``z``,
        ``lb <= rows <= ub`` (scalars or arrays).
    squares : callable, optional
        ``squares(colloc, Z) -> [(rows, weights), ...]``: weighted squares
        ``Σ weights · rows²`` (rows a matrix linear in ``z``; weights ≥ 0, of the rows'
        shape or broadcast to it by numpy's rules) added to
        the objective; each row stays whole in one stage of a stage-wise transcription.
    quadratic : callable, optional
        ``quadratic(colloc, Z) -> scalar``, a quadratic form of ``z`` (no linear or
        constant part) added to the objective.
    driven_frequency : tuple of float
        Natural angular frequency [rad/s] of each ``driven`` coordinate. With
        ``static_ends``, its zero-jerk end row is kept only where the end interval
        resolves that mode (``omega h <= pi/2``): at a static end of the continuous
        motion the spring's jerk is zero too, reached over a layer of duration ~1/omega;
        on a grid that cannot resolve the layer the row would constrain the rest of the
        motion instead (measured: x 1000 sole stiffness, max|q° - q°_rigid| stuck at
        6.7e-3 rad with the row, 2.8e-3 without). Empty: every zero-jerk row is kept.
    """

    n: int
    node: ca.Function
    row_names: tuple = ()
    bounds: object = None
    q_bounds: tuple | None = None
    v_bounds: tuple | None = None
    a_bounds: tuple | None = None
    fixed: dict = field(default_factory=dict)
    static_ends: bool = False
    names: tuple = ()
    compile: bool = True
    jerk_weight: float = 0.0
    driven: tuple = ()
    driven_frequency: tuple = ()
    jerk_continuous: bool = False
    snap_weight: float = 0.0
    crackle_weight: float = 0.0
    crackle_ends: bool = True
    extra: int = 0
    e_bounds: tuple | None = None
    linear: object = None
    quadratic: object = None
    squares: object = None
    motor_side: object = None
    """The :class:`~flexitraj.ocp.motor_rows.MotorSide` of ``e``, if any (bookkeeping)."""
    parameters: object = None
    """Numeric values (np,) of the node's last input ``p`` (``None``: the node has none):
    the numbers of the task and the model, which the compiled per-point functions take
    at run time (:class:`~flexitraj.ocp.points.NodeParameters`)."""

    def __post_init__(self):
        bad = [i for i in self.driven if not 0 <= int(i) < self.n]
        if bad:
            raise ValueError(f"driven coordinates {bad} out of range 0..{self.n - 1}")
        if self.driven_frequency and len(self.driven_frequency) != len(self.driven):
            raise ValueError("driven_frequency needs one value per driven coordinate")
        n_in = self.node.n_in() - (self.parameters is not None)
        if (self.extra and n_in != 5) or (not self.extra and n_in not in (3, 4)):
            raise ValueError(f"a node of {n_in} inputs does not match extra = {self.extra}: "
                             "expected (q, v, a[, jerk]) or, with extra > 0, "
                             "(q, v, a, jerk, e)")

    @property
    def static_at(self) -> tuple:
        """The ends where the motion is static (``static_ends``)."""
        if self.static_ends is True:
            return ("start", "end")
        if isinstance(self.static_ends, str):
            return (self.static_ends,)
        return tuple(self.static_ends or ())

    @property
    def node_inputs(self) -> tuple:
        """Names of the node's inputs: ``("q", "v", "a"[, "j"[, "e"]])``."""
        return ("q", "v", "a", "j", "e")[:self.node.n_in() - (self.parameters is not None)]

    @property
    def n_parameters(self) -> int:
        """Length of the node's parameter input ``p`` (0 without one)."""
        return 0 if self.parameters is None else int(np.size(self.parameters))

    @property
    def node_width(self) -> int:
        """Length of the node's stacked input ``w``."""
        return sum(self.n if k != "e" else self.extra for k in self.node_inputs)

    def unresolved_driven(self, width: float) -> list[int]:
        """The driven coordinates whose mode an interval of ``width`` [s] does not
        resolve (``omega * width > pi / 2``)."""
        return [int(i) for i, w in zip(self.driven, self.driven_frequency)
                if w * width > np.pi / 2]

    @property
    def ng(self) -> int:
        return self.node.size1_out(1)

    def layout(self, colloc: Collocation) -> Layout:
        n, K = self.n, colloc.n_points
        shapes = {"q": (n, K), "v": (n, K), "a": (n, K)}
        if self.extra:
            shapes["e"] = (self.extra, K)
        return Layout.of(shapes)

    def guess(self, colloc: Collocation, q, v, a, e=None) -> np.ndarray:
        vals = {"q": q, "v": v, "a": a}
        if e is not None:
            vals["e"] = e
        return self.layout(colloc).pack(vals)

    def scale_from(self, colloc: Collocation, q, v, a, *, floor: float = 0.1) -> dict:
        """Variable scales from a guess (each n × n_points): per coordinate, the largest
        magnitude of its q, v and a, at least ``floor`` rad, ``floor / T`` rad/s and
        ``floor / T²`` rad/s²."""
        T = colloc.T
        out = {}
        for key, x, lo in (("q", q, floor), ("v", v, floor / T), ("a", a, floor / T ** 2)):
            out[key] = np.maximum(np.abs(np.asarray(x, float)).max(axis=1), lo)
        return out

    def pieces(self, colloc: Collocation, *, verbose: bool = False) -> "Pieces":
        """The NLP of this problem on ``colloc`` as physical sparse parts (no scaling):
        affine rows, the node map, the quadratic objective term, row and variable
        bounds and the compiled per-point functions. :meth:`transcribe` assembles them
        over the flat vector ``z``; :func:`~flexitraj.ocp.stagewise.transcribe_stagewise`
        over a stage-wise one."""
        t0 = time.perf_counter()
        n, K = self.n, colloc.n_points
        layout = self.layout(colloc)
        nz = layout.size
        # ---- linear parts: defects and static ends, as a constant sparse matrix
        zs = ca.MX.sym("z", nz)
        Z = layout.unpack(zs)
        lin = [colloc.defects(Z["q"], Z["v"], Z["a"])]
        lin_names = ["collocation"] * lin[0].shape[0]
        if self.static_ends and colloc.hs:
            a = Z["a"]
            for width, col, nm in ((colloc.widths[0], 1, "static start (zero jerk)"),
                                   (colloc.widths[-1], -2, "static end (zero jerk)")):
                if (col == 1 and "start" not in self.static_at) or (
                        col == -2 and "end" not in self.static_at):
                    continue
                free = set(self.unresolved_driven(float(width)))
                rows = [i for i in range(n) if i not in free]
                step = 1 if col == 1 else -1          # a_m - a_end_neighbour / 4
                lin.append(a[rows, col] - a[rows, col + step] / 4)
                lin_names += [nm] * len(rows)
        if self.jerk_continuous and colloc.hs and colloc.N > 1:
            rows = [i for i in range(n) if i not in set(int(d) for d in self.driven)]
            if rows:
                a = Z["a"][rows, :]
                h = colloc.widths
                for k in range(colloc.N - 1):     # jerk at the end of k = at the start of k + 1
                    i = 2 * k
                    left = (a[:, i] - 4 * a[:, i + 1] + 3 * a[:, i + 2]) / h[k]
                    right = (-3 * a[:, i + 2] + 4 * a[:, i + 3] - a[:, i + 4]) / h[k + 1]
                    lin.append((left - right) * h[k + 1])
                lin_names += [JERK_CONTINUITY] * (len(rows) * (colloc.N - 1))
        n_eq = sum(int(r.shape[0]) for r in lin)
        lin_lb, lin_ub = [np.zeros(n_eq)], [np.zeros(n_eq)]
        for expr, lo_, hi_, nm in (self.linear(colloc, Z) if self.linear else []):
            expr = ca.vec(expr)
            m = int(expr.shape[0])
            lin.append(expr)
            lin_lb.append(np.broadcast_to(np.asarray(lo_, float), (m,)).ravel())
            lin_ub.append(np.broadcast_to(np.asarray(hi_, float), (m,)).ravel())
            lin_names += [nm] * m
        lin_lb, lin_ub = np.concatenate(lin_lb), np.concatenate(lin_ub)
        lin = ca.vertcat(*lin)
        lin_f = ca.Function("D", [zs], [ca.jacobian(lin, zs), lin])
        D, d0 = lin_f(np.zeros(nz))
        d0 = np.array(ca.densify(d0)).ravel()           # affine rows: D z + d0
        # ---- node inputs W = M z
        M, n_between = node_map(colloc, layout, n, self.node_inputs, self.extra)
        weights = np.concatenate([colloc.weights, np.zeros(n_between)])
        # ---- compiled per-point functions (the numbers of the task and the model enter
        # as the runtime input p: one compiled library per structure)
        f_val, f_jac, f_hess, compile_time = point_functions(
            self.node, self.node_inputs, n, self.extra, np_=self.n_parameters,
            compile=self.compile, verbose=verbose)
        # the objective's squares: the penalties (also in Q as their matrices) and the
        # task's, each built once
        Rp, wp = self._square_rows(colloc, layout, penalties=True, task=False)
        Rs, ws = self._square_rows(colloc, layout, penalties=False, task=True)
        R, w = sp.vstack([Rp, Rs]).tocsr(), np.concatenate([wp, ws])
        Q_rest = self._quadratic_matrix(colloc, layout)
        Q = _from_dm(self._jerk_matrix(colloc, layout)) + Q_rest
        if Rs.shape[0]:
            Q = Q + Rs.T @ sp.diags(ws) @ Rs
        lb_pts, ub_pts, lb_btw, ub_btw = self.bounds(colloc)
        rn = list(self.row_names) or [f"row {i}" for i in range(self.ng)]
        Kt = K + n_between
        node_names = tuple(rn[i] + ("" if k < K else " (between points)")
                           for k in range(Kt) for i in range(self.ng))
        lbz, ubz = self._variable_bounds(colloc, layout)
        return Pieces(layout=layout, colloc=colloc, D=_from_dm(ca.DM(D)), d0=d0,
                      R=R, w=w, Q_rest=sp.csc_matrix(Q_rest),
                      lin_lb=lin_lb - d0, lin_ub=lin_ub - d0, lin_names=tuple(lin_names),
                      M=M, n_between=n_between, weights=weights, Q=sp.csc_matrix(Q),
                      node_lb=np.column_stack([lb_pts, lb_btw]),
                      node_ub=np.column_stack([ub_pts, ub_btw]), node_names=node_names,
                      lbz=lbz, ubz=ubz, f_val=f_val, f_jac=f_jac, f_hess=f_hess,
                      node_width=self.node_width, ng=self.ng,
                      parameters=(None if self.parameters is None
                                  else np.asarray(self.parameters, float)),
                      compile_time=compile_time, build_time=time.perf_counter() - t0)

    def transcribe(self, colloc: Collocation, *, verbose: bool = False,
                   scale: dict | None = None) -> "NLP":
        """The NLP of this problem on ``colloc``, over the flat vector ``z`` (points in
        time order, block by block: :meth:`layout`).

        ``scale`` (``{"q" | "v" | "a": (n,) or scalar}``, e.g. from :meth:`scale_from`)
        makes IPOPT work on ``z / s``: every decision variable divided by its scale
        (default 1). :class:`NLP` and :func:`solve_nlp` take and return physical values.
        """
        t0 = time.perf_counter()
        pc = self.pieces(colloc, verbose=verbose)
        n, K = self.n, colloc.n_points
        layout = pc.layout
        s_full = {k: np.repeat(np.broadcast_to(np.asarray(v, float),
                                               (self.extra if k == "e" else n,))[:, None],
                               K, axis=1)
                  for k, v in (scale or {}).items()}
        svec = layout.pack(s_full, 1.0)
        if not np.all(np.isfinite(svec) & (svec > 0)):
            raise ValueError("variable scales must be finite and > 0")
        Sd = sp.diags(svec)
        nlp = assemble(pc, D=pc.D @ Sd, d0=pc.d0, M=pc.M @ Sd, Q=Sd @ pc.Q @ Sd,
                       lbg=np.concatenate([pc.lin_lb, pc.node_lb.T.ravel()]),
                       ubg=np.concatenate([pc.lin_ub, pc.node_ub.T.ravel()]),
                       gnames=pc.lin_names + pc.node_names, order=None)
        nlp.lbz, nlp.ubz, nlp.scale = pc.lbz, pc.ubz, svec
        nlp.build_time = time.perf_counter() - t0
        return nlp

    def _jerk_matrix(self, colloc, layout) -> ca.DM:
        """Sparse ``Qz`` with ``z^T Qz z = jerk_weight ∫|jerk|²`` over all coordinates."""
        nz = layout.size
        if not (self.jerk_weight or self.snap_weight or self.crackle_weight):
            return _to_dm(sp.csc_matrix((nz, nz)))
        off = {b[0]: b[1] for b in layout.blocks}["a"]
        Qa = self.jerk_weight * colloc.jerk_quadratic()
        if self.snap_weight and colloc.hs:
            Qa = Qa + self.snap_weight * colloc.snap_quadratic()
        if self.crackle_weight and colloc.hs:
            Qa = Qa + self.crackle_weight * colloc.crackle_quadratic(ends=self.crackle_ends)
        Q = sp.kron(sp.csc_matrix(Qa), sp.identity(self.n))
        S = sp.csc_matrix((np.ones(Q.shape[0]), (np.arange(Q.shape[0]),
                                                 off + np.arange(Q.shape[0]))),
                          shape=(Q.shape[0], nz))
        return _to_dm(S.T @ Q @ S)

    def _square_rows(self, colloc, layout, *, penalties: bool, task: bool):
        """The weighted squares of the objective: ``R`` (m × nz, physical z) and ``w``
        (m,): the jerk, snap and crackle penalties on every coordinate (``penalties``)
        and the ``squares`` of the task (``task``)."""
        nz = layout.size
        off = {b[0]: b[1] for b in layout.blocks}
        Rs, ws = [sp.csr_matrix((0, nz))], [np.zeros(0)]
        if penalties:
            Ra, wa = colloc.penalty_rows(jerk=self.jerk_weight,
                                         snap=self.snap_weight if colloc.hs else 0.0,
                                         crackle=self.crackle_weight if colloc.hs else 0.0,
                                         crackle_ends=self.crackle_ends)
            if Ra.shape[0]:
                Rk = sp.kron(sp.csr_matrix(Ra), sp.identity(self.n))
                S = sp.csr_matrix((np.ones(Rk.shape[1]), (np.arange(Rk.shape[1]),
                                                          off["a"] + np.arange(Rk.shape[1]))),
                                  shape=(Rk.shape[1], nz))
                Rs.append(sp.csr_matrix(Rk @ S))
                ws.append(np.repeat(wa, self.n))
        if task and self.squares is not None:
            zs = ca.MX.sym("z", nz)
            for expr, wt in self.squares(colloc, layout.unpack(zs)):
                shape = (int(expr.shape[0]), int(expr.shape[1]))
                expr = ca.vec(expr)
                jac = ca.jacobian(expr, zs)
                J = ca.Function("R", [zs], [jac, expr])(np.zeros(nz))
                if (ca.depends_on(jac, zs)
                        or np.abs(np.array(ca.densify(J[1]))).max(initial=0.0) > 0):
                    raise ValueError("a squared row of the objective must be linear in z "
                                     "(no constant part)")
                m = int(expr.shape[0])
                # the rows' shape (or broadcast to it), ordered as casadi's vec: by column
                wt = np.broadcast_to(np.asarray(wt, float), shape).ravel(order="F")
                if np.any(wt < 0):
                    raise ValueError("the weights of squared rows must be >= 0")
                Rs.append(sp.csr_matrix(_from_dm(ca.DM(J[0]))))
                ws.append(wt)
        return sp.vstack(Rs).tocsr(), np.concatenate(ws)

    def _quadratic_matrix(self, colloc, layout) -> sp.csc_matrix:
        """Sparse ``Q`` with ``z^T Q z`` = the ``quadratic`` objective term (physical z)."""
        nz = layout.size
        if self.quadratic is None:
            return sp.csc_matrix((nz, nz))
        zs = ca.MX.sym("z", nz)
        expr = self.quadratic(colloc, layout.unpack(zs))
        H, g0, f0 = ca.Function("Q", [zs], [ca.hessian(expr, zs)[0], ca.gradient(expr, zs),
                                            expr])(np.zeros(nz))
        if np.abs(np.array(ca.densify(g0))).max(initial=0.0) > 0 or abs(float(f0)) > 0:
            raise ValueError("the quadratic objective term must be a quadratic form of z")
        return _from_dm(ca.DM(H)) / 2

    def _variable_bounds(self, colloc, layout):
        n, K = self.n, colloc.n_points
        lb, ub = {}, {}
        blocks = [("q", self.q_bounds), ("v", self.v_bounds), ("a", self.a_bounds)]
        if self.extra:
            blocks.append(("e", self.e_bounds))
        for key, bnd in blocks:
            rows_n = self.extra if key == "e" else n
            lo = np.full((rows_n, K), -np.inf)
            hi = np.full((rows_n, K), np.inf)
            if bnd is not None:           # (rows,) for every point, or (rows, K)
                b0, b1 = (np.asarray(b, float) for b in bnd)
                lo[:] = b0 if b0.ndim == 2 else b0[:, None]
                hi[:] = b1 if b1.ndim == 2 else b1[:, None]
            rows = np.ones(rows_n, bool)
            if key == "e":
                lb[key], ub[key] = lo, hi
                continue
            if key == "a":
                rows[list(self.driven)] = False
            for (name, end), val in self.fixed.items():
                if name == key:
                    col = 0 if end == "start" else K - 1
                    val = np.broadcast_to(np.asarray(val, float), (n,))
                    lo[rows, col] = val[rows]
                    hi[rows, col] = val[rows]
            lb[key], ub[key] = lo, hi
        return layout.pack(lb, -np.inf), layout.pack(ub, np.inf)


def _from_dm(D: ca.DM) -> sp.csc_matrix:
    """casadi DM -> scipy CSC (same sparsity)."""
    sparsity = D.sparsity()
    return sp.csc_matrix((np.array(D.nonzeros(), float), sparsity.row(), sparsity.colind()),
                         shape=D.shape)


def _to_dm(M: sp.spmatrix) -> ca.DM:
    M = sp.csc_matrix(M, copy=True)
    M.sum_duplicates()                   # casadi wants sorted unique row indices per column
    sparsity = ca.Sparsity(M.shape[0], M.shape[1], M.indptr.tolist(), M.indices.tolist())
    return ca.DM(sparsity, M.data.tolist())


JERK_CONTINUITY = "jerk continuity"
"""Name of the rows that make the jerk continuous at the interior knots."""


@dataclass
class Pieces:
    """A transcribed :class:`MechanicalOCP` as physical parts (:meth:`MechanicalOCP.pieces`).

    The affine rows are ``lin_lb <= D z <= lin_ub`` (their constant already moved into the
    bounds; ``d0`` kept for the value of ``g``), the node inputs ``W = M z`` (``node_width``
    rows per point, the collocation points then the ``n_between`` points between them),
    the node rows bounded by ``node_lb``/``node_ub`` (ng × points), the objective
    ``Σ weights L(W) + z^T Q z``, where ``Q = R^T diag(w) R + Q_rest``: the weighted
    squares (the penalties and the task's ``squares``) and the rest (its ``quadratic``).
    """

    layout: Layout
    colloc: Collocation
    D: sp.csc_matrix
    d0: np.ndarray
    R: sp.csr_matrix
    w: np.ndarray
    Q_rest: sp.csc_matrix
    lin_lb: np.ndarray
    lin_ub: np.ndarray
    lin_names: tuple
    M: sp.csc_matrix
    n_between: int
    weights: np.ndarray
    Q: sp.csc_matrix
    node_lb: np.ndarray
    node_ub: np.ndarray
    node_names: tuple
    lbz: np.ndarray
    ubz: np.ndarray
    f_val: ca.Function
    f_jac: ca.Function
    f_hess: ca.Function
    node_width: int
    ng: int
    parameters: np.ndarray | None
    compile_time: float
    build_time: float

    @property
    def n_nodes(self) -> int:
        """Points where the node is evaluated (collocation points and between them)."""
        return self.colloc.n_points + self.n_between


def assemble(pc: Pieces, *, D: sp.spmatrix, d0: np.ndarray, M: sp.spmatrix, Q: sp.spmatrix,
             lbg: np.ndarray, ubg: np.ndarray, gnames: tuple,
             order: np.ndarray | None) -> "NLP":
    """The NLP over a solver vector ``x`` from the node functions of ``pc``, with exact
    structured derivatives (the Hessian ``M^T blockdiag(∇²ℓ_k) M + 2 Q``).

    Parameters
    ----------
    pc : Pieces
        Its node functions, parameters, quadrature weights ``c`` and node count ``Kt``.
    D : sparse, shape (m, nx)
        Affine rows ``D x + d0`` over the solver's ``x``.
    d0 : ndarray, shape (m,)
    M : sparse, shape (node_width · Kt, nx)
        Node inputs ``W = M x``, node by node.
    Q : sparse, shape (nx, nx)
        Symmetric quadratic objective term ``x^T Q x`` (added to ``Σ c L(W)``).
    lbg, ubg : ndarray, shape (m + ng · Kt,)
        Row bounds, in the order of ``g``.
    gnames : tuple of str, length m + ng · Kt
        Row names, in the order of ``g``.
    order : ndarray of int, shape (m + ng · Kt,), or None
        ``g = rows[order]`` with ``rows = [affine; node rows point by point]`` (``None``:
        as they are).

    Returns
    -------
    NLP
        Without scales, lift or structure (the caller sets them).
    """
    nx, Kt, nw, ng = D.shape[1], pc.n_nodes, pc.node_width, pc.ng
    Ddm, Mdm, Qz = _to_dm(D), _to_dm(M), _to_dm(sp.csc_matrix(Q))
    pv = [] if pc.parameters is None else [ca.DM(pc.parameters)]
    c = ca.DM(pc.weights)
    x = ca.MX.sym("x", nx)
    p = ca.MX.sym("p", 0)
    Wm = ca.reshape(ca.mtimes(Mdm, x), nw, Kt)
    Lr, Gm = pc.f_val.map(Kt)(Wm, *pv)
    lin = ca.mtimes(Ddm, x) + ca.DM(d0)

    def rows(node_rows):
        g = ca.vertcat(lin, ca.vec(node_rows))
        return g if order is None else g[order.tolist()]

    f = ca.mtimes(Lr, c) + ca.bilin(Qz, x, x)
    g = rows(Gm)
    Lj, gL, Gj, JG = pc.f_jac.map(Kt)(Wm, *pv)
    grad = ca.mtimes(Mdm.T, ca.vec(gL * ca.repmat(c.T, nw, 1)))
    # (dense outputs: the solvers read the gradient and the rows as dense arrays; a
    # variable absent from the objective would leave a structural zero unwritten)
    grad_f = ca.Function("grad_f", [x, p], [ca.mtimes(Lj, c) + ca.bilin(Qz, x, x),
                                            ca.densify(grad + 2 * ca.mtimes(Qz, x))],
                         ["x", "p"], ["f", "grad_f_x"])
    blocks = ca.diagcat(*ca.horzsplit(JG, nw))
    jac = ca.vertcat(ca.sparsify(Ddm), ca.mtimes(blocks, Mdm))
    if order is not None:
        jac = jac[order.tolist(), :]
    jac_g = ca.Function("jac_g", [x, p], [ca.densify(rows(Gj)), jac], ["x", "p"], ["g", "jac_g_x"])
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", g.shape[0])
    n_lin = D.shape[0]
    if order is None:
        lam_all = lam_g
    else:                                  # back to [affine; node rows]
        inv = np.empty_like(order)
        inv[order] = np.arange(order.size)
        lam_all = lam_g[inv.tolist()]
    lam_nodes = ca.reshape(lam_all[n_lin:], ng, Kt)
    Hn = pc.f_hess.map(Kt)(Wm, lam_f * c.T, lam_nodes, *pv)
    B = ca.diagcat(*ca.horzsplit(Hn, nw))
    Hz = ca.mtimes(Mdm.T, ca.mtimes(B, Mdm)) + 2 * lam_f * Qz
    hess = ca.Function("hess_l", [x, p, lam_f, lam_g], [ca.triu(Hz)],
                       ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    return NLP(x=x, p=p, f=f, g=g, grad_f=grad_f, jac_g=jac_g, hess_l=hess,
               lbz=pc.lbz, ubz=pc.ubz, lbg=np.asarray(lbg, float), ubg=np.asarray(ubg, float),
               layout=pc.layout, colloc=pc.colloc, gnames=tuple(gnames),
               compile_time=pc.compile_time)


@dataclass
class NLP:
    """The transcribed nonlinear program ``min f(x) s.t. lbg <= g(x) <= ubg`` over the
    solver's vector ``x``, with its structured exact derivatives.

    Over the flat vector (:meth:`MechanicalOCP.transcribe`) ``x = z / scale``, the
    physical decision vector ``z`` of :attr:`layout` divided by its scales, and the
    bounds are ``lbz <= z <= ubz`` (physical). A stage-wise NLP
    (:func:`~flexitraj.ocp.stagewise.transcribe_stagewise`) has its own ``x``: then
    ``lift`` maps it to ``z = lift @ x``, ``to_solver`` a physical ``z`` back to an
    ``x`` (a guess), and ``lbx``/``ubx`` bound ``x``. :meth:`scaled` and
    :meth:`physical` convert either way.
    """

    x: ca.MX
    p: ca.MX
    f: ca.MX
    g: ca.MX
    grad_f: ca.Function
    jac_g: ca.Function
    hess_l: ca.Function
    lbz: np.ndarray
    ubz: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    layout: Layout
    colloc: Collocation
    gnames: tuple
    build_time: float = 0.0
    compile_time: float = 0.0
    scale: np.ndarray | None = None
    """Scale of every decision variable (nz,); ``None``: all 1."""
    lift: sp.spmatrix | None = None
    """``z = lift @ x`` for a stage-wise ``x``; ``None``: ``z = x * scale``."""
    to_solver: object = None
    """Physical ``z`` -> a stage-wise ``x`` (a guess); ``None``: ``x = z / scale``."""
    lbx: np.ndarray | None = None
    ubx: np.ndarray | None = None
    structure: dict | None = None
    """The stage structure of a stage-wise NLP: ``{"N", "nx", "nu", "ng"}``."""

    @property
    def size(self) -> int:
        """Length of the solver's vector ``x``."""
        return int(self.x.shape[0])

    def scaled(self, z) -> np.ndarray:
        """Physical ``z`` -> the solver's ``x``."""
        z = np.asarray(z, float)
        if self.to_solver is not None:
            return self.to_solver(z)
        return z if self.scale is None else z / self.scale

    def physical(self, x) -> np.ndarray:
        """The solver's ``x`` -> physical ``z``."""
        x = np.asarray(x, float)
        if self.lift is not None:
            return self.lift @ x
        return x if self.scale is None else x * self.scale

    def bounds_x(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the solver's ``x``."""
        if self.lbx is not None:
            return self.lbx, self.ubx
        return self.scaled(self.lbz), self.scaled(self.ubz)

    def functions(self) -> tuple[ca.Function, ca.Function]:
        """``f(x)`` and ``g(x)`` as casadi Functions, over the solver's ``x``
        (evaluate them at :meth:`scaled` ``(z)``)."""
        return (ca.Function("f", [self.x], [self.f]), ca.Function("g", [self.x], [self.g]))

    def violation_x(self, x) -> tuple[float, str]:
        """Largest constraint violation at the solver's ``x`` and the name of its
        constraint."""
        x = np.asarray(x, float)
        gv = np.array(self.functions()[1](x)).ravel()
        viol = np.maximum(self.lbg - gv, 0) + np.maximum(gv - self.ubg, 0)
        if self.lbx is not None:
            lo, hi, v = self.lbx, self.ubx, x
        else:
            lo, hi, v = self.lbz, self.ubz, self.physical(x)
        zv = np.maximum(lo - v, 0) + np.maximum(v - hi, 0)
        if viol.size and viol.max() >= (zv.max() if zv.size else 0):
            i = int(np.argmax(viol))
            return float(viol[i]), self.gnames[i]
        return (float(zv.max()) if zv.size else 0.0), "variable bounds"

    def violation(self, zval) -> tuple[float, str]:
        """Largest constraint violation at the physical ``zval`` and the name of its
        constraint."""
        return self.violation_x(self.scaled(zval))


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
    timing: dict = field(default_factory=dict)
    """Where the solve time went [s]: ``functions`` (the NLP's function and derivative
    evaluations, casadi's ``t_wall_nlp_*``), ``solver`` (the rest: the solver's own work)
    and, for FATROP, ``linear`` (its search directions, then not in ``solver``). IPOPT's
    KKT share is in its timing statistics (``benchmarks/bench_solver.py`` reads them)."""


MUMPS_OPTIONS = {"ipopt.mumps_pivot_order": 0, "ipopt.mumps_scaling": 0,
                 "ipopt.mumps_permuting_scaling": 0}
"""MUMPS settings of every flexitraj solve: AMD ordering, no scaling, no permuting
scaling. Measured on the rigid halfstep13 NLP (same machine, same run), IPOPT's
defaults -> these: N = 25 2.3 s -> 1.5 s (45 -> 42 iterations), N = 50 9.4 s -> 3.2 s,
N = 100 36-46 s (129 it, acceptable level only) -> 6.8 s (50 it, solved), N = 200
129 s (197 it, acceptable) -> 18.6 s (63 it, solved); same optimum. (Measured, not
explained: fewer rejected steps as well as cheaper factorizations.)"""


START_OPTIONS = {"ipopt.bound_mult_init_method": "mu-based"}
"""IPOPT options of a half step's solve from the blend
(:func:`~flexitraj.ocp.synthesis.synthesize`; not from a reference): the bound
multipliers start at ``mu_init / slack`` instead of IPOPT's constant 1, multipliers
consistent with the barrier. Measured on the shipped half steps (rigid, the coarse solves
of the default guess, constant -> mu-based, docs/solvers.md): talos_halfstep 47 -> 28
iterations, halfstep13_elastic_floor 46 -> 22, halfstep13_deck 44 -> 34; 369 -> 314 in
sum with the fine solves; the optima the same to 1e-9. The fine solve from the coarse
reference keeps the constant (mu-based: halfstep13 at N = 200 42 iterations, against 17),
and so does a walk (mu-based, walk13's rigid walk takes 66 iterations instead of 81, to
another local optimum, 11.087 against 11.425; talos_walk's 107 instead of 97, to a higher
one)."""

WARM_START_OPTIONS = {"ipopt.mu_init": 1.0e-4, "ipopt.mu_strategy": "monotone",
                      "fatrop.mu_init": 1.0e-4}
"""Solver options of a warm-started solve (IPOPT's and FATROP's): a small barrier
parameter and the monotone update keep IPOPT near the start (measured on
halfstep13_soft, elastic from rigid: about 20 iterations instead of 74, as the adaptive
strategy from mu = 0.1 first walks far away).
Its bound multipliers start at IPOPT's constant 1, not :data:`START_OPTIONS`' values
(from the rigid reference the elastic half steps take 87 iterations in sum so, 91
mu-based)."""

FEASIBLE_START_OPTIONS = {**WARM_START_OPTIONS, "ipopt.mu_init": 1.0e-8,
                          "ipopt.bound_push": 1.0e-6, "ipopt.bound_frac": 1.0e-6,
                          "ipopt.slack_bound_push": 1.0e-6, "ipopt.slack_bound_frac": 1.0e-6}
"""IPOPT options of a warm start that already meets every row (:func:`warm_start_options`):
a barrier parameter of 1e-8, and the start moved off its bounds by 1e-6 instead of
IPOPT's 1e-2, which would throw away the feasible point. Measured on the shipped half
steps, elastic from the rigid reference on the same grid (docs/solvers.md): 22 -> 6
iterations on halfstep13 (N = 50), 30 -> 6 on talos_halfstep (barrier 1e-6: 8 and 8);
from a start that misses rows (an LE joint the rigid reference lacks) a small barrier
costs iterations instead (halfstep13_elastic_floor 30 -> 50 at 1e-6), hence the test."""

FEASIBLE_START_TOL = 1.0e-6
"""Largest row violation (the solver's scaled rows) of a start taken as feasible."""


def warm_start_options(nlp: "NLP", guess) -> dict:
    """The solver options of a warm start at the physical ``guess`` (nz,):
    :data:`FEASIBLE_START_OPTIONS` when it meets every row of ``nlp`` to
    :data:`FEASIBLE_START_TOL`, else :data:`WARM_START_OPTIONS`."""
    viol, _ = nlp.violation(guess)
    return dict(FEASIBLE_START_OPTIONS if viol <= FEASIBLE_START_TOL else WARM_START_OPTIONS)


SOLVERS = ("ipopt", "fatrop")
"""The NLP solvers: IPOPT (MUMPS, any NLP) and FATROP (a stage-wise NLP only)."""

FATROP_OPTIONS = {"mu_init": 1e-1, "bound_push": 1e-2, "bound_frac": 1e-2}
"""FATROP settings of every flexitraj solve (IPOPT's defaults for the barrier start)."""


def solve_nlp(nlp: NLP, *, guess: np.ndarray, verbose: bool = True,
              max_iter: int = 1000, tol: float = 1e-8, options: dict | None = None,
              label: str = "", solver: str = "ipopt") -> NLPResult:
    """Solve an :class:`NLP` with IPOPT (MUMPS, exact Hessian) or FATROP (a stage-wise
    NLP, :func:`~flexitraj.ocp.stagewise.transcribe_stagewise`; exact Hessian, Riccati
    factorization stage by stage).

    ``guess`` and the result's ``z``/``values`` are physical (the solver works on its own
    ``x``). Progress (one line per iteration) is printed when ``verbose``. ``options``
    are IPOPT's (``"ipopt.<name>"``), FATROP's (``"fatrop.<name>"``) or casadi's
    ``nlpsol`` options (no prefix); the other solver's are ignored.
    """
    if solver not in SOLVERS:
        raise ValueError(f"unknown solver {solver!r}; expected one of {SOLVERS}")
    t0 = time.perf_counter()
    other = "fatrop." if solver == "ipopt" else "ipopt."
    # the solver's own options and casadi's (unprefixed); the other solver's are ignored
    own = {k: v for k, v in (options or {}).items() if not k.startswith(other)}
    if solver == "ipopt":
        opts = {"ipopt.linear_solver": "mumps", "ipopt.max_iter": int(max_iter),
                "ipopt.tol": tol, "ipopt.print_level": 5 if verbose else 0, "ipopt.sb": "yes",
                "print_time": False, "ipopt.mu_strategy": "adaptive", **MUMPS_OPTIONS}
    else:
        if nlp.structure is None:
            raise ValueError("FATROP needs a stage-wise NLP (transcribe_stagewise)")
        st = nlp.structure
        opts = {"structure_detection": "manual", "N": st["N"], "nx": st["nx"],
                "nu": st["nu"], "ng": st["ng"], "print_time": False,
                "fatrop.max_iter": int(max_iter), "fatrop.tol": tol,
                "fatrop.print_level": 5 if verbose else 0,
                **{"fatrop." + k: v for k, v in FATROP_OPTIONS.items()}}
    if solver == "ipopt":
        opts.update({"grad_f": nlp.grad_f, "jac_g": nlp.jac_g, "hess_lag": nlp.hess_l})
    else:            # FATROP takes the same derivatives through the function cache
        opts["cache"] = _fatrop_functions(nlp)
    opts.update(own)
    fat = {k[len("fatrop."):]: opts.pop(k) for k in list(opts) if k.startswith("fatrop.")}
    if fat:
        opts["fatrop"] = fat
    sol_f = ca.nlpsol("solver", solver, {"x": nlp.x, "p": nlp.p, "f": nlp.f, "g": nlp.g}, opts)
    build = time.perf_counter() - t0 + nlp.build_time
    if verbose:
        print(f"{label}NLP: {nlp.size} variables, {nlp.g.shape[0]} constraints, "
              f"built in {build:.2f} s (compile {nlp.compile_time:.2f} s)", flush=True)
    lbx, ubx = nlp.bounds_x()
    t1 = time.perf_counter()
    sol = sol_f(x0=nlp.scaled(guess), lbx=lbx, ubx=ubx, lbg=nlp.lbg, ubg=nlp.ubg)
    solve_time = time.perf_counter() - t1
    sys.stdout.flush()
    stats = sol_f.stats()
    x = np.array(sol["x"]).ravel()
    z = nlp.physical(x)
    success = bool(stats.get("success", False))
    status = stats.get("return_status", "unknown")
    if solver == "fatrop":          # FATROP's return code: 0 is success
        status = "Solve_Succeeded" if success else f"FATROP_return_code_{status}"
    status = str(status)
    iters = int(stats.get("iter_count", stats.get("iterations_count", -1)))
    if solver == "fatrop" and iters < 0:
        iters = int(stats.get("fatrop", {}).get("iterations_count", -1))
    viol, worst = nlp.violation_x(x)
    name = "IPOPT" if solver == "ipopt" else "FATROP"
    functions = sum(float(v) for k, v in stats.items()
                    if k.startswith("t_wall_nlp_") and isinstance(v, (int, float)))
    timing = {"functions": functions, "solver": max(solve_time - functions, 0.0)}
    if solver == "fatrop" and "fatrop" in stats:
        timing["linear"] = float(stats["fatrop"].get("compute_sd_time", 0.0))
        timing["solver"] = max(timing["solver"] - timing["linear"], 0.0)
    return NLPResult(success=success, status=status,
                     message=f"{name}: {status} after {iters} iterations",
                     z=z, values=nlp.layout.unpack(z), objective=float(sol["f"]),
                     iterations=iters, solve_time=solve_time,
                     build_time=build, max_violation=viol, worst_constraint=worst,
                     timing=timing)


def _fatrop_functions(nlp: NLP) -> dict:
    """The structured derivatives of ``nlp`` under the names and signatures FATROP's
    casadi interface asks its oracle for (``nlp_grad_f``, ``nlp_jac_g``, ``nlp_hess_l``
    with the full symmetric Hessian)."""
    x = ca.MX.sym("x", nlp.size)
    p = ca.MX.sym("p", 0)
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", nlp.g.shape[0])
    _, grad = nlp.grad_f(x, p)
    g, jac = nlp.jac_g(x, p)
    upper = nlp.hess_l(x, p, lam_f, lam_g)
    full = upper + upper.T - ca.diag(ca.diag(upper))
    # (dense vectors: the interface reads the gradients as dense arrays)
    return {"nlp_grad_f": ca.Function("nlp_grad_f", [x, p], [ca.densify(grad)], ["x", "p"],
                                      ["grad_f_x"]),
            "nlp_jac_g": ca.Function("nlp_jac_g", [x, p], [ca.densify(g), jac], ["x", "p"],
                                     ["g", "jac_g_x"]),
            "nlp_hess_l": ca.Function("nlp_hess_l", [x, p, lam_f, lam_g],
                                      [ca.densify(lam_f * grad + ca.mtimes(jac.T, lam_g)), full],
                                      ["x", "p", "lam_f", "lam_g"],
                                      ["grad_gamma_x", "hess_gamma_x_x"])}
