"""The README's examples run, and its first two commands are the documented ones."""
from __future__ import annotations

import re

import pytest

from paths import ROOT
README = ROOT / "README.md"

FENCE = re.compile(r"^```[ \t]*([\w+-]*)[^\n]*\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)
SHELL = {"bash", "sh", "shell", "console", "zsh"}

FIRST_COMMANDS = [
    "pip install -e . && flexitraj compare problems/halfstep13.toml",
    'pip install -e ".[test]" && python3 -m pytest -q',
]


def blocks(lang: set[str] | str) -> list[str]:
    langs = {lang} if isinstance(lang, str) else lang
    return [m.group(2) for m in FENCE.finditer(README.read_text(encoding="utf-8"))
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


def shell_commands() -> list[str]:
    cmds = []
    for block in blocks(SHELL):
        for line in block.splitlines():
            line = _strip_comment(line)
            if line.startswith("$ "):
                line = line[2:]
            if line:
                cmds.append(" ".join(line.split()))
    return cmds


def test_first_two_commands_install_compare_and_test():
    cmds = shell_commands()
    assert len(cmds) >= 2, "the README should open with the install+compare and install+pytest commands"
    assert cmds[:2] == FIRST_COMMANDS


PY_BLOCKS = blocks("python")


def test_readme_has_python_examples():
    assert PY_BLOCKS, "the README has no ```python example"


@pytest.mark.parametrize("source", PY_BLOCKS, ids=[f"block{i}" for i in range(len(PY_BLOCKS))])
def test_python_block_runs(source, monkeypatch, capsys):
    monkeypatch.chdir(ROOT)
    namespace = {"__name__": "__readme__"}
    exec(compile(source, f"{README.name} (python block)", "exec"), namespace)


def test_relative_links_exist():
    """Images and links to files of the repository (``](docs/figures/x.png)``) resolve."""
    text = README.read_text(encoding="utf-8")
    missing = []
    for target in re.findall(r"\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)", text):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.I) or target.startswith("#"):
            continue                                    # URLs, anchors
        path = target.split("#", 1)[0]
        if path and not (ROOT / path).exists():
            missing.append(target)
    for target in re.findall(r"<img[^>]*\bsrc=\"([^\"]+)\"", text):
        if not re.match(r"^[a-z][a-z0-9+.-]*:", target, re.I) and not (ROOT / target).exists():
            missing.append(target)
    assert not missing, f"README links to missing files: {missing}"
