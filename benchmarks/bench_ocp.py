"""Optimizer benchmark: the 13-DOF half step (see benchmarks/README.md).

    python benchmarks/bench_ocp.py [--grids 25 50 100 200] [--soft-grids 40 80 160]
                                   [--forward-grids 25] [--max-solve 90]

Measures, in one run on this machine:

* the one-off cost of building the NLP of a configuration: cold (compile cache
  ``FLEXITRAJ_CACHE`` pointed at a fresh temporary folder, in a child process: C
  generation + the quick build of the per-point derivatives, flexitraj.common.compiled) and
  warm (library cached on disk; ``benchmarks/bench_compile.py`` times whole cold and
  warm runs);
* ``synthesize`` of the rigid and the elastic reference of problems/halfstep13.toml (and
  the elastic reference of problems/halfstep13_soft.toml, whose LE sole joints make the
  elastic NLP differ from the rigid one) at N = 25 (the default), 50, 100 and, if the
  previous grid solved quickly enough, 200: NLP build, IPOPT solve, iterations, time per
  iteration, and the motor-side pass of the elastic reference;
* the forward-dynamics form of the rigid half step (``forward_form``: states and motor
  inputs as variables, accelerations from the ABA) against the implicit form, same grid;
* a baseline: the same rigid NLP at N = 25 (same scaled variables, constraints,
  bounds and initial guess) handed to IPOPT with casadi's own automatic differentiation of the
  mapped node graph (``expand=True``: the whole NLP expanded to SX, casadi builds the
  Jacobian and the Hessian of the Lagrangian) instead of flexitraj's structured,
  compiled derivatives; the ratio of the two.

Targets at N = 25: rigid <= 3 s, elastic <= 10 s, elastic <= 4 x rigid; time per
iteration about linear in N.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import flexitraj as ft  # noqa: E402
from benchmarks.common import cpu_name, load_average, wait_for_background  # noqa: E402
from flexitraj.model.dynamics import build_model  # noqa: E402
from flexitraj.ocp.synthesis import synthesize  # noqa: E402
from flexitraj.ocp.tasks.halfstep import default_guess, halfstep_ocp, joint_bounds, static_pose  # noqa: E402
from flexitraj.ocp.nlp import MUMPS_OPTIONS, solve_nlp  # noqa: E402
from flexitraj.ocp.transcription import Collocation, graded_knots, minimum_jerk  # noqa: E402

HALFSTEP = ROOT / "problems" / "halfstep13.toml"
SOFT = ROOT / "problems" / "halfstep13_soft.toml"


def ipopt_version() -> str:
    """IPOPT's version, from its banner (printed by the C++ library, so in a child)."""
    code = ("import casadi as ca; x = ca.SX.sym('x'); "
            "ca.nlpsol('v', 'ipopt', {'x': x, 'f': x**2}, {'print_time': False})(x0=1)")
    try:
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             timeout=60).stdout
    except (OSError, subprocess.SubprocessError):
        return "?"
    for line in out.splitlines():
        if "Ipopt version" in line:
            return line.split("Ipopt version", 1)[1].split(",")[0].strip()
    return "?"


def halfstep_nlp(problem, kind: str, N: int):
    """The NLP ``synthesize`` builds for ``kind`` at N intervals from a cold start, with
    its initial guess (the quintic minimum-jerk blend between the static end postures:
    the former guess) and the scales of that guess. (A warm-started ``synthesize`` takes
    its guess and scales from the warm start; the elastic rows here only time the
    build.)"""
    task = problem.task
    robot = problem.robot
    m = build_model(robot.rigid() if kind == "rigid" else
                    robot.scaled_elasticity(problem.reference.elasticity_estimate))
    colloc = Collocation(scheme=problem.transcription.scheme, intervals=N,
                         duration=task.duration,
                         knots=graded_knots(N, task.duration, problem.transcription.end_refinement))
    q0 = static_pose(m, task, target=task.start, q_guess=default_guess(m))
    q1 = static_pose(m, task, target=task.end, q_guess=default_guess(m))
    mid = int(np.argmin(np.abs(colloc.t - colloc.T / 2)))
    ocp = halfstep_ocp(m, task, robot.foot, q_start=q0, q_end=q1, mid_index=mid, colloc=colloc)
    qg, vg, ag = minimum_jerk(colloc, q0, q1)
    t0 = time.perf_counter()
    nlp = ocp.transcribe(colloc, scale=ocp.scale_from(colloc, qg, vg, ag))
    build = time.perf_counter() - t0
    guess = ocp.guess(colloc, qg, vg, ag)
    return nlp, guess, build


