"""Standalone forward-kinematics check of the robot files (NOT a pytest file).

    python tests/fk_check.py [ROBOT_OR_PROBLEM.toml ...]

Default: problems/robots/humanoid25.toml. Implements the binding convention of
DESIGN §1 independently of flexitraj (numpy + tomllib only):

    T_i = T_parent · T_origin_i · Rz(q_i + theta0_i) · Tz(d_i) · Tx(l_i) · Rx(alpha_i),
    T_origin_i = Trans(xyz) · Rz(yaw) · Ry(pitch) · Rx(roll),

joint i rotating about the z axis of T_parent · T_origin_i. It prints the pose at
q = 0 (joint axes, frame origins, named points), checks that every inertia is
physical, and for humanoid25 checks the standing pose, the total mass, the axis
names, and that the half-step end points are reachable with the CoM over the foot.
Exit status 1 if a check fails.
"""
from __future__ import annotations

import sys
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FAILS: list[str] = []


def check(ok: bool, what: str) -> None:
    print(("  ok   " if ok else "  FAIL ") + what)
    if not ok:
        FAILS.append(what)


# --------------------------------------------------------------------------- model
def rot_rpy(r, p, y):
    c, s = np.cos, np.sin
    rz = np.array([[c(y), -s(y), 0], [s(y), c(y), 0], [0, 0, 1]])
    ry = np.array([[c(p), 0, s(p)], [0, 1, 0], [-s(p), 0, c(p)]])
    rx = np.array([[1, 0, 0], [0, c(r), -s(r)], [0, s(r), c(r)]])
    return rz @ ry @ rx


def hom(R=np.eye(3), p=(0.0, 0.0, 0.0)):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def rz(a):
    return hom(rot_rpy(0, 0, a))


def rx(a):
    return hom(rot_rpy(a, 0, 0))


def load(path: Path):
    """Robot dict (joints keyed by name, file order kept) from a robot or problem file."""
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    if isinstance(data.get("robot"), str):
        robot = tomllib.loads((path.parent / data["robot"]).read_text(encoding="utf-8"))["robot"]
        for name, ovr in data.get("joints", {}).items():
            j = next(j for j in robot["joints"] if j["name"] == name)
            j.update({k: v for k, v in ovr.items() if k in ("type", "q_locked")})
    else:
        robot = data["robot"]
    for j in robot["joints"]:
        dh = {"alpha": 0.0, "l": 0.0, "d": 0.0, "theta0": 0.0, **j.get("dh", {})}
        o = j.get("origin", {})
        j["T_origin"] = hom(rot_rpy(*o.get("rpy", [0, 0, 0])), o.get("xyz", [0, 0, 0]))
        j["L"] = hom(p=[0, 0, dh["d"]]) @ hom(p=[dh["l"], 0, 0]) @ rx(dh["alpha"])
        j["theta0"] = dh["theta0"]
        ixx, iyy, izz, ixy, ixz, iyz = j.get("inertia", [0.0] * 6)
        j["I"] = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        j.setdefault("mass", 0.0)
        j.setdefault("com", [0.0, 0.0, 0.0])
    return robot


def fk(robot, q: dict | None = None):
    """World poses at joint angles ``q`` (name -> rad; LR joints use q_locked,
    missing ones 0): ``axis[name]`` = T_parent·T_origin, ``link[name]`` = T_i."""
    q = q or {}
    axis, link = {}, {"ground": np.eye(4)}
    for j in robot["joints"]:                # parents precede children in these files
        qi = j.get("q_locked", 0.0) if j["type"] == "LR" else q.get(j["name"], 0.0)
        A = link[j["parent"]] @ j["T_origin"]
        axis[j["name"]] = A
        link[j["name"]] = A @ rz(qi + j["theta0"]) @ j["L"]
    return axis, link


def points(robot, link):
    return {p["name"]: (link[p["joint"]] @ np.r_[p["xyz"], 1.0])[:3]
            for p in robot.get("points", [])}


def com(robot, link):
    m = sum(j["mass"] for j in robot["joints"])
    c = sum(j["mass"] * (link[j["name"]] @ np.r_[j["com"], 1.0])[:3] for j in robot["joints"])
    return m, c / m


