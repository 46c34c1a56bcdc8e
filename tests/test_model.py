"""MOMDP construction validates exactly and names the offending entry."""

from fractions import Fraction

import pytest

from mabsense.reference.model import MOMDP, ProblemError, check_problem

HALF = Fraction(1, 2)


def tiny(**change: object) -> MOMDP:
    """One internal state, one binary variable, one action that senses it."""
    fields: dict = {
        "states": (0,),
        "actions": {0: (0,)},
        "successor": {(0, 0): 0},
        "domains": ((0, 1),),
        "transition": {0: [[1, 0], [0, 1]]},
        "observations": (0, 1),
        "observation": {0: [["19/20", "1/20"], ["1/20", "19/20"]]},
        "discount": "19/20",
        "x0": 0,
        "prior": [HALF, HALF],
    }
    fields.update(change)
    return MOMDP(**fields)


def test_reads_numbers_exactly() -> None:
    p = tiny(observation={0: [[0.95, 0.05], [0.05, 0.95]]})
    assert p.observation[0][0] == ((0, Fraction(19, 20)), (1, Fraction(1, 20)))
    assert p.discount == Fraction(19, 20)
    assert type(p.prior[0]) is Fraction
    check_problem(p)


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"transition": {0: [[HALF, HALF], [HALF, Fraction(1, 3)]]}}, "transition[0][1]"),
        ({"transition": {0: [[Fraction(3, 2), -HALF], [0, 1]]}}, "transition[0][0][0]"),
        ({"transition": {0: [[1, 0]]}}, "transition[0]"),
        ({"transition": {}}, "transition[0]"),
        ({"observation": {0: [[float("nan"), 1], [0, 1]]}}, "observation[0][0][0]"),
        ({"prior": [HALF, Fraction(1, 3)]}, "prior"),
        ({"discount": Fraction(3, 2)}, "discount"),
        ({"discount": "x"}, "discount"),
        ({"actions": {0: ()}}, "actions[0]"),
        ({"successor": {(0, 0): 7}}, "successor[0, 0]"),
        ({"successor": {}}, "successor[0, 0]"),
        ({"x0": 3}, "x0"),
        ({"states": ()}, "states"),
        ({"domains": ((0, 1),) * 13}, "domains"),
    ],
)
def test_malformed_entries_are_named(change: dict, field: str) -> None:
    with pytest.raises(ProblemError) as info:
        tiny(**change)
    assert info.value.field == field
    assert str(info.value).startswith(field)


def test_sparse_and_dense_rows_agree() -> None:
    dense = tiny(transition={0: [[HALF, HALF], [0, 1]]})
    sparse = tiny(transition={0: [{0: HALF, 1: HALF}, {1: 1}]})
    assert dense.transition == sparse.transition


def test_joint_index() -> None:
    p = tiny(
        domains=((0, 1), (0, 1, 2)),
        transition={0: [[1 if i == j else 0 for j in range(6)] for i in range(6)]},
        observation={0: [[1, 0]] * 6},
        prior=[Fraction(1, 6)] * 6,
    )
    assert p.joint_values[4] == (1, 1)
    assert p.index((1, 1)) == 4
    assert p.size == 6
