"""Running the experiments of Section VI: one task's records, and workers.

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
at the root).

Records go to the store (module ``store``) as soon as a task finishes.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import TYPE_CHECKING

import numpy as np
from tqdm import tqdm

from mabsense.fast.experiments.plan import CONFIG_ID, Task, instance_rng
from mabsense.fast.experiments.store import ResultStore

if TYPE_CHECKING:
    from mabsense.fast.search.planners import Decision, Planner

__all__ = ["AGREE_TOL", "run_task", "run_tasks"]

#: A planner's action agrees with the optimum when its Q* is within this of V*.
AGREE_TOL = 1e-9


def _settings(name: str) -> Planner:
    """The settings of a planner named in a task ("rtbss-pk", "pomcp-100", ...)."""
    from mabsense.fast.search.planners import POMCP, RTBSS, Exhaustive

    if name == "exhaustive":
        return Exhaustive()
    if name.startswith("rtbss-"):
        return RTBSS(bound=name.removeprefix("rtbss-"))
    if name.startswith("pomcp-"):
        return POMCP(simulations=int(name.removeprefix("pomcp-")))
    raise ValueError(f"unknown planner {name!r}")


def run_task(task: Task) -> list[dict]:
    """Solve one task; returns one record per horizon x planner."""
    from mabsense.fast.experiments.instances import paper_instance
    from mabsense.fast.model.problem import FactoredProblem
    from mabsense.fast.search.planners import plan as run_planner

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


def _warm_up() -> None:
    """Compile (or load from numba's cache) every kernel, so no record times the JIT."""
    from mabsense.fast.search.planners import warm_up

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
