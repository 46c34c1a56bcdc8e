"""The Monitoring model in both forms (reference/domains.py; issue 18 item 2).

Hand-computed values for the smallest cases; the binary form and the general form of one
problem are equal; the joint MOMDP of n-state cells; the binary views refuse what is not
binary in one line; the fast side refuses it the same way.
"""

from fractions import Fraction as F

import pytest

from mabsense.fast.model.problem import FactoredProblem
from mabsense.reference.belief import initial_belief
from mabsense.reference.domains import Monitoring, grid_graph
from mabsense.reference.information import mutual_information
from mabsense.reference.model import ProblemError
from mabsense.reference.whittle import arms_from_monitoring
from tests.cases import CASES

HALF = F(1, 2)


def binary_pair() -> tuple[Monitoring, Monitoring]:
    """One problem written both ways: two cells, own rest chains."""
    qm, qp = F(1, 10), F(1, 5)
    graph = grid_graph(2, 1)
    binary = Monitoring.from_graph(
        graph,
        x0=1,
        prior=[F(1, 3), F(3, 4)],
        sensed=[(F(1, 5), F(9, 10)), (F(0), F(1))],
        unsensed=[(F(1, 10), F(4, 5)), (F(1, 2), F(1, 2))],
        q_minus=qm,
        q_plus=qp,
        gamma=F(9, 10),
        grid=(2, 1),
    )
    general = Monitoring.general(
        graph,
        x0=1,
        prior=[[F(2, 3), F(1, 3)], [F(1, 4), F(3, 4)]],
        sensed=[[[F(4, 5), F(1, 5)], [F(1, 10), F(9, 10)]], [[1, 0], [0, 1]]],
        unsensed=[[[F(9, 10), F(1, 10)], [F(1, 5), F(4, 5)]], [[HALF, HALF], [HALF, HALF]]],
        likelihood=[[1 - qm, qm], [qp, 1 - qp]],
        gamma=F(9, 10),
        grid=(2, 1),
    )
    return binary, general


def test_binary_problem_in_general_form_is_the_binary_one() -> None:
    binary, general = binary_pair()
    assert general == binary and general.is_binary and hash(general) == hash(binary)
    assert general.q_minus == F(1, 10) and general.q_plus == F(1, 5)
    assert general.likelihood is None


def test_eq12_is_the_binary_likelihood() -> None:
    """[[1 - q_minus, q_minus], [q_plus, 1 - q_plus]]: row y', column z'."""
    binary, _ = binary_pair()
    assert binary.cell(0).likelihood == ((F(9, 10), F(1, 10)), (F(1, 5), F(4, 5)))
    assert binary.observation_row(0) == (F(9, 10), F(1, 10))
    assert binary.observation_row(1) == (F(1, 5), F(4, 5))
    assert binary.cell(1).rest == ((HALF, HALF), (HALF, HALF))
    assert binary.states == (2, 2) and binary.observations == 2


def three_state_cell(**change: object) -> Monitoring:
    """One cell, three values, a three-level sensor (hand-computed below)."""
    fields: dict = {
        "x0": 0,
        "prior": [HALF, F(1, 4), F(1, 4)],
        "sensed": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
        "likelihood": [[1, 0, 0], [0, HALF, HALF], [0, HALF, HALF]],
    }
    fields.update(change)
    return Monitoring.general(grid_graph(1, 1), **fields)


def test_one_cell_one_step_by_hand() -> None:
    """z' tells y' = 0 apart from {1, 2} and nothing more: I(Y'; Z') = h(1/2) = ln 2."""
    spec = three_state_cell()
    assert not spec.is_binary and spec.states == (3,) and spec.observations == 3
    problem = spec.to_momdp()
    assert problem.domains == ((0, 1, 2),) and problem.observations == (0, 1, 2)
    info = mutual_information(problem, initial_belief(problem), 0)
    (arm,) = arms_from_monitoring(spec)
    assert info == arm.reward(arm.belief)
    assert abs(float(info) - 0.6931471805599453) < 1e-15
    # p(z') = (1/2, 1/4, 1/4); z' = 0 means y' = 0, z' = 1 or 2 leaves y' in {1, 2}
    after = (F(0), HALF, HALF)
    assert arm.sensed(arm.belief) == ((HALF, (1, 0, 0)), (F(1, 4), after), (F(1, 4), after))


