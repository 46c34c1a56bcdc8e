"""The probes of issue 23 that touch the runner, the stores and the outputs, run as a user would.

    python tests/issue23_probes.py [--only NAME ...] [--list]

Each probe runs one ``mabsense`` command in a subprocess (its own process group) and
checks the project's rule for it: bad input gets one line naming the option and exit
code 2, before any work (within PROMPT seconds); Ctrl-C (SIGINT to the process group)
exits 130 within a few seconds, with no traceback and no process left behind.  It
prints one line per probe and how many failed; the exit code is the number of failures.
Not collected by pytest (the fault tests, tests/test_faults_*.py, hold the same cases);
this script is how the probe counts of the issue's closing note are measured.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import sqlite3
import stat
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "tests" / "problems"
GRID = str(PROBLEMS / "grid6x6_case1.json")
TWO = str(PROBLEMS / "two_cells_case1.json")
#: Seconds within which a refusal must come (the rule: before any work).
PROMPT = 20.0
#: Seconds within which an interrupted command must have exited.
STOP = 10.0


@dataclass
class Outcome:
    code: int | None
    out: str
    err: str
    seconds: float


def run(argv: list[str], timeout: float = PROMPT, env: dict | None = None) -> Outcome:
    """``mabsense ARGV`` in its own process group; the group is killed after ``timeout``."""
    start = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "mabsense", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        env=env,
    )
    try:
        out, err = proc.communicate(timeout=timeout)
        code = proc.returncode
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        code = None
    return Outcome(code, out, err, time.monotonic() - start)


def refused(argv: list[str], option: str, timeout: float = PROMPT) -> str | None:
    """None when the command is refused as the rule says; else what went wrong."""
    o = run(argv, timeout)
    lines = [line for line in o.err.splitlines() if line.strip()]
    if o.code is None:
        return f"no answer within {timeout:.0f} s"
    if o.code != 2:
        return f"exit {o.code}: {o.err.strip()[-200:]}"
    if len(lines) != 1:
        return f"{len(lines)} lines on stderr: {o.err.strip()[-200:]}"
    if option not in lines[0]:
        return f"the message does not name {option}: {lines[0][:200]}"
    return None


def _stored(db: Path, table: str) -> int:
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=0.5) as connection:
            return connection.execute(f"SELECT COUNT(*) FROM {table}").fetchone()[0]
    except sqlite3.Error:
        return 0


def interrupted(argv: list[str], db: Path, table: str, signals: int) -> str | None:
    """Start the command, send ``signals`` SIGINTs to its group once it stored a row."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "mabsense", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    deadline = time.monotonic() + 600
    while _stored(db, table) == 0 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    if proc.poll() is not None:
        return f"finished (exit {proc.returncode}) before it could be interrupted"
    start = time.monotonic()
    for k in range(signals):
        if k:
            time.sleep(0.3)
        os.killpg(proc.pid, signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=STOP + 50)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        return "no exit within 60 s"
    took = time.monotonic() - start
    time.sleep(0.5)
    try:
        os.killpg(proc.pid, 0)
        left = True
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        left = False
    problems = []
    if proc.returncode != 130:
        problems.append(f"exit {proc.returncode}")
    if took > STOP:
        problems.append(f"{took:.1f} s to exit")
    if "Traceback" in err:
        problems.append("a traceback")
    if left:
        problems.append("a process left behind")
    return "; ".join(problems) or None


