"""Crocoddyl's biped walking example beside flexitraj's Talos walk on the same footsteps
(see benchmarks/README.md, ``bench_crocoddyl.py``).

    python benchmarks/bench_crocoddyl.py [--crocoddyl-python PATH] [--out FILE.json]
                                         [--robot legs|full] [--intervals N] [--no-elastic]

Crocoddyl runs in an interpreter of its own (``--crocoddyl-python``, else
``$CROCODDYL_PYTHON``, else ``.venv-crocoddyl/bin/python`` under the repository root):
``benchmarks/crocoddyl_walk.py`` builds and solves its example there and writes its knots
to a JSON file. Without such an interpreter the script says how to make one and exits 2.

* **Crocoddyl**: the first gait phase of its ``examples/bipedal_walk_ubound.py``: two
  steps of Talos's legs (``example_robot_data.load("talos_legs")``, floating base),
  ``createWalkingProblem(x0, 0.6, 0.1, 0.03, 35, 10)``, ``SolverBoxFDDP`` (see
  ``crocoddyl_walk.py``). *First*: the first build + solve of the process; *warm*: the
  best of 5 more.
* **flexitraj**: ``benchmarks/talos_walk_crocoddyl.toml`` (the same footsteps, the same
  clearance and phase durations, 0.03 s intervals), on the legs of the URDF that
  Crocoddyl's environment reads (``--robot legs``: its torso subtree removed, the model
  ``talos_legs`` builds) or on the file's whole robot, upper body locked (``--robot
  full``). ``synthesize_walk`` rigid, twice in this process (*first*: the first call;
  *warm*: the second, after the background compile has finished), then the elastic
  walk warm-started from it (``--no-elastic``: not). The compile cache is empty at the
  start (``--cache``: flexitraj's own, as it is), so the first rigid walk and the
  elastic one compile their per-point functions.

For each solution: the solve and build times, iterations, horizon and knots; each
foot's centre of pressure at 1 ms beyond its sole (Crocoddyl: from its contact wrenches
at its knots, held over each 0.03 s step as its Euler integrator holds them, and
linearly interpolated; flexitraj: its reference's ``grid()``), judged where the foot
carries 5 % of the weight or more, against the sole each program constrains (Crocoddyl's
wrench cone box 0.10 m x 0.05 m, flexitraj's Talos sole 0.21 m x 0.13 m) and against
the other one; the friction used; the contact residuals (a Crocoddyl stance sole's drift
from where its contact began and its velocity, at the knots; flexitraj's closed-chain
residual, the other sole's distance from its footstep and its velocity in double support
at 1 ms, the stance sole being the root); where each swing sole lands and how high it
goes; the load a foot carries 1 ms before it lifts off. ``--crocoddyl-only``: the
Crocoddyl half alone. Every figure is measured in this run; the header names the machine
and its load.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
from benchmarks.common import cpu_name, load_average, wait_for_background  # noqa: E402

PROBLEM = ROOT / "benchmarks" / "talos_walk_crocoddyl.toml"
HELPER = ROOT / "benchmarks" / "crocoddyl_walk.py"
DEFAULT_PYTHON = ROOT / ".venv-crocoddyl" / "bin" / "python"
INSTALL = ("python -m venv .venv-crocoddyl && .venv-crocoddyl/bin/pip install "
           "crocoddyl==3.2.0 pin==3.9.0 \"cmeel-urdfdom<5\" \"cmeel-tinyxml2<11\" "
           "\"example-robot-data<5\" \"example-robot-data-loaders<5\"")
CROC_BOX = (0.10, 0.05)
"""The sole of Crocoddyl's wrench cone (``SimpleBipedGaitProblem``: ``box = [0.1, 0.05]``)."""
CROC_MU = 0.7 * np.cos(np.pi / 4)
"""Its friction: mu = 0.7, four facets, inner approximation."""
LOADED = 0.05
SIDES = ("left", "right")

