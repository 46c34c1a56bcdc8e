"""The experiments of Section VI: tasks, records, a resumable store, workers.

A *configuration* is one of the paper's four instance families ("1" = Case 1,
"2-slow", "2-medium", "2-fast" = Case 2); a *task* is one instance of a
configuration solved at every requested horizon by every planner of that
configuration.  Instance i of configuration c is drawn from
``np.random.default_rng([seed, CONFIG_ID[c], i])`` and POMCP's generator at
horizon T with budget n from ``[seed, CONFIG_ID[c], i, T, n]``, so a record
depends on (seed, c, i, T, planner) only: the same seed gives the same records
with one worker, N local processes or a Dask cluster (tests/test_experiments.py
compares them; only the wall-clock ``seconds`` differ).

Each task first runs the exhaustive search, whose root Q-values are the
optimal Q*(b, a) of every root action, and scores every other planner's action
a against it: ``agree`` when Q*(b, a) >= V*(b) - AGREE_TOL (ties count as
agreement), ``loss`` = V*(b) - Q*(b, a).  RTBSS records also keep the root
upper bound U(b) and ``bound_gap`` = V*(b) - U(b) (> 0: the bound is invalid
at the root).

Records are stored as soon as a task finishes (SQLite, one row per instance x
planner x horizon); a rerun skips the stored tasks, so an interrupted run
resumes where it stopped and loses nothing.
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from tqdm import tqdm

if TYPE_CHECKING:
    from fast.planners import Decision, Planner

__all__ = [
    "AGREE_TOL",
    "CONFIGS",
    "CONFIG_ID",
    "Plan",
    "ResultStore",
    "Task",
    "describe",
    "from_description",
    "planner_names",
    "run_task",
    "run_tasks",
    "tasks",
]

#: A planner's action agrees with the optimum when its Q* is within this of V*.
AGREE_TOL = 1e-9

CONFIGS = ("1", "2-slow", "2-medium", "2-fast")
CONFIG_ID = {c: i + 1 for i, c in enumerate(CONFIGS)}
#: The paper's greedy bounds and the valid Lagrangian bounds (issue 5).
RTBSS_BOUNDS = ("pu", "pk", "whittle", "whittle-k")


@dataclass(frozen=True)
class Plan:
    """What a run computes: the paper's sizes with ``full``, a reduced default otherwise."""

    configs: tuple[str, ...]
    horizons: tuple[int, ...]
    beliefs: int
    pomcp_budgets: tuple[int, ...]
    seed: int

    @classmethod
    def make(
        cls,
        *,
        full: bool = False,
        case: str = "all",
        horizons: Sequence[int] | None = None,
        beliefs: int | None = None,
        seed: int = 2015,
        pomcp_budgets: Sequence[int] | None = None,
    ) -> Plan:
        """The reduced default (100 beliefs, T = 1..5, POMCP 10..10^3) or ``full``
        (1000 beliefs, T = 1..6, POMCP 10..10^4); explicit options override."""
        configs = {"1": ("1",), "2": CONFIGS[1:], "all": CONFIGS}.get(case)
        if configs is None:
            raise ValueError(f"case: expected 1, 2 or all, got {case!r}")
        default_h = tuple(range(1, 7)) if full else tuple(range(1, 6))
        default_n = (10, 100, 1000, 10000) if full else (10, 100, 1000)
        plan = cls(
            configs=configs,
            horizons=tuple(horizons) if horizons else default_h,
            beliefs=beliefs if beliefs is not None else (1000 if full else 100),
            pomcp_budgets=tuple(pomcp_budgets) if pomcp_budgets else default_n,
            seed=seed,
        )
        if not plan.horizons or min(plan.horizons) < 1:
            raise ValueError(f"horizons: must be integers >= 1, got {plan.horizons}")
        if plan.beliefs < 1:
            raise ValueError(f"beliefs: must be at least 1, got {plan.beliefs}")
        return plan


def describe(plan: Plan) -> dict:
    """The JSON description of a plan, stored with its records."""
    return {
        "configs": list(plan.configs),
        "horizons": list(plan.horizons),
        "beliefs": plan.beliefs,
        "pomcp_budgets": list(plan.pomcp_budgets),
        "seed": plan.seed,
    }


def from_description(data: dict) -> Plan:
    """The plan of a stored description (inverse of :func:`describe`)."""
    return Plan(
        configs=tuple(data["configs"]),
        horizons=tuple(data["horizons"]),
        beliefs=data["beliefs"],
        pomcp_budgets=tuple(data["pomcp_budgets"]),
        seed=data["seed"],
    )


def planner_names(config: str, plan: Plan) -> list[str]:
    """The planners run on a configuration, in record order (exhaustive first)."""
    names = ["exhaustive"] + [f"rtbss-{b}" for b in RTBSS_BOUNDS]
    if config == "1":
        names += [f"pomcp-{n}" for n in plan.pomcp_budgets]
    return names


