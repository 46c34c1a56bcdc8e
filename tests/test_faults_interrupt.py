"""Fault injection: Ctrl-C during the commands that take --workers (issue 10, reproduction 3;
issue 23 item 4: ``reproduce``, ``certify --results``, ``simulate --compare``).

One or two SIGINTs, with one or two workers: the run stops without a traceback,
keeps every finished task, prints the command that resumes, leaves no worker
behind, and the resumed store equals an uninterrupted one.  The end-to-end test
signals the whole process group, as a terminal's Ctrl-C does.  The stop time is
bounded here only as a hang detector (STOP_BOUND, generous for a shared CI
machine); the 5-second target is measured by ``mabsense bench --fast faults``.
"""

import multiprocessing
import os
import re
import shlex
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from mabsense.cli import main
from mabsense.fast.experiments.runs.decisions import run_task, run_tasks
from mabsense.fast.experiments.runs.plan import Plan, describe, tasks
from mabsense.fast.experiments.runs.runner import Interrupted
from mabsense.fast.experiments.runs.store import DECISIONS, ResultStore

#: Minutes rather than seconds: outside the quick suite (pytest -m "not slow"); CI runs it.
pytestmark = pytest.mark.slow

GRID = Path(__file__).parent / "problems" / "grid6x6_case1.json"
#: Seconds within which an interrupted run must have exited (a deadlock never does).
STOP_BOUND = 20.0
PLAN = Plan.make(case="1", beliefs=6, horizons=(1, 2), pomcp_budgets=(10,), seed=11)


def timeless(records: list[dict]) -> list[dict]:
    return sorted(
        ({k: v for k, v in r.items() if k != "seconds"} for r in records),
        key=lambda r: (r["config"], r["instance"], r["horizon"], r["planner"]),
    )


class Tripwire(ResultStore):
    """A store that sends itself ``signals`` SIGINTs right after its ``after``-th task
    (``signalled``: the monotonic clock then)."""

    def __init__(self, path: Path, after: int, signals: int) -> None:
        super().__init__(path)
        self.after, self.signals, self.added = after, signals, 0
        self.signalled = float("nan")

    def add(self, records: list[dict]) -> None:
        super().add(records)
        self.added += 1
        if self.added == self.after:
            self.signalled = time.monotonic()
            for _ in range(self.signals):
                os.kill(os.getpid(), signal.SIGINT)


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory: pytest.TempPathFactory) -> list[dict]:
    store = ResultStore(tmp_path_factory.mktemp("fresh") / "results.sqlite")
    run_tasks(tasks(PLAN), store, progress=False)
    records = store.records(PLAN)
    store.close()
    return timeless(records)


@pytest.mark.parametrize(("workers", "signals"), [(1, 1), (1, 2), (2, 1), (2, 2)])
def test_interrupt_keeps_finished_tasks_and_resumes_identically(
    workers: int, signals: int, tmp_path: Path, uninterrupted: list[dict]
) -> None:
    store = Tripwire(tmp_path / "results.sqlite", after=2, signals=signals)
    with pytest.raises(Interrupted) as info:
        run_tasks(tasks(PLAN), store, workers=workers, progress=False)
    assert time.monotonic() - store.signalled < STOP_BOUND
    assert not multiprocessing.active_children()  # every worker ended
    assert info.value.stored >= 2
    assert info.value.stored == len(tasks(PLAN)) - len(store.todo(PLAN))
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
    run_tasks(store.todo(PLAN), store, progress=False)  # resume
    assert timeless(store.records(PLAN)) == uninterrupted
    store.close()


def stored_records(db: Path) -> int:
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=0.5) as connection:
            return connection.execute("SELECT COUNT(*) FROM records").fetchone()[0]
    except sqlite3.Error:
        return 0


