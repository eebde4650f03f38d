"""Grid convergence of the elastic reference of problems/halfstep13.toml (README,
``## Convergence``; the full table: ``python benchmarks/convergence.py``).

On N = 25 and 2N = 50 intervals the rigid reference is solved, the elastic one
warm-started from it, and the elastic reference is simulated on the true elastic plant:
its peak ``|u°|`` and the closed-loop max ZMP error must agree within 10 % between N and
2N (before the C³ link motion and the motor side in the NLP they grew with the grid:
2.29 -> 4.03 V and 2.64 -> 4.61 mm). The NLP's own ``u°`` (at the points) must approach
the exact motor pass over the same ``q°`` as the grid is refined.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import flexitraj as ft
from flexitraj.analysis import tracking_metrics
from flexitraj.dynamics import build_model

ROOT = Path(__file__).resolve().parents[1]
HALFSTEP = ROOT / "problems" / "halfstep13.toml"


@pytest.fixture(scope="module")
def grids():
    problem = ft.load_problem(HALFSTEP)
    true = build_model(problem.robot)
    rigid_model = build_model(problem.robot.rigid())
    out = {}
    for N in (25, 50):
        rigid = ft.synthesize(problem, reference="rigid", intervals=N, rigid_model=rigid_model,
                              model=true)
        elastic = ft.synthesize(problem, reference="elastic", intervals=N, warm_start=rigid,
                                model=true)
        run = ft.simulate(problem, elastic, model=true)
        t = np.linspace(0.0, elastic.duration, 751)
        u = elastic.sample(t).u
        out[N] = {"ref": elastic, "u_peak": float(np.abs(u).max()),
                  "du_max": float(np.abs(np.diff(u, axis=0)).max()),
                  "metrics": tracking_metrics(elastic, run)}
    print("\nhalfstep13 elastic: " + "; ".join(
        f"N = {N}: peak u° {r['u_peak']:.4f} V, max Δu° {r['du_max']:.4f} V/ms, "
        f"max ZMP error {1e3 * r['metrics']['zmp_error_max']:.3f} mm, NLP-exact u° gap "
        f"{r['ref'].stats['motor_side_gap']:.2e} V" for N, r in out.items()))
    return out


@pytest.mark.slow
def test_peak_voltage_holds_when_the_grid_is_refined(grids):
    a, b = grids[25]["u_peak"], grids[50]["u_peak"]
    assert abs(b - a) <= 0.10 * b, (a, b)


@pytest.mark.slow
def test_elastic_zmp_error_holds_when_the_grid_is_refined(grids):
    a, b = (grids[N]["metrics"]["zmp_error_max"] for N in (25, 50))
    assert grids[50]["metrics"]["success"]
    assert abs(b - a) <= 0.10 * b, (a, b)


@pytest.mark.slow
def test_nlp_motor_side_approaches_the_exact_pass(grids):
    """u° of the NLP (deflections by exact steps, load rate from the spline of the load)
    against the exact inverse dynamics through the springs over the same q°."""
    gap = [grids[N]["ref"].stats["motor_side_gap"] for N in (25, 50)]
    peak = grids[50]["u_peak"]
    assert gap[1] < gap[0] / 2, gap                      # at least first order
    assert gap[1] < 0.05 * peak, (gap, peak)