FORMULATIONS = {
    "Crocoddyl only": [
        "floating base: the pelvis a free body, the feet held by 6D contact constraints on "
        "the acceleration (Baumgarte velocity gain 30, no position gain)",
        "soft wrench cones: friction pyramid (mu 0.7, inner), CoP box 0.10 x 0.05 m and "
        "unilaterality as a quadratic barrier cost (weight 10), not constraints",
        "soft footsteps and CoM: the swing foot's placement and the CoM tracked by costs "
        "(weight 1e6) along prescribed paths",
        "impulse models at touch-down (the foot's velocity zeroed in one knot)",
        "box-constrained torques (half of Talos's effort limits, 50-150 N m); no joint "
        "limits"],
    "flexitraj only": [
        "hard CoP rows: each foot's CoP in its own sole at every point and between them",
        "hard friction pyramids, minimum normal force, footsteps reached exactly, the closed "
        "chain in double support as constraints; a foot's wrench zero where it lands or lifts",
        "static start and end: at rest in double support, v = a = jerk = 0",
        "joint position limits (the URDF's) and torque limits (300 N m); the swing sole's lane, "
        "tilt and lift-off profile as rows",
        "elastic joints (hips and knees AE) and the motor side: deflections, motor angles, "
        "voltages (the elastic walk)",
        "C3 link motion in single support, jerk continuous through every switch"],
}


# ----------------------------------------------------------------------- Crocoddyl
def crocoddyl_python(arg: str | None) -> str:
    """The interpreter with crocoddyl; SystemExit(2) with the way to make one."""
    path = arg or os.environ.get("CROCODDYL_PYTHON") or str(DEFAULT_PYTHON)
    ok = Path(path).exists() and subprocess.run(
        [path, "-c", "import crocoddyl, example_robot_data"], capture_output=True).returncode == 0
    if not ok:
        print(f"bench_crocoddyl.py: no Python with crocoddyl and example-robot-data at {path}: "
              f"make one ({INSTALL}) or give --crocoddyl-python / CROCODDYL_PYTHON",
              file=sys.stderr)
        raise SystemExit(2)
    return path


def run_crocoddyl(python: str, tmp: str, repeat: int) -> dict:
    out = os.path.join(tmp, "crocoddyl.json")
    run = subprocess.run([python, str(HELPER), "--out", out, "--repeat", str(repeat)],
                         capture_output=True, text=True, timeout=3600)
    if run.returncode:
        print(run.stdout[-3000:], run.stderr[-3000:], file=sys.stderr)
        raise SystemExit(f"the Crocoddyl run failed (exit {run.returncode})")
    with open(out, encoding="utf-8") as fh:
        return json.load(fh)


def crocoddyl_grid(k: dict, dt: float = 1.0e-3) -> dict:
    """Crocoddyl's wrenches (sole frame) at ``dt``: held over each step and linear
    between the knots of a contact; ``{side}_{held|linear}`` (m, 6), ``t`` (m,)."""
    t_k, dt_k = np.asarray(k["t"]), np.asarray(k["dt"])
    steps = np.flatnonzero(dt_k > 0)                 # the integrated knots
    T = float(t_k[steps[-1]] + dt_k[steps[-1]])
    t = np.arange(0.0, T - 0.5 * dt, dt)
    idx = steps[np.clip(np.searchsorted(t_k[steps], t + 1e-12, side="right") - 1, 0,
                        steps.size - 1)]
    out = {"t": t}
    for s in SIDES:
        W = np.asarray(k[f"{s}_wrench"], float)
        R = np.asarray(k[f"{s}_rot"], float)
        # the wrench in the sole's own axes (the contact's is world-aligned)
        Ws = np.concatenate([np.einsum("kji,kj->ki", R, W[:, :3]),
                             np.einsum("kji,kj->ki", R, W[:, 3:])], axis=1)
        on = np.array([s in c for c in k["contacts"]])
        held = Ws[idx] * on[idx, None]
        lin = held.copy()
        nxt = np.minimum(idx + 1, len(k["t"]) - 1)
        both = on[idx] & on[nxt] & (dt_k[nxt] > 0)
        f = ((t - t_k[idx]) / dt_k[idx])[:, None]
        lin[both] = ((1 - f) * Ws[idx] + f * Ws[nxt])[both]
        out[f"{s}_held"], out[f"{s}_linear"] = held, lin
    return out


