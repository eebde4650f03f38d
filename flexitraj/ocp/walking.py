"""Walk synthesis: problem -> phases -> one multi-phase NLP -> IPOPT -> :class:`WalkReference`.

The phases of :mod:`flexitraj.ocp.tasks.walk` are transcribed each on its own grid
(``[transcription] intervals`` per single support; a double support gets the same density,
at least 2 intervals), stacked and joined (:func:`flexitraj.ocp.phases.stack`) and solved
at once. As for the half step (:mod:`flexitraj.ocp.synthesis`):

* ``reference="rigid"``: the rigid robot of the same configuration (AE as AR, LE as LR);
* ``reference="elastic"``: the robot with its elasticity scaled by
  ``problem.reference.elasticity_estimate``, the motor side in the NLP, warm-started from
  the rigid walk on the same grids.

The initial guess: static double-support postures at every switch, their centre of mass
moving on at the walk's mean speed, joined by a C² cubic spline (``_guess_path``).
"""
from __future__ import annotations

import time
from dataclasses import replace

import casadi as ca
import numpy as np

from flexitraj.description.types import Problem
from flexitraj.description.validate import check_elastic_reference
from flexitraj.errors import ProblemError, SolverError
from flexitraj.model.cache import cached_model
from flexitraj.model.dynamics import total_wrench, zmp_from_wrench
from flexitraj.model.stance import carrier, mirror_signs, reroot
from flexitraj.ocp.motor_rows import chain_guess
from flexitraj.ocp.nlp import solve_nlp, warm_start_options
from flexitraj.ocp.phases import phased_layout, stack
from flexitraj.ocp.tasks.halfstep import default_guess, halfstep_ocp, static_pose
from flexitraj.ocp.tasks.walk import (SIDES, closure_rows, double_support_ocp,
                                      double_support_pose, foot_of, other_side, phase_task,
                                      plan, relabel_matrix, root_side, sole_name, walk_links)
from flexitraj.ocp.transcription import Collocation, graded_knots
from flexitraj.reference.walk import PhaseSolution, WalkReference


WALK_OPTIONS = {"ipopt.acceptable_tol": 1.0e-6, "ipopt.acceptable_iter": 10}
"""IPOPT settings of every walk: stop at an acceptable point (tolerance 1e-6, 10 iterations
running) when the strict one (1e-8) is not met. The walks of the problem files reach the
strict optimum (design.md §9.1); before the double support's link motion was made C² they
crept for hundreds of iterations at steps cut to 1/32."""


class Stances:
    """``robot`` rooted at either sole of ``task.walk`` (:func:`flexitraj.model.stance.reroot`)
    and the models of the phases: a single support's rooted at its stance sole, a double
    support's with the other sole as its force point."""

    def __init__(self, robot, task):
        self.task = task
        base = cached_model(robot)
        self.root = root_side(base, task)
        tf = task.trunk_frame
        self.robots = {self.root: robot}
        self.robots[other_side(self.root)] = reroot(
            robot, sole=sole_name(task, other_side(self.root)),
            root_sole=sole_name(task, self.root),
            frames=(tf,) if tf is not None else ())
        self.base = base

    def trunk(self, side):
        tf = self.task.trunk_frame
        return None if tf is None else carrier(self.robots[side], tf)

    def model(self, phase):
        rob = self.robots[phase.stance]
        if phase.kind == "single":
            return cached_model(rob)
        return cached_model(rob, force_point=sole_name(self.task, phase.other))


def _start_positions(st: Stances, task) -> dict:
    w = task.walk
    q0 = np.zeros(st.base.n)
    other = other_side(st.root)
    p_other = st.base.point(q0, sole_name(task, other))[:2].copy()
    if w.step_width is not None:
        p_other[1] = np.sign(p_other[1] or 1.0) * w.step_width
    p_other[0] = 0.0
    return {st.root: np.zeros(2), other: p_other}


