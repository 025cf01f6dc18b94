"""Real time: the plant steps on the monotonic clock at its physics rate (1 kHz), whatever the
host does; host bytes are handled as they arrive, at the current simulated time.

Between steps the loop sleeps in ``select`` (serving the links) until each step's start; it
does not spin (the simulator shares the machine with the stack: a spin would take its core
time). For a punctual wake-up the process's timer slack is set to ``TIMER_SLACK_NS`` (Linux's
default, 50 µs, would add that much to every sleep). ``SPIN_S`` > 0 spins that long before
each step instead (sharper starts, at that CPU cost per step).

It measures itself: the lateness of each step's start against its schedule (mean, 99th
percentile, max), overruns (a step started more than one period late; the loop then catches
up without sleeping) and resyncs (more than ``RESYNC_S`` behind: the schedule restarts from
now, and that simulated time is lost to the wall clock); the work of a step (the plant, the
emulators and the writes: mean, 99th percentile) and the process's CPU per simulated second.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import time

from .session import Session

SPIN_S = 0.0
RESYNC_S = 0.1
TIMER_SLACK_NS = 1000
_BIN_US = 10  # lateness histogram resolution
_N_BINS = 2000  # up to 20 ms; later goes in the last bin
_PR_SET_TIMERSLACK = 29


def set_timer_slack(ns: int) -> bool:
    """``prctl(PR_SET_TIMERSLACK, ns)`` for this process (Linux); False where unavailable."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(ns), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


class _Histogram:
    """Mean, max and percentiles of durations at ``_BIN_US`` resolution, in O(1) per sample."""

    def __init__(self) -> None:
        self.n = 0
        self.sum_s = 0.0
        self.max_s = 0.0
        self._bins = [0] * _N_BINS

    def record(self, x_s: float) -> None:
        self.n += 1
        self.sum_s += x_s
        if x_s > self.max_s:
            self.max_s = x_s
        self._bins[min(_N_BINS - 1, max(0, int(x_s * 1e6) // _BIN_US))] += 1

    @property
    def mean_s(self) -> float:
        return self.sum_s / self.n if self.n else 0.0

    def percentile_s(self, q: float) -> float:
        if not self.n:
            return 0.0
        target = q * self.n
        acc = 0
        for i, c in enumerate(self._bins):
            acc += c
            if acc >= target:
                return (i + 1) * _BIN_US * 1e-6
        return self.max_s


class LatenessStats(_Histogram):
    def __init__(self, period_s: float) -> None:
        super().__init__()
        self.period_s = period_s
        self.overruns = 0
        self.resyncs = 0

    def record(self, late_s: float) -> None:
        super().record(late_s)
        if late_s > self.period_s:
            self.overruns += 1

    def summary(self) -> str:
        return (
            f"lateness mean {self.mean_s * 1e6:.0f} us, p99 {self.percentile_s(0.99) * 1e6:.0f} "
            f"us, max {self.max_s * 1e6:.0f} us; overruns {self.overruns} of {self.n} steps, "
            f"resyncs {self.resyncs}"
        )


class RealtimeLoop:
    mode = "realtime"

    def __init__(self, session: Session) -> None:
        self.s = session
        self.stats = LatenessStats(session.plant.dt_s)
        self.work = _Histogram()  # wall time of a step's work (plant, emulators, writes)
        self._cpu0: float | None = None
        self._cpu_s = 0.0
        self._sim0_s = 0.0

    def run(self) -> None:
        s = self.s
        dt = s.plant.dt_s
        set_timer_slack(TIMER_SLACK_NS)
        clock = time.monotonic
        next_t = clock()
        self._cpu0 = time.process_time()
        self._sim0_s = s.plant.t_s
        while s.stop_reason is None:
            now = clock()
            if now < next_t - SPIN_S:
                if self._serve(next_t - SPIN_S - now):
                    continue  # host bytes served: look at the clock again
                now = clock()
                if now < next_t - SPIN_S:
                    continue  # (woken early, e.g. by a signal)
            else:  # late (catching up): still serve what the host sent, without waiting
                self._serve(0.0)
            while SPIN_S and clock() < next_t:
                pass
            now = clock()
            self.stats.record(now - next_t)
            if s.stop_reason is not None:
                break
            s.step()
            self.work.record(clock() - now)
            if s.duration_reached():
                s.stop_reason = "duration reached"
            next_t += dt
            if clock() - next_t > RESYNC_S:
                self.stats.resyncs += 1
                next_t = clock()
        self._cpu_s = time.process_time() - self._cpu0

    def _serve(self, timeout: float) -> bool:
        """Wait up to ``timeout`` for host bytes and serve them; True if any link was ready."""
        s = self.s
        ready = s.select(timeout)
        if s.stop_reason is not None or not ready:
            return bool(ready)
        s.serve_others(ready)
        if s.tk3.opened and s.tk3.fileno() in ready:
            data = s.read_tk3()
            if data:
                s.feed_tk3(data)
        return True

    def summary(self) -> str:
        sim_s = self.s.plant.t_s - self._sim0_s
        cpu = f"{self._cpu_s / sim_s:.3f}" if sim_s > 0 else "-"
        w = self.work
        return (
            f"{self.stats.summary()}; step work mean {w.mean_s * 1e6:.0f} us, "
            f"p99 {w.percentile_s(0.99) * 1e6:.0f} us; cpu {cpu} s per simulated s"
        )
