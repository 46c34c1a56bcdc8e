"""Exact value iteration (eq. 3) against hand values and a plain recursion."""

from fractions import Fraction as F

import pytest
from hypothesis import given, settings

from mabsense.core import check_horizon
from mabsense.reference.belief import Belief, initial_belief, successors
from mabsense.reference.domains import Monitoring, grid_graph
from mabsense.reference.exact import ZERO, InfoNumber, compare
from mabsense.reference.information import mutual_information
from mabsense.reference.model import MOMDP
from mabsense.reference.value_iteration import ValueIteration, solve
from mabsense.testing.strategies import small_problems


def plain_value(problem: MOMDP, b: Belief, h: int) -> InfoNumber:
    """Eq. (3) without memoisation, written independently of ValueIteration."""
    if h == 0:
        return ZERO
    best = None
    for a in problem.actions[b.x]:
        q = mutual_information(problem, b, a)
        for _, eta, child in successors(problem, b, a):
            q = q + plain_value(problem, child, h - 1) * (eta * problem.discount)
        if best is None or compare(q, best) > 0:
            best = q
    return best


def test_one_step_is_the_best_reward() -> None:
    p = Monitoring.from_graph(
        grid_graph(2, 1), x0=0, prior=[F(1, 10), F(1, 2)], sensed=[(F(0), F(1))] * 2
    ).to_momdp()
    s = solve(p, horizon=1)
    b = initial_belief(p)
    assert s.value == mutual_information(p, b, 1)
    assert s.optimal_actions == (1,)
    assert s.greedy_action == 1
    assert s.q_values == {a: mutual_information(p, b, a) for a in (0, 1)}


def test_exact_ties_are_kept_and_greedy_takes_the_lowest() -> None:
    p = Monitoring.from_graph(
        grid_graph(3, 1), x0=1, prior=[F(1, 3), F(1, 3), F(1, 3)], sensed=[(F(1, 5), F(4, 5))] * 3
    ).to_momdp()
    s = solve(p, horizon=2)
    assert s.optimal_actions == (0, 1, 2)
    assert s.greedy_action == 0
    assert s.value == s.greedy_value


@pytest.mark.parametrize("horizon", [0, -1, 1.5, True, "2"])
def test_bad_horizons(horizon: object) -> None:
    with pytest.raises(ValueError, match="horizon"):
        check_horizon(horizon)


@settings(max_examples=20, deadline=None)
@given(small_problems(cells=(1, 3)))
def test_memoised_recursion_equals_plain_recursion(problem: MOMDP) -> None:
    b = initial_belief(problem)
    vi = ValueIteration(problem)
    for h in (1, 2):
        v = vi.value(b, h)
        assert v == plain_value(problem, b, h)
        best = vi.optimal_actions(b, h)
        for a in problem.actions[b.x]:
            c = compare(vi.q_value(b, a, h), v)
            assert c <= 0
            assert (c == 0) == (a in best)
        assert compare(vi.greedy_value(b, h), v) <= 0
