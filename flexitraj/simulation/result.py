"""What a closed-loop simulation returns: :class:`Simulation` (a result object with a
status, after :func:`scipy.integrate.solve_ivp`'s) and the external :class:`Push` it may
be given."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np



@dataclass(frozen=True)
class Push:
    """An external push: the wrench the environment applies to the robot.

    Attributes
    ----------
    point : str
        Named point (``[[robot.points]]``) or joint frame where it acts.
    wrench : ndarray, shape (6,)
        Force [N] and moment [N m], ground frame, moment about the point.
    start, stop : float
        The push is on for ``start <= t < stop`` [s].
    """

    point: str
    wrench: np.ndarray
    start: float
    stop: float

    def __post_init__(self):
        w = np.array(self.wrench, dtype=float).ravel()
        if w.shape != (6,) or not np.all(np.isfinite(w)):
            raise ValueError(f"Push.wrench: expected 6 finite numbers (force, moment), "
                             f"got {self.wrench!r}")
        w.setflags(write=False)
        object.__setattr__(self, "wrench", w)
        if not (np.isfinite(self.start) and np.isfinite(self.stop) and self.stop >= self.start):
            raise ValueError(f"Push: expected finite start <= stop, got {self.start!r}, {self.stop!r}")
        object.__setattr__(self, "start", float(self.start))
        object.__setattr__(self, "stop", float(self.stop))

    def active(self, t) -> np.ndarray:
        """Whether the push is on at times ``t`` (right-continuous)."""
        t = np.asarray(t, float)
        return (t >= self.start) & (t < self.stop)

    def coverage(self, a, b) -> np.ndarray:
        """Fraction of each interval ``[a, b)`` during which the push is on."""
        a, b = np.asarray(a, float), np.asarray(b, float)
        overlap = np.clip(np.minimum(b, self.stop) - np.maximum(a, self.start), 0.0, None)
        return overlap / (b - a)


def frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Simulation:
    """Result of :func:`simulate`; arrays are time-first, one row per control instant.

    Attributes
    ----------
    t : (m,) [s]
        Control instants ``t_k = k dt`` (k = 0..K, or up to the last good sample).
    q, dq : (m, n) [rad, rad/s] over ``joint_names``
    theta, dtheta : (m, nu) [rad, rad/s] motor angles over ``motor_names`` (theta = q on AR)
    xi : (m, n) [rad] deflection (``q - theta`` AE, ``q - q_rest`` LE, 0 AR)
    u : (m, nu) [V] the input applied from ``t_k`` to ``t_{k+1}`` (at the last sample:
        what the controller would output)
    load : (m, n) [N m] load torque ``P = H ddq + h (+ J^T F)`` at ``t_k`` under ``u_k``
    wrench : (m, 6) [N, N m] on the platform (force, moment about the ground origin)
    zmp : (m, 2) [m]
    x : (m, nx) the full plant state ``(q, dq, theta_AE, dtheta_AE)``
    q_ref, theta_ref, dtheta_ref, u_ref, zmp_ref : the reference at the same instants
    success : bool
        False when the simulation diverged (or, on a MuJoCo plant, MuJoCo warned).
    status : {"ok", "diverged", "mujoco_warning"}
    message : str
    t_fail : float or None
        First control instant with a NaN, ``|q| > 10 rad`` or ``|dq| > 1e3 rad/s``.
    zmp_exit_time : float or None
        First instant at which the ZMP is outside ``problem.robot.foot``.
    fraction_outside : float
        Fraction of the time with the ZMP outside the foot (time-weighted, the one
        definition: :func:`flexitraj.analysis.metrics.outside_foot`).
    joint_names, motor_names : tuple of str
    kind : str
        The reference's kind ("rigid" / "elastic").
    dt : float
    substeps : int
        RK4 substeps per control period (MuJoCo steps on the MuJoCo plants).
    spectral_radius : float
        ``rho`` [1/s] of the plant's linearization used to choose ``substeps``
        (NaN when ``substeps`` was given).
    initial_state : str
        "equilibrium", "reference" or "given".
    push : Push or None
    wall_time : float [s]
        Whole :func:`simulate` call; ``timings`` splits it.
    plant : {"flexitraj", "mujoco", "mujoco-floor"}
        The plant that produced the run (:mod:`flexitraj.simulation.mujoco_loop`; floor runs are a
        :class:`~flexitraj.simulation.mujoco_loop.FloorSimulation` with ``cop``, ``foot_tilt``,
        ``foot_slip``, ``liftoff_time``, ``fell``).
    platform_error : (m, 2) [m, rad] or None
        On a MuJoCo plant on a moving platform: the platform body's position and
        orientation errors against the prescribed motion's pose at each sample
        (:meth:`flexitraj.simulation.mujoco_platform.PlatformDrive.error`); None
        elsewhere.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    xi: np.ndarray
    u: np.ndarray
    load: np.ndarray
    wrench: np.ndarray
    zmp: np.ndarray
    x: np.ndarray
    q_ref: np.ndarray
    theta_ref: np.ndarray
    dtheta_ref: np.ndarray
    u_ref: np.ndarray
    zmp_ref: np.ndarray
    success: bool
    status: str
    message: str
    t_fail: float | None
    zmp_exit_time: float | None
    fraction_outside: float
    joint_names: tuple
    motor_names: tuple
    kind: str
    dt: float
    substeps: int
    spectral_radius: float
    initial_state: str
    push: Push | None
    wall_time: float
    timings: dict = field(default_factory=dict)
    plant: str = "flexitraj"
    platform_error: np.ndarray | None = None

    def __repr__(self) -> str:
        return (f"Simulation({self.kind} reference, {self.status}, {len(self.t)} samples, "
                f"t = 0..{self.t[-1] if len(self.t) else float('nan'):.4g} s, "
                f"zmp_exit_time={self.zmp_exit_time}, wall_time={self.wall_time:.3g} s)")




