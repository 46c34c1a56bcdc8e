"""What both halves share: provenance, limits and validation, at no import cost.

mabsense.reference (the exact oracle) and mabsense.fast (the float planners and the
experiments) both use these helpers, and reference/ imports nothing from fast/
(tests/test_layers.py), so they live here, below both.  This module imports the
standard library only (no numpy, numba, sympy or networkx; tests/test_layers.py
checks it in a fresh interpreter), so a command's argument parsing and its refusals
stay cheap.

* Provenance: :func:`git_revision` (the checkout's revision, as the reports record
  it) and :func:`portable_command` (the command line as a report records it, with no
  path of this machine).
* Limits: :class:`LimitError` (an instance above a size limit: one line naming the
  field, exit code 2), the memory limit of a command (:func:`memory_limit`, from
  ``--max-memory`` or the smaller of :data:`DEFAULT_MEMORY` and the machine's
  available memory, :func:`available_memory`), and the formatting of counts and sizes
  in messages (:func:`format_count`, :func:`format_bytes`).
* Validation: :func:`check_horizon`.
"""

from __future__ import annotations

import math
import os
import subprocess
from collections.abc import Sequence
from pathlib import Path

__all__ = [
    "DEFAULT_MEMORY",
    "PATH_OPTIONS",
    "LimitError",
    "available_memory",
    "check_horizon",
    "format_bytes",
    "format_count",
    "git_revision",
    "memory_limit",
    "portable_command",
]

# -- provenance -----------------------------------------------------------------------


def _git(*args: str) -> str:
    """The output of a git command in the package's checkout."""
    here = Path(__file__).resolve().parent
    done = subprocess.run(["git", *args], capture_output=True, text=True, check=True, cwd=here)
    return done.stdout.strip()


def git_revision() -> str:
    """The short git revision of the package's checkout, or 'unknown'; with -dirty when a
    tracked file outside reports/ differs from it (the generated reports do not count: a
    run that writes one report must not mark the next report of the same run dirty)."""
    try:
        rev = _git("rev-parse", "--short", "HEAD")
        dirty = _git(
            "status", "--porcelain", "--untracked-files=no", "--", ":/", ":(top,exclude)reports"
        )
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return rev + ("-dirty" if dirty else "")


#: Options whose value is a path: recorded relative to the working directory, or
#: as a placeholder when outside it (no machine path enters a report).
PATH_OPTIONS = ("--results", "--reports", "--out", "--counterexamples", "--report", "--gif")


def portable_command(prog: str, argv: Sequence[str], cwd: Path | None = None) -> str:
    """The command line as recorded in a report: no absolute path of this machine.

    A path option's value (:data:`PATH_OPTIONS`) is made relative to ``cwd`` when it
    lies below it, and replaced by a placeholder (``RESULTS``, ``REPORTS``...) otherwise.
    """
    here = (cwd or Path.cwd()).resolve()
    words, pending = [prog], None
    for word in argv:
        option, eq, value = word.partition("=")
        if pending is not None and not word.startswith("-"):  # ``certify --counterexamples``
            # is a flag there, a folder in ``theory``: an option after it is no value
            words.append(_portable_path(word, pending, here))
            pending = None
        elif eq and option in PATH_OPTIONS:
            words.append(f"{option}={_portable_path(value, option, here)}")
        else:
            words.append(word)
            pending = word if word in PATH_OPTIONS else None
    return " ".join(words)


def _portable_path(value: str, option: str, here: Path) -> str:
    path = Path(value)
    if not path.is_absolute():
        return value
    try:
        return path.resolve().relative_to(here).as_posix() or "."
    except ValueError:
        return option.lstrip("-").upper()


# -- limits ---------------------------------------------------------------------------

#: The memory a command may plan to use when no limit is given: the smaller of this
#: and the machine's available memory (a shared machine runs other work too).
DEFAULT_MEMORY = 2 * 2**30


class LimitError(ValueError):
    """An instance above a size limit.

    The message names the field, states the estimate and the limit, and says how
    to raise the limit; ``field`` is the option or entry that sets the size.
    """

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field


def format_count(n: int | float) -> str:
    """A count for a message: exact below 10^6, else three digits and an exponent."""
    if isinstance(n, int) and n < 10**6:
        return str(n)
    if isinstance(n, int) and n.bit_length() > 1000:
        return f"10^{math.log10(n):.1f}"
    return f"{float(n):.3g}"


def format_bytes(n: int | float) -> str:
    """A size in binary units (KiB, MiB, GiB, TiB; larger as a power of ten)."""
    for unit, scale in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= scale:
            if n >= 1000 * 2**40:
                return f"{float(n):.3g} bytes"
            return f"{n / scale:.1f} {unit}"
    return f"{int(n)} bytes"


def available_memory() -> int | None:
    """Bytes of memory available to this process now, or None when unknown.

    Linux's MemAvailable (/proc/meminfo), lowered to the cgroup's remaining
    allowance (memory.max - memory.current) inside a container; elsewhere the
    free physical pages (os.sysconf).
    """
    found = []
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                found.append(int(line.split()[1]) * 1024)
    except (OSError, ValueError, IndexError):
        pass
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        used = Path("/sys/fs/cgroup/memory.current").read_text().strip()
        if limit != "max":
            found.append(max(int(limit) - int(used), 0))
    except (OSError, ValueError):
        pass
    if not found:
        try:
            found.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (OSError, ValueError, AttributeError):
            return None
    return min(found)


def memory_limit(explicit: int | None = None) -> tuple[int, str]:
    """The memory limit of a command and how to state it in a refusal.

    ``explicit`` (from ``--max-memory``) wins; else the smaller of DEFAULT_MEMORY
    and the available memory.
    """
    if explicit is not None:
        return explicit, f"limit {format_bytes(explicit)} (--max-memory)"
    available = available_memory()
    if available is not None and available < DEFAULT_MEMORY:
        return available, (
            f"this machine has {format_bytes(available)} available (--max-memory overrides)"
        )
    return DEFAULT_MEMORY, (
        f"default limit {format_bytes(DEFAULT_MEMORY)}; raise it with --max-memory"
    )


# -- validation -----------------------------------------------------------------------


def check_horizon(horizon: object, minimum: int = 1) -> int:
    """A horizon must be an integer >= minimum (bool and float are refused)."""
    if isinstance(horizon, bool) or not isinstance(horizon, int):
        raise ValueError(f"horizon: expected an integer, got {horizon!r}")
    if horizon < minimum:
        raise ValueError(f"horizon: must be at least {minimum}, got {horizon}")
    return horizon
