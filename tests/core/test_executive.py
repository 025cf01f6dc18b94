"""The executive: rates, order, wiring checks, statistics, faults, and the two clocks."""

from __future__ import annotations

import time

import pytest

from flightstack.core.bus import InMemoryBus
from flightstack.core.clock import SimClock, WallClock
from flightstack.core.executive import Executive, Task, TaskTiming, WiringError
from flightstack.core.msgs import Event, Imu, MotorCmd


class Recorder(Task):
    """Publishes nothing, reads nothing; appends (tick time, name) to a shared log."""

    def __init__(self, timing, name, log, work_us=0.0):
        super().__init__(timing, name)
        self.log = log
        self.work_us = work_us

    def step(self, t_s):
        self.log.append((t_s, self.name))
        if self.work_us:  # work_us of wall time and of CPU time (a preempted spin is less)
            end, cpu_end = (
                time.perf_counter() + self.work_us * 1e-6,
                time.thread_time() + self.work_us * 1e-6,
            )
            while time.perf_counter() < end or time.thread_time() < cpu_end:
                pass


class Producer(Task):
    outputs = ("imu",)

    def setup(self, bus):
        self.pub = bus.publisher("imu")

    def step(self, t_s):
        self.pub.publish(Imu(t_s, t_s, seq=round(t_s * 1000)))


class Consumer(Task):
    inputs = ("imu",)
    outputs = ("motors/cmd",)

    def setup(self, bus):
        self.sub = bus.latest("imu")
        self.pub = bus.publisher("motors/cmd")
        self.seen = []

    def step(self, t_s):
        m = self.sub.get()
        self.seen.append(None if m is None else m.seq)
        self.pub.publish(MotorCmd(t_s, t_s))


def timing(rate, order=0, budget=500.0):
    return TaskTiming(rate_hz=rate, budget_us=budget, order=order)


def test_rates_divide_the_tick_and_order_holds_within_a_tick():
    log = []
    tasks = [
        Recorder(timing(100, order=2), "slow", log),
        Recorder(timing(1000, order=0), "fast", log),
        Recorder(timing(500, order=1), "mid", log),
    ]
    ex = Executive(InMemoryBus(), SimClock(), tasks, base_hz=1000)
    ex.run(max_ticks=1000)
    counts = {n: sum(1 for _, m in log if m == n) for n in ("fast", "mid", "slow")}
    assert counts == {"fast": 1000, "mid": 500, "slow": 100}
    tick0 = [n for t, n in log if t == 0.0]
    assert tick0 == ["fast", "mid", "slow"]
    assert [t for t, n in log if n == "slow"][:3] == pytest.approx([0.0, 0.01, 0.02])


def test_a_consumer_after_its_producer_sees_the_same_tick():
    prod = Producer(timing(1000, order=0), "prod")
    cons = Consumer(timing(500, order=1), "cons")
    ex = Executive(InMemoryBus(), SimClock(), [cons, prod])
    ex.run(max_ticks=10)
    assert cons.seen == [0, 2, 4, 6, 8]


def test_wiring_errors_are_found_before_running():
    log = []
    with pytest.raises(WiringError, match="does not divide"):
        Executive(InMemoryBus(), SimClock(), [Recorder(timing(300), "r", log)]).start()
    with pytest.raises(WiringError, match="no task publishes"):
        Executive(InMemoryBus(), SimClock(), [Consumer(timing(500), "c")]).start()

    class Sneaky(Producer):
        outputs = ()

    with pytest.raises(WiringError, match="does not declare"):
        Executive(InMemoryBus(), SimClock(), [Sneaky(timing(100), "s")]).start()

    class Lazy(Task):
        outputs = ("imu",)

        def step(self, t_s):
            pass

    with pytest.raises(WiringError, match="never publishes"):
        Executive(InMemoryBus(), SimClock(), [Lazy(timing(100), "l")]).start()
    # an input published by another process is fine once declared external
    Executive(
        InMemoryBus(), SimClock(), [Consumer(timing(500), "c")], external_inputs=["imu"]
    ).start()


