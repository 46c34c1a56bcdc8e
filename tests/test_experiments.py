"""Experiments: deterministic records with any number of workers, resumable store."""

import sqlite3
from pathlib import Path

import pytest

from mabsense.cli import main
from mabsense.fast.experiments.plan import Plan, tasks
from mabsense.fast.experiments.runner import run_tasks
from mabsense.fast.experiments.store import ResultStore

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
    assert (default.occupancy_beliefs, full.occupancy_beliefs) == (None, 250)
    with pytest.raises(ValueError, match="case"):
        Plan.make(case="3")
    with pytest.raises(ValueError, match="occupancy_beliefs"):
        Plan.make(occupancy_beliefs=-1)
    assert Plan.make(beliefs=5, occupancy_beliefs=9).occupancy_beliefs is None  # all of them


def test_occupancy_on_the_first_beliefs_only(tmp_path: Path) -> None:
    """A plan with occupancy_beliefs=1 runs rtbss-occupancy on instance 0 only; the store
    counts its tasks as done, its records as the plan's, and the reports as complete."""
    from mabsense.fast.experiments.reports import coverage

    plan = Plan.make(case="2", beliefs=2, horizons=(1, 2), occupancy_beliefs=1, seed=7)
    todo = tasks(plan)
    assert [("rtbss-occupancy" in t.planners) for t in todo] == [True, False] * 3
    store = ResultStore(tmp_path / "r" / "results.sqlite")
    run_tasks(todo, store, progress=False)
    assert store.todo(plan) == []
    records = store.records(plan)
    occupancy = {(r["config"], r["instance"]) for r in records if r["planner"] == "rtbss-occupancy"}
    assert occupancy == {(c, 0) for c in plan.configs}
    cover = coverage(records, plan)
    assert (cover.stored, cover.total) == (6, 6)
    assert plan.planned("rtbss-occupancy") == 1 and plan.planned("exhaustive") == 2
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


def test_same_records_on_a_dask_cluster(tmp_path: Path) -> None:
    import distributed  # the dask extra, which the test command installs (no skip)

    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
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
