"""``excite``: design an excitation, run it on a plant, record the sensors
(:class:`ExcitationRun`), and save or load the run folder."""
from __future__ import annotations

import json
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flexitraj.description.types import Problem
from flexitraj.errors import ProblemError, SolverError
from flexitraj.identification.excitation import Excitation, design, spring_frequencies
from flexitraj.identification.measurements import Measurements, from_simulation, refuse_platform
from flexitraj.model.cache import cached_model

#: the file names of an excitation run folder
MEASUREMENTS_FILE, SUMMARY_FILE = "measurements.npz", "excitation.json"


@dataclass(frozen=True, eq=False)
class ExcitationRun:
    """What :func:`excite` returns.

    Attributes
    ----------
    measurements : Measurements
        The sensors at the control rate (with noise and quantization).
    simulation : Simulation
        The run itself (true states, ZMP).
    excitation : Excitation
        The motion commanded.
    scale : float
        The factor the balanced amplitudes were scaled by to keep the bounds (before each
        motor's cap).
    bound : str
        What limits the amplitude (e.g. "the ZMP").
    status : {"ok", "failed"}
        "failed": the run diverged or its ZMP left the foot.
    message : str
    summary : dict
        The numbers of ``excitation.json`` (peaks, ZMP range, spring frequencies).
    """

    measurements: Measurements
    simulation: object
    excitation: Excitation
    scale: float
    bound: str
    status: str
    message: str
    summary: dict = field(default_factory=dict)

    @property
    def success(self) -> bool:
        return self.status == "ok"

    def save(self, folder, *, force: bool = False) -> Path:
        """Write ``folder`` (``measurements.npz``, ``excitation.json``) atomically: into a
        hidden sibling, then renamed. An existing folder is refused unless ``force``."""
        folder = Path(folder)
        if folder.exists() and not force:
            raise FileExistsError(f"{folder} exists (use --force to replace it)")
        folder.parent.mkdir(parents=True, exist_ok=True)
        tmp = folder.with_name(f".{folder.name}.tmp-{os.getpid()}")
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir()
        self.measurements.save(tmp / MEASUREMENTS_FILE)
        (tmp / SUMMARY_FILE).write_text(json.dumps(self.summary, indent=2) + "\n",
                                        encoding="utf-8")
        if folder.exists():
            old = folder.with_name(f".{folder.name}.old-{os.getpid()}")
            os.replace(folder, old)
            os.replace(tmp, folder)
            shutil.rmtree(old)
        else:
            os.replace(tmp, folder)
        return folder


def excite(problem: Problem, *, plant: str = "flexitraj", duration: float = 4.0,
           band=(0.5, 40.0), amplitude: float = 0.01, max_amplitude: float = 0.1,
           noise: float = 0.0, quantization: float = 0.0, wrench: bool = False,
           seed: int = 0, zmp_margin: float = 0.03) -> ExcitationRun:
    """Excite the springs of ``problem``'s robot and record its sensors.

    A multisine of every motor's reference about the standing posture
    (:func:`~flexitraj.identification.excitation.multisine`), its motors balanced and its
    amplitude scaled on flexitraj's own plant with the problem's nominal robot so that
    the ZMP stays inside the foot (shrunk by ``zmp_margin``) and the joints inside their
    limits (:func:`~flexitraj.identification.excitation.design`), then run on ``plant``
    under the problem's ``[control]`` and sampled at its control rate.

    Parameters
    ----------
    problem : Problem
        Its robot is the true plant.
    plant : {"flexitraj", "mujoco", "mujoco-floor"}
    duration : float
        [s], with the 0.3 s fade-in and fade-out.
    band : (float, float)
        [Hz] the multisine's lowest and highest frequency.
    amplitude, max_amplitude : float
        [rad] the designed peak of every motor's multisine, and the cap of a motor's
        peak when the others leave it room.
    noise, quantization : float
        [rad] encoder noise (standard deviation) and quantization step.
    wrench : bool
        Also record the ground wrench.
    seed : int
        Seeds the phases and the noise.
    zmp_margin : float
        [m] how far inside the foot's edges the ZMP must stay.

    Returns
    -------
    ExcitationRun
        ``status`` "failed" when the run on ``plant`` diverged or its ZMP left the foot.
    """
    wall0 = time.perf_counter()
    refuse_platform(problem)
    from flexitraj.simulation.simulator import simulate
    model = cached_model(problem.robot)
    exc, scale, bound = design(problem, model=model, zmp_margin=zmp_margin, duration=duration,
                               band=band, amplitude=amplitude, max_amplitude=max_amplitude,
                               seed=seed)
    sim = simulate(problem, exc, plant=plant, initial_state="equilibrium")
    out = None if problem.task is None else sim.zmp_exit_time
    status = "ok" if sim.success and out is None else "failed"
    if not sim.success:
        message = f"the excitation failed on the {plant} plant: {sim.message}"
    elif out is not None:
        message = f"the ZMP left the foot at t = {out:.4g} s on the {plant} plant"
    else:
        pk = exc.peaks()
        message = (f"{duration:g} s of excitation on the {plant} plant ({len(sim.t)} samples "
                   f"of {sim.dt * 1e3:g} ms), motor peaks {1e3 * pk.min():.3g}-"
                   f"{1e3 * pk.max():.3g} mrad (bounded by {bound})")
    m = from_simulation(sim, noise=noise, quantization=quantization, seed=seed + 1,
                        wrench=wrench, info={"problem": problem.name,
                                             "problem_sha256": problem.sha256,
                                             "plant": plant})
    f_spring = spring_frequencies(model, exc.q0)
    peaks = exc.peaks()
    summary = {
        "format": "flexitraj-excitation", "format_version": 1, "status": status,
        "message": message, "problem": problem.name, "problem_file": problem.file,
        "problem_sha256": problem.sha256, "overrides": [f"{k}={v}" for k, v in problem.overrides],
        "plant": plant, "duration": duration, "band": list(map(float, band)),
        "period": exc.period, "ramp": exc.ramp, "samples": len(sim.t), "dt": sim.dt,
        "noise": noise, "quantization": quantization, "wrench": bool(wrench), "seed": seed,
        "scale": scale, "bound": bound, "zmp_margin": zmp_margin,
        "motor_peaks": dict(zip(model.motor_names, map(float, peaks))),
        "spring_frequencies": {nm: float(f) for nm, f in zip(model.joint_names, f_spring)
                               if np.isfinite(f)},
        "zmp_min": np.min(sim.zmp, axis=0).tolist() if len(sim.t) else None,
        "zmp_max": np.max(sim.zmp, axis=0).tolist() if len(sim.t) else None,
        "deflection_std": dict(zip(model.joint_names, map(float, np.std(sim.xi, axis=0)))),
        "wall_time": time.perf_counter() - wall0,
    }
    return ExcitationRun(measurements=m, simulation=sim, excitation=exc, scale=scale,
                         bound=bound, status=status, message=message, summary=summary)


def check_run(run: ExcitationRun) -> ExcitationRun:
    """``run``, or a :class:`~flexitraj.SolverError` with its status when it failed."""
    if not run.success:
        raise SolverError(run.message, status="excitation_failed", result=run)
    return run


def read_summary(folder) -> dict:
    """``excitation.json`` of an excitation run folder ({} when absent)."""
    f = Path(folder) / SUMMARY_FILE
    if not f.is_file():
        return {}
    try:
        return json.loads(f.read_text(encoding="utf-8"))
    except ValueError as exc:
        raise ProblemError(f"not valid JSON: {exc}", file=str(f)) from None
