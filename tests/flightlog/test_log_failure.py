"""A flight log that cannot be written: the error is kept, the file is cut back to its last
whole flush (readable, no half record), the logger reports FAILED at once with an event; a
nearly full disk is flagged; every flush's fsync is timed and its figures are in the log.

Write failures are real ones: ``/dev/full`` (ENOSPC from the kernel) and RLIMIT_FSIZE on a
child process (EFBIG after a short write, the path a full disk takes); the writer's own hook
(``logging.fail_after_bytes``) is checked against them.
"""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pyulog import ULog
from ulog_helpers import build_run

from flightstack.core.msgs import ComponentHealth
from flightstack.flightlog import ulog
from flightstack.flightlog.writer import FlushTimes, UlogFileWriter
from flightstack.tasks.logger import LOW_SPACE, WRITE_ERROR

CHILD = Path(__file__).with_name("fsize_child.py")


def wait_for(cond, timeout_s: float = 5.0) -> None:
    end = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.005)


def test_a_full_device_is_an_error_kept_and_later_chunks_refused():
    fd = os.open("/dev/full", os.O_WRONLY)
    w = UlogFileWriter(fd, 1 << 20, 0.05, 4096, fsync=False)
    w.start()
    assert w.submit(ulog.file_header(0))
    wait_for(lambda: w.stats.error)
    assert w.stats.error_errno == errno.ENOSPC and "No space left" in w.stats.error
    assert w.stats.good_bytes == 0
    assert not w.submit(b"x" * 100)  # refused and counted, never queued
    assert w.stats.chunks_dropped == 1 and w.stats.bytes_dropped == 100
    assert w.close()


def test_the_hook_fails_as_the_kernel_does_and_the_file_ends_at_its_last_flush(tmp_path):
    ex, logger, _ = build_run(tmp_path, flush_period_s=0.05, fail_after_bytes=300_000)
    ex.start()
    w = logger.recorder.writer
    sizes = []
    for _ in range(400):
        ex.run(max_ticks=25)
        # wait for the writer's next flush (its period is on the wall clock, the ticks are
        # not): a fixed sleep made the number of flushes before the limit the machine's speed
        before = w.stats.good_bytes
        t_end = time.monotonic() + 1.0
        while w.stats.good_bytes == before and not w.stats.error and time.monotonic() < t_end:
            time.sleep(0.005)
        sizes.append(w.stats.good_bytes)
        if w.stats.error:
            break
    assert w.stats.error_errno == errno.ENOSPC
    good = w.stats.good_bytes
    assert 0 < good <= 300_000 and len(set(sizes)) > 3  # several whole flushes before
    ex.run(max_ticks=20)
    ex.shutdown()
    path = logger.recorder.path
    assert path.stat().st_size == good  # the half-written flush was cut off
    log = ULog(str(path))
    assert not log.file_corruption
    seq = list(log.get_dataset("imu").data["seq"])
    assert seq == list(range(len(seq))) and len(seq) > 100
    assert "logger_finished" not in log.msg_info_dict  # written after the error: lost


def test_a_file_size_limit_fails_the_log_like_a_full_disk(tmp_path):
    limit = 400_000
    out = subprocess.run(
        [sys.executable, str(CHILD), str(tmp_path), str(limit)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert r["errno"] == errno.EFBIG and r["error"] == "File too large"
    assert 0 < r["good_bytes"] <= limit and r["size"] == r["good_bytes"]
    # the logger said so at once: FAILED with the error flag, and an event for the GCS
    assert r["failed_flags"] and all(f & WRITE_ERROR for f in r["failed_flags"])
    assert r["failed_text"][0] == "File too large"
    assert r["events"] == ["flight log write failed: File too large"]
    log = ULog(r["path"])
    assert not log.file_corruption
    assert len(log.get_dataset("imu").data["seq"]) > 100


def test_fsync_is_timed_at_every_flush_and_reported_in_the_log(tmp_path):
    ex, logger, _ = build_run(tmp_path, flush_period_s=0.05, fsync=True)
    ex.start()
    for _ in range(30):
        ex.run(max_ticks=100)
        time.sleep(0.01)
    ex.shutdown()
    w = logger.recorder.writer
    assert w.fsync_times.n == w.stats.flushes >= 5
    p50, p99 = w.fsync_times.percentile(0.5), w.fsync_times.percentile(0.99)
    assert 0.0 < p50 <= p99 < 1.0
    info = ULog(str(logger.recorder.path)).msg_info_dict
    assert 0.0 < info["logger_fsync_p50_us"] <= info["logger_fsync_p99_us"]
    assert info["logger_flushes"] >= 5


def test_flush_time_percentiles_by_nearest_rank():
    t = FlushTimes(size=8)
    assert t.percentile(0.5) == 0.0
    for x in (5, 1, 4, 2, 3):
        t.add(x)
    assert (t.percentile(0.5), t.percentile(0.99), t.percentile(1.0)) == (3, 5, 5)
    for x in (10,) * 8:  # the ring keeps the last 8
        t.add(x)
    assert t.n == 13 and t.percentile(0.0) == 10


@pytest.mark.parametrize("min_free", [0.0, 1e18])
def test_a_nearly_full_disk_is_flagged(tmp_path, min_free):
    ex, logger, _ = build_run(tmp_path, flush_period_s=0.05)
    logger.min_free_bytes = min_free
    health = ex.bus.queue("health", 1024, ComponentHealth)
    ex.start()
    for _ in range(15):  # 1.5 s: a report after a flush
        ex.run(max_ticks=100)
        time.sleep(0.01)
    ex.shutdown()
    last = [h for h in health.drain() if h.component == "logger"][-1]
    assert logger.recorder.writer.stats.free_bytes > 0
    if min_free:
        assert last.level == ComponentHealth.DEGRADED and last.flags & LOW_SPACE
        assert "MB free <" in last.text
    else:
        assert last.level == ComponentHealth.OK and not last.flags & LOW_SPACE
