"""Drake against flexitraj on the same rigid half step (see benchmarks/README.md).

    python benchmarks/bench_drake.py [--grids 25 50] [--problem problems/halfstep13_rigid.toml]
    python benchmarks/bench_drake.py --quick          # N = 25 only

Needs ``pip install -e ".[bench]"`` (``drake`` from PyPI, with its bundled IPOPT), casadi
and a C compiler. Nothing is written outside temporary folders.

What is solved
--------------
The rigid half step of the problem (default ``problems/halfstep13_rigid.toml``), read
from ``problem.task`` and ``problem.robot`` (nothing of it is restated here):

* **flexitraj**: ``ft.synthesize(problem, reference="rigid", intervals=N)``.
* **Drake**: ``pydrake.planning.DirectCollocation`` on a ``MultibodyPlant`` parsed from
  flexitraj's own URDF export (``flexitraj.export.urdf.to_urdf(robot.rigid())``), its root link
  ``ground`` (the stance sole's platform) welded to the world, gravity
  ``robot.gravity``, one joint actuator per motor joint (the input ``u`` is the joint
  torque, flexitraj's load torque ``P``). Same knots (the graded grid of
  ``problem.transcription``, each time step fixed), same static end postures (flexitraj's
  ``static_pose``, or ``task.q_start``/``task.q_end``), same joint limits, and at every
  knot: ZMP in the foot box shrunk by ``zmp_margin``, vertical force at most
  ``-0.05 m g``, swing point above the ground and in its lane (``lane_y_min``), swing
  foot tilt at most ``swing_tilt_max``, the swing sole's four corners above the lift-off
  profile (``halfstep.lift_profile``; free at both ends), ``|u| <= torque_limit``; all
  of these rows but the
  torque bound also at every interval midpoint (Drake's Hermite midpoint state, the
  input there linearly interpolated), the mid-swing clearance at flexitraj's point (a
  knot, or for odd N the midpoint of the middle interval). Costs: flexitraj's
  ``weights.zmp |ZMP - zmp_target|^2 + weights.torque |u|^2 + weights.velocity |v|^2 +
  weights.acceleration |a|^2`` with flexitraj's quadrature weights at knots and midpoints,
  plus ``weights.jerk`` times flexitraj's ``jerk_quadratic`` of the accelerations at the
  points. At a midpoint ``v``, ``a`` and ``u`` are linear in the knot variables (the
  Hermite interpolation; Drake's defect makes ``f(x_mid, u_mid)`` the interpolant's
  derivative), so all of these but the ZMP term are exact quadratic costs.
  Initial guess: the quintic minimum-jerk blend of the end postures (flexitraj's
  former one; ``u`` its inverse dynamics at the knots). Solver: Drake's
  ``IpoptSolver`` (its IPOPT, linear solver SPRAL) with flexitraj's ``tol = 1e-8``
  and ``mu_strategy = adaptive``.

What differs (what Drake's ``DirectCollocation`` allows or imposes)
------------------------------------------------------------------
* **Forward-dynamics form.** Decision variables are the knot states ``x = (q, v)``
  and inputs ``u``; the Hermite–Simpson defect evaluates ``f(x, u)`` (Drake's
  forward dynamics, in AutoDiffXd) at the knots and at the interval midpoints with the
  input linearly interpolated (first-order hold). flexitraj's form is implicit: ``q, v,
  a`` at knots *and* midpoints are variables, the torque follows from the RNEA.
* **L-BFGS.** Drake's IPOPT interface passes no Hessian: IPOPT runs with
  ``hessian_approximation = limited-memory``. flexitraj gives IPOPT the exact Hessian of
  the Lagrangian (structured, compiled).
* **The ZMP needs the weld reaction.** The ZMP is a function of the ground wrench,
  i.e. of the accelerations. Added variables: ``a_k`` (``n``) and ``zmp_k`` (2) at each
  knot, ``zmp`` (2) at each midpoint, with the equality constraints ``a_k = f_v(x_k,
  u_k)`` and ``zmp = ZMP(wrench)``, the wrench being the reaction of the world–``ground``
  weld (``MultibodyPlant``'s reaction-forces port). They are evaluated in one Python
  function per knot and one per midpoint, in AutoDiffXd with respect to the plant's
  ``(x, u)`` only (then chained), so IPOPT gets exact first derivatives. The ZMP box is a
  bound on the ZMP variables; flexitraj's rows are linear in the wrench. Both are
  equivalent while the foot presses on the ground.
* **Points only, no end jerk.** flexitraj also bounds the ZMP, force and swing rows
  between the points, and fixes zero jerk at both ends (Drake has no jerk variable):
  neither is transcribed. The static ends ``v = 0, a = 0`` are (``a_0 = a_N = 0`` fixes
  ``u`` there to the gravity torque).
* **No scaling.** flexitraj scales every variable by its guess; Drake's program is not
  scaled.
* Task fields this script does not know (another reformulation of the task) are
  printed as "not transcribed for Drake" and left out of the Drake program only.

What is printed
---------------
For each N: build (everything up to the solver call: models, plant, program; for
flexitraj the NLP transcription, the C compilation on a cold cache, the static end
postures and the guess) and solve (the solver call), *cold* (first in a fresh process,
flexitraj with ``FLEXITRAJ_CACHE`` an empty temporary folder) and *warm* (the second, same
process), the ratios flexitraj / Drake; both solutions evaluated with flexitraj's own
objective (``halfstep_ocp``'s node at the Hermite–Simpson points, its quadrature
weights and jerk term; Drake's midpoints from its Hermite interpolation and forward
dynamics); the max difference of the two ZMP paths at the points; a check that Drake's
plant of the URDF reproduces flexitraj's load torque and platform wrench.
Goal (issue 15): flexitraj <= 0.1 x Drake warm at N = 50.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
try:
    from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
except ImportError:          # main() says what to install
    ExtractGradient = ExtractValue = InitializeAutoDiff = None

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import flexitraj as ft  # noqa: E402
from benchmarks.common import cpu_name, load_average  # noqa: E402
from flexitraj.model.dynamics import build_model  # noqa: E402
from flexitraj.ocp.tasks.halfstep import (default_guess, halfstep_ocp, joint_bounds,
    lift_profile, static_pose)
from flexitraj.ocp.transcription import Collocation, graded_knots, minimum_jerk  # noqa: E402
from flexitraj.export.urdf import to_urdf  # noqa: E402

PROBLEM = ROOT / "problems" / "halfstep13_rigid.toml"

KNOWN_TASK_FIELDS = {"kind", "duration", "swing_point", "start", "end", "clearance",
                     "lane_y_min", "swing_tilt_max", "zmp_target", "zmp_margin",
                     "torque_limit", "weights", "q_start", "q_end", "swing_lift"}
"""Task fields the Drake program transcribes (or, for ``kind``, checks)."""
KNOWN_WEIGHTS = {"zmp", "torque", "velocity", "acceleration", "jerk"}


# --------------------------------------------------------------------- the shared task
def grid(problem, N: int) -> Collocation:
    """flexitraj's collocation grid of the problem at N intervals."""
    task, tr = problem.task, problem.transcription
    return Collocation(scheme=tr.scheme, intervals=N, duration=task.duration,
                       knots=graded_knots(N, task.duration, tr.end_refinement))


