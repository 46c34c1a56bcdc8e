"""Fault injection on the result store (issue 10): locks, damaged and foreign stores, plans.

Each refusal is checked through the command line (exit code 2, one line naming the
file) and the store's bytes are compared before and after: a refused store is never
written.
"""

import hashlib
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mabsense.cli import main
from mabsense.fast.experiments.runs import store as store_module
from mabsense.fast.experiments.runs.decisions import run_task, run_tasks
from mabsense.fast.experiments.runs.plan import Plan, describe, tasks
from mabsense.fast.experiments.runs.store import (
    DECISIONS,
    ResultStore,
    StoreBusy,
    StoreError,
    StoreLock,
)

PLAN = Plan.make(case="1", beliefs=2, horizons=(1, 2), seed=5)


def reproduce_argv(results: Path, *extra: str) -> list[str]:
    return [
        "reproduce",
        "--case",
        "1",
        "--beliefs",
        "2",
        "--horizons",
        "1-2",
        "--quiet",
        "--results",
        str(results),
        "--reports",
        str(results / "reports"),
        *extra,
    ]


def made_store(folder: Path, plan: Plan = PLAN, n: int | None = None) -> Path:
    """A store of ``plan`` holding its first ``n`` tasks (all by default)."""
    path = folder / "results.sqlite"
    store = ResultStore(path)
    store.claim(DECISIONS, describe(plan))
    store.set_meta({"command": "test", "revision": "test", "full": False})
    todo = tasks(plan)
    run_tasks(todo if n is None else todo[:n], store, progress=False)
    store.close()
    return path


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def one_line_error(capsys: pytest.CaptureFixture, *words: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "Traceback" not in err and len(err) < 300
    for word in words:
        assert word in err
    return err


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return made_store(tmp_path_factory.mktemp("good"))


def copy_of(good: Path, folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "results.sqlite"
    path.write_bytes(good.read_bytes())
    return path


def _garbage(path: Path) -> None:
    path.write_bytes(b"this is not a database\n" * 100)


def _truncated(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _foreign(path: Path) -> None:
    path.unlink()
    db = sqlite3.connect(path)
    db.execute("CREATE TABLE moz_places (id INTEGER, url TEXT)")
    db.commit()
    db.close()


def _empty(path: Path) -> None:
    path.write_bytes(b"")


def _bad_record(path: Path) -> None:
    db = sqlite3.connect(path)
    db.execute("UPDATE records SET data = 'not json' WHERE instance = 1 AND horizon = 2")
    db.commit()
    db.close()


def _record_missing_a_field(path: Path) -> None:
    db = sqlite3.connect(path)
    (data,) = db.execute("SELECT data FROM records LIMIT 1").fetchone()
    record = json.loads(data)
    del record["agree"]
    db.execute("UPDATE records SET data = ? WHERE data = ?", (json.dumps(record), data))
    db.commit()
    db.close()


def _plan_missing_a_key(path: Path) -> None:
    db = sqlite3.connect(path)
    plan = describe(PLAN)
    del plan["beliefs"]
    db.execute("UPDATE meta SET value = ? WHERE key = 'plan'", (json.dumps(plan),))
    db.commit()
    db.close()


def _meta_not_json(path: Path) -> None:
    db = sqlite3.connect(path)
    db.execute("UPDATE meta SET value = '{oops' WHERE key = 'command'")
    db.commit()
    db.close()


DAMAGES = {
    "garbage": (_garbage, "not an SQLite database"),
    "truncated": (_truncated, "damaged"),
    "foreign": (_foreign, "not a mabsense result store"),
    "empty": (_empty, "is empty"),
    "record-not-json": (_bad_record, "not JSON"),
    "record-missing-field": (_record_missing_a_field, "'agree'"),
    "plan-missing-key": (_plan_missing_a_key, "'beliefs'"),
    "meta-not-json": (_meta_not_json, "not JSON"),
}


@pytest.mark.parametrize("damage", list(DAMAGES))
def test_damaged_or_foreign_store_is_refused_and_left_unchanged(
    damage: str, good: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    make, reason = DAMAGES[damage]
    path = copy_of(good, tmp_path / "r")
    make(path)
    before = digest(path)
    for argv in (
        ["report", "--results", str(path.parent), "--reports", str(tmp_path / "rep")],
        reproduce_argv(path.parent, "--seed", "5"),
    ):
        assert main(argv) == 2
        one_line_error(capsys, str(path), reason)
        assert digest(path) == before
    assert not (path.parent / "results.sqlite.lock").exists()


def test_a_good_store_reports(good: Path, tmp_path: Path) -> None:
    assert main(["report", "--results", str(good.parent), "--reports", str(tmp_path)]) == 0
    assert "Coverage: 2 of 2 tasks" in (tmp_path / "case1.md").read_text()


def test_a_second_writer_is_refused_until_the_first_closes(tmp_path: Path) -> None:
    path = tmp_path / "results.sqlite"
    first = ResultStore(path, holder="first run")
    with pytest.raises(StoreBusy, match="in use by this process"):
        ResultStore(path)
    reader = ResultStore(path, readonly=True)  # readers take no lock
    assert reader.count() == 0
    reader.close()
    first.close()
    ResultStore(path).close()


HOLDER = """
import sys, time
from mabsense.fast.experiments.runs.store import ResultStore
store = ResultStore(sys.argv[1], holder="the holder")
print("locked", flush=True)
time.sleep(float(sys.argv[2]))
store.close()
"""


def hold(path: Path, seconds: float) -> subprocess.Popen:
    process = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(path), str(seconds)], stdout=subprocess.PIPE, text=True
    )
    assert process.stdout.readline().strip() == "locked"
    return process


def test_another_process_holds_the_lock_until_it_dies(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """The refusal names the holder's PID; killing the holder (SIGKILL: no clean-up)
    frees the store at once, as the kernel drops its lock."""
    path = tmp_path / "results.sqlite"
    holder = hold(path, 60)
    try:
        with pytest.raises(StoreBusy, match=f"process {holder.pid}"):
            ResultStore(path)
        assert main(reproduce_argv(tmp_path)) == 2
        one_line_error(capsys, "in use by process", str(holder.pid), "the holder")
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    ResultStore(path).close()


def test_a_second_run_waits_for_the_first(tmp_path: Path) -> None:
    path = tmp_path / "results.sqlite"
    holder = hold(path, 1.0)
    start = time.monotonic()
    ResultStore(path, wait=30).close()
    assert time.monotonic() - start < 30
    holder.wait()


def test_pid_file_lock_without_fcntl(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Where fcntl is missing, a lock file whose PID runs refuses, and one whose
    process is gone is recovered."""
    monkeypatch.setattr(store_module, "fcntl", None)
    lock_path = tmp_path / "results.sqlite.lock"
    lock_path.write_text(json.dumps({"pid": os.getppid(), "command": "alive"}))
    with pytest.raises(StoreBusy, match="alive"):
        StoreLock(lock_path).acquire(tmp_path / "results.sqlite")
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    lock_path.write_text(json.dumps({"pid": dead.pid, "command": "gone"}))
    lock = StoreLock(lock_path, "me")
    lock.acquire(tmp_path / "results.sqlite")
    assert json.loads(lock_path.read_text())["pid"] == os.getpid()
    lock.release()
    assert not lock_path.exists()


def test_concurrent_runs_with_different_seeds_never_mix(tmp_path: Path) -> None:
    """Issue 10, reproduction 2: two runs with seeds 1 and 2 on one store at once.
    One of them is refused (the store is in use, or holds the other seed); the store
    holds the records of one seed only, and its metadata names that seed."""
    results = tmp_path / "r"
    runs = [
        subprocess.Popen(
            [sys.executable, "-m", "mabsense", *reproduce_argv(results, "--seed", seed)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for seed in ("1", "2")
    ]
    outcomes = [(run.wait(timeout=600), run.stderr.read()) for run in runs]
    codes = sorted(code for code, _ in outcomes)
    assert codes == [0, 2], outcomes
    refused = next(err for code, err in outcomes if code == 2)
    assert "in use by process" in refused or "holds records of seed" in refused
    store = ResultStore(results / "results.sqlite", readonly=True)
    seed = store.meta()["seed"]
    stored = store.records()
    store.close()
    plan = Plan.make(case="1", beliefs=2, horizons=(1, 2), seed=seed)
    expected = [r for t in tasks(plan) for r in run_task(t)]
    key = lambda r: (r["config"], r["instance"], r["horizon"], r["planner"])  # noqa: E731
    timeless = lambda rs: sorted(({**r, "seconds": 0} for r in rs), key=key)  # noqa: E731
    assert timeless(stored) == timeless(expected)


def test_records_of_another_plan_are_refused(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    made_store(tmp_path, PLAN, n=1)
    before = digest(tmp_path / "results.sqlite")
    argv = reproduce_argv(tmp_path, "--seed", "5")
    argv[argv.index("--beliefs") + 1] = "3"
    assert main(argv) == 2
    one_line_error(capsys, "another plan", "beliefs 2 stored, 3 asked")
    assert digest(tmp_path / "results.sqlite") == before


def test_a_failed_run_does_not_bind_the_store_to_its_seed(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """Issue 10, reproduction 4: ``--seed -1`` is refused before anything is written,
    and a store whose run stored nothing takes any seed."""
    with pytest.raises(SystemExit) as info:
        main(reproduce_argv(tmp_path / "a", "--seed", "-1"))
    assert info.value.code == 2
    one_line_error(capsys, "--seed")
    assert not (tmp_path / "a").exists()
    store = ResultStore(tmp_path / "b" / "results.sqlite")  # a run that stopped before any task
    store.claim(DECISIONS, describe(Plan.make(case="1", beliefs=2, horizons=(1, 2), seed=9)))
    store.close()
    assert main(reproduce_argv(tmp_path / "b")) == 0


def test_the_plan_is_validated_before_anything_is_written(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    for option, value, field in (
        ("--horizons", "1-40", "horizons"),
        ("--beliefs", "1000000000", "beliefs"),
        ("--max-memory", "1K", "beliefs"),
    ):
        argv = reproduce_argv(tmp_path / "r")
        if option in argv:
            argv[argv.index(option) + 1] = value
        else:
            argv += [option, value]
        assert main(argv) == 2
        one_line_error(capsys, f"{field}:")
        assert not (tmp_path / "r").exists()


def test_results_naming_a_file_or_an_unwritable_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    afile = tmp_path / "file"
    afile.write_text("x")
    assert main(reproduce_argv(afile)) == 2
    one_line_error(capsys, "--results", "is a file")
    argv = reproduce_argv(tmp_path / "r")
    argv[argv.index("--reports") + 1] = str(afile / "reports")
    assert main(argv) == 2
    one_line_error(capsys, "--reports")
    assert main(["report", "--results", str(afile)]) == 2
    one_line_error(capsys, "--results", "is a file")


def test_repeated_horizons_count_as_done(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """Issue 10, item 8: ``--horizons 2,2`` is horizon 2 once, and a rerun finds it done."""
    argv = reproduce_argv(tmp_path)
    argv[argv.index("--horizons") + 1] = "2,2"
    assert main(argv) == 0
    capsys.readouterr()
    assert main(argv) == 0
    assert "2 of 2 tasks already stored" in capsys.readouterr().err


def test_another_kind_of_record_shares_the_lock_and_the_plan_rule(tmp_path: Path) -> None:
    path = made_store(tmp_path, PLAN, n=1)
    store = ResultStore(path)
    store.claim("episodes", {"policy": "greedy", "seed": 1})
    store.add_items("episodes", [("0", {"return": 1.5}), ("1", {"return": 0.5})])
    assert store.items("episodes") == {"0": {"return": 1.5}, "1": {"return": 0.5}}
    with pytest.raises(StoreError, match="2 episodes records of another plan"):
        store.claim("episodes", {"policy": "greedy", "seed": 2})
    store.claim("other", {"anything": True})  # no records of this kind yet: adopted
    store.claim(DECISIONS, describe(PLAN))  # the decisions are unaffected
    with pytest.raises(ValueError, match="kind"):
        store.add_items(DECISIONS, [])
    store.close()
