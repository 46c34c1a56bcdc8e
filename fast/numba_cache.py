"""Where numba caches the compiled kernels: a folder keyed on a hash of their sources.

numba's ``cache=True`` checks only the timestamp of the file that defines a
kernel, so an edit to a module the kernel imports (a helper kernel, a constant
such as ``LAMBDAS`` computed from the reference) could leave a stale kernel in
the cache.  Here the cache folder is named after a SHA-256 of the *kernel
sources*: every module of the package that uses numba, and every first-party
module those import, transitively (read statically from their ``import``
statements, function-level ones included).  A kernel's compiled code can depend
only on code its module runs and on the names it imports, which are in that
closure, so any edit that could change a kernel selects a new, empty folder,
and no kernel older than its sources is ever loaded; edits elsewhere (the theory
checks, the CLI, the reports, the public API's lazy name table) keep the
compiled kernels.  A package ``__init__`` that Python merely passes through on
the way to a submodule is not in the closure unless something imports a name
from it: none of ours defines what a kernel reads (``mabsense/__init__.py`` only
lists lazy names; ``fast/__init__.py`` sets this cache folder).

:func:`configure` runs when ``mabsense.fast`` is first imported, before any
kernel is defined (numba reads ``config.CACHE_DIR`` when a ``cache=True``
function is decorated).  The folder is ``fast/__pycache__/numba-<hash>`` next to
the sources; where that is not writable, ``$XDG_CACHE_HOME/mabsense/numba-<hash>``
(``~/.cache``).  A ``NUMBA_CACHE_DIR`` set by the user is the base instead
(``$NUMBA_CACHE_DIR/mabsense-<hash>``).  Old ``numba-*`` folders are never read
again and may be deleted at any time.  Tested in tests/test_numba_cache.py.
"""

from __future__ import annotations

import ast
import hashlib
import importlib.util
import os
from collections.abc import Mapping
from pathlib import Path

__all__ = ["cache_dir", "configure", "kernel_sources", "package_roots", "source_hash"]

#: Hex digits of the source hash in the folder name.
HASH_DIGITS = 16
#: The distribution's packages whose folders are mapped separately (pyproject.toml).
PACKAGES = ("mabsense", "mabsense.fast", "mabsense.reference")


def package_roots() -> dict[str, Path]:
    """{package: folder} of the distribution, found without importing the packages."""
    roots = {}
    for name in PACKAGES:
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.submodule_search_locations:
            roots[name] = Path(next(iter(spec.submodule_search_locations))).resolve()
    return roots


def _modules(roots: Mapping[str, Path]) -> dict[str, Path]:
    """Every module of the distribution: dotted name -> file (innermost root wins)."""
    out: dict[str, Path] = {}
    for package, root in sorted(roots.items(), key=lambda item: len(item[0])):
        for path in root.rglob("*.py"):
            if "__pycache__" in path.parts:
                continue
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join([package, *parts])] = path
    return out


def _imports(path: Path, name: str, modules: Mapping[str, Path]) -> set[str]:
    """First-party modules that ``path`` (module ``name``) imports (a name imported
    from a module counts as that module, or as its submodule of that name)."""
    found = set()
    is_package = path.name == "__init__.py"
    for node in ast.walk(ast.parse(path.read_bytes(), filename=str(path))):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = name.split(".")
                anchor = anchor[: len(anchor) - node.level + (1 if is_package else 0)]
                base = ".".join([*anchor, base] if base else anchor)
            targets = [base] + [f"{base}.{alias.name}" for alias in node.names]
        found.update(targets)
    return {m for m in found if m in modules}


def _uses_numba(path: Path) -> bool:
    """Whether a module imports numba (so it may define kernels)."""
    source = path.read_bytes()
    if b"numba" not in source:
        return False
    for node in ast.walk(ast.parse(source, filename=str(path))):
        if isinstance(node, ast.Import) and any(
            a.name.split(".")[0] == "numba" for a in node.names
        ):
            return True
        if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "numba":
            return True
    return False


def kernel_sources(roots: Mapping[str, Path]) -> dict[str, Path]:
    """The modules that can change a compiled kernel (module docstring): name -> file."""
    modules = _modules(roots)
    todo = [m for m, path in modules.items() if _uses_numba(path)]
    closure: set[str] = set()
    while todo:
        name = todo.pop()
        if name in closure:
            continue
        closure.add(name)
        todo.extend(_imports(modules[name], name, modules))
    return {m: modules[m] for m in sorted(closure)}


def source_hash(roots: Mapping[str, Path]) -> str:
    """SHA-256 (hex) of the kernel sources: their module names and contents.

    Independent of where the folders lie and of file timestamps.
    """
    digest = hashlib.sha256()
    for name, path in kernel_sources(roots).items():
        digest.update(name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return os.access(folder, os.W_OK)


def cache_dir(roots: Mapping[str, Path], here: Path | None = None) -> Path:
    """The cache folder for the kernel sources below ``roots`` (module docstring).

    ``here`` is the folder whose ``__pycache__`` holds the cache (default: this
    module's folder, ``fast/``).
    """
    key = source_hash(roots)[:HASH_DIGITS]
    user = os.environ.get("NUMBA_CACHE_DIR")
    if user:
        return Path(user) / f"mabsense-{key}"
    local = Path(here or Path(__file__).parent) / "__pycache__" / f"numba-{key}"
    if _writable(local):
        return local
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(xdg) / "mabsense" / f"numba-{key}"


def configure() -> Path:
    """Point numba's cache at :func:`cache_dir` of this package; returns the folder."""
    from numba.core import config

    folder = cache_dir(package_roots())
    config.CACHE_DIR = str(folder)
    return folder
