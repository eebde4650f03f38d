"""Closed-loop simulation of the true elastic robot tracking a reference.

* :mod:`~flexitraj.simulation.simulator`: :func:`~flexitraj.simulate`,
  :class:`~flexitraj.Simulation`, :class:`~flexitraj.Push`, the plant dispatch and
  flexitraj's own plant;
* :mod:`~flexitraj.simulation.setup`: what both plants share to set a run up (control
  grid, starting state, substeps, divergence test);
* :mod:`~flexitraj.simulation.result`: :class:`~flexitraj.Simulation`, :class:`~flexitraj.Push`;
* :mod:`~flexitraj.simulation.closed_loop`: the compiled RK4 closed loop, substeps,
  equilibrium;
* :mod:`~flexitraj.simulation.mujoco_plant`: :class:`MujocoPlant`, the compiled MJCF,
  state maps, measurements;
* :mod:`~flexitraj.simulation.mujoco_platform`: :class:`PlatformDrive`, a moving
  platform's prescribed motion in MuJoCo;
* :mod:`~flexitraj.simulation.mujoco_loop`: the MuJoCo time loop (welded or on the
  floor), settling, ``FloorSimulation``.
"""
