"""Experiments: deterministic records with any number of workers, resumable store."""

import sqlite3
from collections.abc import Callable
from pathlib import Path

import pytest

from mabsense.cli import main
from mabsense.fast.experiments.runs.decisions import run_task, run_tasks
from mabsense.fast.experiments.runs.plan import Plan, tasks
from mabsense.fast.experiments.runs.store import ResultStore

#: Minutes rather than seconds: outside the quick suite (pytest -m "not slow"); CI runs it.
pytestmark = pytest.mark.slow

PLAN = Plan.make(beliefs=3, horizons=(1, 2, 3), pomcp_budgets=(10, 100), seed=7)


def timeless(records: list[dict]) -> list[dict]:
    """Records without the wall-clock field (the only one that may differ)."""
    return [{k: v for k, v in r.items() if k != "seconds"} for r in records]


def run(tmp_path: Path, name: str, **options: object) -> list[dict]:
    store = ResultStore(tmp_path / name / "results.sqlite")
    run_tasks(tasks(PLAN), store, progress=False, **options)
    records = store.records(PLAN)
    store.close()
    return records


def test_plan_sizes() -> None:
    default, full = Plan.make(), Plan.make(full=True)
    assert (default.beliefs, default.horizons, default.pomcp_budgets) == (
        100,
        (1, 2, 3, 4, 5),
        (10, 100, 1000),
    )
    assert (full.beliefs, full.horizons, full.pomcp_budgets) == (
        1000,
        (1, 2, 3, 4, 5, 6),
        (10, 100, 1000, 10000),
    )
    assert (default.occupancy, full.occupancy) == (2, 10)
    with pytest.raises(ValueError, match="case"):
        Plan.make(case="3")
    assert Plan.make(beliefs=1).occupancy == 1  # at most every belief


def test_the_first_instances_carry_exact_occupancy_brackets(tmp_path: Path) -> None:
    """A plan brackets the occupancy LP exactly on its first instances at T <= 4: the
    store counts a task as done only with its brackets, and every bracket is certified
    to hold V* (the LP is an upper bound) with lower <= upper."""
    from mabsense.fast.experiments.runs.plan import OCCUPANCY_UP_TO

    plan = Plan.make(case="2", beliefs=2, horizons=(1, 2, 5), seed=7)
    todo = tasks(plan)
    assert [t.occupancy for t in todo] == [(1, 2), (1, 2)] * 3
    assert plan.occupancy_horizons == tuple(t for t in (1, 2) if t <= OCCUPANCY_UP_TO)
    store = ResultStore(tmp_path / "r" / "results.sqlite")
    store.add(run_task(todo[0]))  # the records alone: not done
    assert not store.done(todo[0]) and todo[0] in store.todo(plan)
    run_tasks(todo, store, progress=False)
    assert store.todo(plan) == []
    brackets = store.occupancy(plan)
    assert {(b["config"], b["instance"], b["horizon"]) for b in brackets} == {
        (c, i, t) for c in plan.configs for i in (0, 1) for t in (1, 2)
    }
    for b in brackets:
        assert b["valid"] and b["lower_gap"] <= b["upper_gap"] and b["upper_gap"] >= 0
        if b["horizon"] == 1:  # one decision: the LP is exact (its optimum is max_a R)
            assert not b["exceeds"] and abs(b["upper_gap"]) < 1e-12
    store.close()


def test_records_are_complete_and_scored(tmp_path: Path) -> None:
    records = run(tmp_path, "one")
    per_task = {t.config: len(t.planners) for t in tasks(PLAN)}
    assert len(records) == sum(3 * 3 * n for n in per_task.values())
    for r in records:
        assert r["loss"] >= -1e-12
        assert r["agree"] == (r["q_star"] >= r["v_star"] - 1e-9)
        if r["planner"] == "exhaustive":
            assert r["value"] == r["v_star"]


def test_same_records_with_two_local_workers(tmp_path: Path) -> None:
    assert timeless(run(tmp_path, "one")) == timeless(run(tmp_path, "two", workers=2))


def test_same_records_on_a_dask_cluster(tmp_path: Path, dask_cluster: Callable) -> None:
    with dask_cluster() as cluster:
        dask = run(tmp_path, "dask", scheduler=cluster.scheduler_address)
    assert timeless(run(tmp_path, "one")) == timeless(dask)


def test_interrupted_run_resumes(tmp_path: Path) -> None:
    store = ResultStore(tmp_path / "r" / "results.sqlite")
    todo = tasks(PLAN)
    run_tasks(todo[:2], store, progress=False)  # "interrupted" after two tasks
    assert [store.done(t) for t in todo] == [True, True] + [False] * (len(todo) - 2)
    run_tasks([t for t in todo if not store.done(t)], store, progress=False)
    assert all(store.done(t) for t in todo)
    assert timeless(store.records(PLAN)) == timeless(run(tmp_path, "fresh"))
    store.close()


def test_reproduce_then_report_from_stored_results(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    results, reports = tmp_path / "results", tmp_path / "reports"
    argv = [
        "reproduce",
        "--beliefs",
        "2",
        "--horizons",
        "1-2",
        "--seed",
        "3",
        "--quiet",
        "--results",
        str(results),
        "--reports",
        str(reports),
    ]
    assert main(argv) == 0
    first = (reports / "case1.md").read_text()
    assert "Table I" in first and "--seed 3" in first
    assert (reports / "case2.md").exists()
    assert (reports / "figures" / "case1_fig1_nodes.png").stat().st_size > 0
    (reports / "case1.md").unlink()
    assert main(["report", "--results", str(results), "--reports", str(reports)]) == 0
    assert (reports / "case1.md").read_text() == first
    # a second run finds every task stored and computes nothing
    (count,) = (
        sqlite3.connect(results / "results.sqlite")
        .execute("SELECT COUNT(*) FROM records")
        .fetchone()
    )
    capsys.readouterr()
    assert main(argv) == 0
    n = len(tasks(Plan.make(beliefs=2, horizons=(1, 2), seed=3)))
    assert f"{n} of {n} tasks already stored" in capsys.readouterr().err
    (again,) = (
        sqlite3.connect(results / "results.sqlite")
        .execute("SELECT COUNT(*) FROM records")
        .fetchone()
    )
    assert again == count > 0


def test_bad_options_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    results = str(tmp_path / "results")
    base = [
        "reproduce",
        "--beliefs",
        "1",
        "--horizons",
        "1",
        "--quiet",
        "--results",
        results,
        "--reports",
        str(tmp_path / "reports"),
    ]
    assert main(base) == 0
    assert main([*base, "--seed", "99"]) == 2  # the store holds another seed
    assert "holds records of seed" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        main(["reproduce", "--horizons", "0-2"])
    assert info.value.code == 2
    assert main(["report", "--results", str(tmp_path / "nothing")]) == 2
