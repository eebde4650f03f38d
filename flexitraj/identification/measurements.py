"""What a robot's sensors give, at the control rate: :class:`Measurements`.

Link encoders ``q`` (every non-LR joint), motor encoders ``theta`` (every motor; on an
AR joint the same angle as its link's), the voltages ``u`` (each held from ``t_k`` to
``t_{k+1}``: a zero-order hold) and, optionally, the ground wrench. Encoder noise is
white and Gaussian, of standard deviation ``noise`` [rad], followed by quantization to
steps of ``quantization`` [rad]. Saved as a pickle-free ``.npz``.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from flexitraj.errors import ProblemError

#: the arrays of a measurements file, with their units
ARRAYS = {"t": "s", "q": "rad", "theta": "rad", "u": "V", "wrench": "N, N m"}


@dataclass(frozen=True, eq=False)
class Measurements:
    """Sampled sensor data of one run.

    Attributes
    ----------
    t : (m,) [s]
        Sample instants, ``t_k = k dt``.
    q : (m, n) [rad]
        Link encoders over ``joint_names``.
    theta : (m, nu) [rad]
        Motor encoders over ``motor_names``.
    u : (m, nu) [V]
        The voltage applied from ``t_k`` to ``t_{k+1}`` (zero-order hold).
    wrench : (m, 6) [N, N m] or None
        Ground wrench (force, moment about the ground origin), when measured.
    joint_names, motor_names : tuple of str
    dt : float [s]
    noise, quantization : float [rad]
        Encoder noise (standard deviation) and quantization step (0: none).
    info : dict
        Where the data came from (plant, problem, excitation).
    """

    t: np.ndarray
    q: np.ndarray
    theta: np.ndarray
    u: np.ndarray
    joint_names: tuple
    motor_names: tuple
    dt: float
    wrench: np.ndarray | None = None
    noise: float = 0.0
    quantization: float = 0.0
    info: dict = field(default_factory=dict)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0

    def __repr__(self) -> str:
        return (f"Measurements({len(self.t)} samples of {self.dt * 1e3:.4g} ms, "
                f"{len(self.joint_names)} joints, {len(self.motor_names)} motors, "
                f"noise {self.noise:g} rad, quantization {self.quantization:g} rad"
                f"{', wrench' if self.wrench is not None else ''})")

    def save(self, path) -> Path:
        """Write ``path`` (``.npz``, no pickle), atomically (a temporary file renamed)."""
        import json
        import os
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = dict(t=self.t, q=self.q, theta=self.theta, u=self.u,
                      joint_names=np.array(self.joint_names, dtype=str),
                      motor_names=np.array(self.motor_names, dtype=str),
                      dt=np.float64(self.dt), noise=np.float64(self.noise),
                      quantization=np.float64(self.quantization),
                      info_json=np.array(json.dumps(self.info)))
        if self.wrench is not None:
            arrays["wrench"] = self.wrench
        tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
        os.replace(tmp, path)
        return path


def _frozen(a):
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def from_simulation(sim, *, noise: float = 0.0, quantization: float = 0.0, seed: int = 0,
                    wrench: bool = False, info: dict | None = None) -> Measurements:
    """The sensors of a :class:`~flexitraj.Simulation`: its link and motor angles with
    encoder ``noise`` [rad] (Gaussian, standard deviation) and ``quantization`` [rad]
    (rounding to that step), its voltages and, with ``wrench=True``, its ground wrench
    (exact). ``seed`` seeds the noise."""
    for name, v in (("noise", noise), ("quantization", quantization)):
        if not (np.isfinite(v) and v >= 0):
            raise ProblemError(f"expected a number >= 0 [rad], got {v!r}", field=name)
    rng = np.random.default_rng(seed)

    def encoder(a):
        a = np.array(a, float)
        if noise:
            a = a + noise * rng.standard_normal(a.shape)
        if quantization:
            a = quantization * np.round(a / quantization)
        return a

    q = encoder(sim.q)
    theta = encoder(sim.theta)
    # an AR joint's motor encoder is its link encoder (the same angle in the run)
    idx = {nm: i for i, nm in enumerate(sim.joint_names)}
    for k, nm in enumerate(sim.motor_names):
        if np.array_equal(sim.theta[:, k], sim.q[:, idx[nm]]):
            theta[:, k] = q[:, idx[nm]]
    return Measurements(t=_frozen(sim.t), q=_frozen(q), theta=_frozen(theta), u=_frozen(sim.u),
                        joint_names=tuple(sim.joint_names), motor_names=tuple(sim.motor_names),
                        dt=float(sim.dt), wrench=_frozen(sim.wrench) if wrench else None,
                        noise=float(noise), quantization=float(quantization),
                        info=dict(info or {}, plant=getattr(sim, "plant", "flexitraj")))


def load_measurements(path) -> Measurements:
    """Read a measurements file written by :meth:`Measurements.save` (a run folder's
    ``measurements.npz``, or the folder itself), checked: every error is one
    :class:`~flexitraj.ProblemError` naming the file and the array."""
    import json
    path = Path(path)
    if path.is_dir():
        path = path / "measurements.npz"
    if not path.is_file():
        raise ProblemError("no such measurements file (expected a run folder of "
                           "'flexitraj excite' or its measurements.npz)", file=str(path))
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except Exception as exc:      # not an npz, truncated, pickled objects
        raise ProblemError(f"not a measurements file: {exc}", file=str(path)) from None
    for k in ("t", "q", "theta", "u", "joint_names", "motor_names", "dt"):
        if k not in data:
            raise ProblemError("missing", file=str(path), field=k)
    try:
        info = json.loads(str(data["info_json"])) if "info_json" in data else {}
    except ValueError:
        info = {}
    m = Measurements(t=_frozen(data["t"]), q=_frozen(data["q"]), theta=_frozen(data["theta"]),
                     u=_frozen(data["u"]),
                     joint_names=tuple(str(s) for s in np.atleast_1d(data["joint_names"])),
                     motor_names=tuple(str(s) for s in np.atleast_1d(data["motor_names"])),
                     dt=float(data["dt"]),
                     wrench=_frozen(data["wrench"]) if "wrench" in data else None,
                     noise=float(data.get("noise", 0.0)),
                     quantization=float(data.get("quantization", 0.0)), info=info)
    try:
        check(m)
    except ProblemError as exc:
        raise exc.with_file(str(path)) from None
    return m


def check(m: Measurements, model=None, *, min_samples: int = 50) -> Measurements:
    """``m`` checked (shapes, finite values, a uniform time grid, at least
    ``min_samples`` samples) and, given ``model``, matched to its joints and motors;
    raises a one-line :class:`~flexitraj.ProblemError` naming the array."""
    t = np.asarray(m.t)
    if t.ndim != 1:
        raise ProblemError(f"expected a 1-D array of times, got shape {t.shape}", field="t")
    M = len(t)
    if M < min_samples:
        raise ProblemError(f"too short: {M} samples, at least {min_samples} are needed",
                           field="t")
    n, nu = len(m.joint_names), len(m.motor_names)
    for name, a, cols in (("q", m.q, n), ("theta", m.theta, nu), ("u", m.u, nu),
                          ("wrench", m.wrench, 6)):
        if a is None:
            continue
        a = np.asarray(a)
        if a.shape != (M, cols):
            raise ProblemError(f"expected shape ({M}, {cols}) (samples, "
                               f"{'joints' if name == 'q' else 'motors' if cols == nu and name != 'wrench' else 'components'}), "
                               f"got {a.shape}", field=name)
        bad = ~np.isfinite(a)
        if bad.any():
            k, c = np.argwhere(bad)[0]
            raise ProblemError(f"{int(bad.sum())} values are not finite (the first at "
                               f"t = {t[k]:.6g} s, column {int(c)})", field=name)
    if not np.all(np.isfinite(t)):
        raise ProblemError("not finite", field="t")
    if not (np.isfinite(m.dt) and m.dt > 0):
        raise ProblemError(f"expected a positive sampling period, got {m.dt!r}", field="dt")
    if np.max(np.abs(np.diff(t) - m.dt)) > 1e-6 * m.dt + 1e-12:
        raise ProblemError(f"expected uniform samples every dt = {m.dt:g} s", field="t")
    if model is not None:
        if tuple(m.joint_names) != tuple(model.joint_names):
            raise ProblemError(f"the data's joints {list(m.joint_names)} are not the problem's "
                               f"{list(model.joint_names)}", field="joint_names")
        if tuple(m.motor_names) != tuple(model.motor_names):
            raise ProblemError(f"the data's motors {list(m.motor_names)} are not the problem's "
                               f"{list(model.motor_names)}", field="motor_names")
    return m


def cropped(m: Measurements, start: float = 0.0, stop: float | None = None) -> Measurements:
    """The samples with ``start <= t <= stop`` [s]."""
    stop = m.t[-1] if stop is None else stop
    k = (m.t >= start - 1e-12) & (m.t <= stop + 1e-12)
    return replace(m, t=m.t[k], q=m.q[k], theta=m.theta[k], u=m.u[k],
                   wrench=None if m.wrench is None else m.wrench[k])


def refuse_platform(problem) -> None:
    """Refuse a problem whose platform moves: the excitation, the sensors and the
    identification's models stand on the floor at rest (a moving deck would bias ``C``
    and ``Bxi``). Raises ProblemError naming ``[platform] kind``."""
    if problem.platform.moving or problem.platform.elastic:
        raise ProblemError("identification runs on the floor at rest: set kind = \"fixed\" "
                           "(the springs do not depend on the platform)",
                           file=problem.file or None, table="platform", field="kind")
