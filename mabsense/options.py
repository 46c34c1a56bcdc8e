"""Shared pieces of the command line: the bad-input error, its exit code, option types.

Every subcommand module (``mabsense.reference.cli``, ``mabsense.fast.search.cli``,
``mabsense.fast.experiments.cli``) builds its options from these, and
``mabsense.cli`` turns a :class:`UsageError` (or a ``ValueError`` naming a field)
into one line on stderr and exit code :data:`EXIT_BAD_INPUT`.  Importing this
module is cheap (no numba, no sympy).
"""

from __future__ import annotations

import argparse

__all__ = ["EXIT_BAD_INPUT", "UsageError", "horizons", "positive_int"]

#: The exit code of every bad input (option value, problem file, size refusal).
EXIT_BAD_INPUT = 2


class UsageError(Exception):
    """A bad option value; the message is shown and the exit code is 2."""


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def horizons(text: str) -> tuple[int, ...]:
    """An argparse type: '1-6', '2,4,6' or '3'."""
    try:
        if "-" in text:
            lo, hi = (int(t) for t in text.split("-", 1))
            values = tuple(range(lo, hi + 1))
        else:
            values = tuple(int(t) for t in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected e.g. 1-6 or 2,4,6, got {text!r}") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"horizons must be integers >= 1, got {text!r}")
    return values
