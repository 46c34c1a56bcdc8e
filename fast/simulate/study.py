"""The paper's domain in closed loop: the study ``mabsense reproduce`` runs (issue 14).

On the 6 x 6 grid, Case 1 and Case 2 with medium dynamics, episode i of a case is
instance i of Section VI (reference/paper.py: x0, the prior and the
chains drawn from ``instance_rng(seed, case, i)``, the instances of
``reproduce``'s own experiments), its truth drawn from that prior, and every
planner runs it from the same episode seed (common random numbers,
fast/simulate/loop.py):

* greedy pi_G and the uniformly random policy;
* exhaustive search at T = 3;
* RTBSS with the valid k-step Lagrangian bound (whittle-k) at T = 6;
* POMCP with 1000 simulations (random rollouts) at T = 6.

``--full``: 100 episodes of 50 steps per case; the quick default: 20 episodes of 50
steps.  Episodes go to ``RESULTS/closed_loop.sqlite`` as they finish (module
``episodes``) and the report, reports/closed_loop.md (quick: under the results
folder), is written from the stored records alone (:func:`write_study_report`,
also called by ``mabsense report``).

The question the report answers: does look-ahead beyond greedy gather measurably
more information over a mission?  A look-ahead planner gathers measurably more
than greedy in a case when the paired 95% interval of its discounted-reward
difference lies above 0 (fast/simulate/summary.py).
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import dataclass
from pathlib import Path

from mabsense.fast.search.registry import planner_label
from mabsense.fast.simulate import episodes as ep
from mabsense.fast.simulate.summary import by_planner, mean_interval, paired, verdict
from mabsense.reference.paper import CONFIG_ID

__all__ = [
    "Study",
    "check_study",
    "report_hook",
    "run_study",
    "study_of",
    "write_study_report",
]

#: The cases of the study and their names in the report.
CASE_NAMES = {"1": "Case 1 (r_i stationary)", "2-medium": "Case 2, medium dynamics (r_i = w_i)"}
#: The store file of the study, in the results folder.
STORE_NAME = "closed_loop.sqlite"


def study_planners() -> tuple[tuple[object, int], ...]:
    """(settings, horizon) of the study's planners, in report order: the issue's five,
    and the index policy (issue 13) at T = 6 as a third baseline."""
    from mabsense.fast.search.baselines import Greedy, Random
    from mabsense.fast.search.settings import POMCP, RTBSS, Exhaustive, Index

    return (
        (Greedy(), 1),
        (Random(), 1),
        (Index(), 6),
        (Exhaustive(), 3),
        (RTBSS(bound="whittle-k"), 6),
        (POMCP(simulations=1000), 6),
    )


@dataclass(frozen=True)
class Study:
    """What the study computes: cases, episodes per case, steps per episode, seed."""

    cases: tuple[str, ...]
    episodes: int
    steps: int
    seed: int

    @classmethod
    def make(
        cls, *, full: bool = False, case: str = "all", seed: int = 2015, episodes: int | None = None
    ) -> Study:
        """The --full study (100 episodes of 50 steps per case) or the quick one (20 of
        50); ``case`` "1", "2" (medium dynamics) or "all"; ``episodes`` overrides."""
        cases = {"1": ("1",), "2": ("2-medium",), "all": ("1", "2-medium")}.get(case)
        if cases is None:
            raise ValueError(f"case: expected 1, 2 or all, got {case!r}")
        if seed < 0:
            raise ValueError(f"seed: must be >= 0 for the closed-loop study, got {seed}")
        if episodes is None:
            episodes = 100 if full else 20
        if episodes < 1:
            raise ValueError(f"episodes: must be at least 1, got {episodes}")
        return cls(cases, episodes, 50, seed)

    def describe(self) -> dict:
        """The JSON description stored with the records."""
        return {
            "cases": list(self.cases),
            "episodes": self.episodes,
            "steps": self.steps,
            "seed": self.seed,
        }

    @classmethod
    def from_description(cls, data: dict) -> Study:
        """Inverse of :meth:`describe`."""
        return cls(tuple(data["cases"]), data["episodes"], data["steps"], data["seed"])

    def config(self, case: str) -> str:
        """The store's ``config`` of a case."""
        return ep.config_key("closed-loop", case, self.steps, self.seed)

    def jobs(self, case: str | None = None) -> list[ep.EpisodeJob]:
        """Every episode of the study (of one case, if given)."""
        planners = study_planners()
        return [
            ep.EpisodeJob(
                self.config(c),
                i,
                ep.episode_seed(self.seed, CONFIG_ID[c], i),
                ep.PaperSource(c, self.seed, i),
                self.steps,
                planners,
            )
            for c in self.cases
            if case in (None, c)
            for i in range(self.episodes)
        ]


