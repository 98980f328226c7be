"""A run's jobs side by side: each controller's simulation, then its integration-accuracy estimate.

A scenario's simulations are independent of one another (one plant, controller, workspace and
log each; they share only read-only things: the robot's ``pinocchio.Model``, the trajectory),
and so is each controller's accuracy estimate once its own run has ended. The native loop
releases the GIL (a ``ctypes`` call), so on a machine with two cores two of them take the
wall time of one. :class:`RunJobs` runs them on ``threads`` threads
(:class:`concurrent.futures.ThreadPoolExecutor`); the results do not depend on the number of
threads (every job computes the same operations on its own arrays; tests compare the bits).

With ``threads=1`` no thread is started: each job runs on the caller's thread when its result
is first asked for, in submission order (the behaviour of earlier versions).

Loops that hold the GIL (the reference engine and the MuJoCo plant: Python per step, and
Pinocchio's bindings release and retake the GIL on each call) gain nothing from a second thread
and lose much when two of them alternate (the Panda pair on a Python loop: 5.7 s side by side
against 4.2 s one after the other), so they take :attr:`RunJobs.exclusive` and run one at a
time, beside any loop that releases the GIL (the native engine's).

Stopping: a job receives ``check(done, total)`` to call now and then (the simulations pass it
as their ``progress`` callback: at most ~50 calls per run); after :meth:`RunJobs.close` with
``cancel=True`` it raises :class:`Cancelled` there, so a signal or an error in the run's thread
stops the other threads within one chunk of their loops, and ``close`` waits for them: nothing
outlives the run.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

__all__ = ["Cancelled", "RunJobs", "default_threads", "progress_with_check", "usable_cores"]


class Cancelled(Exception):
    """Raised inside a job (at its next ``check``) when :meth:`RunJobs.close` cancels the run's jobs."""


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def default_threads(jobs: int) -> int:
    """Threads for ``jobs`` simultaneous simulations: the usable cores, at most ``jobs``, at least 1."""
    return max(1, min(jobs, usable_cores()))


class _Deferred:
    """A job of a one-thread :class:`RunJobs`: run on the caller's thread when its result is asked for."""

    def __init__(self, jobs: RunJobs, job: Callable):
        self._jobs, self._job = jobs, job
        self._error: Exception | None
        self.done, self._value, self._error = False, None, None

    def run(self) -> None:
        if not self.done:
            self.done = True
            try:
                self._value = self._job(None)  # nothing to check: nothing runs beside it
            except Exception as exc:  # noqa: BLE001 - re-raised by result(), as a Future would
                self._error = exc

    def result(self):
        self._jobs.run_until(self)
        if self._error is not None:
            raise self._error
        return self._value


class RunJobs:
    """Jobs ``job(check) -> value`` on ``threads`` threads; ``submit`` returns a future (``.result()``).

    ``check`` is :meth:`check` on the threads, ``None`` with one thread (a signal interrupts the
    caller's thread itself).

    Args:
        threads: Threads to run jobs on (1: on the caller's thread, when asked for).
    """

    def __init__(self, threads: int = 1):
        self.threads = max(1, int(threads))
        #: Held by a job's loop on an engine that holds the GIL (``Simulation.run(exclusive=...)``),
        #: so that such loops run one at a time (beside loops that release it); ``None`` with one thread.
        self.exclusive = threading.Lock() if self.threads > 1 else None
        self._cancel = threading.Event()
        self._pool: ThreadPoolExecutor | None = None
        self._queue: list[_Deferred] = []

    def check(self, done: int = 0, total: int = 0) -> None:
        """Raise :class:`Cancelled` once the jobs are cancelled (a job's ``progress`` callback)."""
        if self._cancel.is_set():
            raise Cancelled

    def submit(self, job: Callable):
        """Schedule ``job(check)``; returns its future."""
        if self.threads == 1:
            deferred = _Deferred(self, job)
            self._queue.append(deferred)
            return deferred
        if self._pool is None:
            self._pool = ThreadPoolExecutor(self.threads, thread_name_prefix="adaptrack-run")
        return self._pool.submit(job, self.check)

    def run_until(self, deferred: _Deferred) -> None:
        """(One thread.) Run the queued jobs in order up to ``deferred``."""
        while self._queue and not deferred.done:
            self._queue.pop(0).run()

    def close(self, *, cancel: bool = False) -> None:
        """Wait for the running jobs; ``cancel``: stop them at their next check, drop the queued ones."""
        if cancel:
            self._cancel.set()
            self._queue.clear()
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=cancel)
            self._pool = None


def progress_with_check(check: Callable[[int, int], None] | None, progress: Callable[[int, int], None] | None):
    """``progress(done, total)`` that first calls ``check`` (which may raise :class:`Cancelled`).

    Either may be ``None``.
    """
    if check is None:
        return progress
    if progress is None:
        return check

    def both(done: int, total: int) -> None:
        check(done, total)
        progress(done, total)

    return both
