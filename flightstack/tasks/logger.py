"""The logger task: every bus topic to the ULog flight log, never blocking the loop.

It observes the bus it is given (every topic, those created after start too) instead of
declaring inputs, and declares ``health`` (component ``logger``), ``health/process`` and
``events``. Each run encodes the new messages (decimated per topic) and hands one chunk to the
writer thread; a write failure is FAILED (``WRITE_ERROR``), low disk space DEGRADED
(``LOW_SPACE``). It shuts down after every other task. Details: docs/operations.md,
"The logger task".
"""

from __future__ import annotations

import importlib.metadata
import os
import resource
import time

from ..config.logging import LoggingConfig
from ..config.mission import survey_record
from ..core.bus import Bus
from ..core.executive import Task, TaskBus, TaskTiming
from ..core.msgs import ComponentHealth, Event, ParameterUpdate, ProcessStats
from ..flightlog.recorder import FlightRecorder, config_text
from ..gcs.params import ParameterStore

WRITER_DROPS, BUS_DROPS, WRITE_ERROR, LOW_SPACE = 1, 2, 4, 8


class LoggerTask(Task):
    name = "logger"
    inputs = ()  # observes every topic of ``bus`` (see the module docstring)
    requests = ("params/set",)
    outputs = ("health", "health/process", "events")
    shutdown_last = True  # after the others: the log holds what they publish as they stop

    def __init__(
        self,
        timing: TaskTiming,
        recorder: FlightRecorder,
        health_period_s: float,
        close_timeout_s: float,
        params: ParameterStore | None = None,
        name: str | None = None,
        min_free_bytes: float = 0.0,
    ):
        super().__init__(timing, name)
        self.recorder = recorder
        self.min_free_bytes = min_free_bytes
        self._error_said = False
        self.health_period_s = health_period_s
        self.close_timeout_s = close_timeout_s
        self._t_last = 0.0
        self._next_health = 0.0
        self._last_report = (0, 0, 0, 0.0)  # logged, dropped, bus dropped, t
        self._wall0 = time.monotonic()
        self.params = params  # the config's leaves: the type of each parameter changed

    def setup(self, bus: TaskBus) -> None:
        self.pub_health = bus.publisher("health", ComponentHealth)
        self.pub_process = bus.publisher("health/process", ProcessStats)
        self.pub_event = bus.publisher("events", Event)
        self.q_params = bus.queue("params/set", 64, ParameterUpdate)
        self.recorder.rescan()

    def _record_params(self, t_s: float) -> None:
        for u in self.q_params.drain():
            if self.params is None or u.path not in self.params:
                continue  # not a leaf of this config: nothing applied it (the message is logged)
            kind = self.params.spec(u.path).kind
            v = u.value
            value = bool(v) if kind == "bool" else round(v) if kind == "int" else v
            self.recorder.param_changed(u.path, value, t_s)

    def step(self, t_s: float) -> None:
        self._t_last = t_s
        self._record_params(t_s)
        self.recorder.step(t_s)
        error = self.recorder.writer.stats.error
        if error and not self._error_said:  # at once: the mission acts on it
            self._error_said = True
            self.pub_event.publish(
                Event(t_s, t_s, severity=Event.ERROR, source=self.name,
                      text=f"flight log write failed: {error}"[:96])
            )  # fmt: skip
            self._report(t_s)
        if t_s >= self._next_health:
            self._next_health = t_s + self.health_period_s
            self._report(t_s)
            self.pub_process.publish(process_stats(t_s, self._wall0))

    def _report(self, t_s: float) -> None:
        s, w = self.recorder.stats, self.recorder.writer.stats
        logged0, dropped0, bus0, t0 = self._last_report
        span = t_s - t0
        low = 0 <= w.free_bytes < self.min_free_bytes
        flags = (
            (WRITER_DROPS if s.messages_dropped > dropped0 else 0)
            | (BUS_DROPS if s.bus_dropped > bus0 else 0)
            | (WRITE_ERROR if w.error else 0)
            | (LOW_SPACE if low else 0)
        )
        level = (
            ComponentHealth.FAILED
            if w.error
            else (ComponentHealth.DEGRADED if flags else ComponentHealth.OK)
        )
        text = w.error or (
            f"{w.free_bytes / 1e6:.0f} MB free < {self.min_free_bytes / 1e6:.0f} MB"
            if low
            else f"{w.bytes_written / 1e6:.1f} MB, {len(self.recorder.logs)} topics, "
            f"{s.messages_dropped + s.bus_dropped} dropped"
        )
        self.pub_health.publish(
            ComponentHealth(
                t_s,
                t_s,
                component="logger",
                level=level,
                flags=flags,
                rate_hz=(s.messages_logged - logged0) / span if span > 0 else 0.0,
                errors=s.messages_dropped + s.bus_dropped,
                text=text[:64],
            )
        )
        self._last_report = (s.messages_logged, s.messages_dropped, s.bus_dropped, t_s)

    def shutdown(self) -> None:
        # the last CPU figure, so that the run's total is in the log however it ended
        if hasattr(self, "pub_process"):  # set up (not a start-up that failed before)
            self.pub_process.publish(process_stats(self._t_last, self._wall0))
        self.recorder.close(self._t_last, self.close_timeout_s)


