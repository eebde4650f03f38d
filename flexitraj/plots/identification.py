"""Figures of an identification: the fitted quantity, measured against predicted, per
elastic joint (:func:`plot_identification`), and the estimates against the problem's
values (:func:`plot_estimates`)."""
from __future__ import annotations

import numpy as np

from flexitraj.plots.base import REF_STYLE, SIM_STYLE, _grid, new_figure


def plot_identification(result, *, window: float | None = 1.0):
    """Measured against predicted, one panel per elastic joint.

    Parameters
    ----------
    result : IdentificationResult
        Its ``fits``: least squares, the spring torque ``C xi + Bxi dxi`` [N m] from the
        measured load against that of the estimates; output error, the link angle [rad]
        measured against simulated.
    window : float, optional
        Show the last ``window`` seconds only (None: all).
    """
    names = [j.joint for j in result.joints]
    fig, axes = _grid(len(names))
    oe = result.method == "output-error"
    for ax, j in zip(axes, result.joints):
        t, y, yhat = result.fits[j.joint]
        keep = slice(None) if window is None else t >= t[-1] - window
        ax.plot(t[keep], y[keep], color="0.25", label="measured", **SIM_STYLE)
        ax.plot(t[keep], yhat[keep], color="C3", label="predicted", **REF_STYLE)
        mark = "" if j.identified else " (not identified)"
        ax.set_title(f"{j.joint}{mark}: C {j.stiffness:.5g}, Bξ {j.damping:.3g}", fontsize=9)
        ax.set_ylabel("q [rad]" if oe else "C ξ + Bξ dξ [N m]", fontsize=8)
    for ax in axes[-min(3, len(axes)):]:
        ax.set_xlabel("t [s]")
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{result.method}: measured and predicted", fontsize=10)
    return fig


def plot_estimates(result):
    """Each elastic joint's identified ``C`` and ``Bxi`` relative to the problem's values,
    with error bars of two standard deviations."""
    fig = new_figure(8.0, 3.6)
    axes = fig.subplots(1, 2)
    names = [j.joint for j in result.joints]
    x = np.arange(len(names))
    for ax, attr, label in ((axes[0], "stiffness", "C / C_problem − 1"),
                            (axes[1], "damping", "Bξ / Bξ_problem − 1")):
        val = np.array([getattr(j, attr) / getattr(j, f"nominal_{attr}") - 1
                        if getattr(j, f"nominal_{attr}") else np.nan for j in result.joints])
        sd = np.array([getattr(j, f"{attr}_std") / getattr(j, f"nominal_{attr}")
                       if getattr(j, f"nominal_{attr}") else np.nan for j in result.joints])
        colors = ["C0" if j.identified else "0.6" for j in result.joints]
        ax.bar(x, 100 * val, yerr=200 * sd, color=colors, capsize=3)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xticks(x, names, rotation=45, ha="right", fontsize=8)
        ax.set_ylabel(f"{label} [%]")
        ax.grid(True, axis="y", alpha=0.35)
    fig.suptitle(f"{result.method}: estimates (grey: not identified; bars ±2σ)", fontsize=10)
    return fig