def synthesize_walk(problem: Problem, *, reference: str = "rigid", intervals: int | None = None,
                    verbose: bool = False, max_iter: int = 1000,
                    warm_start: WalkReference | None = None, progress=None,
                    compile: bool = True, solver_options: dict | None = None) -> WalkReference:
    """Synthesize a walk's reference for ``problem.task`` (``kind = "walk"``).

    Parameters
    ----------
    problem : Problem
    reference : {"rigid", "elastic"}
    intervals : int, optional
        Per single support (default ``problem.transcription.intervals``).
    warm_start : WalkReference, optional
        Initial guess on the same phases and grids (an elastic walk without one solves
        the rigid walk first).
    compile : bool
        Compile the phases' per-point functions to C (cached on disk).
    progress : callable, optional
        ``progress(line)`` at each stage.

    Returns
    -------
    WalkReference

    Raises
    ------
    ProblemError
        Not a walk, or FATROP asked for (walks use IPOPT).
    SolverError
        IPOPT did not converge (the partial reference is ``error.result``), or a static
        posture does not exist.
    """
    task = problem.task
    if task is None or task.walk is None:
        raise ProblemError("the problem's task is not a walk", file=problem.file, table="task",
                           field="kind")
    if reference not in ("rigid", "elastic"):
        raise ProblemError(f"expected 'rigid' or 'elastic', got {reference!r}", field="reference")
    if problem.solver.name != "ipopt":
        raise ProblemError("a walk is solved with IPOPT (its phases are not one stage-wise "
                           f"NLP), not {problem.solver.name!r}", file=problem.file,
                           table="solver", field="name")
    if problem.transcription.scheme != "hermite-simpson":
        raise ProblemError("a walk is transcribed with hermite-simpson (its phases join with "
                           f"a continuous jerk), not {problem.transcription.scheme!r}",
                           file=problem.file, table="transcription", field="scheme")
    if reference == "elastic":
        check_elastic_reference(problem)
    say = progress or (lambda line: None)
    label = f"[{reference} walk] "
    w = task.walk
    N = int(intervals or problem.transcription.intervals)
    est = problem.reference.elasticity_estimate
    robot = (problem.robot.rigid() if reference == "rigid"
             else problem.reference.estimate_robot(problem.robot))
    if reference == "elastic" and warm_start is None:
        say(f"{label}solving the rigid walk first (its warm start)")
        warm_start = synthesize_walk(problem, reference="rigid", intervals=N, verbose=verbose,
                                     max_iter=max_iter, progress=progress, compile=compile,
                                     solver_options=solver_options)
    t0 = time.perf_counter()
    say(f"{label}models of {robot.name} on either sole")
    try:
        st = Stances(robot, task)
    except ProblemError as exc:          # located in the problem file
        raise ProblemError(exc.reason, file=problem.file, table=exc.table or "task",
                           field=exc.field) from None
    start = _start_positions(st, task)
    phases = plan(task, start)
    elastic = reference == "elastic"
    flip = _check_periodic(problem, st) if w.periodic else ()
    say(f"{label}{len(phases)} phases; static postures at the switches")
    poses = _switch_postures(st, task, phases, flip)
    dims = _closure_dims(problem, task, phases)
    ss_T = w.single_support
    path = _guess_path(phases, poses)
    collocs, ocps, guesses = [], [], []
    for k, ph in enumerate(phases):
        Nk = N if ph.kind == "single" else ds_intervals(N, ph, ss_T, *dims)
        refine = (problem.transcription.end_refinement
                  if ph.static_start and ph.static_end else 1.0)
        c = Collocation(scheme="hermite-simpson", intervals=Nk, duration=ph.duration,
                        knots=graded_knots(Nk, ph.duration, refine))
        model = st.model(ph)
        q0, q1 = poses[k]
        qs = q0 if ph.static_start else None
        qe = q1 if ph.static_end else None
        if ph.kind == "single":
            pt = phase_task(task, ph)
            pt = replace(_trunked(pt, st, ph), zmp_target=_target(task, ph.stance, st.root))
            mid = int(np.argmin(np.abs(c.t - c.T / 2)))
            ocp = halfstep_ocp(model, pt, foot_of(problem.robot.foot, ph.stance, st.root),
                               q_start=qs, q_end=qe,
                               mid_index=mid, compile=compile, motor_side=elastic, colloc=c,
                               side=1.0 if ph.other == "left" else -1.0, postures=(q0, q1))
        else:
            pt = _trunked(task, st, ph)
            ocp = double_support_ocp(model, pt, foot_of(problem.robot.foot, ph.stance, st.root),
                                     ph, sole=sole_name(task, ph.other), colloc=c,
                                     q_start=qs, q_end=qe, compile=compile,
                                     motor_side=elastic, postures=(q0, q1),
                                     other_foot=foot_of(problem.robot.foot, ph.other, st.root))
        guess = _phase_guess(ocp, c, model, ph, path, k, warm_start)
        collocs.append(c)
        ocps.append(ocp)
        guesses.append(guess)
    S = (relabel_matrix(st.base.joint_names, w.pairs, flip) if w.periodic else None)
    if elastic:
        _chain_motor_side(ocps, collocs, guesses, relabel=S)
    say(f"{label}NLP: {len(phases)} phases, {sum(c.N for c in collocs)} intervals; "
        "transcribing and compiling (once per robot structure, then cached on disk)")
    nlps = []
    for ocp, c, g in zip(ocps, collocs, guesses):
        scale = ocp.scale_from(c, g["q"], g["v"], g["a"])
        scale["e"] = g["e_scale"]
        nlps.append(ocp.transcribe(c, verbose=verbose, scale=scale))
    names = [f"phase {k} ({ph.kind} support, {ph.stance})" for k, ph in enumerate(phases)]
    links = walk_links(phased_layout(nlps, names), phases, ocps, collocs, n=st.base.n,
                       relabel=S, motor_side=elastic, torque_scale=task.torque_limit)
    nlp = stack(nlps, names=names, links=links)
    z0 = np.concatenate([ocp.guess(c, g["q"], g["v"], g["a"], g["e"])
                         for ocp, c, g in zip(ocps, collocs, guesses)])
    build = time.perf_counter() - t0
    say(f"{label}IPOPT: {nlp.size} variables, {int(nlp.g.shape[0])} constraints "
        f"(ready in {build:.1f} s, compile {nlp.compile_time:.1f} s)")
    # the caller's options over the warm start's over the walk's (one dict: the same key
    # may come from more than one)
    options = {**WALK_OPTIONS, **(warm_start_options(nlp, z0) if warm_start is not None
                                  else {}), **(solver_options or {})}
    res = solve_nlp(nlp, guess=z0, verbose=verbose, max_iter=max_iter, options=options,
                    label=label)
    parts = nlp.layout.split(res.z)
    sols = [PhaseSolution(phase=ph, colloc=c, values=v, model=st.model(ph),
                          other_sole=sole_name(task, ph.other))
            for ph, c, v in zip(phases, collocs, parts)]
    stats = {"iterations": res.iterations, "objective": res.objective,
             "solve_time": res.solve_time, "nlp_build_time": res.build_time + build,
             "max_violation": res.max_violation, "worst_constraint": res.worst_constraint,
             "variables": nlp.size, "constraints": int(nlp.g.shape[0]),
             "message": res.message, "timing": res.timing,
             "intervals": [c.N for c in collocs], "steps": w.steps,
             "soles": {"left": w.left_sole, "right": w.right_sole}, "root_side": st.root,
             "tree": {"parents": {j.name: (j.parent or None) for j in robot.joints},
                      "points": {p_.name: p_.joint for p_ in robot.points}},
             "problem_sha256": problem.sha256}
    if S is not None:
        stats["relabel"] = S.tolist()
    if warm_start is not None:
        stats["warm_start"] = warm_start.kind
    ref = WalkReference(kind=reference, status=res.status, success=res.success, phases=sols,
                        joint_names=st.base.joint_names, stats=stats,
                        elasticity_estimate=est if elastic else np.inf)
    say(f"{label}{res.message} in {res.solve_time:.1f} s")
    if not res.success:
        raise SolverError(f"the {reference} walk did not converge; most violated: "
                          f"{res.worst_constraint} ({res.max_violation:.3g})",
                          status=res.status, result=ref)
    return ref


