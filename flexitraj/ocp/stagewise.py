"""The stage-wise transcription of a :class:`~flexitraj.ocp.nlp.MechanicalOCP`: the same
NLP, written so that a structure-exploiting solver (FATROP) factors it stage by stage.

An optimal-control solver of the Riccati kind wants, stage by stage ``k = 0 .. N``, a
state ``x_k`` and a control ``u_k``, the dynamics as *gap* rows
``x_{k+1} - F_k(x_k, u_k) = 0`` and every other row and cost term local to one stage.
The Hermite–Simpson link motion of :mod:`flexitraj.ocp.transcription` is exactly such a
system: in each interval ``q`` is a quartic (``q, v, a`` continuous at the knots), i.e.
a chain of integrators ``q, v, a, jerk`` driven by a constant snap ``s_k``::

    x_k = (q_k, v_k, a_k, j_k, e_k, carried),   u_k = (s_k, dj_k, e_m, e_next)
    j⁺ = j_k + dj_k                 (the jerk at the start of interval k)
    q(τ) = q_k + v_k τ + a_k τ²/2 + j⁺ τ³/6 + s_k τ⁴/24      (0 ≤ τ ≤ h_k)

``dj`` exists only on the coordinates whose jerk may jump at a knot (the ``driven`` ones of
a C³ motion, all of them otherwise); ``e_m`` is the extra block ``e`` at the midpoint,
``e_next`` its value at the next knot (the gap ``e_{k+1} = e_next``). The collocation
defects and the jerk-continuity rows of the flat NLP hold identically and are dropped.

Every other row of the flat NLP — the task's affine rows, the node rows at the points and
between them, the bounds of the points that are no longer variables — and every term of
its quadratic objective is made stage-local mechanically:

* a row of stage ``k`` that also reads states of stage ``k + 1`` has them substituted by
  their (linear) gap ``x_{k+1} = G_k (x_k, u_k)``;
* a row that reads controls of two consecutive stages reads instead, in the later stage,
  a *carried* copy of the earlier values (new states with the gap ``c_{k+1} = y_k``): the
  C² spline of the load rate (three consecutive points) and the snap-jump penalty do.

The objective's weighted squares (:attr:`~flexitraj.ocp.nlp.Pieces.R`) are localized row
by row, so that each square lands whole in one stage and every stage's Hessian block is
positive semi-definite, as a Riccati recursion needs; a quadratic form given only as a
matrix (``MechanicalOCP.quadratic``) is split entry by entry, which is exact but may
leave a stage's block indefinite.

The NLP's solution is the flat NLP's: ``z = lift @ x`` maps it back (tested against the
flat transcription at random points, and against IPOPT on the same problem).
"""
from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from flexitraj.ocp.nlp import JERK_CONTINUITY, NLP, MechanicalOCP, assemble
from flexitraj.ocp.transcription import Collocation

#: the flat NLP's rows that the integrator chain satisfies identically
IDENTICAL_ROWS = ("collocation", JERK_CONTINUITY)

_STATE, _CONTROL = 0, 1


class _Variables:
    """The stage-wise variables: stage, role (state or control), label, coordinate."""

    def __init__(self):
        self.stage: list[int] = []
        self.role: list[int] = []
        self.label: list[str] = []
        self.index: list[int] = []

    def add(self, stage: int, role: int, label: str, index: int) -> int:
        self.stage.append(stage)
        self.role.append(role)
        self.label.append(label)
        self.index.append(index)
        return len(self.stage) - 1

    def __len__(self):
        return len(self.stage)


def _row_stages(R: sp.csr_matrix, stage: np.ndarray):
    """Lowest and highest stage each row of ``R`` reads (-1 for an empty row)."""
    R = sp.csr_matrix(R)
    lo = np.full(R.shape[0], -1)
    hi = np.full(R.shape[0], -1)
    nonempty = np.diff(R.indptr) > 0
    if nonempty.any():
        st = stage[R.indices]
        starts = R.indptr[:-1][nonempty]
        lo[nonempty] = np.minimum.reduceat(st, starts)
        hi[nonempty] = np.maximum.reduceat(st, starts)
    return lo, hi


