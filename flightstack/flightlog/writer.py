"""The log file writer: a background thread fed by a bounded queue of byte chunks.

Why the chunks arrive already encoded. CPython threads share one interpreter lock: a writer
thread that ran Python code (encoding messages) would hold it while the executive wakes up for
a tick, and the 1 kHz loop would wait for it, up to the 5 ms switch interval. So the logger
task encodes on the executive's thread (measured, inside its own time budget) and this thread
only moves bytes: it takes the queued chunks, hands them to ``os.writev`` (which releases the
lock while the kernel copies) and optionally ``fsync``. :meth:`submit` never blocks: when the
queue holds ``queue_bytes`` it refuses the chunk, and the caller counts what was dropped.

Data reach the kernel every ``flush_period_s`` (or sooner when ``write_bytes`` are waiting),
each flush ending with a ULog sync record. A process killed with SIGKILL therefore leaves a
file that is complete up to its last flush (the page cache survives the process); with
``fsync`` (the default) each flush is on the disk before the next begins, so a power cut
loses at most the last ``flush_period_s`` plus one flush's ``fsync`` (figures:
``docs/operations.md``). The duration of every flush's ``fsync`` is kept (:class:`FlushTimes`)
and written into the log at close (``logger_fsync_p50_us``...).

**A write error** (disk full, I/O error, a file-size limit) is final: the error is kept in
:attr:`WriterStats.error`, everything submitted after it is refused and counted, and the file
is cut back (``ftruncate``) to the end of the last flush that was written whole, so that it
stays readable to that flush and never ends in half a record. The logger task reports it
(``health`` FAILED, an event for the ground station); the mission acts on it
(``mission.failsafe.log_failure``). ``fail_after_bytes`` injects such an error (ENOSPC once
the file would grow past that size, the partial write included), for tests.
"""

from __future__ import annotations

import errno
import math
import os
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..core.os_thread import name_os_thread
from . import ulog

_IOV_MAX = 512  # buffers per writev call (Linux allows 1024)
_FLUSH_TIMES = 4096  # flushes whose fsync duration is kept (34 min at 0.5 s)


class LogFileError(OSError):
    """The log file cannot be created or written."""


@dataclass
class WriterStats:
    bytes_submitted: int = 0
    bytes_written: int = 0
    chunks_dropped: int = 0
    bytes_dropped: int = 0
    flushes: int = 0
    write_s: float = 0.0  # wall time in writev/fsync (the writer thread's cost)
    queue_peak_bytes: int = 0
    error: str = ""  # the first write error ("" while writing works); final
    error_errno: int = 0
    good_bytes: int = 0  # file size at the end of the last whole flush
    free_bytes: int = -1  # free space of the file system after the last flush (-1: unknown)


class FlushTimes:
    """Duration of each flush's ``fsync`` (s) in a preallocated ring, and its percentiles."""

    def __init__(self, size: int = _FLUSH_TIMES):
        self._s = [0.0] * size
        self.n = 0

    def add(self, dt_s: float) -> None:
        self._s[self.n % len(self._s)] = dt_s
        self.n += 1

    def percentile(self, q: float) -> float:
        """The ``q`` (0..1) quantile of the kept durations, s (nearest rank; 0 when none)."""
        kept = sorted(self._s[: min(self.n, len(self._s))])
        if not kept:
            return 0.0
        return kept[min(len(kept) - 1, max(0, math.ceil(q * len(kept)) - 1))]


def create_log_file(directory: str | Path, prefix: str, stamp: str) -> tuple[Path, int]:
    """Create ``<directory>/<prefix><stamp>.ulg`` (``_1``, ``_2``... if taken); return path, fd."""
    d = Path(directory)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise LogFileError(e.errno, f"cannot create the log folder {d}: {e.strerror}") from e
    for n in range(1000):
        p = d / f"{prefix}{stamp}{'' if n == 0 else f'_{n}'}.ulg"
        try:
            fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o640)
        except FileExistsError:
            continue
        except OSError as e:
            raise LogFileError(e.errno, f"cannot create the log file {p}: {e.strerror}") from e
        return p, fd
    raise LogFileError(0, f"cannot create a log file in {d}: 1000 names taken")