DS_MIN_INTERVALS = 4
"""The fewest intervals of a double support. Measured on walk13 with 8 intervals per
single support: with 2 intervals in a 0.15 s double support the lifting foot's CoP left
its sole by 1 cm between the checked instants (its load, from the dynamics, is not linear
in time); the walks' own grids (24 per single support) give it 5."""


def ds_intervals(N: int, ph, ss_T: float, n: int, c: int) -> int:
    """Intervals of a double support: the single supports' density, and enough for its
    closed chain. The motion of a double support is a C² quartic spline, ``2 N + 3``
    coefficients per coordinate; the chain's closure at each knot takes ``c`` of the ``n``
    coordinates (5 of 10 on the 13-DOF humanoid) and a static end ``4 n`` (q, v, a and the
    jerk), so a phase with ``s`` static ends needs ``(2 N + 3) n > c (N + 1) + 4 n s``
    (``n``, ``c`` of the robot as described, so that a rigid and an elastic walk share
    their grids); at least :data:`DS_MIN_INTERVALS`."""
    s = int(ph.static_start) + int(ph.static_end)
    need = int(np.floor((4 * n * s + c - 3 * n) / max(2 * n - c, 1))) + 1
    return max(DS_MIN_INTERVALS, int(round(N * ph.duration / ss_T)), need)