@dataclass(frozen=True)
class Task:
    """One instance of one configuration, at every horizon of the plan."""

    config: str
    instance: int
    horizons: tuple[int, ...]
    planners: tuple[str, ...]
    seed: int


def tasks(plan: Plan) -> list[Task]:
    """Every task of a plan, configuration by configuration."""
    return [
        Task(c, i, plan.horizons, tuple(planner_names(c, plan)), plan.seed)
        for c in plan.configs
        for i in range(plan.beliefs)
    ]


def instance_rng(seed: int, config: str, instance: int) -> np.random.Generator:
    """The generator of instance ``instance`` of ``config``."""
    return np.random.default_rng([seed, CONFIG_ID[config], instance])


def _settings(name: str) -> Planner:
    """The settings of a planner named in a task ("rtbss-pk", "pomcp-100", ...)."""
    from fast.planners import POMCP, RTBSS, Exhaustive

    if name == "exhaustive":
        return Exhaustive()
    if name.startswith("rtbss-"):
        return RTBSS(bound=name.removeprefix("rtbss-"))
    if name.startswith("pomcp-"):
        return POMCP(simulations=int(name.removeprefix("pomcp-")))
    raise ValueError(f"unknown planner {name!r}")


def run_task(task: Task) -> list[dict]:
    """Solve one task; returns one record per horizon x planner."""
    from fast.instances import paper_instance
    from fast.planners import plan as run_planner
    from fast.problem import FactoredProblem

    spec = paper_instance(instance_rng(task.seed, task.config, task.instance), task.config)
    problem = FactoredProblem.from_monitoring(spec)
    belief = problem.initial_belief()
    records = []
    for horizon in task.horizons:
        optimum = None
        for name in task.planners:
            rng = None
            if name.startswith("pomcp-"):
                budget = int(name.removeprefix("pomcp-"))
                key = [task.seed, CONFIG_ID[task.config], task.instance, horizon, budget]
                rng = np.random.default_rng(key)
            decision = run_planner(_settings(name), problem, belief, horizon, rng=rng)
            if optimum is None:
                optimum = decision
            records.append(_record(task, spec.x0, horizon, name, decision, optimum))
    return records


def _record(
    task: Task, x0: int, horizon: int, name: str, decision: Decision, optimum: Decision
) -> dict:
    """One stored record, scored against the exhaustive optimum (module docstring)."""
    v_star = optimum.value
    q_star = optimum.q_values[decision.action]
    record = {
        "config": task.config,
        "instance": task.instance,
        "horizon": horizon,
        "planner": name,
        "x0": x0,
        "action": int(decision.action),
        "value": float(decision.value),
        "v_star": float(v_star),
        "q_star": float(q_star),
        "loss": float(v_star - q_star),
        "agree": bool(q_star >= v_star - AGREE_TOL),
        "belief_nodes": int(decision.belief_nodes),
        "action_nodes": int(decision.action_nodes),
        "seconds": float(decision.seconds),
    }
    root_bound = decision.stats.get("root_bound")
    if root_bound is not None:
        record["root_bound"] = float(root_bound)
        record["bound_gap"] = float(v_star - root_bound)
    return record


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


def _warm_up() -> None:
    """Compile (or load from numba's cache) every kernel, so no record times the JIT."""
    from fast.planners import warm_up

    warm_up()


def run_tasks(
    todo: Sequence[Task],
    store: ResultStore,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    progress: bool = True,
) -> None:
    """Run tasks and store their records as they finish.

    ``workers`` > 1 uses local processes; ``scheduler`` (an address) uses a
    Dask distributed cluster instead.  Progress with ETA goes to stderr.
    """
    bar = tqdm(total=len(todo), desc="tasks", unit="task", disable=not progress)
    try:
        for records in _execute(todo, workers, scheduler):
            store.add(records)
            bar.update()
    finally:
        bar.close()


def _execute(todo: Sequence[Task], workers: int, scheduler: str | None) -> Iterator[list[dict]]:
    if not todo:
        return
    _warm_up()  # fills numba's on-disk cache once, before any worker loads it
    if scheduler is not None:
        yield from _execute_dask(todo, scheduler)
    elif workers > 1:
        with ProcessPoolExecutor(max_workers=workers, initializer=_warm_up) as pool:
            futures = [pool.submit(run_task, t) for t in todo]
            for future in as_completed(futures):
                yield future.result()
    else:
        for t in todo:
            yield run_task(t)


def _execute_dask(todo: Sequence[Task], scheduler: str) -> Iterator[list[dict]]:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError:
        raise ValueError(
            "scheduler: dask[distributed] is not installed (pip install 'mabsense[dask]')"
        ) from None
    with Client(scheduler) as client:
        client.run(_warm_up)
        futures = client.map(run_task, list(todo), pure=False)
        for future in dask_completed(futures):
            yield future.result()
