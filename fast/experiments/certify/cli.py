"""``mabsense certify --results DIR``: the experiments' half of the ``certify`` command.

The exact side registers ``certify`` for a problem file (reference/certify/cli.py);
:func:`extend` adds the options that certify a stored run and makes the command
dispatch:

* ``certify --results DIR``: certify the stored decisions of ``mabsense reproduce``
  and write the certified report (module ``run``; ``--sample``, ``--workers``,
  ``--scheduler``, ``--reports``, ``--wait``);
* ``certify --results DIR --counterexamples``: search the stored run for certified
  greedy-bound counterexamples at the paper's size (module ``counterexamples``;
  ``--out``).

Options are checked before any work (an option of the other form: one line, exit
code 2).  Ctrl-C stops a certification within seconds (exit code 130), keeps every
finished instance and prints how many decisions are stored and the command that
resumes.
"""

from __future__ import annotations

import argparse
import shlex
import sys

from mabsense.options import EXIT_INTERRUPTED, UsageError, positive_int, seconds

__all__ = ["cmd_certify", "extend"]

#: The options that apply to ``--results`` only.
RESULTS_OPTIONS = ("counterexamples", "sample", "workers", "scheduler", "reports", "out", "wait")


def cmd_certify(args: argparse.Namespace) -> int:
    """``mabsense certify``: one problem file, or the stored results of a run."""
    from mabsense.reference.certify.cli import cmd_certify as certify_file

    if (args.problem is None) == (args.results is None):
        raise UsageError("give a problem file or --results DIR (not both)")
    if args.problem is not None:
        for option in RESULTS_OPTIONS:
            if getattr(args, option) not in (None, False):
                raise UsageError(f"--{option} applies to --results, not to a problem file")
        return certify_file(args)
    if args.horizon is not None or args.json or args.bounds:
        raise UsageError("--horizon, --json and --bounds apply to a problem file")
    if args.counterexamples:
        for option in ("sample", "workers", "scheduler", "reports", "wait"):
            if getattr(args, option) is not None:
                raise UsageError(f"--{option} does not apply to --counterexamples")
        from mabsense.fast.experiments.certify.counterexamples import cmd_counterexamples

        return cmd_counterexamples(args)
    if args.out is not None:
        raise UsageError("--out applies to --counterexamples")
    return cmd_results(args)


def cmd_results(args: argparse.Namespace) -> int:
    """``mabsense certify --results DIR``: certify, write the report; on Ctrl-C say what is
    stored and how to resume (exit code 130)."""
    from mabsense.core import portable_command
    from mabsense.fast.experiments.certify.run import DEFAULT_SAMPLE, Interrupted, certify_results

    argv = getattr(args, "argv", [])
    try:
        paths = certify_results(
            args.results,
            workers=args.workers or 1,
            scheduler=args.scheduler,
            sample=args.sample or DEFAULT_SAMPLE,
            reports=args.reports,
            progress=not args.quiet,
            command=portable_command("mabsense certify", argv),
            wait=args.wait or 0.0,
            restore_signals=False,  # mabsense.cli.main restores them in-process
        )
    except Interrupted as stop:
        print(
            f"mabsense certify: interrupted; {stop.stored} of {stop.total} decisions are "
            f"certified and stored in {stop.path}, none is lost",
            file=sys.stderr,
        )
        print(f"resume with: {shlex.join(['mabsense', 'certify', *argv])}", file=sys.stderr)
        return EXIT_INTERRUPTED
    for path in paths:
        print(f"wrote {path}")
    return 0


def extend(p: argparse.ArgumentParser) -> None:
    """Add the ``--results`` options to the ``certify`` parser and dispatch (docstring)."""
    p.add_argument("--results", help="certify the stored decisions of this results folder")
    p.add_argument(
        "--sample",
        type=positive_int,
        help="random beliefs per configuration certified at T >= 5 (default 100)",
    )
    p.add_argument("--workers", type=positive_int, help="local processes (1)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a Dask distributed scheduler")
    p.add_argument("--reports", help="folder of the certified report (default: as reproduce)")
    p.add_argument(
        "--wait",
        type=seconds,
        metavar="SECONDS",
        help="wait this long for another certification holding the store (default 0: refuse)",
    )
    p.add_argument(
        "--counterexamples",
        action="store_true",
        help="search the stored run for certified greedy-bound counterexamples (theory)",
    )
    p.add_argument("--out", help="folder of the counterexample files (with --counterexamples)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=cmd_certify)
