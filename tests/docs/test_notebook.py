"""Execute notebooks/rigid_vs_elastic.ipynb headless (coarse grid) and check its results.

The notebook reads its parameters from FLEXITRAJ_NB_* environment variables and, when
FLEXITRAJ_NB_SUMMARY is set, its last cell writes a JSON summary of the key objects
(`table`, `sensitivity`, `estimate_study`), which this test reads.

Cost: about 35 s with a warm compilation cache (~/.cache/flexitraj), about 80 s on the
first run of the configuration (the C code of the optimizer and simulator is compiled).
Needs nbclient, nbformat, ipykernel and pandas (the notebook's optional dependencies).
"""
from __future__ import annotations

import json
import sys
import time

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")
pytest.importorskip("pandas")

from paths import PROBLEMS, ROOT
NOTEBOOK = ROOT / "notebooks" / "rigid_vs_elastic.ipynb"

SCALES = [0.5, 1.0, 2.0]
ESTIMATES = [0.8, 1.0, 1.2]
CELL_TIMEOUT = 900        # s; the first run of a configuration compiles C code


@pytest.fixture(scope="module")
def summary(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("notebook")
    # a "python3" kernel that runs THIS interpreter (an installed kernelspec may name
    # another python on PATH)
    spec = tmp / "jupyter" / "kernels" / "python3"
    spec.mkdir(parents=True)
    (spec / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "Python 3", "language": "python"}))
    out = tmp / "summary.json"
    env = {"JUPYTER_PATH": str(tmp / "jupyter"),
           "FLEXITRAJ_NB_PROBLEM": str(PROBLEMS / "halfstep13.toml"),
           "FLEXITRAJ_NB_INTERVALS": "12",
           "FLEXITRAJ_NB_SCALES": ",".join(map(str, SCALES)),
           "FLEXITRAJ_NB_ESTIMATES": ",".join(map(str, ESTIMATES)),
           "FLEXITRAJ_NB_VERBOSE": "0",
           "FLEXITRAJ_NB_IDENT_DURATION": "2.0",
           "FLEXITRAJ_NB_SUMMARY": str(out)}
    mp = pytest.MonkeyPatch()
    for k, v in env.items():
        mp.setenv(k, v)
    mp.delenv("FLEXITRAJ_NB_RESULTS", raising=False)
    try:
        nb = nbformat.read(NOTEBOOK, as_version=4)
        client = nbclient.NotebookClient(nb, timeout=CELL_TIMEOUT, kernel_name="python3",
                                         resources={"metadata": {"path": str(NOTEBOOK.parent)}})
        t0 = time.perf_counter()
        client.execute()
        wall = time.perf_counter() - t0
    finally:
        mp.undo()
    data = json.loads(out.read_text())
    data["_wall"] = wall
    data["_nb"] = nb
    return data


def test_committed_notebook_has_no_outputs():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(nb)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None, \
                "commit the notebook with outputs cleared (python notebooks/make_notebook.py)"
    params = [c for c in nb.cells if "parameters" in c.metadata.get("tags", [])]
    assert len(params) == 1
    for name in ("PROBLEM", "INTERVALS", "STIFFNESS_SCALES", "ESTIMATES"):
        assert f"{name} =" in params[0].source


def test_executes_and_shows_figures(summary):
    nb = summary["_nb"]
    images = sum("image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code"
                 for o in c.outputs)
    # overlay + 2 x 9 standard figures + 2 study figures
    assert images >= 21, images
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
              if o.output_type == "error"]
    assert not errors
    assert summary["parameters"]["intervals"] == 12
    assert summary["statuses"] == {"rigid": "Solve_Succeeded", "elastic": "Solve_Succeeded"}


def test_table(summary):
    tab = summary["table"]
    assert tab["index_name"] == "metric"
    assert tab["columns"] == ["label", "unit", "rigid", "elastic"]
    rows = tab["rows"]
    for key in ("zmp_error_max", "zmp_error_rms", "q_error_max", "theta_error_max",
                "zmp_excursion_max", "time_outside"):
        assert key in rows
    assert rows["zmp_error_max"]["unit"] == "m"
    # the elastic reference keeps the ZMP inside the foot and follows its ZMP° closely.
    # (The seed's exit of the rigid reference from the foot held for the earlier, more
    # violent half step; the human-like one -- trunk within 0.1 rad, no ZMP° jumps at the
    # ends -- keeps it inside on halfstep13: docs/optimal-control.md, "Convergence".)
    assert rows["zmp_excursion_max"]["rigid"] >= rows["zmp_excursion_max"]["elastic"]
    assert rows["zmp_excursion_max"]["elastic"] == 0.0
    assert rows["zmp_error_max"]["elastic"] < 0.1 * rows["zmp_error_max"]["rigid"]


def _by_scale(rows, kind, key):
    return [r[key] for r in sorted((r for r in rows if r["kind"] == kind),
                                   key=lambda r: r["scale"])]


