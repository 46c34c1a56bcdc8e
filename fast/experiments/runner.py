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

Interrupts (issue 10; tests/test_faults_interrupt.py).  While :func:`run_tasks`
runs, the first SIGINT (Ctrl-C) or SIGTERM raises KeyboardInterrupt in the
parent, and every later one is ignored until it has stopped, so a second Ctrl-C
cannot break the clean-up.  A signal during a store commit is delivered after it.
Worker processes ignore SIGINT from their first instruction (they are forked
with SIGINT ignored, and their initializer ignores it again): only the parent
decides, so no worker dies half-way through a result it is sending and no queue
is left locked.  On the interrupt the parent stores every result that has
arrived, cancels the pending tasks and terminates the workers (SIGTERM, then
SIGKILL after STOP_SECONDS), so the run stops within seconds with any number of
workers; the records of the finished tasks are kept, and a rerun computes the
rest, each record depending on (seed, key) only, so the resumed store equals an
uninterrupted one.  :class:`Interrupted` reports how many tasks were stored.
With one worker the tasks run in this process, and a signal takes effect when the
running numba kernel returns to Python (milliseconds at the paper's horizons, one
search's time at larger ones).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import signal
import threading
from collections.abc import Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import TYPE_CHECKING

import numpy as np
from tqdm import tqdm

from mabsense.fast.experiments.plan import CONFIG_ID, Plan, Task, instance_rng, planner_names
from mabsense.fast.experiments.store import ResultStore

if TYPE_CHECKING:
    from mabsense.fast.search.decision import Decision
    from mabsense.fast.search.registry import Planner

__all__ = ["AGREE_TOL", "Interrupted", "TaskFailed", "check_plan", "run_task", "run_tasks"]

#: A planner's action agrees with the optimum when its Q* is within this of V*.
AGREE_TOL = 1e-9
#: Seconds a terminated worker gets before it is killed.
STOP_SECONDS = 2.0
#: Seconds to wait for a Dask scheduler before the run is refused.
DASK_CONNECT_SECONDS = 5
#: Bytes of one record held in memory (a dict of ~15 fields, with the report's share;
#: measured about 1 KB) and on disk (its JSON text, key columns and index; about 450 B).
RECORD_MEMORY = 1500
RECORD_DISK = 700


class Interrupted(Exception):
    """Ctrl-C (or SIGTERM) stopped :func:`run_tasks`; ``stored`` of ``total`` tasks of
    this call were stored."""

    def __init__(self, stored: int, total: int) -> None:
        super().__init__(f"interrupted after storing {stored} of {total} tasks")
        self.stored = stored
        self.total = total


class TaskFailed(RuntimeError):
    """A task raised (a bug) or a worker process died; the finished tasks are stored."""


def _settings(name: str) -> Planner:
    """The settings of a planner named in a task by its label ("rtbss-pk", "pomcp-100",
    ...; fast/search/registry.py)."""
    from mabsense.fast.search.registry import settings_for_label

    return settings_for_label(name)


def run_task(task: Task) -> list[dict]:
    """Solve one task; returns one record per horizon x planner."""
    from mabsense.fast.experiments.instances import paper_instance
    from mabsense.fast.model.problem import FactoredProblem
    from mabsense.fast.search.planners import plan as run_planner
    from mabsense.fast.search.settings import POMCP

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
    ``max_memory`` (``reference.limits.memory_limit``), and their disk space
    (RECORD_DISK each) against ``free_disk``.  Raises ``LimitError`` naming the
    option; returns the number of records of the plan.
    """
    from mabsense.fast.experiments.instances import centre_cell, paper_instance
    from mabsense.fast.model.problem import FactoredProblem
    from mabsense.fast.search.limits import check_search, search_memory
    from mabsense.reference.limits import LimitError, format_bytes, format_count, memory_limit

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


def _warm_up() -> None:
    """Compile (or load from numba's cache) every kernel, so no record times the JIT."""
    from mabsense.fast.search.planners import warm_up

    warm_up()


def _worker_init() -> None:
    """A worker's initializer: ignore SIGINT, die at once on SIGTERM (module docstring),
    then warm up."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _warm_up()


class _Signals:
    """The parent's SIGINT/SIGTERM handling during a run (module docstring)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, restore: bool = True) -> None:
        self.restore = restore
        self.count = 0
        self.deferring = False
        self.pending = False
        self._previous: dict = {}

    def _handle(self, signum: int, frame: object) -> None:
        self.count += 1
        if self.count > 1:
            return  # already stopping: a second Ctrl-C changes nothing
        if self.deferring:
            self.pending = True
            return
        raise KeyboardInterrupt

    def __enter__(self) -> _Signals:
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, previous in self._previous.items():
            keep = sig == signal.SIGINT and self.count and not self.restore
            signal.signal(sig, signal.SIG_IGN if keep else previous)

    @contextlib.contextmanager
    def deferred(self) -> Iterator[None]:
        """A block (a store commit) that a first signal does not cut; it is raised after."""
        self.deferring = True
        try:
            yield
        finally:
            self.deferring = False
        if self.pending:
            self.pending = False
            raise KeyboardInterrupt

    @contextlib.contextmanager
    def forking(self) -> Iterator[None]:
        """A block that forks the workers: they start with SIGINT ignored and SIGTERM
        at its default (so that terminating a worker ends it even inside numba code)."""
        if threading.current_thread() is not threading.main_thread():
            yield
            return
        previous = {
            signal.SIGINT: signal.signal(signal.SIGINT, signal.SIG_IGN),
            signal.SIGTERM: signal.signal(signal.SIGTERM, signal.SIG_DFL),
        }
        try:
            yield
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)


def run_tasks(
    todo: Sequence[Task],
    store: ResultStore,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    progress: bool = True,
    restore_signals: bool = True,
) -> None:
    """Run tasks and store their records as they finish.

    ``workers`` > 1 uses local processes; ``scheduler`` (an address) uses a
    Dask distributed cluster instead.  Progress with ETA goes to stderr.
    Raises :class:`Interrupted` after Ctrl-C or SIGTERM and :class:`TaskFailed`
    when a task fails; either way every finished task is stored first and the
    workers are stopped (module docstring).  The SIGINT and SIGTERM handlers are
    restored on return, except with ``restore_signals=False`` after an interrupt:
    then SIGINT stays ignored, so that a program that is about to exit cannot be cut
    short by a second Ctrl-C (``mabsense reproduce``; its caller restores it).
    """
    if not todo:
        return
    stored = 0
    with _Signals(restore_signals) as signals:
        executor = _executor(todo, workers, scheduler, signals)
        bar = None
        try:
            executor.start()
            bar = tqdm(total=len(todo), desc="tasks", unit="task", disable=not progress)
            for records in executor.results():
                with signals.deferred():
                    store.add(records)
                    stored += 1
                bar.update()
        except KeyboardInterrupt:
            for records in executor.arrived():
                store.add(records)
                stored += 1
            raise Interrupted(stored, len(todo)) from None
        except TaskFailed:
            for records in executor.arrived():
                store.add(records)
            raise
        finally:
            executor.stop()
            if bar is not None:
                bar.close()


def _failed(task: Task, error: BaseException) -> TaskFailed:
    if isinstance(error, BrokenProcessPool):
        return TaskFailed(
            "a worker process died (killed by the system, out of memory?); the finished "
            "tasks are stored, rerun to resume"
        )
    return TaskFailed(
        f"task (config {task.config}, instance {task.instance}) failed: "
        f"{type(error).__name__}: {error}"
    )


class _Serial:
    """Tasks run one after the other in this process."""

    def __init__(self, todo: Sequence[Task]) -> None:
        self.todo = todo

    def start(self) -> None:
        _warm_up()

    def results(self) -> Iterator[list[dict]]:
        for task in self.todo:
            try:
                records = run_task(task)
            except Exception as error:
                raise _failed(task, error) from error
            yield records

    def arrived(self) -> list[list[dict]]:
        return []

    def stop(self) -> None:
        pass


class _Local:
    """Tasks run by a pool of local worker processes."""

    def __init__(self, todo: Sequence[Task], workers: int, signals: _Signals) -> None:
        self.todo, self.workers, self.signals = todo, workers, signals
        self.pool: ProcessPoolExecutor | None = None
        self.futures: dict[Future, Task] = {}
        self.taken: set[Future] = set()
        self.others: set = set()

    def start(self) -> None:
        self.others = set(multiprocessing.active_children())  # not ours to stop
        _warm_up()  # fills numba's on-disk cache once, before any worker loads it
        methods = multiprocessing.get_all_start_methods()
        context = multiprocessing.get_context("fork" if "fork" in methods else None)
        self.pool = ProcessPoolExecutor(
            max_workers=self.workers, mp_context=context, initializer=_worker_init
        )
        tasks = list(self.todo)
        with self.signals.forking():  # the workers are forked now (fork context)
            self.futures[self.pool.submit(run_task, tasks[0])] = tasks[0]
        for task in tasks[1:]:
            self.futures[self.pool.submit(run_task, task)] = task

    def results(self) -> Iterator[list[dict]]:
        for future in as_completed(self.futures):
            self.taken.add(future)
            try:
                records = future.result()
            except Exception as error:
                raise _failed(self.futures[future], error) from error
            yield records

    def arrived(self) -> list[list[dict]]:
        out = []
        for future in self.futures:
            if future in self.taken or not future.done() or future.cancelled():
                continue
            self.taken.add(future)
            if future.exception() is None:
                out.append(future.result())
        return out

    def stop(self) -> None:
        """Cancel what is pending and end the workers, within about STOP_SECONDS."""
        if self.pool is None:
            return
        pool, self.pool = self.pool, None
        processes = list(getattr(pool, "_processes", {}).values())  # no public accessor in 3.11
        pool.shutdown(wait=False, cancel_futures=True)
        _end(processes)
        pool.shutdown(wait=True)
        # A worker the pool's table no longer listed (it drops a dead worker's entry
        # while the manager thread tears down) is still our child: end it too.
        _end([p for p in multiprocessing.active_children() if p not in self.others])


def _end(processes: Sequence[multiprocessing.process.BaseProcess]) -> None:
    """SIGTERM each live process, then SIGKILL what is still alive after STOP_SECONDS."""
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(STOP_SECONDS)
        if process.is_alive():
            process.kill()
            process.join(STOP_SECONDS)


class _Dask:
    """Tasks run on a Dask distributed cluster."""

    def __init__(self, todo: Sequence[Task], scheduler: str) -> None:
        self.todo, self.scheduler = todo, scheduler
        self.client = None
        self.futures: dict = {}
        self.taken: set = set()

    def start(self) -> None:
        try:
            from distributed import Client
        except ImportError:
            raise ValueError(
                "scheduler: dask[distributed] is not installed (pip install 'mabsense[dask]')"
            ) from None
        _warm_up()
        try:
            self.client = Client(self.scheduler, timeout=DASK_CONNECT_SECONDS)
        except (OSError, ValueError, TypeError) as error:
            raise ValueError(
                f"scheduler: cannot connect to {self.scheduler[:80]!r}: {str(error)[:120]}"
            ) from None
        self.client.run(_warm_up)
        futures = self.client.map(run_task, list(self.todo), pure=False)
        self.futures = dict(zip(futures, self.todo, strict=True))

    def results(self) -> Iterator[list[dict]]:
        from distributed import as_completed as dask_completed

        for future in dask_completed(list(self.futures)):
            self.taken.add(future)
            try:
                records = future.result()
            except Exception as error:
                raise _failed(self.futures[future], error) from error
            yield records

    def arrived(self) -> list[list[dict]]:
        out = []
        for future in self.futures:
            if future not in self.taken and future.status == "finished":
                self.taken.add(future)
                out.append(future.result())
        return out

    def stop(self) -> None:
        if self.client is None:
            return
        client, self.client = self.client, None
        with contextlib.suppress(Exception):
            client.cancel(list(self.futures))
        with contextlib.suppress(Exception):
            client.close(timeout=STOP_SECONDS)


def _executor(
    todo: Sequence[Task], workers: int, scheduler: str | None, signals: _Signals
) -> _Serial | _Local | _Dask:
    if scheduler is not None:
        return _Dask(todo, scheduler)
    if workers > 1:
        return _Local(todo, workers, signals)
    return _Serial(todo)