def transcribe_stagewise(ocp: MechanicalOCP, colloc: Collocation, *, verbose: bool = False,
                         scale: dict | None = None, guess: np.ndarray | None = None) -> NLP:
    """The NLP of ``ocp`` on ``colloc`` in stage-wise form (see module).

    Parameters
    ----------
    ocp : MechanicalOCP
    colloc : Collocation
        Hermite–Simpson only (the trapezoidal scheme's ``q`` is not the integral of its
        ``v``: no integrator chain).
    scale : dict, optional
        ``{"q" | "v" | "a" | "e": (rows,)}`` as for :meth:`MechanicalOCP.transcribe`; the
        jerk, snap and carried values take theirs from them, or from ``guess``.
    guess : ndarray, shape (nz,), optional
        A physical ``z`` (the initial guess): the jerk, its jumps and the snap are then
        scaled by their magnitude in it (per coordinate, at least the default).

    Returns
    -------
    NLP
        Over the stage-wise ``x`` (``lift``, ``to_solver``, ``lbx``/``ubx`` and
        ``structure = {"N", "nx", "nu", "ng"}`` set).
    """
    if not colloc.hs:
        raise ValueError("the stage-wise transcription needs the hermite-simpson scheme")
    t0 = time.perf_counter()
    pc = ocp.pieces(colloc, verbose=verbose)
    n, N, ne, T = ocp.n, colloc.N, ocp.extra, colloc.T
    h = colloc.widths
    jumps = (sorted(int(i) for i in ocp.driven) if ocp.jerk_continuous and N > 1
             else list(range(n)))
    off = {b[0]: b[1] for b in pc.layout.blocks}
    Kp = colloc.n_points
    nz = pc.layout.size

    def zi(block: str, i: int, point: int) -> int:
        rows = ne if block == "e" else n
        return off[block] + point * rows + i

    # ---------------------------------------------------------------- base variables
    V = _Variables()
    X = {}                       # (stage, label, i) -> variable
    for k in range(N + 1):
        for lab in ("q", "v", "a", "j"):
            for i in range(n):
                X[k, lab, i] = V.add(k, _STATE, lab, i)
        for i in range(ne):
            X[k, "e", i] = V.add(k, _STATE, "e", i)
        if k == N:
            break
        for i in range(n):
            X[k, "s", i] = V.add(k, _CONTROL, "s", i)
        for i in jumps:
            X[k, "dj", i] = V.add(k, _CONTROL, "dj", i)
        for i in range(ne):
            X[k, "em", i] = V.add(k, _CONTROL, "em", i)
        for i in range(ne):
            X[k, "en", i] = V.add(k, _CONTROL, "en", i)
    nb = len(V)
    # ---- z = P y and the gaps x_{k+1} = G y_k (physical)
    Pr, Pc, Pv = [], [], []
    Gr, Gc, Gv = [], [], []
    jset = set(jumps)

    def chain(k: int, tau: float):
        """(q, v, a, j) at ``t_k + tau`` as {label: [(var, weight)]} per coordinate."""
        out = []
        for i in range(n):
            jp = [(X[k, "j", i], 1.0)] + ([(X[k, "dj", i], 1.0)] if i in jset else [])
            s = X[k, "s", i]
            q = [(X[k, "q", i], 1.0), (X[k, "v", i], tau), (X[k, "a", i], tau ** 2 / 2)]
            q += [(v, w * tau ** 3 / 6) for v, w in jp] + [(s, tau ** 4 / 24)]
            v_ = [(X[k, "v", i], 1.0), (X[k, "a", i], tau)]
            v_ += [(v, w * tau ** 2 / 2) for v, w in jp] + [(s, tau ** 3 / 6)]
            a = [(X[k, "a", i], 1.0)] + [(v, w * tau) for v, w in jp] + [(s, tau ** 2 / 2)]
            j = list(jp) + [(s, tau)]
            out.append({"q": q, "v": v_, "a": a, "j": j})
        return out

    for k in range(N + 1):
        for lab in ("q", "v", "a"):
            for i in range(n):
                Pr.append(zi(lab, i, 2 * k)), Pc.append(X[k, lab, i]), Pv.append(1.0)
        for i in range(ne):
            Pr.append(zi("e", i, 2 * k)), Pc.append(X[k, "e", i]), Pv.append(1.0)
        if k == N:
            break
        mid = chain(k, h[k] / 2)
        end = chain(k, h[k])
        for i in range(n):
            for lab in ("q", "v", "a"):
                for var, w in mid[i][lab]:
                    Pr.append(zi(lab, i, 2 * k + 1)), Pc.append(var), Pv.append(w)
            for lab in ("q", "v", "a", "j"):
                for var, w in end[i][lab]:
                    Gr.append(X[k + 1, lab, i]), Gc.append(var), Gv.append(w)
        for i in range(ne):
            Pr.append(zi("e", i, 2 * k + 1)), Pc.append(X[k, "em", i]), Pv.append(1.0)
            Gr.append(X[k + 1, "e", i]), Gc.append(X[k, "en", i]), Gv.append(1.0)
    P = sp.csr_matrix((Pv, (Pr, Pc)), shape=(nz, nb))

    # ---------------------------------------------------------------- localize
    carries: dict[int, int] = {}            # source variable -> its carried copy

    def carry(src: int) -> int:
        if src not in carries:
            carries[src] = V.add(V.stage[src] + 1, _STATE, "c:" + V.label[src], V.index[src])
            Gr.append(carries[src]), Gc.append(src), Gv.append(1.0)
        return carries[src]

    def gap_matrix(size: int) -> sp.csr_matrix:
        return sp.csr_matrix((Gv, (Gr, Gc)), shape=(size, size))

    def lows(R, groups):
        """Lowest stage of each row (of its group, for a node's rows)."""
        lo, hi = _row_stages(R, np.asarray(V.stage))
        if groups is not None:                  # a node's rows stay together
            glo = np.full(groups.max() + 1, np.iinfo(int).max)
            ok = lo >= 0
            np.minimum.at(glo, groups[ok], lo[ok])
            glo[glo == np.iinfo(int).max] = 0
            lo = glo[groups]
        return np.maximum(lo, 0)

    def localize(R: sp.spmatrix, groups: np.ndarray | None = None):
        """Rows of ``R`` (over the variables) made stage-local: (R', stage per row)."""
        R = widen(R)
        stage = np.asarray(V.stage)
        role = np.asarray(V.role)
        while True:        # states two or more stages on: their gaps, until one apart
            lo = lows(R, groups)
            Rc = R.tocoo()
            far = stage[Rc.col] > lo[Rc.row] + 1
            if not far.any():
                break
            if np.any(role[Rc.col[far]] != _STATE):
                raise ValueError("a row of the NLP reads the controls of three stages")
            G = gap_matrix(len(V))
            keep = sp.csr_matrix((Rc.data[~far], (Rc.row[~far], Rc.col[~far])), shape=R.shape)
            high = sp.csr_matrix((Rc.data[far], (Rc.row[far], Rc.col[far])), shape=R.shape)
            R = _prune(keep + high @ G)
        target = lo.copy()
        Rc = R.tocoo()
        up = stage[Rc.col] > target[Rc.row]
        # rows that read controls of the next stage: carried copies (below); the others
        # have the next stage's states substituted by their gaps
        bad = np.zeros(R.shape[0], bool)
        bad[Rc.row[up & (role[Rc.col] == _CONTROL)]] = True
        if bad.any() and groups is not None:
            raise ValueError("a node reads the controls of two stages")
        G = gap_matrix(len(V))
        good = ~bad[Rc.row]
        sub = up & good
        keep = good & ~up
        out = (sp.csr_matrix((Rc.data[keep], (Rc.row[keep], Rc.col[keep])), shape=R.shape)
               + sp.csr_matrix((Rc.data[sub], (Rc.row[sub], Rc.col[sub])), shape=R.shape) @ G)
        out = _prune(out)
        if bad.any():
            rows, cols, vals = [], [], []
            Rr = R.tocsr()
            for r in np.flatnonzero(bad):
                lo_k = target[r]
                ent = dict(zip(Rr.indices[Rr.indptr[r]:Rr.indptr[r + 1]].tolist(),
                               Rr.data[Rr.indptr[r]:Rr.indptr[r + 1]].tolist()))
                # (a) carry the row's earlier entries as they are; (b) first substitute
                # the later states, then carry what is left earlier: the fewer carries
                alt = {}
                for c_, v_ in ent.items():
                    if stage[c_] > lo_k and role[c_] == _STATE:
                        g0, g1 = G.indptr[c_], G.indptr[c_ + 1]
                        for cc, gv in zip(G.indices[g0:g1].tolist(), G.data[g0:g1].tolist()):
                            alt[cc] = alt.get(cc, 0.0) + v_ * gv
                    else:
                        alt[c_] = alt.get(c_, 0.0) + v_
                big = max(abs(v_) for v_ in alt.values()) if alt else 0.0
                alt = {c_: v_ for c_, v_ in alt.items() if abs(v_) > _PRUNE * big}
                def cost(d):
                    early = [c_ for c_ in d if stage[c_] == lo_k]
                    return len(early), sum(c_ not in carries for c_ in early)
                chosen = alt if cost(alt) <= cost(ent) else ent
                for c_, v_ in chosen.items():
                    rows.append(r)
                    cols.append(carry(int(c_)) if stage[c_] == lo_k else int(c_))
                    vals.append(v_)
                target[r] = lo_k + 1
            out = widen(out) + sp.csr_matrix((vals, (rows, cols)), shape=(R.shape[0], len(V)))
        return widen(out).tocsr(), target

    def widen(R: sp.spmatrix) -> sp.csr_matrix:
        R = sp.csr_matrix(R)
        return sp.csr_matrix((R.data, R.indices, R.indptr), shape=(R.shape[0], len(V)))

    # ---- affine rows (the identically satisfied ones dropped, checked below)
    names = np.asarray(pc.lin_names, dtype=object)
    drop = np.isin(names, IDENTICAL_ROWS)
    DP = sp.csr_matrix(pc.D) @ P
    D_aff, st_aff = localize(DP[np.flatnonzero(~drop)])
    aff_lb, aff_ub = pc.lin_lb[~drop], pc.lin_ub[~drop]
    aff_d0 = pc.d0[~drop]
    aff_names = list(names[~drop])
    if drop.any():                  # they hold on any motion of the chain
        y = _chain_sample(V, gap_matrix(len(V)), N, np.random.default_rng(0))
        res = DP[np.flatnonzero(drop)] @ y[:nb]
        ref = np.abs(DP[np.flatnonzero(drop)]).multiply(np.abs(y[:nb])).sum(axis=1)
        if np.any(np.abs(res) > 1e-9 * np.maximum(np.asarray(ref).ravel(), 1e-300)):
            raise AssertionError("the integrator chain does not satisfy the collocation rows")
    # ---- bounds of the z entries that are not variables any more: affine rows
    Pcsr = P.tocsr()
    single = np.diff(Pcsr.indptr) == 1
    coef1 = np.zeros(nz)
    coef1[single] = Pcsr.data[Pcsr.indptr[:-1][single]]
    direct = single & (coef1 == 1.0)
    bounded = np.isfinite(pc.lbz) | np.isfinite(pc.ubz)
    derived = np.flatnonzero(bounded & ~direct)
    lbv = np.full(nb, -np.inf)
    ubv = np.full(nb, np.inf)
    dz = np.flatnonzero(bounded & direct)
    dv = Pcsr.indices[Pcsr.indptr[:-1][dz]]
    lbv[dv], ubv[dv] = pc.lbz[dz], pc.ubz[dz]
    D_bnd, st_bnd = localize(Pcsr[derived])
    bnd_names = [f"{_block_of(pc, z)} bounds (at a midpoint)" for z in derived]
    # ---- node rows: the inputs of each node from one stage
    nw, Kt = pc.node_width, pc.n_nodes
    MP = sp.csr_matrix(pc.M) @ P
    M_y, st_rows = localize(MP, groups=np.repeat(np.arange(Kt), nw))
    node_stage = st_rows[::nw]
    # ---- the quadratic objective: a term across two stages is substituted (the later
    # value a state) or read from a carried copy (a control)
    R_y, _ = localize(sp.csr_matrix(pc.R) @ P)
    QP = sp.coo_matrix(P.T @ sp.csr_matrix(pc.Q_rest) @ P)
    stv = np.asarray(V.stage)
    rolev = np.asarray(V.role)
    r, c, v = QP.row, QP.col, QP.data
    swap = stv[r] > stv[c]
    r, c = np.where(swap, c, r), np.where(swap, r, c)          # r: the earlier stage
    G0 = gap_matrix(len(V))
    while True:             # a later state two stages on: its gap, until one stage apart
        far = stv[c] > stv[r] + 1
        if not far.any():
            break
        if np.any(rolev[c[far]] != _STATE):
            raise ValueError("a quadratic term of the NLP spans more than two stages")
        E = sp.coo_matrix(sp.csr_matrix((v[far], (np.arange(far.sum()), c[far])),
                                        shape=(int(far.sum()), len(V))) @ G0)
        r = np.concatenate([r[~far], r[far][E.row]])
        c = np.concatenate([c[~far], E.col])
        v = np.concatenate([v[~far], E.data])
        swap = stv[r] > stv[c]
        r, c = np.where(swap, c, r), np.where(swap, r, c)
    cross = stv[c] != stv[r]
    Q_loc = sp.coo_matrix((v[~cross], (r[~cross], c[~cross])), shape=(len(V), len(V)))
    r, c, v = r[cross], c[cross], v[cross]
    later_state = np.asarray(V.role)[c] == _STATE
    rc = np.array([carry(int(x)) for x in r[~later_state]], int)
    # ---------------------------------------------------------------- final layout
    size = len(V)
    G = gap_matrix(size)
    terms = [sp.csr_matrix((Q_loc.data, (Q_loc.row, Q_loc.col)), shape=(size, size))]
    if later_state.any():
        rs, cs, vs = r[later_state], c[later_state], v[later_state]
        E = sp.csr_matrix((vs, (rs, np.arange(rs.size))), shape=(size, rs.size))
        terms.append(E @ G[cs])
    if rc.size:
        terms.append(sp.csr_matrix((v[~later_state], (rc, c[~later_state])), shape=(size, size)))
    Q_y = sum(terms[1:], terms[0])
    Q_y = sp.csr_matrix((Q_y + Q_y.T) / 2)
    R_y = widen(R_y)
    Q_y = Q_y + R_y.T @ sp.diags(pc.w) @ R_y
    D_aff, D_bnd, M_y = widen(D_aff), widen(D_bnd), widen(M_y)
    stv = np.asarray(V.stage)
    role = np.asarray(V.role)
    lbv = np.concatenate([lbv, np.full(size - nb, -np.inf)])
    ubv = np.concatenate([ubv, np.full(size - nb, np.inf)])
    # redundant variables fixed: the jerk before t = 0 where it may jump there
    for i in jumps:
        lbv[X[0, "j", i]] = ubv[X[0, "j", i]] = 0.0
    order_v = np.lexsort((np.arange(size), role, stv))      # stage, then states, controls
    pos = np.empty(size, int)
    pos[order_v] = np.arange(size)
    Perm = sp.csr_matrix((np.ones(size), (np.arange(size), pos)), shape=(size, size))
    # ---- scales of the variables (physical y = sigma * x)
    sig = _scales(V, size, scale or {}, n, ne, T)
    guess_of = _guesser(V, X, carries, colloc, n, ne, jumps, pc, zi)
    if guess is not None:          # the chain's own variables by their size in the guess
        yg = np.abs(guess_of(np.asarray(guess, float)))
        lab = np.array([lb.split(":")[-1] for lb in V.label], dtype=object)
        idx = np.asarray(V.index)
        for name in ("j", "dj", "s"):
            for i in range(n):
                sel = (lab == name) & (idx == i)
                if sel.any():
                    sig[sel] = max(float(sig[sel][0]), float(yg[sel].max()))
    Sg = sp.diags(sig[order_v])
    # x[pos[v]] = y[v] / sig[v]: y = Perm @ Sg @ x
    Pl = widen(P) @ Perm @ Sg                   # z = Pl x
    # gap rows in x: x_{k+1} - (1/sigma) G (sigma x) = 0
    states_next = np.flatnonzero((role == _STATE) & (stv >= 1))
    Gs = G[states_next] @ Perm @ Sg
    Gs = sp.diags(1.0 / sig[states_next]) @ Gs
    Ig = sp.csr_matrix((np.ones(states_next.size), (np.arange(states_next.size),
                                                     pos[states_next])),
                       shape=(states_next.size, size))
    D_gap = Ig - Gs
    st_gap = stv[states_next] - 1
    D_all = sp.vstack([D_gap, D_aff @ Perm @ Sg, D_bnd @ Perm @ Sg]).tocsr()
    d0_all = np.concatenate([np.zeros(states_next.size), aff_d0, np.zeros(derived.size)])
    lb_all = np.concatenate([np.zeros(states_next.size), aff_lb, pc.lbz[derived]])
    ub_all = np.concatenate([np.zeros(states_next.size), aff_ub, pc.ubz[derived]])
    nm_all = (["integrator chain (gap)"] * states_next.size + aff_names + bnd_names)
    st_all = np.concatenate([st_gap, st_aff, st_bnd])
    n_aff = D_all.shape[0]
    # row order: per stage, the gaps (in the order of x_{k+1}), then the stage's rows
    gap_key = np.concatenate([pos[states_next], np.zeros(n_aff - states_next.size, int)])
    kind = np.concatenate([np.zeros(states_next.size, int),
                           np.ones(n_aff - states_next.size, int),
                           np.ones(pc.ng * Kt, int)])
    node_row_stage = np.repeat(node_stage, pc.ng)
    st_rows_all = np.concatenate([st_all, node_row_stage])
    seq = np.arange(st_rows_all.size)
    key2 = np.concatenate([gap_key, np.zeros(pc.ng * Kt, int)])
    order = np.lexsort((seq, key2, kind, st_rows_all))
    lbg = np.concatenate([lb_all, pc.node_lb.T.ravel()])[order]
    ubg = np.concatenate([ub_all, pc.node_ub.T.ravel()])[order]
    gnames = np.asarray(nm_all + list(pc.node_names), dtype=object)[order]
    nlp = assemble(pc, D=D_all, d0=d0_all, M=M_y @ Perm @ Sg, Q=Sg @ Perm.T @ Q_y @ Perm @ Sg,
                   lbg=lbg, ubg=ubg, gnames=tuple(gnames), order=order)
    lbx = (lbv[order_v] / sig[order_v])
    ubx = (ubv[order_v] / sig[order_v])
    # ---- structure
    nx = [int(np.sum((stv == k) & (role == _STATE))) for k in range(N + 1)]
    nu = [int(np.sum((stv == k) & (role == _CONTROL))) for k in range(N + 1)]
    ng = [int(np.sum(st_rows_all[kind == 1] == k)) for k in range(N + 1)]
    nlp.structure = {"N": N, "nx": nx, "nu": nu, "ng": ng}
    nlp.lift = sp.csr_matrix(Pl)
    nlp.lbx, nlp.ubx = lbx, ubx
    nlp.to_solver = lambda z: guess_of(np.asarray(z, float))[order_v] / sig[order_v]
    nlp.scale = None
    nlp.build_time = time.perf_counter() - t0
    return nlp


