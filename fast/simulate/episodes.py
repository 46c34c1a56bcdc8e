"""Episodes as records of the resumable store, and the workers that run them.

A *job* is one episode (one problem, one episode seed) run by every planner of a
comparison, each at its own horizon; it returns one record per planner, and the
records go to a :class:`~mabsense.fast.experiments.store.ResultStore` as soon as
the job finishes, so an interrupted run resumes where it stopped.

Store keys.  The store's key (config, instance, horizon, planner) fits episodes
as it is: ``config`` names the experiment (the problem, the number of steps and
the seed, :func:`config_key`), ``instance`` is the episode index, ``horizon`` the
planner's look-ahead T and ``planner`` its label (``fast.search.registry.planner_label``).
A store file may so hold several experiments side by side; ``mabsense simulate``
keeps its episodes in ``RESULTS/simulate.sqlite``, apart from ``reproduce``'s
``results.sqlite`` (whose run description, the ``meta`` table, is that run's).

Determinism.  Episode e of seed S has the seed :func:`episode_seed` (S, e) and
every planner runs it with ``np.random.default_rng(episode seed)``
(``loop.streams``), so a record depends on (problem, steps, seed, e, planner, T)
only: the same records with one worker, N local processes or a Dask cluster
(tests/test_simulate_cli.py compares them); only the wall-clock fields differ
(:data:`CLOCK_KEYS`).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, is_dataclass
from typing import TYPE_CHECKING

import numpy as np
from tqdm import tqdm

from mabsense.fast.experiments.plan import Task
from mabsense.fast.search.registry import planner_label
from mabsense.fast.simulate.loop import STEP_KEYS

if TYPE_CHECKING:
    from mabsense.fast.experiments.store import ResultStore
    from mabsense.fast.model.problem import FactoredProblem
    from mabsense.fast.simulate.loop import Trajectory
    from mabsense.reference.domains import Monitoring

__all__ = [
    "CLOCK_KEYS",
    "EpisodeJob",
    "PaperSource",
    "SpecSource",
    "config_key",
    "episode_json",
    "episode_seed",
    "job_done",
    "problem_digest",
    "record",
    "run_episode",
    "run_jobs",
    "select",
    "settings_data",
    "store_key",
    "todo_jobs",
    "warm",
]

#: Wall-clock fields of a record (the only ones that differ between runs).
CLOCK_KEYS = ("seconds", "planner_seconds", "loop_seconds")


def episode_seed(*key: int) -> int:
    """The seed of an episode: the first 64-bit word of ``SeedSequence(key)``.

    ``np.random.default_rng(episode_seed(...))`` replays the episode alone.
    Raises ValueError for a negative key entry.
    """
    if any(k < 0 for k in key):
        raise ValueError(f"seed: must be >= 0, got {key}")
    return int(np.random.SeedSequence(list(key)).generate_state(1, np.uint64)[0])


def config_key(kind: str, problem: str, steps: int, seed: int) -> str:
    """The store's ``config`` of an experiment: ``kind:problem:steps=N:seed=S``."""
    return f"{kind}:{problem}:steps={steps}:seed={seed}"


