"""The per-point functions of a :class:`~flexitraj.ocp.nlp.MechanicalOCP`: their
generation, compilation and parameters, and the map from the decision vector to the
node inputs at every point.

Every nonlinear term of the NLP is the node function ``node(q, v, a[, j[, e]][, p])
-> (L, G)`` at some point; :func:`point_functions` generates its value, gradient,
Jacobian and Lagrangian Hessian over the stacked input ``w`` as SX and compiles the
derivatives IPOPT asks for every iteration to C (cached on disk by a hash of the
generated source, :mod:`flexitraj.common.compiled`).

Numbers are parameters, structure is code: the task's weights, targets, bounds inside
expressions and the model's spring numbers (e.g. an LE joint's stiffness) are the
node's last input ``p``, collected by :class:`NodeParameters`, so the generated C --
hence its cache key -- does not depend on them. A second solve with another stiffness,
elasticity estimate or weight reuses the library; only the structure (the robot's tree,
masses, geometry, joint types, which rows and costs the task has) compiles again.
"""
from __future__ import annotations

import hashlib
import time

import casadi as ca
import numpy as np
import scipy.sparse as sp

from flexitraj.common.cache import LRUCache
from flexitraj.common.compiled import LARGE_FLAGS, compile_functions
from flexitraj.common.hermite import basis, integral_basis
from flexitraj.ocp.transcription import Collocation, Layout


#: per-point functions by node expression graph (:func:`point_functions`): bounded
_POINT_FUNCTIONS = LRUCache(8)


class NodeParameters:
    """The numbers of a node function as the symbols of its parameter input ``p``.

    ``par(value)`` returns an SX symbol of ``value``'s shape (a scalar, or a column of
    ``len(value)``) and records ``value``; :attr:`symbol` is the input to put last in
    the node function, :attr:`values` (np,) its numbers (``MechanicalOCP.parameters``).
    """

    def __init__(self):
        self._syms: list[ca.SX] = []
        self._vals: list[np.ndarray] = []

    def __call__(self, value):
        v = np.atleast_1d(np.asarray(value, float)).ravel()
        sym = ca.SX.sym(f"p{len(self._syms)}", v.size)
        self._syms.append(sym)
        self._vals.append(v)
        return sym[0] if np.ndim(value) == 0 else sym

    @property
    def symbol(self) -> ca.SX:
        """The input ``p`` (np,) of the node function."""
        return ca.vertcat(*self._syms) if self._syms else ca.SX(0, 1)

    @property
    def values(self) -> np.ndarray:
        """The numbers of ``p`` (np,)."""
        return np.concatenate(self._vals) if self._vals else np.zeros(0)


def point_functions(node: ca.Function, inputs: tuple, n: int, extra: int, *, np_: int = 0,
                    compile: bool = True, verbose: bool = False):
    """The per-point functions of ``node`` over the stacked input ``w``.

    Parameters
    ----------
    node : casadi.Function
        ``node(*inputs[, p]) -> (L, G)``, SX.
    inputs : tuple of str
        Its inputs among ``q, v, a, j`` (width ``n`` each) and ``e`` (width ``extra``).
    np_ : int
        Length of the parameter input ``p`` (0: the node has none).
    compile : bool
        Compile the derivatives to C (cached; the VM without a compiler).

    Returns
    -------
    f_val, f_jac, f_hess, compile_time
        ``f_val(w[, p]) -> (L, G)`` (SX), ``f_jac(w[, p]) -> (L, dL/dw, G, dG/dw)`` and
        ``f_hess(w, sigma, lam[, p]) -> d²(sigma L + lam·G)/dw²`` (compiled), and the
        seconds spent compiling (or loading) them.

    The functions are kept per node expression graph (:data:`_POINT_FUNCTIONS`, keyed
    by a hash of ``node.serialize()``, which holds no parameter value): a second
    transcription of the same structure -- another stiffness, estimate or weight --
    skips the symbolic derivatives and the code generation (about 3 s on
    halfstep13_soft's elastic node) as well as the compiler.
    """
    key = (hashlib.sha256(node.serialize().encode()).hexdigest(), tuple(inputs), n, extra,
           np_, bool(compile))
    hit = _POINT_FUNCTIONS.get(key)
    if hit is not None:
        return (*hit, 0.0)
    W = ca.SX.sym("w", sum(extra if k == "e" else n for k in inputs))
    parts, at = [], 0
    for name in inputs:
        width = extra if name == "e" else n
        parts.append(W[at:at + width])
        at += width
    P = [ca.SX.sym("p", np_)] if np_ else []
    L, G = node(*parts, *P)
    sig = ca.SX.sym("sigma")
    lam = ca.SX.sym("lam", G.shape[0])
    lag = sig * L + ca.dot(lam, G)
    f_val = ca.Function("node_val", [W] + P, [L, G])
    f_jac = ca.Function("node_jac", [W] + P, [L, ca.gradient(L, W), G, ca.jacobian(G, W)])
    f_hess = ca.Function("node_hess", [W, sig, lam] + P, [ca.hessian(lag, W)[0]])
    t1 = time.perf_counter()
    # f and g stay SX (casadi may differentiate them internally); the
    # derivatives IPOPT asks for every iteration are compiled
    if compile:
        lib = compile_functions([f_jac, f_hess], "flexitraj_nlp_node", flags=LARGE_FLAGS,
                                folder="ocp", verbose=verbose)
        if lib is not None:
            f_jac, f_hess = lib["node_jac"], lib["node_hess"]
    _POINT_FUNCTIONS[key] = (f_val, f_jac, f_hess)
    return f_val, f_jac, f_hess, time.perf_counter() - t1


