"""Generate ``notebooks/rigid_vs_elastic.ipynb`` (outputs cleared, stable cell ids).

The notebook is written from this script so that its source stays reviewable as
plain Python: edit the cells here, then run

    python notebooks/make_notebook.py

and commit both files. The notebook is executed headless by
``tests/docs/test_notebook.py`` (coarse grid, parameters from environment variables).
"""
from __future__ import annotations

from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = Path(__file__).resolve().parent
OUT = HERE / "rigid_vs_elastic.ipynb"

CELLS: list[tuple[str, str] | tuple[str, str, list[str]]] = []


def md(text: str) -> None:
    CELLS.append(("markdown", text.strip("\n")))


def code(text: str, tags: list[str] | None = None) -> None:
    CELLS.append(("code", text.strip("\n"), tags or []))


# ---------------------------------------------------------------------------------------
md(r"""
# Rigid vs elastic reference on the elastic humanoid

A rigid reference (every spring taken as rigid: `θ° = q°`, `u° = τ_r°`) and an elastic
reference (the springs known: `q°, θ°, ξ°, u° = τ_i°` satisfying eqs. 14–17) are
synthesized for the same half step and both are tracked, in closed loop, by the **true**
elastic robot under `u = u° + Kp (θ° − θ) + Kv (θ̇° − θ̇)`. Then two small sensitivity
studies: how the picture changes with the true robot's stiffness, and with an elastic
reference built from a wrong estimate of the elasticity.

**Parameters** (next cell; each can also be set by an environment variable, which wins):

| parameter | environment variable | meaning |
|---|---|---|
| `PROBLEM` | `FLEXITRAJ_NB_PROBLEM` | problem file (relative to the repository root or the working folder) |
| `INTERVALS` | `FLEXITRAJ_NB_INTERVALS` | collocation intervals N of every reference |
| `STIFFNESS_SCALES` | `FLEXITRAJ_NB_SCALES` (comma list) | factors on the TRUE robot's C and Bxi |
| `ESTIMATES` | `FLEXITRAJ_NB_ESTIMATES` (comma list) | `reference.elasticity_estimate` values |
| `RESULTS` | `FLEXITRAJ_NB_RESULTS` | a `flexitraj compare` run folder to load instead of optimising |
| `VERBOSE` | `FLEXITRAJ_NB_VERBOSE` (0/1) | IPOPT progress of the two main references |
| | `FLEXITRAJ_NB_IDENT_DURATION` | seconds of excitation of the identification section (4) |
| | `FLEXITRAJ_NB_SUMMARY` | if set, the last cell writes a JSON summary there |

**Results kept in variables** (for further work in the notebook):

* `problem`, `model` — the problem and the generated model of the true robot;
* `refs`, `sims`, `metrics` — dicts keyed `"rigid"`, `"elastic"`: the references, their
  closed-loop simulations on the true robot and `flexitraj.analysis.metrics.tracking_metrics`;
* `table` — pandas DataFrame of the comparison: index `metric` (the key of
  `tracking_metrics`), columns `label`, `unit`, `rigid`, `elastic` (SI units);
* `sensitivity` — DataFrame, one row per (stiffness scale, reference kind): columns
  `scale`, `kind`, `zmp_error_max` [m], `q_error_max` [rad], `zmp_error_rms` [m],
  `zmp_excursion_max` [m], `success`;
* `estimate_study` — DataFrame, one row per estimate: columns `estimate`,
  `zmp_error_max` [m], `q_error_max` [rad], `zmp_error_rms` [m], `zmp_excursion_max` [m],
  `success`;
* `laws_study` — DataFrame, one row per control law × reference × estimate: the columns
  of `laws.csv` (`law`, `reference`, `estimate`, `max_zmp_error_m`, ...);
* `deck`, `deck_refs`, `deck_sims`, `platform_study` — the deck problem, its elastic
  references planned `"aware"` and `"blind"`, their runs on the moving deck and their
  metrics (index `plan`; `zmp_error_max` [m], `time_outside` [s], ...);
* `floor_deck`, `floor_refs`, `floor_sims`, `floor_study` — the same on the compliant
  floor (`halfstep13_elastic_floor`: a deck on springs that the robot moves), and the
  deck's own motion in each run (`floor_study`'s `heave_mm`, `roll_mrad`, `pitch_mrad`);
* `run`, `ident`, `identification` — the excitation run, the identification result and a
  DataFrame of the elastic references built with the true, identified and nominal
  springs (index `built with`; `zmp_error_max` [m], `q_error_max` [rad]).

pandas is needed by this notebook only (`pip install pandas`).
""")

