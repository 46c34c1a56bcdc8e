"""``mabsense certify PROBLEM.json --horizon T``: certified enclosures of one decision.

``certify PROBLEM.json --horizon T [--json] [--bounds]``: enclosures of V*(b0) and of
every root Q*(b0, a), each at most 1e-12 nats wide, and the certified optimal set
(module ``certificate``); ``--bounds`` adds the RTBSS root bounds and their verdicts.
This module registers the ``certify`` subcommand with these options; the experiments
extend it with ``--results DIR`` (certify a stored run, and ``--counterexamples``:
fast/experiments/certify/cli.py), since the exact oracle imports nothing from the fast
half (tests/test_layers.py).

Before any work the belief tree is sized in closed form, saturating at ``--max-nodes``
(``reference.limits.belief_tree_size``), so ``-T 1000000000`` is refused at once; the
first call after an install or an edit says on stderr that it is compiling the numba
kernels (``mabsense.numba_cache.announce``).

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

__all__ = ["DEFAULT_MAX_NODES", "cmd_certify", "register"]

#: ``mabsense certify`` refuses belief trees estimated above this (T = 7 on 6 x 6 passes).
DEFAULT_MAX_NODES = 20_000_000


def check_size(spec: object, horizon: int, max_nodes: int) -> int:
    """Refuse a belief tree estimated above ``max_nodes`` (``LimitError`` naming the
    horizon), in closed form and saturating, so any horizon is answered at once."""
    from mabsense.core import LimitError, format_count
    from mabsense.reference.limits import belief_tree_size, describe_tree

    z = spec.observations
    size = belief_tree_size(spec.x0, spec.actions, z, horizon, cap=max_nodes)
    if size > max_nodes:
        estimate = describe_tree(spec.x0, spec.actions, z, horizon, size, max_nodes)
        raise LimitError(
            "horizon",
            f"instance too large to certify: {estimate} belief nodes at T={horizon} "
            f"(limit {format_count(max_nodes)}; raise it with --max-nodes)",
        )
    return size


def cmd_certify(args: argparse.Namespace) -> int:
    """``mabsense certify PROBLEM.json -T T``: parse, check the size, certify, print."""
    from mabsense.numba_cache import announce
    from mabsense.reference.certify.certificate import certify, check_bounds_apply, warm_up
    from mabsense.reference.certify.exact_mode import BOUND_NAMES
    from mabsense.reference.certify.model import MAX_CELLS
    from mabsense.reference.problem_file import load

    if args.problem is None:
        raise UsageError("give a problem file")
    if args.horizon is None:
        raise UsageError("--horizon is required with a problem file")
    spec = load(args.problem)
    if spec.cells > MAX_CELLS:
        raise UsageError(f"grid: {spec.cells} cells; certification handles at most {MAX_CELLS}")
    check_size(spec, args.horizon, args.max_nodes)
    if args.bounds:
        check_bounds_apply(spec)
    kernels = ["mabsense.reference.certify.kernels"]
    announce([*kernels, "mabsense.reference.certify.cells"] if not spec.is_binary else kernels)
    warmup = warm_up(general=not spec.is_binary)
    cert = certify(spec, args.horizon, BOUND_NAMES if args.bounds else ())
    _print(args, spec, cert, warmup)
    return 0


def _print(args: argparse.Namespace, spec: object, cert: object, warmup: float) -> None:
    """The certificate as one JSON object (``--json``) or as a table."""
    if args.json:
        out = cert.to_json()
        out["warmup_seconds"] = warmup
        json.dump(out, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return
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


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``certify`` (a problem file) to the ``mabsense`` parser; the experiments add
    ``--results`` to it (fast/experiments/certify/cli.py)."""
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
    p.set_defaults(run=cmd_certify)
