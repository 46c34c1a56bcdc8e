"""Check that the committed reports are the output of the committed code.

    python -m mabsense.fast.experiments.verify [--workers 2] [--skip-theory]
    python -m mabsense.fast.experiments.verify --family FILE [--family FILE ...]

reruns the experiments of ``mabsense reproduce --full`` (the case experiments
only: the closed-loop study and the scaling report are not rerun) into a
temporary folder and compares every table cell of reports/case1.md and
reports/case2.md with the fresh ones, except
the tables marked as wall-clock times (``reports.WALL_CLOCK`` in their caption
or section heading: the only cells two runs of one command may differ in); then
reruns ``mabsense theory`` with the seed and instance count recorded in
reports/theory.md and compares its tables the same way.  The first differing
cell fails the check (exit code 1) with its file, section, row and column.
CI runs it after the tests (.ci/run).

With ``--family`` (a family file or a shipped family's name; fast/experiments/families/)
it reruns those families alone, each into a temporary store, and compares the tables of
their committed reports (REPORTS/families/NAME.md) with the fresh ones the same way.
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from mabsense.fast.experiments.reports.sections import WALL_CLOCK

__all__ = ["Table", "compare_reports", "main", "tables"]

ROOT = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class Table:
    """One markdown table: where it stands, whether it holds wall-clock times, its cells."""

    section: str
    caption: str
    rows: tuple[tuple[str, ...], ...]

    @property
    def wall_clock(self) -> bool:
        """Marked as wall-clock times (in its caption or its section heading)."""
        return WALL_CLOCK in self.caption or WALL_CLOCK in self.section


def _cells(line: str) -> tuple[str, ...]:
    return tuple(c.strip() for c in line.strip().strip("|").split("|"))


def tables(text: str) -> list[Table]:
    """The tables of a markdown text, in order, each with its section and caption."""
    out, section, caption, rows = [], "", "", []
    for line in [*text.splitlines(), ""]:
        if line.startswith("|"):
            if not re.fullmatch(r"\|[\s:|-]+\|", line.strip()):  # skip the --- rule
                rows.append(_cells(line))
            continue
        if rows:
            out.append(Table(section, caption, tuple(rows)))
            rows = []
        if line.startswith("#"):
            section, caption = line.lstrip("#").strip(), ""
        elif line.strip():
            caption = line.strip()
    return out


def compare_reports(committed: str, fresh: str, name: str) -> list[str]:
    """Differences between two reports' tables that are not wall-clock (empty: equal)."""
    old = [t for t in tables(committed) if not t.wall_clock]
    new = [t for t in tables(fresh) if not t.wall_clock]
    problems = []
    if [t.section for t in old] != [t.section for t in new]:
        problems.append(
            f"{name}: the tables differ in number or sections: "
            f"{[t.section for t in old]} != {[t.section for t in new]}"
        )
        return problems
    for a, b in zip(old, new, strict=True):
        if len(a.rows) != len(b.rows):
            problems.append(f"{name}: section {a.section!r}: {len(a.rows)} != {len(b.rows)} rows")
            continue
        header = a.rows[0]
        for row_a, row_b in zip(a.rows, b.rows, strict=True):
            for j, (x, y) in enumerate(zip(row_a, row_b, strict=False)):
                if x != y:
                    column = header[j] if j < len(header) else str(j)
                    problems.append(
                        f"{name}: section {a.section!r}, row {row_a[0]!r}, column {column!r}: "
                        f"committed {x!r}, rerun {y!r}"
                    )
            if len(row_a) != len(row_b):
                problems.append(f"{name}: section {a.section!r}, row {row_a[0]!r}: cell count")
    return problems


def _theory_command(text: str) -> tuple[int, int] | None:
    match = re.search(r"mabsense theory --seed (\d+) --instances (\d+)", text)
    return (int(match[1]), int(match[2])) if match else None


