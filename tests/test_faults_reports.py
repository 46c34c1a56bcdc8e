"""Honest reports from partial data (issue 10, reproduction 1).

A store interrupted part-way through its plan: ``mabsense report`` states the
coverage in each report's header, marks every figure computed from fewer records
than planned with "(n of N)", and rewrites the report of a case without records
(saying so) instead of leaving an older copy behind.
"""

import re
from pathlib import Path

import pytest

from mabsense.cli import main
from mabsense.fast.experiments.paper.cases import write_reports
from mabsense.fast.experiments.reports.coverage import coverage
from mabsense.fast.experiments.runs.decisions import run_tasks
from mabsense.fast.experiments.runs.plan import Plan, describe, tasks
from mabsense.fast.experiments.runs.store import DECISIONS, ResultStore

PLAN = Plan.make(case="all", beliefs=3, horizons=(1, 2, 3), pomcp_budgets=(10,), seed=4)
#: Cells of a table: "| a | b |" -> ["a", "b"].
CELLS = re.compile(r"\|\s*([^|]+?)\s*(?=\|)")


def partial_store(folder: Path, n: int) -> Path:
    """A store of PLAN whose run stopped after its first ``n`` tasks (all of config 1)."""
    store = ResultStore(folder / "results.sqlite")
    store.claim(DECISIONS, describe(PLAN))
    store.set_meta({"command": "mabsense reproduce (test)", "revision": "test", "full": False})
    run_tasks(tasks(PLAN)[:n], store, progress=False)
    store.close()
    return folder


def row_cells(text: str, label: str) -> list[str]:
    """The cells after the first column of the first table row labelled ``label``."""
    row = next(line for line in text.splitlines() if line.startswith(f"| {label} "))
    return CELLS.findall(row)[1:]


def test_partial_store_report_states_coverage_and_marks_figures(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    results = partial_store(tmp_path / "r", 2)
    reports = tmp_path / "rep"
    reports.mkdir()
    (reports / "case2.md").write_text("# an older report of Case 2\n\n95.0% agreement\n")
    assert main(["report", "--results", str(results), "--reports", str(reports)]) == 0
    assert "2 of 12 tasks are stored" in capsys.readouterr().err
    case1 = (reports / "case1.md").read_text()
    assert "Coverage: 2 of 3 tasks of this case stored (2 of 12 tasks of the plan)." in case1
    assert "**Partial results:**" in case1
    assert "3 initial beliefs per configuration" in case1  # the plan, stated as the plan
    for label in ("ours: action nodes (b, a)", "ours: belief nodes", "P_u greedy (paper)"):
        cells = row_cells(case1, label)
        assert len(cells) == 3 and all(c.endswith("(2 of 3)") for c in cells), cells
    assert not any("of 3)" in c for c in row_cells(case1, "paper (nodes expanded)"))
    case2 = (reports / "case2.md").read_text()
    assert "older report" not in case2
    assert "No records of Case 2 are stored yet (0 of 9 tasks)" in case2


def test_complete_store_report_has_no_marks(tmp_path: Path) -> None:
    plan = Plan.make(case="1", beliefs=2, horizons=(1, 2), pomcp_budgets=(10,), seed=4)
    store = ResultStore(tmp_path / "results.sqlite")
    store.claim(DECISIONS, describe(plan))
    run_tasks(tasks(plan), store, progress=False)
    records = store.records(plan)
    store.close()
    cover = coverage(records, plan)
    assert (cover.stored, cover.total) == (2, 2)
    (path,) = write_reports(records, {"plan": describe(plan)}, tmp_path / "rep", plan=plan)
    text = path.read_text()
    assert "Coverage: 2 of 2 tasks of this case stored" in text
    assert not re.search(r"\(\d+ of \d+\)", text)
    assert "Partial" not in text


def test_reproduce_reports_state_full_coverage(tmp_path: Path) -> None:
    argv = ["reproduce", "--case", "1", "--beliefs", "1", "--horizons", "1", "--quiet"]
    assert main([*argv, "--results", str(tmp_path)]) == 0
    assert (
        "Coverage: 1 of 1 tasks of this case stored"
        in (tmp_path / "reports" / "case1.md").read_text()
    )
