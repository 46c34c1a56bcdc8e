"""Hypothesis profiles (see mabsense/testing/profiles.py), and a guard on process-wide state.

Every test must leave the process as it found it (issue 23 item 6): the SIGINT and
SIGTERM handlers, the environment and the working directory.  A test that changes one
and does not restore it fails here (the state is restored first, so the next test runs
as it would alone); tests/test_test_order.py checks that the interrupt tests pass after
the tests that used to leak, in both orders.
"""

import contextlib
import os
import signal
from collections.abc import Callable, Iterator

import pytest

from mabsense.testing import profiles

profiles.load()

# A non-interactive shell starts a background job with SIGINT ignored, and Python then
# keeps it ignored (no KeyboardInterrupt, and every child inherits SIG_IGN). The tests run
# as from a terminal: with Python's own handler, the state the guard below keeps.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

#: The process-wide state the guard compares before and after every test.
SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: Environment variables pytest itself sets per test phase.
PYTEST_KEYS = ("PYTEST_CURRENT_TEST",)


def _snapshot() -> tuple[dict, dict[str, str], str]:
    return {sig: signal.getsignal(sig) for sig in SIGNALS}, _environ(), os.getcwd()


def _restore(before: tuple[dict, dict[str, str], str]) -> list[str]:
    """Put back the state of ``before``; what had changed, for the message."""
    handlers, environ, cwd = before
    changed = []
    for sig, handler in handlers.items():
        if signal.getsignal(sig) is not handler:
            changed.append(f"the {signal.Signals(sig).name} handler ({signal.getsignal(sig)!r})")
            signal.signal(sig, handler)
    now = _environ()
    if now != environ:
        keys = sorted(k for k in set(environ) | set(now) if environ.get(k) != now.get(k))
        changed.append(f"the environment ({', '.join(keys[:5])})")
        for key in set(now) - set(environ):
            del os.environ[key]
        os.environ.update(environ)
    if os.getcwd() != cwd:
        changed.append(f"the working directory ({os.getcwd()})")
        os.chdir(cwd)
    return changed


@pytest.fixture(autouse=True, scope="module")
def _module_restores_process_state() -> Iterator[None]:
    """The same guard around a whole module: a module-scoped fixture that changes the
    state (set up before, torn down after, the per-test guard's snapshots) is caught
    when its module ends, and the next module starts from the state this one found."""
    before = _snapshot()
    yield
    changed = _restore(before)
    if changed:
        pytest.fail(f"the module left {' and '.join(changed)} changed", pytrace=False)


@pytest.fixture(autouse=True)
def _restores_process_state() -> Iterator[None]:
    """Fail a test that leaves a signal handler, the environment or the cwd changed."""
    before = _snapshot()
    yield
    changed = _restore(before)
    if changed:
        pytest.fail(f"the test left {' and '.join(changed)} changed", pytrace=False)


@pytest.fixture
def dask_cluster() -> Callable[[], contextlib.AbstractContextManager]:
    """``with dask_cluster() as cluster``: a local Dask cluster of two single-thread worker
    processes (the dask extra, which the test command installs: no skip).  distributed
    sets thread limits and MALLOC_TRIM_THRESHOLD_ in this process's environment for the
    workers it spawns and leaves them there; the environment is restored on exit."""
    import distributed

    @contextlib.contextmanager
    def cluster() -> Iterator[object]:
        environ = dict(os.environ)
        try:
            with distributed.LocalCluster(
                n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
            ) as local:
                yield local
        finally:
            for key in set(os.environ) - set(environ):
                del os.environ[key]
            os.environ.update(environ)

    return cluster


def _environ() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k not in PYTEST_KEYS}
