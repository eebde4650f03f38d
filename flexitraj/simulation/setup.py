"""What every plant shares to set a closed-loop run up: the control grid and the
reference sampled on it, the plant's model, the initial state, the substeps (from the
closed loop's spectral radius along the reference), the divergence test and the ZMP
outside the foot. Used by flexitraj's own plant
(:mod:`~flexitraj.simulation.simulator`) and the MuJoCo plants
(:mod:`~flexitraj.simulation.mujoco_loop`)."""
from __future__ import annotations

import time

import numpy as np

from flexitraj.analysis.metrics import outside_foot
from flexitraj.common.cache import LRUCache
from flexitraj.description.types import Problem
from flexitraj.model.cache import cached_model
from flexitraj.model.dynamics import ElasticModel, zmp_from_wrench
from flexitraj.reference.trajectory import content_key
from flexitraj.simulation.closed_loop import choose_substeps, equilibrium, spectral_radius

#: Divergence thresholds: ``|angle|`` [rad] and ``|velocity|`` [rad/s] (both plants).
MAX_ANGLE = 10.0
MAX_VELOCITY = 1.0e3


def reference_at(reference, t: np.ndarray):
    """The reference at ``t``; beyond its duration it is held at its end, at rest."""
    T = float(reference.duration)
    s = reference.sample(np.minimum(t, T))
    beyond = t > T + 1e-12
    dtheta = np.array(s.dtheta, dtype=float)
    if np.any(beyond):
        dtheta[beyond] = 0.0
    return s, dtheta


#: references sampled on a control grid (:func:`control_grid`): bounded
SAMPLES = LRUCache(8)


def control_grid(reference, controller, duration, timings: dict):
    """``dt, T, K, t, s, dtheta_ref``: the control period [s], the duration [s], the
    number of periods, the control instants ``t_k = k dt`` (K + 1,) [s] and the
    reference sampled there
    (:func:`reference_at`; its time goes to ``timings["reference"]``).

    A :class:`~flexitraj.reference.trajectory.Reference` is sampled once per control grid: the
    sample (read-only arrays) is kept in :data:`SAMPLES` under the reference's
    content hash (:func:`flexitraj.reference.trajectory.content_key`, under 1 ms), ``dt`` and ``T``."""
    dt = controller.dt
    T = float(reference.duration if duration is None else duration)
    K = int(np.floor(T / dt + 1e-9))
    t = np.arange(K + 1) * dt
    t1 = time.perf_counter()
    content = content_key(reference)
    key = None if content is None else (id(reference), content, float(dt), K)
    hit = None if key is None else SAMPLES.get(key)
    if hit is not None and hit[0] is reference:
        s, dtheta_ref = hit[1]
    else:
        s, dtheta_ref = reference_at(reference, t)
        if key is not None:
            for a in (*vars(s).values(), dtheta_ref):
                if isinstance(a, np.ndarray):
                    a.setflags(write=False)
            SAMPLES[key] = (reference, (s, dtheta_ref))
    timings["reference"] = time.perf_counter() - t1
    return dt, T, K, t, s, dtheta_ref


