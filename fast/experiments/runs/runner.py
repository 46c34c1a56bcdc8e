"""The one task runner: jobs in this process, in a pool of local processes, or on Dask.

``mabsense reproduce`` (its decision tasks, module ``decisions``), ``certify --results``
(its certificates, fast/experiments/certify/run.py) and ``simulate`` and the
closed-loop study (their episodes, fast/simulate/episodes.py) all run through
:func:`run`: a :class:`Work` names the function that turns one job into its result
(a module-level function, so that it reaches worker processes and Dask workers by
name), the warm-up that compiles or loads its numba kernels, and how a job is named
in a message; the caller's ``store`` callback keeps each result as soon as it arrives.
One behaviour for all three:

* Workers.  ``workers`` > 1 runs the jobs in that many local processes (forked where
  the platform can), ``scheduler`` (an address) on a Dask distributed cluster; one
  worker runs them in this process.  The warm-up runs first in this process, which
  fills numba's on-disk cache once, then in every worker, which loads it.  A result
  depends on its job only, so every worker count and Dask give the same results
  (tests/test_experiments.py, tests/test_simulate_cli.py compare them).
* Progress.  A tqdm bar on stderr (jobs done, rate, ETA), off with ``progress=False``.
* Interrupts (issue 10 and issue 23 item 4; tests/test_faults_interrupt.py).  While
  :func:`run` runs, the first SIGINT (Ctrl-C) or SIGTERM raises KeyboardInterrupt in
  the parent, and every later one is ignored until it has stopped, so a second Ctrl-C
  cannot break the clean-up.  A signal during a ``store`` call is delivered after it.
  Worker processes ignore SIGINT from their first instruction (they are forked with
  SIGINT ignored, and their initializer ignores it again): only the parent decides, so
  no worker dies half-way through a result it is sending and no queue is left locked.
  On the interrupt the parent stores every result that has arrived, cancels the
  pending jobs and terminates the workers (SIGTERM, then SIGKILL after STOP_SECONDS),
  so the run stops within seconds with any number of workers; on Dask the pending
  futures are cancelled and the client closed.  :class:`Interrupted` says how many
  jobs of this call were stored; the caller says how to resume (a rerun skips the
  stored jobs: resume).  With one worker the jobs run in this process, and a signal
  takes effect when the running numba kernel returns to Python (milliseconds at the
  paper's horizons, one search's time at larger ones).
* Failures.  A job that raises (a bug) or a worker that dies: :class:`TaskFailed`,
  after the results that arrived are stored.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import signal
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any

from tqdm import tqdm

__all__ = ["Interrupted", "TaskFailed", "Work", "run"]

#: Seconds a terminated worker gets before it is killed.
STOP_SECONDS = 2.0
#: How many times ``stop`` looks for workers still alive after the pool has shut down.
STOP_SWEEPS = 5
#: Seconds to wait for a Dask scheduler before the run is refused.
DASK_CONNECT_SECONDS = 5


class Interrupted(Exception):
    """Ctrl-C (or SIGTERM) stopped :func:`run`; ``stored`` of ``total`` jobs of this call
    were stored."""

    def __init__(self, stored: int, total: int) -> None:
        super().__init__(f"interrupted after storing {stored} of {total}")
        self.stored = stored
        self.total = total


class TaskFailed(RuntimeError):
    """A job raised (a bug) or a worker process died; the finished jobs are stored."""


@dataclass(frozen=True)
class Work:
    """What :func:`run` does with each job.

    Attributes:
        function: job -> result, a module-level function (sent to workers by name).
        warm: compiles or loads the kernels ``function`` calls (module-level, or a
            ``functools.partial`` of one); run once here and once per worker.
        name: job -> its name in a failure message ("task (config 1, instance 3)").
        unit: what the progress bar counts ("task", "episode", "instance").
    """

    function: Callable[[Any], Any]
    warm: Callable[[], object]
    name: Callable[[Any], str]
    unit: str = "task"


def run(
    jobs: Sequence[object],
    work: Work,
    store: Callable[[Any], None],
    *,
    workers: int = 1,
    scheduler: str | None = None,
    progress: bool = True,
    restore_signals: bool = True,
) -> None:
    """Run ``work`` on every job and ``store`` each result as it arrives (module docstring).

    Raises :class:`Interrupted` after Ctrl-C or SIGTERM and :class:`TaskFailed` when a
    job fails; either way every result that arrived is stored first and the workers are
    stopped.  The SIGINT and SIGTERM handlers are restored on return, except with
    ``restore_signals=False`` after an interrupt: then SIGINT stays ignored, so that a
    program about to exit cannot be cut short by a second Ctrl-C (the commands; their
    caller, ``mabsense.cli.main``, restores it in-process).
    """
    if not jobs:
        return
    stored = 0
    with _Signals(restore_signals) as signals:
        executor = _executor(jobs, work, workers, scheduler, signals)
        bar = None
        try:
            executor.start()
            bar = tqdm(total=len(jobs), desc=f"{work.unit}s", unit=work.unit, disable=not progress)
            for result in executor.results():
                with signals.deferred():
                    store(result)
                    stored += 1
                bar.update()
        except KeyboardInterrupt:
            for result in executor.arrived():
                store(result)
                stored += 1
            raise Interrupted(stored, len(jobs)) from None
        except TaskFailed:
            for result in executor.arrived():
                store(result)
            raise
        finally:
            executor.stop()
            if bar is not None:
                bar.close()


def _worker_init(warm: Callable[[], object]) -> None:
    """A worker's initializer: ignore SIGINT, die at once on SIGTERM (module docstring),
    then warm up."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    warm()


