"""The interrupt tests pass after the test that used to leak a SIGINT handler, in both
orders (issue 23 item 6).

tests/test_simulate_cli.py's Ctrl-C test interrupts ``mabsense simulate`` in this
process.  Before the fix an interrupted command left SIGINT at SIG_IGN (the runner keeps
it ignored for a command about to exit, and ``mabsense.cli.main`` did not restore it when
the command ended by SystemExit), and tests/test_faults_interrupt.py, run after it, found
SIG_IGN where the default handler belongs.  ``main`` called with ``argv`` now restores
the handler whatever the command does, and tests/conftest.py fails any test that leaves
a handler, the environment or the working directory changed.  Here pytest runs the two
tests in a fresh interpreter, in each order; both must pass.  (Checked against the leak:
with ``main``'s restore removed and the runner keeping SIG_IGN, both orders fail.)
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

#: Minutes rather than seconds: outside the quick suite (pytest -m "not slow"); CI runs it.
pytestmark = pytest.mark.slow

TESTS = Path(__file__).resolve().parent
#: The test that leaked, and the interrupt test that found the leak.
LEAKER = "test_simulate_cli.py::test_ctrl_c_keeps_the_stored_episodes"
FOUND = "test_faults_interrupt.py::test_interrupt_keeps_finished_tasks_and_resumes_identically[1-1]"


@pytest.mark.parametrize(
    "order", [(LEAKER, FOUND), (FOUND, LEAKER)], ids=["leaker-first", "leaker-last"]
)
def test_the_interrupt_test_passes_in_either_order(order: tuple[str, str]) -> None:
    argv = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider"]
    done = subprocess.run(
        [*argv, *(str(TESTS / name) for name in order)],
        capture_output=True,
        text=True,
        cwd=TESTS.parent,
        check=False,
    )
    assert done.returncode == 0, done.stdout[-3000:]
    assert "2 passed" in done.stdout, done.stdout[-3000:]