def zmp_outside(wrench: np.ndarray, t: np.ndarray, foot):
    """``zmp`` (m, 2) [m] of the platform wrenches (m, 6), the first time [s] it is
    outside ``foot`` (or None) and the fraction of the time it is
    (:func:`flexitraj.analysis.metrics.outside_foot`)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        zmp = zmp_from_wrench(wrench)
    out = outside_foot(t[:len(zmp)], zmp, foot)
    return zmp, out["first_exit_time"], out["fraction_outside"]


def starting_state(model, controller, option, sample0, dtheta_ref0, dtheta0, ddtheta0, F0,
                   affine=None, base0=None):
    """``(x0, label)``: the plant state at ``t = 0`` for ``option`` ("equilibrium" under the
    law, or its ``affine`` form, at rest relative to a platform whose base input is
    ``base0`` (12,); "reference"; or a state array), with the motor velocity and
    acceleration offsets ``dtheta0``, ``ddtheta0`` (nu,) added."""
    n, e = model.n, model.n_theta
    if isinstance(option, str):
        if option == "equilibrium":
            x = equilibrium(model, controller, sample0.u[0], sample0.theta[0], dtheta_ref0,
                            F=F0, q_guess=None if model.index_LE.size == 0 else sample0.q[0],
                            affine=affine, base=base0)
            label = "equilibrium"
        elif option == "reference":
            ae = model.motor_is_AE
            x = model.join_state(sample0.q[0], sample0.dq[0], sample0.theta[0][ae],
                                 sample0.dtheta[0][ae])
            label = "reference"
        else:
            raise ValueError(f"initial_state: expected 'equilibrium', 'reference' or a state "
                             f"array, got {option!r}")
    else:
        x = np.array(option, dtype=float).ravel()
        if x.shape != (model.nx,):
            raise ValueError(f"initial_state: expected a state of {model.nx} values "
                             f"(q, dq, theta, dtheta), got shape {np.shape(option)}")
        label = "given"
    x = np.array(x, dtype=float)
    for offset, vec in ((0, dtheta0), (n, ddtheta0)):
        if vec is None:
            continue
        vec = np.asarray(vec, float).ravel()
        if vec.shape != (model.nu,):
            raise ValueError(f"expected {model.nu} values over motor_names, got {vec.shape}")
        ia = 0
        for k, is_ae in enumerate(model.motor_is_AE):
            if is_ae:
                x[2 * n + (0 if offset == 0 else e) + ia] += vec[k]
                ia += 1
            else:
                x[offset + model.index_motor[k]] += vec[k]
    return x, label


def first_bad(x: np.ndarray, model: ElasticModel) -> int | None:
    """The first row of the states ``x`` that :func:`diverged`, or None."""
    idx = np.flatnonzero(diverged(x, model.n, model.n_theta))
    return int(idx[0]) if idx.size else None


def plant_model(problem: Problem, reference, model: ElasticModel | None, push) -> ElasticModel:
    """The plant's model: ``model``, or ``build_model(problem.robot)`` with the push's
    point as its force point (:func:`flexitraj.model.cache.cached_model`: built once per
    robot content, rebound for other stiffness or motor numbers); raises ValueError when it does not fit the push or the
    reference's joints (both plants, :func:`simulate` and
    :func:`flexitraj.simulation.mujoco_loop.simulate_mujoco`)."""
    moving = problem.platform.moving
    if model is None:      # built once per robot content and force point (flexitraj.common.cache)
        model = cached_model(problem.robot, force_point=push.point if push is not None else None,
                             platform=moving)
    elif model.platform != moving:
        raise ValueError("the problem's platform " + ("moves" if moving else "is fixed") +
                         f" but the model was built with platform={model.platform}; use "
                         f"build_model(problem.robot, platform={moving})")
    elif push is not None and model.force_point != push.point:
        raise ValueError(f"the push acts at {push.point!r} but the model was built with "
                         f"force_point={model.force_point!r}; use "
                         f"build_model(problem.robot, force_point={push.point!r})")
    joints = tuple(getattr(reference, "joint_names", model.joint_names))
    motors = tuple(getattr(reference, "motor_names", model.motor_names))
    if joints != tuple(model.joint_names) or motors != tuple(model.motor_names):
        raise ValueError("the reference and the plant have different joints: "
                         f"{joints} / {model.joint_names}")
    return model




def diverged(x: np.ndarray, n: int, e: int) -> np.ndarray:
    """Whether each state row of ``x`` (m, nx) is not finite or beyond :data:`MAX_ANGLE`
    or :data:`MAX_VELOCITY` (``n`` link coordinates, ``e`` AE motor angles)."""
    x = np.atleast_2d(x)
    ang = np.abs(np.concatenate([x[:, :n], x[:, 2 * n:2 * n + e]], axis=1))
    vel = np.abs(np.concatenate([x[:, n:2 * n], x[:, 2 * n + e:]], axis=1))
    return ~np.all(np.isfinite(x), axis=1) | np.any(ang > MAX_ANGLE, axis=1) | \
        np.any(vel > MAX_VELOCITY, axis=1)


def substeps_for(model, dt: float, K: int, x0, s, substeps=None, F0=None, F_samples=None):
    """``(ns, rho)``: the RK4 substeps per control period ``dt`` and the spectral radius
    [1/s] they come from, probed at the start ``x0`` and at up to five points of the
    reference sample ``s`` (K + 1 control instants); ``substeps`` given: that, and NaN."""
    if substeps is not None:
        ns = int(substeps)
        if ns < 1:
            raise ValueError(f"substeps: expected a positive integer, got {substeps!r}")
        return ns, float("nan")
    ae = model.motor_is_AE
    probe = np.unique(np.linspace(0, K, min(K + 1, 5)).round().astype(int))
    xs = [x0] + [model.join_state(s.q[k], s.dq[k], s.theta[k][ae], s.dtheta[k][ae])
                 for k in probe]
    us = [s.u[0]] + [s.u[k] for k in probe]
    F = None if F_samples is None else np.vstack([F0, F_samples[probe]])
    rho = spectral_radius(model, np.array(xs), np.array(us), F)
    return choose_substeps(rho, dt), rho
