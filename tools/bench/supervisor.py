#!/usr/bin/env python3
"""Supervisor benchmark: what one run of the supervisor task costs, and what of it the policy.

The task on an in-memory bus with every input it reads published as in a nominal scan (fresh
state, reference, IMU, MoCap, arm, EC, battery, the mission in the scan, the flight in a
maneuver): nothing fires, the decision is NOMINAL, as in almost every run of a flight. Reported,
in the same run: the policy alone (``decide`` on that report), the watch alone
(``FaultMonitor.update`` on its measurement: what the mission task ran before the supervisor),
and the task's whole ``step`` (measuring from the bus, the watch, the policy, the ``safety``
message at its 10 Hz).

Usage: python tools/bench/supervisor.py [--n N]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import per_call_us, report

from flightstack.config.stack import load_stack
from flightstack.core import msgs
from flightstack.core.bus import InMemoryBus
from flightstack.core.executive import TaskBus, TaskTiming
from flightstack.mission.monitor import FaultMonitor
from flightstack.safety.supervisor import Report, Where, decide
from flightstack.tasks.supervisor import SupervisorTask

ROOT = Path(__file__).resolve().parents[2]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20000, help="calls per repeat")
    a = ap.parse_args()
    cfg = load_stack(ROOT / "config" / "stack.yaml").mission.failsafe
    bus = InMemoryBus()
    task = SupervisorTask(TaskTiming(50.0, 500.0, 14), cfg, bus, 1000.0, 0.5)
    task.setup(TaskBus(bus, task))
    pubs = {
        t: bus.publisher(t, c)
        for t, c in (
            ("state", msgs.State), ("ref", msgs.Reference), ("imu", msgs.Imu),
            ("mocap/othex", msgs.MocapPose), ("mocap/ee", msgs.MocapPose),
            ("arm/state", msgs.ArmState), ("ec/raw", msgs.EcRaw), ("battery", msgs.Battery),
            ("mission", msgs.MissionStatus), ("flight", msgs.FlightStatus),
        )
    }  # fmt: skip
    clock = {"t": 10.0, "seq": 0}

    def publish_inputs() -> None:
        t = clock["t"]
        clock["seq"] += 1  # one sample a period here: no hole in the sequence
        pubs["state"].publish(msgs.State(t, t, healthy=True))
        pubs["ref"].publish(msgs.Reference(t, t))
        pubs["imu"].publish(msgs.Imu(t, t, seq=clock["seq"]))
        pubs["mocap/othex"].publish(msgs.MocapPose(t, t, tracked=True))
        pubs["mocap/ee"].publish(msgs.MocapPose(t, t, tracked=True))
        pubs["arm/state"].publish(msgs.ArmState(t, t, ok=True))
        pubs["ec/raw"].publish(msgs.EcRaw(t, t))
        pubs["battery"].publish(msgs.Battery(t, t, voltage_v=15.5))
        pubs["mission"].publish(msgs.MissionStatus(t, t, phase="scan"))
        pubs["flight"].publish(msgs.FlightStatus(t, t, phase="maneuver"))

    def step() -> None:  # the inputs of a 50 Hz period, then the run
        clock["t"] += 0.02
        publish_inputs()
        task.step(clock["t"])

    publish_inputs()
    step()
    measured = task._measure(clock["t"])
    monitor = FaultMonitor(cfg)
    rep = Report(Where.FLYING)
    assert decide(rep).rule == "" and task.decision.rule == "", task.decision
    n = a.n
    policy_us = per_call_us(lambda: decide(rep), n)
    watch_us = per_call_us(lambda: monitor.update(measured), n)
    inputs_us = per_call_us(publish_inputs, n // 10)  # the bench's own part of step()
    step_us = per_call_us(step, n // 10) - inputs_us
    assert task.decision.rule == "", task.decision  # still nominal: nothing aged
    rows = [
        ("policy: decide()", policy_us, "us"),
        ("watch: FaultMonitor.update()", watch_us, "us"),
        ("task: step() (bus, watch, policy)", step_us, "us"),
        ("task at 50 Hz", step_us * 50 / 1000, "ms/s"),
    ]
    report(
        "supervisor (nominal scan, nothing fires)",
        rows,
        {"policy_us": policy_us, "watch_us": watch_us, "step_us": step_us},
    )


if __name__ == "__main__":
    main()
