"""The ``mabsense`` command: a table of subcommands, each owned by the half it runs.

| subcommand | module |
|---|---|
| ``exact``, ``theory`` | ``mabsense.reference.cli`` |
| ``plan`` | ``mabsense.fast.search.cli`` |
| ``reproduce``, ``report``, ``bench`` | ``mabsense.fast.experiments.cli`` |
| ``simulate`` | ``mabsense.fast.simulate.cli`` |

This module only builds the parser from those modules' ``register`` functions and
maps errors to exit codes: bad input (a malformed problem file, a bad option, an
instance too big) prints one line naming the problem and exits with
:data:`~mabsense.options.EXIT_BAD_INPUT` (2).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from mabsense.options import EXIT_BAD_INPUT, UsageError

__all__ = ["main"]

#: The modules that own subcommands, in the order of ``mabsense --help``.
COMMAND_MODULES = (
    "mabsense.reference.cli",
    "mabsense.reference.certify.cli",
    "mabsense.fast.search.cli",
    "mabsense.fast.experiments.cli",
    "mabsense.fast.simulate.cli",
)


def _parser() -> argparse.ArgumentParser:
    import importlib

    parser = argparse.ArgumentParser(
        prog="mabsense",
        description="Optimal sensing in mixed-observability POMDPs (Lauri & Ritala, ICRA 2015).",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parser().parse_args(argv)
    args.argv = argv[1:]
    try:
        return args.run(args)
    except (UsageError, ValueError) as error:
        print(f"mabsense {args.command}: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # the reader (e.g. `head`) went away; not an error of ours
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
