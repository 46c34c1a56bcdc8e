"""``mabsense export``: one instance of a family as a problem file.

    mabsense export --family FILE --instance I [--out FILE.json]

writes instance I of the family (a TOML file or a shipped family's name:
fast/experiments/families/file.py) exactly as the experiments draw it, as a problem
file (reference/problem_file.py; the general form for n-state cells) that ``mabsense
plan``, ``exact`` and ``certify`` read, so a decision a report lists (a bound
violation, a non-optimal action) can be replayed and certified alone.  Its ``notes``
record the family, its identity, the instance and the command.  The default output is
``NAME-I.json`` in the current folder.  A bad family field, an instance outside
0..beliefs-1 or an unwritable output: one line, exit code 2, nothing written.

Registering the command imports nothing heavy; the work imports when it runs.
"""

from __future__ import annotations

import argparse

from mabsense.options import UsageError, nonnegative_int, writable_file

__all__ = ["cmd_export", "register"]


def cmd_export(args: argparse.Namespace) -> int:
    """Write the instance (module docstring)."""
    from mabsense.core import portable_command
    from mabsense.fast.experiments.families.file import FamilyError, load
    from mabsense.reference.problem_file import dump

    try:
        family = load(args.family)
    except FamilyError as error:
        raise UsageError(str(error)) from None
    if args.instance >= family.beliefs:
        raise UsageError(
            f"--instance: family {family.name} has instances 0..{family.beliefs - 1}, "
            f"got {args.instance}"
        )
    out = writable_file(args.out or f"{family.name}-{args.instance}.json", "--out")
    notes = {
        "made_by": portable_command("mabsense export", getattr(args, "argv", [])),
        "family": family.name,
        "identity": family.key,
        "instance": args.instance,
    }
    dump(family.instance(args.instance), out, notes=notes)
    print(f"wrote {out}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``export`` to the ``mabsense`` parser."""
    p = sub.add_parser("export", help="write one instance of a family as a problem file")
    p.add_argument(
        "--family", required=True, metavar="FILE", help="a family file or a shipped family's name"
    )
    p.add_argument(
        "--instance", required=True, type=nonnegative_int, metavar="I", help="the instance number"
    )
    p.add_argument("--out", metavar="FILE.json", help="the problem file (default NAME-I.json)")
    p.set_defaults(run=cmd_export)
