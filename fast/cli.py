"""The ``mabsense`` command.

Subcommands:

* ``exact PROBLEM.json --horizon T``: the exact reference's six values.
* ``theory``: check the paper's claims on random instances, write reports/theory.md
  and store the certified counterexamples under proofs_check/counterexamples/.
* ``plan PROBLEM.json --horizon T --planner ...``: one decision of a fast planner.
* ``reproduce``: the experiments of Section VI (fast.experiments), then the reports.
* ``report``: rewrite reports/case1.md and case2.md from stored results alone.
* ``bench``: the benchmarks of the exact reference and of the fast planners.

Bad input (a malformed problem file, a bad option, an instance too big for
the exact reference) prints one line naming the problem and exits with 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from reference.exact import InfoNumber, compare
from reference.model import MOMDP, ProblemError

if TYPE_CHECKING:
    from fast.planners import Planner
    from fast.problem import FactoredProblem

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
    successors = lambda x: [problem.successor[(x, a)] for a in problem.actions[x]]  # noqa: E731
    branching = len(problem.action_order) * z
    relaxed = sum(branching**d for d in range(horizon + 1))
    return belief_tree_size(problem.x0, successors, z, horizon) + 2 * relaxed


def belief_tree_size(
    x0: object, successors: Callable[[object], Sequence[object]], z: int, horizon: int
) -> int:
    """Belief nodes of a full belief tree to depth ``horizon`` from internal state x0.

    Every action leads to internal state ``successors(x)[i]`` and branches on all z
    observations; 1 + sum over actions of z * size(successor, h - 1), memoised.
    """
    memo: dict[tuple[object, int], int] = {}

    def count(x: object, h: int) -> int:
        if h == 0:
            return 1
        if (x, h) not in memo:
            memo[(x, h)] = 1 + sum(z * count(y, h - 1) for y in successors(x))
        return memo[(x, h)]

    return count(x0, horizon)


def _lagrangian(spec: object, horizon: int) -> dict:
    """The valid Lagrangian bounds (reference/whittle.py) at the file's prior, by name.

    B_lagrangian is the plain variant, B_lagrangian_k the k-step one; each is the
    certified smallest B(lambda) found (grid, then exact cutting planes).
    """
    from reference.whittle import lagrangian_minimum

    return {
        "B_lagrangian": lagrangian_minimum(spec, None, horizon, "plain"),
        "B_lagrangian_k": lagrangian_minimum(spec, None, horizon, "k"),
    }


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
    inequalities = result.inequalities()
    lagrangian = _lagrangian(spec, args.horizon) if args.lagrangian else {}
    for name, minimum in lagrangian.items():
        values[name] = minimum.value
        inequalities[f"V_star <= {name}"] = compare(result.V_star, minimum.value) <= 0
    if args.json:
        out = {name: _exact_json(v) for name, v in values.items()}
        out["optimal_actions"] = list(result.optimal_actions)
        out["greedy_action"] = result.greedy_action
        out["horizon"] = args.horizon
        out["k"] = result.k
        out["q_values"] = {str(a): _exact_json(q) for a, q in result.q_values.items()}
        out["inequalities"] = inequalities
        if lagrangian:
            out["lagrangian_lambda"] = {n: str(m.lam) for n, m in lagrangian.items()}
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
    for name, minimum in lagrangian.items():
        print(f"{name}: minimum over lambda at lambda = {minimum.lam}")
    if lagrangian:
        print()
    checks = [(claim, "holds" if ok else "FAILS") for claim, ok in inequalities.items()]
    print(tabulate(checks, headers=["(in)equality", "on this instance"]))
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


# -- plan ------------------------------------------------------------------------

PLANNERS = ("exhaustive", "rtbss", "pomcp")
BOUNDS = ("none", "pu", "pk", "whittle", "whittle-k")


def _planner_settings(args: argparse.Namespace) -> Planner:
    from fast.planners import POMCP, RTBSS, Exhaustive

    if args.bound is not None and args.planner != "rtbss":
        raise UsageError(f"--bound applies to --planner rtbss, not {args.planner}")
    if args.sims is not None and args.planner != "pomcp":
        raise UsageError(f"--sims applies to --planner pomcp, not {args.planner}")
    if args.planner == "exhaustive":
        return Exhaustive()
    try:
        if args.planner == "rtbss":
            return RTBSS(bound=args.bound or DEFAULT_BOUND)
        return POMCP(simulations=args.sims or 1000)
    except ValueError as error:
        raise UsageError(str(error)) from None


def fast_tree_size(problem: FactoredProblem, horizon: int) -> int:
    """Belief nodes of the full belief tree (an upper bound: 2 observations per action)."""
    return belief_tree_size(problem.x0, problem.action_set, 2, horizon)


#: The RTBSS bound of ``mabsense plan`` when none is given: the valid k-step
#: Lagrangian bound (the paper's greedy bounds can prune the optimal action).
DEFAULT_BOUND = "whittle-k"


def cmd_plan(args: argparse.Namespace) -> int:
    import numpy as np

    from fast.planners import plan
    from fast.problem import FactoredProblem
    from fast.tree import write_graphml

    problem = FactoredProblem.from_file(args.problem)
    settings = _planner_settings(args)
    if args.planner == "exhaustive":
        size = fast_tree_size(problem, args.horizon)
        if size > args.max_nodes:
            raise UsageError(
                f"about {size:.3g} belief nodes for exhaustive search at horizon {args.horizon} "
                f"(limit {args.max_nodes:.3g}; raise it with --max-nodes, or use rtbss/pomcp)"
            )
    decision = plan(
        settings,
        problem,
        None,
        args.horizon,
        rng=np.random.default_rng(args.seed),
        tree=args.tree is not None,
    )
    if args.tree is not None:
        write_graphml(decision.tree, args.tree)
    out = {
        "action": decision.action,
        "value": decision.value,
        "q_values": {str(a): q for a, q in sorted(decision.q_values.items())},
        "belief_nodes": decision.belief_nodes,
        "action_nodes": decision.action_nodes,
        "seconds": decision.seconds,
        "planner": args.planner,
        "settings": {k: v for k, v in vars(settings).items()},
    }
    if args.json:
        json.dump(out, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    print(f"{args.problem}: {settings} at T={args.horizon}")
    print(f"action {decision.action}, value {decision.value:.10f} nats")
    print(
        "root Q-values: "
        + ", ".join(f"{a}: {q:.10f}" for a, q in sorted(decision.q_values.items()))
    )
    print(
        f"{decision.belief_nodes} belief nodes, {decision.action_nodes} action nodes, "
        f"{1000 * decision.seconds:.3f} ms"
    )
    if args.tree is not None:
        print(f"tree written to {args.tree}")
    return 0


# -- reproduce and report ----------------------------------------------------------


def _horizons(text: str) -> tuple[int, ...]:
    """'1-6', '2,4,6' or '3'."""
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


def cmd_reproduce(args: argparse.Namespace) -> int:
    from pathlib import Path

    from fast.experiments import Plan, ResultStore, describe, run_tasks, tasks
    from fast.reports import write_reports
    from reference.theory_report import git_revision

    try:
        experiment = Plan.make(
            full=args.full,
            case=args.case,
            horizons=args.horizons,
            beliefs=args.beliefs,
            seed=args.seed,
        )
    except ValueError as error:
        raise UsageError(str(error)) from None
    store = ResultStore(Path(args.results) / "results.sqlite")
    try:
        try:
            store.check_seed(args.seed)
        except ValueError as error:
            raise UsageError(str(error)) from None
        todo = [t for t in tasks(experiment) if not store.done(t)]
        total = len(tasks(experiment))
        print(
            f"{total - len(todo)} of {total} tasks already stored in {store.path}", file=sys.stderr
        )
        store.set_meta(
            {
                "seed": args.seed,
                "command": " ".join(["mabsense reproduce", *args.argv]),
                "revision": git_revision(),
                "plan": describe(experiment),
            }
        )
        run_tasks(
            todo, store, workers=args.workers, scheduler=args.scheduler, progress=not args.quiet
        )
        records, meta = store.records(experiment), store.meta()
    finally:
        store.close()
    written = write_reports(records, _report_meta(meta), args.reports)
    for path in written:
        print(f"wrote {path}")
    return 0


def _report_meta(meta: dict) -> dict:
    """The header fields of the reports, from a store's run description."""
    plan = meta.get("plan", {})
    return {
        **meta,
        "beliefs": plan.get("beliefs", "?"),
        "horizons": ", ".join(map(str, plan.get("horizons", []))),
    }