def crocoddyl_contact(k: dict, side: str) -> np.ndarray:
    """Whether the ``side`` sole is in contact at each knot: a contact of an Euler step,
    or an impulse knot between two of them (the impulse holds only the landing foot)."""
    on = np.array([side in c and kd == "integrated" for c, kd in zip(k["contacts"], k["kind"])])
    for i, kd in enumerate(k["kind"]):
        if kd == "impulse" and 0 < i < on.size - 1:
            on[i] = on[i - 1] and on[i + 1]
    return on


def crocoddyl_residuals(k: dict) -> dict:
    """At the knots: each stance sole's drift (position, angle) from where its contact
    began, over its contact and the state its last step reaches; its largest linear and
    angular speed there; each touch-down's height above the ground and distance from its
    footstep; the swing soles' highest point."""
    out = {"drift": 0.0, "drift_angle": 0.0, "speed": 0.0, "angular_speed": 0.0,
           "landing_height": 0.0, "landing_error": 0.0, "swing_height": 0.0}
    z0 = min(k["start"]["right"][2], k["start"]["left"][2])
    for s in SIDES:
        P, R, V = (np.asarray(k[f"{s}_{key}"]) for key in ("pos", "rot", "vel"))
        on = crocoddyl_contact(k, s)
        k0 = None
        for i in range(on.size):
            if on[i] and k0 is None:
                k0 = i
            if k0 is not None:
                dR = R[k0].T @ R[i]
                out["drift"] = max(out["drift"], float(np.linalg.norm(P[i] - P[k0])))
                out["drift_angle"] = max(out["drift_angle"], float(np.arccos(
                    np.clip((np.trace(dR) - 1) / 2, -1.0, 1.0))))
                out["speed"] = max(out["speed"], float(np.linalg.norm(V[i, :3])))
                out["angular_speed"] = max(out["angular_speed"],
                                           float(np.linalg.norm(V[i, 3:])))
                if not on[i]:
                    k0 = None
        if np.any(~on):
            out["swing_height"] = max(out["swing_height"], float(P[~on, 2].max() - z0))
        # touch-downs: the impulse knots of this foot (the terminal one for the last step)
        for i, (c, kd) in enumerate(zip(k["contacts"], k["kind"])):
            if (kd == "impulse" and s in c) or (kd == "terminal" and not on[i - 1]):
                out["landing_height"] = max(out["landing_height"], float(P[i, 2] - z0))
                out["landing_error"] = max(out["landing_error"], float(np.linalg.norm(
                    P[i, :2] - np.asarray(k["footsteps"][s])[:2])))
    return out


# ----------------------------------------------------------------------- flexitraj
def legs_urdf(urdf: str, folder: str) -> str:
    """``urdf`` without the subtree of ``torso_1_joint`` (its torso, arms and head): the
    legs and pelvis that ``example_robot_data.load("talos_legs")`` keeps."""
    tree = ET.parse(urdf)
    robot = tree.getroot()
    joints = robot.findall("joint")
    drop_links, drop_joints = set(), {"torso_1_joint"}
    frontier = [j.find("child").get("link") for j in joints if j.get("name") == "torso_1_joint"]
    while frontier:
        link = frontier.pop()
        drop_links.add(link)
        for j in joints:
            if j.find("parent").get("link") == link:
                drop_joints.add(j.get("name"))
                frontier.append(j.find("child").get("link"))
    for el in list(robot):
        name = el.get("name")
        if (el.tag == "link" and name in drop_links) or (el.tag == "joint" and name in drop_joints):
            robot.remove(el)
        elif el.tag in ("transmission", "gazebo"):
            robot.remove(el)
    path = os.path.join(folder, "talos_legs.urdf")
    tree.write(path)
    return path