def study_of(args: argparse.Namespace) -> Study:
    """The study of a ``mabsense reproduce`` run (its --full, --case, --seed): --episodes
    episodes per case, else the study's default (20, --full 100) or --beliefs if that is
    smaller.  ValueError naming a bad field."""
    episodes = getattr(args, "episodes", None)
    if episodes is None and args.beliefs is not None:  # a smaller run, a smaller study
        episodes = min(args.beliefs, Study.make(full=args.full).episodes)
    return Study.make(full=args.full, case=args.case, seed=args.seed, episodes=episodes)


def check_study(study: Study, max_memory: int | None = None) -> None:
    """Refuse, before any work, a study whose records would not fit in memory (all of
    them are read for its report; fast/simulate/episodes.py ``check_episodes``)."""
    from mabsense.reference.paper import CASES

    cells = 36  # the paper's 6 x 6 grid (reference/paper.py)
    if not set(study.cases) <= set(CASES):
        raise ValueError(f"case: expected any of {sorted(CASES)}, got {list(study.cases)}")
    episodes = study.episodes * len(study.cases)
    ep.check_episodes(episodes, len(study_planners()), study.steps, cells, max_memory)


def run_study(
    study: Study,
    results: str | Path,
    *,
    command: str,
    workers: int = 1,
    scheduler: str | None = None,
    progress: bool = True,
    revision: str | None = None,
) -> None:
    """Run (or resume) the study and store its episodes in RESULTS/closed_loop.sqlite
    (:func:`write_study_report` writes its report from them).  Raises
    ``runner.Interrupted`` after Ctrl-C, every finished episode stored.

    ``revision``: the git revision to record (default: the checkout's now; ``mabsense
    reproduce`` passes the one its run started at, before it wrote any report)."""
    import sys

    from mabsense.core import git_revision
    from mabsense.fast.experiments.runs.store import ResultStore

    start = time.perf_counter()
    jobs = study.jobs()
    store = ResultStore(Path(results) / STORE_NAME, holder=command)
    try:
        todo = ep.todo_jobs(store, jobs)
        print(
            f"closed loop: {len(jobs) - len(todo)} of {len(jobs)} episodes already stored "
            f"in {store.path}",
            file=sys.stderr,
        )
        revision = revision or git_revision()
        store.set_meta({"study": study.describe(), "command": command, "revision": revision})
        ep.run_jobs(
            todo,
            store,
            workers=workers,
            scheduler=scheduler,
            progress=progress,
            restore_signals=False,  # the command exits next (mabsense.cli.main restores them)
        )
    finally:
        store.close()
    if todo:
        print(f"closed loop: {time.perf_counter() - start:.1f} s wall time", file=sys.stderr)


def report_hook(results: str | Path, folder: Path) -> list[Path]:
    """``mabsense report``: closed_loop.md again, if the results folder holds a study."""
    if not (Path(results) / STORE_NAME).exists():
        return []
    return [write_study_report(results, folder)]


def write_study_report(results: str | Path, folder: str | Path) -> Path:
    """Write ``folder/closed_loop.md`` from the stored episodes of the last study run."""
    from mabsense.fast.experiments.runs.store import ResultStore

    store = ResultStore(Path(results) / STORE_NAME, readonly=True)
    try:
        meta = store.meta()
        study = Study.from_description(meta["study"])
        records = ep.select(store, study.jobs())
    finally:
        store.close()
    order = {(planner_label(s), h): i for i, (s, h) in enumerate(study_planners())}
    records.sort(key=lambda r: (r["config"], order.get((r["planner"], r["horizon"]), 99)))
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "closed_loop.md"
    path.write_text("\n".join(report_lines(study, records, meta, folder)), encoding="utf-8")
    return path


def _case_records(study: Study, records: list[dict], case: str) -> list[dict]:
    config = study.config(case)
    return [r for r in records if r["config"] == config]


