"""A log cut by SIGKILL is readable up to its last flush."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pyulog import ULog

CHILD = Path(__file__).with_name("sigkill_child.py")
FLUSH_S = 0.2  # flush_period_s of the child


def test_a_killed_logger_leaves_a_readable_log_up_to_its_last_flush(tmp_path):
    child = subprocess.Popen(
        [sys.executable, str(CHILD), str(tmp_path)], stdout=subprocess.PIPE, text=True
    )
    try:
        path = Path(child.stdout.readline().strip())
        time.sleep(1.5)
        t_kill = time.perf_counter()  # CLOCK_MONOTONIC: the child's clock too
        child.send_signal(signal.SIGKILL)
        child.wait(10)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == -signal.SIGKILL
    log = ULog(str(path))  # no exception: header, definitions and whole records
    imu = log.get_dataset("imu").data
    seq = list(imu["seq"])
    assert seq == list(range(len(seq))), "every sample up to the cut, none corrupted"
    lag = t_kill - imu["t_pub_s"][-1]
    assert 0 < lag < FLUSH_S + 0.35, f"last logged sample {lag:.2f} s before the kill"
    assert len(seq) > 800
    assert "logger_finished" not in log.msg_info_dict
    assert log.get_dataset("health_executive") is not None
    with pytest.raises((IndexError, KeyError, ValueError)):
        log.get_dataset("wrench")
