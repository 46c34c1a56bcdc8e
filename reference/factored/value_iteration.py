"""Exact value iteration (eq. 3) on factored beliefs.

    Q_t(b, a) = R(b, a) + gamma * sum_z p(z | a, b) V*_{t-1}(tau(b, a, z)),
    V*_t(b)   = max_{a in A_b} Q_t(b, a),          V*_0 = 0,

the recursion of ``reference.value_iteration`` with the joint belief replaced
by its factors (module ``model``): R(b, a) = I(Y'_a; Z') (eq. 10) and
p(z | a, b) depend on arm a's factor alone, and tau(b, a, z) changes factor a
by the Bayes update of w_a p_a and every other factor c to r_c p_c.  Every
value is an exact information number and every max a certified comparison, so
the values, the Q-values and the optimal set are the joint reference's, exactly
(tests/test_factored.py ``test_*_matches_the_joint_reference``).

Assumptions: exact Fractions everywhere; an observation of probability 0 is
not a branch.  The greedy policy pi_G breaks exact ties in favour of the
earliest action, as ``reference.value_iteration`` does.

Speed.  Each arm's marginals are interned (:class:`ArmTable`: one integer id per
distinct marginal, with its reward, its sensed successors and its rested
successor computed once), a belief is the key (x, ids), and values are
memoised on (x, ids, t): in Case 1 (r = identity) many histories reach the
same factors, and the rewards of a 6x6 tree at T = 4 are a few hundred.  The
backup R + gamma sum_z eta_z V is one ``exact.linear_combination``, and every
max compares integer brackets first (``exact.compare``).
"""

from __future__ import annotations

from collections.abc import Hashable
from fractions import Fraction

from mabsense.core import check_horizon
from mabsense.reference.exact import (
    ZERO,
    InfoNumber,
    compare,
    fresh_basis,
    linear_combination,
    max_with_ties,
)
from mabsense.reference.factored.model import FactoredBelief, FactoredModel
from mabsense.reference.value_iteration import Solution
from mabsense.reference.whittle import Arm

__all__ = ["ArmTable", "FactoredSolver", "Tables", "solve"]

#: A belief key: (x, one marginal id per arm of the model).
Key = tuple[Hashable, tuple[int, ...]]


class ArmTable:
    """One arm's interned marginals: id -> marginal, reward, sensed and rested successors."""

    __slots__ = ("_ids", "arm", "identity_rest", "marginals", "rested", "rewards", "sensed")

    def __init__(self, arm: Arm) -> None:
        self.arm = arm
        self._ids: dict[tuple[Fraction, ...], int] = {}
        self.marginals: list[tuple[Fraction, ...]] = []
        self.rewards: list[InfoNumber | None] = []
        self.sensed: list[tuple[tuple[Fraction, int], ...] | None] = []
        self.rested: list[int | None] = []
        self.identity_rest = all(
            row[j] == (i == j) for i, row in enumerate(arm.rest) for j in range(len(row))
        )

    def intern(self, p: tuple[Fraction, ...]) -> int:
        """The id of marginal p (a new id the first time)."""
        i = self._ids.get(p)
        if i is None:
            i = self._ids[p] = len(self.marginals)
            self.marginals.append(p)
            self.rewards.append(None)
            self.sensed.append(None)
            self.rested.append(None)
        return i

    def reward(self, i: int) -> InfoNumber:
        """rho_a(p) = I(Y'_a; Z') at marginal i (eq. 2 at the predictive w_a p)."""
        r = self.rewards[i]
        if r is None:
            r = self.rewards[i] = self.arm.reward(self.marginals[i])
        return r

    def successors(self, i: int) -> tuple[tuple[Fraction, int], ...]:
        """(p(z | a, b), id of the posterior) for each observation of positive probability."""
        s = self.sensed[i]
        if s is None:
            s = self.sensed[i] = tuple(
                (eta, self.intern(post)) for eta, post in self.arm.sensed(self.marginals[i])
            )
        return s

    def rest(self, i: int) -> int:
        """The id of r_a p (i itself when r_a is the identity)."""
        if self.identity_rest:
            return i
        r = self.rested[i]
        if r is None:
            r = self.rested[i] = self.intern(self.arm.rested(self.marginals[i]))
        return r


