"""Independent reference: a Pinocchio model built directly from ``robot.joints``.

Used by ``tests/model/test_pinocchio.py`` (and ``tests/export/test_urdf.py``). Nothing here uses
flexitraj's kinematics or dynamics code, nor the URDF exporter: the tree is built from
the description's raw data (DH parameters, origins, inertials) with ``pin.SE3`` and
``pin.Inertia`` only, following DESIGN §1::

    T_i = T_parent · T_origin_i · Rz(q_i + theta0_i) · Tz(d_i) · Tx(l_i) · Rx(alpha_i)

Every non-LR joint becomes a ``JointModelRZ`` whose joint frame is
``B_i = T_parent · T_origin_i · Rz(q_i + theta0_i)`` (its placement in the parent joint
frame includes ``Rz(theta0_i)``); the link inertia, given in ``T_i = B_i · L_i``, is
appended to that joint at ``L_i``. An LR joint is folded into its nearest non-LR
ancestor (or into the universe) as the constant placement
``T_origin_i · Rz(q_locked_i + theta0_i) · L_i``.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pinocchio as pin


def _rz(t: float) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    M = np.eye(4)
    M[:2, :2] = [[c, -s], [s, c]]
    return M


def _tz(d: float) -> np.ndarray:
    M = np.eye(4)
    M[2, 3] = d
    return M


def _dh_const(alpha: float, l: float, d: float) -> np.ndarray:
    """Tz(d) · Tx(l) · Rx(alpha), written out independently of flexitraj."""
    Tz = np.eye(4)
    Tz[2, 3] = d
    Tx = np.eye(4)
    Tx[0, 3] = l
    c, s = np.cos(alpha), np.sin(alpha)
    Rx = np.eye(4)
    Rx[1:3, 1:3] = [[c, -s], [s, c]]
    return Tz @ Tx @ Rx


def _se3(M: np.ndarray) -> pin.SE3:
    return pin.SE3(np.array(M[:3, :3]), np.array(M[:3, 3]))


@dataclass
class PinRef:
    """A Pinocchio model of a flexitraj robot and the coordinate maps.

    Attributes
    ----------
    model, data : pin.Model, pin.Data
    joint_names : tuple of str
        flexitraj's ``q`` order (non-LR joints, file order).
    iq : ndarray of int
        ``iq[i]`` is the Pinocchio ``q``/``v`` index of flexitraj coordinate ``i``.
    root_joints : list of int
        Pinocchio joint ids whose parent is the universe.
    """

    model: pin.Model
    data: pin.Data
    joint_names: tuple
    iq: np.ndarray
    root_joints: list

    def to_pin(self, x) -> np.ndarray:
        """A flexitraj-ordered vector (n,) -> Pinocchio order."""
        out = np.zeros(self.model.nv)
        out[self.iq] = np.asarray(x, float)
        return out

    def from_pin(self, x) -> np.ndarray:
        """A Pinocchio-ordered vector (nv,) -> flexitraj order."""
        return np.asarray(x, float)[self.iq]

    def matrix_from_pin(self, M) -> np.ndarray:
        return np.asarray(M)[np.ix_(self.iq, self.iq)]

    # ---------------------------------------------------------------- algorithms
    def mass_matrix(self, q) -> np.ndarray:
        M = np.array(pin.crba(self.model, self.data, self.to_pin(q)))
        M = np.triu(M) + np.triu(M, 1).T          # only the upper triangle is guaranteed
        return self.matrix_from_pin(M)

    def rnea(self, q, dq, ddq) -> np.ndarray:
        return self.from_pin(pin.rnea(self.model, self.data, self.to_pin(q),
                                      self.to_pin(dq), self.to_pin(ddq)))

    def ground_wrench(self, q, dq, ddq) -> np.ndarray:
        """Wrench (F, M about the ground origin, ground frame) that the robot exerts on
        the platform: minus the sum of the forces transmitted by the root joints, plus
        the weight of the links welded to the ground (LR joints next to the root, which
        Pinocchio lumps into the universe and leaves out of ``data.f``)."""
        qp = self.to_pin(q)
        pin.rnea(self.model, self.data, qp, self.to_pin(dq), self.to_pin(ddq))
        pin.forwardKinematics(self.model, self.data, qp)   # rnea leaves data.oMi stale
        f = pin.Force.Zero()
        for jid in self.root_joints:
            f += self.data.oMi[jid].act(self.data.f[jid])
        # the universe "body": static, it needs Y0 · (-g) from the ground
        a0 = pin.Motion(-np.array(self.model.gravity.linear), np.zeros(3))
        f += self.model.inertias[0] * a0
        return -np.concatenate([f.linear, f.angular])

    def aba(self, q, dq, tau, armature) -> np.ndarray:
        self.model.armature = self.to_pin(armature)
        try:
            ddq = pin.aba(self.model, self.data, self.to_pin(q), self.to_pin(dq),
                          self.to_pin(tau))
        finally:
            self.model.armature = np.zeros(self.model.nv)
        return self.from_pin(ddq)


def build(robot) -> PinRef:
    """Build the Pinocchio reference model of a flexitraj ``Robot``.

    Returns
    -------
    PinRef
        The model and the map from flexitraj's ``q`` order to Pinocchio's.
    """
    joints = {j.name: j for j in robot.joints}
    model = pin.Model()
    model.name = robot.name
    model.gravity = pin.Motion(np.array(robot.gravity, float), np.zeros(3))
    # Joints are added depth first (children in file order): Pinocchio's CRBA assumes
    # that every subtree spans a contiguous range of v indices (``nvSubtree``), which
    # the file order of a branched tree (humanoid25: trunk, left leg, then the arms on
    # the trunk) does not give; RNEA and ABA would not notice, CRBA silently would.
    children: dict[str, list[str]] = {"ground": []}
    for j in robot.joints:
        children.setdefault(j.name, [])
    for j in robot.joints:
        children[j.parent].append(j.name)
    # per placed joint: (pinocchio joint id carrying its link, pose of T_i in that joint frame)
    placed: dict[str, tuple[int, np.ndarray]] = {"ground": (0, np.eye(4))}
    root_joints = []

    def place(name: str) -> None:
        j = joints[name]
        pid, M_parent = placed[j.parent]
        L = _dh_const(j.dh.alpha, j.dh.l, j.dh.d)
        slide = getattr(j, "prismatic", False)
        if j.type == "LR":
            jid = pid
            motion = (_rz(j.dh.theta0) @ _tz(j.q_locked) if slide
                      else _rz(j.q_locked + j.dh.theta0))
            M_T = M_parent @ np.asarray(j.origin) @ motion @ L
        else:
            placement = M_parent @ np.asarray(j.origin) @ _rz(j.dh.theta0)
            jm = pin.JointModelPZ() if slide else pin.JointModelRZ()
            jid = model.addJoint(pid, jm, _se3(placement), name)
            if pid == 0:
                root_joints.append(jid)
            M_T = L
        if j.mass > 0.0:
            Y = pin.Inertia(float(j.mass), np.array(j.com, float), np.array(j.inertia, float))
            model.appendBodyToJoint(jid, Y, _se3(M_T))
        placed[name] = (jid, M_T)
        for c in children[name]:
            place(c)

    for c in children["ground"]:
        place(c)
    if len(placed) != len(robot.joints) + 1:
        raise ValueError("the joint tree is not connected to the ground")
    model.armature = np.zeros(model.nv)
    names = tuple(j.name for j in robot.joints if j.type != "LR")
    iq = np.array([model.idx_vs[model.getJointId(nm)] for nm in names], int)
    return PinRef(model=model, data=model.createData(), joint_names=names, iq=iq,
                  root_joints=root_joints)


# --------------------------------------------------------------------------- test robots
from paths import PROBLEMS  # noqa: E402  (tests/ is on sys.path: conftest.py, benchmarks/)
ROBOTS = ("halfstep13", "humanoid25", "humanoid25_AR", "toytree", "randomtree", "slidetree")


def all_ar(robot):
    """``robot`` with every joint re-typed AR (nothing locked, every joint a motor)."""
    return robot.with_joints([replace(j, type="AR") for j in robot.joints])


def load(name: str):
    """One of :data:`ROBOTS`: the 13-DOF half-step humanoid (10 link coordinates), the
    25-joint humanoid file (sole joints LR), the same with all 25 joints AR, the
    branched toy tree, and :func:`random_tree`."""
    import flexitraj as ft

    if name == "halfstep13":
        return ft.load_problem(PROBLEMS / "halfstep13.toml").robot
    if name == "humanoid25":
        return ft.load_robot(PROBLEMS / "robots" / "humanoid25.toml")
    if name == "humanoid25_AR":
        return all_ar(load("humanoid25"))
    if name == "toytree":
        return ft.load_problem(PROBLEMS / "toytree.toml").robot
    if name == "randomtree":
        return random_tree(0)
    if name == "slidetree":
        return random_tree(1, prismatic=("r1", "c1", "c4", "c6"))
    raise KeyError(name)


def _box_inertia(rng, mass):
    a, b, c = rng.uniform(0.03, 0.4, 3)
    d = mass / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    I = Q @ np.diag(d) @ Q.T
    return [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]


def random_tree_toml(seed: int = 0, prismatic=()) -> str:
    """TOML text of a random branched robot that exercises what the reference humanoid
    does not: several root children (one an LR link with mass welded to the ground),
    LR joints mid-chain and at a leaf, a massless moving link, random DH parameters
    (theta0, alpha, d, l), random origin rotations (one at gimbal lock, pitch = pi/2),
    full inertia tensors, every joint type, and a child listed before its parent."""
    rng = np.random.default_rng(seed)
    spec = [  # name, parent, type, mass
        ("w0", "ground", "LR", 1.3),
        ("r1", "ground", "AR", 2.0),
        ("c5", "c4", "AR", 0.0),          # listed before its parent c4
        ("c1", "w0", "AE", 1.1),
        ("c2", "w0", "AR", 0.9),
        ("c3", "c1", "LE", 0.7),
        ("c4", "c1", "LR", 0.8),
        ("c6", "c5", "AE", 0.5),
        ("c7", "r1", "AR", 1.4),
        ("c8", "c7", "LR", 0.3),          # LR leaf
        ("c9", "r1", "AE", 0.6),
    ]
    out = ['[robot]', 'name = "randomtree"', 'gravity = [0.0, 0.0, -9.81]', '']
    for k, (name, parent, jtype, mass) in enumerate(spec):
        alpha, theta0 = map(float, rng.uniform(-np.pi, np.pi, 2))
        l, d = map(float, rng.uniform(-0.3, 0.3, 2))
        xyz = [float(v) for v in rng.uniform(-0.2, 0.2, 3)]
        rpy = [float(v) for v in rng.uniform(-np.pi, np.pi, 3)]
        if k == 4:
            rpy[1] = np.pi / 2
        out += ["[[robot.joints]]", f'name = "{name}"', f'parent = "{parent}"',
                f'type = "{jtype}"'] + (['motion = "prismatic"'] if name in prismatic else []) + [
                f"dh = {{ alpha = {alpha!r}, l = {l!r}, d = {d!r}, theta0 = {theta0!r} }}",
                f"origin = {{ xyz = [{', '.join(map(repr, xyz))}], "
                f"rpy = [{', '.join(map(repr, rpy))}] }}",
                f"stiffness = {float(rng.uniform(100, 1000))!r}",
                f"damping = {float(rng.uniform(0.5, 5))!r}",
                f"q_locked = {float(rng.uniform(-1, 1))!r}",
                f"motor = {{ I = {float(rng.uniform(0.005, 0.03))!r}, "
                f"B = {float(rng.uniform(0.01, 0.05))!r}, S = {float(rng.uniform(0.001, 0.004))!r} }}"]
        if mass > 0:
            com = [float(v) for v in rng.uniform(-0.15, 0.15, 3)]
            out += [f"mass = {mass!r}", f"com = [{', '.join(map(repr, com))}]",
                    f"inertia = [{', '.join(repr(float(v)) for v in _box_inertia(rng, mass))}]"]
        out.append("")
    return "\n".join(out)


def random_tree(seed: int = 0, prismatic=()):
    """Load :func:`random_tree_toml` through flexitraj's validating reader (the joints
    named in ``prismatic`` slide instead of turning: a root, an AE, an LR mid-chain and
    an AE leaf in ``slidetree``)."""
    import tempfile

    import flexitraj as ft

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "randomtree.toml"
        path.write_text(random_tree_toml(seed, prismatic))
        return ft.load_robot(path)
