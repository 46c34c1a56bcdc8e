"""Benchmarks of the fast planners on the paper's 6 x 6 domain (not timed tests).

    mabsense bench --fast                      # everything, 100 beliefs
    mabsense bench --fast rtbss --beliefs 20
    mabsense bench --fast whittle              # the valid bounds, Case 1 and Case 2
    mabsense bench --fast bounds               # every bound: tightness and cost (issue 12)
    mabsense bench --fast table1               # the counts behind Table I

Kinds (each prints one table; figures are medians and means over one run):

* ``warmup``: compiling (or loading from numba's cache) every kernel.
* ``exhaustive``: belief nodes per second of exhaustive search at T = 6 from the
  centre cell (21) of a Case 1 instance (q = 0.05, gamma = 0.95); target >= 1e7/s.
* ``rtbss``: RTBSS with each upper bound (pu, pk, whittle, whittle-k) against
  exhaustive search at T = 6 over N random beliefs (x0 uniform, P(Y_i = 1) ~ U[0, 1])
  of one Case 1 instance: mean and median ms per decision, their ratios to
  exhaustive search, action nodes, and how often the value is V*; targets >= 10x
  for pk (issue 3) and >= 5x for whittle-k (issue 5).
* ``whittle``: the valid bounds (whittle, whittle-k) against exhaustive search at
  T = 6 in Case 1 and Case 2 (medium dynamics), N beliefs each: the same figures,
  and the tightness U(b) / V*(b) (mean and worst); target >= 5x for whittle-k.

Timing (``rtbss``, ``whittle``): each belief is solved by every planner in turn
(interleaved, so that a slower or faster spell of a shared machine hits all of
them alike), with Python's garbage collector off during the timed loop (as
``timeit`` does; a collection would be charged to whichever decision triggers it).
* ``bounds``: every RTBSS bound side by side (pu, pk, whittle, whittle-k, occupancy)
  against exhaustive search at T = 6, N beliefs each in Case 1 and Case 2 (medium)
  on the 6 x 6 grid and max(N // 10, 2) in Case 1 on a 20 x 20 grid, interleaved per
  belief as ``rtbss`` does: mean and median ms, their ratios to exhaustive search,
  action nodes, how often the value is V*, and the tightness U(b) / V*(b) - 1 (mean
  and worst); targets of issue 12 for the default valid bound (DEFAULT_BOUND of
  fast/search/bound_registry.py): >= 20x on the 6 x 6 grid and >= 5x on the 20 x 20 grid.
* ``pomcp``: POMCP simulations per second at T = 6 from the centre cell; target
  >= 5e5/s.
* ``table1``: mean exhaustive action and belief nodes over the 36 start cells
  at T = 3..6 next to the paper's Table I (fast/search/exhaustive.py docstring).
* ``cli``: the ``seconds`` that ``mabsense plan`` reports for RTBSS at T = 6 on a
  6 x 6 problem file against the same search timed warm in-process (target <= 2x),
  and the CLI's ``warmup_seconds`` (numba cache load) apart.
* ``loop``: the closed loop's own cost per step, planning excluded; target <= 20 us
  (fast/simulate/bench.py).
* ``factored``: the exact factored reference at 6x6, T = 3 and 4 (reference/factored/benchmark.py).
* ``certify``: seconds per certified decision (``mabsense certify``) at T = 4 and 6
  beside the float search (fast/experiments/certify.py ``bench_certify``).
* ``faults``: seconds for Ctrl-C to stop ``reproduce --workers 2`` (target 5 s), and
  for ``exact`` to answer or refuse the issue's 7-decimal example (target 10 s)
  (fast/experiments/faults.py, issue 10).
* ``anytime``, ``certified``, ``index``: the anytime planner and the index policy
  (fast/experiments/certified.py; ``certified`` runs 1 s per belief and configuration).
"""

from __future__ import annotations

import argparse
import gc
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from tabulate import tabulate

from mabsense.fast.experiments import certified
from mabsense.fast.experiments.certify import bench_certify
from mabsense.fast.experiments.faults import bench_faults
from mabsense.fast.experiments.instances import centre_cell, paper_instance
from mabsense.fast.model.belief import Belief
from mabsense.fast.model.problem import FactoredProblem
from mabsense.fast.search.bound_registry import BOUNDS, DEFAULT_BOUND
from mabsense.fast.search.planners import POMCP, RTBSS, Decision, Exhaustive, Planner, plan, warm_up
from mabsense.fast.simulate.bench import bench_loop
from mabsense.reference.factored import benchmark as factored_benchmark

