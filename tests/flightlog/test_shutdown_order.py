"""The logger and the ground-station link stop after every other task: what the others say as
they stop (a link turning its servos off) is in the flight log and reaches a real pymavlink
ground station, followed by the executive's closing event."""

from __future__ import annotations

import os
import socket
import time
from dataclasses import replace

from pyulog import ULog
from ulog_helpers import ROOT, logging_config, timing

os.environ["MAVLINK20"] = "1"  # before pymavlink.mavutil picks its dialect
from pymavlink import mavutil

from flightstack.config.stack import load_stack
from flightstack.core.bus import InMemoryBus
from flightstack.core.clock import SimClock
from flightstack.core.executive import Executive, Task
from flightstack.core.msgs import Event
from flightstack.gcs.params import ParameterStore
from flightstack.gcs.server import GcsServer
from flightstack.tasks.gcs import GcsTask
from flightstack.tasks.logger import LoggerTask, build_recorder


class Link(Task):
    """A device link that says so when it stops (first in the tick, so last in the reversed
    shutdown order: the logger and the gcs link used to be closed before it)."""

    outputs = ("events",)

    def setup(self, bus):
        self.pub = bus.publisher("events", Event)
        self.t = 0.0

    def step(self, t_s):
        self.t = t_s

    def shutdown(self):
        self.pub.publish(
            Event(self.t, self.t, severity=Event.WARNING, source=self.name, text="torque off")
        )


def test_the_last_events_are_logged_and_sent(tmp_path):
    stack = load_stack(ROOT / "config/stack.yaml")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    gcs_cfg = replace(stack.gcs, link=replace(stack.gcs.link, bind_port=0, remote_port=port))
    bus, params = InMemoryBus(), ParameterStore(stack)
    rec = build_recorder(bus, logging_config(tmp_path), stack, 100.0, params, "sim")
    tasks = [
        Link(timing(100, 0), "arm_link"),
        LoggerTask(timing(100, 200), rec, 1.0, 5.0, params),
        GcsTask(timing(50, 210), GcsServer(gcs_cfg, params, None), bus),
    ]
    ex = Executive(bus, SimClock(), tasks, base_hz=1000)
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    try:
        ex.start()
        deadline = time.monotonic() + 5
        while gcs.recv_match(type="HEARTBEAT", blocking=False) is None:
            assert time.monotonic() < deadline, "no heartbeat"
            ex.run(max_ticks=20)
            time.sleep(0.002)
        ex.shutdown()
        texts = []
        deadline = time.monotonic() + 2
        while time.monotonic() < deadline and len(texts) < 2:
            m = gcs.recv_match(type="STATUSTEXT", blocking=True, timeout=0.2)
            if m is not None:
                texts.append(m.text)
    finally:
        gcs.close()
    assert texts == ["arm_link: torque off", "executive: 1 task(s) stopped"]
    log = ULog(str(rec.path))
    assert log.msg_info_dict["logger_finished"] == 1
    assert [m.message for m in log.logged_messages][-2:] == texts
    assert log.get_dataset("events").data["severity"][-2:].tolist() == [Event.WARNING, Event.INFO]
