"""Commands for the flight task while no mission runs: the COMMAND_ACK follows the flight
sequence's phase rules, and the accepted ones reach the flight task."""

from __future__ import annotations

import math
import socket
import time

import numpy as np
import pytest
from gcs_helpers import gcs_config, ground_station, stack, timing
from pymavlink import mavutil

from flightstack.control.flight_sequence import (
    Command,
    FlightInputs,
    FlightOutput,
    FlightSequence,
    Phase,
    SequenceParams,
)
from flightstack.core.bus import InMemoryBus
from flightstack.core.clock import SimClock
from flightstack.core.executive import Executive, Task
from flightstack.core.msgs import FlightCommand, FlightStatus
from flightstack.gcs import commands as oc
from flightstack.gcs.flight_link import flight_request
from flightstack.gcs.params import ParameterStore
from flightstack.gcs.server import GcsServer
from flightstack.tasks.gcs import GcsTask

mv = mavutil.mavlink
OK, LATER, DENIED = mv.MAV_RESULT_ACCEPTED, mv.MAV_RESULT_TEMPORARILY_REJECTED, 2


def op(action: int, **kw) -> oc.OperatorCommand:
    return oc.OperatorCommand(action, 1, **kw)


@pytest.mark.parametrize(
    ("cmd", "phase", "want"),
    [
        (op(oc.ARM), Phase.IDLE, (None, DENIED)),
        (op(oc.TAKEOFF), Phase.IDLE, (Command.TAKEOFF, OK)),
        (op(oc.TAKEOFF, altitude_m=1.0), Phase.FAILED, (Command.TAKEOFF, OK)),
        (op(oc.TAKEOFF, altitude_m=2.0), Phase.IDLE, (None, DENIED)),
        (op(oc.TAKEOFF), Phase.HOVER, (None, LATER)),
        (op(oc.LAND), Phase.HOVER, (Command.LAND, OK)),
        (op(oc.LAND), Phase.LANDING, (None, OK)),
        (op(oc.LAND), Phase.IDLE, (None, LATER)),
        (op(oc.DISARM), Phase.MOTOR_START, (Command.STOP, OK)),
        (op(oc.DISARM), Phase.IDLE, (None, OK)),
        (op(oc.DISARM), Phase.HOVER, (None, DENIED)),
        (op(oc.DISARM, force=True), Phase.HOVER, (Command.EMERGENCY_STOP, OK)),
        (op(oc.ABORT), Phase.MANEUVER, (Command.LAND, OK)),
        (op(oc.ABORT), Phase.MOTOR_START, (Command.STOP, OK)),
        (op(oc.START), Phase.HOVER, (None, LATER)),
    ],
)
def test_phase_rules(cmd, phase, want):
    request, result, text = flight_request(cmd, phase, hover_height_m=1.0)
    assert (request, result) == want and text


def test_what_is_forwarded_is_never_refused_by_the_sequence_for_its_phase():
    f = stack().flight
    params = SequenceParams(
        f.auto_takeoff, f.ready_time_s, f.hover_height_m, f.hover_time_s,
        f.motor_start_timeout_s, f.motor_stop_timeout_s, f.landed_speed_m_s,
        f.landed_time_s, f.landed_timeout_s, f.start_tolerance_m, f.start_tolerance_rad,
        3.0, 0.01,
    )  # fmt: skip
    z3 = np.zeros(3)
    not_ready = FlightInputs(
        0.0, False, z3, z3, np.array([1.0, 0, 0, 0]), np.zeros(2), z3, True, 0, False, True, None
    )
    for phase in Phase:
        for action in (oc.ARM, oc.DISARM, oc.TAKEOFF, oc.LAND, oc.ABORT, oc.START):
            for force in (False, True):
                request, result, _ = flight_request(op(action, force=force), phase, 1.0)
                if request is None:
                    continue
                seq = FlightSequence(params, trajectories=None)
                seq.phase = phase
                out = FlightOutput()
                seq._on_command(request, not_ready, out)
                refusals = [t for _, t in out.events if "refused in" in t]
                assert result == OK and not refusals, (phase, request, refusals)


class FlightSide(Task):
    """Stands for the flight task on the bus: publishes its phase on ``flight``, keeps the
    commands it is sent on ``flight/cmd``."""

    name = "flight"
    requests = ("flight/cmd",)
    outputs = ("flight",)

    def __init__(self):
        super().__init__(timing(50, 7))
        self.phase = Phase.IDLE
        self.given: list[Command] = []

    def setup(self, bus):
        self.q = bus.queue("flight/cmd", 16, FlightCommand)
        self.pub = bus.publisher("flight", FlightStatus)

    def step(self, t_s):
        self.given += [Command(c.action) for c in self.q.drain()]
        self.pub.publish(FlightStatus(t_s, t_s, phase=self.phase.value))


def test_the_link_forwards_commands_to_the_flight_task():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    bus = InMemoryBus()
    flight = FlightSide()
    task = GcsTask(
        timing(50, 0),
        GcsServer(gcs_config(remote_port=port), ParameterStore(stack()), None),
        bus,
        hover_height_m=1.0,
    )
    ex = Executive(bus, SimClock(), [task, flight], base_hz=1000)
    ex.start()
    g = ground_station(port)

    def spin_until(pred, seconds=2.0):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            ex.run(max_ticks=20)
            ex._stop = False
            while (m := g.recv_match(blocking=False)) is not None:
                if pred(m):
                    return m
            time.sleep(0.004)
        return None

    def ack(cmd, *p):
        g.mav.command_long_send(1, 1, cmd, 0, *(list(p) + [0.0] * (7 - len(p))))
        m = spin_until(lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd)
        assert m is not None
        return m.result

    try:
        assert spin_until(lambda m: m.get_type() == "HEARTBEAT") is not None
        takeoff = (mv.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, math.nan)
        assert ack(*takeoff) == OK and flight.given == [Command.TAKEOFF]
        flight.phase = Phase.HOVER
        hb = spin_until(lambda m: m.get_type() == "HEARTBEAT")
        assert hb.base_mode & mv.MAV_MODE_FLAG_SAFETY_ARMED, "motors on: armed"
        assert ack(*takeoff) == LATER
        assert ack(mv.MAV_CMD_COMPONENT_ARM_DISARM, 1) == DENIED
        assert ack(mv.MAV_CMD_NAV_LAND) == OK
        assert ack(mv.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196) == OK
        assert flight.given == [Command.TAKEOFF, Command.LAND, Command.EMERGENCY_STOP]
        text = spin_until(lambda m: m.get_type() == "STATUSTEXT" and "emergency" in m.text)
        assert text is not None
    finally:
        g.close()
        ex.shutdown()
