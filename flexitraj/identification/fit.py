"""``identify``: the springs of a problem's elastic joints from its measurements, by
least squares on the joint or the motor equation
(:mod:`~flexitraj.identification.least_squares`) or by output error
(:mod:`~flexitraj.identification.output_error`)."""
from __future__ import annotations

import time

import numpy as np

from flexitraj.description.types import Problem
from flexitraj.errors import ProblemError
from flexitraj.identification.least_squares import least_squares
from flexitraj.identification.measurements import Measurements, check, refuse_platform
from flexitraj.identification.result import (MAX_DAMPING_RELATIVE_STD, MAX_RELATIVE_STD,
                                             METHODS, IdentificationResult)
from flexitraj.identification.output_error import WINDOW
from flexitraj.identification.signals import CUTOFF, prepare
from flexitraj.model.cache import cached_model


def identify(problem: Problem, data: Measurements, *, method: str = "ls-joint",
             cutoff: float = CUTOFF, shift: bool = True, mass_scale: bool = False,
             model=None, max_iterations: int = 20, window: float | None = WINDOW,
             verbose: bool = False) -> IdentificationResult:
    """Identify the stiffness ``C`` and damping ``Bxi`` of every elastic joint.

    Parameters
    ----------
    problem : Problem
        Its robot is the model (geometry, masses, motor constants ``I, B, S``, rest
        angles); its stiffness and damping are only compared with (``nominal_*``) and,
        for output error, the first guess when no least-squares estimate is better.
    data : Measurements
        Link and motor encoders and voltages at the control rate
        (:func:`flexitraj.identification.excite`, :func:`~flexitraj.identification.measurements.load_measurements`).
    method : {"ls-joint", "ls-motor", "output-error"}
        Least squares on the joint equation (the load from the link encoders' inverse
        dynamics), on the motor equation (from the voltages), or output error (the
        motion simulated from the recorded voltages fitted to the encoders, by
        multiple shooting and Gauss–Newton, started from ``ls-motor``).
    cutoff : float
        Cut-off [Hz] of the zero-phase filter of every column (least squares).
    shift : bool
        The ZOH half-sample shift of the voltages (keep it: without it the motor
        equation's damping is biased).
    mass_scale : bool
        Output error only: also fit one factor on every link mass and inertia.
    model : ElasticModel, optional
        ``build_model(problem.robot)``, to reuse one.
    max_iterations : int
        Gauss–Newton iterations at most (output error).
    window : float, optional
        Output error: the seconds of data fitted, the middle of the run (default
        :data:`~flexitraj.identification.output_error.WINDOW`, 3 s; None: all).
    verbose : bool
        Print the output-error iterations.

    Returns
    -------
    IdentificationResult
        ``status`` "ok", "partial" (a joint's relative standard deviation above
        :data:`~flexitraj.identification.result.MAX_RELATIVE_STD`: not identified) or
        "failed" (output error did not converge).

    Raises
    ------
    ProblemError
        Bad data: wrong shapes, non-finite values, a non-uniform time grid, too short,
        other joints than the problem's, a joint whose spring the data do not move,
        or an unknown method; the message names the array or the joint.
    """
    wall0 = time.perf_counter()
    refuse_platform(problem)
    if method not in METHODS:
        raise ProblemError(f"expected one of {', '.join(METHODS)}, got {method!r}",
                           field="method")
    if window is not None and not (np.isfinite(window) and window > 0):
        raise ProblemError(f"expected a positive number of seconds, got {window!r}",
                           field="window")
    model = model or cached_model(problem.robot)
    if not any(t in ("AE", "LE") for t in model.types):
        raise ProblemError("the robot has no elastic joint (AE or LE) to identify",
                           field="joints")
    check(data, model)
    if abs(data.dt - problem.control.dt) > 1e-9 * problem.control.dt:
        raise ProblemError(f"the data are sampled every {data.dt:g} s, the problem's "
                           f"control period is {problem.control.dt:g} s", field="dt")
    info = {"samples": len(data.t), "duration": data.duration, "noise": data.noise,
            "quantization": data.quantization, "data": dict(data.info)}
    if method == "output-error":
        from flexitraj.identification.output_error import output_error
        s = prepare(data, cutoff=cutoff, shift=shift)
        start, _ = least_squares(model, s, method="ls-motor")
        res = output_error(problem, data, model=model, start=start, mass_scale=mass_scale,
                           max_iterations=max_iterations, window=window, verbose=verbose)
        return IdentificationResult(**{**res, "cutoff": cutoff, "shifted": shift,
                                       "wall_time": time.perf_counter() - wall0,
                                       "info": info})
    if mass_scale:
        raise ProblemError("a mass scale is fitted by output error only", field="mass_scale")
    s = prepare(data, cutoff=cutoff, shift=shift)
    joints, fits = least_squares(model, s, method=method)
    missing = [j.joint for j in joints if not j.identified]
    status = "partial" if missing else "ok"
    message = (f"{len(joints) - len(missing)} of {len(joints)} elastic joints identified "
               f"from {joints[0].rows} rows ({len(data.t)} samples, filter {cutoff:g} Hz, "
               f"rows every {s.decimation} samples)")
    if missing:
        message += (f"; not identified (C's relative std above {MAX_RELATIVE_STD:.0%}, Bxi's "
                    f"above {MAX_DAMPING_RELATIVE_STD:.0%}, a value <= 0, or the deflection "
                    "within ten times its noise): "
                    f"{', '.join(missing)}")
    return IdentificationResult(method=method, status=status, message=message,
                                joints=tuple(joints), fits=fits, cutoff=float(cutoff),
                                shifted=bool(shift), wall_time=time.perf_counter() - wall0,
                                info=info)
