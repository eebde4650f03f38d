"""The README and the docs pages hold what they promise.

* the README opens with the two documented commands (install + compare, install + tests);
* its Python pipeline (``load_problem -> synthesize -> simulate -> save -> load``) runs,
  as a script in a subprocess, on a coarser grid (every ``intervals=N`` becomes
  ``intervals=12``) in a scratch folder;
* the Python examples of the docs pages run;
* every ``flexitraj ...`` command of a shell block parses with the real command line,
  and the problem and sweep files it names exist;
* every relative link (and ``#anchor`` of a Markdown page) of the README, the changelog
  and ``docs/*.md`` resolves;
* the README stays short (at most 320 lines).
"""
from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
import unicodedata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
PAGES = [README, ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").glob("*.md"))]
DOCS = [p for p in PAGES if p.parent.name == "docs"]

FENCE = re.compile(r"^```[ \t]*([\w+-]*)[^\n]*\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)
SHELL = {"bash", "sh", "shell", "console", "zsh"}
MAX_README_LINES = 320
PIPELINE_INTERVALS = 12

FIRST_COMMANDS = [
    "pip install -e . && flexitraj compare problems/halfstep13.toml",
    'pip install -e ".[test]" && python3 -m pytest -q',
]


def blocks(path: Path, lang: set[str] | str) -> list[str]:
    langs = {lang} if isinstance(lang, str) else lang
    return [m.group(2) for m in FENCE.finditer(path.read_text(encoding="utf-8"))
            if m.group(1).lower() in langs]


def _strip_comment(line: str) -> str:
    """The command of a shell line without its trailing ``# comment`` (a ``#`` that
    starts a word outside quotes)."""
    quote = None
    for i, c in enumerate(line):
        if quote:
            if c == quote:
                quote = None
        elif c in "'\"":
            quote = c
        elif c == "#" and (i == 0 or line[i - 1].isspace()):
            return line[:i].strip()
    return line.strip()


def shell_commands(path: Path) -> list[str]:
    """The commands of the shell blocks of a page, comments stripped, ``\\`` lines joined."""
    cmds = []
    for block in blocks(path, SHELL):
        pending = ""
        for line in block.splitlines():
            line = _strip_comment(line)
            if line.startswith("$ "):
                line = line[2:]
            if line.endswith("\\"):
                pending += line[:-1] + " "
                continue
            line, pending = pending + line, ""
            if line.strip():
                cmds.append(" ".join(line.split()))
    return cmds


# --------------------------------------------------------------------------- the README
def test_readme_opens_with_the_two_commands():
    text = README.read_text(encoding="utf-8")
    first = FENCE.search(text)
    assert first and first.group(1) in SHELL, "the README's first block is a shell block"
    before = text[:first.start()].strip().splitlines()
    assert len(before) == 1 and before[0].startswith("# "), \
        "the two commands come right after the title"
    cmds = shell_commands(README)
    assert cmds[:2] == FIRST_COMMANDS


def test_readme_is_short():
    n = len(README.read_text(encoding="utf-8").splitlines())
    assert n <= MAX_README_LINES, f"README.md has {n} lines (at most {MAX_README_LINES})"


def _pipeline() -> str:
    found = [b for b in blocks(README, "python") if "ft.synthesize" in b and "ft.simulate" in b]
    assert len(found) == 1, "the README has one Python pipeline (synthesize, simulate)"
    return found[0]


def test_readme_pipeline_is_the_whole_path():
    src = _pipeline()
    for call in ("ft.load_problem(", "ft.synthesize(", "ft.simulate(", "ft.save(", "ft.load("):
        assert call in src, call
    assert len(src.strip().splitlines()) <= 20


def test_readme_pipeline_runs(tmp_path):
    """The block as a script, in a scratch folder that sees the repository's problems."""
    src, n = re.subn(r"\bintervals\s*=\s*\d+", f"intervals={PIPELINE_INTERVALS}", _pipeline())
    assert n >= 1, "the pipeline sets its grid with intervals=N"
    (tmp_path / "problems").symlink_to(ROOT / "problems", target_is_directory=True)
    script = tmp_path / "pipeline.py"
    script.write_text(src, encoding="utf-8")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]), MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    out = proc.stdout.splitlines()
    assert any(line.startswith("rigid") and "Solve_Succeeded" in line for line in out), proc.stdout
    assert any(line.startswith("elastic") and "Solve_Succeeded" in line for line in out), proc.stdout
    assert out[-1].startswith("complete"), proc.stdout
    for kind in ("rigid", "elastic"):
        folder = tmp_path / "results" / "quickstart" / kind
        assert (folder / "meta.json").is_file() and (folder / "reference.npz").is_file()


