"""``flexitraj excite`` and ``flexitraj identify``: the springs from measured motion
(:mod:`flexitraj.identification`)."""
from __future__ import annotations

import sys
from pathlib import Path

from flexitraj.description.validate import load_problem
from flexitraj.errors import EXIT_FAILED, EXIT_OK, ProblemError


def _numbers(text: str, option: str, count: int) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != count:
        raise ProblemError(f"expected {count} comma-separated numbers, got {text!r}",
                           field=option)
    return vals


def excite(args) -> int:
    from flexitraj.identification.experiment import excite as run_excitation
    problem = load_problem(args.problem, overrides=args.overrides)
    out = Path(args.out)
    if out.exists() and not args.force:
        raise ProblemError("exists (use --force to replace it)", file=str(out), field="--out")
    band = _numbers(args.band, "--band", 2)
    run = run_excitation(problem, plant=args.plant, duration=args.duration, band=band,
                         amplitude=args.amplitude, max_amplitude=args.max_amplitude,
                         noise=args.noise, quantization=args.quantization,
                         wrench=args.wrench, seed=args.seed, zmp_margin=args.zmp_margin)
    if not run.success:
        status = run.simulation.status if not run.simulation.success else "zmp_outside"
        print(f"flexitraj: failed: {run.message} (status: {status})", file=sys.stderr)
        return EXIT_FAILED
    run.save(out, force=args.force)
    s = run.summary
    if not args.quiet:
        print(run.message)
        print(f"ZMP within x [{s['zmp_min'][0]:+.4f}, {s['zmp_max'][0]:+.4f}] m, "
              f"y [{s['zmp_min'][1]:+.4f}, {s['zmp_max'][1]:+.4f}] m")
        for nm, f in s["spring_frequencies"].items():
            print(f"  {nm:12s} spring {f:8.1f} Hz, deflection std {s['deflection_std'][nm]:.3g} rad")
    print(f"wrote {out}")
    return EXIT_OK


def identify(args) -> int:
    from flexitraj.identification.fit import identify as run_identification
    from flexitraj.identification.measurements import load_measurements
    problem = load_problem(args.problem, overrides=args.overrides)
    data = load_measurements(args.data)
    folder = Path(args.data) if Path(args.data).is_dir() else Path(args.data).parent
    try:
        res = run_identification(problem, data, method=args.method, cutoff=args.cutoff,
                                 shift=not args.no_shift, mass_scale=args.mass_scale,
                                 window=args.window, verbose=not args.quiet)
    except ProblemError as exc:
        if exc.file is None and exc.field not in ("method", "mass_scale", "cutoff", "window"):
            exc = exc.with_file(str(folder / "measurements.npz"))
        raise exc from None
    if res.status == "failed":         # nothing written: no value is identified
        print(res.table())
        print(f"flexitraj: failed: {res.message} (status: {res.status})", file=sys.stderr)
        return EXIT_FAILED
    out = Path(args.out) if args.out else folder / f"identified-{res.method}.toml"
    source = f"{data.duration:.3g} s of data from {folder}"
    written = None
    if args.write_problem:         # first: a problem that would not load stops everything
        written = res.write_problem(args.write_problem, problem=problem, source=source)
    _write_atomic(out, res.toml(source=f"{problem.name}, {data.duration:.3g} s of data"))
    figures = []
    if not args.no_figures:
        from flexitraj.plots import plot_estimates, plot_identification, save_figures
        figures = save_figures({f"identified-{res.method}": plot_identification(res),
                                f"estimates-{res.method}": plot_estimates(res)},
                               folder / "figures")
    print(res.table())
    print(res.message)
    if res.mass_scale != 1.0:
        print(f"link mass scale {res.mass_scale:.5g} ± {res.mass_scale_std:.2g}")
    print(f"wrote {out}" + (f", {written}" if written else "")
          + "".join(f", {f}" for f in figures))
    if res.overrides():
        print("use them with: " + " ".join(f"--set {o}" for o in res.overrides()))
    return EXIT_OK


def _write_atomic(path: Path, text: str) -> None:
    import os
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise ProblemError(f"cannot write: {exc.strerror or exc}", file=str(path),
                           field="--out") from None
