"""``--family FILE`` on ``mabsense reproduce`` and ``mabsense report``: runs of families.

``mabsense reproduce --family FILE [--family FILE ...]`` runs every family given (a
TOML file, or the name of a shipped family: fast/experiments/families/file.py) through
the paper's machinery: one plan per family (``Plan.of_family``), the size checks before
anything is written (``runs.decisions.check_plan``; a family whose cells the planners do
not take is refused there), one result store for all of them (RESULTS/results.sqlite:
each family's records under its own key, so several families, and the paper's run,
share it), the one task runner (``--workers``, ``--scheduler``, progress, Ctrl-C with
exit code 130 and the command that resumes), then the reports: the generic report of
every family (REPORTS/families/NAME.md, module ``report``) and, for the paper's
families, the paper's case reports beside it.  The family file sets the horizons, the
instances and the seed, so ``--horizons``, ``--beliefs``, ``--seed``, ``--case``,
``--full``, ``--episodes`` and ``--certify`` are refused with it (one line, exit 2);
the scaling measurements and the closed-loop study belong to the paper's run.

The store records each family under the meta entry ``family:KEY`` (its normalised
content, the commands and revisions that computed it), so ``mabsense report --family
FILE`` rewrites its report from the store alone.  A paper family keeps the paper's
seed stream and key ("1", ...), so the store's one seed binds it as it binds the paper's
run (``ResultStore.check_seed``).
"""

from __future__ import annotations

import argparse
import shlex
import shutil
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from mabsense.options import EXIT_INTERRUPTED, UsageError, writable_folder

if TYPE_CHECKING:
    from mabsense.fast.experiments.families.file import Family
    from mabsense.fast.experiments.runs.plan import Plan
    from mabsense.fast.experiments.runs.store import ResultStore

__all__ = ["FAMILY_ONLY", "family_plans", "meta_key", "report", "reproduce"]

#: The options of ``reproduce`` that a family file sets or that belong to the paper's
#: run, refused with ``--family``.
FAMILY_ONLY = ("--horizons", "--beliefs", "--seed", "--case", "--full", "--episodes", "--certify")
#: The result store of a run, in its --results folder (as fast/experiments/cli.py's).
RESULTS_STORE = "results.sqlite"


def meta_key(family: Family) -> str:
    """The store's meta entry of a family."""
    return f"family:{family.key}"


def family_plans(sources: list[str]) -> list[Plan]:
    """The plans of the families named on the command line; UsageError for a bad file or
    one family given twice."""
    from mabsense.fast.experiments.families.file import FamilyError, load
    from mabsense.fast.experiments.runs.plan import Plan

    plans: list[Plan] = []
    for source in sources:
        try:
            family = load(source)
        except FamilyError as error:
            raise UsageError(str(error)) from None
        if any(p.family.key == family.key for p in plans):
            raise UsageError(f"--family: {source} is given twice (family {family.key})")
        if any(p.family.name == family.name for p in plans):
            raise UsageError(f"--family: two families named {family.name!r} (reports by name)")
        plans.append(Plan.of_family(family))
    return plans


def _refuse_paper_options(argv: list[str]) -> None:
    for word in argv:
        option = word.split("=", 1)[0]
        if option in FAMILY_ONLY:
            raise UsageError(
                f"{option}: the family file sets it (or it belongs to the paper's run); "
                "drop it or edit the family file"
            )


def _folders(args: argparse.Namespace) -> tuple[Path, Path]:
    results = writable_folder(args.results, "--results")
    reports = Path(args.reports) if args.reports else Path(args.results) / "reports"
    return results, writable_folder(reports, "--reports")


def _check(args: argparse.Namespace, plans: list[Plan]) -> None:
    """Every family's sizes in closed form, then the output folders (nothing written)."""
    from mabsense.fast.experiments.cli import _existing
    from mabsense.fast.experiments.runs.decisions import check_plan
    from mabsense.fast.experiments.runs.plan import pairs

    free = shutil.disk_usage(_existing(Path(args.results))).free
    total = sum(p.beliefs * len(pairs(p.configs[0], p)) for p in plans)
    for plan in plans:
        own = plan.beliefs * len(pairs(plan.configs[0], plan))
        check_plan(
            plan,
            max_nodes=args.max_nodes,
            max_memory=args.max_memory,
            workers=args.workers,
            free_disk=free,
            others=total - own,
        )


