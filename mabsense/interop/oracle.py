"""Scoring a decision against the optimum: Q*_T(b, a), V*_T(b) and the optimal set, certified.

For a belief b and T decisions of look-ahead, eq. (3) gives

    Q*_T(b, a) = R(b, a) + gamma sum_z p(z | b, a) V*_{T-1}(tau(b, a, z)),
    V*_T(b) = max_{a in A(x)} Q*_T(b, a),

and the regret of an action is V*_T(b) - Q*_T(b, a) >= 0 (nats): what choosing a at b
costs against the best T-step plan from b.  An episode's regret sums it over the beliefs
the agent actually visited (:func:`episode_regret`); it scores every decision where it
was made (the receding-horizon reading of the closed loop, fast/simulate/loop.py), not
the episode against one optimal policy for the whole mission.

What "certified" means here, by method:

* ``"exhaustive"``: ``mabsense.plan(Exhaustive(), ...)``, the full recursion of eq. (3)
  in float64, which gives Q* of every root action; it is the exact value up to float
  rounding (tests/test_fast_planners.py compares it with the exact reference, and
  tests/test_gym.py does so for the oracle), so the enclosure is the point: ``gap`` = 0.
* ``"anytime"``: where the full tree is too large, for every a in A(x) the anytime
  planner (gap 0) at each child tau(b, a, z) with T - 1 decisions left gives valid
  bounds L <= V*_{T-1} <= U (fast/search/anytime.py), so

      Q_lo(a) = R(b, a) + gamma sum_z p(z) L_z  <=  Q*_T(b, a)  <=  Q_hi(a) (the same with U_z),

  and max_a Q_lo <= V*_T(b) <= max_a Q_hi.  The score reports the lower ends (``value``
  = max_a Q_lo, ``q_values`` = Q_lo) and ``gap`` = max_a (Q_hi - Q_lo), so the true
  V*, Q* and regret are each within ``gap`` of the reported ones.  At T = 1 Q* = R.
* ``"auto"`` (default): exhaustive search when the full belief tree from b has at most
  ``exhaustive_nodes`` belief nodes (``reference.limits.belief_tree_size``), else anytime.

The optimal set is {a : Q_hi(a) >= value - tolerance} with ``tolerance`` = 1e-9 nats by
default, the agreement tolerance of the benchmarks (``AGREE_TOL`` of
fast/experiments/bench/certified.py: an action agrees when Q*(b, a) >= V* - 1e-9); with
``gap`` = 0 it is {a : Q*(a) >= V* - 1e-9}.  Near-ties closer than the tolerance count
as optimal, as float rounding cannot order them.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mabsense
from mabsense.core import check_horizon
from mabsense.interop.cells import observation_count
from mabsense.reference.limits import belief_tree_size

if TYPE_CHECKING:
    from mabsense.fast.model.belief import Belief
    from mabsense.fast.model.problem import FactoredProblem

__all__ = [
    "EXHAUSTIVE_NODES",
    "METHODS",
    "OPTIMAL_TOLERANCE",
    "Oracle",
    "Score",
    "episode_regret",
    "score",
]

#: An action is optimal when its Q* is at least V* minus this (nats; as the benchmarks judge).
OPTIMAL_TOLERANCE = 1e-9
#: ``"auto"`` uses exhaustive search up to this many belief nodes in the full tree
#: (6 x 6 grid at T = 6: about 1.4e6 nodes, some 10 ms per decision; README, Performance).
EXHAUSTIVE_NODES = 10**7
METHODS = ("auto", "exhaustive", "anytime")


@dataclass(frozen=True)
class Oracle:
    """Settings of the scoring oracle (module docstring).

    Attributes:
        horizon: T, the decisions of look-ahead of Q*_T and V*_T (an integer >= 1).
        method: ``"auto"`` (default), ``"exhaustive"`` or ``"anytime"``.
        tolerance: the optimal set's tolerance in nats, default 1e-9 (finite, >= 0).
        exhaustive_nodes: ``"auto"``'s limit on the full tree, default 1e7 belief nodes.
    """

    horizon: int
    method: str = "auto"
    tolerance: float = OPTIMAL_TOLERANCE
    exhaustive_nodes: int = EXHAUSTIVE_NODES

    def __post_init__(self) -> None:
        check_horizon(self.horizon)
        if self.method not in METHODS:
            raise ValueError(f"method: expected one of {list(METHODS)}, got {self.method!r}")
        t = self.tolerance
        if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t) or t < 0:
            raise ValueError(f"tolerance: expected a finite number >= 0, got {t!r}")
        n = self.exhaustive_nodes
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"exhaustive_nodes: expected an integer >= 1, got {n!r}")


@dataclass(frozen=True)
class Score:
    """The oracle's answer at one belief (nats; module docstring).

    Attributes:
        value: V*_T(b) (anytime: its certified lower end max_a Q_lo(a)).
        q_values: {a: Q*_T(b, a)} for every a in A(x) (anytime: Q_lo(a)).
        q_upper: {a: Q_hi(a)}, certified upper ends (exhaustive: equal to ``q_values``).
        optimal: the optimal set, sorted.
        gap: the widest enclosure max_a (Q_hi - Q_lo); 0 for exhaustive search.
        method: ``"exhaustive"`` or ``"anytime"``, the method that was used.
    """

    value: float
    q_values: dict[int, float]
    q_upper: dict[int, float]
    optimal: tuple[int, ...]
    gap: float
    method: str

    def regret(self, action: int) -> float:
        """V*_T(b) - Q*_T(b, action) >= 0; ValueError for an action not in A(x)."""
        if action not in self.q_values:
            raise ValueError(f"action {action!r} is not in A(x) = {tuple(self.q_values)}")
        return self.value - self.q_values[action]


def score(oracle: Oracle, problem: FactoredProblem, belief: Belief) -> Score:
    """Q*_T(b, a) of every a in A(x), V*_T(b) and the optimal set at ``belief``."""
    actions = problem.action_set(belief.x)
    method = oracle.method
    if method == "auto":
        z = observation_count(problem)
        nodes = belief_tree_size(
            belief.x, problem.action_set, z, oracle.horizon, cap=oracle.exhaustive_nodes
        )
        method = "exhaustive" if nodes <= oracle.exhaustive_nodes else "anytime"
    if method == "exhaustive":
        decision = mabsense.plan(mabsense.Exhaustive(), problem, belief, oracle.horizon)
        low = {a: float(decision.q_values[a]) for a in actions}
        high = dict(low)
    else:
        low, high = {}, {}
        for a in actions:
            low[a], high[a] = _q_enclosure(problem, belief, a, oracle.horizon)
    value = max(low.values())
    optimal = tuple(a for a in actions if high[a] >= value - oracle.tolerance)
    gap = max(high[a] - low[a] for a in actions)
    return Score(value, low, high, optimal, gap, method)


def _q_enclosure(
    problem: FactoredProblem, belief: Belief, action: int, horizon: int
) -> tuple[float, float]:
    """(Q_lo, Q_hi) of eq. (3) with anytime bounds at the children (module docstring)."""
    reward = mabsense.mutual_information(problem, belief, action)
    if horizon == 1:
        return reward, reward
    low = high = 0.0
    for _, eta, child in mabsense.successors(problem, belief, action):
        d = mabsense.plan(mabsense.Anytime(), problem, child, horizon - 1)
        low += eta * d.stats["lower"]
        high += eta * d.stats["upper"]
    return reward + problem.gamma * low, reward + problem.gamma * high


def episode_regret(steps: Iterable[float | Mapping[str, object]], gamma: float = 1.0) -> float:
    """sum_t gamma^t (V*_T(b_t) - Q*_T(b_t, a_t)) over an episode, in nats.

    ``steps`` holds per-step regrets, or the step ``info`` dicts of a ``mabsense.gym``
    environment made with ``oracle_horizon`` (their ``"oracle_regret"``).  ``gamma``
    (in [0, 1], default 1: the plain sum) discounts step t by gamma^t.  Raises
    ValueError for an info without ``"oracle_regret"`` or a gamma outside [0, 1].
    """
    if isinstance(gamma, bool) or not isinstance(gamma, int | float) or not 0 <= gamma <= 1:
        raise ValueError(f"gamma: expected a number in [0, 1], got {gamma!r}")
    total, weight = 0.0, 1.0
    for t, step in enumerate(steps):
        regret: object = step
        if isinstance(step, Mapping):
            if "oracle_regret" not in step:
                raise ValueError(
                    f"steps[{t}]: the info has no 'oracle_regret' (make the env with "
                    "oracle_horizon=T)"
                )
            regret = step["oracle_regret"]
        total += weight * float(regret)  # type: ignore[arg-type]
        weight *= gamma
    return total
