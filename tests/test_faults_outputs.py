"""Issue 23 items 1 and 2: every output path and every size is checked before any work.

Each case is a command the issue saw fail after its work (an "internal error") or run
without an answer; now it is refused with one line naming the option, exit code 2,
at once, and nothing is computed (the stores stay as they were).  An unwritable folder
is a read-only one made here, or for root (who writes in any mode) ``/proc/self``.
"""

import os
import stat
from collections.abc import Iterator
from pathlib import Path

import pytest

from mabsense.cli import main

PROBLEMS = Path(__file__).parent / "problems"
TWO = str(PROBLEMS / "two_cells_case1.json")
GRID = str(PROBLEMS / "grid6x6_case1.json")


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small stored reproduce run (Case 1, 2 beliefs, T = 1..2)."""
    folder = tmp_path_factory.mktemp("run")
    argv = ["reproduce", "--case", "1", "--beliefs", "2", "--horizons", "1-2", "--quiet"]
    assert main([*argv, "--results", str(folder), "--reports", str(folder / "reports")]) == 0
    return folder


@pytest.fixture
def unwritable(tmp_path: Path) -> Iterator[Path]:
    """A folder in which no file can be created (module docstring)."""
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        yield Path("/proc/self")
        return
    folder = tmp_path / "readonly"
    folder.mkdir()
    folder.chmod(stat.S_IRUSR | stat.S_IXUSR)
    try:
        yield folder
    finally:
        folder.chmod(stat.S_IRWXU)


def refused(capsys: pytest.CaptureFixture, argv: list[str], option: str) -> str:
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert "Traceback" not in err and "internal error" not in err, err
    line = err.splitlines()[-1]
    assert option in line and len(line) < 300, line
    return line


def stored_bytes(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.glob("*.sqlite")}


# -- item 1: outputs ------------------------------------------------------------------


def test_certify_reports_checked_before_certifying(
    run: Path, tmp_path: Path, unwritable: Path, capsys: pytest.CaptureFixture
) -> None:
    afile = tmp_path / "a-file"
    afile.write_text("x")
    before = stored_bytes(run)
    for reports in ("/proc/nope", str(afile), str(unwritable)):
        refused(capsys, ["certify", "--results", str(run), "--reports", reports], "--reports")
    assert stored_bytes(run) == before  # nothing certified, no certificates store made


def test_counterexamples_out_checked_before_the_search(
    run: Path, capsys: pytest.CaptureFixture
) -> None:
    argv = ["certify", "--results", str(run), "--counterexamples", "--out", "/proc/nope"]
    refused(capsys, argv, "--out")


def test_plan_trace_and_tree_checked_before_the_search(
    unwritable: Path, capsys: pytest.CaptureFixture
) -> None:
    anytime = ["plan", TWO, "-T", "3", "--planner", "anytime"]
    refused(capsys, [*anytime, "--trace", str(unwritable / "t.png")], "--trace")
    refused(capsys, [*anytime, "--trace", "/proc/t.png"], "--trace")
    exhaustive = ["plan", TWO, "-T", "3", "--planner", "exhaustive"]
    refused(capsys, [*exhaustive, "--tree", str(unwritable / "t.graphml")], "--tree")


def test_simulate_outputs_checked_before_the_episodes(
    tmp_path: Path, unwritable: Path, capsys: pytest.CaptureFixture
) -> None:
    afile = tmp_path / "a-file"
    afile.write_text("x")
    base = ["simulate", TWO, "--planner", "greedy", "-T", "1", "--steps", "3", "--quiet"]
    refused(capsys, [*base, "--results", str(unwritable / "r")], "--results")
    refused(capsys, [*base, "--results", str(afile)], "--results")
    results = ["--results", str(tmp_path / "sim")]
    refused(capsys, [*base, *results, "--gif", str(unwritable / "e.gif")], "--gif")
    refused(capsys, [*base, *results, "--report", "/proc/nope/r.md"], "--report")
    assert not (tmp_path / "sim").exists()


def test_reproduce_outputs_checked_before_the_run(
    tmp_path: Path, unwritable: Path, capsys: pytest.CaptureFixture
) -> None:
    afile = tmp_path / "a-file"
    afile.write_text("x")
    base = ["reproduce", "--case", "1", "--beliefs", "1", "--horizons", "1", "--quiet"]
    refused(capsys, [*base, "--results", str(unwritable / "r")], "--results")
    argv = [*base, "--results", str(tmp_path / "r"), "--reports", str(afile)]
    refused(capsys, argv, "--reports")
    assert not (tmp_path / "r" / "results.sqlite").exists()


# -- item 2: sizes --------------------------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "option"),
    [
        (["certify", GRID, "-T", "1000000000"], "horizon"),
        (["certify", GRID, "-T", "1000"], "horizon"),  # no OverflowError
        (["simulate", GRID, "--planner", "greedy", "-T", "1", "--steps", "1000000000"], "--steps"),
        (["simulate", GRID, "--planner", "greedy", "-T", "1", "--steps", "20000000"], "--steps"),
        (
            ["simulate", GRID, "--planner", "greedy", "-T", "1", "--episodes", "1000000000"],
            "--episodes",
        ),
        (["simulate", GRID, "--planner", "rtbss", "-T", "1000000000"], "horizon"),
        (["simulate", GRID, "--planner", "anytime", "-T", "50"], "horizon"),
        (["simulate", GRID, "--planner", "index", "-T", "50"], "horizon"),
        (["simulate", GRID, "--planner", "pomcp", "-T", "6", "--sims", "100000000"], "sims"),
        (
            ["simulate", GRID, "--planner", "greedy", "-T", "1", "--steps", "1000"]
            + ["--max-memory", "100K"],
            "--steps",
        ),
        (["reproduce", "--case", "1", "--beliefs", "1", "--episodes", "1000000000"], "--episodes"),
    ],
    ids=lambda v: " ".join(v[:1] + v[3:])[:60] if isinstance(v, list) else None,
)
def test_sizes_are_refused_before_work(
    argv: list[str], option: str, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    results = ["--results", str(tmp_path / "r")] if argv[0] != "certify" else []
    refused(capsys, [*argv, *results, *(["--quiet"] if argv[0] != "certify" else [])], option)
    assert not (tmp_path / "r").exists()


def test_a_long_episode_is_stored_in_bounded_rows(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The steps go to rows of at most STEPS_PER_ROW steps, and come back whole."""
    import json
    import sqlite3

    from mabsense.fast.simulate import episodes as ep

    argv = ["simulate", TWO, "--planner", "random", "-T", "1", "--steps", "25", "--json"]
    argv += ["--quiet"]
    assert main([*argv, "--results", str(tmp_path / "whole")]) == 0
    whole = json.loads(capsys.readouterr().out)
    monkeypatch.setattr(ep, "STEPS_PER_ROW", 10)
    assert main([*argv, "--results", str(tmp_path / "rows")]) == 0
    assert json.loads(capsys.readouterr().out) == whole
    db = sqlite3.connect(tmp_path / "rows" / "simulate.sqlite")
    rows = db.execute("SELECT data FROM items WHERE kind = ?", (ep.STEPS_KIND,)).fetchall()
    db.close()
    assert sorted(len(json.loads(d)["steps"]) for (d,) in rows) == [5, 10, 10]