def test_overruns_are_counted_and_reported_on_health():
    log = []
    slow = Recorder(timing(100, budget=50.0), "slow", log, work_us=200.0)
    fine = Recorder(timing(100, budget=5000.0), "fine", log)
    bus = InMemoryBus()
    stats = bus.queue("health/task/slow", depth=10)
    exq = bus.queue("health/executive", depth=10)
    ex = Executive(bus, SimClock(), [slow, fine], report_period_s=0.5)
    ex.run(max_ticks=1000)
    runs = {r.task.name: r for r in ex.task_runs()}
    assert runs["slow"].overruns == 100 and runs["fine"].overruns == 0
    reports = stats.drain()
    assert len(reports) == 2
    # reported at tick 502: the executive's report first, then the tasks (index 1 of 2)
    last = reports[-1]
    assert last.t_sample_s == pytest.approx(0.502)
    assert last.runs == 51 and last.overruns == 51
    assert 190.0 < last.exec_p99_us < 2000.0 and last.exec_min_us >= 190.0
    assert len(exq.drain()) == 2


def test_a_failing_task_is_counted_and_the_others_go_on(capsys):
    class Broken(Task):
        outputs = ()

        def step(self, t_s):
            raise RuntimeError("sensor exploded")

    log = []
    bus = InMemoryBus()
    events = bus.queue("events", depth=10)
    ex = Executive(
        bus, SimClock(), [Broken(timing(1000), "broken"), Recorder(timing(1000, 1), "ok", log)]
    )
    ex.run(max_ticks=50)
    assert len(log) == 50
    runs = {r.task.name: r for r in ex.task_runs()}
    assert runs["broken"].errors == 50
    (ev,) = events.drain()
    assert ev.severity == Event.ERROR and "sensor exploded" in ev.text and ev.source == "broken"


def test_sim_clock_with_a_tick_source_takes_time_from_it():
    times = []

    def source(k):
        times.append(k)
        return 10.0 + k * 0.001

    log = []
    ex = Executive(InMemoryBus(), SimClock(source), [Recorder(timing(1000), "r", log)])
    ex.run(max_ticks=3)
    assert times == [0, 1, 2] and [t for t, _ in log] == pytest.approx([10.0, 10.001, 10.002])


def test_wall_clock_keeps_rate_and_counts_slips():
    log = []
    hog = Recorder(timing(50, budget=1000.0), "hog", log, work_us=3500.0)  # eats 3+ ticks
    tick = Recorder(timing(1000, order=1), "tick", log)
    ex = Executive(InMemoryBus(), WallClock(), [hog, tick])
    t0 = time.perf_counter()
    ex.run(max_ticks=400)
    elapsed = time.perf_counter() - t0
    runs = {r.task.name: r for r in ex.task_runs()}
    # Each 3.5 ms hog run makes the next tick start 2.5 ms late: ticks k+1, k+2 are skipped
    # (slips) and k+3 runs at once, so time stays locked to the wall clock.
    assert runs["hog"].n >= 8
    # (a loaded machine may add slips of its own, never fewer); every period either ran or
    # was counted as a slip
    assert runs["tick"].slips >= 2 * runs["hog"].n
    assert runs["tick"].slips == ex.k - ex.ticks == ex.k - runs["tick"].n
    assert runs["hog"].overruns == runs["hog"].n
    assert elapsed == pytest.approx((ex.k) / 1000.0, abs=0.02)


def test_tick_0_is_at_the_first_tick_not_at_set_up():
    """What the daemon does between setting the tasks up and running (the host's real-time
    set-up, locking memory) is not a run of missed periods."""
    tick = Recorder(timing(1000), "tick", [])
    ex = Executive(InMemoryBus(), WallClock(), [tick])
    ex.start()
    time.sleep(0.05)  # 50 periods
    ex.run(max_ticks=20)
    assert ex.ticks_skipped < 5  # (a loaded machine may skip a few; 50 before the fix)


def test_the_topic_counter_publishers_exist_before_the_first_tick():
    """Declaring a publisher on Zenoh takes milliseconds: none may be made inside a tick."""
    prod = Producer(timing(1000, order=0), "prod")
    bus = InMemoryBus()
    ex = Executive(bus, SimClock(), [prod])
    ex.start()
    assert bus.has_publisher("health/topic/imu")


def test_topic_counters_are_reported_after_the_tasks():
    prod = Producer(timing(1000, order=0), "prod")
    cons = Consumer(timing(500, order=1), "cons")
    bus = InMemoryBus()
    counters = bus.queue("health/topic/imu", depth=10)
    ex = Executive(bus, SimClock(), [prod, cons], report_period_s=0.1)
    ex.run(max_ticks=250)
    reports = counters.drain()
    # each period (100 ticks): the executive's report, 2 task reports, the 2 rate groups'
    # (1000 and 500 Hz), then one topic per tick
    assert [round(r.t_sample_s, 3) for r in reports] == [0.005, 0.105, 0.205]
    last = reports[-1]
    assert last.topic == "imu" and last.published == 206  # ticks 0..205
    assert last.received == last.published // 2 + (last.published % 2)  # read at 500 Hz
    assert last.rate_hz == pytest.approx(1000.0, rel=1e-6)