_PRUNE = 1e-13
"""Entries below this fraction of their row's largest are round-off of a substitution."""


def _prune(R: sp.spmatrix) -> sp.csr_matrix:
    """``R`` without its round-off entries (``< _PRUNE`` of the row's largest)."""
    R = sp.csr_matrix(R)
    R.eliminate_zeros()
    if R.nnz == 0:
        return R
    big = np.maximum.reduceat(np.abs(R.data), R.indptr[:-1][np.diff(R.indptr) > 0])
    rowmax = np.zeros(R.shape[0])
    rowmax[np.diff(R.indptr) > 0] = big
    per = np.repeat(rowmax, np.diff(R.indptr))
    R.data[np.abs(R.data) <= _PRUNE * per] = 0.0
    R.eliminate_zeros()
    return R


def _chain_sample(V: _Variables, G: sp.csr_matrix, N: int, rng) -> np.ndarray:
    """A random motion of the chain: random stage-0 states and controls, every later
    state from its gap."""
    y = rng.standard_normal(len(V))
    stage = np.asarray(V.stage)
    role = np.asarray(V.role)
    for k in range(1, N + 1):
        idx = np.flatnonzero((stage == k) & (role == _STATE))
        y[idx] = G[idx] @ y
    return y


def _block_of(pc, z: int) -> str:
    for name, off, r, c in pc.layout.blocks:
        if off <= z < off + r * c:
            return name
    raise IndexError(z)


