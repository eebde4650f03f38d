"""The per-process model cache: one :class:`~flexitraj.ElasticModel` per robot
configuration, one symbolic build per structure."""
from __future__ import annotations

from flexitraj.common.cache import LRUCache
from flexitraj.model.dynamics import build_model
from flexitraj.model.keys import robot_key, structure_key

#: the per-process model cache of :func:`cached_model` (each Dask worker has its own)
MODELS = LRUCache(16)
#: how often :func:`cached_model` built a model, reused one and rebound a structure's
#: functions to new parameters (this process)
MODEL_STATS = {"built": 0, "reused": 0, "rebound": 0}


#: structural models (the symbolic build) by :func:`structure_key`: bounded
STRUCTURES = LRUCache(8)


def cached_model(robot, force_point: str | None = None, *, platform: bool = False):
    """``build_model(robot, force_point=..., platform=...)``, built once per process for
    each robot configuration (:func:`robot_key`), force point and platform flag
    (:data:`MODELS`, the last 16).

    A robot that differs from a cached one only in numbers that are parameters of
    the model (stiffness, damping, rest angles, motor constants; see
    :func:`structure_key`) is not built again: it is that model's
    :meth:`~flexitraj.ElasticModel.with_robot` (:data:`STRUCTURES`, the last 8
    structures); ``MODEL_STATS["rebound"]`` counts those."""
    tail = ":platform" if platform else ""
    key = robot_key(robot) + ("" if force_point is None else f"@{force_point}") + tail
    hit = MODELS.get(key)
    if hit is not None:
        MODEL_STATS["reused"] += 1
        return hit
    skey = structure_key(robot, force_point) + tail
    base = STRUCTURES.get(skey)
    if base is not None:
        model = base._rebind(robot)              # the same structure key: checked here
        MODEL_STATS["rebound"] += 1
    else:
        model = build_model(robot, force_point=force_point, platform=platform)
        STRUCTURES[skey] = model
        MODEL_STATS["built"] += 1
    MODELS[key] = model
    return model
