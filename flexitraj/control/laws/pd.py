"""``pd``: the seed's law (eqs. 18–19), motor encoders only.

``u = u° + Kp (theta° - theta) + Kv (dtheta° - dtheta)``, with ``theta`` the motor angle
of an AE joint and the link angle of an AR joint.
"""
from __future__ import annotations

from flexitraj.control.laws.base import ControlLaw


class PD(ControlLaw):
    """Motor-position PD plus the reference's feed-forward voltage."""

    name = "pd"
    uses_pd_step = True

    def expression(self, ctx, extra):
        return ctx.pd()
