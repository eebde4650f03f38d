"""Direct-collocation transcription of second-order (mechanical) trajectories.

The trajectory is ``q(t)`` (n coordinates) with velocity ``v`` and acceleration ``a``.
In the *implicit* (inverse-dynamics) form used by flexitraj, ``q, v, a`` are all
decision variables at the collocation points and the dynamics enter as path
constraints or as expressions of ``(q, v, a)`` (e.g. ``tau = H a + h``).

Schemes
-------
``hermite-simpson`` (separated form)
    points at knots and interval midpoints (2N + 1 points); ``v`` is the cubic
    Hermite polynomial of ``(v, a)`` in each interval, ``a = dv/dt`` the quadratic
    through ``a_k, a_m, a_k1``, and ``q = q_k + ∫ v`` (quartic): the Simpson defect
    makes it land exactly on ``q_k1``, so the interpolants are exact derivatives of
    one another (``dq/dt = v``, ``dv/dt = a``). Defects::

        q_m = q_k + h (13 v_k + 3 v_k1)/32 + h² (11 a_k - 5 a_k1)/192   (q_k + ∫ v to t_m)
        q_k1 - q_k = h/6 (v_k + 4 v_m + v_k1)
        v_m = (v_k + v_k1)/2 + h/8 (a_k - a_k1),   v_k1 - v_k = h/6 (a_k + 4 a_m + a_k1)

    Integrals use Simpson's rule (4th order).
``trapezoidal``
    points at knots (N + 1 points); ``q`` quadratic, ``v`` and ``a`` linear in each
    interval; ``q_k1 - q_k = h/2 (v_k + v_k1)`` and likewise for ``v``. Integrals
    use the trapezoidal rule (2nd order).

:class:`Layout` owns the map between the flat NLP vector and named trajectories.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from flexitraj.common.hermite import hermite as _hermite, hermite_integral as _hermite_integral

SCHEMES = ("hermite-simpson", "trapezoidal")


@dataclass(frozen=True)
class Layout:
    """Named blocks of a flat decision vector.

    Each block is a matrix of shape ``(rows, cols)`` stored column-major (one
    column per collocation point) at ``offset``.
    """

    blocks: tuple[tuple[str, int, int, int], ...]   # name, offset, rows, cols

    @staticmethod
    def of(shapes: dict[str, tuple[int, int]]) -> "Layout":
        out, off = [], 0
        for name, (r, c) in shapes.items():
            out.append((name, off, r, c))
            off += r * c
        return Layout(tuple(out))

    @property
    def size(self) -> int:
        if not self.blocks:
            return 0
        _, off, r, c = self.blocks[-1]
        return off + r * c

    def _block(self, name: str):
        for b in self.blocks:
            if b[0] == name:
                return b
        raise KeyError(name)

    def unpack(self, z) -> dict:
        """Flat vector (numpy or casadi) -> ``{name: (rows, cols) matrix}``."""
        out = {}
        for name, off, r, c in self.blocks:
            if isinstance(z, np.ndarray):
                out[name] = z[off:off + r * c].reshape((c, r)).T
            else:
                out[name] = ca.reshape(z[off:off + r * c], r, c)
        return out

    def pack(self, values: dict, default: float = 0.0) -> np.ndarray:
        """``{name: (rows, cols) array}`` -> flat numpy vector (missing blocks = default)."""
        z = np.full(self.size, default, dtype=float)
        for name, off, r, c in self.blocks:
            if name in values:
                v = np.broadcast_to(np.asarray(values[name], float), (r, c))
                z[off:off + r * c] = v.T.ravel()
        return z


class Collocation:
    """Collocation grid and defects of one scheme over ``[0, duration]``.

    Parameters
    ----------
    scheme : {"hermite-simpson", "trapezoidal"}
    intervals : int
        Number of intervals N.
    duration : float
        T [s].
    knots : ndarray, shape (N + 1,), optional
        Interval boundaries, increasing from 0 to T (default: uniform; see
        :func:`graded_knots`). ``widths`` holds the interval widths; ``h`` is the
        largest of them (the width of every interval on a uniform grid).
    """

    def __init__(self, *, scheme: str, intervals: int, duration: float,
                 knots: np.ndarray | None = None):
        if scheme not in SCHEMES:
            raise ValueError(f"unknown scheme {scheme!r}; expected one of {SCHEMES}")
        if intervals < 1:
            raise ValueError("intervals must be >= 1")
        if not duration > 0:
            raise ValueError("duration must be > 0")
        self.scheme = scheme
        self.N = int(intervals)
        self.T = float(duration)
        if knots is None:
            knots = np.linspace(0.0, self.T, self.N + 1)
        knots = np.array(knots, dtype=float)
        if (knots.shape != (self.N + 1,) or abs(knots[0]) > 1e-12 * self.T
                or abs(knots[-1] - self.T) > 1e-9 * self.T or np.any(np.diff(knots) <= 0)):
            raise ValueError(f"knots must be {self.N + 1} increasing times from 0 to {self.T}")
        knots[0], knots[-1] = 0.0, self.T
        self.knot_times = knots
        """Interval boundaries (N + 1,) [s]."""
        self.widths = np.diff(knots)
        """Interval widths h_k (N,) [s]."""
        self.uniform = bool(np.allclose(self.widths, self.T / self.N, rtol=1e-12, atol=0.0))
        self.h = float(self.widths.max())
        """Largest interval width [s] (every width on a uniform grid)."""
        self.hs = scheme == "hermite-simpson"
        self.n_points = 2 * self.N + 1 if self.hs else self.N + 1
        self.stride = 2 if self.hs else 1
        if self.hs:
            t = np.empty(self.n_points)
            t[0::2] = knots
            t[1::2] = knots[:-1] + self.widths / 2
        else:
            t = knots.copy()
        self.t = t
        self.knots = np.arange(0, self.n_points, self.stride)
        w = np.zeros(self.n_points)
        for k, hk in enumerate(self.widths):
            if self.hs:
                w[2 * k] += hk / 6
                w[2 * k + 1] += 4 * hk / 6
                w[2 * k + 2] += hk / 6
            else:
                w[k] += hk / 2
                w[k + 1] += hk / 2
        self.weights = w
        """Quadrature weights (n_points,) for integrals over [0, T]."""

    @property
    def order(self) -> int:
        """Order of accuracy of the scheme."""
        return 4 if self.hs else 2

    def defects(self, q, v, a):
        """Collocation defects (a casadi column) of ``q, v, a`` (each n × n_points)."""
        n = q.shape[0]
        h = ca.repmat(ca.DM(self.widths).T, n, 1)        # n × N, width of each interval
        h2 = h * h
        out = []
        if self.hs:
            qk, vk, ak = q[:, 0:-1:2], v[:, 0:-1:2], a[:, 0:-1:2]
            qm, vm, am = q[:, 1::2], v[:, 1::2], a[:, 1::2]
            q1, v1, a1 = q[:, 2::2], v[:, 2::2], a[:, 2::2]
            # q_m on the integral of v's Hermite (the interpolant Collocation.sample uses)
            out += [qm - qk - h * (13 * vk + 3 * v1) / 32 - h2 * (11 * ak - 5 * a1) / 192,
                    q1 - qk - h / 6 * (vk + 4 * vm + v1),
                    vm - (vk + v1) / 2 - h / 8 * (ak - a1),
                    v1 - vk - h / 6 * (ak + 4 * am + a1)]
        else:
            out += [q[:, 1:] - q[:, :-1] - h / 2 * (v[:, 1:] + v[:, :-1]),
                    v[:, 1:] - v[:, :-1] - h / 2 * (a[:, 1:] + a[:, :-1])]
        return ca.vertcat(*[ca.vec(d) for d in out])

    def jerk_quadratic(self) -> np.ndarray:
        """``Q`` (n_points × n_points) with ``∫_0^T jerk(t)² dt = a^T Q a`` for one
        coordinate's accelerations ``a`` at the points (jerk of the interpolant)."""
        K = self.n_points
        Q = np.zeros((K, K))
        for k, h in enumerate(self.widths):
            if self.hs:
                i = [2 * k, 2 * k + 1, 2 * k + 2]
                c1 = np.array([-3.0, 4.0, -1.0])
                c2 = np.array([2.0, -4.0, 2.0])
                blk = (np.outer(c1, c1) + np.outer(c1, c2) + np.outer(c2, c1)
                       + 4.0 / 3.0 * np.outer(c2, c2)) / h
            else:
                i = [k, k + 1]
                d = np.array([-1.0, 1.0])
                blk = np.outer(d, d) / h
            Q[np.ix_(i, i)] += blk
        return Q

    def snap_quadratic(self) -> np.ndarray:
        """Hermite–Simpson: ``Q`` (n_points × n_points) with ``∫_0^T snap(t)² dt = a^T Q a``
        (the acceleration is quadratic in each interval: its snap ``2 c2 / h²`` with
        ``c2 = 2 a_k - 4 a_m + 2 a_k1`` is constant there)."""
        if not self.hs:
            raise ValueError("the snap of the trapezoidal scheme's acceleration is zero")
        K = self.n_points
        Q = np.zeros((K, K))
        c2 = np.array([2.0, -4.0, 2.0])
        for k, h in enumerate(self.widths):
            i = [2 * k, 2 * k + 1, 2 * k + 2]
            Q[np.ix_(i, i)] += 4.0 * np.outer(c2, c2) / h ** 3
        return Q

    def crackle_quadratic(self, *, ends: bool = True) -> np.ndarray:
        """Hermite–Simpson: ``Q`` with ``a^T Q a = Σ_k (s_k+1 - s_k)² / ((h_k + h_k+1) / 2)``
        over the interior knots, plus (``ends``) ``s_0² / (h_0 / 2)`` and
        ``s_N-1² / (h_N-1 / 2)`` (from rest into the first and out of the last interval),
        ``s_k`` the constant snap of interval k: ≈ ∫ of the squared derivative of the
        snap, which makes the snap continuous (and, with ``ends``, zero at static ends)
        in the limit. The end terms grow as ``1/h``: they force a boundary layer of the
        snap one or two intervals wide at every grid."""
        if not self.hs:
            raise ValueError("the trapezoidal scheme has no snap")
        K = self.n_points
        Q = np.zeros((K, K))
        c2 = np.array([2.0, -4.0, 2.0])
        for k in range(self.N - 1):
            h0, h1 = self.widths[k], self.widths[k + 1]
            row = np.zeros(K)
            row[2 * k:2 * k + 3] -= 2 * c2 / h0 ** 2
            row[2 * k + 2:2 * k + 5] += 2 * c2 / h1 ** 2
            Q += np.outer(row, row) / ((h0 + h1) / 2)
        # and from rest (snap 0 before t0 and after T) into the first and last intervals
        for k, i in ((0, 0), (self.N - 1, K - 3)) if ends else ():
            h = self.widths[k]
            row = np.zeros(K)
            row[i:i + 3] = 2 * c2 / h ** 2
            Q += np.outer(row, row) / (h / 2)
        return Q

    def penalty_rows(self, *, jerk: float = 0.0, snap: float = 0.0, crackle: float = 0.0,
                     crackle_ends: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """The penalties of :meth:`jerk_quadratic`, :meth:`snap_quadratic` and
        :meth:`crackle_quadratic` (with these weights) as weighted squares:
        ``R`` (m × n_points) and ``w`` (m,) with ``R^T diag(w) R`` equal to their sum, each
        row local to one interval (jerk, snap) or one knot (crackle)."""
        K = self.n_points
        rows, wts = [], []

        def row(idx, coef, weight):
            r = np.zeros(K)
            r[idx] = coef
            rows.append(r)
            wts.append(weight)

        c1 = np.array([-3.0, 4.0, -1.0])
        c2 = np.array([2.0, -4.0, 2.0])
        for k, h in enumerate(self.widths):
            if jerk:
                if self.hs:
                    i = [2 * k, 2 * k + 1, 2 * k + 2]
                    # ∫ jerk² = ((J0 + J1)²/4 + (J1 - J0)²/12) / h, J = h·jerk at the ends
                    row(i, c1 + c2, jerk / h)
                    row(i, c2 / np.sqrt(3.0), jerk / h)
                else:
                    row([k, k + 1], [-1.0, 1.0], jerk / h)
            if snap and self.hs:
                row([2 * k, 2 * k + 1, 2 * k + 2], c2, 4.0 * snap / h ** 3)
        if crackle and self.hs:
            for k in range(self.N - 1):
                h0, h1 = self.widths[k], self.widths[k + 1]
                r = np.zeros(K)
                r[2 * k:2 * k + 3] -= 2 * c2 / h0 ** 2
                r[2 * k + 2:2 * k + 5] += 2 * c2 / h1 ** 2
                rows.append(r)
                wts.append(crackle / ((h0 + h1) / 2))
            for k, i in ((0, 0), (self.N - 1, K - 3)) if crackle_ends else ():
                h = self.widths[k]
                row(list(range(i, i + 3)), 2 * c2 / h ** 2, crackle / (h / 2))
        if not rows:
            return np.zeros((0, K)), np.zeros(0)
        return np.array(rows), np.array(wts)

    # ------------------------------------------------------------- interpolation
    def interval_of(self, t):
        """Interval index k (0..N-1) and local time ``tau = t - t_k`` for times ``t``."""
        t = np.clip(np.asarray(t, float), 0.0, self.T)
        if self.uniform:
            k = np.minimum((t / self.widths[0]).astype(int), self.N - 1)
        else:
            k = np.clip(np.searchsorted(self.knot_times, t, side="right") - 1, 0, self.N - 1)
        return k, t - self.knot_times[k]

    def sample(self, q, v, a, t):
        """Evaluate the scheme's interpolants at times ``t`` (numpy).

        Parameters
        ----------
        q, v, a : ndarray, shape (n, n_points)
        t : float or ndarray, shape (m,)

        Returns
        -------
        q, v, a, jerk : ndarray, shape (m, n) (or (n,) for scalar t)
            ``jerk`` is the derivative of the acceleration interpolant.
        """
        scalar = np.ndim(t) == 0
        k, tau = self.interval_of(np.atleast_1d(t))
        h = self.widths[k][:, None]
        s = self.stride
        i0, i1 = s * k, s * k + s
        qk = q[:, i0].T
        vk, v1 = v[:, i0].T, v[:, i1].T
        ak, a1 = a[:, i0].T, a[:, i1].T
        tt = tau[:, None] / h
        if self.hs:
            am = a[:, i0 + 1].T
            qs = qk + _hermite_integral(vk, ak, v1, a1, h, tt)
            vs = _hermite(vk, ak, v1, a1, h, tt)
            # quadratic through (0, ak), (1/2, am), (1, a1)
            c1 = -3 * ak + 4 * am - a1
            c2 = 2 * ak - 4 * am + 2 * a1
            as_ = ak + c1 * tt + c2 * tt ** 2
            js = (c1 + 2 * c2 * tt) / h
        else:
            qs = qk + vk * (tt * h) + (v1 - vk) * (tt * h) ** 2 / (2 * h)
            vs = vk + (v1 - vk) * tt
            as_ = ak + (a1 - ak) * tt
            js = np.broadcast_to((a1 - ak) / h, as_.shape).copy()
        out = (qs, vs, as_, js)
        return tuple(o[0] for o in out) if scalar else out

    def interior_fractions(self) -> np.ndarray:
        """Fractions of an interval (besides the collocation points) where path
        constraints are also enforced: the quarter points."""
        return np.array([0.25, 0.75]) if self.hs else np.array([0.5])


def minimum_jerk(colloc: "Collocation", q0, q1):
    """Minimum-jerk blend ``q0 -> q1`` (at rest at both ends) at the collocation points.

    Parameters
    ----------
    colloc : Collocation
    q0, q1 : array_like, shape (n,)

    Returns
    -------
    q, v, a : ndarray, shape (n, n_points) [rad, rad/s, rad/s²]
    """
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    q, v, a = _curve(colloc, q1 - q0, np.polynomial.Polynomial([0, 0, 0, 10, -15, 6]))
    return q + q0[:, None], v, a


def rest_blend(colloc: "Collocation", q0, q1, *, via=None):
    """Blend ``q0 -> q1`` at rest at both ends, with zero jerk there too, at the
    collocation points; through ``via`` at mid-time when given.

    The blend is ``q0 + (q1 - q0) b(s)`` with the septic ``b = 35 s⁴ - 84 s⁵ + 70 s⁶
    - 20 s⁷`` (``s = t / T``): velocity, acceleration and jerk vanish at both ends, so
    the guess meets the static-end rows (v = a = jerk = 0) of a half step, which the
    quintic :func:`minimum_jerk` does not (its end jerk is ``60 (q1 - q0) / T³``).
    ``via`` adds ``(via - (q0 + q1) / 2) w(s)`` with ``w = 256 s⁴ (1 - s)⁴``: 1 at
    ``s = 1/2``, zero with its first three derivatives at both ends, so ``q(T/2) =
    via`` and the ends are unchanged.

    Parameters
    ----------
    colloc : Collocation
    q0, q1 : array_like, shape (n,)
    via : array_like, shape (n,), optional
        The posture at ``t = T / 2``.

    Returns
    -------
    q, v, a : ndarray, shape (n, n_points) [rad, rad/s, rad/s²]
    """
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    b = np.polynomial.Polynomial([0, 0, 0, 0, 35, -84, 70, -20])
    q, v, a = _curve(colloc, q1 - q0, b)
    q = q + q0[:, None]
    if via is not None:
        dq, dv, da = mid_bump(colloc, np.asarray(via, float) - 0.5 * (q0 + q1))
        q, v, a = q + dq, v + dv, a + da
    return q, v, a


def mid_bump(colloc: "Collocation", d):
    """``d w(s)`` with ``w = 256 s⁴ (1 - s)⁴`` (``s = t / T``) and its rates at the
    collocation points: ``d`` at mid-time, zero with its first three derivatives at both
    ends (so it moves a C³ motion through a posture at ``T / 2`` and leaves its ends).

    Parameters
    ----------
    colloc : Collocation
    d : array_like, shape (n,)
        The displacement at ``t = T / 2`` [rad].

    Returns
    -------
    q, v, a : ndarray, shape (n, n_points) [rad, rad/s, rad/s²]
    """
    return _curve(colloc, np.asarray(d, float), 256 * np.polynomial.Polynomial([0, 1, -1]) ** 4)


def _curve(colloc, d, c):
    """``d c(t / T)`` (n × points) and its first two time derivatives."""
    T = colloc.T
    s = colloc.t / T
    d = np.asarray(d, float)[:, None]
    return d * c(s), d * c.deriv(1)(s) / T, d * c.deriv(2)(s) / T ** 2


def graded_knots(intervals: int, duration: float, end_refinement: float = 1.0) -> np.ndarray:
    """Knot times (N + 1,) of a grid refined towards both ends.

    ``t = T (s - alpha/(2 pi) sin(2 pi s))`` over uniform ``s``, so the interval
    width varies smoothly as ``1 - alpha cos(2 pi s)``; ``alpha`` is chosen so that
    the middle intervals are ``end_refinement`` times wider than the first and last
    (1 gives the uniform grid).

    Parameters
    ----------
    intervals : int
        N.
    duration : float
        T [s].
    end_refinement : float
        Ratio (1 to 100) of the widest (middle) to the narrowest (end) interval width,
        reached for large N (with 4: 3.4 at N = 8; at N = 2 the grid
        is uniform).
    """
    if not 1.0 <= end_refinement <= 100.0:          # (NaN fails too)
        raise ValueError(f"end_refinement must be in [1, 100], got {end_refinement}")
    alpha = (end_refinement - 1.0) / (end_refinement + 1.0)
    s = np.linspace(0.0, 1.0, int(intervals) + 1)
    return float(duration) * (s - alpha / (2 * np.pi) * np.sin(2 * np.pi * s))


