"""One import name: mabsense, mabsense.reference, mabsense.fast (issue 9).

* No source imports the folders reference/ or fast/ as top-level packages
  (ruff's banned-api says the same; this test needs no ruff).
* The wheel installs only ``mabsense``: imported from outside the checkout,
  ``import fast`` and ``import reference`` fail and ``import mabsense`` works.
"""

import ast
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

#: Minutes rather than seconds: outside the quick suite (pytest -m "not slow"); CI runs it.
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
SOURCES = [
    p
    for folder in ("mabsense", "reference", "fast", "tests", "proofs_check")
    for p in (ROOT / folder).rglob("*.py")
    if "__pycache__" not in p.parts
]
BANNED = {"reference", "fast"}


def _top_level_imports(path: Path) -> list[tuple[int, str]]:
    out = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.lineno, node.module))
    return out


def test_no_bare_reference_or_fast_import() -> None:
    bad = [
        f"{p.relative_to(ROOT)}:{line}: import {name}"
        for p in SOURCES
        for line, name in _top_level_imports(p)
        if name.split(".")[0] in BANNED
    ]
    assert not bad, "\n".join(bad)


def test_tests_do_not_import_proofs_check_internals() -> None:
    bad = [
        f"{p.relative_to(ROOT)}:{line}: import {name}"
        for p in (ROOT / "tests").rglob("*.py")
        for line, name in _top_level_imports(p)
        if name.split(".")[0] == "proofs_check"
    ]
    assert not bad, "\n".join(bad)


def test_import_mabsense_is_cheap() -> None:
    """The public API loads lazily: no numba, sympy or numpy on ``import mabsense``."""
    code = (
        "import sys, mabsense\n"
        "print(sorted(m for m in ('numba', 'sympy', 'numpy') if m in sys.modules))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(ROOT)],
        check=True,
        capture_output=True,
    )
    (found,) = out.glob("mabsense-*.whl")
    return found


def test_the_version_has_one_source(wheel: Path) -> None:
    """pyproject.toml reads ``mabsense.__version__`` (dynamic): the installed metadata and
    the wheel carry it, and pyproject.toml states no version of its own."""
    import importlib.metadata
    import tomllib

    import mabsense

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert "version" not in project and "version" in project["dynamic"]
    assert importlib.metadata.version("mabsense") == mabsense.__version__
    assert wheel.name.startswith(f"mabsense-{mabsense.__version__}-")


def test_the_wheel_holds_one_top_level_package(wheel: Path) -> None:
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert tops == {"mabsense"}
    for module in ("reference/exact.py", "fast/search/rtbss.py", "fast/experiments/runs/runner.py"):
        assert f"mabsense/{module}" in names


def test_installed_from_the_wheel_outside_the_checkout(wheel: Path, tmp_path: Path) -> None:
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    code = """
import importlib, sys
for name in ("fast", "reference"):
    try:
        importlib.import_module(name)
    except ImportError:
        pass
    else:
        sys.exit(f"import {name} works: it must not")
import mabsense, mabsense.reference.exact, mabsense.fast.search.planners
from mabsense.reference.exact import ln
assert float(ln(2)) > 0.69
print(mabsense.reference.exact.__file__)
print(mabsense.fast.search.planners.__file__)
"""
    done = subprocess.run(
        [sys.executable, "-c", code],
        cwd=elsewhere,
        env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    for line in done.stdout.split():
        assert Path(line).is_relative_to(site), line


def test_the_installed_wheel_ships_the_benchmark_problem(wheel: Path, tmp_path: Path) -> None:
    """The ``cli`` benchmark's problem file is package data (issue 17 item 4): installed
    from the wheel, outside the checkout, it loads through importlib.resources."""
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    code = """
import json
from mabsense.fast.experiments.bench.cli import PROBLEM, shipped_problem
with shipped_problem() as path:
    problem = json.loads(path.read_text())
print(path)
print(PROBLEM, problem["grid"])
"""
    done = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    path, shown = done.stdout.strip().splitlines()
    assert Path(path).is_relative_to(site), path
    assert shown == "paper_6x6_case1.json [6, 6]"
