"""Whole ``mabsense`` processes, as a user starts them: ``mabsense bench --fast cli``.

Rows (issue 17 item 8; wall time of the whole process, interpreter start and exit
included, median of :data:`RUNS` runs with numba's cache warm):

* ``mabsense --help``: target 0.3 s (the parser imports no numpy, numba, sympy or
  networkx; tests/test_layers.py checks the imports);
* ``mabsense plan PAPER_6x6 -T 6 --planner rtbss``: one RTBSS decision (whittle-k) on the
  6 x 6 problem file the package ships (``mabsense/data/paper_6x6_case1.json``, a Case 1
  instance of Section VI, seed 0), target 1.0 s;
* ``mabsense reproduce`` of a small run (Case 1, 2 beliefs, T = 1..2) whose results
  are all stored: the rerun computes nothing, and the row says whether numba was
  imported at all (it should not be: no kernel is compiled or loaded);
* the first-ever run of the same ``plan``, with an empty numba cache (a fresh
  ``NUMBA_CACHE_DIR``, mabsense/numba_cache.py): its wall time and the
  ``warmup_seconds`` it reports (compiling), apart from the warm rows;
* the ``seconds`` the warm ``plan`` reports against the same search timed in this
  process once warm, and its ``warmup_seconds`` (the cache load).
"""

from __future__ import annotations

import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from importlib import resources
from pathlib import Path

__all__ = ["RUNS", "bench_cli", "shipped_problem"]

#: Processes per row (the median is reported).
RUNS = 5
#: Targets of issue 17 item 8, seconds of wall time.
TARGETS = {"help": 0.3, "plan": 1.0}
#: The problem file of the ``plan`` rows, shipped as package data.
PROBLEM = "paper_6x6_case1.json"
#: Prints whether numba was imported, after running the command line in-process.
_NUMBA_PROBE = (
    "import sys\n"
    "from mabsense.cli import main\n"
    "code = main(sys.argv[1:])\n"
    "print('numba imported' if 'numba' in sys.modules else 'numba not imported', file=sys.stderr)\n"
    "sys.exit(code)\n"
)


@contextlib.contextmanager
def shipped_problem(name: str = PROBLEM) -> Iterator[Path]:
    """A path to a problem file shipped in mabsense/data (importlib.resources)."""
    with resources.as_file(resources.files("mabsense").joinpath("data", name)) as path:
        yield path


def _mabsense(*argv: str) -> list[str]:
    return [sys.executable, "-m", "mabsense", *argv]


def _wall(
    argv: Sequence[str], env: dict | None = None
) -> tuple[float, subprocess.CompletedProcess]:
    start = time.perf_counter()
    done = subprocess.run(argv, capture_output=True, text=True, env=env, check=False)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(argv[2:])} failed: {done.stderr.strip()[-300:]}")
    return seconds, done


def _row(measure: str, times: list[float], target: float | None = None, **extra: object) -> dict:
    row: dict[str, object] = {
        "measure": measure,
        "runs": len(times),
        "median s": statistics.median(times),
        "min s": min(times),
        "max s": max(times),
    }
    if target is not None:
        met = statistics.median(times) <= target
        row["target"] = f"<= {target:g} s " + ("met" if met else "MISSED")
    row.update(extra)
    return row


def bench_cli(horizon: int = 6, runs: int = RUNS) -> list[dict]:
    """The rows of the module docstring."""
    from mabsense.fast.model.problem import FactoredProblem
    from mabsense.fast.search.planners import RTBSS, plan, warm_up

    rows = []
    with shipped_problem() as problem, tempfile.TemporaryDirectory() as tmp:
        plan_argv = _mabsense("plan", str(problem), "-T", str(horizon), "--planner", "rtbss")
        _wall(_mabsense("--help"))  # the interpreter's own caches, like a user's second run
        helps = [_wall(_mabsense("--help"))[0] for _ in range(runs)]
        rows.append(_row("mabsense --help", helps, TARGETS["help"]))
        _wall([*plan_argv, "--json"])  # numba's cache is filled before the warm rows
        outs, plans = [], []
        for _ in range(runs):
            seconds, done = _wall([*plan_argv, "--json"])
            plans.append(seconds)
            outs.append(json.loads(done.stdout))
        rows.append(
            _row(
                f"mabsense plan {PROBLEM} -T {horizon} --planner rtbss",
                plans,
                TARGETS["plan"],
                **{"warmup_seconds median": statistics.median(o["warmup_seconds"] for o in outs)},
            )
        )
        rows.append(_reproduce_row(Path(tmp), runs))
        fresh = {**os.environ, "NUMBA_CACHE_DIR": str(Path(tmp) / "fresh-numba-cache")}
        seconds, done = _wall([*plan_argv, "--json"], env=fresh)
        rows.append(
            _row(
                "first-ever plan ... --planner rtbss (empty numba cache: compiling)",
                [seconds],
                warmup_seconds=json.loads(done.stdout)["warmup_seconds"],
            )
        )
        warm_up(RTBSS())
        warm = statistics.median(
            plan(RTBSS(), FactoredProblem.from_file(problem), None, horizon).seconds
            for _ in range(20)
        )
    cli = statistics.median(o["seconds"] for o in outs)
    rows.append(
        {
            "measure": f"plan --planner rtbss T={horizon}: the search, CLI vs in-process",
            "CLI seconds": cli,
            "warm, fresh problem": warm,
            "CLI / warm": cli / warm,
            "target": "<= 2x " + ("met" if cli <= 2 * warm else "MISSED"),
        }
    )
    return rows


def _reproduce_row(tmp: Path, runs: int) -> dict:
    """A small reproduce run, then ``runs`` timed reruns of it with every result stored."""
    results = tmp / "run"
    argv = ["reproduce", "--case", "1", "--beliefs", "2", "--horizons", "1-2", "--quiet"]
    argv += ["--results", str(results), "--reports", str(results / "reports")]
    _wall(_mabsense(*argv))  # computes and stores everything
    times = [_wall(_mabsense(*argv))[0] for _ in range(runs)]
    _, probed = _wall([sys.executable, "-c", _NUMBA_PROBE, *argv])
    numba = probed.stderr.strip().splitlines()[-1]
    return _row(
        "mabsense reproduce, every result stored (Case 1, 2 beliefs, T=1..2)", times, numba=numba
    )
