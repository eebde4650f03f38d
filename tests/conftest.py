"""What the whole test run shares.

* ``tests/`` on ``sys.path``: the test files live in ``tests/<subsystem>/`` and import
  the helpers kept here (``paths``, ``pinocchio_ref``) as top-level modules.
* The repository's paths, as session fixtures (``repo_root``, ``problems_dir``,
  ``data_dir``) and as constants (``from paths import ROOT, PROBLEMS, DATA``).
* Fixtures that several test files built identically, now built once per run
  (``scope="session"``): the two-link arm with an AE elbow, and the half-step problems
  (halfstep13, halfstep13_soft), their plant models and their references: each of
  these NLPs is solved once per run, whichever files use it. The test files keep
  their own fixture names as thin aliases of these. Nothing here may be mutated by a
  test.

flexitraj is imported by the fixtures, not here: a test file that needs none of them
(e.g. common/test_compiled.py) imports only what it imports itself.

The ``slow`` marker is registered in ``pyproject.toml``.
"""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
if str(TESTS) not in sys.path:
    sys.path.insert(0, str(TESTS))

from paths import DATA, PROBLEMS, ROOT                            # noqa: E402

HALFSTEP13 = PROBLEMS / "halfstep13.toml"
HALFSTEP13_SOFT = PROBLEMS / "halfstep13_soft.toml"


def _synthesize(problem, **kwargs):
    """``flexitraj.ocp.synthesis.synthesize(problem, **kwargs)``."""
    import flexitraj                                          # noqa: F401  (first)
    from flexitraj.ocp.synthesis import synthesize  # (imported before flexitraj.reference.trajectory)
    return synthesize(problem, **kwargs)


# ------------------------------------------------------------------------------- paths
@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The repository's root (``ROOT``)."""
    return ROOT


@pytest.fixture(scope="session")
def problems_dir() -> Path:
    """``problems/`` (``PROBLEMS``)."""
    return PROBLEMS


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """``tests/data`` (``DATA``)."""
    return DATA


# --------------------------------------------------------------------------- arm2 (AE)
@pytest.fixture(scope="session")
def arm():
    """``(problem, model)``: problems/arm2.toml with its elbow AE, and its model
    (analysis, architecture, results and plots tests)."""
    import flexitraj as ft
    problem = ft.load_problem(PROBLEMS / "arm2.toml", overrides=['joints.elbow.type="AE"'])
    return problem, ft.build_model(problem.robot)


# -------------------------------------------------------------------------- halfstep13
@pytest.fixture(scope="session")
def halfstep13_problem():
    """problems/halfstep13.toml (its default grid, N = 50)."""
    import flexitraj as ft
    return ft.load_problem(HALFSTEP13)


@pytest.fixture(scope="session")
def halfstep13_model(halfstep13_problem):
    """``build_model`` of halfstep13's robot: the plant (its true elasticity)."""
    import flexitraj as ft
    return ft.build_model(halfstep13_problem.robot)


@pytest.fixture(scope="session")
def halfstep13_rigid(halfstep13_problem, halfstep13_model):
    """halfstep13's rigid reference on its default grid (ocp, simulation, control
    tests). ``plant_model`` only sets the model the reference is expressed over
    (``Reference.model``); the NLP is that of ``synthesize(problem, reference="rigid")``."""
    return _synthesize(halfstep13_problem, reference="rigid", plant_model=halfstep13_model)


@pytest.fixture(scope="session")
def halfstep13_elastic(halfstep13_problem, halfstep13_rigid):
    """halfstep13's elastic reference, warm-started from the rigid one."""
    return _synthesize(halfstep13_problem, reference="elastic", warm_start=halfstep13_rigid)


@pytest.fixture(scope="session")
def halfstep13_rigid_on(halfstep13_model):
    """``get(intervals)``: halfstep13's rigid reference on ``intervals`` intervals
    (``transcription.intervals`` overridden), solved once per run for each grid (N = 12:
    control and MuJoCo-law tests)."""
    import flexitraj as ft
    cache = {}

    def get(intervals: int):
        if intervals not in cache:
            p = ft.load_problem(HALFSTEP13, overrides={"transcription.intervals": intervals})
            cache[intervals] = _synthesize(p, reference="rigid", plant_model=halfstep13_model)
        return cache[intervals]

    return get


# --------------------------------------------------------------------- halfstep13_soft
@pytest.fixture(scope="session")
def soft_problem():
    """problems/halfstep13_soft.toml (LE sole joints)."""
    import flexitraj as ft
    return ft.load_problem(HALFSTEP13_SOFT)


@pytest.fixture(scope="session")
def soft_model(soft_problem):
    """``build_model`` of halfstep13_soft's robot."""
    import flexitraj as ft
    return ft.build_model(soft_problem.robot)


@pytest.fixture(scope="session")
def soft_rigid(soft_problem, soft_model):
    """halfstep13_soft's rigid reference (as :func:`halfstep13_rigid`)."""
    return _synthesize(soft_problem, reference="rigid", plant_model=soft_model)


@pytest.fixture(scope="session")
def soft_elastic(soft_problem, soft_rigid):
    """halfstep13_soft's elastic reference, warm-started from the rigid one."""
    return _synthesize(soft_problem, reference="elastic", warm_start=soft_rigid)


# --------------------------------------------------------------------- walk13, two steps
@pytest.fixture(scope="session")
def walk13_two_steps():
    """``(problem, {"rigid": ..., "elastic": ...})``: problems/walk13.toml with two steps
    and 8 intervals per single support, its rigid walk and its elastic walk warm-started
    from it (tests/ocp/test_walk_solved.py, tests/simulation/test_walk_simulation.py)."""
    import flexitraj as ft
    from flexitraj.ocp.walking import synthesize_walk
    problem = ft.load_problem(PROBLEMS / "walk13.toml",
                              overrides=["task.steps=2", "transcription.intervals=8"])
    rigid = synthesize_walk(problem, reference="rigid")
    elastic = synthesize_walk(problem, reference="elastic", warm_start=rigid)
    return problem, {"rigid": rigid, "elastic": elastic}
