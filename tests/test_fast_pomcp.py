"""POMCP on the belief MDP: near-optimal with 10^5 simulations, and deterministic."""

import networkx as nx
import numpy as np
import pytest

from mabsense.fast.model.belief import initial_belief
from mabsense.fast.model.problem import FactoredProblem
from mabsense.fast.search import pomcp
from mabsense.fast.search.planners import POMCP, plan
from mabsense.reference.paper import paper_instance
from mabsense.reference.relaxations import bounds
from mabsense.reference.theory.random_problems import NumpySource, random_monitoring

INSTANCES = 48


def test_recommendations_are_near_optimal_with_many_simulations() -> None:
    """Q*(b, recommendation) >= V* - 1e-3 on at least 95% of 48 seeded instances
    (2 to 6 cells, any case, T = 1..3)."""
    source = NumpySource(np.random.default_rng(2024))
    good, losses = 0, []
    for k in range(INSTANCES):
        spec = random_monitoring(source, cells=(2, 6))
        horizon = 1 + k % 3
        ref = bounds(spec.to_momdp(), horizon=horizon)
        d = plan(
            POMCP(100_000),
            FactoredProblem.from_monitoring(spec),
            None,
            horizon,
            rng=np.random.default_rng(k),
        )
        loss = float(ref.V_star) - float(ref.q_values[d.action])
        losses.append(loss)
        good += loss <= 1e-3
    assert good >= 0.95 * INSTANCES, sorted(losses)[-5:]


def run_twice(settings: POMCP, seed: int) -> tuple[pomcp.SearchTree, ...]:
    fp = FactoredProblem.from_monitoring(paper_instance(np.random.default_rng(3), "2-medium"))
    b = initial_belief(fp)
    return tuple(
        pomcp.search(
            fp,
            b,
            4,
            settings.simulations,
            1.0,
            settings.rollout == "greedy",
            np.random.default_rng(seed),
        )
        for _ in range(2)
    )


@pytest.mark.parametrize("rollout", ["random", "greedy"])
def test_the_same_seed_gives_the_same_tree_and_action(rollout: str) -> None:
    first, second = run_twice(POMCP(5000, rollout=rollout), seed=7)
    for name, a, b in zip(first._fields, first, second, strict=True):
        assert np.array_equal(a, b, equal_nan=True), name
    fp = FactoredProblem.from_monitoring(paper_instance(np.random.default_rng(3), "2-medium"))
    decisions = [
        plan(POMCP(5000, rollout=rollout), fp, None, 4, rng=np.random.default_rng(7), tree=True)
        for _ in range(2)
    ]
    assert decisions[0].action == decisions[1].action
    assert decisions[0].q_values == decisions[1].q_values
    assert nx.utils.graphs_equal(decisions[0].tree, decisions[1].tree)


def test_the_tree_does_not_depend_on_the_batch_size(monkeypatch: pytest.MonkeyPatch) -> None:
    first = run_twice(POMCP(3000), seed=11)[0]
    monkeypatch.setattr(pomcp, "BATCH", 1000)
    second = run_twice(POMCP(3000), seed=11)[0]
    assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(first, second, strict=True))


def test_visit_counts_add_up() -> None:
    """N(b_0) = simulations = sum_a N(b_0, a); one new belief node at most per simulation."""
    fp = FactoredProblem.from_monitoring(paper_instance(np.random.default_rng(5), "1"))
    d = plan(POMCP(3000), fp, None, 3, rng=np.random.default_rng(0), tree=True)
    assert d.tree.nodes[0]["visits"] == 3000
    assert sum(d.stats["visits"].values()) == 3000
    assert d.belief_nodes <= 3001
    assert d.action == max(d.q_values, key=lambda a: (d.q_values[a], -a))
    assert d.value <= 3 * np.log(2)
