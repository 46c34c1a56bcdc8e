"""The compact arm trees of the k-step Lagrangian bound (fast/search/arms.py).

* ``test_compact_bound_equals_whittle``: U_T(b) on the compact trees equals
  fast/search/whittle.py's ``whittle_bound(..., "k")`` (the exact grid minimum,
  tests/test_fast_whittle.py) in Case 1, Case 2 and with own rest chains.
* ``test_compact_search_equals_whittle_search``: the anytime planner and the index
  certificate give the same numbers with either storage, and V* at gap 0.
* ``test_large_grids``: at 20 x 20 and T = 10, where fast/search/whittle.py refuses, the
  trees are small and the bound holds above the greedy value.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import mabsense.fast.search.arms as arms
from mabsense.fast.experiments.bench.common import grid_problem, random_beliefs
from mabsense.fast.model.problem import FactoredProblem
from mabsense.fast.search.bounds import BOUND_WHITTLE_K, greedy_value
from mabsense.fast.search.index import root_upper_bound
from mabsense.fast.search.planners import Anytime, Exhaustive, plan
from mabsense.fast.search.whittle import whittle_bound
from mabsense.reference.problem_file import load_with_notes
from mabsense.reference.value_iteration import solve
from tests.cases import CASES, case_ids

TOL = 1e-9
ROOT = Path(__file__).parent.parent
COUNTEREXAMPLES = sorted((ROOT / "proofs_check" / "counterexamples").glob("*.json"))[:6]


@pytest.mark.parametrize("case", ["1", "2-medium", "2-fast"])
def test_compact_bound_equals_whittle(case: str) -> None:
    problem = grid_problem(1, case)
    for b in random_beliefs(problem, 4, np.random.default_rng(3)):
        for horizon in (1, 2, 3, 5, 6):
            assert arms.arm_bound(problem, b, horizon) == pytest.approx(
                whittle_bound(problem, b, horizon, "k").value, abs=1e-12
            )


@pytest.mark.parametrize("name", case_ids())
def test_small_cases(name: str) -> None:
    problem = FactoredProblem.from_monitoring(CASES[name])
    b = problem.initial_belief()
    for horizon in (1, 2, 3, 4):
        assert arms.arm_bound(problem, b, horizon) == pytest.approx(
            whittle_bound(problem, b, horizon, "k").value, abs=1e-12
        )


@pytest.mark.parametrize("path", COUNTEREXAMPLES, ids=lambda p: p.stem)
def test_valid_where_the_greedy_bounds_fail(path: Path) -> None:
    spec, notes = load_with_notes(path)
    horizon = notes.get("horizon", 2)
    problem = FactoredProblem.from_monitoring(spec)
    v_star = float(solve(spec.to_momdp(), None, horizon).value)
    assert arms.arm_bound(problem, problem.initial_belief(), horizon) >= v_star - TOL


@pytest.mark.parametrize("case", ["1", "2-medium"])
def test_compact_search_equals_whittle_search(case: str) -> None:
    problem = grid_problem(2, case)
    points = random_beliefs(problem, 3, np.random.default_rng(4))
    assert not arms.uses_compact_trees(problem, 5, BOUND_WHITTLE_K)  # "auto" at 6 x 6, T = 5
    assert arms.uses_compact_trees(problem, 5, BOUND_WHITTLE_K, "compact")
    for b in points:
        d = plan(Anytime(max_nodes=60), problem, b, 5)
        c = plan(Anytime(max_nodes=60, trees="compact"), problem, b, 5)
        assert (d.stats["bound_trees"], c.stats["bound_trees"]) == (
            "whittle.py",
            "compact (arms.py)",
        )
        assert (c.action, c.belief_nodes) == (d.action, d.belief_nodes)
        assert c.stats["lower"] == pytest.approx(d.stats["lower"], abs=1e-12)
        assert c.stats["upper"] == pytest.approx(d.stats["upper"], abs=1e-10)
        upper, per_action = root_upper_bound(problem, b, 5)
        c_upper, c_per_action = root_upper_bound(problem, b, 5, trees="compact")
        assert c_upper == pytest.approx(upper, abs=1e-10)
        for a, u in per_action.items():
            assert c_per_action[a] == pytest.approx(u, abs=1e-10)
        optimum = plan(Exhaustive(), problem, b, 4)
        exact = plan(Anytime(trees="compact"), problem, b, 4)
        assert exact.value == pytest.approx(optimum.value, abs=TOL)
        assert optimum.q_values[exact.action] >= optimum.value - TOL


@pytest.mark.parametrize("case", ["1", "2-medium"])
def test_large_grids(case: str) -> None:
    problem = grid_problem(0, case, 20)
    b = random_beliefs(problem, 1, np.random.default_rng(5))[0]
    horizon = 10
    assert problem.cells * (3**horizon - 1) // 2 > 4_000_000  # whittle.py's limit
    dist = np.array([abs(b.x // 20 - c // 20) + abs(b.x % 20 - c % 20) for c in range(400)])
    assert arms.arm_tree_nodes(dist, horizon, problem.stationary) < 400_000
    d = plan(Anytime(max_nodes=200), problem, b, horizon)
    assert d.stats["bound_trees"] == "compact (arms.py)"
    # L is widened below the float policy value by the rounding allowance (certificate.py)
    assert greedy_value(problem, b, horizon) - TOL <= d.stats["lower"] <= d.stats["upper"]
    assert d.stats["upper"] <= root_upper_bound(problem, b, horizon)[0] + TOL


def test_bad_trees() -> None:
    with pytest.raises(ValueError, match="trees"):
        Anytime(trees="dense")
    with pytest.raises(ValueError, match="trees"):
        Anytime(bound="whittle", trees="compact")