def _closure_dims(problem, task, phases) -> tuple[int, int]:
    """``(n, c)`` of the robot as described: its coordinates and the closure rows of its
    first double support (at the standing pose)."""
    model = cached_model(problem.robot)
    ds = [ph for ph in phases if ph.kind == "double"]
    if not ds:
        return model.n, 0
    ph = ds[0]
    at = np.append(ph.other_to - ph.root_at, 0.0)
    q = ca.SX.sym("q", model.n)
    side = root_side(model, task)
    sole = sole_name(task, other_side(side))
    rows, _, _ = closure_rows(model, q, sole, at)
    return model.n, len(rows)


def _target(task, side: str, root: str) -> np.ndarray:
    """``task.zmp_target`` (2,), given in the root sole's frame, for a phase on ``side``:
    mirrored in y on the other sole (as its foot rectangle, ``foot_of``)."""
    z = np.asarray(task.zmp_target, float).copy()
    if side != root:
        z[1] = -z[1]
    return z


def _trunked(task, st, ph):
    tf = st.trunk(ph.stance)
    return task if tf is None else replace(task, trunk_frame=tf)


def _check_periodic(problem, st) -> tuple:
    """The joints a periodic gait's relabelling negates (``task.flip`` checked against the
    robot's geometry, or found from it); its pairs alike in types, springs and motors."""
    w = problem.task.walk
    rob = problem.robot
    for a, b in w.pairs:
        ja, jb = rob.joint(a), rob.joint(b)
        # springs matter on elastic joints only, motors on active ones
        elastic, active = ja.type in ("AE", "LE"), ja.type in ("AE", "AR")
        for what, va, vb, used in (("types", ja.type, jb.type, True),
                                   ("stiffnesses", ja.stiffness, jb.stiffness, elastic),
                                   ("dampings", ja.damping, jb.damping, elastic),
                                   ("motors", ja.motor, jb.motor, active)):
            if used and va != vb:
                raise ProblemError(f"the pair ({a!r}, {b!r}) has {what} {va} and {vb}: a "
                                   "periodic gait needs left and right alike",
                                   file=problem.file, table="task", field="pairs")
    other = other_side(st.root)
    signs = mirror_signs(cached_model(st.robots[st.root]), cached_model(st.robots[other]),
                         sole_b=sole_name(problem.task, other), pairs=w.pairs)
    partner = {a: b for a, b in w.pairs} | {b: a for a, b in w.pairs}
    for nm, sg in list(signs.items()):       # a pair shares its sign
        pg = signs.get(partner.get(nm, nm), 0)
        if sg and pg and sg != pg:
            raise ProblemError(f"the pair ({nm!r}, {partner[nm]!r}) is not a mirror pair: "
                               "moving one is not the mirror image of moving the other",
                               file=problem.file, table="task", field="pairs")
        signs[nm] = sg or pg
    unknown = [nm for nm, sg in signs.items() if sg == 0]
    if w.flip is None:
        if unknown:
            raise ProblemError(f"the robot's geometry does not tell the sign of {unknown} "
                               "under the left <-> right relabelling (they move no point and "
                               "not the centre of mass): list the joints to negate in flip",
                               file=problem.file, table="task", field="flip")
        return tuple(nm for nm, sg in signs.items() if sg < 0)
    wrong = sorted(nm for nm, sg in signs.items() if sg and (sg < 0) != (nm in w.flip))
    if wrong:
        neg = sorted(nm for nm, sg in signs.items() if sg < 0)
        raise ProblemError(f"flip does not mirror the robot at {wrong}: the geometry negates "
                           f"{neg} (omit flip to use it)",
                           file=problem.file, table="task", field="flip")
    return tuple(w.flip)


