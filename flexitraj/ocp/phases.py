"""A multi-phase NLP: the NLPs of consecutive phases, one after the other, joined by linear
link rows (continuity of the motion across a contact switch, a periodic relabelling).

Each phase is transcribed on its own grid, with its own node functions
(:meth:`~flexitraj.ocp.nlp.MechanicalOCP.transcribe`); :func:`stack` puts their solver
vectors end to end, ``x = (x_0, x_1, ...)``, and returns one :class:`~flexitraj.ocp.nlp.NLP`
whose objective is the sum of theirs, whose rows are theirs followed by the links, and whose
derivatives are block diagonal (the links are linear: no Hessian). :func:`solve_nlp` solves
it as any other (IPOPT).

The physical decision vector is the phases' ``z`` end to end; :attr:`PhasedLayout.phases`
gives each phase's slice and layout (``split``).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.sparse as sp

from flexitraj.ocp.nlp import NLP
from flexitraj.ocp.transcription import Layout


@dataclass(frozen=True)
class PhasedLayout(Layout):
    """The layout of the stacked physical vector: the phases' blocks, renamed
    ``"<phase>.<block>"``, and each phase's offset and own layout."""

    phases: tuple = ()
    """``((name, offset, layout), ...)`` per phase."""

    def split(self, z) -> list[dict]:
        """Physical ``z`` -> per phase, ``{block: (rows, cols) matrix}``."""
        z = np.asarray(z, float)
        return [lay.unpack(z[off:off + lay.size]) for _, off, lay in self.phases]

    def offset(self, phase: int, block: str, row: int, col: int) -> int:
        """Index in the stacked ``z`` of entry ``(row, col)`` of ``block`` of ``phase``
        (``col`` may be negative: from the last point)."""
        _, off, lay = self.phases[phase]
        for name, o, r, c in lay.blocks:
            if name == block:
                if not 0 <= row < r:
                    raise IndexError(f"row {row} of block {block!r} ({r} rows)")
                if not -c <= col < c:
                    raise IndexError(f"column {col} of block {block!r} ({c} columns)")
                return off + o + (col % c) * r + row
        raise KeyError(block)


@dataclass
class Link:
    """Linear rows ``lb <= A z <= ub`` over the stacked physical ``z``."""

    A: sp.spmatrix
    lb: np.ndarray
    ub: np.ndarray
    name: str


def phased_layout(nlps: list[NLP], names: list[str]) -> PhasedLayout:
    """The :class:`PhasedLayout` of the phases' physical vectors end to end."""
    blocks, phases, off = [], [], 0
    for nm, nlp in zip(names, nlps):
        for b, bo, r, c in nlp.layout.blocks:
            blocks.append((f"{nm}.{b}", off + bo, r, c))
        phases.append((nm, off, nlp.layout))
        off += nlp.layout.size
    return PhasedLayout(blocks=tuple(blocks), phases=tuple(phases))


def _f_g(nlp: NLP) -> ca.Function:
    return ca.Function("fg", [nlp.x, nlp.p], [nlp.f, ca.densify(nlp.g)])


