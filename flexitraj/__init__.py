"""flexitraj: elastic multibody models, reference trajectories and closed-loop
validation for humanoid and legged robots whose joints may be elastic.

Data flows one way: description -> model -> optimal control problem ->
reference -> simulation -> analysis.
"""
from .description import (Control, DH, Foot, Joint, Limits, Motor, Point, Problem, Robot,
                          Task, load_problem, load_robot)
from .dynamics import ElasticModel, ModelStructure, build_model
from .errors import FlexitrajError, ProblemError, SolverError
from .ocp import synthesize                      # before .reference (it imports the transcription)
from .reference import Reference, ReferenceSample
from .results import load, save
from .simulate import Push, Simulation, simulate
from .control import Controller, sampling_margin
from .mjcf import to_mjcf
from .urdf_import import load_urdf
from .tvlqr import TVLQR, tvlqr

__version__ = "0.1.0"

__all__ = [
    "Control", "DH", "ElasticModel", "FlexitrajError", "Foot", "Joint", "Limits",
    "ModelStructure", "Motor", "Point", "Problem", "ProblemError", "Robot", "SolverError",
    "Reference", "ReferenceSample", "Task", "build_model", "load", "load_problem", "load_robot",
    "save", "synthesize", "simulate", "Simulation", "Push", "Controller", "sampling_margin",
    "to_mjcf", "load_urdf", "TVLQR", "tvlqr", "__version__",
]