def process_stats(t_s: float, wall0: float) -> ProcessStats:
    """This process's resources now (``os.times`` counts every thread of the process)."""
    cpu = os.times()
    return ProcessStats(
        t_s,
        t_s,
        cpu_s=cpu.user + cpu.system,
        cpu_user_s=cpu.user,
        wall_s=time.monotonic() - wall0,
        max_rss_kib=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
    )


def build_recorder(
    bus: Bus,
    cfg: LoggingConfig,
    stack_cfg,
    run_hz: float,
    params: ParameterStore,
    clock_kind: str,
    meta: dict | None = None,
) -> FlightRecorder:
    """The recorder of a daemon: infos, the whole config and every parameter in the log."""
    try:
        version = importlib.metadata.version("othex-flightstack")
    except importlib.metadata.PackageNotFoundError:
        version = "unknown"
    infos = {
        "sys_name": "OTHex flightstack",
        "ver_sw": version,
        "time_ref_utc": 0,
        "start_time_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "clock": clock_kind,
        "vehicle_namespace": stack_cfg.vehicle.namespace,
        "base_hz": float(stack_cfg.executive.base_hz),
        "log_layout": "flightstack bus messages, see flightstack/flightlog/ulog.py",
    }
    return FlightRecorder(
        bus,
        cfg,
        stack_cfg.executive.base_hz,
        run_hz,
        infos,
        config_text(stack_cfg),
        params.items(),
        meta,
    )


def shared_parameters(ctx) -> ParameterStore:
    """The ground-station link's parameter store (the values it sets and answers)."""
    return ctx._driver("parameters", lambda: ParameterStore(ctx.cfg))


def make_logger_task(ctx, timing: TaskTiming) -> LoggerTask:
    """Factory for ``app.TASK_FACTORIES['logger']`` (needs ``ctx.bus``)."""
    cfg: LoggingConfig = ctx.cfg.logging
    params = ParameterStore(ctx.cfg)  # its own: the changes come on params/set
    # The survey the run flies (the mission file's pipe and site), read back by analyze.
    meta = None
    if "mission" in ctx.cfg.tasks and ctx.mission() is not None:
        meta = {"survey": survey_record(ctx.mission(), ctx.cfg.mission.mission_file)}
    recorder = ctx._driver(
        f"flight log ({cfg.directory})",
        lambda: build_recorder(
            ctx.bus, cfg, ctx.cfg, timing.rate_hz, params, "sim" if ctx.lockstep else "wall", meta
        ),
    )
    return LoggerTask(
        timing,
        recorder,
        cfg.health_period_s,
        cfg.close_timeout_s,
        params,
        min_free_bytes=cfg.min_free_mb * 1e6,
    )
