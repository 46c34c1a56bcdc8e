"""Shared pieces of the command line: the bad-input error, exit codes, option types.

Every subcommand module (``mabsense.reference.cli``, ``mabsense.fast.search.cli``,
``mabsense.fast.experiments.cli``) builds its options from these, and
``mabsense.cli`` turns a :class:`UsageError` (or a ``ValueError`` naming a field)
into one line on stderr and exit code :data:`EXIT_BAD_INPUT`.  Importing this
module is cheap (no numba, no sympy).

:class:`Parser` is the ``argparse`` parser of every subcommand: an argparse error
is one line (no usage block) and exit code 2, and ``--option=--`` is refused
instead of silently meaning the default.  The output checks
(:func:`writable_file`, :func:`writable_folder`) run before any work, so an
unwritable ``--tree`` or ``--reports`` fails at once instead of after the search.
"""

from __future__ import annotations

import argparse
import math
import os
import re
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_FAILURE",
    "EXIT_INTERRUPTED",
    "MAX_MESSAGE",
    "MAX_SEED",
    "Parser",
    "UsageError",
    "byte_size",
    "horizons",
    "nonnegative_float",
    "nonnegative_int",
    "one_line",
    "positive_float",
    "positive_int",
    "seconds",
    "seed",
    "shorten",
    "writable_file",
    "writable_folder",
]

#: The exit code of every bad input (option value, problem file, size refusal).
EXIT_BAD_INPUT = 2
#: The exit code of an internal failure (a bug; the message says so).
EXIT_FAILURE = 1
#: The exit code after Ctrl-C (128 + SIGINT, the shell's convention).
EXIT_INTERRUPTED = 130
#: Messages are cut to this many characters (one line).
MAX_MESSAGE = 299
#: Seeds are integers 0..MAX_SEED (numpy's SeedSequence takes any of them).
MAX_SEED = 2**63 - 1
#: A horizon range may list at most this many horizons.
MAX_HORIZONS = 1000
#: Quoted option values are cut to this many characters.
SHOWN = 40


class UsageError(Exception):
    """A bad option value; the message is shown and the exit code is 2.

    ``prog`` (optional) is the command the message belongs to ("mabsense plan").
    """

    def __init__(self, message: str, prog: str | None = None) -> None:
        super().__init__(message)
        self.prog = prog


def shorten(text: str, limit: int = SHOWN) -> str:
    """``text`` cut to ``limit`` characters, saying how long it was."""
    if len(text) <= limit:
        return text
    return f"{text[: max(limit - 16, 8)]}...({len(text)} chars)"


def one_line(message: str, limit: int = MAX_MESSAGE) -> str:
    """A message as one line of at most ``limit`` characters (whitespace runs collapsed)."""
    text = re.sub(r"\s+", " ", message).strip()
    if len(text) <= limit:
        return text
    return text[: limit - 3] + "..."


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (a :class:`UsageError`), not a usage block.

    Subparsers made by ``add_subparsers`` are of this class too.
    """

    def error(self, message: str) -> NoReturn:
        """Raise the error as a :class:`UsageError` (exit code 2, one line)."""
        raise UsageError(message, prog=self.prog)

    def parse_known_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        """As argparse's, refusing ``--option=--`` (argparse would drop the value)."""
        for word in args or ():
            option, eq, value = word.partition("=")
            if eq and option.startswith("-") and value == "--":
                self.error(f"argument {shorten(option)}: expected a value, got '--'")
        return super().parse_known_args(args, namespace)


def _integer(text: str) -> int:
    stripped = text.strip()
    if not re.fullmatch(r"[+-]?\d{1,4000}", stripped):
        raise argparse.ArgumentTypeError(f"expected an integer, got {shorten(repr(text))}")
    return int(stripped)


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1."""
    value = _integer(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {shorten(str(value))}")
    return value


def _number(text: str, minimum: float, strict: bool) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {shorten(text)!r}") from None
    if not math.isfinite(value) or value < minimum or (strict and value == minimum):
        bound = f"> {minimum:g}" if strict else f">= {minimum:g}"
        raise argparse.ArgumentTypeError(f"expected a finite number {bound}, got {shorten(text)!r}")
    return value


def nonnegative_float(text: str) -> float:
    """An argparse type: a finite number >= 0."""
    return _number(text, 0.0, False)


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0."""
    return _number(text, 0.0, True)


