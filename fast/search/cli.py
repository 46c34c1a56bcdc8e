"""The fast half's planning subcommand: ``mabsense plan``.

``plan PROBLEM.json --horizon T --planner ...`` makes one decision at the file's
prior with a fast planner.  ``seconds`` is the search alone; ``warmup_seconds``
is what this process spent beforehand compiling the planner's numba kernels or
loading them from the cache (only the chosen planner's kernels are loaded).

For RTBSS, ``--json`` adds ``stats``: ``root_bound`` (max_a U(b, a) at the root),
``lower_bound``, ``upper_bounds`` {a: U(b, a)}, ``pruned_actions`` (root actions cut
without expansion), ``pruned_nodes``, and with ``--bound occupancy`` ``occupancy``
(``root_dual``, ``layers``, ``evaluations``; fast/search/rtbss.py ``search``).

``anytime`` (fast/search/anytime.py) stops at ``--gap EPS`` (nats, default 0),
``--relative-gap R`` (U - L <= R U), ``--time-limit S`` or ``--max-nodes N`` belief
nodes, whichever comes first, and
``index`` (fast/search/index.py) is the index policy; both add ``lower``, ``upper`` and
``gap`` to the JSON output (``anytime`` also ``stopped``), and ``--trace FILE.png``
plots the anytime search's L and U against time.

Before any allocation or search the command checks, in closed form, the search's
depth, tree and memory (``fast.search.limits.check_search``) and that ``--tree``
can be written.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from mabsense.options import UsageError, byte_size, positive_int, seed, writable_file

if TYPE_CHECKING:
    from mabsense.fast.model.problem import FactoredProblem
    from mabsense.fast.search.planners import Planner

__all__ = ["BOUNDS", "DEFAULT_BOUND", "PLANNERS", "fast_tree_size", "register"]

PLANNERS = ("exhaustive", "rtbss", "pomcp", "anytime", "index")
BOUNDS = ("none", "pu", "pk", "whittle", "whittle-k", "occupancy")
#: The RTBSS bound of ``mabsense plan`` when none is given: the valid k-step
#: Lagrangian bound (the paper's greedy bounds can prune the optimal action).
DEFAULT_BOUND = "whittle-k"
#: The exhaustive search's size refusal when no --max-nodes is given.
EXHAUSTIVE_MAX_NODES = 10**9
#: Planners that take each option (an option given to another planner is refused).
OPTION_PLANNERS = {
    "bound": ("rtbss", "anytime", "index"),
    "sims": ("pomcp",),
    "policy": ("anytime",),
    "lookahead": ("anytime", "index"),
    "gap": ("anytime",),
    "relative_gap": ("anytime",),
    "time_limit": ("anytime",),
    "max_nodes": ("exhaustive", "rtbss", "anytime"),
    "trace": ("anytime",),
}
#: Formats of --trace (matplotlib writes them by the file's suffix).
TRACE_SUFFIXES = (".png", ".pdf", ".svg")


def _number(text: str, minimum: float, strict: bool) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value) or value < minimum or (strict and value == minimum):
        bound = f"> {minimum:g}" if strict else f">= {minimum:g}"
        raise argparse.ArgumentTypeError(f"expected a finite number {bound}, got {text!r}")
    return value


def nonnegative_float(text: str) -> float:
    """An argparse type: a finite number >= 0."""
    return _number(text, 0.0, False)


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0."""
    return _number(text, 0.0, True)


def _check_options(args: argparse.Namespace) -> None:
    """Every option given must apply to the planner (UsageError otherwise)."""
    for name, planners in OPTION_PLANNERS.items():
        if getattr(args, name) is not None and args.planner not in planners:
            option = "--" + name.replace("_", "-")
            raise UsageError(
                f"{option} applies to --planner {'/'.join(planners)}, not {args.planner}"
            )
    if args.lookahead is not None and args.planner == "anytime" and args.policy != "index":
        raise UsageError("--lookahead applies to the index policy (--policy index)")
    if args.trace is not None:
        path = Path(args.trace)
        if path.suffix.lower() not in TRACE_SUFFIXES:
            raise UsageError(
                f"--trace: expected a file ending in {'/'.join(TRACE_SUFFIXES)}, got {args.trace!r}"
            )
        if not path.parent.is_dir():
            raise UsageError(f"--trace: folder {str(path.parent)!r} does not exist")


def _planner_settings(args: argparse.Namespace) -> Planner:
    from mabsense.fast.search.planners import POMCP, RTBSS, Anytime, Exhaustive, Index

    _check_options(args)
    if args.planner == "exhaustive":
        return Exhaustive()
    given = {
        name: getattr(args, name)
        for name in (
            "bound",
            "policy",
            "lookahead",
            "gap",
            "relative_gap",
            "time_limit",
            "max_nodes",
        )
        if getattr(args, name) is not None
    }
    try:
        if args.planner == "rtbss":
            return RTBSS(bound=args.bound or DEFAULT_BOUND)
        if args.planner == "anytime":
            return Anytime(**given)
        if args.planner == "index":
            return Index(**given)
        return POMCP(simulations=args.sims or 1000)
    except ValueError as error:
        raise UsageError(str(error)) from None