# --------------------------------------------------------------------------- the docs pages
#: runnable examples of the docs pages (docs/design.md lists API signatures: contracts, not examples)
DOC_BLOCKS = [(p, b) for p in DOCS if p.name != "design.md" for b in blocks(p, "python")]


def test_docs_have_python_examples():
    assert {p.name for p, _ in DOC_BLOCKS} >= {"model.md", "mujoco.md", "urdf.md"}


@pytest.mark.parametrize("page,source", DOC_BLOCKS,
                         ids=[f"{p.stem}-{i}" for i, (p, _) in enumerate(DOC_BLOCKS)])
def test_docs_python_block_runs(page, source, monkeypatch, capsys):
    if re.search(r"^\s*import mujoco\b", source, re.MULTILINE):
        pytest.importorskip("mujoco")
    monkeypatch.chdir(ROOT)
    namespace = {"__name__": "__docs__"}
    exec(compile(source, f"{page.name} (python block)", "exec"), namespace)


def _flexitraj_commands():
    out = []
    for page in PAGES:
        for cmd in shell_commands(page):
            for part in re.split(r"\s*&&\s*", cmd):
                if part.startswith("flexitraj "):
                    out.append((page.name, part))
    return out


COMMANDS = _flexitraj_commands()


def test_shell_blocks_name_commands():
    assert len(COMMANDS) >= 10


@pytest.mark.parametrize("page,command", COMMANDS, ids=[c for _, c in COMMANDS])
def test_documented_command_parses(page, command):
    """Every ``flexitraj ...`` line parses with the real parser; the files it names exist."""
    from flexitraj.cli.parser import _parser
    argv = shlex.split(command)[1:]
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:                           # argparse's error exit
        pytest.fail(f"{page}: `{command}` does not parse (exit {exc.code})")
    for name in ("problem", "sweep_file"):
        path = getattr(args, name, None)
        if path:
            assert (ROOT / path).is_file(), f"{page}: `{command}` names a missing {path}"


# --------------------------------------------------------------------------- links
LINK = re.compile(r"\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
IMG = re.compile(r"<img[^>]*\bsrc=\"([^\"]+)\"")
URL = re.compile(r"^[a-z][a-z0-9+.-]*:", re.I)


def _slug(heading: str) -> str:
    """The anchor of a Markdown heading, as the usual renderers make it."""
    text = re.sub(r"`([^`]*)`", r"\1", heading.strip()).lower()
    text = "".join(c for c in text
                   if c in " -_" or unicodedata.category(c)[0] in "LN")
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    text = FENCE.sub("", path.read_text(encoding="utf-8"))
    seen: dict[str, int] = {}
    out = set()
    for m in re.finditer(r"^#{1,6}\s+(.+?)\s*#*\s*$", text, re.MULTILINE):
        slug = _slug(m.group(1))
        k = seen.get(slug, 0)
        seen[slug] = k + 1
        out.add(slug if k == 0 else f"{slug}-{k}")
    return out


def test_slug_matches_the_renderers():
    assert _slug("A warm `simulate()`") == "a-warm-simulate"
    assert _slug("The largest |Δu°| per ms") == "the-largest-δu-per-ms"
    assert _slug("Numbers are parameters, structure is code") == \
        "numbers-are-parameters-structure-is-code"


@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(ROOT)) for p in PAGES])
def test_relative_links_resolve(page):
    """Images and links to files of the repository resolve, and so do their anchors."""
    text = FENCE.sub("", page.read_text(encoding="utf-8"))
    missing = []
    for target in LINK.findall(text) + IMG.findall(text):
        if URL.match(target):
            continue
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        if not dest.exists():
            missing.append(target)
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            missing.append(target)
    assert not missing, f"{page.name} links to missing files or anchors: {missing}"


def test_pages_hold_no_absolute_paths():
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        assert not re.search(r"(?<![\w.~])/(work|home|tmp|root)/", text), page.name