# ---- phases, rate groups, run-long figures, garbage collection ---------------------------------


def test_a_phase_moves_a_slow_task_to_the_ticks_the_fast_ones_leave():
    log = []
    fast = Recorder(timing(1000, order=0), "fast", log)
    slow = Recorder(TaskTiming(rate_hz=250, budget_us=500, order=1, phase=2), "slow", log)
    ex = Executive(InMemoryBus(), SimClock(), [fast, slow])
    ex.run(max_ticks=12)
    ticks = [round(t * 1000) for t, name in log if name == "slow"]
    assert ticks == [2, 6, 10]


def test_a_phase_not_below_the_divider_is_a_wiring_error():
    t = Recorder(TaskTiming(rate_hz=250, budget_us=500, order=0, phase=4), "slow", [])
    with pytest.raises(WiringError, match="phase 4 is not below its divider 4"):
        Executive(InMemoryBus(), SimClock(), [t]).start()


def test_histogram_percentiles_over_a_whole_run():
    from flightstack.core.executive import Histogram

    h = Histogram()
    assert h.percentile(99) == 0.0
    for us in range(1, 1001):  # 1..1000 µs, uniform
        h.add(float(us))
    h.add(5000.0)  # one long run: beyond the fine bins
    assert h.n == 1001 and h.max_us == 5000.0
    assert 495.0 <= h.percentile(50) <= 505.0
    assert 985.0 <= h.percentile(99) <= 995.0
    assert h.percentile(100) == 5000.0


def test_rate_groups_count_the_periods_missed_on_the_wall_clock():
    log = []
    tick = Recorder(timing(1000, order=0), "tick", log)
    hog = Recorder(TaskTiming(rate_hz=100, budget_us=500, order=1, phase=5), "hog", log, 3500)
    bus = InMemoryBus()
    groups = bus.queue("health/group/100hz", depth=10)
    ex = Executive(bus, WallClock(spin_s=0.0004), [tick, hog], report_period_s=0.1)
    ex.run(max_ticks=300)
    fig = ex.realtime_figures()
    g1k, g100 = fig["groups"]["1000hz"], fig["groups"]["100hz"]
    runs = {r.task.name: r for r in ex.task_runs()}
    # every hog run (3.5 ms) makes the executive skip at least 2 ticks of the 1 kHz group
    assert g1k["slips"] == runs["tick"].slips >= 2 * runs["hog"].n > 0
    assert g1k["periods"] == runs["tick"].n + runs["tick"].slips
    assert g1k["slip_ratio"] == pytest.approx(g1k["slips"] / g1k["periods"])
    # the tick after a hog starts ~0.5 ms late at least (3.5 ms = 3 periods + 0.5)
    assert g1k["late_max_us"] >= 400.0
    assert fig["tasks"]["hog"]["exec_p99_us"] >= 3400.0
    assert fig["tasks"]["hog"]["overruns"] == runs["hog"].n
    assert g100["periods"] == runs["hog"].n + runs["hog"].slips
    reports = groups.drain()
    assert reports and reports[-1].tasks == "hog" and reports[-1].rate_hz == 100.0


