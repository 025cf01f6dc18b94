"""One-shot heavy work off the executive's thread: trajectory generation, plan checks.

A task submits a job (``submit(name, fn, *args)``) and keeps running its cycles; it takes the
result at a later cycle (:attr:`Job.done`, :meth:`Job.result`), meanwhile the vehicle keeps
flying what it flew. On the wall clock the result is taken at the first cycle that finds it
done. In lockstep SITL a task takes it at a fixed cycle (the next one) and waits for it there
if needed (:meth:`Job.wait`), so a run stays reproducible whatever the workers did.

Jobs run one at a time, in order. Two workers share this contract:

- :class:`ProcessWorker` (the daemon's): a child process (``spawn``), so a job never holds the
  loop's GIL. ``fn`` is a module-level function (pickled by name), the arguments small;
  what every job needs and is large (the plan, the model) is sent once with :meth:`share`
  before arming, and the job gets the child's copy in place of the :class:`Shared` handle.
  The child runs niced and off the loop's CPU; it warms its compiled kernels up when asked
  (:meth:`warm`), before arming. A child that dies fails its pending jobs with
  :class:`WorkerDied` (the tasks treat it as a refused trajectory, their defined fallback)
  and is started again at the next submit, the shared objects sent again.
- :class:`Worker`: a daemon thread of the caller's process (tests, tools; :meth:`share`
  returns the object itself). It shares the GIL with the loop.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import pickle
import queue
import threading
import time
import traceback
from collections.abc import Callable
from typing import Any

from .os_thread import name_os_thread

START_TIMEOUT_S = 60.0  # the child imports the stack and loads its compiled kernels


class WorkerDied(RuntimeError):
    """The worker's process ended with this job pending (or could not start)."""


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

    def wait_lockstep(self, timeout_s: float, what: str) -> float:
        """Lockstep: wait for the result (RuntimeError naming ``what`` after ``timeout_s``);
        the seconds waited, which the caller adds to its ``wait_s`` (not its cost: the wall
        clock has no such wait)."""
        t0 = time.perf_counter()
        if not self._done.wait(timeout_s):
            raise RuntimeError(f"{what} took over {timeout_s:g} s")
        return time.perf_counter() - t0

    def _finish(self, result: Any, error: BaseException | None, duration_s: float) -> None:
        self._result, self._error, self.duration_s = result, error, duration_s
        self._done.set()


class Worker:
    """Runs submitted calls one at a time on a daemon thread."""

    def __init__(self, name: str = "worker"):
        self.name = name
        self.jobs_run = 0
        self.max_duration_s = 0.0
        self._q: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def share(self, obj: Any) -> Any:
        """What a job is given for ``obj``: in this process, the object itself."""
        return obj

    def warm(self, timeout_s: float = START_TIMEOUT_S) -> float:
        """Nothing to warm: the caller's process is warm. Returns 0."""
        return 0.0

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
            result, error = None, None
            try:
                result = fn(*args)
            except Exception as e:  # handed to the task that takes the result
                error = e
            except BaseException:  # never kill the thread silently
                traceback.print_exc()
                raise
            finally:
                d = time.perf_counter() - t0
                self.jobs_run += 1
                self.max_duration_s = max(self.max_duration_s, d)
                job._finish(result, error, d)


class Shared:
    """A job's argument that stands for an object sent once with :meth:`ProcessWorker.share`."""

    __slots__ = ("key",)

    def __init__(self, key: int):
        self.key = key


