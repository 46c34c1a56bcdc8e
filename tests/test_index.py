"""The index policy (fast/search/index.py): indices by hand, its exact value, its certificate.

* ``test_one_step_index_is_the_reward`` and ``test_lookahead_one_is_greedy``: nu_1 = R, so
  H = 1 is pi_G (action and value).
* ``test_case1_index_by_hand``: at two steps in Case 1 the index is the best ratio
  (R_0 + gamma sum_{z in S} p_z R_z) / (1 + gamma sum_{z in S} p_z) over the continuation
  sets S (the finite-horizon Gittins index), solved here by enumeration;
  ``test_restless_index_by_hand``: with a rest chain, the root of sense - rest found by
  an independent bisection.
* ``test_policy_value_is_a_plain_recursion``: the kernel's value is eq. (3) with the
  max replaced by the index policy's action, computed on explicit beliefs in Python.
* ``test_certificate_brackets_the_exact_optimum``: lower = V^{pi_I} <= V* (exact
  reference) <= upper.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from mabsense.fast.experiments.bench.common import random_beliefs
from mabsense.fast.model.belief import Belief, successors
from mabsense.fast.model.information import TIE_TOLERANCE, mutual_information
from mabsense.fast.model.problem import FactoredProblem
from mabsense.fast.search.bounds import greedy_action, greedy_value
from mabsense.fast.search.index import index_action, index_value, root_upper_bound, whittle_index
from mabsense.fast.search.planners import Exhaustive, Index, plan
from mabsense.reference.paper import paper_instance
from mabsense.reference.value_iteration import solve
from tests.cases import CASES, case_ids

TOL = 1e-9
#: The bisection's resolution (1.5 / 2^32) with room for rounding.
INDEX_TOL = 1e-8


def grid(case: str, seed: int = 3) -> FactoredProblem:
    return FactoredProblem.from_monitoring(paper_instance(np.random.default_rng(seed), case))


def test_one_step_index_is_the_reward() -> None:
    problem = grid("2-medium")
    for b in random_beliefs(problem, 5, np.random.default_rng(0)):
        for c in problem.action_set(b.x):
            nu = whittle_index(problem, b, c, horizon=1)
            assert nu == pytest.approx(mutual_information(problem, b, c), abs=INDEX_TOL)


@pytest.mark.parametrize("case", ["1", "2-medium"])
def test_lookahead_one_is_greedy(case: str) -> None:
    problem = grid(case)
    for b in random_beliefs(problem, 5, np.random.default_rng(1)):
        assert index_action(problem, b, 4, lookahead=1) == greedy_action(problem, b)
        assert index_value(problem, b, 4, lookahead=1) == pytest.approx(
            greedy_value(problem, b, 4), abs=1e-12
        )


def two_step_gittins(problem: FactoredProblem, b: Belief, c: int) -> float:
    """The two-step index of a Case 1 cell by enumeration of the continuation sets."""
    r0 = mutual_information(problem, b, c)
    kids = [
        (eta, mutual_information(problem, child, c)) for _, eta, child in successors(problem, b, c)
    ]
    gamma = problem.gamma
    for size in range(len(kids) + 1):
        for chosen in itertools.combinations(range(len(kids)), size):
            weight = sum(kids[i][0] for i in chosen)
            nu = (r0 + gamma * sum(kids[i][0] * kids[i][1] for i in chosen)) / (1 + gamma * weight)
            inside = all(kids[i][1] > nu for i in chosen)
            outside = all(kids[i][1] <= nu for i in range(len(kids)) if i not in chosen)
            if inside and outside:
                return nu
    raise AssertionError("no consistent continuation set")


def test_case1_index_by_hand() -> None:
    problem = grid("1")
    for b in random_beliefs(problem, 6, np.random.default_rng(2)):
        for c in problem.action_set(b.x):
            nu = whittle_index(problem, b, c, horizon=2, lookahead=2)
            assert nu == pytest.approx(two_step_gittins(problem, b, c), abs=INDEX_TOL)
            assert nu >= mutual_information(problem, b, c) - INDEX_TOL


def restless_delta(problem: FactoredProblem, b: Belief, c: int, lam: float) -> float:
    """sense - rest of cell c alone with two steps left, at charge lam."""
    gamma = problem.gamma
    sense = mutual_information(problem, b, c) - lam
    for _, eta, child in successors(problem, b, c):
        sense += gamma * eta * max(mutual_information(problem, child, c) - lam, 0.0)
    p = b.p[c]
    rest_p = np.array(b.p)
    rest_p[c] = (1 - p) * problem.rest[c, 0] + p * problem.rest[c, 1]
    rested = Belief(b.x, rest_p)
    return sense - gamma * max(mutual_information(problem, rested, c) - lam, 0.0)


def test_restless_index_by_hand() -> None:
    problem = grid("2-fast")
    for b in random_beliefs(problem, 6, np.random.default_rng(3)):
        for c in problem.action_set(b.x):
            lo, hi = -0.75, 0.75
            for _ in range(60):
                mid = (lo + hi) / 2
                lo, hi = (mid, hi) if restless_delta(problem, b, c, mid) >= 0 else (lo, mid)
            nu = whittle_index(problem, b, c, horizon=2, lookahead=2)
            assert nu == pytest.approx(lo, abs=INDEX_TOL)


def plain_value(problem: FactoredProblem, b: Belief, h: int, lookahead: int) -> float:
    """eq. (3) with the index policy's action, on explicit beliefs."""
    actions = problem.action_set(b.x)
    best, best_nu = 0, -np.inf
    for j, c in enumerate(actions):
        nu = whittle_index(problem, b, c, h, lookahead)
        if nu > best_nu + TIE_TOLERANCE:
            best, best_nu = j, nu
    a = actions[best]
    value = mutual_information(problem, b, a)
    if h > 1:
        for _, eta, child in successors(problem, b, a):
            value += problem.gamma * eta * plain_value(problem, child, h - 1, lookahead)
    return value


