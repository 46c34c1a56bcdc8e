"""The two baseline policies of the closed loop, and one call that asks any planner.

* :class:`Greedy` — pi_G(b) = argmax_{a in A(x)} R(b, a) (Section IV), ties to the
  lowest cell, exactly ``fast.search.bounds.greedy_action``.
* :class:`Random` — a uniformly random a in A(x), drawn from the planner's stream.

Both are frozen settings with the ``_search(problem, belief, horizon, rng, tree)``
method of the planner settings in fast/search/planners.py, so adding them to that
module's ``PLANNER_TYPES`` would make ``plan`` accept them unchanged.  Until then
:func:`decide` routes them here and every other settings object to ``plan``:
whatever ``plan`` accepts (exhaustive, RTBSS with any bound, POMCP, and any planner
added to it later) the simulator accepts with no change here.

Both ignore the horizon (pi_G looks one decision ahead, the random policy none).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, fields, is_dataclass
from typing import TYPE_CHECKING

import numpy as np

from mabsense.fast.search.planners import Decision

if TYPE_CHECKING:
    from mabsense.fast.model.belief import Belief
    from mabsense.fast.model.problem import FactoredProblem

__all__ = ["BASELINE_TYPES", "Greedy", "Random", "check_settings", "decide", "planner_label"]


@dataclass(frozen=True)
class Greedy:
    """The greedy policy pi_G (Section IV; fast/search/bounds.py ``greedy_action``).  No settings.

    Its Decision: ``value`` = R(b, a_G) in nats, ``q_values`` = {a_G: R(b, a_G)},
    1 belief node and |A(x)| action nodes (the one-step rewards it compares).
    """

    def _search(
        self, problem: FactoredProblem, belief: Belief, horizon: int, rng: object, tree: bool
    ) -> Decision:
        from mabsense.fast.model.information import mutual_information
        from mabsense.fast.search.bounds import greedy_action

        start = time.perf_counter()
        action = greedy_action(problem, belief)
        seconds = time.perf_counter() - start
        value = mutual_information(problem, belief, action)
        return Decision(
            action=action,
            value=value,
            q_values={action: value},
            belief_nodes=1,
            action_nodes=len(problem.action_set(belief.x)),
            seconds=seconds,
        )


@dataclass(frozen=True)
class Random:
    """A uniformly random action of A(x), one ``rng.integers`` draw per decision.  No settings.

    Its Decision: ``value`` NaN and ``q_values`` {} (nothing is evaluated), 1 belief
    node, 0 action nodes.  Raises ValueError without ``rng``.
    """

    def _search(
        self,
        problem: FactoredProblem,
        belief: Belief,
        horizon: int,
        rng: np.random.Generator | None,
        tree: bool,
    ) -> Decision:
        if not isinstance(rng, np.random.Generator):
            raise ValueError("Random needs rng=np.random.Generator (randomness is explicit)")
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
        )


#: The baselines :func:`decide` answers itself (``plan`` does not know them yet).
BASELINE_TYPES: tuple[type, ...] = (Greedy, Random)


def check_settings(settings: object) -> None:
    """Raise ValueError unless ``settings`` is a baseline or settings ``plan`` accepts."""
    from mabsense.fast.search.planners import PLANNER_TYPES

    if not isinstance(settings, BASELINE_TYPES + tuple(PLANNER_TYPES)):
        names = ", ".join(c.__name__ for c in (*PLANNER_TYPES, *BASELINE_TYPES))
        raise ValueError(f"settings: expected one of {names}, got {settings!r}")


def decide(
    settings: object,
    problem: FactoredProblem,
    belief: Belief,
    horizon: int,
    rng: np.random.Generator,
) -> Decision:
    """The decision of ``settings`` at ``belief`` with ``horizon`` decisions of look-ahead.

    Baselines answer here; every other settings object goes to
    ``fast.search.planners.plan`` (which raises ValueError for settings it does not know).
    """
    if isinstance(settings, BASELINE_TYPES):
        return settings._search(problem, belief, horizon, rng, False)
    from mabsense.fast.search.planners import plan

    return plan(settings, problem, belief, horizon, rng=rng)


def planner_label(settings: object) -> str:
    """A short stable name of frozen settings: the class name in lower case, then the
    first field's value and every later field that differs from its default as
    ``name=value``, joined by ``-``.

    ``RTBSS()`` -> ``rtbss-whittle-k``, ``RTBSS("pk", "none")`` -> ``rtbss-pk-lower=none``,
    ``POMCP(1000)`` -> ``pomcp-1000``, ``Greedy()`` -> ``greedy``.  The stores key
    episodes by it (module ``episodes``).
    """
    if not is_dataclass(settings):
        return repr(settings)
    parts = [type(settings).__name__.lower()]
    for i, f in enumerate(fields(settings)):
        value = getattr(settings, f.name)
        if i == 0:
            parts.append(str(value))
        elif value != f.default:
            parts.append(f"{f.name}={value}")
    return "-".join(parts)
