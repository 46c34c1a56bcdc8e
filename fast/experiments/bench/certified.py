"""Benchmarks of the certified planners (issue 13): anytime search and the index policy.

    mabsense bench --fast anytime      # gap 1e-9 at T = 6 against RTBSS; POMCP at equal time
    mabsense bench --fast certified    # (U - L) / U within 1 s at T = 10, 6 x 6 and 20 x 20
    mabsense bench --fast index        # the index policy against pi_G and V*

Kinds (each prints one table; medians and means over one run, every planner timed in turn
on the same beliefs, Python's garbage collector off in the timed loops):

* ``anytime``: on the 6 x 6 grid at T = 6 (Case 1 and Case 2 medium, N random beliefs
  each), exhaustive search, RTBSS (whittle-k) and the anytime planner to a gap of 1e-9
  (greedy and index default policies): mean and median ms per decision, the ratio of
  RTBSS's mean time to the anytime planner's (target >= 1), action nodes, and how often
  the value is V*.  Then, side by side at equal time in Case 1: POMCP with 10^2 .. 10^5
  simulations and the anytime planner with ``time_limit`` = that POMCP run's own time,
  both judged by exhaustive search's Q* (agreement = Q*(b, a) >= V* - 1e-9, loss
  V* - Q*(b, a)), with the anytime planner's certified gap at the stop.  The anytime
  planner cannot stop before its root is evaluated (about half a millisecond at T = 6),
  so at the smallest budgets its median time exceeds POMCP's: both medians are shown.
* ``certified``: the anytime planner with ``time_limit`` = 1 s at T = 10 on the 6 x 6 and
  20 x 20 grids, Case 1 and Case 2 medium, N beliefs each: the distribution of
  (U - L) / U at the stop (min, 10%, median, 90%, max), the share at most 2% (target
  >= 90%), and the median time until it was first at most 2% (from the trace).
* ``index``: the index policy (lookahead 1..4) and pi_G at T = 6 on the 6 x 6 grid: mean
  relative loss (V* - V^pi) / V*, how often the index policy beats and loses to pi_G,
  ms per decision and the certified gap (U - V^pi) / U.

Times include each planner's per-decision set-up (root tables, the Lagrangian arm
trees), not numba's compilation (``warm_up`` runs first).
"""

from __future__ import annotations

import gc
import statistics
from collections.abc import Callable

import numpy as np

from mabsense.fast.experiments.bench.common import grid_problem, random_beliefs
from mabsense.fast.model.belief import Belief
from mabsense.fast.model.problem import FactoredProblem
from mabsense.fast.search.bounds import greedy_value
from mabsense.fast.search.planners import (
    POMCP,
    RTBSS,
    Anytime,
    Decision,
    Exhaustive,
    Index,
    Planner,
    plan,
)

__all__ = ["bench_anytime", "bench_certified", "bench_index"]

Row = dict[str, object]
#: Agreement with the optimum (as the experiments' reports).
AGREE_TOL = 1e-9
#: POMCP's simulations in the equal-time comparison.
POMCP_BUDGETS = (100, 1000, 10_000, 100_000)
#: The relative gap target of ``certified`` and its time budget per decision.
CERTIFIED_GAP, CERTIFIED_SECONDS = 0.02, 1.0


def _interleaved(
    planners: dict[str, Planner],
    problem: FactoredProblem,
    points: list[Belief],
    horizon: int,
    rngs: Callable[[int], np.random.Generator | None] = lambda i: None,
) -> dict[str, list[Decision]]:
    """Every planner's decision at every belief, in turn at each belief, gc off."""
    results: dict[str, list[Decision]] = {name: [] for name in planners}
    enabled = gc.isenabled()
    gc.disable()
    try:
        for i, b in enumerate(points):
            for name, settings in planners.items():
                results[name].append(plan(settings, problem, b, horizon, rng=rngs(i)))
    finally:
        if enabled:
            gc.enable()
    return results


def _ms(decisions: list[Decision]) -> tuple[float, float]:
    return (
        1e3 * statistics.fmean(d.seconds for d in decisions),
        1e3 * statistics.median(d.seconds for d in decisions),
    )


