"""pomdp-py's POUCT and POMCP against mabsense's POMCP: ``mabsense bench --fast pomdp``.

The comparison of mabsense/pomdp/compare.py (its docstring says what is compared and
how): on the paper's 6 x 6 instance, every planner decides once per random belief with
the same simulations, judged by exhaustive search.  Needs the ``pomdp`` extra; without
pomdp-py the kind prints one row saying so (``pip install 'mabsense[pomdp]'``), and the
other kinds run as usual.  ``python -m mabsense.pomdp.compare`` prints the same table
with its own options.
"""

from __future__ import annotations

import importlib.util
import statistics
from collections.abc import Sequence

import numpy as np

import mabsense
from mabsense.fast.experiments.bench.common import random_beliefs
from mabsense.fast.model.problem import FactoredProblem
from mabsense.interop.oracle import OPTIMAL_TOLERANCE
from mabsense.reference.paper import paper_instance

__all__ = ["bench", "bench_pomdp"]

Row = dict[str, object]


def bench_pomdp(seed: int = 0) -> list[Row]:
    """The comparison's rows at its defaults, or one row when pomdp-py is missing."""
    if importlib.util.find_spec("pomdp_py") is None:
        return [
            {
                "measure": "pomdp-py comparison",
                "skipped": "pomdp-py is not installed (pip install 'mabsense[pomdp]')",
            }
        ]
    return bench(seed)


def bench(
    seed: int = 0,
    *,
    case: str = "1",
    horizon: int = 4,
    budgets: Sequence[int] = (1000, 10_000),
    beliefs: int = 20,
    exploration: float = 1.0,
) -> list[Row]:
    """The comparison's rows (mabsense/pomdp/compare.py's docstring)."""
    from mabsense.pomdp.compare import PLANNERS, decide

    problem = FactoredProblem.from_monitoring(paper_instance(np.random.default_rng(seed), case))
    points = random_beliefs(problem, beliefs, np.random.default_rng(seed + 1))
    mabsense.warm_up(mabsense.POMCP(8))
    mabsense.warm_up(mabsense.Exhaustive())
    judged = [mabsense.plan(mabsense.Exhaustive(), problem, b, horizon) for b in points]
    rows = []
    for n in budgets:
        chosen: dict[str, list[int]] = {}
        speed: dict[str, list[float]] = {}
        for i, b in enumerate(points):
            stream = [seed, n, i]  # each planner its own generator, from the same seed
            settings = mabsense.POMCP(n, exploration)
            d = mabsense.plan(settings, problem, b, horizon, rng=np.random.default_rng(stream))
            chosen.setdefault("mabsense POMCP", []).append(d.action)
            speed.setdefault("mabsense POMCP", []).append(n / d.seconds)
            for planner in PLANNERS:
                rng = np.random.default_rng(stream)
                p = decide(problem, b, horizon, n, rng, exploration=exploration, planner=planner)
                name = f"pomdp-py {planner.upper()}"
                chosen.setdefault(name, []).append(p.action)
                speed.setdefault(name, []).append(p.simulations / p.seconds)
        for name, actions in chosen.items():
            losses = [e.value - e.q_values[a] for e, a in zip(judged, actions, strict=True)]
            same = [a == m for a, m in zip(actions, chosen["mabsense POMCP"], strict=True)]
            rows.append(
                {
                    "planner": name,
                    "simulations": n,
                    "sims/s median": statistics.median(speed[name]),
                    "optimal": f"{sum(x <= OPTIMAL_TOLERANCE for x in losses)}/{len(losses)}",
                    "mean loss (nats)": statistics.fmean(losses),
                    "same action as mabsense POMCP": f"{sum(same)}/{len(same)}",
                }
            )
    return rows
