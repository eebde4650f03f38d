"""Saving and loading results: the former name of :mod:`flexitraj.results`.

Everything lives in the :mod:`flexitraj.results` package (atomic store, array
schemas, provenance, saved objects, run bundle); this module re-exports it so that
``from flexitraj import io`` and ``flexitraj.io.save`` keep working.
"""
from __future__ import annotations

from .results.store import (
    FORMAT, FORMAT_VERSION, IncompleteRunError, clean_stale, figure_name, is_complete,
    new_run_name, run_folder, _dumps, _fsync_dir, _jsonable, _publish, _read_npz,
    _unjson, _write_npz, _write_text, _write_figure)
from .results.schema import (
    GRID_DT, REFERENCE_SCHEMA, SAMPLE_SCHEMA, SIMULATION_ARRAYS, SIMULATION_SCALARS,
    SIMULATION_SCHEMA, reference_arrays, simulation_arrays)
from .results.provenance import (ipopt_version, problem_from_record, versions, _problem_record)
from .results.saved import (ModelParameters, SavedReference, SavedSimulation)
from .results.run import (Run, RunRecord, load, save)

__all__ = [
    "FORMAT", "FORMAT_VERSION", "GRID_DT", "IncompleteRunError", "ModelParameters", "REFERENCE_SCHEMA",
    "Run", "RunRecord", "SAMPLE_SCHEMA", "SIMULATION_ARRAYS", "SIMULATION_SCALARS", "SIMULATION_SCHEMA",
    "SavedReference", "SavedSimulation", "clean_stale", "figure_name", "ipopt_version", "is_complete",
    "load", "new_run_name", "problem_from_record", "reference_arrays", "run_folder", "save",
    "simulation_arrays", "versions",
]