def nonnegative_int(text: str) -> int:
    """An argparse type: an integer >= 0."""
    value = _integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be at least 0, got {shorten(str(value))}")
    return value


def seed(text: str) -> int:
    """An argparse type: a seed, an integer in 0..MAX_SEED."""
    value = _integer(text)
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(
            f"expected an integer in 0..2^63-1, got {shorten(str(value))}"
        )
    return value


def horizons(text: str) -> tuple[int, ...]:
    """An argparse type: '1-6', '2,4,6' or '3'; sorted, each horizon once.

    Duplicates are dropped (``2,2`` is ``2``), so a task lists each horizon once.
    """
    words = text.split("-") if "-" in text else text.split(",")
    if not all(re.fullmatch(r"\s*\d{1,18}\s*", w) for w in words) or (
        "-" in text and len(words) != 2
    ):
        raise argparse.ArgumentTypeError(f"expected e.g. 1-6 or 2,4,6, got {shorten(repr(text))}")
    numbers = [int(w) for w in words]
    if "-" in text:
        lo, hi = numbers
        if hi < lo:
            raise argparse.ArgumentTypeError(f"the range {lo}-{hi} is empty")
        if hi - lo + 1 > MAX_HORIZONS:
            raise argparse.ArgumentTypeError(
                f"the range {lo}-{hi} lists {hi - lo + 1} horizons; at most {MAX_HORIZONS}"
            )
        numbers = list(range(lo, hi + 1))
    if min(numbers) < 1:
        raise argparse.ArgumentTypeError(f"horizons must be integers >= 1, got {text!r}")
    return tuple(sorted(set(numbers)))


_UNITS = {"": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}


#: The longest wait an option accepts (a day).
MAX_SECONDS = 86400.0


def seconds(text: str) -> float:
    """An argparse type: seconds, a finite number in 0..MAX_SECONDS."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {shorten(repr(text))}") from None
    if not 0.0 <= value <= MAX_SECONDS:  # NaN fails too
        raise argparse.ArgumentTypeError(
            f"expected 0 to {MAX_SECONDS:.0f} seconds, got {shorten(repr(text))}"
        )
    return value


def byte_size(text: str) -> int:
    """An argparse type: a size in bytes, e.g. 500M, 2G, 1.5GiB or 1000000."""
    match = re.fullmatch(r"\s*(\d{1,15}(?:\.\d{1,6})?)\s*([KMGT]?)(?:i?B)?\s*", text, re.I)
    if match is None:
        raise argparse.ArgumentTypeError(
            f"expected a size such as 500M or 2G, got {shorten(repr(text))}"
        )
    value = int(float(match.group(1)) * _UNITS[match.group(2).upper()])
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1 byte, got {text!r}")
    return value


def _probe(folder: Path, option: str) -> None:
    """Create and delete a file in ``folder``: the only test of writability that holds
    for every user (root included) and file system (read-only mounts included)."""
    probe = folder / f".mabsense-write-test-{os.getpid()}"
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        os.close(fd)
        probe.unlink()
    except OSError as error:
        raise UsageError(
            f"{option}: cannot write in {shorten(str(folder))}: {error.strerror or error}"
        ) from None


def writable_folder(path: str | Path, option: str) -> Path:
    """Create ``path`` (and its parents) if needed and check that files can be written in it.

    Raises :class:`UsageError` naming ``option`` when a part of the path is a file,
    or the folder cannot be created or written.
    """
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        raise UsageError(f"{option}: {shorten(str(folder))} is a file, not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise UsageError(
            f"{option}: cannot create the folder {shorten(str(folder))}: {error.strerror or error}"
        ) from None
    _probe(folder, option)
    return folder


def writable_file(path: str | Path, option: str) -> Path:
    """Check, before any work, that the file ``path`` can be written (its folder must exist).

    Nothing is left behind: an existing file is opened for appending and closed
    unchanged, a new one is created and removed.
    """
    target = Path(path)
    if target.is_dir():
        raise UsageError(f"{option}: {shorten(str(target))} is a folder, not a file")
    folder = target.parent
    if not folder.is_dir():
        what = "is a file" if folder.exists() else "does not exist"
        raise UsageError(f"{option}: the folder {shorten(str(folder))} {what}")
    try:
        if target.exists():
            with target.open("ab"):
                pass
        else:
            with target.open("xb"):
                pass
            target.unlink()
    except OSError as error:
        raise UsageError(
            f"{option}: cannot write {shorten(str(target))}: {error.strerror or error}"
        ) from None
    return target
