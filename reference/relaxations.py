"""The relaxations of Section IV and the six values they give.

F(X_S) = union over x in X_S, a in A(x) of f_a(x)   (eq. 4), F^k = F o ... o F
(eq. 5, F^0 = identity).

* Universal sensor relaxation P_u: one internal state, every action of
  A-hat = union_x A(x) always allowed, the same D_Y, O, R and p(y).
* k-step sensor relaxation P_k: the same, with the fixed action set
  A-hat_k = union over i in F^k({x}) of A(i), x the current internal state.

Our reading of k (the paper: "k = T - t where t is the current time step").
With t remaining decisions at a node whose internal state is x, the agent can
take its last decision from any state in F^{t-1}({x}), so the actions it can
still take are exactly A-hat_{t-1}; we use k = t - 1 (the tightest valid
choice).  At t = 1 this gives A-hat_0 = A(x), so V_k* = V* for one decision.
``k`` may be set explicitly (k >= t - 1 stays valid, e.g. the looser k = t).
Tested in tests/test_relaxations.py (``test_k_step_reading``) and, for the
chain of eq. (6), in proofs_check/test_bounds_chain.py.

Since A_b is contained in A-hat_k which is contained in A-hat,

    V^{pi_G}(b) <= V*(b) <= V_k*(b) <= V_u*(b)        (eq. 6).

The paper then claims V_u* = V_u^{pi_G} and V_k* = V_k^{pi_G} under
Properties 1-3 (Proposition 1 and the paragraph after it), which would make
the greedy values of the relaxations upper bounds.  That claim is checked,
not assumed: see proofs_check/test_greedy_claim.py and reports/theory.md.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable
from dataclasses import dataclass

from mabsense.core import check_horizon
from mabsense.reference.belief import Belief, initial_belief
from mabsense.reference.exact import InfoNumber, compare
from mabsense.reference.model import MOMDP
from mabsense.reference.value_iteration import ValueIteration

__all__ = [
    "RELAXED_STATE",
    "Bounds",
    "bounds",
    "k_step_relaxation",
    "reachable",
    "relaxed_actions",
    "relaxed_belief",
    "universal_relaxation",
]

#: The single internal state of a relaxed problem.
RELAXED_STATE = "relaxed"


def reachable(problem: MOMDP, states: Iterable[Hashable], k: int = 1) -> frozenset:
    """F^k(X_S): internal states reachable from X_S in exactly k steps (eqs. 4-5)."""
    current = frozenset(states)
    for _ in range(check_horizon(k, minimum=0)):
        current = frozenset(problem.successor[(x, a)] for x in current for a in problem.actions[x])
    return current


def relaxed_actions(problem: MOMDP, x: Hashable | None = None, k: int | None = None) -> tuple:
    """A-hat (``x`` None) or A-hat_k = union of A(i) over i in F^k({x})."""
    if x is None:
        return problem.action_order
    wanted = {a for i in reachable(problem, [x], k or 0) for a in problem.actions[i]}
    return tuple(a for a in problem.action_order if a in wanted)


def _relaxation(problem: MOMDP, actions: tuple) -> MOMDP:
    s = RELAXED_STATE
    return MOMDP(
        states=(s,),
        actions={s: actions},
        successor={(s, a): s for a in actions},
        domains=problem.domains,
        transition={a: problem.transition[a] for a in actions},
        observations=problem.observations,
        observation={a: problem.observation[a] for a in actions},
        discount=problem.discount,
        x0=s,
        prior=problem.prior,
        action_order=actions,
        related=None
        if problem.related is None
        else {a: ys for a, ys in problem.related.items() if a in actions},
        names=problem.names,
    )


def universal_relaxation(problem: MOMDP) -> MOMDP:
    """P_u: every action of A-hat allowed in the single internal state."""
    return _relaxation(problem, relaxed_actions(problem))


def k_step_relaxation(problem: MOMDP, x: Hashable, k: int) -> MOMDP:
    """P_k at internal state x: the fixed action set A-hat_k."""
    return _relaxation(problem, relaxed_actions(problem, x, check_horizon(k, minimum=0)))


def relaxed_belief(belief: Belief) -> Belief:
    """b = (x, p(y)) replaced by p(y) (the relaxed problem's only state)."""
    return Belief(RELAXED_STATE, belief.p)


@dataclass(frozen=True)
class Bounds:
    """The values of eq. (6) and of the paper's greedy bounds at one belief."""

    horizon: int
    k: int
    V_star: InfoNumber
    V_greedy: InfoNumber
    V_k_star: InfoNumber
    V_u_star: InfoNumber
    V_k_greedy: InfoNumber
    V_u_greedy: InfoNumber
    q_values: dict[Hashable, InfoNumber]
    optimal_actions: tuple[Hashable, ...]
    greedy_action: Hashable

    def values(self) -> dict[str, InfoNumber]:
        """The six values by name, in the order of ``mabsense exact``."""
        return {
            "V_star": self.V_star,
            "V_greedy": self.V_greedy,
            "V_k_star": self.V_k_star,
            "V_u_star": self.V_u_star,
            "V_k_greedy": self.V_k_greedy,
            "V_u_greedy": self.V_u_greedy,
        }

    def inequalities(self) -> dict[str, bool]:
        """Which of the paper's (in)equalities hold here, each decided exactly."""
        v = self
        return {
            "V_greedy <= V_star": compare(v.V_greedy, v.V_star) <= 0,
            "V_star <= V_k_star": compare(v.V_star, v.V_k_star) <= 0,
            "V_k_star <= V_u_star": compare(v.V_k_star, v.V_u_star) <= 0,
            "V_k_star == V_k_greedy": v.V_k_star == v.V_k_greedy,
            "V_u_star == V_u_greedy": v.V_u_star == v.V_u_greedy,
            "V_star <= V_k_greedy": compare(v.V_star, v.V_k_greedy) <= 0,
            "V_star <= V_u_greedy": compare(v.V_star, v.V_u_greedy) <= 0,
        }


def bounds(
    problem: MOMDP, belief: Belief | None = None, horizon: int = 1, k: int | None = None
) -> Bounds:
    """V*, V^{pi_G}, V_k*, V_u*, V_k^{pi_G}, V_u^{pi_G} at ``belief``, exactly (nats).

    ``k`` defaults to horizon - 1 (module docstring).  Returns :class:`Bounds`, whose
    ``inequalities()`` decides eq. (6) and the paper's greedy claims exactly.  Raises
    ValueError for a horizon that is not an integer >= 1 or a negative ``k``.
    """
    check_horizon(horizon)
    belief = initial_belief(problem) if belief is None else belief
    k = horizon - 1 if k is None else check_horizon(k, minimum=0)
    rewards: dict = {}
    relaxed_children: dict = {}
    original = ValueIteration(problem, rewards)
    pu = ValueIteration(universal_relaxation(problem), rewards, relaxed_children)
    pk = ValueIteration(k_step_relaxation(problem, belief.x, k), rewards, relaxed_children)
    relaxed_b = relaxed_belief(belief)
    return Bounds(
        horizon=horizon,
        k=k,
        V_star=original.value(belief, horizon),
        V_greedy=original.greedy_value(belief, horizon),
        V_k_star=pk.value(relaxed_b, horizon),
        V_u_star=pu.value(relaxed_b, horizon),
        V_k_greedy=pk.greedy_value(relaxed_b, horizon),
        V_u_greedy=pu.greedy_value(relaxed_b, horizon),
        q_values={a: original.q_value(belief, a, horizon) for a in problem.actions[belief.x]},
        optimal_actions=original.optimal_actions(belief, horizon),
        greedy_action=original.greedy_action(belief),
    )
