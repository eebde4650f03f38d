"""flexitraj: elastic multibody models, reference trajectories and closed-loop
validation for humanoid and legged robots whose joints may be elastic.

Data flows one way, and the subpackages show it::

    description -> model -> ocp -> reference -> control, simulation -> analysis
                                                  results, plots, sweep, cli

* :mod:`flexitraj.description`: robot and problem files (TOML, URDF) read and checked;
* :mod:`flexitraj.model`: spatial algebra, kinematics, recursions, the elastic model;
* :mod:`flexitraj.ocp`: the optimal control problem, its transcription and solve;
* :mod:`flexitraj.reference`: the reference trajectory ``q°, θ°, ξ°, u°``;
* :mod:`flexitraj.control`: the control laws, one class each, and their registry;
* :mod:`flexitraj.simulation`: the closed loop on the true robot (own plant, MuJoCo);
* :mod:`flexitraj.identification`: the springs' stiffness and damping from measured motion;
* :mod:`flexitraj.export`: URDF and MJCF out;
* :mod:`flexitraj.analysis`: metrics and tables;
* :mod:`flexitraj.results`, :mod:`flexitraj.plots`, :mod:`flexitraj.sweep`,
  :mod:`flexitraj.cli`: run folders, figures, many cases, the command line.

``flexitraj.view`` (:func:`flexitraj.plots.view.view`) is imported when first used: the
3D view's page needs meshcat and the plots package, which ``import flexitraj`` does not
load.
"""
from flexitraj.errors import FlexitrajError, ProblemError, ProblemWarning, SolverError
from flexitraj.description.types import (Control, DH, Foot, Joint, Limits, Motor, Point,
                                         Problem, Robot, Task)
from flexitraj.description.validate import load_problem, load_robot
from flexitraj.description.urdf_robot import load_urdf
from flexitraj.model.dynamics import ElasticModel, ModelStructure, build_model
from flexitraj.ocp.synthesis import synthesize
from flexitraj.reference.trajectory import Reference, ReferenceSample
from flexitraj.control.controller import Controller, sampling_margin
from flexitraj.control.lqr import TVLQR, tvlqr
from flexitraj.simulation.simulator import Push, Simulation, simulate
from flexitraj.identification import IdentificationResult, Measurements, excite, identify
from flexitraj.export.mjcf import to_mjcf
from flexitraj.results.run import load, save

from flexitraj.version import __version__

__all__ = [
    "Control", "DH", "ElasticModel", "FlexitrajError", "Foot", "Joint", "Limits",
    "ModelStructure", "Motor", "Point", "Problem", "ProblemError", "ProblemWarning", "Robot",
    "SolverError",
    "Reference", "ReferenceSample", "Task", "build_model", "load", "load_problem", "load_robot",
    "save", "synthesize", "simulate", "Simulation", "Push", "Controller", "sampling_margin",
    "to_mjcf", "load_urdf", "TVLQR", "tvlqr", "view", "__version__",
    "excite", "identify", "IdentificationResult", "Measurements",
]


def __getattr__(name):
    """``flexitraj.view``: :func:`flexitraj.plots.view.view`, imported when first used."""
    if name == "view":
        from flexitraj.plots.view import view
        return view
    raise AttributeError(f"module 'flexitraj' has no attribute {name!r}")
