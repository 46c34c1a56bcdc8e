"""Problem files: read exactly, refuse malformed input naming the field."""

import copy
import json
from fractions import Fraction as F
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mabsense.reference.domains import Monitoring
from mabsense.reference.problem_file import ProblemFileError, dumps, load, loads, loads_with_notes
from mabsense.testing.strategies import monitoring_problems

EXAMPLE = Path(__file__).parent / "problems" / "two_cells_case1.json"
VALID = json.loads(EXAMPLE.read_text())


def test_example_is_read_exactly() -> None:
    p = load(EXAMPLE)
    assert p.prior == (F(1, 10), F(3, 20))
    assert p.sensed == ((F(1, 5), F(1)), (F(3, 20), F(4, 5)))
    assert p.unsensed == "stationary"
    assert (p.q_minus, p.q_plus, p.gamma) == (F(1, 20), F(1, 20), F(19, 20))
    assert p.neighbors == ((1,), (0,))
    assert p.grid == (2, 1)


def test_json_numbers_are_read_through_their_decimal_text() -> None:
    text = EXAMPLE.read_text().replace('"q_plus": "1/20"', '"q_plus": 0.05')
    text = text.replace('"gamma": "19/20"', '"gamma": 9.5e-1')
    p = loads(text)
    assert p.q_plus == F(1, 20)
    assert p.gamma == F(19, 20)
    assert type(p.q_plus) is F


def test_graph_and_broadcast_numbers() -> None:
    data = copy.deepcopy(VALID)
    del data["grid"]
    data["graph"] = {"nodes": [0, 1], "edges": [[0, 1]]}
    data["sensed"] = {"p01": "1/5", "p11": 1}
    data["unsensed"] = {"p01": ["1/10", "1/10"], "p11": 0.9}
    p = loads(json.dumps(data))
    assert p.neighbors == ((1,), (0,))
    assert p.sensed == ((F(1, 5), F(1)),) * 2
    assert p.unsensed == ((F(1, 10), F(9, 10)),) * 2
    assert p.grid is None


@settings(max_examples=30, deadline=None)
@given(monitoring_problems(cells=(1, 4)))
def test_round_trip(problem: Monitoring) -> None:
    assert loads(dumps(problem)) == problem
    q, notes = loads_with_notes(dumps(problem, {"horizon": 2}))
    assert q == problem
    assert notes == {"horizon": 2}


def mutate(path: tuple, value: object) -> str:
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
    (("prior", 0), "1/0", "prior[0]"),
    (("prior", 1), 1.5, "prior[1]"),
    (("prior",), ["1/2"], "prior"),
    (("prior",), {"p": 1}, "prior"),
    (("sensed", "p11", 0), "nan", "sensed.p11[0]"),
    (("sensed", "p01"), DELETE, "sensed.p01"),
    (("sensed", "p02"), 1, "sensed.p02"),
    (("unsensed",), "moving", "unsensed"),
    (("q_minus",), -0.1, "q_minus"),
    (("q_plus",), None, "q_plus"),
    (("gamma",), "19/20/2", "gamma"),
    (("gamma",), DELETE, "gamma"),
    (("x0",), 2, "x0"),
    (("x0",), True, "x0"),
    (("x0",), 0.5, "x0"),
    (("grid",), [2, 0], "grid"),
    (("grid",), [100000, 100000], "grid"),
    (("grid",), [2], "grid"),
    (("domain",), "rocksample", "domain"),
    (("colour",), "blue", "colour"),
    (("notes",), [1], "notes"),
]


@pytest.mark.parametrize(("path", "value", "field"), BAD, ids=[b[2] for b in BAD])
def test_malformed_files_name_the_field(path: tuple, value: object, field: str) -> None:
    with pytest.raises(ProblemFileError) as info:
        loads(mutate(path, value))
    assert info.value.field == field
    assert str(info.value).startswith(f"{field}: ")


@pytest.mark.parametrize(
    "text",
    [
        "",
        "[1]",
        "{",
        '{"domain": "monitoring", "q_plus": NaN}',
        '{"gamma": Infinity}',
        '{"a": 1, "a": 2}',
        "__import__('os').system('true')",
        '"\\ud800"',
    ],
)
def test_unreadable_files(text: str) -> None:
    with pytest.raises(ProblemFileError):
        loads(text)


def test_unreadable_path(tmp_path: Path) -> None:
    with pytest.raises(ProblemFileError, match="file: cannot read"):
        load(tmp_path / "missing.json")


json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers()
    | st.floats()
    | st.text(max_size=8)
    | st.sampled_from(["1/2", "0.05", "stationary", "same", "1/0", "nan"]),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=12,
)
keys = st.sampled_from([*sorted(VALID), "graph", "notes", "x"])


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(keys, json_values), max_size=4), st.booleans())
def test_random_files_load_exactly_or_are_refused(edits: list, start_valid: bool) -> None:
    data = copy.deepcopy(VALID) if start_valid else {}
    for key, value in edits:
        data[key] = value
    text = json.dumps(data)
    try:
        problem = loads(text)
    except ProblemFileError as error:
        assert error.field
        assert str(error).startswith(error.field + ": ")
        return
    assert loads(dumps(problem)) == problem
    for value in problem.prior:
        assert type(value) is F
