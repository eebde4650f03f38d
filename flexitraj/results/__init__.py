"""Saving and loading results (DESIGN §5): pickle-free, atomic run folders.

The package, by concept:

* :mod:`~flexitraj.results.store` -- the atomic folder store (names, JSON, fsynced
  writers, publication by rename, :func:`is_complete`, :func:`clean_stale`);
* :mod:`~flexitraj.results.schema` -- the array schemas and the conversion of a
  reference or a simulation into arrays;
* :mod:`~flexitraj.results.provenance` -- versions and the copy of the problem;
* :mod:`~flexitraj.results.saved` -- the loaded reference, walk and simulation;
* :mod:`~flexitraj.results.run` -- the :class:`Run` bundle, :func:`save`, :func:`load`.


Layout of a run folder ``results/<problem>/<run>/``::

    meta.json          JSON: status, problem (hash, name, a copy of its text),
                       versions (flexitraj, casadi, IPOPT, numpy, python), solver
                       status, timings, metrics, and the schema of every array
    reference.npz      the reference (see REFERENCE_SCHEMA)
    walk.npz           a walk's reference instead (see WALK_SCHEMA; format version 2)
    simulation.npz     the closed-loop simulation (see SIMULATION_SCHEMA)
    figures/*.png
    FAILED             present only when a part of the run failed (text: why)

Safety. Arrays are written with :func:`numpy.savez` and read with
``allow_pickle=False`` (string arrays are fixed-width unicode, never objects);
metadata is JSON written with ``allow_nan=False`` (non-finite numbers are stored
as the strings ``"NaN"``, ``"Infinity"``, ``"-Infinity"``). Opening a results folder
from someone else never executes code.

Atomicity: see :mod:`~flexitraj.results.store` (a hidden temporary folder renamed
into place, ``meta.json`` written last, an existing run replaced only with ``force``).

A run is *complete* when ``meta.json`` says ``"status": "complete"`` and there is no
``FAILED`` marker (:func:`is_complete`). A failed run (any part with
``success == False``) is saved with ``"status": "failed"`` and a ``FAILED`` file.

Loaded references. :func:`load` returns a :class:`RunRecord` whose ``reference`` is
a :class:`flexitraj.Reference`, the class of a synthesized one (no casadi work on
load; :meth:`flexitraj.Reference.from_saved`), or for a walk a
:class:`~flexitraj.results.saved.SavedWalk` (its phases and its 1 ms grid, as saved;
``exact`` does not apply). What is exact of a reference:

* the collocation arrays (``q, v, a``, and ``t_fine, xi_fine`` of the motor side)
  are stored bit for bit, and the link side ``q, dq, ddq`` is evaluated at any time
  through the scheme's own interpolants
  (:meth:`flexitraj.ocp.transcription.Collocation.sample`);
* ``sample(t)`` at times of the saved 1 ms grid returns the stored values of the
  original reference (all quantities; a 1 ms closed-loop simulation samples
  exactly there);
* ``sample(t)`` at other times, when the problem text was saved
  (``save(..., problem=...)``), evaluates the reference's model, rebuilt once
  (:func:`~flexitraj.results.saved.rebuild_model`: the problem re-loaded from its
  copy, its robot given the reference model's saved types, C, Bxi, rest angles and
  motors, the model generated again): equal to the original at any time.
  ``load(folder, exact=True)`` rebuilds it at once;
* without a problem copy, off-grid motor-side values are linear interpolations of
  the grid (approximate: the motor side of an elastic reference has kinks at the
  collocation knots), with a RuntimeWarning. Frame and point positions
  (``frame_positions``, ``point_positions``) are always interpolated (smooth).
"""
from __future__ import annotations

from flexitraj.results.store import (FORMAT, FORMAT_VERSION, IncompleteRunError, clean_stale,
    dumps, fsync_dir, publish, write_text,
    figure_name, is_complete, new_run_name, run_folder)
from flexitraj.results.schema import (GRID_DT, REFERENCE_SCHEMA, SAMPLE_SCHEMA,
    SIMULATION_ARRAYS, SIMULATION_SCALARS, SIMULATION_SCHEMA, WALK_SCHEMA, reference_arrays,
    simulation_arrays, walk_arrays)
from flexitraj.results.provenance import (ipopt_version, problem_from_record, record_problem,
    versions)
from flexitraj.results.saved import ModelParameters, SavedReference, SavedSimulation, SavedWalk
from flexitraj.results.run import Run, RunRecord, load, save

__all__ = [
    "FORMAT", "FORMAT_VERSION", "GRID_DT", "IncompleteRunError", "ModelParameters", "REFERENCE_SCHEMA",
    "Run", "RunRecord", "SAMPLE_SCHEMA", "SIMULATION_ARRAYS", "SIMULATION_SCALARS", "SIMULATION_SCHEMA",
    "SavedReference", "SavedSimulation", "SavedWalk", "WALK_SCHEMA", "clean_stale", "dumps", "figure_name", "fsync_dir", "ipopt_version", "is_complete",
    "load", "new_run_name", "problem_from_record", "publish", "record_problem", "reference_arrays", "run_folder", "save",
    "simulation_arrays", "versions", "walk_arrays", "write_text",
]