def test_double_ctrl_c_with_two_workers_then_resume(tmp_path: Path) -> None:
    """The issue's reproduction: Ctrl-C twice (SIGINT to the process group) on a run
    with --workers 2.  It used to deadlock the parent and both workers for good."""
    results = tmp_path / "r"
    argv = [
        "reproduce",
        "--case",
        "all",
        "--beliefs",
        "40",
        "--horizons",
        "1-4",
        "--seed",
        "3",
        "--workers",
        "2",
        "--quiet",
        "--results",
        str(results),
    ]
    run = subprocess.Popen(
        [sys.executable, "-m", "mabsense", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, signalled as a terminal would
    )
    group = os.getpgid(run.pid)
    deadline = time.monotonic() + 600
    while stored_records(results / "results.sqlite") == 0 and run.poll() is None:
        assert time.monotonic() < deadline
        time.sleep(0.05)
    assert run.poll() is None, "the run finished before it could be interrupted"
    start = time.monotonic()
    os.killpg(group, signal.SIGINT)
    time.sleep(0.2)
    os.killpg(group, signal.SIGINT)
    _out, err = run.communicate(timeout=STOP_BOUND)
    stopped = time.monotonic() - start
    print(f"stopped {stopped:.2f} s after the first SIGINT")
    assert stopped < STOP_BOUND
    assert run.returncode == 130, err
    assert "Traceback" not in err
    time.sleep(0.5)
    with pytest.raises(ProcessLookupError):
        os.killpg(group, 0)  # no worker is left
    resume = err.strip().splitlines()[-1]
    assert resume.startswith("resume with: mabsense reproduce "), err
    assert shlex.split(resume.removeprefix("resume with: "))[1:] == argv
    plan = Plan.make(case="all", beliefs=40, horizons=(1, 2, 3, 4), seed=3)
    store = ResultStore(results / "results.sqlite", readonly=True)
    kept = len(store.done_tasks(plan))
    store.close()
    assert re.search(rf"interrupted; {kept} of 160 tasks are stored", err), err
    assert 0 < kept < 160
    assert main(argv) == 0  # resume, in this process
    store = ResultStore(results / "results.sqlite", readonly=True)
    assert store.done_tasks(plan) == {(t.config, t.instance) for t in tasks(plan)}
    assert store.meta()["plan"] == describe(plan)
    resumed = store.records(plan)
    store.close()
    # every record equals the one an uninterrupted run computes (records depend on the
    # seed and their key only); checked on a spread of tasks, before and after the stop
    sample = tasks(plan)[:: len(tasks(plan)) // 8]
    expected = [r for t in sample for r in run_task(t)]
    keys = {(r["config"], r["instance"]) for r in expected}
    assert timeless([r for r in resumed if (r["config"], r["instance"]) in keys]) == timeless(
        expected
    )


def test_interrupt_before_any_task_binds_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A run stopped before its first task (Ctrl-C during the kernels' warm-up) stores
    no record, and the store then takes any plan (issue 10, reproduction 4)."""
    from mabsense.fast.experiments.runs import decisions

    def interrupted_warm_up() -> None:
        raise KeyboardInterrupt

    store = ResultStore(tmp_path / "results.sqlite")
    store.claim(DECISIONS, describe(PLAN))
    monkeypatch.setattr(decisions, "warm", interrupted_warm_up)
    with pytest.raises(Interrupted) as info:
        run_tasks(tasks(PLAN), store, progress=False)
    assert info.value.stored == 0 and store.count() == 0
    store.close()
    other = Plan.make(case="1", beliefs=1, horizons=(1,), seed=99)
    store = ResultStore(tmp_path / "results.sqlite")
    store.claim(DECISIONS, describe(other))
    assert store.meta()["seed"] == 99
    store.close()


def test_interrupt_on_a_dask_cluster(
    tmp_path: Path, uninterrupted: list[dict], dask_cluster: Callable
) -> None:
    """The same with --scheduler: the pending futures are cancelled, the client closed."""
    with dask_cluster() as cluster:
        store = Tripwire(tmp_path / "results.sqlite", after=2, signals=2)
        with pytest.raises(Interrupted) as info:
            run_tasks(tasks(PLAN), store, scheduler=cluster.scheduler_address, progress=False)
        # From the first SIGINT: the workers' warm-up before it (loading the kernels in
        # two fresh processes) is no part of the stop.
        assert time.monotonic() - store.signalled < STOP_BOUND
    assert info.value.stored == len(tasks(PLAN)) - len(store.todo(PLAN)) >= 2
    run_tasks(store.todo(PLAN), store, progress=False)
    assert timeless(store.records(PLAN)) == uninterrupted
    store.close()


# -- issue 23 item 4: every command that takes --workers ---------------------------------


def stored_items(db: Path, kind: str) -> int:
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=0.5) as connection:
            query = "SELECT COUNT(*) FROM items WHERE kind = ?"
            return connection.execute(query, (kind,)).fetchone()[0]
    except sqlite3.Error:
        return 0


def interrupt(argv: list[str], db: Path, kind: str, signals: int) -> tuple[str, float]:
    """Run ``mabsense ARGV`` in its own process group; once it has stored a row of
    ``kind``, send ``signals`` SIGINTs to the group, 0.3 s apart, as a terminal's Ctrl-C
    does.  Checks the exit (130, no traceback, no process left); stderr and seconds."""
    run = subprocess.Popen(
        [sys.executable, "-m", "mabsense", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    group = os.getpgid(run.pid)
    deadline = time.monotonic() + 600
    while stored_items(db, kind) == 0 and run.poll() is None:
        assert time.monotonic() < deadline
        time.sleep(0.05)
    assert run.poll() is None, "the run finished before it could be interrupted"
    start = time.monotonic()
    for k in range(signals):
        if k:
            time.sleep(0.3)
        os.killpg(group, signal.SIGINT)
    _out, err = run.communicate(timeout=STOP_BOUND)
    stopped = time.monotonic() - start
    assert stopped < STOP_BOUND
    assert run.returncode == 130, err
    assert "Traceback" not in err
    time.sleep(0.5)
    with pytest.raises(ProcessLookupError):
        os.killpg(group, 0)  # no worker is left
    return err, stopped


@pytest.fixture(scope="module")
def long_certification(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A stored run whose certification takes tens of seconds (Case 2 at T = 6)."""
    folder = tmp_path_factory.mktemp("t6")
    plan = Plan.make(case="2", beliefs=4, horizons=(6,), seed=3)
    store = ResultStore(folder / "results.sqlite")
    store.claim(DECISIONS, describe(plan))
    store.set_meta({"command": "test", "revision": "test", "full": False})
    run_tasks(tasks(plan), store, progress=False)
    store.close()
    return folder


@pytest.mark.parametrize("signals", [1, 2])
def test_certify_results_with_two_workers_stops_at_ctrl_c(
    signals: int, long_certification: Path, tmp_path: Path
) -> None:
    folder = tmp_path / "run"
    folder.mkdir()
    shutil.copy(long_certification / "results.sqlite", folder / "results.sqlite")
    argv = ["certify", "--results", str(folder), "--workers", "2", "--quiet"]
    err, _ = interrupt(argv, folder / "certificates.sqlite", "certificates", signals)
    assert re.search(r"interrupted; \d+ of 12 decisions are certified and stored in", err), err
    assert err.strip().splitlines()[-1].startswith("resume with: mabsense certify --results")
    assert main(argv) == 0  # resume, in this process
    assert stored_items(folder / "certificates.sqlite", "certificates") == 12


def test_simulate_compare_with_two_workers_stops_at_a_double_ctrl_c(tmp_path: Path) -> None:
    results = tmp_path / "r"
    argv = ["simulate", str(GRID), "--compare", "rtbss,greedy", "-T", "6", "--steps", "50"]
    argv += ["--episodes", "200", "--workers", "2", "--quiet", "--results", str(results)]
    err, _ = interrupt(argv, results / "simulate.sqlite", "episodes", 2)
    assert re.search(r"interrupted; \d+ of 200 episodes are stored in", err), err
    assert err.strip().splitlines()[-1].startswith("resume with: mabsense simulate")
