"""Tasks of the optimal control problem, one module each.

A task turns a :class:`~flexitraj.Problem` and its model into a
:class:`~flexitraj.ocp.nlp.MechanicalOCP` (costs and constraints over the node pieces
``q, v, a, P, w``): :mod:`~flexitraj.ocp.tasks.halfstep` is the half step on one stance
sole (``[task] kind = "halfstep"``). A walk (several steps, double support) is a new
module here, chosen by ``[task] kind`` in :func:`flexitraj.ocp.synthesis.synthesize`.
"""
