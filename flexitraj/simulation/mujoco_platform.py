"""The prescribed motion of a moving platform in MuJoCo: :class:`PlatformDrive`.

The MJCF's platform body (:mod:`flexitraj.export.mjcf`) hangs from the world on six
joints, each with the armature ``A`` = :data:`flexitraj.export.mjcf.PLATFORM_ARMATURE`.
The drive gives each joint the generalized force::

    qfrc_applied = A (c''(t) + KP (c(t) - qpos) + KV (c'(t) - qvel))

a feedforward of the prescribed acceleration plus a stiff PD (:data:`DRIVE_OMEGA`,
critically damped), ``c(t)`` the coordinates of
:meth:`~flexitraj.model.platform.PlatformMotion.coordinates` (surge, sway, heave [m],
roll, pitch, yaw [rad]). The joint's equation ``(A + M_pp) a + M_pr a_r = qfrc + f_p``
then gives the platform the acceleration ``c''(t)`` up to the robot's reaction ``f_p -
M_pp a - M_pr a_r`` (its weight, its inertial forces: ≲ 1e3 N or N m) over ``A``, and
the PD holds the accumulated error at that level.

The force is set at every evaluation of MuJoCo's dynamics, i.e. at each stage of its
RK4 step (``t``, ``t + h/2`` twice, ``t + h``), by MuJoCo's control callback
(``mjcb_control``, called in ``mj_forward`` after the velocity stage, with ``d.time`` at
the stage's time): the platform then follows its motion at the same stage times at which
flexitraj's own plant reads the platform's base input
(:func:`flexitraj.simulation.closed_loop.base_samples`). The motion's values at the grid
of those times are tabulated once (:meth:`PlatformDrive.targets`).

The callback is global in MuJoCo: :class:`PlatformDrive` is a context manager that
installs it on entry and puts the previous one back on exit, and it acts on its own
``MjData`` only.
"""
from __future__ import annotations

import numpy as np

from flexitraj.model.platform import PlatformMotion
from flexitraj.simulation.mujoco_plant import MujocoPlant, _mujoco

DRIVE_OMEGA = 2 * np.pi * 20.0
"""[rad/s] natural frequency of the drive's PD (critically damped: ``KP = ω²``,
``KV = 2 ω``), well inside RK4's stability at the MuJoCo step (ω h ≈ 0.016 at 125 µs)."""


class PlatformDrive:
    """Drives the platform joints of ``plant`` along ``motion`` (module docstring).

    Parameters
    ----------
    plant : MujocoPlant
        With a moving platform (``plant.moving``).
    motion : PlatformMotion
    timestep : float
        [s] MuJoCo's step ``h``; the motion is tabulated at ``i h / 2``.
    duration : float
        [s] the tabulated span (beyond it, and off the grid, the motion is evaluated).

    Attributes
    ----------
    held : bool
        True: the platform is held still at its pose at ``t = 0`` (``c(0)``, no velocity
        or acceleration), e.g. while the robot settles on the floor; False (the default):
        it follows ``c(t)`` at ``t = d.time``.
    """

    def __init__(self, plant: MujocoPlant, motion: PlatformMotion, *, timestep: float,
                 duration: float):
        if not plant.moving:
            raise ValueError("PlatformDrive: the plant has no moving platform")
        self.mj = _mujoco()
        self.plant, self.motion = plant, motion
        self.d = plant.d
        self.pos, self.vel = plant.platform_pos, plant.platform_vel
        self.armature = np.array(plant.m.dof_armature[self.vel], float)
        self.half = 0.5 * float(timestep)
        n = int(np.ceil(float(duration) / self.half - 1e-9)) + 3
        tt = np.arange(n) * self.half
        self._table = tuple(motion.coordinates(tt, k) for k in range(3))
        self._rest = (motion.coordinates(0.0)[0], np.zeros(6), np.zeros(6))
        self.kp, self.kv = DRIVE_OMEGA ** 2, 2.0 * DRIVE_OMEGA
        self.held = False
        self._previous = None

    def targets(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``c, c', c''`` (6,) each at ``t`` [s]: the tabulated values on the grid of
        half steps, the motion's own elsewhere (``c(0), 0, 0`` while :attr:`held`)."""
        if self.held:
            return self._rest
        i = int(round(t / self.half))
        if 0 <= i < len(self._table[0]) and abs(t - i * self.half) <= 1e-6 * self.half:
            return self._table[0][i], self._table[1][i], self._table[2][i]
        return tuple(self.motion.coordinates(t, k)[0] for k in range(3))

    def __call__(self, m, d) -> None:
        """MuJoCo's control callback: the platform joints' ``qfrc_applied`` at ``d.time``
        (other models' data are left alone)."""
        if d is not self.d:
            return
        c, dc, ddc = self.targets(d.time)
        e = c - d.qpos[self.pos]
        de = dc - d.qvel[self.vel]
        d.qfrc_applied[self.vel] = self.armature * (ddc + self.kp * e + self.kv * de)

    def place(self, t: float = 0.0) -> None:
        """Put the platform joints at their targets at ``t`` [s] (``qpos = c``, ``qvel =
        c'``)."""
        c, dc, _ = self.targets(t)
        self.d.qpos[self.pos] = c
        self.d.qvel[self.vel] = dc

    def error(self) -> tuple[float, float]:
        """The platform body's pose error against
        :meth:`~flexitraj.model.platform.PlatformMotion.pose` at ``d.time``: position
        [m] (of the frame's origin) and orientation [rad] (angle of ``R_target^T R``).
        Needs ``mj_kinematics`` at the current state."""
        R, o = self.plant.support_pose()
        Rt, ot = self.motion.pose(0.0 if self.held else self.d.time)
        dR = Rt[0].T @ R
        # the angle from its sine (the skew part) and cosine: exact near 0 as well
        skew = 0.5 * np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]])
        ang = float(np.arctan2(np.linalg.norm(skew), 0.5 * (np.trace(dR) - 1.0)))
        return float(np.linalg.norm(o - ot[0])), ang

    def velocity_field(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The platform's motion at ``t`` [s] as a rigid velocity in the world: the
        velocity (3,) [m/s] of the world's origin moving with the platform and the angular
        velocity (3,) [rad/s], so that a point ``x`` of the platform moves at ``v + w ×
        x``."""
        R, o = self.motion.pose(t)
        b = self.motion.base(t)[0]
        w = R[0] @ b[0:3]
        v_o = R[0] @ b[3:6]           # the platform origin's velocity
        return v_o - np.cross(w, o[0]), w

    def __enter__(self) -> "PlatformDrive":
        self._previous = self.mj.get_mjcb_control()
        self.mj.set_mjcb_control(self)
        return self

    def __exit__(self, *exc) -> None:
        self.mj.set_mjcb_control(self._previous)
        self._previous = None
