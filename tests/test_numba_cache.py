"""The numba cache folder is keyed on the kernel sources (mabsense/numba_cache.py).

Nothing in the repository is edited: copies of the sources in a temporary folder
stand in for an edit.
"""

import shutil
from pathlib import Path

import pytest

from mabsense.fast import CACHE_DIR
from mabsense.numba_cache import cache_dir, kernel_sources, package_roots, source_hash


@pytest.fixture
def copy(tmp_path: Path) -> dict[str, Path]:
    """A copy of the three source folders, mapped like pyproject.toml maps them."""
    roots = package_roots()
    out = {}
    for name, folder in roots.items():
        target = tmp_path / "src" / name.replace(".", "_")
        shutil.copytree(folder, target, ignore=shutil.ignore_patterns("__pycache__"))
        out[name] = target
    return out


def test_this_process_uses_the_keyed_folder() -> None:
    from numba.core import config

    assert Path(config.CACHE_DIR) == CACHE_DIR
    assert CACHE_DIR.name.endswith(source_hash(package_roots())[:16])


def test_the_closure_holds_the_kernels_and_what_they_import() -> None:
    names = set(kernel_sources(package_roots()))
    assert {"mabsense.fast.search.rtbss", "mabsense.fast.model.belief"} <= names
    # fast/search/whittle.py reads LAMBDAS from the reference's lambda_grid
    assert {"mabsense.reference.whittle", "mabsense.reference.exact"} <= names
    # code no kernel imports does not invalidate the cache
    assert "mabsense.reference.theory.report" not in names
    assert "mabsense.fast.experiments.paper.cases" not in names


def test_an_edit_to_an_imported_module_moves_the_cache(
    copy: dict[str, Path], tmp_path: Path
) -> None:
    here = tmp_path / "here"
    first = cache_dir(copy, here)
    assert cache_dir(copy, here) == first  # same sources, same folder
    # an edit to a module a kernel imports (not the kernel's own file)
    helper = copy["mabsense.reference"] / "whittle.py"
    helper.write_text(helper.read_text() + "\n# edited\n")
    second = cache_dir(copy, here)
    assert second != first and second.parent == first.parent
    # an edit outside the closure keeps the compiled kernels
    report = copy["mabsense.reference"] / "theory" / "report.py"
    report.write_text(report.read_text() + "\n# edited\n")
    assert cache_dir(copy, here) == second


def test_timestamps_do_not_matter(copy: dict[str, Path], tmp_path: Path) -> None:
    before = source_hash(copy)
    for path in copy["mabsense.fast"].rglob("*.py"):
        path.touch()
    assert source_hash(copy) == before


def test_a_user_cache_dir_is_the_base(
    copy: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "user"))
    folder = cache_dir(copy, tmp_path / "here")
    assert folder.parent == tmp_path / "user" and folder.name.startswith("mabsense-")
