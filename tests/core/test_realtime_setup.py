"""What the daemon asks of the host for its loop thread, and what it reports it got."""

from __future__ import annotations

import os
import sys
import threading
from dataclasses import replace

from flightstack.config.stack import load_stack
from flightstack.daemon.realtime import apply_realtime

ROOT = __import__("pathlib").Path(__file__).resolve().parents[2]


def _in_a_thread(fn):
    """Run ``fn`` in a fresh thread (policies and CPUs apply to the calling thread only)."""
    out = {}

    def run():
        out["value"] = fn()
        out["policy"] = os.sched_getscheduler(0)
        out["cpus"] = os.sched_getaffinity(0)

    t = threading.Thread(target=run)
    t.start()
    t.join()
    return out


def test_lockstep_asks_only_for_the_switch_interval():
    ex = load_stack(ROOT / "config/stack.yaml").executive
    before = sys.getswitchinterval()
    try:
        out = _in_a_thread(lambda: apply_realtime(ex, wall_clock=False))
        r = out["value"]
        assert abs(sys.getswitchinterval() - ex.switch_interval_us * 1e-6) < 2e-6  # in µs
        assert r.denied == [] and r.got == [f"GIL switch {ex.switch_interval_us:g} us"]
        assert out["policy"] == os.SCHED_OTHER
    finally:
        sys.setswitchinterval(before)


def test_the_wall_clock_gets_what_the_host_allows_and_says_so():
    ex = replace(
        load_stack(ROOT / "config/stack.yaml").executive,
        sched_policy="fifo",
        sched_priority=10,
        cpu=0,
        lock_memory=False,
    )
    before = sys.getswitchinterval()
    cpus = os.sched_getaffinity(0)
    try:
        out = _in_a_thread(lambda: apply_realtime(ex, wall_clock=True))
    finally:
        sys.setswitchinterval(before)
        os.sched_setaffinity(0, cpus)  # the set-up moved this thread off cpu 0
    r = out["value"]
    if "SCHED_FIFO 10" in r.got:  # a host that allows it (root, or RLIMIT_RTPRIO >= 10)
        assert out["policy"] == os.SCHED_FIFO
    else:
        assert any(d.startswith("SCHED_FIFO 10") for d in r.denied)
        assert out["policy"] == os.SCHED_OTHER
    assert ("cpu 0" in r.got and out["cpus"] == {0}) or any("cpu 0" in d for d in r.denied)
    assert "real time: " in r.line() and (not r.denied or "denied: " in r.line())
    # only that thread: this one keeps its policy
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


def test_the_loop_gets_its_cpu_and_every_other_thread_leaves_it():
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        import pytest

        pytest.skip("one CPU: nothing to keep apart")
    loop_cpu = cpus[-1]
    ex = replace(
        load_stack(ROOT / "config/stack.yaml").executive,
        sched_policy="other",
        cpu=loop_cpu,
        lock_memory=False,
    )
    stop = threading.Event()
    seen = {}

    def other():  # a thread made before the set-up, as Zenoh's and the drivers' are
        stop.wait(5.0)
        seen["cpus"] = os.sched_getaffinity(0)

    t = threading.Thread(target=other)
    t.start()
    before = sys.getswitchinterval()
    try:
        out = _in_a_thread(lambda: apply_realtime(ex, wall_clock=True))
    finally:
        sys.setswitchinterval(before)
        stop.set()
        t.join()
        os.sched_setaffinity(0, set(cpus))  # this thread was moved too: give it back
    r = out["value"]
    assert out["cpus"] == {loop_cpu}
    assert seen["cpus"] == set(cpus) - {loop_cpu}
    assert any("other thread(s) off it" in g for g in r.got)
