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
lists lazy names; ``fast/__init__.py`` and ``reference/certify/__init__.py`` only
call :func:`install`).

When.  numba reads ``config.CACHE_DIR`` when a ``cache=True`` function is
decorated, so the folder must be set after numba is imported and before the first
kernel module is.  :func:`install` (called by ``mabsense.fast`` and
``mabsense.reference.certify``, the two packages that define kernels, when they are
imported) sets it at once if numba is already imported, and otherwise when numba
is first imported (a one-shot import hook on ``sys.meta_path`` that runs after
numba's package module has executed): importing a package that merely *may* use
numba (the planner registry, the CLI's parsers) imports neither numba nor the
sources' hash, so ``mabsense --help`` stays cheap (tests/test_layers.py).

The folder is ``mabsense/__pycache__/numba-<hash>`` next to the sources; where
that is not writable, ``$XDG_CACHE_HOME/mabsense/numba-<hash>`` (``~/.cache``).  A
``NUMBA_CACHE_DIR`` set by the user is the base instead
(``$NUMBA_CACHE_DIR/mabsense-<hash>``).  Old ``numba-*`` folders are never read
again and may be deleted at any time.

The hash costs a read and a parse of every source file; each process would pay it
(about half a second), so a memo beside the cache folders (``sources-<n>.json``)
keeps, per file, its size, modification time, content hash and the facts read from
it (whether it imports numba, what it imports).  A file whose size and nanosecond
modification time are unchanged is not read again; any other file is.  The hash is
still of the contents (a copy of the sources in another folder, or with other
timestamps, has the same hash).  Tested in tests/test_numba_cache.py.
"""

from __future__ import annotations

import ast
import contextlib
import hashlib
import importlib.util
import json
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import ModuleType

__all__ = [
    "announce",
    "cache_dir",
    "cached",
    "folder",
    "install",
    "kernel_sources",
    "package_roots",
    "source_hash",
]

#: Hex digits of the source hash in the folder name.
HASH_DIGITS = 16
#: The distribution's packages whose folders are mapped separately (pyproject.toml).
PACKAGES = ("mabsense", "mabsense.fast", "mabsense.reference")
#: The memo's format (a new number ignores older memos).
MEMO_VERSION = 1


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


def _facts(source: bytes, path: Path, name: str) -> dict:
    """What the hash needs from one file: its content hash, whether it imports numba,
    and the modules it imports (absolute names, a name imported from a module counted
    as that module and as its submodule of that name)."""
    facts = {"sha": hashlib.sha256(source).hexdigest(), "numba": False, "imports": []}
    if b"import" not in source:
        return facts
    targets: set[str] = set()
    is_package = path.name == "__init__.py"
    for node in ast.walk(ast.parse(source, filename=str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
            targets.update(names)
            facts["numba"] |= any(n.split(".")[0] == "numba" for n in names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = name.split(".")
                anchor = anchor[: len(anchor) - node.level + (1 if is_package else 0)]
                base = ".".join([*anchor, base] if base else anchor)
            elif base.split(".")[0] == "numba":
                facts["numba"] = True
            targets.add(base)
            targets.update(f"{base}.{alias.name}" for alias in node.names)
    facts["imports"] = sorted(targets)
    return facts


class _Memo:
    """The per-file facts of earlier runs (module docstring), keyed by resolved path."""

    def __init__(self, path: Path | None) -> None:
        self.path = path
        self.entries: dict[str, dict] = {}
        self.changed = False
        if path is not None:
            with contextlib.suppress(OSError, ValueError):
                data = json.loads(path.read_text(encoding="utf-8"))
                if isinstance(data, dict) and data.get("version") == MEMO_VERSION:
                    self.entries = data.get("files", {})

    def facts(self, path: Path, name: str) -> dict:
        key = str(path)
        stat = path.stat()
        entry = self.entries.get(key)
        if entry and entry.get("stat") == [stat.st_size, stat.st_mtime_ns]:
            return entry
        entry = {"stat": [stat.st_size, stat.st_mtime_ns], **_facts(path.read_bytes(), path, name)}
        self.entries[key] = entry
        self.changed = True
        return entry

    def save(self) -> None:
        """Write the memo whole or not at all (another process may write it too)."""
        if self.path is None or not self.changed:
            return
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        with contextlib.suppress(OSError):
            tmp.write_text(json.dumps({"version": MEMO_VERSION, "files": self.entries}))
            os.replace(tmp, self.path)
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)


def _closure(roots: Mapping[str, Path], memo: _Memo) -> dict[str, tuple[Path, str]]:
    """name -> (file, content hash) of the modules that can change a compiled kernel."""
    modules = _modules(roots)
    facts = {m: memo.facts(path, m) for m, path in modules.items()}
    todo = [m for m, f in facts.items() if f["numba"]]
    closure: set[str] = set()
    while todo:
        name = todo.pop()
        if name in closure:
            continue
        closure.add(name)
        todo.extend(t for t in facts[name]["imports"] if t in modules)
    return {m: (modules[m], facts[m]["sha"]) for m in sorted(closure)}


def kernel_sources(roots: Mapping[str, Path]) -> dict[str, Path]:
    """The modules that can change a compiled kernel (module docstring): name -> file."""
    return {m: path for m, (path, _) in _closure(roots, _Memo(None)).items()}


def _hash(roots: Mapping[str, Path], memo: _Memo) -> str:
    digest = hashlib.sha256()
    for name, (_, sha) in _closure(roots, memo).items():
        digest.update(name.encode() + b"\0" + sha.encode() + b"\0")
    return digest.hexdigest()


def source_hash(roots: Mapping[str, Path]) -> str:
    """SHA-256 (hex) of the kernel sources: their module names and content hashes.

    Independent of where the folders lie and of file timestamps.
    """
    return _hash(roots, _Memo(None))


def _writable(path: Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return os.access(path, os.W_OK)


def _base(here: Path | None) -> tuple[Path, str]:
    """The folder holding the cache folders, and the cache folders' name prefix."""
    user = os.environ.get("NUMBA_CACHE_DIR")
    if user:
        return Path(user), "mabsense-"
    local = Path(here or Path(__file__).parent) / "__pycache__"
    if _writable(local):
        return local, "numba-"
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(xdg) / "mabsense", "numba-"


def cache_dir(roots: Mapping[str, Path], here: Path | None = None) -> Path:
    """The cache folder for the kernel sources below ``roots`` (module docstring).

    ``here`` is the folder whose ``__pycache__`` holds the cache (default: this
    module's folder, ``mabsense/``).
    """
    base, prefix = _base(here)
    memo = _Memo(base / f"sources-{MEMO_VERSION}.json" if _writable(base) else None)
    key = _hash(roots, memo)[:HASH_DIGITS]
    memo.save()
    return base / f"{prefix}{key}"


_FOLDER: list[Path] = []


def folder() -> Path:
    """This installation's cache folder (computed once per process)."""
    if not _FOLDER:
        _FOLDER.append(cache_dir(package_roots()))
    return _FOLDER[0]


def _apply() -> None:
    """Point numba's ``config.CACHE_DIR`` at :func:`folder`."""
    from numba.core import config

    config.CACHE_DIR = str(folder())


class _Loader:
    """numba's own loader, followed by :func:`_apply` (every other attribute is the
    original loader's)."""

    def __init__(self, loader: object) -> None:
        self._loader = loader

    def create_module(self, spec: object) -> ModuleType | None:
        return self._loader.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        self._loader.exec_module(module)
        _apply()

    def __getattr__(self, name: str) -> object:
        return getattr(self._loader, name)


class _AfterNumba:
    """A one-shot finder: numba's spec, with :class:`_Loader` around its loader."""

    def find_spec(self, fullname: str, path: object = None, target: object = None) -> object:
        if fullname != "numba":
            return None
        with contextlib.suppress(ValueError):
            sys.meta_path.remove(self)
        spec = importlib.util.find_spec("numba")
        if spec is not None and spec.loader is not None:
            spec.loader = _Loader(spec.loader)
        return spec


_HOOK = _AfterNumba()


def install() -> None:
    """Set numba's cache folder now if numba is imported, else when it is (docstring)."""
    if "numba" in sys.modules:
        _apply()
    elif _HOOK not in sys.meta_path:
        sys.meta_path.insert(0, _HOOK)


def cached(module: str) -> bool:
    """Whether the cache folder holds compiled kernels of ``module`` (a dotted name of a
    kernel module, e.g. ``mabsense.reference.certify.kernels``): numba names its index
    files ``<module file stem>.<function>-<line>.pyXY.nbi``, in a subfolder per source
    folder.  False means the next warm-up compiles."""
    stem = module.rsplit(".", 1)[-1]
    root = folder()
    return root.is_dir() and any(root.glob(f"*/{stem}.*.nbi"))


def announce(modules: Sequence[str]) -> bool:
    """Say on stderr that the kernels are being compiled, when the cache lacks those of
    any of ``modules`` (the first run after an install or an edit takes a minute or
    more); returns whether it said so.  Called before a warm-up (issue 23 item 9)."""
    if all(cached(m) for m in modules):
        return False
    print(
        "mabsense: compiling the numba kernels (the first run after an install or an edit; "
        "they are cached for the next runs)...",
        file=sys.stderr,
        flush=True,
    )
    return True