code(r"""
# Parameters (environment variables FLEXITRAJ_NB_* override them: see the table above)
PROBLEM = "problems/halfstep13.toml"
INTERVALS = 25
STIFFNESS_SCALES = [0.5, 1, 2, 4]
ESTIMATES = [0.6, 0.8, 1.0, 1.2, 1.4]
RESULTS = None        # e.g. "results/halfstep13/compare-20250101-120000-abcdef"
VERBOSE = True
""", tags=["parameters"])

code(r"""
import dataclasses
import json
import os
import time
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.ticker import FormatStrFormatter, NullFormatter
from IPython.display import Markdown, display

import flexitraj as ft
from flexitraj import plots
from flexitraj.analysis.metrics import comparison_table, to_markdown, tracking_metrics
from flexitraj.model.report import structure_text
from flexitraj.simulation.simulator import simulate

%matplotlib inline


def _floats(text):
    return [float(v) for v in text.replace(";", ",").split(",") if v.strip()]


_env = os.environ.get
PROBLEM = _env("FLEXITRAJ_NB_PROBLEM") or PROBLEM
INTERVALS = int(_env("FLEXITRAJ_NB_INTERVALS") or INTERVALS)
STIFFNESS_SCALES = _floats(_env("FLEXITRAJ_NB_SCALES")) if _env("FLEXITRAJ_NB_SCALES") \
    else [float(s) for s in STIFFNESS_SCALES]
ESTIMATES = _floats(_env("FLEXITRAJ_NB_ESTIMATES")) if _env("FLEXITRAJ_NB_ESTIMATES") \
    else [float(e) for e in ESTIMATES]
RESULTS = _env("FLEXITRAJ_NB_RESULTS") or RESULTS
VERBOSE = VERBOSE if _env("FLEXITRAJ_NB_VERBOSE") is None else _env("FLEXITRAJ_NB_VERBOSE") not in ("", "0", "false", "no")
SUMMARY = _env("FLEXITRAJ_NB_SUMMARY")

# the repository root: the first folder up from here that holds problems/
ROOT = next((p for p in (Path.cwd(), *Path.cwd().parents) if (p / "problems").is_dir()), Path.cwd())


def _resolve(path):
    path = Path(path).expanduser()
    if path.is_absolute() or path.exists():
        return path.resolve()
    return (ROOT / path).resolve()


t_start = time.perf_counter()
timings = {}
print(f"flexitraj {ft.__version__}; "
      + (f"results {RESULTS}" if RESULTS else f"problem {PROBLEM}, N = {INTERVALS}")
      + f"; stiffness scales {STIFFNESS_SCALES}, estimates {ESTIMATES}")
""")

md(r"""
## The problem and the generated model

The model is generated symbolically for this problem's assignment of joint types
(AE / LE / AR / LR): the structure below lists the joints of each type, the layout of
the state `x = (q, dq, θ, θ̇)` and the input `u`, and the equation blocks (14)–(17).
""")

