"""Episodes as records of the resumable store, and the workers that run them.

A *job* is one episode (one problem, one episode seed) run by every planner of a
comparison, each at its own horizon; it returns one record per planner, and the
records go to a :class:`~mabsense.fast.experiments.runs.store.ResultStore` as soon as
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
(:data:`CLOCK_KEYS`).  The jobs run through the one task runner
(fast/experiments/runs/runner.py: workers, Dask, progress, and Ctrl-C: exit within
seconds, every finished episode kept).

Pieces and sizes (issue 23 item 2).  An episode record is stored as a head (every
field but the steps, and ``step_rows``; kind ``episodes``) and its steps in rows of at
most :data:`STEPS_PER_ROW` steps (kind ``episode-steps``, keys ``KEY#0``, ``KEY#1``...),
in one transaction, so no
row grows with the episode (SQLite refuses rows above 1 GB) and a long episode is
never one blob; :func:`select` joins them again.  :func:`check_episodes` refuses,
before any work, episodes whose records would not fit in memory (they are all held
for the summary and the report): STEP_MEMORY + STEP_MEMORY_PER_CELL * M bytes per
step and planner of an M-cell problem (measured with tracemalloc on the 6 x 6 grid:
tests/test_simulate_cli.py::test_step_memory_estimate_covers_a_record), and on disk
STEP_DISK_PER_CELL * M + STEP_DISK bytes per step (its JSON text).
"""

from __future__ import annotations

import functools
import hashlib
import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, is_dataclass
from typing import TYPE_CHECKING

import numpy as np

from mabsense.fast.experiments.runs import runner
from mabsense.fast.experiments.runs.plan import Task
from mabsense.fast.search.registry import planner_label

if TYPE_CHECKING:
    from mabsense.fast.experiments.runs.store import ResultStore
    from mabsense.fast.model.problem import FactoredProblem
    from mabsense.fast.simulate.loop import Trajectory
    from mabsense.reference.domains import Monitoring

__all__ = [
    "CLOCK_KEYS",
    "STEPS_PER_ROW",
    "EpisodeJob",
    "PaperSource",
    "SpecSource",
    "check_episodes",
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
#: Steps per stored row of an episode (module docstring).
STEPS_PER_ROW = 1000
#: Bytes per recorded step held in memory, besides STEP_MEMORY_PER_CELL per cell (the
#: step's dict, its floats and the belief and truth lists; with a margin).
STEP_MEMORY = 1200
STEP_MEMORY_PER_CELL = 60
#: Bytes per step on disk (its JSON text), besides STEP_DISK_PER_CELL per cell.
STEP_DISK = 250
STEP_DISK_PER_CELL = 25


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
    """Instance ``instance`` of a configuration of Section VI (reference/paper.py),
    drawn from ``mabsense.reference.paper.instance_rng(seed, config, instance)``."""

    config: str
    seed: int
    instance: int

    def monitoring(self) -> Monitoring:
        """The exact instance."""
        from mabsense.reference.paper import instance_rng, paper_instance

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
    from mabsense.fast.simulate.loop import STEP_KEYS  # the loop's kernels: on use only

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


#: The kind of the episode records in a result store (``ResultStore.add_items``), and of
#: their steps (module docstring).
KIND = "episodes"
STEPS_KIND = "episode-steps"


def store_key(config: str, instance: int, horizon: int, planner: str) -> str:
    """The store key of one planner's episode: unique per (config, episode, T, planner)."""
    return f"{config}|{instance}|{horizon}|{planner}"


def pieces(rec: dict) -> tuple[tuple[str, dict], list[tuple[str, dict]]]:
    """The stored rows of one record: its head, and its steps in rows of STEPS_PER_ROW."""
    key = store_key(rec["config"], rec["instance"], rec["horizon"], rec["planner"])
    steps = rec["steps"]
    rows = [steps[i : i + STEPS_PER_ROW] for i in range(0, len(steps), STEPS_PER_ROW)]
    head = {k: v for k, v in rec.items() if k != "steps"}
    head["step_rows"] = len(rows)
    return (key, head), [(f"{key}#{k}", {"steps": row}) for k, row in enumerate(rows)]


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
    """The records of these jobs (a store may hold more), in store key order, each joined
    from its stored rows (module docstring; a record of an older store is one row)."""
    wanted = {k for job in jobs for k in _job_keys(job)}
    heads = store.items(KIND)
    steps = store.items(STEPS_KIND)
    out = []
    for key in sorted(wanted & heads.keys()):
        head = dict(heads[key])
        n = head.pop("step_rows", None)
        if n is not None:
            head["steps"] = [s for k in range(n) for s in steps[f"{key}#{k}"]["steps"]]
        out.append(head)
    return out


def warm(planners: Sequence[tuple[object, int]]) -> None:
    """Compile (or load from numba's cache) what these planners and the loop call."""
    from mabsense.fast.simulate.loop import warm as warm_one

    for settings, _ in planners:
        warm_one(settings)


def check_episodes(
    episodes: int, planners: int, steps: int, cells: int, max_memory: int | None = None
) -> None:
    """Refuse (``LimitError`` naming --steps or --episodes), before any work, episodes
    whose records need more memory than ``max_memory`` (``mabsense.core.memory_limit``)."""
    from mabsense.core import LimitError, format_bytes, format_count, memory_limit

    per_step = STEP_MEMORY + STEP_MEMORY_PER_CELL * cells
    one = steps * per_step * planners
    limit, stated = memory_limit(max_memory)
    if one > limit:
        raise LimitError(
            "--steps",
            f"{format_count(steps)} steps of {planners} planner(s) need about "
            f"{format_bytes(one)} of memory per episode; {stated}",
        )
    if episodes * one > limit:
        raise LimitError(
            "--episodes",
            f"{format_count(episodes)} episodes of {format_count(steps)} steps and {planners} "
            f"planner(s) need about {format_bytes(episodes * one)} of memory for their "
            f"records; {stated}",
        )


def _planners(todo: Sequence[EpisodeJob]) -> list[tuple[object, int]]:
    seen: dict[tuple[str, int], tuple[object, int]] = {}
    for job in todo:
        for s, h in job.planners:
            seen.setdefault((planner_label(s), h), (s, h))
    return list(seen.values())


def _name(job: EpisodeJob) -> str:
    return f"episode {job.episode} of {job.config}"


def run_jobs(
    todo: Sequence[EpisodeJob],
    store: ResultStore,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    progress: bool = True,
    restore_signals: bool = True,
) -> None:
    """Run jobs through the one runner and store their records as each finishes
    (module docstring).  Raises ``runner.Interrupted`` after Ctrl-C (every finished
    episode stored) and ``runner.TaskFailed`` when a job fails."""
    if not todo:
        return
    work = runner.Work(run_episode, functools.partial(warm, _planners(todo)), _name, "episode")

    def keep(records: list[dict]) -> None:  # the steps first: a stored head has its steps
        split = [pieces(r) for r in records]
        store.add_items(STEPS_KIND, [row for _, rows in split for row in rows])
        store.add_items(KIND, [head for head, _ in split])

    runner.run(
        todo,
        work,
        keep,
        workers=workers,
        scheduler=scheduler,
        progress=progress,
        restore_signals=restore_signals,
    )
