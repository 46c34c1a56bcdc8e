"""`mabsense plan`: JSON output, trees, and exit code 2 on bad options."""

import json
from pathlib import Path

import networkx as nx
import pytest

from mabsense.cli import main
from mabsense.reference.problem_file import load
from mabsense.reference.relaxations import bounds

EXAMPLE = str(Path(__file__).parent / "problems" / "two_cells_case1.json")
KEYS = {
    "action",
    "value",
    "q_values",
    "belief_nodes",
    "action_nodes",
    "seconds",
    "warmup_seconds",
}
#: Wall-clock figures: the only keys two runs with one seed may differ in.
TIMES = {"seconds", "warmup_seconds"}


def plan_json(capsys: pytest.CaptureFixture, *argv: str) -> dict:
    assert main(["plan", EXAMPLE, "--json", *argv]) == 0
    return json.loads(capsys.readouterr().out)


def test_exhaustive_json_matches_the_exact_reference(capsys: pytest.CaptureFixture) -> None:
    out = plan_json(capsys, "-T", "2", "--planner", "exhaustive")
    assert set(out) >= KEYS
    exact = bounds(load(EXAMPLE).to_momdp(), horizon=2)
    assert out["value"] == pytest.approx(float(exact.V_star), abs=1e-9)
    assert out["action"] in exact.optimal_actions
    assert set(out["q_values"]) == {"0", "1"}
    for a, q in exact.q_values.items():
        assert out["q_values"][str(a)] == pytest.approx(float(q), abs=1e-9)


def test_pomcp_is_seeded(capsys: pytest.CaptureFixture) -> None:
    first = plan_json(capsys, "-T", "3", "--planner", "pomcp", "--sims", "500", "--seed", "4")
    again = plan_json(capsys, "-T", "3", "--planner", "pomcp", "--sims", "500", "--seed", "4")
    assert {k: v for k, v in first.items() if k not in TIMES} == {
        k: v for k, v in again.items() if k not in TIMES
    }


def test_tree_export(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = tmp_path / "tree.graphml"
    out = plan_json(capsys, "-T", "2", "--planner", "rtbss", "--bound", "pk", "--tree", str(path))
    g = nx.read_graphml(path)
    kinds = nx.get_node_attributes(g, "kind")
    assert sum(k == "belief" for k in kinds.values()) == out["belief_nodes"]


def test_text_output(capsys: pytest.CaptureFixture) -> None:
    assert main(["plan", EXAMPLE, "-T", "2", "--planner", "rtbss", "--bound", "none"]) == 0
    assert "belief nodes" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--planner", "exhaustive", "--bound", "pk"], "--bound applies to --planner rtbss"),
        (["--planner", "rtbss", "--sims", "10"], "--sims applies to --planner pomcp"),
        (["--planner", "rtbss", "--bound", "gittins"], "invalid choice"),
        (["--planner", "pomcp", "--sims", "0"], "must be at least 1"),
        (["--planner", "nonsense"], "invalid choice"),
        (["--planner", "exhaustive", "--max-nodes", "5"], "belief nodes for exhaustive search"),
    ],
)
def test_bad_options_exit_2(argv: list[str], message: str, capsys: pytest.CaptureFixture) -> None:
    try:
        code = main(["plan", EXAMPLE, "-T", "2", *argv])
    except SystemExit as exit_:
        code = exit_.code
    assert code == 2
    assert message in capsys.readouterr().err


def test_malformed_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(Path(EXAMPLE).read_text().replace('"1/20"', '"1/0"', 1))
    assert main(["plan", str(bad), "-T", "2", "--planner", "exhaustive"]) == 2
    assert "q_minus" in capsys.readouterr().err
