"""Identification of the springs: stiffness and damping estimated from measured motion.

* :mod:`~flexitraj.identification.excitation`: a multisine of the motor references about
  a standing posture, its amplitude checked against the foot and the limits;
* :mod:`~flexitraj.identification.measurements`: :class:`Measurements`, what the sensors
  give (encoders with noise and quantization, voltages, optionally the ground wrench);
* :mod:`~flexitraj.identification.signals`: the ZOH half-sample shift, the one
  zero-phase filter, derivatives;
* :mod:`~flexitraj.identification.least_squares`: least squares on the joint and motor
  equations;
* :mod:`~flexitraj.identification.output_error`: output error by multiple shooting and
  Gauss–Newton;
* :mod:`~flexitraj.identification.result`: :class:`IdentificationResult`,
  :class:`JointEstimate`, the TOML snippet;
* :mod:`~flexitraj.identification.fit`: :func:`identify`;
* :mod:`~flexitraj.identification.experiment`: :func:`excite` (design, run, record).
"""
from flexitraj.identification.excitation import Excitation, multisine, standing_posture
from flexitraj.identification.fit import identify
from flexitraj.identification.measurements import Measurements, from_simulation, load_measurements
from flexitraj.identification.result import METHODS, IdentificationResult, JointEstimate
from flexitraj.identification.experiment import ExcitationRun, excite

__all__ = ["Excitation", "ExcitationRun", "IdentificationResult", "JointEstimate", "METHODS",
           "Measurements", "excite", "from_simulation", "identify", "load_measurements",
           "multisine", "standing_posture"]
