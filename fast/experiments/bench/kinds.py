"""``mabsense bench``: every benchmark of the project, by kind, in one table.

    mabsense bench                             # the exact reference, then every fast kind
    mabsense bench --exact                     # the exact reference only
    mabsense bench --fast                      # every fast kind, 100 beliefs
    mabsense bench --fast rtbss --beliefs 20   # some kinds

Benchmarks are not timed tests: each prints one table of measurements (medians and
means over one run, with the target of the issue that set it); the kinds, and the
modules of this folder that hold them:

* ``--exact``: all six values of ``mabsense exact`` on small grids (module ``exact``).
* ``warmup``, ``exhaustive``, ``rtbss``, ``whittle``, ``bounds``, ``pomcp``, ``table1``:
  the fast planners on the paper's 6 x 6 domain (module ``planners``).
* ``anytime``, ``certified``, ``index``: the anytime planner and the index policy
  (module ``certified``; ``certified`` runs 1 s per belief and configuration).
* ``cli``: whole ``mabsense`` processes (``--help``, ``plan``, a ``reproduce`` whose
  results are all stored), and the first-ever run's compile time apart (module ``cli``).
* ``loop``: the closed loop's own cost per step (module ``loop``).
* ``factored``: the exact factored reference at 6 x 6, T = 3 and 4 (module ``factored``).
* ``certify``: seconds per certified decision at T = 4 and 6 (module ``certify``).
* ``faults``: how fast Ctrl-C stops a run and limits refuse (module ``faults``).
* ``pomdp``: pomdp-py's POUCT and POMCP against mabsense's POMCP on the same models
  (module ``pomdp``; one line saying so when pomdp-py is not installed).

A new benchmark is a function returning rows (dicts) and one entry of
:data:`BENCHMARKS`.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence

from mabsense.options import UsageError, positive_int

__all__ = ["BENCHMARKS", "KINDS", "add_bench_options", "cmd_bench", "main", "run"]

Row = dict[str, object]


def _planners(name: str) -> Callable[..., list[Row]]:
    def rows(**options: object) -> list[Row]:
        from mabsense.fast.experiments.bench import planners

        return getattr(planners, name)(**options)

    return rows


def _certified(name: str) -> Callable[..., list[Row]]:
    def rows(**options: object) -> list[Row]:
        from mabsense.fast.experiments.bench import certified

        return getattr(certified, name)(**options)

    return rows


def _loop(seed: int, **_: object) -> list[Row]:
    from mabsense.fast.experiments.bench.loop import bench_loop

    return bench_loop(seed)


def _factored(seed: int, **_: object) -> list[Row]:
    from mabsense.fast.experiments.bench import factored

    return factored.run(seed)


def _certify(seed: int, beliefs: int, **_: object) -> list[Row]:
    from mabsense.fast.experiments.bench.certify import bench_certify

    return bench_certify(seed, beliefs)


def _faults(**_: object) -> list[Row]:
    from mabsense.fast.experiments.bench.faults import bench_faults

    return bench_faults()


def _cli(**_: object) -> list[Row]:
    from mabsense.fast.experiments.bench.cli import bench_cli

    return bench_cli()


def _pomdp(seed: int, **_: object) -> list[Row]:
    from mabsense.fast.experiments.bench.pomdp import bench_pomdp

    return bench_pomdp(seed)


#: Each fast kind and the function that makes its rows (module docstring).  ``warmup``
#: runs cold; the planner kinds after ``warm_up``.
BENCHMARKS: dict[str, Callable[..., list[Row]]] = {
    "warmup": lambda **_: _planners("bench_warmup")(),
    "exhaustive": lambda seed, **_: _planners("bench_exhaustive")(seed=seed),
    "rtbss": lambda seed, beliefs, **_: _planners("bench_rtbss")(seed=seed, beliefs=beliefs),
    "whittle": lambda seed, beliefs, **_: _planners("bench_whittle")(seed=seed, beliefs=beliefs),
    "bounds": lambda seed, beliefs, **_: _planners("bench_bounds")(seed=seed, beliefs=beliefs),
    "pomcp": lambda seed, simulations, **_: _planners("bench_pomcp")(
        seed=seed, simulations=simulations
    ),
    "table1": lambda seed, **_: _planners("bench_table1")(seed=seed),
    "cli": _cli,
    "loop": _loop,
    "factored": _factored,
    "certify": _certify,
    "faults": _faults,
    "anytime": lambda seed, beliefs, **_: _certified("bench_anytime")(seed=seed, beliefs=beliefs),
    "certified": lambda seed, beliefs, **_: _certified("bench_certified")(
        seed=seed, beliefs=beliefs
    ),
    "index": lambda seed, beliefs, **_: _certified("bench_index")(seed=seed, beliefs=beliefs),
    "pomdp": _pomdp,
}
KINDS = tuple(BENCHMARKS)
#: Kinds that measure whole processes or the exact side: no warm-up of the planners first.
COLD = ("warmup", "cli", "faults", "factored", "pomdp")


def run(kind: str, *, seed: int = 0, beliefs: int = 100, simulations: int = 200_000) -> list[Row]:
    """The rows of one benchmark kind (module docstring)."""
    if kind not in BENCHMARKS:
        raise ValueError(f"kind: expected one of {list(KINDS)}, got {kind!r}")
    if kind not in COLD:
        from mabsense.fast.search.planners import warm_up

        warm_up()
    return BENCHMARKS[kind](seed=seed, beliefs=beliefs, simulations=simulations)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the tables of the fast kinds (``mabsense bench --fast ...``); the exit code."""
    from tabulate import tabulate

    parser = argparse.ArgumentParser(
        prog="mabsense bench --fast", description="Benchmarks of the fast planners."
    )
    parser.add_argument("kinds", nargs="*", help=f"any of {', '.join(KINDS)} (default: all)")
    parser.add_argument(
        "--beliefs", type=int, default=100, help="random beliefs for rtbss, whittle and bounds"
    )
    parser.add_argument("--simulations", type=int, default=200_000, help="POMCP simulations")
    parser.add_argument("--seed", type=int, default=0, help="seed of the instance and beliefs")
    args = parser.parse_args(argv)
    unknown = sorted(set(args.kinds) - set(KINDS))
    if unknown:
        parser.error(f"unknown kind {unknown[0]!r}; expected any of {', '.join(KINDS)}")
    start = time.perf_counter()
    for kind in args.kinds or KINDS:
        rows = run(kind, seed=args.seed, beliefs=args.beliefs, simulations=args.simulations)
        print(tabulate(rows, headers="keys", floatfmt=".4g"))
        print()
    print(f"total {time.perf_counter() - start:.1f} s")
    return 0


