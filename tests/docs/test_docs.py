"""The API reference (docs/api, Sphinx: autodoc + napoleon + autosummary) builds from the
docstrings with warnings as errors, and documents every subpackage.

Skipped when Sphinx is absent (it is in the ``test`` and ``docs`` extras). The build is
the documented command, ``python3 -m sphinx -W --keep-going -b html docs/api OUT``, into
a temporary folder; it takes about 20 s of CPU.
"""
from __future__ import annotations

import os
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("sphinx")

import flexitraj  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
API = ROOT / "docs" / "api"


def test_every_subpackage_has_a_page():
    packages = {m.name for m in pkgutil.iter_modules(flexitraj.__path__) if m.ispkg}
    pages = {p.stem for p in API.glob("*.rst")} - {"index"}
    assert packages == pages
    index = (API / "index.rst").read_text(encoding="utf-8")
    for name in packages:
        assert f"\n   {name}\n" in index, f"{name} is not in the toctree of docs/api/index.rst"


def test_api_docs_build_without_warnings(tmp_path):
    out = tmp_path / "html"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]), MPLBACKEND="Agg")
    proc = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
         "-d", str(tmp_path / "doctrees"), str(API), str(out)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-6000:]
    assert "WARNING" not in proc.stderr and "ERROR" not in proc.stderr, proc.stderr[-6000:]
    index = (out / "index.html").read_text(encoding="utf-8")
    for name in ("flexitraj.synthesize", "flexitraj.simulate", "flexitraj.Reference"):
        assert f'id="{name}"' in index, name
    model = (out / "model.html").read_text(encoding="utf-8")
    assert 'id="flexitraj.model.dynamics.ElasticModel"' in model
