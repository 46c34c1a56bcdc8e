"""The decision experiments of Section VI: one task's records, its size check, its runs.

POMCP's generator at horizon T with budget n is drawn from
``[seed, CONFIG_ID[c], i, T, n]``, so a record depends on (seed, c, i, T,
planner) only: the same seed gives the same records with one worker, N local
processes or a Dask cluster (tests/test_experiments.py compares them; only the
wall-clock ``seconds`` differ).

Each task first runs the exhaustive search, whose root Q-values are the
optimal Q*(b, a) of every root action, and scores every other planner's action
a against it: ``agree`` when Q*(b, a) >= V*(b) - AGREE_TOL (ties count as
agreement), ``loss`` = V*(b) - Q*(b, a).  RTBSS records also keep the root
upper bound U(b) and ``bound_gap`` = V*(b) - U(b) (> 0: the bound is invalid
at the root).  A task of one of the plan's first instances also computes the exact
occupancy bracket (module ``occupancy``).

:func:`run_tasks` runs tasks through the one runner (module ``runner``: workers,
Dask, progress, interrupts) and stores each task's records, and its brackets, as
soon as it finishes (module ``store``), so an interrupted run resumes where it
stopped and the resumed store equals an uninterrupted one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from mabsense.fast.experiments.runs import runner
from mabsense.fast.experiments.runs.plan import Plan, Task, planner_names
from mabsense.fast.experiments.runs.store import ResultStore

if TYPE_CHECKING:
    from mabsense.fast.search.decision import Decision
    from mabsense.fast.search.registry import Planner

__all__ = [
    "AGREE_TOL",
    "TaskResult",
    "check_plan",
    "run_task",
    "run_tasks",
    "solve_task",
    "warm",
]

#: A planner's action agrees with the optimum when its Q* is within this of V*.
AGREE_TOL = 1e-9
#: Bytes of one record held in memory (a dict of ~15 fields, with the report's share;
#: measured about 1 KB) and on disk (its JSON text, key columns and index; about 450 B).
RECORD_MEMORY = 1500
RECORD_DISK = 700
#: The kernel modules whose cache the decision tasks load (the compile notice).
KERNELS = ("mabsense.fast.search.exhaustive", "mabsense.fast.search.rtbss")


@dataclass(frozen=True)
class TaskResult:
    """What one task stores: its decision records and its exact occupancy brackets."""

    task: Task
    records: list[dict]
    occupancy: list[dict] = field(default_factory=list)


def _settings(name: str) -> Planner:
    """The settings of a planner named in a task by its label ("rtbss-pk", "pomcp-100",
    ...; fast/search/registry.py)."""
    from mabsense.fast.search.registry import settings_for_label

    return settings_for_label(name)


def solve_task(task: Task) -> TaskResult:
    """What one task stores: its records (:func:`run_task`) and its occupancy brackets."""
    from mabsense.fast.experiments.runs.occupancy import brackets
    from mabsense.reference.paper import instance_rng, paper_instance

    records = run_task(task)
    if not task.occupancy:
        return TaskResult(task, records)
    spec = paper_instance(instance_rng(task.seed, task.config, task.instance), task.config)
    return TaskResult(task, records, brackets(spec, task.config, task.instance, task.occupancy))


def run_task(task: Task) -> list[dict]:
    """Solve one task's decisions: one record per horizon x planner."""
    import numpy as np

    from mabsense.fast.model.problem import FactoredProblem
    from mabsense.fast.search.planners import plan as run_planner
    from mabsense.fast.search.settings import POMCP
    from mabsense.reference.paper import CONFIG_ID, instance_rng, paper_instance

    spec = paper_instance(instance_rng(task.seed, task.config, task.instance), task.config)
    problem = FactoredProblem.from_monitoring(spec)
    belief = problem.initial_belief()
    records = []
    for horizon in task.horizons:
        optimum = None
        for name in task.planners:
            settings, rng = _settings(name), None
            if isinstance(settings, POMCP):  # the budget keys POMCP's stream
                budget = settings.simulations
                key = [task.seed, CONFIG_ID[task.config], task.instance, horizon, budget]
                rng = np.random.default_rng(key)
            decision = run_planner(settings, problem, belief, horizon, rng=rng)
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


