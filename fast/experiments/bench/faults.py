"""The fault benchmark of issue 10: how fast Ctrl-C stops a run, and how fast limits refuse.

    mabsense bench --fast faults

Rows (each a median over ``repeats`` runs of the real command in a subprocess,
so the figures include the interpreter's start and exit as a user sees them):

* ``Ctrl-C x1`` / ``Ctrl-C x2``: ``mabsense reproduce --workers 2`` on the paper's
  grid (all cases, 40 beliefs, T = 1..4), interrupted by one or two SIGINTs (0.2 s
  apart) sent to its process group as soon as its first task is stored; seconds
  from the first SIGINT to the exit of the parent.  Target 5 s (issue 10).
* ``exact, 7-decimal example, T``: ``mabsense exact`` on the issue's two-cell
  example with 7-digit decimals; seconds to the answer or to the refusal, and
  which.  Target: answered fast, or refused within 10 s (issue 10, item 7).
* refusals of reproduction 6 (``exact -T 1000000000``, ``plan --planner pomcp
  --sims 1e12``): seconds to the refusal.
* ``sympy factors a D-digit semiprime``: seconds for ``sympy.factorint`` on the
  product of two D/2-digit primes (one run, stopped after FACTOR_TIMEOUT s), the
  cost behind the digits limit MAX_DIGITS of reference/limits.py.
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["DECIMALS", "bench_faults"]

#: The issue's two-cell example with 7-digit decimals (issue 10, item 7).
DECIMALS = {
    "domain": "monitoring",
    "grid": [2, 1],
    "x0": 0,
    "prior": [0.1234567, 0.7654321],
    "sensed": {"p01": [0.1111111, 0.2222223], "p11": [0.9876543, 0.8765431]},
    "unsensed": "stationary",
    "q_minus": 0.0512345,
    "q_plus": 0.0498765,
    "gamma": 0.95,
}
_EXAMPLE = {
    "domain": "monitoring",
    "grid": [2, 1],
    "x0": 0,
    "prior": ["1/10", "3/20"],
    "sensed": {"p01": ["1/5", "3/20"], "p11": ["1", "4/5"]},
    "unsensed": "stationary",
    "q_minus": "1/20",
    "q_plus": "1/20",
    "gamma": "19/20",
}


def _command(*argv: str) -> list[str]:
    return [sys.executable, "-m", "mabsense", *argv]


def _stored(db: Path) -> int:
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=0.5) as connection:
            return connection.execute("SELECT COUNT(*) FROM records").fetchone()[0]
    except sqlite3.Error:
        return 0


def interrupt_seconds(folder: Path, signals: int) -> tuple[float, int]:
    """Seconds from the first SIGINT to the exit of an interrupted 2-worker run, and its code."""
    results = folder / f"r{time.monotonic_ns()}"
    argv = ["reproduce", "--case", "all", "--beliefs", "40", "--horizons", "1-4"]
    argv += ["--workers", "2", "--quiet", "--results", str(results)]
    run = subprocess.Popen(
        _command(*argv),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    while _stored(results / "results.sqlite") == 0 and run.poll() is None:
        time.sleep(0.05)
    start = time.monotonic()
    for k in range(signals):
        if k:
            time.sleep(0.2)
        os.killpg(run.pid, signal.SIGINT)
    code = run.wait()
    return time.monotonic() - start, code


def _timed(*argv: str) -> tuple[float, int]:
    start = time.perf_counter()
    done = subprocess.run(_command(*argv), capture_output=True, text=True, check=False)
    return time.perf_counter() - start, done.returncode


def bench_faults(repeats: int = 3) -> list[dict]:
    """The rows of the module docstring."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for signals in (1, 2):
            runs = [interrupt_seconds(folder, signals) for _ in range(repeats)]
            rows.append(
                {
                    "measure": f"Ctrl-C x{signals}, reproduce --workers 2: s to exit",
                    "median s": statistics.median(s for s, _ in runs),
                    "max s": max(s for s, _ in runs),
                    "outcome": ", ".join(sorted({f"exit {c}" for _, c in runs})),
                    "target s": 5,
                }
            )
        decimals = folder / "decimals.json"
        decimals.write_text(json.dumps(DECIMALS))
        for horizon in (1, 2, 3, 4):
            runs = [_timed("exact", str(decimals), "-T", str(horizon)) for _ in range(repeats)]
            codes = {c for _, c in runs}
            rows.append(
                {
                    "measure": f"exact, 7-decimal example, T={horizon}",
                    "median s": statistics.median(s for s, _ in runs),
                    "max s": max(s for s, _ in runs),
                    "outcome": "refused (exit 2)" if codes == {2} else f"exit {sorted(codes)}",
                    "target s": 10,
                }
            )
        example = folder / "example.json"
        example.write_text(json.dumps(_EXAMPLE))
        for label, argv in (
            ("exact -T 1000000000", ["exact", str(example), "-T", "1000000000"]),
            (
                "plan --planner pomcp --sims 1e12",
                ["plan", str(example), "-T", "4", "--planner", "pomcp", "--sims", "1000000000000"],
            ),
        ):
            runs = [_timed(*argv) for _ in range(repeats)]
            rows.append(
                {
                    "measure": f"refusal: {label}",
                    "median s": statistics.median(s for s, _ in runs),
                    "max s": max(s for s, _ in runs),
                    "outcome": ", ".join(sorted({f"exit {c}" for _, c in runs})),
                    "target s": 10,
                }
            )
        rows += factoring_rows()
    return rows


#: Seconds after which a factoring row stops and reports "> FACTOR_TIMEOUT".
FACTOR_TIMEOUT = 30
_FACTOR = """
import sys, time, sympy
d = int(sys.argv[1])
p = sympy.nextprime(3 * 10 ** (d // 2 - 1) + 12345)
q = sympy.nextprime(7 * 10 ** (d // 2 - 1) + 54321)
start = time.perf_counter()
sympy.factorint(p * q)
print(time.perf_counter() - start)
"""


def factoring_rows(digits: tuple[int, ...] = (30, 36, 40, 44)) -> list[dict]:
    """Seconds for sympy to factor the product of two D/2-digit primes, for each D (one
    run each, in a subprocess stopped after FACTOR_TIMEOUT seconds)."""
    rows = []
    for d in digits:
        try:
            done = subprocess.run(
                [sys.executable, "-c", _FACTOR, str(d)],
                capture_output=True,
                text=True,
                timeout=FACTOR_TIMEOUT,
                check=True,
            )
            seconds, outcome = float(done.stdout), "1 run"
        except subprocess.TimeoutExpired:
            seconds, outcome = float(FACTOR_TIMEOUT), f"not done in {FACTOR_TIMEOUT} s"
        rows.append(
            {
                "measure": f"sympy factors a {d}-digit semiprime",
                "median s": seconds,
                "max s": None,
                "outcome": outcome,
                "target s": None,
            }
        )
    return rows