def cmd_report(args: argparse.Namespace) -> int:
    from pathlib import Path

    from fast.experiments import ResultStore, from_description
    from fast.reports import write_reports

    path = Path(args.results) / "results.sqlite"
    if not path.exists():
        raise UsageError(f"results: no stored results in {args.results} (run mabsense reproduce)")
    store = ResultStore(path)
    try:
        meta = store.meta()
        if "plan" not in meta:
            raise UsageError(f"results: {path} records no plan")
        records = store.records(from_description(meta["plan"]))
    finally:
        store.close()
    for p in write_reports(records, _report_meta(meta), args.reports):
        print(f"wrote {p}")
    return 0


# -- bench ---------------------------------------------------------------------------


def cmd_bench(args: argparse.Namespace) -> int:
    from tabulate import tabulate

    if args.exact or not args.fast:
        from reference import benchmark as exact_benchmark

        print("exact reference: all six values of `mabsense exact` (median of 3 runs)")
        print(tabulate(exact_benchmark.run(3), headers="keys", floatfmt=".3f"))
        print()
    if args.fast or not args.exact:
        from fast import benchmark as fast_benchmark

        argv = [*args.fast] if args.fast else []
        if args.beliefs is not None:
            argv += ["--beliefs", str(args.beliefs)]
        return fast_benchmark.main(argv)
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
    p.add_argument(
        "--lagrangian",
        action="store_true",
        help="also the valid Lagrangian (Whittle) bounds B_lagrangian, B_lagrangian_k",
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

    p = sub.add_parser("plan", help="plan one decision with a fast planner")
    p.add_argument("problem", help="a JSON problem file")
    p.add_argument("--horizon", "-T", type=_positive_int, required=True, help="decisions T >= 1")
    p.add_argument("--planner", choices=PLANNERS, required=True)
    p.add_argument(
        "--bound",
        choices=BOUNDS,
        help=f"RTBSS upper bound (default {DEFAULT_BOUND}, valid; pu/pk are the paper's)",
    )
    p.add_argument("--sims", type=_positive_int, help="POMCP simulations (default 1000)")
    p.add_argument("--seed", type=int, default=0, help="POMCP seed (default 0)")
    p.add_argument("--tree", metavar="OUT.graphml", help="write the search tree as GraphML")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--max-nodes",
        type=_positive_int,
        default=10**9,
        help="refuse exhaustive searches whose belief tree exceeds this (default 1e9)",
    )
    p.set_defaults(run=cmd_plan)

    p = sub.add_parser("reproduce", help="run the paper's experiments and write the reports")
    p.add_argument("--full", action="store_true", help="the paper's sizes (1000 beliefs, T=1..6)")
    p.add_argument("--case", choices=("1", "2", "all"), default="all")
    p.add_argument("--horizons", type=_horizons, help="e.g. 1-6 (default 1-5, --full 1-6)")
    p.add_argument("--beliefs", type=_positive_int, help="per configuration (100, --full 1000)")
    p.add_argument("--seed", type=int, default=2015, help="seed of the experiment (2015)")
    p.add_argument("--workers", type=_positive_int, default=1, help="local processes (1)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a Dask distributed scheduler")
    p.add_argument("--results", default="results", help="folder of the result store (results)")
    p.add_argument("--reports", default="reports", help="folder of the reports (reports)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=cmd_reproduce)

    p = sub.add_parser("report", help="rewrite the reports from stored results alone")
    p.add_argument("--results", default="results", help="folder of the result store (results)")
    p.add_argument("--reports", default="reports", help="folder of the reports (reports)")
    p.set_defaults(run=cmd_report)

    p = sub.add_parser("bench", help="benchmarks of the exact reference and the fast planners")
    p.add_argument("--exact", action="store_true", help="only the exact reference")
    p.add_argument("--fast", nargs="*", metavar="KIND", help="only fast/ (kinds of fast.benchmark)")
    p.add_argument("--beliefs", type=_positive_int, help="beliefs for the RTBSS comparisons")
    p.set_defaults(run=cmd_bench)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parser().parse_args(argv)
    args.argv = argv[1:]
    try:
        return args.run(args)
    except (ProblemError, UsageError, ValueError) as error:
        print(f"mabsense {args.command}: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # the reader (e.g. `head`) went away; not an error of ours
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
