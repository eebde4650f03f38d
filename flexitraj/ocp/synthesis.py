"""Reference synthesis: problem -> half-step NLP -> IPOPT -> :class:`Reference`.

* ``reference="rigid"``: the rigid robot of the same configuration (AE as AR,
  LE as LR at its rest angle); ``theta° = q°``, ``xi° = 0``, ``u° = tau_r°``.
* ``reference="elastic"``: the robot with its elasticity scaled by
  ``problem.reference.elasticity_estimate``; its NLP is always solved (warm-started
  from the rigid solution, the C -> ∞ limit): the link motion with the LE springs'
  dynamics and the motor side (the AE deflections' second derivatives and ``u°`` at the
  points, eqs. 15–16,
  :mod:`flexitraj.ocp.motor_rows`) with the motor effort in the objective. The
  reference then samples ``xi°, theta°, u° = tau_i°`` from the exact inverse dynamics
  through the springs over its ``q°`` (:mod:`flexitraj.model.spring_inverse`); ``stats`` keeps the
  NLP's own peak ``u°`` and its largest gap to the exact pass at the points.

Both link motions are C³ splines (Hermite–Simpson with a continuous jerk).
"""
from __future__ import annotations

import dataclasses

import time
import warnings

import numpy as np

from flexitraj.description.types import Problem
from flexitraj.description.validate import check_elastic_reference
from flexitraj.model.cache import cached_model
from flexitraj.model.dynamics import ElasticModel, zmp_from_wrench
from flexitraj.model.platform import platform_motion
from flexitraj.errors import ProblemError, SolverError
from flexitraj.reference.trajectory import Reference
from flexitraj.ocp.tasks.halfstep import (default_guess, halfstep_ocp, mid_swing_pose,
                                          static_pose)
from flexitraj.ocp.nlp import START_OPTIONS, solve_nlp, warm_start_options
from flexitraj.ocp.stagewise import transcribe_stagewise
from flexitraj.ocp.transcription import Collocation, graded_knots, rest_blend


def _embed(values: np.ndarray, src: ElasticModel, dst: ElasticModel, fill: np.ndarray) -> np.ndarray:
    """Rows of ``values`` (over ``src.joint_names``) placed into ``dst``'s joint order;
    joints absent from ``src`` take ``fill`` (dst order)."""
    out = np.repeat(np.asarray(fill, float)[:, None], values.shape[1], axis=1)
    pos = {nm: i for i, nm in enumerate(src.joint_names)}
    for k, nm in enumerate(dst.joint_names):
        if nm in pos:
            out[k] = values[pos[nm]]
    return out


def _solved_le(reference, name: str) -> bool:
    """Whether ``reference``'s NLP moved the LE joint ``name`` on its spring (rather than
    holding it at rest, as a rigid reference holds the robot's): an elastic deck's joint
    that its plan did not hold."""
    deck = {j.name for j in reference.model.robot.support_joints}
    return name in deck and reference.stats.get("platform") != "blind"


def _deck_types(robot) -> tuple:
    """The joint types of ``robot``'s elastic deck (empty on a floor): LE when it moves
    on its springs, LR when held."""
    return tuple(j.type for j in robot.support_joints)


