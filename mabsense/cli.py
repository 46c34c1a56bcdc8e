"""The ``mabsense`` command: a table of subcommands, each owned by the half it runs.

| subcommand | module |
|---|---|
| ``exact``, ``theory`` | ``mabsense.reference.cli`` |
| ``certify`` (a problem file) | ``mabsense.reference.certify.cli`` |
| ``plan`` | ``mabsense.fast.search.cli`` |
| ``reproduce``, ``report``, ``bench``, ``certify --results`` | ``mabsense.fast.experiments.cli`` |
| ``simulate`` | ``mabsense.fast.simulate.cli`` |

(``mabsense.fast.experiments.cli`` adds ``--results`` to the ``certify`` parser the exact
side registers: the exact oracle imports nothing from the fast half.)  Every
``register`` and every module-level import of these modules is light (no numpy, numba,
sympy or networkx), so ``mabsense --help`` and an argument error cost a fraction of a
second; a command imports its work when it runs (tests/test_layers.py).

This module only builds the parser from those modules' ``register`` functions and
maps errors to exit codes, each as one line on stderr of at most 299 characters
(no traceback for any input):

* bad input (a malformed problem file, a bad option, an instance too big, a
  damaged or busy result store, a planner plugin that fails to load):
  :class:`~mabsense.options.UsageError` or a ``ValueError`` naming the field, exit
  code 2 (an argparse error raises ``SystemExit(2)``, as argparse itself does);
* Ctrl-C: "interrupted", exit code 130 (the commands that store their results,
  ``reproduce``, ``certify --results`` and ``simulate``, print what is stored and how
  to resume).  Run as the program, the first Ctrl-C interrupts and every later one is
  ignored until the process has exited, so a second Ctrl-C cannot cut the clean-up
  short or print a traceback;
* anything else is a bug: one line naming the exception, exit code 1;
  ``MABSENSE_TRACEBACK=1`` re-raises it with its traceback.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Sequence

from mabsense.options import (
    EXIT_BAD_INPUT,
    EXIT_FAILURE,
    EXIT_INTERRUPTED,
    Parser,
    UsageError,
    one_line,
)

__all__ = ["main"]

#: The modules that own subcommands, in the order of ``mabsense --help``.
COMMAND_MODULES = (
    "mabsense.reference.cli",
    "mabsense.reference.certify.cli",
    "mabsense.fast.search.cli",
    "mabsense.fast.experiments.cli",
    "mabsense.fast.simulate.cli",
)


def _parser() -> Parser:
    import importlib

    parser = Parser(
        prog="mabsense",
        description="Optimal sensing in mixed-observability POMDPs (Lauri & Ritala, ICRA 2015).",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def _say(prog: str, message: object) -> None:
    print(one_line(f"{prog}: error: {message}"), file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (module docstring).

    Run as the program (``argv`` None), the first SIGINT raises KeyboardInterrupt and
    every later one is ignored, and after an interrupt Ctrl-C stays ignored until the
    process has exited, so that a second Ctrl-C cannot cut the clean-up or the
    interpreter's shutdown short (it would end the process by SIGINT instead of exit
    code 130); called with ``argv`` (in-process), the previous handler is restored.
    """
    previous = signal.getsignal(signal.SIGINT)
    if argv is None and previous is signal.default_int_handler:
        signal.signal(signal.SIGINT, _FirstInterrupt())
    try:
        code = _main(list(sys.argv[1:] if argv is None else argv))
    finally:
        if argv is not None:
            signal.signal(signal.SIGINT, previous if previous is not None else signal.SIG_DFL)
    if code == EXIT_INTERRUPTED and argv is None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    return code


class _FirstInterrupt:
    """A SIGINT handler: KeyboardInterrupt the first time, nothing after (``main``)."""

    def __init__(self) -> None:
        self.count = 0

    def __call__(self, signum: int, frame: object) -> None:
        self.count += 1
        if self.count == 1:
            raise KeyboardInterrupt


def _main(argv: list[str]) -> int:
    try:
        args = _parser().parse_args(argv)
    except (UsageError, ValueError) as error:  # a ValueError: a planner plugin failed to load
        _say(getattr(error, "prog", None) or "mabsense", error)
        raise SystemExit(EXIT_BAD_INPUT) from None
    except KeyboardInterrupt:
        print("mabsense: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    args.argv = argv[1:]
    prog = f"mabsense {args.command}"
    try:
        return args.run(args)
    except (UsageError, ValueError) as error:
        _say(prog, error)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader (e.g. `head`) went away; not an error of ours
        sys.stderr.close()
        return 0
    except Exception as error:  # a bug: one line, not a traceback (module docstring)
        if os.environ.get("MABSENSE_TRACEBACK"):
            raise
        kind = type(error).__name__
        _say(prog, f"internal error, please report it: {kind}: {error}")
        return EXIT_FAILURE


if __name__ == "__main__":
    sys.exit(main())