code(r"""
def load_compare(folder):
    # the two runs {kind: RunRecord} of a `flexitraj compare` folder (its siblings
    # <folder>-rigid and <folder>-elastic); references rebuilt exactly (exact=True)
    folder = _resolve(folder)
    runs = (ft.load(folder).meta.get("info") or {}).get("runs") or {}
    records = {}
    for kind in ("rigid", "elastic"):
        candidates = [folder.parent / f"{folder.name}-{kind}"]
        if kind in runs:
            candidates += [Path(runs[kind]), ROOT / runs[kind]]
        path = next((p for p in candidates if (p / "meta.json").is_file()), None)
        if path is None:
            raise FileNotFoundError(f"{folder}: no {kind} run next to it")
        records[kind] = ft.load(path, exact=True)
    return records


if RESULTS:
    records = load_compare(RESULTS)
    problem = records["rigid"].problem           # the saved copy of the problem file
    problem_file = None
    print(f"loaded {', '.join(str(r.folder) for r in records.values())}")
else:
    records = None
    problem_file = _resolve(PROBLEM)
    problem = ft.load_problem(problem_file)
model = ft.build_model(problem.robot)            # the TRUE robot (the plant)
print(structure_text(model))
""")

md(r"""
## The two references

The rigid reference is solved first; the elastic one is warm-started from it (the rigid
robot is the `C → ∞` limit). With `VERBOSE`, IPOPT prints its iterations. When `RESULTS`
names a `flexitraj compare` folder, both references (and their simulations) are loaded
from it instead.
""")

code(r"""
t0 = time.perf_counter()
if records is not None:
    refs = {kind: rec.reference for kind, rec in records.items()}
else:
    refs = {}
    refs["rigid"] = ft.synthesize(problem, reference="rigid", intervals=INTERVALS, verbose=VERBOSE)
    refs["elastic"] = ft.synthesize(problem, reference="elastic", intervals=INTERVALS,
                                    warm_start=refs["rigid"], verbose=VERBOSE)
timings["references"] = time.perf_counter() - t0
N = refs["rigid"].intervals                       # the studies below use the same grid
for kind, ref in refs.items():
    st = ref.stats
    print(f"{kind:8s} reference: {ref.status}, N = {ref.intervals}, "
          f"{st.get('iterations')} iterations, objective {st.get('objective', float('nan')):.6g}")
""")

md(r"""
## Closed loop on the true elastic robot

Both references are tracked by the true plant (the problem's robot, with its true `C`,
`Bxi`), sampled every `dt` with zero-order hold, starting from the static equilibrium.
""")

code(r"""
t0 = time.perf_counter()
sims = {}
for kind, ref in refs.items():
    saved = records[kind].simulation if records is not None else None
    sims[kind] = saved if saved is not None else simulate(problem, ref, model=model)
metrics = {kind: tracking_metrics(refs[kind], sims[kind], foot=problem.robot.foot) for kind in refs}
timings["simulations"] = time.perf_counter() - t0
for kind, m in metrics.items():
    print(f"{kind:8s} reference: simulation success {m['success']}, "
          f"max |ZMP - ZMP°| {1e3 * m['zmp_error_max']:.1f} mm, "
          f"max |q° - q| {1e3 * m['q_error_max']:.3f} mrad, "
          f"ZMP outside the foot {m['time_outside']:.3f} s")
""")

md(r"""
## Figures

The ZMP of the elastic robot under both references, then the seed's figures (Figs. 7–13,
the link tracking error and a stick figure) for each reference. Reference curves are
dashed (`°`), simulated curves solid.
""")

code(r"""
display(plots.plot_zmp_paths({f"{k} reference": s for k, s in sims.items()},
                             foot=problem.robot.foot,
                             title=f"{problem.name}: ZMP of the elastic robot"))
""")

code(r"""
for kind in refs:
    display(Markdown(f"### {kind.capitalize()} reference"))
    for name, fig in plots.standard_figures(refs[kind], sims[kind], problem=problem).items():
        display(fig)
""")

md(r"""
## The robot in 3D

`ft.view` draws both references (see-through) and the two robots simulated under them in
one interactive 3D scene (drag to turn; the page's buttons play, pause, set the speed and
the time): one self-contained page, shown here in a frame; `ft.view(..., out="view.html")`
writes it to a file that opens offline in any browser. It needs meshcat (the `view`
extra).
""")

code(r"""
try:
    view = ft.view(runs={kind: (refs[kind], sims[kind]) for kind in refs}, problem=problem)
except ImportError as exc:      # no meshcat
    view = None
    print(exc)
view
""")

