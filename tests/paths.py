"""Paths every test shares: the repository root, its ``problems/`` folder and the test
data (``tests/data``). ``tests/conftest.py`` puts ``tests/`` on ``sys.path``, so a test
file anywhere under ``tests/`` reads them with ``from paths import ROOT, PROBLEMS, DATA``."""
from __future__ import annotations

from pathlib import Path

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
PROBLEMS = ROOT / "problems"
DATA = TESTS / "data"
BAD = DATA / "bad"
