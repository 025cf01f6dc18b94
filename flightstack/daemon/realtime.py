"""What the host gives the loop's thread on the wall clock: a CPU of its own, a real-time
scheduling policy, locked memory, a short GIL switch interval; and a one-line report of what it
got.

Each request is tried where the config asks for it and the host allows it; a refusal is not
an error (a developer's machine without privileges still flies SITL), it is reported, so the
operator sees at start-up whether the loop runs as configured. Policy and CPU apply to the
calling thread only (Linux schedules threads): the executive's; the driver and worker
threads, the bus's and the logger's stay ordinary, so that they never starve the loop.

A CPU of its own: with ``cpu`` set, the loop's thread is pinned to it and every other thread of
the process (Zenoh's, the drivers', the worker's) is pinned to the remaining CPUs, so that none
of them waits on a runqueue behind a SCHED_FIFO loop that holds that CPU. Threads made later
inherit the affinity of the thread that makes them (Zenoh's runtime and the drivers' threads
are made before, at set-up). :func:`cpus_besides` gives the same set to a process started
beside the daemon (the SITL simulator).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys
import threading
from dataclasses import dataclass, field

_MCL_CURRENT, _MCL_FUTURE = 1, 2
_POLICIES = {"other": "SCHED_OTHER", "fifo": "SCHED_FIFO", "rr": "SCHED_RR"}


@dataclass
class RealtimeReport:
    """What was asked and what was got."""

    got: list[str] = field(default_factory=list)
    denied: list[str] = field(default_factory=list)

    def line(self) -> str:
        text = "real time: " + (", ".join(self.got) or "nothing asked")
        if self.denied:
            text += "; denied: " + ", ".join(self.denied)
        return text

    def as_dict(self) -> dict:
        return {"got": list(self.got), "denied": list(self.denied)}


def apply_realtime(ex_cfg, wall_clock: bool) -> RealtimeReport:
    """Apply ``executive.*`` (switch interval always; CPU, policy, memory lock on the wall
    clock only: in lockstep they change nothing but the machine's other users' share)."""
    r = RealtimeReport()
    sys.setswitchinterval(ex_cfg.switch_interval_us * 1e-6)
    r.got.append(f"GIL switch {ex_cfg.switch_interval_us:g} us")
    if not wall_clock:
        return r
    if ex_cfg.cpu >= 0:
        others = cpus_besides(ex_cfg.cpu)  # (before the caller's own set shrinks to one)
        try:
            os.sched_setaffinity(0, {ex_cfg.cpu})
            r.got.append(f"cpu {ex_cfg.cpu}")
        except OSError as e:
            r.denied.append(f"cpu {ex_cfg.cpu} ({e.strerror})")
        else:
            moved = _move_other_threads(others) if others != {ex_cfg.cpu} else 0
            if moved:
                r.got.append(f"{moved} other thread(s) off it")
    policy = _POLICIES[ex_cfg.sched_policy]
    if ex_cfg.sched_policy != "other":
        try:
            os.sched_setscheduler(0, getattr(os, policy), os.sched_param(ex_cfg.sched_priority))
            r.got.append(f"{policy} {ex_cfg.sched_priority}")
        except OSError as e:
            r.denied.append(f"{policy} {ex_cfg.sched_priority} ({e.strerror})")
            r.got.append("SCHED_OTHER")
    else:
        r.got.append("SCHED_OTHER")
    if ex_cfg.lock_memory:
        err = _mlockall()
        if err:
            r.denied.append(f"memory lock ({err})")
        else:
            r.got.append("memory locked")
    return r


def cpus_besides(cpu: int) -> set[int]:
    """The CPUs this process may use other than ``cpu`` (all of them if none is left)."""
    allowed = os.sched_getaffinity(0) | {cpu}
    return (allowed - {cpu}) or allowed


def _move_other_threads(cpus: set[int]) -> int:
    """Pin every thread of this process but the caller to ``cpus``; how many were moved."""
    me = threading.get_native_id()
    moved = 0
    for tid in os.listdir("/proc/self/task"):
        if int(tid) == me:
            continue
        try:
            os.sched_setaffinity(int(tid), cpus)
            moved += 1
        except OSError:  # a thread that ended meanwhile
            pass
    return moved


def _mlockall() -> str:
    """mlockall(MCL_CURRENT | MCL_FUTURE); '' on success, else the reason."""
    name = ctypes.util.find_library("c")
    if name is None:
        return "no C library"
    libc = ctypes.CDLL(name, use_errno=True)
    if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
        return os.strerror(ctypes.get_errno())
    return ""
