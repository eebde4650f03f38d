"""The elastic multibody model, generated symbolically with CasADi.

* :mod:`~flexitraj.model.spatial`: spatial (Plücker) algebra on 3×3 blocks;
* :mod:`~flexitraj.model.kinematics`: frames, Jacobians, the centre of mass;
* :mod:`~flexitraj.model.algorithms`: the reduced tree and the recursions RNEA, CRBA, ABA;
* :mod:`~flexitraj.model.dynamics`: eqs. (14)–(17), :class:`~flexitraj.ElasticModel`,
  :func:`~flexitraj.build_model`, the ZMP;
* :mod:`~flexitraj.model.spring_inverse`: inverse dynamics through the springs (the motor
  side along a given link motion);
* :mod:`~flexitraj.model.keys`, :mod:`~flexitraj.model.cache`: what a model depends on,
  and one model per robot configuration in a process;
* :mod:`~flexitraj.model.report`: the plain-text report of ``flexitraj model``.
"""
