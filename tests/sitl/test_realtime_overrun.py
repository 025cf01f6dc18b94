"""The overrun failsafe on the wall clock: real-time SITL (daemon and simulator on the wall
clock), the daemon's loop loaded on purpose until it cannot hold its rates.

The daemon runs as shipped: its loop on a CPU of its own at SCHED_FIFO. No ordinary process
can take that CPU from it, the machine's other users' neither (with the loop at SCHED_OTHER,
their lockstep runs alone made it miss 20-28 % of its periods here, before any hog), so the
load is the one such a loop cannot outrun: a busy process of a higher real-time priority on
the loop's CPU, with a duty cycle (an interrupt thread or a driver gone wrong). It never runs
for longer than it was started for, whatever happens to the test. (The simulator and the
daemon's other threads share the other CPU with the machine's other users: a simulator late
by 50 ms or more leaves a hole in the IMU stream, which is the estimator's failsafe, not
this one.)

Two loads, each one first as a burst of 0.5 s in the push (the mission must go on), then
sustained for 6 s in the scan, in contact (longer than ``overrun_sustained_s``, 2 s):

- ``missed``: 6 ms of every 10 ms taken, the loop misses over half its periods (above
  ``mission.failsafe.overrun_ratio_max``, 0.2) in stalls of ~6 ms;
- ``stalls``: 30 ms of every 500 ms taken, ~6 % of the periods missed (below the ratio), in
  stalls above ``overrun_stall_max_s`` (20 ms).

Either way the sustained load must raise "executive overruns" while it lasts, and the mission
retreat from the pipe and land clear of it (propellers >= 5 cm from the pipe, touchdown at
1 m/s or less, no motor cut by its board). The hogs are timed by the mission's phases, heard
on the daemon's bus (its endpoint is in the run's stack.yaml, written before the daemon
starts).
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from mission_harness import fly
from test_failsafes import MIN_CLEARANCE_M, SPEED_MIN_HZ, phase_at

from othex_ground.sitl_progress import MissionWatch

pytestmark = pytest.mark.slow

# name: (busy s, period s) of the hog on the loop's CPU
LOADS = {"missed": (0.006, 0.010), "stalls": (0.030, 0.500)}
BURST = ("contact", 1.0, 0.5)  # (phase, s into it, s): the push, a burst to ride through
SUSTAINED = ("scan", 6.0, 6.0)  # in contact, longer than overrun_sustained_s (2 s)
TOUCHDOWN_MAX_M_S = 1.0

# The hog: pinned, real-time, busy `busy` s of every `period` s, for `duration` s at most.
HOG = """
import os, sys, time
cpu, prio, busy, period, duration = sys.argv[1:]
os.sched_setaffinity(0, {int(cpu)})
os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(prio)))
busy, period = float(busy), float(period)
t = time.monotonic()
end = t + float(duration)
while t < end:
    while time.monotonic() < t + busy:
        pass
    t += period
    time.sleep(max(0.0, t - time.monotonic()))
"""


def _fifo_allowed() -> bool:
    probe = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))"
    return subprocess.run([sys.executable, "-c", probe], capture_output=True).returncode == 0


class Hogs(threading.Thread):
    """Runs the hog at each (phase, delay, duration) of ``bursts``."""

    def __init__(self, run_dir: Path, load: tuple[float, float], bursts: list[tuple]):
        super().__init__(daemon=True)
        self.run_dir, self.load, self.bursts = run_dir, load, bursts
        self.stop = threading.Event()
        self.started: list[tuple[str, float]] = []  # (phase, time on the stack's clock)
        self.error = ""

    def _watch(self) -> tuple[MissionWatch, int, int] | None:
        cfg = self.run_dir / "stack.yaml"
        while not cfg.exists():
            if self.stop.wait(0.1):
                return None
        time.sleep(0.2)  # written whole before the daemon starts; let the write finish
        st = yaml.safe_load(cfg.read_text())
        cpu, prio = int(st["executive"]["cpu"]), int(st["executive"]["sched_priority"])
        watch = MissionWatch(st["bus"]["listen"][0], st["vehicle"]["namespace"], out=io.StringIO())
        return watch, cpu, min(99, prio + 10)

    def run(self) -> None:
        got = self._watch()
        if got is None:
            return
        watch, cpu, prio = got
        busy, period = self.load
        try:
            for phase, delay, duration in self.bursts:
                while watch.status is None or watch.status.phase != phase:
                    if self.stop.wait(0.05):
                        return
                if self.stop.wait(delay):
                    return
                args = [str(cpu), str(prio), str(busy), str(period), str(duration)]
                hog = subprocess.Popen([sys.executable, "-c", HOG, *args], stderr=subprocess.PIPE)
                # the stack's clock is the monotonic one (perf_counter, as the daemon's)
                self.started.append((watch.status.phase, time.perf_counter()))
                if self.stop.wait(duration + 1.0) or hog.poll() is None:
                    hog.kill()
                if hog.wait() != 0 and not self.stop.is_set():
                    self.error = hog.stderr.read().decode(errors="replace")[-500:]
                    return
        finally:
            watch.close()


def assert_landed_clear(f, reason: str, t_failsafe: float) -> None:
    """test_failsafes.assert_safe_landing, with the probe's departure judged by its last
    contact: on the wall clock the retreat starts once the worker has made it (a second or
    more under this load), and until then the scan's contact flickers at the surface."""
    assert f.metrics["outcome"] == f"aborted: {reason}", f.metrics
    tr = f.truth
    assert tr["clearance_m"].min() > MIN_CLEARANCE_M, "a propeller came close to the pipe"
    after = f.truth_after(t_failsafe)
    touching = np.flatnonzero(after["contact_force_n"] > 0.0)
    t_last = after["t_pub_s"][touching[-1]] if touching.size else t_failsafe
    assert t_last - t_failsafe < 5.0, "the probe did not leave the surface for good"
    assert after["feet_on_ground"][-1] >= 3
    w_end = np.stack([after[f"w_hz_{i}"][-1] for i in range(1, 7)])
    assert np.abs(w_end).max() < SPEED_MIN_HZ
    assert after["p_W_R_z"][-1] < tr["p_W_R_z"][0] + 0.05