__all__ = ["KINDS", "main", "run"]

#: The bounds of ``rtbss`` (fast/search/bound_registry.py): the experiments' but the
#: occupancy bound, which costs more than exhaustive search and is measured by ``bounds``.
SEARCH_BOUNDS = tuple(b.name for b in BOUNDS if b.experiments and not b.occupancy)
#: Speed-up targets over exhaustive search at T = 6 (issues 3 and 5).
TARGETS = {"rtbss pk": 10.0, "rtbss whittle-k": 5.0}
#: The paper's Table I: mean nodes of exhaustive search at T = 3..6.
TABLE_I = {3: 4.0e2, 4: 3.8e3, 5: 3.6e4, 6: 3.5e5}

Row = dict[str, object]


def _domain(seed: int, case: str = "1") -> FactoredProblem:
    """The instance of the benchmarks (Case 1 unless ``case``), started from the centre cell."""
    spec = paper_instance(np.random.default_rng(seed), case)
    return FactoredProblem.from_monitoring(spec.with_x0(centre_cell()))


def _timed(settings: Planner, problem: FactoredProblem, belief: Belief, horizon: int) -> tuple:
    d = plan(settings, problem, belief, horizon, rng=np.random.default_rng(0))
    return d.seconds, d


def bench_warmup() -> list[Row]:
    """Seconds to compile (or load from numba's cache) every kernel."""
    return [{"measure": "JIT warm-up (compile or cache load)", "seconds": warm_up()}]


def bench_exhaustive(seed: int = 0, horizon: int = 6, repeats: int = 5) -> list[Row]:
    """Belief nodes per second of exhaustive search from the centre cell."""
    problem = _domain(seed)
    runs = [_timed(Exhaustive(), problem, None, horizon) for _ in range(repeats)]
    seconds = statistics.median(s for s, _ in runs)
    d = runs[0][1]
    rate = d.belief_nodes / seconds
    return [
        {
            "measure": f"exhaustive T={horizon}, centre cell",
            "belief nodes": d.belief_nodes,
            "action nodes": d.action_nodes,
            "median s/decision": seconds,
            "belief nodes/s": rate,
            "target": "1e7/s " + ("met" if rate >= 1e7 else "MISSED"),
        }
    ]


#: The problem file of the ``cli`` benchmark (a 6 x 6 Case 1 instance, seed 0).
CLI_PROBLEM = Path(__file__).resolve().parents[2] / "tests" / "problems" / "paper_6x6_case1.json"


def bench_cli(horizon: int = 6, runs: int = 7, repeats: int = 20) -> list[Row]:
    """``mabsense plan --planner rtbss`` (whittle-k) at T = 6 on a 6 x 6 file: the
    ``seconds`` the CLI reports (median over ``runs`` processes) against the same search
    timed in this process once warm (median of ``repeats``): as the CLI makes it, the
    first decision on a freshly loaded problem (its per-problem Whittle state included),
    and repeated on one problem.  Issue 9's target: the CLI within 2x of the warm figure.
    ``warmup_seconds`` (numba cache load in the CLI's process) is reported apart."""
    import json
    import subprocess

    argv = [sys.executable, "-m", "mabsense", "plan", str(CLI_PROBLEM), "-T", str(horizon)]
    argv += ["--planner", "rtbss", "--json"]
    outs = [
        json.loads(subprocess.run(argv, capture_output=True, text=True, check=True).stdout)
        for _ in range(runs)
    ]
    warm_up(RTBSS())
    fresh = statistics.median(
        plan(RTBSS(), FactoredProblem.from_file(CLI_PROBLEM), None, horizon).seconds
        for _ in range(repeats)
    )
    problem = FactoredProblem.from_file(CLI_PROBLEM)
    repeated = statistics.median(
        plan(RTBSS(), problem, None, horizon).seconds for _ in range(repeats)
    )
    cli = statistics.median(o["seconds"] for o in outs)
    return [
        {
            "measure": f"plan --planner rtbss (whittle-k) T={horizon}, 6x6 file",
            "CLI seconds": cli,
            "CLI warmup_seconds": statistics.median(o["warmup_seconds"] for o in outs),
            "warm, fresh problem": fresh,
            "warm, same problem": repeated,
            "CLI / warm fresh": cli / fresh,
            "target": "<= 2x " + ("met" if cli <= 2 * fresh else "MISSED"),
        }
    ]


def random_beliefs(problem: FactoredProblem, n: int, rng: np.random.Generator) -> list[Belief]:
    """n beliefs with x uniform over the cells and P(Y_i = 1) ~ U[0, 1]."""
    m = problem.cells
    return [Belief(int(rng.integers(m)), rng.uniform(0.0, 1.0, m)) for _ in range(n)]


