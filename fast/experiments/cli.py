"""The experiments' subcommands: ``mabsense reproduce``, ``report`` and ``bench``, and the
``--results`` half of ``certify`` (fast/experiments/certify/cli.py).

* ``reproduce``: the experiments of Section VI (fast/experiments/runs/), the scaling
  measurements (fast/experiments/reports/scaling.py) and the closed-loop study
  (fast/simulate/study.py), each stored as it is computed, then the reports from the
  stores.  The quick default writes its reports under the results folder
  (``results/reports/``) and never touches the committed ``reports/``; ``--full``
  (or an explicit ``--reports``) writes ``reports/``.
* ``report``: rewrite the reports from stored results alone (the same rule for
  where they go, from the stored run).
* ``bench``: the benchmarks (fast/experiments/bench/).

``cmd_reproduce`` reads as its steps: parse the options into what the run computes
(:func:`_reproduction`), check the sizes and the output folders before anything is
written (:func:`_check`), run or resume the stored computations (:func:`_run`), write
the reports from the stores (:func:`_write`), and certify (``--certify``).  Ctrl-C at
any step exits with code 130 within seconds, keeps every finished task and prints the
command that resumes.  A rerun whose results are all stored computes nothing: no
kernel is compiled or loaded.

Registering these commands imports nothing heavy (no numpy, numba, sympy or networkx):
the work imports on ``run`` (tests/test_layers.py).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from mabsense.options import (
    EXIT_INTERRUPTED,
    UsageError,
    byte_size,
    horizons,
    positive_int,
    seconds,
    seed,
    writable_folder,
)

if TYPE_CHECKING:
    from mabsense.fast.experiments.reports.scaling import ScalingPlan
    from mabsense.fast.experiments.runs.plan import Plan
    from mabsense.fast.simulate.study import Study

__all__ = ["register"]

#: The result store of a run, in its --results folder.
RESULTS_STORE = "results.sqlite"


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
        "horizons": ", ".join(map(str, plan.get("horizons", []))),
    }


def _existing(path: Path) -> Path:
    """The nearest existing ancestor of ``path`` (itself if it exists)."""
    path = path.absolute()
    while not path.exists() and path.parent != path:
        path = path.parent
    return path


@dataclass(frozen=True)
class Reproduction:
    """What one ``mabsense reproduce`` computes and where it goes."""

    plan: Plan
    study: Study
    scaling: ScalingPlan
    command: str
    resume: str


@dataclass(frozen=True)
class Outputs:
    """The checked folders of a run: its store's and its reports'."""

    results: Path
    reports: Path


def _reproduction(args: argparse.Namespace) -> Reproduction:
    """Step 1, parse: the plan, the closed-loop study and the scaling plan of the options."""
    from mabsense.core import portable_command
    from mabsense.fast.experiments.reports.scaling import ScalingPlan
    from mabsense.fast.experiments.runs.plan import Plan
    from mabsense.fast.simulate.study import study_of

    try:
        plan = Plan.make(
            full=args.full,
            case=args.case,
            horizons=args.horizons,
            beliefs=args.beliefs,
            seed=args.seed,
        )
        study = study_of(args)
    except ValueError as error:
        raise UsageError(str(error)) from None
    return Reproduction(
        plan,
        study,
        ScalingPlan.make(args.full, args.seed),
        portable_command("mabsense reproduce", args.argv),
        shlex.join(["mabsense", "reproduce", *args.argv]),
    )


def _check(args: argparse.Namespace, run: Reproduction) -> Outputs:
    """Step 2, check before anything is written: the plan's and the study's sizes in
    closed form (``runs.decisions.check_plan``, ``study.check_study``; a refusal creates
    nothing), then the output folders (``--results``, ``--reports``: created if missing,
    refused when a file or not writable)."""
    import shutil

    from mabsense.fast.experiments.runs.decisions import check_plan
    from mabsense.fast.experiments.runs.store import reports_folder
    from mabsense.fast.simulate.study import check_study

    check_plan(
        run.plan,
        max_nodes=args.max_nodes,
        max_memory=args.max_memory,
        workers=args.workers,
        free_disk=shutil.disk_usage(_existing(Path(args.results))).free,
    )
    check_study(run.study, args.max_memory)
    results = writable_folder(args.results, "--results")
    reports = writable_folder(reports_folder(args.reports, args.full, args.results), "--reports")
    return Outputs(results, reports)


def _run(args: argparse.Namespace, run: Reproduction, out: Outputs) -> int | None:
    """Step 3, run or resume (each result stored as it comes): the decision tasks, the
    scaling measurements, the closed-loop study.  None when done; the exit code 130 after
    Ctrl-C, with what is stored and the command that resumes."""
    from mabsense.core import git_revision
    from mabsense.fast.experiments.reports.scaling import measure_into
    from mabsense.fast.experiments.runs.decisions import run_tasks
    from mabsense.fast.experiments.runs.plan import describe, tasks
    from mabsense.fast.experiments.runs.runner import Interrupted
    from mabsense.fast.experiments.runs.store import DECISIONS, ResultStore
    from mabsense.fast.simulate.study import run_study

    store = ResultStore(out.results / RESULTS_STORE, holder=run.command, wait=args.wait)
    try:
        store.claim(DECISIONS, describe(run.plan))
        todo = store.todo(run.plan)
        total = len(tasks(run.plan))
        print(
            f"{total - len(todo)} of {total} tasks already stored in {store.path}", file=sys.stderr
        )
        meta = store.meta()
        revision = git_revision()
        earlier = [r for r in meta.get("revisions", [meta.get("revision")]) if r]
        store.set_meta(
            {
                "command": run.command,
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
            return _interrupted(
                f"{stored} of {total} tasks are stored in {store.path} ({stop.stored} in this "
                "run), none is lost",
                run,
            )
        revision = store.meta().get("revision")  # the revision the run's records are of
        try:
            measure_into(store, run.scaling, revision)
        except KeyboardInterrupt:
            return _interrupted(f"all {total} tasks are stored in {store.path}", run)
    finally:
        store.close()
    try:
        run_study(
            run.study,
            out.results,
            command=run.command,
            workers=args.workers,
            scheduler=args.scheduler,
            progress=not args.quiet,
            revision=revision,
        )
    except (Interrupted, KeyboardInterrupt):
        return _interrupted(
            f"the experiments are stored in {out.results}; the closed-loop episodes "
            "finished so far are kept",
            run,
        )
    return None


def _interrupted(what: str, run: Reproduction) -> int:
    print(f"mabsense reproduce: interrupted; {what}", file=sys.stderr)
    print(f"resume with: {run.resume}", file=sys.stderr)
    return EXIT_INTERRUPTED


def _write(run: Reproduction, out: Outputs) -> list[Path]:
    """Step 4, write the reports from the stores alone: case1.md, case2.md, scaling.md
    and closed_loop.md."""
    from mabsense.fast.experiments.paper.cases import write_reports
    from mabsense.fast.experiments.reports.scaling import write_scaling_report
    from mabsense.fast.experiments.runs.store import ResultStore
    from mabsense.fast.simulate.study import write_study_report

    store = ResultStore(out.results / RESULTS_STORE, readonly=True)
    try:
        records, meta = store.records(run.plan), store.meta()
        brackets = store.occupancy(run.plan)
        written = write_reports(records, _report_meta(meta), out.reports, run.plan, brackets)
        written.append(
            write_scaling_report(
                out.reports,
                full=bool(meta.get("full")),
                command=run.command,
                plan_=run.scaling,
                store=store,
            )
        )
    finally:
        store.close()
    written.append(write_study_report(out.results, out.reports))
    return written


def _certify(args: argparse.Namespace, run: Reproduction) -> int:
    """Step 5 (``--certify``): certify the stored decisions and write certified.md."""
    from mabsense.fast.experiments.certify.run import Interrupted, certify_results

    try:
        paths = certify_results(
            args.results,
            workers=args.workers,
            scheduler=args.scheduler,
            reports=args.reports,
            progress=not args.quiet,
            command=run.command,
            restore_signals=False,
        )
    except Interrupted as stop:
        return _interrupted(
            f"{stop.stored} of {stop.total} decisions are certified and stored in {stop.path}",
            run,
        )
    for path in paths:
        print(f"wrote {path}")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    """``mabsense reproduce``: parse, check, run (or resume), write the reports, certify.

    Everything is checked before the store is touched (:func:`_check`); then the store
    is locked and bound to the plan (``runs.store.ResultStore.claim``).  Ctrl-C stops
    the run within seconds, keeps every finished task and prints the command that
    resumes (exit code 130).
    """
    run = _reproduction(args)
    out = _check(args, run)
    stopped = _run(args, run, out)
    if stopped is not None:
        return stopped
    for path in _write(run, out):
        print(f"wrote {path}")
    return _certify(args, run) if args.certify else 0


def cmd_report(args: argparse.Namespace) -> int:
    """``mabsense report``: rewrite the reports from a store alone, stating its coverage."""
    from mabsense.fast.experiments.paper.cases import write_reports
    from mabsense.fast.experiments.reports.coverage import coverage
    from mabsense.fast.experiments.reports.scaling import write_stored_scaling
    from mabsense.fast.experiments.runs.store import ResultStore, reports_folder
    from mabsense.fast.simulate.study import report_hook

    results = Path(args.results)
    if results.exists() and not results.is_dir():
        raise UsageError(f"--results: {results} is a file, not a folder")
    path = results / RESULTS_STORE
    if not path.exists():
        raise UsageError(f"results: no stored results in {args.results} (run mabsense reproduce)")
    store = ResultStore(path, readonly=True)
    try:
        experiment = store.plan()
        if experiment is None:
            raise UsageError(f"results: {path} records no plan")
        records, meta = store.records(experiment), store.meta()
        brackets = store.occupancy(experiment)
        folder = writable_folder(
            reports_folder(args.reports, bool(meta.get("full")), args.results), "--reports"
        )
        written = write_reports(records, _report_meta(meta), folder, experiment, brackets)
        written += write_stored_scaling(store, folder, meta)
    finally:
        store.close()
    for p in written:
        print(f"wrote {p}")
    cover = coverage(records, experiment)
    if cover.stored < cover.total:
        print(
            f"mabsense report: {cover.stored} of {cover.total} tasks are stored; the reports "
            "mark every figure computed from fewer records than planned",
            file=sys.stderr,
        )
    for p in report_hook(args.results, folder):
        print(f"wrote {p}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    """``mabsense bench``: the benchmarks (fast/experiments/bench/kinds.py)."""
    from mabsense.fast.experiments.bench.kinds import cmd_bench as bench

    return bench(args)


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``reproduce``, ``report`` and ``bench`` to the ``mabsense`` parser, and the
    ``--results`` options to ``certify`` (registered by mabsense.reference.certify.cli)."""
    from mabsense.fast.experiments.bench.kinds import add_bench_options
    from mabsense.fast.experiments.certify.cli import extend

    p = sub.add_parser("reproduce", help="run the paper's experiments and write the reports")
    p.add_argument("--full", action="store_true", help="the paper's sizes (1000 beliefs, T=1..6)")
    p.add_argument("--case", choices=("1", "2", "all"), default="all")
    p.add_argument("--horizons", type=horizons, help="e.g. 1-6 (default 1-5, --full 1-6)")
    p.add_argument("--beliefs", type=positive_int, help="per configuration (100, --full 1000)")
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
    add_bench_options(p)
    p.set_defaults(run=cmd_bench)

    extend(sub.choices["certify"])
