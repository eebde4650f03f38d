"""Bounded in-process caches: the one home of what flexitraj keeps between calls.

Every cache is a :class:`LRUCache` of a documented size (the least recently used
entry goes first), so a long session (a sweep worker, a notebook trying many
robots) holds at most that many models or compiled functions:

* :data:`MODELS` (16): :func:`cached_model`, an ElasticModel per robot configuration
  (:func:`robot_key`) and force point -- :func:`flexitraj.simulate`, ``synthesize``,
  the sweep workers and the tvlqr design models;
* :data:`STRUCTURES` (8): one built model per structure (:func:`structure_key`), whose
  functions a robot with other stiffness, damping or motor numbers reuses;
* ``compiled._LIBRARIES`` (32): loaded C libraries of generated functions;
* ``closed_loop._CLOSED_LOOPS`` (8): compiled closed loops per (structure, dt, substeps, law);
* ``ocp.points._POINT_FUNCTIONS`` (8): the NLP's per-point functions per node graph;
* ``closed_loop._LIN``, ``tvlqr._LIN`` (8 each): linearizations per structure (the
  model's parameters are an input), ``_LIN_BOUND`` (8 each) bound to a model's numbers;
* ``closed_loop._RESULTS`` (32): equilibria and spectral radii by a hash of their inputs;
* ``simulate._SAMPLES`` (8): references sampled on a control grid, by their content;
  ``law_data._DESIGNS`` (8): tvlqr designs per reference content, robot and control;
* ``_ROBOT_KEYS`` (64): :func:`robot_key` per robot object.

The size of each is its ``maxsize``, chosen so that a sweep over a few robot
configurations never rebuilds and a session never grows without bound (each model
holds its casadi functions and, once simulated, compiled libraries).
"""
from __future__ import annotations

import hashlib
import json
import math
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import fields, is_dataclass
from typing import Any

import numpy as np


class LRUCache(OrderedDict):
    """A dict that keeps at most ``maxsize`` entries, dropping the least recently used.

    ``get`` and ``cache[key]`` lookups through :meth:`get` count as a use; assigning
    an entry makes it the most recent one and evicts the oldest beyond ``maxsize``.

    Parameters
    ----------
    maxsize : int
        The number of entries kept (>= 1).
    """

    def __init__(self, maxsize: int, *args, **kwargs):
        if int(maxsize) < 1:
            raise ValueError(f"maxsize must be >= 1, got {maxsize}")
        self.maxsize = int(maxsize)
        super().__init__(*args, **kwargs)

    def get(self, key, default=None):
        if key in self:
            self.move_to_end(key)
            return super().__getitem__(key)
        return default

    def __setitem__(self, key, value):
        super().__setitem__(key, value)
        self.move_to_end(key)
        while len(self) > self.maxsize:
            self.popitem(last=False)


def per_model(cache: LRUCache, model, build):
    """``build()`` cached in ``cache`` for this very ``model`` object (keyed by its id,
    checked by identity: a new model at a recycled id is built again)."""
    hit = cache.get(id(model))
    if hit is not None and hit[0] is model:
        return hit[1]
    value = build()
    cache[id(model)] = (model, value)
    return value


def content_hash(*parts) -> str:
    """A hash of ``parts``: strings, numbers, None and arrays (by shape and bytes)."""
    h = hashlib.sha256()
    for x in parts:
        if isinstance(x, np.ndarray) or (isinstance(x, (list, tuple)) and x and
                                          not isinstance(x[0], str)):
            a = np.ascontiguousarray(x, float)
            h.update(repr(a.shape).encode())
            h.update(a.tobytes())
        else:
            h.update(repr(x).encode())
        h.update(b"|")
    return h.hexdigest()


def memoized(cache: LRUCache, key: str, compute):
    """``compute()``, kept in ``cache`` under ``key`` (e.g. a :func:`content_hash` of
    every input of a pure function); arrays come back as copies."""
    hit = cache.get(key)
    if hit is None:
        hit = compute()
        cache[key] = hit
    return np.array(hit) if isinstance(hit, np.ndarray) else hit


# --------------------------------------------------------------------------- models
#: the per-process model cache of :func:`cached_model` (each Dask worker has its own)
MODELS = LRUCache(16)
#: how often :func:`cached_model` built a model, reused one and rebound a structure's
#: functions to new parameters (this process)
MODEL_STATS = {"built": 0, "reused": 0, "rebound": 0}


def _fingerprint(obj: Any) -> Any:
    """Plain JSON data of everything in a robot description that a model depends on."""
    if is_dataclass(obj) and not isinstance(obj, type):
        skip = {"description", "file"}
        if getattr(obj, "type", None) in ("AR", "LR") and hasattr(obj, "stiffness"):
            skip |= {"stiffness", "damping"}          # a rigid joint's spring is unused
        return {f.name: _fingerprint(getattr(obj, f.name)) for f in fields(obj)
                if f.name not in skip}
    if isinstance(obj, np.ndarray):
        return [list(obj.shape), obj.astype(float).ravel().tolist()]
    if isinstance(obj, (list, tuple)):
        return [_fingerprint(v) for v in obj]
    if isinstance(obj, Mapping):
        return {str(k): _fingerprint(v) for k, v in sorted(obj.items())}
    if isinstance(obj, float) and not math.isfinite(obj):
        return repr(obj)
    if isinstance(obj, np.generic):
        return _fingerprint(obj.item())
    return obj


#: robot_key by robot object (a Robot is immutable: frozen, read-only arrays)
_ROBOT_KEYS = LRUCache(64)


def robot_key(robot) -> str:
    """A hash (24 hex digits) of everything in a :class:`flexitraj.Robot` that the
    model depends on (kept per robot object: about 1.5 ms for the 13-DOF robot)."""
    return per_model(_ROBOT_KEYS, robot, lambda: _hash(_fingerprint(robot)))


def _hash(data) -> str:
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
    data = _fingerprint(robot)
    data.pop("name", None)
    data.pop("foot", None)
    for j in data["joints"]:
        for f in _PARAMETER_FIELDS:
            j.pop(f, None)
        if j["type"] != "LR":
            j.pop("q_locked", None)
    return _hash([data, force_point])


#: structural models (the symbolic build) by :func:`structure_key`: bounded
STRUCTURES = LRUCache(8)


def cached_model(robot, force_point: str | None = None):
    """``build_model(robot, force_point=...)``, built once per process for each robot
    configuration (:func:`robot_key`) and force point (:data:`MODELS`, the last 16).

    A robot that differs from a cached one only in numbers that are parameters of
    the model (stiffness, damping, rest angles, motor constants; see
    :func:`structure_key`) is not built again: it is that model's
    :meth:`~flexitraj.ElasticModel.with_robot` (:data:`STRUCTURES`, the last 8
    structures); ``MODEL_STATS["rebound"]`` counts those."""
    from .dynamics import build_model
    key = robot_key(robot) + ("" if force_point is None else f"@{force_point}")
    hit = MODELS.get(key)
    if hit is not None:
        MODEL_STATS["reused"] += 1
        return hit
    skey = structure_key(robot, force_point)
    base = STRUCTURES.get(skey)
    if base is not None:
        model = base._rebind(robot)              # the same structure key: checked here
        MODEL_STATS["rebound"] += 1
    else:
        model = build_model(robot, force_point=force_point)
        STRUCTURES[skey] = model
        MODEL_STATS["built"] += 1
    MODELS[key] = model
    return model