class _Signals:
    """The parent's SIGINT/SIGTERM handling during a run (module docstring)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, restore: bool = True) -> None:
        self.restore = restore
        self.count = 0
        self.deferring = False
        self.pending = False
        self._previous: dict = {}

    def _handle(self, signum: int, frame: object) -> None:
        self.count += 1
        if self.count > 1:
            return  # already stopping: a second Ctrl-C changes nothing
        if self.deferring:
            self.pending = True
            return
        raise KeyboardInterrupt

    def __enter__(self) -> _Signals:
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, previous in self._previous.items():
            keep = sig == signal.SIGINT and self.count and not self.restore
            signal.signal(sig, signal.SIG_IGN if keep else previous)

    @contextlib.contextmanager
    def deferred(self) -> Iterator[None]:
        """A block (a store commit) that a first signal does not cut; it is raised after."""
        self.deferring = True
        try:
            yield
        finally:
            self.deferring = False
        if self.pending:
            self.pending = False
            raise KeyboardInterrupt

    @contextlib.contextmanager
    def forking(self) -> Iterator[None]:
        """A block that forks the workers: they start with SIGINT ignored and SIGTERM
        at its default (so that terminating a worker ends it even inside numba code)."""
        if threading.current_thread() is not threading.main_thread():
            yield
            return
        previous = {
            signal.SIGINT: signal.signal(signal.SIGINT, signal.SIG_IGN),
            signal.SIGTERM: signal.signal(signal.SIGTERM, signal.SIG_DFL),
        }
        try:
            yield
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)


def _failed(work: Work, job: object, error: BaseException) -> TaskFailed:
    if isinstance(error, BrokenProcessPool):
        return TaskFailed(
            "a worker process died (killed by the system, out of memory?); the finished "
            f"{work.unit}s are stored, rerun to resume"
        )
    return TaskFailed(f"{work.name(job)} failed: {type(error).__name__}: {error}")


class _Serial:
    """Jobs run one after the other in this process."""

    def __init__(self, jobs: Sequence[object], work: Work) -> None:
        self.jobs, self.work = jobs, work

    def start(self) -> None:
        self.work.warm()

    def results(self) -> Iterator[object]:
        for job in self.jobs:
            try:
                result = self.work.function(job)
            except Exception as error:
                raise _failed(self.work, job, error) from error
            yield result

    def arrived(self) -> list[object]:
        return []

    def stop(self) -> None:
        pass


class _Local:
    """Jobs run by a pool of local worker processes."""

    def __init__(self, jobs: Sequence[object], work: Work, workers: int, signals: _Signals) -> None:
        self.jobs, self.work, self.workers, self.signals = jobs, work, workers, signals
        self.pool: ProcessPoolExecutor | None = None
        self.futures: dict[Future, object] = {}
        self.taken: set[Future] = set()
        self.others: set = set()

    def start(self) -> None:
        self.others = set(multiprocessing.active_children())  # not ours to stop
        self.work.warm()  # fills numba's on-disk cache once, before any worker loads it
        methods = multiprocessing.get_all_start_methods()
        context = multiprocessing.get_context("fork" if "fork" in methods else None)
        self.pool = ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=context,
            initializer=_worker_init,
            initargs=(self.work.warm,),
        )
        jobs = list(self.jobs)
        with self.signals.forking():  # the workers are forked now (fork context)
            self.futures[self.pool.submit(self.work.function, jobs[0])] = jobs[0]
        for job in jobs[1:]:
            self.futures[self.pool.submit(self.work.function, job)] = job

    def results(self) -> Iterator[object]:
        for future in as_completed(self.futures):
            self.taken.add(future)
            try:
                result = future.result()
            except Exception as error:
                raise _failed(self.work, self.futures[future], error) from error
            yield result

    def arrived(self) -> list[object]:
        out = []
        for future in self.futures:
            if future in self.taken or not future.done() or future.cancelled():
                continue
            self.taken.add(future)
            if future.exception() is None:
                out.append(future.result())
        return out

    def stop(self) -> None:
        """Cancel what is pending and end the workers, within about STOP_SECONDS."""
        if self.pool is None:
            return
        pool, self.pool = self.pool, None
        processes = list(getattr(pool, "_processes", {}).values())  # no public accessor in 3.11
        pool.shutdown(wait=False, cancel_futures=True)
        _end(processes)
        pool.shutdown(wait=True)
        # A worker the pool's table no longer listed (it drops a dead worker's entry
        # while the manager thread tears down) is still our child: end it too, and look
        # again until none is left (a bounded number of sweeps, each within STOP_SECONDS).
        for _ in range(STOP_SWEEPS):
            left = [p for p in multiprocessing.active_children() if p not in self.others]
            if not left:
                break
            _end(left)


def _end(processes: Sequence[multiprocessing.process.BaseProcess]) -> None:
    """SIGTERM each live process, then SIGKILL what is still alive after STOP_SECONDS."""
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(STOP_SECONDS)
        if process.is_alive():
            process.kill()
            process.join(STOP_SECONDS)


class _Dask:
    """Jobs run on a Dask distributed cluster."""

    def __init__(self, jobs: Sequence[object], work: Work, scheduler: str) -> None:
        self.jobs, self.work, self.scheduler = jobs, work, scheduler
        self.client = None
        self.futures: dict = {}
        self.taken: set = set()

    def start(self) -> None:
        try:
            from distributed import Client
        except ImportError:
            raise ValueError(
                "scheduler: dask[distributed] is not installed (pip install 'mabsense[dask]')"
            ) from None
        self.work.warm()
        try:
            self.client = Client(self.scheduler, timeout=DASK_CONNECT_SECONDS)
        except (OSError, ValueError, TypeError) as error:
            raise ValueError(
                f"scheduler: cannot connect to {self.scheduler[:80]!r}: {str(error)[:120]}"
            ) from None
        self.client.run(self.work.warm)
        futures = self.client.map(self.work.function, list(self.jobs), pure=False)
        self.futures = dict(zip(futures, self.jobs, strict=True))

    def results(self) -> Iterator[object]:
        from distributed import as_completed as dask_completed

        for future in dask_completed(list(self.futures)):
            self.taken.add(future)
            try:
                result = future.result()
            except Exception as error:
                raise _failed(self.work, self.futures[future], error) from error
            yield result

    def arrived(self) -> list[object]:
        out = []
        for future in self.futures:
            if future not in self.taken and future.status == "finished":
                self.taken.add(future)
                out.append(future.result())
        return out

    def stop(self) -> None:
        if self.client is None:
            return
        client, self.client = self.client, None
        with contextlib.suppress(Exception):
            client.cancel(list(self.futures))
        with contextlib.suppress(Exception):
            client.close(timeout=STOP_SECONDS)


def _executor(
    jobs: Sequence[object], work: Work, workers: int, scheduler: str | None, signals: _Signals
) -> _Serial | _Local | _Dask:
    if scheduler is not None:
        return _Dask(jobs, work, scheduler)
    if workers > 1:
        return _Local(jobs, work, workers, signals)
    return _Serial(jobs, work)