def _bind(store: ResultStore, plans: list[Plan], command: str, revision: str) -> list:
    """Bind the store to each family (a paper family to the store's seed), record its
    meta entry, and return the tasks still to run."""
    from mabsense.fast.experiments.runs.plan import describe

    todo = []
    for plan in plans:
        family = plan.family
        if family.stream is not None:
            store.check_seed(family.seed)
            if store.meta().get("seed") is None:
                store.set_meta({"seed": family.seed})
        missing = store.todo(plan)
        entry = store.meta().get(meta_key(family)) or {}
        revisions = set(entry.get("revisions", []))
        if missing or not revisions:
            revisions.add(revision)
        store.set_meta(
            {
                meta_key(family): {
                    **describe(plan),
                    "command": command,
                    "revisions": sorted(revisions),
                }
            }
        )
        todo += missing
    return todo


def reproduce(args: argparse.Namespace) -> int:
    """``mabsense reproduce --family FILE ...`` (module docstring): parse, check, run or
    resume, write the reports."""
    from mabsense.core import git_revision, portable_command
    from mabsense.fast.experiments.runs.decisions import run_tasks
    from mabsense.fast.experiments.runs.runner import Interrupted
    from mabsense.fast.experiments.runs.store import ResultStore

    argv = list(getattr(args, "argv", []))
    _refuse_paper_options(argv)
    plans = family_plans(args.family)
    _check(args, plans)
    results, reports = _folders(args)
    command = portable_command("mabsense reproduce", argv)
    store = ResultStore(results / RESULTS_STORE, holder=command, wait=args.wait)
    try:
        todo = _bind(store, plans, command, git_revision())
        total = sum(p.beliefs for p in plans)
        print(
            f"{total - len(todo)} of {total} tasks already stored in {store.path}", file=sys.stderr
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
            print(
                f"mabsense reproduce: interrupted; {total - len(todo) + stop.stored} of {total} "
                f"tasks are stored in {store.path} ({stop.stored} in this run), none is lost",
                file=sys.stderr,
            )
            print(f"resume with: {shlex.join(['mabsense', 'reproduce', *argv])}", file=sys.stderr)
            return EXIT_INTERRUPTED
    finally:
        store.close()
    for path in write_reports(results / RESULTS_STORE, plans, reports):
        print(f"wrote {path}")
    return 0


def write_reports(path: Path, plans: list[Plan], folder: Path) -> list[Path]:
    """The reports of families from the store at ``path`` alone: every family's generic
    report, and the paper's case reports for the paper's families."""
    from mabsense.fast.experiments.cli import _report_meta
    from mabsense.fast.experiments.families.report import write_family_report
    from mabsense.fast.experiments.paper.cases import write_reports as write_cases
    from mabsense.fast.experiments.runs.store import ResultStore

    store = ResultStore(path, readonly=True)
    written = []
    paper_records = []
    try:
        meta = store.meta()
        for plan in plans:
            records = store.records(plan)
            entry = meta.get(meta_key(plan.family)) or {}
            written.append(write_family_report(folder, plan, records, entry))
            if plan.family.stream is not None:
                paper_records += records
    finally:
        store.close()
    if paper_records:
        paper = [p.family for p in plans if p.family.stream is not None]
        first = paper[0]
        entry = meta.get(meta_key(first)) or {}
        header = {
            "command": entry.get("command", "?"),
            "seed": first.seed,
            "revision": ", ".join(entry.get("revisions", [])) or "?",
            "plan": {"beliefs": first.beliefs, "horizons": list(first.horizons)},
        }
        written += write_cases(paper_records, _report_meta(header), folder)
    return written


def report(args: argparse.Namespace) -> int:
    """``mabsense report --family FILE ...``: rewrite the families' reports from the store
    alone (module docstring)."""
    from mabsense.fast.experiments.runs.store import ResultStore

    results = Path(args.results)
    if results.exists() and not results.is_dir():
        raise UsageError(f"--results: {results} is a file, not a folder")
    path = results / RESULTS_STORE
    if not path.exists():
        raise UsageError(f"results: no stored results in {args.results} (run mabsense reproduce)")
    plans = family_plans(args.family)
    store = ResultStore(path, readonly=True)
    try:
        meta = store.meta()
    finally:
        store.close()
    for plan in plans:
        if meta_key(plan.family) not in meta:
            raise UsageError(
                f"--family: {args.results} holds no run of family {plan.family.key} (run "
                "mabsense reproduce --family with this file)"
            )
    reports = Path(args.reports) if args.reports else results / "reports"
    for p in write_reports(path, plans, writable_folder(reports, "--reports")):
        print(f"wrote {p}")
    return 0
