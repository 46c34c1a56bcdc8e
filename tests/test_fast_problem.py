"""FactoredProblem: the same arrays from a Monitoring, a file and a MOMDP; refusals."""

import dataclasses
from fractions import Fraction as F
from pathlib import Path

import numpy as np
import pytest

from mabsense.fast.model.problem import FactoredProblem, NotFactoredError
from mabsense.reference.domains import Monitoring, grid_graph
from mabsense.reference.model import MOMDP
from mabsense.reference.problem_file import load
from mabsense.reference.relaxations import relaxed_actions, universal_relaxation
from tests.cases import CASES, case_ids

PROBLEMS = Path(__file__).parent / "problems"
FIELDS = ("prior", "sensed", "rest", "actions")


def same(a: FactoredProblem, b: FactoredProblem) -> bool:
    arrays = all(np.array_equal(getattr(a, f), getattr(b, f)) for f in FIELDS)
    scalars = (a.q_minus, a.q_plus, a.gamma, a.x0, a.stationary)
    return arrays and scalars == (b.q_minus, b.q_plus, b.gamma, b.x0, b.stationary)


@pytest.mark.parametrize("name", case_ids())
def test_monitoring_and_momdp_give_the_same_arrays(name: str) -> None:
    spec = CASES[name]
    fp = FactoredProblem.from_monitoring(spec)
    assert same(fp, FactoredProblem.from_momdp(spec.to_momdp()))
    assert fp.stationary == (spec.unsensed == "stationary")
    for x in range(spec.cells):
        assert fp.action_set(x) == spec.actions(x)


def test_from_file_reads_the_issue_example() -> None:
    fp = FactoredProblem.from_file(PROBLEMS / "two_cells_case1.json")
    assert same(fp, FactoredProblem.from_monitoring(load(PROBLEMS / "two_cells_case1.json")))
    assert fp.prior.tolist() == [0.1, 0.15]
    assert fp.sensed.tolist() == [[0.2, 1.0], [0.15, 0.8]]
    assert fp.stationary
    assert (fp.q_minus, fp.q_plus, fp.gamma) == (0.05, 0.05, 0.95)


def test_arrays_are_read_only() -> None:
    fp = FactoredProblem.from_monitoring(CASES["2x1-case1"])
    with pytest.raises(ValueError):
        fp.prior[0] = 0.5


@pytest.mark.parametrize("k", [0, 1, 2])
def test_relaxed_action_sets_match_the_reference(k: int) -> None:
    spec = CASES["3x2-case1"]
    fp, momdp = FactoredProblem.from_monitoring(spec), spec.to_momdp()
    for x in range(spec.cells):
        assert fp.relaxed_actions(x, k) == relaxed_actions(momdp, x, k)
    assert fp.relaxed_actions(0) == tuple(range(spec.cells))


def path2(**overrides: object) -> MOMDP:
    """A 2-cell MOMDP with one field replaced (to break one condition)."""
    momdp = Monitoring.from_graph(
        grid_graph(2, 1), x0=0, prior=[F(1, 4), F(1, 2)], sensed=[(F(1, 5), F(4, 5))] * 2
    ).to_momdp()
    return dataclasses.replace(momdp, **overrides)


def test_refuses_a_correlated_prior() -> None:
    with pytest.raises(NotFactoredError, match="prior"):
        FactoredProblem.from_momdp(path2(prior=(F(1, 2), F(0), F(0), F(1, 2))))


def test_refuses_transitions_that_couple_cells() -> None:
    momdp = path2()
    # under action 0, Y_1 copies Y_0: p(y' | y) depends on y_0 for cell 1
    coupled = [{(y >> 1) * 3: F(1)} for y in range(4)]
    with pytest.raises(NotFactoredError, match="couples cells"):
        FactoredProblem.from_momdp(path2(transition={0: coupled, 1: momdp.transition[1]}))


def freeze_last_cell(rows: tuple) -> list[dict[int, F]]:
    """Transition rows with the last cell (lowest bit) kept still, the others as given."""
    out = []
    for y, row in enumerate(rows):
        kept = {y2: p for y2, p in row if (y2 & 1) == (y & 1)}
        total = sum(kept.values(), F(0))
        out.append({y2: p / total for y2, p in kept.items()})
    return out


def test_refuses_a_rest_chain_that_depends_on_the_action() -> None:
    momdp = Monitoring.from_graph(
        grid_graph(3, 1),
        x0=0,
        prior=[F(1, 2)] * 3,
        sensed=[(F(1, 5), F(4, 5))] * 3,
        unsensed="same",
    ).to_momdp()
    # cell 2 stays put under action 0 but moves by w_2 under action 1
    transition = {**momdp.transition, 0: freeze_last_cell(momdp.transition[0])}
    with pytest.raises(NotFactoredError, match="different chains"):
        FactoredProblem.from_momdp(dataclasses.replace(momdp, transition=transition))


def test_refuses_an_observation_of_another_cell() -> None:
    # under action 0 the sensor reads y'_1 instead of y'_0
    wrong = [
        ((0, F(19, 20)), (1, F(1, 20))) if not (y & 1) else ((0, F(1, 20)), (1, F(19, 20)))
        for y in range(4)
    ]
    momdp = path2()
    with pytest.raises(NotFactoredError, match="depends on more than"):
        FactoredProblem.from_momdp(path2(observation={0: wrong, 1: momdp.observation[1]}))


def test_refuses_non_binary_cells_and_other_layouts() -> None:
    with pytest.raises(NotFactoredError, match="binary"):
        FactoredProblem.from_momdp(
            MOMDP(
                states=(0,),
                actions={0: (0,)},
                successor={(0, 0): 0},
                domains=((0, 1, 2),),
                transition={0: [{0: F(1)}, {1: F(1)}, {2: F(1)}]},
                observations=(0, 1),
                observation={0: [(F(1), F(0)), (F(0), F(1)), (F(1, 2), F(1, 2))]},
                discount=F(1, 2),
                x0=0,
                prior=(F(1, 3),) * 3,
            )
        )
    with pytest.raises(NotFactoredError, match="states"):
        FactoredProblem.from_momdp(universal_relaxation(path2()))


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("prior", [0.5, 1.5], "prior"),
        ("sensed", [[0.1, 0.9]], "sensed"),
        ("actions", [[0, 1], [1, 0]], "sorted"),
        ("actions", [[0, -1], [-1, 1]], "padded"),
        ("x0", 2, "x0"),
    ],
)
def test_validates_its_arrays(field: str, value: object, match: str) -> None:
    good = dict(
        prior=[0.5, 0.5],
        sensed=[[0.1, 0.9], [0.1, 0.9]],
        rest=[[0.0, 1.0], [0.0, 1.0]],
        q_minus=0.05,
        q_plus=0.05,
        gamma=0.9,
        actions=[[0, 1], [0, 1]],
        x0=0,
    )
    with pytest.raises(ValueError, match=match):
        FactoredProblem(**{**good, field: value})
