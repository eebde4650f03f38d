"""Control laws of the closed loop on the motor side.

* :mod:`~flexitraj.control.controller`: gains, the motor state, spring torques, ZMP
  sensitivities, sampling margins;
* :mod:`~flexitraj.control.lqr`: the time-varying LQR design;
* :mod:`~flexitraj.control.laws`: the laws, one class per module (``pd``, ``pd+torque``,
  ``tvlqr``, ``pd+zmp``), and their registry.
"""
