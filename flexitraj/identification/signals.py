"""The measured signals made ready for regression: the half-sample shift of the
zero-order-hold input, one zero-phase low-pass filter on every column, numerical
derivatives, the filter's edges cut off and the rows decimated.

* **ZOH shift.** ``u_k`` is held from ``t_k`` to ``t_{k+1}``: as a sampled signal it
  stands for the instant ``t_k + dt/2``. Its value at ``t_k`` is the mean of the held
  input over ``[t_k - dt/2, t_k + dt/2]``, ``(u_{k-1} + u_k) / 2``. Without the shift
  the motor equation sees the voltage half a period late.
* **One filter for every column** (Gautier's practice): a Butterworth low-pass run
  forwards and backwards (:func:`scipy.signal.filtfilt`, no phase lag) on ``q``,
  ``theta``, the shifted ``u`` and the wrench, so that every term of a linear equation
  is filtered alike.
* **Derivatives** of the filtered signals by compact central differences
  (:func:`derivatives`): the second difference and the shifted input are the same
  two-period mean of the motor equation, exact for a zero-order hold.
* The first and last ``edge`` seconds (the filter's start-up) are cut off; the
  regressions take the rows at the filter's Nyquist rate (the residuals of rows closer
  together are correlated, and the standard deviations assume they are not).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexitraj.errors import ProblemError
from flexitraj.identification.measurements import Measurements

#: default cut-off frequency of the zero-phase filter [Hz]: 12 Hz, measured
#: (docs/identification.md: 4 s on MuJoCo, noise 1e-5 rad, eight noise seeds) to give
#: the least-squares damping a smaller error than 20 Hz on halfstep13 (worst joint's RMS
#: 6.0 % against 8.6 %, ls-motor) and halfstep13_soft (4.2 % against 13.3 %): the noise
#: of the twice-differentiated encoders grows with the cut-off faster than the springs'
#: signal (resonances 0.9-15 Hz), and one filter on every column keeps the equation exact
CUTOFF = 12.0
#: order of the Butterworth filter (run twice by filtfilt)
ORDER = 4


def zoh_shift(u: np.ndarray) -> np.ndarray:
    """The zero-order-hold input ``u`` (m, k), held from ``t_k`` to ``t_{k+1}``, at the
    instants ``t_k``: ``(u_{k-1} + u_k) / 2`` (the first row kept)."""
    u = np.asarray(u, float)
    out = u.copy()
    out[1:] = 0.5 * (u[1:] + u[:-1])
    return out


def lowpass(x: np.ndarray, dt: float, cutoff: float = CUTOFF, order: int = ORDER) -> np.ndarray:
    """``x`` (m, ...) filtered along time by a zero-phase Butterworth low-pass of cut-off
    ``cutoff`` [Hz] (:func:`scipy.signal.filtfilt`, odd extension at the ends)."""
    from scipy.signal import butter, filtfilt
    nyquist = 0.5 / dt
    if not 0 < cutoff < nyquist:
        raise ProblemError(f"expected a cut-off between 0 and the Nyquist frequency "
                           f"{nyquist:g} Hz, got {cutoff!r}", field="cutoff")
    b, a = butter(order, cutoff / nyquist)
    return filtfilt(b, a, np.asarray(x, float), axis=0)


def derivatives(x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """First and second derivatives of the samples ``x`` (m, k) by the compact central
    differences ``(x_{k+1} - x_{k-1}) / 2 dt`` and ``(x_{k+1} - 2 x_k + x_{k-1}) / dt²``
    (the end rows copied from their neighbours).

    The compact second difference is the mean of ``ddx`` weighted by the hat function
    of half-width ``dt`` about ``t_k``; the same mean of a zero-order-hold input is
    exactly :func:`zoh_shift`'s ``(u_{k-1} + u_k) / 2``. Differencing twice with the
    first difference (a stencil twice as wide) is not: on the motor equation, where
    ``u`` and ``I ddtheta`` nearly cancel, it left residuals of the order of the spring
    torque at 40 Hz.
    """
    x = np.asarray(x, float)
    d1 = np.gradient(x, dt, axis=0)
    d2 = np.empty_like(x)
    d2[1:-1] = (x[2:] - 2 * x[1:-1] + x[:-2]) / dt ** 2
    d2[0], d2[-1] = d2[1], d2[-2]
    return d1, d2


def encoder_noise(x: np.ndarray) -> float:
    """The standard deviation [rad] of white noise on the samples ``x`` (m, k), from
    their fourth differences (variance ``70 σ²`` for white noise, while those of a
    smooth motion are of the order of its fourth derivative times ``dt⁴``): the median
    over the columns."""
    d4 = np.diff(np.asarray(x, float), 4, axis=0)
    if d4.size == 0:
        return 0.0
    return float(np.median(np.sqrt(np.mean(d4 ** 2, axis=0) / 70.0)))


def noise_gain(dt: float, cutoff: float, order: int = ORDER) -> float:
    """The standard deviation of white noise of unit standard deviation after
    :func:`lowpass` (the square root of its noise bandwidth over Nyquist)."""
    from scipy.signal import butter, freqz
    b, a = butter(order, cutoff / (0.5 / dt))
    _, h = freqz(b, a, worN=4096)
    return float(np.sqrt(np.mean(np.abs(h) ** 4)))


@dataclass(frozen=True, eq=False)
class Signals:
    """Filtered signals and their derivatives, every sample but the cut edges.

    Attributes
    ----------
    t : (r,) [s]
    q, dq, ddq : (r, n) [rad, rad/s, rad/s²] over ``joint_names``
    theta, dtheta, ddtheta : (r, nu) over ``motor_names``
    u : (r, nu) [V] the input, ZOH-shifted (or not) and filtered
    wrench : (r, 6) or None
    noise : float [rad]
        The encoders' noise (given, or :func:`encoder_noise` of the data) after the
        filter (:func:`noise_gain`).
    cutoff : float [Hz]
    decimation : int
        Every ``decimation``-th sample is a row of the regressions.
    shifted : bool
        Whether ``u`` had the half-sample shift.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    ddtheta: np.ndarray
    u: np.ndarray
    wrench: np.ndarray | None
    noise: float
    cutoff: float
    decimation: int
    shifted: bool


