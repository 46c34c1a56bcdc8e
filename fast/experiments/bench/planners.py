"""Benchmarks of the fast planners on the paper's 6 x 6 domain (not timed tests).

    mabsense bench --fast rtbss --beliefs 20
    mabsense bench --fast whittle              # the valid bounds, Case 1 and Case 2
    mabsense bench --fast bounds               # every bound: tightness and cost (issue 12)
    mabsense bench --fast table1               # the counts behind Table I

Kinds (each prints one table; figures are medians and means over one run):

* ``warmup``: compiling (or loading from numba's cache) every kernel.
* ``exhaustive``: belief nodes per second of exhaustive search at T = 6 from the
  centre cell (21) of a Case 1 instance (q = 0.05, gamma = 0.95); target >= 1e7/s.
* ``rtbss``: RTBSS with each upper bound of the experiments (pu, pk, whittle,
  whittle-k; fast/experiments/runs/plan.py ``RTBSS_BOUNDS``) against exhaustive search
  at T = 6 over N random beliefs (x0 uniform, P(Y_i = 1) ~ U[0, 1]) of one Case 1
  instance: mean and median ms per decision, their ratios to exhaustive search, action
  nodes, and how often the value is V*; targets >= 10x for pk (issue 3) and >= 5x for
  whittle-k (issue 5).
* ``whittle``: the valid bounds (whittle, whittle-k) against exhaustive search at
  T = 6 in Case 1 and Case 2 (medium dynamics), N beliefs each: the same figures,
  and the tightness U(b) / V*(b) (mean and worst); target >= 5x for whittle-k.
* ``bounds``: the same bounds side by side against exhaustive search at T = 6, N
  beliefs each in Case 1 and Case 2 (medium) on the 6 x 6 grid and max(N // 10, 2) in
  Case 1 on a 20 x 20 grid: mean and median ms, their ratios to exhaustive search,
  action nodes, how often the value is V*, and the tightness U(b) / V*(b) - 1 (mean
  and worst); targets of issue 12 for the default valid bound (DEFAULT_BOUND of
  fast/search/bound_registry.py): >= 20x on the 6 x 6 grid and >= 5x on the 20 x 20 grid.
* ``pomcp``: POMCP simulations per second at T = 6 from the centre cell; target
  >= 5e5/s.
* ``table1``: mean exhaustive action and belief nodes over the 36 start cells
  at T = 3..6 next to the paper's Table I (fast/search/exhaustive.py docstring).

Timing (``rtbss``, ``whittle``, ``bounds``): each belief is solved by every planner in
turn (interleaved, so that a slower or faster spell of a shared machine hits all of
them alike), with Python's garbage collector off during the timed loop (as
``timeit`` does; a collection would be charged to whichever decision triggers it).
"""

from __future__ import annotations

import gc
import statistics

import numpy as np

from mabsense.fast.experiments.bench.common import grid_problem, random_beliefs
from mabsense.fast.experiments.runs.plan import RTBSS_BOUNDS
from mabsense.fast.model.belief import Belief
from mabsense.fast.model.problem import FactoredProblem
from mabsense.fast.search.bound_registry import BOUNDS, DEFAULT_BOUND
from mabsense.fast.search.planners import POMCP, RTBSS, Decision, Exhaustive, Planner, plan, warm_up

__all__ = [
    "bench_bounds",
    "bench_exhaustive",
    "bench_pomcp",
    "bench_rtbss",
    "bench_table1",
    "bench_warmup",
    "bench_whittle",
]

#: Speed-up targets over exhaustive search at T = 6 (issues 3 and 5).
TARGETS = {"rtbss pk": 10.0, "rtbss whittle-k": 5.0}
#: The paper's Table I: mean nodes of exhaustive search at T = 3..6.
TABLE_I = {3: 4.0e2, 4: 3.8e3, 5: 3.6e4, 6: 3.5e5}

Row = dict[str, object]


def _domain(seed: int, case: str = "1") -> FactoredProblem:
    """The instance of the benchmarks (Case 1 unless ``case``), started from the centre cell."""
    return grid_problem(seed, case)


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
    planners.update({f"rtbss {b}": RTBSS(b) for b in RTBSS_BOUNDS})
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


def bench_bounds(seed: int = 0, horizon: int = 6, beliefs: int = 100) -> list[Row]:
    """Every RTBSS bound against exhaustive search, with tightness (module docstring)."""
    planners: dict[str, Planner] = {"exhaustive": Exhaustive()}
    planners.update({f"rtbss {b}": RTBSS(b) for b in RTBSS_BOUNDS})
    default = f"rtbss {DEFAULT_BOUND}"
    rows = []
    for label, case, side, n in (
        ("6x6", "1", 6, beliefs),
        ("6x6", "2-medium", 6, beliefs),
        ("20x20", "1", 20, max(beliefs // 10, 2)),
    ):
        problem = grid_problem(seed, case, side)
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
