"""Parameter studies: many cases of one problem, on Dask distributed, resumable.

A *sweep file* (TOML) names a base problem and the fields to vary::

    base = "../problems/halfstep13.toml"      # relative to the sweep file (else to the cwd)
    description = "optional text"

    [axes]                                    # Cartesian product of these lists
    "joints.r_knee.stiffness" = [1.0e4, 2.0e4] # any problem field (a TOML literal each)
    "reference.elasticity_estimate" = [0.8, 1.0, { label = "identified", joints = { r_knee = { stiffness = 2.2e4, damping = 36.0 } } }]
                                              # a factor, or a table: those joints' estimate
                                              # by value at factor 1 (estimate_joints)
    reference = ["rigid", "elastic"]          # special: the reference kind
    stiffness_scale = [0.5, 1.0, 2.0]         # special: x the TRUE stiffness of every AE/LE joint
    damping_scale = [1.0]                     # special: x the TRUE damping of every AE/LE joint
    push = ["none", { point = "pelvis", force = [40.0, 0.0, 0.0], start = 0.2, stop = 0.3 }]
                                              # special: an external push (N, N m, s)
    plant = ["flexitraj", "mujoco-floor"]     # special: the simulated plant (ft.simulate);
                                              # floor runs add the floor metrics' columns

    [random]                                  # optional: uniform samples (crossed with [axes])
    n = 20
    seed = 1
    [random.ranges]
    "reference.elasticity_estimate" = [0.6, 1.4]   # floats; two integers sample integers

    [random_types]                            # optional: joint-type assignments (crossed too)
    n = 32                                    # distinct assignments, each type uniform
    seed = 15
    joints = ["r_knee", "r_hip_y"]            # the joints whose types are drawn ...
    types = ["AE", "AR", "LE", "LR"]          # ... from these (default: all four); or
    # [random_types.joints] r_knee = ["AE", "AR"], sole_x = ["LE", "LR"]: per joint

    [options]
    intervals = 25                            # transcription.intervals of every case
    scheme = "hermite-simpson"                # optional
    reference = "elastic"                     # the kind when there is no `reference` axis
    max_iter = 1000                           # IPOPT iterations

Every case has a stable id, a hash of its values (:func:`case_id`; a drawn type
assignment is one value, the column ``types`` of ``results.csv`` shows its types in
the order of ``joints``). A case loads the
base problem with its overrides, synthesizes its reference, simulates the true elastic
robot and computes :func:`flexitraj.analysis.metrics.tracking_metrics`. Failures (invalid
overrides, IPOPT, a diverged simulation, a lost worker) are recorded with their status
and never stop the sweep.

**Reuse.** The rigid reference depends on neither the stiffness, damping or elasticity
estimate nor the controller (:func:`rigid_key`), so cases that differ only in those
share one rigid solve, which is also the warm start of their elastic references (what
:func:`flexitraj.synthesize` would solve first anyway). Nothing else is chained from
case to case: a case's result never depends on which cases finished before it, so a
sweep gives the same numbers on 1 or 16 workers and when one case is re-run alone
(:func:`evaluate_case`). Successful rigid references are kept in ``FOLDER/rigid/``
(npz, no pickle), so a resumed sweep does not solve them again. Each worker process
builds a model once per robot configuration and reuses it (:func:`cached_model`).

**Execution.** :func:`run_sweep` runs the cases on Dask distributed: an embedded
``LocalCluster`` (one single-threaded worker process per core) or, with
``scheduler=ADDRESS``, an existing cluster (its workers must see the problem files at
the same paths and import the same flexitraj). ``workers=0`` runs them one after the
other in this process (no Dask needed).

**Results.** ``FOLDER/results.csv``: a row per finished case, with its wall time
split into compile, solve, simulate and other (:data:`TIMING_COLUMNS`; ``flexitraj
sweep`` prints them and the compile share, :func:`timing_table`), appended and flushed as
each case finishes (the header once). Running the sweep again on the same folder
computes only the missing case ids (``retry_failed=True`` also recomputes failed
ones); a longer grid adds its new cases. ``FOLDER/sweep.json`` records the base
problem's hash and the options: a folder computed for another base problem or other
options is refused. ``FOLDER/figures/``: :func:`summary_figures`.

**Layout.** :mod:`~flexitraj.sweep.spec` (the sweep file, cases, case ids),
:mod:`~flexitraj.sweep.cases` (one case on a worker: rigid reuse, model cache,
metrics), :mod:`~flexitraj.sweep.table` (``results.csv``, progress),
:mod:`~flexitraj.sweep.execute` (Dask execution, resumption, the command). Its
figures are drawn by :func:`flexitraj.plots.sweep_summary_figures`, its arguments
parsed by :func:`flexitraj.cli.parser.add_sweep_parser`.
"""
from __future__ import annotations

from typing import Mapping, Sequence

from flexitraj.sweep.spec import (CONTEXT_FILE, Case, FLOOR_METRICS, HEAD_COLUMNS,
    JOINT_TYPES, KINDS, METRICS, RESULTS_FILE, SCALE_AXES, SPECIAL_AXES, PUSH_KEYS, Sweep,
    TAIL_COLUMNS, TIMING_COLUMNS, case_id, load_sweep, push_of, type_assignments)
from flexitraj.sweep.cases import (case_spec, evaluate_case,
    finish_case, rigid_key, rigid_relevant, rigid_spec, solve_rigid,
    load_case_problem, rigid_reference)
from flexitraj.sweep.table import Progress, ResultsTable, columns_for, read_results
from flexitraj.sweep.execute import (LOOPBACK, SweepResult, compile_share, local_cluster, run_sweep, timing_table)


def summary_figures(rows: Sequence[Mapping], sweep: Sweep, *, metric: str = "zmp_error_max"
                    ) -> dict:
    """The summary figures of a sweep: :func:`flexitraj.plots.sweep_summary_figures`."""
    from flexitraj.plots import sweep_summary_figures
    return sweep_summary_figures(rows, sweep, metric=metric)


__all__ = [
    "CONTEXT_FILE", "Case", "FLOOR_METRICS", "HEAD_COLUMNS", "JOINT_TYPES", "KINDS", "LOOPBACK", "METRICS",
    "PUSH_KEYS", "Progress", "RESULTS_FILE", "ResultsTable", "SCALE_AXES",
    "SPECIAL_AXES", "Sweep", "SweepResult", "TAIL_COLUMNS", "TIMING_COLUMNS",
    "case_id", "case_spec", "columns_for", "compile_share", "evaluate_case",
    "finish_case", "load_sweep", "push_of", "local_cluster", "read_results", "rigid_key",
    "load_case_problem", "rigid_reference", "rigid_relevant", "rigid_spec", "run_sweep",
    "solve_rigid", "summary_figures", "timing_table", "type_assignments",
]