def fmt(v):
    return "(" + ", ".join(f"{x:+.4f}" for x in v) + ")"


# --------------------------------------------------------------------------- report
def report(path: Path):
    robot = load(path)
    print(f"\n== {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}: "
          f"robot {robot['name']!r}, {len(robot['joints'])} joints, q = 0 ==")
    axis, link = fk(robot)
    print(f"{'joint':13s} {'type':4s} {'axis':>6s} {'axis point (world, m)':27s} "
          f"{'frame i origin':27s} {'mass':>7s}")
    for j in robot["joints"]:
        a = axis[j["name"]][:3, 2]
        k = int(np.argmax(np.abs(a)))
        ax = ("+" if a[k] > 0 else "-") + "xyz"[k] if abs(abs(a[k]) - 1) < 1e-9 else "skew"
        print(f"{j['name']:13s} {j['type']:4s} {ax:>6s} {fmt(axis[j['name']][:3, 3]):27s} "
              f"{fmt(link[j['name']][:3, 3]):27s} {j['mass']:7.3f}")
    pts = points(robot, link)
    print("points:")
    for n, p in pts.items():
        print(f"  {n:10s} {fmt(p)}")
    m, c = com(robot, link)
    print(f"total mass {m:.6f} kg, CoM {fmt(c)}")

    print("checks:")
    for j in robot["joints"]:
        if j["mass"] == 0.0:
            check(not np.any(j["I"]), f"{j['name']}: massless link has zero inertia")
            continue
        I = j["I"]
        e = np.linalg.eigvalsh(I)
        ok = np.allclose(I, I.T) and e[0] > 0 and e[0] + e[1] >= e[2] * (1 - 1e-9)
        check(ok, f"{j['name']}: inertia physical (principal {np.round(e, 6).tolist()})")
    if robot["name"] == "humanoid25":
        humanoid_checks(robot, axis, link, pts, m, c)


def humanoid_checks(robot, axis, link, pts, m, c):
    check(abs(m - 70.0) < 1e-9, f"total mass {m:.9f} = 70 kg")
    for j in robot["joints"]:
        want = {"x": 0, "y": 1, "z": 2}[j["name"][-1] if j["name"][-2] == "_" else "y"]
        a = axis[j["name"]][:3, 2]
        check(np.allclose(a, np.eye(3)[want], atol=1e-9),
              f"{j['name']}: world axis {np.round(a, 9).tolist()} = +{'xyz'[want]}")
    check(np.allclose(pts["r_sole"], [0, 0, 0], atol=1e-9), "r_sole at (0, 0, 0)")
    check(np.allclose(pts["l_sole"], [0, 0.2, 0], atol=1e-9), "l_sole at (0, 0.2, 0)")
    check(abs(pts["pelvis"][2] - 0.96) < 0.01, f"pelvis height {pts['pelvis'][2]:.4f} ~ 0.96 m")
    check(abs(pts["head"][2] - 1.7) < 0.02, f"head height {pts['head'][2]:.4f} ~ 1.7 m")
    check(pts["r_hand"][2] < pts["pelvis"][2] and pts["l_hand"][2] < pts["pelvis"][2],
          "arms hang down (hands below the pelvis)")
    foot_n = (pts["l_ankle"] - pts["l_sole"]) / np.linalg.norm(pts["l_ankle"] - pts["l_sole"])
    check(np.allclose(foot_n, [0, 0, 1]), "left foot flat (l_ankle above l_sole)")
    for j in robot["joints"]:
        lo, hi = j["limits"]["q"]
        check(lo <= j.get("q_locked", 0.0) <= hi and lo <= 0.0 <= hi,
              f"{j['name']}: q = 0 within limits [{lo}, {hi}]")
    hat = [n for n in ("r_hip_z", "trunk_x", "neck_x", "r_shoulder_x", "r_elbow",
                       "l_shoulder_x", "l_elbow")]
    mh = sum(next(j for j in robot["joints"] if j["name"] == n)["mass"] for n in hat)
    ch = sum(j["mass"] * (link[j["name"]] @ np.r_[j["com"], 1.0])[:3]
             for j in robot["joints"] if j["name"] in hat) / mh
    print(f"  info HAT mass {mh:.3f} kg (0.678 M = {0.678 * 70:.3f}), HAT CoM "
          f"{(ch[2] - pts['pelvis'][2]) / 0.5184:.3f} of hip->shoulder above the hips "
          f"(Winter 0.626, arms hanging)")
    reach(robot)