class Probes:
    """The probes, each a method returning None (passed) or what failed."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        # A folder this user cannot write in: a read-only one made here, or, for root (who
        # writes in any mode), a system folder that refuses root too.
        self.readonly = tmp / "readonly"
        self.readonly.mkdir()
        self.system = os.geteuid() == 0 if hasattr(os, "geteuid") else False
        if self.system:
            self.readonly.rmdir()
            self.readonly = Path("/sys")
        self.file = tmp / "a-file"
        self.file.write_text("x")
        self._run: Path | None = None
        self._big: Path | None = None

    def finish(self) -> None:
        if not self.system:
            self.readonly.chmod(stat.S_IRWXU)

    def results(self) -> Path:
        """A small stored reproduce run (Case 1, 3 beliefs, T = 1..2)."""
        if self._run is None:
            self._run = self.tmp / "run"
            argv = ["reproduce", "--case", "1", "--beliefs", "3", "--horizons", "1-2", "--quiet"]
            argv += ["--results", str(self._run), "--reports", str(self._run / "reports")]
            o = run(argv, timeout=900)
            if o.code != 0:
                raise RuntimeError(f"the probes' run failed: {o.err[-300:]}")
            if not self.system:
                self.readonly.chmod(stat.S_IRUSR | stat.S_IXUSR)
        return self._run

    def big(self) -> Path:
        """A stored run that takes a minute or more to certify (16 beliefs, T = 1..6)."""
        if self._big is None:
            self._big = self.tmp / "big"
            argv = ["reproduce", "--case", "1", "--beliefs", "16", "--horizons", "1-6"]
            argv += ["--quiet", "--results", str(self._big), "--workers", "2"]
            argv += ["--reports", str(self._big / "reports")]
            o = run(argv, timeout=1800)
            if o.code != 0:
                raise RuntimeError(f"the probes' run failed: {o.err[-300:]}")
        return self._big

    def copy(self, name: str) -> Path:
        folder = self.tmp / name
        shutil.copytree(self.results(), folder)
        return folder

    # -- item 1: outputs ----------------------------------------------------------------
    def certify_reports_missing(self) -> str | None:
        return refused(
            ["certify", "--results", str(self.results()), "--reports", "/proc/nope"], "--reports"
        )

    def certify_reports_file(self) -> str | None:
        return refused(
            ["certify", "--results", str(self.results()), "--reports", str(self.file)], "--reports"
        )

    def certify_reports_readonly(self) -> str | None:
        r = self.results()
        return refused(
            ["certify", "--results", str(r), "--reports", str(self.readonly)], "--reports"
        )

    def certify_out_missing(self) -> str | None:
        argv = ["certify", "--results", str(self.results()), "--counterexamples"]
        return refused([*argv, "--out", "/proc/nope"], "--out")

    def plan_trace_readonly(self) -> str | None:
        self.results()
        argv = ["plan", TWO, "-T", "3", "--planner", "anytime"]
        return refused([*argv, "--trace", str(self.readonly / "t.png")], "--trace")

    def plan_trace_forbidden(self) -> str | None:
        argv = ["plan", TWO, "-T", "3", "--planner", "anytime", "--trace", "/proc/t.png"]
        return refused(argv, "--trace")

    def plan_tree_readonly(self) -> str | None:
        self.results()
        argv = ["plan", TWO, "-T", "3", "--planner", "exhaustive"]
        return refused([*argv, "--tree", str(self.readonly / "t.graphml")], "--tree")

    def simulate_results_readonly(self) -> str | None:
        self.results()
        argv = ["simulate", TWO, "--planner", "greedy", "-T", "1", "--steps", "3"]
        return refused([*argv, "--results", str(self.readonly / "r")], "--results")

    def simulate_results_file(self) -> str | None:
        argv = ["simulate", TWO, "--planner", "greedy", "-T", "1", "--steps", "3"]
        return refused([*argv, "--results", str(self.file)], "--results")

    def simulate_gif_readonly(self) -> str | None:
        self.results()
        argv = ["simulate", TWO, "--planner", "greedy", "-T", "1", "--steps", "3"]
        argv += ["--results", str(self.tmp / "sim")]
        return refused([*argv, "--gif", str(self.readonly / "e.gif")], "--gif")

    def simulate_report_missing(self) -> str | None:
        argv = ["simulate", TWO, "--planner", "greedy", "-T", "1", "--steps", "3"]
        argv += ["--results", str(self.tmp / "sim")]
        return refused([*argv, "--report", "/proc/nope/r.md"], "--report")

    def reproduce_results_readonly(self) -> str | None:
        self.results()
        argv = ["reproduce", "--case", "1", "--beliefs", "1", "--horizons", "1", "--quiet"]
        return refused([*argv, "--results", str(self.readonly / "r")], "--results")

    def reproduce_reports_file(self) -> str | None:
        argv = ["reproduce", "--case", "1", "--beliefs", "1", "--horizons", "1", "--quiet"]
        argv += ["--results", str(self.tmp / "rr")]
        return refused([*argv, "--reports", str(self.file)], "--reports")

    # -- item 2: sizes ----------------------------------------------------------------
    def certify_huge_horizon(self) -> str | None:
        return refused(["certify", GRID, "-T", "1000000000"], "horizon")

    def certify_horizon_1000(self) -> str | None:
        return refused(["certify", GRID, "-T", "1000"], "horizon")

    def _simulate(self, *extra: str) -> list[str]:
        return ["simulate", GRID, "--results", str(self.tmp / "sim-sizes"), *extra]

    def simulate_huge_steps(self) -> str | None:
        return refused(
            self._simulate("--planner", "greedy", "-T", "1", "--steps", "1000000000"), "--steps"
        )

    def simulate_long_steps(self) -> str | None:
        return refused(
            self._simulate("--planner", "greedy", "-T", "1", "--steps", "20000000"), "--steps"
        )

    def simulate_huge_episodes(self) -> str | None:
        return refused(
            self._simulate("--planner", "greedy", "-T", "1", "--episodes", "1000000000"),
            "--episodes",
        )

    def simulate_rtbss_huge_horizon(self) -> str | None:
        return refused(self._simulate("--planner", "rtbss", "-T", "1000000000"), "horizon")

    def simulate_anytime_50(self) -> str | None:
        return refused(self._simulate("--planner", "anytime", "-T", "50"), "horizon")

    def simulate_index_50(self) -> str | None:
        return refused(self._simulate("--planner", "index", "-T", "50"), "horizon")

    def simulate_pomcp_sims(self) -> str | None:
        return refused(
            self._simulate("--planner", "pomcp", "-T", "6", "--sims", "100000000"), "--sims"
        )

    def reproduce_huge_episodes(self) -> str | None:
        argv = ["reproduce", "--case", "1", "--beliefs", "1", "--horizons", "1", "--quiet"]
        argv += ["--results", str(self.tmp / "re"), "--episodes", "1000000000"]
        return refused(argv, "--episodes")

    # -- items 3 and 8: the certificates store ---------------------------------------
    def certify_corrupt_store(self) -> str | None:
        folder = self.copy("corrupt")
        (folder / "certificates.sqlite").write_bytes(b"not a database" * 100)
        return refused(["certify", "--results", str(folder), "--quiet"], "certificates")

    def certify_foreign_store(self) -> str | None:
        other = self.tmp / "seed7"
        argv = ["reproduce", "--case", "1", "--beliefs", "3", "--horizons", "1-2", "--quiet"]
        argv += ["--seed", "7", "--results", str(other), "--reports", str(other / "reports")]
        if run(argv, timeout=900).code != 0:
            return "the seed-7 run failed"
        done = run(["certify", "--results", str(other), "--quiet"], timeout=900)
        if done.code != 0:
            return f"certifying the seed-7 run failed: {done.err[-200:]}"
        folder = self.copy("foreign")
        shutil.copy(other / "certificates.sqlite", folder / "certificates.sqlite")
        return refused(["certify", "--results", str(folder), "--quiet"], "certificates")

    def certify_twice_at_once(self) -> str | None:
        folder = self.big()
        first = subprocess.Popen(
            [sys.executable, "-m", "mabsense", "certify", "--results", str(folder), "--quiet"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        try:
            deadline = time.monotonic() + 300
            db = folder / "certificates.sqlite"
            while _stored(db, "certificates") == 0 and time.monotonic() < deadline:
                time.sleep(0.1)
            return refused(["certify", "--results", str(folder), "--quiet"], "in use")
        finally:
            os.killpg(first.pid, signal.SIGKILL)
            first.wait()

    def certify_interrupt_says_resume(self) -> str | None:
        folder = self.tmp / "resume"
        shutil.copytree(self.big(), folder)
        (folder / "certificates.sqlite").unlink(missing_ok=True)
        proc = subprocess.Popen(
            [sys.executable, "-m", "mabsense", "certify", "--results", str(folder), "--quiet"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        db = folder / "certificates.sqlite"
        deadline = time.monotonic() + 300
        while _stored(db, "certificates") == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        if proc.returncode != 130:
            return f"exit {proc.returncode}"
        if "decisions" not in err or "resume" not in err:
            return f"does not say what is stored and how to resume: {err.strip()[-200:]}"
        return None

    # -- item 4: Ctrl-C with --workers 2 ---------------------------------------------
    def _certify_interrupt(self, signals: int) -> str | None:
        folder = self.tmp / f"ctrlc{signals}"
        shutil.copytree(self.big(), folder)
        (folder / "certificates.sqlite").unlink(missing_ok=True)
        argv = ["certify", "--results", str(folder), "--workers", "2", "--quiet"]
        return interrupted(argv, folder / "certificates.sqlite", "certificates", signals)

    def certify_ctrl_c_once(self) -> str | None:
        return self._certify_interrupt(1)

    def certify_ctrl_c_twice(self) -> str | None:
        return self._certify_interrupt(2)

    def _simulate_interrupt(self, signals: int) -> str | None:
        folder = self.tmp / f"simc{signals}"
        argv = ["simulate", GRID, "--compare", "rtbss,greedy", "-T", "6", "--steps", "50"]
        argv += ["--episodes", "400", "--workers", "2", "--quiet", "--results", str(folder)]
        return interrupted(argv, folder / "simulate.sqlite", "items", signals)

    def simulate_ctrl_c_once(self) -> str | None:
        return self._simulate_interrupt(1)

    def simulate_ctrl_c_twice(self) -> str | None:
        return self._simulate_interrupt(2)

    def reproduce_ctrl_c_twice(self) -> str | None:
        folder = self.tmp / "repc"
        argv = ["reproduce", "--case", "all", "--beliefs", "40", "--horizons", "1-4"]
        argv += ["--workers", "2", "--quiet", "--results", str(folder)]
        return interrupted(argv, folder / "results.sqlite", "records", 2)

    # -- item 9: certify says it is compiling -----------------------------------------
    def certify_says_compiling(self) -> str | None:
        env = {**os.environ, "NUMBA_CACHE_DIR": str(self.tmp / "fresh-cache")}
        o = run(["certify", TWO, "-T", "2"], timeout=900, env=env)
        if o.code != 0:
            return f"exit {o.code}: {o.err[-200:]}"
        if "compil" not in o.err:
            return f"nothing on stderr says it is compiling: {o.err.strip()[-200:]!r}"
        return None


PROBES: list[str] = [
    name
    for name in vars(Probes)
    if not name.startswith("_") and name not in ("finish", "results", "big", "copy")
]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", help="run only these probes")
    parser.add_argument("--list", action="store_true", help="list the probes")
    args = parser.parse_args(argv)
    if args.list:
        print("\n".join(PROBES))
        return 0
    names = args.only or PROBES
    failed = 0
    with tempfile.TemporaryDirectory(prefix="mabsense-probes-") as tmp:
        probes = Probes(Path(tmp))
        try:
            for name in names:
                start = time.monotonic()
                try:
                    problem = getattr(probes, name)()
                except Exception as error:  # a probe that cannot run counts as failed
                    problem = f"could not run: {type(error).__name__}: {error}"
                took = time.monotonic() - start
                failed += problem is not None
                verdict = "ok  " if problem is None else "FAIL"
                print(
                    f"{verdict} {name} ({took:.1f} s){'' if problem is None else ': ' + problem}",
                    flush=True,
                )
        finally:
            probes.finish()
    print(f"{failed} of {len(names)} probes failed")
    print(json.dumps({"failed": failed, "probes": len(names)}))
    return failed


if __name__ == "__main__":
    sys.exit(main())
