"""Command line: argument parsing and dispatch only.

Exit codes: 0 success, 2 invalid input (one line naming file, table, field),
3 the optimizer or the simulation failed (status printed, diagnostics kept).
"""
from __future__ import annotations

import argparse
import sys

from flexitraj.errors import EXIT_FAILED, EXIT_INPUT, EXIT_INTERRUPTED, ProblemError, SolverError



def _intervals(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 2, got {text!r}") from None
    if n < 2:   # 0 must not silently mean "the problem's default"
        raise argparse.ArgumentTypeError(f"expected an integer >= 2, got {n}")
    return n


def _refinement(text: str) -> float:
    try:
        r = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in [1, 100], got {text!r}") from None
    if not 1.0 <= r <= 100.0:
        raise argparse.ArgumentTypeError(f"expected a number in [1, 100], got {r}")
    return r


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="flexitraj",
        description="Elastic humanoid models, optimal reference trajectories and closed-loop "
                    "validation.")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def problem_cmd(name, help_):
        c = sub.add_parser(name, help=help_, description=help_)
        c.add_argument("problem", help="problem file (TOML)")
        c.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                       help="override a problem field; VALUE is a TOML literal "
                            "(e.g. --set reference.elasticity_estimate=0.8)")
        # SUPPRESS: a subcommand's default must not reset a global `flexitraj --debug CMD`
        c.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                       help=argparse.SUPPRESS)
        return c

    def solver_opts(c):
        c.add_argument("--intervals", type=_intervals, help="collocation intervals N (>= 2)")
        c.add_argument("--scheme", choices=("hermite-simpson", "trapezoidal"))
        c.add_argument("--end-refinement", type=_refinement, metavar="R",
                       help="middle / end interval width ratio of the grid (1 = uniform; "
                            "default: the problem's [transcription] end_refinement)")
        c.add_argument("--results", default="results", help="results root folder [results]")
        c.add_argument("--run", help="run name (default: kind + timestamp)")
        c.add_argument("--force", action="store_true", help="replace an existing run folder")
        c.add_argument("--quiet", action="store_true", help="no IPOPT iteration lines")

    def plant_opt(c):
        c.add_argument("--plant", choices=("flexitraj", "mujoco", "mujoco-floor"),
                       default="flexitraj",
                       help="the simulated robot: flexitraj's plant, MuJoCo welded, or MuJoCo "
                            "standing on a floor [flexitraj]")

    c = problem_cmd("model", "print the structure of the generated model")
    c.add_argument("--markdown", action="store_true", help="the equations as Markdown")
    c.add_argument("--latex", action="store_true", help="the equations as LaTeX")
    c = problem_cmd("export-urdf", "write the rigid-body tree as URDF")
    c.add_argument("-o", "--output", help="output file (default: stdout)")
    c.add_argument("--mujoco", action="store_true", help="MuJoCo-loadable (tiny masses on massless links)")
    c = problem_cmd("export-mjcf", "write the elastic robot as MuJoCo MJCF")
    c.add_argument("-o", "--output", help="output file (default: stdout)")
    c.add_argument("--floor", action="store_true",
                   help="the stance foot free on a floor (default: welded to the world)")
    c = problem_cmd("optimize", "synthesize a reference trajectory (IPOPT)")
    c.add_argument("--reference", choices=("rigid", "elastic"), default="rigid")
    c.add_argument("--warm-start", metavar="RESULT", help="a saved reference run folder")
    solver_opts(c)
    c = problem_cmd("simulate", "simulate the true elastic robot under the problem's "
                                "[control] law (pd: u° + Kp Δθ + Kv Δθ̇)")
    c.add_argument("--reference", choices=("rigid", "elastic"), default="elastic")
    c.add_argument("--reference-result", metavar="R", help="a saved reference run folder")
    solver_opts(c)
    plant_opt(c)
    c = problem_cmd("compare", "rigid vs elastic reference, both simulated on the elastic robot")
    solver_opts(c)
    plant_opt(c)
    g = c.add_argument_group("control laws (flexitraj.sweep.law_comparison: every law x reference x estimate "
                             "on the sweep engine)")
    g.add_argument("--laws", metavar="LIST",
                   help="comma-separated control laws: pd, pd+torque, tvlqr, pd+zmp")
    g.add_argument("--estimates", metavar="LIST",
                   help="comma-separated stiffness estimates (x true C, Bxi) [1.0]")
    g.add_argument("--push", action="append", metavar="POINT:FX,FY,FZ:START:STOP",
                   help="also run every case under this push (N, s; repeatable), e.g. "
                        "pelvis:40,0,0:0.2:0.3")
    g.add_argument("--out", metavar="DIR", help="output folder of the laws comparison")
    g.add_argument("--workers", type=int, metavar="N",
                   help="sweep worker processes (default: one per core; 0: in this process)")
    c = sub.add_parser("plot", help="(re)draw the figures of a saved run")
    c.add_argument("result", help="run folder")
    c.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help=argparse.SUPPRESS)
    add_sweep_parser(sub)
    return p


def add_sweep_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``flexitraj sweep SWEEP_FILE --out FOLDER [--scheduler ADDRESS] [--workers N]``."""
    help_ = "run a parameter study (a sweep file) on Dask, resumable"
    c = subparsers.add_parser("sweep", help=help_, description=help_ + ". " + (
        "Results stream into FOLDER/results.csv; running again on the same folder computes "
        "only the missing cases."))
    c.add_argument("sweep_file", help="sweep file (TOML: base, [axes], [random], [options])")
    c.add_argument("--out", required=True, metavar="FOLDER", help="sweep folder")
    c.add_argument("--scheduler", metavar="ADDRESS",
                   help="an existing Dask scheduler (default: an embedded LocalCluster)")
    c.add_argument("--workers", type=int, metavar="N",
                   help="LocalCluster worker processes (default: one per core; 0: in this "
                        "process, without Dask)")
    c.add_argument("--retry-failed", action="store_true", help="recompute failed cases")
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    c.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help=argparse.SUPPRESS)
    return c


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    # the command line as given (recorded in meta.json; sys.argv is wrong when main([...])
    # is called from Python)
    args.argv = ["flexitraj", *(sys.argv[1:] if argv is None else argv)]
    try:
        return _dispatch(args)
    except (ProblemError, FileExistsError) as exc:
        # FileExistsError: a run folder appeared between the check and the save (a user
        # error like the check itself: use --force or another --run)
        if args.debug:
            raise
        print(f"flexitraj: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except SolverError as exc:
        if args.debug:
            raise
        print(f"flexitraj: failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("flexitraj: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def _dispatch(args) -> int:
    from flexitraj.cli import commands
    return getattr(commands, args.command.replace("-", "_"))(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
