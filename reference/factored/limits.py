"""Size estimates of the factored belief trees, in closed form, before any work starts.

Every count is of belief nodes to depth T, leaves included, as
``reference.limits`` counts them (so ``--max-nodes`` means the same in both
modes); memoisation and observations of probability 0 make a real search
smaller, so each is an upper bound.  With |Z| observations:

* V* (problem P from x_0): N(x, 0) = 1, N(x, h) = 1 + sum_{a in A(x)} |Z| N(f_a(x), h - 1)
  (``reference.limits.belief_tree_size``);
* a greedy value (V^piG, V_k^piG, V_u^piG): one action per node,
  sum_{d <= T} |Z|^d;
* a relaxation's V* (V_k*, V_u*) with n arms and one internal state: when every
  rest kernel of those arms is the identity (Case 1), a belief at depth d is
  fixed by each arm's own observation history, and the memoised tree has at
  most C(n + d - 1, d) |Z|^d beliefs at depth d (d plays shared among n arms,
  |Z|^d observation sequences); otherwise the order of the plays matters and
  it has at most (n |Z|)^d.

These counts hold for arms of any size n_i (cells with n_i states): a belief node holds
one marginal per arm whatever n_i is, and each node branches on the |Z| readings of the
sensed arm.  n_i enters the cost of a node, not their number: a sensing of arm a costs
O(n_a^2 + n_a |Z|) exact operations (the prediction w_a p and |Z| Bayes updates, each
interned once per distinct marginal, reference/factored/value_iteration.py), and a
moving rest arm O(n^2) more; the digits of those Fractions are bounded by
``reference.limits.exact_digits`` with the cells' own denominators.

Checked against the solver's own counts in tests/test_factored.py
(``test_size_estimates_bound_the_solver``).
"""

from __future__ import annotations

from collections.abc import Hashable
from math import comb

from mabsense.core import check_horizon
from mabsense.reference.factored.model import FactoredModel
from mabsense.reference.limits import belief_tree_size

__all__ = ["greedy_tree_size", "relaxed_tree_size", "tree_size", "tree_sizes"]


def tree_size(model: FactoredModel, x: Hashable, horizon: int) -> int:
    """Belief nodes of the full tree of V* from internal state x (an upper bound)."""
    successors = lambda s: [model.successor[(s, a)] for a in model.actions[s]]  # noqa: E731
    return belief_tree_size(x, successors, model.n_observations, check_horizon(horizon, 0))


def greedy_tree_size(n_observations: int, horizon: int) -> int:
    """Belief nodes of a greedy policy's tree: sum_{d <= T} |Z|^d."""
    return sum(n_observations**d for d in range(check_horizon(horizon, 0) + 1))


def relaxed_tree_size(arms: int, n_observations: int, horizon: int, stationary: bool) -> int:
    """Belief nodes of a relaxation's memoised tree (module docstring; an upper bound)."""
    z = n_observations
    levels = range(check_horizon(horizon, 0) + 1)
    if stationary:
        return sum(comb(arms + d - 1, d) * z**d for d in levels)
    return sum((arms * z) ** d for d in levels)


def tree_sizes(model: FactoredModel, x: Hashable, horizon: int, k: int) -> dict[str, int]:
    """The estimate behind each value of ``mabsense exact``, by the value's name."""
    z = model.n_observations
    greedy = greedy_tree_size(z, horizon)
    relaxed = {}
    for name, actions in (
        ("V_k_star", model.relaxed_actions(x, k)),
        ("V_u_star", model.relaxed_actions()),
    ):
        sub = model.relaxation(actions)
        relaxed[name] = relaxed_tree_size(len(actions), z, horizon, sub.stationary)
    return {
        "V_star": tree_size(model, x, horizon),
        "V_greedy": greedy,
        "V_k_star": relaxed["V_k_star"],
        "V_u_star": relaxed["V_u_star"],
        "V_k_greedy": greedy,
        "V_u_greedy": greedy,
    }
