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

from mabsense.options import UsageError, horizons, positive_int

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
    return {
        **meta,
        "beliefs": plan.get("beliefs", "?"),
        "horizons": ", ".join(map(str, plan.get("horizons", []))),
    }


def cmd_reproduce(args: argparse.Namespace) -> int:
    """``mabsense reproduce``: run (or resume) the experiments, then write the reports."""
    from mabsense.fast.experiments.plan import Plan, describe, tasks
    from mabsense.fast.experiments.reports import write_reports
    from mabsense.fast.experiments.runner import run_tasks
    from mabsense.fast.experiments.store import ResultStore
    from mabsense.reference.theory.report import git_revision

    try:
        experiment = Plan.make(
            full=args.full,
            case=args.case,
            horizons=args.horizons,
            beliefs=args.beliefs,
            seed=args.seed,
        )
    except ValueError as error:
        raise UsageError(str(error)) from None
    store = ResultStore(Path(args.results) / "results.sqlite")
    try:
        try:
            store.check_seed(args.seed)
        except ValueError as error:
            raise UsageError(str(error)) from None
        todo = [t for t in tasks(experiment) if not store.done(t)]
        total = len(tasks(experiment))
        print(
            f"{total - len(todo)} of {total} tasks already stored in {store.path}", file=sys.stderr
        )
        store.set_meta(
            {
                "seed": args.seed,
                "command": portable_command("mabsense reproduce", args.argv),
                "revision": git_revision(),
                "plan": describe(experiment),
                "full": bool(args.full),
            }
        )
        run_tasks(
            todo, store, workers=args.workers, scheduler=args.scheduler, progress=not args.quiet
        )
        records, meta = store.records(experiment), store.meta()
    finally:
        store.close()
    folder = reports_folder(args.reports, args.full, args.results)
    for path in write_reports(records, _report_meta(meta), folder):
        print(f"wrote {path}")
    from mabsense.fast.experiments.scaling import write_scaling_report  # issue 13

    command = portable_command("mabsense reproduce", args.argv)
    revision = meta.get("revision")  # as the case reports: the revision the run started at
    path = write_scaling_report(
        folder, full=args.full, seed=args.seed, command=command, revision=revision
    )
    print(f"wrote {path}")
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    """``mabsense report``: rewrite the reports from a store alone."""
    from mabsense.fast.experiments.plan import from_description
    from mabsense.fast.experiments.reports import write_reports
    from mabsense.fast.experiments.store import ResultStore

    path = Path(args.results) / "results.sqlite"
    if not path.exists():
        raise UsageError(f"results: no stored results in {args.results} (run mabsense reproduce)")
    store = ResultStore(path)
    try:
        meta = store.meta()
        if "plan" not in meta:
            raise UsageError(f"results: {path} records no plan")
        records = store.records(from_description(meta["plan"]))
    finally:
        store.close()
    folder = reports_folder(args.reports, bool(meta.get("full")), args.results)
    for p in write_reports(records, _report_meta(meta), folder):
        print(f"wrote {p}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    """``mabsense bench``: the exact reference's and the fast planners' benchmarks."""
    from tabulate import tabulate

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
    p.add_argument("--seed", type=int, default=2015, help="seed of the experiment (2015)")
    p.add_argument("--workers", type=positive_int, default=1, help="local processes (1)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a Dask distributed scheduler")
    p.add_argument("--results", default="results", help="folder of the result store (results)")
    p.add_argument(
        "--reports",
        help="folder of the reports (default: reports with --full, else RESULTS/reports)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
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
