"""The two baseline policies: pi_G and the random policy, registered as planners.

* :class:`Greedy` — pi_G(b) = argmax_{a in A(x)} R(b, a) (Section IV), ties to the
  lowest cell, exactly ``fast.search.bounds.greedy_action``.
* :class:`Random` — a uniformly random a in A(x), drawn from the planner's stream.

Both are frozen settings with the planner protocol's ``search`` (fast/search/registry.py),
registered by :data:`ENTRIES` like the search planners of fast/search/settings.py, so
``plan``, the closed loop and both command lines take them.  Both ignore the horizon (pi_G
looks one decision ahead, the random policy none): their entries say ``lookahead=False``,
and the closed-loop reports show them by their bare names.  Like fast/search/settings.py,
this module imports no numba: pi_G's kernels load on its first decision.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

from mabsense.fast.search.decision import Decision
from mabsense.fast.search.registry import PlannerEntry

if TYPE_CHECKING:
    import networkx as nx
    import numpy as np

    from mabsense.fast.model.belief import Belief
    from mabsense.fast.model.problem import FactoredProblem

__all__ = ["ENTRIES", "Greedy", "Random"]


@dataclass(frozen=True)
class Greedy:
    """The greedy policy pi_G (Section IV; fast/search/bounds.py ``greedy_action``).  No settings.

    Its Decision: ``value`` = R(b, a_G) in nats, ``q_values`` = {a_G: R(b, a_G)},
    1 belief node and |A(x)| action nodes (the one-step rewards it compares), and with
    ``tree`` that one-step tree (fast/search/tree.py attributes; each action's ``value``
    is R(b, a)).
    """

    def search(
        self,
        problem: FactoredProblem,
        belief: Belief,
        horizon: int,
        *,
        rng: np.random.Generator | None,
        tree: bool,
    ) -> Decision:
        """The planner protocol (fast/search/registry.py)."""
        from mabsense.fast.model.information import mutual_information
        from mabsense.fast.search.bounds import greedy_action

        start = time.perf_counter()
        action = greedy_action(problem, belief)
        seconds = time.perf_counter() - start
        value = mutual_information(problem, belief, action)
        actions = problem.action_set(belief.x)
        graph = None
        if tree:
            graph = _one_step(belief, {a: mutual_information(problem, belief, a) for a in actions})
        return Decision(
            action=action,
            value=value,
            q_values={action: value},
            belief_nodes=1,
            action_nodes=len(actions),
            seconds=seconds,
            tree=graph,
        )


@dataclass(frozen=True)
class Random:
    """A uniformly random action of A(x), one ``rng.integers`` draw per decision.  No settings.

    Its Decision: ``value`` NaN and ``q_values`` {} (nothing is evaluated), 1 belief
    node, 0 action nodes (with ``tree``, the root alone).  ``plan`` refuses it without
    ``rng`` (its entry needs one).
    """

    def search(
        self,
        problem: FactoredProblem,
        belief: Belief,
        horizon: int,
        *,
        rng: np.random.Generator | None,
        tree: bool,
    ) -> Decision:
        """The planner protocol (fast/search/registry.py); ``rng`` is required."""
        if rng is None:
            raise ValueError("rng: the random policy needs an np.random.Generator")
        start = time.perf_counter()
        actions = problem.action_set(belief.x)
        action = actions[int(rng.integers(len(actions)))]
        return Decision(
            action=action,
            value=float("nan"),
            q_values={},
            belief_nodes=1,
            action_nodes=0,
            seconds=time.perf_counter() - start,
            tree=_one_step(belief, {}) if tree else None,
        )


def _one_step(belief: Belief, rewards: dict[int, float]) -> nx.DiGraph:
    """The root belief node and an action node per scored action (R(b, a) as its value)."""
    import networkx as nx

    g = nx.DiGraph()
    g.add_node(0, kind="belief", depth=0, x=belief.x)
    for i, (a, r) in enumerate(rewards.items(), start=1):
        g.add_node(i, kind="action", depth=0, action=a, pruned=False, value=r)
        g.add_edge(0, i)
    return g


#: The baselines, after the search planners in the command line and the reports.
ENTRIES = (
    PlannerEntry("greedy", Greedy, "pi_G: the cell of largest one-step reward", lookahead=False),
    PlannerEntry(
        "random", Random, "a uniformly random cell of A(x)", needs_rng=True, lookahead=False
    ),
)
