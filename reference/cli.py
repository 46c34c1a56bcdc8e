"""The exact half's subcommands: ``mabsense exact`` and ``mabsense theory``.

* ``exact PROBLEM.json --horizon T``: V*, V^piG and the relaxation values, exactly.
* ``theory``: check the paper's claims on random instances, write reports/theory.md
  and store the certified counterexamples under proofs_check/counterexamples/.

``cmd_exact`` reads as its steps (parse, check, compute, write).  Before any work,
``exact`` checks the instance's size in closed form (``reference.limits.check_exact``:
belief nodes, digits of the exact numbers, work, memory) and ``theory`` checks that its
outputs can be written.  Registering the commands imports nothing heavy: the limits'
constants load without sympy (tests/test_layers.py).
"""

from __future__ import annotations

import argparse
import json
import sys

from mabsense.options import (
    byte_size,
    positive_int,
    seed,
    writable_file,
    writable_folder,
)

__all__ = ["register"]


def _exact_json(value: object) -> dict:
    if value is None:  # a value the factored mode skipped (its tree is above --max-nodes)
        return {"exact": None, "float": None}
    return {"exact": str(value), "float": float(value)}


def _lagrangian(spec: object, horizon: int) -> dict:
    """The valid Lagrangian bounds (reference/whittle.py) at the file's prior, by name.

    B_lagrangian is the plain variant, B_lagrangian_k the k-step one; each is the
    certified smallest B(lambda) found (grid, then exact cutting planes).
    """
    from mabsense.reference.whittle import lagrangian_minimum

    return {
        "B_lagrangian": lagrangian_minimum(spec, None, horizon, "plain"),
        "B_lagrangian_k": lagrangian_minimum(spec, None, horizon, "k"),
    }


def cmd_exact(args: argparse.Namespace) -> int:
    """``mabsense exact``: the six values of eq. (6) and the greedy bounds, exactly, in four
    steps: parse the problem file, check the sizes, compute, write."""
    from mabsense.reference.problem_file import load

    spec = load(args.problem)
    _check_exact(args, spec)
    values, inequalities, result, extra = _exact_values(args, spec)
    _write_exact(args, spec, values, inequalities, result, extra)
    return 0


def _check_exact(args: argparse.Namespace, spec: object) -> None:
    """Step 2, in closed form before any work (reference/limits.py): the joint mode's
    space, tree, digits, work and memory; the factored mode's tree of V* and digits."""
    from mabsense.reference.limits import (
        MAX_DIGITS,
        MAX_DIGITS_FACTORED,
        check_digits,
        check_exact,
        check_exact_tree,
    )

    if args.joint:
        check_exact(
            spec,
            args.horizon,
            max_nodes=args.max_nodes,
            max_digits=args.max_digits or MAX_DIGITS,
            max_work=args.max_work,
            max_memory=args.max_memory,
        )
    else:  # every monitoring problem is factored (reference/factored/command.py)
        check_exact_tree(spec, args.horizon, args.max_nodes, "factored")
        check_digits(spec, args.horizon, args.max_digits or MAX_DIGITS_FACTORED, "factored")


def _exact_values(args: argparse.Namespace, spec: object) -> tuple[dict, dict, object, dict]:
    """Step 3: the values and (in)equalities (joint or factored mode), with the Lagrangian
    and occupancy bounds when asked; ``extra`` holds the Lagrangian minima and the values
    the factored mode skipped."""
    from mabsense.reference.exact import compare
    from mabsense.reference.relaxations import bounds

    if args.joint:
        result = bounds(spec.to_momdp(), horizon=args.horizon)
        skipped: dict[str, str] = {}
    else:
        from mabsense.reference.factored.command import factored_bounds

        result = factored_bounds(spec, args.horizon, args.max_nodes)
        skipped = result.skipped
    for name, reason in skipped.items():
        print(f"mabsense exact: {name} {reason}; raise --max-nodes to compute it", file=sys.stderr)
    values = result.values()
    inequalities = result.inequalities()
    lagrangian = _lagrangian(spec, args.horizon) if args.lagrangian else {}
    for name, minimum in lagrangian.items():
        values[name] = minimum.value
        inequalities[f"V_star <= {name}"] = compare(result.V_star, minimum.value) <= 0
    if args.occupancy:
        from mabsense.reference.occupancy import exact_command_values

        values.update(exact_command_values(spec, args.horizon))
        inequalities["V_star <= B_occupancy"] = compare(result.V_star, values["B_occupancy"]) <= 0
    return values, inequalities, result, {"lagrangian": lagrangian, "skipped": skipped}


