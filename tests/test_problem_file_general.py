"""Problem files in the general form (n-state cells, a |Z|-ary sensor; issue 18).

Read exactly, every malformed field named in one line, hypothesis-fuzzed as
tests/test_problem_file.py does for the binary form; a binary problem written in the
general form is the same problem as its p01/p11/q_minus/q_plus form.
"""

import copy
import json
from fractions import Fraction as F
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mabsense.cli import main
from mabsense.reference.domains import Monitoring
from mabsense.reference.factored import bounds
from mabsense.reference.problem_file import ProblemFileError, dumps, load, loads, loads_with_notes
from mabsense.reference.relaxations import bounds as joint_bounds
from mabsense.testing.strategies import cell_problems

BINARY = Path(__file__).parent / "problems" / "two_cells_case1.json"
#: tests/problems/two_cells_case1.json in the general form.
BINARY_GENERAL = {
    "domain": "monitoring",
    "grid": [2, 1],
    "x0": 0,
    "states": 2,
    "prior": [["9/10", "1/10"], ["17/20", "3/20"]],
    "sensed": {"transition": [[["4/5", "1/5"], ["0", "1"]], [["17/20", "3/20"], ["1/5", "4/5"]]]},
    "unsensed": "stationary",
    "sensor": {"likelihood": [["19/20", "1/20"], ["1/20", "19/20"]]},
    "gamma": "19/20",
}
#: Three-state cells on a 3 x 1 line with a three-level sensor.
VALID = {
    "domain": "monitoring",
    "grid": [3, 1],
    "x0": 1,
    "states": 3,
    "prior": [["1/2", "1/4", "1/4"], ["1/3", "1/3", "1/3"], ["1", "0", "0"]],
    "sensed": {"transition": [["9/10", "1/20", "1/20"], ["0", "4/5", "1/5"], ["0", "0", "1"]]},
    "unsensed": {"transition": [[1, 0, 0], ["1/10", "9/10", 0], [0, 0, 1]]},
    "sensor": {"likelihood": [["4/5", "3/20", "1/20"], [0.1, 0.8, 0.1], ["1/20", "3/20", "4/5"]]},
    "gamma": "9/10",
}


def test_reads_three_state_cells_exactly() -> None:
    p = loads(json.dumps(VALID))
    assert not p.is_binary and p.states == (3, 3, 3) and p.observations == 3
    assert p.prior[0] == (F(1, 2), F(1, 4), F(1, 4))
    assert p.cell(2).sensed[1] == (F(0), F(4, 5), F(1, 5))
    assert p.cell(1).rest[1] == (F(1, 10), F(9, 10), F(0))
    assert p.cell(0).likelihood[1] == (F(1, 10), F(4, 5), F(1, 10))
    assert all(type(v) is F for row in p.likelihood[0] for v in row)
    assert loads(dumps(p)) == p