class Tables:
    """The arm tables shared by every solver on the same arms (P, P_u and P_k)."""

    def __init__(self) -> None:
        self._tables: dict[int, tuple[Arm, ArmTable]] = {}

    def __call__(self, arm: Arm) -> ArmTable:
        entry = self._tables.get(id(arm))
        if entry is None:
            entry = self._tables[id(arm)] = (arm, ArmTable(arm))
        return entry[1]


class FactoredSolver:
    """Memoised exact recursion of eq. (3) on one factored model.

    Mirrors ``reference.value_iteration.ValueIteration``: ``value``,
    ``q_value``, ``optimal_actions``, ``greedy_action``, ``greedy_value``, with
    beliefs given as :class:`~mabsense.reference.factored.model.FactoredBelief`.
    ``tables`` may be shared with solvers of other models over the same arms.
    """

    def __init__(self, model: FactoredModel, tables: Tables | None = None) -> None:
        self.model = model
        self.tables = Tables() if tables is None else tables
        self._arms = tuple(self.tables(arm) for arm in model.arms)
        self._moving = tuple(i for i, t in enumerate(self._arms) if not t.identity_rest)
        self._index = model.arm_index
        self._actions = {
            x: tuple((a, self._index[a], model.successor[(x, a)]) for a in ax)
            for x, ax in model.actions.items()
        }
        self._gamma = model.discount
        self._value: dict[tuple[Key, int], tuple[InfoNumber, tuple[Hashable, ...]]] = {}
        self._greedy: dict[tuple[Key, int], InfoNumber] = {}
        self._children: dict[tuple[Key, int], tuple[tuple[Fraction, Key], ...]] = {}

    @property
    def belief_nodes(self) -> int:
        """Distinct (belief, remaining horizon) pairs solved so far."""
        return len(self._value)

    # -- beliefs ---------------------------------------------------------------
    def key(self, belief: FactoredBelief) -> Key:
        """The interned key (x, ids) of a belief of this model (``model.belief`` validates one)."""
        if belief.x not in self._actions or len(belief.marginals) != len(self._arms):
            raise ValueError(f"belief: not a belief of this model: {belief!r}")
        for t, p in zip(self._arms, belief.marginals, strict=True):
            if len(p) != t.arm.size:
                raise ValueError(f"belief: arm {t.arm.name!r} has {t.arm.size} values, got {p!r}")
        return belief.x, tuple(
            t.intern(p) for t, p in zip(self._arms, belief.marginals, strict=True)
        )

    def belief(self, key: Key) -> FactoredBelief:
        """The belief of a key."""
        x, ids = key
        return FactoredBelief(
            x, tuple(t.marginals[i] for t, i in zip(self._arms, ids, strict=True))
        )

    def _resolve(self, belief: FactoredBelief | Key | None) -> Key:
        if belief is None:
            belief = self.model.initial_belief()
        return self.key(belief) if isinstance(belief, FactoredBelief) else belief

    def children(self, key: Key, arm: int, successor: Hashable) -> tuple[tuple[Fraction, Key], ...]:
        """(p(z | a, b), tau(b, a, z)) for each observation of positive probability (eq. 1)."""
        memo = (key, arm)
        out = self._children.get(memo)
        if out is None:
            ids = list(key[1])
            tables = self._arms
            for c in self._moving:
                if c != arm:
                    ids[c] = tables[c].rest(ids[c])
            kids = []
            for eta, post in tables[arm].successors(key[1][arm]):
                ids[arm] = post
                kids.append((eta, (successor, tuple(ids))))
            out = self._children[memo] = tuple(kids)
        return out

    # -- eq. (3) ---------------------------------------------------------------
    def reward(self, key: Key, arm: int) -> InfoNumber:
        """R(b, a) = I(Y'_a; Z') (eqs. 2 and 10)."""
        return self._arms[arm].reward(key[1][arm])

    def _q(self, key: Key, arm: int, successor: Hashable, horizon: int) -> InfoNumber:
        r = self._arms[arm].reward(key[1][arm])
        if horizon == 1:
            return r
        gamma = self._gamma
        terms = [
            (gamma * eta, self._solve(child, horizon - 1)[0])
            for eta, child in self.children(key, arm, successor)
        ]
        terms.append((1, r))
        return linear_combination(terms)

    def _solve(self, key: Key, horizon: int) -> tuple[InfoNumber, tuple[Hashable, ...]]:
        memo = (key, horizon)
        out = self._value.get(memo)
        if out is None:
            value, best = max_with_ties(
                (a, self._q(key, i, nxt, horizon)) for a, i, nxt in self._actions[key[0]]
            )
            out = self._value[memo] = (value, tuple(best))
        return out

    def value(self, belief: FactoredBelief | Key | None, horizon: int) -> InfoNumber:
        """V*_t(b) of eq. (3b); V*_0 = 0."""
        if horizon == 0:
            return ZERO
        return self._solve(self._resolve(belief), check_horizon(horizon))[0]

    def q_value(
        self, belief: FactoredBelief | Key | None, action: Hashable, horizon: int
    ) -> InfoNumber:
        """Q_t(b, a) of eq. (3a), for an action a in A(x)."""
        key = self._resolve(belief)
        for a, i, nxt in self._actions[key[0]]:
            if a == action:
                return self._q(key, i, nxt, check_horizon(horizon))
        raise ValueError(f"action {action!r} is not in A(x) for x={key[0]!r}")

    def q_values(
        self, belief: FactoredBelief | Key | None, horizon: int
    ) -> dict[Hashable, InfoNumber]:
        """Q_t(b, a) for every a in A(x), in tie-break order."""
        key = self._resolve(belief)
        check_horizon(horizon)
        return {a: self._q(key, i, nxt, horizon) for a, i, nxt in self._actions[key[0]]}

    def optimal_actions(self, belief: FactoredBelief | Key | None, horizon: int) -> tuple:
        """Every action attaining V*_t(b), in tie-break order (exact ties included)."""
        return self._solve(self._resolve(belief), check_horizon(horizon))[1]

    def greedy_action(self, belief: FactoredBelief | Key | None) -> Hashable:
        """pi_G(b) = argmax R(b, a), exact ties to the earliest action."""
        key = self._resolve(belief)
        return self._greedy_step(key)[0]

    def _greedy_step(self, key: Key) -> tuple[Hashable, int, Hashable]:
        best = None
        best_r: InfoNumber | None = None
        for a, i, nxt in self._actions[key[0]]:
            r = self._arms[i].reward(key[1][i])
            if best_r is None or compare(r, best_r) > 0:
                best, best_r = (a, i, nxt), r
        return best

    def greedy_value(self, belief: FactoredBelief | Key | None, horizon: int) -> InfoNumber:
        """V^{pi_G}_t(b): the value of following pi_G for t decisions."""
        if horizon == 0:
            return ZERO
        return self._greedy_value(self._resolve(belief), check_horizon(horizon))

    def _greedy_value(self, key: Key, horizon: int) -> InfoNumber:
        memo = (key, horizon)
        out = self._greedy.get(memo)
        if out is None:
            _, i, nxt = self._greedy_step(key)
            r = self._arms[i].reward(key[1][i])
            if horizon == 1:
                out = r
            else:
                gamma = self._gamma
                terms = [
                    (gamma * eta, self._greedy_value(child, horizon - 1))
                    for eta, child in self.children(key, i, nxt)
                ]
                terms.append((1, r))
                out = linear_combination(terms)
            self._greedy[memo] = out
        return out


def solve(
    problem: FactoredModel | object,
    belief: FactoredBelief | None = None,
    horizon: int = 1,
) -> Solution:
    """Solve eq. (3) exactly at ``belief`` (default b_0) for ``horizon`` decisions.

    ``problem`` is a FactoredModel, a ``domains.Monitoring`` or a factored
    ``model.MOMDP`` (``FactoredModel.of``).  Returns the joint reference's
    ``Solution``: V*, Q*(b, a) of every a in A(x), the exact optimal set, the
    greedy action and V^{pi_G}.  Runs over a fresh coprime basis
    (``exact.fresh_basis``): the numbers are the same, and a long run of
    solves does not keep every integer of every tree.
    """
    check_horizon(horizon)
    model = FactoredModel.of(problem)
    with fresh_basis():
        solver = FactoredSolver(model)
        key = solver._resolve(belief)
        return Solution(
            horizon=horizon,
            value=solver.value(key, horizon),
            q_values=solver.q_values(key, horizon),
            optimal_actions=solver.optimal_actions(key, horizon),
            greedy_action=solver.greedy_action(key),
            greedy_value=solver.greedy_value(key, horizon),
        )