def _switch_postures(st: Stances, task, phases, flip=()) -> list:
    """``(q at the start, q at the end)`` of every phase: static double-support postures
    at the switches (the walk's ends given by ``task.q_start`` / ``q_end`` if set)."""
    w = task.walk
    ds = [k for k, ph in enumerate(phases) if ph.kind == "double"]
    out = [[None, None] for _ in phases]
    guess = default_guess(st.base)
    names = st.base.joint_names
    if not ds:              # one step, no double support: the half step's postures
        ph = phases[0]
        model = st.model(ph)
        pt = _trunked(phase_task(task, ph), st, ph)
        q0 = static_pose(model, pt, target=pt.start, q_guess=guess)
        q1 = static_pose(model, pt, target=pt.end, q_guess=guess)
        out[0] = [q0, q1]
        return out
    prev = guess
    for k in ds:
        ph = phases[k]
        model = st.model(ph)
        pt = _trunked(task, st, ph)
        at = np.append(ph.other_to - ph.root_at, 0.0)
        # the centre of mass along the way from the root sole to the other one: at rest
        # midway; between steps moving on at the walk's mean speed (a double support of
        # duration ds in a step of ss + ds covers ds / (ss + ds) of the step), so that
        # the guess's motion has no standstill at the switches
        f = 0.5 * w.double_support / (w.single_support + w.double_support)
        frac = {"root": 0.0, "mid": 0.5, "landed": 0.5 - f, "lifting": 0.5 + f}
        first = "mid" if ph.static_start else ("landed" if ph.landed else "mid")
        last = ("mid" if ph.static_end else ("lifting" if ph.lifts == "root" else "root"))
        centre = {key: at[:2] * x for key, x in frac.items()}
        q0 = double_support_pose(model, pt, sole=sole_name(task, ph.other), at=at,
                                 com=centre[first] + _target(task, ph.stance, st.root),
                                 q_guess=prev)
        q1 = double_support_pose(model, pt, sole=sole_name(task, ph.other), at=at,
                                 com=centre[last] + _target(task, ph.stance, st.root),
                                 q_guess=q0)
        if ph.static_start and task.q_start is not None:
            q0 = np.asarray(task.q_start, float)
        if ph.static_end and task.q_end is not None:
            q1 = np.asarray(task.q_end, float)
        out[k] = [q0, q1]
        prev = q1
    if w.periodic:        # the step starts as the double support ends, relabelled
        S = relabel_matrix(names, w.pairs, flip)
        for k, ph in enumerate(phases):
            if ph.kind == "single":
                out[k] = [S @ out[ds[-1]][1], out[k + 1][0]]
        return out
    for k, ph in enumerate(phases):
        if ph.kind == "single":
            out[k] = [out[k - 1][1], out[k + 1][0]]
    return out


def _guess_path(phases, poses):
    """The initial guess of the link motion: the C² cubic spline through the postures at
    the switches, at rest where the walk starts and ends at rest (a periodic gait: natural
    ends); ``path(t) -> (q, v, a)``
    (each (n, m)) at walk times ``t``."""
    from scipy.interpolate import CubicSpline
    t = np.array([ph.t0 for ph in phases] + [phases[-1].t1])
    y = np.array([p[0] for p in poses] + [poses[-1][1]])
    periodic = not (phases[0].static_start or phases[-1].static_end)
    # a periodic gait does not stop at its ends: no rest imposed there
    spl = CubicSpline(t, y, axis=0, bc_type="natural" if periodic else "clamped")

    def path(tt):
        tt = np.asarray(tt, float)
        return spl(tt).T, spl(tt, 1).T, spl(tt, 2).T
    return path


