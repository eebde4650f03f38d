"""What a control law is: :class:`ControlLaw`, the interface every law implements.

A law is sampled every ``dt`` with zero-order hold. It runs in two forms that must agree:
the symbolic one (:meth:`ControlLaw.expression`), inside the compiled closed-loop step
of :mod:`flexitraj.simulation.closed_loop`, whose per-period data enter as inputs of a
``mapaccum`` (:meth:`ControlLaw.symbols`, :meth:`ControlLaw.inputs`); and the numeric
one (:meth:`ControlLaw.output`), which the MuJoCo plants apply once per period and
flexitraj's plant at its last sample. Its per-period data (:meth:`ControlLaw.data`)
are computed once per run from the reference sampled at the control instants.

Adding a law: one module in this package with one subclass, and its entry in
:data:`flexitraj.control.laws.REGISTRY` (its name also in
:data:`flexitraj.description.types.CONTROL_LAWS`, the names a problem file may give,
and its fields, if any, in ``[control]``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, ClassVar

import casadi as ca
import numpy as np

from flexitraj.control.controller import Controller, motor_state


@dataclass
class LawContext:
    """The symbols of one control instant that a law's expression may use.

    Attributes
    ----------
    model : ElasticModel
        The plant's model.
    x : casadi.MX, (nx,)
        The plant state ``(q, dq, theta_AE, dtheta_AE)`` at the sample.
    theta_ref, dtheta_ref, u_ref : casadi.MX, (nu,)
        The reference at the sample [rad, rad/s, V].
    kp, kv : casadi.MX, (nu,)
        The PD gains [V/rad, V s/rad].
    p : casadi.MX, (np,)
        The plant's parameters (:attr:`flexitraj.ElasticModel.parameters`).
    u_prev : casadi.MX, (nu,) or None
        The input held over the previous period (laws with ``carries_input``).
    zmp : callable or None
        ``zmp(u) -> MX (2,)``: the ZMP [m] measured at the sample under the input ``u``
        held over the previous period (laws with ``measures_zmp``).
    """

    model: Any
    x: Any
    theta_ref: Any
    dtheta_ref: Any
    u_ref: Any
    kp: Any
    kv: Any
    p: Any
    u_prev: Any = None
    zmp: Callable | None = None

    def motor_state(self):
        """``theta, dtheta`` (nu,) over ``motor_names``: what the motor encoders read."""
        return motor_state(self.model, self.x)

    def pd(self, theta_ref=None):
        """The ``pd`` output (seed eqs. 18–19), optionally about another ``theta_ref``."""
        th, dth = self.motor_state()
        return Controller.expression(self.u_ref, self.theta_ref if theta_ref is None
                                     else theta_ref, self.dtheta_ref, th, dth, self.kp, self.kv)


class ControlLaw:
    """A control law of the closed loop (``[control] law``).

    Class attributes
    ----------------
    name : str
        Its name in problem files.
    sensors : str
        What it reads (documentation).
    holds_itself : bool
        The initial state is the static equilibrium under this law (a law affine in
        the state, :meth:`affine`); otherwise under ``pd``, which then also holds the
        robot before ``t = 0`` (and settles it on the floor).
    carries_input : bool
        The compiled step carries the held input from one period to the next (the
        state of the ``mapaccum`` is ``(x, u)``).
    measures_zmp : bool
        The law reads the ZMP at each control instant.
    uses_pd_step : bool
        The compiled closed loop runs the plain ``pd`` step (only :class:`PD`); every
        other law gets a step of its own built from :meth:`expression`.
    """

    name: ClassVar[str] = ""
    sensors: ClassVar[str] = "motor encoders"
    #: the law is the closed loop's plain ``pd`` step (its library and cache key)
    uses_pd_step: ClassVar[bool] = False
    holds_itself: ClassVar[bool] = False
    carries_input: ClassVar[bool] = False
    measures_zmp: ClassVar[bool] = False

    # ------------------------------------------------------------------ per run
    def data(self, problem, reference, model, controller, s, dtheta_ref, t, K):
        """The per-period data of a run (checked: raises ValueError, warns on a small
        sampling margin), or None.

        ``s`` is the reference sampled at the control instants ``t`` (K + 1,) [s],
        ``dtheta_ref`` (K + 1, nu) its motor velocities (0 beyond its end)."""
        return None

    def affine(self, data, model, controller, s, dtheta_ref):
        """``(u0, Kx)`` with ``u = u0 - Kx x`` at ``t_0`` (its static equilibrium start),
        or None (started from the ``pd`` equilibrium)."""
        return None

    def start(self, data, u_prev) -> None:
        """Record the input that held the robot before ``t_0`` (laws with
        ``carries_input``)."""

    # ------------------------------------------------------------------ compiled form
    def symbols(self, model) -> list[tuple[str, ca.MX]]:
        """The law's own inputs of the compiled step, after the ``pd`` step's: name and
        symbol of each (per period or constant)."""
        return []

    def expression(self, ctx: LawContext, extra: dict[str, ca.MX]) -> ca.MX:
        """``u`` (nu,) at the sample, a casadi expression of ``ctx`` and the law's own
        symbols ``extra`` (by name, from :meth:`symbols`)."""
        raise NotImplementedError

    def inputs(self, data, K: int) -> list[np.ndarray]:
        """The numeric values of :meth:`symbols` for ``K`` periods (time first)."""
        return []

    # ------------------------------------------------------------------ numeric form
    def output(self, data, controller, model, k: int, x, s, dtheta_ref, zmp=None) -> np.ndarray:
        """``u`` (nu,) [V] at the control instant ``t_k`` from the plant state ``x``
        (nx,); ``zmp`` (2,) [m] is the ZMP read at ``t_k`` (laws with ``measures_zmp``)."""
        th, dth = motor_state(model, x)
        return controller(s.u[k], s.theta[k], dtheta_ref[k], th, dth)

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"