def test_cells_of_different_sizes_and_per_cell_sensors() -> None:
    data = {
        **VALID,
        "states": [2, 3, 4],
        "prior": [["1", "0"], ["0", "1", "0"], ["1/4"] * 4],
        "sensed": {
            "transition": [
                [[1, 0], [0, 1]],
                [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
                [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
            ]
        },
        "unsensed": "same",
        "sensor": {
            "likelihood": [
                [["1/2", "1/2"], [0, 1]],
                [[1, 0], [0, 1], ["1/2", "1/2"]],
                [[1, 0], [1, 0], [0, 1], [0, 1]],
            ]
        },
    }
    p = loads(json.dumps(data))
    assert p.states == (2, 3, 4) and p.observations == 2
    assert p.cell(0).likelihood == ((F(1, 2), F(1, 2)), (F(0), F(1)))
    assert loads(dumps(p)) == p
    assert json.loads(dumps(p))["states"] == [2, 3, 4]


def test_binary_file_in_general_form_is_the_same_problem() -> None:
    """p01 = transition[0][1], p11 = transition[1][1], likelihood
    [[1 - q_minus, q_minus], [q_plus, 1 - q_plus]]: equal problems, the same MOMDP and
    the same exact values in both modes."""
    general, binary = loads(json.dumps(BINARY_GENERAL)), load(BINARY)
    assert general == binary and general.is_binary
    assert dumps(general) == dumps(binary)  # written in the binary form
    a, b = general.to_momdp(), binary.to_momdp()
    assert (a.transition, a.observation, a.prior) == (b.transition, b.observation, b.prior)
    for horizon in (1, 2, 3):
        assert bounds(general, None, horizon).values() == joint_bounds(b, horizon=horizon).values()


def test_a_binary_cell_with_its_own_sensor_stays_general() -> None:
    data = copy.deepcopy(BINARY_GENERAL)
    data["sensor"]["likelihood"] = [[["19/20", "1/20"], ["1/20", "19/20"]], [[1, 0], [0, 1]]]
    p = loads(json.dumps(data))
    assert not p.is_binary and p.states == (2, 2)
    assert p.binary_obstacle() == ("sensor.likelihood", "cells 0 and 1 have different sensors")
    assert loads(dumps(p)) == p


def edit(path: tuple, value: object) -> str:
    data = copy.deepcopy(VALID)
    target = data
    for key in path[:-1]:
        target = target[key]
    if value is DELETE:
        del target[path[-1]]
    else:
        target[path[-1]] = value
    return json.dumps(data)


DELETE = object()

BAD = [
    (("states",), 1, "states", "at least 2 states"),
    (("states",), [3, 3], "states", "expected 3 (one per cell)"),
    (("states",), [3, 1, 3], "states[1]", "at least 2 states"),
    (("states",), 1000, "states", "MAX_STATES"),
    (("states",), "3", "states", "expected an integer"),
    (("states",), [3, 2, 3], "prior[1]", "has 3 entries, expected 2 (n = 2 in cell 1)"),
    (("prior", 0), ["1/2", "1/4", "1/5"], "prior[0]", "sums to 19/20, not 1"),
    (("prior", 1), ["1/2", "1/2"], "prior[1]", "has 2 entries, expected 3"),
    (("prior", 2, 0), "-1", "prior[2][0]", "outside [0, 1]"),
    (("prior",), ["1/3", "1/3"], "prior", "has 2 entries, expected 3"),
    (("prior",), [["1/3", "1/3", "1/3"]], "prior", "expected 3 (one per cell)"),
    (("sensed", "transition", 1), ["0", "4/5", "1/10"], "sensed.transition[1]", "sums to 9/10"),
    (("sensed", "transition", 2), ["0", "1"], "sensed.transition[2]", "has 2 entries"),
    (("sensed", "transition"), [["1", "0", "0"]], "sensed.transition", "has 1 rows, expected 3"),
    (("sensed", "transition", 0, 0), "nan", "sensed.transition[0][0]", "not a finite number"),
    (("sensed", "p01"), "1/2", "sensed.p01", 'unknown key (expected "transition")'),
    (("sensed", "transition"), DELETE, "sensed.transition", "is missing"),
    (("unsensed",), {"transition": "same"}, "unsensed.transition", "expected a list"),
    (("unsensed",), "moving", "unsensed", '{"transition": ...}'),
    (("sensor", "likelihood", 2), ["0", "0", "0"], "sensor.likelihood[2]", "sums to 0, not 1"),
    (("sensor", "likelihood", 0), ["1"], "sensor.likelihood[0]", "|Z| = 1"),
    (("sensor", "likelihood", 1), ["1/2", "1/2"], "sensor.likelihood[1]", "|Z| is the same"),
    (("sensor", "likelihood"), [["1", "0"]] * 2, "sensor.likelihood", "has 2 rows, expected 3"),
    (("sensor", "model"), 1, "sensor.model", "unknown key"),
    (("sensor",), DELETE, "sensor", "is missing"),
    (("sensor",), [1], "sensor", 'expected {"likelihood": ...}'),
    (("q_minus",), "1/20", "q_minus", "belongs to the binary form"),
    (("gamma",), "3/2", "gamma", "outside [0, 1]"),
]


@pytest.mark.parametrize(
    ("path", "value", "field", "message"), BAD, ids=[b[2] + ":" + b[3] for b in BAD]
)
def test_malformed_general_files_name_the_field(path, value, field: str, message: str) -> None:
    with pytest.raises(ProblemFileError) as info:
        loads(edit(path, value))
    assert info.value.field == field
    assert str(info.value).startswith(f"{field}: ")
    assert message in str(info.value)
    assert "\n" not in str(info.value) and len(str(info.value)) < 300


def test_one_matrix_for_cells_of_different_sizes_is_refused() -> None:
    data = copy.deepcopy(VALID)
    data["states"] = [3, 2, 3]
    data["prior"][1] = ["1/2", "1/2"]
    with pytest.raises(ProblemFileError) as info:
        loads(json.dumps(data))
    assert info.value.field == "sensed.transition"
    assert "different numbers of states: give one entry per cell" in str(info.value)


def test_sensor_without_states_is_refused() -> None:
    data = json.loads(BINARY.read_text())
    data["sensor"] = {"likelihood": [[1, 0], [0, 1]]}
    with pytest.raises(ProblemFileError, match=r'^sensor: .*\(give "states"\)'):
        loads(json.dumps(data))


def test_cli_exits_2_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(edit(("prior", 0), ["1/2", "1/2", "1/2"]))
    assert main(["exact", str(bad), "-T", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "prior[0]: sums to 3/2, not 1" in err[0]


@settings(max_examples=40, deadline=None)
@given(cell_problems())
def test_round_trip(problem: Monitoring) -> None:
    assert loads(dumps(problem)) == problem
    q, notes = loads_with_notes(dumps(problem, {"horizon": 3}))
    assert q == problem and notes == {"horizon": 3}


json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-3, 5)
    | st.floats()
    | st.text(max_size=6)
    | st.sampled_from(["1/2", "1/3", "0", "1", "0.25", "stationary", "same", "1/0", "nan"]),
    lambda inner: (
        st.lists(inner, max_size=4)
        | st.dictionaries(st.sampled_from(["transition", "likelihood", "x"]), inner, max_size=2)
    ),
    max_leaves=16,
)
#: Paths into VALID where an edit lands: a key, or an entry of a matrix or a row.
paths = st.sampled_from(
    [
        ("states",),
        ("prior",),
        ("prior", 0),
        ("prior", 1, 2),
        ("sensed",),
        ("sensed", "transition"),
        ("sensed", "transition", 1),
        ("sensed", "transition", 2, 0),
        ("unsensed",),
        ("sensor",),
        ("sensor", "likelihood"),
        ("sensor", "likelihood", 0),
        ("sensor", "likelihood", 2, 1),
        ("gamma",),
        ("x0",),
        ("q_plus",),
    ]
)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(paths, json_values), max_size=3))
def test_random_edits_load_exactly_or_are_refused(edits: list) -> None:
    data = copy.deepcopy(VALID)
    for path, value in edits:
        target = data
        try:
            for key in path[:-1]:
                target = target[key]
            target[path[-1]] = value
        except (KeyError, IndexError, TypeError):
            continue  # an earlier edit removed the place
    try:
        problem = loads(json.dumps(data))
    except ProblemFileError as error:
        assert error.field
        assert str(error).startswith(error.field + ": ")
        assert "\n" not in str(error)
        return
    assert loads(dumps(problem)) == problem
    for i in range(problem.cells):
        cell = problem.cell(i)
        assert sum(cell.prior) == 1 and all(type(v) is F for v in cell.prior)
        assert all(sum(row) == 1 for k in (cell.sensed, cell.rest, cell.likelihood) for row in k)