def _phase_guess(ocp, c, model, ph, path, k, warm) -> dict:
    """The phase's initial guess (q, v, a, e over its points) and the scales of ``e``."""
    q, v, a = path(ph.t0 + c.t)
    if warm is not None:
        ws = warm.phases[k]
        if ws.colloc.N != c.N or not np.allclose(ws.colloc.t, c.t):
            raise ValueError("the warm start is on other grids")
        # by joint name: the rigid walk lacks the LE joints (they follow the guess path)
        idx = {nm: i for i, nm in enumerate(ws.model.joint_names)}
        for r, nm in enumerate(model.joint_names):
            if nm in idx:
                for out, key in ((q, "q"), (v, "v"), (a, "a")):
                    out[r] = ws.values[key][idx[nm]]
        e_prev = ws.values["e"]
    else:
        e_prev = None
    qg, vg, ag = q.T, v.T, a.T
    mg = model.total_mass * float(np.linalg.norm(model.robot.gravity))
    if ph.kind == "double":
        if e_prev is not None:
            Fb = e_prev[2:8]
        else:
            s = c.t / c.T
            lam = {"lift": 0.5 * (1 - s), "land": s, "final": 0.5 * s}
            key = "lift" if ph.lifts == "other" else ("land" if ph.lifts == "root" else "final")
            Fb = np.zeros((6, c.n_points))
            Fb[2] = -mg * lam[key]
        P, wa = model.evaluate("load_and_wrench", qg, vg, ag, Fb.T)
        wt = total_wrench(np.atleast_2d(wa), Fb.T, np.append(ph.other_to - ph.root_at, 0.0))
    else:
        P, wt = model.evaluate("load_and_wrench", qg, vg, ag)
        Fb = np.zeros((0, c.n_points))
    P, wt = np.atleast_2d(P), np.atleast_2d(wt)
    zmp = zmp_from_wrench(wt).T
    e = [zmp, Fb]
    e_scale = [np.maximum(np.abs(zmp).max(axis=1), 0.01)]
    if ph.kind == "double":
        e_scale.append(np.array([0.2 * mg] * 3 + [0.05 * mg] * 3))
    ms = ocp.motor_side
    if ms is not None:
        e_ms = ms.guess(c.t, P)
        e.append(e_ms)
        e_scale.append(ms.scales(np.vstack([np.zeros((ms.offset, c.n_points)), e_ms])))
    return {"q": q, "v": v, "a": a, "e": np.vstack(e), "e_scale": np.concatenate(e_scale),
            "P": P}


def _chain_motor_side(ocps, collocs, guesses, relabel=None) -> None:
    """The phases' motor-side guesses made one across the switches
    (:func:`~flexitraj.ocp.motor_rows.chain_guess`; a periodic gait's closing switch
    through ``relabel``, n × n), in place, with their scales: the warm start of an
    elastic walk from a rigid one then meets every row
    (:func:`~flexitraj.ocp.nlp.warm_start_options`)."""
    sides = [o.motor_side for o in ocps]
    if any(ms is None for ms in sides) or sides[0].nA == 0 or any(
            not np.array_equal(ms.ae, sides[0].ae) for ms in sides):
        return
    ae = sides[0].ae
    closing = None if relabel is None else np.asarray(relabel, float)[np.ix_(ae, ae)]
    chained = chain_guess(sides, [c.t for c in collocs], [g["P"] for g in guesses],
                          closing=closing)
    for ms, g, e_ms in zip(sides, guesses, chained):
        g["e"][ms.offset:ms.offset + ms.size] = e_ms
        g["e_scale"][ms.offset:ms.offset + ms.size] = ms.scales(g["e"])


__all__ = ["synthesize_walk", "SIDES"]
