"""The MuJoCo model of a problem's robot, as a plant: the MJCF compiled by MuJoCo, the
map between flexitraj's state ``x = (q, dq, theta_AE, dtheta_AE)`` and MuJoCo's ``qpos,
qvel``, and what MuJoCo measures (the wrench on what holds the robot, the floor's contact
forces and centre of pressure, the stance sole's pose and corners, pushes, warnings).

On a moving platform (``problem.platform.moving``) the MJCF has a body ``platform`` on six
joints (:mod:`flexitraj.export.mjcf`); the measurements that flexitraj's own plant makes
relative to the platform are made here in the SUPPORT FRAME: the platform body's frame
(:meth:`MujocoPlant.support_pose`), or the world on a fixed floor, where every
measurement is the world's, computed as before.

:class:`MujocoPlant` holds no control law and no time loop: those are
:func:`flexitraj.simulation.mujoco_loop.simulate_mujoco`'s.
"""
from __future__ import annotations

import numpy as np

from flexitraj.description.types import PLATFORM_AXES, Problem
from flexitraj.model.dynamics import ElasticModel
from flexitraj.export.mjcf import to_mjcf

#: MuJoCo integrators by name.
INTEGRATORS = {"RK4": "mjINT_RK4", "Euler": "mjINT_EULER", "implicit": "mjINT_IMPLICIT",
               "implicitfast": "mjINT_IMPLICITFAST"}


def _mujoco():
    try:
        import mujoco
    except ImportError as exc:     # pragma: no cover - depends on the installation
        raise ImportError("the MuJoCo plants need the mujoco package: "
                          "pip install 'flexitraj[mujoco]'") from exc
    return mujoco


