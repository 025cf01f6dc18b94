"""The supervisor task on an in-memory bus: where the vehicle is, and the decision on ``safety``."""

from __future__ import annotations

from pathlib import Path

import pytest

from flightstack.config.stack import load_stack
from flightstack.control.flight_sequence import Command, Phase
from flightstack.core.bus import InMemoryBus
from flightstack.core.executive import TaskBus, TaskTiming
from flightstack.core.msgs import FlightStatus, MissionCommand, MissionStatus, SafetyStatus
from flightstack.mission.machine import MissionPhase
from flightstack.safety.supervisor import Mode, Where
from flightstack.tasks.supervisor import SupervisorTask, decision_of, where

ROOT = Path(__file__).resolve().parents[2]
M, P = MissionPhase, Phase

WHERE = [
    (None, None, Where.OVER),
    (None, P.IDLE, Where.OVER),
    (None, P.HOVER, Where.PLAIN_AIRBORNE),
    (None, P.MOTOR_START, Where.PLAIN_MOTORS),
    (M.WAITING, P.IDLE, Where.GROUND),
    (M.WAITING, P.HOVER, Where.PLAIN_AIRBORNE),  # flown by hand, the mission waiting
    (M.PREFLIGHT, P.IDLE, Where.GROUND),
    (M.TAKEOFF, P.MOTOR_START, Where.MOTOR_START),
    (M.TAKEOFF, P.TAKEOFF, Where.CLIMB),
    (M.SCAN, P.MANEUVER, Where.FLYING),
    (M.TRANSFER, P.MANEUVER, Where.FLYING),
    (M.RETREAT, P.MANEUVER, Where.DESCENDING),
    (M.LANDING, P.LANDING, Where.DESCENDING),
    (M.COMPLETED, P.IDLE, Where.OVER),
    (M.ABORTED, P.LANDING, Where.PLAIN_AIRBORNE),  # the mission gave up, still in the air
]


@pytest.mark.parametrize(("mission", "flight", "expected"), WHERE)
def test_where(mission, flight, expected):
    ms = MissionStatus(0.0, 0.0, phase=mission.value) if mission else None
    fs = FlightStatus(0.0, 0.0, phase=flight.value) if flight else None
    assert where(ms, fs) is expected


class _Bus:
    def __init__(self):
        self.bus = InMemoryBus()
        cfg = load_stack(ROOT / "config" / "stack.yaml").mission.failsafe
        self.task = SupervisorTask(TaskTiming(50.0, 500.0, 14), cfg, self.bus, 1000.0, 0.5)
        self.task.setup(TaskBus(self.bus, self.task))
        self.safety = self.bus.latest("safety", SafetyStatus)
        self.flight_cmd = self.bus.queue("flight/cmd", 8)
        self.pub_m = self.bus.publisher("mission", MissionStatus)
        self.pub_f = self.bus.publisher("flight", FlightStatus)
        self.pub_cmd = self.bus.publisher("mission/cmd", MissionCommand)

    def at(self, t, mission=None, flight=None, *actions):
        if mission is not None:
            self.pub_m.publish(MissionStatus(t, t, phase=mission.value))
        if flight is not None:
            self.pub_f.publish(FlightStatus(t, t, phase=flight.value))
        for a in actions:
            self.pub_cmd.publish(MissionCommand(t, t, action=a, source="test"))
        self.task.step(t)
        return decision_of(self.safety.get())


def test_on_the_ground_the_links_are_the_preflights_and_an_abort_ends_the_mission():
    b = _Bus()
    assert b.at(0.0, M.WAITING, P.IDLE).mode is Mode.NOMINAL  # nothing streams: not judged
    d = b.at(0.02, None, None, MissionCommand.ABORT)
    assert (d.mode, d.rule, d.reason) == (Mode.ABORT, "mission.operator_abort", "operator abort")


def test_flying_with_every_link_silent_the_first_link_decides_and_stays():
    b = _Bus()
    # nothing has ever streamed, and the ground station aborts in the same cycle: the links
    # precede the mission's requests, the tk3 link first among them
    d = b.at(10.0, M.SCAN, P.MANEUVER, MissionCommand.ABORT)
    assert (d.mode, d.rule, d.reason) == (Mode.RETREAT, "links.tk3", "tk3 link lost")
    # 0.2 s later the estimator is unhealthy too (its persistence, 0.1 s, has passed): the
    # first failsafe stays, what fires now is on the record
    d = b.at(10.2, M.RETREAT)
    assert d.rule == "links.tk3" and b.safety.get().latched
    assert b.safety.get().last_rule == "estimator.unhealthy"
    assert b.flight_cmd.drain() == []  # the mission flies it


def test_a_plain_flight_stop_is_a_landing_asked_once():
    b = _Bus()
    d = b.at(5.0, None, P.HOVER, MissionCommand.STOP)
    assert (d.mode, d.rule) == (Mode.LAND, "mission.stop")
    assert [Command(c.action) for c in b.flight_cmd.drain()] == [Command.LAND]
    b.at(5.02, None, P.LANDING, MissionCommand.STOP)
    assert b.flight_cmd.drain() == []
