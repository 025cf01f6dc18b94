"""The overrun failsafe on the wall clock: real-time SITL (daemon and simulator on the wall
clock), the machine loaded on purpose by CPU hogs beside them.

A short burst of load (0.5 s) costs the loop some periods and the mission goes on; a sustained
one (hogs on the loop's own CPU, four to one, for 6 s, in the scan, in contact; the daemon's
threads at nice 5 meanwhile, as a host that gives the loop no priority: the loop keeps a CPU to
itself and a sleeping, short-running thread is served first by Linux's EEVDF scheduler, so
ordinary hogs alone no longer make it fall behind) makes the executive miss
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

# (phase, s into it, s, the daemon's nice meanwhile)
BURST = ("contact", 1.0, 0.5, 0)  # the push: a burst of ordinary load to ride through
SUSTAINED = ("scan", 6.0, 6.0, 5)  # in contact, longer than overrun_sustained_s (2 s)
HOGS = 4  # busy processes on the loop's CPU


class Hogs(threading.Thread):
    """Starts ``HOGS`` busy processes at each (phase, delay, duration) of ``bursts``."""

    def __init__(self, run_dir: Path, bursts: list[tuple[str, float, float, int]]):
        super().__init__(daemon=True)
        self.run_dir, self.bursts = run_dir, bursts
        self.stop = threading.Event()
        self.started_in: list[str] = []
        self.cpus: set[int] | None = None
        self.cfg_path = ""

    def _watch(self) -> MissionWatch | None:
        cfg = self.run_dir / "stack.yaml"
        while not cfg.exists():
            if self.stop.wait(0.1):
                return None
        time.sleep(0.2)  # written whole before the daemon starts; let the write finish
        st = yaml.safe_load(cfg.read_text())
        self.cfg_path = str(cfg)
        cpu = int(st["executive"].get("cpu", -1))
        self.cpus = {cpu} if cpu >= 0 else None
        return MissionWatch(st["bus"]["listen"][0], st["vehicle"]["namespace"], out=io.StringIO())

    def _renice_daemon(self, nice: int) -> None:
        """Every thread of the daemon flying ``stack.yaml`` of this run at ``nice``."""
        for pid in filter(str.isdigit, os.listdir("/proc")):
            try:
                cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
                if b"run" not in cmd or self.cfg_path.encode() not in cmd:
                    continue
                for tid in os.listdir(f"/proc/{pid}/task"):
                    os.setpriority(os.PRIO_PROCESS, int(tid), nice)
            except OSError:  # a process or thread that ended meanwhile
                continue

    def run(self) -> None:
        watch = self._watch()
        if watch is None:
            return
        try:
            for phase, delay, duration, nice in self.bursts:
                while watch.status is None or watch.status.phase != phase:
                    if self.stop.wait(0.05):
                        return
                if self.stop.wait(delay):
                    return
                self.started_in.append(watch.status.phase)
                self._renice_daemon(nice)
                pin = f"import os; os.sched_setaffinity(0, {self.cpus})\n" if self.cpus else ""
                procs = [
                    subprocess.Popen([sys.executable, "-c", pin + "while True: pass"])
                    for _ in range(HOGS)
                ]
                self.stop.wait(duration)
                for p in procs:
                    p.kill()
                    p.wait()
                self._renice_daemon(0)  # (lowering niceness back needs privileges: may fail)
        finally:
            watch.close()


@pytest.mark.xfail(
    reason="known problem (docs/flight.md 'Known problems'): with the loop on a CPU of its own "
    "ordinary hogs no longer make it miss 20 % of its periods; a load that does (hogs on its "
    "CPU, the daemon at nice 5) stalls single ticks for tens of ms first: the state goes stale, "
    "the controller's inertial fallback over-currents a motor 50 ms later and the board cuts "
    "it, before the overrun failsafe's 2 s; measured 2026-12-24, left to the faults issue",
    strict=False,
)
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