def run_flexitraj(problem, elastic: bool) -> dict:
    from flexitraj.analysis.walk import walk_metrics
    from flexitraj.common.compiled import cache_dir
    from flexitraj.ocp.walking import synthesize_walk

    def solve(kind, warm=None):
        lines = []

        def say(line):
            lines.append(line)
            print(f"  {line}", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        ref = synthesize_walk(problem, reference=kind, warm_start=warm, progress=say)
        wall = time.perf_counter() - t0
        st = ref.stats
        found = [re.search(r"compile ([0-9.]+) s", ln) for ln in lines]
        return ref, {"wall": wall, "compile": sum(float(m.group(1)) for m in found if m),
                     "solve": st["solve_time"], "build": wall - st["solve_time"],
                     "iterations": st["iterations"], "status": ref.status,
                     "objective": st["objective"], "max_violation": st["max_violation"],
                     "variables": st["variables"], "constraints": st["constraints"],
                     "intervals": st["intervals"]}
    runs = {}
    rigid, runs["first"] = solve("rigid")
    wait_for_background(cache_dir(), timeout=1800.0)
    rigid, runs["warm"] = solve("rigid")
    refs = {"rigid": rigid}
    if elastic:
        refs["elastic"], runs["elastic"] = solve("elastic", rigid)
    metrics = {kind: walk_metrics(ref, foot=problem.robot.foot) for kind, ref in refs.items()}
    return {"runs": runs, "refs": refs, "metrics": metrics}


def flexitraj_figures(ref, problem) -> dict:
    """CoP, friction and contact figures of a walk at 1 ms (world axes, the soles flat to
    the tilt ``walk_metrics`` reports)."""
    g = ref.grid()
    weight = ref.weight
    out = {"cop": {}, "friction": 0.0}
    for s in SIDES:
        W = -np.asarray(g[f"{s}_wrench"], float)       # the ground's on the robot
        cop = np.asarray(g[f"{s}_cop"], float) - np.asarray(g[f"{s}_at"], float)
        out["cop"][s] = cop_figures(cop, W, weight, np.asarray(g["t"]))
        out["friction"] = max(out["friction"], friction_used(W, weight))
        out["liftoff_load"] = max(out.get("liftoff_load", 0.0), liftoff_load(W[:, 2], weight))
    # the other sole of each double support: its velocity (central differences at 1 ms)
    t, phase = np.asarray(g["t"]), np.asarray(g["phase"], int)
    speed = 0.0
    for i, row in enumerate(ref.phase_table()):
        sel = np.flatnonzero(phase == i)
        if row["kind"] != "double" or sel.size < 3:
            continue
        other = "left" if row["stance"] == "right" else "right"
        P = np.asarray(g[f"{other}_sole"], float)[sel]
        V = np.gradient(P, t[sel], axis=0)
        speed = max(speed, float(np.linalg.norm(V, axis=1).max()))
    out["other_sole_speed"] = speed
    z = {s: np.asarray(g[f"{s}_sole"], float)[:, 2] for s in SIDES}
    out["swing_height"] = float(max(z["left"].max(), z["right"].max()))
    return out


# ------------------------------------------------------------------ shared measures
def outside(p, size) -> np.ndarray:
    """Distance (m,) of the points ``p`` (m, 2) outside the centred rectangle ``size``."""
    half = np.asarray(size, float) / 2
    return np.linalg.norm(np.maximum(np.abs(p) - half, 0.0), axis=1)


def cop_figures(cop, W, weight, t) -> dict:
    """The CoP (m, 2, about the sole point) of a foot whose wrench on the robot is ``W``
    (m, 6) at the instants ``t`` (m,): its largest distance outside Crocoddyl's box and
    Talos's sole where the foot carries :data:`LOADED` of the weight or more, and the
    instant and the load (per weight) of the largest."""
    heavy = np.flatnonzero(W[:, 2] >= LOADED * weight)
    out = {"samples": int(heavy.size)}
    for name, size in (("croc_box", CROC_BOX), ("talos_sole", (0.21, 0.13))):
        d = outside(cop[heavy], size) if heavy.size else np.zeros(1)
        i = heavy[int(np.argmax(d))] if heavy.size else 0
        out[name] = float(d.max())
        out[f"{name}_t"] = float(t[i])
        out[f"{name}_load"] = float(W[i, 2] / weight)
    return out


def liftoff_load(fz, weight) -> float:
    """The largest load (per weight) of a foot in the last sample before it is unloaded
    (``fz`` (m,) at 1 ms, zero in the air): what a lift-off takes off at once."""
    on = fz > 1e-6 * weight
    last = np.flatnonzero(on[:-1] & ~on[1:])
    return float(fz[last].max() / weight) if last.size else 0.0


def friction_used(W, weight) -> float:
    """max(|fx|, |fy|) / fz where the foot carries :data:`LOADED` of the weight or more."""
    heavy = W[:, 2] >= LOADED * weight
    if not np.any(heavy):
        return 0.0
    return float((np.abs(W[heavy, :2]).max(axis=1) / W[heavy, 2]).max())


def crocoddyl_figures(res: dict) -> dict:
    k = res["knots"]
    g = crocoddyl_grid(k)
    weight = k["mass"] * k["gravity"]
    out = {"cop": {}, "friction": 0.0}
    for s in SIDES:
        for how in ("held", "linear"):
            W = g[f"{s}_{how}"]
            with np.errstate(divide="ignore", invalid="ignore"):
                cop = np.stack([-W[:, 4] / W[:, 2], W[:, 3] / W[:, 2]], axis=1)
            out["cop"][f"{s}_{how}"] = cop_figures(cop, W, weight, g["t"])
        out["friction"] = max(out["friction"], friction_used(g[f"{s}_held"], weight))
        out["liftoff_load"] = max(out.get("liftoff_load", 0.0),
                                  liftoff_load(g[f"{s}_held"][:, 2], weight))
    out.update(crocoddyl_residuals(k))
    out["samples_1ms"] = int(g["t"].size)
    return out


def crocoddyl_summary(croc: dict) -> dict:
    """The Crocoddyl run's times, grid and figures (its knots left out)."""
    k = croc["knots"]
    kinds = k["kind"]
    out = {key: croc[key] for key in ("versions", "walk", "th_stop", "solver", "first",
                                       "warm", "warm_runs", "T")}
    out.update(horizon=float(np.sum(k["dt"])), steps=sum(kd == "integrated" for kd in kinds),
               impulses=sum(kd == "impulse" for kd in kinds) + 1, nu=k["nv"] - 6,
               figures=crocoddyl_figures(croc),
               knots={key: k[key] for key in ("mass", "nq", "nv", "footsteps", "start")})
    return out


# ------------------------------------------------------------------------- report
def markdown(res: dict) -> str:
    c, f = res["crocoddyl"], res["flexitraj"]
    cf = c["figures"]
    mm = lambda x: f"{1e3 * x:.3g}"   # noqa: E731
    fr = f["runs"]
    lines = ["| | Crocoddyl | flexitraj rigid | flexitraj elastic |", "|---|---|---|---|"]

    def row(name, a, b, e=""):
        lines.append(f"| {name} | {a} | {b} | {e} |")
    el = fr.get("elastic")
    row("robot", f"talos_legs, {c['knots']['mass']:.2f} kg, floating base",
        f"{f['robot']}, {f['mass']:.2f} kg, rooted at the stance sole",
        "the same, AE hips and knees" if el else "")
    row("horizon; grid", f"{c['horizon']:.2f} s; {c['steps']} Euler steps of 0.03 s, "
        f"{c['impulses']} impulses ({c['T']} running models and the terminal one)",
        f"{f['horizon']:.2f} s; {sum(fr['first']['intervals'])} Hermite–Simpson intervals "
        f"({'/'.join(str(n) for n in fr['first']['intervals'])})", "the same" if el else "")
    row("variables", f"{c['knots']['nv'] * 2 * (c['T'] + 1)} states + {c['nu'] * c['steps']} "
        "controls", f"{fr['first']['variables']}", f"{el['variables']}" if el else "")
    row("first: build + solve [s]", f"{c['first']['build']:.2f} + {c['first']['solve']:.3f}",
        f"{fr['first']['build']:.1f} (compile {fr['first']['compile']:.1f}) + "
        f"{fr['first']['solve']:.1f}",
        f"{el['build']:.1f} (compile {el['compile']:.1f}) + {el['solve']:.1f}, from the rigid"
        if el else "")
    row("warm: build + solve [s]", f"{c['warm']['build']:.2f} + {c['warm']['solve']:.3f}",
        f"{fr['warm']['build']:.1f} + {fr['warm']['solve']:.1f}", "")
    row("iterations", f"{c['warm']['iterations']} (stop {c['warm']['stop']:.1e})",
        f"{fr['warm']['iterations']}", f"{el['iterations']}" if el else "")
    fm = f["figures"]
    for s in SIDES:
        held, lin = cf["cop"][f"{s}_held"], cf["cop"][f"{s}_linear"]
        row(f"{s} CoP beyond Crocoddyl's box 0.10 × 0.05 [mm]",
            f"{mm(held['croc_box'])} held / {mm(lin['croc_box'])} linear",
            mm(fm["rigid"]["cop"][s]["croc_box"]),
            mm(fm["elastic"]["cop"][s]["croc_box"]) if el else "")
        row(f"{s} CoP beyond Talos's sole 0.21 × 0.13 [mm]",
            f"{mm(held['talos_sole'])} held / {mm(lin['talos_sole'])} linear",
            mm(fm["rigid"]["cop"][s]["talos_sole"]),
            mm(fm["elastic"]["cop"][s]["talos_sole"]) if el else "")
    worst = max((cf["cop"][f"{s}_held"] for s in SIDES), key=lambda x: x["croc_box"])
    row("largest CoP excursion beyond Crocoddyl's box: instant, load / weight",
        f"{worst['croc_box_t']:.3f} s, {worst['croc_box_load']:.3f}", "", "")
    row("load / weight of a foot 1 ms before it lifts off", f"{cf['liftoff_load']:.3f}",
        f"{fm['rigid']['liftoff_load']:.2g}",
        f"{fm['elastic']['liftoff_load']:.2g}" if el else "")
    row("friction used, max(|fx|, |fy|) / fz", f"{cf['friction']:.3f} (cone {CROC_MU:.3f})",
        f"{fm['rigid']['friction']:.3f} (pyramid 0.7)",
        f"{fm['elastic']['friction']:.3f}" if el else "")
    fmet = f["metrics"]
    row("stance sole: drift [mm], angle [mrad]",
        f"{mm(cf['drift'])}, {1e3 * cf['drift_angle']:.3g} (knots)", "0 (the root)", "0" if el else "")
    row("stance sole: speed [mm/s], angular [mrad/s]",
        f"{mm(cf['speed'])}, {1e3 * cf['angular_speed']:.3g} (knots)", "0 (the root)",
        "0" if el else "")
    row("other sole in double support: closure [µm], speed [mm/s]", "(not a closed chain)",
        f"{1e6 * fmet['rigid']['closure_residual_max']:.3g}, {mm(fm['rigid']['other_sole_speed'])}",
        f"{1e6 * fmet['elastic']['closure_residual_max']:.3g}, "
        f"{mm(fm['elastic']['other_sole_speed'])}" if el else "")
    row("touch-down: height above the ground, distance from its footstep [mm]",
        f"{mm(cf['landing_height'])}, {mm(cf['landing_error'])}", "0, 0 (rows)",
        "0, 0" if el else "")
    row("swing sole's highest point [m]", f"{cf['swing_height']:.3f} (knots)",
        f"{fm['rigid']['swing_height']:.3f}", f"{fm['elastic']['swing_height']:.3f}" if el else "")
    r = res["ratios"]
    row("solve time / Crocoddyl's, first / warm", "–",
        f"{r['solve_first']:.0f} / {r['solve_warm']:.0f}",
        f"{el['solve'] / c['warm']['solve']:.0f} (to the warm)" if el else "")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--crocoddyl-python", default=None,
                   help="a Python with crocoddyl (default $CROCODDYL_PYTHON, else "
                        ".venv-crocoddyl/bin/python)")
    p.add_argument("--out", default="bench_crocoddyl.json", help="the figures (JSON)")
    p.add_argument("--robot", choices=("legs", "full"), default="legs")
    p.add_argument("--intervals", type=int, default=None,
                   help="per single support (default the problem's 35: 0.03 s)")
    p.add_argument("--no-elastic", action="store_true")
    p.add_argument("--cache", action="store_true",
                   help="flexitraj's compile cache as it is (default: an empty one, so that "
                        "the first walk compiles)")
    p.add_argument("--repeat", type=int, default=5, help="Crocoddyl's warm runs")
    p.add_argument("--crocoddyl-only", action="store_true",
                   help="Crocoddyl's half alone (seconds): its times and figures")
    a = p.parse_args(argv)
    python = crocoddyl_python(a.crocoddyl_python)
    import casadi as ca

    import flexitraj as ft
    load0 = load_average()
    print(f"# bench_crocoddyl: flexitraj {ft.__version__}, casadi {ca.__version__}, "
          f"Python {platform.python_version()}; {cpu_name()}, {os.cpu_count()} cpus; "
          f"load {load0}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        croc = run_crocoddyl(python, tmp, a.repeat)
        print(f"crocoddyl {croc['versions']['crocoddyl']}, pinocchio {croc['versions']['pin']}, "
              f"example-robot-data {croc['versions']['example-robot-data']}: first "
              f"{croc['first']['build']:.2f} + {croc['first']['solve']:.3f} s, warm "
              f"{croc['warm']['build']:.2f} + {croc['warm']['solve']:.3f} s, "
              f"{croc['warm']['iterations']} iterations", flush=True)
        if a.crocoddyl_only:
            res = {"machine": {"cpu": cpu_name(), "cpus": os.cpu_count(), "load_start": load0,
                               "load_end": load_average()},
                   "crocoddyl": crocoddyl_summary(croc)}
            print(json.dumps(res["crocoddyl"], indent=1, default=float))
            Path(a.out).write_text(json.dumps(res, indent=1, default=float), encoding="utf-8")
            print(f"figures written to {a.out}")
            return 0 if croc["warm"]["converged"] else 3
        over = [f"transcription.intervals={a.intervals}"] if a.intervals else []
        if a.robot == "legs":
            over.append(f"robot.urdf={json.dumps(legs_urdf(croc['urdf'], tmp))}")
        problem = ft.load_problem(PROBLEM, overrides=over)
        from flexitraj.model.cache import cached_model
        mass = float(cached_model(problem.robot).total_mass)
        if not a.cache:
            os.environ["FLEXITRAJ_CACHE"] = os.path.join(tmp, "cache")
        fx = run_flexitraj(problem, elastic=not a.no_elastic)
    crocoddyl = crocoddyl_summary(croc)
    refs = fx["refs"]
    flexi = {"robot": ("the same legs (its URDF, torso subtree removed)" if a.robot == "legs"
                       else "talos_reduced, upper body locked"),
             "mass": mass, "problem": str(PROBLEM.relative_to(ROOT)), "overrides": over,
             "horizon": refs["rigid"].duration, "runs": fx["runs"], "metrics": fx["metrics"],
             "figures": {kind: flexitraj_figures(ref, problem) for kind, ref in refs.items()}}
    res = {"machine": {"cpu": cpu_name(), "cpus": os.cpu_count(), "load_start": load0,
                       "load_end": load_average()},
           "crocoddyl": crocoddyl, "flexitraj": flexi, "formulations": FORMULATIONS,
           "ratios": {"solve_first": fx["runs"]["first"]["solve"] / croc["first"]["solve"],
                      "solve_warm": fx["runs"]["warm"]["solve"] / croc["warm"]["solve"],
                      "total_warm": fx["runs"]["warm"]["wall"]
                      / (croc["warm"]["build"] + croc["warm"]["solve"])}}
    print(markdown(res))
    for who, items in FORMULATIONS.items():
        print(f"{who}: " + "; ".join(items))
    print(f"load at the end: {res['machine']['load_end']}")
    Path(a.out).write_text(json.dumps(res, indent=1, default=float), encoding="utf-8")
    print(f"figures written to {a.out}")
    failed = [n for n, r in fx["runs"].items() if "Solve_Succeeded" not in str(r["status"])
              and "Solved" not in str(r["status"])]
    return 3 if failed or not croc["warm"]["converged"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
