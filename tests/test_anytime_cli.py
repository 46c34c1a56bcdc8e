"""`mabsense plan --planner anytime|index`: JSON keys, tree, trace, and exit code 2."""

from __future__ import annotations

import json
from pathlib import Path

import networkx as nx
import pytest

import mabsense
from mabsense.cli import main
from mabsense.reference.problem_file import load
from mabsense.reference.value_iteration import solve

EXAMPLE = str(Path(__file__).parent / "problems" / "two_cells_case1.json")


def plan_json(capsys: pytest.CaptureFixture, *argv: str) -> dict:
    assert main(["plan", EXAMPLE, "--json", *argv]) == 0
    return json.loads(capsys.readouterr().out)


def test_anytime_json_is_certified(capsys: pytest.CaptureFixture) -> None:
    out = plan_json(capsys, "-T", "3", "--planner", "anytime")
    exact = solve(load(EXAMPLE).to_momdp(), None, 3)
    assert out["value"] == pytest.approx(float(exact.value), abs=1e-9)
    assert out["action"] in exact.optimal_actions
    assert out["lower"] == out["value"]
    assert out["upper"] - out["lower"] == pytest.approx(out["gap"])
    assert out["gap"] <= 1e-9
    assert out["stopped"] in ("gap", "closed")
    assert out["settings"]["bound"] == "whittle-k"


def test_anytime_options(capsys: pytest.CaptureFixture) -> None:
    out = plan_json(capsys, "-T", "3", "--planner", "anytime", "--gap", "10", "--policy", "index")
    assert (out["stopped"], out["action_nodes"], out["settings"]["policy"]) == ("gap", 0, "index")
    out = plan_json(capsys, "-T", "3", "--planner", "anytime", "--max-nodes", "1")
    assert (out["stopped"], out["belief_nodes"]) == ("max_nodes", 1)
    out = plan_json(capsys, "-T", "3", "--planner", "anytime", "--time-limit", "5")
    assert out["settings"]["time_limit"] == 5.0
    out = plan_json(capsys, "-T", "3", "--planner", "anytime", "--relative-gap", "0.5")
    assert out["stopped"] == "gap" and out["gap"] <= 0.5 * out["upper"]


def test_index_json(capsys: pytest.CaptureFixture) -> None:
    out = plan_json(capsys, "-T", "3", "--planner", "index", "--lookahead", "2")
    v_star = float(solve(load(EXAMPLE).to_momdp(), None, 3).value)
    assert out["lower"] == out["value"] <= v_star + 1e-9 <= out["upper"] + 2e-9
    assert out["settings"] == {"lookahead": 2, "bound": "whittle-k", "trees": "auto"}


def test_tree_and_trace(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    tree, trace = tmp_path / "tree.graphml", tmp_path / "trace.png"
    out = plan_json(
        capsys, "-T", "3", "--planner", "anytime", "--tree", str(tree), "--trace", str(trace)
    )
    g = nx.read_graphml(tree)
    kinds = nx.get_node_attributes(g, "kind")
    assert sum(k == "belief" for k in kinds.values()) == out["belief_nodes"]
    assert g.nodes["0"]["upper"] == pytest.approx(out["upper"])
    assert trace.read_bytes()[:4] == b"\x89PNG"
    out = plan_json(capsys, "-T", "3", "--planner", "index", "--tree", str(tree))
    assert nx.read_graphml(tree).number_of_nodes() == out["belief_nodes"] + out["action_nodes"]


def test_text_output(capsys: pytest.CaptureFixture) -> None:
    assert main(["plan", EXAMPLE, "-T", "2", "--planner", "anytime"]) == 0
    assert "certified: L = " in capsys.readouterr().out


def test_python_api() -> None:
    problem = mabsense.FactoredProblem.from_monitoring(mabsense.load(EXAMPLE))
    for settings in (mabsense.Anytime(gap=1e-6), mabsense.Index()):
        d = mabsense.plan(settings, problem, problem.initial_belief(), 3)
        assert d.stats["lower"] <= d.stats["upper"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--planner", "anytime", "--gap", "-1"], "expected a finite number >= 0"),
        (["--planner", "anytime", "--gap", "nan"], "expected a finite number >= 0"),
        (["--planner", "anytime", "--time-limit", "0"], "expected a finite number > 0"),
        (["--planner", "anytime", "--relative-gap", "-0.1"], "expected a finite number >= 0"),
        (["--planner", "anytime", "--bound", "pk"], "valid upper bound"),
        (["--planner", "index", "--bound", "none"], "valid upper bound"),
        (["--planner", "anytime", "--sims", "5"], "--sims applies to --planner pomcp"),
        (["--planner", "rtbss", "--gap", "0.1"], "--gap applies to --planner anytime"),
        (["--planner", "rtbss", "--trace", "t.png"], "--trace applies to --planner anytime"),
        (["--planner", "index", "--policy", "index"], "--policy applies to --planner anytime"),
        (["--planner", "anytime", "--lookahead", "2"], "--lookahead applies to the index policy"),
        (["--planner", "index", "--lookahead", "13"], "lookahead: must be in 1..12"),
        (["--planner", "anytime", "--trace", "t.txt"], "--trace: expected a file ending in"),
        (["--planner", "anytime", "--trace", "no/such/dir/t.png"], "does not exist"),
        (["--planner", "pomcp", "--max-nodes", "9"], "--max-nodes applies to"),
        (["--planner", "anytime", "--policy", "random"], "invalid choice"),
    ],
)
def test_bad_options_exit_2(argv: list[str], message: str, capsys: pytest.CaptureFixture) -> None:
    try:
        code = main(["plan", EXAMPLE, "-T", "2", *argv])
    except SystemExit as exit_:
        code = exit_.code
    assert code == 2
    assert message in capsys.readouterr().err
