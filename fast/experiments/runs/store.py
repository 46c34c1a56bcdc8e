"""The resumable SQLite store of experiment records: locked, validated, one plan per kind.

Records are stored as soon as a task finishes (one row per instance x planner x
horizon); a rerun skips the stored tasks, so an interrupted run resumes where it
stopped and loses nothing.

Faults (issue 10; tests/test_faults_store.py):

* **Lock.** A writer holds an exclusive lock on ``STORE.lock`` beside the store
  for as long as the store is open: a POSIX record lock (``fcntl.lockf``), which
  the kernel releases when the holder exits, however it exits (even SIGKILL), so
  a lock is never stale.  The file names the holder (PID, host, command, start
  time) for the refusal message.  A second writer waits up to ``wait`` seconds,
  then refuses with :class:`StoreBusy`.  Record locks belong to a process, so a
  second writer in the same process is refused too.  Where ``fcntl`` is missing,
  the lock file is created exclusively and a file whose PID is no longer running
  is recovered.  Readers (``readonly=True``: ``mabsense report``) take no lock;
  SQLite keeps what they read consistent.
* **Validation before use.** An existing file must be an SQLite database
  (its 16-byte header), pass ``PRAGMA quick_check``, and hold this module's
  tables; otherwise :class:`StoreError` names the file and says why, and the
  file is never written (a new store is built under a temporary name and
  linked into place, so a crash never leaves a half-made store).  A record row
  that is not a JSON object with the fields of a record, and a stored plan
  missing a key, are refused the same way.
* **One plan per kind of record.** Each kind of record (``"decisions"``: the
  records of ``mabsense reproduce``, in the table ``records``; any other kind,
  e.g. simulated episodes, in the table ``items``) is bound by :meth:`claim` to
  one description (its plan, seed included).  A store holding records of a kind
  refuses a run of another description of that kind, so records of different
  plans or seeds never mix; a store with no records of the kind adopts the new
  description, so a failed or empty run binds nothing.  Every kind shares the
  lock and the validation.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import sqlite3
import time
from collections.abc import Iterable, Sequence
from pathlib import Path

from mabsense.fast.experiments.runs.plan import (
    Plan,
    Task,
    from_description,
    planner_names,
    tasks,
)
from mabsense.reference.paper import CONFIGS

try:
    import fcntl
except ImportError:  # not POSIX: the PID-file lock of StoreLock
    fcntl = None  # type: ignore[assignment]

__all__ = [
    "DECISIONS",
    "FORMAT",
    "OCCUPANCY",
    "RECORD_FIELDS",
    "ResultStore",
    "StoreBusy",
    "StoreError",
    "StoreLock",
    "occupancy_key",
    "reports_folder",
    "stored_run",
    "validate_plan",
]

#: The ``format`` entry of a store's meta table (stores made before it have none).
FORMAT = {"name": "mabsense-results", "version": 1}
#: The kind of the records of ``mabsense reproduce``.
DECISIONS = "decisions"
#: The kind of the exact occupancy brackets a run's first instances carry
#: (fast/experiments/runs/occupancy.py), keyed ``config|instance|horizon``.
OCCUPANCY = "occupancy"
#: Fields every decision record has, with their JSON types (runner._record).
RECORD_FIELDS: dict[str, tuple[type, ...]] = {
    "config": (str,),
    "instance": (int,),
    "horizon": (int,),
    "planner": (str,),
    "x0": (int,),
    "action": (int,),
    "value": (float, int),
    "v_star": (float, int),
    "q_star": (float, int),
    "loss": (float, int),
    "agree": (bool,),
    "belief_nodes": (int,),
    "action_nodes": (int,),
    "seconds": (float, int),
}
_SQLITE_HEADER = b"SQLite format 3\x00"
_TABLES = {
    "records": ("config", "instance", "horizon", "planner", "data"),
    "meta": ("key", "value"),
}
_SCHEMA = (
    "CREATE TABLE IF NOT EXISTS records (config TEXT, instance INTEGER, "
    "horizon INTEGER, planner TEXT, data TEXT, "
    "PRIMARY KEY (config, instance, horizon, planner))",
    "CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)",
    "CREATE TABLE IF NOT EXISTS items (kind TEXT, key TEXT, data TEXT, PRIMARY KEY (kind, key))",
)
#: Lock files held by this process (record locks cannot tell two holders in one process apart).
_HELD: set[str] = set()


class StoreError(ValueError):
    """A store that cannot be used: damaged, foreign, or of another plan (exit code 2)."""


class StoreBusy(StoreError):
    """A store locked by another run."""


def _show(path: Path) -> str:
    text = str(path)
    return text if len(text) <= 80 else f"...{text[-77:]}"


class StoreLock:
    """The exclusive lock of a store (module docstring), held from :meth:`acquire` to
    :meth:`release`; ``path`` is the lock file, ``holder`` what it records about us."""

    def __init__(self, path: Path, holder: str = "") -> None:
        self.path = path
        self.holder = holder
        self._fd: int | None = None

    def _info(self) -> str:
        return json.dumps(
            {
                "pid": os.getpid(),
                "host": socket.gethostname(),
                "command": self.holder[:200],
                "since": time.strftime("%Y-%m-%d %H:%M:%S"),
            }
        )

    def _holder_text(self) -> str:
        try:
            info = json.loads(self.path.read_text(encoding="utf-8") or "{}")
        except (OSError, ValueError):
            info = {}
        if not isinstance(info, dict) or "pid" not in info:
            return "another run"
        command = str(info.get("command") or "a run")[:80]
        host, since = info.get("host", "?"), info.get("since", "?")
        return f"process {info['pid']} on {host} ({command}, since {since})"

    def _try_posix(self) -> bool:
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            return False
        try:  # the file may have been removed by its last holder after we opened it
            same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
        except FileNotFoundError:
            same = False
        if not same:
            os.close(fd)
            return self._try_posix()
        os.ftruncate(fd, 0)
        os.write(fd, self._info().encode())
        self._fd = fd
        return True

    def _try_pid_file(self) -> bool:
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            try:
                pid = int(json.loads(self.path.read_text(encoding="utf-8"))["pid"])
                os.kill(pid, 0)
                return False  # the holder runs
            except ProcessLookupError:
                self.path.unlink(missing_ok=True)  # its holder is gone: recover it
                return self._try_pid_file()
            except (OSError, ValueError, KeyError, TypeError):
                return False
        os.write(fd, self._info().encode())
        self._fd = fd
        return True

    def acquire(
        self, store: Path, wait: float = 0.0, field: str = "results", option: str = "--results"
    ) -> None:
        """Take the lock, waiting up to ``wait`` seconds; else raise :class:`StoreBusy`
        (its message names ``field``, and ``option`` as the way out)."""
        key = str(self.path.resolve())
        deadline = time.monotonic() + wait
        while True:
            if key not in _HELD and (self._try_posix() if fcntl else self._try_pid_file()):
                _HELD.add(key)
                return
            if time.monotonic() >= deadline:
                who = "this process" if key in _HELD else self._holder_text()
                raise StoreBusy(
                    f"{field}: {_show(store)} is in use by {who}; wait for it to finish or "
                    f"use another {option} folder"
                )
            time.sleep(min(0.2, max(deadline - time.monotonic(), 0.01)))

    def release(self) -> None:
        """Give the lock up (the lock file is removed)."""
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            self.path.unlink()
        os.close(self._fd)  # closing releases the record lock
        self._fd = None
        _HELD.discard(str(self.path.resolve()))


def validate_plan(data: object, where: str) -> Plan:
    """The Plan of a stored description, or :class:`StoreError` naming what is wrong."""
    if not isinstance(data, dict):
        raise StoreError(f"results: {where}: the stored plan is not an object")
    shapes = {
        "configs": lambda v: isinstance(v, list) and v and all(c in CONFIGS for c in v),
        "horizons": lambda v: isinstance(v, list) and v and all(_positive(t) for t in v),
        "beliefs": _positive,
        "pomcp_budgets": lambda v: isinstance(v, list) and all(_positive(n) for n in v),
        "seed": lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0,
    }
    occupancy = data.get("occupancy", 0)
    if not isinstance(occupancy, int) or isinstance(occupancy, bool) or occupancy < 0:
        raise StoreError(f"results: {where}: the stored plan's 'occupancy' is malformed")
    for key, ok in shapes.items():
        if key not in data:
            raise StoreError(f"results: {where}: the stored plan has no {key!r}")
        if not ok(data[key]):
            raise StoreError(f"results: {where}: the stored plan's {key!r} is malformed")
    return from_description(data)


def _positive(v: object) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 1


class ResultStore:
    """An SQLite file of records, keyed (config, instance, horizon, planner).

    ``ResultStore(path)`` opens (or creates) and validates the store and locks it
    for this writer (module docstring); ``readonly=True`` opens an existing store
    without lock or writes.  ``holder`` is the command recorded in the lock file,
    ``wait`` how long to wait for another writer.  Raises :class:`StoreError`
    (a ``ValueError``, exit code 2) for a damaged, foreign or busy store; its
    message names ``field`` (the store's role: ``results``, ``certificates``) and
    says how to get past it (``remedy``).

    The first run with records binds the store to its plan and seed
    (:meth:`claim`, :meth:`check_seed`); a later run of another plan or seed is
    refused (the store would mix two experiments).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        readonly: bool = False,
        holder: str = "",
        wait: float = 0.0,
        field: str = "results",
        remedy: str = "use another --results folder",
    ) -> None:
        self.path = Path(path)
        self.readonly = readonly
        self.field, self.remedy = field, remedy
        self.lock: StoreLock | None = None
        self.db: sqlite3.Connection | None = None
        self._items = False
        folder = self.path.parent
        if self.path.is_dir():
            raise StoreError(f"{field}: {_show(self.path)} is a folder, not a result store")
        if folder.exists() and not folder.is_dir():
            raise StoreError(f"{field}: {_show(folder)} is a file, not a folder")
        if readonly:
            if not self.path.exists():
                raise StoreError(f"{field}: no result store {_show(self.path)}")
            try:
                self._connect(readonly=True)
            except BaseException:
                self.close()
                raise
            return
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise StoreError(
                f"{field}: cannot create the folder {_show(folder)}: {error.strerror}"
            ) from None
        self.lock = StoreLock(self.path.with_name(self.path.name + ".lock"), holder)
        option = "--results"
        self.lock.acquire(self.path, wait, field, option)
        try:
            if not self.path.exists():
                self._create()
            self._connect(readonly=False)
        except BaseException:
            self.close()
            raise

    # -- opening ---------------------------------------------------------------
    def _create(self) -> None:
        """Build an empty store under a temporary name and link it into place."""
        tmp = self.path.with_name(f"{self.path.name}.new-{os.getpid()}")
        tmp.unlink(missing_ok=True)
        db = sqlite3.connect(tmp)
        try:
            for statement in _SCHEMA:
                db.execute(statement)
            db.execute("INSERT INTO meta VALUES ('format', ?)", (json.dumps(FORMAT),))
            db.commit()
        finally:
            db.close()
        try:
            os.link(tmp, self.path)
        except FileExistsError:
            pass  # another process made it meanwhile; it is validated next
        finally:
            tmp.unlink(missing_ok=True)

    def _damaged(self, why: str) -> StoreError:
        return StoreError(
            f"{self.field}: {_show(self.path)} {why}; it was left unchanged (move it away, or "
            f"{self.remedy})"
        )

    def _connect(self, readonly: bool) -> None:
        try:
            with self.path.open("rb") as f:
                header = f.read(len(_SQLITE_HEADER))
        except OSError as error:
            raise StoreError(
                f"{self.field}: cannot read {_show(self.path)}: {error.strerror}"
            ) from None
        if not header:
            raise self._damaged("is empty, not a result store")
        if header != _SQLITE_HEADER:
            raise self._damaged("is not an SQLite database (a foreign or damaged file)")
        uri = f"{self.path.resolve().as_uri()}?mode={'ro' if readonly else 'rw'}"
        try:
            self.db = sqlite3.connect(uri, uri=True, timeout=30)
            (check,) = self.db.execute("PRAGMA quick_check").fetchone()
            if check != "ok":
                raise self._damaged(f"is damaged (SQLite: {str(check)[:60]})")
            tables = {
                name: tuple(c[1] for c in self.db.execute(f"PRAGMA table_info({name})"))
                for (name,) in self.db.execute("SELECT name FROM sqlite_master WHERE type='table'")
            }
        except sqlite3.DatabaseError as error:
            journal = self.path.with_name(self.path.name + "-journal")
            if readonly and journal.exists():
                raise StoreError(
                    f"{self.field}: {_show(self.path)} has the unfinished transaction of a run "
                    f"that was killed ({journal.name}); run mabsense reproduce on it once (it "
                    "rolls the transaction back), then report"
                ) from None
            raise self._damaged(f"is damaged or truncated (SQLite: {error})") from None
        for name, columns in _TABLES.items():
            if tables.get(name) != columns:
                listed = ", ".join(sorted(tables)[:5]) or "none"
                raise self._damaged(
                    f"is an SQLite database but not a mabsense result store (tables: {listed})"
                )
        fmt = self._meta_value("format")
        if fmt is not None and fmt != FORMAT:
            raise self._damaged(f"has the format {str(fmt)[:60]}, not {FORMAT}")
        self._items = "items" in tables
        if not readonly:
            self.validate()  # before this writer changes anything
            self._items = True
            self.db.execute(_SCHEMA[2])  # the items table of stores made before it
            if fmt is None:
                self.db.execute(
                    "INSERT OR REPLACE INTO meta VALUES ('format', ?)", (json.dumps(FORMAT),)
                )
            self.db.commit()

    def validate(self) -> None:
        """Decode every meta entry, the stored plan and every record; raise
        :class:`StoreError` naming the first damaged one (a writer does this before
        it writes, so a damaged store is never changed)."""
        self.meta()
        self.plan()
        rows = self.db.execute("SELECT config, instance, horizon, planner, data FROM records")
        for row in rows:
            self._decode(row[:4], row[4])
        if self._items:
            for (kind,) in self.db.execute("SELECT DISTINCT kind FROM items"):
                self.items(kind)

    def close(self) -> None:
        """Close the database and release the lock."""
        if self.db is not None:
            self.db.close()
            self.db = None
        if self.lock is not None:
            self.lock.release()
            self.lock = None

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- the run description ---------------------------------------------------
    def _meta_value(self, key: str) -> object:
        row = self.db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        if row is None:
            return None
        try:
            return json.loads(row[0])
        except (TypeError, ValueError):
            raise self._damaged(f"holds a meta entry {key[:40]!r} that is not JSON") from None

    def meta(self) -> dict[str, object]:
        """The stored run description (seed, command, revision, plan...), decoded."""
        keys = [k for (k,) in self.db.execute("SELECT key FROM meta ORDER BY key")]
        return {k: self._meta_value(k) for k in keys}

    def set_meta(self, values: dict[str, object]) -> None:
        """Store run description entries (JSON-encoded values)."""
        self.db.executemany(
            "INSERT OR REPLACE INTO meta VALUES (?, ?)",
            [(k, json.dumps(v)) for k, v in values.items()],
        )
        self.db.commit()

    def plan(self) -> Plan | None:
        """The stored plan of the decisions (validated), or None when none is stored."""
        data = self._meta_value("plan")
        return None if data is None else validate_plan(data, _show(self.path))

    def count(self, kind: str = DECISIONS) -> int:
        """Records of ``kind`` stored."""
        if kind == DECISIONS:
            (n,) = self.db.execute("SELECT COUNT(*) FROM records").fetchone()
        elif self._items:
            (n,) = self.db.execute("SELECT COUNT(*) FROM items WHERE kind = ?", (kind,)).fetchone()
        else:
            n = 0
        return n

    def claim(self, kind: str, description: dict) -> None:
        """Bind the records of ``kind`` to ``description`` (a plan, seed included), or refuse.

        Refuses with :class:`StoreError` when the store holds records of ``kind``
        made under another description; a store without records of ``kind`` adopts
        ``description`` (module docstring).  For ``"decisions"`` the description is
        a plan's (``plan.describe``) and is stored as the meta entries ``plan`` and
        ``seed``; another kind's as ``plan:KIND``.
        """
        key = "plan" if kind == DECISIONS else f"plan:{kind}"
        stored = self._meta_value(key)
        if kind == DECISIONS and stored is not None:
            validate_plan(stored, _show(self.path))
        held = self.count(kind)
        if kind == DECISIONS:
            self.check_seed(description.get("seed"))
        if stored is not None and held and _canonical(stored) != _canonical(description):
            raise StoreError(
                f"{self.field}: {_show(self.path)} holds {held} {kind} records of another plan "
                f"({_difference(stored, description)}); {self.remedy}, or rerun with the "
                "stored options"
            )
        entries: dict[str, object] = {key: description}
        if kind == DECISIONS:
            entries["seed"] = description.get("seed")
        self.set_meta(entries)

    def check_seed(self, seed: int) -> None:
        """Refuse to mix records of two seeds (a store without records takes any seed)."""
        stored = self._meta_value("seed")
        if stored is not None and stored != seed and self.count(DECISIONS):
            raise StoreError(
                f"{self.field}: {_show(self.path)} holds records of seed {stored}, not {seed}; "
                f"{self.remedy}"
            )

    # -- decision records -------------------------------------------------------
    def add(self, records: Iterable[dict]) -> None:
        """Store records (a task's records in one transaction)."""
        rows = [
            (r["config"], r["instance"], r["horizon"], r["planner"], json.dumps(r, sort_keys=True))
            for r in records
        ]
        self.db.executemany("INSERT OR REPLACE INTO records VALUES (?, ?, ?, ?, ?)", rows)
        self.db.commit()

    def add_occupancy(self, brackets: Iterable[dict]) -> None:
        """Store a task's exact occupancy brackets (runs/occupancy.py), in one transaction."""
        self.add_items(OCCUPANCY, [(occupancy_key(b), b) for b in brackets])

    def done(self, task: Task) -> bool:
        """Whether every record of a task, and every occupancy bracket it carries, is stored."""
        horizons, planners = sorted(set(task.horizons)), sorted(set(task.planners))
        (count,) = self.db.execute(
            "SELECT COUNT(*) FROM records WHERE config = ? AND instance = ? "
            f"AND horizon IN ({','.join('?' * len(horizons))}) "
            f"AND planner IN ({','.join('?' * len(planners))})",
            (task.config, task.instance, *horizons, *planners),
        ).fetchone()
        keys = self.keys(OCCUPANCY)
        brackets = all(
            occupancy_key({"config": task.config, "instance": task.instance, "horizon": t}) in keys
            for t in task.occupancy
        )
        return count == len(horizons) * len(planners) and brackets

    def done_tasks(self, plan: Plan) -> set[tuple[str, int]]:
        """(config, instance) of every task of ``plan`` whose records are all stored
        (one query per configuration, not one per task)."""
        done = set()
        horizons = sorted(set(plan.horizons))
        for config in plan.configs:
            planners = sorted(set(planner_names(config, plan)))
            rows = self.db.execute(
                "SELECT instance, planner, COUNT(*) FROM records WHERE config = ? AND instance < ? "
                f"AND horizon IN ({','.join('?' * len(horizons))}) "
                f"AND planner IN ({','.join('?' * len(planners))}) GROUP BY instance, planner",
                (config, plan.beliefs, *horizons, *planners),
            )
            count: dict[int, int] = {}
            for i, _, n in rows:
                if n == len(horizons):
                    count[i] = count.get(i, 0) + 1
            done.update((config, i) for i, n in count.items() if n == len(planners))
        keys = self.keys(OCCUPANCY)
        return {
            (c, i)
            for c, i in done
            if all(
                occupancy_key({"config": c, "instance": i, "horizon": t}) in keys
                for t in plan.bracketed(i)
            )
        }

    def todo(self, plan: Plan) -> list[Task]:
        """The tasks of ``plan`` not yet stored, in plan order."""
        done = self.done_tasks(plan)
        return [t for t in tasks(plan) if (t.config, t.instance) not in done]

    def _decode(self, key: Sequence[object], data: object) -> dict:
        where = f"the record (config {key[0]}, instance {key[1]}, horizon {key[2]}, {key[3]})"
        try:
            record = json.loads(data)
        except (TypeError, ValueError):
            raise self._damaged(f"holds {where}, which is not JSON") from None
        if not isinstance(record, dict):
            raise self._damaged(f"holds {where}, which is not a JSON object")
        for name, types in RECORD_FIELDS.items():
            value = record.get(name)
            if not isinstance(value, types) or (isinstance(value, bool) and bool not in types):
                raise self._damaged(f"holds {where} without a valid {name!r}")
        if tuple(record[k] for k in ("config", "instance", "horizon", "planner")) != tuple(key):
            raise self._damaged(f"holds {where}, whose fields name another record")
        return record

    def records(self, plan: Plan | None = None) -> list[dict]:
        """The stored records (of one plan only, if given; a store may hold more), in key order.

        Every record is validated (:data:`RECORD_FIELDS`); a damaged one raises
        :class:`StoreError` naming it.
        """
        rows = self.db.execute(
            "SELECT config, instance, horizon, planner, data FROM records "
            "ORDER BY config, instance, horizon, planner"
        )
        records = [self._decode(row[:4], row[4]) for row in rows]
        if plan is None:
            return records
        horizons = set(plan.horizons)
        planners = {c: set(planner_names(c, plan)) for c in plan.configs}
        return [
            r
            for r in records
            if r["config"] in planners
            and r["instance"] < plan.beliefs
            and r["horizon"] in horizons
            and r["planner"] in planners[r["config"]]
        ]

    def occupancy(self, plan: Plan) -> list[dict]:
        """The stored exact occupancy brackets of ``plan`` (its first instances, its
        horizons up to OCCUPANCY_UP_TO), in key order; each is checked to be a JSON
        object naming its own key (a damaged one raises :class:`StoreError`)."""
        out = []
        for key, bracket in self.items(OCCUPANCY).items():
            try:
                named = occupancy_key(bracket) == key
            except (KeyError, TypeError):
                named = False
            if not named:
                raise self._damaged(f"holds the occupancy record {key[:40]!r} of another key")
            config, instance, horizon = bracket["config"], bracket["instance"], bracket["horizon"]
            if config in plan.configs and horizon in plan.bracketed(instance):
                out.append(bracket)
        return sorted(out, key=lambda b: (b["config"], b["instance"], b["horizon"]))

    # -- records of other kinds -------------------------------------------------
    def add_items(self, kind: str, items: Iterable[tuple[str, dict]]) -> None:
        """Store records of another ``kind`` as (key, JSON object), in one transaction."""
        if kind == DECISIONS:
            raise ValueError(f"kind: {DECISIONS!r} records go through add()")
        rows = [(kind, key, json.dumps(data, sort_keys=True)) for key, data in items]
        self.db.executemany("INSERT OR REPLACE INTO items VALUES (?, ?, ?)", rows)
        self.db.commit()

    def keys(self, kind: str) -> set[str]:
        """The keys of the stored records of ``kind`` (no record is decoded)."""
        if not self._items:
            return set()
        return {k for (k,) in self.db.execute("SELECT key FROM items WHERE kind = ?", (kind,))}

    def items(self, kind: str) -> dict[str, dict]:
        """The stored records of ``kind``, by key (validated as JSON objects)."""
        out: dict[str, dict] = {}
        if not self._items:
            return out
        for key, data in self.db.execute(
            "SELECT key, data FROM items WHERE kind = ? ORDER BY key", (kind,)
        ):
            try:
                value = json.loads(data)
            except (TypeError, ValueError):
                value = None
            if not isinstance(value, dict):
                raise self._damaged(f"holds the {kind} record {key[:40]!r}, which is not JSON")
            out[key] = value
        return out


