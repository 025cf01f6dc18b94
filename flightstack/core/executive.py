"""The executive: a cooperative fixed-rate scheduler over a table of tasks.

Each task declares a name, a rate dividing the base rate, an order, a phase, a time budget and
its topics (inputs, outputs, requests); at start-up the wiring is checked (every input has a
publisher or is external, a task touches only its declared topics). On each base tick the due
tasks run to completion, in order; per task the executive measures execution time, lateness,
overruns and slips, and publishes them on ``health/executive``, ``health/task/*``,
``health/group/*`` and ``health/topic/*``. Garbage is collected only between ticks. How it
schedules and reports: docs/executive.md.
"""

from __future__ import annotations

import gc
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from .bus import Bus, Latest, Publisher, Queue
from .clock import Clock, WallClock
from .msgs import (
    Event,
    ExecutiveStats,
    Message,
    RateGroupStats,
    TaskStats,
    TopicCounters,
    topic_class,
)
from .validate import param

_RING = 1024  # samples kept per task for percentiles


class WiringError(Exception):
    """The tasks do not fit together: a rate, a missing publisher, an undeclared topic."""


@dataclass(frozen=True)
class TaskTiming:
    """Scheduling of one task, from ``config/stack.yaml`` (``tasks.<name>``)."""

    rate_hz: float = param("Hz", 0, 10000, "run rate; must divide the base rate", lo_open=True)
    budget_us: float = param(
        "us", 0, 1e6, "execution time above which a run is an overrun", lo_open=True
    )
    order: int = param("-", 0, 1000, "position in the tick: lower runs first")
    phase: int = param(
        "ticks", 0, 10000, "runs at ticks k with k % divider == phase (< divider)", default=0
    )


class Task:
    """Base of every task. Subclasses set ``inputs`` and ``outputs`` and implement ``step``.

    ``setup`` receives a bus view that only allows the declared topics; ``step(t_s)`` runs at
    the declared rate with the tick's time on the stack's clock.
    """

    name: str = ""
    inputs: tuple[str, ...] = ()
    # read when someone sends them (commands, parameters, hand-offs); no publisher required
    requests: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    # Lockstep: seconds this step spent blocked on the simulator (set by the task in ``step``);
    # reported apart (``wait_us``): a run's cost on a simulated clock is its CPU time.
    wait_s: float = 0.0
    # Lockstep: CPU seconds this step spent in driver work that on the wall clock runs in the
    # driver's own process (the arm's bus cycle, through the SDK); reported apart
    # (``driver_us``) and not counted as the task's cost.
    driver_s: float = 0.0

    def __init__(self, timing: TaskTiming, name: str | None = None):
        self.timing = timing
        if name is not None:
            self.name = name
        if not self.name:
            raise ValueError(f"{type(self).__name__} has no name")

    def setup(self, bus: TaskBus) -> None:
        """Create publishers and subscribers."""

    def step(self, t_s: float) -> None:
        raise NotImplementedError

    def shutdown(self) -> None:
        """Called once when the executive stops (drivers close their devices here)."""


class TaskBus:
    """The bus as one task sees it: only its declared inputs and outputs."""

    def __init__(self, bus: Bus, task: Task):
        self._bus = bus
        self._task = task

    def _check(self, topic: str, declared: Sequence[str], what: str) -> None:
        if topic not in declared:
            raise WiringError(
                f"task '{self._task.name}' {what} '{topic}', which it does not declare "
                f"(declared: {list(declared)})"
            )

    def publisher(self, topic: str, cls: type[Message] | None = None) -> Publisher:
        self._check(topic, self._task.outputs, "publishes")
        return self._bus.publisher(topic, cls)

    def latest(self, topic: str, cls: type[Message] | None = None) -> Latest:
        self._check(topic, self._task.inputs + self._task.requests, "reads")
        return self._bus.latest(topic, cls)

    def queue(self, topic: str, depth: int = 16, cls: type[Message] | None = None) -> Queue:
        self._check(topic, self._task.inputs + self._task.requests, "reads")
        return self._bus.queue(topic, depth, cls)


