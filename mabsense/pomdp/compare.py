"""pomdp-py's POUCT and POMCP on mabsense's models against mabsense's own POMCP.

    python -m mabsense.pomdp.compare [--case 1] [--horizon 4] [--sims 1000 10000]
                                     [--beliefs 20] [--seed 0] [--exploration 1.0]

On the paper's 6 x 6 instance of the case (``paper_instance(default_rng(seed), case)``,
as the registered Gymnasium ids), at ``beliefs`` random beliefs (x uniform over the
cells, P(Y_i = 1) ~ U[0, 1], from ``default_rng(seed + 1)``), every planner decides once
per belief with the same number of simulations and the same settings: T = ``horizon``
decisions, UCB1 constant c = ``exploration`` nats, uniform random rollouts, discount
gamma of the problem, and each planner its own generator ``default_rng([seed, n, i])`` at
belief i.  The planners:

* ``pomdp-py POUCT`` and ``pomdp-py POMCP``: ``pomdp_py.POUCT`` / ``pomdp_py.POMCP``
  with ``max_depth = T`` on the belief-MDP models of ``mabsense.pomdp.models`` (from one
  seed they build the same tree: POMCP is POUCT plus particles, and the belief is a
  point mass; so they differ in speed only);
* ``mabsense POMCP``: ``mabsense.plan(mabsense.POMCP(n, c), ...)``, UCT over the same
  belief MDP in numba (fast/search/pomcp.py).

Each row: simulations per second (n over the search's wall time: pomdp-py's
``last_planning_time``, mabsense's ``Decision.seconds``; median over the beliefs), how
often the chosen action is optimal by exhaustive search (Q*(b, a) >= V* - 1e-9, the
benchmarks' tolerance), the mean loss V* - Q*(b, a) in nats, and how often the pomdp-py
planner chose the same action as mabsense's POMCP.  Both UCB rules are UCB1 (pomdp-py:
c sqrt(ln(N + 1) / n); mabsense: c sqrt(ln N / n)); pomdp-py keeps values in float32.
The numba kernels are compiled before timing.  The comparison itself is a benchmark
kind, ``mabsense bench --fast pomdp`` (fast/experiments/bench/pomdp.py ``bench``, the
rows); this module holds :func:`decide` and the command line.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pomdp_py
from tabulate import tabulate

from mabsense.fast.model.belief import Belief
from mabsense.fast.model.problem import FactoredProblem
from mabsense.options import EXIT_BAD_INPUT, Parser, UsageError, one_line, positive_int, seed
from mabsense.pomdp.models import make_agent, root_values
from mabsense.reference.paper import CASES

__all__ = ["PLANNERS", "PomdpDecision", "decide", "main"]

#: The pomdp-py planners :func:`decide` runs.
PLANNERS = ("pouct", "pomcp")

Row = dict[str, object]


@dataclass(frozen=True)
class PomdpDecision:
    """One root decision of a pomdp-py planner on mabsense's models (values in nats).

    Attributes:
        action: the recommended cell (the root action of largest mean return).
        q_values: {cell: mean return} of the root actions (float32 in pomdp-py).
        visits: {cell: visits} of the root actions.
        seconds: the planner's own planning time (``last_planning_time``).
        simulations: the simulations it ran (``last_num_sims``).
    """

    action: int
    q_values: dict[int, float]
    visits: dict[int, int]
    seconds: float
    simulations: int


def decide(
    problem: FactoredProblem,
    belief: Belief,
    horizon: int,
    simulations: int,
    rng: np.random.Generator,
    *,
    exploration: float = 1.0,
    rollout: str = "random",
    planner: str = "pouct",
) -> PomdpDecision:
    """pomdp-py's POUCT (or POMCP) with ``simulations`` simulations at ``belief``."""
    if planner not in PLANNERS:
        raise ValueError(f"planner: expected one of {list(PLANNERS)}, got {planner!r}")
    if isinstance(simulations, bool) or not isinstance(simulations, int) or simulations < 1:
        raise ValueError(f"simulations: expected an integer >= 1, got {simulations!r}")
    agent = make_agent(problem, horizon, rng, belief=belief, rollout=rollout)
    kind = pomdp_py.POUCT if planner == "pouct" else pomdp_py.POMCP
    search = kind(
        max_depth=horizon,
        num_sims=simulations,
        discount_factor=problem.gamma,
        exploration_const=exploration,
        rollout_policy=agent.policy_model,
    )
    action = search.plan(agent)
    stats = root_values(agent)
    return PomdpDecision(
        action=action.cell,
        q_values={a: q for a, (_, q) in stats.items()},
        visits={a: n for a, (n, _) in stats.items()},
        seconds=float(search.last_planning_time),
        simulations=int(search.last_num_sims),
    )


def _exploration(text: str) -> float:
    """An argparse type: a finite number >= 0 (nats)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return value


def main(argv: Sequence[str] | None = None) -> int:
    """Print the comparison table; returns the exit code (2 and one line for a bad option)."""
    parser = Parser(
        prog="python -m mabsense.pomdp.compare",
        description="pomdp-py's POUCT/POMCP on mabsense's models against mabsense's POMCP.",
    )
    parser.add_argument("--case", choices=sorted(CASES), default="1", help="paper case (1)")
    parser.add_argument("--horizon", type=positive_int, default=4, help="decisions T (4)")
    parser.add_argument(
        "--sims", type=positive_int, nargs="+", default=[1000, 10_000], help="budgets"
    )
    parser.add_argument("--beliefs", type=positive_int, default=20, help="random beliefs (20)")
    parser.add_argument("--seed", type=seed, default=0, help="instance and beliefs (0)")
    parser.add_argument("--exploration", type=_exploration, default=1.0, help="UCB1 c in nats (1)")
    try:
        args = parser.parse_args(argv)
    except UsageError as error:
        print(f"{parser.prog}: {one_line(str(error))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    from mabsense.fast.experiments.bench.pomdp import bench

    start = time.perf_counter()
    rows = bench(
        args.seed,
        case=args.case,
        horizon=args.horizon,
        budgets=args.sims,
        beliefs=args.beliefs,
        exploration=args.exploration,
    )
    print(tabulate(rows, headers="keys", floatfmt=".4g"))
    print(f"total {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