def test_stalls_are_reported_and_no_report_is_lost_to_skipped_ticks():
    """A loop that stalls 30 ms at a time skips most ticks, among them the ones the reports
    used to be tied to: every report period still begins with the executive's report, which
    carries the longest stall of the period."""

    class Staller(Task):
        next_k = 0

        def step(self, t_s):
            if ex.k >= self.next_k:  # each report period's first tick among them (or the
                self.next_k = (ex.k // 50 + 1) * 50  # next that runs, on a loaded machine)
                time.sleep(0.03)

    bus = InMemoryBus()
    exq = bus.queue("health/executive", depth=64)
    ex = Executive(bus, WallClock(), [Staller(timing(1000), "staller")], report_period_s=0.1)
    ex.run(until=lambda: ex.k >= 1000)
    reports = exq.drain()
    assert len(reports) >= 9  # one per period of 100 ticks (the last may not have come yet)
    t0 = ex.clock.tick_time(0)
    periods = [int((r.t_sample_s - t0) * 10 + 1e-6) for r in reports]  # report time -> period
    assert periods == list(range(periods[0], periods[0] + len(reports)))
    stalls = [r.stall_max_us for r in reports[1:]]
    assert min(stalls) >= 29000.0  # each period held two 30 ms stalls
    assert ex.realtime_figures()["stall_max_us"] >= max(stalls)
    assert ex.ticks_skipped > 0.4 * ex.k  # 29 of every 50 periods skipped


def test_a_task_whose_slot_a_periodic_stall_covers_still_runs():
    """A stall of 6 ms every 10 ms skips the same ticks every time: a 50 Hz task whose phase
    falls in them would never run (the mission, deciding the failsafes, did not for 6 s in
    the overrun test); it runs once, late, in the tick after."""

    class Staller(Task):
        def step(self, t_s):
            if ex.k % 10 == 0:
                time.sleep(0.006)

    log = []
    slow = Recorder(TaskTiming(rate_hz=50, budget_us=500, order=1, phase=3), "slow", log)
    ex = Executive(InMemoryBus(), WallClock(), [Staller(timing(1000), "staller"), slow])
    ex.run(until=lambda: ex.k >= 1000)
    run = {r.task.name: r for r in ex.task_runs()}["slow"]
    assert run.n >= 40  # ~50 in 1 s (0 before)
    assert run.n + run.slips == len(range(3, ex.k, 20))  # every period ran or is a slip


def test_lockstep_reports_no_stall():
    bus = InMemoryBus()
    exq = bus.queue("health/executive", depth=8)
    ex = Executive(bus, SimClock(), [Recorder(timing(1000), "r", [], 300.0)], report_period_s=0.1)
    ex.run(max_ticks=300)
    assert [r.stall_max_us for r in exq.drain()] == [0.0, 0.0, 0.0]


def test_time_blocked_on_the_simulator_is_not_execution_time():
    class Waiter(Task):
        def step(self, t_s):
            time.sleep(0.002)
            self.wait_s = 0.002

    w = Waiter(timing(100, budget=1000.0), "waiter")
    ex = Executive(InMemoryBus(), SimClock(), [w])
    ex.run(max_ticks=50)
    r = ex.task_runs()[0]
    assert r.n == 5 and r.overruns == 0
    assert r.hist.max_us < 1000.0
    assert r.wait_us == pytest.approx(5 * 2000.0)


def test_lockstep_cost_is_cpu_time_and_inline_driver_work_is_apart():
    """On a simulated clock a run costs its thread's CPU time: a run sleeping 2 ms beside
    200 us of work (a process that held the core) is within a 1 ms budget; the CPU a step
    declares as the driver's (its process's work on the wall clock) is reported apart."""

    class Driver(Task):
        def step(self, t_s):
            time.sleep(0.002)
            c0 = time.thread_time()
            while time.thread_time() - c0 < 0.0015:  # 1.5 ms of "bus cycle"
                pass
            self.driver_s = time.thread_time() - c0

    d = Driver(timing(100, budget=1000.0), "driver")
    ex = Executive(InMemoryBus(), SimClock(), [d])
    ex.run(max_ticks=50)
    r = ex.task_runs()[0]
    assert r.n == 5 and r.overruns == 0 and r.hist.max_us < 1000.0
    assert r.driver_us >= 5 * 1500.0
    fig = ex.realtime_figures()["tasks"]["driver"]
    assert fig["driver_us"] == r.driver_us and fig["overruns"] == 0


def test_the_garbage_collector_runs_only_between_ticks():
    import gc

    class Garbage(Task):
        def step(self, t_s):
            for _ in range(100):  # reference cycles: only a collection frees them
                a = []
                a.append(a)
            self.enabled = gc.isenabled()

    g = Garbage(timing(1000), "garbage")
    ex = Executive(InMemoryBus(), WallClock(), [g])
    was = gc.isenabled()
    try:
        ex.run(max_ticks=100)
        assert not g.enabled  # no automatic collection inside a tick
        assert gc.get_freeze_count() > 0
        assert ex.gc_runs >= 5  # 10000 cycles made: collected in the ticks' idle time
        assert gc.get_count()[0] < 2000
    finally:
        ex.shutdown()
    assert gc.isenabled() == was and gc.get_freeze_count() == 0
