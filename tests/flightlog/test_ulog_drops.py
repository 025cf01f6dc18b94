"""A stalled disk never blocks the loop: the bounded queue refuses data, drops are counted and
marked in the file, and the file stays readable, subscriptions included."""

from __future__ import annotations

import os
import threading
import time

from pyulog import ULog
from ulog_helpers import build_run

from flightstack.flightlog.writer import UlogFileWriter


def test_a_full_queue_refuses_without_blocking(tmp_path):
    fd = os.open(tmp_path / "w.bin", os.O_WRONLY | os.O_CREAT)
    gate = threading.Event()

    def stalled(fd, chunks):
        gate.wait(10)
        return os.writev(fd, chunks)

    w = UlogFileWriter(fd, 65536, 0.05, 1 << 20, False, writev=stalled)
    w.start()
    accepted = refused = 0
    worst = 0.0
    for _ in range(200):
        t0 = time.perf_counter()
        ok = w.submit(bytes(1000))
        worst = max(worst, time.perf_counter() - t0)
        accepted += ok
        refused += not ok
    time.sleep(0.1)  # the writer has taken a batch and is stuck writing it
    assert 60 <= accepted <= 140 and refused == 200 - accepted
    assert worst < 0.005, f"submit took {worst * 1e3:.1f} ms"
    assert w.stats.chunks_dropped == refused and w.stats.bytes_dropped == 1000 * refused
    gate.set()
    assert w.close(5.0)
    assert os.path.getsize(tmp_path / "w.bin") >= 1000 * accepted


def test_a_stalled_writer_drops_data_but_keeps_the_log_readable(tmp_path):
    ex, logger, _ = build_run(tmp_path, queue_bytes=65536, write_bytes=65536, flush_period_s=0.05)
    rec = logger.recorder
    gate = threading.Event()
    real = rec.writer._writev
    calls = []

    def stall_after_the_first_write(fd, chunks):
        calls.append(len(chunks))
        if len(calls) > 1:
            gate.wait(20)
        return real(fd, chunks)

    rec.writer._writev = stall_after_the_first_write
    ex.start()
    t0 = time.perf_counter()
    ex.run(max_ticks=1500)  # ~1 MB of records: far more than the 64 KiB queue
    elapsed = time.perf_counter() - t0
    gate.set()
    time.sleep(0.3)  # the disk is back: the writer empties the queue
    for _ in range(50):  # then real time (the simulated clock runs ~50x faster otherwise)
        ex.run(max_ticks=10)
        ex._stop = False
        time.sleep(0.01)
    ex.shutdown()

    run = next(r for r in ex.task_runs() if r.task.name == "logger")
    assert run.max_us < 20000 and elapsed < 5.0, "the logger never waited for the disk"
    s = rec.stats
    assert s.messages_dropped > 1000
    log = ULog(str(rec.path))
    assert not log.file_corruption, "subscriptions survived the drops"
    assert log.dropouts and all(d.duration > 0 for d in log.dropouts)
    assert log.msg_info_dict["logger_messages_dropped"] == s.messages_dropped
    imu = log.get_dataset("imu").data
    assert len(imu["seq"]) + s.messages_dropped >= 2000 - 200  # imu is most of what dropped
    assert list(imu["seq"][-400:]) == list(range(1600, 2000)), "recorded again after the stall"
