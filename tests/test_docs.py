"""The documentation: the site builds with warnings as errors, every example in it runs,
and the README stays a short front page whose tables match the registries."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

#: Minutes rather than seconds: outside the quick suite (pytest -m "not slow"); CI runs it.
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
RUNNER = DOCS / "_ext" / "run_examples.py"
#: Pages written by hand (the generated API pages and a build folder are not).
PAGES = sorted(
    p for p in DOCS.rglob("*.md") if not {"_build", "generated"} & set(p.relative_to(DOCS).parts)
)
README = (ROOT / "README.md").read_text()


@pytest.mark.skipif(importlib.util.find_spec("sphinx") is None, reason="needs the docs extra")
def test_the_site_builds_without_warnings(tmp_path: Path) -> None:
    """``sphinx -W``: a warning (a stale autodoc target, a broken link in a page, a page
    in no table of contents) fails the build."""
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "sphinx",
            "-W",
            "--keep-going",
            "-q",
            "-b",
            "html",
            "docs",
            str(tmp_path / "html"),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr[-5000:]
    assert (tmp_path / "html" / "api" / "generated" / "mabsense.fast.search.settings.html").exists()


@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(DOCS)) for p in PAGES])
def test_the_examples_of_a_page_run(page: Path, tmp_path: Path) -> None:
    """Every python block and every ``% runnable`` shell block of the page, in order, in
    a fresh folder (docs/_ext/run_examples.py; docs/developer/testing.md)."""
    done = subprocess.run(
        [sys.executable, str(RUNNER), str(page), str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    if done.returncode == 3:
        pytest.skip(done.stdout.strip())
    assert done.returncode == 0, (done.stdout + done.stderr)[-6000:]


def test_the_runner_reads_marks_and_fences() -> None:
    sys.path.insert(0, str(RUNNER.parent))
    try:
        import run_examples
    finally:
        sys.path.remove(str(RUNNER.parent))
    text = (
        "% runnable\n```bash\nmabsense --help\n```\n"
        "```{include} x.md\n```\n"
        "% not-run: why\n```python\nx\n```\n"
    )
    found = run_examples.blocks(text)
    assert [(b.language, b.mark, b.line, b.text) for b in found] == [
        ("bash", "runnable", 3, "mabsense --help"),
        ("{include}", "", 6, ""),
        ("python", "not-run", 9, "x"),
    ]


def test_the_readme_is_a_short_front_page() -> None:
    assert len(README.splitlines()) <= 200
    paths = re.findall(r"(?<![\w.])/(?:tmp|work|root|home|Users|opt|var)/\S*", README)
    assert not paths, paths
    assert not re.search(r"[A-Za-z]:\\\\", README)
    assert not re.search(r"\bload average\b|\bissue \d+\b", README, re.I)


def test_the_readme_test_command_installs_every_extra_ci_needs() -> None:
    """.ci/run runs the first line with ``.venv/bin/python -m pytest``."""
    line = next(s for s in README.splitlines() if ".venv/bin/python -m pytest" in s)
    assert line.startswith("python3 -m venv .venv && ")
    assert "'.[test,dask,gym,pomdp,docs,dev]'" in line
    assert line.endswith(".venv/bin/python -m pytest tests proofs_check")


def test_the_readme_tables_are_the_registries() -> None:
    """Every planner and bound is in the README's tables, each bound with its kind."""
    import mabsense
    from mabsense.fast.search.bound_registry import BOUNDS

    for bound in BOUNDS:
        kind = "valid" if bound.valid else "heuristic"
        assert re.search(rf"^\| `{re.escape(bound.name)}` \| {kind} \|", README, re.M), bound.name
    planner_rows = "\n".join(s for s in README.splitlines() if s.startswith("| `"))
    for entry in mabsense.registered_planners():
        assert f"`{entry.name}`" in planner_rows, entry.name


@pytest.mark.skipif(
    not (Path(sys.executable).parent / "ruff").exists(), reason="needs the dev extra (ruff)"
)
def test_ruff_is_clean() -> None:
    done = subprocess.run(
        [str(Path(sys.executable).parent / "ruff"), "check", "."],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stdout[-5000:]