def node_map(colloc: Collocation, layout: Layout, n: int, inputs=("q", "v", "a"),
              extra: int = 0):
    """Sparse M with ``W = M z``: node inputs (``inputs`` among q, v, a, j, e, stacked) at
    the collocation points, then at the interior points (interpolated), column by column.
    ``j`` is the jerk of the acceleration interpolant, ``e`` the extra variables
    (interpolated linearly between the points)."""
    K = colloc.n_points
    off = {b[0]: b[1] for b in layout.blocks}
    widths = {k: (extra if k == "e" else n) for k in inputs}
    pos, at = {}, 0
    for k in inputs:
        pos[k] = at
        at += widths[k]
    nw = at
    rows, cols, vals = [], [], []

    def put(r, name, point, weight):
        m = widths.get(name, n) if name == "e" else n
        for i in range(m):
            rows.append(r + i)
            cols.append(off[name] + point * m + i)
            vals.append(weight)

    s = colloc.stride
    for k in range(K):
        base = nw * k
        for name in inputs:
            if name != "j":
                put(base + pos[name], name, k, 1.0)
        if "j" in pos:
            j = min(k // s, colloc.N - 1)            # the interval that starts at k (the last at T)
            h = float(colloc.widths[j])
            k0 = s * j
            if colloc.hs:
                frac = (k - k0) / 2.0
                for point, wt in ((k0, -3 + 4 * frac), (k0 + 1, 4 - 8 * frac), (k0 + 2, -1 + 4 * frac)):
                    put(base + pos["j"], "a", point, wt / h)
            else:
                put(base + pos["j"], "a", k0, -1.0 / h)
                put(base + pos["j"], "a", k0 + 1, 1.0 / h)
    fracs = colloc.interior_fractions()
    col = K
    for frac in fracs:
        for j in range(colloc.N):
            k0, k1 = s * j, s * j + s
            base = nw * col
            h = float(colloc.widths[j])
            w = interp_weights(colloc, float(frac), h)
            for name, terms in (("q", w["q"]), ("v", w["v"]), ("a", w["a"])):
                if name not in pos:
                    continue
                for (src, which), wt in terms.items():
                    point = {"k0": k0, "k1": k1, "m": k0 + 1}[which]
                    put(base + pos[name], src, point, wt)
            if "j" in pos:
                if colloc.hs:
                    f = float(frac)
                    for point, wt in ((k0, -3 + 4 * f), (k0 + 1, 4 - 8 * f), (k0 + 2, -1 + 4 * f)):
                        put(base + pos["j"], "a", point, wt / h)
                else:
                    put(base + pos["j"], "a", k0, -1.0 / h)
                    put(base + pos["j"], "a", k1, 1.0 / h)
            if "e" in pos:
                put(base + pos["e"], "e", k0, 1.0 - float(frac))
                put(base + pos["e"], "e", k1, float(frac))
            col += 1
    n_between = len(fracs) * colloc.N
    M = sp.csc_matrix((vals, (rows, cols)), shape=(nw * (K + n_between), layout.size))
    M.sum_duplicates()
    return M, n_between


def interp_weights(colloc: Collocation, s: float, h: float) -> dict:
    """Weights of the scheme's interpolants at fraction ``s`` of an interval of width ``h``."""
    if colloc.hs:
        h00, h10, h01, h11 = basis(s)
        c0 = 1 - 3 * s + 2 * s ** 2
        cm = 4 * s - 4 * s ** 2
        c1 = -s + 2 * s ** 2
        # q = q_k + ∫ v (the integral of v's cubic Hermite), see transcription.py
        H00, H10, H01, H11 = integral_basis(s)
        return {"q": {("q", "k0"): 1.0, ("v", "k0"): h * H00, ("a", "k0"): h * h * H10,
                      ("v", "k1"): h * H01, ("a", "k1"): h * h * H11},
                "v": {("v", "k0"): h00, ("a", "k0"): h10 * h, ("v", "k1"): h01, ("a", "k1"): h11 * h},
                "a": {("a", "k0"): c0, ("a", "m"): cm, ("a", "k1"): c1}}
    tau = s * h
    return {"q": {("q", "k0"): 1.0, ("v", "k0"): tau - tau ** 2 / (2 * h), ("v", "k1"): tau ** 2 / (2 * h)},
            "v": {("v", "k0"): 1 - s, ("v", "k1"): s},
            "a": {("a", "k0"): 1 - s, ("a", "k1"): s}}
