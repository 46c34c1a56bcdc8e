"""The ``mabsense`` command.

Subcommands:

* ``exact PROBLEM.json --horizon T``: the exact reference's six values.
* ``theory``: check the paper's claims on random instances, write reports/theory.md
  and store the certified counterexamples under proofs_check/counterexamples/.

Bad input (a malformed problem file, a bad option, an instance too big for
the exact reference) prints one line naming the problem and exits with 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from reference.exact import InfoNumber
from reference.model import MOMDP, ProblemError

__all__ = ["main"]

EXIT_BAD_INPUT = 2


class UsageError(Exception):
    """A bad option value; the message is shown and the exit code is 2."""


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _exact_json(value: InfoNumber) -> dict:
    return {"exact": str(value), "float": float(value)}


# -- exact ---------------------------------------------------------------------


def exact_tree_size(problem: MOMDP, horizon: int) -> int:
    """Belief nodes of the three belief trees the exact command builds.

    An upper bound (memoisation and zero-probability observations make the
    real count smaller): the tree of P from x_0, plus twice the tree of the
    universal relaxation (P_u and P_k share beliefs but not values).
    """
    z = len(problem.observations)
    memo: dict[tuple[object, int], int] = {}

    def count(x: object, h: int) -> int:
        if h == 0:
            return 1
        key = (x, h)
        if key not in memo:
            memo[key] = 1 + sum(
                z * count(problem.successor[(x, a)], h - 1) for a in problem.actions[x]
            )
        return memo[key]

    branching = len(problem.action_order) * z
    relaxed = sum(branching**d for d in range(horizon + 1))
    return count(problem.x0, horizon) + 2 * relaxed


def cmd_exact(args: argparse.Namespace) -> int:
    from reference.problem_file import load
    from reference.relaxations import bounds

    spec = load(args.problem)
    problem = spec.to_momdp()
    size = exact_tree_size(problem, args.horizon)
    if size > args.max_nodes:
        raise UsageError(
            f"instance too large for the exact reference: about {size} belief nodes "
            f"at horizon {args.horizon} (limit {args.max_nodes}; raise it with --max-nodes)"
        )
    result = bounds(problem, horizon=args.horizon)
    values = result.values()
    if args.json:
        out = {name: _exact_json(v) for name, v in values.items()}
        out["optimal_actions"] = list(result.optimal_actions)
        out["greedy_action"] = result.greedy_action
        out["horizon"] = args.horizon
        out["k"] = result.k
        out["q_values"] = {str(a): _exact_json(q) for a, q in result.q_values.items()}
        out["inequalities"] = result.inequalities()
        json.dump(out, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    from tabulate import tabulate

    rows = [(name, f"{float(v):.12f}", f"{v.bits():.12f}") for name, v in values.items()]
    print(
        f"{args.problem}: horizon T={args.horizon}, k={result.k} (k = T - 1), start cell {spec.x0}"
    )
    print(tabulate(rows, headers=["value", "nats", "bits"], disable_numparse=True))
    print()
    print("exact values (nats; exact in Q + span{ln p}):")
    for name, v in values.items():
        print(f"  {name} = {v}")
    print()
    print(f"optimal actions: {list(result.optimal_actions)}")
    print(f"greedy action:   {result.greedy_action}")
    print()
    checks = [(claim, "holds" if ok else "FAILS") for claim, ok in result.inequalities().items()]
    print(tabulate(checks, headers=["paper's (in)equality", "on this instance"]))
    return 0


# -- theory ----------------------------------------------------------------------


def cmd_theory(args: argparse.Namespace) -> int:
    from pathlib import Path

    from reference.theory_report import run_checks, write_report

    folder = None if args.no_store else Path(args.counterexamples)
    results = run_checks(args.seed, args.instances, folder, show=not args.quiet)
    command = f"mabsense theory --seed {args.seed} --instances {args.instances}"
    write_report(results, Path(args.out), command, args.seed)
    for r in results:
        print(f"{r.verdict:6}  {r.claim}  ({r.failures}/{r.tried} failed)")
    print(f"wrote {args.out}")
    return 0


# -- entry point -----------------------------------------------------------------


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mabsense",
        description="Optimal sensing in mixed-observability POMDPs (Lauri & Ritala, ICRA 2015).",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("exact", help="exact V*, V^piG and the relaxation values of a problem file")
    p.add_argument("problem", help="a JSON problem file (see reference/problem_file.py)")
    p.add_argument("--horizon", "-T", type=_positive_int, required=True, help="decisions T >= 1")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--max-nodes",
        type=_positive_int,
        default=200_000,
        help="refuse instances whose estimated belief trees exceed this (default 200000)",
    )
    p.set_defaults(run=cmd_exact)

    p = sub.add_parser("theory", help="check the paper's claims exactly; write reports/theory.md")
    p.add_argument("--instances", type=_positive_int, default=60, help="per check (default 60)")
    p.add_argument("--seed", type=int, default=2015, help="seed of the random instances")
    p.add_argument("--out", default="reports/theory.md", help="the report (reports/theory.md)")
    p.add_argument(
        "--counterexamples",
        default="proofs_check/counterexamples",
        help="folder for the certified counterexamples found (proofs_check/counterexamples)",
    )
    p.add_argument("--no-store", action="store_true", help="do not store counterexamples")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(run=cmd_theory)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    args = _parser().parse_args(argv)
    try:
        return args.run(args)
    except (ProblemError, UsageError) as error:
        print(f"mabsense {args.command}: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # the reader (e.g. `head`) went away; not an error of ours
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
