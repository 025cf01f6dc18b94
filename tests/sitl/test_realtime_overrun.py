"""The overrun failsafe on the wall clock: real-time SITL (daemon and simulator on the wall
clock), the machine loaded on purpose by CPU hogs beside them.

A short burst of load (0.5 s) costs the loop some periods and the mission goes on; a sustained
one (the hogs outnumber the cores for 6 s, in the scan, in contact) makes the executive miss
more than ``mission.failsafe.overrun_ratio_max`` of its periods for longer than
``overrun_sustained_s``: the mission retreats from the pipe and lands, clear of it. The daemon
runs with the ordinary scheduling policy here (a host that grants no real-time priority):
with SCHED_FIFO an ordinary hog could not take the loop's core.

The hogs are timed by the mission's phases, heard on the daemon's bus (its endpoint is in the
run's stack.yaml, written before the daemon starts)."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml
from mission_harness import fly
from test_failsafes import assert_safe_landing, phase_at

from flightstack.sitl_progress import MissionWatch

pytestmark = pytest.mark.slow

BURST = ("contact", 1.0, 0.5)  # (phase, s into it, s): the push, a burst to ride through
SUSTAINED = ("scan", 6.0, 6.0)  # in contact, longer than overrun_sustained_s (2 s)
HOGS = 2 * (os.cpu_count() or 2)  # runnable processes beyond the cores: the loop gets ~1/3


class Hogs(threading.Thread):
    """Starts ``HOGS`` busy processes at each (phase, delay, duration) of ``bursts``."""

    def __init__(self, run_dir: Path, bursts: list[tuple[str, float, float]]):
        super().__init__(daemon=True)
        self.run_dir, self.bursts = run_dir, bursts
        self.stop = threading.Event()
        self.started_in: list[str] = []

    def _watch(self) -> MissionWatch | None:
        cfg = self.run_dir / "stack.yaml"
        while not cfg.exists():
            if self.stop.wait(0.1):
                return None
        time.sleep(0.2)  # written whole before the daemon starts; let the write finish
        st = yaml.safe_load(cfg.read_text())
        return MissionWatch(st["bus"]["listen"][0], st["vehicle"]["namespace"], out=io.StringIO())

    def run(self) -> None:
        watch = self._watch()
        if watch is None:
            return
        try:
            for phase, delay, duration in self.bursts:
                while watch.status is None or watch.status.phase != phase:
                    if self.stop.wait(0.05):
                        return
                if self.stop.wait(delay):
                    return
                self.started_in.append(watch.status.phase)
                procs = [
                    subprocess.Popen([sys.executable, "-c", "while True: pass"])
                    for _ in range(HOGS)
                ]
                self.stop.wait(duration)
                for p in procs:
                    p.kill()
                    p.wait()
        finally:
            watch.close()


def test_sustained_load_trips_the_overrun_failsafe_and_a_burst_does_not(tmp_path):
    hogs = Hogs(tmp_path / "run", [BURST, SUSTAINED])
    hogs.start()
    try:
        f = fly(
            tmp_path,
            stack={"executive": {"sched_policy": "other", "lock_memory": False}},
            duration_s=120.0,
            realtime=True,
        )
    finally:
        hogs.stop.set()
        hogs.join(5)
    assert hogs.started_in == ["contact", "scan"], "the hogs did not run in their phases"
    t_failsafe = f.event_time("failsafe: executive overruns")
    # the burst in the push did not trip it: the scan was reached, the failsafe came in it
    assert phase_at(f, t_failsafe - 0.05) == "scan"
    assert any("contact -> scan" in e for _, _, e in f.events)
    assert_safe_landing(f, "executive overruns", t_failsafe)
    rt = f.metrics["realtime"]["groups"]["1000hz"]
    assert rt["slips"] > 0 and rt["late_max_us"] > 1000.0  # the load was felt