def problem_digest(spec: Monitoring) -> str:
    """12 hex digits of the SHA-256 of a problem's exact JSON (reference/problem_file.py)."""
    from mabsense.reference.problem_file import to_data

    text = json.dumps(to_data(spec), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


@dataclass(frozen=True)
class SpecSource:
    """A problem given as an exact Monitoring instance (e.g. a problem file)."""

    spec: Monitoring

    def monitoring(self) -> Monitoring:
        """The exact instance."""
        return self.spec

    def build(self) -> FactoredProblem:
        """The factored float64 problem."""
        from mabsense.fast.model.problem import FactoredProblem

        return FactoredProblem.from_monitoring(self.spec)


@dataclass(frozen=True)
class PaperSource:
    """Instance ``instance`` of a configuration of Section VI (fast/experiments/instances.py),
    drawn from ``fast.experiments.plan.instance_rng(seed, config, instance)``."""

    config: str
    seed: int
    instance: int

    def monitoring(self) -> Monitoring:
        """The exact instance."""
        from mabsense.fast.experiments.instances import paper_instance
        from mabsense.fast.experiments.plan import instance_rng

        return paper_instance(instance_rng(self.seed, self.config, self.instance), self.config)

    def build(self) -> FactoredProblem:
        """The factored float64 problem."""
        from mabsense.fast.model.problem import FactoredProblem

        return FactoredProblem.from_monitoring(self.monitoring())


@dataclass(frozen=True)
class EpisodeJob:
    """One episode run by every planner: (settings, horizon) pairs, each labelled uniquely."""

    config: str
    episode: int
    seed: int
    source: SpecSource | PaperSource
    steps: int
    planners: tuple[tuple[object, int], ...]

    def tasks(self) -> list[Task]:
        """The store tasks of this job, one per planner (``ResultStore.done``)."""
        return [
            Task(self.config, self.episode, (h,), (planner_label(s),), self.seed)
            for s, h in self.planners
        ]


def settings_data(settings: object) -> dict:
    """The settings as JSON data: ``{"type": class name, field: value, ...}``."""
    fields = asdict(settings) if is_dataclass(settings) else {}
    return {"type": type(settings).__name__, **fields}


def record(job: EpisodeJob, trajectory: Trajectory) -> dict:
    """The stored record of one planner's episode: the ``--json`` episode object, the
    store key, node counts per step, the initial state and the wall-clock figures."""
    steps = []
    for t, step in enumerate(trajectory):
        step["belief_nodes"] = int(trajectory.belief_nodes[t])
        step["action_nodes"] = int(trajectory.action_nodes[t])
        steps.append(step)
    return {
        "config": job.config,
        "instance": job.episode,
        "horizon": trajectory.horizon,
        "planner": trajectory.planner,
        "seed": job.seed,
        "settings": settings_data(trajectory.settings),
        "gamma": trajectory.gamma,
        "x0": trajectory.x0,
        "prior": [float(v) for v in trajectory.prior],
        "initial_truth": [int(v) for v in trajectory.initial_truth],
        "initial_entropy": trajectory.initial_entropy,
        "steps": steps,
        "total_reward": trajectory.total_reward,
        "discounted_reward": trajectory.discounted_reward,
        "final_entropy": trajectory.final_entropy,
        "planner_seconds": trajectory.planner_seconds,
        "loop_seconds": trajectory.loop_seconds,
    }


def episode_json(rec: dict) -> dict:
    """The episode object of ``mabsense simulate --json``: ``planner``, ``seed``,
    ``steps`` (keys ``loop.STEP_KEYS``), ``total_reward``, ``discounted_reward``."""
    return {
        "planner": rec["planner"],
        "seed": rec["seed"],
        "steps": [{k: s[k] for k in STEP_KEYS} for s in rec["steps"]],
        "total_reward": rec["total_reward"],
        "discounted_reward": rec["discounted_reward"],
    }


def run_episode(job: EpisodeJob) -> list[dict]:
    """Run one job: every planner on the episode, from the same episode seed."""
    from mabsense.fast.simulate.loop import simulate

    problem = job.source.build()
    out = []
    for settings, horizon in job.planners:
        rng = np.random.default_rng(job.seed)
        trajectory = simulate(settings, problem, steps=job.steps, horizon=horizon, rng=rng)
        out.append(record(job, trajectory))
    return out


#: The kind of the episode records in a result store (``ResultStore.add_items``).
KIND = "episodes"


def store_key(config: str, instance: int, horizon: int, planner: str) -> str:
    """The store key of one planner's episode: unique per (config, episode, T, planner)."""
    return f"{config}|{instance}|{horizon}|{planner}"


def _job_keys(job: EpisodeJob) -> list[str]:
    return [store_key(t.config, t.instance, t.horizons[0], t.planners[0]) for t in job.tasks()]


def job_done(store: ResultStore | set[str], job: EpisodeJob) -> bool:
    """Whether every record of the job is stored (in ``store``, or a set of its keys)."""
    keys = store if isinstance(store, set) else store.keys(KIND)
    return all(k in keys for k in _job_keys(job))


def todo_jobs(store: ResultStore, jobs: Sequence[EpisodeJob]) -> list[EpisodeJob]:
    """The jobs whose records are not all stored, in order."""
    keys = store.keys(KIND)
    return [job for job in jobs if not job_done(keys, job)]


def select(store: ResultStore, jobs: Sequence[EpisodeJob]) -> list[dict]:
    """The records of these jobs (a store may hold more), in store key order."""
    wanted = {k for job in jobs for k in _job_keys(job)}
    return [r for k, r in sorted(store.items(KIND).items()) if k in wanted]


def warm(planners: Sequence[tuple[object, int]]) -> None:
    """Compile (or load from numba's cache) what these planners and the loop call."""
    from mabsense.fast.simulate.loop import warm as warm_one

    for settings, _ in planners:
        warm_one(settings)


def run_jobs(
    todo: Sequence[EpisodeJob],
    store: ResultStore,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    progress: bool = True,
) -> None:
    """Run jobs and store their records as each finishes (progress with ETA on stderr).

    ``workers`` > 1 uses local processes; ``scheduler`` (an address) a Dask
    distributed cluster instead.  On Ctrl-C the pending jobs are cancelled and
    the stored records stay; the KeyboardInterrupt propagates.
    """
    bar = tqdm(total=len(todo), desc="episodes", unit="episode", disable=not progress)
    try:
        for records in _execute(todo, workers, scheduler):
            store.add_items(
                KIND,
                [
                    (store_key(r["config"], r["instance"], r["horizon"], r["planner"]), r)
                    for r in records
                ],
            )
            bar.update()
    finally:
        bar.close()


def _planners(todo: Sequence[EpisodeJob]) -> list[tuple[object, int]]:
    seen: dict[tuple[str, int], tuple[object, int]] = {}
    for job in todo:
        for s, h in job.planners:
            seen.setdefault((planner_label(s), h), (s, h))
    return list(seen.values())


def _execute(todo: Sequence[EpisodeJob], workers: int, scheduler: str | None) -> Iterator[list]:
    if not todo:
        return
    planners = _planners(todo)
    warm(planners)  # fills numba's on-disk cache once, before any worker loads it
    if scheduler is not None:
        yield from _execute_dask(todo, scheduler, planners)
    elif workers > 1:
        with ProcessPoolExecutor(
            max_workers=workers, initializer=warm, initargs=(planners,)
        ) as pool:
            futures = [pool.submit(run_episode, job) for job in todo]
            try:
                for future in as_completed(futures):
                    yield future.result()
            except BaseException:
                for f in futures:
                    f.cancel()
                raise
    else:
        for job in todo:
            yield run_episode(job)


def _execute_dask(
    todo: Sequence[EpisodeJob], scheduler: str, planners: list[tuple[object, int]]
) -> Iterator[list]:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError:
        raise ValueError(
            "scheduler: dask[distributed] is not installed (pip install 'mabsense[dask]')"
        ) from None
    with Client(scheduler) as client:
        client.run(warm, planners)
        futures = client.map(run_episode, list(todo), pure=False)
        try:
            for future in dask_completed(futures):
                yield future.result()
        except BaseException:
            client.cancel(futures)
            raise