# --------------------------------------------------------------------------- IK
MOVING = ["r_ankle_x", "r_ankle_y", "r_knee", "r_hip_y", "r_hip_x",
          "l_hip_x", "l_hip_y", "l_knee", "l_ankle_y", "l_ankle_x"]   # halfstep13's 10


def reach(robot):
    """Static IK over the 10 joints of halfstep13: left sole at A, B and mid swing,
    left foot flat and CoM over the foot centre (static ZMP at 0); (a) stance knee
    held slightly bent at -0.2 rad, pelvis free; (b) pelvis and trunk kept level,
    stance knee free. Levenberg-Marquardt, steps clipped to the joint limits."""
    lim = {j["name"]: j["limits"]["q"] for j in robot["joints"]}

    def residual(q, target, level):
        _, link = fk(robot, q)
        p = points(robot, link)
        _, c = com(robot, link)
        n = (p["l_ankle"] - p["l_sole"]) / np.linalg.norm(p["l_ankle"] - p["l_sole"])
        r = [p["l_sole"] - target, n[:2], c[:2]]
        if level:                            # pelvis frame is world-aligned at q = 0
            r.append(link["r_hip_z"][:3, 2][:2])
        return np.concatenate(r)

    def solve(target, fixed, level):
        names = [n for n in MOVING if n not in fixed]
        lo, hi = (np.array([lim[n][k] for n in names]) for k in (0, 1))
        guess = dict(r_ankle_x=0.13, r_ankle_y=0.3, r_knee=-0.6, r_hip_y=0.3, r_hip_x=-0.13,
                     l_hip_x=0.13, l_hip_y=-np.sign(target[0]) * 0.3, l_knee=0.3,
                     l_ankle_y=0.0, l_ankle_x=-0.13)
        x = np.clip([guess[n] for n in names], lo, hi)
        f = lambda x: residual({**fixed, **dict(zip(names, x))}, target, level)  # noqa: E731
        mu = 1e-3
        for _ in range(500):
            r = f(x)
            Jm = np.column_stack([(f(x + 1e-7 * e) - r) / 1e-7 for e in np.eye(len(x))])
            while mu < 1e8:
                xn = np.clip(x - np.linalg.solve(Jm.T @ Jm + mu * np.eye(len(x)), Jm.T @ r),
                             lo, hi)
                if np.sum(f(xn) ** 2) < np.sum(r ** 2):
                    mu = max(mu / 3, 1e-9)
                    break
                mu *= 4
            if mu >= 1e8 or np.abs(xn - x).max() < 1e-12:
                break
            x = xn
        return {**fixed, **dict(zip(names, x))}, np.abs(f(x)).max()

    for label, fixed, level in (("stance knee -0.2, pelvis free", {"r_knee": -0.2}, False),
                                ("pelvis level, stance knee free", {}, True)):
        for target in ([-0.25, 0.2, 0.0], [0.25, 0.2, 0.0], [0.0, 0.2, 0.04]):
            q, err = solve(np.array(target), fixed, level)
            print(f"  info IK ({label}) to {target}: " +
                  ", ".join(f"{n} {q[n]:+.3f}" for n in MOVING))
            check(err < 1e-6, f"({label}) left sole reaches {target}, foot flat, CoM over "
                              f"the foot centre (residual {err:.1e}, r_knee {q['r_knee']:+.3f})")


if __name__ == "__main__":
    args = [Path(a).resolve() for a in sys.argv[1:]] or [ROOT / "problems/robots/humanoid25.toml"]
    for a in args:
        report(a)
    print(f"\n{len(FAILS)} check(s) failed" if FAILS else "\nall checks passed")
    sys.exit(1 if FAILS else 0)
