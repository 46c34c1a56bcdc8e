"""A process whose kernels are cached compiles nothing (issue 17 item 8, kernel side).

numba jits a structref proxy's Python constructor in every process unless the structref
is built by a cached kernel (fast/model/belief.py, start-up).  Each command runs twice in
fresh processes: the first fills the cache (if the suite has not already), the second
counts numba's compilations (the ``numba:compile`` event fires only when a function is
compiled, not when it is loaded from the cache) and must count none.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

#: Minutes rather than seconds: outside the quick suite (pytest -m "not slow"); CI runs it.
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
PROBLEM = "tests/problems/paper_6x6_case1.json"

#: Runs the command line in this process and prints the functions numba compiled, as JSON.
COUNTER = """
import json, sys
import numba.core.event as ev

compiled = []


class Listener(ev.Listener):
    def on_start(self, event):
        dispatcher = event.data["dispatcher"]
        compiled.append(str(getattr(dispatcher, "py_func", dispatcher)))

    def on_end(self, event):
        pass


ev.register("numba:compile", Listener())
from mabsense.cli import main

code = main(sys.argv[1:])
print(json.dumps({"code": code, "compiled": compiled}))
"""


def _compiled(args: list[str]) -> list[str]:
    done = subprocess.run(
        [sys.executable, "-c", COUNTER, *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=1800,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert out["code"] == 0
    return out["compiled"]


@pytest.mark.parametrize(
    "planner",
    [
        ["--planner", "rtbss"],
        ["--planner", "anytime", "--gap", "1e-9"],
        ["--planner", "index"],
    ],
    ids=["rtbss", "anytime", "index"],
)
def test_a_warm_process_compiles_nothing(planner: list[str]) -> None:
    args = ["plan", PROBLEM, "-T", "4", *planner, "--json"]
    _compiled(args)  # fills the cache
    assert _compiled(args) == []