class MujocoPlant:
    """A compiled MuJoCo model of ``problem``'s robot and the map between flexitraj's
    state ``x = (q, dq, theta_AE, dtheta_AE)`` and MuJoCo's ``qpos, qvel``.

    Parameters
    ----------
    problem : Problem
    model : ElasticModel
        flexitraj's model of the same robot (for names and orders only).
    floor : bool
    timestep : float
        [s] MuJoCo's step.
    integrator : {"RK4", "Euler", "implicit", "implicitfast"}
        MuJoCo's integrator (RK4 by default: see :mod:`flexitraj.simulation.mujoco_loop`).

    Attributes
    ----------
    moving : bool
        The problem's platform moves by a prescribed motion (driven by
        :class:`~flexitraj.simulation.mujoco_platform.PlatformDrive`).
    on_platform : bool
        The robot stands on a platform body ``platform`` (a prescribed or an elastic one):
        the measurements are relative to it.
    platform_body : int
        Its body id (-1 on a fixed floor).
    platform_pos, platform_vel : ndarray (6,) of int
        ``qpos`` and ``qvel`` addresses of its joints in
        :data:`~flexitraj.description.types.PLATFORM_AXES` order (empty unless ``moving``:
        an elastic deck's joints are the model's joints ``platform_<axis>``).
    """

    def __init__(self, problem: Problem, model: ElasticModel, *, floor: bool, timestep: float,
                 integrator: str = "RK4"):
        mj = _mujoco()
        self.mj = mj
        self.floor = bool(floor)
        self.xml = to_mjcf(problem, floor=floor, timestep=timestep)
        self.m = mj.MjModel.from_xml_string(self.xml)
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator: expected one of {', '.join(INTEGRATORS)}, "
                             f"got {integrator!r}")
        self.m.opt.integrator = getattr(mj.mjtIntegrator, INTEGRATORS[integrator])
        self.integrator = integrator
        self.d = mj.MjData(self.m)
        m = self.m
        types = dict(zip(model.joint_names, model.types))
        def jid(nm):
            return mj.mj_name2id(m, mj.mjtObj.mjOBJ_JOINT, nm)

        def jadr(nm):
            return int(m.jnt_qposadr[jid(nm)])

        def vadr(nm):
            return int(m.jnt_dofadr[jid(nm)])
        # q_i = sum of qpos over qa[i]; theta_AE_k = qpos[th[k]]
        self.q_pos, self.q_vel = [], []
        self.th_pos, self.th_vel = [], []
        for nm in model.joint_names:
            if types[nm] == "AE":
                self.q_pos.append((jadr(nm + "_theta"), jadr(nm + "_xi")))
                self.q_vel.append((vadr(nm + "_theta"), vadr(nm + "_xi")))
            else:
                self.q_pos.append((jadr(nm),))
                self.q_vel.append((vadr(nm),))
        for nm in model.elastic_motor_names:
            self.th_pos.append(jadr(nm + "_theta"))
            self.th_vel.append(vadr(nm + "_theta"))
        self.model = model
        self.n, self.e = model.n, model.n_theta
        self.act = np.array([mj.mj_name2id(m, mj.mjtObj.mjOBJ_ACTUATOR, nm)
                             for nm in model.motor_names], int)
        if np.any(self.act < 0):
            raise RuntimeError("MJCF without an actuator per motor")
        platform = getattr(problem, "platform", None)
        self.moving = platform is not None and platform.moving
        self.on_platform = self.moving or (platform is not None and platform.elastic)
        self.platform_body = -1
        self.platform_pos = np.zeros(0, int)
        self.platform_vel = np.zeros(0, int)
        if self.on_platform:
            self.platform_body = mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, "platform")
        if self.moving:
            self.platform_pos = np.array([jadr(f"platform_{a}") for a in PLATFORM_AXES], int)
            self.platform_vel = np.array([vadr(f"platform_{a}") for a in PLATFORM_AXES], int)
        # what holds the welded robot: the world, or the platform body
        holder = self.platform_body if self.on_platform and not floor else 0
        self.top_bodies = [b for b in range(1, m.nbody) if m.body_parentid[b] == holder
                           and b != self.platform_body]
        if floor:
            self.sole_body = mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, "stance_sole")
            self.sole_geom = mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, "stance_sole")
            self.floor_geom = mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, "floor")
            self.swing_geom = mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, "swing_sole")
            self.free_pos = jadr("stance_sole")
            self.free_vel = vadr("stance_sole")
            self.sole_size = np.array(m.geom_size[self.sole_geom])
            self.sole_pos = np.array(m.geom_pos[self.sole_geom])
        self._force6 = np.zeros(6)
        names = [j.name for j in problem.robot.joints]
        self.link_sites = np.array([mj.mj_name2id(m, mj.mjtObj.mjOBJ_SITE, nm) for nm in names])
        self.link_parents = tuple(names.index(j.parent) if j.parent in names else -1
                                  for j in problem.robot.joints)

    # -------------------------------------------------------------- state maps
    def set_state(self, x: np.ndarray) -> None:
        """Put flexitraj's state ``x`` (nx,) into ``qpos, qvel`` (free body untouched)."""
        q, dq, th, dth = self.model.split_state(np.asarray(x, float))
        qpos, qvel = self.d.qpos, self.d.qvel
        ia = 0
        for i, (pa, va) in enumerate(zip(self.q_pos, self.q_vel)):
            if len(pa) == 2:                       # AE: theta, xi = q - theta
                qpos[pa[0]], qpos[pa[1]] = th[ia], q[i] - th[ia]
                qvel[va[0]], qvel[va[1]] = dth[ia], dq[i] - dth[ia]
                ia += 1
            else:
                qpos[pa[0]], qvel[va[0]] = q[i], dq[i]

    def get_state(self) -> np.ndarray:
        """flexitraj's state ``x`` (nx,) from ``qpos, qvel``."""
        qpos, qvel = self.d.qpos, self.d.qvel
        q = np.array([sum(qpos[a] for a in pa) for pa in self.q_pos])
        dq = np.array([sum(qvel[a] for a in va) for va in self.q_vel])
        return np.concatenate([q, dq, qpos[self.th_pos], qvel[self.th_vel]])

    # -------------------------------------------------------------- measurements
    def wrench_on_world(self) -> np.ndarray:
        """(6,) force [N] and moment [N m] about the world origin that the robot exerts on
        what holds it: the weld (``cfrc_int`` of the bodies hanging from the world) or,
        on the floor, the contact forces. Needs ``mj_forward`` + ``mj_rnePostConstraint``."""
        d = self.d
        F, M = np.zeros(3), np.zeros(3)
        if not self.floor:
            for b in self.top_bodies:
                c = d.subtree_com[self.m.body_rootid[b]]
                tau, f = d.cfrc_int[b, :3], d.cfrc_int[b, 3:]
                F += f
                M += tau + np.cross(c, f)
            return -np.r_[F, M]
        for i in range(d.ncon):
            f, p = self.contact_force(i)
            F += f
            M += np.cross(p, f)
        return -np.r_[F, M]

    def support_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World orientation ``R`` (3, 3) and origin ``o`` (3,) [m] of the support frame:
        the platform body's (needs ``mj_kinematics``), or the world's (identity, 0) on a
        fixed floor."""
        if not self.on_platform:
            return np.eye(3), np.zeros(3)
        b = self.platform_body
        return np.array(self.d.xmat[b]).reshape(3, 3), np.array(self.d.xpos[b])

    def wrench_on_support(self) -> np.ndarray:
        """(6,) force [N] and moment [N m] that the robot exerts on what holds it (the
        weld, or the floor's contacts), in the support frame about its origin
        (:meth:`support_pose`): relative to the platform, as flexitraj's plant's wrench;
        :meth:`wrench_on_world` itself on a fixed floor. Needs ``mj_forward`` +
        ``mj_rnePostConstraint``."""
        w = self.wrench_on_world()
        if not self.on_platform:
            return w
        R, o = self.support_pose()
        F, M = w[:3], w[3:]
        return np.r_[R.T @ F, R.T @ (M - np.cross(o, F))]

    def to_support(self, p: np.ndarray) -> np.ndarray:
        """World points ``p`` (..., 3) [m] in the support frame (unchanged on a fixed
        floor)."""
        if not self.on_platform:
            return p
        R, o = self.support_pose()
        return (np.asarray(p, float) - o) @ R

    def contact_force(self, i: int):
        """World force (3,) the floor exerts on the sole of contact ``i``, and its point."""
        mj, d = self.mj, self.d
        con = d.contact[i]
        mj.mj_contactForce(self.m, d, i, self._force6)
        frame = np.asarray(con.frame).reshape(3, 3)    # rows: normal, tangents
        f = frame.T @ self._force6[:3]                 # geom1 (floor) on geom2 (sole)
        if con.geom1 != self.floor_geom:               # the pair's order is fixed, but be safe
            f = -f
        return f, np.array(con.pos)

    def cop(self) -> tuple[np.ndarray, float]:
        """CoP (2,) [m] of the stance sole's contacts on the floor and their normal load
        [N], in the support frame (relative to the platform)."""
        d = self.d
        num, fz = np.zeros(2), 0.0
        Rs = self.support_pose()[0] if self.on_platform else None
        for i in range(d.ncon):
            con = d.contact[i]
            if self.sole_geom not in (con.geom1, con.geom2):
                continue
            f, p = self.contact_force(i)
            if Rs is not None:
                f, p = Rs.T @ f, self.to_support(p)
            num += p[:2] * f[2]
            fz += f[2]
        return (num / fz if fz > 0 else np.full(2, np.nan)), fz

    def sole_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) [m] and rotation (3, 3) of the stance sole body in the support
        frame (the world on a fixed floor)."""
        b = self.sole_body
        p, R = np.array(self.d.xpos[b]), np.array(self.d.xmat[b]).reshape(3, 3)
        if not self.on_platform:
            return p, R
        return self.to_support(p), self.support_pose()[0].T @ R

    def sole_corners(self) -> np.ndarray:
        """Positions (4, 3) [m] of the stance sole's bottom corners in the support frame."""
        p, R = self.sole_pose()
        sx, sy, sz = self.sole_size
        loc = np.array([[a * sx, b * sy, -sz] for a in (-1, 1) for b in (-1, 1)]) + self.sole_pos
        return p + loc @ R.T

    def lowest_sole_point(self) -> float:
        """[m] height of the lowest corner of the stance and swing soles above the
        support's plane (the platform's ``z = 0``, or the world's)."""
        z = []
        for g in (self.sole_geom, self.swing_geom):
            if g < 0:
                continue
            p, R = np.array(self.d.geom_xpos[g]), np.array(self.d.geom_xmat[g]).reshape(3, 3)
            h = self.m.geom_size[g]
            loc = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]) * h
            z.append(np.min(self.to_support(p + loc @ R.T)[:, 2]))
        return float(min(z))

    def apply_push(self, push, t0: float, h: float | None) -> None:
        """Set ``xfrc_applied`` for the step ``[t0, t0 + h)``: the push's wrench (force,
        moment about its point, ground frame: the world's, or the platform's) moved to the CoM of the point's body and
        weighted by the fraction of the step it covers (``h=None``: the push at the
        instant ``t0``, for the measurements at a sample)."""
        mj, m, d = self.mj, self.m, self.d
        site = mj.mj_name2id(m, mj.mjtObj.mjOBJ_SITE, push.point)
        if site < 0:
            raise ValueError(f"push: no point or joint frame {push.point!r} in the MJCF")
        body = int(m.site_bodyid[site])
        frac = float(push.active(t0)) if h is None else float(push.coverage(t0, t0 + h))
        if frac <= 0.0:
            d.xfrc_applied[body] = 0.0
            return
        mj.mj_kinematics(m, d)
        mj.mj_comPos(m, d)
        F, M = push.wrench[:3], push.wrench[3:]
        if self.on_platform:     # the push's wrench is in the ground (platform) frame
            R = self.support_pose()[0]
            F, M = R @ F, R @ M
        lever = np.array(d.site_xpos[site]) - np.array(d.xipos[body])
        d.xfrc_applied[body, :3] = frac * F
        d.xfrc_applied[body, 3:] = frac * (M + np.cross(lever, F))

    def warnings(self) -> list[str]:
        """Names of the MuJoCo warnings raised so far."""
        out = []
        for name, w in self.mj.mjtWarning.__members__.items():
            if name != "mjNWARNING" and self.d.warning[int(w)].number > 0:
                out.append(name)
        return out
