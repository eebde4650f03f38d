"""Command line: argument parsing and dispatch only.

Exit codes: 0 success, 2 invalid input (one line naming file, table, field),
3 the optimizer or the simulation failed (status printed, diagnostics kept), 141 the
output pipe was closed (``flexitraj model P | head``: no traceback). A
:class:`~flexitraj.errors.ProblemWarning` is printed on one line and the command goes on.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
import warnings

from flexitraj.cli import commands   # the work of each command (flexitraj.cli.parser.commands)
from flexitraj.errors import (EXIT_FAILED, EXIT_INPUT, EXIT_INTERRUPTED, ProblemError,
                              ProblemWarning, SolverError)



def _checked(text: str, convert, ok, expected: str):
    """``convert(text)`` if it converts and ``ok`` of it holds, else the argparse error
    ``expected EXPECTED, got ...``."""
    try:
        x = convert(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
    if not ok(x):
        raise argparse.ArgumentTypeError(f"expected {expected}, got {x}")
    return x


def _intervals(text: str) -> int:
    # 0 must not silently mean "the problem's default"
    return _checked(text, int, lambda n: n >= 2, "an integer >= 2")


def _workers(text: str) -> int:
    return _checked(text, int, lambda n: n >= 0, "an integer >= 0")


def _refinement(text: str) -> float:
    return _checked(text, float, lambda r: 1.0 <= r <= 100.0, "a number in [1, 100]")


def _instant(text: str) -> float:
    return _checked(text, float, lambda t: math.isfinite(t) and t >= 0.0, "a time >= 0 [s]")


def _fps(text: str) -> float:
    return _checked(text, float, lambda f: 0.0 < f <= 1000.0, "a number in (0, 1000]")


def _override(text: str) -> str:
    """A ``--set`` argument: ``KEY=VALUE`` in one word (``--set a b`` is a mistake)."""
    key = text.split("=", 1)[0].strip()
    if "=" not in text or not key:
        raise argparse.ArgumentTypeError(
            f"expected KEY=VALUE in one word (no space around '='), got {text!r}; "
            f"usage: --set KEY=VALUE, e.g. --set task.duration=0.8")
    return text


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="flexitraj",
        description="Elastic humanoid models, optimal reference trajectories and closed-loop "
                    "validation.")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def problem_cmd(name, help_, example="task.duration=0.8", description=None):
        c = sub.add_parser(name, help=help_, description=description or help_)
        c.add_argument("problem", help="problem file (TOML)")
        c.add_argument("--set", dest="overrides", action="append", default=[],
                       metavar="KEY=VALUE", type=_override,
                       help="override a field of the problem file, repeatable; VALUE is a "
                            f"TOML literal or a bare word (e.g. --set {example})")
        # SUPPRESS: a subcommand's default must not reset a global `flexitraj --debug CMD`
        c.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                       help=argparse.SUPPRESS)
        return c

    def solver_opts(c):
        c.add_argument("--intervals", type=_intervals, metavar="N",
                       help="collocation intervals N (>= 2; default: the problem's "
                            "[transcription] intervals)")
        c.add_argument("--scheme", choices=("hermite-simpson", "trapezoidal"),
                       help="collocation scheme (default: the problem's [transcription] "
                            "scheme)")
        c.add_argument("--end-refinement", type=_refinement, metavar="R",
                       help="middle / end interval width ratio of the grid (1 = uniform; "
                            "default: the problem's [transcription] end_refinement)")
        c.add_argument("--results", default="results", metavar="DIR",
                       help="results root folder; runs go to DIR/<problem>/<run> [results]")
        c.add_argument("--run", help="run name (default: the kind and a timestamp)")
        c.add_argument("--force", action="store_true",
                       help="replace an existing run folder (default: refuse)")
        c.add_argument("--quiet", action="store_true",
                       help="no progress lines, no IPOPT iteration lines")

    def plant_opt(c):
        c.add_argument("--plant", choices=("flexitraj", "mujoco", "mujoco-floor"),
                       default="flexitraj",
                       help="the simulated robot: flexitraj's plant, MuJoCo welded, or MuJoCo "
                            "standing on a floor [flexitraj]")

    def view_opt(c):
        c.add_argument("--no-view", dest="view", action="store_false",
                       help="do not write the run's 3D view (view.html beside its figures: "
                            "one self-contained page, about 1.6 MB; a comparison's 2.3 MB)")

    c = problem_cmd("model", "print the structure of the generated model",
                    example="joints.l_knee.type=AE")
    c.add_argument("--markdown", action="store_true", help="the equations as Markdown")
    c.add_argument("--latex", action="store_true", help="the equations as LaTeX")
    c = problem_cmd("export-urdf", "write the rigid-body tree as URDF",
                    example="joints.l_knee.type=AE")
    c.add_argument("-o", "--output", help="output file (default: stdout)")
    c.add_argument("--mujoco", action="store_true", help="MuJoCo-loadable (tiny masses on massless links)")
    c = problem_cmd("export-mjcf", "write the elastic robot as MuJoCo MJCF",
                    example="joints.r_knee.stiffness=1e4")
    c.add_argument("-o", "--output", help="output file (default: stdout)")
    c.add_argument("--floor", action="store_true",
                   help="the stance foot free on a floor (default: welded to the world)")
    c = problem_cmd("optimize", "synthesize a reference trajectory ([solver]: IPOPT by default)",
                    example="reference.elasticity_estimate=0.8")
    c.add_argument("--reference", choices=("rigid", "elastic"), default="rigid",
                   help="the reference to synthesize: rigid (the springs ignored) or elastic "
                        "(the springs modelled; the rigid one is solved first as its warm "
                        "start) [rigid; note: simulate's default is elastic]")
    c.add_argument("--warm-start", metavar="RESULT",
                   help="a saved reference run folder, the initial guess (default: a "
                        "blend of the static postures; for elastic, the rigid reference)")
    solver_opts(c)
    c = problem_cmd("simulate", "simulate the true elastic robot under the problem's "
                                "[control] law (pd: u° + Kp Δθ + Kv Δθ̇)",
                    example="control.kp=400.0")
    c.add_argument("--reference", choices=("rigid", "elastic"), default="elastic",
                   help="the reference to solve and track when no --reference-result is "
                        "given [elastic; note: optimize's default is rigid]")
    c.add_argument("--reference-result", metavar="R",
                   help="a saved reference run folder to track (default: solve the "
                        "--reference first, as optimize does)")
    solver_opts(c)
    plant_opt(c)
    view_opt(c)
    c = problem_cmd("compare", "rigid vs elastic reference, both simulated on the elastic robot",
                    example="control.kv=50.0")
    solver_opts(c)
    plant_opt(c)
    view_opt(c)
    g = c.add_argument_group("control laws (flexitraj.sweep.law_comparison: every law x reference x estimate "
                             "on the sweep engine)")
    g.add_argument("--laws", metavar="LIST",
                   help="comma-separated control laws: pd, pd+torque, tvlqr, pd+zmp")
    g.add_argument("--estimates", metavar="LIST",
                   help="comma-separated stiffness estimates (x true C, Bxi) [1.0]")
    g.add_argument("--identified", metavar="FILE",
                   help="also the estimate 'identified': the per-joint C and Bxi of this "
                        "file (flexitraj identify's RUN/identified-METHOD.toml, or a problem "
                        "file written by identify --write-problem)")
    g.add_argument("--push", action="append", metavar="POINT:FX,FY,FZ:START:STOP",
                   help="also run every case under this push (N, s; repeatable), e.g. "
                        "pelvis:40,0,0:0.2:0.3")
    g.add_argument("--out", metavar="DIR", help="output folder of the laws comparison")
    g.add_argument("--workers", type=_workers, metavar="N",
                   help="sweep worker processes (default: one per core; 0: in this process)")
    def folder_cmd(name, help_, description, result_help):
        """A command on a saved folder: ``flexitraj NAME RESULT ...``."""
        c = sub.add_parser(name, help=help_, description=help_ + description)
        c.add_argument("result", metavar="RESULT", help=result_help)
        c.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                       help=argparse.SUPPRESS)
        return c

    folder_cmd("plot", "(re)draw the figures of a saved run", (
        ": the figures the folder's kind makes (optimize and simulate: Figs. 7-13, the "
        "link error and the stick figure; compare: the ZMP overlay, the floor figures and "
        "the GIF; compare --laws and sweep folders: their summary figures), drawn again "
        "from the saved data. Nothing else of the folder is removed or changed."),
        "a run folder (results/<problem>/<run>), a compare --laws --out folder or a sweep "
        "--out folder")
    c = folder_cmd(
        "view", "write an interactive 3D view of a saved run (one HTML file, any browser)", (
            ": the robot as a 3D stick figure moving over time, with the foot (a walk's "
            "footsteps) and the ZMP; a run's reference and the robot simulated under it, a "
            "comparison's rigid and elastic runs together. Needs the view extra (meshcat). "
            "Open the page with #t=SECONDS to start paused at that instant."),
        "a run folder (results/<problem>/<run>): optimize, simulate or compare, a half "
        "step or a walk")
    c.add_argument("-o", "--output", metavar="FILE",
                   help="the page to write (default: RESULT/view.html)")
    c.add_argument("--fps", type=_fps, default=50.0, metavar="F",
                   help="key frames per second of motion, in (0, 1000] [50]")
    c.add_argument("--png", metavar="FILE",
                   help="also render the page to this PNG with a headless Chromium")
    c.add_argument("--time", type=_instant, metavar="T",
                   help="the instant [s] the PNG shows (default: the start)")
    add_sweep_parser(sub)
    add_identification_parsers(problem_cmd, plant_opt)
    return p


def add_identification_parsers(problem_cmd, plant_opt) -> None:
    """``flexitraj excite P --out RUN`` and ``flexitraj identify P --data RUN``."""
    c = problem_cmd("excite", "excite the springs about the standing posture and record "
                              "the sensors (encoders, voltages)", example="control.kp=400.0")
    c.add_argument("--out", required=True, metavar="RUN",
                   help="the run folder to write (measurements.npz, excitation.json)")
    plant_opt(c)
    c.add_argument("--duration", type=float, default=4.0, metavar="S",
                   help="seconds of excitation, 0.3 s fades included [4]")
    c.add_argument("--band", default="0.5,40", metavar="LO,HI",
                   help="the multisine's frequency band [Hz] [0.5,40]")
    c.add_argument("--amplitude", type=float, default=0.01, metavar="RAD",
                   help="designed peak of each motor's multisine, before the scaling that "
                        "keeps the ZMP in the foot and the joints in their limits [0.01]")
    c.add_argument("--max-amplitude", type=float, default=0.1, metavar="RAD",
                   help="cap of a motor's peak [0.1]")
    c.add_argument("--zmp-margin", type=float, default=0.03, metavar="M",
                   help="how far inside the foot's edges the ZMP stays [0.03]")
    c.add_argument("--noise", type=float, default=0.0, metavar="RAD",
                   help="encoder noise, standard deviation [0]")
    c.add_argument("--quantization", type=float, default=0.0, metavar="RAD",
                   help="encoder quantization step [0: none]")
    c.add_argument("--wrench", action="store_true", help="also record the ground wrench")
    c.add_argument("--seed", type=int, default=0, help="seeds the phases and the noise [0]")
    c.add_argument("--force", action="store_true", help="replace an existing run folder")
    c.add_argument("--quiet", action="store_true", help="only the folder written")
    c = problem_cmd("identify", "identify the springs' stiffness and damping from an "
                                "excitation run", example="joints.r_knee.type=AE")
    c.add_argument("--data", required=True, metavar="RUN",
                   help="an excitation run folder (flexitraj excite) or its measurements.npz")
    c.add_argument("--method", choices=("ls-joint", "ls-motor", "output-error"),
                   default="ls-motor",
                   help="least squares on the joint equation (load from the link encoders), "
                        "on the motor equation (from the voltages), or output error "
                        "[ls-motor]")
    c.add_argument("--cutoff", type=float, default=12.0, metavar="HZ",
                   help="cut-off of the zero-phase filter of every signal [12]")
    c.add_argument("--no-shift", action="store_true",
                   help="no half-sample shift of the zero-order-hold voltages (biased)")
    c.add_argument("--mass-scale", action="store_true",
                   help="output error: also fit one factor on the link masses")
    c.add_argument("--window", type=float, default=3.0, metavar="S",
                   help="output error: the seconds of data fitted, the middle of the run [3]")
    c.add_argument("--out", metavar="FILE",
                   help="the TOML snippet to write [RUN/identified-METHOD.toml]")
    c.add_argument("--write-problem", metavar="FILE",
                   help="also write a whole problem file: PROBLEM (with its --set) with the "
                        "identified stiffness and damping in its joints (relative paths "
                        "re-rooted at FILE's folder)")
    c.add_argument("--no-figures", action="store_true", help="no figures")
    c.add_argument("--quiet", action="store_true", help="no iteration lines")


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
    c.add_argument("--workers", type=_workers, metavar="N",
                   help="LocalCluster worker processes (default: one per core; 0: in this "
                        "process, without Dask)")
    c.add_argument("--retry-failed", action="store_true", help="recompute failed cases")
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    c.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help=argparse.SUPPRESS)
    return c


#: exit code after a closed output pipe (``flexitraj model P | head``): 128 + SIGPIPE, as a
#: process the signal ended
EXIT_BROKEN_PIPE = 141


def _show_warning(original):
    """``warnings.showwarning`` that prints a :class:`ProblemWarning` on one line
    (``flexitraj: warning: FILE: table.field: reason``), other warnings as before."""
    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, ProblemWarning):
            print(f"flexitraj: warning: {message}", file=sys.stderr, flush=True)
        else:
            original(message, category, filename, lineno, file, line)
    return show


def _quiet_stdout() -> None:
    """After EPIPE on stdout: point it at /dev/null, so that the interpreter's last
    flush does not fail again (and print a traceback of its own)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):   # no real file descriptor (tests)
        pass


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    # the command line as given (recorded in meta.json; sys.argv is wrong when main([...])
    # is called from Python)
    args.argv = ["flexitraj", *(sys.argv[1:] if argv is None else argv)]
    args.t_start = time.perf_counter()
    original = warnings.showwarning
    warnings.showwarning = _show_warning(original)
    try:
        rc = _dispatch(args)
        sys.stdout.flush()              # a closed pipe shows here, not at exit
        return rc
    except BrokenPipeError:             # the reader went away (| head): not an error
        _quiet_stdout()
        return EXIT_BROKEN_PIPE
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
    finally:
        warnings.showwarning = original


def _dispatch(args) -> int:
    return getattr(commands, args.command.replace("-", "_"))(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
