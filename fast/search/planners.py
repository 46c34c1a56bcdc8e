"""Planners: frozen settings dataclasses and one call, ``plan``, that returns a Decision.

    decision = plan(RTBSS(bound="whittle-k"), problem, belief, horizon=6)
    decision.action, decision.value, decision.q_values, decision.belief_nodes, ...

* :class:`Exhaustive` — eq. (3) over the full belief tree (fast/search/exhaustive.py).
* :class:`RTBSS` — branch and bound with V^{pi_G} and a relaxed greedy bound, a
  valid Lagrangian bound or the valid occupancy bound (fast/search/rtbss.py,
  fast/search/bounds.py, fast/search/whittle.py, fast/search/occupancy.py).
* :class:`POMCP` — UCT over the belief MDP with the exact reward (fast/search/pomcp.py).
* :class:`Anytime` — best-first search with L <= V* <= U and a gap (fast/search/anytime.py).
* :class:`Index` — the Lagrangian index policy with a certified gap (fast/search/index.py).

Counts follow the convention of fast/search/exhaustive.py (belief nodes and action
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

from mabsense.fast.model.belief import Belief, check_belief, initial_belief
from mabsense.fast.model.problem import FactoredProblem
from mabsense.fast.search import exhaustive, pomcp, rtbss
from mabsense.fast.search.anytime import Anytime
from mabsense.fast.search.bounds import bound_code, greedy_value, relaxed_greedy_value
from mabsense.fast.search.index import Index
from mabsense.fast.search.tree import record_graph
from mabsense.fast.search.whittle import whittle_bound, whittle_curve, whittle_point
from mabsense.reference.value_iteration import check_horizon

__all__ = [
    "PLANNER_TYPES",
    "POMCP",
    "RTBSS",
    "Anytime",
    "Decision",
    "Exhaustive",
    "Index",
    "Planner",
    "plan",
    "warm_up",
]

LOWER_BOUNDS = ("greedy", "none")
ROLLOUTS = ("random", "greedy")


@dataclass(frozen=True)
class Exhaustive:
    """Exhaustive search of eq. (3) to depth T (fast/search/exhaustive.py): V* exactly
    up to float64 rounding, and an optimal action (ties to the lowest cell).  No settings;
    its cost is the full belief tree, about (2 |A(x)|)^T nodes."""

    def _search(
        self, problem: FactoredProblem, belief: Belief, horizon: int, rng: object, tree: bool
    ) -> Decision:
        return _plan_tree_search(problem, belief, horizon, tree, None)


@dataclass(frozen=True)
class RTBSS:
    """RTBSS branch and bound (Ross et al. 2008, Algorithm 3.2; fast/search/rtbss.py).

    Attributes:
        bound: the upper bound U, default ``"whittle-k"`` (valid): ``"none"`` (+inf, then RTBSS is
            exhaustive search), ``"pu"`` (V_u^{pi_G}, all cells sensable),
            ``"pk"`` (V_k^{pi_G}, k = h - 1: the cells within distance h of x; the
            paper's greedy bounds, not valid in general), ``"whittle"`` or
            ``"whittle-k"`` (the Lagrangian bound of reference/whittle.py, plain or
            k-step: valid, so RTBSS returns V* and an optimal action; fast/search/whittle.py),
            ``"occupancy"`` (the dual of the per-cell occupancy LP of issue 12: valid and
            the tightest, but its solve costs more than exhaustive search at T = 6 on
            the 6 x 6 grid; fast/search/occupancy.py).
        lower: the lower bound L, default ``"greedy"`` (V^{pi_G}, with the greedy
            action as the incumbent) or ``"none"`` (-inf).
    """

    bound: str = "whittle-k"
    lower: str = "greedy"

    def __post_init__(self) -> None:
        bound_code(self.bound)
        if self.lower not in LOWER_BOUNDS:
            raise ValueError(f"lower: expected one of {list(LOWER_BOUNDS)}, got {self.lower!r}")

    def _search(
        self, problem: FactoredProblem, belief: Belief, horizon: int, rng: object, tree: bool
    ) -> Decision:
        return _plan_tree_search(problem, belief, horizon, tree, self)


@dataclass(frozen=True)
class POMCP:
    """UCT over the belief MDP with the exact factored belief (fast/search/pomcp.py).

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

    def _search(
        self,
        problem: FactoredProblem,
        belief: Belief,
        horizon: int,
        rng: np.random.Generator | None,
        tree: bool,
    ) -> Decision:
        if not isinstance(rng, np.random.Generator):
            raise ValueError("POMCP needs rng=np.random.Generator (randomness is explicit)")
        return _plan_pomcp(self, problem, belief, horizon, rng, tree)


Planner = Exhaustive | RTBSS | POMCP | Anytime | Index
#: The settings classes :func:`plan` accepts; each has a ``_search`` method.
PLANNER_TYPES: tuple[type, ...] = (Exhaustive, RTBSS, POMCP, Anytime, Index)


@dataclass(frozen=True)
class Decision:
    """A planner's answer at one belief.  Values are in nats.

    Attributes:
        action: the chosen action (a cell of A(x)).
        value: its value in the search (exhaustive: V*; RTBSS: L_T(b); POMCP: the
            mean return of the recommended action).
        q_values: {a: Q} of the root actions the search evaluated (RTBSS: expanded
            actions, and the greedy incumbent with its value V^{pi_G} when it was
            returned without being expanded; POMCP: mean returns of visited actions).
        belief_nodes: belief nodes of the search (fast/search/exhaustive.py convention).
        action_nodes: action nodes evaluated.
        seconds: wall time of the search.
        tree: the search tree (``plan(..., tree=True)``), else None.
        stats: planner-specific figures (RTBSS: ``upper_bounds``, ``root_bound``,
            ``lower_bound``, ``pruned_actions``, ``pruned_nodes``, and with the occupancy
            bound ``occupancy``, fast/search/rtbss.py ``search``; POMCP: ``simulations``,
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

    Returns a :class:`Decision` (values in nats; ``seconds`` is the search alone: call
    :func:`warm_up` first to keep numba's one-off compilation out of it).

    ``tree=True`` also returns the search tree as a networkx graph (fast/search/tree.py);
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
    search = getattr(settings, "_search", None)
    if not isinstance(settings, PLANNER_TYPES) or search is None:
        names = ", ".join(cls.__name__ for cls in PLANNER_TYPES)
        raise ValueError(f"settings: expected one of {names}, got {settings!r}")
    return search(problem, belief, horizon, rng, tree)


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


def _tiny_problem() -> FactoredProblem:
    """Two cells in Case 2 shape: every kernel's argument types, at no cost."""
    return FactoredProblem(
        prior=[0.3, 0.6],
        sensed=[[0.1, 0.9], [0.2, 0.8]],
        rest=[[0.1, 0.9], [0.0, 1.0]],
        q_minus=0.05,
        q_plus=0.05,
        gamma=0.95,
        actions=[[0, 1], [0, 1]],
        x0=0,
    )


def _every_planner() -> tuple[Planner, ...]:
    bounds = ("none", "pu", "pk", "whittle", "whittle-k", "occupancy")
    tree_search = tuple(RTBSS(b) for b in bounds)
    return (
        Exhaustive(),
        *tree_search,
        RTBSS("pk", "none"),
        POMCP(8),
        POMCP(8, rollout="greedy"),
        Anytime(),
        Anytime(policy="index"),
        Index(),
    )


def warm_up(settings: Planner | None = None) -> float:
    """Compile (or load from numba's cache) the kernels of ``settings``; returns seconds.

    ``settings`` None warms every planner and the bound helpers (what ``reproduce``
    uses).  A planner's kernels are those its search calls: they are compiled on
    a two-cell problem at T = 2 with the tree recorder and at T = 4 (the Whittle
    kernels of t >= 3), so a later search times the search alone.
    """
    start = time.perf_counter()
    problem = _tiny_problem()
    rng = np.random.default_rng(0)
    for s in _every_planner() if settings is None else (settings,):
        plan(s, problem, None, 2, rng=rng, tree=True)
        plan(s, problem, None, 4, rng=rng)
        for extra in getattr(s, "_warm_extra", ()):  # kernels the small problem misses
            plan(extra, problem, None, 4, rng=rng)
    if settings is None:
        b = initial_belief(problem)
        greedy_value(problem, b, 2)
        relaxed_greedy_value(problem, b, 2)
        relaxed_greedy_value(problem, b, 2, 1)
        whittle_bound(problem, b, 2, "k")
        whittle_point(problem, b, 2, 0)
        whittle_curve(problem, b, 2)
    return time.perf_counter() - start