def check_plan(
    plan: Plan,
    *,
    max_nodes: int,
    max_memory: int | None = None,
    workers: int = 1,
    free_disk: int | None = None,
) -> int:
    """Refuse, in closed form and before anything is written, a plan too large to run.

    Checks the largest horizon of every planner of the plan on the paper's grid from
    its centre cell (the most actions, so the largest tree): depth, full tree
    against ``max_nodes`` and the Whittle arm trees
    (``fast.search.limits.check_search``); then the memory of the records (held
    for the reports, RECORD_MEMORY each) and of ``workers`` searches against
    ``max_memory`` (``mabsense.core.memory_limit``), and their disk space
    (RECORD_DISK each) against ``free_disk``.  Raises ``LimitError`` naming the
    option; returns the number of records of the plan.
    """
    from mabsense.core import LimitError, format_bytes, format_count, memory_limit
    from mabsense.fast.model.problem import FactoredProblem
    from mabsense.fast.search.limits import check_search, search_memory
    from mabsense.reference.paper import centre_cell, instance_rng, paper_instance

    records = sum(
        plan.beliefs * len(set(plan.horizons)) * len(planner_names(c, plan)) for c in plan.configs
    )
    horizon = max(plan.horizons)
    config = plan.configs[0]
    spec = paper_instance(instance_rng(plan.seed, config, 0), config).with_x0(centre_cell())
    problem = FactoredProblem.from_monitoring(spec)
    search = 0
    for name in sorted({n for c in plan.configs for n in planner_names(c, plan)}):
        settings = _settings(name)
        try:
            check_search(problem, settings, horizon, max_nodes=max_nodes, max_memory=2**62)
        except LimitError as error:
            raise LimitError("horizons", f"{name}: {str(error).split(': ', 1)[1]}") from None
        search = max(search, search_memory(problem, settings, horizon).total)
    memory = records * RECORD_MEMORY + workers * search
    limit, stated = memory_limit(max_memory)
    tasks_n = plan.beliefs * len(plan.configs)
    if memory > limit:
        raise LimitError(
            "beliefs",
            f"{format_count(tasks_n)} tasks with {format_count(records)} records need about "
            f"{format_bytes(memory)} of memory for the reports and {workers} worker(s); {stated}",
        )
    if free_disk is not None and records * RECORD_DISK > free_disk:
        raise LimitError(
            "beliefs",
            f"{format_count(records)} records need about {format_bytes(records * RECORD_DISK)} "
            f"on disk; the --results folder has {format_bytes(free_disk)} free",
        )
    return records


def warm() -> None:
    """Compile (or load from numba's cache) every kernel, so no record times the JIT; say
    on stderr when it compiles (the first run after an install or an edit)."""
    from mabsense.fast.search.planners import warm_up
    from mabsense.numba_cache import announce

    announce(KERNELS)
    warm_up()


def _name(task: Task) -> str:
    return f"task (config {task.config}, instance {task.instance})"


def run_tasks(
    todo: Sequence[Task],
    store: ResultStore,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    progress: bool = True,
    restore_signals: bool = True,
) -> None:
    """Run tasks and store their records as they finish (module ``runner``: workers,
    Dask, progress, interrupts).  Raises ``runner.Interrupted`` after Ctrl-C or SIGTERM
    and ``runner.TaskFailed`` when a task fails, every finished task stored first."""
    work = runner.Work(solve_task, warm, _name, unit="task")

    def keep(result: TaskResult) -> None:  # the brackets first: a task with records has them
        if result.occupancy:
            store.add_occupancy(result.occupancy)
        store.add(result.records)

    runner.run(
        todo,
        work,
        keep,
        workers=workers,
        scheduler=scheduler,
        progress=progress,
        restore_signals=restore_signals,
    )