md(r"""
## Comparison table

`table` (SI units: rad, m, s, V) — the same metrics as `flexitraj compare`.
""")

code(r"""
table = pd.DataFrame(comparison_table(metrics)).set_index("metric")
table
""")

md(r"""
## Sensitivity to the true stiffness

Every elastic joint's stiffness **and** damping of the TRUE robot are scaled by `s`
(`problem.robot.scaled_elasticity(s)`). The rigid reference is the same for every `s`
(it ignores the springs); the elastic reference is rebuilt for each `s` with the true
elasticity (estimate 1). Both are simulated on the scaled robot.

`zmp_error_max` is a peak: it is set mostly by the fast ZMP° transients at the start and
the end of the step, where the springs ring; `zmp_error_rms` and `q_error_max` measure
the whole motion (dashed: RMS).
""")

code(r"""
def _row(ref, sim, foot):
    m = tracking_metrics(ref, sim, foot=foot)
    return {"zmp_error_max": m["zmp_error_max"], "q_error_max": m["q_error_max"],
            "zmp_error_rms": m["zmp_error_rms"], "zmp_excursion_max": m["zmp_excursion_max"],
            "success": bool(sim.success)}


t0 = time.perf_counter()
rows = []
for s in STIFFNESS_SCALES:
    true_s = dataclasses.replace(problem, robot=problem.robot.scaled_elasticity(s))
    true_s = dataclasses.replace(true_s, reference=dataclasses.replace(
        true_s.reference, elasticity_estimate=1.0))          # the exact elasticity
    plant = ft.build_model(true_s.robot)
    ref_s = ft.synthesize(true_s, reference="elastic", intervals=N, warm_start=refs["rigid"],
                          estimate_model=plant)
    for kind, ref in (("rigid", refs["rigid"]), ("elastic", ref_s)):
        sim = simulate(true_s, ref, model=plant)
        rows.append({"scale": float(s), "kind": kind, **_row(ref, sim, problem.robot.foot)})
    print(f"scale {s:g}: done ({time.perf_counter() - t0:.1f} s)")
sensitivity = pd.DataFrame(rows)
timings["sensitivity"] = time.perf_counter() - t0
sensitivity
""")

code(r"""
def study_figure(df, x, xlabel, title, *, logx=False, baseline=None):
    # two panels: max (solid) and RMS (dashed) ZMP deviation [mm]; max |q° − q| [mrad]
    fig = plots.new_figure(9.0, 3.8)
    ax_z, ax_q = fig.subplots(1, 2)
    groups = df.groupby("kind", sort=False) if "kind" in df else [("elastic", df)]
    for k, (kind, d) in enumerate(groups):
        d = d.sort_values(x)
        color = {"rigid": "C1", "elastic": "C0"}.get(kind, f"C{k}")
        ax_z.plot(d[x], 1e3 * d["zmp_error_max"], "o-", color=color, label=f"{kind} ref., max")
        ax_z.plot(d[x], 1e3 * d["zmp_error_rms"], "s--", color=color, ms=4, lw=1,
                  label=f"{kind} ref., RMS")
        ax_q.plot(d[x], 1e3 * d["q_error_max"], "o-", color=color, label=f"{kind} ref.")
    if baseline is not None:
        ax_z.axhline(1e3 * baseline["zmp_error_max"], color="C1", ls=":", label="rigid ref., max")
        ax_q.axhline(1e3 * baseline["q_error_max"], color="C1", ls=":", label="rigid ref.")
    for ax, ylabel in ((ax_z, "|ZMP − ZMP°| [mm]"), (ax_q, "max |q° − q| [mrad]")):
        if logx:
            ax.set_xscale("log", base=2)
        ax.set_xticks(sorted(df[x].unique()))
        ax.xaxis.set_major_formatter(FormatStrFormatter("%g"))
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_yscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(True, which="both", alpha=0.35)
        ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=11)
    return fig


display(study_figure(sensitivity, "scale", "stiffness and damping scale s of the true robot",
                     "Tracking on the true robot vs its elasticity", logx=True))
""")