def _write_exact(
    args: argparse.Namespace,
    spec: object,
    values: dict,
    inequalities: dict,
    result: object,
    extra: dict,
) -> None:
    """Step 4: one JSON object (``--json``) or the tables."""
    lagrangian, skipped = extra["lagrangian"], extra["skipped"]
    if args.json:
        out = {name: _exact_json(v) for name, v in values.items()}
        out["optimal_actions"] = list(result.optimal_actions)
        out["greedy_action"] = result.greedy_action
        out["horizon"] = args.horizon
        out["k"] = result.k
        out["q_values"] = {str(a): _exact_json(q) for a, q in result.q_values.items()}
        out["inequalities"] = inequalities
        out["mode"] = "joint" if args.joint else "factored"
        if not args.joint:
            out["estimated_nodes"] = result.estimated_nodes
            out["skipped"] = skipped
        if lagrangian:
            out["lagrangian_lambda"] = {n: str(m.lam) for n, m in lagrangian.items()}
        json.dump(out, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return
    from tabulate import tabulate

    rows = [
        (name, "not computed", "-") if v is None else (name, f"{float(v):.12f}", f"{v.bits():.12f}")
        for name, v in values.items()
    ]
    mode = "joint" if args.joint else "factored"
    print(
        f"{args.problem}: horizon T={args.horizon}, k={result.k} (k = T - 1), start cell {spec.x0}"
        f", {mode} mode"
    )
    print(tabulate(rows, headers=["value", "nats", "bits"], disable_numparse=True))
    print()
    print("exact values (nats; exact in Q + span{ln b}, b over a coprime basis):")
    for name, v in values.items():
        print(f"  {name} = {'not computed: ' + skipped[name] if v is None else v}")
    print()
    print(f"optimal actions: {list(result.optimal_actions)}")
    print(f"greedy action:   {result.greedy_action}")
    print()
    for name, minimum in lagrangian.items():
        print(f"{name}: minimum over lambda at lambda = {minimum.lam}")
    if lagrangian:
        print()
    verdict = {True: "holds", False: "FAILS", None: "not decided (a value not computed)"}
    checks = [(claim, verdict[ok]) for claim, ok in inequalities.items()]
    print(tabulate(checks, headers=["(in)equality", "on this instance"]))


def cmd_theory(args: argparse.Namespace) -> int:
    """``mabsense theory``: the seeded exact search of the paper's claims."""
    from pathlib import Path

    from mabsense.reference.theory.report import run_checks, write_report

    if not Path(args.out).is_dir():  # else writable_file names the problem
        writable_folder(Path(args.out).parent, "--out")
    writable_file(args.out, "--out")
    folder = None if args.no_store else writable_folder(args.counterexamples, "--counterexamples")
    results = run_checks(args.seed, args.instances, folder, show=not args.quiet)
    command = f"mabsense theory --seed {args.seed} --instances {args.instances}"
    write_report(results, Path(args.out), command, args.seed)
    for r in results:
        print(f"{r.verdict:6}  {r.claim}  ({r.failures}/{r.tried} failed)")
    print(f"wrote {args.out}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``exact`` and ``theory`` to the ``mabsense`` parser."""
    from mabsense.reference.limits import MAX_DIGITS, MAX_DIGITS_FACTORED, MAX_WORK

    p = sub.add_parser("exact", help="exact V*, V^piG and the relaxation values of a problem file")
    p.add_argument("problem", help="a JSON problem file (see reference/problem_file.py)")
    p.add_argument("--horizon", "-T", type=positive_int, required=True, help="decisions T >= 1")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--max-nodes",
        type=positive_int,
        default=200_000,
        help="refuse an instance whose estimated tree of V* exceeds this; in factored mode, "
        "skip a relaxation's V* whose tree does (default 200000)",
    )
    p.add_argument(
        "--joint",
        action="store_true",
        help="use the joint reference (at most 12 cells) instead of the factored mode",
    )
    p.add_argument(
        "--max-digits",
        type=positive_int,
        help="refuse instances whose exact integers may exceed this many digits "
        f"({MAX_DIGITS_FACTORED} in factored mode; {MAX_DIGITS} with --joint, which factors them)",
    )
    p.add_argument(
        "--max-work",
        type=positive_int,
        default=MAX_WORK,
        help=f"refuse instances estimated above this many exact operations ({MAX_WORK:.0e})",
    )
    p.add_argument(
        "--max-memory",
        type=byte_size,
        metavar="SIZE",
        help="refuse instances estimated above this memory, e.g. 4G (default: the smaller of "
        "2G and the available memory)",
    )
    p.add_argument(
        "--lagrangian",
        action="store_true",
        help="also the valid Lagrangian (Whittle) bounds B_lagrangian, B_lagrangian_k",
    )
    p.add_argument(
        "--occupancy",
        action="store_true",
        help="also the certified occupancy LP bracket B_occupancy_lower <= LP <= B_occupancy",
    )
    p.set_defaults(run=cmd_exact)

    p = sub.add_parser("theory", help="check the paper's claims exactly; write reports/theory.md")
    p.add_argument("--instances", type=positive_int, default=60, help="per check (default 60)")
    p.add_argument("--seed", type=seed, default=2015, help="seed of the random instances")
    p.add_argument("--out", default="reports/theory.md", help="the report (reports/theory.md)")
    p.add_argument(
        "--counterexamples",
        default="proofs_check/counterexamples",
        help="folder for the certified counterexamples found (proofs_check/counterexamples)",
    )
    p.add_argument("--no-store", action="store_true", help="do not store counterexamples")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(run=cmd_theory)