def answer(study: Study, records: list[dict]) -> list[str]:
    """The plain answer: per case, each look-ahead planner's paired difference to greedy."""
    lines = []
    overall = []
    for case in study.cases:
        rs = _case_records(study, records, case)
        groups = by_planner(rs)
        if "greedy" not in groups:
            continue
        base = mean_interval(r["discounted_reward"] for r in groups["greedy"])
        reward = paired(rs, "greedy", "discounted_reward")
        entropy = paired(rs, "greedy", "final_entropy")
        found: dict[str, list[str]] = {"more": [], "less": [], "none": []}
        lines += [f"**{CASE_NAMES[case]}** (greedy's discounted reward {base.text()} nats):", ""]
        for name, d in reward.items():
            if name == "random":
                continue
            share = 100 * d.mean / base.mean if base.mean else float("nan")
            lines.append(
                f"- {name}: {d.text()} nats ({share:+.2f}% of greedy's), {verdict(d)}; "
                f"final entropy {entropy[name].text()} nats, "
                f"{verdict(entropy[name], 'higher', 'lower')}."
            )
            kind = {"measurably more": "more", "measurably less": "less"}.get(verdict(d), "none")
            found[kind].append(f"{name} {share:+.2f}%")
        if "random" in reward:
            d = reward["random"]
            lines.append(f"- random (for scale): {d.text()} nats, {verdict(d)}.")
        lines.append("")
        parts = [
            f"{label} {', '.join(found[k])}"
            for k, label in (
                ("more", "measurably more:"),
                ("less", "measurably less:"),
                ("none", "no measurable difference:"),
            )
            if found[k]
        ]
        word = "yes" if found["more"] else "no"
        overall.append(f"{CASE_NAMES[case]}: **{word}** ({'; '.join(parts)})")
    head = [
        "Does look-ahead beyond greedy gather measurably more information over a mission "
        "here? Judged by the paired 95% interval of the discounted reward (the planners' "
        "own objective), as a share of greedy's:",
        "",
        *[f"- {line}." for line in overall],
        "",
        "Paired differences planner - greedy of the discounted reward, mean [95% t interval] "
        f"over {study.episodes} episodes of {study.steps} steps, and of the final belief "
        "entropy (lower: more is known at the end):",
        "",
    ]
    return head + lines


def run_time(records: list[dict]) -> list[str]:
    """Search seconds per planner summed over the study, and the loop's own cost per step."""
    from tabulate import tabulate

    rows = []
    for name, rs in by_planner(records).items():
        search = sum(s["seconds"] for r in rs for s in r["steps"])
        steps = sum(len(r["steps"]) for r in rs)
        loop = statistics.median(r["loop_seconds"] / len(r["steps"]) for r in rs)
        rows.append([name, f"{search:.2f}", str(steps), f"{1e6 * loop:.1f}"])
    table = tabulate(
        rows,
        headers=["planner", "search s (sum)", "steps", "loop us/step (median)"],
        tablefmt="github",
        disable_numparse=True,
    )
    return [
        "Search time summed over every step of the study (the wall time adds the "
        "instances' set-up and storage), and the loop's own wall time per step (truth, "
        "observation, update, recording; median over the episodes). The loop's figure "
        "grows with the planner beside it: on a shared machine preemption adds to any wall "
        "time, and its CPU time grows too, which we attribute to the caches a long search "
        "leaves cold for the loop's numpy steps. `mabsense bench --fast loop` measures the "
        "loop itself, beside a cheap planner.",
        "",
        table,
        "",
    ]


def report_lines(study: Study, records: list[dict], meta: dict, folder: Path) -> list[str]:
    """reports/closed_loop.md."""
    from mabsense.fast.simulate.report import comparison_sections

    lines = [
        "# Closed loop: the paper's domain over whole missions",
        "",
        f"Generated by `{meta.get('command', '?')}` (seed {study.seed}) at git revision "
        f"`{meta.get('revision', '?')}`; {study.episodes} episodes of {study.steps} steps per "
        "case. Regenerate with `mabsense report`.",
        "",
        "Each episode is one random instance of Section VI on the 6x6 grid (q = 0.05, "
        "gamma = 0.95; x0, the prior P(Y_i = 1) ~ U[0, 1] and the chains drawn as in "
        "`reproduce`), with the hidden truth drawn from its prior. At every step the planner "
        "chooses where to move and sense from the current belief (receding horizon), the "
        "truth moves, the sensor reading is drawn by eq. (12) and the belief is updated "
        "exactly. The planners of an episode share its instance, truth and sensor errors "
        "(common random numbers), so they are compared episode by episode. Planners: greedy "
        "pi_G, uniformly random, exhaustive search at T = 3, RTBSS with the valid k-step "
        "Lagrangian bound (whittle-k) at T = 6, POMCP with 1000 simulations at T = 6. The "
        "reward of a step is R(b, a), the expected information of the reading in nats; "
        "entropies are of the factored belief, in nats.",
        "",
        "## Answer",
        "",
        *answer(study, records),
    ]
    for case in study.cases:
        rs = _case_records(study, records, case)
        if not rs:
            continue
        stem = f"closed_loop_{case.replace('-', '_')}"
        lines += [f"## {CASE_NAMES[case]}", ""]
        lines += comparison_sections(rs, folder, stem, heading="###", label=CASE_NAMES[case])
    lines += ["## Run time", "", *run_time(records)]
    return lines