def occupancy_key(bracket: dict) -> str:
    """The store key of an occupancy bracket: ``config|instance|horizon``."""
    return f"{bracket['config']}|{bracket['instance']}|{bracket['horizon']}"


def _canonical(value: object) -> str:
    return json.dumps(value, sort_keys=True)


def _difference(stored: object, wanted: object) -> str:
    """The first entries in which two descriptions differ, for a message."""
    if not (isinstance(stored, dict) and isinstance(wanted, dict)):
        return "another description"
    keys = [k for k in sorted(set(stored) | set(wanted)) if stored.get(k) != wanted.get(k)]
    parts = [f"{k} {_short(stored.get(k))} stored, {_short(wanted.get(k))} asked" for k in keys[:2]]
    return "; ".join(parts) or "another description"


def _short(value: object) -> str:
    ints = isinstance(value, list) and len(value) > 2 and all(isinstance(v, int) for v in value)
    if ints and value == list(range(value[0], value[-1] + 1)):
        return f"{value[0]}-{value[-1]}"
    text = json.dumps(value)
    return text if len(text) <= 30 else text[:27] + "..."


def reports_folder(explicit: str | None, full: bool, results: str | Path) -> Path:
    """Where a run's reports go: ``explicit``, else reports/ for a full run, else
    RESULTS/reports (the quick default never touches the committed reports/)."""
    if explicit is not None:
        return Path(explicit)
    return Path("reports") if full else Path(results) / "reports"


def stored_run(results: str | Path) -> tuple[Plan, list[dict], dict]:
    """The plan, the records and the meta of the ``reproduce`` run stored in the folder
    ``results``
    (read-only use: ``certify --results``, ``certify --counterexamples``).

    Raises :class:`mabsense.options.UsageError` (exit code 2) when the folder holds no
    store or its store records no plan, and :class:`StoreError` for a damaged store.
    """
    from mabsense.options import UsageError

    path = Path(results) / "results.sqlite"
    if not path.exists():
        raise UsageError(f"results: no stored results in {results} (run mabsense reproduce)")
    store = ResultStore(path)
    try:
        meta = store.meta()
        if "plan" not in meta:
            raise UsageError(f"results: {path} records no plan")
        plan = from_description(meta["plan"])
        return plan, store.records(plan), meta
    finally:
        store.close()