@pytest.mark.parametrize("case", ["1", "2-medium"])
def test_policy_value_is_a_plain_recursion(case: str) -> None:
    problem = grid(case, seed=5)
    for b in random_beliefs(problem, 3, np.random.default_rng(4)):
        for lookahead in (2, 3):
            assert index_value(problem, b, 4, lookahead) == pytest.approx(
                plain_value(problem, b, 4, lookahead), abs=TOL
            )


@pytest.mark.parametrize("name", case_ids())
def test_certificate_brackets_the_exact_optimum(name: str) -> None:
    spec = CASES[name]
    problem = FactoredProblem.from_monitoring(spec)
    for horizon in (1, 2, 3):
        v_star = float(solve(spec.to_momdp(), None, horizon).value)
        d = plan(Index(lookahead=2), problem, None, horizon)
        assert d.value == d.stats["lower"]
        assert d.stats["lower"] <= v_star + TOL <= d.stats["upper"] + 2 * TOL
        assert d.stats["gap"] == pytest.approx(d.stats["upper"] - d.stats["lower"])
        if horizon == 1:
            assert d.value == pytest.approx(v_star, abs=TOL)  # nu_1 = R: greedy is optimal


def test_root_bounds_dominate_the_q_values() -> None:
    problem = grid("1")
    for b in random_beliefs(problem, 3, np.random.default_rng(6)):
        optimum = plan(Exhaustive(), problem, b, 4)
        upper, per_action = root_upper_bound(problem, b, 4)
        assert upper >= optimum.value - TOL
        for a, u in per_action.items():
            assert u >= optimum.q_values[a] - TOL


def test_tree_is_the_policy_tree() -> None:
    problem = grid("2-medium")
    b = random_beliefs(problem, 1, np.random.default_rng(8))[0]
    d = plan(Index(), problem, b, 5, tree=True)
    kinds = [a["kind"] for _, a in d.tree.nodes(data=True)]
    assert kinds.count("belief") == d.belief_nodes == 2**6 - 1
    assert kinds.count("action") == d.action_nodes == 2**5 - 1
    assert d.tree.nodes[0]["value"] == pytest.approx(d.value)
    assert d.tree.nodes[0]["upper"] == d.stats["upper"]


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"lookahead": 0}, "lookahead"),
        ({"lookahead": 13}, "lookahead"),
        ({"bound": "pu"}, "bound"),
        ({"trees": "compact", "bound": "whittle"}, "trees"),
    ],
)
def test_bad_settings(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        Index(**kwargs)