class Histogram:
    """Counts of durations since start, for percentiles over a whole run at O(1) per sample:
    5 µs bins below 2 ms, 100 µs bins to 102 ms, one bin above; the maximum exactly."""

    __slots__ = ("counts", "max_us", "n")
    _FINE_US, _FINE_N, _COARSE_US, _COARSE_N = 5.0, 400, 100.0, 1000

    def __init__(self) -> None:
        self.counts = [0] * (self._FINE_N + self._COARSE_N + 1)
        self.max_us = 0.0
        self.n = 0

    def add(self, us: float) -> None:
        if us < 2000.0:
            i = int(us * 0.2) if us > 0.0 else 0
        else:
            i = self._FINE_N + int((us - 2000.0) * 0.01)
            if i > self._FINE_N + self._COARSE_N:
                i = self._FINE_N + self._COARSE_N
        self.counts[i] += 1
        self.n += 1
        if us > self.max_us:
            self.max_us = us

    def percentile(self, q: float) -> float:
        """The upper edge of the bin holding the q-th percentile (µs); 0 with no sample."""
        if self.n == 0:
            return 0.0
        want = q / 100.0 * self.n
        acc = 0
        for i, c in enumerate(self.counts):
            acc += c
            if acc >= want and c:
                if i < self._FINE_N:
                    edge = (i + 1) * self._FINE_US
                else:
                    edge = 2000.0 + (i - self._FINE_N + 1) * self._COARSE_US
                return min(edge, self.max_us)
        return self.max_us


class _TaskRun:
    """A scheduled task and its statistics (preallocated rings, no allocation per run)."""

    def __init__(self, task: Task, divider: int):
        self.task = task
        self.divider = divider
        self.phase = task.timing.phase
        self.exec_us = np.zeros(_RING)
        self.late_us = np.zeros(_RING)
        self.hist = Histogram()
        self.n = 0  # runs since start
        self.overruns = 0
        self.slips = 0
        self.errors = 0
        self.wait_us = 0.0
        self.driver_us = 0.0
        self.min_us = float("inf")
        self.max_us = 0.0
        self.sum_us = 0.0
        self.n_window = 0  # runs since the last report
        self.budget_us = task.timing.budget_us
        self.owed = False  # due in a skipped period: runs in the next tick that runs

    def record(self, exec_us: float, late_us: float) -> None:
        i = self.n % _RING
        self.exec_us[i] = exec_us
        self.late_us[i] = late_us
        self.hist.add(exec_us)
        self.n += 1
        self.n_window += 1
        self.sum_us += exec_us
        if exec_us < self.min_us:
            self.min_us = exec_us
        if exec_us > self.max_us:
            self.max_us = exec_us
        if exec_us > self.budget_us:
            self.overruns += 1

    def report(self, t_s: float) -> TaskStats:
        filled = min(self.n, _RING)
        ex, la = self.exec_us[:filled], self.late_us[:filled]
        msg = TaskStats(
            t_s,
            t_s,
            name=self.task.name,
            rate_hz=self.task.timing.rate_hz,
            budget_us=self.budget_us,
            exec_min_us=self.min_us if self.n_window else 0.0,
            exec_mean_us=self.sum_us / self.n_window if self.n_window else 0.0,
            exec_max_us=self.max_us,
            exec_p99_us=float(np.percentile(ex, 99)) if filled else 0.0,
            lateness_p99_us=float(np.percentile(la, 99)) if filled else 0.0,
            runs=self.n,
            overruns=self.overruns,
            slips=self.slips,
            exec_p99_run_us=self.hist.percentile(99.0),
            exec_max_run_us=self.hist.max_us,
            wait_us=self.wait_us,
            driver_us=self.driver_us,
        )
        self.min_us, self.max_us, self.sum_us, self.n_window = float("inf"), 0.0, 0.0, 0
        return msg