class ProcessWorker:
    """Runs submitted calls one at a time in a child process (see the module docstring).

    ``nice``: added to the child's nice value (it computes only between the loop's ticks).
    ``cpus``: the CPUs the child may use (None: inherited); the daemon passes the CPUs besides
    the loop's when the loop is pinned."""

    def __init__(self, name: str = "jobs", nice: int = 10, cpus: set[int] | None = None):
        self.name = name
        self.nice = nice
        self.cpus = set(cpus) if cpus else None
        self.jobs_run = 0
        self.max_duration_s = 0.0
        self.restarts = 0
        self._shared: dict[int, bytes] = {}  # key -> its message, kept for a new child
        self._jobs: dict[int, tuple[Job, _Child]] = {}  # id -> pending job, its child
        self._lock = threading.Lock()
        self._next_id = 0
        self._child: _Child | None = None
        self._stopped = False

    # ---- the caller's side ------------------------------------------------------------------

    def share(self, obj: Any) -> Shared:
        """Send ``obj`` to the child once (pickled now: call it before arming); a job given the
        returned handle gets the child's copy."""
        key = len(self._shared) + 1
        message = _message(0, ("share", key, obj))
        with self._lock:
            child = self._live_child()  # a new one was sent what was shared before
            self._shared[key] = message
        child.outbox.put(message)
        return Shared(key)

    def warm(self, timeout_s: float = START_TIMEOUT_S) -> float:
        """Start the child if needed and load its compiled kernels; wait until it did.
        Returns the child's warm-up seconds; raises WorkerDied if it did not make it."""
        job = self.submit("warm-up", _warm_up)
        if not job.wait(timeout_s):
            raise WorkerDied(f"{self.name}: the worker's process did not warm up within "
                             f"{timeout_s:g} s")  # fmt: skip
        return float(job.result())

    def submit(self, name: str, fn: Callable[..., Any], *args: Any) -> Job:
        job = Job(name)
        if self._stopped:
            job._finish(None, WorkerDied(f"{name}: the worker is stopped"), 0.0)
            return job
        with self._lock:
            self._next_id += 1
            jid = self._next_id
        try:
            message = _message(jid, ("job", fn, args))
        except Exception as e:  # a caller's bug: say which job, never kill the loop's task
            job._finish(None, TypeError(f"job {name}: cannot be sent to the worker: {e}"), 0.0)
            return job
        with self._lock:
            child = self._live_child()
            self._jobs[jid] = (job, child)
        child.outbox.put(message)
        return job

    @property
    def pid(self) -> int | None:
        c = self._child
        return c.proc.pid if c is not None else None

    def stop(self, timeout_s: float = 2.0) -> None:
        self._stopped = True
        c, self._child = self._child, None
        if c is not None:
            c.stop(timeout_s)
        self._fail_pending("the worker stopped")

    # ---- plumbing -----------------------------------------------------------------------------

    def _live_child(self) -> _Child:
        """The child, a new one if the last died (its pending jobs are failed by its
        receiver); the shared objects are sent first. Under the lock."""
        if self._child is None or not self._child.alive:
            if self._child is not None:
                self.restarts += 1
            self._child = _Child(self)
            for message in self._shared.values():
                self._child.outbox.put(message)
        return self._child

    def _fail_pending(self, why: str, child: _Child | None = None) -> None:
        """Fail the pending jobs (of ``child`` only, if given)."""
        with self._lock:
            gone = [j for j, (_, c) in self._jobs.items() if child is None or c is child]
            jobs = [self._jobs.pop(j)[0] for j in gone]
        for job in jobs:
            job._finish(None, WorkerDied(f"{job.name}: {why}"), 0.0)

    def _done(self, jid: int, ok: bool, value: Any, duration_s: float) -> None:
        with self._lock:
            entry = self._jobs.pop(jid, None)
        if entry is None:
            return
        job = entry[0]
        self.jobs_run += 1
        self.max_duration_s = max(self.max_duration_s, duration_s)
        if ok:
            job._finish(value, None, duration_s)
        else:
            job._finish(None, value, duration_s)