md(r"""
## A wrong estimate of the elasticity

The elastic reference is built with `C, Bxi` = estimate × true values
(`load_problem(..., overrides=["reference.elasticity_estimate=e"])`) and simulated on the
TRUE robot. Dotted: the rigid reference on the same robot.
""")

code(r"""
def with_estimate(e):
    # the problem whose elastic reference uses C, Bxi = e x the true values
    if problem_file is not None:
        return ft.load_problem(problem_file, overrides=[f"reference.elasticity_estimate={e}"])
    return dataclasses.replace(problem, reference=dataclasses.replace(
        problem.reference, elasticity_estimate=float(e)))


t0 = time.perf_counter()
rows = []
for e in ESTIMATES:
    ref_e = ft.synthesize(with_estimate(e), reference="elastic", intervals=N,
                          warm_start=refs["rigid"])
    sim = simulate(problem, ref_e, model=model)
    rows.append({"estimate": float(e), **_row(ref_e, sim, problem.robot.foot)})
    print(f"estimate {e:g}: done ({time.perf_counter() - t0:.1f} s)")
estimate_study = pd.DataFrame(rows)
timings["estimate_study"] = time.perf_counter() - t0
estimate_study
""")

code(r"""
display(study_figure(estimate_study, "estimate", "elasticity estimate (C, Bxi) / true",
                     "Elastic reference built with an estimate, on the true robot",
                     baseline=metrics["rigid"]))
""")

md(r"""
## Identifying the springs

The elastic reference needs `C` and `Bxi`. Here the true robot's springs are 10 % stiffer
and 20 % more damped than the problem file says (the file is a nominal guess). flexitraj
excites them about the standing posture (a multisine of the motor references, the ZMP
kept inside the foot), records the encoders with 1e-5 rad of noise and the voltages,
identifies `C` and `Bxi` by least squares on the motor equation (`flexitraj excite` and
`flexitraj identify` do the same from the command line), and builds the elastic
reference from the identified values (a joint not identified keeps the file's value).
Each reference is tracked by the true robot. docs/identification.md has the method and
the accuracy tables.
""")

code(r"""
from flexitraj.identification import excite, identify

IDENT_DURATION = float(_env("FLEXITRAJ_NB_IDENT_DURATION") or 4.0)
t0 = time.perf_counter()
truth = dataclasses.replace(problem, robot=problem.robot.with_joints([
    dataclasses.replace(j, stiffness=1.1 * j.stiffness, damping=1.2 * j.damping)
    if j.elastic else j for j in problem.robot.joints]))
run = excite(truth, duration=IDENT_DURATION, noise=1e-5)
ident = identify(problem, run.measurements, method="ls-motor")
display(Markdown(run.message + ". " + ident.message + "\n\n" + ident.table()))
display(plots.plot_identification(ident))
ident_rows = []
for label, robot in (("true values", truth.robot), ("identified", ident.robot(problem.robot)),
                     ("nominal (file)", problem.robot)):
    ref = ft.synthesize(truth, reference="elastic", intervals=N, warm_start=refs["rigid"],
                        estimate_model=ft.build_model(robot))
    m = tracking_metrics(ref, simulate(truth, ref), foot=problem.robot.foot)
    ident_rows.append({"built with": label, "zmp_error_max": m["zmp_error_max"],
                       "q_error_max": m["q_error_max"]})
identification = pd.DataFrame(ident_rows).set_index("built with")
timings["identification"] = time.perf_counter() - t0
identification
""")

md(r"""
## On a real floor (MuJoCo)

The same two references, tracked by the robot standing on a floor in MuJoCo
(`plant="mujoco-floor"`: the stance foot a free body with a box sole, friction 1, the
settled static equilibrium as initial state): stance-foot tilt and centre of pressure
(the measured ZMP). Then `problems/halfstep13_compliant.toml`, the same half step with
the six AE joints ten times softer, where the reference decides whether the robot
stands or falls. Skipped when mujoco is not installed.
""")

