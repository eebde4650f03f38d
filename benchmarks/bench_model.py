"""Model build and evaluation benchmark (see benchmarks/README.md).

    python benchmarks/bench_model.py [--quick]

Measures, in one run on this machine:

* build time of the symbolic models (``ft.build_model``) of the 13- and 25-joint
  humanoids (target <= 1 s each);
* time per evaluation of ``model.casadi['state_derivative']`` of the 13-DOF elastic
  model (problems/halfstep13.toml): one call from Python, and batched over N = 10 000
  states with ``Function.map`` ('serial', and 'thread' with 2 threads), both in casadi's
  SX virtual machine and compiled to C (``CodeGenerator`` + ``gcc -O2 -shared`` +
  ``ca.external``; and casadi's own ``jit`` with the shell compiler);
* Pinocchio's ``pin.aba`` per call (Python loop) on the same rigid tree;
* ratios (batched flexitraj time per state / pinocchio aba time per call; target <= 1).

Everything is timed as the best of a few repeats (``time.perf_counter``).
"""
from __future__ import annotations

import argparse
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import casadi as ca
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import flexitraj as ft  # noqa: E402
from benchmarks.common import cpu_name  # noqa: E402

N_BATCH = 10_000
ROWS: list[tuple[str, str, str]] = []          # (what, value, note)


def row(what: str, value: str, note: str = "") -> None:
    ROWS.append((what, value, note))
    print(f"  {what:<58} {value:>14}  {note}", flush=True)


