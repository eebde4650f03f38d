"""The reference trajectory ``q°, θ°, ξ°, u°``, synthesized or loaded
(:mod:`~flexitraj.reference.trajectory`: :class:`~flexitraj.Reference`,
:class:`~flexitraj.ReferenceSample`)."""