code(r"""
try:
    import mujoco  # noqa: F401
except ImportError:
    mujoco = None
    print("mujoco is not installed: pip install -e '.[mujoco]'")
if mujoco is not None:
    from flexitraj.analysis.metrics import floor_metrics
    t0 = time.perf_counter()
    floor = {k: simulate(problem, r, plant="mujoco-floor") for k, r in refs.items()}
    compliant = ft.load_problem(ROOT / "problems" / "halfstep13_compliant.toml")
    c_refs = {"rigid": ft.synthesize(compliant, reference="rigid", intervals=N)}
    c_refs["elastic"] = ft.synthesize(compliant, reference="elastic", intervals=N,
                                      warm_start=c_refs["rigid"])
    c_floor = {k: simulate(compliant, r, plant="mujoco-floor") for k, r in c_refs.items()}
    timings["floor"] = time.perf_counter() - t0
    for title, runs, rr, prob in (("the seed's robot", floor, refs, problem),
                                  ("AE joints 10x softer", c_floor, c_refs, compliant)):
        display(plots.plot_floor({f"{k} reference": v for k, v in runs.items()},
                                 foot=prob.robot.foot, title=f"On the floor: {title}"))
        display(Markdown(to_markdown(comparison_table(
            {k: floor_metrics(rr[k], v) for k, v in runs.items()}))))
""")

md(r"""
## Control laws for elastic joints

The same references tracked under each control law of `[control] law` (`pd`: the
seed's law; `pd+torque`: plus the series-elastic torque loop; `tvlqr`: time-varying LQR
designed on the estimated elastic model; `pd+zmp`: plus the stance-ankle ZMP
correction), for the rigid reference and the elastic reference of every estimate
(`flexitraj compare P --laws ... --estimates ... --out DIR` computes the same table on
the sweep engine). Grouped bars: max |ZMP − ZMP°| on a log scale.
""")

code(r"""
from flexitraj.sweep.law_comparison import markdown as laws_markdown

LAWS = (_env("FLEXITRAJ_NB_LAWS") or "pd,pd+torque,tvlqr,pd+zmp").split(",")
t0 = time.perf_counter()
law_rows = []
for e in ESTIMATES:
    p_e = with_estimate(e)
    ref_e = ft.synthesize(p_e, reference="elastic", intervals=N, warm_start=refs["rigid"])
    for law in LAWS:
        p_law = dataclasses.replace(p_e, control=dataclasses.replace(p_e.control, law=law))
        for kind, ref in (("rigid", refs["rigid"]), ("elastic", ref_e)):
            sim = simulate(p_law, ref, model=model)
            m = tracking_metrics(ref, sim, foot=problem.robot.foot)
            law_rows.append({"law": law, "reference": kind, "estimate": float(e), "push": "none",
                             "max_zmp_error_m": m["zmp_error_max"],
                             "rms_zmp_error_m": m["zmp_error_rms"],
                             "time_outside_s": m["time_outside"],
                             "max_link_error_rad": m["q_error_max"], "peak_u_V": m["u_peak"],
                             "success": bool(sim.success),
                             "time_simulate_s": sim.wall_time})
    print(f"estimate {e:g}: {len(LAWS)} laws done ({time.perf_counter() - t0:.1f} s)")
laws_study = pd.DataFrame(law_rows)
timings["laws_study"] = time.perf_counter() - t0
display(Markdown(laws_markdown(law_rows, LAWS, ESTIMATES)))
display(plots.plot_laws(law_rows, LAWS, ESTIMATES, title="Control laws on the true robot"))
""")

md(r"""
## On a moving deck

`problems/halfstep13_deck.toml` puts the stance foot on a ship-like deck that heaves
(2 cm at 0.3 Hz), rolls (2° at 0.25 Hz) and pitches (1.5° at 0.4 Hz) about a point 1 m
below the sole. The elastic reference is planned twice: with the deck's motion
(`[platform] reference = "aware"`), and as if the deck stood still (`"blind"`, the seed's
rigid-reference logic one level up). Both are tracked under pd on the moving deck; the
ZMP is relative to the deck ([docs/platform.md](../docs/platform.md)).
""")

