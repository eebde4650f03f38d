"""Closed-loop simulation benchmark (see benchmarks/README.md, "bench_simulate.py").

    python benchmarks/bench_simulate.py [--quick] [--synthesize] [--user-call]
    python benchmarks/bench_simulate.py --user-call --baseline CHECKOUT [--rounds 3]

One 0.75 s closed-loop simulation of the 13-DOF elastic humanoid
(problems/halfstep13.toml: 10 link coordinates, 6 AE joints, 10 motors) at 1 ms control
(ZOH, Kp = 300, Kv = 35), measured in the same run as:

* flexitraj ``simulate``: RK4, 8 substeps per ms, the whole loop in compiled casadi code
  (``Function.mapaccum``). Rows: cold start (empty compile cache), warm ``simulate()``
  call, its integration alone, and the same loop in casadi's SX virtual machine;
* (a) a per-step Python loop over Pinocchio's ``aba`` with the same integrator (RK4,
  8 substeps, same ZOH controller) on the rigid tree (every AE joint taken as AR:
  armature ``I/S``, torque ``(u - B dq)/S``), and the same Python loop on the elastic
  plant (Pinocchio ``aba`` for the links plus the spring and motor equations in numpy),
  which must reproduce flexitraj's states (checked);
* (c) every control law of ``[control] law`` (pd, pd+torque, tvlqr, pd+zmp) on the
  same reference in the same run: the whole ``simulate()`` call, its integration and the
  law's design time (tvlqr: linearization, matrix exponentials, Riccati recursion);
* (d) ``simulate(problem, ref)`` as a user calls it (no ``model=``) on the synthesized
  elastic reference (default N): the former per-call path (every in-process cache
  cleared before the call) against the warm call (the model cached by the robot's
  content, the reference sampled once per control grid, the closed loop, equilibrium
  and substeps reused), and a first call with new stiffness (model rebound, same
  compiled closed loop);
* (b) MuJoCo (``mujoco``, RK4 integrator) on the same rigid tree from
  ``flexitraj.export.urdf.to_urdf(robot, mujoco=True)``, armature ``I/S``, damping ``B/S``,
  the controller in Python every 1 ms, at the same 125 µs step (and at 1 ms).

The reference is a smooth synthetic motion (every joint leaves the closed-loop
equilibrium posture with ``a (1 - cos w t)^2 / 4``, amplitudes 0.05–0.1 rad, joint
speeds up to ~1 rad/s, the rigid feed-forward ``u° = I ddq + B dq + S P``), so the
benchmark does not wait for the optimizer; ``--synthesize`` uses the elastic reference of
``synthesize(problem, reference="elastic")`` instead. The cost of the integration does
not depend on the motion.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
if "--package" in sys.argv[:-1]:          # measure the flexitraj of another checkout
    sys.path.insert(0, str(Path(sys.argv[sys.argv.index("--package") + 1]).resolve()))
import flexitraj as ft  # noqa: E402
from benchmarks.common import best_of  # noqa: E402
from flexitraj.control.controller import motor_state  # noqa: E402
from flexitraj.reference.trajectory import ReferenceSample  # noqa: E402
from flexitraj.simulation.simulator import simulate  # noqa: E402

ROWS: list[tuple[str, float | None, str]] = []


def row(what: str, seconds: float | None, note: str = "") -> None:
    ROWS.append((what, seconds, note))
    val = "n/a" if seconds is None else (f"{seconds * 1e3:10.2f} ms")
    print(f"  {what:<60} {val:>13}  {note}", flush=True)


class SmoothReference:
    """Smooth synthetic rigid-kind reference (see the module docstring)."""

    kind = "rigid"

    def __init__(self, model, duration, q0, amp=0.1):
        self.model, self.duration = model, float(duration)
        n = model.n
        self.q0 = np.asarray(q0, float)
        self.amp = amp * (0.75 + 0.25 * np.cos(np.arange(n))) * np.where(np.arange(n) % 2, 1, -1)
        self.w = 2 * np.pi / self.duration * (1 + 0.5 * np.arange(n) / n)

    def sample(self, t):
        t = np.atleast_1d(np.asarray(t, float))[:, None]
        m = self.model
        c, s = np.cos(self.w * t), np.sin(self.w * t)
        g, dg, ddg = (1 - c) / 2, self.w * s / 2, self.w ** 2 * c / 2
        q = self.q0 + self.amp * g ** 2
        dq = self.amp * 2 * g * dg
        ddq = self.amp * 2 * (dg ** 2 + g * ddg)
        P, w = (np.atleast_2d(a) for a in m.evaluate("load_and_wrench", q, dq, ddq))
        mot = m.index_motor
        u = m.motor_I * ddq[:, mot] + m.motor_B * dq[:, mot] + m.motor_S * P[:, mot]
        zmp = np.stack([-w[:, 4] / w[:, 2], w[:, 3] / w[:, 2]], axis=1)
        return ReferenceSample(t=t[:, 0], q=q, dq=dq, ddq=ddq, xi=np.zeros_like(q),
                               theta=q[:, mot], dtheta=dq[:, mot], ddtheta=ddq[:, mot], u=u,
                               load=P, wrench=w, zmp=zmp)


# ------------------------------------------------------------------ Python RK4 loops
def rk4_loop(deriv, x0, th_ref, dth_ref, u_ref, kp, kv, motor_of, dt, substeps):
    """ZOH controller every dt, ``substeps`` RK4 steps of ``deriv(x, u)`` in between."""
    h = dt / substeps
    x = np.array(x0, float)
    out = np.empty((len(th_ref) + 1, x.size))
    out[0] = x
    for k in range(len(th_ref)):
        th, dth = motor_of(x)
        u = u_ref[k] + kp * (th_ref[k] - th) + kv * (dth_ref[k] - dth)
        for _ in range(substeps):
            k1 = deriv(x, u)
            k2 = deriv(x + 0.5 * h * k1, u)
            k3 = deriv(x + 0.5 * h * k2, u)
            k4 = deriv(x + h * k3, u)
            x = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        out[k + 1] = x
    return out


def pinocchio_loops(problem, model, x0, s, K, ns, repeat):
    import pinocchio as pin
    import pinocchio_ref

    dt = problem.control.dt
    kp, kv = problem.control.kp, problem.control.kv
    n = model.n
    I, B, S = model.motor_I, model.motor_B, model.motor_S
    mot = model.index_motor
    # rigid tree: every motor drives its link; the joint order is flexitraj's
    ref = pinocchio_ref.build(problem.robot.rigid())
    pm, pd, iq = ref.model, ref.data, ref.iq
    arm = np.zeros(pm.nv)
    arm[iq[mot]] = I / S
    pm.armature = arm
    qadr = iq                         # flexitraj coordinate i is pinocchio index iq[i]
    tau = np.zeros(pm.nv)
    invS = np.zeros(pm.nv)
    invS[qadr[mot]] = 1.0 / S
    Bv = np.zeros(pm.nv)
    Bv[qadr[mot]] = B

    def deriv_rigid(x, u):
        q, v = x[:pm.nv], x[pm.nv:]
        tau[:] = 0.0
        tau[qadr[mot]] = u
        tq = (tau - Bv * v) * invS
        return np.concatenate([v, pin.aba(pm, pd, q, v, tq)])

    def motors_rigid(x):
        return x[qadr[mot]], x[pm.nv + qadr[mot]]

    xr0 = np.zeros(2 * pm.nv)
    xr0[qadr] = x0[:n]                                 # links at the elastic start
    t_rigid, X_rigid = best_of(lambda: rk4_loop(
        deriv_rigid, xr0, s.theta[:K], s.dtheta[:K], s.u[:K], kp, kv, motors_rigid, dt, ns),
        repeat)

    # elastic plant (the same one flexitraj simulates), links by pin.aba
    ref_e = pinocchio_ref.build(problem.robot)
    pe, pde, ie = ref_e.model, ref_e.data, ref_e.iq
    ae, ar = model.index_AE, model.index_AR
    is_ae = model.motor_is_AE
    C, D = model.stiffness, model.damping
    arm_e = np.zeros(pe.nv)
    arm_e[ie[ar]] = (I / S)[~is_ae]
    pe.armature = arm_e
    e = model.n_theta

    def deriv_elastic(x, u):
        q, dq = x[:n], x[n:2 * n]
        th, dth = x[2 * n:2 * n + e], x[2 * n + e:]
        spring = C[ae] * (q[ae] - th) + D[ae] * (dq[ae] - dth)
        tq = np.zeros(n)
        tq[ae] = -spring
        tq[ar] = (u[~is_ae] - B[~is_ae] * dq[ar]) / S[~is_ae]
        qp, vp, tp = np.zeros(pe.nv), np.zeros(pe.nv), np.zeros(pe.nv)
        qp[ie], vp[ie], tp[ie] = q, dq, tq
        ddq = np.asarray(pin.aba(pe, pde, qp, vp, tp))[ie]
        ddth = (u[is_ae] - B[is_ae] * dth + S[is_ae] * spring) / I[is_ae]
        return np.concatenate([dq, ddq, dth, ddth])

    t_el, X_el = best_of(lambda: rk4_loop(
        deriv_elastic, x0, s.theta[:K], s.dtheta[:K], s.u[:K], kp, kv,
        lambda x: motor_state(model, x), dt, ns), repeat)
    return t_rigid, X_rigid, ref, t_el, X_el


def mujoco_loops(problem, model, xr0_q, s, K, ns, repeat):
    import mujoco

    from flexitraj.export.urdf import to_urdf

    robot = problem.robot.rigid()
    rigid = ft.build_model(robot)
    mm = mujoco.MjModel.from_xml_string(to_urdf(robot, mujoco=True))
    md = mujoco.MjData(mm)
    ids = [mujoco.mj_name2id(mm, mujoco.mjtObj.mjOBJ_JOINT, nm) for nm in rigid.joint_names]
    qadr = np.array([mm.jnt_qposadr[i] for i in ids])
    dadr = np.array([mm.jnt_dofadr[i] for i in ids])
    mot = rigid.index_motor
    I, B, S = rigid.motor_I, rigid.motor_B, rigid.motor_S
    mm.dof_armature[dadr[mot]] = I / S
    mm.dof_damping[dadr[mot]] = B / S
    mm.jnt_limited[:] = 0
    mm.opt.gravity[:] = robot.gravity
    mm.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    kp, kv = problem.control.kp, problem.control.kv
    dt = problem.control.dt
    out = {}
    for steps in (ns, 1):
        mm.opt.timestep = dt / steps

        def run():
            mujoco.mj_resetData(mm, md)
            md.qpos[qadr] = xr0_q
            X = np.empty((K + 1, 2 * rigid.n))
            X[0, :rigid.n] = md.qpos[qadr]
            X[0, rigid.n:] = md.qvel[dadr]
            for k in range(K):
                th, dth = md.qpos[qadr[mot]], md.qvel[dadr[mot]]
                u = s.u[k] + kp * (s.theta[k] - th) + kv * (s.dtheta[k] - dth)
                md.qfrc_applied[dadr[mot]] = u / S
                for _ in range(steps):
                    mujoco.mj_step(mm, md)
                X[k + 1, :rigid.n] = md.qpos[qadr]
                X[k + 1, rigid.n:] = md.qvel[dadr]
            return X

        out[steps] = best_of(run, repeat)
    return out, mujoco.__version__


def clear_in_process_caches() -> None:
    """Empty every in-process cache a ``simulate()`` call uses (models, structures,
    reference samples, closed loops, linearizations, equilibria and substeps), keeping
    the loaded C libraries: what each call paid before these caches (it built the model,
    sampled the reference, generated the closed loop's C and found its library loaded)."""
    import importlib
    fcache, fkeys, fcl, ftv, fs = (importlib.import_module(f"flexitraj.{m}") for m in (
        "model.cache", "model.keys", "simulation.closed_loop", "control.lqr",
        "simulation.setup"))
    for c in (fcache.MODELS, fcache.STRUCTURES, fkeys._ROBOT_KEYS, fs.SAMPLES,
              fcl._CLOSED_LOOPS, fcl._LIN, fcl._LIN_BOUND, fcl._RESULTS, ftv._LIN,
              ftv._LIN_BOUND):
        c.clear()


def warm_path(problem, ref, repeat: int) -> dict:
    """(d) ``simulate(problem, ref)`` as a user calls it (no ``model=``), the same run:
    the former per-call path (:func:`clear_in_process_caches` before each call), the
    warm call, and a first call with new stiffness (every elastic joint's C and Bxi
    times a new factor: the model rebound, the same closed loop)."""
    print("\n(d) simulate(problem, ref) without model= (the user's call), "
          f"{ref.kind} reference, N = {ref.intervals}")
    former = []
    for _ in range(max(2, repeat // 2)):
        clear_in_process_caches()
        t0 = time.perf_counter()
        simulate(problem, ref)
        former.append(time.perf_counter() - t0)
    simulate(problem, ref)
    warm, best = [], None
    for _ in range(4 * repeat):         # short calls: more of them, for the best of
        t0 = time.perf_counter()
        r = simulate(problem, ref)
        warm.append(time.perf_counter() - t0)
        if best is None or r.wall_time <= best.wall_time:
            best = r
    new = []
    for k in range(max(2, repeat // 2)):
        pk = dataclasses.replace(problem, robot=problem.robot.scaled_elasticity(1.05 + 0.05 * k))
        t0 = time.perf_counter()
        simulate(pk, ref)
        new.append(time.perf_counter() - t0)
    row("simulate(problem, ref): former path (caches cleared each call)", min(former),
        "model built, reference sampled, closed loop and linearization rebuilt")
    row("simulate(problem, ref): warm", min(warm),
        f"target <= 20 ms; {min(former) / min(warm):.0f}x faster than the former path")
    for k, v in best.timings.items():
        print(f"      {k:<20} {v * 1e3:8.2f} ms")
    row("simulate(problem', ref): first call with new C, Bxi (x 1.05 ..)", min(new),
        "model rebound (no build), same compiled closed loop, new equilibrium")
    return {"former": min(former), "warm": min(warm), "new_stiffness": min(new),
            **{k: float(v) for k, v in best.timings.items()}}


def against_baseline(baseline: str, rounds: int, quick: bool) -> int:
    """(d) for this checkout and ``baseline`` (another checkout of flexitraj), each in its
    own process, alternating for ``rounds`` rounds in the same run; prints the best of
    each figure and the ratios baseline / this checkout."""
    import json
    import subprocess
    res = {"baseline": [], "this checkout": []}
    for k in range(rounds):
        for label, pkg in (("baseline", baseline), ("this checkout", str(ROOT))):
            with tempfile.NamedTemporaryFile(suffix=".json") as out:
                cmd = [sys.executable, str(Path(__file__).resolve()), "--user-call",
                       "--package", pkg, "--json", out.name] + (["--quick"] if quick else [])
                subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
                res[label].append(json.loads(Path(out.name).read_text()))
            print(f"  round {k + 1}, {label}: warm {res[label][-1]['warm'] * 1e3:.2f} ms "
                  f"(load average {os.getloadavg()[0]:.2f})", flush=True)
    keys = [k for k in res["baseline"][0] if k in res["this checkout"][0]]
    print(f"\n(d) best of {rounds} rounds: baseline {baseline} / this checkout {ROOT}")
    for key in keys:
        b = min(r[key] for r in res["baseline"])
        t = min(r[key] for r in res["this checkout"])
        ratio = f"{b / t:8.2f}" if t > 0 else "     n/a"
        print(f"  {key:<16} {b * 1e3:10.2f} ms {t * 1e3:10.2f} ms   ratio {ratio}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    ap.add_argument("--synthesize", action="store_true",
                    help="use the synthesized elastic reference (slower to prepare)")
    ap.add_argument("--baseline", metavar="CHECKOUT",
                    help="with --user-call: the same measurement of another checkout, "
                         "alternating, in separate processes; prints both and the ratios")
    ap.add_argument("--rounds", type=int, default=3, help="rounds of --baseline [3]")
    ap.add_argument("--package", metavar="CHECKOUT", help=argparse.SUPPRESS)
    ap.add_argument("--json", metavar="FILE", help="with --user-call: write (d)'s figures")
    ap.add_argument("--user-call", action="store_true",
                    help="only (d): simulate(problem, ref) warm vs the former per-call path")
    args = ap.parse_args(argv)
    repeat = 2 if args.quick else 7
    if args.baseline:
        return against_baseline(args.baseline, args.rounds, args.quick)
    import casadi as ca
    print(f"flexitraj {ft.__version__}, casadi {ca.__version__}, numpy {np.__version__}, "
          f"Python {platform.python_version()}, {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cpus, load average {os.getloadavg()[0]:.2f}; "
          f"flexitraj from {Path(ft.__file__).parent.parent}")
    problem = ft.load_problem(ROOT / "problems" / "halfstep13.toml")
    model = ft.build_model(problem.robot)
    T = 0.75
    dt = problem.control.dt
    K = int(round(T / dt))
    if args.synthesize:
        from flexitraj.ocp.synthesis import synthesize
        t0 = time.perf_counter()
        ref = synthesize(problem, reference="elastic")
        print(f"  synthesized the elastic reference in {time.perf_counter() - t0:.1f} s")
    else:
        q0 = np.zeros(model.n)                       # upright, swing knee bent
        q0[list(model.joint_names).index("l_knee")] = 0.3
        ref = SmoothReference(model, T, q0)
    print(f"problem {problem.name}: {model}, {K} control periods of {dt * 1e3:g} ms; "
          f"reference: {'synthesized elastic' if args.synthesize else 'smooth synthetic'}")

    if args.user_call:
        if not args.synthesize:
            from flexitraj.ocp.synthesis import synthesize
            ref = synthesize(problem, reference="elastic")
        wp = warm_path(problem, ref, repeat)
        if args.json:
            import json
            Path(args.json).write_text(json.dumps(wp))
        print(f"\nratio: former simulate() path / warm simulate(problem, ref) "
              f"{wp['former'] / wp['warm']:.1f}; / first call with new stiffness "
              f"{wp['former'] / wp['new_stiffness']:.1f}")
        return 0

    # --- flexitraj: cold (empty cache), warm, integration alone, SX VM
    with tempfile.TemporaryDirectory() as cache:
        old = os.environ.get("FLEXITRAJ_CACHE")
        os.environ["FLEXITRAJ_CACHE"] = cache
        import flexitraj.common.compiled as fc
        import flexitraj.simulation.closed_loop as fs
        saved = dict(fc._LIBRARIES), dict(fs._CLOSED_LOOPS)
        fc._LIBRARIES.clear()
        fs._CLOSED_LOOPS.clear()
        t0 = time.perf_counter()
        first = simulate(problem, ref, model=model)
        cold = time.perf_counter() - t0
        fc._LIBRARIES.clear()
        fs._CLOSED_LOOPS.clear()
        t0 = time.perf_counter()
        simulate(problem, ref, model=model)
        cached = time.perf_counter() - t0
        if old is None:
            os.environ.pop("FLEXITRAJ_CACHE")
        else:
            os.environ["FLEXITRAJ_CACHE"] = old
        fc._LIBRARIES.update(saved[0])
    ns = first.substeps
    print(f"  max |dq| of the run {np.abs(first.dq).max():.2f} rad/s")
    print(f"\nflexitraj simulate: RK4 x {ns} substeps per control period "
          f"(rho = {first.spectral_radius:.4g} 1/s, rho h = {first.spectral_radius * dt / ns:.2f}), "
          f"{first.status}")
    row("flexitraj: first simulate(), empty cache (codegen + gcc)", cold)
    row("flexitraj: first simulate() in a new process, cached library", cached)
    walls, integ = [], []
    for _ in range(repeat):
        r = simulate(problem, ref, model=model)
        walls.append(r.wall_time)
        integ.append(r.timings["integrate"])
    warm = r
    row("flexitraj: simulate() (warm), whole call", min(walls),
        "reference sampling, equilibrium, substeps, loop, loads/ZMP")
    row("flexitraj: integration alone (mapaccum over 750 periods)", min(integ),
        f"target <= 20 ms; {K * ns * 4} evaluations of the dynamics")
    for k, v in warm.timings.items():
        if k not in ("integrate", "model", "build"):
            print(f"      {k:<20} {v * 1e3:8.2f} ms")
    vm = simulate(problem, ref, model=model, compile=False)
    row("flexitraj: simulate(compile=False), casadi SX VM", vm.wall_time,
        f"of which integration {vm.timings['integrate'] * 1e3:.0f} ms")
    assert np.abs(vm.x - warm.x).max() < 1e-9

    # --- (c) every control law, same run, same reference (pd above is unchanged)
    print("\ncontrol laws ([control] law), warm: whole simulate() call / integration / "
          "law design (tvlqr: linearize, expm, Riccati)")
    law_rows = {}
    for law in ("pd", "pd+torque", "tvlqr", "pd+zmp"):
        p_law = dataclasses.replace(problem, control=dataclasses.replace(problem.control,
                                                                         law=law))
        simulate(p_law, ref, model=model)                      # compile / cache
        best = None
        for _ in range(max(2, repeat // 2)):
            r = simulate(p_law, ref, model=model)
            if best is None or r.wall_time < best.wall_time:
                best = r
        law_rows[law] = best
        design = best.timings.get("law_design", 0.0)
        row(f"law {law}: simulate() (warm), whole call", best.wall_time,
            f"integration {best.timings['integrate'] * 1e3:.1f} ms, "
            f"design {design * 1e3:.1f} ms, {best.status}")
    for law, r in law_rows.items():
        print(f"      {law:<10} / pd: whole call {r.wall_time / law_rows['pd'].wall_time:6.2f}, "
              f"integration {r.timings['integrate'] / law_rows['pd'].timings['integrate']:6.2f}")

    # --- (a) Pinocchio Python loops
    s = ref.sample(np.arange(K + 1) * dt)
    x0 = warm.x[0]
    print("\nPinocchio, per-step Python loop, RK4 x", ns, "substeps, ZOH controller in numpy")
    try:
        t_rig, X_rig, pref, t_el, X_el = pinocchio_loops(problem, model, x0, s, K, ns,
                                                        1 if args.quick else 2)
        err_el = np.abs(X_el - warm.x).max()
        row("pinocchio aba loop, rigid tree (AE as AR)", t_rig, f"{K * ns * 4} aba calls")
        row("pinocchio aba loop, elastic plant (same as flexitraj)", t_el,
            f"max |x - flexitraj x| = {err_el:.1e}")
    except ImportError as exc:
        print(f"  pinocchio not available ({exc})")
        t_rig = t_el = X_rig = None
        row("pinocchio aba loop, rigid tree", None, "pinocchio missing")

    # --- (b) MuJoCo
    print("\nMuJoCo RK4, rigid tree from to_urdf(robot, mujoco=True), controller in Python")
    try:
        mj, mjv = mujoco_loops(problem, model, x0[:model.n], s, K, ns, repeat)
        (t_mj, X_mj), (t_mj1, _) = mj[ns], mj[1]
        note = f"mujoco {mjv}"
        if X_rig is not None:
            Xr = np.hstack([X_rig[:, pref.iq], X_rig[:, pref.model.nv + pref.iq]])
            note += f"; max |x - pinocchio rigid x| = {np.abs(X_mj - Xr).max():.1e}"
        row(f"mujoco, timestep {dt / ns * 1e6:g} us ({ns} RK4 steps per ms)", t_mj, note)
        row("mujoco, timestep 1 ms (1 RK4 step per ms)", t_mj1)
    except ImportError as exc:
        print(f"  mujoco not available ({exc})")
        t_mj = t_mj1 = None

    # --- (d) the user's call: cached models, samples, loops (an optimizer's reference)
    if not args.synthesize:
        from flexitraj.ocp.synthesis import synthesize
        t0 = time.perf_counter()
        ref = synthesize(problem, reference="elastic")
        print(f"\n  synthesized the elastic reference (N = {ref.intervals}) in "
              f"{time.perf_counter() - t0:.1f} s")
    wp = warm_path(problem, ref, repeat)

    # --- ratios
    base = min(integ)
    whole = min(walls)
    print("\nratios (other / flexitraj; > 1 means flexitraj is faster)")
    for what, t in (("pinocchio rigid loop", t_rig), ("pinocchio elastic loop", t_el),
                    (f"mujoco RK4 x {ns}", t_mj), ("mujoco RK4 x 1", t_mj1)):
        if t is not None:
            print(f"  {what:<28} / flexitraj integration {t / base:8.1f}   "
                  f"/ flexitraj simulate() {t / whole:8.1f}")
    print(f"  {'former simulate() path':<28} / warm simulate(problem, ref) "
          f"{wp['former'] / wp['warm']:8.1f}   (new stiffness, first call: "
          f"{wp['former'] / wp['new_stiffness']:.1f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
