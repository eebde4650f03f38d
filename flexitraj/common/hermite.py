"""The cubic Hermite basis on one interval: the one home of its formulas.

A cubic on ``[0, h]`` through ``(y0, d0)`` at 0 and ``(y1, d1)`` at ``h`` is, at
``tau = s h``::

    y(s) = h00(s) y0 + h10(s) h d0 + h01(s) y1 + h11(s) h d1

with ``h00 = 2s³ - 3s² + 1``, ``h10 = s³ - 2s² + s``, ``h01 = -2s³ + 3s²``,
``h11 = s³ - s²``; its integral ``∫_0^{s h} y`` uses ``H00 .. H11`` (the
antiderivatives of the four, times ``h``). The Hermite–Simpson transcription
(:mod:`flexitraj.ocp.transcription`, :mod:`flexitraj.ocp.nlp`), the reference's
motor side (:mod:`flexitraj.reference.trajectory`) and the closed loop's sampling of a
reference all use these functions. They take numpy arrays, floats or casadi
expressions alike.
"""
from __future__ import annotations


def basis(s):
    """``(h00, h10, h01, h11)`` at fraction ``s`` of the interval (dimensionless)."""
    return (2 * s ** 3 - 3 * s ** 2 + 1, s ** 3 - 2 * s ** 2 + s, -2 * s ** 3 + 3 * s ** 2,
            s ** 3 - s ** 2)


def integral_basis(s):
    """``(H00, H10, H01, H11)``: ``∫_0^s`` of each of :func:`basis` (dimensionless; the
    integral over ``[0, s h]`` is ``h (H00 y0 + H10 h d0 + H01 y1 + H11 h d1)``)."""
    return (s ** 4 / 2 - s ** 3 + s, s ** 4 / 4 - 2 * s ** 3 / 3 + s ** 2 / 2,
            -s ** 4 / 2 + s ** 3, s ** 4 / 4 - s ** 3 / 3)


def hermite(y0, d0, y1, d1, h, s):
    """The cubic Hermite interpolant of ``(y0, d0), (y1, d1)`` on ``[0, h]`` at
    fraction ``s``."""
    h00, h10, h01, h11 = basis(s)
    return h00 * y0 + h10 * h * d0 + h01 * y1 + h11 * h * d1


def hermite_integral(y0, d0, y1, d1, h, s):
    """``∫_0^{s h}`` of the cubic Hermite interpolant of ``(y0, d0), (y1, d1)`` on
    ``[0, h]``."""
    H00, H10, H01, H11 = integral_basis(s)
    return h * (H00 * y0 + H10 * h * d0 + H01 * y1 + H11 * h * d1)