code(r"""
t0 = time.perf_counter()
deck = ft.load_problem(ROOT / "problems" / "halfstep13_deck.toml")
deck_refs, deck_sims = {}, {}
for plan in ("aware", "blind"):
    p_plan = dataclasses.replace(deck, platform=dataclasses.replace(deck.platform, reference=plan))
    rigid_plan = ft.synthesize(p_plan, reference="rigid", intervals=N)
    deck_refs[plan] = ft.synthesize(p_plan, reference="elastic", intervals=N,
                                    warm_start=rigid_plan)
    deck_sims[plan] = simulate(deck, deck_refs[plan])      # on the moving deck
platform_study = pd.DataFrame([
    {"plan": plan, **{k: tracking_metrics(deck_refs[plan], sim, foot=deck.robot.foot)[k]
                      for k in ("zmp_error_max", "zmp_error_rms", "time_outside",
                                "zmp_excursion_max", "q_error_max")}}
    for plan, sim in deck_sims.items()]).set_index("plan")
timings["platform"] = time.perf_counter() - t0
display(plots.plot_platform(deck, {f"{plan} elastic reference": s for plan, s in deck_sims.items()}))
platform_study
""")

md(r"""
## On a compliant floor

`problems/halfstep13_elastic_floor.toml` puts the stance foot on a 60 kg deck held by
springs in heave, roll and pitch (`[platform] kind = "elastic"`): the deck moves with the
robot, so its coordinates are joints of the model (`platform_heave`, `platform_roll`,
`platform_pitch`, LE joints after the robot's own). An aware plan moves the deck on its
springs in the NLP; a blind one holds it still, as a rigid floor. Both elastic references
are tracked under pd on the sprung deck.
""")

code(r"""
t0 = time.perf_counter()
floor_deck = ft.load_problem(ROOT / "problems" / "halfstep13_elastic_floor.toml")
floor_refs, floor_sims, rows = {}, {}, []
for plan in ("aware", "blind"):
    p_plan = dataclasses.replace(floor_deck, platform=dataclasses.replace(floor_deck.platform,
                                                                          reference=plan))
    rigid_plan = ft.synthesize(p_plan, reference="rigid", intervals=N)
    floor_refs[plan] = ft.synthesize(p_plan, reference="elastic", intervals=N,
                                     warm_start=rigid_plan)
    sim = floor_sims[plan] = simulate(floor_deck, floor_refs[plan])
    m = tracking_metrics(floor_refs[plan], sim, foot=floor_deck.robot.foot)
    deck_q = {nm: sim.q[:, list(sim.joint_names).index(nm)] for nm in
              ("platform_heave", "platform_roll", "platform_pitch")}
    rows.append({"plan": plan, **{k: m[k] for k in ("zmp_error_max", "zmp_error_rms",
                                                     "time_outside", "q_error_max")},
                 "heave_mm": 1e3 * np.abs(deck_q["platform_heave"]).max(),
                 "roll_mrad": 1e3 * np.abs(deck_q["platform_roll"]).max(),
                 "pitch_mrad": 1e3 * np.abs(deck_q["platform_pitch"]).max()})
floor_study = pd.DataFrame(rows).set_index("plan")
timings["elastic_floor"] = time.perf_counter() - t0
display(plots.plot_platform(floor_deck, {f"{plan} elastic reference": s
                                         for plan, s in floor_sims.items()}))
floor_study
""")

md(r"""
## Summary
""")