def test_stiffness_sensitivity(summary):
    sens = summary["sensitivity"]
    assert {"scale", "kind", "zmp_error_max", "q_error_max"} <= set(sens["columns"])
    rows = sens["rows"]
    print("\nsensitivity:", [(r["scale"], r["kind"], r["zmp_error_max"], r["zmp_excursion_max"],
                              r["q_error_max"], r["zmp_error_rms"]) for r in rows])
    assert sorted({r["scale"] for r in rows}) == SCALES
    assert {r["kind"] for r in rows} == {"rigid", "elastic"}
    assert len(rows) == 2 * len(SCALES)
    assert all(r["success"] for r in rows)

    def decreasing(v):          # strictly, as the stiffness (the scale) grows
        return all(a > b for a, b in zip(v, v[1:]))

    # The rigid reference's deviation grows as the stiffness falls. Measured over the
    # whole motion (RMS of |ZMP − ZMP°|, max |q° − q| ~ 1/C) it is monotone. The PEAK
    # |ZMP − ZMP°| was not while ZMP° jumped at the start and the end of the step (N = 12:
    # 173, 193, 156 mm at s = 0.5, 1, 2); with the ZMP-rate term it is (152, 82, 32 mm;
    # on the current half step, with the swing foot's lift-off and the interior-only
    # crackle term, 103, 40, 28 mm), and only the softest robot's ZMP leaves the foot (by
    # 55 mm, now 16 mm; none at s = 1, 2).
    assert decreasing(_by_scale(rows, "rigid", "q_error_max"))
    assert decreasing(_by_scale(rows, "rigid", "zmp_error_rms"))
    exc = _by_scale(rows, "rigid", "zmp_excursion_max")
    assert all(a >= b for a, b in zip(exc, exc[1:])) and exc[0] > exc[-1]
    # the elastic reference, rebuilt with the true elasticity, beats the rigid one at
    # every stiffness
    for key in ("zmp_error_max", "zmp_error_rms", "q_error_max"):
        for r, e in zip(_by_scale(rows, "rigid", key), _by_scale(rows, "elastic", key)):
            assert e < 0.5 * r, (key, r, e)
    for r, e in zip(_by_scale(rows, "rigid", "zmp_error_max"),
                    _by_scale(rows, "elastic", "zmp_error_max")):
        assert e < 0.1 * r
    assert max(_by_scale(rows, "elastic", "zmp_excursion_max")) == 0.0


def test_estimate_study(summary):
    est = summary["estimate_study"]
    assert {"estimate", "zmp_error_max", "q_error_max"} <= set(est["columns"])
    rows = {r["estimate"]: r for r in est["rows"]}
    assert sorted(rows) == ESTIMATES
    assert all(r["success"] for r in rows.values())
    rigid = summary["table"]["rows"]
    exact = rows[1.0]
    for e, r in rows.items():
        if e != 1.0:        # a wrong estimate is worse than the exact one...
            assert r["zmp_error_max"] > 2 * exact["zmp_error_max"]
            assert r["q_error_max"] > exact["q_error_max"]
        # ... and (within +-20 %) still better than ignoring the springs
        assert r["zmp_error_max"] < rigid["zmp_error_max"]["rigid"]
        assert r["q_error_max"] < rigid["q_error_max"]["rigid"]
    # the exact estimate reproduces the main elastic reference
    assert exact["zmp_error_max"] == pytest.approx(rigid["zmp_error_max"]["elastic"], rel=1e-3)
    assert exact["zmp_error_max"] < 0.1 * rigid["zmp_error_max"]["rigid"]


def test_laws_study(summary):
    laws = summary["laws_study"]
    rows = laws["rows"]
    assert len(rows) == 4 * 2 * len(ESTIMATES)
    assert {r["law"] for r in rows} == {"pd", "pd+torque", "tvlqr", "pd+zmp"}
    assert all(r["success"] for r in rows)
    # the pd law on the elastic reference is the estimate study's run
    est = {r["estimate"]: r for r in summary["estimate_study"]["rows"]}
    for r in rows:
        if r["law"] == "pd" and r["reference"] == "elastic":
            assert r["max_zmp_error_m"] == pytest.approx(est[r["estimate"]]["zmp_error_max"],
                                                         rel=1e-12)


def test_identification_loop(summary):
    """The springs identified from 2 s of excitation (noise 1e-5 rad) are the true ones
    (10 % stiffer, 20 % more damped than the file) where identified; the elastic
    reference built with them tracks as well as the one built with the true values,
    better than the one built with the file's."""
    ident = summary["identification"]
    true = ident["true"]
    found = [nm for nm, j in ident["joints"].items() if j["identified"]]
    assert {"r_knee", "r_hip_y"} <= set(found)
    for nm in found:
        assert ident["joints"][nm]["stiffness"] == pytest.approx(true[nm]["stiffness"], rel=0.01)
    zmp = ident["zmp_error_max"]
    assert zmp["identified"] <= 1.1 * zmp["true values"]
    assert zmp["identified"] < zmp["nominal (file)"]


def test_platform_study(summary):
    """On the moving deck the elastic reference planned with its motion follows its ZMP°
    within millimetres; planned as if the deck stood still it is off by centimetres."""
    study = summary["platform"]
    assert set(study) == {"aware", "blind"}
    assert study["aware"]["zmp_error_max"] < 5e-3
    assert study["blind"]["zmp_error_max"] > 10 * study["aware"]["zmp_error_max"]


def test_elastic_floor_study(summary):
    """On the compliant floor the deck sinks under the robot (6.4 mm statically) and
    rocks with the step; the aware elastic reference follows its ZMP° within
    millimetres, the blind one is off by centimetres."""
    study = summary["elastic_floor"]
    assert set(study) == {"aware", "blind"}
    assert study["aware"]["heave_mm"] > 6.0
    assert study["aware"]["zmp_error_max"] < 5e-3
    assert study["blind"]["zmp_error_max"] > 10 * study["aware"]["zmp_error_max"]
