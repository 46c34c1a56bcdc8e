"""The relaxations P_u and P_k (Section IV) and our reading of k."""

import itertools
from fractions import Fraction as F
from pathlib import Path

from mabsense.reference.belief import initial_belief
from mabsense.reference.domains import Monitoring, grid_graph
from mabsense.reference.exact import compare
from mabsense.reference.problem_file import load
from mabsense.reference.relaxations import (
    RELAXED_STATE,
    bounds,
    k_step_relaxation,
    reachable,
    relaxed_actions,
    relaxed_belief,
    universal_relaxation,
)
from mabsense.reference.value_iteration import ValueIteration

PROBLEMS = Path(__file__).parent / "problems"


def path5() -> Monitoring:
    return Monitoring.from_graph(
        grid_graph(5, 1),
        x0=0,
        prior=[F(1, 10 + i) for i in range(5)],
        sensed=[(F(1, 5), F(4, 5))] * 5,
    )


def test_reachable_sets() -> None:
    p = path5().to_momdp()
    assert reachable(p, [0], 0) == {0}
    assert reachable(p, [0], 1) == {0, 1}
    assert reachable(p, [0], 3) == {0, 1, 2, 3}
    assert reachable(p, [2, 4], 1) == {1, 2, 3, 4}


def test_relaxed_action_sets() -> None:
    p = path5().to_momdp()
    assert relaxed_actions(p) == (0, 1, 2, 3, 4)
    assert relaxed_actions(p, 0, 0) == (0, 1)
    assert relaxed_actions(p, 0, 2) == (0, 1, 2, 3)
    pu = universal_relaxation(p)
    assert pu.states == (RELAXED_STATE,)
    assert pu.actions[RELAXED_STATE] == (0, 1, 2, 3, 4)
    assert k_step_relaxation(p, 0, 1).actions[RELAXED_STATE] == (0, 1, 2)


def test_k_step_reading() -> None:
    """A-hat_{t-1} is exactly the set of actions some t-decision history can take."""
    p = path5().to_momdp()
    for t in (1, 2, 3):
        used = set()
        for seq in itertools.product(range(5), repeat=t):
            x, ok = 0, True
            for a in seq:
                if a not in p.actions[x]:
                    ok = False
                    break
                x = p.successor[(x, a)]
            if ok:
                used |= set(seq)
        assert set(relaxed_actions(p, 0, t - 1)) == used
        # at t = 1 the k-step relaxation is the original problem's first step
    b = initial_belief(p)
    v = bounds(p, b, horizon=1)
    assert v.V_k_star == v.V_star


def test_chain_of_eq6_and_default_k() -> None:
    p = path5().to_momdp()
    v = bounds(p, horizon=3)
    assert v.k == 2
    assert compare(v.V_greedy, v.V_star) <= 0
    assert compare(v.V_star, v.V_k_star) <= 0
    assert compare(v.V_k_star, v.V_u_star) <= 0
    pk = ValueIteration(k_step_relaxation(p, 0, 2))
    assert v.V_k_star == pk.value(relaxed_belief(initial_belief(p)), 3)


def test_the_issue_example_breaks_the_greedy_bound() -> None:
    """The two-cell file of the issue: greedy is not optimal in the relaxation at T=2."""
    p = load(PROBLEMS / "two_cells_case1.json").to_momdp()
    v = bounds(p, horizon=2)
    assert compare(v.V_u_greedy, v.V_u_star) < 0
    assert compare(v.V_u_greedy, v.V_star) < 0  # the "upper bound" is below V*
    assert v.optimal_actions == (1,)
    assert v.greedy_action == 0
    assert v.inequalities()["V_star <= V_u_greedy"] is False
