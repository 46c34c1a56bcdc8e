"""Layers point one way and the command line starts light (issue 17 items 4, 8 and 9).

* reference/ (the exact oracle) imports nothing from fast/, not even in a function;
* the names both halves share live in mabsense/core.py, which loads no numpy, numba,
  sympy or networkx, and nothing imports them from their old homes;
* ``mabsense --help`` and an argument error load none of those either;
* nothing in the library reads tests/ (a problem the library needs ships in mabsense/data);
* every package's docstring names its modules and subpackages.
"""

from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LIBRARY = ("mabsense", "reference", "fast")
HEAVY = ("numba", "numpy", "sympy", "networkx", "scipy", "matplotlib", "flint")
#: Names moved to mabsense/core.py (issue 17 item 4), by the modules they came from.
MOVED = {
    "mabsense.reference.limits": {
        "LimitError",
        "DEFAULT_MEMORY",
        "available_memory",
        "format_bytes",
        "format_count",
        "memory_limit",
    },
    "mabsense.reference.value_iteration": {"check_horizon"},
    "mabsense.reference.theory.report": {"git_revision"},
    "mabsense.fast.experiments.cli": {"portable_command", "PATH_OPTIONS"},
}


def _sources(*folders: str) -> list[Path]:
    return [
        p
        for folder in folders
        for p in (ROOT / folder).rglob("*.py")
        if "__pycache__" not in p.parts
    ]


def _imports(path: Path) -> list[tuple[int, str, list[str]]]:
    """(line, module, names) of every import of a file, function-local ones included."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name, []) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.lineno, node.module, [a.name for a in node.names]))
    return out


def test_the_reference_imports_nothing_from_fast() -> None:
    bad = [
        f"{p.relative_to(ROOT)}:{line}: import {module}"
        for p in _sources("reference")
        for line, module, names in _imports(p)
        if module == "mabsense.fast"
        or module.startswith("mabsense.fast.")
        or (module == "mabsense" and "fast" in names)
    ]
    assert not bad, "\n".join(bad)


def test_nothing_imports_a_moved_name_from_its_old_home() -> None:
    bad = [
        f"{p.relative_to(ROOT)}:{line}: from {module} import {sorted(set(names) & MOVED[module])}"
        for p in _sources(*LIBRARY, "tests", "proofs_check")
        for line, module, names in _imports(p)
        if module in MOVED and set(names) & MOVED[module]
    ]
    assert not bad, "\n".join(bad)


def _loaded(code: str) -> list[str]:
    """The heavy modules loaded after running ``code`` in a fresh interpreter."""
    probe = f"{code}\nimport sys\nprint(sorted(m for m in {HEAVY!r} if m in sys.modules))"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    return json.loads(done.stdout.strip().splitlines()[-1].replace("'", '"'))


def test_the_core_module_is_light() -> None:
    assert _loaded("import mabsense.core, mabsense.numba_cache") == []


@pytest.mark.parametrize(
    "argv",
    [
        ["--help"],
        ["plan", "--help"],
        ["simulate", "--help"],
        ["reproduce", "--help"],
        ["certify", "--help"],
        ["bench", "--help"],
        ["plan", "x.json"],  # an argument error: -T is missing
        ["reproduce", "--beliefs", "0"],
        ["certify", "--horizon", "x"],
    ],
)
def test_help_and_argument_errors_load_nothing_heavy(argv: list[str]) -> None:
    code = (
        "import contextlib, io, sys\n"
        "from mabsense.cli import main\n"
        "out, err = io.StringIO(), io.StringIO()\n"
        "with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):\n"
        "    try:\n"
        f"        main({argv!r})\n"
        "    except SystemExit:\n"
        "        pass"
    )
    assert _loaded(code) == []


def _strings(path: Path) -> list[tuple[int, str]]:
    """The string constants of a module that are not docstrings."""
    tree = ast.parse(path.read_text(), filename=str(path))
    docs = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                docs.add(id(body[0].value))
    return [
        (n.lineno, n.value)
        for n in ast.walk(tree)
        if isinstance(n, ast.Constant) and isinstance(n.value, str) and id(n) not in docs
    ]


def test_the_library_reads_nothing_from_tests() -> None:
    bad = [
        f"{p.relative_to(ROOT)}:{line}: {text!r}"
        for p in _sources(*LIBRARY)
        for line, text in _strings(p)
        if text == "tests" or text.startswith(("tests/", "tests\\"))
    ]
    assert not bad, "\n".join(bad)


def test_the_shipped_problem_is_the_tests_copy() -> None:
    from mabsense.fast.experiments.bench.cli import shipped_problem

    with shipped_problem() as path:
        shipped = path.read_bytes()
    assert shipped == (ROOT / "tests" / "problems" / "paper_6x6_case1.json").read_bytes()


def _packages() -> list[Path]:
    return sorted(p.parent for p in _sources(*LIBRARY) if p.name == "__init__.py")


@pytest.mark.parametrize("package", _packages(), ids=lambda p: p.relative_to(ROOT).as_posix())
def test_package_docstrings_list_their_modules(package: Path) -> None:
    doc = ast.get_docstring(ast.parse((package / "__init__.py").read_text())) or ""
    names = [
        p.stem
        for p in package.glob("*.py")
        if p.stem not in ("__init__", "__main__") and not p.stem.startswith("_")
    ] + [d.name for d in package.iterdir() if (d / "__init__.py").exists()]
    named = set(re.findall(r"``(?:[\w.]*\.)?(\w+)``", doc)) | set(re.findall(r"(\w+)/", doc))
    missing = [n for n in sorted(names) if n not in named]
    assert not missing, f"{package.relative_to(ROOT)}/__init__.py does not name {missing}"
