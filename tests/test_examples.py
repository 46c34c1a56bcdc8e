"""examples/: every problem file loads, and ``mabsense exact`` solves each one at T = 3.

The files are those a user starts from (docs/guide/problem_files.md): three-state cells
with a three-level sensor, per-cell confusion matrices, and the paper's binary case in
the general form.  ``mabsense certify`` must agree with ``mabsense exact`` on them.
"""

import json
from pathlib import Path

import pytest

from mabsense.cli import main
from mabsense.reference.certify.certificate import Enclosure
from mabsense.reference.exact import InfoNumber
from mabsense.reference.factored.limits import tree_size
from mabsense.reference.factored.model import FactoredModel
from mabsense.reference.problem_file import dumps, load, load_with_notes, loads

FOLDER = Path(__file__).resolve().parents[1] / "examples"
FILES = sorted(FOLDER.glob("*.json"))
HORIZON = 3
#: "Small" = solved by the exact factored mode in seconds: V*'s tree at T = 3 below this.
SMALL = 5000


def test_the_examples_cover_the_general_form() -> None:
    problems = {path.name: load(path) for path in FILES}
    assert any(p.states == (3,) * p.cells and p.observations == 3 for p in problems.values())
    per_cell = [p for p in problems.values() if p.likelihood and len(set(p.likelihood)) > 1]
    assert per_cell, "an example with a confusion matrix per cell"
    assert any(
        p.is_binary and '"states"' in path.read_text()
        for path, p in zip(FILES, problems.values(), strict=True)
    ), "the binary paper case in the general form"


@pytest.mark.parametrize("path", FILES, ids=[p.name for p in FILES])
def test_example_loads_and_is_solved_exactly(path: Path, capsys: pytest.CaptureFixture) -> None:
    problem, notes = load_with_notes(path)
    assert notes.get("about")
    form = "general" if '"states"' in path.read_text() else "auto"
    assert loads(dumps(problem, notes, form)) == problem
    model = FactoredModel.from_monitoring(problem)
    if tree_size(model, problem.x0, HORIZON) > SMALL:
        pytest.skip("not a small example")
    assert main(["exact", str(path), "-T", str(HORIZON), "--json"]) == 0
    exact = json.loads(capsys.readouterr().out)
    assert all(exact["inequalities"][k] for k in ("V_greedy <= V_star", "V_star <= V_k_star"))
    assert main(["certify", str(path), "-T", str(HORIZON), "--json"]) == 0
    cert = json.loads(capsys.readouterr().out)
    assert cert["complete"] and cert["optimal_actions"] == exact["optimal_actions"]
    v_star = InfoNumber.parse(exact["V_star"]["exact"])
    assert Enclosure.from_json(cert["V_star"]).contains(v_star)
