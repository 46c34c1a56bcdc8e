"""Exact finite-horizon value iteration (eq. 3) by belief-tree recursion.

    Q_t(b, a) = R(b, a) + gamma * sum_z p(z | a, b) V*_{t-1}(tau(b, a, z)),
    V*_t(b)   = max_{a in A_b} Q_t(b, a),          V*_0 = 0,

so Q_1(b, a) = R(b, a).  Every max is a certified comparison of exact
information numbers, and the optimal action set is exact (ties included).

The greedy policy pi_G(b) = argmax_{a in A_b} R(b, a) (Section IV) breaks
exact ties in favour of the action that comes first in
``problem.action_order``; V^{pi_G}_t is its value (the same recursion with
the max replaced by pi_G's action).  All of this works for any MOMDP,
including a relaxation (module ``relaxations``).

Values are memoised per (belief, remaining horizon), so a belief reached by
several histories (in a relaxation, sensing i then j or j then i) is solved
once.  ``ValueIteration.belief_nodes`` counts the distinct belief nodes.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from dataclasses import dataclass
from fractions import Fraction

from mabsense.core import check_horizon
from mabsense.reference.belief import Belief, initial_belief, successors
from mabsense.reference.exact import ZERO, InfoNumber, compare, max_with_ties
from mabsense.reference.information import mutual_information
from mabsense.reference.model import MOMDP

__all__ = ["Solution", "ValueIteration", "solve"]


@dataclass(frozen=True)
class Solution:
    """The exact solution of eq. (3) at one belief for t remaining decisions."""

    horizon: int
    value: InfoNumber
    q_values: dict[Hashable, InfoNumber]
    optimal_actions: tuple[Hashable, ...]
    greedy_action: Hashable
    greedy_value: InfoNumber


class ValueIteration:
    """Memoised exact recursion of eq. (3) on one problem.

    One instance may serve many calls on the same problem: rewards, successor
    beliefs and values are cached, which is what makes the six values of
    ``relaxations.bounds`` cheap to compute together.
    """

    def __init__(
        self,
        problem: MOMDP,
        rewards: dict[tuple[tuple[Fraction, ...], Hashable], InfoNumber] | None = None,
        children: dict[tuple[Belief, Hashable], list[tuple[Fraction, Belief]]] | None = None,
    ) -> None:
        """``rewards`` and ``children`` may be caches shared with another instance.

        R(b, a) depends on p(y) and a only, so any problems with the same Y
        model may share ``rewards``; ``children`` may be shared by problems
        with the same Y model and the same internal dynamics (P_u and P_k).
        """
        self.problem = problem
        self._reward = {} if rewards is None else rewards
        self._local_reward: dict[tuple[Belief, Hashable], InfoNumber] = {}
        self._children = {} if children is None else children
        self._value: dict[tuple[Belief, int], tuple[InfoNumber, tuple[Hashable, ...]]] = {}
        self._greedy_value: dict[tuple[Belief, int], InfoNumber] = {}

    @property
    def belief_nodes(self) -> int:
        """Distinct (belief, remaining horizon) pairs solved so far."""
        return len(self._value)

    def reward(self, belief: Belief, action: Hashable) -> InfoNumber:
        """R(b, a), eq. (2)."""
        key = (belief, action)
        r = self._local_reward.get(key)
        if r is None:
            shared = (belief.p, action)
            r = self._reward.get(shared)
            if r is None:
                r = self._reward[shared] = mutual_information(self.problem, belief, action)
            self._local_reward[key] = r
        return r

    def children(self, belief: Belief, action: Hashable) -> list[tuple[Fraction, Belief]]:
        """(p(z | a, b), tau(b, a, z)) for each observation of positive probability."""
        key = (belief, action)
        if key not in self._children:
            self._children[key] = [
                (eta, child) for _, eta, child in successors(self.problem, belief, action)
            ]
        return self._children[key]

    def _backup(
        self, belief: Belief, action: Hashable, future: Callable[[Belief], InfoNumber]
    ) -> InfoNumber:
        """R(b, a) + gamma * sum_z eta_z * future(child)."""
        total = ZERO
        for eta, child in self.children(belief, action):
            total = total + future(child) * eta
        return self.reward(belief, action) + total * self.problem.discount

    def q_value(self, belief: Belief, action: Hashable, horizon: int) -> InfoNumber:
        """Q_t(b, a) of eq. (3a)."""
        if horizon == 1:
            return self.reward(belief, action)
        return self._backup(belief, action, lambda c: self.value(c, horizon - 1))

    def _solve(self, belief: Belief, horizon: int) -> tuple[InfoNumber, tuple[Hashable, ...]]:
        key = (belief, horizon)
        if key not in self._value:
            value, best = max_with_ties(
                (a, self.q_value(belief, a, horizon)) for a in self.problem.actions[belief.x]
            )
            self._value[key] = (value, tuple(best))
        return self._value[key]

    def value(self, belief: Belief, horizon: int) -> InfoNumber:
        """V*_t(b) of eq. (3b); V*_0 = 0."""
        if horizon == 0:
            return ZERO
        return self._solve(belief, horizon)[0]

    def optimal_actions(self, belief: Belief, horizon: int) -> tuple[Hashable, ...]:
        """Every action attaining V*_t(b), in ``action_order``."""
        return self._solve(belief, check_horizon(horizon))[1]

    def greedy_action(self, belief: Belief) -> Hashable:
        """pi_G(b) = argmax R(b, a), exact ties to the earliest action."""
        best: Hashable = None
        best_r: InfoNumber | None = None
        for a in self.problem.actions[belief.x]:
            r = self.reward(belief, a)
            if best_r is None or compare(r, best_r) > 0:
                best, best_r = a, r
        return best

    def greedy_value(self, belief: Belief, horizon: int) -> InfoNumber:
        """V^{pi_G}_t(b): the value of following pi_G for t decisions."""
        if horizon == 0:
            return ZERO
        key = (belief, horizon)
        if key not in self._greedy_value:
            a = self.greedy_action(belief)
            self._greedy_value[key] = self._backup(
                belief, a, lambda c: self.greedy_value(c, horizon - 1)
            )
        return self._greedy_value[key]


def solve(problem: MOMDP, belief: Belief | None = None, horizon: int = 1) -> Solution:
    """Solve eq. (3) exactly at ``belief`` (default b_0) for ``horizon`` decisions.

    Returns a :class:`Solution`: V*_T(b) and every root Q_T(b, a) as exact
    information numbers (nats), the exact optimal action set, the greedy action and
    V^{pi_G}_T(b).  Raises ValueError for a horizon that is not an integer >= 1.
    The cost grows as (|A| |Z|)^T: see ``mabsense.reference.limits``.
    """
    check_horizon(horizon)
    belief = initial_belief(problem) if belief is None else belief
    vi = ValueIteration(problem)
    return Solution(
        horizon=horizon,
        value=vi.value(belief, horizon),
        q_values={a: vi.q_value(belief, a, horizon) for a in problem.actions[belief.x]},
        optimal_actions=vi.optimal_actions(belief, horizon),
        greedy_action=vi.greedy_action(belief),
        greedy_value=vi.greedy_value(belief, horizon),
    )