def _scales(V: _Variables, size: int, scale: dict, n: int, ne: int, T: float) -> np.ndarray:
    """Scale of every variable: q, v, a, e from ``scale``; the jerk, its jumps and the
    snap from the acceleration's (``a / T``, ``a / T²``); a carried value its source's."""
    def of(key, i, rows):
        v = scale.get(key)
        return 1.0 if v is None else float(np.broadcast_to(np.asarray(v, float), (rows,))[i])

    sig = np.ones(size)
    for k in range(size):
        lab = V.label[k].split(":")[-1]
        i = V.index[k]
        if lab in ("q", "v", "a"):
            sig[k] = of(lab, i, n)
        elif lab in ("j", "dj"):
            sig[k] = 4 * of("a", i, n) / T
        elif lab == "s":
            sig[k] = 16 * of("a", i, n) / T ** 2
        else:                                   # e, em, en
            sig[k] = of("e", i, ne)
    return sig


def _guesser(V, X, carries, colloc, n, ne, jumps, pc, zi):
    """Physical ``z`` -> physical stage-wise ``y`` (old variable order): the knots as they
    are, each interval's jerk and snap from its three accelerations, the copies."""
    N, h = colloc.N, colloc.widths
    jset = set(jumps)

    def guess(z):
        y = np.zeros(len(V))
        jend = np.zeros(n)
        for k in range(N + 1):
            for lab in ("q", "v", "a"):
                for i in range(n):
                    y[X[k, lab, i]] = z[zi(lab, i, 2 * k)]
            for i in range(ne):
                y[X[k, "e", i]] = z[zi("e", i, 2 * k)]
            if k == N:
                for i in range(n):
                    y[X[k, "j", i]] = jend[i]
                break
            for i in range(n):
                a0, am, a1 = (z[zi("a", i, 2 * k + d)] for d in range(3))
                # a(τ) = a0 + j τ + s τ²/2 through (h/2, am) and (h, a1)
                jp = (4 * am - 3 * a0 - a1) / h[k]
                s = 4 * (a1 - 2 * am + a0) / h[k] ** 2
                if i in jset:
                    y[X[k, "j", i]] = jend[i] if k > 0 else 0.0
                    y[X[k, "dj", i]] = jp - y[X[k, "j", i]]
                else:
                    y[X[k, "j", i]] = jp
                y[X[k, "s", i]] = s
                jend[i] = jp + s * h[k]
            for i in range(ne):
                y[X[k, "em", i]] = z[zi("e", i, 2 * k + 1)]
                y[X[k, "en", i]] = z[zi("e", i, 2 * k + 2)]
        for src, c in carries.items():
            y[c] = y[src]
        return y
    return guess
