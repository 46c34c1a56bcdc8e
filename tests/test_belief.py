"""The Bayes filter of eq. (1), by hand on one cell and against Fractions."""

from fractions import Fraction as F

import pytest
from hypothesis import given, settings

from mabsense.reference.belief import (
    Belief,
    ZeroProbabilityObservation,
    initial_belief,
    observation_probabilities,
    predict,
    successors,
    update,
)
from mabsense.reference.domains import Monitoring, grid_graph
from mabsense.reference.model import MOMDP
from mabsense.testing.strategies import beliefs, small_problems


def one_cell(prior: F = F(1, 10), q: F = F(1, 20)) -> MOMDP:
    return Monitoring.from_graph(
        grid_graph(1, 1), x0=0, prior=[prior], sensed=[(F(1, 5), F(1))], q_minus=q, q_plus=q
    ).to_momdp()


def test_one_cell_one_step_by_hand() -> None:
    p = one_cell()
    b = initial_belief(p)
    # P(y'=1) = 1/10 * 1 + 9/10 * 1/5 = 7/25
    assert predict(p, b, 0) == (F(18, 25), F(7, 25))
    # p(z=0) = 18/25 * 19/20 + 7/25 * 1/20 = 349/500
    assert observation_probabilities(p, b, 0) == (F(349, 500), F(151, 500))
    # P(y'=1 | z=0) = (7/25 * 1/20) / (349/500) = 7/349
    assert update(p, b, 0, 0).p == (F(342, 349), F(7, 349))
    assert update(p, b, 0, 1).p == (F(18, 151), F(133, 151))


def test_zero_probability_observation_is_not_a_branch() -> None:
    b = Belief(0, (F(1), F(0)))
    p = Monitoring.from_graph(
        grid_graph(1, 1), x0=0, prior=[F(0)], sensed=[(F(0), F(1))], q_minus=F(0), q_plus=F(0)
    ).to_momdp()
    assert [z for z, _, _ in successors(p, b, 0)] == [0]
    with pytest.raises(ZeroProbabilityObservation, match=r"z=1 .* a=0 .* b=Belief"):
        update(p, b, 0, 1)


def test_bad_arguments() -> None:
    p = one_cell()
    b = initial_belief(p)
    with pytest.raises(ValueError, match="not in A"):
        predict(p, b, 3)
    with pytest.raises(ValueError, match="not an observation"):
        update(p, b, 0, 5)
    with pytest.raises(ValueError, match="not a distribution"):
        Belief(0, (F(1, 2), F(1, 3)))
    with pytest.raises(ValueError, match="not a distribution"):
        Belief(0, (0.5, 0.5))


@settings(max_examples=40, deadline=None)
@given(small_problems().flatmap(lambda p: beliefs(p).map(lambda b: (p, b))))
def test_integer_filter_equals_fraction_formula(case: tuple[MOMDP, Belief]) -> None:
    problem, b = case
    if b.x not in problem.actions:
        return
    for a in problem.actions[b.x]:
        pred = [F(0)] * problem.size
        for y, py in enumerate(b.p):
            for y2, t in problem.transition[a][y]:
                pred[y2] += py * t
        assert predict(problem, b, a) == tuple(pred)
        for z, eta, child in successors(problem, b, a):
            zi = problem.observations.index(z)
            joint = [
                pred[y2] * dict(problem.observation[a][y2]).get(zi, F(0))
                for y2 in range(problem.size)
            ]
            assert eta == sum(joint) > 0
            assert child.p == tuple(w / eta for w in joint)
            assert child.x == problem.successor[(b.x, a)]
        assert sum(observation_probabilities(problem, b, a)) == 1