def stack(nlps: list[NLP], *, names: list[str], links: list[Link]) -> NLP:
    """The phases' NLPs end to end, joined by ``links`` (see the module docstring).

    Parameters
    ----------
    nlps : list of NLP
        Flat NLPs (``x = z / scale``), one per phase, in time order.
    names : list of str
        A name per phase (prefix of its row names and blocks).
    links : list of Link
        Over the stacked physical ``z`` (:class:`PhasedLayout` ``.offset``).

    Returns
    -------
    NLP
        Its ``layout`` is a :class:`PhasedLayout`.
    """
    t0 = time.perf_counter()
    if any(nlp.lift is not None for nlp in nlps):
        raise ValueError("stack takes flat NLPs (MechanicalOCP.transcribe)")
    sizes = [nlp.size for nlp in nlps]
    offs = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
    total = int(offs[-1])
    x = ca.MX.sym("x", total)
    p = ca.MX.sym("p", 0)
    parts = ca.vertsplit(x, offs.tolist())
    scale = np.concatenate([nlp.scale if nlp.scale is not None else np.ones(nlp.size)
                            for nlp in nlps])
    layout = phased_layout(nlps, names)
    # link rows over the solver's x: A z = A diag(scale) x
    if links:
        A = sp.vstack([sp.csr_matrix(lk.A) for lk in links]).tocsr()
        lb_l = np.concatenate([np.broadcast_to(np.asarray(lk.lb, float), (lk.A.shape[0],))
                               for lk in links])
        ub_l = np.concatenate([np.broadcast_to(np.asarray(lk.ub, float), (lk.A.shape[0],))
                               for lk in links])
        link_names = [lk.name for lk in links for _ in range(lk.A.shape[0])]
    else:
        A, lb_l, ub_l, link_names = sp.csr_matrix((0, total)), np.zeros(0), np.zeros(0), []
    if A.shape[1] != total:
        raise ValueError(f"link rows over {A.shape[1]} variables, the phases have {total}")
    As = sp.csc_matrix(A @ sp.diags(scale))
    As.sum_duplicates()
    Adm = ca.DM(ca.Sparsity(As.shape[0], As.shape[1], As.indptr.tolist(),
                            As.indices.tolist()), As.data.tolist())
    fs, gs, grads, jacs = [], [], [], []
    lam_f = ca.MX.sym("lam_f")
    m_rows = [int(nlp.g.shape[0]) for nlp in nlps]
    lam_g = ca.MX.sym("lam_g", sum(m_rows) + As.shape[0])
    lams = ca.vertsplit(lam_g, np.concatenate([[0], np.cumsum(m_rows),
                                               [sum(m_rows) + As.shape[0]]]).astype(int)
                        .tolist())
    hess = []
    for nlp, xi, li in zip(nlps, parts, lams):
        f_i, g_i = _f_g(nlp)(xi, p)
        fs.append(f_i)
        gs.append(g_i)
        grads.append(nlp.grad_f(xi, p)[1])
        jacs.append(nlp.jac_g(xi, p)[1])
        hess.append(nlp.hess_l(xi, p, lam_f, li))
    lin = ca.mtimes(Adm, x)
    f = sum(fs[1:], fs[0])
    g = ca.densify(ca.vertcat(*gs, lin))
    grad_f = ca.Function("grad_f", [x, p], [f, ca.densify(ca.vertcat(*grads))],
                         ["x", "p"], ["f", "grad_f_x"])
    jac_g = ca.Function("jac_g", [x, p], [g, ca.vertcat(ca.diagcat(*jacs), ca.sparsify(Adm))],
                        ["x", "p"], ["g", "jac_g_x"])
    hess_l = ca.Function("hess_l", [x, p, lam_f, lam_g], [ca.diagcat(*hess)],
                         ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    gnames = tuple(f"{nm}: {r}" for nm, nlp in zip(names, nlps) for r in nlp.gnames)
    out = NLP(x=x, p=p, f=f, g=g, grad_f=grad_f, jac_g=jac_g, hess_l=hess_l,
              lbz=np.concatenate([nlp.lbz for nlp in nlps]),
              ubz=np.concatenate([nlp.ubz for nlp in nlps]),
              lbg=np.concatenate([nlp.lbg for nlp in nlps] + [lb_l]),
              ubg=np.concatenate([nlp.ubg for nlp in nlps] + [ub_l]),
              layout=layout, colloc=nlps[0].colloc, gnames=gnames + tuple(link_names),
              compile_time=sum(nlp.compile_time for nlp in nlps), scale=scale)
    out.build_time = sum(nlp.build_time for nlp in nlps) + time.perf_counter() - t0
    return out