code(r"""
timings["total"] = time.perf_counter() - t_start
rig, ela = metrics["rigid"], metrics["elastic"]
best = estimate_study.loc[estimate_study["zmp_error_max"].idxmin()]
lines = [
    f"* On the true robot the rigid reference leaves max |ZMP − ZMP°| = "
    f"{1e3 * rig['zmp_error_max']:.1f} mm (ZMP outside the foot for {rig['time_outside']:.3f} s), "
    f"the elastic one {1e3 * ela['zmp_error_max']:.1f} mm "
    f"({rig['zmp_error_max'] / max(ela['zmp_error_max'], 1e-12):.0f}× less); max |q° − q| "
    f"{1e3 * rig['q_error_max']:.2f} vs {1e3 * ela['q_error_max']:.3f} mrad.",
    "* Stiffness scales " + ", ".join(f"{s:g}" for s in STIFFNESS_SCALES) + ": rigid-reference "
    "max |q° − q| " + ", ".join(f"{1e3 * v:.2f}" for v in
                                sensitivity.query("kind == 'rigid'").sort_values("scale")["q_error_max"])
    + " mrad; RMS ZMP deviation " + ", ".join(f"{1e3 * v:.0f}" for v in
                                             sensitivity.query("kind == 'rigid'").sort_values("scale")["zmp_error_rms"])
    + " mm.",
    f"* Best estimate {best['estimate']:g} (max ZMP deviation {1e3 * best['zmp_error_max']:.1f} mm).",
    f"* Wall time {timings['total']:.0f} s.",
]
display(Markdown("\n".join(lines)))
""")

code(r"""
# Machine-readable summary for tests and scripts (only when FLEXITRAJ_NB_SUMMARY is set)
def _clean(v):
    if isinstance(v, (np.bool_, bool)):
        return bool(v)
    if isinstance(v, (np.integer, int)):
        return int(v)
    if isinstance(v, (np.floating, float)):
        return float(v) if np.isfinite(v) else None
    return v if v is None or isinstance(v, str) else str(v)


def _records(df):
    return [{k: _clean(v) for k, v in row.items()} for row in df.to_dict(orient="records")]


summary = {
    "parameters": {"problem": str(problem_file or RESULTS), "intervals": int(N),
                   "stiffness_scales": STIFFNESS_SCALES, "estimates": ESTIMATES,
                   "results": RESULTS},
    "statuses": {k: r.status for k, r in refs.items()},
    "table": {"index_name": table.index.name, "columns": list(table.columns),
              "rows": {m: {c: _clean(v) for c, v in row.items()}
                       for m, row in table.to_dict(orient="index").items()}},
    "sensitivity": {"columns": list(sensitivity.columns), "rows": _records(sensitivity)},
    "estimate_study": {"columns": list(estimate_study.columns), "rows": _records(estimate_study)},
    "laws_study": {"columns": list(laws_study.columns), "rows": _records(laws_study)},
    "identification": {"joints": {j.joint: {"stiffness": j.stiffness, "damping": j.damping,
                                            "identified": j.identified} for j in ident.joints},
                       "true": {j.name: {"stiffness": j.stiffness, "damping": j.damping}
                                for j in truth.robot.joints if j.elastic},
                       "zmp_error_max": identification["zmp_error_max"].to_dict()},
    "platform": {plan: {k: _clean(v) for k, v in row.items()}
                 for plan, row in platform_study.to_dict(orient="index").items()},
    "elastic_floor": {plan: {k: _clean(v) for k, v in row.items()}
                      for plan, row in floor_study.to_dict(orient="index").items()},
    "timings": {k: float(v) for k, v in timings.items()},
}
if SUMMARY:
    Path(SUMMARY).write_text(json.dumps(summary, indent=1), encoding="utf-8")
    print(f"wrote {SUMMARY}")
""")


# ---------------------------------------------------------------------------------------
def build() -> nbformat.NotebookNode:
    nb = new_notebook()
    nb.metadata = {
        "kernelspec": {"display_name": "Python 3", "language": "python", "name": "python3"},
        "language_info": {"name": "python"},
    }
    for i, cell in enumerate(CELLS):
        if cell[0] == "markdown":
            c = new_markdown_cell(cell[1])
        else:
            c = new_code_cell(cell[1])
            if cell[2]:
                c.metadata["tags"] = list(cell[2])
        c["id"] = f"cell-{i:02d}"                 # stable ids: regenerating gives no diff
        nb.cells.append(c)
    nbformat.validate(nb)
    return nb


def main() -> None:
    nb = build()
    OUT.write_text(nbformat.writes(nb) + "\n", encoding="utf-8")
    print(f"wrote {OUT} ({len(nb.cells)} cells, outputs cleared)")


if __name__ == "__main__":
    main()
