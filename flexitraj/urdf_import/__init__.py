"""URDF robots: a URDF file read as a flexitraj robot, re-rooted at its stance sole.

Two steps, one module each:

* :mod:`~flexitraj.urdf_import.parse`: the URDF as written (``package://`` resolution,
  :func:`parse_urdf`: links, joints, numbers, inertias checked element by element);
* :mod:`~flexitraj.urdf_import.reroot`: the flexitraj robot built from it (the tree
  re-rooted at the link ``root``, fixed joints welded into rigid bodies, the
  ``[joints.NAME]`` fields, named points: :func:`load_urdf`, :func:`robot_from_table`;
  its docstring derives the frames).

Every name is importable from ``flexitraj.urdf_import`` (``ft.load_urdf`` too). The
export to URDF and MJCF is :mod:`flexitraj.urdf` and :mod:`flexitraj.mjcf`.
"""
from __future__ import annotations

from .parse import (MOVING_TYPES, Urdf, UrdfJoint, UrdfLink, package_path, parse_urdf,
                    resolve_uri)
from .reroot import (JOINT_FIELDS, REFUSED_TYPES, ROBOT_FIELDS, load_urdf, robot_from_table,
                     z_to)

__all__ = ["JOINT_FIELDS", "MOVING_TYPES", "REFUSED_TYPES", "ROBOT_FIELDS", "Urdf",
           "UrdfJoint", "UrdfLink", "load_urdf", "package_path", "parse_urdf",
           "resolve_uri", "robot_from_table", "z_to"]