def _interleaved(
    problem: FactoredProblem, points: list[Belief], planners: dict[str, Planner], horizon: int
) -> dict[str, list[Decision]]:
    """Every planner's decision at every belief, the planners in turn at each belief."""
    results: dict[str, list[Decision]] = {name: [] for name in planners}
    enabled = gc.isenabled()
    gc.disable()
    try:
        for b in points:
            for name, settings in planners.items():
                results[name].append(plan(settings, problem, b, horizon))
    finally:
        if enabled:
            gc.enable()
    return results


def _speed_rows(
    label: str, results: dict[str, list[Decision]], horizon: int, tightness: bool
) -> list[Row]:
    """Mean and median ms per decision, ratios to the first planner (exhaustive), nodes."""
    base = results["exhaustive"]
    base_mean = statistics.fmean(d.seconds for d in base)
    base_median = statistics.median(d.seconds for d in base)
    rows = []
    for name, decisions in results.items():
        mean = statistics.fmean(d.seconds for d in decisions)
        median = statistics.median(d.seconds for d in decisions)
        optimal = sum(abs(d.value - e.value) <= 1e-9 for d, e in zip(decisions, base, strict=True))
        row: Row = {
            "measure": f"{label}{name} T={horizon}",
            "mean ms": 1e3 * mean,
            "median ms": 1e3 * median,
            "x (means)": base_mean / mean,
            "x (medians)": base_median / median,
            "mean action nodes": statistics.fmean(d.action_nodes for d in decisions),
            "value = V*": f"{optimal}/{len(decisions)}",
        }
        if tightness and "root_bound" in decisions[0].stats:
            ratios = [d.stats["root_bound"] / e.value for d, e in zip(decisions, base, strict=True)]
            row["U/V* mean"] = statistics.fmean(ratios)
            row["U/V* worst"] = max(ratios)
        if name in TARGETS:
            met = base_mean / mean >= TARGETS[name]
            row["target"] = f"{TARGETS[name]:g}x " + ("met" if met else "MISSED")
        rows.append(row)
    return rows


def bench_rtbss(seed: int = 0, horizon: int = 6, beliefs: int = 100) -> list[Row]:
    """RTBSS with each bound against exhaustive search over random beliefs (Case 1)."""
    problem = _domain(seed)
    points = random_beliefs(problem, beliefs, np.random.default_rng(seed + 1))
    planners: dict[str, Planner] = {"exhaustive": Exhaustive()}
    planners.update({f"rtbss {b}": RTBSS(b) for b in SEARCH_BOUNDS})
    return _speed_rows("", _interleaved(problem, points, planners, horizon), horizon, False)


def bench_whittle(seed: int = 0, horizon: int = 6, beliefs: int = 100) -> list[Row]:
    """The valid bounds against exhaustive search in Case 1 and Case 2 (medium)."""
    planners: dict[str, Planner] = {"exhaustive": Exhaustive()}
    planners.update({f"rtbss {b.name}": RTBSS(b.name) for b in BOUNDS if b.whittle})
    rows = []
    for case in ("1", "2-medium"):
        problem = _domain(seed, case)
        points = random_beliefs(problem, beliefs, np.random.default_rng(seed + 1))
        results = _interleaved(problem, points, planners, horizon)
        rows += _speed_rows(f"Case {case}: ", results, horizon, True)
    return rows


#: Issue 12's speed-up targets for the default valid bound at T = 6.
BOUNDS_TARGETS = {"6x6": 20.0, "20x20": 5.0}
#: The bounds of the ``bounds`` benchmark, in table order: every bound RTBSS runs with in
#: the experiments (fast/search/bound_registry.py).
ALL_BOUNDS = tuple(b.name for b in BOUNDS if b.experiments)