def bench_anytime(seed: int = 0, horizon: int = 6, beliefs: int = 100) -> list[Row]:
    """Gap 1e-9 against RTBSS at T = 6, then POMCP against the anytime planner at equal time."""
    planners: dict[str, Planner] = {
        "exhaustive": Exhaustive(),
        "rtbss whittle-k": RTBSS("whittle-k"),
        "anytime gap 1e-9": Anytime(gap=1e-9),
        "anytime gap 1e-9, index policy": Anytime(gap=1e-9, policy="index"),
    }
    rows: list[Row] = []
    for case in ("1", "2-medium"):
        problem = grid_problem(seed, case)
        points = random_beliefs(problem, beliefs, np.random.default_rng(seed + 1))
        results = _interleaved(planners, problem, points, horizon)
        rtbss_mean = _ms(results["rtbss whittle-k"])[0]
        optimum = results["exhaustive"]
        for name, decisions in results.items():
            mean, median = _ms(decisions)
            exact = sum(
                abs(d.value - e.value) <= AGREE_TOL for d, e in zip(decisions, optimum, strict=True)
            )
            row: Row = {
                "measure": f"Case {case}: {name} T={horizon}",
                "mean ms": mean,
                "median ms": median,
                "RTBSS / this (means)": rtbss_mean / mean,
                "mean action nodes": statistics.fmean(d.action_nodes for d in decisions),
                "value = V*": f"{exact}/{len(decisions)}",
            }
            if name.startswith("anytime"):
                row["target"] = "<= RTBSS " + ("met" if mean <= rtbss_mean else "MISSED")
            rows.append(row)
    return rows + bench_equal_time(seed, horizon, beliefs)


def bench_equal_time(seed: int = 0, horizon: int = 6, beliefs: int = 100) -> list[Row]:
    """POMCP's recommendation and the anytime planner's at the same time budget (Case 1)."""
    problem = grid_problem(seed, "1")
    points = random_beliefs(problem, beliefs, np.random.default_rng(seed + 2))
    rows: list[Row] = []
    optimum = [plan(Exhaustive(), problem, b, horizon) for b in points]
    for sims in POMCP_BUDGETS:
        pomcp, anytime = _equal_time(problem, points, horizon, sims, seed)
        for name, decisions in (("POMCP", pomcp), ("anytime", anytime)):
            losses = [
                e.value - e.q_values[d.action] for d, e in zip(decisions, optimum, strict=True)
            ]
            agree = sum(loss <= AGREE_TOL for loss in losses)
            wrong = [loss for loss in losses if loss > AGREE_TOL]
            row: Row = {
                "measure": f"equal time, POMCP {sims} sims budget: {name} T={horizon}",
                "median ms": _ms(decisions)[1],
                "agree %": 100.0 * agree / len(decisions),
                "mean loss (all)": statistics.fmean(losses),
                "max loss": max(losses),
                "mean loss (differing)": statistics.fmean(wrong) if wrong else 0.0,
            }
            if name == "anytime":
                gaps = [d.stats["gap"] for d in decisions]
                row["median certified gap"] = statistics.median(gaps)
                row["closed %"] = 100.0 * sum(g <= AGREE_TOL for g in gaps) / len(gaps)
            rows.append(row)
    return rows


def _equal_time(
    problem: FactoredProblem, points: list[Belief], horizon: int, sims: int, seed: int
) -> tuple[list[Decision], list[Decision]]:
    """POMCP's decisions and the anytime planner's, each limited to that POMCP run's time."""
    pomcp, anytime = [], []
    enabled = gc.isenabled()
    gc.disable()
    try:
        for i, b in enumerate(points):
            rng = np.random.default_rng([seed, sims, i])
            d = plan(POMCP(sims), problem, b, horizon, rng=rng)
            pomcp.append(d)
            anytime.append(plan(Anytime(time_limit=d.seconds), problem, b, horizon))
    finally:
        if enabled:
            gc.enable()
    return pomcp, anytime