def touchdown_speed_m_s(f, t_after: float) -> float:
    """Sink rate of the body when its feet first touch the ground after ``t_after``."""
    tr = f.truth_after(t_after)
    on = np.flatnonzero(tr["feet_on_ground"] > 0)
    assert on.size, "never landed"
    t_on = tr["t_pub_s"][on[0]]
    near = (tr["t_pub_s"] >= t_on - 0.1) & (tr["t_pub_s"] <= t_on + 0.05)
    return float(-np.min(tr["v_W_R_z"][near]))


NO_FIFO = "the host grants no SCHED_FIFO: the loop is not real-time, nor can the load be made"
ONE_CPU = "one CPU: the loop has none of its own to load"


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason=ONE_CPU)
@pytest.mark.skipif(not _fifo_allowed(), reason=NO_FIFO)
@pytest.mark.parametrize(
    "load",
    [
        # a wall-clock flight lasts its 60 s in any hour: the stall detector's on demand
        pytest.param(k, marks=pytest.mark.extended) if k == "stalls" else k
        for k in sorted(LOADS)
    ],
)
def test_sustained_load_trips_the_overrun_failsafe_and_a_burst_does_not(tmp_path, load):
    hogs = Hogs(tmp_path / "run", LOADS[load], [BURST, SUSTAINED])
    hogs.start()
    try:
        f = fly(tmp_path, stack={"executive": {"lock_memory": False}}, duration_s=120.0,
                realtime=True)  # fmt: skip
    finally:
        hogs.stop.set()
        hogs.join(5)
    (tmp_path / "hogs.json").write_text(json.dumps(hogs.started))  # for a look afterwards
    assert not hogs.error, f"the hog failed: {hogs.error}"
    assert [p for p, _ in hogs.started] == ["contact", "scan"], "the hogs did not run"
    (rt_line,) = [x for x in (tmp_path / "run/flightstack.log").read_text().splitlines()
                  if "real time:" in x]  # fmt: skip
    assert "SCHED_FIFO" in rt_line.split("denied")[0], rt_line  # the loop got its priority
    t_failsafe = f.event_time("failsafe: executive overruns")
    # the burst in the push did not trip it: the scan was reached, the failsafe came in it,
    # while the sustained load lasted, not before its hold
    assert phase_at(f, t_failsafe - 0.05) == "scan"
    assert any("contact -> scan" in e for _, _, e in f.events)
    t_load = hogs.started[1][1]
    assert 2.0 <= t_failsafe - t_load <= SUSTAINED[2], t_failsafe - t_load
    assert_landed_clear(f, "executive overruns", t_failsafe)
    assert not [e for _, _, e in f.events if "motor emergency" in e or "motor lost" in e]
    assert touchdown_speed_m_s(f, t_failsafe) <= TOUCHDOWN_MAX_M_S
    rt = f.metrics["realtime"]
    busy_us = LOADS[load][0] * 1e6
    assert rt["groups"]["1000hz"]["slips"] > 0 and rt["stall_max_us"] > 0.8 * busy_us