def end_postures(problem, m):
    """The static end postures (n,) that ``synthesize`` uses for the rigid reference."""
    task, robot = problem.task, problem.robot

    def pose(target, given):
        if given is None:
            return static_pose(m, task, target=target, q_guess=default_guess(m))
        names = robot.joint_names
        return np.array([given[names.index(nm)] for nm in m.joint_names], float)
    return pose(task.start, task.q_start), pose(task.end, task.q_end)


def untranscribed(task) -> list[str]:
    """Task fields and weights with a value that the Drake program leaves out."""
    out = []
    for f in dataclasses.fields(task):
        if f.name in KNOWN_TASK_FIELDS:
            continue
        val = getattr(task, f.name)
        if val is None or val is False:
            continue
        out.append(f"task.{f.name} = {val!r}")
    for k in task.weights:
        if k not in KNOWN_WEIGHTS and task.weights[k]:
            out.append(f"task.weights.{k} = {task.weights[k]!r}")
    return out


# ---------------------------------------------------------------------------- Drake
class DrakeHalfStep:
    """The half step as a Drake ``DirectCollocation`` program (see the module docstring).

    Parameters
    ----------
    problem : flexitraj.Problem
    N : int
        Intervals (``N + 1`` knots).
    """

    def __init__(self, problem, N: int):
        import logging

        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import MultibodyPlant
        from pydrake.planning import DirectCollocation
        from pydrake.solvers import IpoptSolver
        from pydrake.trajectories import PiecewisePolynomial

        t0 = time.perf_counter()
        # the URDF's joint limits are bounds of the program; a continuous plant warns that
        # it does not enforce them itself, at every context clone
        logging.getLogger("drake").setLevel(logging.ERROR)
        task, robot = problem.task, problem.robot
        if task.kind != "halfstep":
            raise ValueError(f"{problem.file}: task.kind {task.kind!r} is not 'halfstep'")
        rigid = robot.rigid()
        m = build_model(rigid)                     # flexitraj's rigid model (names, poses)
        self.m = m
        n = m.n
        self.n = n
        colloc = grid(problem, N)
        self.colloc = colloc
        q0, q1 = end_postures(problem, m)
        self.q0, self.q1 = q0, q1

        # --- plant from flexitraj's URDF, ground welded to the world
        plant = MultibodyPlant(0.0)
        Parser(plant).AddModelsFromString(to_urdf(rigid), "urdf")
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("ground"))
        plant.mutable_gravity_field().set_gravity_vector(np.asarray(robot.gravity, float))
        motors = [m.joint_names[i] for i in m.index_motor]
        self.motor_index = np.asarray(m.index_motor, int)
        for nm in motors:
            plant.AddJointActuator(nm, plant.GetJointByName(nm), np.inf)
        plant.Finalize()
        self.plant = plant
        # flexitraj joint k <-> Drake position index perm[k]
        self.perm = np.array([plant.GetJointByName(nm).position_start() for nm in m.joint_names])
        assert plant.num_positions() == n and plant.num_velocities() == n
        welds = [j for j in (plant.get_joint(i) for i in plant.GetJointIndices())
                 if j.parent_body().index() == plant.world_body().index()]
        self.weld_index = welds[0].index()
        self.plant_ad = plant.ToAutoDiffXd()
        self.ctx = {float: plant.CreateDefaultContext(),
                    object: self.plant_ad.CreateDefaultContext()}
        self.fixed_u = {}
        foot_joint = rigid.point(task.swing_point).joint
        self.swing_xyz = np.asarray(rigid.point(task.swing_point).xyz, float).reshape(3, 1)
        self.foot_frame = {float: plant.GetFrameByName(foot_joint),
                           object: self.plant_ad.GetFrameByName(foot_joint)}
        R0 = m.frame(np.zeros(n), foot_joint)[:3, :3]
        self.up_body = R0.T @ np.array([0.0, 0.0, 1.0])
        # the swing sole's corners (flexitraj's lift-off rows), in the swing foot's frame
        sx, sy = robot.foot.size / 2
        self.corners_body = np.array([R0.T @ np.array([cx, cy, 0.0])
                                      for cx in (-sx, sx) for cy in (-sy, sy)]).T
        mg = m.total_mass * float(np.linalg.norm(robot.gravity))

        # --- the program
        dc = DirectCollocation(plant, plant.CreateDefaultContext(), N + 1,
                               1e-4, task.duration,
                               input_port_index=plant.get_actuation_input_port().get_index())
        self.dc = dc
        prog = dc.prog()
        h = np.diff(colloc.t[colloc.knots])
        for i, hi in enumerate(h):
            prog.AddBoundingBoxConstraint(hi, hi, dc.time_step(i))
        qlo, qhi = joint_bounds(m)
        lo_d, hi_d = np.full(n, -np.inf), np.full(n, np.inf)
        lo_d[self.perm], hi_d[self.perm] = qlo, qhi
        tl = task.torque_limit
        for k in range(N + 1):
            xk = dc.state(k)
            prog.AddBoundingBoxConstraint(lo_d, hi_d, xk[:n])
            prog.AddBoundingBoxConstraint(-tl, tl, dc.input(k))
        qd0, qd1 = np.zeros(n), np.zeros(n)
        qd0[self.perm], qd1[self.perm] = q0, q1
        prog.AddBoundingBoxConstraint(np.concatenate([qd0, np.zeros(n)]),
                                      np.concatenate([qd0, np.zeros(n)]), dc.initial_state())
        prog.AddBoundingBoxConstraint(np.concatenate([qd1, np.zeros(n)]),
                                      np.concatenate([qd1, np.zeros(n)]), dc.final_state())
        # acceleration and ZMP variables at the knots, ZMP variables at the midpoints;
        # one Python function per knot and one per interval midpoint
        m_u = self.motor_index.size
        self.A = prog.NewContinuousVariables(n, N + 1, "a")
        self.Z = prog.NewContinuousVariables(2, N + 1, "zmp")
        self.Zm = prog.NewContinuousVariables(2, N, "zmp_mid")
        lo_box, hi_box = robot.foot.bounds(task.zmp_margin)
        mid = int(np.argmin(np.abs(colloc.t - colloc.T / 2)))
        self.lane, self.tilt = task.lane_y_min is not None, task.swing_tilt_max is not None
        rows_lb = [np.zeros(2), [-np.inf, 0.0]]
        rows_ub = [np.zeros(2), [-0.05 * mg, np.inf]]
        if self.lane:
            rows_lb.append([task.lane_y_min])
            rows_ub.append([np.inf])
        if self.tilt:
            rows_lb.append([np.cos(task.swing_tilt_max)])
            rows_ub.append([np.inf])
        rows_lb.append(np.zeros(4))          # swing-sole corners above the lift profile
        rows_ub.append(np.full(4, np.inf))
        lb, ub = np.concatenate(rows_lb), np.concatenate(rows_ub)
        t_knot = colloc.t[colloc.knots]
        # knot k: z = (x, u, a, zmp); the plant sees (x, u)
        nz = 3 * n + m_u + 2
        S_knot = np.eye(nz)[:2 * n + m_u]
        D_knot = np.zeros((n + lb.size, nz))
        D_knot[:n, 2 * n + m_u:3 * n + m_u] = np.eye(n)
        D_knot[n:n + 2, -2:] = np.eye(2)
        for k in range(N + 1):
            lbk = np.concatenate([np.zeros(n), lb])
            if mid == 2 * k:
                lbk[n + 3] = task.clearance
            lbk[-4:] = lift_profile(task, t_knot[k]) if 0 < k < N else -np.inf
            prog.AddConstraint(
                lambda z: self._rows(z, S_knot, D_knot, True), lbk,
                np.concatenate([np.zeros(n), ub]),
                np.concatenate([dc.state(k), dc.input(k), self.A[:, k], self.Z[:, k]]),
                description=f"knot {k}")
            prog.AddBoundingBoxConstraint(lo_box, hi_box, self.Z[:, k])
        # midpoint of interval i: z = (x_i, x_i+1, u_i, u_i+1, a_i, a_i+1, zmp_mid); the
        # plant sees Drake's Hermite midpoint state and the first-order-hold input
        nz = 6 * n + 2 * m_u + 2
        for i in range(N):
            S = np.zeros((2 * n + m_u, nz))
            I, hi = np.eye(n), h[i]
            S[:n, :n] = S[:n, 2 * n:3 * n] = I / 2                      # q
            S[:n, n:2 * n], S[:n, 3 * n:4 * n] = hi / 8 * I, -hi / 8 * I
            S[n:2 * n, n:2 * n] = S[n:2 * n, 3 * n:4 * n] = I / 2        # v
            o = 4 * n + 2 * m_u
            S[n:2 * n, o:o + n], S[n:2 * n, o + n:o + 2 * n] = hi / 8 * I, -hi / 8 * I
            S[2 * n:, 4 * n:4 * n + m_u] = S[2 * n:, 4 * n + m_u:o] = np.eye(m_u) / 2
            D = np.zeros((lb.size, nz))
            D[:2, -2:] = np.eye(2)
            lbi = lb.copy()
            if mid == 2 * i + 1:
                lbi[3] = task.clearance
            lbi[-4:] = lift_profile(task, (t_knot[i] + t_knot[i + 1]) / 2)
            prog.AddConstraint(
                lambda z, S=S, D=D: self._rows(z, S, D, False), lbi, ub,
                np.concatenate([dc.state(i), dc.state(i + 1), dc.input(i), dc.input(i + 1),
                                self.A[:, i], self.A[:, i + 1], self.Zm[:, i]]),
                description=f"midpoint {i}")
            prog.AddBoundingBoxConstraint(lo_box, hi_box, self.Zm[:, i])
        prog.AddBoundingBoxConstraint(0.0, 0.0, self.A[:, 0])
        prog.AddBoundingBoxConstraint(0.0, 0.0, self.A[:, N])
        # costs: flexitraj's quadrature weights at knots and midpoints. v, a and u at a
        # midpoint are linear in the knot variables (Hermite interpolation; Drake's defect
        # makes f(x_mid, u_mid) its derivative), so every term but the ZMP's is an exact
        # quadratic, the jerk term included (flexitraj's jerk_quadratic over the points)
        W = task.weights
        K = colloc.n_points
        wq = np.asarray(colloc.weights, float)
        Mv, Ma = np.zeros((K, 2 * (N + 1))), np.zeros((K, 2 * (N + 1)))
        Mu = np.zeros((K, N + 1))
        for k in range(N + 1):
            Mv[2 * k, k] = Ma[2 * k, N + 1 + k] = Mu[2 * k, k] = 1.0
        for i in range(N):
            j, hi = 2 * i + 1, h[i]
            Mv[j, [i, i + 1, N + 1 + i, N + 2 + i]] = [0.5, 0.5, hi / 8, -hi / 8]
            Ma[j, [i, i + 1, N + 1 + i, N + 2 + i]] = [-1.5 / hi, 1.5 / hi, -0.25, -0.25]
            Mu[j, [i, i + 1]] = 0.5
        Qj = np.asarray(colloc.jerk_quadratic(), float)
        jw = float(W["jerk"]) if "jerk" in W else 0.0
        Hva = 2 * (W["velocity"] * Mv.T @ np.diag(wq) @ Mv + W["acceleration"] * Ma.T
                   @ np.diag(wq) @ Ma + jw * Ma.T @ Qj @ Ma)
        Hu = 2 * W["torque"] * Mu.T @ np.diag(wq) @ Mu
        Xv = np.vstack([dc.state(k)[n:] for k in range(N + 1)]).T      # (n, N + 1)
        Uv = np.vstack([dc.input(k) for k in range(N + 1)]).T
        for r in range(n):
            prog.AddQuadraticCost(Hva, np.zeros(2 * (N + 1)),
                                  np.concatenate([Xv[r], self.A[r]]), is_convex=True)
        for r in range(m_u):
            prog.AddQuadraticCost(Hu, np.zeros(N + 1), Uv[r], is_convex=True)
        target = np.asarray(task.zmp_target, float)
        Zall = np.zeros((2, K), dtype=object)
        Zall[:, 0::2], Zall[:, 1::2] = self.Z, self.Zm
        for c in range(2):
            prog.AddQuadraticErrorCost(2 * W["zmp"] * np.diag(wq) / 2, np.full(K, target[c]),
                                       Zall[c])
        # initial guess: flexitraj's (minimum-jerk blend, u by inverse dynamics)
        qg, vg, ag = minimum_jerk(colloc, q0, q1)
        kn = colloc.knots
        P = np.atleast_2d(m.evaluate("load_torque", qg[:, kn].T, vg[:, kn].T, ag[:, kn].T))
        xg = np.zeros((2 * n, N + 1))
        xg[self.perm] = qg[:, kn]
        xg[n + self.perm] = vg[:, kn]
        tk = colloc.t[kn]
        dc.SetInitialTrajectory(PiecewisePolynomial.FirstOrderHold(tk, P[:, self.motor_index].T),
                                PiecewisePolynomial.FirstOrderHold(tk, xg))
        ag_d = np.zeros((n, N + 1))
        ag_d[self.perm] = ag[:, kn]
        prog.SetInitialGuess(self.A, ag_d)
        zg = np.array([np.asarray(m.zmp(qg[:, j], vg[:, j], ag[:, j])).ravel() for j in kn]).T
        prog.SetInitialGuess(self.Z, zg)
        md = np.arange(1, colloc.n_points, 2)
        prog.SetInitialGuess(self.Zm, np.array([np.asarray(m.zmp(qg[:, j], vg[:, j], ag[:, j]))
                                                .ravel() for j in md]).T)
        self.solver = IpoptSolver()
        from pydrake.solvers import SolverOptions
        self.options = SolverOptions()
        self.options.SetOption(self.solver.solver_id(), "tol", 1e-8)
        self.options.SetOption(self.solver.solver_id(), "mu_strategy", "adaptive")
        self.options.SetOption(self.solver.solver_id(), "max_iter", 5000)
        self.options.SetOption(self.solver.solver_id(), "print_level", 0)
        self.build_time = time.perf_counter() - t0

    # -- one knot: a - f_v(x, u), zmp - ZMP(x, u), Fz, swing z, lane y, tilt, sole corners
    def _state(self, dtype, x, u):
        plant = self.plant if dtype is float else self.plant_ad
        ctx = self.ctx[dtype]
        plant.SetPositionsAndVelocities(ctx, x)
        plant.get_actuation_input_port().FixValue(ctx, u)
        return plant, ctx

    def wrench(self, plant, ctx):
        """Platform wrench (F, M) (6,) in flexitraj's convention (what the robot exerts
        on the platform, about the world origin): minus the weld's reaction on ``ground``."""
        F = plant.get_reaction_forces_output_port().Eval(ctx)[int(self.weld_index)]
        return -np.concatenate([F.translational(), F.rotational()])

    def _swing(self, plant, ctx, dtype):
        fr = self.foot_frame[dtype]
        p = plant.CalcPointsPositions(ctx, fr, self.swing_xyz.astype(dtype),
                                      plant.world_frame()).ravel()
        R = plant.CalcRelativeTransform(ctx, plant.world_frame(), fr).rotation().matrix()
        return p, R @ self.up_body, p[2] + (R @ self.corners_body)[2]

    def _plant_rows(self, y, knot: bool):
        """The nonlinear part of the rows at the plant input ``y = (x, u)``: at a knot
        ``-f_v(x, u)`` (n), then ``-ZMP``, ``Fz``, swing z, [lane y], [tilt], the heights of
        the swing sole's four corners."""
        n = self.n
        dtype = float if y.dtype == float else object
        plant, ctx = self._state(dtype, y[:2 * n], y[2 * n:])
        w = self.wrench(plant, ctx)
        Fz, Mx, My = w[2], w[3], w[4]
        p, up, corners = self._swing(plant, ctx, dtype)
        rows = [-np.array([-My / Fz, Mx / Fz]), [Fz, p[2]]]
        if knot:
            rows.insert(0, -plant.EvalTimeDerivatives(ctx).CopyToVector()[n:])
        if self.lane:
            rows.append([p[1]])
        if self.tilt:
            rows.append([up[2]])
        rows.append(corners)
        return np.concatenate(rows)

    def _rows(self, z, S, D, knot: bool):
        """Constraint rows ``D z + F(S z)`` (``F``: :meth:`_plant_rows`). For AutoDiffXd
        ``z`` the plant is differentiated with respect to ``S z`` alone (fewer AutoDiff
        derivatives than the binding's variables), then chained by ``S``."""
        if z.dtype == float:
            return D @ z + self._plant_rows(S @ z, knot)
        zv, zg = ExtractValue(z).ravel(), ExtractGradient(z)
        y = InitializeAutoDiff(S @ zv).ravel()
        F = self._plant_rows(y, knot)
        val = D @ zv + ExtractValue(F).ravel()
        grad = (D + ExtractGradient(F) @ S) @ zg
        return InitializeAutoDiff(val, grad).ravel()

    def _knot_rows(self, z):
        """The rows of one knot, ``z = (x, u, a, zmp)`` (floats; for tests)."""
        n, m_u = self.n, self.motor_index.size
        S = np.eye(z.size)[:2 * n + m_u]
        D = np.zeros((n + 2, z.size))
        D[:n, 2 * n + m_u:3 * n + m_u] = np.eye(n)
        D[n:n + 2, -2:] = np.eye(2)
        F = self._plant_rows(S @ z, True)
        F[:n + 2] += D @ z
        return F

    def solve(self) -> dict:
        """Solve; return times, status and the motion at flexitraj's points (knots and
        Hermite midpoints), in flexitraj's joint order."""
        # IPOPT's own summary goes to a file: its iteration count (not in Drake's details)
        fd, self._log = tempfile.mkstemp(suffix=".ipopt")
        os.close(fd)
        self.options.SetOption(self.solver.solver_id(), "output_file", self._log)
        self.options.SetOption(self.solver.solver_id(), "file_print_level", 3)
        t0 = time.perf_counter()
        res = self.solver.Solve(self.dc.prog(), None, self.options)
        solve = time.perf_counter() - t0
        det = res.get_solver_details()
        iterations = -1
        with open(self._log, encoding="utf-8", errors="replace") as fh:
            for line in fh:
                if line.startswith("Number of Iterations"):
                    iterations = int(line.split(":")[1])
        os.unlink(self._log)
        n, N, colloc = self.n, self.colloc.N, self.colloc
        Xk = np.array(res.GetSolution(np.vstack([self.dc.state(k) for k in range(N + 1)]).T))
        Uk = np.array(res.GetSolution(np.vstack([self.dc.input(k) for k in range(N + 1)]).T))
        Ak = res.GetSolution(self.A)
        K = colloc.n_points
        Q, V, A, U = np.zeros((n, K)), np.zeros((n, K)), np.zeros((n, K)), np.zeros((len(Uk), K))
        h = np.diff(colloc.t[colloc.knots])
        fk = np.vstack([Xk[n:], Ak])
        for k in range(N + 1):
            Q[:, 2 * k], V[:, 2 * k], A[:, 2 * k], U[:, 2 * k] = Xk[:n, k], Xk[n:, k], Ak[:, k], Uk[:, k]
        for i in range(N):
            xm = (Xk[:, i] + Xk[:, i + 1]) / 2 + h[i] / 8 * (fk[:, i] - fk[:, i + 1])
            um = (Uk[:, i] + Uk[:, i + 1]) / 2
            plant, ctx = self._state(float, xm, um)
            xdot = plant.EvalTimeDerivatives(ctx).CopyToVector()
            Q[:, 2 * i + 1], V[:, 2 * i + 1], A[:, 2 * i + 1] = xm[:n], xm[n:], xdot[n:]
            U[:, 2 * i + 1] = um
        # back to flexitraj's joint order
        Q, V, A = Q[self.perm], V[self.perm], A[self.perm]
        return {"solve": solve, "status": str(res.get_solution_result()),
                "success": bool(res.is_success()), "iterations": iterations,
                "ipopt_status": int(det.status),
                "objective": float(res.get_optimal_cost()), "q": Q, "v": V, "a": A, "u": U,
                "variables": self.dc.prog().num_vars(),
                "constraints": sum(b.evaluator().num_constraints()
                                   for b in self.dc.prog().GetAllConstraints())}

    def check(self, rng) -> tuple[float, float]:
        """Max difference of Drake's (inverse dynamics through forward dynamics) torque
        and weld-reaction wrench from flexitraj's load torque and platform wrench, at
        random states (URDF export and wrench convention check): ``(dP [N m], dw)``."""
        n = self.n
        dP, dw = 0.0, 0.0
        for _ in range(3):
            q = rng.uniform(-0.5, 0.5, n)
            v = rng.uniform(-1, 1, n)
            u = rng.uniform(-50, 50, self.motor_index.size)
            x = np.zeros(2 * n)
            x[self.perm], x[n + self.perm] = q, v
            plant, ctx = self._state(float, x, u)
            a = plant.EvalTimeDerivatives(ctx).CopyToVector()[n:][self.perm]
            w = self.wrench(plant, ctx)
            P, wf = self.m.casadi["load_and_wrench"](q, v, a)
            P, wf = np.asarray(P).ravel(), np.asarray(wf).ravel()
            dP = max(dP, np.abs(P[self.motor_index] - u).max())
            dw = max(dw, np.abs(wf - w).max())
        return dP, dw


