"""Entropy and mutual information (eq. 2), exactly."""

from fractions import Fraction as F

from hypothesis import given, settings

from mabsense.reference.belief import Belief, initial_belief
from mabsense.reference.domains import Monitoring, grid_graph
from mabsense.reference.exact import InfoNumber, ln, sign, xlnx
from mabsense.reference.information import entropy, mutual_information, mutual_information_eq2
from mabsense.reference.model import MOMDP
from mabsense.testing.strategies import beliefs, small_problems


def test_entropy_by_hand() -> None:
    assert entropy([F(1, 2), F(1, 2)]) == ln(2)
    assert entropy([F(1), F(0)]) == 0
    assert entropy([F(1, 4)] * 4) == 2 * ln(2)
    assert type(entropy([F(1, 3)] * 3)) is InfoNumber


def test_binary_symmetric_channel() -> None:
    # p(Y=1) = 1/2 stationary, q- = q+ = q: I = ln 2 - h(q).
    q = F(1, 20)
    p = Monitoring.from_graph(
        grid_graph(1, 1), x0=0, prior=[F(1, 2)], sensed=[(F(0), F(1))], q_minus=q, q_plus=q
    ).to_momdp()
    h = -xlnx(q) - xlnx(1 - q)
    assert mutual_information(p, initial_belief(p), 0) == ln(2) - h


def test_certain_state_gives_no_information() -> None:
    p = Monitoring.from_graph(
        grid_graph(1, 1), x0=0, prior=[F(1)], sensed=[(F(0), F(1))]
    ).to_momdp()
    assert mutual_information(p, Belief(0, (F(0), F(1))), 0) == 0


@settings(max_examples=40, deadline=None)
@given(small_problems().flatmap(lambda p: beliefs(p).map(lambda b: (p, b))))
def test_both_forms_of_eq2_are_the_same_number(case: tuple[MOMDP, Belief]) -> None:
    problem, b = case
    for a in problem.actions[b.x]:
        r = mutual_information(problem, b, a)
        assert r == mutual_information_eq2(problem, b, a)
        assert sign(r) >= 0
        assert sign(r - ln(len(problem.observations))) <= 0