def forward_form(problem, N: int, *, verbose: bool = False) -> dict:
    """The rigid half step in *forward-dynamics* form, solved, for comparison with the
    implicit form flexitraj uses.

    Decision variables: the state ``(q, v)`` and the motor input ``u`` [V] at the
    Hermite–Simpson points; the acceleration is ``a = FD(q, v, u)`` (the model's
    ``state_derivative``: the ABA of the rigid robot with motor armature). The same
    collocation defects (``Collocation.defects`` with that ``a``), the same node (cost and
    rows of ``halfstep_ocp``) at the same points, static ends (v = 0, a = 0, zero jerk),
    the same jerk term, the same guess (minimum-jerk blend, ``u`` from inverse dynamics).
    Not transcribed: the rows between the points (they would need ``a`` between points).
    Derivatives: casadi's automatic differentiation of the expanded SX graph, exact
    Hessian, IPOPT + MUMPS with flexitraj's ``MUMPS_OPTIONS`` -- a careful CasADi set-up
    of the forward form.
    """
    task, robot = problem.task, problem.robot
    m = build_model(robot.rigid())
    n = m.n
    t_build = time.perf_counter()
    colloc = Collocation(scheme=problem.transcription.scheme, intervals=N, duration=task.duration,
                         knots=graded_knots(N, task.duration, problem.transcription.end_refinement))
    q0 = static_pose(m, task, target=task.start, q_guess=default_guess(m))
    q1 = static_pose(m, task, target=task.end, q_guess=default_guess(m))
    mid = int(np.argmin(np.abs(colloc.t - colloc.T / 2)))
    ocp = halfstep_ocp(m, task, robot.foot, q_start=q0, q_end=q1, mid_index=mid, compile=False,
                       colloc=colloc)
    K = colloc.n_points
    Q, V, U = ca.MX.sym("q", n, K), ca.MX.sym("v", n, K), ca.MX.sym("u", n, K)
    dX = m.casadi["state_derivative"].map(K)(ca.vertcat(Q, V), U)
    A = dX[n:, :]
    ne = ocp.extra
    E = ca.MX.sym("e", ne, K)       # the node's extra variables (ZMP at the points), free
    pieces = {"q": Q, "v": V, "a": A, "j": ca.MX.zeros(n, K), "e": E}   # no jerk in this form
    args = [pieces[k] for k in ocp.node_inputs]
    if ocp.parameters is not None:
        args.append(ca.repmat(ca.DM(ocp.parameters), 1, K))
    L, G = ocp.node.map(K)(*args)
    Qj = ca.DM(colloc.jerk_quadratic())
    f = ca.mtimes(L, ca.DM(colloc.weights)) + ocp.jerk_weight * ca.sum1(
        ca.sum2(ca.mtimes(A, Qj) * A))
    lb_pts, ub_pts, _, _ = ocp.bounds(colloc)
    g = [colloc.defects(Q, V, A), A[:, 0], A[:, -1], A[:, 1] - A[:, 2] / 4,
         A[:, -2] - A[:, -3] / 4]
    n_eq = sum(x.shape[0] for x in g)
    g = ca.vertcat(*g, ca.vec(G))
    lbg = np.concatenate([np.zeros(n_eq), lb_pts.T.ravel()])
    ubg = np.concatenate([np.zeros(n_eq), ub_pts.T.ravel()])
    x = ca.vertcat(ca.vec(Q), ca.vec(V), ca.vec(U), ca.vec(E))
    qlo, qhi = joint_bounds(m)
    lo = {"q": np.repeat(qlo[:, None], K, 1), "v": np.full((n, K), -np.inf),
          "u": np.full((n, K), -np.inf), "e": np.full((ne, K), -np.inf)}
    hi = {"q": np.repeat(qhi[:, None], K, 1), "v": np.full((n, K), np.inf),
          "u": np.full((n, K), np.inf), "e": np.full((ne, K), np.inf)}
    for key, col, val in (("q", 0, q0), ("q", -1, q1), ("v", 0, 0.0), ("v", -1, 0.0)):
        lo[key][:, col] = val
        hi[key][:, col] = val
    lbx = np.concatenate([lo[k].T.ravel() for k in "qvue"])
    ubx = np.concatenate([hi[k].T.ravel() for k in "qvue"])
    # guess: minimum-jerk blend, u by inverse dynamics (u = I a + B v + S P)
    qg, vg, ag = minimum_jerk(colloc, q0, q1)
    P = np.atleast_2d(m.evaluate("load_torque", qg.T, vg.T, ag.T))
    ug = (m.motor_I * ag.T + m.motor_B * vg.T + m.motor_S * P).T
    x0 = np.concatenate([qg.T.ravel(), vg.T.ravel(), ug.T.ravel(), np.zeros(ne * K)])
    opts = {"ipopt.linear_solver": "mumps", "ipopt.max_iter": 1000, "ipopt.tol": 1e-8,
            "ipopt.print_level": 5 if verbose else 0, "ipopt.sb": "yes", "print_time": False,
            "ipopt.mu_strategy": "adaptive", "expand": True, **MUMPS_OPTIONS}
    solver = ca.nlpsol("forward", "ipopt", {"x": x, "f": f, "g": g}, opts)
    build = time.perf_counter() - t_build
    t0 = time.perf_counter()
    sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    solve = time.perf_counter() - t0
    st = solver.stats()
    z = np.array(sol["x"]).ravel()
    q_opt = z[:n * K].reshape(K, n).T
    return {"N": N, "status": st["return_status"], "iterations": st["iter_count"],
            "build": build, "solve": solve, "objective": float(sol["f"]), "q": q_opt,
            "t": colloc.t, "variables": x.shape[0], "constraints": g.shape[0]}


