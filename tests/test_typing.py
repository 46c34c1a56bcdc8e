"""mypy is clean on the public API (the ``files`` of ``[tool.mypy]`` in pyproject.toml)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

#: Minutes rather than seconds: outside the quick suite (pytest -m "not slow"); CI runs it.
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.skipif(importlib.util.find_spec("mypy") is None, reason="needs the dev extra (mypy)")
def test_mypy_is_clean_on_the_public_api() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "mypy", "--no-incremental"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stdout[-5000:]
    assert "Success: no issues found" in done.stdout


def test_the_package_ships_its_type_hints() -> None:
    """PEP 561: the marker file is in the package and in its package data."""
    assert (ROOT / "mabsense" / "py.typed").exists()
    assert '"py.typed"' in (ROOT / "pyproject.toml").read_text()