# ---------------------------------------------------------------------- the children
def child(tool: str, problem_path: str, N: int, out: str) -> None:
    """Build and solve twice in this (fresh) process; write times and the motion."""
    problem = ft.load_problem(problem_path)
    res = {"tool": tool, "N": N, "runs": []}
    motion = {}
    for run in range(2):
        if tool == "drake":
            t0 = time.perf_counter()
            d = DrakeHalfStep(problem, N)
            build = time.perf_counter() - t0
            r = d.solve()
            if run == 0:
                dP, dw = d.check(np.random.default_rng(0))
                res["check"] = {"dP": dP, "dw": dw}
            res["runs"].append({"build": build, "solve": r["solve"], "status": r["status"],
                                "success": r["success"], "objective_own": r["objective"],
                                "variables": r["variables"], "constraints": r["constraints"],
                                "iterations": r["iterations"]})
            motion = {k: r[k] for k in ("q", "v", "a")}
        else:
            t0 = time.perf_counter()
            try:
                ref = ft.synthesize(problem, reference="rigid", intervals=N)
                status, success = ref.status, True
            except ft.SolverError as exc:
                ref, status, success = exc.result, f"FAILED {exc.status}", False
            total = time.perf_counter() - t0
            st = ref.stats
            res["runs"].append({"build": total - st["solve_time"], "solve": st["solve_time"],
                                "status": status, "success": success,
                                "objective_own": st["objective"], "iterations": st["iterations"],
                                "variables": st["variables"], "constraints": st["constraints"]})
            q, v, a = ref.link_motion(grid(problem, N).t)[:3]
            mi = [ref.model.joint_names.index(nm) for nm in build_model(problem.robot.rigid()).joint_names]
            motion = {"q": q.T[mi], "v": v.T[mi], "a": a.T[mi]}
    np.savez(out + ".npz", **motion)
    with open(out + ".json", "w", encoding="utf-8") as fh:
        json.dump(res, fh)


