"""The experiments' subcommands: ``mabsense reproduce``, ``report`` and ``bench``.

* ``reproduce``: the experiments of Section VI (module ``runner``), then the reports,
  and the scaling report (module ``scaling``, measured afresh on every run).
  The quick default writes its reports under the results folder
  (``results/reports/``) and never touches the committed ``reports/``; ``--full``
  (or an explicit ``--reports``) writes ``reports/``.
* ``report``: rewrite the reports from stored results alone (the same rule for
  where they go, from the stored run).
* ``bench``: the benchmarks of the exact reference and of the fast planners.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from mabsense.fast.experiments.plan import FULL_OCCUPANCY_BELIEFS
from mabsense.options import (
    EXIT_INTERRUPTED,
    UsageError,
    byte_size,
    horizons,
    nonnegative_int,
    positive_int,
    seconds,
    seed,
    writable_folder,
)

__all__ = ["portable_command", "register", "reports_folder"]

#: Options whose value is a path: recorded relative to the working directory, or
#: as a placeholder when outside it (no machine path enters a report).
PATH_OPTIONS = ("--results", "--reports", "--out", "--counterexamples")


def portable_command(prog: str, argv: Sequence[str], cwd: Path | None = None) -> str:
    """The command line as recorded in a report: no absolute path of this machine.

    A path option's value is made relative to ``cwd`` when it lies below it, and
    replaced by a placeholder (``RESULTS``, ``REPORTS``...) otherwise.
    """
    here = (cwd or Path.cwd()).resolve()
    words, pending = [prog], None
    for word in argv:
        option, eq, value = word.partition("=")
        if pending is not None:
            words.append(_portable_path(word, pending, here))
            pending = None
        elif eq and option in PATH_OPTIONS:
            words.append(f"{option}={_portable_path(value, option, here)}")
        else:
            words.append(word)
            pending = word if word in PATH_OPTIONS else None
    return " ".join(words)


def _portable_path(value: str, option: str, here: Path) -> str:
    path = Path(value)
    if not path.is_absolute():
        return value
    try:
        return path.resolve().relative_to(here).as_posix() or "."
    except ValueError:
        return option.lstrip("-").upper()


def reports_folder(explicit: str | None, full: bool, results: str | Path) -> Path:
    """Where reports go: ``explicit``, else reports/ for a full run, else results/reports."""
    if explicit is not None:
        return Path(explicit)
    return Path("reports") if full else Path(results) / "reports"


def _report_meta(meta: dict) -> dict:
    """The header fields of the reports, from a store's run description."""
    plan = meta.get("plan", {})
    revisions = [r for r in meta.get("revisions", []) if r != meta.get("revision")]
    revision = meta.get("revision", "?")
    if revisions:
        revision = f"{revision}`, resuming records of `{', '.join(revisions)}"
    return {
        **meta,
        "revision": revision,
        "beliefs": plan.get("beliefs", "?"),
        "occupancy_beliefs": plan.get("occupancy_beliefs"),
        "horizons": ", ".join(map(str, plan.get("horizons", []))),
    }


def _existing(path: Path) -> Path:
    """The nearest existing ancestor of ``path`` (itself if it exists)."""
    path = path.absolute()
    while not path.exists() and path.parent != path:
        path = path.parent
    return path


