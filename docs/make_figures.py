"""Regenerate the figures of the README and docs/optimal-control.md in docs/figures/ from `flexitraj compare`.

    python docs/make_figures.py [--problem problems/halfstep13.toml] [--out docs/figures]
                                [--results FOLDER] [--intervals N]

Runs ``flexitraj compare PROBLEM`` (the command of the README, ≈ 30 s; ≈ 1 min the first
time, when the C code is compiled) into a temporary results folder (or ``--results``,
to keep it), copies the figures the docs show into ``--out`` and prints the metrics
table (Markdown) for the README. PNGs are drawn at 100 dpi and re-encoded with a
256-colour palette when that is smaller; each must stay under 150 kB. The 3D view's
picture (``view.png``) is the browser test's: ``FLEXITRAJ_VIEW_PNG=docs/figures/view.png
python -m pytest tests/plots/test_view.py``, then :func:`compact_png`.
"""
from __future__ import annotations

import argparse
import io
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAX_BYTES = 150_000

# docs/figures/<name>.png  <-  <run>[-kind]/figures/<figure>.png
FIGURES = {
    "zmp_overlay": ("", "zmp_overlay"),                           # both ZMP paths on the foot
    "fig12_zmp_time_rigid": ("rigid", "fig12_zmp_time"),
    "fig12_zmp_time_elastic": ("elastic", "fig12_zmp_time"),
    "fig07_motor_angles": ("elastic", "fig07_motor_angles"),
    "fig10_deflections_rigid": ("rigid", "fig10_deflections"),
    "fig10_deflections_elastic": ("elastic", "fig10_deflections"),
    "stick_figure": ("elastic", "stick_figure"),
}


def compact_png(src: Path, dst: Path) -> int:
    """Copy a PNG, re-encoded with an adaptive 256-colour palette when that is smaller
    (line plots lose nothing visible). Returns the size in bytes."""
    data = src.read_bytes()
    try:
        from PIL import Image                     # a dependency of matplotlib
        with Image.open(src) as im:
            buf = io.BytesIO()
            im.convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT,
                                       dither=Image.Dither.NONE).save(buf, "PNG", optimize=True)
        if buf.tell() < len(data):
            data = buf.getvalue()
    except ImportError:
        pass
    tmp = dst.with_name(dst.name + ".tmp")
    tmp.write_bytes(data)
    tmp.replace(dst)
    return len(data)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--problem", default="problems/halfstep13.toml")
    p.add_argument("--out", default=str(ROOT / "docs" / "figures"))
    p.add_argument("--results", help="keep the compare run in this results root "
                                     "(default: a temporary folder)")
    p.add_argument("--intervals", type=int, help="collocation intervals (default: the problem's)")
    args = p.parse_args(argv)

    from flexitraj.cli import parser as cli
    from flexitraj import load_problem

    problem = Path(args.problem)
    if not problem.is_absolute() and not problem.exists():
        problem = ROOT / problem
    name = load_problem(problem).name
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="flexitraj-figures-") as tmp:
        results = Path(args.results) if args.results else Path(tmp)
        run = f"readme-{time.strftime('%Y%m%d-%H%M%S')}"
        cmd = ["compare", str(problem), "--results", str(results), "--run", run, "--quiet"]
        if args.intervals:
            cmd += ["--intervals", str(args.intervals)]
        print("flexitraj " + " ".join(cmd), flush=True)
        rc = cli.main(cmd)
        if rc != 0:
            print(f"make_figures: flexitraj compare failed (exit {rc}); figures not updated",
                  file=sys.stderr)
            return rc
        base = results / name
        too_big = []
        for stem, (kind, fig) in FIGURES.items():
            src = base / (f"{run}-{kind}" if kind else run) / "figures" / f"{fig}.png"
            size = compact_png(src, out / f"{stem}.png")
            print(f"  {out / (stem + '.png')}: {size / 1e3:.0f} kB")
            if size > MAX_BYTES:
                too_big.append(stem)
        table = (base / run / "metrics.md").read_text(encoding="utf-8")
        if args.results:
            print(f"compare run kept in {base / run}")
    print("\nmetrics (for the README):\n")
    print(table)
    if too_big:
        print(f"make_figures: larger than {MAX_BYTES // 1000} kB: {', '.join(too_big)}",
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
