"""Helpers of the flight-log tests: a small stack of publishing tasks on a simulated clock."""

from __future__ import annotations

from pathlib import Path

import yaml

from flightstack.config.logging import LoggingConfig
from flightstack.config.stack import load_stack
from flightstack.core.bus import InMemoryBus
from flightstack.core.clock import SimClock
from flightstack.core.executive import Executive, Task, TaskTiming
from flightstack.core.msgs import (
    ComponentHealth,
    EcFeatures,
    Event,
    Imu,
    MocapPose,
    Reference,
    State,
)
from flightstack.core.validate import from_mapping
from flightstack.gcs.params import ParameterStore
from flightstack.tasks.logger import LoggerTask, build_recorder

ROOT = Path(__file__).resolve().parents[2]


def logging_section(**overrides) -> dict:
    text = (ROOT / "config/stack.yaml").read_text()
    data = yaml.safe_load(text)["logging"]
    data.update(overrides)
    return data


def logging_config(directory: Path, **overrides) -> LoggingConfig:
    return from_mapping(LoggingConfig, logging_section(directory=str(directory), **overrides))


def timing(rate: float, order: int, budget: float = 500.0) -> TaskTiming:
    return TaskTiming(rate_hz=rate, budget_us=budget, order=order)


class Sensors(Task):
    """imu and state at the task rate, ref at half of it."""

    outputs = ("imu", "state", "ref")

    def setup(self, bus):
        self.imu = bus.publisher("imu", Imu)
        self.state = bus.publisher("state", State)
        self.ref = bus.publisher("ref", Reference)
        self.k = 0

    def step(self, t_s):
        self.imu.publish(Imu(t_s, t_s, seq=self.k, gyro_R=[0.1, 0.2, self.k * 1e-3]))
        self.state.publish(State(t_s, t_s - 0.002, p_W_R=[t_s, 0.0, 1.0], healthy=True))
        if self.k % 2 == 0:
            self.ref.publish(Reference(t_s, t_s, segment=self.k))
        self.k += 1


class Mocap(Task):
    """Both MoCap bodies, with a capture time 5 ms before publishing."""

    outputs = ("mocap/othex", "mocap/ee")

    def setup(self, bus):
        self.pubs = [bus.publisher("mocap/othex"), bus.publisher("mocap/ee")]
        self.k = 0

    def step(self, t_s):
        for i, p in enumerate(self.pubs):
            p.publish(MocapPose(t_s, t_s - 0.005, frame=self.k, p_W=[i, 0, 0], q_W=[1, 0, 0, 0]))
        self.k += 1


class Probe(Task):
    outputs = ("ec/features", "health", "events")

    def setup(self, bus):
        self.ec = bus.publisher("ec/features", EcFeatures)
        self.health = bus.publisher("health", ComponentHealth)
        self.events = bus.publisher("events", Event)
        self.k = 0

    def step(self, t_s):
        self.ec.publish(EcFeatures(t_s, t_s, w_l=0.5, w_w=self.k * 0.1, contact=True))
        if self.k % 20 == 0:  # two components on one topic, in the same tick
            for name in ("arm", "ec"):
                self.health.publish(ComponentHealth(t_s, t_s, component=name, text="ok"))
        if self.k % 200 == 100:
            self.events.publish(Event(t_s, t_s, severity=Event.WARNING, source="probe", text="w"))
        self.k += 1


def build_run(tmp_path: Path, logger_hz: float = 100.0, clock=None, **log_overrides):
    """An executive (simulated clock by default) with the publishers above and the logger."""
    stack = load_stack(ROOT / "config/stack.yaml")
    cfg = logging_config(tmp_path / "logs", **log_overrides)
    bus = InMemoryBus()
    params = ParameterStore(stack)
    recorder = build_recorder(bus, cfg, stack, logger_hz, params, "sim")
    logger = LoggerTask(timing(logger_hz, 200, 5000), recorder, 1.0, 5.0, params)
    tasks = [
        Sensors(timing(1000, 0), "sensors"),
        Mocap(timing(100, 1), "mocap"),
        Probe(timing(200, 2), "probe"),
        logger,
    ]
    ex = Executive(bus, clock or SimClock(), tasks, base_hz=1000, report_period_s=0.5)
    return ex, logger, params