class UlogFileWriter:
    """Writes byte chunks to an open file descriptor from a background thread."""

    def __init__(
        self,
        fd: int,
        queue_bytes: int,
        flush_period_s: float,
        write_bytes: int,
        fsync: bool,
        writev: Callable[[int, list[bytes]], int] = os.writev,
        fail_after_bytes: int = 0,
    ):
        """``fail_after_bytes`` > 0: a test hook, writes fail with ENOSPC past that size."""
        self._fd = fd
        self.queue_bytes = queue_bytes
        self.flush_period_s = flush_period_s
        self.write_bytes = write_bytes
        self.fsync = fsync
        self._writev = writev if fail_after_bytes <= 0 else _FullAfter(writev, fail_after_bytes)
        self.fsync_times = FlushTimes()
        self._chunks: deque[bytes] = deque()
        self._queued = 0
        self._cond = threading.Condition()
        self._stop = False
        self._thread: threading.Thread | None = None
        self.stats = WriterStats()

    # ---- executive side ---------------------------------------------------------------------

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="ulog-writer", daemon=True)
        self._thread.start()

    def submit(self, chunk: bytes, force: bool = False) -> bool:
        """Queue a chunk; False (chunk dropped, counted) when the queue is full or failed.

        ``force`` ignores the bound: for the last records written at close, once.
        """
        n = len(chunk)
        with self._cond:
            full = self._queued + n > self.queue_bytes and not force
            if self._stop or self.stats.error or full:
                self.stats.chunks_dropped += 1
                self.stats.bytes_dropped += n
                return False
            self._chunks.append(chunk)
            self._queued += n
            self.stats.bytes_submitted += n
            if self._queued > self.stats.queue_peak_bytes:
                self.stats.queue_peak_bytes = self._queued
            if self._queued >= self.write_bytes:
                self._cond.notify()  # otherwise the thread wakes on its flush period
        return True

    @property
    def queued_bytes(self) -> int:
        return self._queued

    def close(self, timeout_s: float = 5.0) -> bool:
        """Write what is queued, close the file; False if the thread did not finish in time."""
        with self._cond:
            self._stop = True
            self._cond.notify()
        done = True
        if self._thread is not None:
            self._thread.join(timeout_s)
            done = not self._thread.is_alive()
        else:
            self._drain_and_write()
        if done:
            os.close(self._fd)
        return done

    # ---- writer thread ----------------------------------------------------------------------

    def _run(self) -> None:
        name_os_thread("ulog-writer")
        next_flush = time.monotonic() + self.flush_period_s
        while True:
            with self._cond:
                while not self._stop and self._queued < self.write_bytes:
                    left = next_flush - time.monotonic()
                    if left <= 0.0:
                        break
                    self._cond.wait(left)
                stop = self._stop
            self._drain_and_write()
            next_flush = time.monotonic() + self.flush_period_s
            if stop:
                return

    def _drain_and_write(self) -> None:
        with self._cond:
            chunks = list(self._chunks)
            self._chunks.clear()
            self._queued = 0
        if self.stats.error:
            return
        chunks.append(ulog.sync())
        self._write_all(chunks)
        self.stats.flushes += 1

    def _write_all(self, chunks: list[bytes]) -> None:
        t0 = time.perf_counter()
        st = self.stats
        try:
            for i in range(0, len(chunks), _IOV_MAX):
                part = chunks[i : i + _IOV_MAX]
                total = sum(len(c) for c in part)
                n = self._writev(self._fd, part)
                if n != total:  # short write (full disk, signal): finish it byte-exact
                    rest = b"".join(part)[n:]
                    while rest:
                        rest = rest[self._writev(self._fd, [rest]) :]
                st.bytes_written += total
            if self.fsync:
                t1 = time.perf_counter()
                os.fsync(self._fd)
                self.fsync_times.add(time.perf_counter() - t1)
            st.good_bytes = st.bytes_written
        except OSError as e:
            self._fail(e)
        else:
            st.free_bytes = _free_bytes(self._fd)
        st.write_s += time.perf_counter() - t0

    def _fail(self, e: OSError) -> None:
        """Keep the first error; cut the file back to its last whole flush."""
        st = self.stats
        st.error_errno = e.errno or 0
        st.error = f"{e.strerror or e}"
        try:  # (a full disk still truncates: it frees blocks)
            os.ftruncate(self._fd, st.good_bytes)
            if self.fsync:
                os.fsync(self._fd)
        except OSError:
            pass  # the reader then stops at the first bad record: nothing more to do


def _free_bytes(fd: int) -> int:
    try:
        v = os.fstatvfs(fd)
    except OSError:
        return -1
    return v.f_bavail * v.f_frsize


class _FullAfter:
    """A ``writev`` on a file that cannot grow past ``limit`` bytes: it writes what fits (a
    short count), then raises ENOSPC, as a full disk does (the test hook of the writer)."""

    def __init__(self, writev: Callable[[int, list[bytes]], int], limit: int):
        self._writev = writev
        self.limit = limit
        self.size = 0

    def __call__(self, fd: int, parts: list[bytes]) -> int:
        room = self.limit - self.size
        if room <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        total = sum(len(p) for p in parts)
        if total > room:
            parts = [b"".join(parts)[:room]]
        n = self._writev(fd, parts)
        self.size += n
        return n
