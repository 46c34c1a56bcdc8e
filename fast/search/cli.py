"""The fast half's planning subcommand: ``mabsense plan``.

``plan PROBLEM.json --horizon T --planner ...`` makes one decision at the file's
prior with a fast planner.  ``seconds`` is the search alone; ``warmup_seconds``
is what this process spent beforehand compiling the planner's numba kernels or
loading them from the cache (only the chosen planner's kernels are loaded).  For
RTBSS, ``--json`` adds ``stats``: ``root_bound`` (max_a U(b, a) at the root),
``lower_bound``, ``upper_bounds`` {a: U(b, a)}, ``pruned_actions`` (root actions cut
without expansion), ``pruned_nodes``, and with ``--bound occupancy`` ``occupancy``
(``root_dual``, ``layers``, ``evaluations``; fast/search/rtbss.py ``search``).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING

from mabsense.options import UsageError, positive_int

if TYPE_CHECKING:
    from mabsense.fast.model.problem import FactoredProblem
    from mabsense.fast.search.planners import Planner

__all__ = ["BOUNDS", "DEFAULT_BOUND", "PLANNERS", "fast_tree_size", "register"]

PLANNERS = ("exhaustive", "rtbss", "pomcp")
BOUNDS = ("none", "pu", "pk", "whittle", "whittle-k", "occupancy")
#: The RTBSS bound of ``mabsense plan`` when none is given: the valid k-step
#: Lagrangian bound (the paper's greedy bounds can prune the optimal action).
DEFAULT_BOUND = "whittle-k"


def _planner_settings(args: argparse.Namespace) -> Planner:
    from mabsense.fast.search.planners import POMCP, RTBSS, Exhaustive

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
    from mabsense.reference.limits import belief_tree_size

    return belief_tree_size(problem.x0, problem.action_set, 2, horizon)


def cmd_plan(args: argparse.Namespace) -> int:
    """``mabsense plan``: one decision of a fast planner at the file's prior."""
    import numpy as np

    from mabsense.fast.model.problem import FactoredProblem
    from mabsense.fast.search.planners import plan, warm_up
    from mabsense.fast.search.tree import write_graphml

    problem = FactoredProblem.from_file(args.problem)
    settings = _planner_settings(args)
    if args.planner == "exhaustive":
        size = fast_tree_size(problem, args.horizon)
        if size > args.max_nodes:
            raise UsageError(
                f"about {size:.3g} belief nodes for exhaustive search at horizon {args.horizon} "
                f"(limit {args.max_nodes:.3g}; raise it with --max-nodes, or use rtbss/pomcp)"
            )
    warmup_seconds = warm_up(settings)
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
        "warmup_seconds": warmup_seconds,
        "planner": args.planner,
        "settings": dict(vars(settings)),
    }
    if args.planner == "rtbss":
        out["stats"] = _rtbss_stats(decision.stats)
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
        f"{1000 * decision.seconds:.3f} ms search (+{warmup_seconds:.2f} s kernel warm-up)"
    )
    if args.planner == "rtbss":
        stats = out["stats"]
        print(
            f"root bound {stats['root_bound']:.10f} nats; pruned root actions: "
            + (", ".join(str(a) for a in stats["pruned_actions"]) or "none")
        )
    if args.tree is not None:
        print(f"tree written to {args.tree}")
    return 0


def _rtbss_stats(stats: dict) -> dict:
    """RTBSS's root statistics as JSON (cell keys as strings, the order of A(x))."""
    out = {
        "root_bound": stats["root_bound"],
        "lower_bound": stats["lower_bound"],
        "upper_bounds": {str(a): u for a, u in stats["upper_bounds"].items()},
        "pruned_actions": list(stats["pruned_actions"]),
        "pruned_nodes": stats["pruned_nodes"],
    }
    if "occupancy" in stats:
        out["occupancy"] = dict(stats["occupancy"])
    return out


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``plan`` to the ``mabsense`` parser."""
    p = sub.add_parser("plan", help="plan one decision with a fast planner")
    p.add_argument("problem", help="a JSON problem file")
    p.add_argument("--horizon", "-T", type=positive_int, required=True, help="decisions T >= 1")
    p.add_argument("--planner", choices=PLANNERS, required=True)
    p.add_argument(
        "--bound",
        choices=BOUNDS,
        help=f"RTBSS upper bound (default {DEFAULT_BOUND}, valid; occupancy: valid and tightest, "
        "slow; pu/pk are the paper's)",
    )
    p.add_argument("--sims", type=positive_int, help="POMCP simulations (default 1000)")
    p.add_argument("--seed", type=int, default=0, help="POMCP seed (default 0)")
    p.add_argument("--tree", metavar="OUT.graphml", help="write the search tree as GraphML")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--max-nodes",
        type=positive_int,
        default=10**9,
        help="refuse exhaustive searches whose belief tree exceeds this (default 1e9)",
    )
    p.set_defaults(run=cmd_plan)