def best_of(fn, repeat: int = 5, number: int = 1) -> float:
    """Best wall time of ``number`` calls of ``fn``, over ``repeat`` repeats, per call [s]."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def fmt_t(t: float | None) -> str:
    if t is None or not np.isfinite(t):
        return "n/a"
    if t >= 1.0:
        return f"{t:.3f} s"
    if t >= 1e-3:
        return f"{t * 1e3:.3f} ms"
    if t >= 1e-6:
        return f"{t * 1e6:.3f} us"
    return f"{t * 1e9:.1f} ns"


# ------------------------------------------------------------------ robots
def humanoid13() -> ft.Robot:
    """problems/halfstep13.toml's robot, or (if that file is absent) the same 13-DOF
    configuration made from robots/humanoid25.toml as DESIGN §8 describes."""
    path = ROOT / "problems" / "halfstep13.toml"
    if path.exists():
        return ft.load_problem(path).robot
    r = ft.load_robot(ROOT / "problems" / "robots" / "humanoid25.toml")
    ae = {"r_knee", "r_hip_y", "r_hip_x", "l_hip_x", "l_ankle_y", "l_ankle_x"}
    ar = {"r_ankle_x", "r_ankle_y", "l_hip_y", "l_knee"}
    return r.with_joints([replace(j, type="AE" if j.name in ae else "AR" if j.name in ar else "LR")
                          for j in r.joints])


def humanoid25() -> ft.Robot:
    return ft.load_robot(ROOT / "problems" / "robots" / "humanoid25.toml")


# ------------------------------------------------------------------ pinocchio
def pinocchio_model(robot: ft.Robot):
    """(pin.Model, how it was built) of the rigid tree of ``robot`` (LR joints folded)."""
    import pinocchio as pin

    ref_file = ROOT / "tests" / "pinocchio_ref.py"
    if ref_file.exists():
        sys.path.insert(0, str(ROOT / "tests"))
        try:
            import pinocchio_ref
            ref = pinocchio_ref.build(robot)
            return ref.model, "tests/pinocchio_ref.py", ref.iq
        except Exception as exc:                              # fall through
            print(f"  (tests/pinocchio_ref.py failed: {exc!r})")
    try:
        from flexitraj.export import urdf as ft_urdf
        with tempfile.TemporaryDirectory() as d:
            p = Path(d) / "robot.urdf"
            text = ft_urdf.to_urdf(robot) if hasattr(ft_urdf, "to_urdf") else None
            if text is not None:
                p.write_text(text)
                model = pin.buildModelFromUrdf(str(p))
                return model, "flexitraj/urdf.py", np.arange(model.nv)
    except Exception as exc:
        print(f"  (URDF route failed: {exc!r})")
    return _pin_from_joints(robot), "joint data (benchmark)", None


def _pin_from_joints(robot: ft.Robot):
    """A minimal independent Pinocchio model from the joint data (DESIGN §1)."""
    import pinocchio as pin

    def rz(t):
        c, s = np.cos(t), np.sin(t)
        M = np.eye(4)
        M[:2, :2] = [[c, -s], [s, c]]
        return M

    def dh(j):
        M = np.eye(4)
        M[2, 3] = j.dh.d
        M[0, 3] = j.dh.l
        c, s = np.cos(j.dh.alpha), np.sin(j.dh.alpha)
        R = np.eye(4)
        R[1:3, 1:3] = [[c, -s], [s, c]]
        return M @ R

    model = pin.Model()
    model.gravity = pin.Motion(np.array(robot.gravity, float), np.zeros(3))
    placed = {"ground": (0, np.eye(4))}
    children = {"ground": []}
    for j in robot.joints:
        children.setdefault(j.name, [])
    for j in robot.joints:
        children[j.parent].append(j)

    def place(j):
        pid, Mp = placed[j.parent]
        if j.type == "LR":
            jid, MT = pid, Mp @ np.asarray(j.origin) @ rz(j.q_locked + j.dh.theta0) @ dh(j)
        else:
            P = Mp @ np.asarray(j.origin) @ rz(j.dh.theta0)
            jid = model.addJoint(pid, pin.JointModelRZ(), pin.SE3(P[:3, :3], P[:3, 3]), j.name)
            MT = dh(j)
        if j.mass > 0:
            model.appendBodyToJoint(jid, pin.Inertia(j.mass, np.array(j.com), np.array(j.inertia)),
                                    pin.SE3(MT[:3, :3], MT[:3, 3]))
        placed[j.name] = (jid, MT)
        for c in children[j.name]:
            place(c)

    for c in children["ground"]:
        place(c)
    return model


# ------------------------------------------------------------------ compiled variants
def compile_external(fns: list[ca.Function], workdir: Path) -> dict[str, ca.Function] | str:
    """Generate C for ``fns``, build a shared library with gcc -O2, load with ca.external."""
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        return "no C compiler"
    cg = ca.CodeGenerator("ft_bench.c", {"with_header": False})
    for f in fns:
        cg.add(f)
    cg.generate(str(workdir) + os.sep)
    so = workdir / "ft_bench.so"
    t0 = time.perf_counter()
    subprocess.run([cc, "-O2", "-shared", "-fPIC", "-o", str(so), str(workdir / "ft_bench.c")],
                   check=True, capture_output=True)
    compile_time = time.perf_counter() - t0
    out = {f.name(): ca.external(f.name(), str(so)) for f in fns}
    out["_compile_time"] = compile_time          # type: ignore[assignment]
    return out


def jit_function(f: ca.Function, workdir: str) -> ca.Function:
    """``f`` rebuilt with casadi's jit. casadi writes its C source and object files in the
    current directory, so compile in ``workdir`` (a temporary directory that the caller
    removes after the Function is gone): the repository stays clean and concurrent jobs
    do not collide."""
    args = f.sx_in()
    cwd = os.getcwd()
    os.chdir(workdir)
    try:
        return ca.Function(f.name() + "_jit", args, f.call(args), f.name_in(), f.name_out(),
                           {"jit": True, "compiler": "shell", "jit_name": "ft_bench_jit",
                            "jit_temp_suffix": True,
                            "jit_options": {"flags": ["-O2"], "verbose": False}})
    finally:
        os.chdir(cwd)


# ------------------------------------------------------------------ main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats (smoke test)")
    args = ap.parse_args(argv)
    rep = 2 if args.quick else 5
    # fast measurements (compiled batches of ~10-30 ms, blocks of 200 pin.aba calls) take
    # the best of many short repeats: the minimum is what is robust to other processes
    rep_fast = 3 if args.quick else 20
    t_start = time.perf_counter()
    rng = np.random.default_rng(0)

    import pinocchio as pin
    cpu = cpu_name()
    print(f"flexitraj {ft.__version__}, casadi {ca.__version__}, pinocchio {pin.__version__}, "
          f"numpy {np.__version__}, python {platform.python_version()}")
    print(f"machine: {cpu or platform.processor()} ({os.cpu_count()} cpus), {platform.system()}")
    print()

    # -------------------------------------------------------------- build times
    print("build (ft.build_model, best of 3; target <= 1 s)")
    r13 = humanoid13()
    r25 = humanoid25()
    r25_ae = r25.with_joints([replace(j, type="AE") for j in r25.joints])
    builds = {}
    for label, robot in (("13-joint humanoid (halfstep13: 10 q, 6 AE)", r13),
                         ("25-joint humanoid (file: 22 q, sole LR)", r25),
                         ("25-joint humanoid, every joint AE (25 q)", r25_ae)):
        model = None

        def build(robot=robot):
            nonlocal model
            model = ft.build_model(robot)
        t = best_of(build, repeat=3)
        builds[label] = model
        row(f"build {label}", fmt_t(t), "ok" if t <= 1.0 else "OVER TARGET")
    m13 = builds["13-joint humanoid (halfstep13: 10 q, 6 AE)"]
    print()

    # -------------------------------------------------------------- 13-DOF elastic
    f = m13.casadi["state_derivative"]
    nx, nu = f.size1_in(0), f.size1_in(1)
    print(f"state_derivative of halfstep13: x ({nx}), u ({nu}) -> dx ({nx}); "
          f"{f.n_instructions()} SX instructions")
    full = ft.build_model(r13, reduce=False).casadi["state_derivative"]
    print(f"  the same over the full tree (build_model(robot, reduce=False), every locked "
          f"body kept): {full.n_instructions()} SX instructions")
    n = m13.n
    X = np.zeros((nx, N_BATCH))
    X[:n] = rng.uniform(-0.3, 0.3, (n, N_BATCH))
    X[n:2 * n] = rng.uniform(-1, 1, (n, N_BATCH))
    if nx > 2 * n:
        k = (nx - 2 * n) // 2
        X[2 * n:2 * n + k] = X[:n][[m13.joint_names.index(s) for s in m13.motor_names
                                    if m13.robot.joint(s).type == "AE"]] + 1e-3
    U = rng.uniform(-2, 2, (nu, N_BATCH))
    x0, u0 = X[:, 0].copy(), U[:, 0].copy()
    Xd, Ud = ca.DM(X), ca.DM(U)

    res: dict[str, float | None] = {}
    res["single"] = best_of(lambda: f(x0, u0), repeat=rep_fast, number=500)
    row("SX VM, one call from Python (f(x, u), numpy in)", fmt_t(res["single"]), "per call")
    res["wrapper"] = best_of(lambda: m13.state_derivative(x0, u0), repeat=rep_fast, number=500)
    row("model.state_derivative(x, u) (numpy wrapper)", fmt_t(res["wrapper"]), "per call")

    fmap = f.map(N_BATCH, "serial")
    ref_dx = np.array(fmap(Xd, Ud))
    t = best_of(lambda: fmap(Xd, Ud), repeat=max(2, rep // 2))
    res["vm_serial"] = t / N_BATCH
    row(f"SX VM, map({N_BATCH}, 'serial')", fmt_t(res["vm_serial"]), f"per state ({fmt_t(t)} per batch)")
    try:
        fthr = f.map(N_BATCH, "thread", 2)
        assert np.allclose(np.array(fthr(Xd, Ud)), ref_dx, rtol=1e-12, atol=1e-9)
        t = best_of(lambda: fthr(Xd, Ud), repeat=max(2, rep // 2))
        res["vm_thread"] = t / N_BATCH
        row(f"SX VM, map({N_BATCH}, 'thread', 2)", fmt_t(res["vm_thread"]),
            f"per state ({fmt_t(t)} per batch)")
    except Exception as exc:
        res["vm_thread"] = None
        row(f"SX VM, map({N_BATCH}, 'thread', 2)", "n/a", f"failed: {exc!r}"[:60])

    # compiled (generate + gcc -O2 + external)
    with tempfile.TemporaryDirectory() as d:
        fmap_named = f.map("state_derivative_map", "serial", N_BATCH, [], [])
        try:
            ext = compile_external([f, fmap_named], Path(d))
        except Exception as exc:
            ext = f"failed: {exc!r}"
        if isinstance(ext, str):
            for k in ("c_single", "c_map", "c_serial", "c_thread"):
                res[k] = None
            row("C (generate + gcc -O2 + external)", "n/a", ext[:60])
        else:
            fc, fcmap = ext["state_derivative"], ext["state_derivative_map"]
            row("C: gcc -O2 -shared of state_derivative + its map", fmt_t(ext["_compile_time"]),
                "compile time (one-off)")
            assert np.allclose(np.array(fcmap(Xd, Ud)), ref_dx, rtol=1e-9, atol=1e-9)
            res["c_single"] = best_of(lambda: fc(x0, u0), repeat=rep_fast, number=500)
            row("C external, one call from Python", fmt_t(res["c_single"]), "per call")
            t = best_of(lambda: fcmap(Xd, Ud), repeat=rep_fast)
            res["c_map"] = t / N_BATCH
            row(f"C external, map generated in C ({N_BATCH}, serial)", fmt_t(res["c_map"]),
                f"per state ({fmt_t(t)} per batch)")
            fcs = fc.map(N_BATCH, "serial")
            t = best_of(lambda: fcs(Xd, Ud), repeat=rep_fast)
            res["c_serial"] = t / N_BATCH
            row(f"C external, casadi map({N_BATCH}, 'serial')", fmt_t(res["c_serial"]),
                f"per state ({fmt_t(t)} per batch)")
            try:
                fct = fc.map(N_BATCH, "thread", 2)
                assert np.allclose(np.array(fct(Xd, Ud)), ref_dx, rtol=1e-9, atol=1e-9)
                t = best_of(lambda: fct(Xd, Ud), repeat=rep_fast)
                res["c_thread"] = t / N_BATCH
                row(f"C external, casadi map({N_BATCH}, 'thread', 2)", fmt_t(res["c_thread"]),
                    f"per state ({fmt_t(t)} per batch)")
            except Exception as exc:
                res["c_thread"] = None
                row(f"C external, map({N_BATCH}, 'thread', 2)", "n/a", f"failed: {exc!r}"[:60])

    # casadi jit
    jit_dir = tempfile.mkdtemp(prefix="ft_bench_jit_")
    fj = fjm = None
    try:
        t0 = time.perf_counter()
        fj = jit_function(f, jit_dir)
        fj(x0, u0)
        tj = time.perf_counter() - t0
        row("jit (compiler 'shell', -O2): build + first call", fmt_t(tj), "one-off")
        assert np.allclose(np.array(fj(x0, u0)).ravel(), ref_dx[:, 0], rtol=1e-9, atol=1e-9)
        res["jit_single"] = best_of(lambda: fj(x0, u0), repeat=rep_fast, number=500)
        row("jit, one call from Python", fmt_t(res["jit_single"]), "per call")
        fjm = fj.map(N_BATCH, "serial")
        t = best_of(lambda: fjm(Xd, Ud), repeat=rep_fast)
        res["jit_serial"] = t / N_BATCH
        row(f"jit, map({N_BATCH}, 'serial')", fmt_t(res["jit_serial"]),
            f"per state ({fmt_t(t)} per batch)")
    except Exception as exc:
        res["jit_single"] = res["jit_serial"] = None
        row("jit (compiler 'shell')", "n/a", f"failed: {exc!r}"[:60])
    finally:
        del fj, fjm                      # casadi removes its files when the Function dies
        shutil.rmtree(jit_dir, ignore_errors=True)
    print()

    # -------------------------------------------------------------- pinocchio
    print("Pinocchio ABA on the same rigid tree (LR joints folded; no armature, no springs)")
    pmodel, how, _ = pinocchio_model(m13.robot)
    pdata = pmodel.createData()
    row("pinocchio model built from", how, f"nq = {pmodel.nq}")
    qs = [np.ascontiguousarray(X[:n, i]) for i in range(200)]
    vs = [np.ascontiguousarray(X[n:2 * n, i]) for i in range(200)]
    taus = [rng.uniform(-20, 20, n) for _ in range(200)]

    def pin_loop():
        for q, v, tau in zip(qs, vs, taus):
            pin.aba(pmodel, pdata, q, v, tau)
    t = best_of(pin_loop, repeat=5 * rep_fast) / len(qs)
    res["pin"] = t
    row("pin.aba, one call from Python (loop)", fmt_t(t), "per call")
    print()

    # the rigid model of flexitraj on the same tree (like for like with pin.aba)
    mr = ft.build_model(m13.robot.rigid())
    fr = mr.casadi["state_derivative"]
    Xr = ca.DM(X[:2 * n])
    Ur = ca.DM(U[:fr.size1_in(1)])
    with tempfile.TemporaryDirectory() as d:
        frm = fr.map("rigid_map", "serial", N_BATCH, [], [])
        try:
            ext = compile_external([frm], Path(d))
            t = best_of(lambda: ext["rigid_map"](Xr, Ur), repeat=rep_fast)
            res["rigid_c_map"] = t / N_BATCH
        except Exception as exc:
            res["rigid_c_map"] = None
            print(f"  (rigid compiled map failed: {exc!r})")
    t = best_of(lambda: fr.map(N_BATCH, "serial")(Xr, Ur), repeat=max(2, rep // 2))
    res["rigid_vm"] = t / N_BATCH
    row("flexitraj rigid halfstep13 (all AR), SX VM map, per state", fmt_t(res["rigid_vm"]))
    row("flexitraj rigid halfstep13 (all AR), C map, per state", fmt_t(res.get("rigid_c_map")))
    print()

    # -------------------------------------------------------------- ratios
    print("ratios: flexitraj time per state / pin.aba time per call (target <= 1.0)")
    pin_t = res["pin"]
    for key, label in (("vm_serial", "elastic, SX VM map 'serial'"),
                       ("vm_thread", "elastic, SX VM map 'thread' x2"),
                       ("c_map", "elastic, C map generated in C"),
                       ("c_serial", "elastic, C external + casadi map 'serial'"),
                       ("c_thread", "elastic, C external + casadi map 'thread' x2"),
                       ("jit_serial", "elastic, jit + map 'serial'"),
                       ("rigid_vm", "rigid, SX VM map 'serial'"),
                       ("rigid_c_map", "rigid, C map generated in C"),
                       ("single", "elastic, single SX VM call (not batched)"),
                       ("c_single", "elastic, single C call (not batched)")):
        v = res.get(key)
        if v is None:
            row(f"ratio {label}", "n/a")
        else:
            r = v / pin_t
            row(f"ratio {label}", f"{r:.3f}", "ok" if r <= 1.0 else "above 1")
    print()
    print(f"total benchmark time {time.perf_counter() - t_start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
