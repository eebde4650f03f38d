"""Optimal control of reference trajectories: direct collocation, IPOPT.

One concept per module, in the order a problem is solved:

* :mod:`~flexitraj.ocp.tasks`: what is asked (the half step; a task is a function
  returning a :class:`~flexitraj.ocp.nlp.MechanicalOCP`);
* :mod:`~flexitraj.ocp.transcription`: the collocation schemes, knots, the NLP layout;
* :mod:`~flexitraj.ocp.motor_rows`: the motor side of an elastic reference as NLP rows;
* :mod:`~flexitraj.ocp.points`: the per-point functions and their compilation;
* :mod:`~flexitraj.ocp.nlp`: one sparse NLP and its IPOPT solve;
* :mod:`~flexitraj.ocp.synthesis`: :func:`~flexitraj.ocp.synthesis.synthesize`, a
  problem in, a :class:`~flexitraj.Reference` out.

This ``__init__`` imports nothing, so that the reference (which samples through the
transcription's scheme) can import :mod:`flexitraj.ocp.transcription` without importing
the synthesis that returns references.
"""
