"""Crocoddyl's biped walk on Talos's legs, solved and sampled at its knots (the half of
``bench_crocoddyl.py`` that runs in an interpreter with crocoddyl; see benchmarks/README.md).

    CROCODDYL_PYTHON benchmarks/crocoddyl_walk.py --out FILE.json [--repeat 5]

Needs crocoddyl, pinocchio and example-robot-data; imports nothing of flexitraj (it runs in
an environment of its own). The problem is Crocoddyl's own ``bipedal_walk_ubound.py``
example, its first gait phase: ``example_robot_data.load("talos_legs")`` with the effort
limits halved, ``SimpleBipedGaitProblem(model, "right_sole_link", "left_sole_link")``
(Euler, piecewise-constant control, forward dynamics), ``createWalkingProblem(x0,
stepLength=0.6, stepHeight=0.1, timeStep=0.03, stepKnots=35, supportKnots=10)`` from the
``half_sitting`` posture at rest, ``SolverBoxFDDP`` with ``th_stop = 1e-7``, the initial
guess ``xs = [x0] * (T + 1)``, ``us = problem.quasiStatic(...)``,
``solve(xs, us, 100, False, 0.1)``.

The first build + solve is the process's first (its modules imported before); the warm figure is the best of
``--repeat`` more (each a new problem and solver: ``SimpleBipedGaitProblem`` remembers
that its first step was taken). The JSON holds the times, the solver's figures and, at
every knot of the solution, its time step, the feet in contact and their wrenches, both
soles' placement and velocity and the centre of mass.
"""
from __future__ import annotations

import argparse
import json
import time
from importlib.metadata import version
from pathlib import Path

import numpy as np

FEET = {"right": "right_sole_link", "left": "left_sole_link"}
WALK = {"stepLength": 0.6, "stepHeight": 0.1, "timeStep": 0.03, "stepKnots": 35,
        "supportKnots": 10}
"""The first gait phase of Crocoddyl's ``examples/bipedal_walk_ubound.py``."""
TH_STOP, MAXITER, REG_INIT = 1.0e-7, 100, 0.1


def build():
    import crocoddyl
    import example_robot_data
    from crocoddyl.utils.biped import SimpleBipedGaitProblem
    robot = example_robot_data.load("talos_legs")
    model = robot.model
    model.effortLimit = model.effortLimit * 0.5      # as the example: halved limits
    q0 = model.referenceConfigurations["half_sitting"].copy()
    x0 = np.concatenate([q0, np.zeros(model.nv)])
    gait = SimpleBipedGaitProblem(model, FEET["right"], FEET["left"])
    problem = gait.createWalkingProblem(x0, WALK["stepLength"], WALK["stepHeight"],
                                        WALK["timeStep"], WALK["stepKnots"],
                                        WALK["supportKnots"])
    solver = crocoddyl.SolverBoxFDDP(problem)
    solver.th_stop = TH_STOP
    xs = [x0] * (problem.T + 1)
    us = problem.quasiStatic([x0] * problem.T)
    return model, x0, problem, solver, xs, us


def run_once():
    t0 = time.perf_counter()
    model, x0, problem, solver, xs, us = build()
    t1 = time.perf_counter()
    converged = solver.solve(xs, us, MAXITER, False, REG_INIT)
    t2 = time.perf_counter()
    figures = {"build": t1 - t0, "solve": t2 - t1, "iterations": int(solver.iter),
               "converged": bool(converged), "stop": float(solver.stop),
               "cost": float(solver.cost), "ffeas": float(solver.ffeas)}
    return figures, (model, x0, problem, solver)