def coarse_intervals(intervals: int) -> int:
    """Intervals of the coarse solve that starts a rigid reference on ``intervals``
    (``[solver] initial_guess = "coarse"``): a quarter of them, at least 8; a grid of
    fewer than twice that (N < 16) starts from the blend. The coarse solve itself starts
    from the blend (one level). Measured on
    halfstep13 at N = 50: 17 IPOPT iterations from the blend; 14 (1.6 s) from
    the solution on 12 intervals (15 iterations, 0.4 s), the same optimum (with the
    former quintic blend and IPOPT's constant bound multipliers: 50, and 14 + 43)."""
    return max(8, int(intervals) // 4)


def synthesize(problem: Problem, *, reference: str = "rigid", intervals: int | None = None,
               scheme: str | None = None, warm_start: Reference | None = None,
               end_refinement: float | None = None,
               verbose: bool = False, max_iter: int = 1000,
               plant_model: ElasticModel | None = None,
               estimate_model: ElasticModel | None = None,
               rigid_model: ElasticModel | None = None,
               model: ElasticModel | None = None,
               progress=None, solver_options: dict | None = None) -> Reference:
    """Synthesize a reference trajectory for ``problem.task``.

    Parameters
    ----------
    problem : Problem
        Must have a ``[task]``.
    reference : {"rigid", "elastic"}
    intervals, scheme, end_refinement : optional
        Override ``problem.transcription`` (``end_refinement``: ratio of the middle to
        the end interval widths, see :func:`~flexitraj.ocp.transcription.graded_knots`).
    warm_start : Reference, optional
        Initial guess (e.g. a rigid reference for an elastic solve), sampled on this
        grid. For an elastic reference without one, the rigid reference is solved
        first; for a rigid one, with ``[solver] initial_guess = "coarse"`` (the
        default), the same reference on :func:`coarse_intervals` intervals. On the
        same grid the solver starts with
        :func:`~flexitraj.ocp.nlp.warm_start_options` (a small barrier parameter, so
        that it stays near the warm start; smaller where the start meets every row);
        from the blend (no reference to start from) with
        :data:`~flexitraj.ocp.nlp.START_OPTIONS` (mu-based bound multipliers).
    verbose : bool
        Print IPOPT's iteration lines and a summary.
    plant_model : ElasticModel, optional
        ``build_model(problem.robot)``: the robot as described (its true elasticity).
        A rigid reference is expressed over its joints (LE joints at rest).
    estimate_model : ElasticModel, optional
        ``build_model(problem.reference.estimate_robot(problem.robot))`` (the springs
        times ``elasticity_estimate``, those of ``estimate_joints`` by value):
        the model an elastic reference is optimized and its motor side computed on.
    rigid_model : ElasticModel, optional
        ``build_model(problem.robot.rigid())``: the model of a rigid reference's NLP.
    model : ElasticModel, optional
        Deprecated (a DeprecationWarning): the plant model for a rigid reference, the
        estimate model for an elastic one. Use ``plant_model`` / ``estimate_model``.
    solver_options : dict, optional
        Options of the NLP solver, ``{"ipopt.<name>": value}`` or
        ``{"fatrop.<name>": value}`` (the other solver's are ignored), over flexitraj's
        own (:data:`~flexitraj.ocp.nlp.MUMPS_OPTIONS`,
        :data:`~flexitraj.ocp.nlp.START_OPTIONS`,
        :func:`~flexitraj.ocp.nlp.warm_start_options`).
    progress : callable, optional
        ``progress(line)`` is called with a short line at each stage (the models, the
        postures at A and B, the NLP and its compiled functions, IPOPT, done); default:
        nothing (the command line prints them on stderr).

    The three models are pre-built ones to reuse across calls; when not given, each is
    :func:`~flexitraj.model.cache.cached_model`'s (built once per robot structure; another
    stiffness, damping, estimate or motor constant rebinds it). The numbers of the
    robot and the task are runtime inputs of the compiled per-point functions
    (:mod:`flexitraj.ocp.points`): a second call that differs only in them compiles
    nothing.

    Returns
    -------
    Reference

    Raises
    ------
    ProblemError
        The problem has no task, or asks for an unknown reference kind, or for an elastic
        reference with an AE joint without damping
        (:func:`~flexitraj.description.validate.check_elastic_reference`).
    SolverError
        IPOPT did not converge (``status`` is IPOPT's), or no static posture
        reaches A or B. The partial :class:`Reference` is in ``error.result``.
    """
    if reference not in ("rigid", "elastic"):
        raise ProblemError(f"expected 'rigid' or 'elastic', got {reference!r}", field="reference")
    if model is not None:
        warnings.warn("synthesize(model=...) is deprecated: it meant the plant model for a rigid "
                      "reference and the estimate model for an elastic one; pass plant_model= "
                      "or estimate_model=", DeprecationWarning, stacklevel=2)
        if reference == "rigid":
            plant_model = plant_model or model
        else:
            estimate_model = estimate_model or model
    task = problem.task
    if task is None:
        raise ProblemError("the problem has no [task] table", file=problem.file, table="task")
    if task.walk is not None:
        raise ProblemError("the task is a walk: synthesize it with "
                           "flexitraj.ocp.walking.synthesize_walk", file=problem.file,
                           table="task", field="kind")
    if reference == "elastic":      # before any work: an AE joint without damping
        check_elastic_reference(problem)
    N = int(intervals or problem.transcription.intervals)
    refine = float(problem.transcription.end_refinement if end_refinement is None
                   else end_refinement)
    colloc = Collocation(scheme=scheme or problem.transcription.scheme, intervals=N,
                         duration=task.duration, knots=graded_knots(N, task.duration, refine))
    robot = problem.robot
    est = problem.reference.elasticity_estimate
    label = f"[{reference}] "
    say = progress or (lambda line: None)
    say(f"{label}models of {robot.name} ({'rigid' if reference == 'rigid' else 'elastic'}; "
        "built once per robot structure, then reused)")
    t0 = time.perf_counter()
    # a reference aware of a moving platform is planned with its motion; a blind one
    # (and any on the fixed floor) on the floor at rest
    motion = platform_motion(problem.platform, robot.gravity)
    aware = motion is not None and problem.platform.reference == "aware"
    if aware:
        label = f"[{reference}, on the moving platform] "

    def given(m, rob):
        """A pre-built model if it has the platform's input as the plan needs, else the
        cached one of its robot (or of ``rob`` without one); ``rob``'s own when the
        model's elastic deck moves where the plan holds it, or the other way round."""
        if m is not None and _deck_types(m.robot) != _deck_types(rob):
            m = None
        if m is not None and m.platform == aware:
            return m
        return cached_model(m.robot if m is not None else rob, platform=aware)

    # on an elastic platform, an aware plan moves the deck on its springs; a blind one
    # holds it at their rest, as a rigid floor
    deck = problem.platform.elastic
    plan = robot.locked_support() if deck and problem.platform.reference == "blind" else robot
    if deck and plan is robot:
        label = f"[{reference}, on the elastic platform] "
    if reference == "rigid":
        m_nlp = given(rigid_model, plan.rigid())
        # the reference is expressed over the problem's joints (LE at rest), with the
        # problem's structure; P and wrench depend only on the kinematics and masses
        m_ref = given(plant_model, robot)
    else:
        m_nlp = given(estimate_model, problem.reference.estimate_robot(plan))
        # a blind plan on an elastic deck is expressed over the problem's joints (the
        # deck at its springs' rest), on the estimate model with the deck's springs
        m_ref = m_nlp if plan is robot else cached_model(
            problem.reference.estimate_robot(robot))
        if warm_start is None:
            if verbose:
                print("elastic reference: solving the rigid reference first (warm start)")
            say(f"{label}solving the rigid reference first (its warm start)")
            warm_start = synthesize(problem, reference="rigid", intervals=colloc.N,
                                    scheme=colloc.scheme, end_refinement=refine,
                                    verbose=verbose, max_iter=max_iter,
                                    rigid_model=rigid_model, progress=progress,
                                    solver_options=solver_options)
    if problem.solver.name == "fatrop" and colloc.scheme != "hermite-simpson":
        raise ProblemError("FATROP needs the stage-wise transcription, which exists for the "
                           f"hermite-simpson scheme only, not {colloc.scheme!r}",
                           file=problem.file, table="solver", field="name")
    build_models = time.perf_counter() - t0
    coarse = None
    if (warm_start is None and problem.solver.initial_guess == "coarse"
            and colloc.N >= 2 * coarse_intervals(colloc.N)):
        Nc = coarse_intervals(colloc.N)
        say(f"{label}its initial guess: the same reference on {Nc} intervals")
        # one level: the coarse reference starts from the blend
        blend = dataclasses.replace(problem, solver=dataclasses.replace(
            problem.solver, initial_guess="blend"))
        try:
            coarse = synthesize(blend, reference="rigid", intervals=Nc, scheme=colloc.scheme,
                                end_refinement=refine, verbose=verbose, max_iter=max_iter,
                                plant_model=plant_model, rigid_model=rigid_model,
                                progress=progress, solver_options=solver_options)
            warm_start = coarse
        except SolverError as exc:
            say(f"{label}the coarse solve failed ({exc.status}): starting from the blend")
    say(f"{label}static postures at A and B")

    def pose(target, posture, t):
        if posture is None:
            base = motion.base(t)[0] if aware else None
            return static_pose(m_nlp, task, target=target, q_guess=default_guess(m_nlp),
                               base=base)
        # a given posture is over the robot's joints (an elastic deck's are not among
        # them: they settle on their springs under it); the rigid NLP lacks the LE ones
        values = dict(zip(robot.without_support().joint_names, np.asarray(posture, float)))
        q = np.array([values.get(nm, 0.0) for nm in m_nlp.joint_names], float)
        settle = [k for k, nm in enumerate(m_nlp.joint_names) if nm not in values]
        if settle:
            q[settle] = m_nlp.static_state(q)[:m_nlp.n][settle]
        return q

    same_grid = (warm_start is not None and warm_start.scheme == colloc.scheme
                 and warm_start.intervals == colloc.N
                 and np.allclose(warm_start.colloc.knot_times, colloc.knot_times))
    q_start = pose(task.start, task.q_start, 0.0)
    q_end = pose(task.end, task.q_end, task.duration)
    mid = int(np.argmin(np.abs(colloc.t - colloc.T / 2)))
    elastic = reference == "elastic"
    ocp = halfstep_ocp(m_nlp, task, robot.foot, q_start=q_start, q_end=q_end, mid_index=mid,
                       motor_side=elastic, colloc=colloc, platform=motion if aware else None)
    if warm_start is not None:
        ws = warm_start
        src = ws.model
        Q, V, A = ws.link_motion(colloc.t)[:3]
        Q, V, A = Q.T, V.T, A.T
        qs, vs, as_ = rest_blend(colloc, q_start, q_end)
        # joints the warm start lacks follow the static blend, and so do its LE joints,
        # except an elastic deck's that a warm start of the same kind moved on its springs
        # (the coarse rigid reference's). Measured on halfstep13_elastic_floor, N = 50:
        # the fine rigid solve 61 iterations with the coarse deck motion, 87 without; the
        # elastic one from the rigid reference's deck motion 89 iterations to J = 2.5170,
        # from the blend 78 to 2.5157
        idx = {nm: i for i, nm in enumerate(src.joint_names)}
        guess = {"q": qs.copy(), "v": vs.copy(), "a": as_.copy()}
        same = ws.kind == reference
        for k, nm in enumerate(m_nlp.joint_names):
            if nm in idx and (m_nlp.types[k] != "LE" or (same and _solved_le(ws, nm))):
                guess["q"][k], guess["v"][k], guess["a"][k] = Q[idx[nm]], V[idx[nm]], A[idx[nm]]
    else:
        # through the static posture at mid swing, if there is one
        try:
            via = mid_swing_pose(m_nlp, task, q_start=q_start, q_end=q_end,
                                 base=motion.base(0.5 * task.duration)[0] if aware else None)
        except SolverError:
            via = None
        qs, vs, as_ = rest_blend(colloc, q_start, q_end, via=via)
        guess = {"q": qs, "v": vs, "a": as_}
    # every decision variable scaled by the magnitude of its guess (MechanicalOCP.scale_from)
    scale = ocp.scale_from(colloc, guess["q"], guess["v"], guess["a"])
    # the extra variables at the points: ZMP, then (elastic) the motor side
    qg, vg, ag = guess["q"].T, guess["v"].T, guess["a"].T
    b_pts = [motion.base(colloc.t)] if aware else []
    P, w = m_nlp.evaluate("load_and_wrench", qg, vg, ag, *b_pts)
    P, w = np.atleast_2d(P), np.atleast_2d(w)
    zmp = zmp_from_wrench(w).T
    e_guess, e_scale = [zmp], [np.maximum(np.abs(zmp).max(axis=1), 0.01)]
    ms = ocp.motor_side
    if ms is not None:
        e_ms = ms.guess(colloc.t, P)
        e_guess.append(e_ms)
        e_scale.append(ms.scales(np.vstack([zmp, e_ms])))
    if aware:                   # the platform's base input: fixed by its bounds
        e_guess.append(b_pts[0].T)
        e_scale.append(np.ones(12))
    guess["e"] = np.vstack(e_guess)
    scale["e"] = np.concatenate(e_scale)
    say(f"{label}NLP on {colloc.N} intervals ({colloc.scheme}): transcribing, compiling its "
        "functions (once per robot structure, then cached on disk)")
    t_nlp = time.perf_counter()
    solver = problem.solver.name
    if solver == "fatrop":
        nlp = transcribe_stagewise(ocp, colloc, verbose=verbose, scale=scale,
                                   guess=ocp.guess(colloc, guess["q"], guess["v"], guess["a"],
                                                   guess.get("e")))
    else:
        nlp = ocp.transcribe(colloc, verbose=verbose, scale=scale)
    say(f"{label}{solver.upper()}: solving {nlp.size} variables, {int(nlp.g.shape[0])} "
        f"constraints (NLP ready in {time.perf_counter() - t_nlp:.1f} s, compile "
        f"{nlp.compile_time:.1f} s)")
    z0 = ocp.guess(colloc, guess["q"], guess["v"], guess["a"], guess.get("e"))
    # from a warm start on the same grid: a small barrier parameter, smaller still where
    # the start meets every row (flexitraj.ocp.nlp.warm_start_options); from the blend:
    # mu-based bound multipliers (START_OPTIONS); from another grid's reference: neither
    own = (warm_start_options(nlp, z0) if same_grid
           else START_OPTIONS if warm_start is None else {})
    options = {**own, **(solver_options or {})}
    res = solve_nlp(nlp, guess=z0, verbose=verbose, max_iter=max_iter, options=options,
                    label=label, solver=solver)
    vals = res.values
    fill = m_ref.q_rest.copy()
    Q = _embed(vals["q"], m_nlp, m_ref, fill)
    V = _embed(vals["v"], m_nlp, m_ref, np.zeros(m_ref.n))
    A = _embed(vals["a"], m_nlp, m_ref, np.zeros(m_ref.n))
    stats = {"iterations": res.iterations, "objective": res.objective,
             "nlp_build_time": res.build_time, "solve_time": res.solve_time,
             "model_build_time": build_models, "max_violation": res.max_violation,
             "worst_constraint": res.worst_constraint, "variables": nlp.size,
             "constraints": int(nlp.g.shape[0]), "message": res.message, "solver": solver,
             "timing": res.timing,
             "problem_sha256": problem.sha256,
             # how the reference stands: on the fixed floor (None), or on a moving
             # platform, planned with its motion ("aware") or without it ("blind")
             "platform": (problem.platform.reference
                          if problem.platform.moving or deck else None)}
    if coarse is not None:
        stats["coarse_intervals"] = coarse.intervals
        stats["coarse_iterations"] = coarse.stats["iterations"]
        stats["coarse_solve_time"] = coarse.stats["solve_time"]
    ref = Reference(kind=reference, status=res.status, success=res.success,
                    duration=colloc.T, scheme=colloc.scheme, intervals=colloc.N, model=m_ref,
                    q=Q, v=V, a=A, stats=stats,
                    elasticity_estimate=est if reference == "elastic" else np.inf,
                    knots=colloc.knot_times)
    ref.platform = motion if aware else None
    say(f"{label}{res.message} in {res.solve_time:.1f} s")
    if not res.success:
        raise SolverError(f"the {reference} reference did not converge; most violated: "
                          f"{res.worst_constraint} ({res.max_violation:.3g})",
                          status=res.status, result=ref)
    if ms is not None:
        ref.compute_motor_side()
        # u° of the NLP (at the points) against the exact motor pass over the same q°
        u_nlp = ms.voltage(vals["e"], vals["v"], vals["a"])
        u_exact = ref.sample(colloc.t).u.T
        stats["u_nlp_peak"] = float(np.abs(u_nlp).max())
        stats["motor_side_gap"] = float(np.abs(u_nlp - u_exact).max())
    if verbose:
        print(f"{label}{res.message}: objective {res.objective:.6g}, "
              f"NLP build {res.build_time:.2f} s, solve {res.solve_time:.2f} s")
    return ref