def _quantiles(values: list[float]) -> dict[str, float]:
    ordered = sorted(values)
    pick = lambda q: ordered[min(int(q * len(ordered)), len(ordered) - 1)]  # noqa: E731
    return {
        "min": ordered[0],
        "10%": pick(0.1),
        "median": statistics.median(ordered),
        "90%": pick(0.9),
        "max": ordered[-1],
    }


def bench_certified(seed: int = 0, horizon: int = 10, beliefs: int = 100) -> list[Row]:
    """The relative gap reached within 1 s at T = 10 (6 x 6 and 20 x 20)."""
    rows: list[Row] = []
    settings = Anytime(time_limit=CERTIFIED_SECONDS)
    for size in (6, 20):
        for case in ("1", "2-medium"):
            problem = grid_problem(seed, case, size)
            points = random_beliefs(problem, beliefs, np.random.default_rng(seed + 3))
            label = f"{size}x{size} Case {case} T={horizon}"
            try:
                decisions = _interleaved({"anytime": settings}, problem, points, horizon)["anytime"]
            except ValueError as error:
                rows.append({"measure": label, "refused": str(error)})
                continue
            relative = [(d.stats["upper"] - d.stats["lower"]) / d.stats["upper"] for d in decisions]
            reached = [_first_time(d, CERTIFIED_GAP) for d in decisions]
            hit = [t for t in reached if t is not None]
            share = sum(r <= CERTIFIED_GAP for r in relative) / len(relative)
            rows.append(
                {
                    "measure": label,
                    **{f"(U-L)/U {k}": v for k, v in _quantiles(relative).items()},
                    "<= 2% within 1 s": f"{100 * share:.0f}%",
                    "median s to 2%": statistics.median(hit) if hit else float("nan"),
                    "median belief nodes": statistics.median(d.belief_nodes for d in decisions),
                    "target": "90% " + ("met" if share >= 0.9 else "MISSED"),
                }
            )
    return rows


def _first_time(decision: Decision, relative: float) -> float | None:
    """Seconds until the trace's (U - L) / U was first at most ``relative``."""
    for t, lower, upper, _ in decision.stats["trace"]:
        if upper - lower <= relative * upper:
            return t
    return None


def bench_index(seed: int = 0, horizon: int = 6, beliefs: int = 100) -> list[Row]:
    """The index policy against pi_G and V* at T = 6 on the 6 x 6 grid."""
    rows: list[Row] = []
    for case in ("1", "2-medium"):
        problem = grid_problem(seed, case)
        points = random_beliefs(problem, beliefs, np.random.default_rng(seed + 4))
        optimum = [plan(Exhaustive(), problem, b, horizon).value for b in points]
        greedy = [greedy_value(problem, b, horizon) for b in points]
        rows.append(
            {
                "measure": f"Case {case}: greedy pi_G T={horizon}",
                "mean (V*-V)/V*": statistics.fmean(
                    (v - g) / v for v, g in zip(optimum, greedy, strict=True)
                ),
            }
        )
        for lookahead in (1, 2, 3, 4):
            name = f"index H={lookahead}"
            decisions = _interleaved({name: Index(lookahead)}, problem, points, horizon)[name]
            values = [d.value for d in decisions]
            rows.append(
                {
                    "measure": f"Case {case}: index H={lookahead} T={horizon}",
                    "mean (V*-V)/V*": statistics.fmean(
                        (v - x) / v for v, x in zip(optimum, values, strict=True)
                    ),
                    "beats pi_G": sum(x > g + 1e-12 for x, g in zip(values, greedy, strict=True)),
                    "loses to pi_G": sum(
                        x < g - 1e-12 for x, g in zip(values, greedy, strict=True)
                    ),
                    "median ms (policy)": 1e3
                    * statistics.median(d.stats["policy_seconds"] for d in decisions),
                    "median ms (with bound)": _ms(decisions)[1],
                    "median (U-V)/U": statistics.median(
                        d.stats["gap"] / d.stats["upper"] for d in decisions
                    ),
                }
            )
    return rows
