"""Write humanoid25.toml: the RECONSTRUCTED 25-joint humanoid of DESIGN §8.

The seed paper's figures (its 25- and 13-DOF humanoids) are not available, so the
geometry and inertia are rebuilt from Winter's anthropometric table for a human of
H = 1.8 m and M = 70 kg.  Run from anywhere::

    python problems/robots/make_humanoid25.py

Method.  Every joint is described by what it looks like in the standing pose
(q = 0): the point its axis passes through, the world axis it rotates about, the
direction of its frame's x axis (the link direction, used with DH ``l``), and the
mass, CoM and inertia of the link it moves, all in world coordinates.  The script
turns that into the binding convention of DESIGN §1,

    T_i = T_parent · T_origin_i · Rz(q_i + theta0_i) · Tz(d_i) · Tx(l_i) · Rx(alpha_i),

by computing ``T_origin_i = T_parent(0)^-1 · [R_axis | p_axis]`` (``xyz``, ``rpy``),
and expresses CoM and inertia in frame i.  ``theta0 = alpha = d = 0`` everywhere.

Sign rule: at q = 0 every joint axis is the POSITIVE world axis named by the
suffix (x forward, y left, z up) and q > 0 is a right-handed rotation of the
segments farther from the root (the right sole) about it.

numpy only.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

# --------------------------------------------------------------------------- body
H, M = 1.8, 70.0                      # height [m], mass [kg]
X, Y, Z = np.eye(3)

ANKLE_H = 0.08                        # sole -> ankle axis (Winter: 0.039 H = 0.070)
L_FOOT = 0.152 * H                    # heel -> toe (box length)
W_FOOT = 0.055 * H                    # foot breadth (box width)
L_SHANK = 0.246 * H                   # ankle -> knee
L_THIGH = 0.245 * H                   # knee -> hip
HIP_W = 0.2                           # hip joint centres (DESIGN §8)
HIP_Z = ANKLE_H + L_SHANK + L_THIGH   # 0.9638
WAIST_DZ = 0.10                       # hip line -> L4/L5 (trunk joints)
L_HIP_SHOULDER = 0.288 * H            # hip -> shoulder (Winter HAT length)
SHOULDER_Z = HIP_Z + L_HIP_SHOULDER   # 1.4822, also C7/T1 (neck joints)
L_TRUNK = L_HIP_SHOULDER - WAIST_DZ   # L4/L5 -> C7/T1
HEAD_Z = 1.70                         # ear canal: Winter head+neck CoM
L_NECK = HEAD_Z - SHOULDER_Z          # C7/T1 -> ear canal
SHOULDER_HALF_W = 0.18                # glenohumeral joints at y = 0.1 -/+ 0.18
L_UPPER_ARM = 0.186 * H
L_FOREARM = 0.146 * H                 # elbow -> wrist
L_HAND = 0.108 * H                    # wrist -> finger tip
MID_Y = HIP_W / 2                     # body mid-plane

# Winter mass fractions; HAT (0.678) = pelvis 0.142 + thorax/abdomen 0.355
# + head/neck 0.081 + 2 x (upper arm 0.028 + forearm/hand 0.022).
MASS = dict(foot=0.0145 * M, shank=0.0465 * M, thigh=0.100 * M, pelvis=0.142 * M,
            trunk=0.355 * M, head=0.081 * M, upper_arm=0.028 * M, forearm=0.022 * M)


def box(m, a, b, c):
    """Inertia about the CoM of a box with edges a, b, c along world x, y, z."""
    return m / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])


def cylinder(m, length, r, axis):
    """Inertia about the CoM of a solid cylinder along world axis 0, 1 or 2."""
    d = np.full(3, m * (3 * r * r + length * length) / 12.0)
    d[axis] = m * r * r / 2.0
    return np.diag(d)


def frame(x, z):
    """Rotation matrix (columns = axes in world) with x axis ``x`` and z axis ``z``."""
    return np.column_stack([x, np.cross(z, x), z])


UP = frame(Z, Y)        # pitch joint, link pointing up   (stance leg, trunk)
DOWN = frame(-Z, Y)     # pitch joint, link pointing down (swing leg, arms)
UP_X = frame(Z, X)      # roll joint, link pointing up
DOWN_X = frame(-Z, X)   # roll joint, link pointing down
YAW = np.eye(3)         # yaw joint, frame aligned with the world

# Stiffness C [N m/rad] and damping Bxi [N m s/rad] of DESIGN §8 for its 13 joints;
# the other 12 get C = 2e4, Bxi = 30 so that any joint can be re-typed AE/LE.
SEED13 = ["sole_z", "sole_x", "sole_y", "r_ankle_x", "r_ankle_y", "r_knee", "r_hip_y",
          "r_hip_x", "l_hip_x", "l_hip_y", "l_knee", "l_ankle_y", "l_ankle_x"]
C13 = 2 * np.array([1e3, 1e4, 1e4, 1e3, 1e3, 1e4, 1e4, 1e4, 1e4, 1e3, 1e3, 1e4, 1e4])
B13 = [10, 100, 100, 10, 10, 30, 30, 30, 30, 10, 10, 30, 30]
STIFF = {n: (float(c), float(b)) for n, c, b in zip(SEED13, C13, B13)}


def J(name, parent, at, R, l=0.0, lim=(-0.5, 0.5), mass=0.0, com=None, inertia=None,
      note=""):
    """One joint in the standing pose: axis through world point ``at`` along R's z.

    For a massless frame with l = 0, ``R`` may be just the axis (X, Y or Z): its x
    axis is then free and :func:`build` picks the one with the simplest ``rpy``.
    """
    return dict(name=name, parent=parent, at=np.array(at, float), R=R, l=l, lim=lim,
                mass=mass, com=None if com is None else np.array(com, float),
                inertia=inertia, note=note)


yl = HIP_W                                   # left leg plane
ysr, ysl = MID_Y - SHOULDER_HALF_W, MID_Y + SHOULDER_HALF_W
m = MASS
JOINTS = [
    # ---- stance (right) foot = root; the three sole joints at the ground origin
    J("sole_z", "ground", [0, 0, 0], Z, lim=(-0.2, 0.2),
      note="elastic sole, yaw; massless frame"),
    J("sole_x", "sole_z", [0, 0, 0], X, lim=(-0.2, 0.2),
      note="elastic sole, roll; massless frame"),
    J("sole_y", "sole_x", [0, 0, 0], UP, l=ANKLE_H, lim=(-0.2, 0.2),
      mass=m["foot"], com=[0, 0, ANKLE_H / 2], inertia=box(m["foot"], L_FOOT, W_FOOT, ANKLE_H),
      note="elastic sole, pitch; moves the right foot (frame at the right ankle)"),
    J("r_ankle_x", "sole_y", [0, 0, ANKLE_H], X, lim=(-0.5, 0.5),
      note="q > 0 tilts the right shank top towards -y; massless frame"),
    J("r_ankle_y", "r_ankle_x", [0, 0, ANKLE_H], UP, l=L_SHANK, lim=(-0.8, 0.6),
      mass=m["shank"], com=[0, 0, ANKLE_H + L_SHANK - 0.433 * L_SHANK],
      inertia=cylinder(m["shank"], L_SHANK, 0.05, 2),
      note="moves the right shank; q > 0 tilts it forward (dorsiflexion)"),
    J("r_knee", "r_ankle_y", [0, 0, ANKLE_H + L_SHANK], UP, l=L_THIGH, lim=(-2.3, 0.0),
      mass=m["thigh"], com=[0, 0, HIP_Z - 0.433 * L_THIGH],
      inertia=cylinder(m["thigh"], L_THIGH, 0.075, 2),
      note="moves the right thigh; FLEXION IS q < 0 (hip goes back over a forward shank)"),
    J("r_hip_y", "r_knee", [0, 0, HIP_Z], Y, lim=(-0.5, 2.0),
      note="q > 0 pitches the pelvis forward = right hip flexion; massless frame"),
    J("r_hip_x", "r_hip_y", [0, 0, HIP_Z], X, lim=(-0.4, 0.8),
      note="q > 0 raises the left hip = right hip abduction; massless frame"),
    J("r_hip_z", "r_hip_x", [0, 0, HIP_Z], YAW, lim=(-0.7, 0.7),
      mass=m["pelvis"], com=[0, MID_Y, HIP_Z + (1 - 0.105) * WAIST_DZ],
      inertia=box(m["pelvis"], 0.20, 0.32, 0.15),
      note="moves the pelvis (frame at the right hip, world-aligned)"),
    # ---- trunk and head
    J("trunk_z", "r_hip_z", [0, MID_Y, HIP_Z + WAIST_DZ], Z, lim=(-0.8, 0.8),
      note="waist (L4/L5) yaw; massless frame"),
    J("trunk_x", "trunk_z", [0, MID_Y, HIP_Z + WAIST_DZ], UP_X, l=L_TRUNK, lim=(-0.4, 0.4),
      mass=m["trunk"], com=[0, MID_Y, SHOULDER_Z - 0.63 * L_TRUNK],
      inertia=box(m["trunk"], 0.22, 0.32, L_TRUNK),
      note="moves the thorax/abdomen; frame at C7/T1; q > 0 leans it towards -y"),
    J("neck_y", "trunk_x", [0, MID_Y, SHOULDER_Z], Y, lim=(-0.6, 0.8),
      note="q > 0 bends the head forward (flexion); massless frame"),
    J("neck_x", "neck_y", [0, MID_Y, SHOULDER_Z], UP_X, l=L_NECK, lim=(-0.6, 0.6),
      mass=m["head"], com=[0, MID_Y, HEAD_Z], inertia=box(m["head"], 0.20, 0.16, 0.25),
      note="moves head+neck; frame at the ear canal (the head point)"),
    # ---- swing (left) leg, from the pelvis down
    J("l_hip_z", "r_hip_z", [0, yl, HIP_Z], Z, lim=(-0.7, 0.7),
      note="left hip yaw; massless frame"),
    J("l_hip_x", "l_hip_z", [0, yl, HIP_Z], X, lim=(-0.4, 0.8),
      note="q > 0 swings the left leg out to +y = abduction; massless frame"),
    J("l_hip_y", "l_hip_x", [0, yl, HIP_Z], DOWN, l=L_THIGH, lim=(-2.0, 0.5),
      mass=m["thigh"], com=[0, yl, HIP_Z - 0.433 * L_THIGH],
      inertia=cylinder(m["thigh"], L_THIGH, 0.075, 2),
      note="moves the left thigh; q < 0 swings it forward (hip flexion)"),
    J("l_knee", "l_hip_y", [0, yl, HIP_Z - L_THIGH], DOWN, l=L_SHANK, lim=(0.0, 2.3),
      mass=m["shank"], com=[0, yl, HIP_Z - L_THIGH - 0.433 * L_SHANK],
      inertia=cylinder(m["shank"], L_SHANK, 0.05, 2),
      note="moves the left shank; FLEXION IS q > 0 (foot goes back)"),
    J("l_ankle_y", "l_knee", [0, yl, ANKLE_H], Y, lim=(-0.6, 0.8),
      note="q > 0 turns the toes down (plantarflexion); massless frame"),
    J("l_ankle_x", "l_ankle_y", [0, yl, ANKLE_H], DOWN_X, l=ANKLE_H, lim=(-0.5, 0.5),
      mass=m["foot"], com=[0, yl, ANKLE_H / 2], inertia=box(m["foot"], L_FOOT, W_FOOT, ANKLE_H),
      note="moves the left foot; frame at the left sole point, its x axis points down"),
    # ---- arms, hanging at q = 0
    J("r_shoulder_y", "trunk_x", [0, ysr, SHOULDER_Z], Y, lim=(-3.0, 1.0),
      note="q < 0 raises the arm forward (flexion); massless frame"),
    J("r_shoulder_x", "r_shoulder_y", [0, ysr, SHOULDER_Z], DOWN_X, l=L_UPPER_ARM,
      lim=(-2.5, 0.2), mass=m["upper_arm"],
      com=[0, ysr, SHOULDER_Z - 0.436 * L_UPPER_ARM],
      inertia=cylinder(m["upper_arm"], L_UPPER_ARM, 0.045, 2),
      note="moves the right upper arm; q < 0 = abduction (out to -y)"),
    J("r_elbow", "r_shoulder_x", [0, ysr, SHOULDER_Z - L_UPPER_ARM], DOWN, l=L_FOREARM,
      lim=(-2.5, 0.0), mass=m["forearm"],
      com=[0, ysr, SHOULDER_Z - L_UPPER_ARM - 0.682 * L_FOREARM],
      inertia=cylinder(m["forearm"], L_FOREARM + L_HAND, 0.035, 2),
      note="moves the right forearm+hand; FLEXION IS q < 0; frame at the wrist"),
    J("l_shoulder_y", "trunk_x", [0, ysl, SHOULDER_Z], Y, lim=(-3.0, 1.0),
      note="q < 0 raises the arm forward (flexion); massless frame"),
    J("l_shoulder_x", "l_shoulder_y", [0, ysl, SHOULDER_Z], DOWN_X, l=L_UPPER_ARM,
      lim=(-0.2, 2.5), mass=m["upper_arm"],
      com=[0, ysl, SHOULDER_Z - 0.436 * L_UPPER_ARM],
      inertia=cylinder(m["upper_arm"], L_UPPER_ARM, 0.045, 2),
      note="moves the left upper arm; q > 0 = abduction (out to +y)"),
    J("l_elbow", "l_shoulder_x", [0, ysl, SHOULDER_Z - L_UPPER_ARM], DOWN, l=L_FOREARM,
      lim=(-2.5, 0.0), mass=m["forearm"],
      com=[0, ysl, SHOULDER_Z - L_UPPER_ARM - 0.682 * L_FOREARM],
      inertia=cylinder(m["forearm"], L_FOREARM + L_HAND, 0.035, 2),
      note="moves the left forearm+hand; FLEXION IS q < 0; frame at the wrist"),
]

# named points: (name, joint, world position at q = 0)
POINTS = [
    ("r_sole", "sole_y", [0, 0, 0]),
    ("r_ankle", "sole_y", [0, 0, ANKLE_H]),
    ("l_sole", "l_ankle_x", [0, yl, 0]),
    ("l_ankle", "l_ankle_x", [0, yl, ANKLE_H]),
    ("pelvis", "r_hip_z", [0, MID_Y, HIP_Z]),
    ("head", "neck_x", [0, MID_Y, HEAD_Z]),
    ("r_hand", "r_elbow", [0, ysr, SHOULDER_Z - L_UPPER_ARM - L_FOREARM - L_HAND / 2]),
    ("l_hand", "l_elbow", [0, ysl, SHOULDER_Z - L_UPPER_ARM - L_FOREARM - L_HAND / 2]),
]


# --------------------------------------------------------------------------- maths
def rpy_of(R):
    """(roll, pitch, yaw) with R = Rz(yaw) Ry(pitch) Rx(roll)."""
    R = np.where(np.abs(R) < 1e-12, 0.0, R)   # no -0.0: keeps atan2 off -pi
    if abs(R[2, 0]) < 1 - 1e-12:
        return (np.arctan2(R[2, 1], R[2, 2]), np.arcsin(-R[2, 0]), np.arctan2(R[1, 0], R[0, 0]))
    if R[2, 0] < 0:                          # pitch = +pi/2, take yaw = 0
        return (np.arctan2(R[0, 1], R[1, 1]), np.pi / 2, 0.0)
    return (np.arctan2(-R[0, 1], R[1, 1]), -np.pi / 2, 0.0)


def rot_rpy(r, p, y):
    c, s = np.cos, np.sin
    rz = np.array([[c(y), -s(y), 0], [s(y), c(y), 0], [0, 0, 1]])
    ry = np.array([[c(p), 0, s(p)], [0, 1, 0], [-s(p), 0, c(p)]])
    rx = np.array([[1, 0, 0], [0, c(r), -s(r)], [0, s(r), c(r)]])
    return rz @ ry @ rx


def hom(R, p):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def build():
    """Joint tables (file order) and points, in the convention of DESIGN §1."""
    frames = {"ground": np.eye(4)}          # link frames T_i at q = 0
    out = []
    for j in map(dict, JOINTS):
        if np.ndim(j["R"]) == 1:             # free x axis: simplest origin rotation
            z = j["R"]
            cands = [frame(x, z) for x in (X, Y, Z, -X, -Y, -Z) if abs(x @ z) < 0.5]
            j["R"] = min(cands, key=lambda R: np.abs(rpy_of(
                (np.linalg.inv(frames[j["parent"]]) @ hom(R, j["at"]))[:3, :3])).sum())
        T_axis = hom(j["R"], j["at"])
        T_origin = np.linalg.inv(frames[j["parent"]]) @ T_axis
        rpy = rpy_of(T_origin[:3, :3])
        assert np.allclose(rot_rpy(*rpy), T_origin[:3, :3], atol=1e-12), j["name"]
        T_i = T_axis @ hom(np.eye(3), [j["l"], 0, 0])
        frames[j["name"]] = T_i
        Ri, pi = T_i[:3, :3], T_i[:3, 3]
        if j["mass"] > 0:
            com = Ri.T @ (j["com"] - pi)
            I = Ri.T @ j["inertia"] @ Ri
            inertia = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]
        else:
            com, inertia = np.zeros(3), [0.0] * 6
        C, Bxi = STIFF.get(j["name"], (2.0e4, 30.0))
        out.append(dict(j, xyz=T_origin[:3, 3], rpy=rpy, com_local=com,
                        inertia6=inertia, C=C, Bxi=Bxi,
                        type="LR" if j["name"].startswith("sole_") else "AR"))
    pts = []
    for name, joint, p in POINTS:
        T = frames[joint]
        pts.append((name, joint, T[:3, :3].T @ (np.array(p, float) - T[:3, 3])))
    return out, pts


# --------------------------------------------------------------------------- TOML
def num(v):
    v = float(v)
    if abs(v) < 1e-12:
        return "0.0"
    s = f"{v:.10g}"
    if abs(float(s) - v) > 1e-13:
        s = repr(v)
    return s if any(ch in s for ch in ".en") else s + ".0"


def vec(vs, digits=None):
    if digits:                               # inertias: 6 significant digits suffice
        vs = [float(f"{v:.{digits}g}") for v in vs]
    return "[" + ", ".join(num(v) for v in vs) + "]"


HEADER = f"""\
# humanoid25 -- the 25-joint humanoid of DESIGN §8.
#
# RECONSTRUCTED: the seed paper's figures (its Fig. 5/6 humanoids) are unavailable.
# Geometry and inertia are rebuilt from Winter's anthropometric table for a human of
# H = 1.8 m and M = 70 kg (segment mass = fraction of M, length = fraction of H, CoM
# from the proximal end as a fraction of the segment length); inertias are those of
# boxes and cylinders of the segments' dimensions. Total mass 70 kg.
# GENERATED by make_humanoid25.py (same folder): edit that script, not this file.
#
# Single support on the right foot, which is the root: the three sole joints sit at
# the ground origin (the elastic foot sole), and the right-leg joints move the
# segments ABOVE them (sole_y the right foot, r_ankle_y the shank, r_knee the thigh,
# r_hip_z the pelvis). Pure intermediate frames are massless (mass 0, inertia 0).
#
# Standing pose q = 0: upright, straight legs, arms hanging; right sole at (0, 0, 0),
# left sole at (0, {HIP_W:g}, 0), hips at height {HIP_Z:.4f} m, head point at {HEAD_Z:g} m.
#
# Sign convention: at q = 0 every joint axis is the POSITIVE world axis named by the
# suffix (x forward, y left, z up); q > 0 is a right-handed rotation, about that axis,
# of the segments farther from the root. Hence
#   r_knee  flexion is q < 0 (limits [-2.3, 0]): a bent stance knee puts the hip back;
#   l_knee  flexion is q > 0 (limits [0, 2.3]);
#   r_ankle_y > 0 tilts the stance shank forward; r_hip_y > 0 pitches the pelvis forward;
#   l_hip_y < 0 swings the left thigh forward; l_ankle_y > 0 turns the left toes down;
#   shoulder_y < 0 raises an arm forward; elbow flexion is q < 0 on both arms.
# Frames: DH l carries each segment's length along the frame's x axis (stance leg and
# trunk: x up; swing leg and arms: x down); theta0 = alpha = d = 0 throughout. The
# left foot frame (l_ankle_x) sits at the left sole point with x pointing DOWN, so the
# swing-foot normal is l_ankle - l_sole (both points are on that link).
#
# Types: all AR except sole_z, sole_x, sole_y (LR at 0); problem files re-type joints.
# Stiffness/damping: DESIGN §8 for its 13 joints, C = 2e4 N m/rad and Bxi = 30 N m s/rad
# for the other 12 (so any joint can be re-typed AE or LE). Limits in rad.
"""


def to_toml(joints, points):
    lines = [HEADER, "[robot]", 'name = "humanoid25"',
             'description = "Reconstructed 25-DOF humanoid (Winter, 1.8 m, 70 kg), '
             'single support on the right foot (DESIGN §8)"',
             "gravity = [0.0, 0.0, -9.81]",
             "motor = { I = 0.0229, B = 0.0328, S = 0.0022 }   # V s^2/rad, V s/rad, V/(N m)",
             ""]
    for j in joints:
        axis = "xyz"[np.argmax(np.abs(j["R"][:, 2]))]
        lines += [f"# {j['name']}: axis +{axis} through {vec(j['at'])} at q = 0; {j['note']}",
                  "[[robot.joints]]",
                  f'name = "{j["name"]}"',
                  f'parent = "{j["parent"]}"',
                  f'type = "{j["type"]}"',
                  f"dh = {{ alpha = 0.0, l = {num(j['l'])}, d = 0.0, theta0 = 0.0 }}",
                  f"origin = {{ xyz = {vec(j['xyz'])}, rpy = {vec(j['rpy'])} }}",
                  f"stiffness = {num(j['C'])}",
                  f"damping = {num(j['Bxi'])}",
                  "q_locked = 0.0",
                  f"limits = {{ q = {vec(j['lim'])} }}",
                  f"mass = {num(j['mass'])}",
                  f"com = {vec(j['com_local'])}",
                  f"inertia = {vec(j['inertia6'], 6)}",
                  ""]
    for name, joint, xyz in points:
        lines += ["[[robot.points]]", f'name = "{name}"', f'joint = "{joint}"',
                  f"xyz = {vec(xyz)}", ""]
    lines += ["[robot.foot]                    # the stance (right) foot on the ground",
              "center = [0.0, 0.0]", "size = [0.30, 0.15]", ""]
    return "\n".join(lines)


def main():
    joints, points = build()
    total = sum(j["mass"] for j in joints)
    assert abs(total - M) < 1e-9, total
    path = Path(__file__).with_name("humanoid25.toml")
    path.write_text(to_toml(joints, points), encoding="utf-8")
    print(f"wrote {path} ({len(joints)} joints, {total:.6g} kg)")


if __name__ == "__main__":
    main()
