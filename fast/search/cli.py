"""The fast half's planning subcommand: ``mabsense plan``.

``plan PROBLEM.json --horizon T --planner ...`` makes one decision at the file's
prior with a fast planner.  ``seconds`` is the search alone; ``warmup_seconds``
is what this process spent beforehand compiling the planner's numba kernels or
loading them from the cache (only the chosen planner's kernels are loaded).

For RTBSS, ``--json`` adds ``stats``: ``root_bound`` (max_a U(b, a) at the root),
``lower_bound``, ``upper_bounds`` {a: U(b, a)}, ``pruned_actions`` (root actions cut
without expansion) and ``pruned_nodes`` (fast/search/rtbss.py ``search``).

``anytime`` (fast/search/anytime.py) stops at ``--gap EPS`` (nats, default 0),
``--relative-gap R`` (U - L <= R U), ``--time-limit S`` or ``--max-nodes N`` belief
nodes, whichever comes first, and
``index`` (fast/search/index.py) is the index policy; both add ``lower``, ``upper`` and
``gap`` to the JSON output (``anytime`` also ``stopped``), and ``--trace FILE.png``
plots the anytime search's L and U against time.

``cmd_plan`` reads as its four steps (parse, check, run, write).  Before any
allocation or search the command checks, in closed form, the search's depth, tree and
memory (``fast.search.limits.check_search``) and that ``--tree`` and ``--trace`` can be
written.

The planners and their flags are the registry's (fast/search/registry.py): ``--planner``
takes every registered name, each planner flag is one option (:func:`planner_flags`,
:func:`add_planner_options`; ``mabsense simulate`` builds its flags the same way), and a
flag given to a planner that does not take it is refused, so a plugin's planner and its
flags appear here with no change to this module.  Building the parser imports no kernel.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import fields
from decimal import ROUND_CEILING, ROUND_FLOOR, Decimal
from pathlib import Path
from typing import TYPE_CHECKING

from mabsense.fast.search.registry import Option, PlannerEntry, registered_planners
from mabsense.options import UsageError, byte_size, positive_int, seed, writable_file

if TYPE_CHECKING:
    from mabsense.fast.model.problem import FactoredProblem

__all__ = [
    "add_planner_options",
    "fast_tree_size",
    "planner_flags",
    "register",
    "settings_from_options",
]

#: The exhaustive search's size refusal when no --max-nodes is given.
EXHAUSTIVE_MAX_NODES = 10**9
#: Formats of --trace (matplotlib writes them by the file's suffix).
TRACE_SUFFIXES = (".png", ".pdf", ".svg")

#: A flag and the planners that take it: {flag: [(entry, option), ...]}, registry order.
Flags = dict[str, list[tuple[PlannerEntry, Option]]]


def planner_flags(*, fields_only: bool = False) -> Flags:
    """Every registered planner's flags (fast/search/registry.py), by flag; with
    ``fields_only`` only those that set a settings field."""
    out: Flags = {}
    for entry in registered_planners():
        for opt in entry.options:
            if opt.field is not None or not fields_only:
                out.setdefault(opt.flag, []).append((entry, opt))
    return out


def _help(users: list[tuple[PlannerEntry, Option]]) -> str:
    """One help line: each distinct text after the planners that share it."""
    texts: dict[str, list[str]] = {}
    for entry, opt in users:
        texts.setdefault(opt.help, []).append(entry.name)
    line = "; ".join(f"{'/'.join(names)}: {text}" for text, names in texts.items())
    return line.replace("%", "%%")


def add_planner_options(p: argparse.ArgumentParser, flags: Flags) -> Flags:
    """One argparse option per planner flag (its planners' choices together); a flag the
    command already defines keeps the command's meaning and is left out.  Returns the
    flags added."""
    added: Flags = {}
    for flag, users in flags.items():
        if flag in p._option_string_actions:
            continue
        first = users[0][1]
        choices = None
        if all(opt.choices is not None for _, opt in users):
            choices = list(dict.fromkeys(c for _, opt in users for c in opt.choices))
        p.add_argument(
            flag,
            dest=first.dest,
            type=first.type,
            choices=choices,
            metavar=first.metavar,
            help=_help(users),
        )
        added[flag] = users
    return added


def settings_from_options(entry: PlannerEntry, args: argparse.Namespace, flags: Flags) -> object:
    """The settings of ``entry`` with the planner ``flags`` (those the command added) given
    in ``args``; UsageError for a flag whose condition does not hold, or a value the
    settings refuse."""
    options = [o for o in entry.options if o.field is not None and o.flag in flags]
    given = {o.field: getattr(args, o.dest) for o in options if getattr(args, o.dest) is not None}
    for o in options:
        if o.field in given and o.condition is not None:
            name, value, words = o.condition
            current = given[name] if name in given else _default(entry, name)
            if current != value:
                raise UsageError(f"{o.flag} applies to {words}")
    try:
        return entry.settings(**given)
    except ValueError as error:
        raise UsageError(str(error)) from None


def _default(entry: PlannerEntry, name: str) -> object:
    return next(f.default for f in fields(entry.settings) if f.name == name)


def _check_options(args: argparse.Namespace, flags: Flags) -> None:
    """Every planner option given must apply to the planner (UsageError otherwise)."""
    for flag, users in flags.items():
        names = [entry.name for entry, _ in users]
        if getattr(args, users[0][1].dest) is not None and args.planner not in names:
            raise UsageError(f"{flag} applies to --planner {'/'.join(names)}, not {args.planner}")
    if getattr(args, "trace", None) is not None:
        path = Path(args.trace)
        if path.suffix.lower() not in TRACE_SUFFIXES:
            raise UsageError(
                f"--trace: expected a file ending in {'/'.join(TRACE_SUFFIXES)}, got {args.trace!r}"
            )
        if not path.parent.is_dir():
            raise UsageError(f"--trace: folder {str(path.parent)!r} does not exist")


def _planner_settings(args: argparse.Namespace) -> object:
    from mabsense.fast.search.registry import planner_entry

    _check_options(args, args.planner_flags)
    return settings_from_options(planner_entry(args.planner), args, args.planner_flags)


def fast_tree_size(problem: FactoredProblem, horizon: int, cap: int | None = None) -> int:
    """Belief nodes of the full belief tree (an upper bound: 2 observations per action),
    saturating at ``cap`` + 1 when given (reference/limits.py)."""
    from mabsense.reference.limits import belief_tree_size

    return belief_tree_size(problem.x0, problem.action_set, 2, horizon, cap)


def cmd_plan(args: argparse.Namespace) -> int:
    """``mabsense plan``: one decision of a fast planner at the file's prior, in four steps:
    parse the settings and the problem, check the sizes and the output files, run, write."""
    settings, problem = _parse(args)
    size = _check(args, settings, problem)
    decision, warmup_seconds = _run(args, settings, problem, size)
    _write(args, settings, decision, warmup_seconds)
    return 0


def _parse(args: argparse.Namespace) -> tuple[object, FactoredProblem]:
    """Step 1: the planner's settings from its flags, and the problem file."""
    from mabsense.fast.model.problem import FactoredProblem

    settings = _planner_settings(args)
    return settings, FactoredProblem.from_file(args.problem)


def _check(args: argparse.Namespace, settings: object, problem: FactoredProblem) -> object:
    """Step 2, before any allocation or search: the search's depth, tree and memory in
    closed form (``fast.search.limits.check_search``), and that ``--tree`` and ``--trace``
    can be written (one line naming the option, exit code 2)."""
    from mabsense.fast.search.limits import check_search

    size = check_search(
        problem,
        settings,
        args.horizon,
        max_nodes=EXHAUSTIVE_MAX_NODES if args.max_nodes is None else args.max_nodes,
        max_memory=args.max_memory,
        tree=args.tree is not None,
    )
    if args.tree is not None:
        writable_file(args.tree, "--tree")
    if getattr(args, "trace", None) is not None:
        writable_file(args.trace, "--trace")
    return size


def _run(
    args: argparse.Namespace, settings: object, problem: FactoredProblem, size: object
) -> tuple[object, float]:
    """Step 3: compile or load the planner's kernels, then the decision (RTBSS with
    ``--tree``: a first search sizes the tree, checked before it is recorded)."""
    import numpy as np

    from mabsense.fast.search.limits import check_tree
    from mabsense.fast.search.planners import plan, warm_up

    warmup_seconds = warm_up(settings)
    if args.tree is not None and not size.tree_sized:  # RTBSS: sized by a first search
        first = plan(settings, problem, None, args.horizon, rng=np.random.default_rng(args.seed))
        check_tree(
            first.belief_nodes + first.action_nodes + first.stats.get("pruned_nodes", 0),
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
    if args.tree is not None and decision.tree is None:
        raise UsageError(f"--tree: planner {args.planner} returns no search tree")
    return decision, warmup_seconds


def _write(
    args: argparse.Namespace, settings: object, decision: object, warmup_seconds: float
) -> None:
    """Step 4: the files (``--tree``, ``--trace``), then the decision on stdout."""
    stats = decision.stats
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
    if "pruned_actions" in stats:  # a branch and bound's root statistics (RTBSS)
        out["stats"] = _rtbss_stats(stats)
    if {"lower", "upper", "gap"} <= stats.keys():  # a certified gap (anytime, index)
        out.update({k: stats[k] for k in ("lower", "upper", "gap")})
    if "stopped" in stats:
        out["stopped"] = stats["stopped"]
    _write_files(args, decision)
    if args.json:
        json.dump(out, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return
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
            f"certified: L = {_rounded(out['lower'], ROUND_FLOOR)} <= V* <= "
            f"U = {_rounded(out['upper'], ROUND_CEILING)}, "
            f"gap {out['gap']:.3g} nats{stopped}"
        )
    if "stats" in out:
        print(
            f"root bound {out['stats']['root_bound']:.10f} nats; pruned root actions: "
            + (", ".join(str(a) for a in out["stats"]["pruned_actions"]) or "none")
        )
    if args.tree is not None:
        print(f"tree written to {args.tree}")
    if getattr(args, "trace", None) is not None:
        print(f"trace plotted to {args.trace}")


def _write_files(args: argparse.Namespace, decision: object) -> None:
    """The --tree GraphML and the --trace plot of a decision."""
    from mabsense.fast.search.tree import write_graphml

    if args.tree is not None:
        write_graphml(decision.tree, args.tree)
    if getattr(args, "trace", None) is not None:  # stats["trace"]: (s, L, U, nodes) rows
        from mabsense.fast.search.anytime import plot_trace

        plot_trace(
            decision.stats["trace"], args.trace, f"{Path(args.problem).name}, T={args.horizon}"
        )


def _rounded(value: float, rounding: str) -> str:
    """``value`` to 10 decimals, rounded down (L) or up (U), so the printed bracket holds
    whenever the computed one does (fast/search/certificate.py)."""
    if not math.isfinite(value):
        return str(value)
    return format(Decimal(value).quantize(Decimal("1e-10"), rounding=rounding), "f")


def _rtbss_stats(stats: dict) -> dict:
    """RTBSS's root statistics as JSON (cell keys as strings, the order of A(x))."""
    return {
        "root_bound": stats["root_bound"],
        "lower_bound": stats["lower_bound"],
        "upper_bounds": {str(a): u for a, u in stats["upper_bounds"].items()},
        "pruned_actions": list(stats["pruned_actions"]),
        "pruned_nodes": stats["pruned_nodes"],
    }


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``plan`` to the ``mabsense`` parser: its own options, then every registered
    planner's flags (fast/search/registry.py)."""
    entries = registered_planners()
    drawing = "/".join(e.name for e in entries if e.needs_rng)
    p = sub.add_parser("plan", help="plan one decision with a fast planner")
    p.add_argument("problem", help="a JSON problem file")
    p.add_argument("--horizon", "-T", type=positive_int, required=True, help="decisions T >= 1")
    p.add_argument(
        "--planner",
        choices=[e.name for e in entries],
        required=True,
        help="; ".join(f"{e.name}: {e.summary}" for e in entries).replace("%", "%%"),
    )
    p.add_argument("--seed", type=seed, default=0, help=f"seed of {drawing} (default 0)")
    p.add_argument("--tree", metavar="OUT.graphml", help="write the search tree as GraphML")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--max-memory",
        type=byte_size,
        metavar="SIZE",
        help="refuse searches estimated above this memory, e.g. 4G (default: the smaller of 2G "
        "and the available memory)",
    )
    flags = add_planner_options(p, planner_flags())
    p.set_defaults(run=cmd_plan, planner_flags=flags, max_nodes=None, trace=None)