def run_child(tool: str, problem: Path, N: int, tmp: str) -> dict:
    out = os.path.join(tmp, f"{tool}{N}")
    env = dict(os.environ)
    with tempfile.TemporaryDirectory() as cache:
        env["FLEXITRAJ_CACHE"] = cache       # cold: an empty compile cache
        t0 = time.perf_counter()
        run = subprocess.run([sys.executable, __file__, "--child", tool, "--problem",
                              str(problem), "--grids", str(N), "--out", out], env=env,
                             capture_output=True, text=True, timeout=7200)
        wall = time.perf_counter() - t0
    if run.returncode:
        print(run.stdout[-3000:], run.stderr[-3000:])
        raise SystemExit(f"the {tool} run at N = {N} failed (exit {run.returncode})")
    with open(out + ".json", encoding="utf-8") as fh:
        res = json.load(fh)
    res["wall"] = wall
    res["motion"] = dict(np.load(out + ".npz"))
    return res


# -------------------------------------------------------------------- one evaluation
def evaluate(problem, N: int, motions: dict) -> dict:
    """flexitraj's objective and rows at its Hermite–Simpson points, and the ZMP paths,
    of each motion (q, v, a each (n, 2N + 1), flexitraj's rigid joint order)."""
    task = problem.task
    m = build_model(problem.robot.rigid())
    colloc = grid(problem, N)
    q0, q1 = end_postures(problem, m)
    mid = int(np.argmin(np.abs(colloc.t - colloc.T / 2)))
    ocp = halfstep_ocp(m, task, problem.robot.foot, q_start=q0, q_end=q1, mid_index=mid,
                       compile=False, colloc=colloc)
    K = colloc.n_points
    Qj = colloc.jerk_quadratic()
    lb, ub, _, _ = ocp.bounds(colloc)
    out = {}
    for name, mo in motions.items():
        Q, V, A = mo["q"], mo["v"], mo["a"]
        # the node's extra variables are the ZMP at the points (its rows then hold); the
        # jerk input is not used by the path cost or the rows
        Z = np.array([np.asarray(m.zmp(Q[:, j], V[:, j], A[:, j])).ravel() for j in range(K)]).T
        L, G = ocp.node.map(K)(Q, V, A, np.zeros_like(A), Z, ocp.parameters)
        L, G = np.asarray(L).ravel(), np.asarray(G)
        f_path = float(L @ colloc.weights)
        f_jerk = float(ocp.jerk_weight * np.sum((A @ Qj) * A))
        viol = np.maximum(lb - G, G - ub)
        viol = np.where(np.isfinite(viol), viol, 0.0)
        # between points flexitraj also bounds rows; only the points are compared here
        zmp = np.array([np.asarray(m.zmp(Q[:, j], V[:, j], A[:, j])).ravel() for j in range(K)])
        r = int(np.argmax(viol.max(axis=1)))
        out[name] = {"objective": f_path + f_jerk, "path": f_path, "jerk": f_jerk,
                     "violation": float(viol.max()), "worst": ocp.row_names[r], "zmp": zmp}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grids", type=int, nargs="+", default=[25, 50])
    ap.add_argument("--problem", type=Path, default=PROBLEM)
    ap.add_argument("--quick", action="store_true", help="smoke run: N = 25 only")
    ap.add_argument("--child", choices=("drake", "flexitraj"), help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.child, str(args.problem), args.grids[0], args.out)
        return
    if args.quick:
        args.grids = [25]
    try:
        import pydrake  # noqa: F401
        from importlib.metadata import version
        drake_version = version("drake")
    except ImportError:
        raise SystemExit("bench_drake.py needs Drake: pip install drake (or -e \".[bench]\")")
    import casadi as ca
    problem = ft.load_problem(args.problem)
    print(f"flexitraj {ft.__version__}, drake {drake_version}, casadi "
          f"{ca.__version__}, numpy {np.__version__}, Python {platform.python_version()}")
    print(f"CPU: {cpu_name()}, {os.cpu_count()} cpus; load average "
          f"{load_average(1)}")
    print(f"problem: {args.problem}; ", end="")
    left = untranscribed(problem.task)
    print("not transcribed for Drake: " + ("; ".join(left) if left else "none besides "
          "the rows between the points and the zero end jerk (see the docstring)"), flush=True)
    print("cold = first build + solve in a fresh process (flexitraj: empty FLEXITRAJ_CACHE); "
          "warm = the second in that process\n", flush=True)
    summary, failed = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for N in args.grids:
            res = {}
            for tool in ("flexitraj", "drake"):
                res[tool] = run_child(tool, args.problem, N, tmp)
            ck = res["drake"].get("check", {})
            print(f"N = {N}: Drake plant of the URDF vs flexitraj's model at random states: "
                  f"torque {ck.get('dP', float('nan')):.1e} N m, platform wrench "
                  f"{ck.get('dw', float('nan')):.1e}")
            print(f"  {'tool':<10}{'run':<6}{'build':>9}{'solve':>9}{'total':>9}{'iter':>6}"
                  f"  status")
            for tool in ("flexitraj", "drake"):
                for lab, r in zip(("cold", "warm"), res[tool]["runs"]):
                    print(f"  {tool:<10}{lab:<6}{r['build']:>8.2f}s{r['solve']:>8.2f}s"
                          f"{r['build'] + r['solve']:>8.2f}s{r['iterations']:>6}  {r['status']}"
                          f"  ({r['variables']} variables, {r['constraints']} constraints)")
            ratios = {}
            for lab, i in (("cold", 0), ("warm", 1)):
                f, d = res["flexitraj"]["runs"][i], res["drake"]["runs"][i]
                ratios[lab] = {k: f[k] / d[k] for k in ("build", "solve")}
                ratios[lab]["total"] = (f["build"] + f["solve"]) / (d["build"] + d["solve"])
                print(f"  ratio flexitraj / Drake, {lab}: build {ratios[lab]['build']:.3f}, "
                      f"solve {ratios[lab]['solve']:.3f}, build + solve "
                      f"{ratios[lab]['total']:.3f}")
            ev = evaluate(problem, N, {t: res[t]["motion"] for t in ("flexitraj", "drake")})
            for tool in ("flexitraj", "drake"):
                e = ev[tool]
                print(f"  flexitraj's objective of the {tool:<9} solution: {e['objective']:.6f} "
                      f"(path {e['path']:.6f} + jerk {e['jerk']:.6f}); own objective "
                      f"{res[tool]['runs'][1]['objective_own']:.6f}; worst row violation at "
                      f"the points {e['violation']:.1e} ({e['worst']})")
            dz = np.abs(ev["flexitraj"]["zmp"] - ev["drake"]["zmp"]).max()
            dq = np.abs(res["flexitraj"]["motion"]["q"] - res["drake"]["motion"]["q"]).max()
            print(f"  max |ZMP_flexitraj - ZMP_Drake| at the {2 * N + 1} points: "
                  f"{1e3 * dz:.3f} mm; max |q_flexitraj - q_Drake| {dq:.1e} rad\n", flush=True)
            summary.append((N, ratios))
            failed += [f"{t} N = {N} {lab}: {r['status']}" for t in ("flexitraj", "drake")
                       for lab, r in zip(("cold", "warm"), res[t]["runs"]) if not r["success"]]
    for N, r in summary:
        if N == 50:
            w = r["warm"]["total"]
            print(f"goal flexitraj <= 0.1 x Drake warm at N = 50 (build + solve): {w:.3f} -> "
                  f"{'met' if w <= 0.1 else 'NOT met'}")
    print(f"load average at the end: {load_average(1)}")
    if failed:
        print("solver failures: " + "; ".join(failed))
        raise SystemExit(3)


if __name__ == "__main__":
    main()
