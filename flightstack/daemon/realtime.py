"""What the host gives the loop's thread on the wall clock: a CPU, a real-time scheduling
policy, locked memory, a short GIL switch interval; and a one-line report of what it got.

Each request is tried where the config asks for it and the host allows it; a refusal is not
an error (a developer's machine without privileges still flies SITL), it is reported, so the
operator sees at start-up whether the loop runs as configured. Policy and CPU apply to the
calling thread only (Linux schedules threads): the executive's; the driver and worker
threads, the bus's and the logger's stay ordinary, so that they never starve the loop.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys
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
        try:
            os.sched_setaffinity(0, {ex_cfg.cpu})
            r.got.append(f"cpu {ex_cfg.cpu}")
        except OSError as e:
            r.denied.append(f"cpu {ex_cfg.cpu} ({e.strerror})")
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


def _mlockall() -> str:
    """mlockall(MCL_CURRENT | MCL_FUTURE); '' on success, else the reason."""
    name = ctypes.util.find_library("c")
    if name is None:
        return "no C library"
    libc = ctypes.CDLL(name, use_errno=True)
    if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
        return os.strerror(ctypes.get_errno())
    return ""