def bench_bounds(seed: int = 0, horizon: int = 6, beliefs: int = 100) -> list[Row]:
    """Every RTBSS bound against exhaustive search, with tightness (module docstring)."""
    planners: dict[str, Planner] = {"exhaustive": Exhaustive()}
    planners.update({f"rtbss {b}": RTBSS(b) for b in ALL_BOUNDS})
    default = f"rtbss {DEFAULT_BOUND}"
    rows = []
    for label, case, side, n in (
        ("6x6", "1", 6, beliefs),
        ("6x6", "2-medium", 6, beliefs),
        ("20x20", "1", 20, max(beliefs // 10, 2)),
    ):
        spec = paper_instance(np.random.default_rng(seed), case, width=side, height=side)
        problem = FactoredProblem.from_monitoring(spec.with_x0(centre_cell(side, side)))
        points = random_beliefs(problem, n, np.random.default_rng(seed + 1))
        results = _interleaved(problem, points, planners, horizon)
        speed = _speed_rows(f"{label} Case {case}: ", results, horizon, False)
        for name, row in zip(results, speed, strict=True):
            decisions, base = results[name], results["exhaustive"]
            if "root_bound" in decisions[0].stats:
                gaps = [
                    d.stats["root_bound"] / e.value - 1
                    for d, e in zip(decisions, base, strict=True)
                ]
                row["U/V*-1 mean"] = statistics.fmean(gaps)
                row["U/V*-1 worst"] = max(gaps)
            row.pop("target", None)
            if name == default:
                met = row["x (means)"] >= BOUNDS_TARGETS[label]
                row["target"] = f"{BOUNDS_TARGETS[label]:g}x " + ("met" if met else "MISSED")
            rows.append(row)
    return rows


def bench_pomcp(seed: int = 0, horizon: int = 6, simulations: int = 200_000) -> list[Row]:
    """POMCP simulations per second from the centre cell, both rollouts."""
    problem = _domain(seed)
    rows = []
    for rollout in ("random", "greedy"):
        settings = POMCP(simulations, rollout=rollout)
        seconds = statistics.median(_timed(settings, problem, None, horizon)[0] for _ in range(3))
        rate = simulations / seconds
        rows.append(
            {
                "measure": f"POMCP T={horizon}, {rollout} rollout",
                "simulations": simulations,
                "median s/decision": seconds,
                "simulations/s": rate,
                "target": "5e5/s " + ("met" if rate >= 5e5 else "MISSED"),
            }
        )
    return rows


def bench_table1(seed: int = 0) -> list[Row]:
    """Mean exhaustive counts over the 36 start cells at T = 3..6 (Table I)."""
    problem = _domain(seed)
    rows = []
    for horizon, paper in TABLE_I.items():
        runs = [
            plan(Exhaustive(), problem, Belief(x, problem.prior), horizon)
            for x in range(problem.cells)
        ]
        rows.append(
            {
                "T": horizon,
                "mean action nodes": statistics.fmean(d.action_nodes for d in runs),
                "mean belief nodes": statistics.fmean(d.belief_nodes for d in runs),
                "paper Table I": paper,
            }
        )
    return rows


#: Each benchmark kind and the function that makes its rows (see the module docstring).
#: A new benchmark registers here; ``warmup`` runs cold, the others after ``warm_up``.
BENCHMARKS: dict[str, Callable[..., list[Row]]] = {
    "warmup": lambda **_: bench_warmup(),
    "exhaustive": lambda seed, **_: bench_exhaustive(seed),
    "rtbss": lambda seed, beliefs, **_: bench_rtbss(seed, beliefs=beliefs),
    "whittle": lambda seed, beliefs, **_: bench_whittle(seed, beliefs=beliefs),
    "bounds": lambda seed, beliefs, **_: bench_bounds(seed, beliefs=beliefs),
    "pomcp": lambda seed, simulations, **_: bench_pomcp(seed, simulations=simulations),
    "table1": lambda seed, **_: bench_table1(seed),
    "cli": lambda **_: bench_cli(),
    "loop": lambda seed, **_: bench_loop(seed),
    "factored": lambda seed, **_: factored_benchmark.run(seed),
    "certify": lambda seed, beliefs, **_: bench_certify(seed, beliefs),
    "faults": lambda **_: bench_faults(),
    # issue 13 (fast/experiments/certified.py): the anytime planner and the index policy
    "anytime": lambda seed, beliefs, **_: certified.bench_anytime(seed, beliefs=beliefs),
    "certified": lambda seed, beliefs, **_: certified.bench_certified(seed, beliefs=beliefs),
    "index": lambda seed, beliefs, **_: certified.bench_index(seed, beliefs=beliefs),
}
KINDS = tuple(BENCHMARKS)


def run(kind: str, *, seed: int = 0, beliefs: int = 100, simulations: int = 200_000) -> list[Row]:
    """The rows of one benchmark kind (see the module docstring)."""
    if kind not in BENCHMARKS:
        raise ValueError(f"kind: expected one of {list(KINDS)}, got {kind!r}")
    if kind != "warmup":
        warm_up()
    return BENCHMARKS[kind](seed=seed, beliefs=beliefs, simulations=simulations)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the benchmark tables; returns the exit code."""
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


if __name__ == "__main__":
    sys.exit(main())