def prepare(m: Measurements, *, cutoff: float = CUTOFF, shift: bool = True,
            edge: float | None = None, decimation: int | None = None) -> Signals:
    """:class:`Signals` of the measurements ``m``.

    Parameters
    ----------
    m : Measurements
    cutoff : float
        Cut-off frequency [Hz] of the one zero-phase filter.
    shift : bool
        The ZOH half-sample shift of ``u`` (:func:`zoh_shift`).
    edge : float, optional
        Seconds cut off at both ends (default: ``max(0.1, 3 / cutoff)``).
    decimation : int, optional
        Regress every ``decimation``-th row (default: the filter's Nyquist rate,
        ``floor(1 / (2 cutoff dt))``); the signals keep every row.
    """
    dt = m.dt
    edge = max(0.1, 3.0 / cutoff) if edge is None else float(edge)
    if decimation is None:
        decimation = max(1, int(np.floor(0.5 / (cutoff * dt))))
    u = zoh_shift(m.u) if shift else np.asarray(m.u, float)
    cols = [m.q, m.theta, u] + ([m.wrench] if m.wrench is not None else [])
    widths = [c.shape[1] for c in cols]
    F = lowpass(np.hstack(cols), dt, cutoff)
    parts = np.split(F, np.cumsum(widths)[:-1], axis=1)
    q, theta, uf = parts[:3]
    w = parts[3] if m.wrench is not None else None
    dq, ddq = derivatives(q, dt)
    dth, ddth = derivatives(theta, dt)
    k0 = int(np.ceil(edge / dt))
    rows = np.arange(k0, len(m.t) - k0)
    if rows[::decimation].size < 10:
        raise ProblemError(f"too short: {len(m.t)} samples of {dt:g} s leave "
                           f"{rows[::decimation].size} rows "
                           f"after cutting {edge:g} s at each end", field="t")
    return Signals(t=m.t[rows], q=q[rows], dq=dq[rows], ddq=ddq[rows], theta=theta[rows],
                   dtheta=dth[rows], ddtheta=ddth[rows], u=uf[rows],
                   wrench=None if w is None else w[rows],
                   noise=noise_gain(dt, cutoff) * (m.noise if m.noise > 0 else encoder_noise(
                       np.hstack([m.q, m.theta]))), cutoff=float(cutoff),
                   decimation=int(decimation), shifted=bool(shift))