def knots(model, x0, problem, solver) -> dict:
    """The solution at its knots: times, contacts, wrenches, soles, centre of mass."""
    import pinocchio as pin
    xs, us = list(solver.xs), list(solver.us)
    problem.calc(xs, us)
    data = model.createData()
    nq = model.nq
    ids = {s: model.getFrameId(f) for s, f in FEET.items()}
    out = {"t": [], "dt": [], "kind": [], "contacts": [], "com": [],
           **{f"{s}_{k}": [] for s in FEET for k in ("wrench", "pos", "rot", "vel")}}
    t = 0.0
    for k, x in enumerate(xs):
        q, v = x[:nq], x[nq:]
        pin.forwardKinematics(model, data, q, v)
        pin.updateFramePlacements(model, data)
        out["com"].append(pin.centerOfMass(model, data, q).tolist())
        for s, fid in ids.items():
            M = data.oMf[fid]
            vel = pin.getFrameVelocity(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            out[f"{s}_pos"].append(M.translation.tolist())
            out[f"{s}_rot"].append(M.rotation.tolist())
            out[f"{s}_vel"].append(np.concatenate([vel.linear, vel.angular]).tolist())
        active, wrench = [], {s: [0.0] * 6 for s in FEET}
        if k < problem.T:
            m, d = problem.runningModels[k], problem.runningDatas[k]
            dt = float(getattr(m, "dt", 0.0) or 0.0)
            if hasattr(d, "differential"):          # integrated: contact forces
                kind = "integrated"
                cs = d.differential.multibody.contacts.contacts
                names = list(m.differential.contacts.active_set)
                for s, f in FEET.items():
                    if f + "_contact" in names:
                        active.append(s)
                        force = cs[f + "_contact"].f   # on the robot, LOCAL_WORLD_ALIGNED
                        wrench[s] = np.concatenate([force.linear, force.angular]).tolist()
            else:                                     # an impulse: the foot switch
                kind, dt = "impulse", 0.0
                names = list(m.impulses.active_set)
                active = [s for s, f in FEET.items() if f + "_impulse" in names]
        else:
            kind, dt = "terminal", 0.0
        out["t"].append(t)
        out["dt"].append(dt)
        out["kind"].append(kind)
        out["contacts"].append(active)
        for s in FEET:
            out[f"{s}_wrench"].append(wrench[s])
        t += dt
    # where the swing soles are sent: the first step half a step length, then a full one
    data0 = model.createData()
    pin.framesForwardKinematics(model, data0, x0[:nq])
    r0, l0 = (data0.oMf[ids[s]].translation.copy() for s in ("right", "left"))
    out["footsteps"] = {"right": (r0 + [0.5 * WALK["stepLength"], 0, 0]).tolist(),
                        "left": (l0 + [WALK["stepLength"], 0, 0]).tolist()}
    out["start"] = {"right": r0.tolist(), "left": l0.tolist()}
    out["mass"] = float(pin.computeTotalMass(model))
    out["gravity"] = float(np.linalg.norm(model.gravity.linear))
    out["nq"], out["nv"] = int(model.nq), int(model.nv)
    return out


def urdf_path() -> str:
    """The URDF that ``load("talos_legs")`` reads (its legs are the model's)."""
    from example_robot_data.robots_loader import TalosLegsLoader
    return str(Path(TalosLegsLoader().df_path).resolve())


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True)
    p.add_argument("--repeat", type=int, default=5, help="warm runs after the first")
    a = p.parse_args()
    import crocoddyl  # noqa: F401  (imported before the first run is timed)
    import example_robot_data  # noqa: F401
    from crocoddyl.utils import biped  # noqa: F401
    first, sol = run_once()
    warm = []
    for _ in range(max(a.repeat, 1)):
        w, sol = run_once()
        warm.append(w)
    best = min(warm, key=lambda r: r["build"] + r["solve"])
    res = {"versions": {n: version(n) for n in ("crocoddyl", "pin", "example-robot-data")},
           "walk": WALK, "th_stop": TH_STOP, "solver": "SolverBoxFDDP",
           "first": first, "warm": best, "warm_runs": len(warm),
           "T": int(sol[2].T), "urdf": urdf_path(), "knots": knots(*sol)}
    with open(a.out, "w", encoding="utf-8") as fh:
        json.dump(res, fh)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
