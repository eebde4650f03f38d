"""The initial guess of a rigid reference (``[solver] initial_guess``).

The coarse guess (the same reference on a quarter of the intervals first) reaches the
blend's optimum -- same objective to IPOPT's tolerance, same motion on a 1 ms grid --
in fewer fine-grid iterations, and records the coarse solve in the stats. Measured on
halfstep13_rigid (N = 25): 48 iterations from the blend, 15 (+ 39 on 8 intervals) from
the coarse guess.
"""
from __future__ import annotations

import numpy as np
import pytest

import flexitraj as ft
from flexitraj.ocp.synthesis import coarse_intervals

from paths import PROBLEMS


def test_coarse_intervals():
    assert coarse_intervals(25) == 8 and coarse_intervals(50) == 12
    assert coarse_intervals(200) == 50 and coarse_intervals(9) == 8


@pytest.fixture(scope="module")
def both():
    out = {}
    for guess in ("blend", "coarse"):
        p = ft.load_problem(PROBLEMS / "halfstep13_rigid.toml",
                            overrides={"solver.initial_guess": guess})
        out[guess] = ft.synthesize(p, reference="rigid")
    return out


def test_coarse_guess_same_optimum_fewer_iterations(both):
    b, c = both["blend"], both["coarse"]
    assert b.success and c.success
    assert "coarse_iterations" not in b.stats
    assert c.stats["coarse_intervals"] == coarse_intervals(c.intervals)
    assert c.stats["coarse_iterations"] > 0
    assert abs(c.stats["objective"] - b.stats["objective"]) <= 1e-6 * b.stats["objective"]
    assert c.stats["iterations"] < b.stats["iterations"] / 2, (c.stats["iterations"],
                                                               b.stats["iterations"])
    t = np.linspace(0.0, b.duration, int(round(b.duration / 1e-3)) + 1)
    dq = np.abs(b.sample(t).q - c.sample(t).q).max()
    assert dq < 1e-4, dq


def test_solver_timing_recorded(both):
    tm = both["coarse"].stats["timing"]
    assert set(tm) >= {"functions", "solver"}
    assert 0 < tm["functions"] < both["coarse"].stats["solve_time"]