def _rerun_cases(store_path: Path, folder: Path, workers: int) -> None:
    """The case experiments of ``reproduce --full`` (seed 2015), reported to ``folder``."""
    from mabsense.fast.experiments.cli import _report_meta
    from mabsense.fast.experiments.paper.cases import write_reports
    from mabsense.fast.experiments.runs.decisions import run_tasks
    from mabsense.fast.experiments.runs.plan import Plan, describe
    from mabsense.fast.experiments.runs.store import DECISIONS, ResultStore

    plan = Plan.make(full=True)
    store = ResultStore(store_path)
    try:
        store.claim(DECISIONS, describe(plan))
        run_tasks(store.todo(plan), store, workers=workers, progress=False)
        records, meta, brackets = store.records(plan), store.meta(), store.occupancy(plan)
    finally:
        store.close()
    write_reports(records, _report_meta(meta), folder, plan, brackets)


def _rerun_family(source: str, tmp: Path, workers: int) -> tuple[str, str]:
    """Rerun one family into a store under ``tmp``; (report name, fresh report text)."""
    from mabsense.fast.experiments.families.cli import family_plans, write_reports
    from mabsense.fast.experiments.families.report import report_path
    from mabsense.fast.experiments.runs.decisions import run_tasks
    from mabsense.fast.experiments.runs.store import ResultStore

    (plan,) = family_plans([source])
    path = tmp / plan.family.name / "results.sqlite"
    store = ResultStore(path)
    try:
        run_tasks(store.todo(plan), store, workers=workers, progress=False)
    finally:
        store.close()
    folder = tmp / plan.family.name / "reports"
    write_reports(path, [plan], folder)
    name = report_path("", plan.family).as_posix()
    return name, report_path(folder, plan.family).read_text()


def main(argv: Sequence[str] | None = None) -> int:
    """Rerun, compare, print the first difference; exit 0 (equal), 1 (differ)."""
    from mabsense.cli import main as mabsense

    parser = argparse.ArgumentParser(prog="python -m mabsense.fast.experiments.verify")
    parser.add_argument("--workers", type=int, default=2, help="for the rerun (default 2)")
    parser.add_argument("--reports", default=str(ROOT / "reports"), help="committed reports")
    parser.add_argument("--skip-theory", action="store_true", help="do not rerun the theory")
    parser.add_argument(
        "--family", action="append", metavar="FILE", help="rerun this family only (repeatable)"
    )
    args = parser.parse_args(argv)
    committed = Path(args.reports)
    problems: list[str] = []
    if args.family:
        from mabsense.options import UsageError

        with tempfile.TemporaryDirectory(prefix="mabsense-verify-") as tmp:
            for source in args.family:
                start = time.perf_counter()
                try:
                    name, text = _rerun_family(source, Path(tmp), args.workers)
                except (UsageError, ValueError) as error:
                    print(f"verify: error: {error}", file=sys.stderr)
                    return 2
                print(f"verify: reran family {source} in {time.perf_counter() - start:.0f} s")
                problems += compare_reports((committed / name).read_text(), text, name)
        return _verdict(problems)
    with tempfile.TemporaryDirectory(prefix="mabsense-verify-") as tmp:
        fresh = Path(tmp) / "reports"
        start = time.perf_counter()
        _rerun_cases(Path(tmp) / "results.sqlite", fresh, args.workers)
        print(f"verify: reran the case experiments in {time.perf_counter() - start:.0f} s")
        for name in ("case1.md", "case2.md"):
            problems += compare_reports(
                (committed / name).read_text(), (fresh / name).read_text(), name
            )
        theory = (committed / "theory.md").read_text()
        recorded = _theory_command(theory)
        if not args.skip_theory and recorded is not None:
            seed, instances = recorded
            out = Path(tmp) / "theory.md"
            theory_run = ["theory", "--seed", str(seed), "--instances", str(instances)]
            start = time.perf_counter()
            mabsense([*theory_run, "--out", str(out), "--no-store", "--quiet"])
            print(f"verify: reran {' '.join(theory_run)} in {time.perf_counter() - start:.0f} s")
            problems += compare_reports(theory, out.read_text(), "theory.md")
    return _verdict(problems)


def _verdict(problems: list[str]) -> int:
    """Print the first difference (exit code 1) or that every cell matches (0)."""
    if problems:
        print(f"verify: {len(problems)} table cells differ; the first:\n  {problems[0]}")
        return 1
    print("verify: every table cell that is not a wall-clock time matches the committed reports")
    return 0


if __name__ == "__main__":
    sys.exit(main())
