"""The control-law comparison: ``flexitraj compare P --laws LIST --estimates LIST --out DIR``.

Every control law × reference kind (rigid, elastic) × stiffness estimate runs as one
case of a sweep (:mod:`flexitraj.sweep`, Dask): the sweep file is written to
``DIR/laws_sweep.toml`` (axes ``control.law``, ``reference``,
``reference.elasticity_estimate``, with ``--push`` the special axis ``push`` =
``["none", {point, force, start, stop}, ...]``, plus one single-valued axis per
``--set``), the
sweep's own folder is ``DIR/sweep`` (``results.csv``, the shared rigid reference;
rerunning resumes). The estimate scales the elastic reference's ``C`` and ``Bxi`` and,
for ``tvlqr``, the design model's (so the rigid reference's rows differ across
estimates only for ``tvlqr``). With ``--identified FILE`` (a ``[joints]`` table written
by ``flexitraj identify``, :func:`read_identified`) the estimate axis has one more value,
a table ``{label = "identified", joints = {NAME = {stiffness, damping}}, source}``
(:func:`flexitraj.sweep.spec.estimate_table`): those joints' estimate by value
(``[reference] estimate_joints``), the factor 1; its rows are labelled "identified".

Outputs: ``DIR/laws.csv`` (:data:`COLUMNS`), ``DIR/laws.md`` (the Markdown table) and
``DIR/figures/laws.png`` (:func:`flexitraj.plots.plot_laws`).
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

from flexitraj.errors import ProblemError
from flexitraj.sweep.spec import estimate_label

#: columns of laws.csv (lengths in m, angles in rad, voltages in V, times in s)
COLUMNS = ("law", "reference", "estimate", "push", "max_zmp_error_m", "rms_zmp_error_m",
           "time_outside_s", "max_link_error_rad", "peak_u_V", "success", "status",
           "time_simulate_s")
_FROM_SWEEP = {"max_zmp_error_m": "zmp_error_max", "rms_zmp_error_m": "zmp_error_rms",
               "time_outside_s": "time_outside", "max_link_error_rad": "q_error_max",
               "peak_u_V": "u_peak", "time_simulate_s": "time_simulate"}


def parse_laws(text: str) -> tuple[str, ...]:
    """``"pd,tvlqr"`` -> ``("pd", "tvlqr")``; raises ProblemError naming ``--laws``."""
    from flexitraj.description.types import CONTROL_LAWS
    laws = tuple(s.strip() for s in str(text).split(",") if s.strip())
    bad = [s for s in laws if s not in CONTROL_LAWS]
    if not laws or bad:
        raise ProblemError(f"expected a comma-separated list of {', '.join(CONTROL_LAWS)}, "
                           f"got {text!r}", field="--laws")
    return tuple(dict.fromkeys(laws))


def parse_estimates(text: str) -> tuple[float, ...]:
    """``"0.6,1.0"`` -> ``(0.6, 1.0)`` (positive numbers); raises ProblemError."""
    try:
        vals = tuple(float(s) for s in str(text).split(",") if s.strip())
    except ValueError:
        vals = ()
    if not vals or not all(math.isfinite(v) and v > 0 for v in vals):
        raise ProblemError(f"expected a comma-separated list of positive numbers, got "
                           f"{text!r}", field="--estimates")
    return tuple(dict.fromkeys(vals))


#: the label of the ``--identified`` estimate in laws.csv, laws.md and the figure
IDENTIFIED = "identified"


def read_identified(path, *, robot, option: str = "--identified") -> dict:
    """The estimate axis table of an identified-values file: ``{"label": "identified",
    "source": path, "joints": {NAME: {"stiffness": C, "damping": Bxi}}}``.

    Parameters
    ----------
    path : str or Path
        A TOML file with a ``[joints]`` table of ``NAME.stiffness`` [N m/rad] and
        ``NAME.damping`` [N m s/rad] (``flexitraj identify``'s
        ``identified-METHOD.toml``, or a problem file written by ``--write-problem``:
        there only the elastic joints that set both are read).
    robot : Robot
        The problem's robot: every joint read must be one of its elastic joints.

    Raises
    ------
    ProblemError
        One line naming the file and the field: no such file, invalid TOML, no
        ``[joints]`` table, no elastic joint with values, an unknown or rigid joint, a
        value that is not a positive number (damping: >= 0).
    """
    import tomllib
    path = Path(path)
    file = str(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ProblemError("no such file", file=file, field=option) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ProblemError(f"cannot read the file ({exc})", file=file, field=option) from None
    except tomllib.TOMLDecodeError as exc:
        raise ProblemError(f"invalid TOML ({exc})", file=file, field=option) from None
    joints = data.get("joints")
    if not isinstance(joints, dict):
        raise ProblemError("expected a [joints] table of NAME.stiffness and NAME.damping "
                           "(flexitraj identify writes one)", file=file, field="joints")
    types = {j.name: j.type for j in robot.joints}
    whole = "robot" in data            # a whole problem file: its rigid joints are skipped
    out = {}
    for name, table in joints.items():
        if not isinstance(table, dict):
            raise ProblemError("expected a table {stiffness, damping}", file=file,
                               field=f"joints.{name}")
        if whole and ("stiffness" not in table or types.get(name) not in ("AE", "LE")):
            continue
        if name not in types:
            raise ProblemError(f"not a joint of robot {robot.name}", file=file,
                               field=f"joints.{name}")
        if types[name] not in ("AE", "LE"):
            raise ProblemError(f"not an elastic joint of the problem (type {types[name]})",
                               file=file, field=f"joints.{name}")
        vals = {}
        for key, lo_open in (("stiffness", True), ("damping", False)):
            v = table.get(key)
            if (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
                    or v < 0 or (lo_open and v == 0)):
                want = f"a number {'>' if lo_open else '>='} 0 [N m{'' if lo_open else ' s'}/rad]"
                raise ProblemError(f"expected {want}, got {v!r}" if v is not None
                                   else f"missing (expected {want})", file=file,
                                   field=f"joints.{name}.{key}")
            vals[key] = float(v)
        out[name] = vals
    if not out:
        raise ProblemError("no elastic joint's stiffness and damping (every joint not "
                           "identified?)", file=file, field="joints")
    return {"label": IDENTIFIED, "joints": out, "source": str(path.resolve())}


def parse_push(text: str, robot) -> dict:
    """``"POINT:FX,FY,FZ:START:STOP"`` (N, s; the force the environment applies, ground
    frame, at a named point or joint of ``robot``) -> a ``push`` axis table."""
    parts = str(text).split(":")
    try:
        if len(parts) != 4:
            raise ValueError
        point = parts[0].strip()
        force = [float(x) for x in parts[1].split(",")]
        start, stop = float(parts[2]), float(parts[3])
        if len(force) != 3 or not all(math.isfinite(x) for x in (*force, start, stop)) \
                or stop < start:
            raise ValueError
    except ValueError:
        raise ProblemError(f"expected POINT:FX,FY,FZ:START:STOP (N, s), e.g. "
                           f"pelvis:40,0,0:0.2:0.3, got {text!r}", field="--push") from None
    names = {p.name for p in robot.points} | set(robot.joint_names)
    if point not in names:
        raise ProblemError(f"unknown point {point!r}; points: "
                           f"{', '.join(sorted(p.name for p in robot.points))}", field="--push")
    return {"point": point, "force": force, "start": start, "stop": stop}


def push_label(value) -> str:
    """``"none"`` or ``"POINT F=(fx, fy, fz) N, start-stop s"``."""
    if value in (None, "none"):
        return "none"
    f = ", ".join(f"{x:g}" for x in value.get("force", (0, 0, 0)))
    return f"{value['point']} F=({f}) N, {value['start']:g}-{value['stop']:g} s"


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f'"{k}" = {_toml_value(x)}' for k, x in v.items()) + " }"
    raise ProblemError(f"cannot write {v!r} into a sweep file", field="--set")


def sweep_text(problem_file, laws, estimates, *, overrides=None, intervals=None,
               scheme=None, pushes=(), identified=None) -> str:
    """The sweep file (TOML) of the comparison; ``identified``: an estimate table
    (:func:`read_identified`) appended to the estimate axis."""
    axis = [float(e) for e in estimates] + ([identified] if identified else [])
    lines = [f"# flexitraj compare --laws: every law x reference x estimate",
             f"base = {_toml_value(str(Path(problem_file).resolve()))}",
             'description = "control laws for elastic joints"', "", "[axes]",
             f'"control.law" = {_toml_value(list(laws))}',
             'reference = ["rigid", "elastic"]',
             f'"reference.elasticity_estimate" = {_toml_value(axis)}']
    if pushes:
        lines.append(f"push = {_toml_value(['none', *pushes])}")
    for k, v in (overrides or {}).items():
        if k in ("control.law", "reference.elasticity_estimate", "reference.estimate_joints"):
            raise ProblemError(f"{k} is an axis of the comparison (use --laws / --estimates)",
                               field="--set")
        lines.append(f'"{k}" = [{_toml_value(v)}]')
    lines += ["", "[options]"]
    if intervals is not None:
        lines.append(f"intervals = {int(intervals)}")
    if scheme is not None:
        lines.append(f"scheme = {_toml_value(scheme)}")
    return "\n".join(lines) + "\n"


def laws_rows(sweep_rows) -> list[dict]:
    """laws.csv rows (:data:`COLUMNS`) from the sweep's result rows, sorted by law
    (the order given), reference, estimate."""
    out = []
    for r in sweep_rows:
        row = {"law": r.get("control.law"), "reference": r.get("reference"),
               "estimate": estimate_label(r.get("reference.elasticity_estimate")),
               "push": push_label(r.get("push")),
               "success": bool(r.get("ok")), "status": r.get("status")}
        for k, src in _FROM_SWEEP.items():
            row[k] = r.get(src)
        out.append(row)
    return out


def estimate_key(e):
    """An estimate as a key of the table: a factor as a float, a label as a string."""
    if isinstance(e, str):
        try:
            return float(e)
        except ValueError:
            return e
    return float(e)


def estimate_text(e) -> str:
    """``"0.8"`` or ``"identified"``."""
    k = estimate_key(e)
    return f"{k:g}" if isinstance(k, float) else k


def _fmt(v, scale=1.0, digits=4) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return f"{v * scale:.{digits}g}"


def markdown(rows, laws, estimates) -> str:
    """One line per law × push × reference: max ``|ZMP − ZMP°|`` [mm] at each estimate, then the
    worst RMS [mm], time outside the foot [s], max link error [mrad], peak u [V] and
    the mean simulation time [s] over the estimates."""
    pushes = list(dict.fromkeys(r["push"] for r in rows)) or ["none"]
    head = (["law", "reference"] + (["push"] if pushes != ["none"] else [])
            + [f"max ZMP err [mm] @ {estimate_text(e)}" for e in estimates]
            + ["worst RMS ZMP err [mm]", "max time outside [s]", "max link err [mrad]",
               "peak u [V]", "sim time [s]"])
    lines = ["| " + " | ".join(head) + " |",
             "|" + "|".join(["---", "---"] + ["---:"] * (len(head) - 2)) + "|"]
    for law, push, kind in ((a, b, c) for a in laws for b in pushes
                            for c in ("rigid", "elastic")):
        sel = {estimate_key(r["estimate"]): r for r in rows
               if r["law"] == law and r["reference"] == kind and r["push"] == push}
        if not sel:
            continue
        cells = [law, kind] + ([push] if pushes != ["none"] else [])
        for e in estimates:
            r = sel.get(estimate_key(e))
            if r is None:
                cells.append("–")
            else:
                cells.append(_fmt(r["max_zmp_error_m"], 1e3) +
                             ("" if r["success"] else " (failed)"))

        def worst(key, scale=1.0, fn=max):
            vals = [r[key] for r in sel.values() if r.get(key) is not None]
            return _fmt(fn(vals), scale) if vals else "–"

        mean = lambda v: sum(v) / len(v)            # noqa: E731
        cells += [worst("rms_zmp_error_m", 1e3), worst("time_outside_s"),
                  worst("max_link_error_rad", 1e3), worst("peak_u_V"),
                  worst("time_simulate_s", 1.0, mean)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_csv(rows, path: Path) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(COLUMNS), extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in COLUMNS})


def run_laws(problem_file, laws, estimates, out, *, overrides=None, intervals=None,
             scheme=None, workers=None, progress=True, pushes=(), identified=None) -> dict:
    """Run the comparison into ``out`` (see the module docstring); ``identified``: an
    estimate table (:func:`read_identified`), its rows labelled with its label after
    the factors. Returns ``{"rows", "markdown", "figure", "sweep"}``."""
    from flexitraj.sweep import run_sweep
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sweep_file = out / "laws_sweep.toml"
    sweep_file.write_text(sweep_text(problem_file, laws, estimates, overrides=overrides,
                                     intervals=intervals, scheme=scheme, pushes=pushes,
                                     identified=identified))
    res = run_sweep(sweep_file, out / "sweep", workers=workers, progress=progress,
                    figures=False)
    rows = sorted_rows(laws_rows(res.rows), laws, pushes)
    estimates = [*estimates, *([identified["label"]] if identified else [])]
    write_csv(rows, out / "laws.csv")
    table = markdown(rows, laws, estimates)
    (out / "laws.md").write_text(table + "\n")
    (out / "figures").mkdir(exist_ok=True)
    figs = laws_figures(rows, laws, estimates, pushes, name=Path(problem_file).stem)
    for key, fig in figs.items():
        fig.savefig(out / "figures" / f"{key}.png", dpi=120)
    return {"rows": rows, "markdown": table, "figure": out / "figures" / "laws.png",
            "sweep": res}


def sorted_rows(rows, laws, pushes=()) -> list[dict]:
    """laws.csv rows in the order of the table: by law (as given), push (none first, then
    as given), reference (rigid first), estimate."""
    order = {law: i for i, law in enumerate(laws)}
    labels = ["none", *(push_label(p) for p in pushes)]
    return sorted(rows, key=lambda r: (order.get(r["law"], 99), labels.index(r["push"])
                                       if r["push"] in labels else 99,
                                       r["reference"] != "rigid", _estimate_order(r["estimate"])))


def _estimate_order(e) -> tuple:
    """Factors first, in increasing order, then labelled estimates by label."""
    k = estimate_key(e if e is not None else 0.0)
    return (0, k, "") if isinstance(k, float) else (1, 0.0, k)


def laws_figures(rows, laws, estimates, pushes=(), *, name: str) -> dict:
    """``{"laws": Figure, "laws_push1": ...}``: :func:`flexitraj.plots.plot_laws` of the
    unpushed cases, then of the cases of each push."""
    from flexitraj import plots
    labels = [push_label(p) for p in pushes]
    figs = {"laws": plots.plot_laws([r for r in rows if r["push"] == "none"], laws, estimates,
                                    title=f"{name}: control laws")}
    for i, lab in enumerate(labels, 1):
        figs[f"laws_push{i}"] = plots.plot_laws([r for r in rows if r["push"] == lab], laws,
                                                estimates,
                                                title=f"{name}: control laws, push {lab}")
    return figs


def read_comparison(out) -> dict:
    """A comparison folder written by :func:`run_laws`, read back: ``{"rows", "laws",
    "estimates", "pushes", "name"}`` from ``laws_sweep.toml`` and the sweep's results.

    Raises
    ------
    ProblemError
        ``out`` holds no readable comparison.
    """
    import tomllib
    from flexitraj.sweep.table import read_results
    out = Path(out)
    path = out / "laws_sweep.toml"
    try:
        spec = tomllib.loads(path.read_text(encoding="utf-8"))
        axes = spec["axes"]
        laws = [str(x) for x in axes["control.law"]]
        estimates = [estimate_key(estimate_label(x)) for x in axes["reference.elasticity_estimate"]]
        pushes = [p for p in axes.get("push", []) if p != "none"]
        name = Path(spec["base"]).stem
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ProblemError(f"not a control-law comparison ({exc})", file=str(path)) from None
    rows = sorted_rows(laws_rows(read_results(out / "sweep")), laws, pushes)
    return {"rows": rows, "laws": laws, "estimates": estimates, "pushes": pushes, "name": name}