def fast_tree_size(problem: FactoredProblem, horizon: int, cap: int | None = None) -> int:
    """Belief nodes of the full belief tree (an upper bound: 2 observations per action),
    saturating at ``cap`` + 1 when given (reference/limits.py)."""
    from mabsense.reference.limits import belief_tree_size

    return belief_tree_size(problem.x0, problem.action_set, 2, horizon, cap)


def cmd_plan(args: argparse.Namespace) -> int:
    """``mabsense plan``: one decision of a fast planner at the file's prior."""
    import numpy as np

    from mabsense.fast.model.problem import FactoredProblem
    from mabsense.fast.search.limits import check_search, check_tree
    from mabsense.fast.search.planners import RTBSS, plan, warm_up

    settings = _planner_settings(args)
    problem = FactoredProblem.from_file(args.problem)
    check_search(
        problem,
        settings,
        args.horizon,
        max_nodes=EXHAUSTIVE_MAX_NODES if args.max_nodes is None else args.max_nodes,
        max_memory=args.max_memory,
        tree=args.tree is not None,
    )
    if args.tree is not None:
        writable_file(args.tree, "--tree")
    warmup_seconds = warm_up(settings)
    if args.tree is not None and isinstance(settings, RTBSS):  # sized by a first search
        first = plan(settings, problem, None, args.horizon)
        check_tree(
            first.belief_nodes + first.action_nodes + first.stats["pruned_nodes"],
            args.max_memory,
        )
    decision = plan(
        settings,
        problem,
        None,
        args.horizon,
        rng=np.random.default_rng(args.seed),
        tree=args.tree is not None,
    )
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
    if args.planner in ("anytime", "index"):
        out.update({k: decision.stats[k] for k in ("lower", "upper", "gap")})
    if args.planner == "anytime":
        out["stopped"] = decision.stats["stopped"]
    _write_files(args, decision)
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
    if "gap" in out:
        stopped = f", stopped by {out['stopped']}" if "stopped" in out else ""
        print(
            f"certified: L = {out['lower']:.10f} <= V* <= U = {out['upper']:.10f}, "
            f"gap {out['gap']:.3g} nats{stopped}"
        )
    if args.planner == "rtbss":
        stats = out["stats"]
        print(
            f"root bound {stats['root_bound']:.10f} nats; pruned root actions: "
            + (", ".join(str(a) for a in stats["pruned_actions"]) or "none")
        )
    if args.tree is not None:
        print(f"tree written to {args.tree}")
    if args.trace is not None:
        print(f"trace plotted to {args.trace}")
    return 0


def _write_files(args: argparse.Namespace, decision: object) -> None:
    """The --tree GraphML and the --trace plot of a decision."""
    from mabsense.fast.search.tree import write_graphml

    if args.tree is not None:
        write_graphml(decision.tree, args.tree)
    if args.trace is not None:
        from mabsense.fast.search.anytime import plot_trace

        plot_trace(
            decision.stats["trace"], args.trace, f"{Path(args.problem).name}, T={args.horizon}"
        )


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
        help=f"upper bound of rtbss, anytime, index (default {DEFAULT_BOUND}, valid; "
        "occupancy: valid, tightest and slow, rtbss only; pu/pk are the paper's, refused "
        "by anytime and index)",
    )
    p.add_argument("--sims", type=positive_int, help="POMCP simulations (default 1000)")
    p.add_argument(
        "--policy", choices=("greedy", "index"), help="anytime: default policy of L (greedy)"
    )
    p.add_argument(
        "--lookahead", type=positive_int, help="index policy: steps of each cell's index (4)"
    )
    p.add_argument(
        "--gap", type=nonnegative_float, help="anytime: stop at U - L <= EPS nats (default 0)"
    )
    p.add_argument(
        "--relative-gap",
        type=nonnegative_float,
        metavar="R",
        help="anytime: stop at U - L <= R * U (0.01: 1%%)",
    )
    p.add_argument(
        "--time-limit", type=positive_float, metavar="S", help="anytime: stop after S seconds"
    )
    p.add_argument("--trace", metavar="FILE.png", help="anytime: plot L and U against time")
    p.add_argument("--seed", type=seed, default=0, help="POMCP seed (default 0)")
    p.add_argument("--tree", metavar="OUT.graphml", help="write the search tree as GraphML")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--max-nodes",
        type=positive_int,
        help="exhaustive, rtbss: refuse full belief trees above N nodes (rtbss: its worst "
        "case; default 1e9); anytime: stop before N belief nodes (default 500000)",
    )
    p.add_argument(
        "--max-memory",
        type=byte_size,
        metavar="SIZE",
        help="refuse searches estimated above this memory, e.g. 4G (default: the smaller of 2G "
        "and the available memory)",
    )
    p.set_defaults(run=cmd_plan)
