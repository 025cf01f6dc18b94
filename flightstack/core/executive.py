"""The executive: a cooperative fixed-rate scheduler, in the manner of a flight stack's task
table.

Every task declares a name, a rate that divides the base rate, an order, a time budget and its
input and output topics. On each base tick the tasks due at that tick run to completion, in
order; nothing preempts them, so a task that overruns delays the ones after it, and the
executive measures exactly that: per task, execution time (min/mean/max/p99), start lateness,
overruns (runs over budget) and slips (periods missed), and the load of the whole. Statistics
are published on ``health/task/<name>`` (one task per tick, round-robin, so that reporting
never costs one tick much) and ``health/executive``, followed by the bus's per-topic
counters on ``health/topic/<topic>``.

At start-up the wiring is checked: rates divide the base tick, every topic a task reads has a
publisher (another task, or an input declared external), and a task creates publishers and
subscribers only for the topics it declared — so the declared interface is the real one.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from .bus import Bus, Latest, Publisher, Queue
from .clock import Clock, WallClock
from .msgs import Event, ExecutiveStats, Message, TaskStats, TopicCounters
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


class Task:
    """Base of every task. Subclasses set ``inputs`` and ``outputs`` and implement ``step``.

    ``setup`` receives a bus view that only allows the declared topics; ``step(t_s)`` runs at
    the declared rate with the tick's time on the stack's clock.
    """

    name: str = ""
    inputs: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()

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
        self._check(topic, self._task.inputs, "reads")
        return self._bus.latest(topic, cls)

    def queue(self, topic: str, depth: int = 16, cls: type[Message] | None = None) -> Queue:
        self._check(topic, self._task.inputs, "reads")
        return self._bus.queue(topic, depth, cls)


class _TaskRun:
    """A scheduled task and its statistics (preallocated rings, no allocation per run)."""

    def __init__(self, task: Task, divider: int):
        self.task = task
        self.divider = divider
        self.exec_us = np.zeros(_RING)
        self.late_us = np.zeros(_RING)
        self.n = 0  # runs since start
        self.overruns = 0
        self.slips = 0
        self.errors = 0
        self.min_us = float("inf")
        self.max_us = 0.0
        self.sum_us = 0.0
        self.n_window = 0  # runs since the last report
        self.budget_us = task.timing.budget_us

    def record(self, exec_us: float, late_us: float) -> None:
        i = self.n % _RING
        self.exec_us[i] = exec_us
        self.late_us[i] = late_us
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
        )
        self.min_us, self.max_us, self.sum_us, self.n_window = float("inf"), 0.0, 0.0, 0
        return msg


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
        self.busy_s = 0.0
        self._window_t0 = 0.0
        self._window_busy = 0.0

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
            for i in t.inputs:
                if i not in published and i not in self.external_inputs:
                    problems.append(f"task '{t.name}' reads '{i}', which no task publishes")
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
        self._schedule = [[r for r in self._runs if k % r.divider == 0] for k in range(hyper)]
        self._pub_exec = self.bus.publisher("health/executive")
        self._pub_stats = {
            r.task.name: self.bus.publisher(f"health/task/{r.task.name}") for r in self._runs
        }
        self._pub_event = self.bus.publisher("events")
        self._pub_topics: dict[str, Publisher] = {}
        self._topics_to_report: list[str] = []
        self.clock.start(self.period_s)
        self._window_t0 = time.perf_counter()
        self._started = True

    # ---- running ----------------------------------------------------------------------------

    def tick(self) -> None:
        """Wait for the next tick and run the tasks due at it."""
        k = self.k
        t_tick = self.clock.wait_for_tick(k)
        wall = isinstance(self.clock, WallClock)
        t_start = time.perf_counter()
        if wall:
            late_s = t_start - t_tick
            if late_s >= self.period_s:
                # Fell behind by whole periods: skip them (counted as slips), never burst.
                skipped = int(late_s / self.period_s)
                for j in range(k, k + skipped):
                    for r in self._schedule[j % len(self._schedule)]:
                        r.slips += 1
                k += skipped
                t_tick = self.clock.tick_time(k)  # type: ignore[attr-defined]
                self.k = k
        self.tick_late_us[self.ticks % _RING] = (t_start - t_tick) * 1e6 if wall else 0.0
        for r in self._schedule[k % len(self._schedule)]:
            t0 = time.perf_counter()
            try:
                r.task.step(t_tick)
            except Exception as e:  # a task fault must not stop the others
                r.errors += 1
                if r.errors == 1 or r.errors % 1000 == 0:
                    self._event(t_tick, r.task.name, f"{type(e).__name__}: {e}")
                    traceback.print_exc()
            t1 = time.perf_counter()
            r.record((t1 - t0) * 1e6, (t0 - t_tick) * 1e6 if wall else (t0 - t_start) * 1e6)
        busy = time.perf_counter() - t_start
        self.busy_s += busy
        self._window_busy += busy
        self._report(k, t_tick)
        self.ticks += 1
        self.k = k + 1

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
        phase = k % self.report_ticks
        if phase < len(self._runs):
            r = self._runs[phase]
            self._pub_stats[r.task.name].publish(r.report(t_s))
        elif phase == len(self._runs):
            now = time.perf_counter()
            span = now - self._window_t0
            filled = min(self.ticks, _RING)
            self._pub_exec.publish(
                ExecutiveStats(
                    t_s,
                    t_s,
                    base_hz=self.base_hz,
                    load=self._window_busy / span if span > 0 else 0.0,
                    ticks=self.ticks,
                    overruns=sum(r.overruns for r in self._runs),
                    slips=sum(r.slips for r in self._runs),
                    tick_lateness_p99_us=float(np.percentile(self.tick_late_us[:filled], 99))
                    if filled
                    else 0.0,
                    n_tasks=len(self._runs),
                    clock=self.clock.kind,
                )
            )
            self._window_t0, self._window_busy = now, 0.0
            # the topics to report this period, one per tick from the next one on
            self._topics_to_report = [t for t in self.bus.topics() if not t.startswith("health/")]
        elif phase - len(self._runs) - 1 < len(self._topics_to_report):
            self._report_topic(self._topics_to_report[phase - len(self._runs) - 1], t_s)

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
