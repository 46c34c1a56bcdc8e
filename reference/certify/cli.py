"""``mabsense certify``: certified enclosures of one decision, or of stored experiments.

* ``certify PROBLEM.json --horizon T [--json] [--bounds]``: enclosures of V*(b0) and of
  every root Q*(b0, a), each at most 1e-12 nats wide, and the certified optimal set
  (module ``certificate``); ``--bounds`` adds the RTBSS root bounds and their verdicts.
* ``certify --results DIR``: certify the stored decisions of ``mabsense reproduce``
  and write the certified report (fast/experiments/certify.py).
* ``certify --results DIR --counterexamples``: search the stored run for certified
  greedy-bound counterexamples at the paper's size (reference/theory/paper_size.py).

``--json`` prints one object: ``V_star`` and every ``q_values[cell]`` as
``{"lo": float, "hi": float}`` (each float printed exactly, so lo <= value <= hi holds
for the printed numbers), ``optimal_actions`` (never empty: when ``complete`` is false,
the candidates, among which every optimal action lies), ``ties_resolved_exactly``,
``undecided`` and ``undecided_reason``, ``complete``, ``method``, ``seconds`` (the
certification, numba warm-up excluded) and ``warmup_seconds``.

Problems with n-state cells or a |Z|-ary sensor are certified too (V*, every Q*, the
optimal set; module ``cells``); ``--bounds`` refuses them (one line, exit 2).
"""

from __future__ import annotations

import argparse
import json
import sys

from mabsense.options import UsageError, positive_int

__all__ = ["DEFAULT_MAX_NODES", "register"]

#: ``mabsense certify`` refuses belief trees estimated above this (T = 7 on 6 x 6 passes).
DEFAULT_MAX_NODES = 20_000_000


def _certify_file(args: argparse.Namespace) -> int:
    from mabsense.reference.certify.certificate import certify, check_bounds_apply, warm_up
    from mabsense.reference.certify.exact_mode import BOUND_NAMES
    from mabsense.reference.certify.model import MAX_CELLS
    from mabsense.reference.limits import belief_tree_size
    from mabsense.reference.problem_file import load

    if args.horizon is None:
        raise UsageError("--horizon is required with a problem file")
    spec = load(args.problem)
    if spec.cells > MAX_CELLS:
        raise UsageError(f"grid: {spec.cells} cells; certification handles at most {MAX_CELLS}")
    size = belief_tree_size(spec.x0, spec.actions, spec.observations, args.horizon)
    if size > args.max_nodes:
        raise UsageError(
            f"instance too large: about {size:.3g} belief nodes at horizon {args.horizon} "
            f"(limit {args.max_nodes:.3g}; raise it with --max-nodes)"
        )
    if args.bounds:
        check_bounds_apply(spec)
    warmup = warm_up(general=not spec.is_binary)
    cert = certify(spec, args.horizon, BOUND_NAMES if args.bounds else ())
    if args.json:
        out = cert.to_json()
        out["warmup_seconds"] = warmup
        json.dump(out, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    from tabulate import tabulate

    print(f"{args.problem}: horizon T={args.horizon}, start cell {spec.x0}, method {cert.method}")
    rows = [
        ("V*", repr(cert.v_star.lo), repr(cert.v_star.hi), f"{cert.v_star.width:.2e}", ""),
        *(
            (
                f"Q*(b0, {a})",
                repr(e.lo),
                repr(e.hi),
                f"{e.width:.2e}",
                "optimal" if a in cert.optimal_actions else "",
            )
            for a, e in cert.q_values.items()
        ),
    ]
    print(tabulate(rows, headers=["nats", "lo", "hi", "width", ""], disable_numparse=True))
    print()
    if cert.undecided:
        print(
            f"NOT CERTIFIED: actions {list(cert.undecided)} cannot be separated and the exact "
            f"mode cannot decide them ({cert.undecided_reason}); the optimal set is among them"
        )
    else:
        kind = "exact tie" if len(cert.optimal_actions) > 1 else "certified optimal action"
        print(f"{kind}: {list(cert.optimal_actions)}")
        if cert.ties_resolved_exactly:
            print(f"decided by the exact mode: {list(cert.ties_resolved_exactly)}")
    for name, b in cert.bounds.items():
        print(f"root bound {name}: [{b.value.lo!r}, {b.value.hi!r}]  {b.verdict} V* ({b.how})")
    print(f"certified in {cert.seconds:.3f} s (numba warm-up {warmup:.1f} s apart)")
    return 0


def cmd_certify(args: argparse.Namespace) -> int:
    """``mabsense certify``: one problem file, or the stored results of a run."""
    if (args.problem is None) == (args.results is None):
        raise UsageError("give a problem file or --results DIR (not both)")
    if args.problem is not None:
        for option in ("counterexamples", "sample", "workers", "scheduler", "reports", "out"):
            if getattr(args, option) not in (None, False):
                raise UsageError(f"--{option} applies to --results, not to a problem file")
        return _certify_file(args)
    if args.horizon is not None or args.json or args.bounds:
        raise UsageError("--horizon, --json and --bounds apply to a problem file")
    if args.counterexamples:
        for option in ("sample", "workers", "scheduler", "reports"):
            if getattr(args, option) is not None:
                raise UsageError(f"--{option} does not apply to --counterexamples")
        from mabsense.reference.theory.paper_size import cmd_search

        return cmd_search(args)
    if args.out is not None:
        raise UsageError("--out applies to --counterexamples")
    from mabsense.fast.experiments.certify import cmd_certify_results

    return cmd_certify_results(args)


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``certify`` to the ``mabsense`` parser."""
    p = sub.add_parser(
        "certify", help="certified enclosures of V* and Q* (a problem file or stored results)"
    )
    p.add_argument("problem", nargs="?", help="a JSON problem file (reference/problem_file.py)")
    p.add_argument("--horizon", "-T", type=positive_int, help="decisions T >= 1")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--bounds", action="store_true", help="also the RTBSS root bounds' verdicts")
    p.add_argument(
        "--max-nodes",
        type=positive_int,
        default=DEFAULT_MAX_NODES,
        help=f"refuse belief trees estimated above this (default {DEFAULT_MAX_NODES})",
    )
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
        "--counterexamples",
        action="store_true",
        help="search the stored run for certified greedy-bound counterexamples (theory)",
    )
    p.add_argument("--out", help="folder of the counterexample files (with --counterexamples)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=cmd_certify)