def test_joint_momdp_of_cells_of_different_sizes() -> None:
    spec = Monitoring.general(
        grid_graph(2, 1),
        x0=0,
        prior=[[HALF, HALF], [F(1, 3)] * 3],
        sensed=[[[0, 1], [1, 0]], [[1, 0, 0], [0, 1, 0], [0, 0, 1]]],
        unsensed="same",
        likelihood=[[[1, 0, 0], [0, 1, 0]], [[1, 0, 0], [0, 1, 0], [0, 0, 1]]],
    )
    problem = spec.to_momdp()
    assert spec.joint_size == problem.size == 6
    assert problem.joint_values[4] == (1, 1)  # cell 0 slowest
    # sensing cell 1 from joint (1, 1): cell 0 rests by r_0 = w_0 (a swap), cell 1 stays
    assert dict(problem.transition[1][problem.index((1, 1))]) == {problem.index((0, 1)): 1}
    assert problem.prior == (F(1, 6),) * 6


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"prior": [HALF, HALF, HALF]}, "prior[0]"),
        ({"prior": [1]}, "prior[0]"),
        ({"sensed": [[1, 0, 0], [0, 1, 0]]}, "sensed[0]"),
        ({"sensed": [[1, 0, 0], [0, 1, 0], [0, HALF, 0]]}, "sensed[0][2]"),
        ({"likelihood": [[1], [1], [1]]}, "likelihood[0]"),
        ({"likelihood": [[1, 0], [0, 1], [0, 0]]}, "likelihood[0][2]"),
        ({"gamma": F(3, 2)}, "gamma"),
    ],
)
def test_malformed_cells_are_named(change: dict, field: str) -> None:
    with pytest.raises(ProblemError) as info:
        three_state_cell(**change)
    assert info.value.field == field


def test_binary_views_refuse_what_is_not_binary() -> None:
    spec = three_state_cell()
    assert spec.binary_obstacle() == ("states", "n = 3 in cell 0")
    with pytest.raises(ProblemError, match=r"^states: .*binary cells.*\(n = 3 in cell 0\)"):
        spec.require_binary("this checker", "use another")
    wide = three_state_cell(
        prior=[[HALF, HALF]],
        sensed=[[1, 0], [0, 1]],
        likelihood=[[1, 0, 0], [0, HALF, HALF]],
    )
    assert wide.binary_obstacle() == ("sensor.likelihood", "|Z| = 3")
    CASES["2x1-case1"].require_binary("anyone", "")  # binary: no error


def test_fast_side_refuses_n_state_cells_in_one_line() -> None:
    with pytest.raises(ValueError) as info:
        FactoredProblem.from_monitoring(three_state_cell())
    message = str(info.value)
    assert message.startswith("states: the fast planners take binary cells")
    assert "use mabsense exact / certify" in message and "\n" not in message


def test_with_prior_and_with_x0() -> None:
    binary, _ = binary_pair()
    moved = binary.with_prior([F(1, 2), (F(1, 5), F(4, 5))]).with_x0(0)
    assert moved.prior == (HALF, F(4, 5)) and moved.x0 == 0
    spec = three_state_cell()
    assert spec.with_prior([[0, 0, 1]]).prior == ((F(0), F(0), F(1)),)
    with pytest.raises(ProblemError, match="prior"):
        spec.with_prior([HALF])


def test_observation_row_names_the_cell_when_sensors_differ() -> None:
    spec = Monitoring.general(
        grid_graph(2, 1),
        x0=0,
        prior=[HALF, HALF],
        sensed=[[1, 0], [0, 1]],
        likelihood=[[[1, 0], [0, 1]], [[HALF, HALF], [HALF, HALF]]],
    )
    assert spec.observation_row(1, cell=1) == (HALF, HALF)
    with pytest.raises(ProblemError, match="name the cell"):
        spec.observation_row(0)