def add_bench_options(p: argparse.ArgumentParser) -> None:
    """The options of ``mabsense bench``."""
    p.add_argument("--exact", action="store_true", help="only the exact reference")
    p.add_argument(
        "--fast", nargs="*", metavar="KIND", help=f"only these kinds ({', '.join(KINDS)})"
    )
    p.add_argument("--beliefs", type=positive_int, help="beliefs for the RTBSS comparisons")


def cmd_bench(args: argparse.Namespace) -> int:
    """``mabsense bench``: the exact reference's benchmark and the fast kinds (docstring);
    every option is checked before any benchmark runs."""
    from mabsense.core import format_bytes, format_count, memory_limit

    if args.fast:
        unknown = sorted(set(args.fast) - set(KINDS))
        if unknown:
            raise UsageError(f"--fast: unknown kind {unknown[0][:40]!r}; expected any of {KINDS}")
    if args.beliefs is not None:
        limit, _ = memory_limit(None)
        need = args.beliefs * 36 * 8 * 4  # a Belief of 36 float64s and its copies
        if need > limit:
            raise UsageError(
                f"--beliefs: {format_count(args.beliefs)} random beliefs of 36 cells need "
                f"about {format_bytes(need)}; the limit is {format_bytes(limit)} (the smaller "
                "of 2 GiB and the available memory)"
            )
    if args.exact or not args.fast:
        from tabulate import tabulate

        from mabsense.fast.experiments.bench import exact

        print("exact reference: all six values of `mabsense exact` (median of 3 runs)")
        print(tabulate(exact.run(3), headers="keys", floatfmt=".3f"))
        print()
    if args.fast or not args.exact:
        argv = [*args.fast] if args.fast else []
        if args.beliefs is not None:
            argv += ["--beliefs", str(args.beliefs)]
        return main(argv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
