"""The resumable SQLite store of experiment records.

Records are stored as soon as a task finishes (one row per instance x planner x
horizon); a rerun skips the stored tasks, so an interrupted run resumes where it
stopped and loses nothing.
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Iterable
from pathlib import Path

from mabsense.fast.experiments.plan import Plan, Task, planner_names

__all__ = ["ResultStore"]


class ResultStore:
    """An SQLite file of records, keyed (config, instance, horizon, planner).

    The first run writes its plan's seed; a later run with another seed is
    refused (the store would mix two experiments).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.db = sqlite3.connect(self.path)
        self.db.execute(
            "CREATE TABLE IF NOT EXISTS records (config TEXT, instance INTEGER, "
            "horizon INTEGER, planner TEXT, data TEXT, "
            "PRIMARY KEY (config, instance, horizon, planner))"
        )
        self.db.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
        self.db.commit()

    def close(self) -> None:
        """Close the database."""
        self.db.close()

    def meta(self) -> dict[str, object]:
        """The stored run description (seed, command, revision, plan...), decoded."""
        return {k: json.loads(v) for k, v in self.db.execute("SELECT key, value FROM meta")}

    def set_meta(self, values: dict[str, object]) -> None:
        """Store run description entries (JSON-encoded values)."""
        self.db.executemany(
            "INSERT OR REPLACE INTO meta VALUES (?, ?)",
            [(k, json.dumps(v)) for k, v in values.items()],
        )
        self.db.commit()

    def check_seed(self, seed: int) -> None:
        """Refuse to mix records of two seeds."""
        stored = self.meta().get("seed")
        if stored is not None and stored != seed:
            raise ValueError(
                f"results: {self.path} holds records of seed {stored}, not {seed}; "
                "use another --results folder"
            )

    def add(self, records: Iterable[dict]) -> None:
        """Store records (a task's records in one transaction)."""
        rows = [
            (r["config"], r["instance"], r["horizon"], r["planner"], json.dumps(r, sort_keys=True))
            for r in records
        ]
        self.db.executemany("INSERT OR REPLACE INTO records VALUES (?, ?, ?, ?, ?)", rows)
        self.db.commit()

    def done(self, task: Task) -> bool:
        """Whether every record of a task is stored."""
        (count,) = self.db.execute(
            "SELECT COUNT(*) FROM records WHERE config = ? AND instance = ? "
            f"AND horizon IN ({','.join('?' * len(task.horizons))}) "
            f"AND planner IN ({','.join('?' * len(task.planners))})",
            (task.config, task.instance, *task.horizons, *task.planners),
        ).fetchone()
        return count == len(task.horizons) * len(task.planners)

    def records(self, plan: Plan | None = None) -> list[dict]:
        """The stored records (of one plan only, if given; a store may hold more), in key order."""
        rows = self.db.execute(
            "SELECT data FROM records ORDER BY config, instance, horizon, planner"
        )
        records = [json.loads(data) for (data,) in rows]
        if plan is None:
            return records
        wanted = {
            (c, i, t, p)
            for c in plan.configs
            for i in range(plan.beliefs)
            for t in plan.horizons
            for p in planner_names(c, plan)
        }
        return [
            r for r in records if (r["config"], r["instance"], r["horizon"], r["planner"]) in wanted
        ]
