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
  ``control.laws.tvlqr.DESIGNS`` (8): tvlqr designs per reference content, robot and control;
* ``_ROBOT_KEYS`` (64): :func:`robot_key` per robot object.

The size of each is its ``maxsize``, chosen so that a sweep over a few robot
configurations never rebuilds and a session never grows without bound (each model
holds its casadi functions and, once simulated, compiled libraries).
"""
from __future__ import annotations

import hashlib
from collections import OrderedDict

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
