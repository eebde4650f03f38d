"""The stage-wise transcription (flexitraj.ocp.stagewise) and the FATROP solver.

1. the weighted squares of the jerk, snap and crackle penalties equal their quadratic
   matrices (Collocation.penalty_rows against jerk_quadratic, snap_quadratic,
   crackle_quadratic);
2. on the elastic half step's NLP (motor side, C³ link motion, LE joints of
   halfstep13_soft): at a random motion of the integrator chain, the stage-wise NLP's
   objective and rows equal the flat NLP's at the lifted ``z`` (every flat row is either
   a stage-wise row or identically satisfied), and its Jacobian is the stage structure
   FATROP reads (gap rows with +1 on the next state, every other row on one stage);
3. a pendulum swing (nonlinear node, bounds, C³ motion, snap and crackle penalties):
   IPOPT on the flat NLP, IPOPT on the stage-wise NLP and FATROP on it reach the same
   optimum;
4. ``[solver]``: bad names are one-line errors; FATROP with the trapezoidal scheme is
   refused.
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import flexitraj as ft
from flexitraj.errors import ProblemError
from flexitraj.ocp.nlp import MechanicalOCP, solve_nlp
from flexitraj.ocp.stagewise import transcribe_stagewise
from flexitraj.ocp.tasks.halfstep import halfstep_ocp, static_pose, default_guess
from flexitraj.ocp.transcription import Collocation, graded_knots

from paths import PROBLEMS


def test_penalty_rows_equal_the_quadratics():
    colloc = Collocation(scheme="hermite-simpson", intervals=7, duration=0.9,
                         knots=graded_knots(7, 0.9, 3.0))
    for ends in (True, False):
        R, w = colloc.penalty_rows(jerk=0.3, snap=0.2, crackle=0.1, crackle_ends=ends)
        Q = (0.3 * colloc.jerk_quadratic() + 0.2 * colloc.snap_quadratic()
             + 0.1 * colloc.crackle_quadratic(ends=ends))
        np.testing.assert_allclose(R.T @ np.diag(w) @ R, Q, rtol=1e-11,
                                   atol=1e-11 * np.abs(Q).max())
    tr = Collocation(scheme="trapezoidal", intervals=5, duration=1.0)
    R, w = tr.penalty_rows(jerk=2.0)
    np.testing.assert_allclose(R.T @ np.diag(w) @ R, 2.0 * tr.jerk_quadratic(), rtol=1e-12)


def _halfstep_ocp(path, N):
    problem = ft.load_problem(path)
    model = ft.build_model(problem.robot)
    task = problem.task
    qs = static_pose(model, task, target=task.start, q_guess=default_guess(model))
    qe = static_pose(model, task, target=task.end, q_guess=default_guess(model))
    colloc = Collocation(scheme="hermite-simpson", intervals=N, duration=task.duration,
                         knots=graded_knots(N, task.duration, 3.0))
    mid = int(np.argmin(np.abs(colloc.t - colloc.T / 2)))
    ocp = halfstep_ocp(model, task, problem.robot.foot, q_start=qs, q_end=qe, mid_index=mid,
                       motor_side=True, colloc=colloc)
    return ocp, colloc


def test_stagewise_nlp_equals_the_flat_one():
    ocp, colloc = _halfstep_ocp(PROBLEMS / "halfstep13_soft.toml", 6)
    assert ocp.driven                          # LE joints: jerk jumps on them
    rng = np.random.default_rng(1)
    flat = ocp.transcribe(colloc)
    st = transcribe_stagewise(ocp, colloc)
    S = st.structure
    assert S["N"] == colloc.N and len(S["nx"]) == colloc.N + 1
    assert sum(S["nx"]) + sum(S["nu"]) == st.size
    # a random motion of the chain: random controls and first state, the gaps for the rest
    jac_f = st.jac_g
    x = rng.standard_normal(st.size)
    g_of = st.functions()[1]
    gap = np.array([nm == "integrator chain (gap)" for nm in st.gnames])
    for _ in range(3):          # the gaps are linear: Newton on them is exact
        J = np.array(ca.densify(jac_f(x, [])[1]))
        r = np.array(g_of(x)).ravel() - st.lbg
        dx, *_ = np.linalg.lstsq(J[gap], -r[gap], rcond=None)
        x = x + dx
    assert np.abs(np.array(g_of(x)).ravel()[gap] - st.lbg[gap]).max() < 1e-9
    z = st.physical(x)
    f_s, g_s = (np.array(F(x)).ravel() for F in st.functions())
    f_f, g_f = (np.array(F(flat.scaled(z))).ravel() for F in flat.functions())
    assert abs(f_s[0] - f_f[0]) <= 1e-9 * max(1.0, abs(f_f[0]))
    # every flat row: a stage-wise row of the same name and value, or identically zero
    names_f = np.array(flat.gnames, dtype=object)
    names_s = np.array(st.gnames, dtype=object)
    for name in sorted(set(flat.gnames)):
        vf = np.sort(g_f[names_f == name])
        if name in ("collocation", "jerk continuity"):
            assert np.abs(vf).max() < 1e-8 * max(1.0, np.abs(z).max()), name
            assert name not in set(st.gnames)
            continue
        vs = np.sort(g_s[names_s == name])
        assert vs.size == vf.size, name
        np.testing.assert_allclose(vs, vf, rtol=1e-8, atol=1e-8 * (1 + np.abs(vf).max()),
                                   err_msg=name)
    # the bounds of the points that are no longer variables (the midpoints): rows with
    # the value and the bounds of those entries of z
    mid = np.array([nm.endswith("bounds (at a midpoint)") for nm in st.gnames])
    at = _midpoint_bounded(flat, colloc)
    assert mid.sum() == at.size > 0
    np.testing.assert_allclose(np.sort(g_s[mid]), np.sort(z[at]), rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(np.sort(st.lbg[mid]), np.sort(flat.lbz[at]))
    np.testing.assert_array_equal(np.sort(st.ubg[mid]), np.sort(flat.ubz[at]))
    # the stage structure: gap rows +1 on the next state, other rows on one stage
    J = np.array(ca.densify(jac_f(x, [])[1]))
    col0 = np.concatenate([[0], np.cumsum(np.array(S["nx"]) + np.array(S["nu"]))])
    row = 0
    for k in range(S["N"] + 1):
        if k < S["N"]:
            nxt = J[row:row + S["nx"][k + 1]]
            np.testing.assert_array_equal(
                nxt[:, col0[k + 1]:col0[k + 1] + S["nx"][k + 1]], np.eye(S["nx"][k + 1]))
            outside = np.delete(nxt, np.r_[col0[k]:col0[k + 1] + S["nx"][k + 1]], axis=1)
            assert not outside.any()
            row += S["nx"][k + 1]
        path = J[row:row + S["ng"][k]]
        assert not np.delete(path, np.r_[col0[k]:col0[k + 1]], axis=1).any()
        row += S["ng"][k]
    assert row == J.shape[0]


def _midpoint_bounded(flat, colloc):
    """Indices of z at the midpoints with a finite bound."""
    bounded = np.isfinite(flat.lbz) | np.isfinite(flat.ubz)
    idx = []
    for name, off, rows, cols in flat.layout.blocks:
        for k in range(1, cols, 2):
            for i in range(rows):
                j = off + k * rows + i
                if bounded[j]:
                    idx.append(j)
    return np.array(idx, int)


def test_squares_weights_broadcast_and_linearity():
    """Weights broadcast to the rows' shape by numpy's rules (column-major as casadi's
    vec); a nonlinear squared row is refused."""
    q, v, a = (ca.SX.sym(nm, 2) for nm in "qva")
    node = ca.Function("node", [q, v, a], [ca.sumsqr(a), ca.SX(0, 1)])

    def bounds(c):
        K, nb = c.n_points, c.N * 2
        return np.zeros((0, K)), np.zeros((0, K)), np.zeros((0, nb)), np.zeros((0, nb))
    colloc = Collocation(scheme="hermite-simpson", intervals=3, duration=1.0)
    w_col = np.array([[1.0], [3.0]])             # per coordinate, broadcast over points
    quads = {}
    for label, sq in (("broadcast", lambda c, Z: [(Z["q"], w_col)]),
                      ("full", lambda c, Z: [(Z["q"], np.repeat(w_col, c.n_points, 1))]),
                      ("quadratic", None)):
        ocp = MechanicalOCP(n=2, node=node, bounds=bounds, squares=sq, compile=False,
                            quadratic=(None if sq else (lambda c, Z: ca.sum2(
                                Z["q"][0, :] ** 2) + 3 * ca.sum2(Z["q"][1, :] ** 2))))
        quads[label] = ocp.pieces(colloc).Q.toarray()
    np.testing.assert_allclose(quads["broadcast"], quads["full"], rtol=1e-14)
    np.testing.assert_allclose(quads["broadcast"], quads["quadratic"], rtol=1e-12)
    bad = MechanicalOCP(n=2, node=node, bounds=bounds, compile=False,
                        squares=lambda c, Z: [(Z["q"] ** 2, 1.0)])
    with pytest.raises(ValueError, match="linear"):
        bad.pieces(colloc)


def _pendulum_ocp():
    q, v, a = (ca.SX.sym(n) for n in "qva")
    node = ca.Function("node", [q, v, a], [(a + 9.81 * ca.sin(q)) ** 2 + 0.01 * a ** 2, q])

    def bounds(c):
        K, nb = c.n_points, c.N * 2
        return (-1.05 * np.ones((1, K)), 1.05 * np.ones((1, K)),
                -1.05 * np.ones((1, nb)), 1.05 * np.ones((1, nb)))
    zero = np.zeros(1)
    return MechanicalOCP(n=1, node=node, bounds=bounds, jerk_weight=1e-4,
                         fixed={("q", "start"): zero, ("q", "end"): np.ones(1),
                                ("v", "start"): zero, ("v", "end"): zero},
                         jerk_continuous=True, snap_weight=1e-6, crackle_weight=1e-7,
                         crackle_ends=False, static_ends=True)


def test_fatrop_reaches_the_flat_optimum():
    ocp = _pendulum_ocp()
    colloc = Collocation(scheme="hermite-simpson", intervals=20, duration=1.0,
                         knots=graded_knots(20, 1.0, 2.0))
    flat = ocp.transcribe(colloc)
    guess = np.zeros(flat.layout.size)
    ref = solve_nlp(flat, guess=guess, verbose=False)
    assert ref.success
    st = transcribe_stagewise(ocp, colloc)
    for solver in ("ipopt", "fatrop"):
        res = solve_nlp(st, guess=guess, verbose=False, solver=solver)
        assert res.success, (solver, res.status)
        assert abs(res.objective - ref.objective) <= 1e-6 * abs(ref.objective), solver
        # the motion (the accelerations are weakly determined: tiny snap weights)
        for key, tol in (("q", 1e-5), ("v", 1e-4), ("a", 1e-3)):
            np.testing.assert_allclose(res.values[key], ref.values[key],
                                       atol=tol * np.abs(ref.values[key]).max(),
                                       err_msg=f"{solver}: {key}")
    with pytest.raises(ValueError, match="stage-wise"):
        solve_nlp(flat, guess=guess, verbose=False, solver="fatrop")
    with pytest.raises(ValueError, match="hermite-simpson"):
        transcribe_stagewise(ocp, Collocation(scheme="trapezoidal", intervals=4, duration=1.0))


@pytest.mark.parametrize("override, needle", [
    ("solver.name=snopt", "solver.name"),
    ("solver.initial_guess=zero", "solver.initial_guess"),
    ("solver.nam=fatrop", "did you mean"),
])
def test_solver_table_errors(override, needle):
    with pytest.raises(ProblemError) as err:
        ft.load_problem(PROBLEMS / "halfstep13.toml", overrides=[override])
    assert needle in str(err.value)
    assert "\n" not in str(err.value)


def test_fatrop_needs_hermite_simpson():
    with pytest.raises(ProblemError, match="hermite-simpson"):
        ft.load_problem(PROBLEMS / "halfstep13.toml",
                        overrides=["solver.name=fatrop", "transcription.scheme=trapezoidal"])
    p = ft.load_problem(PROBLEMS / "halfstep13.toml", overrides=["solver.name=fatrop"])
    assert p.solver.name == "fatrop" and p.solver.initial_guess == "coarse"


def test_gradient_and_rows_are_dense_outputs():
    """The solvers read the objective's gradient and the rows as dense arrays: a sparse
    output (a variable absent from the objective) would leave an entry unwritten, read
    from whatever the memory held (IPOPT met invalid numbers at iteration 0)."""
    ocp = _pendulum_ocp()
    colloc = Collocation(scheme="hermite-simpson", intervals=20, duration=1.0,
                         knots=graded_knots(20, 1.0, 2.0))
    for nlp in (ocp.transcribe(colloc), transcribe_stagewise(ocp, colloc)):
        for fun, out in ((nlp.grad_f, "grad_f_x"), (nlp.jac_g, "g")):
            assert fun.sparsity_out(out).is_dense(), (fun.name(), out)
    # the stage-wise NLP has variables outside the objective (what made it sparse)
    st = transcribe_stagewise(ocp, colloc)
    fx = ca.Function("f", [st.x], [st.f]).expand()
    xs = ca.SX.sym("x", st.size)
    assert ca.jacobian(fx(xs), xs).nnz() < st.size