@dataclass
class WalkSimulation:
    """A walk's closed-loop run (:func:`flexitraj.simulation.walking.simulate_walk`), world
    frame (the walk's first root sole at the origin), time-first arrays at the control
    instants.

    Attributes
    ----------
    t : (m,) [s]
    phase : (m,) int
        The reference's phase of each instant (the later one at a switch).
    q, dq : (m, n) [rad, rad/s]; theta, dtheta : (m, nu); xi : (m, n); u : (m, nu) [V]
        The plant's link coordinates, motor angles, deflections and the held input.
    load : (m, n) [N m]
        Load torques.
    zmp : (m, 2) [m]
        The ZMP of both feet's wrench.
    closure_residual : (m,) [m, 1]
        The largest error of the held rows of the second sole in double support (NaN in
        single support).
    feet : {"left" | "right": {"wrench": (m, 6), "cop": (m, 2), "sole": (m, 3),
        "loaded": (m,) bool}}
        Each foot's wrench on the ground (force, moment about its sole point; zero in the
        air), its CoP (NaN unloaded) and its sole point.
    q_ref, theta_ref, u_ref, zmp_ref, feet_ref
        The reference at the same instants (``feet_ref`` as the reference's grid:
        ``wrench``, ``cop``, ``at``, ``loaded``, ``sole``).
    events : list of dict
        Touch-downs (the held rows' velocity just before the impact and their position
        error) and lift-offs (with the new root's place) in time order.
    phases : list of dict
        Per phase: kind, stance, t0, t1, RK4 substeps, held rows.
    success, status, message, t_fail
        As :class:`Simulation`.
    """

    t: np.ndarray
    phase: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    xi: np.ndarray
    u: np.ndarray
    load: np.ndarray
    zmp: np.ndarray
    closure_residual: np.ndarray
    feet: dict
    q_ref: np.ndarray
    theta_ref: np.ndarray
    u_ref: np.ndarray
    zmp_ref: np.ndarray
    feet_ref: dict
    events: list
    phases: list
    success: bool
    status: str
    message: str
    t_fail: float | None
    joint_names: tuple
    motor_names: tuple
    kind: str
    law: str
    dt: float
    substeps: int
    spectral_radius: float
    initial_state: str
    wall_time: float
    plant: str = "flexitraj"
    extra: dict = field(default_factory=dict)