class _Child:
    """One child process and the parent's two threads that talk to it (a sender, so that a
    submit never blocks on a full pipe; a receiver, blocked in a read that frees the GIL)."""

    def __init__(self, owner: ProcessWorker):
        self.owner = owner
        ctx = mp.get_context("spawn")  # a fresh interpreter: no copy of the daemon's threads
        self.conn, child_conn = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(
            target=_serve,
            args=(child_conn, owner.name, owner.nice, owner.cpus),
            name=owner.name,
            daemon=True,
        )
        self.proc.start()
        child_conn.close()
        self.outbox: queue.SimpleQueue = queue.SimpleQueue()
        self._dead = False
        self._sender = threading.Thread(
            target=self._send_loop, name=f"{owner.name}-tx", daemon=True
        )
        self._receiver = threading.Thread(
            target=self._recv_loop, name=f"{owner.name}-rx", daemon=True
        )
        self._sender.start()
        self._receiver.start()

    @property
    def alive(self) -> bool:
        return not self._dead

    def exit_reason(self) -> str:
        code = self.proc.exitcode
        return "still running" if code is None else f"exit code {code}"

    def _send_loop(self) -> None:
        name_os_thread(f"{self.owner.name}-tx")
        while True:
            item = self.outbox.get()
            if item is None:
                break
            try:
                self.conn.send_bytes(item)
            except OSError:  # the child is gone: the receiver reports it
                break

    def _recv_loop(self) -> None:
        name_os_thread(f"{self.owner.name}-rx")
        try:
            while True:
                jid, ok, value, duration_s = pickle.loads(self.conn.recv_bytes())
                self.owner._done(jid, ok, value, duration_s)
        except (EOFError, OSError, pickle.UnpicklingError):
            pass
        self._dead = True
        self.proc.join(1.0)
        self.owner._fail_pending(f"the worker's process ended ({self.exit_reason()})", self)

    def stop(self, timeout_s: float) -> None:
        self._dead = True
        self.outbox.put(None)  # the sender ends ...
        self._sender.join(timeout_s)
        with contextlib.suppress(OSError):  # ... and the child is told to end
            self.conn.send_bytes(_message(0, None))
        self.proc.join(timeout_s)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join(1.0)
        self.conn.close()


def _message(jid: int, item: Any) -> bytes:
    """What goes down the pipe: the job's id (0: none) in 8 bytes, then the item's pickle."""
    return jid.to_bytes(8, "little") + pickle.dumps(item, protocol=pickle.HIGHEST_PROTOCOL)


def _warm_up() -> float:
    """In the child: load the compiled kernels (the parent warmed them up and stamped the
    cache before asking) and forbid further compilation, as in the parent."""
    from . import jit

    return jit.warm_up()


def _serve(conn, name: str, nice: int, cpus: set[int] | None) -> None:
    """The child: run each job sent, in order, and send back ``(id, ok, value, seconds)``."""
    name_os_thread(name)
    if nice:
        with contextlib.suppress(OSError):
            os.nice(nice)
    if cpus:
        with contextlib.suppress(OSError):
            os.sched_setaffinity(0, cpus)
    shared: dict[int, Any] = {}
    try:
        while True:
            blob = conn.recv_bytes()
            jid, item = int.from_bytes(blob[:8], "little"), pickle.loads(blob[8:])
            if item is None:
                break
            if item[0] == "share":
                shared[item[1]] = item[2]
                continue
            _, fn, args = item
            args = tuple(shared[a.key] if isinstance(a, Shared) else a for a in args)
            t0 = time.perf_counter()
            try:
                value, ok = fn(*args), True
            except Exception as e:  # handed to the task that takes the result
                e.add_note(f"in the worker's process:\n{traceback.format_exc()}")
                value, ok = e, False
            reply = (jid, ok, value, time.perf_counter() - t0)
            try:
                blob = pickle.dumps(reply, protocol=pickle.HIGHEST_PROTOCOL)
            except Exception as e:  # a result or error that does not pickle: say so
                blob = pickle.dumps((jid, False, TypeError(f"job result: {e!r}"), reply[3]))
            conn.send_bytes(blob)
    except (EOFError, OSError):  # the daemon is gone
        pass
    finally:
        os._exit(0)  # no interpreter teardown: nothing else of the daemon lives here
