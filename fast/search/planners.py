"""Planning: one call, ``plan``, that returns any registered planner's Decision.

    decision = plan(RTBSS(bound="whittle-k"), problem, belief, horizon=6)
    decision.action, decision.value, decision.q_values, decision.belief_nodes, ...

The planners are the registry's (fast/search/registry.py, which also states the planner
protocol): the built-in :class:`Exhaustive`, :class:`RTBSS`, :class:`POMCP`,
:class:`Anytime` and :class:`Index` (fast/search/settings.py), :class:`Greedy` and
:class:`Random` (fast/search/baselines.py), and any plugin.  This module re-exports the
built-in settings, :class:`Decision` and the :class:`Planner` protocol.

Counts follow the convention of fast/search/exhaustive.py (belief nodes and action
nodes; the paper's Table I counts action nodes).  ``seconds`` is the wall time
of the search itself (the per-belief tables and the search; not the networkx
tree of ``tree=True``, for which exhaustive search and RTBSS run a second,
recording pass).
"""

from __future__ import annotations

import time

import numpy as np

from mabsense.core import check_horizon
from mabsense.fast.model.belief import Belief, check_belief, initial_belief
from mabsense.fast.model.problem import FactoredProblem
from mabsense.fast.search.baselines import Greedy, Random
from mabsense.fast.search.bounds import greedy_value, relaxed_greedy_value
from mabsense.fast.search.decision import Decision
from mabsense.fast.search.registry import Planner, entry_for, registered_planners
from mabsense.fast.search.settings import POMCP, RTBSS, Anytime, Exhaustive, Index
from mabsense.fast.search.whittle import whittle_bound, whittle_curve, whittle_point

__all__ = [
    "POMCP",
    "RTBSS",
    "Anytime",
    "Decision",
    "Exhaustive",
    "Greedy",
    "Index",
    "Planner",
    "Random",
    "plan",
    "warm_up",
]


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

    ``settings`` are a registered planner's (fast/search/registry.py); its ``search`` gets
    the checked inputs.  Returns a :class:`Decision` (values in nats; ``seconds`` is the
    search alone: call :func:`warm_up` first to keep numba's one-off compilation out of it).

    ``tree=True`` also returns the search tree as a networkx graph (fast/search/tree.py);
    it is meant for the trees RTBSS and POMCP build, or small exhaustive ones (the
    full exhaustive tree at T = 6 on the 6 x 6 grid has 1.4 million nodes).

    Raises ValueError for a horizon that is not an integer >= 1, a belief that
    does not fit the problem, settings no registered planner has, or a planner that
    draws (POMCP, Random) without ``rng``.
    """
    check_horizon(horizon)
    if not isinstance(problem, FactoredProblem):
        raise ValueError(f"problem: expected a FactoredProblem, got {type(problem).__name__}")
    belief = initial_belief(problem) if belief is None else belief
    check_belief(problem, belief)
    entry = entry_for(settings)
    if entry.needs_rng and not isinstance(rng, np.random.Generator):
        name = type(settings).__name__
        raise ValueError(f"{name} needs rng=np.random.Generator (randomness is explicit)")
    return settings.search(problem, belief, horizon, rng=rng, tree=bool(tree))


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


def warm_up(settings: Planner | None = None) -> float:
    """Compile (or load from numba's cache) the kernels of ``settings``; returns seconds.

    ``settings`` None warms every registered planner's variants (its entry's ``warm``) and
    the bound helpers (what ``reproduce`` uses).  A planner's kernels are those its search
    calls: they are compiled on a two-cell problem at T = 2 with the tree recorder and at
    T = 4 (the Whittle kernels of t >= 3), so a later search times the search alone.
    """
    start = time.perf_counter()
    problem = _tiny_problem()
    rng = np.random.default_rng(0)
    if settings is None:
        chosen = [s for entry in registered_planners() for s in entry.warm_settings(None)]
    else:
        chosen = list(entry_for(settings).warm_settings(settings))
    for s in chosen:
        plan(s, problem, None, 2, rng=rng, tree=True)
        plan(s, problem, None, 4, rng=rng)
    if settings is None:
        b = initial_belief(problem)
        greedy_value(problem, b, 2)
        relaxed_greedy_value(problem, b, 2)
        relaxed_greedy_value(problem, b, 2, 1)
        whittle_bound(problem, b, 2, "k")
        whittle_point(problem, b, 2, 0)
        whittle_curve(problem, b, 2)
    return time.perf_counter() - start
