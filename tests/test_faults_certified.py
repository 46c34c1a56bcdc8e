"""Certified brackets that hold as printed, and the anytime planner's memory (issue 23 items
7 and 2).

Item 7: on degenerate files (q = 1/2, where every reward and V* are exactly 0 and the float
L came out above the float U, with gamma = 1) the anytime planner and the index policy
report L <= 0 <= U, as printed too; on a small gamma = 1 file L <= V* <= U against the
exact factored value (fast/search/certificate.py widens the float bracket by its
rounding allowance).  Item 2: the anytime planner and the index policy
at long horizons are refused by the size check (one line naming the field, exit 2) before
anything is allocated, under ``--max-memory``.
"""

import json
import re
import tracemalloc
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from mabsense.cli import main
from mabsense.fast.model.belief import Belief
from mabsense.fast.model.problem import FactoredProblem
from mabsense.fast.search.certificate import rounding_slack
from mabsense.fast.search.planners import plan
from mabsense.fast.search.settings import Anytime, Index
from mabsense.reference.factored import solve
from mabsense.reference.paper import paper_instance

PROBLEMS = Path(__file__).parent / "problems"
CASE1 = PROBLEMS / "paper_6x6_case1.json"
CASE2 = PROBLEMS / "paper_6x6_case2_medium.json"
#: Observations that inform nothing: p(z | y) = 1/2 for every y, so every reward and V* are
#: exactly 0 (eq. 10); the float rewards come out as +-1e-16, where the issue saw L > U.
HALF = {"q_minus": "1/2", "q_plus": "1/2"}


def _file(tmp_path: Path, name: str, **changes: object) -> Path:
    data = json.loads(CASE1.read_text())
    data.update(changes)
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


def _plan(capsys: pytest.CaptureFixture, *argv: str) -> tuple[dict, str]:
    """The JSON and the text of one ``plan`` call (two calls: --json, then the text)."""
    assert main(["plan", *argv, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert main(["plan", *argv]) == 0
    return out, capsys.readouterr().out


def _printed_bracket(text: str) -> tuple[float, float]:
    found = re.search(r"certified: L = (\S+) <= V\* <= U = (\S+),", text)
    assert found, text
    return float(found.group(1)), float(found.group(2))


@pytest.mark.parametrize("planner", [["anytime", "--bound", "whittle"], ["anytime"], ["index"]])
def test_zero_rewards_print_a_bracket_around_zero(
    tmp_path: Path, capsys: pytest.CaptureFixture, planner: list[str]
) -> None:
    """The issue printed "L = 0.0000000000 <= V* <= U = -0.0000000000, gap -5.21e-17"."""
    path = _file(tmp_path, "half.json", gamma="1", **HALF)
    out, text = _plan(capsys, str(path), "-T", "4", "--planner", *planner)
    assert out["lower"] < 0.0 < out["upper"]  # V* = 0, and the rounding allowance e > 0
    assert out["gap"] == out["upper"] - out["lower"] > 0.0
    assert out["upper"] - out["lower"] <= 2.1 * rounding_slack(4, out["upper"])
    lower, upper = _printed_bracket(text)
    assert lower <= 0.0 <= upper
    assert "U = -" not in text and "L = 0.0000000000" not in text  # rounded outward


@pytest.mark.parametrize("case", ["1", "2-medium"])
@pytest.mark.parametrize("seed", range(6))
def test_degenerate_brackets_hold(case: str, seed: int) -> None:
    """gamma = 1 and q = 1/2 on Section VI's 6 x 6 instances, at the prior and at two
    random beliefs (the search of these faults: 39 of 324 such runs had L > U before)."""
    spec = paper_instance(np.random.default_rng(seed), case, gamma=1.0, q=0.5)
    problem = FactoredProblem.from_monitoring(spec)
    rng = np.random.default_rng(seed)
    beliefs = [problem.initial_belief()]
    for _ in range(2):
        x = int(rng.integers(problem.cells))
        beliefs.append(Belief(x, rng.choice([0.0, 1.0, 0.5, 0.25], size=problem.cells)))
    for b in beliefs:
        for settings in (Anytime(), Anytime(bound="whittle"), Index()):
            d = plan(settings, problem, b, 4)
            lower, upper = d.stats["lower"], d.stats["upper"]
            assert lower <= 0.0 <= upper, (settings, lower, upper)  # V* = 0 exactly
            assert d.value == lower and d.stats["gap"] == upper - lower


def test_a_tight_bracket_holds_against_the_exact_value() -> None:
    """gamma = 1 at T = 3 on a small grid, where the gap closes: L <= V* <= U with V* the
    exact factored value, compared exactly (Fraction(float) is the float's value)."""
    spec = paper_instance(np.random.default_rng(4), "1", width=3, height=2, gamma=1.0)
    problem = FactoredProblem.from_monitoring(spec)
    exact = solve(spec, None, 3)
    for settings in (Anytime(), Anytime(bound="whittle"), Index()):
        d = plan(settings, problem, problem.initial_belief(), 3)
        assert Fraction(d.stats["lower"]) <= exact.value <= Fraction(d.stats["upper"])


@pytest.mark.parametrize("planner", ["anytime", "index"])
@pytest.mark.parametrize(
    ("problem", "horizon", "limit"),
    [
        (CASE2, "20", []),
        (CASE1, "20", ["--max-memory", "500M"]),
        (CASE1, "12", ["--max-memory", "5M"]),
    ],
    ids=["case2-T20", "case1-T20-500M", "case1-T12-5M"],
)
def test_long_horizons_are_refused_before_allocating(
    capsys: pytest.CaptureFixture, planner: str, problem: Path, horizon: str, limit: list[str]
) -> None:
    """The issue's "MemoryError: Unable to allocate 104. GiB" (6 x 6, T = 20): the compact
    arm trees are sized by the check, one line naming the horizon, exit 2, nothing
    allocated (tracemalloc sees numpy's allocations)."""
    tracemalloc.start()
    try:
        code = main(["plan", str(problem), "-T", horizon, "--planner", planner, *limit])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "horizon" in err and "--max-memory" in err
    assert horizon != "20" or "largest: compact arm trees" in err
    assert peak < 50 * 2**20


@pytest.mark.parametrize("case", ["1", "2-medium"])
def test_the_compact_trees_are_sized_by_their_definition(case: str) -> None:
    """The size check's steps per cell (graph distances from the action sets) give, at
    every cell of the agent, the nodes arms.py allocates (``arm_tree_nodes`` on the search
    model's distance table)."""
    from mabsense.fast.search import arms
    from mabsense.fast.search.limits import _steps_left

    problem = FactoredProblem.from_monitoring(
        paper_instance(np.random.default_rng(2), case, width=5, height=4)
    )
    horizon = 7
    dist = problem.search_model(horizon).dist
    left = _steps_left(problem, horizon)
    for x in range(problem.cells):
        steps = left[x][left[x] > 0].astype(int)
        nodes = sum((2**s - 1) if problem.stationary else (3**s - 1) // 2 for s in steps)
        assert nodes == arms.arm_tree_nodes(dist[x], horizon, problem.stationary)