class _RateGroup:
    """The tasks of one rate: periods due, missed, and the lateness of their ticks."""

    def __init__(self, rate_hz: float, runs: list[_TaskRun]):
        self.rate_hz = rate_hz
        self.runs = runs
        self.periods = 0
        self.slips = 0
        self.late = Histogram()
        self.key = f"{rate_hz:g}hz"

    def report(self, t_s: float) -> RateGroupStats:
        return RateGroupStats(
            t_s,
            t_s,
            rate_hz=self.rate_hz,
            periods=self.periods,
            slips=self.slips,
            late_p50_us=self.late.percentile(50.0),
            late_p99_us=self.late.percentile(99.0),
            late_max_us=self.late.max_us,
            tasks=",".join(r.task.name for r in self.runs)[:96],
        )


class Executive:
    """Runs tasks at fixed rates on a base tick, on a wall or simulated clock."""

    def __init__(
        self,
        bus: Bus,
        clock: Clock,
        tasks: Iterable[Task],
        base_hz: float = 1000.0,
        report_period_s: float = 1.0,
        external_inputs: Iterable[str] = (),
        gc_min_slack_us: float = 300.0,
    ):
        self.bus = bus
        self.clock = clock
        self.base_hz = base_hz
        self.period_s = 1.0 / base_hz
        self.tasks = sorted(tasks, key=lambda t: (t.timing.order, t.name))
        self.external_inputs = tuple(external_inputs)
        self.report_ticks = max(1, round(report_period_s * base_hz))
        self.k = 0
        self._stop = False
        self._runs: list[_TaskRun] = []
        self._schedule: list[list[_TaskRun]] = []
        self._started = False
        self.tick_late_us = np.zeros(_RING)
        self.ticks = 0
        self.ticks_skipped = 0  # base periods missed (wall clock: fell behind whole ticks)
        self.busy_s = 0.0
        self._window_t0 = 0.0
        self._window_busy = 0.0
        self._groups: list[_RateGroup] = []
        self._groups_at: list[list[_RateGroup]] = []
        self.gc_min_slack_s = gc_min_slack_us * 1e-6
        self.gc_runs = 0
        self.gc_max_us = 0.0
        self._gc_was_enabled = False
        self._clock_started = False
        self._report_cycle = -1  # report period (k // report_ticks) being reported
        self._report_i = 0  # next report of that period
        self.stall_max_s = 0.0  # the longest stall since start (wall clock)
        self._window_stall_s = 0.0  # ... since the last executive report

    # ---- wiring -----------------------------------------------------------------------------

    def check_wiring(self) -> None:
        problems = []
        names = [t.name for t in self.tasks]
        for n in set(names):
            if names.count(n) > 1:
                problems.append(f"two tasks are named '{n}'")
        published = {o for t in self.tasks for o in t.outputs}
        for t in self.tasks:
            ratio = self.base_hz / t.timing.rate_hz
            if t.timing.rate_hz <= 0 or abs(ratio - round(ratio)) > 1e-9:
                problems.append(
                    f"task '{t.name}': rate {t.timing.rate_hz:g} Hz does not divide the base "
                    f"rate {self.base_hz:g} Hz"
                )
            elif t.timing.phase >= round(ratio):
                problems.append(
                    f"task '{t.name}': phase {t.timing.phase} is not below its divider "
                    f"{round(ratio)} (base {self.base_hz:g} Hz / {t.timing.rate_hz:g} Hz)"
                )
            for i in t.inputs:
                if i not in published and i not in self.external_inputs:
                    problems.append(f"task '{t.name}' reads '{i}', which no task publishes")
            for topic in (*t.requests, *t.outputs):
                try:
                    topic_class(topic)
                except KeyError:
                    problems.append(f"task '{t.name}': no message is defined for '{topic}'")
        if problems:
            raise WiringError("; ".join(problems))

    def start(self) -> None:
        """Check the wiring, set the tasks up, build the schedule. Idempotent."""
        if self._started:
            return
        self.check_wiring()
        for t in self.tasks:
            t.setup(TaskBus(self.bus, t))
            missing = [o for o in t.outputs if not self.bus.has_publisher(o)]
            if missing:
                raise WiringError(f"task '{t.name}' declares outputs it never publishes: {missing}")
        self.bus.bridge_remote_inputs(self.external_inputs)
        self._runs = [_TaskRun(t, round(self.base_hz / t.timing.rate_hz)) for t in self.tasks]
        hyper = int(np.lcm.reduce([r.divider for r in self._runs])) if self._runs else 1
        self._schedule = [[r for r in self._runs if k % r.divider == r.phase] for k in range(hyper)]
        rates = sorted({r.task.timing.rate_hz for r in self._runs}, reverse=True)
        self._groups = [
            _RateGroup(hz, [r for r in self._runs if r.task.timing.rate_hz == hz]) for hz in rates
        ]
        self._groups_at = [
            [g for g in self._groups if any(r in slot for r in g.runs)] for slot in self._schedule
        ]
        self._pub_groups = {
            g.key: self.bus.publisher(f"health/group/{g.key}") for g in self._groups
        }
        self._pub_exec = self.bus.publisher("health/executive")
        self._pub_stats = {
            r.task.name: self.bus.publisher(f"health/task/{r.task.name}") for r in self._runs
        }
        self._pub_event = self.bus.publisher("events")
        # Every topic's counter publisher now: declaring one on Zenoh costs milliseconds
        # (3-25 ms measured with a remote session attached), never to be paid in a tick.
        self._pub_topics: dict[str, Publisher] = {
            t: self.bus.publisher(f"health/topic/{t}")
            for t in self.bus.topics()
            if not t.startswith("health/")
        }
        self._topics_to_report: list[str] = []
        # Everything made at start-up (modules, models, plans) is never scanned again, and no
        # automatic collection may start inside a tick: the executive collects in idle time.
        gc.collect()
        gc.freeze()
        self._gc_was_enabled = gc.isenabled()
        gc.disable()
        self._started = True
        self._clock_started = False

    # ---- running ----------------------------------------------------------------------------

    def tick(self) -> None:
        """Wait for the next tick and run the tasks due at it."""
        if not self._clock_started:
            # Tick 0 is now, not when the tasks were set up: what the daemon does between
            # (the host's real-time set-up, locking memory: up to a second) is no slip.
            self.clock.start(self.period_s)
            self._window_t0 = time.perf_counter()
            self._clock_started = True
        k = self.k
        t_tick = self.clock.wait_for_tick(k)
        wall = isinstance(self.clock, WallClock)
        t_start = time.perf_counter()
        if wall:
            late_s = t_start - t_tick
            if late_s > self._window_stall_s:
                self._window_stall_s = late_s
                if late_s > self.stall_max_s:
                    self.stall_max_s = late_s
            if late_s >= self.period_s:
                # Fell behind by whole periods: skip them (counted as slips), never burst; a
                # task due in them runs once in this tick (else a slow task whose slot a
                # periodic load always covers would never run: the mission, in a test).
                skipped = int(late_s / self.period_s)
                self.ticks_skipped += skipped
                for j in range(k, k + skipped):
                    for r in self._schedule[j % len(self._schedule)]:
                        r.slips += 1
                        r.owed = True
                k += skipped
                t_tick = self.clock.tick_time(k)  # type: ignore[attr-defined]
                self.k = k
        late_us = (t_start - t_tick) * 1e6 if wall else 0.0
        self.tick_late_us[self.ticks % _RING] = late_us
        slot = k % len(self._schedule)
        for g in self._groups_at[slot]:
            g.late.add(late_us)
        due = self._schedule[slot]
        if wall and late_s >= self.period_s:
            due = self._catch_up(due)
        # A run's cost: on the wall clock its wall time (what holds the loop); on a simulated
        # clock the CPU time of this thread (what the task costs: neither its waits for the
        # simulator, declared as ``wait_s``, nor the time other processes held the core count,
        # so that an overrun is a budget exceeded, not a loaded machine).
        cost = time.perf_counter if wall else time.thread_time
        for r in due:
            task = r.task
            task.wait_s = task.driver_s = 0.0
            t0 = time.perf_counter()
            c0 = cost()
            try:
                task.step(t_tick)
            except Exception as e:  # a task fault must not stop the others
                r.errors += 1
                if r.errors == 1 or r.errors % 1000 == 0:
                    self._event(t_tick, task.name, f"{type(e).__name__}: {e}")
                    traceback.print_exc()
            exec_s = cost() - c0
            if not wall:
                r.wait_us += task.wait_s * 1e6
                if task.driver_s > 0.0:
                    exec_s = max(0.0, exec_s - task.driver_s)
                    r.driver_us += task.driver_s * 1e6
            r.record(exec_s * 1e6, (t0 - t_tick) * 1e6 if wall else (t0 - t_start) * 1e6)
        self._report(k, t_tick)
        busy = time.perf_counter() - t_start
        self.busy_s += busy
        self._window_busy += busy
        self._collect_garbage(k, wall)
        self.ticks += 1
        self.k = k + 1

    def _catch_up(self, due: list[_TaskRun]) -> list[_TaskRun]:
        """The tasks to run in the tick after skipped periods: those due now and, once each,
        those due in the periods skipped (in the tasks' order); a late run is not a slip."""
        out = []
        for r in self._runs:
            if r in due:
                out.append(r)
            elif r.owed:
                r.slips -= 1
                out.append(r)
            r.owed = False
        return out

    def _collect_garbage(self, k: int, wall: bool) -> None:
        """Collect the young generation when it is due and, on the wall clock, when the time
        left before the next tick allows (~50-300 µs); the older generations less often (a
        frozen heap leaves them only what was made since start)."""
        young = gc.get_count()[0]
        if young < 700:
            return
        if (
            wall
            and young < 20000  # else collect anyway: memory must not grow without bound
            and self.clock.tick_time(k + 1) - time.perf_counter() < self.gc_min_slack_s  # type: ignore[attr-defined]
        ):
            return
        self.gc_runs += 1
        generation = 2 if self.gc_runs % 100 == 0 else 1 if self.gc_runs % 10 == 0 else 0
        t0 = time.perf_counter()
        gc.collect(generation)
        us = (time.perf_counter() - t0) * 1e6
        if us > self.gc_max_us:
            self.gc_max_us = us

    def run(self, max_ticks: int | None = None, until: Callable[[], bool] | None = None) -> None:
        """Tick until :meth:`stop`, ``max_ticks`` ticks, or ``until()`` is true."""
        self.start()
        n = 0
        while not self._stop and (max_ticks is None or n < max_ticks):
            self.tick()
            n += 1
            if until is not None and until():
                break

    def stop(self) -> None:
        self._stop = True

    def shutdown(self) -> None:
        """Shut the tasks down in reverse order, those that record or forward what the others
        say (``shutdown_last = True``: the logger, the ground-station link) after all the
        others: what the others publish while they stop, and the executive's closing event,
        are then in the log and reach the ground station."""
        gc.unfreeze()
        if self._gc_was_enabled:
            gc.enable()
        tasks = list(reversed(self.tasks))
        last = [t for t in tasks if getattr(t, "shutdown_last", False)]
        first = [t for t in tasks if t not in last]

        def event(severity: int, source: str, text: str) -> None:
            if self._started:  # the publisher exists once started
                t = self.clock.now()
                e = Event(t, t, severity=severity, source=source, text=text[:96])
                self._pub_event.publish(e)

        failed = 0
        for group in (first, last):
            for task in group:
                try:
                    task.shutdown()
                except Exception as e:
                    failed += 1
                    traceback.print_exc()
                    event(Event.ERROR, task.name, f"shutdown: {type(e).__name__}: {e}")
            if group is first:
                text = f"{len(first)} task(s) stopped" + (f", {failed} failed" if failed else "")
                event(Event.ERROR if failed else Event.INFO, "executive", text)

    # ---- statistics -------------------------------------------------------------------------

    def _event(self, t_s: float, source: str, text: str) -> None:
        self._pub_event.publish(Event(t_s, t_s, severity=Event.ERROR, source=source, text=text))

    def _report(self, k: int, t_s: float) -> None:
        """The next report of this report period: the executive's first, then each task's,
        each rate group's and each topic's (one per tick, so that none costs a tick much)."""
        cycle = k // self.report_ticks
        if cycle != self._report_cycle:
            self._report_cycle, self._report_i = cycle, 0
        i = self._report_i
        self._report_i += 1
        if i == 0:  # stamped with the period's first tick, whether it ran late or not
            t_due = t_s
            if isinstance(self.clock, WallClock):
                t_due = self.clock.tick_time(cycle * self.report_ticks)
            self._report_executive(t_s, t_due)
            return
        i -= 1
        if i < len(self._runs):
            r = self._runs[i]
            self._pub_stats[r.task.name].publish(r.report(t_s))
            return
        i -= len(self._runs)
        if i < len(self._groups):
            self._report_group(self._groups[i], t_s)
            return
        i -= len(self._groups)
        if i < len(self._topics_to_report):
            self._report_topic(self._topics_to_report[i], t_s)

    def _report_executive(self, t_s: float, t_period_s: float) -> None:
        now = time.perf_counter()
        span = now - self._window_t0
        filled = min(self.ticks, _RING)
        self._pub_exec.publish(
            ExecutiveStats(
                t_s,
                t_period_s,
                base_hz=self.base_hz,
                load=self._window_busy / span if span > 0 else 0.0,
                ticks=self.ticks,
                overruns=sum(r.overruns for r in self._runs),
                slips=self.ticks_skipped,
                tick_lateness_p99_us=float(np.percentile(self.tick_late_us[:filled], 99))
                if filled
                else 0.0,
                n_tasks=len(self._runs),
                clock=self.clock.kind,
                gc_runs=self.gc_runs,
                gc_max_us=self.gc_max_us,
                stall_max_us=self._window_stall_s * 1e6,
            )
        )
        self._window_t0, self._window_busy, self._window_stall_s = now, 0.0, 0.0
        # the topics to report this period, one per tick after the tasks and groups
        self._topics_to_report = [t for t in self.bus.topics() if not t.startswith("health/")]

    def _report_group(self, g: _RateGroup, t_s: float) -> None:
        g.periods = max(r.n + r.slips for r in g.runs)
        g.slips = max(r.slips for r in g.runs)
        self._pub_groups[g.key].publish(g.report(t_s))

    def realtime_figures(self) -> dict:
        """The run's real-time figures so far (what ``health/group`` and ``health/task``
        carry since start), as a plain dict."""
        groups = {}
        for g in self._groups:
            periods = max(r.n + r.slips for r in g.runs)
            slips = max(r.slips for r in g.runs)
            groups[g.key] = {
                "rate_hz": g.rate_hz,
                "periods": periods,
                "slips": slips,
                "slip_ratio": slips / periods if periods else 0.0,
                "late_p50_us": g.late.percentile(50.0),
                "late_p99_us": g.late.percentile(99.0),
                "late_max_us": g.late.max_us,
            }
        tasks = {
            r.task.name: {
                "budget_us": r.budget_us,
                "exec_p99_us": r.hist.percentile(99.0),
                "exec_max_us": r.hist.max_us,
                "overruns": r.overruns,
                "runs": r.n,
                "driver_us": r.driver_us,
            }
            for r in self._runs
        }
        return {
            "clock": self.clock.kind,
            "groups": groups,
            "tasks": tasks,
            "stall_max_us": self.stall_max_s * 1e6,
        }

    def _report_topic(self, topic: str, t_s: float) -> None:
        st = self.bus.topic_stats(topic)
        pub = self._pub_topics.get(st.topic)
        if pub is None:
            pub = self._pub_topics[st.topic] = self.bus.publisher(f"health/topic/{st.topic}")
        pub.publish(
            TopicCounters(
                t_s,
                t_s,
                topic=st.topic,
                published=st.published,
                received=st.received,
                dropped=st.dropped,
                rate_hz=st.rate_hz,
                remote_in=st.remote_in,
                remote_out=st.remote_out,
            )
        )

    def task_runs(self) -> list[_TaskRun]:
        return list(self._runs)