def cmd_reproduce(args: argparse.Namespace) -> int:
    """``mabsense reproduce``: run (or resume) the experiments, then write the reports.

    Everything is validated before the store is touched: the plan, its sizes in
    closed form (``runner.check_plan``), the output folders; then the store is
    locked and bound to the plan (``store.ResultStore.claim``).  Ctrl-C stops the
    run within seconds, keeps every finished task and prints the command that
    resumes (exit code 130).
    """
    import shlex
    import shutil

    from mabsense.fast.experiments.plan import Plan, describe, tasks
    from mabsense.fast.experiments.reports import write_reports
    from mabsense.fast.experiments.runner import Interrupted, check_plan, run_tasks
    from mabsense.fast.experiments.store import DECISIONS, ResultStore
    from mabsense.reference.theory.report import git_revision

    try:
        experiment = Plan.make(
            full=args.full,
            case=args.case,
            horizons=args.horizons,
            beliefs=args.beliefs,
            seed=args.seed,
            occupancy_beliefs=args.occupancy_beliefs,
        )
    except ValueError as error:
        raise UsageError(str(error)) from None
    check_plan(
        experiment,
        max_nodes=args.max_nodes,
        max_memory=args.max_memory,
        workers=args.workers,
        free_disk=shutil.disk_usage(_existing(Path(args.results))).free,
    )
    results = writable_folder(args.results, "--results")
    folder = writable_folder(reports_folder(args.reports, args.full, args.results), "--reports")
    command = portable_command("mabsense reproduce", args.argv)
    resume = shlex.join(["mabsense", "reproduce", *args.argv])
    store = ResultStore(results / "results.sqlite", holder=command, wait=args.wait)
    try:
        store.claim(DECISIONS, describe(experiment))
        todo = store.todo(experiment)
        total = len(tasks(experiment))
        print(
            f"{total - len(todo)} of {total} tasks already stored in {store.path}", file=sys.stderr
        )
        meta = store.meta()
        revision = git_revision()
        earlier = [r for r in meta.get("revisions", [meta.get("revision")]) if r]
        store.set_meta(
            {
                "command": command,
                "revision": revision,
                "revisions": sorted(set(earlier) | {revision}) if todo else earlier or [revision],
                "full": bool(args.full),
            }
        )
        try:
            run_tasks(
                todo,
                store,
                workers=args.workers,
                scheduler=args.scheduler,
                progress=not args.quiet,
                restore_signals=False,  # mabsense.cli.main restores them in-process
            )
        except Interrupted as stop:
            stored = total - len(todo) + stop.stored
            print(
                f"mabsense reproduce: interrupted; {stored} of {total} tasks are stored in "
                f"{store.path} ({stop.stored} in this run), none is lost",
                file=sys.stderr,
            )
            print(f"resume with: {resume}", file=sys.stderr)
            return EXIT_INTERRUPTED
        records, meta = store.records(experiment), store.meta()
    finally:
        store.close()
    for path in write_reports(records, _report_meta(meta), folder, plan=experiment):
        print(f"wrote {path}")
    from mabsense.fast.experiments.scaling import write_scaling_report  # issue 13

    command = portable_command("mabsense reproduce", args.argv)
    revision = meta.get("revision")  # as the case reports: the revision the run started at
    path = write_scaling_report(
        folder, full=args.full, seed=args.seed, command=command, revision=revision
    )
    print(f"wrote {path}")
    from mabsense.fast.simulate.study import reproduce_hook  # the closed loop (issue 14)

    study = reproduce_hook(
        args, folder, workers=args.workers, scheduler=args.scheduler, revision=revision
    )
    print(f"wrote {study}")
    if args.certify:
        from mabsense.fast.experiments.certify import certify_results

        for path in certify_results(
            args.results,
            workers=args.workers,
            scheduler=args.scheduler,
            reports=args.reports,
            progress=not args.quiet,
            command=command,
        ):
            print(f"wrote {path}")
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    """``mabsense report``: rewrite the reports from a store alone, stating its coverage."""
    from mabsense.fast.experiments.reports import coverage, write_reports
    from mabsense.fast.experiments.store import ResultStore

    results = Path(args.results)
    if results.exists() and not results.is_dir():
        raise UsageError(f"--results: {results} is a file, not a folder")
    path = results / "results.sqlite"
    if not path.exists():
        raise UsageError(f"results: no stored results in {args.results} (run mabsense reproduce)")
    store = ResultStore(path, readonly=True)
    try:
        experiment = store.plan()
        if experiment is None:
            raise UsageError(f"results: {path} records no plan")
        records, meta = store.records(experiment), store.meta()
    finally:
        store.close()
    folder = writable_folder(
        reports_folder(args.reports, bool(meta.get("full")), args.results), "--reports"
    )
    for p in write_reports(records, _report_meta(meta), folder, plan=experiment):
        print(f"wrote {p}")
    cover = coverage(records, experiment)
    if cover.stored < cover.total:
        print(
            f"mabsense report: {cover.stored} of {cover.total} tasks are stored; the reports "
            "mark every figure computed from fewer records than planned",
            file=sys.stderr,
        )
    from mabsense.fast.simulate.study import report_hook  # the closed loop (issue 14)

    for p in report_hook(args.results, folder):
        print(f"wrote {p}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    """``mabsense bench``: the exact reference's and the fast planners' benchmarks."""
    from tabulate import tabulate

    if args.fast:
        from mabsense.fast.experiments.benchmark import KINDS

        unknown = sorted(set(args.fast) - set(KINDS))
        if unknown:
            raise UsageError(f"--fast: unknown kind {unknown[0][:40]!r}; expected any of {KINDS}")
    if args.beliefs is not None:
        from mabsense.reference.limits import format_bytes, format_count, memory_limit

        limit, _ = memory_limit(None)
        need = args.beliefs * 36 * 8 * 4  # a Belief of 36 float64s and its copies
        if need > limit:
            raise UsageError(
                f"--beliefs: {format_count(args.beliefs)} random beliefs of 36 cells need "
                f"about {format_bytes(need)}; the limit is {format_bytes(limit)} (the smaller "
                "of 2 GiB and the available memory)"
            )
    if args.exact or not args.fast:
        from mabsense.reference import benchmark as exact_benchmark

        print("exact reference: all six values of `mabsense exact` (median of 3 runs)")
        print(tabulate(exact_benchmark.run(3), headers="keys", floatfmt=".3f"))
        print()
    if args.fast or not args.exact:
        from mabsense.fast.experiments import benchmark as fast_benchmark

        argv = [*args.fast] if args.fast else []
        if args.beliefs is not None:
            argv += ["--beliefs", str(args.beliefs)]
        return fast_benchmark.main(argv)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``reproduce``, ``report`` and ``bench`` to the ``mabsense`` parser."""
    p = sub.add_parser("reproduce", help="run the paper's experiments and write the reports")
    p.add_argument("--full", action="store_true", help="the paper's sizes (1000 beliefs, T=1..6)")
    p.add_argument("--case", choices=("1", "2", "all"), default="all")
    p.add_argument("--horizons", type=horizons, help="e.g. 1-6 (default 1-5, --full 1-6)")
    p.add_argument("--beliefs", type=positive_int, help="per configuration (100, --full 1000)")
    p.add_argument(
        "--occupancy-beliefs",
        type=nonnegative_int,
        help="RTBSS with the occupancy bound on the first N beliefs of each configuration "
        f"(default all; --full {FULL_OCCUPANCY_BELIEFS}: it costs more than all other planners)",
    )
    p.add_argument("--seed", type=seed, default=2015, help="seed of the experiment (2015)")
    p.add_argument("--workers", type=positive_int, default=1, help="local processes (1)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a Dask distributed scheduler")
    p.add_argument("--results", default="results", help="folder of the result store (results)")
    p.add_argument(
        "--reports",
        help="folder of the reports (default: reports with --full, else RESULTS/reports)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--episodes", type=positive_int, help="closed-loop episodes per case (20, --full 100)"
    )
    p.add_argument(
        "--certify",
        action="store_true",
        help="then certify the stored decisions (certified.md; see mabsense certify --results)",
    )
    p.add_argument(
        "--max-nodes",
        type=positive_int,
        default=10**9,
        help="refuse horizons whose exhaustive search tree exceeds this (default 1e9)",
    )
    p.add_argument(
        "--max-memory",
        type=byte_size,
        metavar="SIZE",
        help="refuse plans estimated above this memory, e.g. 4G (default: the smaller of 2G "
        "and the available memory)",
    )
    p.add_argument(
        "--wait",
        type=seconds,
        default=0.0,
        metavar="SECONDS",
        help="wait this long for another run holding the store (default 0: refuse at once)",
    )
    p.set_defaults(run=cmd_reproduce)

    p = sub.add_parser("report", help="rewrite the reports from stored results alone")
    p.add_argument("--results", default="results", help="folder of the result store (results)")
    p.add_argument(
        "--reports",
        help="folder of the reports (default: reports for a --full run, else RESULTS/reports)",
    )
    p.set_defaults(run=cmd_report)

    p = sub.add_parser("bench", help="benchmarks of the exact reference and the fast planners")
    p.add_argument("--exact", action="store_true", help="only the exact reference")
    p.add_argument("--fast", nargs="*", metavar="KIND", help="only fast/ (kinds of the benchmark)")
    p.add_argument("--beliefs", type=positive_int, help="beliefs for the RTBSS comparisons")
    p.set_defaults(run=cmd_bench)
