"""The control laws, one class per module, and their registry.

* ``pd``: :class:`~flexitraj.control.laws.pd.PD` (motor encoders);
* ``pd+torque``: :class:`~flexitraj.control.laws.pd_torque.PDTorque` (motor encoders,
  spring torque);
* ``tvlqr``: :class:`~flexitraj.control.laws.tvlqr.TVLQRLaw` (the full state);
* ``pd+zmp``: :class:`~flexitraj.control.laws.pd_zmp.PDZMP` (motor encoders, ground
  reaction).

:func:`law` returns the law of a name; no other module tests a law's name.
"""
from __future__ import annotations

from flexitraj.control.laws.base import ControlLaw, LawContext
from flexitraj.control.laws.pd import PD
from flexitraj.control.laws.pd_torque import PDTorque
from flexitraj.control.laws.pd_zmp import PDZMP
from flexitraj.control.laws.tvlqr import TVLQRLaw

#: every law by its name in problem files (``[control] law``)
REGISTRY: dict[str, type[ControlLaw]] = {cls.name: cls for cls in (PD, PDTorque, TVLQRLaw, PDZMP)}


def law(name) -> ControlLaw:
    """The law named ``name`` (a :class:`ControlLaw` is returned as it is); ValueError
    for an unknown name."""
    if isinstance(name, ControlLaw):
        return name
    try:
        return REGISTRY[name]()
    except KeyError:
        raise ValueError(f"law: expected one of {', '.join(REGISTRY)}, got {name!r}") from None


__all__ = ["ControlLaw", "LawContext", "PD", "PDTorque", "PDZMP", "REGISTRY", "TVLQRLaw", "law"]
