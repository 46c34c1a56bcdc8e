"""``mabsense bench --report FILE`` (fast/experiments/bench/report.py): the page's shape,
its recorded command without machine paths, and its refusals before any benchmark runs."""

from __future__ import annotations

import subprocess
import sys

from mabsense.fast.experiments.bench.kinds import KINDS
from mabsense.fast.experiments.bench.report import REPORT_KINDS, render


def test_the_page_holds_the_command_the_header_and_one_table_per_kind() -> None:
    page = render(
        "mabsense bench --report docs/performance.md",
        [("rtbss", 1.25, [{"measure": "a", "median ms": 2.0}]), ("pomcp", 3.0, [{"x": 1}])],
        header={"machine": "m"},
    )
    assert page.startswith("# Performance\n")
    assert "`mabsense bench --report docs/performance.md`" in page
    assert "- machine: m" in page
    assert page.index("## rtbss") < page.index("## pomcp")
    assert "Wall time of this kind: 1.2 s." in page or "Wall time of this kind: 1.3 s." in page
    assert "| measure   |   median ms |" in page


def test_the_default_kinds_are_benchmark_kinds() -> None:
    assert set(REPORT_KINDS) <= set(KINDS)


def _bench(*argv: str, cwd: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mabsense", "bench", *argv],
        capture_output=True,
        text=True,
        cwd=cwd,
        check=False,
        timeout=120,
    )


def test_an_unwritable_report_is_refused_before_any_benchmark(tmp_path) -> None:
    done = _bench("--report", "missing/perf.md", cwd=str(tmp_path))
    assert done.returncode == 2
    assert "--report" in done.stderr and "does not exist" in done.stderr
    done = _bench("--report", "perf.md", "--exact", cwd=str(tmp_path))
    assert done.returncode == 2 and "--exact" in done.stderr
    done = _bench("--report", "perf.md", "--fast", "nonsense", cwd=str(tmp_path))
    assert done.returncode == 2 and "nonsense" in done.stderr
    assert not (tmp_path / "perf.md").exists()
