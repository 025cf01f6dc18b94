"""One-shot heavy work off the executive's thread: trajectory generation, plan checks.

A task submits a job (:meth:`Worker.submit`) and keeps running its cycles; it takes the result
at a later cycle (:attr:`Job.done`, :meth:`Job.result`), meanwhile the vehicle keeps flying
what it flew. On the wall clock the result is taken at the first cycle that finds it done. In
lockstep SITL a task takes it at a fixed cycle (the next one) and waits for it there if
needed (:meth:`Job.wait`), so a run stays reproducible whatever the threads did.

The jobs run one at a time, in order, on one daemon thread. Python's GIL is shared with the
loop: the daemon sets a short switch interval (``executive.switch_interval_us``), so that a
job gives the loop its thread back within that time whenever a tick is due.
"""

from __future__ import annotations

import queue
import threading
import time
import traceback
from collections.abc import Callable
from typing import Any

from .os_thread import name_os_thread


class Job:
    """The future result of one submitted call."""

    __slots__ = ("_done", "_error", "_result", "duration_s", "name")

    def __init__(self, name: str):
        self.name = name
        self._done = threading.Event()
        self._result: Any = None
        self._error: BaseException | None = None
        self.duration_s = 0.0

    @property
    def done(self) -> bool:
        return self._done.is_set()

    def wait(self, timeout_s: float | None = None) -> bool:
        """Block until done (lockstep). Returns False if the timeout ran out first."""
        return self._done.wait(timeout_s)

    def result(self) -> Any:
        """The call's return value; raises what it raised. Only once :attr:`done`."""
        if not self._done.is_set():
            raise RuntimeError(f"job {self.name} is not done")
        if self._error is not None:
            raise self._error
        return self._result


class Worker:
    """Runs submitted calls one at a time on a daemon thread."""

    def __init__(self, name: str = "worker"):
        self.name = name
        self.jobs_run = 0
        self.max_duration_s = 0.0
        self._q: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def submit(self, name: str, fn: Callable[..., Any], *args: Any) -> Job:
        job = Job(name)
        self._q.put((job, fn, args))
        return job

    def stop(self, timeout_s: float = 2.0) -> None:
        self._q.put(None)
        self._thread.join(timeout_s)

    def _run(self) -> None:
        name_os_thread(self.name)
        while True:
            item = self._q.get()
            if item is None:
                return
            job, fn, args = item
            t0 = time.perf_counter()
            try:
                job._result = fn(*args)
            except Exception as e:  # handed to the task that takes the result
                job._error = e
            except BaseException:  # never kill the thread silently
                traceback.print_exc()
                raise
            finally:
                job.duration_s = time.perf_counter() - t0
                self.jobs_run += 1
                self.max_duration_s = max(self.max_duration_s, job.duration_s)
                job._done.set()
