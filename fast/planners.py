"""Planners: frozen settings dataclasses and one call, ``plan``, that returns a Decision.

    decision = plan(RTBSS(bound="whittle-k"), problem, belief, horizon=6)
    decision.action, decision.value, decision.q_values, decision.belief_nodes, ...

* :class:`Exhaustive` — eq. (3) over the full belief tree (fast/exhaustive.py).
* :class:`RTBSS` — branch and bound with V^{pi_G} and a relaxed greedy bound or a
  valid Lagrangian bound (fast/rtbss.py, fast/bounds.py, fast/whittle.py).
* :class:`POMCP` — UCT over the belief MDP with the exact reward (fast/pomcp.py).

Counts follow the convention of fast/exhaustive.py (belief nodes and action
nodes; the paper's Table I counts action nodes).  ``seconds`` is the wall time
of the search itself (the per-belief tables and the search; not the networkx
tree of ``tree=True``, for which exhaustive search and RTBSS run a second,
recording pass).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import networkx as nx
import numpy as np

from fast import exhaustive, pomcp, rtbss
from fast.belief import Belief, check_belief, initial_belief
from fast.bounds import bound_code, greedy_value, relaxed_greedy_value
from fast.problem import FactoredProblem
from fast.tree import record_graph
from fast.whittle import whittle_bound, whittle_curve, whittle_point
from reference.value_iteration import check_horizon

__all__ = ["POMCP", "RTBSS", "Decision", "Exhaustive", "Planner", "plan", "warm_up"]

LOWER_BOUNDS = ("greedy", "none")
ROLLOUTS = ("random", "greedy")


@dataclass(frozen=True)
class Exhaustive:
    """Exhaustive search of eq. (3) to depth T.  No settings."""


@dataclass(frozen=True)
class RTBSS:
    """RTBSS branch and bound (Ross et al. 2008, Algorithm 3.2; fast/rtbss.py).

    Attributes:
        bound: the upper bound U, default ``"whittle-k"`` (valid): ``"none"`` (+inf, then RTBSS is
            exhaustive search), ``"pu"`` (V_u^{pi_G}, all cells sensable),
            ``"pk"`` (V_k^{pi_G}, k = h - 1: the cells within distance h of x; the
            paper's greedy bounds, not valid in general), ``"whittle"`` or
            ``"whittle-k"`` (the Lagrangian bound of reference/whittle.py, plain or
            k-step: valid, so RTBSS returns V* and an optimal action; fast/whittle.py).
        lower: the lower bound L, default ``"greedy"`` (V^{pi_G}, with the greedy
            action as the incumbent) or ``"none"`` (-inf).
    """

    bound: str = "whittle-k"
    lower: str = "greedy"

    def __post_init__(self) -> None:
        bound_code(self.bound)
        if self.lower not in LOWER_BOUNDS:
            raise ValueError(f"lower: expected one of {list(LOWER_BOUNDS)}, got {self.lower!r}")


@dataclass(frozen=True)
class POMCP:
    """UCT over the belief MDP with the exact factored belief (fast/pomcp.py).

    Attributes:
        simulations: simulations from the root, default 1000 (>= 1; the tree
            takes about 48 (D + 1) bytes per simulation, D = max |A(x)|).
        exploration: the UCB1 constant c in nats, default 1.0 (>= 0; the return
            over T steps is at most ln 2 (1 - gamma^T) / (1 - gamma)).
        rollout: the rollout policy, default ``"random"`` (uniform over A(x)) or
            ``"greedy"`` (pi_G).
    """

    simulations: int = 1000
    exploration: float = 1.0
    rollout: str = "random"

    def __post_init__(self) -> None:
        n = self.simulations
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"simulations: expected an integer >= 1, got {n!r}")
        c = self.exploration
        if isinstance(c, bool) or not isinstance(c, int | float) or not math.isfinite(c) or c < 0:
            raise ValueError(f"exploration: expected a finite number >= 0, got {c!r}")
        if self.rollout not in ROLLOUTS:
            raise ValueError(f"rollout: expected one of {list(ROLLOUTS)}, got {self.rollout!r}")


Planner = Exhaustive | RTBSS | POMCP


@dataclass(frozen=True)
class Decision:
    """A planner's answer at one belief.

    Attributes:
        action: the chosen action (a cell of A(x)).
        value: its value in the search (exhaustive: V*; RTBSS: L_T(b); POMCP: the
            mean return of the recommended action).
        q_values: {a: Q} of the root actions the search evaluated (RTBSS: expanded
            actions, and the greedy incumbent with its value V^{pi_G} when it was
            returned without being expanded; POMCP: mean returns of visited actions).
        belief_nodes: belief nodes of the search (fast/exhaustive.py convention).
        action_nodes: action nodes evaluated.
        seconds: wall time of the search.
        tree: the search tree (``plan(..., tree=True)``), else None.
        stats: planner-specific figures (RTBSS: ``upper_bounds``, ``root_bound``,
            ``lower_bound``, ``pruned_actions``, ``pruned_nodes``; POMCP: ``simulations``,
            ``simulations_per_second``, ``visits``).
    """

    action: int
    value: float
    q_values: dict[int, float]
    belief_nodes: int
    action_nodes: int
    seconds: float
    tree: nx.DiGraph | None = None
    stats: dict = field(default_factory=dict)


def plan(
    settings: Planner,
    problem: FactoredProblem,
    belief: Belief | None,
    horizon: int,
    *,
    rng: np.random.Generator | None = None,
    tree: bool = False,
) -> Decision:
    """Choose an action at ``belief`` (None: b_0) for ``horizon`` decisions (eq. 3).

    ``tree=True`` also returns the search tree as a networkx graph (fast/tree.py);
    it is meant for the trees RTBSS and POMCP build, or small exhaustive ones (the
    full exhaustive tree at T = 6 on the 6 x 6 grid has 1.4 million nodes).

    Raises ValueError for a horizon that is not an integer >= 1, a belief that
    does not fit the problem, unknown settings, or POMCP without ``rng``.
    """
    check_horizon(horizon)
    if not isinstance(problem, FactoredProblem):
        raise ValueError(f"problem: expected a FactoredProblem, got {type(problem).__name__}")
    belief = initial_belief(problem) if belief is None else belief
    check_belief(problem, belief)
    if isinstance(settings, Exhaustive):
        return _plan_tree_search(problem, belief, horizon, tree, None)
    if isinstance(settings, RTBSS):
        return _plan_tree_search(problem, belief, horizon, tree, settings)
    if isinstance(settings, POMCP):
        if not isinstance(rng, np.random.Generator):
            raise ValueError("POMCP needs rng=np.random.Generator (randomness is explicit)")
        return _plan_pomcp(settings, problem, belief, horizon, rng, tree)
    raise ValueError(f"settings: expected Exhaustive, RTBSS or POMCP, got {settings!r}")


def _plan_tree_search(
    problem: FactoredProblem, belief: Belief, horizon: int, tree: bool, settings: RTBSS | None
) -> Decision:
    if settings is None:
        result, stats = exhaustive.search(problem, belief, horizon, record=tree), {}
    else:
        code, lower = bound_code(settings.bound), settings.lower == "greedy"
        result, stats = rtbss.search(problem, belief, horizon, code, lower, record=tree)
    return Decision(
        action=result.action,
        value=result.value,
        q_values=result.q_values,
        belief_nodes=result.belief_nodes,
        action_nodes=result.action_nodes,
        seconds=result.seconds,
        tree=record_graph(result.trace) if tree else None,
        stats=stats,
    )


def _plan_pomcp(
    settings: POMCP,
    problem: FactoredProblem,
    belief: Belief,
    horizon: int,
    rng: np.random.Generator,
    tree: bool,
) -> Decision:
    start = time.perf_counter()
    searched = pomcp.search(
        problem,
        belief,
        horizon,
        settings.simulations,
        float(settings.exploration),
        settings.rollout == "greedy",
        rng,
    )
    seconds = time.perf_counter() - start
    stats = pomcp.root_statistics(searched, problem.action_set(belief.x))
    action = pomcp.recommend(stats)
    return Decision(
        action=action,
        value=stats[action][1],
        q_values={a: q for a, (_, q) in stats.items()},
        belief_nodes=int(searched.size[0]),
        action_nodes=pomcp.action_nodes(searched),
        seconds=seconds,
        tree=pomcp.tree_graph(searched, problem) if tree else None,
        stats={
            "simulations": settings.simulations,
            "simulations_per_second": settings.simulations / seconds,
            "visits": {a: n for a, (n, _) in stats.items()},
        },
    )


def warm_up() -> float:
    """Compile (or load from numba's cache) every kernel on a tiny problem; returns seconds."""
    start = time.perf_counter()
    problem = FactoredProblem(
        prior=[0.3, 0.6],
        sensed=[[0.1, 0.9], [0.2, 0.8]],
        rest=[[0.1, 0.9], [0.0, 1.0]],
        q_minus=0.05,
        q_plus=0.05,
        gamma=0.95,
        actions=[[0, 1], [0, 1]],
        x0=0,
    )
    rng = np.random.default_rng(0)
    every = (Exhaustive(), RTBSS("none"), RTBSS("pu"), RTBSS("pk", "none"), POMCP(8))
    for settings in (*every, RTBSS("whittle"), RTBSS("whittle-k")):
        plan(settings, problem, None, 2, rng=rng, tree=True)
        plan(settings, problem, None, 4, rng=rng)  # the Whittle kernels of t >= 3
    plan(POMCP(8, rollout="greedy"), problem, None, 2, rng=rng)
    b = initial_belief(problem)
    greedy_value(problem, b, 2)
    relaxed_greedy_value(problem, b, 2)
    relaxed_greedy_value(problem, b, 2, 1)
    whittle_bound(problem, b, 2, "k")
    whittle_point(problem, b, 2, 0)
    whittle_curve(problem, b, 2)
    return time.perf_counter() - start
