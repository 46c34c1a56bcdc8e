"""The closed-loop subcommand: ``mabsense simulate``.

    mabsense simulate PROBLEM.json --planner rtbss --horizon 6 --steps 50 --episodes 20
    mabsense simulate PROBLEM.json --compare rtbss,pomcp,greedy,random -T 6 --episodes 100 \
        --report closed.md --gif episode.gif --workers 2

Every option is checked before the store is opened, so a bad option (steps < 1,
an unknown planner, a GIF, report or results path that cannot be written, a problem
file that does not parse) prints one line and exits with code 2 with the stored
episodes untouched.  So is a size: every planner at its horizon passes the size checks
of ``mabsense plan`` (``fast.search.limits.check_search``, from the cell with the most
actions: the largest search the mission can meet), and the episodes' records must fit
in ``--max-memory`` (``episodes.check_episodes``: ``--steps`` and ``--episodes``).
Episodes go to ``RESULTS/simulate.sqlite`` as they finish (module ``episodes``; a long
episode in rows of bounded size); a rerun of the same command computes only the
missing ones.  Ctrl-C stops the run within seconds with any ``--workers``, keeps what
is stored and says how to resume (exit code 130).

``--planner`` and ``--compare`` take every registered planner (fast/search/registry.py)
and each planner's settings flag is an option here, built as ``mabsense plan`` builds
its own (fast/search/cli.py); a flag is refused when no simulated planner takes it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from mabsense.options import (
    EXIT_INTERRUPTED,
    UsageError,
    byte_size,
    positive_int,
    writable_folder,
)

if TYPE_CHECKING:
    from mabsense.reference.domains import Monitoring

__all__ = ["register"]
#: Refuse exhaustive search above this many belief nodes per decision (default).
DEFAULT_MAX_NODES = 10**8


def _names(args: argparse.Namespace) -> list[str]:
    from mabsense.fast.search.registry import registered_planners

    known = [e.name for e in registered_planners()]
    if (args.planner is None) == (args.compare is None):
        raise UsageError("give exactly one of --planner and --compare")
    names = [args.planner] if args.planner else [n.strip() for n in args.compare.split(",")]
    for name in names:
        if name not in known:
            raise UsageError(
                f"--compare: unknown planner {name!r}; expected any of {', '.join(known)}"
            )
    if len(set(names)) != len(names):
        raise UsageError(f"--compare: a planner is named twice in {args.compare!r}")
    return names


def _settings(names: list[str], args: argparse.Namespace) -> list[object]:
    """The settings of each named planner, with the planner options applied (an option
    no simulated planner takes is refused, naming the options of the same planners)."""
    from mabsense.fast.search.cli import settings_from_options
    from mabsense.fast.search.registry import planner_entry

    flags = args.planner_flags
    for users in flags.values():
        takers = [entry.name for entry, _ in users]
        if getattr(args, users[0][1].dest) is not None and not set(takers) & set(names):
            same = [f for f, u in flags.items() if [e.name for e, _ in u] == takers]
            listed = (
                " and ".join(same) if len(same) < 3 else ", ".join(same[:-1]) + f" and {same[-1]}"
            )
            verb = "applies" if len(same) == 1 else "apply"
            raise UsageError(f"{listed} {verb} to {'/'.join(takers)}, which is not simulated")
    return [settings_from_options(planner_entry(name), args, flags) for name in names]


def _writable(text: str | None, suffix: str, option: str) -> Path | None:
    """A path that can be written, ending in ``suffix``; checked by opening it (and
    removing it again if it did not exist)."""
    if text is None:
        return None
    path = Path(text)
    if path.suffix.lower() != suffix:
        raise UsageError(f"{option}: {text} must end in {suffix}")
    existed = path.exists()
    try:
        with open(path, "ab"):
            pass
    except OSError as error:
        raise UsageError(f"{option}: cannot write {text} ({error.strerror or error})") from None
    if not existed:
        path.unlink()
    return path


def _check_tree(spec: Monitoring, settings: list[object], horizon: int, limit: int) -> None:
    from mabsense.core import format_count
    from mabsense.fast.search.settings import Exhaustive
    from mabsense.reference.limits import belief_tree_size

    if not any(isinstance(s, Exhaustive) for s in settings):
        return
    size = max(
        belief_tree_size(x, spec.actions, spec.observations, horizon, cap=limit)
        for x in range(spec.cells)
    )
    if size > limit:
        raise UsageError(
            f"--horizon: more than {format_count(limit)} belief nodes per exhaustive decision "
            f"at horizon {horizon} (raise it with --max-nodes, or use rtbss/pomcp)"
        )


def _check_sizes(spec: Monitoring, settings: list[object], args: argparse.Namespace) -> None:
    """Every planner at its horizon passes ``plan``'s size checks from the cell with the
    most actions, and the episodes fit in memory (module docstring)."""
    from mabsense.fast.model.problem import FactoredProblem
    from mabsense.fast.search.limits import check_search
    from mabsense.fast.simulate.episodes import check_episodes

    _check_tree(spec, settings, args.horizon, args.max_nodes)
    widest = max(range(spec.cells), key=lambda x: len(spec.actions(x)))
    problem = FactoredProblem.from_monitoring(spec.with_x0(widest))
    for s in settings:
        check_search(problem, s, args.horizon, max_nodes=args.max_nodes, max_memory=args.max_memory)
    check_episodes(args.episodes, len(settings), args.steps, spec.cells, args.max_memory)


def cmd_simulate(args: argparse.Namespace) -> int:
    """``mabsense simulate``: parse, check the sizes and outputs, run (or resume), write."""
    from mabsense.core import portable_command
    from mabsense.reference.problem_file import load

    names = _names(args)
    settings = _settings(names, args)
    if args.seed < 0:
        raise UsageError(f"--seed: must be >= 0, got {args.seed}")
    gif = _writable(args.gif, ".gif", "--gif")
    report = _writable(args.report, ".md", "--report")
    spec = load(args.problem)
    if gif is not None and spec.grid is None:
        raise UsageError("--gif: the problem is a graph, not a grid; there is no map to draw")
    _check_sizes(spec, settings, args)
    results = writable_folder(args.results, "--results")
    meta = {
        "command": portable_command("mabsense simulate", args.argv),
        "problem": Path(args.problem).name,
        "steps": args.steps,
        "episodes": args.episodes,
        "seed": args.seed,
    }
    records = _run(spec, settings, args, meta, results)
    if records is None:
        raise SystemExit(EXIT_INTERRUPTED)
    _write(records, args, spec, meta, gif, report)
    return 0


def _write(
    records: list[dict],
    args: argparse.Namespace,
    spec: Monitoring,
    meta: dict,
    gif: Path | None,
    report: Path | None,
) -> None:
    """The summary (or ``--json``) on stdout, then the GIF and the report."""
    if args.json:
        json.dump(_json(records), sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        _print_summary(records)
    if gif is not None:
        from mabsense.fast.simulate.animation import write_gif

        first = [r for r in records if r["instance"] == 0]
        print(f"wrote {write_gif(first, spec.grid, gif)}", file=sys.stderr)
    if report is not None:
        from mabsense.fast.simulate.report import write_report

        print(f"wrote {write_report(records, meta, report)}", file=sys.stderr)


def _run(
    spec: Monitoring, settings: list[object], args: argparse.Namespace, meta: dict, results: Path
) -> list | None:
    """Run (or resume) the episodes into RESULTS/simulate.sqlite; the records, or None
    after Ctrl-C (what is stored and how to resume printed)."""
    import shlex

    from mabsense.core import git_revision
    from mabsense.fast.experiments.runs.runner import Interrupted
    from mabsense.fast.experiments.runs.store import ResultStore
    from mabsense.fast.simulate import episodes as ep

    config = ep.config_key("simulate", ep.problem_digest(spec), args.steps, args.seed)
    source = ep.SpecSource(spec)
    planners = tuple((s, args.horizon) for s in settings)
    jobs = [
        ep.EpisodeJob(config, e, ep.episode_seed(args.seed, e), source, args.steps, planners)
        for e in range(args.episodes)
    ]
    store = ResultStore(results / "simulate.sqlite", holder=meta["command"])
    try:
        todo = ep.todo_jobs(store, jobs)
        print(
            f"{len(jobs) - len(todo)} of {len(jobs)} episodes already stored in {store.path}",
            file=sys.stderr,
        )
        meta["revision"] = git_revision()
        store.set_meta({config: meta})
        try:
            ep.run_jobs(
                todo,
                store,
                workers=args.workers,
                scheduler=args.scheduler,
                progress=not args.quiet,
                restore_signals=False,  # mabsense.cli.main restores them in-process
            )
        except Interrupted:
            keys = store.keys(ep.KIND)
            done = sum(ep.job_done(keys, job) for job in jobs)
            print(
                f"mabsense simulate: interrupted; {done} of {len(jobs)} episodes are stored in "
                f"{store.path}, none is lost",
                file=sys.stderr,
            )
            print(
                f"resume with: {shlex.join(['mabsense', 'simulate', *args.argv])}", file=sys.stderr
            )
            return None
        records = ep.select(store, jobs)
    finally:
        store.close()
    order = {task.planners[0]: i for i, task in enumerate(jobs[0].tasks())}
    return sorted(records, key=lambda r: (order[r["planner"]], r["instance"]))


def _json(records: list[dict]) -> dict:
    from mabsense.fast.simulate.episodes import episode_json
    from mabsense.fast.simulate.summary import summary

    keys = ("discounted_reward", "final_entropy", "seconds_per_step")
    return {
        "episodes": [episode_json(r) for r in records],
        "summary": {
            entry["planner"]: {
                "horizon": entry["horizon"],
                "episodes": entry["episodes"],
                **{k: entry[k] for k in keys},
            }
            for entry in summary(records).values()
        },
    }


def _print_summary(records: list[dict]) -> None:
    from mabsense.fast.simulate.report import BASELINE, paired_table, summary_table
    from mabsense.fast.simulate.summary import by_planner

    print("\n".join(summary_table(records)))
    if BASELINE in by_planner(records) and len(by_planner(records)) > 1:
        print("paired differences against greedy (episode by episode):")
        print("\n".join(paired_table(records)))


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``simulate`` to the ``mabsense`` parser: its own options, then every registered
    planner's settings flags (fast/search/registry.py; a flag this command defines itself,
    ``--seed`` or ``--max-nodes``, keeps this command's meaning)."""
    from mabsense.fast.search.cli import add_planner_options, planner_flags
    from mabsense.fast.search.registry import registered_planners

    names = ", ".join(e.name for e in registered_planners())
    p = sub.add_parser(
        "simulate",
        help="closed-loop episodes against a hidden truth; compare planners",
        description="Run planners in closed loop against a truth drawn from the prior "
        "(rewards and entropies in nats).",
    )
    p.add_argument("problem", help="a JSON problem file")
    p.add_argument("--planner", help=f"one of {names}")
    p.add_argument(
        "--compare", metavar="LIST", help="comma-separated planners, e.g. rtbss,pomcp,greedy,random"
    )
    p.add_argument("--horizon", "-T", type=positive_int, required=True, help="look-ahead T >= 1")
    p.add_argument("--steps", type=positive_int, default=50, help="steps per episode (50)")
    p.add_argument("--episodes", type=positive_int, default=1, help="episodes (1)")
    p.add_argument("--seed", type=int, default=0, help="seed of the episodes, >= 0 (0)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--gif", metavar="FILE.gif", help="animate episode 0 (grid problems)")
    p.add_argument("--report", metavar="FILE.md", help="write a markdown report with figures")
    p.add_argument("--workers", type=positive_int, default=1, help="local processes (1)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a Dask distributed scheduler")
    p.add_argument("--results", default="results", help="folder of the store (results)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--max-nodes",
        type=positive_int,
        default=DEFAULT_MAX_NODES,
        help=f"refuse exhaustive decisions above this many belief nodes ({DEFAULT_MAX_NODES:.0e})",
    )
    p.add_argument(
        "--max-memory",
        type=byte_size,
        metavar="SIZE",
        help="refuse searches and episodes estimated above this memory, e.g. 4G (default: the "
        "smaller of 2G and the available memory)",
    )
    flags = add_planner_options(p, planner_flags(fields_only=True))
    p.set_defaults(run=cmd_simulate, planner_flags=flags)