# ------------------------------------------------------------------------- cold child
def cold_child() -> None:
    """Run with FLEXITRAJ_CACHE set to an empty folder: build the NLPs once (compiling),
    then again in the same process (in-memory library) and print the times as JSON."""
    out = {}
    for label, path, kind in (("rigid halfstep13", HALFSTEP, "rigid"),
                              ("elastic halfstep13", HALFSTEP, "elastic"),
                              ("elastic halfstep13_soft", SOFT, "elastic")):
        if label.endswith("_soft") and os.environ.get("BENCH_SKIP_SOFT"):
            continue
        nlp, _, build = halfstep_nlp(ft.load_problem(path), kind, 25)
        out[label] = {"build": build, "compile": nlp.compile_time}
    print("JSON" + json.dumps(out), flush=True)


def cold_builds(skip_soft: bool) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, FLEXITRAJ_CACHE=tmp)
        if skip_soft:
            env["BENCH_SKIP_SOFT"] = "1"
        t0 = time.perf_counter()
        run = subprocess.run([sys.executable, __file__, "--cold-child"], env=env,
                             capture_output=True, text=True, timeout=3600)
        wall = time.perf_counter() - t0
        # the child's cold builds are quick (-O0) ones, its -O1 builds left to a background
        # process at exit (flexitraj.common.compiled): let it finish before the folder goes
        wait_for_background(tmp, 900.0)
    line = [ln for ln in run.stdout.splitlines() if ln.startswith("JSON")]
    if run.returncode or not line:
        print(run.stdout[-2000:], run.stderr[-2000:])
        raise SystemExit("cold-cache child failed")
    res = json.loads(line[0][4:])
    res["_wall"] = wall
    return res


