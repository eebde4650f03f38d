"""Keys of robot descriptions: what a model depends on (:func:`robot_key`) and what its
expressions depend on (:func:`structure_key`, the key of its compiled code)."""
from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import fields, is_dataclass
from typing import Any

import numpy as np

from flexitraj.common.cache import LRUCache, per_model


def fingerprint(obj: Any) -> Any:
    """Plain JSON data of everything in a robot description that a model depends on."""
    if is_dataclass(obj) and not isinstance(obj, type):
        skip = {"description", "file"}
        if getattr(obj, "type", None) in ("AR", "LR") and hasattr(obj, "stiffness"):
            skip |= {"stiffness", "damping"}          # a rigid joint's spring is unused
        return {f.name: fingerprint(getattr(obj, f.name)) for f in fields(obj)
                if f.name not in skip}
    if isinstance(obj, np.ndarray):
        return [list(obj.shape), obj.astype(float).ravel().tolist()]
    if isinstance(obj, (list, tuple)):
        return [fingerprint(v) for v in obj]
    if isinstance(obj, Mapping):
        return {str(k): fingerprint(v) for k, v in sorted(obj.items())}
    if isinstance(obj, float) and not math.isfinite(obj):
        return repr(obj)
    if isinstance(obj, np.generic):
        return fingerprint(obj.item())
    return obj


#: robot_key by robot object (a Robot is immutable: frozen, read-only arrays)
_ROBOT_KEYS = LRUCache(64)


def robot_key(robot) -> str:
    """A hash (24 hex digits) of everything in a :class:`flexitraj.Robot` that the
    model depends on (kept per robot object: about 1.5 ms for the 13-DOF robot)."""
    return per_model(_ROBOT_KEYS, robot, lambda: hash_data(fingerprint(robot)))


def hash_data(data) -> str:
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


#: the numbers of a joint that are runtime parameters of the model (ElasticModel.parameters)
#: or not in the model at all (limits): not part of its structure
_PARAMETER_FIELDS = ("stiffness", "damping", "motor", "limits")


def structure_key(robot, force_point: str | None = None) -> str:
    """A hash (24 hex digits) of what the casadi expressions of ``build_model(robot,
    force_point=...)`` depend on: the tree, the geometry and masses, gravity, the
    named points, the joint types and the angles of the LR joints -- not the stiffness,
    damping, rest angles (LE), motor constants, limits, foot or names of the robot and
    its files, which are numbers of :attr:`ElasticModel.parameters` or not in the
    model. Models with the same key share their functions and compiled code."""
    data = fingerprint(robot)
    data.pop("name", None)
    data.pop("foot", None)
    for j in data["joints"]:
        for f in _PARAMETER_FIELDS:
            j.pop(f, None)
        if j["type"] != "LR":
            j.pop("q_locked", None)
    return hash_data([data, force_point])


