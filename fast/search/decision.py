"""Decision: what every planner returns at one belief (the planner protocol's answer).

This module imports nothing of the package: the planners (fast/search/exhaustive.py,
rtbss.py, pomcp.py, anytime.py, index.py, baselines.py and any registered plugin, module
``registry``) build their answer here, and ``plan`` returns it, with no import cycle.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import networkx as nx

__all__ = ["Decision"]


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
            ``lower_bound``, ``pruned_actions``, ``pruned_nodes``, fast/search/rtbss.py
            ``search``; POMCP: ``simulations``,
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