# ------------------------------------------------------------------------------ main
def fmt(x, unit="s", digits=2):
    return "n/a" if x is None else f"{x:.{digits}f} {unit}".strip()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grids", type=int, nargs="+", default=[25, 50, 100, 200])
    ap.add_argument("--soft-grids", type=int, nargs="*", default=[40, 80, 160],
                    help="grids of the halfstep13_soft elastic case (none: leave it out)")
    ap.add_argument("--max-solve", type=float, default=90.0,
                    help="skip the next (doubled) grid of a case once a solve took longer [s]")
    ap.add_argument("--breakdown-grids", type=int, nargs="*", default=[25, 100],
                    help="grids of the rigid per-iteration breakdown (IPOPT's timers)")
    ap.add_argument("--forward-grids", type=int, nargs="*", default=[25],
                    help="grids of the forward-dynamics-form comparison (rigid half step)")
    ap.add_argument("--quick", action="store_true",
                    help="smoke run: grids 25 50, soft 40, breakdown at 25, no forward form")
    ap.add_argument("--cold-child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.cold_child:
        cold_child()
        return
    if args.quick:
        args.grids, args.soft_grids, args.breakdown_grids = [25, 50], [40], [25]
        args.forward_grids = []

    print(f"flexitraj {ft.__version__}, casadi {ca.__version__}, IPOPT {ipopt_version()} "
          f"(MUMPS), numpy {np.__version__}, Python {platform.python_version()}")
    print(f"CPU: {cpu_name()}, {os.cpu_count()} cpus; load average "
          f"{load_average(1)}\n", flush=True)

    # ---- 1. one-off build cost: cold vs warm (N = 25)
    print("NLP build at N = 25 (transcription + per-point derivative functions)", flush=True)
    skip_soft = not args.soft_grids
    cold = cold_builds(skip_soft)
    for label, c in cold.items():
        if label.startswith("_"):
            continue
        print(f"  {label:<26} cold cache: {fmt(c['build']):>9}  (of which codegen + gcc "
              f"{fmt(c['compile'])}, the quick -O0 build)", flush=True)
    warm = {}
    for label, path, kind in (("rigid halfstep13", HALFSTEP, "rigid"),
                              ("elastic halfstep13", HALFSTEP, "elastic"),
                              ("elastic halfstep13_soft", SOFT, "elastic")):
        if label.endswith("_soft") and skip_soft:
            continue
        # in a child so the in-memory library cache does not hide the disk load
        env = dict(os.environ)
        code = ("import sys, json; sys.argv=['x']; sys.path.insert(0, %r); "
                "import importlib.util as u; s=u.spec_from_file_location('b', %r); "
                "b=u.module_from_spec(s); s.loader.exec_module(b); import flexitraj as ft; "
                "nlp,_,t=b.halfstep_nlp(ft.load_problem(%r), %r, 25); "
                "print('JSON'+json.dumps([t, nlp.compile_time]))"
                % (str(ROOT), __file__, str(path), kind))
        run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                             text=True, timeout=3600)
        line = [ln for ln in run.stdout.splitlines() if ln.startswith("JSON")]
        if line:
            warm[label] = json.loads(line[0][4:])
            print(f"  {label:<26} warm cache: {fmt(warm[label][0]):>9}  (of which loading the "
                  f"library {fmt(warm[label][1])})", flush=True)
        else:
            print(f"  {label:<26} warm cache: failed: {run.stderr[-300:]}", flush=True)
    print()

    # ---- 2. synthesize at N = 25, 50, 100, (200)
    cases = [("rigid", HALFSTEP, "rigid"), ("elastic", HALFSTEP, "elastic"),
             ("elastic soft", SOFT, "elastic")]
    rows = []
    print("(build: NLP + IPOPT set-up, warm cache; other: models, static end postures, "
          "guess and, for an elastic reference, the exact motor-side pass; total: the synthesize call, an elastic one warm-started from "
          "the rigid reference of the same grid; +rigid: with that rigid solve, i.e. what "
          "synthesize(problem, reference='elastic') costs alone)")
    print(f"{'case':<14}{'N':>5}{'status':>28}{'iter':>6}{'build':>9}{'solve':>9}"
          f"{'per it':>10}{'other':>8}{'total':>9}{'+rigid':>9}", flush=True)
    stop = {}
    rigid_refs = {}
    rigid_total = {}
    for N in sorted(set(args.grids) | set(args.soft_grids)):
        for label, path, kind in cases:
            if N not in (args.soft_grids if path == SOFT else args.grids):
                continue
            if stop.get(label):
                print(f"{label:<14}{N:>5}  skipped: the N = {stop[label][0]} solve took "
                      f"{stop[label][1]:.0f} s (> --max-solve {args.max_solve:.0f} s)", flush=True)
                continue
            problem = ft.load_problem(path)
            t0 = time.perf_counter()
            try:
                if kind == "rigid":
                    ref = synthesize(problem, reference="rigid", intervals=N)
                else:
                    ws = rigid_refs.get((path, N))
                    if ws is None:
                        ws = rigid_refs[(path, N)] = synthesize(problem, reference="rigid",
                                                                intervals=N)
                        rigid_total[(path, N)] = time.perf_counter() - t0
                        t0 = time.perf_counter()    # the warm start is not part of the row
                    ref = synthesize(problem, reference="elastic", intervals=N, warm_start=ws)
                status = ref.status
            except ft.SolverError as exc:
                ref, status = exc.result, f"FAILED {exc.status}"
            total = time.perf_counter() - t0
            if kind == "rigid":
                rigid_refs[(path, N)] = ref
                rigid_total[(path, N)] = total
            st = ref.stats
            it = st["iterations"]
            other = total - st["nlp_build_time"] - st["solve_time"]
            r = {"case": label, "N": N, "status": status, "iterations": it,
                 "build": st["nlp_build_time"], "solve": st["solve_time"],
                 "per_iter": st["solve_time"] / max(it, 1), "other": other, "total": total,
                 "with_rigid": total + (rigid_total.get((path, N), 0.0) if kind != "rigid" else 0.0),
                 "objective": st["objective"]}
            rows.append(r)
            plus = fmt(r["with_rigid"]) if kind != "rigid" else ""
            print(f"{label:<14}{N:>5}{status:>28}{it:>6}{fmt(r['build']):>9}{fmt(r['solve']):>9}"
                  f"{fmt(1e3 * r['per_iter'] if it else None, 'ms', 1):>10}{fmt(other):>8}{fmt(total):>9}"
                  f"{plus:>9}", flush=True)
            if st["solve_time"] > args.max_solve:
                stop[label] = (N, st["solve_time"])
    print()

    # ---- 3. baseline: casadi's own AD of the same rigid NLP (N = 25)
    print("baseline: the rigid NLP at N = 25 with casadi's automatic derivatives "
          "(MX graph of the mapped node, expand=True)", flush=True)
    problem = ft.load_problem(HALFSTEP)
    nlp, guess, build_s = halfstep_nlp(problem, "rigid", 25)
    t0 = time.perf_counter()
    res_s = solve_nlp(nlp, guess=guess, verbose=False)
    wall_s = time.perf_counter() - t0
    opts = {"ipopt.linear_solver": "mumps", "ipopt.max_iter": 1000, "ipopt.tol": 1e-8,
            "ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
            "ipopt.mu_strategy": "adaptive", "expand": True, **MUMPS_OPTIONS}
    t0 = time.perf_counter()
    solver = ca.nlpsol("auto", "ipopt", {"x": nlp.x, "p": nlp.p, "f": nlp.f, "g": nlp.g}, opts)
    build_a = time.perf_counter() - t0
    t0 = time.perf_counter()
    sol = solver(x0=nlp.scaled(guess), lbx=nlp.scaled(nlp.lbz), ubx=nlp.scaled(nlp.ubz),
                 lbg=nlp.lbg, ubg=nlp.ubg)
    solve_a = time.perf_counter() - t0
    sa = solver.stats()
    it_a = sa["iter_count"]
    z_a = nlp.physical(np.array(sol["x"]).ravel())
    print(f"  {'structured (flexitraj)':<30} build {fmt(build_s + res_s.build_time - nlp.build_time)}, "
          f"solve {fmt(res_s.solve_time)} in {res_s.iterations} it "
          f"({fmt(1e3 * res_s.solve_time / res_s.iterations, 'ms', 1)}/it), objective "
          f"{res_s.objective:.8g}, {res_s.status}")
    print(f"  {'casadi automatic, expand=True':<30} build {fmt(build_a)}, solve {fmt(solve_a)} "
          f"in {it_a} it ({fmt(1e3 * solve_a / max(it_a, 1), 'ms', 1)}/it), objective "
          f"{float(sol['f']):.8g}, {sa['return_status']}")
    print(f"  same optimum: |z_auto - z_structured|_inf = {np.abs(z_a - res_s.z).max():.2e}")
    tot_s = build_s + (res_s.build_time - nlp.build_time) + res_s.solve_time
    tot_a = build_a + solve_a
    print(f"  ratio automatic / structured: solve {solve_a / res_s.solve_time:.1f}x, per "
          f"iteration {(solve_a / max(it_a, 1)) / (res_s.solve_time / res_s.iterations):.1f}x, "
          f"build + solve {tot_a / tot_s:.1f}x  (structured build counted warm; cold adds "
          f"{fmt(cold['rigid halfstep13']['compile'])} once)")
    del wall_s

    # ---- 3b. forward-dynamics form vs the implicit form (rigid half step)
    if args.forward_grids:
        print("\nforward-dynamics form (states q, v and inputs u; a = ABA(q, v, u); casadi AD, "
              "expand=True) vs flexitraj's implicit form (q, v, a; structured derivatives)",
              flush=True)
    for N in args.forward_grids:
        try:
            fw = forward_form(problem, N)
        except Exception as exc:          # report, do not lose the rest of the run
            print(f"  N = {N}: forward form failed: {type(exc).__name__}: {exc}")
            continue
        imp = {(r["case"], r["N"]): r for r in rows}.get(("rigid", N))
        ref = rigid_refs.get((HALFSTEP, N))
        print(f"  N = {N:>3} forward : build {fmt(fw['build'])}, solve {fmt(fw['solve'])} in "
              f"{fw['iterations']} it ({fmt(1e3 * fw['solve'] / max(fw['iterations'], 1), 'ms', 1)}"
              f"/it), objective {fw['objective']:.8g}, {fw['status']}; {fw['variables']} "
              f"variables, {fw['constraints']} constraints", flush=True)
        if imp is not None and ref is not None:
            dq = np.abs(ref.link_motion(fw["t"])[0].T - fw["q"]).max()
            tot_f = fw["build"] + fw["solve"]
            tot_i = imp["build"] + imp["solve"]
            print(f"  N = {N:>3} implicit: build {fmt(imp['build'])}, solve {fmt(imp['solve'])} in "
                  f"{imp['iterations']} it ({fmt(1e3 * imp['per_iter'], 'ms', 1)}/it), objective "
                  f"{imp['objective']:.8g}")
            print(f"  ratio forward / implicit: build + solve {tot_f / tot_i:.1f}x, solve "
                  f"{fw['solve'] / imp['solve']:.1f}x, per iteration "
                  f"{(fw['solve'] / max(fw['iterations'], 1)) / imp['per_iter']:.1f}x; "
                  f"max|q_forward - q_implicit| at the points {dq:.1e} rad", flush=True)

    # ---- 4. where an iteration goes: IPOPT's timers of the NLP callbacks
    if args.breakdown_grids:
        print("\nper-iteration breakdown, rigid (IPOPT's timers): derivative callbacks "
              "(f, g, grad_f, jac_g, hess_l) vs the rest (IPOPT itself, mostly MUMPS)")
    for N in args.breakdown_grids:
        nlp, guess, _ = halfstep_nlp(problem, "rigid", N)
        opts = {"ipopt.linear_solver": "mumps", "ipopt.max_iter": 1000, "ipopt.tol": 1e-8,
                "ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
                "ipopt.mu_strategy": "adaptive", "grad_f": nlp.grad_f, "jac_g": nlp.jac_g,
                "hess_lag": nlp.hess_l, **MUMPS_OPTIONS}
        solver = ca.nlpsol("s", "ipopt", {"x": nlp.x, "p": nlp.p, "f": nlp.f, "g": nlp.g}, opts)
        t0 = time.perf_counter()
        solver(x0=nlp.scaled(guess), lbx=nlp.scaled(nlp.lbz), ubx=nlp.scaled(nlp.ubz),
               lbg=nlp.lbg, ubg=nlp.ubg)
        wall = time.perf_counter() - t0
        st = solver.stats()
        it = max(st["iter_count"], 1)
        cb = {k: st.get(f"t_wall_nlp_{k}", 0.0) for k in ("f", "g", "grad_f", "jac_g", "hess_l")}
        ev = sum(cb.values())
        print(f"  N = {N:>3}: {it} it, {1e3 * wall / it:.1f} ms/it = callbacks "
              f"{1e3 * ev / it:.1f} ms (hess_l {1e3 * cb['hess_l'] / it:.1f}, jac_g "
              f"{1e3 * cb['jac_g'] / it:.1f}) + IPOPT/MUMPS {1e3 * (wall - ev) / it:.1f} ms; "
              f"{nlp.layout.size} variables, {nlp.g.shape[0]} constraints", flush=True)

    # ---- 5. targets
    print("\ntargets at N = 25 (synthesize, warm cache):")
    by = {(r["case"], r["N"]): r for r in rows}
    rg, el = by.get(("rigid", 25)), by.get(("elastic", 25))
    soft_rows = [r for r in rows if r["case"] == "elastic soft"]
    soft = soft_rows[0] if soft_rows else None
    if rg:
        print(f"  rigid {fmt(rg['total'])} (target <= 3 s): {'met' if rg['total'] <= 3 else 'NOT met'}")
    for lab, e in (("elastic halfstep13", el),
                   (f"elastic halfstep13_soft (its own grid, N = {soft['N'] if soft else '?'})", soft)):
        if e and rg:
            for what, val in (("warm-started", e["total"]), ("with its rigid solve", e["with_rigid"])):
                print(f"  {lab}, {what}: {fmt(val)} (target <= 10 s): "
                      f"{'met' if val <= 10 else 'NOT met'}; {val / rg['total']:.1f} x rigid "
                      f"(target <= 4): {'met' if val <= 4 * rg['total'] else 'NOT met'}")
    for case in ("rigid", "elastic", "elastic soft"):
        if any(r["case"] == case and r["iterations"] == 0 for r in rows):
            print(f"  time per iteration, {case}: no IPOPT iterations at some grid (the rigid "
                  f"NLP's solution reused: no LE joints)")
        pts = [(r["N"], r["per_iter"]) for r in rows if r["case"] == case and r["iterations"] > 0]
        if len(pts) >= 2:
            Ns, per = np.array(pts).T
            slope = np.polyfit(np.log(Ns), np.log(per), 1)[0]
            print(f"  time per iteration, {case}: " + ", ".join(
                f"N={int(n)}: {1e3 * p:.1f} ms ({1e3 * p / n:.2f} ms/interval)" for n, p in pts)
                + f"; fitted exponent {slope:.2f} (1 = linear)")
    print(f"\nload average at the end: {load_average(1)}")


if __name__ == "__main__":
    main()
